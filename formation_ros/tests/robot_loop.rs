//! The robot loop closed in simulated time, no DDS: N `RobotAgentMachine`s (the paper's case,
//! `config/paper_case.yaml` with the gains (43) of `config/gains_paper.yaml`) drive simulated
//! velocity-tracking robots with a first-order lag of 0.1 s (`v' = (v_cmd - v) / 0.1`):
//!
//! * holonomic: world velocity from the body-frame Twist through the robot's yaw (each robot
//!   has its own constant heading, so body and world frames differ);
//! * unicycle: `x' = v cos theta`, `y' = v sin theta`, `theta' = omega`, the lag on v and
//!   omega; the formation shape applies to the look-ahead points.
//!
//! Each robot publishes its pose at 100 Hz with its own phase and an arbitrary clock offset on
//! its stamps (-500 s .. +3e5 s: the machines accept any stamp); a pose reaches the agents 2 ms
//! after it is taken. The pilot (the scenario's, `Hold` for sim1) broadcasts at the sample
//! time; each agent's timer runs at the config's sample time (0.01 s) from t = 0. Start: the
//! `sim1` scenario's initial positions (the robots' positions; the unicycles with four
//! different headings), at rest.
//!
//! The figure is `formation_core::sim::formation_errors` at the controlled points (positions,
//! or look-ahead points for unicycles): `max_ij |(c_i - c_j) - R(q^F)(delta-bar_i -
//! delta-bar_j)|` over the graph's edges. Measured figures are printed (`--nocapture`).

use formation_core::agent::Agent;
use formation_core::pilot::Pilot;
use formation_core::robot::{self, Limits};
use formation_core::sim::formation_errors;
use formation_core::{Formation, Gains};
use formation_msgs::{Header, Point, Pose, PoseStamped, Quaternion, Time, Twist};
use formation_ros::convert;
use formation_ros::machine::robot::{
    Output, RobotAgentMachine, RobotCommand, RobotInput, RobotRules, Sensing,
};
use formation_ros::machine::Action;
use formation_ros::reason::Reason;
use nalgebra::Vector3;

/// Integration step of the robots, s (time is kept as an integer count of these).
const H: f64 = 1e-3;
/// Velocity lag of the robots, s.
const LAG: f64 = 0.1;
/// Pose rate: one every this many steps (100 Hz).
const POSE_EVERY: u64 = 10;
/// Pose latency, steps (2 ms).
const LATENCY: u64 = 2;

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
    /// Holonomic: world velocity; unicycle: (v, omega, 0).
    vel: Vector3<f64>,
    cmd: Twist,
}

impl Robot {
    fn step(&mut self, unicycle: bool, lag: f64) {
        let a = 1.0 - (-H / lag).exp();
        if unicycle {
            let target = Vector3::new(self.cmd.linear.x, self.cmd.angular.z, 0.0);
            self.vel += (target - self.vel) * a;
            let (v, w) = (self.vel.x, self.vel.y);
            // midpoint heading over the step
            let th = self.theta + 0.5 * w * H;
            self.p += Vector3::new(v * th.cos(), v * th.sin(), 0.0) * H;
            self.theta += w * H;
        } else {
            let body = convert::vec3(&self.cmd.linear);
            let target = robot::world_from_body(self.theta, &body);
            let before = self.vel;
            self.vel += (target - self.vel) * a;
            self.p += (before + self.vel) * 0.5 * H;
        }
    }

    fn pose(&self, stamp: f64) -> PoseStamped {
        let q = robot::yaw_quaternion(self.theta);
        PoseStamped {
            header: Header::new(Time::from_secs_f64(stamp), "world"),
            pose: Pose {
                position: Point::new(self.p.x, self.p.y, 0.0),
                orientation: Quaternion::new(q.x, q.y, q.z, q.w),
            },
        }
    }
}

struct Figures {
    /// Formation error at the controlled points at 20 s, m.
    final_error: f64,
    /// First time after which the error stays under 5 cm, s.
    settle_5cm: Option<f64>,
    /// Formation error at 5, 10, 15 s, m.
    at: Vec<(f64, f64)>,
    /// Largest commanded speed (|linear|), m/s, and yaw rate, rad/s.
    peak_speed: f64,
    peak_yaw_rate: f64,
    /// Saturation counts summed over the agents (accel, speed, yaw rate).
    saturated: [u64; 3],
    /// Speed of the mean of the controlled points over the last second (the steering point's
    /// drift; gamma is uniform in the paper's case), m/s.
    drift: f64,
    /// Ticks summed over the agents, and faults counted.
    ticks: u64,
    own_pose_stale: u64,
    overruns: u64,
    steering_timeouts: u64,
    sensor_timeouts: u64,
}

