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

use std::collections::BTreeMap;
use std::time::Duration;

use formation_core::config;
use formation_core::pilot::Pilot;
use formation_msgs::{Accel, Odometry, SteeringCommand};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::{self, StepClock};
use formation_ros::counters::Counters;
use formation_ros::node::{self, RosNode};
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{self, Kind, Settings, Spec};
use formation_ros::{load, qos, topics, Error, Result};
use nalgebra::Vector3;
use tokio::sync::mpsc;

const PROGRAM: &str = "pilot_node";
const ABOUT: &str =
    "pilot_node: integrates the virtual structure and broadcasts /formation/steering.";

const SPECS: &[Spec] = &[
    Spec {
        name: "config",
        kind: Kind::String,
        default: "config/paper_case.yaml",
        help: "formation file",
    },
    Spec {
        name: "scenario",
        kind: Kind::String,
        default: "sim2",
        help: "scenario of the formation file whose pilot to run",
    },
    Spec {
        name: "source",
        kind: Kind::String,
        default: "scenario",
        help: "`scenario` (the scenario's pilot), `operator` (/formation/pilot/cmd) or `hold`",
    },
    Spec {
        name: "realtime",
        kind: Kind::Bool,
        default: "false",
        help: "real-time mode (default: lockstep)",
    },
    Spec {
        name: "inject_nan_at",
        kind: Kind::Integer,
        default: "-1",
        help: "test: at this step publish a NaN steering command before the valid one",
    },
    Spec {
        name: "parameter_services",
        kind: Kind::Bool,
        default: "true",
        help: "offer the rcl_interfaces parameter services (ros2 param ...)",
    },
];

enum Input {
    SteeringPoint(Box<std::result::Result<Odometry, String>>),
    Operator(std::result::Result<Accel, String>),
}

const LIMIT: Duration = Duration::from_secs(1);

