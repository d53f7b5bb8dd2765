//! agent_node on real robots (`--sensing poses | odometry`): for each hosted agent i, the
//! poses (`agent_<j>/pose`, `geometry_msgs/PoseStamped`) or odometry (`agent_<j>/odom`,
//! `nav_msgs/Odometry`) of i and of each neighbour j, read best effort
//! (`qos::ROBOT_INPUT`, which matches any publisher), and the steering broadcast; out,
//! `agent_<i>/cmd_accel` (`--output accel`) or `agent_<i>/cmd_vel` (`geometry_msgs/Twist`, or
//! `TwistStamped` with `--cmd-vel-stamped`, `qos::ROBOT_COMMAND`). The rules (own timer,
//! staleness by arrival, any stamp, clamps) are
//! `formation_ros::machine::robot::RobotAgentMachine`; this module only moves samples and
//! wakes the machines when they ask.
//!
//! Time: the wall clock (monotonic, from the start), or with `-p use_sim_time:=true` the last
//! `/clock` received (the machines tick when `/clock` passes their deadline; nothing ticks
//! before the first `/clock`). Outgoing stamps are the same clock (system time, or `/clock`),
//! as a robot's command timeout compares them with its own clock. Each pose topic is read once
//! per process and handed to every hosted agent that uses it.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use formation_core::agent::Agent;
use formation_core::robot::Limits;
use formation_core::{Formation, Gains};
use formation_msgs::{
    Accel, AccelStamped, Clock, DiagnosticArray, Header, Odometry, PoseStamped, SteeringCommand,
    Time, Twist, TwistStamped,
};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::diagnostics;
use formation_ros::machine::robot::{
    Output, RobotAgentMachine, RobotCommand, RobotInput, RobotRules, Sensing,
};
use formation_ros::machine::Action;
use formation_ros::node::{self, RosNode};
use formation_ros::params::ParamValue;
use formation_ros::reason::Reason;
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{timeout_or_periods, Settings};
use formation_ros::{convert, qos, topics, Error, Result};
use ros2_client::qos::History;
use ros2_client::Publisher;
use tokio::sync::mpsc;

use crate::AgentSettings;

/// What `main` resolved before choosing this mode.
pub struct Setup {
    /// The command line.
    pub cl: CommandLine,
    /// The typed settings.
    pub settings: AgentSettings,
    /// The resolved settings (origins, parameters).
    pub resolved: Settings,
    /// The formation.
    pub formation: Formation,
    /// The gains.
    pub gains: Gains,
    /// The hosted agents (from 1).
    pub numbers: Vec<usize>,
    /// Their (namespace, node name).
    pub identities: Vec<(String, String)>,
}

enum Ev {
    Pose(usize, std::result::Result<PoseStamped, String>),
    Odometry(usize, std::result::Result<Box<Odometry>, String>),
    Steering(std::result::Result<SteeringCommand, String>),
    Clock(std::result::Result<Clock, String>),
}

enum CommandPublisher {
    Accel(Publisher<AccelStamped>),
    Twist(Publisher<Twist>),
    TwistStamped(Publisher<TwistStamped>),
}

/// The rules of every hosted agent, checked; errors name the setting.
fn rules(setup: &Setup) -> Result<RobotRules> {
    let s = &setup.settings;
    let dt = setup.formation.sample_time;
    let limits = Limits::new(s.max_speed, s.max_accel, s.max_yaw_rate)
        .map_err(|e| Error::usage(e.to_string()))?;
    let rules = RobotRules {
        sensing: s.sensing,
        output: s.output,
        sample_time: dt,
        sensor_timeout: timeout_or_periods(&setup.resolved, "sensor_timeout", dt)?,
        steering_timeout: timeout_or_periods(&setup.resolved, "steering_timeout", dt)?,
        world_frame: s.world_frame.clone(),
        limits,
        lookahead: s.lookahead,
    };
    rules.check(setup.formation.dof)?;
    Ok(rules)
}

