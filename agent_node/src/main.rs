//! `agent_node`: the controller of one or more agents (ARCHITECTURE.md). For each agent i it
//! subscribes to `/agent_<i>/relative_position/agent_<j>` (every graph neighbour j) and
//! `/formation/steering`, and publishes `/agent_<i>/cmd_accel`. The computation is
//! `formation_core::agent::Agent::step` (formation error (12), the exactly discretized
//! controller (20)-(21) with xi(0) = 0, the feedforward (9)-(10)); this binary only moves
//! numbers between topics and that function.
//!
//! * Lockstep (default): agent i publishes u_i stamped t_k once it holds every neighbour's
//!   measurement and the steering command stamped t_k, in step order.
//! * Real time (`--realtime`): it computes on each complete measurement set with the latest
//!   steering command (zero-order hold), counting a steering command older than
//!   `--stale-after` seconds (relative to the measurements), incomplete sets overtaken by a
//!   newer one, and late samples.
//!
//! Bad input (unreadable sample, NaN/inf, stamp off the sample grid, wrong frame) is dropped,
//! counted and logged (rate limited, to stderr and /rosout); it never reaches the controller.
//! One process hosts any number of agents (`--agents 1..50`), one ROS 2 node each
//! (`/agent_<i>`) on one DDS participant, or one (`--agent 3`). The process subscribes to
//! `/formation/steering` once (on the node of its first agent) and hands every command to each
//! hosted agent: per-agent readers of the same topic in one participant would make RustDDS
//! decode and acknowledge every steering command once per agent
//! (`formation_ros::node::forward_all`).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use formation_core::agent::Agent;
use formation_core::pilot::SteeringCommand as CoreSteering;
use formation_msgs::{AccelStamped, SteeringCommand, Vector3Stamped};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::{self, StepClock};
use formation_ros::counters::Counters;
use formation_ros::logging::Logger;
use formation_ros::node::{self, RosNode};
use formation_ros::params::ParamValue;
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{self, Kind, Settings, Spec};
use formation_ros::{load, qos, topics, Error, Result};
use nalgebra::Vector3;
use ros2_client::Publisher;
use tokio::sync::mpsc;

const PROGRAM: &str = "agent_node";
const ABOUT: &str =
    "agent_node: the formation controller of one or more agents (ROS 2 node per agent).";

const SPECS: &[Spec] = &[
    Spec {
        name: "config",
        kind: Kind::String,
        default: "config/paper_case.yaml",
        help: "formation file (graph, shape, sample time)",
    },
    Spec {
        name: "gains",
        kind: Kind::String,
        default: "config/gains_paper.yaml",
        help: "gains file (F, G, K, H); its graph fingerprint must match the formation",
    },
    Spec {
        name: "agent",
        kind: Kind::Integer,
        default: "0",
        help: "host this one agent (numbered from 1)",
    },
    Spec {
        name: "agents",
        kind: Kind::String,
        default: "",
        help: "host these agents: `all`, `1..4`, `1,3` (one node each, one DDS participant)",
    },
    Spec {
        name: "realtime",
        kind: Kind::Bool,
        default: "false",
        help: "real-time mode: compute on each complete measurement set (default: lockstep)",
    },
    Spec {
        name: "stale_after",
        kind: Kind::Double,
        default: "0.05",
        help: "real time: a steering command older than this (s) is counted stale",
    },
    Spec {
        name: "parameter_services",
        kind: Kind::Bool,
        default: "true",
        help: "offer the rcl_interfaces parameter services (ros2 param ...)",
    },
];

enum Input {
    Measurement(usize, std::result::Result<Vector3Stamped, String>),
    Steering(std::result::Result<SteeringCommand, String>),
}

#[derive(Default)]
struct Pending {
    measurements: BTreeMap<usize, Vector3<f64>>,
    steering: Option<CoreSteering>,
}

