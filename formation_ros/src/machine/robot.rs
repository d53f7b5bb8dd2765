//! One agent's protocol on real robots (agent_node `--sensing poses | odometry`): poses in,
//! commands out. The computations are `formation_core::agent::Agent::step_available` and
//! `formation_core::robot` (frames, the velocity setpoint, the look-ahead point).
//!
//! **Inputs.** The poses of the agent itself and of each graph neighbour j, from
//! `agent_<j>/pose` (`geometry_msgs/PoseStamped`) or `agent_<j>/odom` (`nav_msgs/Odometry`,
//! its twist in the body frame `child_frame_id` as ROS has it), and the pilot's steering
//! broadcast. The samples come on the robots' clocks, not on a sample grid: **any stamp is
//! accepted**, and every age is an *arrival* age (the `now` of [`RobotAgentMachine::on_input`]),
//! for the steering command too. A sample in another frame than `world_frame`, with NaN/inf or
//! a zero quaternion, or unreadable, is dropped and counted ([`Reason`]).
//!
//! **Timer.** The machine runs its own timer at the formation's sample time `dt`: the first
//! [`RobotAgentMachine::on_tick`] starts it (with `--output accel`, the first one once its own
//! pose and a steering command are in), then it wants a tick every `dt`
//! ([`RobotAgentMachine::poll_timeout`]); a tick more than one period late skips the missed
//! ticks (counted as [`Reason::Overrun`]). At each tick it takes the latest sample of each
//! input:
//! * its own pose older than `sensor_timeout`, or none yet (or, for a velocity output fed
//!   by poses, no velocity estimate yet: two poses are needed): a **zero** Twist (no command
//!   with `--output accel`: the receiver's command timeout applies), the controller state is
//!   held and the velocity setpoint restarts from the measured velocity when the pose returns;
//! * a neighbour whose last sample arrived more than `sensor_timeout` ago: its edge is
//!   *silent*, its term left out of eta_p,i (as `Agent::step_available` does), until a sample
//!   arrives;
//! * no steering command yet: a zero Twist (no command with `--output accel`); a steering
//!   command that arrived more than `steering_timeout` ago: f^F = 0, tau^F = 0, omega^F = 0
//!   with the last q^F, said once, until commands come again.
//!
//! **The controlled point** is the robot's position `p` (`--output accel | velocity`) or its
//! look-ahead point `p + l (cos theta, sin theta)` (`--output unicycle`); `delta_ij` is the
//! difference of the controlled points of i and j, so with `unicycle` the shape applies to the
//! look-ahead points.
//!
//! **Outputs** ([`RobotCommand`]): `accel`, u_i (world); `velocity`, the clamped velocity
//! setpoint's command in the body frame, angular z = 0; `unicycle`, `(v, omega)` of the
//! look-ahead point's command. Saturation of each limit is counted per tick.

use std::collections::BTreeMap;

use formation_core::agent::Agent;
use formation_core::pilot::SteeringCommand as CoreSteering;
use formation_core::robot::{
    self, Limits, PoseDifference, Saturation, UnicycleCommand, VelocitySetpoint,
};
use formation_core::vstruct::Quat;
use formation_msgs::{Odometry, PoseStamped, SteeringCommand, Twist, Vector3 as MsgVector3};
use nalgebra::Vector3;

use super::{Action, Health};
use crate::convert;
use crate::counters::Counters;
use crate::error::{Error, Result};
use crate::reason::Reason;

crate::setting_enum! {
    /// Where an agent's inputs come from (`--sensing`).
    pub enum Sensing {
        /// Relative-position sensors `agent_<i>/relative_position/agent_<j>` (the default;
        /// lockstep or `--realtime`, [`super::agent::AgentMachine`]).
        Relative => "relative",
        /// Robot poses `agent_<j>/pose` (`geometry_msgs/PoseStamped`), own timer.
        Poses => "poses",
        /// Robot odometry `agent_<j>/odom` (`nav_msgs/Odometry`), own timer.
        Odometry => "odometry",
    }
}

crate::setting_enum! {
    /// What an agent publishes (`--output`).
    pub enum Output {
        /// `agent_<i>/cmd_accel` (`geometry_msgs/AccelStamped`, u_i in the world frame).
        Accel => "accel",
        /// `agent_<i>/cmd_vel` for a holonomic robot (body-frame velocity, angular z = 0).
        Velocity => "velocity",
        /// `agent_<i>/cmd_vel` for a differential-drive robot (v, omega) through the
        /// look-ahead point.
        Unicycle => "unicycle",
    }
}

/// Wakes this close (s) before a tick is due count as the tick (rounding of `t_0 + n dt`).
pub const TICK_TOLERANCE: f64 = 1e-9;

/// Checks a `--sensing`/`--output` combination for a `dof`-axis formation: `velocity` and
/// `unicycle` need the yaw, which only `poses` and `odometry` give; `unicycle` needs a planar
/// formation (dof 2). Usage errors that name the settings.
pub fn check_modes(sensing: Sensing, output: Output, dof: usize) -> Result<()> {
    if output != Output::Accel && sensing == Sensing::Relative {
        return Err(Error::usage(format!(
            "--output {output} needs --sensing poses or --sensing odometry (the robot's yaw and velocity); --sensing relative gives only relative positions"
        )));
    }
    if output == Output::Unicycle && dof != 2 {
        return Err(Error::usage(format!(
            "--output unicycle drives planar robots: the formation must have dof 2, it has {dof}"
        )));
    }
    Ok(())
}

/// The rules of one robot agent's loop (from agent_node's validated settings).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotRules {
    /// `poses` or `odometry`.
    pub sensing: Sensing,
    /// What to publish.
    pub output: Output,
    /// Timer period, s (the formation's sample time).
    pub sample_time: f64,
    /// An input that arrived longer ago than this (s) is stale.
    pub sensor_timeout: f64,
    /// A steering command that arrived longer ago than this (s) is replaced (module docs).
    pub steering_timeout: f64,
    /// The frame every pose must be in.
    pub world_frame: String,
    /// Limits of the velocity outputs.
    pub limits: Limits,
    /// Look-ahead distance l (m, > 0) of `--output unicycle`.
    pub lookahead: f64,
}

