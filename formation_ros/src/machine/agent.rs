//! One agent's protocol (agent_node): which inputs complete a step, lateness, the sensor and
//! steering timeouts, and what is counted. The computation itself is
//! `formation_core::agent::Agent::step_available`.
//!
//! **Lockstep.** Agent i computes step k once it holds the measurement of every neighbour and
//! the steering command stamped t_k, in step order, each step once. It *joins* (first step, or
//! after a restart) at the newest complete step once its inputs have been quiet for
//! [`AgentRules::join_quiet`]: the lockstep topics are transient-local with a history, so a
//! restarted agent first receives up to a History depth of old steps, and the plant is waiting
//! for the newest one. The controller state of a (re)started agent is 0.
//!
//! **Real time.** It computes on the newest measurement set that holds every *live* edge, with
//! the latest steering command (zero-order hold); older incomplete sets are overtaken. Fault
//! policies (ARCHITECTURE.md, "Fault policies"):
//! * an edge i<-j whose last sample arrived more than `sensor_timeout` ago is *silent*: its
//!   term is left out of eta_p,i (alpha_ij treated as 0) until a sample arrives again; with
//!   every edge silent the controller keeps running on its own period with eta_p,i = 0,
//!   numbering its steps on from the last one computed. When a sensor returns, the agent
//!   follows the plant's steps again from that sample's step, wherever the own period got
//!   to: the plant's steps are the time base. If the own period had run *ahead* of them (the
//!   plant stalled while the agent ran on), its commands answered steps the plant had not
//!   published (the plant drops those), and the agent's `cmd_accel` stamps go back once, to
//!   the plant's step ([`Reason::OwnPeriodRewound`], said on the log): a plant stall of T
//!   costs the formation T, not 2T of braked commands;
//! * a steering command older than `steering_timeout` (by stamps: measured step minus steering
//!   step, times dt) is replaced by f^F = 0, tau^F = 0, omega^F = 0 and the last q^F, said once
//!   on the log; the fresh commands are followed again as soon as they come.
//!
//! Bad input (unreadable sample, NaN/inf, stamp off the sample grid, wrong frame) is dropped,
//! counted ([`Reason`]) and logged rate-limited; it never reaches the controller.

use std::collections::BTreeMap;

use formation_core::agent::Agent;
use formation_core::pilot::SteeringCommand as CoreSteering;
use formation_msgs::{AccelStamped, SteeringCommand, Vector3Stamped};
use nalgebra::Vector3;

use super::{Action, Health};
use crate::convert::{self, StepClock};
use crate::counters::Counters;
use crate::reason::Reason;

/// At most this many steps of inputs are kept waiting (older ones are discarded, counted).
pub const MAX_PENDING: usize = 256;

/// Lockstep: the plant publishes step k + 1 only once every command of step k is in, so no real
/// sample is ahead of the step an agent is at: samples more than this many steps ahead of it
/// (once joined) are stamps far in the future, dropped and counted; before joining, steps this
/// far apart are told apart by [`bulk`].
pub const LOCKSTEP_WINDOW: u64 = 64;

/// The bulk of a sorted set of steps: split where two consecutive steps are more than
/// [`LOCKSTEP_WINDOW`] apart, the cluster with the most steps (ties: the earliest), as
/// (first, last). The real steps of a lockstep run form one cluster (a transient-local history
/// of up to several hundred contiguous steps after a restart); a stamp far in the future stands
/// alone, so it neither wins the join nor, on overflow, pushes out the real steps.
pub(crate) fn bulk<'a>(keys: impl Iterator<Item = &'a u64>) -> Option<(u64, u64)> {
    let mut best: Option<(u64, u64, usize)> = None;
    let mut cur: Option<(u64, u64, usize)> = None;
    for &k in keys {
        cur = match cur {
            Some((lo, hi, n)) if k - hi <= LOCKSTEP_WINDOW => Some((lo, k, n + 1)),
            Some(c) => {
                if best.is_none_or(|b| c.2 > b.2) {
                    best = Some(c);
                }
                Some((k, k, 1))
            }
            None => Some((k, k, 1)),
        };
    }
    if let Some(c) = cur {
        if best.is_none_or(|b| c.2 > b.2) {
            best = Some(c);
        }
    }
    best.map(|(lo, hi, _)| (lo, hi))
}

/// Real time: a sample may be stamped at most this far (s) ahead of the last computed step plus
/// the wall time elapsed since; further ahead is a stamp far in the future, dropped (it would
/// make every later sample late).
pub const MAX_AHEAD_S: f64 = 1.0;

/// The rules of one agent's loop (from agent_node's validated settings).
#[derive(Debug, Clone, PartialEq)]
pub struct AgentRules {
    /// Real-time mode (else lockstep).
    pub realtime: bool,
    /// Real time: an edge silent for longer than this (s) is dropped from eta_p,i.
    pub sensor_timeout: f64,
    /// Real time: a steering command older than this (s) is replaced (module docs).
    pub steering_timeout: f64,
    /// Lockstep: how long (s) the inputs must be quiet before joining at the newest complete
    /// step.
    pub join_quiet: f64,
    /// Test hook: exit before publishing this step, if this process computed the step before
    /// it (a restarted process that joins at this step runs on).
    pub exit_at_step: Option<u64>,
}

/// An input of the machine.
#[derive(Debug, Clone, PartialEq)]
pub enum AgentInput {
    /// A sample of `agent_<i>/relative_position/agent_<j>`, `from` = j - 1, or why it could not
    /// be read.
    Measurement {
        /// Neighbour index j - 1.
        from: usize,
        /// The sample.
        sample: Result<Vector3Stamped, String>,
    },
    /// A sample of `formation/steering`, with the GUID of the writer that sent it (DDS
    /// `MessageInfo`), when known.
    Steering {
        /// The sample.
        sample: Result<SteeringCommand, String>,
        /// The sending writer's GUID.
        writer: Option<[u8; 16]>,
    },
    /// The number of writers matched to the process's steering reader (discovery), shown on
    /// `/diagnostics`.
    SteeringWriters(usize),
}

/// Two writers whose steering samples arrive within this window (s) are two publishers at once
/// (a restarted pilot's predecessor is silent, so a restart is not flagged).
pub const ACTIVE_WRITER_WINDOW: f64 = 1.0;

/// What the machine asks for, besides publishing a command.
pub type AgentAction = Action<AccelStamped>;

/// Why the agent's process must stop (the test hook).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExitRequest {
    /// The step it stops at.
    pub step: u64,
}

#[derive(Debug, Default, Clone)]
struct Pending {
    measurements: BTreeMap<usize, Vector3<f64>>,
    steering: Option<CoreSteering>,
}

#[derive(Debug, Clone, Copy)]
struct Edge {
    /// Neighbour index (0-based).
    index: usize,
    /// Arrival time of the last valid sample (or of the machine's first input).
    last: Option<f64>,
    silent: bool,
}