struct AgentRun {
    agent: Agent,
    number: usize,
    clock: StepClock,
    publisher: Publisher<AccelStamped>,
    log: Arc<Logger>,
    realtime: bool,
    stale_steps: u64,
    pending: BTreeMap<u64, Pending>,
    next: Option<u64>,
    latest_steering: Option<(u64, CoreSteering)>,
    steps: u64,
    last_output: Option<(u64, Vector3<f64>)>,
    counters: Arc<Mutex<Counters>>,
}

const LIMIT: Duration = Duration::from_secs(1);
const MAX_PENDING: usize = 256;

impl AgentRun {
    fn count(&self, key: &str) {
        self.counters
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .bump(key);
    }

    fn drop_input(&self, key: &'static str, what: String) {
        self.count(key);
        let n = self.number;
        self.log
            .warn_limited(key, LIMIT, || format!("agent {n}: dropped {what}"));
    }

    fn handle(&mut self, input: Input) {
        match input {
            Input::Measurement(j, r) => {
                let from = j + 1;
                let m = match r {
                    Ok(m) => m,
                    Err(e) => {
                        return self.drop_input(
                            "dropped_measurement_unreadable",
                            format!("an unreadable measurement from agent {from}: {e}"),
                        )
                    }
                };
                let Some(k) = self.clock.step_of(&m.header.stamp) else {
                    return self.drop_input(
                        "dropped_measurement_off_grid",
                        format!(
                            "a measurement from agent {from} stamped {:?}, off the sample grid",
                            m.header.stamp
                        ),
                    );
                };
                let d = match convert::measurement(&m) {
                    Ok(d) => d,
                    Err(e) => {
                        return self.drop_input(
                            "dropped_measurement_invalid",
                            format!("measurement delta_{}{from} at step {k}: {e}", self.number),
                        )
                    }
                };
                if self.is_late(k) {
                    if self.next == Some(k + 1) {
                        // the plant repeats step 0 while it warms up in real time (its reader
                        // may have matched after the first answer): answer again, unchanged
                        self.count("repeated_measurement");
                        if let Some((lk, u)) = self.last_output {
                            if lk == k {
                                let _ = self
                                    .publisher
                                    .publish(convert::command_msg(self.clock.stamp(k), &u));
                            }
                        }
                        return;
                    }
                    return self.count("late_measurement");
                }
                let p = self.pending.entry(k).or_default();
                if p.measurements.insert(j, d).is_some() {
                    self.count("duplicate_measurement");
                }
                self.try_compute(k);
            }
            Input::Steering(r) => {
                let m = match r {
                    Ok(m) => m,
                    Err(e) => {
                        return self.drop_input(
                            "dropped_steering_unreadable",
                            format!("an unreadable steering command: {e}"),
                        )
                    }
                };
                let Some(k) = self.clock.step_of(&m.header.stamp) else {
                    return self.drop_input(
                        "dropped_steering_off_grid",
                        format!(
                            "a steering command stamped {:?}, off the sample grid",
                            m.header.stamp
                        ),
                    );
                };
                let s = match convert::steering(&m) {
                    Ok(s) => s,
                    Err(e) => {
                        return self.drop_input(
                            "dropped_steering_invalid",
                            format!("steering command at step {k}: {e}"),
                        )
                    }
                };
                if self.realtime {
                    if self.latest_steering.is_none_or(|(lk, _)| k >= lk) {
                        self.latest_steering = Some((k, s));
                    } else {
                        self.count("late_steering");
                    }
                    return;
                }
                if self.is_late(k) {
                    return self.count("late_steering");
                }
                let p = self.pending.entry(k).or_default();
                if p.steering.replace(s).is_some() {
                    self.count("duplicate_steering");
                }
                self.try_compute(k);
            }
        }
        if self.pending.len() > MAX_PENDING {
            if let Some((k, _)) = self.pending.pop_first() {
                self.count("discarded_incomplete_set");
                let n = self.number;
                self.log.warn_limited("overflow", LIMIT, || {
                    format!("agent {n}: discarded the incomplete input set of step {k} (too many pending)")
                });
            }
        }
    }

    fn is_late(&self, k: u64) -> bool {
        self.next.is_some_and(|n| k < n)
    }

