//! The plant's protocol (plant_sim): when a step is published, which commands complete it,
//! what is applied, and the faults handled. The physics is `formation_core::plant::Plant`,
//! owned here; the binary publishes the inputs of a step when told ([`PlantStep::Publish`]),
//! records each finished step ([`PlantStep::Finished`]) and stops when told.
//!
//! **Lockstep.** Step k is published; the plant waits until it holds u_i stamped t_k from every
//! agent and the pilot's steering command stamped t_k, then applies them and publishes k + 1.
//! Waiting longer than `step_timeout` (`startup_timeout` for step 0) stops the run, naming the
//! nodes it waits for. A restarted agent answers the step the plant waits at.
//!
//! **Real time.** After a warm-up (step 0 published every 50 ms until every node answered, or
//! `startup_timeout`), a tick every dt of the clock given: publish step k, apply the last
//! command of each agent (zero-order hold; zero before the first). A command older than
//! `command_timeout` (by stamps: (k - k_u) dt) is replaced by the brake
//! (`formation_core::plant::brake_acceleration`, bounded by `brake_accel`), counted per
//! agent-step and said once per agent on the log.
//!
//! Real time also measures the loop latency ([`PlantMachine::latency`]): from the tick that
//! publishes step k to the arrival of each command stamped t_k, one sample per command
//! received, in a [`LatencyHistogram`] (constant memory). Step 0 (the warm-up) is not counted.
//!
//! In both modes, with `command_delay_steps` d the command applied at step k is the one that
//! would have been applied at k - d (zero before), as `formation_core::sim::SimOptions` does.

use std::collections::{BTreeMap, VecDeque};

use formation_core::pilot::SteeringCommand as CoreSteering;
use formation_core::plant::{brake_acceleration, Plant};
use formation_msgs::{AccelStamped, SteeringCommand};
use nalgebra::Vector3;

use super::{Action, Health};
use crate::convert::{self, StepClock};
use crate::counters::Counters;
use crate::latency::LatencyHistogram;
use crate::reason::Reason;

/// Real time: the ticks of this many last steps are kept for the loop latency; a command
/// stamped further back is not measured (it is late anyway: 64 steps).
pub const LATENCY_WINDOW: usize = 64;

/// Real time: the warm-up republishes step 0 this often (s).
pub const WARM_UP_PERIOD: f64 = 0.05;

/// The rules of the plant (from plant_sim's validated settings).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantRules {
    /// Real-time mode (else lockstep).
    pub realtime: bool,
    /// Lockstep: the longest wait for a step's inputs (s).
    pub step_timeout: f64,
    /// The same for step 0 (discovery of every node), and the real-time warm-up (s).
    pub startup_timeout: f64,
    /// Real time: a command older than this (s) is replaced by the brake.
    pub command_timeout: f64,
    /// The brake's bound (m/s^2).
    pub brake_accel: f64,
    /// Commands applied d steps late.
    pub command_delay_steps: usize,
    /// Number of steps after step 0 (the run has steps + 1 records).
    pub steps: u64,
}

/// An input of the machine.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantInput {
    /// A sample of `agent_<i>/cmd_accel`, `agent` = i - 1.
    Command {
        /// Agent index i - 1.
        agent: usize,
        /// The sample, or why it could not be read.
        sample: Result<AccelStamped, String>,
    },
    /// A sample of `formation/steering`.
    Steering(Result<SteeringCommand, String>),
}

/// What the plant's binary must do, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantStep {
    /// Publish the inputs (sensors, steering point, odometry, `/clock`) of this step from the
    /// plant's current state.
    Publish(u64),
    /// Step k is done: record it (CSV, figures, markers). `u` are the applied commands.
    Finished {
        /// The step.
        k: u64,
        /// The plant at t_k (before the commands were applied).
        state: Box<PlantState>,
        /// The commands applied on [t_k, t_k+1), one per agent.
        u: Vec<Vector3<f64>>,
        /// The steering command of the step (for the records' formation errors).
        steering: CoreSteering,
    },
    /// The run is over: completed, or stopped with the reason.
    Stop(Result<(), String>),
}

/// What the machine returns.
pub type PlantAction = Action<PlantStep>;

