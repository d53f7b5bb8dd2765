//! The pilot on the robots' poses (`TimedPilotMachine`, pilot_node `--steering-point poses`)
//! closed in simulated time with the agents' `RobotAgentMachine`s and simulated velocity
//! robots (first-order lag 0.1 s, the model of tests/foreign_robot/robot_sim.py and of
//! tests/robot_loop.rs), no DDS: the deterministic counterpart of tests/foreign_robot/run.sh's
//! `rotate` and `offset` runs, with the same start, limits (agent_node's defaults) and
//! tolerances, so a figure of the real-time run can be compared with the loop's own.
//!
//! Poses at 100 Hz (each robot with its own phase), delivered 2 ms after they are taken, to the
//! agents and to the pilot; the pilot's timer on a wall clock whose epoch is far from 0.

use formation_core::agent::Agent;
use formation_core::pilot::{Pilot, SteeringCommand as CoreSteering};
use formation_core::robot::{self, Limits};
use formation_core::sim::formation_errors;
use formation_core::{Formation, Gains};
use formation_msgs::{Header, Point, Pose, PoseStamped, Quaternion, SteeringCommand, Time, Twist};
use formation_ros::convert::{self, StepClock};
use formation_ros::machine::pilot_timer::{
    Measured, TimedPilotInput, TimedPilotMachine, TimedPilotRules,
};
use formation_ros::machine::robot::{
    Output, RobotAgentMachine, RobotCommand, RobotInput, RobotRules, Sensing,
};
use formation_ros::machine::Action;
use formation_ros::reason::Reason;
use nalgebra::Vector3;

/// Integration step of the robots, s.
const H: f64 = 1e-3;
/// Velocity lag of the robots, s.
const LAG: f64 = 0.1;
/// Poses at 100 Hz.
const POSE_EVERY: u64 = 10;
/// Pose latency, steps (2 ms).
const LATENCY: u64 = 2;
/// Wall clock at t = 0, ns (on the 10 ms grid).
const WALL0: i64 = 1_800_000_000_000_000_000;
/// Look-ahead of the unicycles, m (agent_node's default, given to the pilot too).
const LOOKAHEAD: f64 = 0.2;

fn load() -> (Formation, Gains) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
    let g = std::fs::read_to_string(format!("{dir}/../config/gains_paper.yaml")).unwrap();
    (
        Formation::from_yaml_str(&f, "paper_case.yaml").unwrap(),
        Gains::from_yaml_str(&g, "gains_paper.yaml").unwrap(),
    )
}

#[derive(Debug, Clone, Copy)]
struct Robot {
    p: Vector3<f64>,
    theta: f64,
    /// Holonomic: body velocity (vx, vy, omega); unicycle: (v, omega, 0).
    vel: Vector3<f64>,
    cmd: Twist,
}

impl Robot {
    fn step(&mut self, unicycle: bool) {
        let a = 1.0 - (-H / LAG).exp();
        if unicycle {
            let target = Vector3::new(self.cmd.linear.x, self.cmd.angular.z, 0.0);
            self.vel += (target - self.vel) * a;
            let (v, w) = (self.vel.x, self.vel.y);
            let th = self.theta + 0.5 * w * H;
            self.p += Vector3::new(v * th.cos(), v * th.sin(), 0.0) * H;
            self.theta += w * H;
        } else {
            let target = Vector3::new(self.cmd.linear.x, self.cmd.linear.y, self.cmd.angular.z);
            let before = self.vel;
            self.vel += (target - self.vel) * a;
            let mid = (before + self.vel) * 0.5;
            let th = self.theta + 0.5 * mid.z * H;
            self.p += robot::world_from_body(th, &Vector3::new(mid.x, mid.y, 0.0)) * H;
            self.theta += mid.z * H;
        }
    }

    fn pose(&self, t: f64) -> PoseStamped {
        let q = robot::yaw_quaternion(self.theta);
        PoseStamped {
            header: Header::new(
                Time::from_nanos(WALL0 + (t * 1e9).round() as i64).unwrap(),
                "world",
            ),
            pose: Pose {
                position: Point::new(self.p.x, self.p.y, 0.0),
                orientation: Quaternion::new(q.x, q.y, q.z, q.w),
            },
        }
    }
}

struct Figures {
    /// Peak formation error and when, m, s.
    peak: (f64, f64),
    /// Formation error at the end, m.
    end_error: f64,
    /// The steering point of the controlled points at the end, m.
    end_point: Vector3<f64>,
    /// The yaw of q^F at the end, rad.
    end_yaw: f64,
    /// Ticks of the pilot without a steering point after its start, and overruns.
    missed: u64,
    overruns: u64,
    started: bool,
}