/// One agent's loop (module documentation).
#[derive(Debug, Clone)]
pub struct AgentMachine {
    agent: Agent,
    number: usize,
    clock: StepClock,
    rules: AgentRules,
    pending: BTreeMap<u64, Pending>,
    next: Option<u64>,
    latest_steering: Option<(u64, CoreSteering)>,
    steering_timed_out: bool,
    edges: Vec<Edge>,
    first_input: Option<f64>,
    last_input: Option<f64>,
    /// Real time, every edge silent: the next own tick and its step.
    own_tick: Option<(f64, u64)>,
    /// Real time: the timeouts are armed once a step k >= 1 was computed from measurements
    /// (before that, the plant is still warming up on step 0): the time it happened.
    armed: Option<f64>,
    /// Real time: the last step computed from measurements, and when.
    last_compute: Option<(u64, f64)>,
    steps: u64,
    last_output: Option<(u64, Vector3<f64>)>,
    steering_writers: usize,
    active_writers: BTreeMap<[u8; 16], f64>,
    two_steering: bool,
    exit: Option<ExitRequest>,
    counters: Counters,
    /// The counters as they were after the last sample received (see
    /// [`AgentMachine::counters_at_last_input`]).
    at_last_input: Counters,
}

impl AgentMachine {
    /// The loop of `agent` (1-based `number` in messages and logs) at sample time `clock`.
    pub fn new(agent: Agent, number: usize, clock: StepClock, rules: AgentRules) -> Self {
        let edges = agent
            .neighbours()
            .iter()
            .map(|nb| Edge {
                index: nb.index,
                last: None,
                silent: false,
            })
            .collect();
        AgentMachine {
            agent,
            number,
            clock,
            rules,
            pending: BTreeMap::new(),
            next: None,
            latest_steering: None,
            steering_timed_out: false,
            edges,
            first_input: None,
            last_input: None,
            own_tick: None,
            armed: None,
            last_compute: None,
            steps: 0,
            last_output: None,
            steering_writers: 0,
            active_writers: BTreeMap::new(),
            two_steering: false,
            exit: None,
            counters: Counters::default(),
            at_last_input: Counters::default(),
        }
    }

    /// The agent's number (from 1).
    pub fn number(&self) -> usize {
        self.number
    }

    /// Steps computed and published.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The counters as they were right after the last measurement or steering sample was
    /// received. What was counted after it happened while no input came: when the plant and
    /// the pilot stopped (the end of a run), that is the sensor and steering timeouts of the
    /// silence that follows, not faults of the run.
    pub fn counters_at_last_input(&self) -> &Counters {
        &self.at_last_input
    }

    /// Counts an event of the binary's (a failed publish, a skipped viewer write, a test hook).
    pub fn count(&mut self, reason: Reason) {
        self.counters.bump(reason);
    }

    /// The controller state (0 at start).
    pub fn state(&self) -> &nalgebra::DVector<f64> {
        self.agent.state()
    }

    /// The next step to compute, once joined.
    pub fn next_step(&self) -> Option<u64> {
        self.next
    }

    /// Set when the exit hook fired: the process must stop without publishing.
    pub fn exit_request(&self) -> Option<&ExitRequest> {
        self.exit.as_ref()
    }

    /// The edges (neighbour numbers from 1) that are silent now.
    pub fn silent_edges(&self) -> Vec<usize> {
        self.edges
            .iter()
            .filter(|e| e.silent)
            .map(|e| e.index + 1)
            .collect()
    }

    fn drop_input(&mut self, reason: Reason, what: String, out: &mut Vec<AgentAction>) {
        self.counters.bump(reason);
        out.push(Action::warn(
            reason,
            format!("agent {}: dropped {what}", self.number),
        ));
    }

    /// Feeds one input received at `now` (s).
    pub fn on_input(&mut self, now: f64, input: AgentInput) -> Vec<AgentAction> {
        let sample = !matches!(input, AgentInput::SteeringWriters(_));
        let out = self.input(now, input);
        // cloned only when something was counted since the last input
        if sample && self.at_last_input != self.counters {
            self.at_last_input = self.counters.clone();
        }
        out
    }

    fn input(&mut self, now: f64, input: AgentInput) -> Vec<AgentAction> {
        let mut out = Vec::new();
        if self.exit.is_some() {
            return out;
        }
        self.first_input.get_or_insert(now);
        match input {
            AgentInput::Measurement { from, sample } => {
                self.last_input = Some(now);
                self.measurement(now, from, sample, &mut out)
            }
            AgentInput::Steering { sample, writer } => {
                self.last_input = Some(now);
                if sample.is_ok() {
                    if let Some(w) = writer {
                        self.steering_writer(now, w, &mut out);
                    }
                }
                self.steering(sample, &mut out)
            }
            AgentInput::SteeringWriters(n) => {
                self.steering_writers = n;
                return out;
            }
        }
        if self.pending.len() > MAX_PENDING {
            // a set outside the bulk of the steps goes first (a stamp far ahead), else the
            // oldest: the step the plant waits for is the newest of the bulk
            let (lo, hi) = bulk(self.pending.keys()).unwrap_or((0, u64::MAX));
            let victim = self
                .pending
                .keys()
                .copied()
                .find(|k| *k < lo || *k > hi)
                .or_else(|| self.pending.keys().next().copied());
            if let Some(k) = victim {
                self.pending.remove(&k);
                self.counters.bump(Reason::IncompleteSetDiscarded);
                out.push(Action::warn(
                    Reason::IncompleteSetDiscarded,
                    format!(
                        "agent {}: discarded the incomplete input set of step {k} (too many pending)",
                        self.number
                    ),
                ));
            }
        }
        out
    }