fn run(output: Output, limits: Limits, lookahead: f64, lag: f64, duration: f64) -> Figures {
    let (f, g) = load();
    let sc = f.scenario("sim1").unwrap().clone();
    let dt = f.sample_time;
    let n = f.agents();
    let unicycle = output == Output::Unicycle;
    let rules = RobotRules {
        sensing: Sensing::Poses,
        output,
        sample_time: dt,
        sensor_timeout: 5.0 * dt,
        steering_timeout: 5.0 * dt,
        world_frame: "world".to_string(),
        limits,
        lookahead,
    };
    let mut machines: Vec<RobotAgentMachine> = (0..n)
        .map(|i| {
            let a = Agent::from_formation(&f, i, g.continuous().unwrap(), dt).unwrap();
            RobotAgentMachine::new(a, i + 1, rules.clone()).unwrap()
        })
        .collect();
    let headings = [0.0, 2.0, -2.5, 1.0];
    let offsets = [1234.5678, -500.25, 0.0, 3.0e5];
    let mut robots: Vec<Robot> = (0..n)
        .map(|i| Robot {
            p: sc.initial_positions[i],
            theta: headings[i % 4],
            vel: Vector3::zeros(),
            cmd: Twist::default(),
        })
        .collect();
    let mut pilot = Pilot::new(&sc.pilot, f.dof, dt).unwrap();
    let pilot_every = (dt / H).round() as u64;
    // poses in flight: (delivery step, agent, sample)
    let mut in_flight: Vec<(u64, usize, PoseStamped)> = Vec::new();
    let mut steering = formation_core::pilot::SteeringCommand::default();
    let steps = (duration / H).round() as u64;
    let l = if unicycle { lookahead } else { 0.0 };
    let points = |robots: &[Robot]| -> Vec<Vector3<f64>> {
        robots
            .iter()
            .map(|r| robot::lookahead_point(&r.p, r.theta, l))
            .collect()
    };
    let error = |robots: &[Robot], s: &formation_core::pilot::SteeringCommand| {
        formation_errors(&f, &points(robots), s)
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max)
    };
    let mean = |robots: &[Robot]| points(robots).iter().sum::<Vector3<f64>>() / n as f64;
    let mut mean_1s_before = Vector3::zeros();
    let mut settle = None;
    let mut at = Vec::new();
    let (mut peak_speed, mut peak_yaw_rate) = (0.0f64, 0.0f64);
    for k in 0..=steps {
        let t = k as f64 * H;
        // 1. poses taken now (each robot with its own phase), delivered LATENCY later
        for (i, r) in robots.iter().enumerate() {
            if (k + i as u64 * 3).is_multiple_of(POSE_EVERY) {
                in_flight.push((k + LATENCY, i, r.pose(t + offsets[i % 4])));
            }
        }
        let (now_due, later): (Vec<_>, Vec<_>) = in_flight.into_iter().partition(|x| x.0 <= k);
        in_flight = later;
        for (_, j, sample) in now_due {
            for m in machines.iter_mut() {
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
        }
        // 2. the pilot at the sample time
        if k.is_multiple_of(pilot_every) {
            steering = pilot.step(t, None);
            let msg = convert::steering_msg(Time::from_secs_f64(t), &steering);
            for m in machines.iter_mut() {
                m.on_input(t, RobotInput::Steering(Ok(msg.clone())));
            }
        }
        // 3. the agents' timers
        for (i, m) in machines.iter_mut().enumerate() {
            // woken at every step: the machine ticks when one is due
            for a in m.on_tick(t) {
                if let Action::Publish(RobotCommand::Twist(tw)) = a {
                    peak_speed = peak_speed.max(tw.linear.x.hypot(tw.linear.y));
                    peak_yaw_rate = peak_yaw_rate.max(tw.angular.z.abs());
                    robots[i].cmd = tw;
                }
            }
        }
        let e = error(&robots, &steering);
        if e >= 0.05 {
            settle = None;
        } else if settle.is_none() {
            settle = Some(t);
        }
        if k + 1000 == steps {
            mean_1s_before = mean(&robots);
        }
        if k > 0 && k.is_multiple_of(5000) {
            at.push((t, e));
        }
        // 4. the robots move
        if k < steps {
            for r in robots.iter_mut() {
                r.step(unicycle, lag);
            }
        }
    }
    let sum = |r: Reason| machines.iter().map(|m| m.counters().get(r)).sum::<u64>();
    Figures {
        final_error: error(&robots, &steering),
        drift: (mean(&robots) - mean_1s_before).norm(),
        settle_5cm: settle,
        at,
        peak_speed,
        peak_yaw_rate,
        saturated: [
            sum(Reason::SaturatedAccel),
            sum(Reason::SaturatedSpeed),
            sum(Reason::SaturatedYawRate),
        ],
        ticks: machines.iter().map(|m| m.ticks()).sum(),
        own_pose_stale: sum(Reason::OwnPoseStale),
        overruns: sum(Reason::Overrun),
        steering_timeouts: sum(Reason::SteeringTimeout),
        sensor_timeouts: sum(Reason::SensorTimeout),
    }
}