/// The plant's state at t_k, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// t_k, s (`Plant::time`).
    pub t: f64,
    /// Positions, m.
    pub p: Vec<Vector3<f64>>,
    /// Velocities, m/s.
    pub v: Vec<Vector3<f64>>,
    /// p^s, m.
    pub steering_point: Vector3<f64>,
    /// v^s, m/s.
    pub steering_velocity: Vector3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Lockstep: waiting for the inputs of step k, until the deadline.
    Waiting {
        deadline: f64,
    },
    /// Real time: warm-up (republish step 0), until the deadline.
    WarmUp {
        next_publish: f64,
        deadline: f64,
    },
    /// Real time: stepping; the next tick.
    Ticking {
        next_tick: f64,
    },
    Done,
}

/// A steering sample as (step, command), or why it is dropped.
fn parse_steering(
    clock: &StepClock,
    sample: Result<SteeringCommand, String>,
) -> Result<(u64, CoreSteering), (Reason, String)> {
    let m = sample.map_err(|e| (Reason::SteeringUnreadable, e))?;
    let k = clock.step_of(&m.header.stamp).ok_or_else(|| {
        (
            Reason::SteeringOffGrid,
            format!("stamp {:?} off the sample grid", m.header.stamp),
        )
    })?;
    let s = convert::steering(&m).map_err(|e| (Reason::SteeringInvalid, e))?;
    Ok((k, s))
}

/// The plant's loop (module documentation).
#[derive(Debug, Clone)]
pub struct PlantMachine {
    plant: Plant,
    clock: StepClock,
    rules: PlantRules,
    n: usize,
    k: u64,
    phase: Phase,
    /// Lockstep: the commands of step k so far; real time: the last command of each agent.
    commands: BTreeMap<usize, (u64, Vector3<f64>)>,
    steering: Option<(u64, CoreSteering)>,
    braking: Vec<bool>,
    delayed: VecDeque<Vec<Vector3<f64>>>,
    /// Real time: the commands of the step just published, applied by `published`.
    staged: Option<(Vec<Vector3<f64>>, CoreSteering)>,
    counters: Counters,
    /// Real time: (step, tick time) of the last [`LATENCY_WINDOW`] steps, by step modulo it.
    ticks: Vec<(u64, f64)>,
    /// Real time: the loop latency of every command received.
    latency: LatencyHistogram,
}

impl PlantMachine {
    /// The loop of `plant` with the sample time of `clock`.
    pub fn new(plant: Plant, clock: StepClock, rules: PlantRules) -> Self {
        let n = plant.agents();
        PlantMachine {
            plant,
            clock,
            rules,
            n,
            k: 0,
            phase: Phase::Done,
            commands: BTreeMap::new(),
            steering: None,
            braking: vec![false; n],
            delayed: VecDeque::new(),
            staged: None,
            counters: Counters::default(),
            ticks: vec![(u64::MAX, 0.0); LATENCY_WINDOW],
            latency: LatencyHistogram::new(),
        }
    }

    /// Real time: the loop latency of the commands received so far (module documentation);
    /// empty in lockstep.
    pub fn latency(&self) -> &LatencyHistogram {
        &self.latency
    }

