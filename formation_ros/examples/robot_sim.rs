//! A smoke stand-in for real robots, over DDS: simulated differential-drive (`--unicycle`) or
//! holonomic robots with a first-order velocity lag of 0.1 s that publish
//! `agent_<i>/pose` (`geometry_msgs/PoseStamped`, frame `world`) at 100 Hz, stamped on their
//! own clocks (an offset of 1000 s per robot), and follow `agent_<i>/cmd_vel`
//! (`geometry_msgs/Twist`, body frame). They start at the positions of the formation file's
//! `sim1` scenario, at rest; after `--seconds S` (default 20) the example prints the formation
//! error at the controlled points (positions, or look-ahead points at `--lookahead L`) and
//! exits 0 when it is under 5 cm. It also stands in for the pilot (a `Hold` pilot: f^F = 0,
//! identity attitude, on `formation/steering` at 100 Hz; `--no-steering` to leave that to a
//! pilot_node). Run it beside `agent_node --agents 1..4 --sensing poses --output velocity |
//! unicycle`, in a private network namespace (ARCHITECTURE.md, "Isolation").
//!
//! `cargo run --release -p formation_ros --example robot_sim -- [--unicycle] [--seconds S]
//! [--lookahead L] [--config FILE]`

use std::time::{Duration, Instant};

use formation_core::robot;
use formation_core::sim::formation_errors;
use formation_msgs::{Header, Point, Pose, PoseStamped, Quaternion, SteeringCommand, Time, Twist};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::node::{self, RosNode};
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::Settings;
use formation_ros::{convert, load, qos, topics, Error, Result};
use nalgebra::Vector3;
use tokio::sync::mpsc;

const LAG: f64 = 0.1;
const H: f64 = 1e-3;

async fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().position(|a| a == name);
    let value = |name: &str, default: &str| -> String {
        flag(name)
            .and_then(|i| args.get(i + 1).cloned())
            .unwrap_or_else(|| default.to_string())
    };
    let unicycle = flag("--unicycle").is_some();
    let seconds: f64 = value("--seconds", "20")
        .parse()
        .map_err(|_| Error::usage("--seconds: a number"))?;
    let lookahead: f64 = value("--lookahead", "0.2")
        .parse()
        .map_err(|_| Error::usage("--lookahead: a number"))?;
    let formation = load::formation(&value("--config", "config/paper_case.yaml"))?;
    let sc = load::scenario(&formation, "sim1")?;
    let n = formation.agents();
    let cl = CommandLine::parse(Vec::<String>::new())?;
    let settings = Settings::resolve(&[], &cl, &["/robot_sim".to_string()])?;
    let ctx = create_context(&DdsEnv::from_env()?)?;
    let mut rn = RosNode::new(&ctx, "/", "robot_sim", &cl.ros, &settings, &[])?;
    let (tx, mut rx) = mpsc::unbounded_channel();
    let steering = if flag("--no-steering").is_none() {
        Some(rn.publisher::<SteeringCommand>(topics::STEERING, qos::data(true, false))?)
    } else {
        None
    };
    let mut pubs = Vec::new();
    for i in 1..=n {
        pubs.push(rn.publisher::<PoseStamped>(&topics::pose(i), qos::VIEWER)?);
        let sub = rn.subscription::<Twist>(&topics::cmd_vel(i), qos::ROBOT_COMMAND)?;
        node::forward(sub, tx.clone(), move |r| (i - 1, r));
    }
    let headings = [0.0, 2.0, -2.5, 1.0];
    let mut p: Vec<Vector3<f64>> = sc.initial_positions.clone();
    let mut theta: Vec<f64> = (0..n).map(|i| headings[i % 4]).collect();
    let mut vel = vec![Vector3::<f64>::zeros(); n];
    let mut cmd = vec![Twist::default(); n];
    let t0 = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(H));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut k: u64 = 0;
    let mut received = 0u64;
    let steps = (seconds / H).round() as u64;
    while k < steps {
        tokio::select! {
            Some((i, r)) = rx.recv() => {
                if let Ok(t) = r {
                    if t.is_finite() {
                        cmd[i] = t;
                        received += 1;
                    }
                }
            }
            _ = tick.tick() => {
                let t = k as f64 * H;
                if k.is_multiple_of(10) {
                    if let Some(sp) = &steering {
                        let _ = sp.publish(convert::steering_msg(Time::from_secs_f64(t), &Default::default()));
                    }
                    for i in 0..n {
                        let q = robot::yaw_quaternion(theta[i]);
                        let m = PoseStamped {
                            header: Header::new(Time::from_secs_f64(t + 1000.0 * i as f64), "world"),
                            pose: Pose {
                                position: Point::new(p[i].x, p[i].y, 0.0),
                                orientation: Quaternion::new(q.x, q.y, q.z, q.w),
                            },
                        };
                        let _ = pubs[i].publish(m);
                    }
                }
                let a = 1.0 - (-H / LAG).exp();
                for i in 0..n {
                    if unicycle {
                        let target = Vector3::new(cmd[i].linear.x, cmd[i].angular.z, 0.0);
                        let dv = (target - vel[i]) * a;
                        vel[i] += dv;
                        let th = theta[i] + 0.5 * vel[i].y * H;
                        p[i] += Vector3::new(vel[i].x * th.cos(), vel[i].x * th.sin(), 0.0) * H;
                        theta[i] += vel[i].y * H;
                    } else {
                        let target =
                            robot::world_from_body(theta[i], &convert::vec3(&cmd[i].linear));
                        let dv = (target - vel[i]) * a;
                        vel[i] += dv;
                        p[i] += vel[i] * H;
                    }
                }
                k += 1;
            }
        }
    }
    let l = if unicycle { lookahead } else { 0.0 };
    let points: Vec<Vector3<f64>> = (0..n)
        .map(|i| robot::lookahead_point(&p[i], theta[i], l))
        .collect();
    let e = formation_errors(&formation, &points, &Default::default())
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max);
    println!(
        "robot_sim: {} robots, {} s simulated in {:.1} s of wall time, {received} commands received; formation error at the {} {e:.3e} m",
        if unicycle { "unicycle" } else { "holonomic" },
        seconds,
        t0.elapsed().as_secs_f64(),
        if unicycle { "look-ahead points" } else { "positions" }
    );
    if e < 0.05 {
        Ok(())
    } else {
        Err(Error::runtime(format!("formation error {e} m >= 5 cm")))
    }
}

fn main() {
    formation_ros::main_with("robot_sim", run)
}