impl RobotRules {
    /// Checks the rules for a `dof`-axis formation; errors name the setting.
    pub fn check(&self, dof: usize) -> Result<()> {
        if self.sensing == Sensing::Relative {
            return Err(Error::usage(
                "the robot loop needs --sensing poses or --sensing odometry",
            ));
        }
        check_modes(self.sensing, self.output, dof)?;
        for (name, v) in [
            ("sample_time", self.sample_time),
            ("sensor_timeout", self.sensor_timeout),
            ("steering_timeout", self.steering_timeout),
            ("lookahead", self.lookahead),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::usage(format!(
                    "{name} must be finite and > 0, got {v}"
                )));
            }
        }
        if self.world_frame.is_empty() {
            return Err(Error::usage("world_frame must not be empty"));
        }
        Ok(())
    }

    /// The look-ahead distance of the controlled point: `lookahead` for `unicycle`, else 0.
    pub fn offset(&self) -> f64 {
        if self.output == Output::Unicycle {
            self.lookahead
        } else {
            0.0
        }
    }
}

/// An input of the machine.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotInput {
    /// A sample of `agent_<j>/pose`, `agent` = j - 1, or why it could not be read.
    Pose {
        /// Agent index j - 1.
        agent: usize,
        /// The sample.
        sample: std::result::Result<PoseStamped, String>,
    },
    /// A sample of `agent_<j>/odom`, `agent` = j - 1, or why it could not be read (boxed:
    /// an odometry message is ten times the size of a pose).
    Odometry {
        /// Agent index j - 1.
        agent: usize,
        /// The sample.
        sample: std::result::Result<Box<Odometry>, String>,
    },
    /// A sample of `formation/steering`, or why it could not be read.
    Steering(std::result::Result<SteeringCommand, String>),
}

/// What the machine publishes.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotCommand {
    /// u_i (m/s^2, world frame) for `agent_<i>/cmd_accel`.
    Accel(Vector3<f64>),
    /// The velocity command for `agent_<i>/cmd_vel` (body frame).
    Twist(Twist),
}

/// What the machine asks for.
pub type RobotAction = Action<RobotCommand>;

/// The latest valid sample of one robot.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    /// Arrival time, s.
    arrival: f64,
    /// The controlled point, m (world).
    point: Vector3<f64>,
    /// Yaw, rad.
    yaw: f64,
    /// The controlled point's velocity, m/s (world), when known.
    velocity: Option<Vector3<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EdgeState {
    Never,
    Live,
    Silent,
}

#[derive(Debug, Clone)]
struct Track {
    fix: Option<Fix>,
    difference: PoseDifference,
}

/// One robot agent's loop (module documentation).
#[derive(Debug, Clone)]
pub struct RobotAgentMachine {
    agent: Agent,
    number: usize,
    rules: RobotRules,
    tracks: BTreeMap<usize, Track>,
    edges: BTreeMap<usize, EdgeState>,
    steering: Option<(f64, CoreSteering)>,
    steering_timed_out: bool,
    own_ok: bool,
    setpoint: Option<VelocitySetpoint>,
    /// The timer: first tick t_0 and the number of the next tick.
    timer: Option<(f64, u64)>,
    ticks: u64,
    computed: u64,
    last_command: Option<RobotCommand>,
    counters: Counters,
}

impl RobotAgentMachine {
    /// The loop of `agent` (1-based `number` in logs) under `rules` (checked against the
    /// agent's dof).
    pub fn new(agent: Agent, number: usize, rules: RobotRules) -> Result<Self> {
        rules.check(agent.dof())?;
        let mut tracks = BTreeMap::new();
        tracks.insert(
            agent.index(),
            Track {
                fix: None,
                difference: PoseDifference::new(),
            },
        );
        let mut edges = BTreeMap::new();
        for nb in agent.neighbours() {
            tracks.insert(
                nb.index,
                Track {
                    fix: None,
                    difference: PoseDifference::new(),
                },
            );
            edges.insert(nb.index, EdgeState::Never);
        }
        Ok(RobotAgentMachine {
            agent,
            number,
            rules,
            tracks,
            edges,
            steering: None,
            steering_timed_out: false,
            own_ok: false,
            setpoint: None,
            timer: None,
            ticks: 0,
            computed: 0,
            last_command: None,
            counters: Counters::default(),
        })
    }

    /// The agent's number (from 1).
    pub fn number(&self) -> usize {
        self.number
    }

    /// The agents (0-based) whose poses this loop reads: itself and its neighbours, sorted.
    pub fn inputs(&self) -> Vec<usize> {
        self.tracks.keys().copied().collect()
    }