async fn run() -> Result<()> {
    let cl = CommandLine::from_env()?;
    if settings::wants_help(&cl) {
        println!("{}", settings::help(PROGRAM, ABOUT, SPECS));
        return Ok(());
    }
    let (ns, name) = node::identity(&cl.ros, "pilot");
    let settings = Settings::resolve(SPECS, &cl, &[node::fqn(&ns, &name)])?;
    let formation = load::formation(settings.string("config"))?;
    let scenario = load::scenario(&formation, settings.string("scenario"))?;
    let source = match settings.string("source") {
        "scenario" => scenario.pilot.clone(),
        "operator" => config::Pilot::Operator,
        "hold" => config::Pilot::Hold,
        other => {
            return Err(Error::config(format!(
                "source `{other}`: expected `scenario`, `operator` or `hold`"
            )))
        }
    };
    let dt = formation.sample_time;
    let clock = StepClock::new(dt);
    let mut pilot = Pilot::new(&source, formation.dof, dt)?;
    let realtime = settings.boolean("realtime");
    let inject = u64::try_from(settings.integer("inject_nan_at")).ok();

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    let mut rn = RosNode::new(&ctx, &ns, &name, &cl.ros, &settings, &[])?;
    let log = rn.log.clone();
    log.info(&env.describe());
    let (tx, mut rx) = mpsc::unbounded_channel();
    let sub = rn.subscription::<Odometry>(topics::STEERING_POINT, qos::data(realtime, true))?;
    node::forward(sub, tx.clone(), |r| Input::SteeringPoint(Box::new(r)));
    let op = rn.subscription::<Accel>(topics::PILOT_CMD, qos::OPERATOR)?;
    node::forward(op, tx, Input::Operator);
    let publisher =
        rn.publisher::<SteeringCommand>(topics::STEERING, qos::data(realtime, false))?;
    if settings.boolean("parameter_services") {
        rn.spawn_parameter_services()?;
    }
    log.info(&format!(
        "pilot for scenario `{}` ({}), source {:?}, dt {dt} s, {} mode; {}",
        scenario.name,
        formation.source,
        match &source {
            config::Pilot::Hold => "hold",
            config::Pilot::Script(_) => "script",
            config::Pilot::Steering { .. } => "steering controller",
            config::Pilot::Operator => "operator",
        },
        if realtime { "real-time" } else { "lockstep" },
        settings.summary()
    ));

    let mut counters = Counters::default();
    let mut next: Option<u64> = None;
    let mut pending: BTreeMap<u64, (Vector3<f64>, Vector3<f64>)> = BTreeMap::new();
    let mut answered = 0u64;
    let publish =
        |k: u64, cmd: &formation_core::pilot::SteeringCommand, counters: &mut Counters| {
            let stamp = clock.stamp(k);
            if inject == Some(k) {
                let mut bad = convert::steering_msg(stamp, cmd);
                bad.linear_acceleration.x = f64::NAN;
                let _ = publisher.publish(bad);
                counters.bump("injected_nan_steering");
                log.warn(&format!(
                    "test: injected a NaN steering command at step {k}"
                ));
            }
            if let Err(e) = publisher.publish(convert::steering_msg(stamp, cmd)) {
                counters.bump("publish_failed");
                log.warn_limited("publish", LIMIT, || {
                    format!("publishing the steering command of step {k} failed: {e:?}")
                });
            }
        };
    let mut last_output: Option<(u64, formation_core::pilot::SteeringCommand)> = None;
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let input = tokio::select! {
            _ = &mut shutdown => break,
            i = rx.recv() => match i { Some(i) => i, None => break },
        };
        match input {
            Input::Operator(r) => {
                let res = r.and_then(|m| convert::operator(&m)).and_then(|(f, tau)| {
                    pilot
                        .set_operator_command(f, tau)
                        .map_err(|e| e.to_string())
                });
                if let Err(e) = res {
                    counters.bump("dropped_operator_command");
                    log.warn_limited("operator", LIMIT, || {
                        format!("dropped an operator command: {e}")
                    });
                }
            }
            Input::SteeringPoint(r) => {
                let m = match *r {
                    Ok(m) => m,
                    Err(e) => {
                        counters.bump("dropped_steering_point_unreadable");
                        log.warn_limited("unreadable", LIMIT, || {
                            format!("dropped an unreadable steering point: {e}")
                        });
                        continue;
                    }
                };
                let Some(k) = clock.step_of(&m.header.stamp) else {
                    counters.bump("dropped_steering_point_off_grid");
                    log.warn_limited("off_grid", LIMIT, || {
                        format!(
                            "dropped a steering point stamped {:?}, off the sample grid",
                            m.header.stamp
                        )
                    });
                    continue;
                };
                let state = match convert::odometry_state(&m) {
                    Ok(s) => s,
                    Err(e) => {
                        counters.bump("dropped_steering_point_invalid");
                        log.warn_limited("invalid", LIMIT, || {
                            format!("dropped the steering point of step {k}: {e}")
                        });
                        continue;
                    }
                };
                if next.is_some_and(|n| k < n) {
                    if next == Some(k + 1) {
                        // the plant repeats step 0 while it warms up in real time (its reader
                        // may have matched after the first answer): answer again, unchanged
                        counters.bump("repeated_steering_point");
                        if let Some((lk, cmd)) = &last_output {
                            if *lk == k {
                                let _ =
                                    publisher.publish(convert::steering_msg(clock.stamp(k), cmd));
                            }
                        }
                    } else {
                        counters.bump("late_steering_point");
                    }
                    continue;
                }
                if realtime {
                    let start = next.unwrap_or(k);
                    for missed in start..k {
                        let _ = pilot.step(clock.time(missed), None);
                        counters.bump("missed_steering_point");
                    }
                    let cmd = pilot.step(clock.time(k), Some(state));
                    publish(k, &cmd, &mut counters);
                    last_output = Some((k, cmd));
                    answered += 1;
                    next = Some(k + 1);
                    continue;
                }
                if pending.insert(k, state).is_some() {
                    counters.bump("duplicate_steering_point");
                }
                if next.is_none() {
                    next = Some(k);
                    if k > 0 {
                        log.info(&format!("joining the lockstep at step {k}"));
                    }
                }
                while let Some(n) = next {
                    let Some(state) = pending.remove(&n) else {
                        break;
                    };
                    let cmd = pilot.step(clock.time(n), Some(state));
                    publish(n, &cmd, &mut counters);
                    last_output = Some((n, cmd));
                    answered += 1;
                    next = Some(n + 1);
                }
            }
        }
    }
    let stats = serde_json::json!({
        "steps": answered,
        "missed_steering_points": pilot.missed_steering_points(),
        "counters": counters.to_json(),
    });
    log.info(&format!("stopping; stats {stats}"));
    Ok(())
}

fn main() {
    formation_ros::main_with(PROGRAM, run)
}
