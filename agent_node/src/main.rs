//! `agent_node`: the controller of one or more agents (ARCHITECTURE.md). For each agent i it
//! subscribes to `/agent_<i>/relative_position/agent_<j>` (every graph neighbour j) and
//! `/formation/steering`, and publishes `/agent_<i>/cmd_accel`; the process publishes its
//! agents' health on `/diagnostics` once per second. The rules (which inputs complete a step,
//! lateness, sensor and steering timeouts, what is counted) are
//! `formation_ros::machine::agent::AgentMachine`, and the computation is
//! `formation_core::agent::Agent`; this binary only moves samples between DDS and the machines,
//! and wakes them when they ask.
//!
//! One process hosts any number of agents (`--agents 1..50`), one ROS 2 node each
//! (`/agent_<i>`) on one DDS participant, or one (`--agent 3`). The process subscribes to
//! `/formation/steering` once (on the node of its first agent) and hands every command to each
//! hosted agent: per-agent readers of the same topic in one participant would make RustDDS
//! decode and acknowledge every steering command once per agent.
//!
//! With `--sensing poses | odometry` (real robots, [`robot`]) each agent reads the poses of
//! itself and its neighbours instead, runs its own timer, and publishes `cmd_accel` or
//! `cmd_vel` (`--output`); the rules are `formation_ros::machine::robot::RobotAgentMachine`.

use std::time::{Duration, Instant};

use formation_core::agent::Agent;
use formation_msgs::{AccelStamped, DiagnosticArray, SteeringCommand, Vector3Stamped};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::StepClock;
use formation_ros::diagnostics;
use formation_ros::machine::agent::{AgentInput, AgentMachine, AgentRules};
use formation_ros::machine::robot::{check_modes, Output, Sensing};
use formation_ros::machine::Action;
use formation_ros::matched::Subscribers;
use formation_ros::node::{self, RosNode};
use formation_ros::params::ParamValue;
use formation_ros::reason::Reason;
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{self, timeout_or_periods, Settings};
use formation_ros::{load, qos, topics, Error, Result};
use tokio::sync::mpsc;

mod robot;

const PROGRAM: &str = "agent_node";
const ABOUT: &str =
    "agent_node: the formation controller of one or more agents (ROS 2 node per agent).";