    /// Ticks so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Ticks on which the controller ran (own pose and steering present).
    pub fn computed(&self) -> u64 {
        self.computed
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Counts an event of the binary's (a failed publish).
    pub fn count(&mut self, reason: Reason) {
        self.counters.bump(reason);
    }

    /// The controller state.
    pub fn state(&self) -> &nalgebra::DVector<f64> {
        self.agent.state()
    }

    /// The rules.
    pub fn rules(&self) -> &RobotRules {
        &self.rules
    }

    /// The velocity setpoint of the controlled point (m/s, world), while it runs.
    pub fn setpoint(&self) -> Option<Vector3<f64>> {
        self.setpoint.map(|s| s.value())
    }

    /// The last command published.
    pub fn last_command(&self) -> Option<&RobotCommand> {
        self.last_command.as_ref()
    }

    /// The edges (neighbour numbers from 1) that are silent now.
    pub fn silent_edges(&self) -> Vec<usize> {
        self.edges
            .iter()
            .filter(|(_, s)| **s == EdgeState::Silent)
            .map(|(j, _)| j + 1)
            .collect()
    }

    fn drop_input(&mut self, reason: Reason, what: String, out: &mut Vec<RobotAction>) {
        self.counters.bump(reason);
        out.push(Action::warn(
            reason,
            format!("agent {}: dropped {what}", self.number),
        ));
    }

    /// Feeds one input received at `now` (s, the timer's clock).
    pub fn on_input(&mut self, now: f64, input: RobotInput) -> Vec<RobotAction> {
        let mut out = Vec::new();
        match input {
            RobotInput::Pose { agent, sample } => {
                if !self.tracks.contains_key(&agent) {
                    return out;
                }
                match sample {
                    Ok(m) => match self.pose_fix(&m) {
                        Ok((stamp, p, yaw)) => self.store(now, agent, stamp, p, yaw, None),
                        Err((reason, why)) => self.drop_input(
                            reason,
                            format!("a pose of agent {}: {why}", agent + 1),
                            &mut out,
                        ),
                    },
                    Err(e) => self.drop_input(
                        Reason::RobotInputUnreadable,
                        format!("an unreadable pose of agent {}: {e}", agent + 1),
                        &mut out,
                    ),
                }
            }
            RobotInput::Odometry { agent, sample } => {
                if !self.tracks.contains_key(&agent) {
                    return out;
                }
                match sample {
                    Ok(m) => match self.odometry_fix(&m) {
                        Ok((stamp, p, yaw, v)) => self.store(now, agent, stamp, p, yaw, Some(v)),
                        Err((reason, why)) => self.drop_input(
                            reason,
                            format!("odometry of agent {}: {why}", agent + 1),
                            &mut out,
                        ),
                    },
                    Err(e) => self.drop_input(
                        Reason::RobotInputUnreadable,
                        format!("unreadable odometry of agent {}: {e}", agent + 1),
                        &mut out,
                    ),
                }
            }
            RobotInput::Steering(sample) => match sample {
                Ok(m) => match convert::steering(&m) {
                    Ok(s) => self.steering = Some((now, s)),
                    Err(e) => self.drop_input(
                        Reason::SteeringInvalid,
                        format!("a steering command: {e}"),
                        &mut out,
                    ),
                },
                Err(e) => self.drop_input(
                    Reason::SteeringUnreadable,
                    format!("an unreadable steering command: {e}"),
                    &mut out,
                ),
            },
        }
        out
    }

    fn check_frame(&self, frame: &str) -> std::result::Result<(), (Reason, String)> {
        if frame == self.rules.world_frame {
            Ok(())
        } else {
            Err((
                Reason::RobotInputWrongFrame,
                format!(
                    "frame_id `{frame}` (expected world_frame `{}`)",
                    self.rules.world_frame
                ),
            ))
        }
    }

    fn yaw(q: &formation_msgs::Quaternion) -> std::result::Result<f64, (Reason, String)> {
        robot::yaw_of(&Quat {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        })
        .ok_or_else(|| {
            (
                Reason::RobotInputInvalid,
                format!(
                    "orientation ({}, {}, {}, {}) is zero or not finite",
                    q.x, q.y, q.z, q.w
                ),
            )
        })
    }

    /// Stamp (s), position and yaw of a pose.
    #[allow(clippy::type_complexity)]
    fn pose_fix(
        &self,
        m: &PoseStamped,
    ) -> std::result::Result<(f64, Vector3<f64>, f64), (Reason, String)> {
        self.check_frame(&m.header.frame_id)?;
        let p = &m.pose.position;
        if !p.is_finite() {
            return Err((
                Reason::RobotInputInvalid,
                format!("non-finite position ({}, {}, {})", p.x, p.y, p.z),
            ));
        }
        let yaw = Self::yaw(&m.pose.orientation)?;
        Ok((
            m.header.stamp.to_secs_f64(),
            Vector3::new(p.x, p.y, p.z),
            yaw,
        ))
    }

    /// Stamp (s), position, yaw and the controlled point's world velocity of an odometry
    /// sample (its twist in the body frame).
    #[allow(clippy::type_complexity)]
    fn odometry_fix(
        &self,
        m: &Odometry,
    ) -> std::result::Result<(f64, Vector3<f64>, f64, Vector3<f64>), (Reason, String)> {
        self.check_frame(&m.header.frame_id)?;
        let p = &m.pose.pose.position;
        if !p.is_finite() {
            return Err((
                Reason::RobotInputInvalid,
                format!("non-finite pose.pose.position ({}, {}, {})", p.x, p.y, p.z),
            ));
        }
        let t = &m.twist.twist;
        if !t.is_finite() {
            return Err((
                Reason::RobotInputInvalid,
                "non-finite twist.twist".to_string(),
            ));
        }
        let yaw = Self::yaw(&m.pose.pose.orientation)?;
        let v = robot::lookahead_velocity(
            yaw,
            &convert::vec3(&t.linear),
            t.angular.z,
            self.rules.offset(),
        );
        Ok((
            m.header.stamp.to_secs_f64(),
            Vector3::new(p.x, p.y, p.z),
            yaw,
            v,
        ))
    }

    fn store(
        &mut self,
        now: f64,
        agent: usize,
        stamp: f64,
        p: Vector3<f64>,
        yaw: f64,
        velocity: Option<Vector3<f64>>,
    ) {
        let l = self.rules.offset();
        let point = robot::lookahead_point(&p, yaw, l);
        let timeout = self.rules.sensor_timeout;
        let Some(track) = self.tracks.get_mut(&agent) else {
            return;
        };
        if track.fix.is_some_and(|f| now - f.arrival > timeout) {
            // after a silence the last pose is too old to difference against
            track.difference = PoseDifference::new();
        }
        let velocity = match velocity {
            Some(v) => Some(v),
            None => track.difference.update(stamp, &point),
        };
        track.fix = Some(Fix {
            arrival: now,
            point,
            yaw,
            velocity,
        });
    }

    /// When the machine next wants [`RobotAgentMachine::on_tick`] (s): at once before the
    /// first tick, then every sample time (`t_0 + n dt`, from the first tick `t_0`).
    pub fn poll_timeout(&self) -> Option<f64> {
        if self.timer.is_none() && !self.may_start() {
            return None;
        }
        Some(self.due().unwrap_or(f64::NEG_INFINITY))
    }

    /// Whether the timer may start: at once for the velocity outputs (a zero Twist until the
    /// inputs come); with `--output accel`, which publishes nothing without them, once the own
    /// pose and a steering command are in, so that the first tick answers them (plant_sim's
    /// real-time warm-up waits for a command stamped at its step 0, `/clock` 0).
    fn may_start(&self) -> bool {
        self.rules.output != Output::Accel
            || (self.steering.is_some()
                && self
                    .tracks
                    .get(&self.agent.index())
                    .is_some_and(|t| t.fix.is_some()))
    }

    fn due(&self) -> Option<f64> {
        self.timer
            .map(|(t0, n)| t0 + n as f64 * self.rules.sample_time)
    }

    /// Wakes the machine at `now` (s): a tick if one is due (module docs), else nothing.
    pub fn on_tick(&mut self, now: f64) -> Vec<RobotAction> {
        let mut out = Vec::new();
        let dt = self.rules.sample_time;
        if self.timer.is_none() && !self.may_start() {
            return out;
        }
        let (t0, n) = *self.timer.get_or_insert((now, 0));
        let due = t0 + n as f64 * dt;
        if now < due - TICK_TOLERANCE {
            return out;
        }
        let missed = ((now - due) / dt + TICK_TOLERANCE).floor().max(0.0) as u64;
        if missed >= 1 {
            self.counters.bump(Reason::Overrun);
            out.push(Action::warn(
                Reason::Overrun,
                format!(
                    "agent {}: tick {:.3} s late: skipped {missed} tick(s)",
                    self.number,
                    now - due
                ),
            ));
        }
        self.timer = Some((t0, n + missed + 1));
        self.ticks += 1;
        self.tick(now, &mut out);
        out
    }

    fn fresh(&self, agent: usize, now: f64) -> Option<Fix> {
        self.tracks
            .get(&agent)
            .and_then(|t| t.fix)
            .filter(|f| now - f.arrival <= self.rules.sensor_timeout)
    }

    fn check_edges(&mut self, now: f64, out: &mut Vec<RobotAction>) {
        let i = self.number;
        let keys: Vec<usize> = self.edges.keys().copied().collect();
        for j in keys {
            let fresh = self.fresh(j, now).is_some();
            let state = self.edges[&j];
            let next = match (state, fresh) {
                (EdgeState::Never, true) => EdgeState::Live,
                (EdgeState::Live, false) => {
                    self.counters.bump(Reason::SensorTimeout);
                    out.push(Action::warn_once(format!(
                        "agent {i}: the pose of neighbour {} is older than sensor_timeout {} s: edge {i}<-{} dropped from eta until it returns",
                        j + 1,
                        self.rules.sensor_timeout,
                        j + 1
                    )));
                    EdgeState::Silent
                }
                (EdgeState::Silent, true) => {
                    self.counters.bump(Reason::SensorRecovered);
                    out.push(Action::info(format!(
                        "agent {i}: the pose of neighbour {} is back: edge {i}<-{} used again",
                        j + 1,
                        j + 1
                    )));
                    EdgeState::Live
                }
                (s, _) => s,
            };
            self.edges.insert(j, next);
        }
    }

    /// The command that stops the robot: a zero Twist (none for `accel`).
    fn hold(&mut self, out: &mut Vec<RobotAction>) {
        self.setpoint = None;
        if self.rules.output != Output::Accel {
            let c = RobotCommand::Twist(Twist::default());
            self.last_command = Some(c.clone());
            out.push(Action::Publish(c));
        }
    }

    fn steering_now(&mut self, now: f64, out: &mut Vec<RobotAction>) -> Option<CoreSteering> {
        let (at, s) = self.steering?;
        let age = now - at;
        if age > self.rules.steering_timeout {
            self.counters.bump(Reason::SteeringTimeout);
            if !self.steering_timed_out {
                self.steering_timed_out = true;
                out.push(Action::warn_once(format!(
                    "agent {}: the steering command is {age:.3} s old (> steering_timeout {} s): holding q^F with f^F = 0, tau^F = 0 until the pilot returns",
                    self.number, self.rules.steering_timeout
                )));
            }
            Some(CoreSteering {
                f: Vector3::zeros(),
                tau: Vector3::zeros(),
                omega: Vector3::zeros(),
                q: s.q,
            })
        } else {
            if self.steering_timed_out {
                self.steering_timed_out = false;
                out.push(Action::info(format!(
                    "agent {}: steering commands again: following the pilot",
                    self.number
                )));
            }
            Some(s)
        }
    }

    fn tick(&mut self, now: f64, out: &mut Vec<RobotAction>) {
        let i = self.number;
        self.check_edges(now, out);
        let own = self.fresh(self.agent.index(), now);
        let needs_velocity = self.rules.output != Output::Accel && self.setpoint.is_none();
        let own = match own {
            Some(f) if !needs_velocity || f.velocity.is_some() => f,
            other => {
                self.counters.bump(Reason::OwnPoseStale);
                if self.own_ok || self.ticks == 1 {
                    self.own_ok = false;
                    let why = match other {
                        None => format!(
                            "no pose of its own newer than sensor_timeout {} s",
                            self.rules.sensor_timeout
                        ),
                        Some(_) => "no velocity estimate yet (two poses needed)".to_string(),
                    };
                    out.push(Action::warn_once(format!(
                        "agent {i}: {why}: {} until it comes",
                        if self.rules.output == Output::Accel {
                            "no command"
                        } else {
                            "zero velocity command"
                        }
                    )));
                }
                return self.hold(out);
            }
        };
        if !self.own_ok {
            self.own_ok = true;
            out.push(Action::info(format!(
                "agent {i}: own pose received: controlling"
            )));
        }
        let Some(s) = self.steering_now(now, out) else {
            self.counters.bump(Reason::NoSteeringYet);
            return self.hold(out);
        };
        let mut m = Vec::new();
        for (&j, state) in &self.edges {
            if *state != EdgeState::Live {
                continue;
            }
            if let Some(f) = self.fresh(j, now) {
                m.push((j, own.point - f.point));
            }
        }
        if m.len() < self.edges.len() {
            self.counters.bump(Reason::StepWithoutEdge);
        }
        let u = match self.agent.step_available(&m, &s) {
            Ok(u) => u,
            Err(e) => {
                self.counters.bump(Reason::ControllerRejected);
                out.push(Action::warn(
                    Reason::ControllerRejected,
                    format!("agent {i}: the controller refused the inputs: {e}"),
                ));
                return self.hold(out);
            }
        };
        self.computed += 1;
        let dof = self.agent.dof();
        let limits = self.rules.limits;
        let dt = self.rules.sample_time;
        let command = match self.rules.output {
            Output::Accel => RobotCommand::Accel(u),
            Output::Velocity | Output::Unicycle => {
                let sp = match self.setpoint.as_mut() {
                    Some(sp) => sp,
                    None => {
                        let mut v0 = own.velocity.unwrap_or_default();
                        for k in dof..3 {
                            v0[k] = 0.0;
                        }
                        let (sp, clamped) = VelocitySetpoint::new(&v0, &limits);
                        if clamped {
                            self.counters.bump(Reason::SaturatedSpeed);
                        }
                        self.setpoint.insert(sp)
                    }
                };
                let (twist, sat) = if self.rules.output == Output::Velocity {
                    let (c, sat) = sp.step(&u, dt, &limits);
                    let b = robot::body_from_world(own.yaw, &c);
                    (Twist::new(convert::msg_vec(&b), MsgVector3::ZERO), sat)
                } else {
                    let (UnicycleCommand { v, omega }, sat) =
                        sp.step_unicycle(&u, dt, own.yaw, self.rules.lookahead, &limits);
                    (
                        Twist::new(
                            MsgVector3::new(v, 0.0, 0.0),
                            MsgVector3::new(0.0, 0.0, omega),
                        ),
                        sat,
                    )
                };
                self.count_saturation(sat);
                RobotCommand::Twist(twist)
            }
        };
        self.last_command = Some(command.clone());
        out.push(Action::Publish(command));
    }

    fn count_saturation(&mut self, sat: Saturation) {
        for (hit, reason) in [
            (sat.accel, Reason::SaturatedAccel),
            (sat.speed, Reason::SaturatedSpeed),
            (sat.yaw_rate, Reason::SaturatedYawRate),
        ] {
            if hit {
                self.counters.bump(reason);
            }
        }
    }

    /// The agent's health at `now` (s): a stale own pose, silent edges and a timed-out
    /// steering command make it degraded; the values are the input ages, ticks and setpoint.
    pub fn health(&self, now: f64) -> Health {
        let i = self.number;
        let age = |a: Option<f64>| a.map_or("never".to_string(), |t| format!("{:.3}", now - t));
        let mut values = vec![
            ("agent".to_string(), i.to_string()),
            ("sensing".to_string(), self.rules.sensing.to_string()),
            ("output".to_string(), self.rules.output.to_string()),
            ("ticks".to_string(), self.ticks.to_string()),
            ("computed".to_string(), self.computed.to_string()),
        ];
        for (&j, t) in &self.tracks {
            let name = if j == self.agent.index() {
                "age_s own pose".to_string()
            } else {
                format!("age_s pose {i}<-{}", j + 1)
            };
            values.push((name, age(t.fix.map(|f| f.arrival))));
        }
        values.push((
            "age_s steering".to_string(),
            age(self.steering.map(|(t, _)| t)),
        ));
        if let Some(v) = self.setpoint() {
            values.push((
                "setpoint_m_s".to_string(),
                format!("{:.3} {:.3} {:.3}", v.x, v.y, v.z),
            ));
        }
        let mut problems = Vec::new();
        if self.fresh(self.agent.index(), now).is_none() {
            problems.push("own pose stale or missing".to_string());
        }
        let silent = self.silent_edges();
        if !silent.is_empty() {
            problems.push(format!(
                "poses {} silent",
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
    use formation_msgs::{Header, Point, Pose, Quaternion, Time};
    use nalgebra::DMatrix;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    const DT: f64 = 0.01;

    fn agent() -> Agent {
        // agent 1 measures agents 2 and 3, SISO first-order controller, all shapes 0
        let c = Controller::new(
            DMatrix::from_row_slice(1, 1, &[-1.0]),
            DMatrix::from_row_slice(1, 1, &[1.0]),
            DMatrix::from_row_slice(1, 1, &[2.0]),
            DMatrix::from_row_slice(1, 1, &[-3.0]),
            "test",
        )
        .unwrap();
        let nb = [1, 2]
            .map(|index| Neighbour {
                index,
                weight: 1.0,
                shape: Vector3::zeros(),
            })
            .to_vec();
        Agent::new(0, 2, Vector3::zeros(), nb, &c, DT).unwrap()
    }

    fn rules(sensing: Sensing, output: Output) -> RobotRules {
        RobotRules {
            sensing,
            output,
            sample_time: DT,
            // 4.5 periods: no ties between sample times and deadlines
            sensor_timeout: 4.5 * DT,
            steering_timeout: 4.5 * DT,
            world_frame: "world".to_string(),
            limits: Limits::new(1.0, 2.0, 1.5).unwrap(),
            lookahead: 0.2,
        }
    }

    fn machine(output: Output) -> RobotAgentMachine {
        RobotAgentMachine::new(agent(), 1, rules(Sensing::Poses, output)).unwrap()
    }

    fn pose_msg(stamp: f64, x: f64, y: f64, yaw: f64) -> PoseStamped {
        let q = robot::yaw_quaternion(yaw);
        PoseStamped {
            header: Header::new(Time::from_secs_f64(stamp), "world"),
            pose: Pose {
                position: Point::new(x, y, 0.0),
                orientation: Quaternion::new(q.x, q.y, q.z, q.w),
            },
        }
    }

    fn pose(agent: usize, stamp: f64, x: f64, y: f64, yaw: f64) -> RobotInput {
        RobotInput::Pose {
            agent,
            sample: Ok(pose_msg(stamp, x, y, yaw)),
        }
    }

    fn steer(f: f64) -> RobotInput {
        let s = CoreSteering {
            f: Vector3::new(f, 0.0, 0.0),
            ..CoreSteering::default()
        };
        RobotInput::Steering(Ok(convert::steering_msg(Time::ZERO, &s)))
    }

    fn feed(m: &mut RobotAgentMachine, now: f64, inputs: Vec<RobotInput>) -> Vec<RobotAction> {
        let mut out = Vec::new();
        for i in inputs {
            out.extend(m.on_input(now, i));
        }
        out
    }

    fn commands(actions: &[RobotAction]) -> Vec<RobotCommand> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Publish(c) => Some(c.clone()),
                _ => None,
            })
            .collect()
    }

    fn accel(actions: &[RobotAction]) -> Vector3<f64> {
        match commands(actions).as_slice() {
            [RobotCommand::Accel(u)] => *u,
            other => panic!("expected one accel command, got {other:?}"),
        }
    }

    fn twist(actions: &[RobotAction]) -> Twist {
        match commands(actions).as_slice() {
            [RobotCommand::Twist(t)] => *t,
            other => panic!("expected one twist, got {other:?}"),
        }
    }

    /// Every robot at rest: agent 1 at (x1, 0), 2 and 3 at the origin, stamps 1000 s + t on
    /// robot 1's clock and -50 s + t on the others'.
    fn all_poses(t: f64, x1: f64) -> Vec<RobotInput> {
        vec![
            pose(0, 1000.0 + t, x1, 0.0, 0.0),
            pose(1, -50.0 + t, 0.0, 0.0, 0.0),
            pose(2, -50.0 + t, 0.0, 0.0, 0.0),
        ]
    }

    fn steered(mut inputs: Vec<RobotInput>) -> Vec<RobotInput> {
        inputs.push(steer(0.0));
        inputs
    }

    /// The timer starts at the first tick and then wants one every sample time; a late wake
    /// skips the missed ticks (counted), a premature one does nothing.
    #[test]
    fn ticks_at_the_sample_time() {
        let mut m = machine(Output::Velocity);
        assert_eq!(m.poll_timeout(), Some(f64::NEG_INFINITY), "tick at once");
        let mut t = 5.0;
        let mut times = Vec::new();
        while t < 6.0 - 1e-9 {
            if m.poll_timeout().is_some_and(|d| t >= d) {
                m.on_tick(t);
                times.push(t);
            }
            t += 0.001;
        }
        assert_eq!(m.ticks(), 100, "{times:?}");
        assert!(times.windows(2).all(|w| (w[1] - w[0] - DT).abs() < 1.5e-3));
        assert!(m.on_tick(m.poll_timeout().unwrap() - 1e-4).is_empty());
        assert_eq!(m.ticks(), 100);
        // a wake a rounding error early (a /clock of k dt against t_0 + n dt) is the tick
        let due = m.poll_timeout().unwrap();
        assert_eq!(m.on_tick(due - 1e-12).len(), 1, "zero twist");
        assert_eq!(m.ticks(), 101);
        let due = m.poll_timeout().unwrap();
        m.on_tick(due + 3.5 * DT);
        assert_eq!(m.counters().get(Reason::Overrun), 1);
        assert!((m.poll_timeout().unwrap() - (due + 4.0 * DT)).abs() < 1e-9);
    }

    /// u is `Agent::step_available` on delta_ij = p_i - p_j from the latest poses, whatever
    /// their stamps (two robot clocks 1050 s apart).
    #[test]
    fn any_stamp_is_accepted_and_u_is_the_agents() {
        let mut m = machine(Output::Accel);
        feed(&mut m, 0.0, vec![steer(0.5)]);
        feed(&mut m, 0.0, all_poses(0.0, 0.3));
        let u = accel(&m.on_tick(0.001));
        let mut a = agent();
        let d = Vector3::new(0.3, 0.0, 0.0);
        let expect = a
            .step_available(
                &[(1, d), (2, d)],
                &CoreSteering {
                    f: Vector3::new(0.5, 0.0, 0.0),
                    ..CoreSteering::default()
                },
            )
            .unwrap();
        assert_eq!(u, expect);
        // H eta + f = -3 (0.3 + 0.3) + 0.5
        assert!((u.x + 1.3).abs() < 1e-12, "{u}");
        assert_eq!(m.counters().faults(), 0, "{:?}", m.counters().to_json());
    }

    /// Own pose stale (or none yet): a zero Twist, counted, degraded; back when it returns.
    #[test]
    fn a_stale_own_pose_gives_a_zero_twist() {
        let mut m = machine(Output::Velocity);
        // no pose yet
        let out = m.on_tick(0.0);
        assert_eq!(twist(&out), Twist::default());
        assert_eq!(m.counters().get(Reason::OwnPoseStale), 1);
        feed(&mut m, 0.0, vec![steer(0.0)]);
        let mut t = 0.0;
        for k in 1..=5 {
            t = k as f64 * DT;
            feed(&mut m, t, steered(all_poses(t, 0.5)));
            let tw = twist(&m.on_tick(t));
            if k >= 2 {
                // moving: -3 * 1.0 m/s^2 towards the others, in the body frame
                assert!(tw.linear.x < 0.0, "step {k}: {tw:?}");
            }
        }
        assert!(m.setpoint().is_some());
        // robot 1 falls silent, the others go on
        let mut zero_from = None;
        for k in 6..=15 {
            t = k as f64 * DT;
            feed(&mut m, t, steered(all_poses(t, 0.5)[1..].to_vec()));
            let tw = twist(&m.on_tick(t));
            if tw == Twist::default() && zero_from.is_none() {
                zero_from = Some(k);
            }
        }
        // last own pose at 0.05; stale once now - 0.05 > 0.045, i.e. from 0.10
        assert_eq!(zero_from, Some(10));
        // ticks without a usable own pose: 0.0 (none), 0.01 (one pose: no velocity estimate
        // yet) and 0.10 ..= 0.15
        assert_eq!(m.counters().get(Reason::OwnPoseStale), 2 + 6);
        assert!(
            m.setpoint().is_none(),
            "restarts from the measured velocity"
        );
        assert!(m.health(t).degraded.unwrap().contains("own pose"));
        // back: one pose after the silence gives no velocity estimate (not differenced
        // across the gap), two do, then it controls
        t += DT;
        feed(&mut m, t, steered(all_poses(t, 0.5)));
        assert_eq!(twist(&m.on_tick(t)), Twist::default());
        feed(&mut m, t + 0.005, steered(all_poses(t + 0.005, 0.5)));
        t += DT;
        assert_ne!(twist(&m.on_tick(t)), Twist::default());
        assert!(m.health(t).degraded.is_none());
    }

    /// With `--output accel` a stale own pose publishes nothing.
    #[test]
    fn accel_output_holds_its_tongue_without_own_pose() {
        let mut m = machine(Output::Accel);
        // the timer waits for the own pose and a steering command
        assert_eq!(m.poll_timeout(), None);
        feed(&mut m, 0.0, vec![steer(0.0)]);
        assert!(m.on_tick(0.0).is_empty());
        assert_eq!((m.ticks(), m.poll_timeout()), (0, None));
        feed(&mut m, 0.005, all_poses(0.0, 0.0));
        assert_eq!(m.poll_timeout(), Some(f64::NEG_INFINITY));
        // the first tick answers at once (plant_sim's warm-up repeats /clock 0)
        assert_eq!(accel(&m.on_tick(0.0)), Vector3::zeros());
        // stale own pose: nothing published, counted
        assert!(commands(&m.on_tick(0.1)).is_empty());
        assert_eq!(m.counters().get(Reason::OwnPoseStale), 1);
    }

    /// Neighbour 3 falls silent: after sensor_timeout its edge is left out (u from edge 1<-2
    /// alone, as `Agent::step_available`), counted; it is taken back when it returns.
    #[test]
    fn a_stale_neighbour_edge_is_dropped_then_taken_back() {
        let mut m = machine(Output::Accel);
        let mut reference = agent();
        let s = CoreSteering::default();
        feed(&mut m, 0.0, vec![steer(0.0)]);
        let d2 = Vector3::new(0.5, 0.0, 0.0);
        let d3 = Vector3::new(0.5, -0.2, 0.0);
        let poses = |t: f64, with3: bool| {
            let mut v = vec![
                pose(0, t, 0.5, 0.0, 0.0),
                pose(1, t, 0.0, 0.0, 0.0),
                steer(0.0),
            ];
            if with3 {
                v.push(pose(2, t, 0.0, 0.2, 0.0));
            }
            v
        };
        let mut t = 0.0;
        for k in 0..=20u64 {
            t = k as f64 * DT;
            let with3 = !(3..12).contains(&k);
            feed(&mut m, t, poses(t, with3));
            let u = accel(&m.on_tick(t));
            // 3 delivered last at 0.02; silent once t - 0.02 > 0.045: from 0.07 to 0.11
            let live3 = !(7..12).contains(&k);
            let meas: Vec<_> = if live3 {
                vec![(1, d2), (2, d3)]
            } else {
                vec![(1, d2)]
            };
            let expect = reference.step_available(&meas, &s).unwrap();
            assert!((u - expect).norm() < 1e-12, "step {k}: {u} vs {expect}");
            if k == 9 {
                assert_eq!(m.silent_edges(), vec![3]);
                assert!(m.health(t).degraded.unwrap().contains("1<-3"));
            }
        }
        assert_eq!(m.counters().get(Reason::SensorTimeout), 1);
        assert_eq!(m.counters().get(Reason::SensorRecovered), 1);
        assert_eq!(m.counters().get(Reason::StepWithoutEdge), 5);
        assert!(m.silent_edges().is_empty());
        assert!(m.health(t).degraded.is_none());
    }

    /// Wrong frame, NaN, a zero quaternion and unreadable samples are dropped and counted;
    /// they never reach the controller.
    #[test]
    fn bad_samples_are_dropped_and_counted() {
        let mut m = machine(Output::Accel);
        let mut map = pose_msg(0.0, 9.0, 0.0, 0.0);
        map.header.frame_id = "map".into();
        let mut nan = pose_msg(0.0, 9.0, 0.0, 0.0);
        nan.pose.position.y = f64::NAN;
        let mut zero_q = pose_msg(0.0, 9.0, 0.0, 0.0);
        zero_q.pose.orientation = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        let mut odom =
            convert::odometry(Time::ZERO, "agent_1", &Vector3::zeros(), &Vector3::zeros());
        odom.twist.twist.angular.z = f64::INFINITY;
        let out = feed(
            &mut m,
            0.0,
            vec![
                RobotInput::Pose {
                    agent: 1,
                    sample: Ok(map),
                },
                RobotInput::Pose {
                    agent: 1,
                    sample: Ok(nan),
                },
                RobotInput::Pose {
                    agent: 2,
                    sample: Ok(zero_q),
                },
                RobotInput::Pose {
                    agent: 2,
                    sample: Err("truncated".into()),
                },
                RobotInput::Odometry {
                    agent: 0,
                    sample: Ok(Box::new(odom)),
                },
                RobotInput::Steering(Err("bad".into())),
                // an agent this loop does not read: ignored, not counted
                pose(3, 0.0, 0.0, 0.0, 0.0),
            ],
        );
        assert_eq!(m.counters().get(Reason::RobotInputWrongFrame), 1);
        assert_eq!(m.counters().get(Reason::RobotInputInvalid), 3);
        assert_eq!(m.counters().get(Reason::RobotInputUnreadable), 1);
        assert_eq!(m.counters().get(Reason::SteeringUnreadable), 1);
        assert_eq!(out.len(), 6, "one rate-limited warning each: {out:?}");
        // the good samples are used, the bad ones were not stored
        feed(&mut m, 0.0, vec![steer(0.0), pose(0, 0.0, 1.0, 0.0, 0.0)]);
        let u = accel(&m.on_tick(0.0));
        assert_eq!(u, Vector3::zeros(), "no neighbour: eta = 0, xi = 0");
        assert_eq!(m.silent_edges(), Vec::<usize>::new());
        assert_eq!(m.counters().get(Reason::StepWithoutEdge), 1);
    }

    /// A robot heading +90 degrees pushed along world +x is told to move to its right
    /// (body -y), angular z = 0; the setpoint starts from the odometry twist (body frame).
    #[test]
    fn velocity_output_is_in_the_body_frame_and_starts_from_odometry() {
        let mut m =
            RobotAgentMachine::new(agent(), 1, rules(Sensing::Odometry, Output::Velocity)).unwrap();
        let q = robot::yaw_quaternion(FRAC_PI_2);
        let odom = |agent: usize, x: f64, vx_body: f64| {
            let mut o = convert::odometry(
                Time::from_secs_f64(77.0),
                "base_link",
                &Vector3::new(x, 0.0, 0.0),
                &Vector3::new(vx_body, 0.0, 0.0),
            );
            o.pose.pose.orientation = Quaternion::new(q.x, q.y, q.z, q.w);
            RobotInput::Odometry {
                agent,
                sample: Ok(Box::new(o)),
            }
        };
        // agent 1 at -0.1 driving forward (world +y) at 0.4 m/s; others at the origin
        feed(
            &mut m,
            0.0,
            vec![
                steer(0.0),
                odom(0, -0.1, 0.4),
                odom(1, 0.0, 0.0),
                odom(2, 0.0, 0.0),
            ],
        );
        let tw = twist(&m.on_tick(0.0));
        // u = -3 * (-0.1 - 0.1) = +0.6 m/s^2 along world x; setpoint from (0, 0.4)
        let sp = m.setpoint().unwrap();
        assert!(
            (sp - Vector3::new(0.6 * DT, 0.4, 0.0)).norm() < 1e-12,
            "{sp}"
        );
        // command (0.3 dt, 0.4) world -> body (0.4, -0.3 dt)
        assert!((tw.linear.x - 0.4).abs() < 1e-12 && (tw.linear.y + 0.3 * DT).abs() < 1e-12);
        assert_eq!(tw.angular.z, 0.0);
    }

    /// Large errors saturate the acceleration, then the speed; a unicycle's yaw rate too.
    #[test]
    fn saturation_is_counted() {
        let mut m = machine(Output::Velocity);
        feed(&mut m, 0.0, vec![steer(0.0)]);
        for k in 0..200 {
            let t = k as f64 * DT;
            feed(&mut m, t, all_poses(t, 10.0));
            let tw = twist(&m.on_tick(t));
            assert!(tw.linear.x.hypot(tw.linear.y) <= 1.0 + 1e-12);
        }
        assert!(m.counters().get(Reason::SaturatedAccel) >= 190);
        assert!(m.counters().get(Reason::SaturatedSpeed) >= 100);
        assert!((m.setpoint().unwrap().norm() - 1.0).abs() < 1e-12);
        // a unicycle facing away from where it must go turns at max_yaw_rate
        let mut m = machine(Output::Unicycle);
        feed(&mut m, 0.0, vec![steer(0.0)]);
        for k in 0..50 {
            let t = k as f64 * DT;
            feed(
                &mut m,
                t,
                vec![
                    pose(0, t, 0.0, 0.0, FRAC_PI_2),
                    pose(1, t, 5.0, 0.0, 0.0),
                    pose(2, t, 5.0, 0.0, 0.0),
                ],
            );
            let tw = twist(&m.on_tick(t));
            assert!(tw.angular.z.abs() <= 1.5 + 1e-12);
            assert_eq!(tw.linear.y, 0.0);
        }
        assert!(m.counters().get(Reason::SaturatedYawRate) > 0);
    }

    /// Steering staleness is by arrival: a command stamped long ago is used when it just
    /// arrived, and the held one is replaced after steering_timeout.
    #[test]
    fn steering_times_out_by_arrival() {
        let mut m = machine(Output::Accel);
        let mut us = Vec::new();
        for k in 0..=12u64 {
            let t = k as f64 * DT;
            let mut inputs = all_poses(t, 0.0);
            if k <= 2 || k >= 10 {
                inputs.push(steer(0.5));
            }
            feed(&mut m, t, inputs);
            us.push(accel(&m.on_tick(t)).x);
        }
        // last command at 0.02, stale from 0.07 (0.05 > 0.045) until 0.10 brings a new one
        let stale: Vec<usize> = (0..us.len()).filter(|&k| us[k] != 0.5).collect();
        assert_eq!(stale, vec![7, 8, 9], "{us:?}");
        assert_eq!(m.counters().get(Reason::SteeringTimeout), 3);
    }

    #[test]
    fn velocity_outputs_need_robot_sensing() {
        let e = check_modes(Sensing::Relative, Output::Velocity, 2).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("--sensing poses"), "{e}");
        assert!(check_modes(Sensing::Relative, Output::Accel, 2).is_ok());
        assert!(check_modes(Sensing::Odometry, Output::Unicycle, 2).is_ok());
        assert!(check_modes(Sensing::Poses, Output::Unicycle, 3).is_err());
        let mut r = rules(Sensing::Poses, Output::Unicycle);
        r.lookahead = 0.0;
        let e = RobotAgentMachine::new(agent(), 1, r).unwrap_err();
        assert!(e.to_string().contains("lookahead"), "{e}");
        assert!(
            RobotAgentMachine::new(agent(), 1, rules(Sensing::Relative, Output::Accel)).is_err()
        );
    }

    fn hostile() -> impl Strategy<Value = f64> {
        prop_oneof![
            -100.0..100.0f64,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(1e300),
            Just(-1e-300),
            Just(0.0),
        ]
    }

    #[derive(Debug, Clone)]
    enum Event {
        Input(RobotInput),
        Tick,
    }

    fn event() -> impl Strategy<Value = Event> {
        let frame = prop_oneof![
            Just("world".to_string()),
            Just("map".to_string()),
            Just(String::new())
        ];
        let pose = (
            0..5usize,
            hostile(),
            hostile(),
            hostile(),
            hostile(),
            hostile(),
            frame.clone(),
        )
            .prop_map(|(agent, stamp, x, y, qz, qw, frame)| {
                let mut m = pose_msg(0.0, x, y, 0.0);
                m.header.stamp = Time::try_from_secs_f64(stamp).unwrap_or(Time::MAX);
                m.header.frame_id = frame;
                m.pose.orientation = Quaternion::new(0.0, 0.0, qz, qw);
                Event::Input(RobotInput::Pose {
                    agent,
                    sample: Ok(m),
                })
            });
        let odom = (0..5usize, hostile(), hostile(), hostile(), hostile(), frame).prop_map(
            |(agent, x, vx, wz, qw, frame)| {
                let mut o = convert::odometry(
                    Time::ZERO,
                    "b",
                    &Vector3::new(x, 0.0, 0.0),
                    &Vector3::new(vx, 0.0, 0.0),
                );
                o.header.frame_id = frame;
                o.twist.twist.angular.z = wz;
                o.pose.pose.orientation.w = qw;
                Event::Input(RobotInput::Odometry {
                    agent,
                    sample: Ok(Box::new(o)),
                })
            },
        );
        let steering = (hostile(), hostile()).prop_map(|(f, qw)| {
            let mut m = convert::steering_msg(Time::ZERO, &CoreSteering::default());
            m.linear_acceleration.x = f;
            m.orientation.w = qw;
            Event::Input(RobotInput::Steering(Ok(m)))
        });
        prop_oneof![
            3 => pose,
            2 => odom,
            1 => steering,
            1 => Just(Event::Input(RobotInput::Pose { agent: 0, sample: Err("x".into()) })),
            3 => Just(Event::Tick),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Hostile inputs (NaN, inf, huge values, wrong frames, unknown agents, any stamp) and
        /// ticks at random times: never a panic, every command finite and within the limits.
        #[test]
        fn hostile_inputs_never_break_the_limits(
            events in proptest::collection::vec((event(), 0.0..0.05f64), 1..80),
            output in prop_oneof![Just(Output::Accel), Just(Output::Velocity), Just(Output::Unicycle)],
            sensing in prop_oneof![Just(Sensing::Poses), Just(Sensing::Odometry)],
        ) {
            let mut m = RobotAgentMachine::new(agent(), 1, rules(sensing, output)).unwrap();
            let mut now = 0.0;
            for (e, dt) in events {
                now += dt;
                let out = match e {
                    Event::Input(i) => m.on_input(now, i),
                    Event::Tick => m.on_tick(now),
                };
                for c in commands(&out) {
                    match c {
                        RobotCommand::Accel(u) => prop_assert!(u.iter().all(|x| x.is_finite())),
                        RobotCommand::Twist(t) => {
                            prop_assert!(t.is_finite(), "{t:?}");
                            prop_assert!(t.linear.x.hypot(t.linear.y) <= 1.0 + 1e-9, "{t:?}");
                            prop_assert!(t.angular.z.abs() <= 1.5 + 1e-9, "{t:?}");
                        }
                    }
                }
                m.health(now);
            }
        }
    }
}