/// Runs the hosted agents on robot inputs until shutdown.
pub async fn run(setup: Setup) -> Result<()> {
    let rules = rules(&setup)?;
    let Setup {
        cl,
        settings: s,
        resolved,
        formation,
        gains,
        numbers,
        identities,
    } = setup;
    let dt = formation.sample_time;
    let use_sim_time = resolved.use_sim_time();
    let mut machines = Vec::new();
    // a continuous controller discretized at the sample time, a discrete one run as is (and
    // refused, naming both periods and the files, when designed for another period)
    let law = gains.discrete_at(&formation)?;
    for &i in &numbers {
        let agent = Agent::from_formation_discrete(&formation, i - 1, &law)?;
        machines.push(RobotAgentMachine::new(agent, i, rules.clone())?);
    }
    let inputs: BTreeSet<usize> = machines.iter().flat_map(|m| m.inputs()).collect();

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    let (tx, mut rx) = mpsc::unbounded_channel();
    let mut nodes = Vec::new();
    let mut publishers = Vec::new();
    let mut diagnostics_pub = None;
    for (m, (ns, name)) in machines.iter().zip(&identities) {
        let i = m.number();
        let mut rn = RosNode::new(
            &ctx,
            ns,
            name,
            &cl.ros,
            &resolved,
            &[("agent_index", ParamValue::Integer(i as i64))],
        )?;
        if nodes.is_empty() {
            rn.log.info(&env.describe());
            // every input topic once per process, on the first hosted agent's node
            for &j in &inputs {
                match s.sensing {
                    Sensing::Odometry => {
                        let sub =
                            rn.subscription::<Odometry>(&topics::odom(j + 1), qos::ROBOT_INPUT)?;
                        node::forward(sub, tx.clone(), move |r| Ev::Odometry(j, r.map(Box::new)));
                    }
                    _ => {
                        let sub =
                            rn.subscription::<PoseStamped>(&topics::pose(j + 1), qos::ROBOT_INPUT)?;
                        node::forward(sub, tx.clone(), move |r| Ev::Pose(j, r));
                    }
                }
            }
            // reliable volatile: matches the pilot's writer in real time and in lockstep
            let sub =
                rn.subscription::<SteeringCommand>(topics::STEERING, qos::reader(true, false))?;
            node::forward(sub, tx.clone(), Ev::Steering);
            if use_sim_time {
                // rclcpp's ClockQoS with a deeper reader cache: every /clock sample is a
                // tick, and two that arrive before the reader task runs must both be seen
                let sub = rn.subscription::<Clock>(
                    topics::CLOCK,
                    qos::CLOCK.history(History::KeepLast { depth: 64 }),
                )?;
                node::forward(sub, tx.clone(), Ev::Clock);
            }
            if s.diagnostics {
                diagnostics_pub =
                    Some(rn.publisher::<DiagnosticArray>(topics::DIAGNOSTICS, qos::DIAGNOSTICS)?);
            }
        }
        publishers.push(match (s.output, s.cmd_vel_stamped) {
            (Output::Accel, _) => CommandPublisher::Accel(
                rn.publisher::<AccelStamped>(&topics::cmd_accel(i), qos::data(true, false))?,
            ),
            (_, false) => CommandPublisher::Twist(
                rn.publisher::<Twist>(&topics::cmd_vel(i), qos::ROBOT_COMMAND)?,
            ),
            (_, true) => CommandPublisher::TwistStamped(
                rn.publisher::<TwistStamped>(&topics::cmd_vel(i), qos::ROBOT_COMMAND)?,
            ),
        });
        if s.parameter_services {
            rn.spawn_parameter_services()?;
        }
        rn.log.info(&format!(
            "agent {i} of {}: --sensing {} --output {}{}: reads {} of agents [{}], timer every {dt} s on {}, sensor_timeout {} s, steering_timeout {} s, world_frame `{}`, limits {} m/s, {} m/s^2, {} rad/s{}; {}",
            formation.agents(),
            s.sensing,
            s.output,
            if s.cmd_vel_stamped && s.output != Output::Accel { " (TwistStamped)" } else { "" },
            if s.sensing == Sensing::Odometry { "odometry" } else { "poses" },
            m.inputs().iter().map(|j| (j + 1).to_string()).collect::<Vec<_>>().join(", "),
            if use_sim_time { "/clock" } else { "the wall clock" },
            rules.sensor_timeout,
            rules.steering_timeout,
            rules.world_frame,
            rules.limits.max_speed,
            rules.limits.max_accel,
            rules.limits.max_yaw_rate,
            if s.output == Output::Unicycle { format!(", look-ahead {} m", rules.lookahead) } else { String::new() },
            resolved.summary()
        ));
        nodes.push(rn);
    }
    drop(tx);

    let t0 = Instant::now();
    let t0_tokio = tokio::time::Instant::now();
    // the machines' clock: s since start (wall), or /clock (sim time, None before the first)
    let mut sim_now: Option<f64> = None;
    let now = |sim: Option<f64>| {
        if use_sim_time {
            sim.unwrap_or(0.0)
        } else {
            t0.elapsed().as_secs_f64()
        }
    };
    let stamp = |sim: Option<f64>| match (use_sim_time, sim) {
        (true, Some(t)) => Time::try_from_secs_f64(t).unwrap_or(Time::ZERO),
        (true, None) => Time::ZERO,
        (false, _) => diagnostics::wall_stamp(),
    };
    let hardware_id = diagnostics::hardware_id();
    let mut reported: Vec<_> = machines.iter().map(|m| m.counters().clone()).collect();
    let mut diag_tick = tokio::time::interval(Duration::from_secs_f64(diagnostics::PERIOD_S));
    diag_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let deadline = machines
            .iter()
            .filter_map(|m| m.poll_timeout())
            .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t))));
        // wall clock: sleep until the earliest deadline; sim time: /clock wakes the machines
        let timer = deadline.filter(|_| !use_sim_time);
        let wake = t0_tokio + Duration::from_secs_f64(timer.unwrap_or(1e9).clamp(0.0, 1e9));
        let mut actions: Vec<(usize, Vec<Action<RobotCommand>>)> = Vec::new();
        tokio::select! {
            _ = &mut shutdown => break,
            ev = rx.recv() => {
                let Some(ev) = ev else { break };
                let t = now(sim_now);
                let input = match ev {
                    Ev::Pose(j, r) => Some((j, RobotInput::Pose { agent: j, sample: r })),
                    Ev::Odometry(j, r) => Some((j, RobotInput::Odometry { agent: j, sample: r })),
                    Ev::Steering(r) => {
                        for (idx, m) in machines.iter_mut().enumerate() {
                            actions.push((idx, m.on_input(t, RobotInput::Steering(r.clone()))));
                        }
                        None
                    }
                    Ev::Clock(Ok(c)) => {
                        let tc = c.clock.to_secs_f64();
                        sim_now = Some(tc);
                        // every machine sees every /clock: it ticks when one is due (within
                        // its rounding tolerance), and does nothing otherwise
                        for (idx, m) in machines.iter_mut().enumerate() {
                            actions.push((idx, m.on_tick(tc)));
                        }
                        None
                    }
                    Ev::Clock(Err(e)) => {
                        nodes[0].log.warn_limited("clock", Duration::from_secs(1), || {
                            format!("an unreadable /clock sample: {e}")
                        });
                        None
                    }
                };
                if let Some((j, input)) = input {
                    for (idx, m) in machines.iter_mut().enumerate() {
                        if m.inputs().contains(&j) {
                            actions.push((idx, m.on_input(t, input.clone())));
                        }
                    }
                }
            }
            _ = tokio::time::sleep_until(wake), if timer.is_some() => {
                let t = now(sim_now);
                for (idx, m) in machines.iter_mut().enumerate() {
                    actions.push((idx, m.on_tick(t)));
                }
            }
            _ = diag_tick.tick() => {
                if let Some(p) = &diagnostics_pub {
                    let t = now(sim_now);
                    let status = machines
                        .iter()
                        .zip(&nodes)
                        .zip(&reported)
                        .map(|((m, rn), before)| {
                            diagnostics::status(&rn.fqn(), &hardware_id, m.counters(), before, &m.health(t))
                        })
                        .collect();
                    reported = machines.iter().map(|m| m.counters().clone()).collect();
                    if p.publish(diagnostics::array(diagnostics::wall_stamp(), status)).is_err() {
                        machines[0].count(Reason::PublishFailed);
                    }
                }
            }
        }
        for (idx, list) in actions {
            for a in list {
                match a {
                    Action::Publish(cmd) => {
                        let i = machines[idx].number();
                        let result = match (&publishers[idx], cmd) {
                            (CommandPublisher::Accel(p), RobotCommand::Accel(u)) => p
                                .publish(AccelStamped {
                                    header: Header::new(stamp(sim_now), s.world_frame.clone()),
                                    accel: Accel::new(convert::msg_vec(&u), Default::default()),
                                })
                                .map_err(|e| format!("{e:?}")),
                            (CommandPublisher::Twist(p), RobotCommand::Twist(t)) => {
                                p.publish(t).map_err(|e| format!("{e:?}"))
                            }
                            (CommandPublisher::TwistStamped(p), RobotCommand::Twist(t)) => p
                                .publish(TwistStamped {
                                    header: Header::new(
                                        stamp(sim_now),
                                        nodes[idx].frame(&topics::agent_node_name(i)),
                                    ),
                                    twist: t,
                                })
                                .map_err(|e| format!("{e:?}")),
                            _ => Err("the command does not fit the publisher".to_string()),
                        };
                        if let Err(e) = result {
                            machines[idx].count(Reason::PublishFailed);
                            nodes[idx]
                                .log
                                .warn_limited("publish", Duration::from_secs(1), || {
                                    format!("agent {i}: publishing the command failed: {e}")
                                });
                        }
                    }
                    Action::Log { level, limit, text } => {
                        nodes[idx].log.machine(level, limit, text)
                    }
                }
            }
        }
    }
    for (m, rn) in machines.iter().zip(&nodes) {
        let stats = serde_json::json!({
            "agent": m.number(),
            "ticks": m.ticks(),
            "computed": m.computed(),
            "counters": m.counters().to_json(),
        });
        rn.log
            .info(&format!("agent {}: stopping; stats {stats}", m.number()));
    }
    drop(nodes);
    Ok(())
}
