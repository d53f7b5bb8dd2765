//! `pilot_node`: the formation's only broadcaster (ARCHITECTURE.md). It integrates the virtual
//! structure (3)-(6) and publishes `/formation/steering` (formation_msgs/msg/SteeringCommand)
//! once per step, answering each `/formation/steering_point` (nav_msgs/msg/Odometry) stamped
//! t_k with the command stamped t_k. The source of (f^F, tau^F) is the scenario's script, the
//! steering controller of Simulation 2 closing the loop on the steering point, or an operator
//! on `/formation/pilot/cmd` (geometry_msgs/msg/Accel). All of it is
//! `formation_core::pilot::Pilot`; this binary moves numbers between topics and it.
//!
//! Lockstep (default): steps are answered in order, each exactly once. Real time
//! (`--realtime`): each newer steering point is answered; steps skipped by a lost sample are
//! stepped without a steering point (the pilot holds the last one and counts the miss), so the
//! virtual structure keeps the plant's time.
//!
//! Robots (`--steering-point poses | odometry`): no plant_sim; the pilot measures the
//! steering point itself, `p^s = sum gamma_i p_i` from every agent's `agent_<i>/pose`
//! (`geometry_msgs/msg/PoseStamped`) or `agent_<i>/odom` (`nav_msgs/msg/Odometry`), and runs
//! on its own timer at the sample time on the wall clock (always real time). The rules are
//! `formation_ros::machine::pilot_timer`.

use std::time::{Duration, Instant};

use formation_core::config;
use formation_core::pilot::Pilot;
use formation_msgs::{Accel, DiagnosticArray, Odometry, PoseStamped, SteeringCommand};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::StepClock;
use formation_ros::diagnostics;
use formation_ros::machine::pilot::{PilotInput, PilotMachine};
use formation_ros::machine::pilot_timer::{
    Measured, TimedPilotInput, TimedPilotMachine, TimedPilotRules,
};
use formation_ros::machine::{Action, Health};
use formation_ros::node::{self, RosNode};
use formation_ros::reason::Reason;
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{self, Settings};
use formation_ros::{load, qos, topics, Error, Result};
use tokio::sync::mpsc;

const PROGRAM: &str = "pilot_node";
const ABOUT: &str =
    "pilot_node: integrates the virtual structure and broadcasts /formation/steering.";

formation_ros::setting_enum! {
    /// Where (f^F, tau^F) come from.
    enum Source {
        /// The scenario's pilot (script or steering controller).
        Scenario => "scenario",
        /// An operator on /formation/pilot/cmd.
        Operator => "operator",
        /// Hold: f^F = tau^F = 0.
        Hold => "hold",
    }
}

formation_ros::setting_enum! {
    /// Where the steering point comes from.
    enum SteeringPointSource {
        /// plant_sim's `formation/steering_point` (answered sample by sample).
        Plant => "plant",
        /// Every agent's `agent_<i>/pose` (PoseStamped); the pilot runs on its own timer.
        Poses => "poses",
        /// Every agent's `agent_<i>/odom` (Odometry); the pilot runs on its own timer.
        Odometry => "odometry",
    }
}

formation_ros::typed_settings! {
    /// pilot_node's settings (each a flag and a read-only ROS 2 parameter).
    struct PilotSettings {
        /// formation file
        config: String = "config/paper_case.yaml",
        /// scenario of the formation file whose pilot to run
        scenario: String = "sim2",
        /// `scenario` (the scenario's pilot), `operator` (/formation/pilot/cmd) or `hold`
        source: Source = "scenario",
        /// real-time mode (default: lockstep; `poses` and `odometry` are always real time)
        realtime: bool = "false",
        /// `plant` (formation/steering_point), or measured on the robots: `poses`
        /// (agent_<i>/pose) or `odometry` (agent_<i>/odom), on the pilot's own wall-clock timer
        steering_point: SteeringPointSource = "plant",
        /// poses/odometry: the frame every sample must be in
        world_frame: String = "world",
        /// poses/odometry: an agent whose newest sample arrived longer ago (s) is silent and
        /// the steering point is held; 0: 5 sample periods
        sensor_timeout: f64 = "0",
        /// poses/odometry: steer the points this far (m) ahead of each pose along its heading;
        /// give agent_node's --lookahead with --output unicycle (those points are in the shape)
        lookahead: f64 = "0",
        /// lockstep: steering points quiet this long (s) before joining at the newest one
        join_quiet: f64 = "0.02",
        /// publish /diagnostics once per second of wall time
        diagnostics: bool = "true",
        /// run the node's threads under SCHED_FIFO at this priority (1-99; 0 = the default scheduler), for real time on a loaded machine; needs CAP_SYS_NICE or an rtprio limit
        rt_priority: i64 = "0",
        /// test: at this step publish a NaN steering command before the valid one
        inject_nan_at: i64 = "-1",
        /// offer the rcl_interfaces parameter services (ros2 param ...)
        parameter_services: bool = "true",
    }
}