    /// The plant (its state is that of the current step until it is finished).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The step being published or waited for.
    pub fn step(&self) -> u64 {
        self.k
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Counts an event of the binary's (a failed publish, a skipped viewer write, a test hook).
    pub fn count(&mut self, reason: Reason) {
        self.counters.bump(reason);
    }

    /// Mutable counters (the binary's own events: skipped viewer writes, test hooks).
    pub fn counters_mut(&mut self) -> &mut Counters {
        &mut self.counters
    }

    /// Whether the run is over.
    pub fn done(&self) -> bool {
        self.phase == Phase::Done && self.k > 0
    }

    /// Starts the run at `now` (s): publish step 0.
    pub fn start(&mut self, now: f64) -> Vec<PlantAction> {
        self.phase = if self.rules.realtime {
            Phase::WarmUp {
                next_publish: now + WARM_UP_PERIOD,
                deadline: now + self.rules.startup_timeout,
            }
        } else {
            Phase::Waiting {
                deadline: now + self.rules.startup_timeout,
            }
        };
        let mut out = vec![Action::Publish(PlantStep::Publish(0))];
        out.push(Action::info(if self.rules.realtime {
            "real time: warming up (step 0 repeated until every node answered)".to_string()
        } else {
            "lockstep: step 0 published, waiting for the pilot and every agent".to_string()
        }));
        out
    }

    /// When the machine next wants [`PlantMachine::on_tick`] (s).
    pub fn poll_timeout(&self) -> Option<f64> {
        match self.phase {
            Phase::Waiting { deadline } => Some(deadline),
            Phase::WarmUp {
                next_publish,
                deadline,
            } => Some(next_publish.min(deadline)),
            Phase::Ticking { next_tick } => Some(next_tick),
            Phase::Done => None,
        }
    }

    fn drop_input(&mut self, reason: Reason, text: String, out: &mut Vec<PlantAction>) {
        self.counters.bump(reason);
        out.push(Action::warn(reason, text));
    }

    /// Feeds one input received at `now` (s).
    pub fn on_input(&mut self, now: f64, input: PlantInput) -> Vec<PlantAction> {
        // a binary that did not call `published` after a tick: apply first
        let mut out = self.published();
        if self.phase == Phase::Done {
            return out;
        }
        let lockstep = matches!(self.phase, Phase::Waiting { .. });
        let k = self.k;
        match input {
            PlantInput::Command { agent, sample } => {
                let i = agent + 1;
                let m = match sample {
                    Ok(m) => m,
                    Err(e) => {
                        self.drop_input(
                            Reason::CommandUnreadable,
                            format!("dropped an unreadable command of agent {i}: {e}"),
                            &mut out,
                        );
                        return out;
                    }
                };
                let Some(kk) = self.clock.step_of(&m.header.stamp) else {
                    self.drop_input(
                        Reason::CommandOffGrid,
                        format!(
                            "dropped a command of agent {i} stamped {:?}, off the sample grid",
                            m.header.stamp
                        ),
                        &mut out,
                    );
                    return out;
                };
                let u = match convert::command(&m) {
                    Ok(u) => u,
                    Err(e) => {
                        self.drop_input(
                            Reason::CommandInvalid,
                            format!("dropped the command of agent {i} at step {kk}: {e}"),
                            &mut out,
                        );
                        return out;
                    }
                };
                if agent >= self.n {
                    return out;
                }
                if kk > 0 && kk < k {
                    let (tk, at) = self.ticks[kk as usize % LATENCY_WINDOW];
                    if tk == kk {
                        self.latency.record(now - at);
                    }
                }
                if lockstep {
                    if kk < k {
                        self.counters.bump(Reason::CommandLate);
                    } else if kk > k {
                        self.drop_input(
                            Reason::CommandUnexpectedStamp,
                            format!(
                                "dropped a command of agent {i} for step {kk} while at step {k}"
                            ),
                            &mut out,
                        );
                    } else if self.commands.insert(agent, (kk, u)).is_some() {
                        self.counters.bump(Reason::CommandDuplicate);
                    }
                } else if kk > k {
                    // real time: commands answer published steps, never later ones (a stamp
                    // far in the future would be held forever)
                    self.drop_input(
                        Reason::CommandUnexpectedStamp,
                        format!("dropped a command of agent {i} for step {kk}, not published yet (at step {k})"),
                        &mut out,
                    );
                } else if self.commands.get(&agent).is_none_or(|(hk, _)| kk >= *hk) {
                    self.commands.insert(agent, (kk, u));
                } else {
                    self.counters.bump(Reason::CommandLate);
                }
            }
            PlantInput::Steering(sample) => {
                let parsed = parse_steering(&self.clock, sample);
                match parsed {
                    Ok((kk, s)) => {
                        if lockstep {
                            if kk < k {
                                self.counters.bump(Reason::SteeringLate);
                            } else if kk > k {
                                self.counters.bump(Reason::SteeringUnexpectedStamp);
                            } else {
                                if self.steering.is_some_and(|(sk, _)| sk == k) {
                                    self.counters.bump(Reason::SteeringDuplicate);
                                }
                                self.steering = Some((kk, s));
                            }
                        } else if kk > k {
                            self.counters.bump(Reason::SteeringUnexpectedStamp);
                        } else if self.steering.is_none_or(|(sk, _)| kk >= sk) {
                            self.steering = Some((kk, s));
                        } else {
                            self.counters.bump(Reason::SteeringLate);
                        }
                    }
                    Err((reason, text)) => {
                        self.drop_input(
                            reason,
                            format!("dropped a steering command: {text}"),
                            &mut out,
                        );
                    }
                }
            }
        }
        if lockstep {
            self.try_finish_lockstep(now, &mut out);
        } else if let Phase::WarmUp { .. } = self.phase {
            if self.commands.len() == self.n && self.steering.is_some() {
                out.push(Action::info(
                    "real time: every node answered step 0: stepping on the wall clock".to_string(),
                ));
                self.phase = Phase::Ticking { next_tick: now };
            }
        }
        out
    }

    fn try_finish_lockstep(&mut self, now: f64, out: &mut Vec<PlantAction>) {
        let k = self.k;
        if self.commands.len() < self.n || self.steering.is_none_or(|(sk, _)| sk != k) {
            return;
        }
        if k == 0 {
            out.push(Action::info(
                "lockstep: every node answered step 0, running".to_string(),
            ));
        }
        let u: Vec<Vector3<f64>> = (0..self.n).map(|i| self.commands[&i].1).collect();
        let steering = self.steering.map(|(_, s)| s).unwrap_or_default();
        self.commands.clear();
        self.finish(u, steering, out);
        if self.phase != Phase::Done {
            self.phase = Phase::Waiting {
                deadline: now + self.rules.step_timeout,
            };
            out.push(Action::Publish(PlantStep::Publish(self.k)));
        }
    }

    /// Applies the step's commands (after the delay), reports it, advances.
    fn finish(
        &mut self,
        computed: Vec<Vector3<f64>>,
        steering: CoreSteering,
        out: &mut Vec<PlantAction>,
    ) {
        let k = self.k;
        let u = if self.rules.command_delay_steps == 0 {
            computed
        } else {
            self.delayed.push_back(computed);
            if self.delayed.len() > self.rules.command_delay_steps {
                self.delayed.pop_front().unwrap_or_default()
            } else {
                vec![Vector3::zeros(); self.n]
            }
        };
        let (ps, vs) = self.plant.steering_point();
        let state = Box::new(PlantState {
            t: self.plant.time(),
            p: self.plant.positions().to_vec(),
            v: self.plant.velocities().to_vec(),
            steering_point: ps,
            steering_velocity: vs,
        });
        out.push(Action::Publish(PlantStep::Finished {
            k,
            state,
            u: u.clone(),
            steering,
        }));
        if k >= self.rules.steps {
            self.phase = Phase::Done;
            self.k = k + 1;
            out.push(Action::Publish(PlantStep::Stop(Ok(()))));
            return;
        }
        if let Err(e) = self.plant.step(&u) {
            self.phase = Phase::Done;
            self.k = k + 1;
            out.push(Action::Publish(PlantStep::Stop(Err(format!(
                "the plant refused step {k}: {e}"
            )))));
            return;
        }
        self.k = k + 1;
    }

    /// Wakes the machine at `now` (s): deadlines, the warm-up, the real-time ticks.
    pub fn on_tick(&mut self, now: f64) -> Vec<PlantAction> {
        let mut out = self.published();
        match self.phase {
            Phase::Done => {}
            Phase::Waiting { deadline } => {
                if now >= deadline {
                    let k = self.k;
                    let missing: Vec<usize> = (1..=self.n)
                        .filter(|i| !self.commands.contains_key(&(i - 1)))
                        .collect();
                    let wait = if k == 0 {
                        self.rules.startup_timeout
                    } else {
                        self.rules.step_timeout
                    };
                    let no_steering = self.steering.is_none_or(|(sk, _)| sk != k);
                    self.phase = Phase::Done;
                    out.push(Action::Publish(PlantStep::Stop(Err(format!(
                        "lockstep stalled at step {k} (t = {} s): after {wait} s no command from agents {missing:?}{}",
                        self.clock.time(k),
                        if no_steering { " and no steering command from the pilot" } else { "" }
                    )))));
                }
            }
            Phase::WarmUp {
                next_publish,
                deadline,
            } => {
                if now >= deadline {
                    out.push(Action::warn_once(
                        "real time: not every node answered step 0 before the start-up timeout; starting anyway".to_string(),
                    ));
                    self.phase = Phase::Ticking { next_tick: now };
                    return self.tick(now, out);
                }
                if now >= next_publish {
                    out.push(Action::Publish(PlantStep::Publish(0)));
                    self.phase = Phase::WarmUp {
                        next_publish: now + WARM_UP_PERIOD,
                        deadline,
                    };
                }
            }
            Phase::Ticking { .. } => return self.tick(now, out),
        }
        out
    }

    fn tick(&mut self, now: f64, mut out: Vec<PlantAction>) -> Vec<PlantAction> {
        let Phase::Ticking { next_tick } = self.phase else {
            return out;
        };
        if now < next_tick {
            return out;
        }
        let dt = self.clock.dt();
        let k = self.k;
        if now - next_tick > dt {
            self.counters.bump(Reason::Overrun);
            out.push(Action::warn(
                Reason::Overrun,
                format!(
                    "tick of step {k} {:.1} ms late (more than one period of {} ms): skipping {} missed tick(s)",
                    (now - next_tick) * 1e3,
                    dt * 1e3,
                    ((now - next_tick) / dt).floor()
                ),
            ));
        }
        out.push(Action::Publish(PlantStep::Publish(k)));
        self.ticks[k as usize % LATENCY_WINDOW] = (k, now);
        let mut u = Vec::with_capacity(self.n);
        for i in 0..self.n {
            match self.commands.get(&i) {
                Some(&(hk, ui)) => {
                    let age = k.saturating_sub(hk) as f64 * dt;
                    if age > self.rules.command_timeout {
                        self.counters.bump(Reason::CommandTimeout);
                        if !self.braking[i] {
                            self.braking[i] = true;
                            out.push(Action::warn_once(format!(
                                "the command of agent {} (step {hk}) is {age:.3} s old at step {k} (> command_timeout {} s): braking it",
                                i + 1,
                                self.rules.command_timeout
                            )));
                        }
                        u.push(brake_acceleration(
                            &self.plant.velocities()[i],
                            self.rules.brake_accel,
                            dt,
                        ));
                    } else {
                        if self.braking[i] {
                            self.braking[i] = false;
                            out.push(Action::info(format!(
                                "agent {} commands again (step {hk} at step {k})",
                                i + 1
                            )));
                        }
                        u.push(ui);
                    }
                }
                None => {
                    self.counters.bump(Reason::NoCommandYet);
                    u.push(Vector3::zeros());
                }
            }
        }
        let steering = self.steering.map(|(_, s)| s).unwrap_or_default();
        // the binary publishes step k from the plant as it is now; the commands are applied in
        // `published`, which it calls next
        self.staged = Some((u, steering));
        // skip missed ticks, keeping the grid of the first tick
        let mut next = next_tick + dt;
        if now - next_tick > dt {
            next = next_tick + ((now - next_tick) / dt).floor() * dt + dt;
        }
        self.phase = Phase::Ticking { next_tick: next };
        out
    }

    /// Real time: the binary has published the inputs of the step that [`Self::on_tick`]
    /// asked for (from [`Self::plant`] as it was): now the step's commands, chosen at the tick,
    /// are applied ([`PlantStep::Finished`], and [`PlantStep::Stop`] after the last step).
    /// Nothing to do otherwise (lockstep publishes after applying).
    pub fn published(&mut self) -> Vec<PlantAction> {
        let mut out = Vec::new();
        if let Some((u, steering)) = self.staged.take() {
            self.finish(u, steering, &mut out);
        }
        out
    }

    /// Agents braked now (numbers from 1).
    pub fn braked(&self) -> Vec<usize> {
        (0..self.n)
            .filter(|&i| self.braking[i])
            .map(|i| i + 1)
            .collect()
    }

    /// The plant's health: braked agents make it degraded.
    pub fn health(&self) -> Health {
        let mut values = vec![("step".to_string(), self.k.to_string())];
        for i in 0..self.n {
            if let Some((hk, _)) = self.commands.get(&i) {
                values.push((format!("command_step agent_{}", i + 1), hk.to_string()));
            }
        }
        let braked = self.braked();
        Health {
            degraded: (!braked.is_empty()).then(|| format!("braking agents {braked:?}")),
            values,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::Formation;

    const DT: f64 = 0.01;

    fn formation() -> Formation {
        let dir = env!("CARGO_MANIFEST_DIR");
        let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
        Formation::from_yaml_str(&f, "paper_case.yaml").unwrap()
    }

    fn machine(realtime: bool, steps: u64, delay: usize) -> PlantMachine {
        let f = formation();
        let sc = f.scenario("sim1").unwrap().clone();
        let plant = Plant::new(&f, &sc, DT).unwrap();
        PlantMachine::new(
            plant,
            StepClock::new(DT),
            PlantRules {
                realtime,
                step_timeout: 1.0,
                startup_timeout: 5.0,
                command_timeout: 4.5 * DT,
                brake_accel: 2.0,
                command_delay_steps: delay,
                steps,
            },
        )
    }

    fn cmd(i: usize, k: u64, x: f64) -> PlantInput {
        PlantInput::Command {
            agent: i,
            sample: Ok(convert::command_msg(
                StepClock::new(DT).stamp(k),
                &Vector3::new(x, 0.0, 0.0),
            )),
        }
    }

    fn steer(k: u64) -> PlantInput {
        PlantInput::Steering(Ok(convert::steering_msg(
            StepClock::new(DT).stamp(k),
            &CoreSteering::default(),
        )))
    }

    /// A real-time machine of `steps` steps, started at 0 s, with every agent's and the
    /// pilot's answer to step 0 in.
    fn answered_step_0(steps: u64) -> PlantMachine {
        let mut m = machine(true, steps, 0);
        m.start(0.0);
        for i in 0..4 {
            m.on_input(0.0, cmd(i, 0, 1.0));
        }
        m.on_input(0.0, steer(0));
        m
    }

    fn steps_of(out: &[PlantAction]) -> Vec<PlantStep> {
        out.iter()
            .filter_map(|a| match a {
                Action::Publish(s) => Some(s.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn lockstep_waits_for_every_command_and_the_steering() {
        let mut m = machine(false, 2, 0);
        assert_eq!(steps_of(&m.start(0.0)), vec![PlantStep::Publish(0)]);
        let mut out = Vec::new();
        for i in 0..3 {
            out.extend(m.on_input(0.1, cmd(i, 0, 1.0)));
        }
        out.extend(m.on_input(0.1, steer(0)));
        assert!(steps_of(&out).is_empty(), "agent 4 missing");
        // wrong steps are counted, not used
        m.on_input(0.1, cmd(3, 1, 1.0));
        assert_eq!(m.counters().get(Reason::CommandUnexpectedStamp), 1);
        let out = m.on_input(0.2, cmd(3, 0, 1.0));
        let s = steps_of(&out);
        assert!(matches!(&s[0], PlantStep::Finished { k: 0, u, .. } if u.len() == 4));
        assert_eq!(s[1], PlantStep::Publish(1));
        m.on_input(0.2, cmd(0, 0, 1.0));
        assert_eq!(m.counters().get(Reason::CommandLate), 1);
        assert_eq!(m.poll_timeout(), Some(0.2 + 1.0));
    }

    #[test]
    fn lockstep_stalls_after_the_step_timeout_naming_who_is_missing() {
        let mut m = machine(false, 10, 0);
        m.start(0.0);
        m.on_input(0.1, cmd(0, 0, 0.0));
        assert!(m.on_tick(4.9).is_empty());
        let out = m.on_tick(5.0);
        let s = steps_of(&out);
        let PlantStep::Stop(Err(why)) = &s[0] else {
            panic!("{s:?}")
        };
        assert!(why.contains("[2, 3, 4]") && why.contains("pilot"), "{why}");
        assert!(m.poll_timeout().is_none());
    }

    #[test]
    fn lockstep_delay_applies_the_commands_of_d_steps_before() {
        let mut m = machine(false, 5, 2);
        m.start(0.0);
        let mut applied = Vec::new();
        for k in 0..=5u64 {
            let mut out = Vec::new();
            for i in 0..4 {
                out.extend(m.on_input(k as f64, cmd(i, k, k as f64 + 1.0)));
            }
            out.extend(m.on_input(k as f64, steer(k)));
            for s in steps_of(&out) {
                if let PlantStep::Finished { u, .. } = s {
                    applied.push(u[0].x);
                }
            }
        }
        assert_eq!(applied, vec![0.0, 0.0, 1.0, 2.0, 3.0, 4.0]);
        assert!(m.done());
    }

    /// Agent 2 stops answering: its last command is held for command_timeout, then it is braked
    /// (opposing its velocity, bounded), said once; when it answers again it is released.
    #[test]
    fn realtime_holds_then_brakes_a_silent_agent_and_releases_it() {
        let mut m = machine(true, 100, 0);
        m.start(0.0);
        let mut out = Vec::new();
        for i in 0..4 {
            out.extend(m.on_input(0.01, cmd(i, 0, 1.0)));
        }
        out.extend(m.on_input(0.01, steer(0)));
        assert_eq!(m.poll_timeout(), Some(0.01));
        let mut applied: Vec<(u64, Vec<Vector3<f64>>)> = Vec::new();
        let mut logs = Vec::new();
        for tick in 0..30u64 {
            let t = 0.01 + tick as f64 * DT;
            let mut out = m.on_tick(t);
            out.extend(m.published());
            // every agent but agent 2 answers each published step; agent 2 stops after step 3
            for s in steps_of(&out.clone()) {
                if let PlantStep::Publish(k) = s {
                    for i in 0..4 {
                        if i != 1 || k <= 3 || k >= 20 {
                            out.extend(m.on_input(t + 0.001, cmd(i, k, 1.0)));
                        }
                    }
                }
            }
            for a in &out {
                match a {
                    Action::Publish(PlantStep::Finished { k, u, .. }) => {
                        applied.push((*k, u.clone()))
                    }
                    Action::Log { text, .. } => logs.push(text.clone()),
                    _ => {}
                }
            }
        }
        // agent 2's last command is of step 3; applied held until (k - 3) dt > 0.045: k >= 8
        for (k, u) in &applied {
            let braked = (8..=20).contains(k);
            assert_eq!(u[1].x != 1.0, braked, "step {k}: {:?}", u[1]);
            if braked {
                assert!(u[1].norm() <= 2.0 + 1e-12);
            }
        }
        assert_eq!(m.counters().get(Reason::CommandTimeout), 13);
        assert_eq!(
            logs.iter().filter(|l| l.contains("braking it")).count(),
            1,
            "{logs:?}"
        );
        assert_eq!(
            logs.iter().filter(|l| l.contains("commands again")).count(),
            1,
            "{logs:?}"
        );
        assert!(m.braked().is_empty());
    }

    #[test]
    fn realtime_warm_up_republishes_step_0_until_every_node_answered() {
        let mut m = machine(true, 10, 0);
        m.start(0.0);
        assert_eq!(steps_of(&m.on_tick(0.05)), vec![PlantStep::Publish(0)]);
        assert!(steps_of(&m.on_tick(0.06)).is_empty());
        // the start-up timeout starts the ticks anyway, with zero commands
        let mut out = m.on_tick(5.0);
        out.extend(m.published());
        let s = steps_of(&out);
        assert_eq!(s[0], PlantStep::Publish(0));
        assert!(
            matches!(&s[1], PlantStep::Finished { k: 0, u, .. } if u.iter().all(|x| x.norm() == 0.0))
        );
        assert_eq!(m.counters().get(Reason::NoCommandYet), 4);
    }

    /// Real time: the inputs of step k are published from the plant at t_k, before the
    /// commands of step k move it.
    #[test]
    fn realtime_publishes_a_step_before_applying_it() {
        let mut m = answered_step_0(10);
        let p0 = m.plant().positions().to_vec();
        let out = m.on_tick(0.0);
        assert_eq!(steps_of(&out), vec![PlantStep::Publish(0)]);
        assert_eq!(
            m.plant().positions(),
            &p0[..],
            "not moved before publishing"
        );
        let out = m.published();
        let s = steps_of(&out);
        assert!(matches!(&s[0], PlantStep::Finished { k: 0, state, .. } if state.p == p0));
        assert_ne!(m.plant().positions(), &p0[..]);
        assert!(m.published().is_empty());
    }

    /// Real time: each command stamped t_k is measured from the tick that published step k;
    /// the warm-up's step 0, commands for steps older than the window and lockstep are not.
    #[test]
    fn realtime_measures_the_loop_latency_from_the_tick_of_the_commands_step() {
        let mut m = answered_step_0(200);
        // ticks every 10 ms; agent i answers step k after (i + 1) ms, agent 4 also
        // answers step k once more, 70 steps late, which is outside the window
        for k in 0..100u64 {
            let t = m.poll_timeout().unwrap();
            m.on_tick(t);
            m.published();
            assert_eq!(m.step(), k + 1, "step {k} published at {t}");
            for i in 0..4 {
                m.on_input(t + (i + 1) as f64 * 1e-3, cmd(i, k, 1.0));
            }
            if k >= 70 {
                m.on_input(t + 0.5e-3, cmd(3, k - 70, 1.0));
            }
        }
        let h = m.latency();
        // step 0 is the warm-up's: 99 steps of 4 commands; the late ones are not in the window
        assert_eq!(h.samples(), 99 * 4);
        let s = h.summary().unwrap();
        let width = 2f64.powf(1.0 / crate::latency::SUB_OCTAVE as f64);
        for (got, want) in [(s.p50_us, 2000.0), (s.p99_us, 4000.0)] {
            assert!(
                got >= want * (1.0 - 1e-9) && got <= want * width,
                "{got} for {want}"
            );
        }
        assert!((s.max_us - 4000.0).abs() < 1e-6, "{}", s.max_us);

        // lockstep measures nothing
        let mut m = machine(false, 5, 0);
        m.start(0.0);
        for k in 0..=5u64 {
            for i in 0..4 {
                m.on_input(k as f64 + 0.001, cmd(i, k, 1.0));
            }
            m.on_input(k as f64 + 0.001, steer(k));
        }
        assert!(m.done());
        assert_eq!(m.latency().summary(), None);
    }

    /// Real time: a tick more than one period late is counted and logged (rate-limited) with
    /// its step and lateness, and the ticks it missed are skipped on the first tick's grid.
    #[test]
    fn realtime_counts_and_logs_an_overrun_and_keeps_the_grid() {
        use crate::machine::Level;
        let mut m = answered_step_0(10);
        m.on_tick(0.0);
        m.published();
        // step 1 is due at 10 ms; a tick 2.5 ms late is no overrun
        assert_eq!(m.poll_timeout(), Some(DT));
        let out = m.on_tick(DT + 0.0025);
        assert_eq!(m.counters().get(Reason::Overrun), 0);
        assert!(!out.iter().any(|a| matches!(a, Action::Log { .. })));
        m.published();
        // step 2 is due at 20 ms; woken 35 ms late: 3 ticks missed, the next on the grid
        let out = m.on_tick(2.0 * DT + 0.035);
        assert_eq!(steps_of(&out), vec![PlantStep::Publish(2)]);
        assert_eq!(m.counters().get(Reason::Overrun), 1);
        let logs: Vec<_> = out
            .iter()
            .filter_map(|a| match a {
                Action::Log { level, limit, text } => Some((*level, *limit, text.clone())),
                _ => None,
            })
            .collect();
        assert_eq!(logs.len(), 1, "{logs:?}");
        assert_eq!(logs[0].0, Level::Warn);
        assert_eq!(logs[0].1, Some(Reason::Overrun));
        assert!(
            logs[0].2.starts_with("tick of step 2 35.0 ms late")
                && logs[0].2.contains("skipping 3"),
            "{}",
            logs[0].2
        );
        m.published();
        let next = m.poll_timeout().unwrap();
        assert!((next - 6.0 * DT).abs() < 1e-12, "next tick at {next}");
    }

    #[test]
    fn realtime_refuses_commands_for_steps_not_published_yet() {
        let mut m = machine(true, 100, 0);
        m.start(0.0);
        m.on_input(0.0, cmd(0, 5, 1.0));
        m.on_input(0.0, cmd(0, 10_000_000, 1.0));
        assert_eq!(m.counters().get(Reason::CommandUnexpectedStamp), 2);
        m.on_input(0.0, cmd(0, 0, 1.0));
        assert_eq!(m.health().values[1].1, "0", "{:?}", m.health());
    }

    #[test]
    fn bad_commands_are_dropped_by_reason() {
        let mut m = machine(false, 10, 0);
        m.start(0.0);
        let c = StepClock::new(DT);
        let mut nan = convert::command_msg(c.stamp(0), &Vector3::zeros());
        nan.accel.linear.y = f64::NAN;
        let mut off = convert::command_msg(c.stamp(0), &Vector3::zeros());
        off.header.stamp.nanosec = 7;
        m.on_input(
            0.0,
            PlantInput::Command {
                agent: 0,
                sample: Err("short".into()),
            },
        );
        m.on_input(
            0.0,
            PlantInput::Command {
                agent: 0,
                sample: Ok(nan),
            },
        );
        m.on_input(
            0.0,
            PlantInput::Command {
                agent: 0,
                sample: Ok(off),
            },
        );
        m.on_input(0.0, PlantInput::Steering(Err("short".into())));
        let mut bad = convert::steering_msg(c.stamp(0), &CoreSteering::default());
        bad.orientation.w = 3.0;
        m.on_input(0.0, PlantInput::Steering(Ok(bad)));
        for r in [
            Reason::CommandUnreadable,
            Reason::CommandInvalid,
            Reason::CommandOffGrid,
            Reason::SteeringUnreadable,
            Reason::SteeringInvalid,
        ] {
            assert_eq!(m.counters().get(r), 1, "{r}");
        }
    }
}