    fn measurement(
        &mut self,
        now: f64,
        from: usize,
        sample: Result<Vector3Stamped, String>,
        out: &mut Vec<AgentAction>,
    ) {
        let j = from + 1;
        let i = self.number;
        let m = match sample {
            Ok(m) => m,
            Err(e) => {
                return self.drop_input(
                    Reason::MeasurementUnreadable,
                    format!("an unreadable measurement from agent {j}: {e}"),
                    out,
                )
            }
        };
        let Some(k) = self.clock.step_of(&m.header.stamp) else {
            return self.drop_input(
                Reason::MeasurementOffGrid,
                format!(
                    "a measurement from agent {j} stamped {:?}, off the sample grid",
                    m.header.stamp
                ),
                out,
            );
        };
        let d = match convert::measurement(&m) {
            Ok(d) => d,
            Err(e) => {
                return self.drop_input(
                    Reason::MeasurementInvalid,
                    format!("measurement delta_{i}{j} at step {k}: {e}"),
                    out,
                )
            }
        };
        if !self.rules.realtime && self.next.is_some_and(|n| k > n + LOCKSTEP_WINDOW) {
            return self.drop_input(
                Reason::MeasurementFuture,
                format!("measurement delta_{i}{j} stamped step {k}, far ahead of the lockstep"),
                out,
            );
        }
        if self.rules.realtime && self.ahead_of_stream(now, k) {
            return self.drop_input(
                Reason::MeasurementFuture,
                format!("measurement delta_{i}{j} stamped step {k}, ahead of the stream"),
                out,
            );
        }
        let Some(e) = self.edges.iter().position(|e| e.index == from) else {
            return self.drop_input(
                Reason::MeasurementInvalid,
                format!("a measurement from agent {j}, not a neighbour"),
                out,
            );
        };
        // a valid sample: the edge is alive
        self.edges[e].last = Some(now);
        if self.edges[e].silent {
            self.edges[e].silent = false;
            if self.own_tick.take().is_some() {
                // the plant's steps are the time base: follow them again from this sample,
                // whether the own period ran behind them (the sensors were cut, the plant ran
                // on) or ahead of them (the plant stalled: the own period answered steps it
                // never published, and waiting for it to catch up would leave it without a
                // command, braked, for as long again)
                self.next = None;
                self.pending.clear();
                if let Some((l, _)) = self.last_output.filter(|(l, _)| *l >= k) {
                    self.counters.bump(Reason::OwnPeriodRewound);
                    out.push(Action::info(format!(
                        "agent {i}: sensor {i}<-{j} returned at step {k}, behind the own period's step {l} (the plant stalled): following the plant's steps again from step {k}"
                    )));
                }
            }
            self.counters.bump(Reason::SensorRecovered);
            out.push(Action::info(format!(
                "agent {i}: sensor {i}<-{j} delivers again (step {k}): its edge is back in eta"
            )));
        }
        if self.next.is_some_and(|n| k < n) {
            if self.next == Some(k + 1) && k == 0 {
                // the plant repeats step 0 while it warms up in real time (its reader may have
                // matched after the first answer): answer again, unchanged
                self.counters.bump(Reason::MeasurementRepeated);
                if let Some((lk, u)) = self.last_output {
                    if lk == k {
                        out.push(Action::Publish(convert::command_msg(
                            self.clock.stamp(k),
                            &u,
                        )));
                    }
                }
                return;
            }
            let stalled = self
                .last_compute
                .is_none_or(|(_, t)| now - t > self.rules.sensor_timeout);
            if !self.rules.realtime && self.next.is_some_and(|n| k + LOCKSTEP_WINDOW < n) {
                // lockstep: joined at a stamp far ahead that arrived before the real steps
                // (nothing but such a stamp can put an agent that far ahead of the plant):
                // count it as such, and join again from state 0
                self.lockstep_rejoin(k, out);
            } else if !(self.rules.realtime && stalled) {
                self.counters.bump(Reason::MeasurementLate);
                return;
            }
            // real time, nothing computed for a while and only "late" samples: the stream
            // restarted (a new plant) or the agent ran ahead on its own period
            out.push(Action::info(format!(
                "agent {i}: resynchronising to the measurement stream at step {k}"
            )));
            self.next = None;
            self.pending.clear();
        }
        let p = self.pending.entry(k).or_default();
        if p.measurements.insert(from, d).is_some() {
            if self.rules.realtime && k == 0 && self.next.is_none() {
                // the plant's warm-up repeat of step 0 (above), arrived while this agent still
                // waits to compute step 0 (for its steering, say): the same sample again
                self.counters.bump(Reason::MeasurementRepeated);
            } else {
                self.drop_input(
                    Reason::MeasurementDuplicate,
                    format!(
                        "the earlier measurement delta_{i}{j} of step {k} (a second sample of that edge and step replaced it)"
                    ),
                    out,
                );
            }
        }
        self.advance(now, out);
    }

    /// Lockstep: the agent joined (and computed) at a stamp far ahead of the real steps, which
    /// now arrive: that step's inputs are counted as far in the future, the controller state
    /// goes back to 0 and the agent joins again at the real steps.
    fn lockstep_rejoin(&mut self, k: u64, out: &mut Vec<AgentAction>) {
        let wrong = self.next.map_or(0, |n| n.saturating_sub(1));
        for _ in 0..self.edges.len() {
            self.counters.bump(Reason::MeasurementFuture);
        }
        self.counters.bump(Reason::SteeringFuture);
        self.agent.reset();
        self.next = None;
        self.last_output = None;
        self.pending
            .retain(|&p, _| p + LOCKSTEP_WINDOW >= k && p <= k + LOCKSTEP_WINDOW);
        out.push(Action::warn_once(format!(
            "agent {}: had joined at step {wrong}, far ahead of the step {k} now arriving: joining again (controller state 0)",
            self.number
        )));
    }

    /// Real time: whether step k is further ahead of the last computed step than the wall time
    /// since allows (plus [`MAX_AHEAD_S`]).
    fn ahead_of_stream(&self, now: f64, k: u64) -> bool {
        let Some((lk, t)) = self.last_compute else {
            return false;
        };
        let dt = self.clock.dt();
        let allowed = lk as f64 + ((now - t).max(0.0) + MAX_AHEAD_S) / dt;
        k as f64 > allowed
    }