fn run(
    output: Output,
    robot_scenario: &str,
    offset: Vector3<f64>,
    pilot_scenario: &str,
    duration: f64,
) -> Figures {
    let (f, g) = load();
    let dt = f.sample_time;
    let n = f.agents();
    let unicycle = output == Output::Unicycle;
    let l = if unicycle { LOOKAHEAD } else { 0.0 };
    let limits = Limits::new(1.0, 2.0, 3.0).unwrap(); // agent_node's defaults
    let rules = RobotRules {
        sensing: Sensing::Poses,
        output,
        sample_time: dt,
        sensor_timeout: 5.0 * dt,
        steering_timeout: 5.0 * dt,
        world_frame: "world".to_string(),
        limits,
        lookahead: LOOKAHEAD,
    };
    let mut agents: Vec<RobotAgentMachine> = (0..n)
        .map(|i| {
            let a = Agent::from_formation(&f, i, g.continuous().unwrap(), dt).unwrap();
            RobotAgentMachine::new(a, i + 1, rules.clone()).unwrap()
        })
        .collect();
    let start = f
        .scenario(robot_scenario)
        .unwrap()
        .initial_positions
        .clone();
    let mut robots: Vec<Robot> = start
        .iter()
        .map(|p| Robot {
            p: p + offset,
            theta: 0.0,
            vel: Vector3::zeros(),
            cmd: Twist::default(),
        })
        .collect();
    let source = f.scenario(pilot_scenario).unwrap().pilot.clone();
    let pilot = Pilot::new(&source, f.dof, dt).unwrap();
    let prules = TimedPilotRules {
        gamma: f.graph.gamma().unwrap().iter().copied().collect(),
        world_frame: "world".into(),
        sensor_timeout: 5.0 * dt,
        lookahead: l,
    };
    let mut pilot = TimedPilotMachine::new(
        pilot,
        StepClock::new(dt),
        Measured::Poses,
        prules,
        WALL0,
        0.0,
    );
    let mut in_flight: Vec<(u64, usize, PoseStamped)> = Vec::new();
    let mut steering = CoreSteering::default();
    let points = |robots: &[Robot]| -> Vec<Vector3<f64>> {
        robots
            .iter()
            .map(|r| robot::lookahead_point(&r.p, r.theta, l))
            .collect()
    };
    let error = |robots: &[Robot], s: &CoreSteering| {
        formation_errors(&f, &points(robots), s)
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max)
    };
    let mut peak = (0.0f64, 0.0);
    let steps = (duration / H).round() as u64;
    for k in 0..=steps {
        let t = k as f64 * H;
        for (i, r) in robots.iter().enumerate() {
            if (k + i as u64 * 3).is_multiple_of(POSE_EVERY) {
                in_flight.push((k + LATENCY, i, r.pose(t)));
            }
        }
        let (due, later): (Vec<_>, Vec<_>) = in_flight.into_iter().partition(|x| x.0 <= k);
        in_flight = later;
        for (_, j, sample) in due {
            for m in agents.iter_mut() {
                if m.inputs().contains(&j) {
                    m.on_input(
                        t,
                        RobotInput::Pose {
                            agent: j,
                            sample: Ok(sample.clone()),
                        },
                    );
                }
            }
            pilot.on_input(t, TimedPilotInput::Pose(j + 1, Box::new(Ok(sample))));
        }
        for a in pilot.on_tick(t) {
            if let Action::Publish(msg) = a {
                let msg: SteeringCommand = msg;
                steering = convert::steering(&msg).unwrap();
                for m in agents.iter_mut() {
                    m.on_input(t, RobotInput::Steering(Ok(msg.clone())));
                }
            }
        }
        for (i, m) in agents.iter_mut().enumerate() {
            for a in m.on_tick(t) {
                if let Action::Publish(RobotCommand::Twist(tw)) = a {
                    robots[i].cmd = tw;
                }
            }
        }
        let e = error(&robots, &steering);
        if e > peak.0 {
            peak = (e, t);
        }
        if k < steps {
            for r in robots.iter_mut() {
                r.step(unicycle);
            }
        }
    }
    let gamma = f.graph.gamma().unwrap();
    let end_point = points(&robots)
        .iter()
        .zip(gamma.iter())
        .map(|(p, g)| p * *g)
        .sum();
    Figures {
        peak,
        end_error: error(&robots, &steering),
        end_point,
        end_yaw: robot::yaw_of(&steering.q).unwrap(),
        missed: pilot.missed(),
        overruns: pilot.counters().get(Reason::Overrun),
        started: pilot.started().is_some(),
    }
}

fn check_rotate(output: Output, name: &str) {
    let fig = run(output, "rotate", Vector3::zeros(), "rotate", 10.0);
    println!(
        "rotate, {name}: peak formation error {:.1} mm at {:.2} s, {:.1} mm at 10 s, q^F yaw {:.4} rad; pilot missed {} overruns {}",
        fig.peak.0 * 1e3,
        fig.peak.1,
        fig.end_error * 1e3,
        fig.end_yaw,
        fig.missed,
        fig.overruns
    );
    assert!(fig.started);
    assert_eq!((fig.missed, fig.overruns), (0, 0));
    assert!((fig.end_yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    // tests/foreign_robot/run.sh's ROTATE_TOL and ROTATE_END_TOL
    assert!(fig.peak.0 < 0.15, "{}", fig.peak.0);
    assert!(fig.end_error < 0.05, "{}", fig.end_error);
}

fn check_offset(output: Output, name: &str) {
    let fig = run(output, "sim2", Vector3::new(0.4, -0.3, 0.0), "sim2", 30.0);
    println!(
        "offset (0.4, -0.3), {name}: |p^s| {:.1} mm at 30 s, formation error {:.2} mm; pilot missed {}",
        fig.end_point.norm() * 1e3,
        fig.end_error * 1e3,
        fig.missed
    );
    assert!(fig.started);
    assert_eq!(fig.missed, 0);
    // tests/foreign_robot/run.sh's OFFSET_TOL
    assert!(fig.end_point.norm() < 0.03, "{}", fig.end_point);
    assert!(fig.end_error < 0.05, "{}", fig.end_error);
}

#[test]
fn holonomic_formation_turns_with_the_timed_pilot() {
    check_rotate(Output::Velocity, "holonomic");
}

#[test]
fn unicycle_formation_turns_with_the_timed_pilot() {
    check_rotate(Output::Unicycle, "unicycle");
}

#[test]
fn holonomic_formation_is_steered_back_from_an_offset() {
    check_offset(Output::Velocity, "holonomic");
}

#[test]
fn unicycle_formation_is_steered_back_from_an_offset() {
    check_offset(Output::Unicycle, "unicycle");
}