enum Ev {
    SteeringPoint(Box<std::result::Result<Odometry, String>>),
    Operator(std::result::Result<Accel, String>),
    Robot(TimedPilotInput),
}

/// One of the two loops: answering plant_sim's steering points, or the timer.
enum Machine {
    Plant(PilotMachine),
    Timed(TimedPilotMachine),
}

impl Machine {
    fn on_event(&mut self, now: f64, ev: Ev) -> Vec<Action<SteeringCommand>> {
        match (self, ev) {
            (Machine::Plant(m), Ev::SteeringPoint(r)) => {
                m.on_input(now, PilotInput::SteeringPoint(r))
            }
            (Machine::Plant(m), Ev::Operator(r)) => m.on_input(now, PilotInput::Operator(r)),
            (Machine::Timed(m), Ev::Operator(r)) => m.on_input(now, TimedPilotInput::Operator(r)),
            (Machine::Timed(m), Ev::Robot(i)) => m.on_input(now, i),
            _ => Vec::new(), // no such subscription in this mode
        }
    }

    fn on_tick(&mut self, now: f64) -> Vec<Action<SteeringCommand>> {
        match self {
            Machine::Plant(m) => m.on_tick(now),
            Machine::Timed(m) => m.on_tick(now),
        }
    }

    fn poll_timeout(&self) -> Option<f64> {
        match self {
            Machine::Plant(m) => m.poll_timeout(),
            Machine::Timed(m) => m.poll_timeout(),
        }
    }

    fn counters(&self) -> &formation_ros::counters::Counters {
        match self {
            Machine::Plant(m) => m.counters(),
            Machine::Timed(m) => m.counters(),
        }
    }

    fn count(&mut self, reason: Reason) {
        match self {
            Machine::Plant(m) => m.count(reason),
            Machine::Timed(m) => m.count(reason),
        }
    }

    fn health(&self, now: f64) -> Health {
        match self {
            Machine::Plant(m) => m.health(),
            Machine::Timed(m) => m.health(now),
        }
    }

    fn stats(&self) -> serde_json::Value {
        match self {
            Machine::Plant(m) => serde_json::json!({
                "steps": m.answered(),
                "missed_steering_points": m.missed(),
                "counters": m.counters().to_json(),
            }),
            Machine::Timed(m) => serde_json::json!({
                "steps": m.steps(),
                "missed_steering_points": m.missed(),
                "started_at_step": m.started(),
                "counters": m.counters().to_json(),
            }),
        }
    }
}

/// Wall-clock time now, ns since the epoch.
fn wall_ns() -> Result<i64> {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_err(|e| Error::config(format!("the wall clock is before 1970: {e}")))?;
    i64::try_from(d.as_nanos())
        .map_err(|_| Error::config("the wall clock is past 2262".to_string()))
}