formation_ros::typed_settings! {
    /// agent_node's settings (each a flag and a read-only ROS 2 parameter).
    struct AgentSettings {
        /// formation file (graph, shape, sample time)
        config: String = "config/paper_case.yaml",
        /// gains file (F, G, K, H); its graph fingerprint must match the formation
        gains: String = "config/gains_paper.yaml",
        /// host this one agent (numbered from 1)
        agent: i64 = "0",
        /// host these agents: `all`, `1..4`, `1,3` (one node each, one DDS participant)
        agents: String = "",
        /// real-time mode: compute on each complete measurement set (default: lockstep)
        realtime: bool = "false",
        /// real time and --sensing poses|odometry: a sensor (a neighbour's pose) silent longer than this (s) is dropped from eta until it returns, and an own pose older than this gives a zero velocity command; 0 = 5 sample periods
        sensor_timeout: f64 = "0",
        /// real time: a steering command older than this (s; by stamps, or by arrival with --sensing poses|odometry) is replaced by f = tau = 0 and the last attitude; 0 = 5 sample periods
        steering_timeout: f64 = "0",
        /// lockstep: inputs quiet this long (s) before joining at the newest complete step
        join_quiet: f64 = "0.02",
        /// publish /diagnostics once per second of wall time
        diagnostics: bool = "true",
        /// run the node's threads under SCHED_FIFO at this priority (1-99; 0 = the default scheduler), for real time on a loaded machine; needs CAP_SYS_NICE or an rtprio limit
        rt_priority: i64 = "0",
        /// test `I@K`: the process hosting agent I exits (status 3) at step K before publishing it, if it computed step K-1 (a restarted process runs on; others ignore it)
        exit_at: String = "",
        /// offer the rcl_interfaces parameter services (ros2 param ...)
        parameter_services: bool = "true",
        /// inputs: `relative` (agent_<i>/relative_position/agent_<j>; lockstep, or real time with --realtime), `poses` (agent_<j>/pose, geometry_msgs/PoseStamped) or `odometry` (agent_<j>/odom, nav_msgs/Odometry) of the agent itself and each neighbour j; with poses/odometry the agent forms delta_ij itself and always runs its own timer at the formation file's sample_time, on the wall clock or on /clock with `-p use_sim_time:=true` (never lockstep, whatever --realtime says), taking the latest sample of each input no older than sensor_timeout, whatever its stamp
        sensing: Sensing = "relative",
        /// commands: `accel` (agent_<i>/cmd_accel, u_i), `velocity` (agent_<i>/cmd_vel, holonomic robot: the velocity setpoint in the body frame, angular.z = 0) or `unicycle` (agent_<i>/cmd_vel, differential drive: v and omega of the look-ahead point); velocity and unicycle need --sensing poses or odometry
        output: Output = "accel",
        /// --output velocity|unicycle: publish geometry_msgs/TwistStamped (Jazzy's diff_drive_controller) instead of geometry_msgs/Twist
        cmd_vel_stamped: bool = "false",
        /// --sensing poses|odometry: the frame of every pose (header.frame_id); samples in another frame are dropped and counted
        world_frame: String = "world",
        /// --output velocity|unicycle: largest speed of the commanded point (m/s); the velocity setpoint is clamped to it
        max_speed: f64 = "1.0",
        /// --output velocity|unicycle: largest acceleration (m/s^2) integrated into the velocity setpoint
        max_accel: f64 = "2.0",
        /// --output unicycle: largest yaw rate (rad/s)
        max_yaw_rate: f64 = "3.0",
        /// --output unicycle: distance l (m) of the look-ahead point ahead of the wheel axle; the formation shape applies to the look-ahead points
        lookahead: f64 = "0.2",
    }
}

/// An input from DDS, for machine `usize`.
enum Ev {
    Measurement(usize, usize, std::result::Result<Vector3Stamped, String>),
    Steering(std::result::Result<(SteeringCommand, [u8; 16]), String>),
}

/// Exit status of the `--exit-at-step` test hook.
const EXIT_HOOK_STATUS: i32 = 3;

/// The `exit_at` test hook `I@K` (empty: none).
fn parse_exit_at(text: &str, n: usize) -> Result<Option<(usize, u64)>> {
    if text.is_empty() {
        return Ok(None);
    }
    let bad = || {
        Error::usage(format!(
            "exit_at `{text}`: expected `I@K`, agent I (1..{n}) and step K >= 1"
        ))
    };
    let (i, k) = text.split_once('@').ok_or_else(bad)?;
    let i: usize = i.trim().parse().map_err(|_| bad())?;
    let k: u64 = k.trim().parse().map_err(|_| bad())?;
    if i == 0 || i > n || k == 0 {
        return Err(bad());
    }
    Ok(Some((i, k)))
}