    fn complete(&self, k: u64) -> bool {
        self.pending.get(&k).is_some_and(|p| {
            p.measurements.len() == self.agent.neighbours().len()
                && (self.realtime || p.steering.is_some())
        })
    }

    fn try_compute(&mut self, k: u64) {
        if self.realtime {
            if self.complete(k) {
                // everything older is overtaken
                while let Some((&old, _)) = self.pending.first_key_value() {
                    if old >= k {
                        break;
                    }
                    self.pending.pop_first();
                    self.count("incomplete_set_overtaken");
                }
                let Some((sk, s)) = self.latest_steering else {
                    self.pending.remove(&k);
                    self.count("no_steering_yet");
                    return;
                };
                if sk + self.stale_steps < k {
                    self.count("stale_steering");
                    let n = self.number;
                    self.log.warn_limited("stale_steering", LIMIT, || {
                        format!("agent {n}: steering command of step {sk} is stale at step {k}")
                    });
                }
                let p = self.pending.remove(&k).unwrap_or_default();
                self.compute(k, &p.measurements, &s);
                self.next = Some(k + 1);
            }
            return;
        }
        if self.next.is_none() && self.complete(k) {
            self.next = Some(k);
            if k > 0 {
                self.log.info(&format!(
                    "agent {}: joining the lockstep at step {k}",
                    self.number
                ));
            }
        }
        while let Some(n) = self.next {
            if !self.complete(n) {
                break;
            }
            let p = self.pending.remove(&n).unwrap_or_default();
            let s = p.steering.expect("complete");
            self.compute(n, &p.measurements, &s);
            self.next = Some(n + 1);
        }
    }

    fn compute(&mut self, k: u64, measurements: &BTreeMap<usize, Vector3<f64>>, s: &CoreSteering) {
        let m: Vec<(usize, Vector3<f64>)> = measurements.iter().map(|(j, d)| (*j, *d)).collect();
        match self.agent.step(&m, s) {
            Ok(u) => {
                self.steps += 1;
                self.last_output = Some((k, u));
                if let Err(e) = self
                    .publisher
                    .publish(convert::command_msg(self.clock.stamp(k), &u))
                {
                    self.count("publish_failed");
                    let n = self.number;
                    self.log.warn_limited("publish", LIMIT, || {
                        format!("agent {n}: publishing u at step {k} failed: {e:?}")
                    });
                }
            }
            Err(e) => {
                self.count("rejected_by_controller");
                let n = self.number;
                self.log.warn_limited("rejected", LIMIT, || {
                    format!("agent {n}: the controller refused the inputs of step {k}: {e}")
                });
            }
        }
    }
}