fn report(name: &str, fig: &Figures) {
    println!(
        "{name}: formation error at 20 s {:.3e} m; under 5 cm from {:?} s; at (t, m) {:?}; peak |v_cmd| {:.2} m/s, peak |omega_cmd| {:.2} rad/s; saturated ticks (accel, speed, yaw rate) {:?}; steering point drift {:.1e} m/s; ticks {}, own pose stale {}, steering timeouts {}, sensor timeouts {}",
        fig.final_error,
        fig.settle_5cm,
        fig.at
            .iter()
            .map(|(t, e)| format!("({t:.0}, {e:.2e})"))
            .collect::<Vec<_>>(),
        fig.peak_speed,
        fig.peak_yaw_rate,
        fig.saturated,
        fig.drift,
        fig.ticks,
        fig.own_pose_stale,
        fig.steering_timeouts,
        fig.sensor_timeouts,
    );
}

/// Limits no command of sim1 reaches: the linear loop.
fn wide() -> Limits {
    Limits::new(100.0, 1000.0, 100.0).unwrap()
}

#[test]
fn holonomic_robots_with_a_lag_reach_the_formation() {
    let fig = run(Output::Velocity, wide(), 0.2, LAG, 20.0);
    report("holonomic, wide limits", &fig);
    assert!(fig.final_error < 0.05, "{}", fig.final_error);
    // 4 agents x (2000 + 1) ticks at 0.01 s over 20 s
    assert_eq!(fig.ticks, 4 * 2001);
    assert_eq!(
        fig.steering_timeouts + fig.sensor_timeouts + fig.overruns,
        0
    );
}

#[test]
fn unicycle_robots_with_a_lag_reach_the_formation_of_their_lookahead_points() {
    let fig = run(Output::Unicycle, wide(), 0.2, LAG, 20.0);
    report("unicycle l = 0.2 m, wide limits", &fig);
    assert!(fig.final_error < 0.05, "{}", fig.final_error);
    assert_eq!(fig.ticks, 4 * 2001);
    assert_eq!(
        fig.steering_timeouts + fig.sensor_timeouts + fig.overruns,
        0
    );
}

/// Limits of a small robot (1 m/s, 2 m/s^2, 3 rad/s; agent_node's defaults): the start of sim1
/// saturates (the paper's gains ask for 12 m/s), and the loop still reaches the formation.
#[test]
fn with_robot_limits_both_reach_the_formation_and_saturation_is_counted() {
    let lim = Limits::new(1.0, 2.0, 3.0).unwrap();
    let h = run(Output::Velocity, lim, 0.2, LAG, 20.0);
    report("holonomic, limits 1 m/s 2 m/s^2", &h);
    let u = run(Output::Unicycle, lim, 0.2, LAG, 20.0);
    report("unicycle l = 0.2 m, limits 1 m/s 2 m/s^2 3 rad/s", &u);
    for fig in [&h, &u] {
        assert!(fig.final_error < 0.05, "{}", fig.final_error);
        assert!(
            fig.saturated[0] > 0 && fig.saturated[1] > 0,
            "{:?}",
            fig.saturated
        );
        assert!(fig.peak_speed <= 1.0 + 1e-12, "{}", fig.peak_speed);
    }
    assert_eq!(h.saturated[2], 0, "holonomic: no yaw rate");
    assert!(u.saturated[2] > 0 && u.peak_yaw_rate <= 3.0 + 1e-12);
}

/// Without the lag the velocity interface reproduces the designed loop: what slows the
/// convergence above is the robots' 0.1 s lag, not the setpoint integration.
#[test]
fn without_the_lag_the_velocity_interface_is_the_designed_loop() {
    let fig = run(Output::Velocity, wide(), 0.2, 1e-4, 20.0);
    report("holonomic, lag 0.1 ms, wide limits", &fig);
    assert!(fig.final_error < 1e-4, "{}", fig.final_error);
    assert!(
        fig.settle_5cm.is_some_and(|t| t < 8.0),
        "{:?}",
        fig.settle_5cm
    );
}

/// The figures of the report: lags, limits, look-ahead distances (`--ignored --nocapture`).
#[test]
#[ignore]
fn figures_sweep() {
    for lag in [0.02, 0.05, 0.1] {
        report(
            &format!("holonomic lag {lag}"),
            &run(Output::Velocity, wide(), 0.2, lag, 20.0),
        );
    }
    for (sp, ac, yr) in [(1.0, 2.0, 3.0), (2.0, 5.0, 6.0), (0.5, 1.0, 2.0)] {
        let lim = Limits::new(sp, ac, yr).unwrap();
        report(
            &format!("holonomic {sp} {ac} {yr}"),
            &run(Output::Velocity, lim, 0.2, LAG, 40.0),
        );
        report(
            &format!("unicycle {sp} {ac} {yr}"),
            &run(Output::Unicycle, lim, 0.2, LAG, 40.0),
        );
    }
    for l in [0.1, 0.3, 0.5] {
        report(
            &format!("unicycle wide l {l}"),
            &run(Output::Unicycle, wide(), l, LAG, 20.0),
        );
    }
}