async fn run() -> Result<()> {
    let cl = CommandLine::from_env()?;
    if settings::wants_help(&cl) {
        println!("{}", settings::help(PROGRAM, ABOUT, AgentSettings::SPECS));
        return Ok(());
    }
    // the agent selection decides the node names, which select params-file sections: resolve
    // once without the params files' node sections, then again with the names
    let pre = AgentSettings::from_settings(&Settings::resolve(
        AgentSettings::SPECS,
        &cl,
        &["/**".to_string()],
    )?)?;
    let selection = match (pre.agent, pre.agents.as_str()) {
        (0, "") => {
            return Err(Error::usage(
                "give the agent(s) to host: --agent I or --agents 1..N (see --help)",
            ))
        }
        (i, "") if i < 0 => {
            return Err(Error::config(format!(
                "unknown agent {i}: agents are numbered from 1"
            )))
        }
        (i, "") => i.to_string(),
        (0, s) => s.to_string(),
        (_, _) => return Err(Error::usage("give either --agent or --agents, not both")),
    };
    let formation = load::formation(&pre.config)?;
    let numbers = load::agents(&selection, formation.agents(), &formation.source)?;
    if numbers.len() > 1 && cl.ros.node_name("agent").is_some() {
        return Err(Error::usage(
            "-r __node:= names one node, but this process hosts several agents",
        ));
    }
    let identities: Vec<(String, String)> = numbers
        .iter()
        .map(|i| node::identity(&cl.ros, &format!("agent_{i}")))
        .collect();
    let fqns: Vec<String> = identities.iter().map(|(ns, n)| node::fqn(ns, n)).collect();
    let resolved = Settings::resolve(AgentSettings::SPECS, &cl, &fqns)?;
    let s = AgentSettings::from_settings(&resolved)?;
    // before the DDS participant and every other thread: they inherit the policy
    formation_ros::sched::apply_setting(&resolved)?;
    let formation = if s.config != pre.config {
        load::formation(&s.config)?
    } else {
        formation
    };
    let gains = load::gains(&s.gains, &formation)?;
    check_modes(s.sensing, s.output, formation.dof)?;
    if s.sensing != Sensing::Relative {
        return robot::run(robot::Setup {
            cl,
            settings: s,
            resolved,
            formation,
            gains,
            numbers,
            identities,
        })
        .await;
    }
    let dt = formation.sample_time;
    let clock = StepClock::new(dt);
    if !(s.join_quiet.is_finite() && s.join_quiet >= 0.0) {
        return Err(Error::usage(format!(
            "join_quiet ({}) must be >= 0 s, got {}",
            resolved.origin("join_quiet"),
            s.join_quiet
        )));
    }
    let exit_at = parse_exit_at(&s.exit_at, formation.agents())?;
    let rules = AgentRules {
        realtime: s.realtime,
        sensor_timeout: timeout_or_periods(&resolved, "sensor_timeout", dt)?,
        steering_timeout: timeout_or_periods(&resolved, "steering_timeout", dt)?,
        join_quiet: s.join_quiet,
        exit_at_step: None,
    };
    let mut machines = Vec::new();
    // a continuous controller discretized at the sample time, a discrete one run as is (and
    // refused, naming both periods and the files, when designed for another period)
    let law = gains.discrete_at(&formation)?;
    for &i in &numbers {
        let agent = Agent::from_formation_discrete(&formation, i - 1, &law)?;
        let mut r = rules.clone();
        r.exit_at_step = exit_at.and_then(|(a, k)| (a == i).then_some(k));
        machines.push(AgentMachine::new(agent, i, clock, r));
    }

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    // before any reader exists, so that no match is missed
    let matches = Subscribers::track(&ctx);
    let (tx, mut rx) = mpsc::unbounded_channel();
    let mut nodes = Vec::new();
    let mut publishers = Vec::new();
    let mut steering_reader = None;
    let mut diagnostics_pub = None;
    for (idx, (m, (ns, name))) in machines.iter().zip(&identities).enumerate() {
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
        }
        let data_qos = qos::reader(s.realtime, true);
        for (j, _) in formation.graph.neighbours(i - 1) {
            let sub = rn.subscription::<Vector3Stamped>(
                &topics::relative_position(i, j + 1),
                data_qos.clone(),
            )?;
            node::forward(sub, tx.clone(), move |r| Ev::Measurement(idx, j, r));
        }
        // the steering broadcast: one reader per process (on the first hosted agent's node),
        // handed to every hosted agent in the loop below
        if steering_reader.is_none() {
            let sub = rn.subscription::<SteeringCommand>(
                topics::STEERING,
                qos::reader(s.realtime, false),
            )?;
            steering_reader = Some(sub.guid());
            node::forward_with_writer(sub, tx.clone(), Ev::Steering);
            if s.diagnostics {
                diagnostics_pub =
                    Some(rn.publisher::<DiagnosticArray>(topics::DIAGNOSTICS, qos::DIAGNOSTICS)?);
            }
        }
        publishers.push(
            rn.publisher::<AccelStamped>(&topics::cmd_accel(i), qos::data(s.realtime, false))?,
        );
        if s.parameter_services {
            rn.spawn_parameter_services()?;
        }
        rn.log.info(&format!(
            "agent {i} of {}: neighbours [{}], controller order {}, dt {dt} s, {} mode, sensor_timeout {} s, steering_timeout {} s; {}",
            formation.agents(),
            formation
                .graph
                .neighbours(i - 1)
                .iter()
                .map(|(j, w)| format!("{} (alpha {w})", j + 1))
                .collect::<Vec<_>>()
                .join(", "),
            m.state().len(),
            if s.realtime { "real-time" } else { "lockstep" },
            rules.sensor_timeout,
            rules.steering_timeout,
            resolved.summary()
        ));
        nodes.push(rn);
    }
    drop(tx);

    let t0 = Instant::now();
    let t0_tokio = tokio::time::Instant::now();
    let now = || t0.elapsed().as_secs_f64();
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
        let wake = t0_tokio + Duration::from_secs_f64(deadline.unwrap_or(1e9).max(0.0));
        let mut actions: Vec<(usize, Vec<Action<AccelStamped>>)> = Vec::new();
        tokio::select! {
            _ = &mut shutdown => break,
            ev = rx.recv() => {
                let Some(ev) = ev else { break };
                let t = now();
                match ev {
                    Ev::Measurement(idx, j, r) => {
                        actions.push((idx, machines[idx].on_input(t, AgentInput::Measurement { from: j, sample: r })));
                    }
                    Ev::Steering(r) => {
                        let (sample, writer) = match r {
                            Ok((m, w)) => (Ok(m), Some(w)),
                            Err(e) => (Err(e), None),
                        };
                        for (idx, m) in machines.iter_mut().enumerate() {
                            actions.push((idx, m.on_input(t, AgentInput::Steering { sample: sample.clone(), writer })));
                        }
                    }
                }
            }
            _ = tokio::time::sleep_until(wake), if deadline.is_some() => {
                let t = now();
                for (idx, m) in machines.iter_mut().enumerate() {
                    actions.push((idx, m.on_tick(t)));
                }
            }
            _ = diag_tick.tick() => {
                let t = now();
                if let Some(r) = &steering_reader {
                    let n = matches.writers_of(r);
                    for (idx, m) in machines.iter_mut().enumerate() {
                        actions.push((idx, m.on_input(t, AgentInput::SteeringWriters(n))));
                    }
                }
                if let Some(p) = &diagnostics_pub {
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
                    Action::Publish(msg) => {
                        if let Err(e) = publishers[idx].publish(msg) {
                            machines[idx].count(Reason::PublishFailed);
                            let i = machines[idx].number();
                            nodes[idx]
                                .log
                                .warn_limited("publish", Duration::from_secs(1), || {
                                    format!("agent {i}: publishing u failed: {e:?}")
                                });
                        }
                    }
                    Action::Log { level, limit, text } => {
                        nodes[idx].log.machine(level, limit, text)
                    }
                }
            }
            if let Some(x) = machines[idx].exit_request() {
                // the test hook: stop as a crashed process would, before publishing
                nodes[idx].log.warn(&format!(
                    "agent {}: exiting at step {} (--exit-at-step)",
                    machines[idx].number(),
                    x.step
                ));
                std::process::exit(EXIT_HOOK_STATUS);
            }
        }
    }
    for (m, rn) in machines.iter().zip(&nodes) {
        let stats = serde_json::json!({
            "agent": m.number(),
            "steps": m.steps(),
            "counters": m.counters().to_json(),
            // without what was counted after the last sample (at the end of a run: the
            // timeouts of the silence after the plant and the pilot stopped)
            "counters_at_last_input": m.counters_at_last_input().to_json(),
        });
        rn.log
            .info(&format!("agent {}: stopping; stats {stats}", m.number()));
    }
    drop(nodes);
    Ok(())
}

fn main() {
    formation_ros::main_with(PROGRAM, run)
}