async fn run() -> Result<()> {
    let cl = CommandLine::from_env()?;
    if settings::wants_help(&cl) {
        println!("{}", settings::help(PROGRAM, ABOUT, SPECS));
        return Ok(());
    }
    // the agent selection decides the node names, which select params-file sections: resolve
    // once without the params files' node sections, then again with the names
    let pre = Settings::resolve(SPECS, &cl, &["/**".to_string()])?;
    let selection = match (pre.integer("agent"), pre.string("agents")) {
        (0, "") => {
            return Err(Error::usage(
                "give the agent(s) to host: --agent I or --agents 1..N (see --help)",
            ))
        }
        (i, "") => i.to_string(),
        (0, s) => s.to_string(),
        (_, _) => return Err(Error::usage("give either --agent or --agents, not both")),
    };
    if pre.integer("agent") < 0 {
        return Err(Error::config(format!(
            "unknown agent {}: agents are numbered from 1",
            pre.integer("agent")
        )));
    }
    let formation = load::formation(pre.string("config"))?;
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
    let settings = Settings::resolve(SPECS, &cl, &fqns)?;
    let formation = if settings.string("config") != pre.string("config") {
        load::formation(settings.string("config"))?
    } else {
        formation
    };
    let gains = load::gains(settings.string("gains"), &formation)?;
    let dt = formation.sample_time;
    let clock = StepClock::new(dt);
    let realtime = settings.boolean("realtime");
    let stale_after = settings.double("stale_after");
    if !(stale_after.is_finite() && stale_after > 0.0) {
        return Err(Error::config(format!(
            "stale_after must be > 0 s, got {stale_after}"
        )));
    }
    let mut agents = Vec::new();
    for &i in &numbers {
        agents.push(Agent::from_formation(
            &formation,
            i - 1,
            &gains.controller,
            dt,
        )?);
    }

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    let mut runs = Vec::new();
    let mut nodes = Vec::new();
    let mut steering_sub = None;
    let mut steering_txs = Vec::new();
    for ((agent, &i), (ns, name)) in agents.into_iter().zip(&numbers).zip(&identities) {
        let mut rn = RosNode::new(
            &ctx,
            ns,
            name,
            &cl.ros,
            &settings,
            &[("agent_index", ParamValue::Integer(i as i64))],
        )?;
        if nodes.is_empty() {
            rn.log.info(&env.describe());
        }
        let (tx, rx) = mpsc::unbounded_channel();
        let data_qos = qos::data(realtime, true);
        for nb in agent.neighbours() {
            let j = nb.index;
            let sub = rn.subscription::<Vector3Stamped>(
                &topics::relative_position(i, j + 1),
                data_qos.clone(),
            )?;
            node::forward(sub, tx.clone(), move |r| Input::Measurement(j, r));
        }
        // the steering broadcast: one reader per process (on the first hosted agent's node),
        // fanned out to every hosted agent below
        if steering_sub.is_none() {
            steering_sub = Some(
                rn.subscription::<SteeringCommand>(topics::STEERING, qos::data(realtime, false))?,
            );
        }
        steering_txs.push(tx);
        let publisher =
            rn.publisher::<AccelStamped>(&topics::cmd_accel(i), qos::data(realtime, false))?;
        if settings.boolean("parameter_services") {
            rn.spawn_parameter_services()?;
        }
        rn.log.info(&format!(
            "agent {i} of {}: neighbours [{}], controller order {}, dt {dt} s, {} mode; {}",
            formation.agents(),
            agent
                .neighbours()
                .iter()
                .map(|nb| format!("{} (alpha {})", nb.index + 1, nb.weight))
                .collect::<Vec<_>>()
                .join(", "),
            agent.state().len(),
            if realtime { "real-time" } else { "lockstep" },
            settings.summary()
        ));
        let counters = Arc::new(Mutex::new(Counters::default()));
        let run = AgentRun {
            agent,
            number: i,
            clock,
            publisher,
            log: rn.log.clone(),
            realtime,
            stale_steps: (stale_after / dt).round().max(1.0) as u64,
            pending: BTreeMap::new(),
            next: None,
            latest_steering: None,
            steps: 0,
            last_output: None,
            counters: counters.clone(),
        };
        runs.push((run, rx));
        nodes.push((rn, counters));
    }
    if let Some(sub) = steering_sub {
        node::forward_all(sub, steering_txs, Input::Steering);
    }
    let steps: Vec<Arc<Mutex<u64>>> = numbers.iter().map(|_| Arc::new(Mutex::new(0))).collect();
    for ((mut run, mut rx), steps) in runs.into_iter().zip(steps.iter().cloned()) {
        tokio::spawn(async move {
            while let Some(input) = rx.recv().await {
                run.handle(input);
                *steps.lock().unwrap_or_else(|e| e.into_inner()) = run.steps;
            }
        });
    }
    formation_ros::shutdown_signal().await;
    for ((rn, counters), (&i, steps)) in nodes.iter().zip(numbers.iter().zip(&steps)) {
        let c = counters.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let n = *steps.lock().unwrap_or_else(|e| e.into_inner());
        let stats = serde_json::json!({"agent": i, "steps": n, "counters": c.to_json()});
        rn.log.info(&format!("agent {i}: stopping; stats {stats}"));
    }
    drop(nodes);
    Ok(())
}

fn main() {
    formation_ros::main_with(PROGRAM, run)
}