async fn run() -> Result<()> {
    let cl = CommandLine::from_env()?;
    if settings::wants_help(&cl) {
        println!("{}", settings::help(PROGRAM, ABOUT, PilotSettings::SPECS));
        return Ok(());
    }
    let (ns, name) = node::identity(&cl.ros, "pilot");
    let resolved = Settings::resolve(PilotSettings::SPECS, &cl, &[node::fqn(&ns, &name)])?;
    let s = PilotSettings::from_settings(&resolved)?;
    // before the DDS participant and every other thread: they inherit the policy
    formation_ros::sched::apply_setting(&resolved)?;
    let formation = load::formation(&s.config)?;
    let scenario = load::scenario(&formation, &s.scenario)?;
    let source = match s.source {
        Source::Scenario => scenario.pilot.clone(),
        Source::Operator => config::Pilot::Operator,
        Source::Hold => config::Pilot::Hold,
    };
    if !(s.join_quiet.is_finite() && s.join_quiet >= 0.0) {
        return Err(Error::usage(format!(
            "join_quiet must be >= 0 s, got {}",
            s.join_quiet
        )));
    }
    let dt = formation.sample_time;
    let clock = StepClock::new(dt);
    let pilot = Pilot::new(&source, formation.dof, dt)?;
    let measured = match s.steering_point {
        SteeringPointSource::Plant => None,
        SteeringPointSource::Poses => Some(Measured::Poses),
        SteeringPointSource::Odometry => Some(Measured::Odometry),
    };
    let realtime = s.realtime || measured.is_some();
    let t0 = Instant::now();
    let t0_tokio = tokio::time::Instant::now();
    let now = move || t0.elapsed().as_secs_f64();
    let mut machine = match measured {
        None => Machine::Plant(PilotMachine::new(
            pilot,
            clock,
            realtime,
            s.join_quiet,
            u64::try_from(s.inject_nan_at).ok(),
        )),
        Some(m) => {
            if s.inject_nan_at >= 0 {
                return Err(Error::usage(
                    "inject_nan_at is a hook of --steering-point plant only".to_string(),
                ));
            }
            if !(s.lookahead.is_finite() && s.lookahead >= 0.0) {
                return Err(Error::usage(format!(
                    "lookahead must be >= 0 m, got {}",
                    s.lookahead
                )));
            }
            if s.world_frame.is_empty() {
                return Err(Error::usage("world_frame must not be empty".to_string()));
            }
            let rules = TimedPilotRules {
                gamma: formation.graph.gamma()?.iter().copied().collect(),
                world_frame: s.world_frame.clone(),
                sensor_timeout: settings::timeout_or_periods(&resolved, "sensor_timeout", dt)?,
                lookahead: s.lookahead,
            };
            let wall_at_zero = wall_ns()? - (now() * 1e9).round() as i64;
            Machine::Timed(TimedPilotMachine::new(
                pilot,
                clock,
                m,
                rules,
                wall_at_zero,
                now(),
            ))
        }
    };

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    let mut rn = RosNode::new(&ctx, &ns, &name, &cl.ros, &resolved, &[])?;
    let log = rn.log.clone();
    log.info(&env.describe());
    let (tx, mut rx) = mpsc::unbounded_channel();
    match measured {
        None => {
            let sub =
                rn.subscription::<Odometry>(topics::STEERING_POINT, qos::reader(realtime, true))?;
            node::forward(sub, tx.clone(), |r| Ev::SteeringPoint(Box::new(r)));
        }
        Some(Measured::Poses) => {
            for i in 1..=formation.agents() {
                let sub = rn.subscription::<PoseStamped>(&topics::pose(i), qos::ROBOT_INPUT)?;
                node::forward(sub, tx.clone(), move |r| {
                    Ev::Robot(TimedPilotInput::Pose(i, Box::new(r)))
                });
            }
        }
        Some(Measured::Odometry) => {
            for i in 1..=formation.agents() {
                let sub = rn.subscription::<Odometry>(&topics::odom(i), qos::ROBOT_INPUT)?;
                node::forward(sub, tx.clone(), move |r| {
                    Ev::Robot(TimedPilotInput::Odometry(i, Box::new(r)))
                });
            }
        }
    }
    let op = rn.subscription::<Accel>(topics::PILOT_CMD, qos::OPERATOR)?;
    node::forward(op, tx, Ev::Operator);
    let publisher =
        rn.publisher::<SteeringCommand>(topics::STEERING, qos::data(realtime, false))?;
    let diagnostics_pub = if s.diagnostics {
        Some(rn.publisher::<DiagnosticArray>(topics::DIAGNOSTICS, qos::DIAGNOSTICS)?)
    } else {
        None
    };
    if s.parameter_services {
        rn.spawn_parameter_services()?;
    }
    log.info(&format!(
        "pilot for scenario `{}` ({}), source {}, dt {dt} s, {} mode, steering point from {}; {}",
        scenario.name,
        formation.source,
        match &source {
            config::Pilot::Hold => "hold",
            config::Pilot::Script(_) => "script",
            config::Pilot::Steering { .. } => "steering controller",
            config::Pilot::Operator => "operator",
        },
        if realtime { "real-time" } else { "lockstep" },
        match measured {
            None => rn.resolve(topics::STEERING_POINT),
            Some(Measured::Poses) => format!("{} ... (timer)", rn.resolve(&topics::pose(1))),
            Some(Measured::Odometry) => format!("{} ... (timer)", rn.resolve(&topics::odom(1))),
        },
        resolved.summary()
    ));

    let hardware_id = diagnostics::hardware_id();
    let mut reported = machine.counters().clone();
    let mut diag_tick = tokio::time::interval(Duration::from_secs_f64(diagnostics::PERIOD_S));
    diag_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let deadline = machine.poll_timeout();
        let wake = t0_tokio + Duration::from_secs_f64(deadline.unwrap_or(1e9).max(0.0));
        let actions = tokio::select! {
            _ = &mut shutdown => break,
            ev = rx.recv() => match ev {
                Some(ev) => machine.on_event(now(), ev),
                None => break,
            },
            _ = tokio::time::sleep_until(wake), if deadline.is_some() => machine.on_tick(now()),
            _ = diag_tick.tick() => {
                if let Some(p) = &diagnostics_pub {
                    let status = diagnostics::status(&rn.fqn(), &hardware_id, machine.counters(), &reported, &machine.health(now()));
                    reported = machine.counters().clone();
                    if p.publish(diagnostics::array(diagnostics::wall_stamp(), vec![status])).is_err() {
                        machine.count(Reason::PublishFailed);
                    }
                }
                Vec::new()
            }
        };
        for a in actions {
            match a {
                Action::Publish(m) => {
                    if let Err(e) = publisher.publish(m) {
                        machine.count(Reason::PublishFailed);
                        log.warn_limited("publish", Duration::from_secs(1), || {
                            format!("publishing the steering command failed: {e:?}")
                        });
                    }
                }
                Action::Log { level, limit, text } => log.machine(level, limit, text),
            }
        }
    }
    let stats = machine.stats();
    log.info(&format!("stopping; stats {stats}"));
    Ok(())
}

fn main() {
    formation_ros::main_with(PROGRAM, run)
}