    /// Tracks which writers steer: two active at once is an unexpected publisher.
    fn steering_writer(&mut self, now: f64, writer: [u8; 16], out: &mut Vec<AgentAction>) {
        self.active_writers.insert(writer, now);
        self.active_writers
            .retain(|_, t| now - *t <= ACTIVE_WRITER_WINDOW);
        let n = self.active_writers.len();
        if n > 1 && !self.two_steering {
            self.two_steering = true;
            self.counters.bump(Reason::UnexpectedSteeringPublisher);
            out.push(Action::warn_once(format!(
                "agent {}: {n} writers publish on the steering topic at once: someone besides the pilot is steering (writers {}); their commands are accepted like the pilot's: DDS Security is what authenticates the pilot",
                self.number,
                self.active_writers
                    .keys()
                    .map(|w| w.iter().map(|b| format!("{b:02x}")).collect::<String>())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        } else if n <= 1 && self.two_steering {
            self.two_steering = false;
            out.push(Action::info(format!(
                "agent {}: one writer on the steering topic again",
                self.number
            )));
        }
    }

    fn steering(&mut self, sample: Result<SteeringCommand, String>, out: &mut Vec<AgentAction>) {
        let m = match sample {
            Ok(m) => m,
            Err(e) => {
                return self.drop_input(
                    Reason::SteeringUnreadable,
                    format!("an unreadable steering command: {e}"),
                    out,
                )
            }
        };
        let Some(k) = self.clock.step_of(&m.header.stamp) else {
            return self.drop_input(
                Reason::SteeringOffGrid,
                format!(
                    "a steering command stamped {:?}, off the sample grid",
                    m.header.stamp
                ),
                out,
            );
        };
        let s = match convert::steering(&m) {
            Ok(s) => s,
            Err(e) => {
                return self.drop_input(
                    Reason::SteeringInvalid,
                    format!("steering command at step {k}: {e}"),
                    out,
                )
            }
        };
        if self.rules.realtime {
            if self.ahead_of_stream(self.last_input.unwrap_or(0.0), k.saturating_sub(1)) {
                return self.drop_input(
                    Reason::SteeringFuture,
                    format!("a steering command stamped step {k}, ahead of the stream"),
                    out,
                );
            }
            if self.latest_steering.is_none_or(|(lk, _)| k >= lk) {
                self.latest_steering = Some((k, s));
            } else {
                self.counters.bump(Reason::SteeringLate);
            }
            return;
        }
        if self.next.is_some_and(|n| k + LOCKSTEP_WINDOW < n) {
            self.lockstep_rejoin(k, out);
        }
        if self.next.is_some_and(|n| k < n) {
            self.counters.bump(Reason::SteeringLate);
            return;
        }
        if self.next.is_some_and(|n| k > n + LOCKSTEP_WINDOW) {
            return self.drop_input(
                Reason::SteeringFuture,
                format!("a steering command stamped step {k}, far ahead of the lockstep"),
                out,
            );
        }
        let p = self.pending.entry(k).or_default();
        if p.steering.replace(s).is_some() {
            self.counters.bump(Reason::SteeringDuplicate);
        }
        let now = self.last_input.unwrap_or(0.0);
        self.advance(now, out);
    }

    /// Wakes the machine at `now` (s): timeouts, the lockstep join, the real-time own tick.
    pub fn on_tick(&mut self, now: f64) -> Vec<AgentAction> {
        let mut out = Vec::new();
        if self.exit.is_some() {
            return out;
        }
        if self.rules.realtime {
            self.check_edges(now, &mut out);
            self.advance(now, &mut out);
            if let Some((t, k)) = self.own_tick {
                if now >= t && self.edges.iter().all(|e| e.silent) {
                    self.compute(k, &BTreeMap::new(), &mut out);
                    self.own_tick = Some((t + self.clock.dt(), k + 1));
                }
            }
        } else {
            self.advance(now, &mut out);
        }
        out
    }

    /// When the machine next wants [`AgentMachine::on_tick`] (s), if at all.
    pub fn poll_timeout(&self) -> Option<f64> {
        if self.exit.is_some() {
            return None;
        }
        if self.rules.realtime {
            let edge = self
                .edges
                .iter()
                .filter(|e| !e.silent && self.armed.is_some())
                .filter_map(|e| e.last.or(self.armed))
                .map(|t| t + self.rules.sensor_timeout)
                .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t))));
            let own = self.own_tick.map(|(t, _)| t);
            match (edge, own) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            }
        } else if self.next.is_none() && !self.pending.is_empty() {
            self.last_input.map(|t| t + self.rules.join_quiet)
        } else {
            None
        }
    }

    fn check_edges(&mut self, now: f64, out: &mut Vec<AgentAction>) {
        let Some(first) = self.armed else {
            return;
        };
        let i = self.number;
        let mut newly = false;
        for e in &mut self.edges {
            let last = e.last.unwrap_or(first);
            if !e.silent && now - last > self.rules.sensor_timeout {
                e.silent = true;
                newly = true;
                self.counters.bump(Reason::SensorTimeout);
                out.push(Action::warn_once(format!(
                    "agent {i}: sensor {i}<-{} silent for {:.3} s (> sensor_timeout {} s) after step {}: its edge is dropped from eta until it returns",
                    e.index + 1,
                    now - last,
                    self.rules.sensor_timeout,
                    self.next.map_or(0, |n| n.saturating_sub(1))
                )));
            }
        }
        if newly && self.edges.iter().all(|e| e.silent) && self.own_tick.is_none() {
            let k = self
                .next
                .or_else(|| self.pending.keys().next_back().map(|k| k + 1))
                .unwrap_or(0);
            self.own_tick = Some((now, k));
            out.push(Action::warn_once(format!(
                "agent {i}: every sensor is silent: the controller runs on its own period with eta = 0"
            )));
        }
    }

    fn complete(&self, k: u64) -> bool {
        self.pending.get(&k).is_some_and(|p| {
            if self.rules.realtime {
                self.edges
                    .iter()
                    .filter(|e| !e.silent)
                    .all(|e| p.measurements.contains_key(&e.index))
                    && !p.measurements.is_empty()
            } else {
                p.measurements.len() == self.edges.len() && p.steering.is_some()
            }
        })
    }

    fn advance(&mut self, now: f64, out: &mut Vec<AgentAction>) {
        if self.rules.realtime {
            return self.advance_realtime(out);
        }
        if self.next.is_none() {
            // join at the newest complete step, once the inputs have been quiet
            let quiet = self
                .last_input
                .is_some_and(|t| now - t >= self.rules.join_quiet);
            if !quiet {
                return;
            }
            let Some((lo, hi)) = bulk(self.pending.keys()) else {
                return;
            };
            let Some(k) = self
                .pending
                .range(lo..=hi)
                .rev()
                .map(|(k, _)| *k)
                .find(|&k| self.complete(k))
            else {
                return;
            };
            // older sets are history; sets beyond the window are stamps far in the future:
            // dropped, and counted per sample
            let far: Vec<u64> = self
                .pending
                .range(k + LOCKSTEP_WINDOW + 1..)
                .map(|(p, _)| *p)
                .collect();
            for p in far {
                if let Some(set) = self.pending.remove(&p) {
                    for _ in 0..set.measurements.len() {
                        self.counters.bump(Reason::MeasurementFuture);
                    }
                    if set.steering.is_some() {
                        self.counters.bump(Reason::SteeringFuture);
                    }
                    out.push(Action::warn(
                        Reason::MeasurementFuture,
                        format!(
                            "agent {}: dropped the inputs stamped step {p}, far ahead of the lockstep (joining at step {k})",
                            self.number
                        ),
                    ));
                }
            }
            self.pending.retain(|&p, _| p >= k);
            self.next = Some(k);
            if k > 0 {
                out.push(Action::info(format!(
                    "agent {}: joining the lockstep at step {k} (controller state 0)",
                    self.number
                )));
            }
        }
        while let Some(n) = self.next {
            if !self.complete(n) || self.exit.is_some() {
                break;
            }
            let p = self.pending.remove(&n).unwrap_or_default();
            let s = p.steering.unwrap_or_default();
            self.compute_with(n, &p.measurements, &s, out);
        }
    }

    fn advance_realtime(&mut self, out: &mut Vec<AgentAction>) {
        let Some(k) = self
            .pending
            .keys()
            .rev()
            .copied()
            .find(|&k| self.complete(k))
        else {
            return;
        };
        // everything older is overtaken
        while let Some((&old, _)) = self.pending.first_key_value() {
            if old >= k {
                break;
            }
            self.pending.pop_first();
            self.counters.bump(Reason::IncompleteSetOvertaken);
        }
        let p = self.pending.remove(&k).unwrap_or_default();
        self.compute(k, &p.measurements, out);
    }

    /// Real time: computes step k with the latest steering command (or its timeout fallback).
    fn compute(
        &mut self,
        k: u64,
        measurements: &BTreeMap<usize, Vector3<f64>>,
        out: &mut Vec<AgentAction>,
    ) {
        if self
            .latest_steering
            .is_some_and(|(sk, _)| sk as f64 > k as f64 + MAX_AHEAD_S / self.clock.dt())
        {
            // held a command stamped far ahead of the measurements: it would never time out
            self.latest_steering = None;
            self.counters.bump(Reason::SteeringFuture);
            out.push(Action::warn(
                Reason::SteeringFuture,
                format!(
                    "agent {}: dropped a steering command stamped far ahead of the measurements (step {k})",
                    self.number
                ),
            ));
        }
        let Some((sk, s)) = self.latest_steering else {
            self.counters.bump(Reason::NoSteeringYet);
            return;
        };
        let age = k.saturating_sub(sk) as f64 * self.clock.dt();
        let s = if age > self.rules.steering_timeout {
            self.counters.bump(Reason::SteeringTimeout);
            if !self.steering_timed_out {
                self.steering_timed_out = true;
                out.push(Action::warn_once(format!(
                    "agent {}: the steering command (step {sk}) is {age:.3} s old at step {k} (> steering_timeout {} s): holding q^F with f^F = 0, tau^F = 0 until the pilot returns",
                    self.number, self.rules.steering_timeout
                )));
            }
            CoreSteering {
                f: Vector3::zeros(),
                tau: Vector3::zeros(),
                omega: Vector3::zeros(),
                q: s.q,
            }
        } else {
            if self.steering_timed_out {
                self.steering_timed_out = false;
                out.push(Action::info(format!(
                    "agent {}: steering commands again (step {sk} at step {k}): following the pilot",
                    self.number
                )));
            }
            s
        };
        self.compute_with(k, measurements, &s, out);
    }

    fn compute_with(
        &mut self,
        k: u64,
        measurements: &BTreeMap<usize, Vector3<f64>>,
        s: &CoreSteering,
        out: &mut Vec<AgentAction>,
    ) {
        if self.rules.exit_at_step == Some(k) && self.last_output.is_some_and(|(lk, _)| lk + 1 == k)
        {
            self.exit = Some(ExitRequest { step: k });
            out.push(Action::warn_once(format!(
                "agent {}: test: exiting at step {k} before publishing it (--exit-at-step)",
                self.number
            )));
            return;
        }
        let m: Vec<(usize, Vector3<f64>)> = measurements.iter().map(|(j, d)| (*j, *d)).collect();
        if m.len() < self.edges.len() {
            self.counters.bump(Reason::StepWithoutEdge);
        }
        match self.agent.step_available(&m, s) {
            Ok(u) => {
                self.steps += 1;
                self.last_output = Some((k, u));
                if self.rules.realtime && !m.is_empty() {
                    self.last_compute = Some((k, self.last_input.unwrap_or(0.0)));
                    if k >= 1 && self.armed.is_none() {
                        self.armed = self.last_input;
                    }
                }
                self.next = Some(k + 1);
                out.push(Action::Publish(convert::command_msg(
                    self.clock.stamp(k),
                    &u,
                )));
            }
            Err(e) => {
                self.counters.bump(Reason::ControllerRejected);
                self.next = Some(k + 1);
                out.push(Action::warn(
                    Reason::ControllerRejected,
                    format!(
                        "agent {}: the controller refused the inputs of step {k}: {e}",
                        self.number
                    ),
                ));
            }
        }
    }

    /// The agent's health at `now` (s): silent edges and a timed-out steering command make it
    /// degraded; the values are the input ages and the step.
    pub fn health(&self, now: f64) -> Health {
        let i = self.number;
        let mut values = vec![("agent".to_string(), i.to_string())];
        values.push(("steps".to_string(), self.steps.to_string()));
        if let Some(n) = self.next {
            values.push(("next_step".to_string(), n.to_string()));
        }
        for e in &self.edges {
            let age = e
                .last
                .map_or("never".to_string(), |t| format!("{:.3}", now - t));
            values.push((format!("age_s sensor {i}<-{}", e.index + 1), age));
        }
        if let Some((sk, _)) = self.latest_steering {
            values.push(("steering_step".to_string(), sk.to_string()));
        }
        values.push((
            "steering_writers_matched".to_string(),
            self.steering_writers.to_string(),
        ));
        values.push((
            "steering_writers_active".to_string(),
            self.active_writers
                .values()
                .filter(|t| now - **t <= ACTIVE_WRITER_WINDOW)
                .count()
                .to_string(),
        ));
        let mut problems = Vec::new();
        let silent = self.silent_edges();
        if !silent.is_empty() {
            problems.push(format!(
                "sensors {} silent",
                silent
                    .iter()
                    .map(|j| format!("{i}<-{j}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        if self.steering_timed_out {
            problems.push("steering command timed out".to_string());
        }
        if self.two_steering {
            problems.push("several writers publish on the steering topic".to_string());
        }
        Health {
            degraded: (!problems.is_empty()).then(|| problems.join("; ")),
            values,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::agent::Neighbour;
    use formation_core::lti::Controller;
    use formation_msgs::Time;
    use nalgebra::DMatrix;

    const DT: f64 = 0.01;

    fn agent() -> Agent {
        // agent 1 measures agents 2 and 3, SISO first-order controller
        let c = Controller::new(
            DMatrix::from_row_slice(1, 1, &[-1.0]),
            DMatrix::from_row_slice(1, 1, &[1.0]),
            DMatrix::from_row_slice(1, 1, &[2.0]),
            DMatrix::from_row_slice(1, 1, &[-3.0]),
            "test",
        )
        .unwrap();
        let nb = vec![
            Neighbour {
                index: 1,
                weight: 1.0,
                shape: Vector3::zeros(),
            },
            Neighbour {
                index: 2,
                weight: 1.0,
                shape: Vector3::zeros(),
            },
        ];
        Agent::new(0, 2, Vector3::zeros(), nb, &c, DT).unwrap()
    }

    fn rules(realtime: bool) -> AgentRules {
        AgentRules {
            realtime,
            // 4.5 periods: no ties between sample times and deadlines in these tests
            sensor_timeout: 4.5 * DT,
            steering_timeout: 4.5 * DT,
            join_quiet: 0.02,
            exit_at_step: None,
        }
    }

    fn machine(realtime: bool) -> AgentMachine {
        AgentMachine::new(agent(), 1, StepClock::new(DT), rules(realtime))
    }

    fn meas(from: usize, k: u64, x: f64) -> AgentInput {
        AgentInput::Measurement {
            from,
            sample: Ok(convert::measurement_msg(
                StepClock::new(DT).stamp(k),
                &Vector3::new(x, 0.0, 0.0),
            )),
        }
    }

    fn steer(k: u64, f: f64) -> AgentInput {
        let s = CoreSteering {
            f: Vector3::new(f, 0.0, 0.0),
            ..CoreSteering::default()
        };
        AgentInput::Steering {
            sample: Ok(convert::steering_msg(StepClock::new(DT).stamp(k), &s)),
            writer: Some([1; 16]),
        }
    }

    fn published(actions: &[AgentAction]) -> Vec<(u64, f64)> {
        let c = StepClock::new(DT);
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Publish(m) => Some((c.step_of(&m.header.stamp).unwrap(), m.accel.linear.x)),
                _ => None,
            })
            .collect()
    }

    fn feed(m: &mut AgentMachine, now: f64, inputs: Vec<AgentInput>) -> Vec<AgentAction> {
        let mut out = Vec::new();
        for i in inputs {
            out.extend(m.on_input(now, i));
        }
        out
    }

    #[test]
    fn lockstep_joins_after_the_quiet_period_and_computes_in_order() {
        let mut m = machine(false);
        let out = feed(
            &mut m,
            0.0,
            vec![meas(1, 0, 0.1), meas(2, 0, 0.2), steer(0, 0.0)],
        );
        assert!(
            published(&out).is_empty(),
            "joins only after the quiet period"
        );
        assert_eq!(m.poll_timeout(), Some(0.02));
        let out = m.on_tick(0.02);
        assert_eq!(published(&out).len(), 1);
        // step 2 before step 1: held until step 1 completes, then both in order
        let out = feed(
            &mut m,
            0.03,
            vec![meas(1, 2, 0.0), meas(2, 2, 0.0), steer(2, 0.0)],
        );
        assert!(published(&out).is_empty());
        let out = feed(
            &mut m,
            0.04,
            vec![meas(1, 1, 0.0), steer(1, 0.0), meas(2, 1, 0.0)],
        );
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![1, 2]
        );
        // a late and a duplicate sample are counted, not used
        feed(
            &mut m,
            0.05,
            vec![meas(1, 1, 0.0), meas(1, 3, 0.0), meas(1, 3, 0.0)],
        );
        assert_eq!(m.counters().get(Reason::MeasurementLate), 1);
        assert_eq!(m.counters().get(Reason::MeasurementDuplicate), 1);
        assert_eq!(m.steps(), 3);
    }

    /// A restarted agent receives a History depth of old steps first: it joins at the newest
    /// complete one, with state 0, and answers it (the plant is waiting for it).
    #[test]
    fn a_restarted_agent_joins_at_the_newest_step_with_state_zero() {
        let mut m = machine(false);
        let mut inputs = Vec::new();
        for k in 485..=500 {
            inputs.extend([meas(1, k, 1.0), meas(2, k, 1.0), steer(k, 0.0)]);
        }
        // step 500's last sample comes just after 499 is complete
        let out = feed(&mut m, 1.0, inputs);
        assert!(published(&out).is_empty());
        let out = m.on_tick(1.0 + 0.02);
        let p = published(&out);
        assert_eq!(p.len(), 1, "{out:?}");
        assert_eq!(p[0].0, 500);
        // xi = 0: u = H eta = -3 * (1 + 1)
        assert_eq!(p[0].1, -6.0);
        assert!(out.iter().any(|a| matches!(a, Action::Log { text, .. } if text.contains("joining the lockstep at step 500"))));
    }

    #[test]
    fn the_exit_hook_fires_only_for_a_process_that_computed_the_step_before() {
        let mut r = rules(false);
        r.exit_at_step = Some(2);
        let mut m = AgentMachine::new(agent(), 1, StepClock::new(DT), r.clone());
        feed(
            &mut m,
            0.0,
            vec![meas(1, 0, 0.0), meas(2, 0, 0.0), steer(0, 0.0)],
        );
        m.on_tick(0.1);
        feed(
            &mut m,
            0.1,
            vec![meas(1, 1, 0.0), meas(2, 1, 0.0), steer(1, 0.0)],
        );
        let out = feed(
            &mut m,
            0.2,
            vec![meas(1, 2, 0.0), meas(2, 2, 0.0), steer(2, 0.0)],
        );
        assert!(published(&out).is_empty());
        assert_eq!(m.exit_request(), Some(&ExitRequest { step: 2 }));
        // the restarted process joins at 2 and runs on
        let mut m = AgentMachine::new(agent(), 1, StepClock::new(DT), r);
        feed(
            &mut m,
            0.3,
            vec![meas(1, 2, 0.0), meas(2, 2, 0.0), steer(2, 0.0)],
        );
        let out = m.on_tick(0.4);
        assert_eq!(published(&out).len(), 1);
        assert!(m.exit_request().is_none());
    }

    #[test]
    fn bad_samples_are_dropped_and_counted_by_reason() {
        let mut m = machine(false);
        let c = StepClock::new(DT);
        let mut nan = convert::measurement_msg(c.stamp(0), &Vector3::zeros());
        nan.vector.x = f64::NAN;
        let mut off = convert::measurement_msg(c.stamp(0), &Vector3::zeros());
        off.header.stamp = Time::new(0, 1234);
        let out = feed(
            &mut m,
            0.0,
            vec![
                AgentInput::Measurement {
                    from: 1,
                    sample: Err("truncated".into()),
                },
                AgentInput::Measurement {
                    from: 1,
                    sample: Ok(nan),
                },
                AgentInput::Measurement {
                    from: 2,
                    sample: Ok(off),
                },
                AgentInput::Steering {
                    sample: Err("bad".into()),
                    writer: None,
                },
            ],
        );
        assert_eq!(m.counters().get(Reason::MeasurementUnreadable), 1);
        assert_eq!(m.counters().get(Reason::MeasurementInvalid), 1);
        assert_eq!(m.counters().get(Reason::MeasurementOffGrid), 1);
        assert_eq!(m.counters().get(Reason::SteeringUnreadable), 1);
        assert_eq!(out.len(), 4, "one rate-limited warning each");
        assert!(published(&out).is_empty());
    }

    #[test]
    fn realtime_computes_on_each_complete_set_with_the_latest_steering() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(0, 0.5)]);
        let out = feed(&mut m, 0.001, vec![meas(1, 1, 0.0), meas(2, 1, 0.0)]);
        // eta = 0, xi = 0: u = f^F
        assert_eq!(published(&out), vec![(1, 0.5)]);
        // set 2 incomplete, set 3 complete: 2 is overtaken
        let out = feed(
            &mut m,
            0.02,
            vec![meas(1, 2, 0.0), meas(1, 3, 0.0), meas(2, 3, 0.0)],
        );
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![3]
        );
        assert_eq!(m.counters().get(Reason::IncompleteSetOvertaken), 1);
    }

    /// Real time: the plant repeats step 0 while it warms up; a repeat that arrives before the
    /// agent computed step 0 (it waits for its steering) is counted as repeated, not as a
    /// duplicate; a second sample of a later step from the same edge is a duplicate, counted and
    /// reported.
    #[test]
    fn a_step_0_repeat_before_the_first_step_is_not_a_duplicate() {
        let mut m = machine(true);
        let out = feed(&mut m, 0.0, vec![meas(1, 0, 0.0), meas(1, 0, 0.0)]);
        assert!(published(&out).is_empty());
        assert_eq!(m.counters().get(Reason::MeasurementRepeated), 1);
        assert_eq!(m.counters().get(Reason::MeasurementDuplicate), 0);
        let out = feed(&mut m, 0.001, vec![steer(0, 0.5), meas(2, 0, 0.0)]);
        assert_eq!(published(&out), vec![(0, 0.5)]);
        let out = feed(&mut m, 0.011, vec![meas(1, 1, 0.0), meas(1, 1, 0.0)]);
        assert_eq!(m.counters().get(Reason::MeasurementDuplicate), 1);
        assert!(
            out.iter().any(|a| matches!(a, Action::Log { text, .. }
                if text.contains("the earlier measurement delta_12 of step 1 (a second sample"))),
            "{out:?}"
        );
        assert_eq!(m.counters().get(Reason::MeasurementRepeated), 1);
    }

    /// Edge 1<-3 goes silent: after sensor_timeout the agent computes with edge 1<-2 alone
    /// (counted), and takes 1<-3 back when it returns.
    #[test]
    fn a_silent_sensor_is_dropped_after_its_timeout_and_taken_back() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(0, 0.0)]);
        let mut t = 0.0;
        for k in 1..=3 {
            t = k as f64 * DT;
            let out = feed(
                &mut m,
                t,
                vec![steer(k - 1, 0.0), meas(1, k, 1.0), meas(2, k, 1.0)],
            );
            assert_eq!(published(&out).len(), 1);
        }
        // from step 4 on, only 1<-2 delivers
        let mut computed = Vec::new();
        for k in 4..=12 {
            t = k as f64 * DT;
            let mut out = m.on_tick(t);
            out.extend(feed(&mut m, t, vec![steer(k - 1, 0.0), meas(1, k, 1.0)]));
            computed.extend(published(&out));
        }
        assert_eq!(m.silent_edges(), vec![3]);
        assert_eq!(m.counters().get(Reason::SensorTimeout), 1);
        // silent from 0.03; detected at the tick of 0.08 (0.05 s > 0.045 s): the newest
        // pending set (7) is computed at once with 1<-2 alone, the earlier ones overtaken
        let steps: Vec<u64> = computed.iter().map(|p| p.0).collect();
        assert_eq!(steps, vec![7, 8, 9, 10, 11, 12], "{computed:?}");
        assert!(m.counters().get(Reason::StepWithoutEdge) >= 4);
        assert!(m.health(t).degraded.unwrap().contains("1<-3"));
        // it returns
        let out = feed(&mut m, t + DT, vec![meas(1, 13, 1.0), meas(2, 13, 1.0)]);
        assert_eq!(published(&out).len(), 1);
        assert!(m.silent_edges().is_empty());
        assert_eq!(m.counters().get(Reason::SensorRecovered), 1);
        assert!(m.health(t + DT).degraded.is_none());
    }

    /// The end of a run: the plant and the pilot stop, and the timeouts that follow are
    /// counted, but not in the counters as of the last input; a later input takes them in.
    #[test]
    fn counters_at_last_input_leave_out_the_silence_after_it() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(0, 0.0)]);
        let mut t = 0.0;
        for k in 1..=3 {
            t = k as f64 * DT;
            feed(
                &mut m,
                t,
                vec![steer(k - 1, 0.0), meas(1, k, 1.0), meas(2, k, 1.0)],
            );
        }
        assert_eq!(m.counters_at_last_input(), m.counters());
        // every input stops at 0.03 s
        while t < 0.2 {
            t += 0.001;
            if m.poll_timeout().is_some_and(|d| t >= d) {
                m.on_tick(t);
            }
        }
        assert_eq!(m.counters().get(Reason::SensorTimeout), 2);
        // counted at every step of the agent's own period since
        assert!(m.counters().get(Reason::SteeringTimeout) >= 1);
        let before = m.counters_at_last_input();
        assert_eq!(before.get(Reason::SensorTimeout), 0);
        assert_eq!(before.get(Reason::SteeringTimeout), 0);
        assert_eq!(before.faults(), 0, "{before:?}");
        // the writer count is not a sample: nothing moves
        m.on_input(t, AgentInput::SteeringWriters(1));
        assert_eq!(m.counters_at_last_input().get(Reason::SensorTimeout), 0);
        // a sample after the silence: what was counted during it is now before the last input
        feed(&mut m, t, vec![meas(1, 20, 1.0)]);
        assert_eq!(m.counters_at_last_input().get(Reason::SensorTimeout), 2);
        assert_eq!(m.counters_at_last_input(), m.counters());
    }

    #[test]
    fn every_sensor_silent_runs_the_controller_on_its_own_period() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(0, 0.25)]);
        feed(&mut m, 0.01, vec![meas(1, 1, 0.0), meas(2, 1, 0.0)]);
        let mut outs = Vec::new();
        let mut t = 0.01;
        while t < 0.2 {
            t += 0.001;
            if m.poll_timeout().is_some_and(|d| t >= d) {
                outs.extend(m.on_tick(t));
            }
        }
        let p = published(&outs);
        assert!(p.len() >= 10, "{p:?}");
        assert!(
            p.windows(2).all(|w| w[1].0 == w[0].0 + 1),
            "consecutive steps {p:?}"
        );
        assert_eq!(m.silent_edges(), vec![2, 3]);
    }

    /// The plant stalls for 0.1 s (a loaded machine): the agent runs on its own period, ahead
    /// of the plant's steps; when the plant's samples return (for steps the own period already
    /// answered), the agent follows the plant's steps again at once: the stamps go back once,
    /// to the returning step, and every step from there is computed from the measurements (no
    /// dead time in which the plant would brake the agent), said and counted once.
    #[test]
    fn sensors_back_behind_the_own_period_follow_the_plant_steps_at_once() {
        let mut m = machine(true);
        let mut p = Vec::new();
        p.extend(published(&feed(&mut m, 0.0, vec![steer(0, 0.25)])));
        for k in 1..=20u64 {
            let t = k as f64 * DT;
            p.extend(published(&feed(
                &mut m,
                t,
                vec![steer(k - 1, 0.25), meas(1, k, 0.1), meas(2, k, 0.2)],
            )));
        }
        // silence from 0.2 s to 0.3 s: own ticks from 0.245 s
        let mut t = 0.2;
        while t < 0.3 {
            t += 0.001;
            if m.poll_timeout().is_some_and(|d| t >= d) {
                p.extend(published(&m.on_tick(t)));
            }
        }
        let own_last = p.last().unwrap().0;
        assert!(own_last > 21, "the own period ran: {p:?}");
        // the plant resumes where it stalled: steps 21.. arrive, behind the own period
        let mut logs = Vec::new();
        for k in 21..=own_last + 3 {
            let state = m.state().clone();
            let out = feed(
                &mut m,
                0.3 + (k - 21) as f64 * DT,
                vec![steer(k - 1, 0.25), meas(1, k, 0.1), meas(2, k, 0.2)],
            );
            logs.extend(out.iter().filter_map(|a| match a {
                Action::Log { text, .. } => Some(text.clone()),
                _ => None,
            }));
            let now: Vec<u64> = published(&out).iter().map(|x| x.0).collect();
            assert_eq!(now, vec![k], "step {k} answered at once, once");
            assert_ne!(m.state(), &state, "the state is updated at step {k}");
        }
        let steps: Vec<u64> = p.iter().map(|x| x.0).collect();
        assert!(
            steps.windows(2).all(|w| w[1] > w[0]),
            "in order up to the stall: {steps:?}"
        );
        assert_eq!(m.counters().get(Reason::OwnPeriodRewound), 1);
        // edge 2's sample of step 21 comes after edge 1's, which answered the step alone
        assert_eq!(m.counters().get(Reason::MeasurementLate), 1);
        assert_eq!(
            logs.iter()
                .filter(|l| l.contains(&format!("behind the own period's step {own_last}")))
                .count(),
            1,
            "{logs:?}"
        );
    }

    /// The pilot stops: after steering_timeout the agent uses f^F = 0 with the last q^F, says
    /// so once, and follows the pilot again when it returns.
    #[test]
    fn a_stale_steering_command_is_replaced_then_followed_again() {
        let mut m = machine(true);
        let mut logs = Vec::new();
        let mut us = Vec::new();
        for k in 1..=20u64 {
            let t = k as f64 * DT;
            let mut inputs = vec![meas(1, k, 0.0), meas(2, k, 0.0)];
            if !(5..15).contains(&k) {
                inputs.insert(0, steer(k - 1, 0.5));
            }
            let out = feed(&mut m, t, inputs);
            for a in &out {
                if let Action::Log { text, .. } = a {
                    logs.push(text.clone());
                }
            }
            us.extend(published(&out));
        }
        // last command of step 3 (received at 4); stale once (k - 3) dt > 0.045 s, i.e. from
        // step 8, until step 15 brings the command of step 14
        let stale: Vec<u64> = us.iter().filter(|p| p.1 != 0.5).map(|p| p.0).collect();
        assert_eq!(stale, (8..=14).collect::<Vec<u64>>(), "{us:?}");
        assert_eq!(m.counters().get(Reason::SteeringTimeout), 7);
        assert_eq!(
            logs.iter()
                .filter(|l| l.contains("steering_timeout"))
                .count(),
            1,
            "{logs:?}"
        );
        assert_eq!(
            logs.iter()
                .filter(|l| l.contains("following the pilot"))
                .count(),
            1
        );
    }

    /// The plant's warm-up repeats step 0 every 50 ms: no sensor times out before the stream
    /// runs (a step k >= 1 computed).
    #[test]
    fn timeouts_are_armed_only_once_the_stream_runs() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(0, 0.0)]);
        for rep in 0..10 {
            let t = rep as f64 * 0.05;
            m.on_tick(t);
            feed(&mut m, t, vec![meas(1, 0, 0.0), meas(2, 0, 0.0)]);
        }
        assert!(m.silent_edges().is_empty());
        assert_eq!(m.counters().get(Reason::SensorTimeout), 0);
        assert!(m.poll_timeout().is_none(), "nothing to time out yet");
    }

    /// A stamp far in the future would make every later sample late: dropped, counted. A
    /// stream that restarts from step 0 is followed again after sensor_timeout.
    #[test]
    fn future_stamps_are_dropped_and_a_restarted_stream_is_followed() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(0, 0.0)]);
        for k in 1..=5u64 {
            feed(
                &mut m,
                k as f64 * DT,
                vec![meas(1, k, 0.0), meas(2, k, 0.0)],
            );
        }
        let out = feed(
            &mut m,
            0.06,
            vec![meas(1, 1_000_000, 0.0), meas(2, 1_000_000, 0.0)],
        );
        assert!(published(&out).is_empty());
        assert_eq!(m.counters().get(Reason::MeasurementFuture), 2);
        let out = feed(&mut m, 0.06, vec![meas(1, 6, 0.0), meas(2, 6, 0.0)]);
        assert_eq!(published(&out), vec![(6, 0.0)]);
        // a new plant starts again at step 0, 1 s later
        let out = feed(&mut m, 1.06, vec![meas(1, 0, 0.0), meas(2, 0, 0.0)]);
        assert_eq!(published(&out), vec![(0, 0.0)], "{out:?}");
    }

    /// Lockstep: a complete input set stamped far in the future before the start is never
    /// joined at, and once joined a flood of far-ahead stamps is dropped instead of filling the
    /// pending sets (it pushed out the step the plant waited for).
    #[test]
    fn lockstep_never_joins_far_ahead_and_survives_a_flood() {
        let mut m = machine(false);
        let far = 214_748_364_700;
        feed(
            &mut m,
            0.0,
            vec![meas(1, far, 0.0), meas(2, far, 0.0), steer(far, 0.0)],
        );
        feed(
            &mut m,
            0.001,
            vec![meas(1, 0, 0.0), meas(2, 0, 0.0), steer(0, 0.0)],
        );
        let out = m.on_tick(0.03);
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![0]
        );
        // joined: 300 distinct future steps, then the real step 1
        let flood: Vec<AgentInput> = (0..300).map(|x| meas(1, 1000 + x, 0.0)).collect();
        feed(&mut m, 0.04, flood);
        assert_eq!(m.counters().get(Reason::MeasurementFuture), 302);
        let out = feed(
            &mut m,
            0.05,
            vec![meas(1, 1, 0.0), meas(2, 1, 0.0), steer(1, 0.0)],
        );
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![1]
        );
    }

    /// A restarted agent can receive hundreds of old steps (the writers' transient-local
    /// caches): it still joins at the newest one, even past the pending limit.
    #[test]
    fn a_long_history_overflows_from_its_oldest_step_and_joins_at_the_newest() {
        let mut m = machine(false);
        let mut inputs = vec![meas(1, 214_748_364_700, 0.0), meas(2, 214_748_364_700, 0.0)];
        for k in 0..=500 {
            inputs.extend([meas(1, k, 1.0), meas(2, k, 1.0), steer(k, 0.0)]);
        }
        feed(&mut m, 1.0, inputs);
        assert!(m.counters().get(Reason::IncompleteSetDiscarded) > 200);
        let out = m.on_tick(1.02);
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![500]
        );
        assert_eq!(bulk([1u64, 2, 3, 500, 1000].iter()), Some((1, 3)));
        assert_eq!(bulk([0u64, 214_748_364_700].iter()), Some((0, 0)));
        assert_eq!(bulk([5u64, 60, 115, 10_000].iter()), Some((5, 115)));
        assert_eq!(
            bulk([5u64, 70, 135].iter()),
            Some((5, 5)),
            "gaps of 65 split"
        );
    }

    /// Lockstep: a far-ahead set that arrived alone before the real steps was joined at; when the
    /// real step arrives the agent counts it as far ahead and joins again with state 0.
    #[test]
    fn lockstep_rejoins_after_joining_at_a_far_ahead_step() {
        let mut m = machine(false);
        let far = 214_748_364_700;
        feed(
            &mut m,
            0.0,
            vec![meas(1, far, 1.0), meas(2, far, 1.0), steer(far, 0.0)],
        );
        let out = m.on_tick(0.03);
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![far]
        );
        assert_ne!(m.state().norm(), 0.0);
        feed(
            &mut m,
            0.1,
            vec![meas(1, 0, 0.0), meas(2, 0, 0.0), steer(0, 0.0)],
        );
        assert_eq!(m.state().norm(), 0.0, "state back to 0");
        let out = m.on_tick(0.2);
        assert_eq!(
            published(&out).iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![0]
        );
        assert_eq!(m.counters().get(Reason::MeasurementFuture), 2);
        assert_eq!(m.counters().get(Reason::SteeringFuture), 1);
    }

    /// Real time: a steering command stamped far in the future is not held.
    #[test]
    fn realtime_drops_a_held_steering_command_far_ahead() {
        let mut m = machine(true);
        feed(&mut m, 0.0, vec![steer(214_748_364_700, 0.5)]);
        let out = feed(&mut m, 0.01, vec![meas(1, 1, 0.0), meas(2, 1, 0.0)]);
        assert!(published(&out).is_empty());
        assert_eq!(m.counters().get(Reason::SteeringFuture), 1);
        feed(&mut m, 0.02, vec![steer(1, 0.25)]);
        let out = feed(&mut m, 0.02, vec![meas(1, 2, 0.0), meas(2, 2, 0.0)]);
        assert_eq!(published(&out), vec![(2, 0.25)]);
    }

    /// Samples from two writers within a second: reported once; a restarted pilot (the old
    /// writer silent) is not.
    #[test]
    fn a_second_steering_publisher_is_reported_a_restarted_pilot_is_not() {
        let mut m = machine(true);
        let c = StepClock::new(DT);
        let from = |k: u64, w: u8| AgentInput::Steering {
            sample: Ok(convert::steering_msg(c.stamp(k), &CoreSteering::default())),
            writer: Some([w; 16]),
        };
        m.on_input(0.0, from(0, 1));
        // the pilot dies; its successor publishes 3 s later
        let out = m.on_input(3.0, from(300, 2));
        assert!(out.is_empty(), "{out:?}");
        assert_eq!(m.counters().get(Reason::UnexpectedSteeringPublisher), 0);
        // a second writer while the first is active
        let out = m.on_input(3.5, from(350, 3));
        assert_eq!(out.len(), 1, "{out:?}");
        m.on_input(3.6, from(360, 2));
        assert_eq!(m.counters().get(Reason::UnexpectedSteeringPublisher), 1);
        assert!(m.health(3.6).degraded.unwrap().contains("several writers"));
        // the intruder stops: one writer again after the window
        m.on_input(4.6, from(460, 2));
        assert!(m.health(4.6).degraded.is_none());
    }
}
