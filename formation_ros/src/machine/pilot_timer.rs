//! The pilot on its own timer, with the steering point measured on the robots (pilot_node
//! `--steering-point poses | odometry`): no plant_sim, the formation is a set of robots that
//! publish `agent_<i>/pose` (`geometry_msgs/msg/PoseStamped`) or `agent_<i>/odom`
//! (`nav_msgs/msg/Odometry`) on their own clocks. The computation is
//! `formation_core::pilot::Pilot` and `formation_core::steering_point`.
//!
//! **Timer.** The pilot ticks at the sample time dt on the wall clock: tick k is at the wall
//! time k dt (so its command is stamped with the wall-clock time of the tick, on the sample
//! grid, like the robots' stamps). The binary gives the wall-clock time at `now = 0`
//! ([`TimedPilotMachine::new`]) and wakes the machine at [`TimedPilotMachine::poll_timeout`];
//! a tick that comes more than one period late steps the virtual structure over every period
//! it missed (it keeps wall time), publishes only the newest command, and counts an
//! [`Reason::Overrun`].
//!
//! **Samples.** Each agent's newest sample is kept with its *arrival* time `now`. A sample is
//! dropped and counted when it is unreadable, not in the world frame (`world_frame`), not
//! finite (or, for odometry, with an orientation that is not a unit quaternion), or not newer
//! by its own stamp than the one held. Velocities: differentiated poses over the robots'
//! stamps, or the odometry twist rotated from the body frame to the world.
//!
//! **Controlled points.** With `lookahead` l > 0 every agent's point is its look-ahead point
//! `p_i + l (cos yaw_i, sin yaw_i)` (`formation_core::robot::lookahead_point`), the point that
//! agent_node `--output unicycle` places in the shape; the steering point is theirs. (Steering
//! the axles' centroid instead makes the heading-dependent difference of up to l a disturbance
//! inside the steering loop: unicycles then orbit the reference.)
//!
//! **Staleness.** An agent whose newest sample arrived more than `sensor_timeout` ago is
//! *silent* (counted once per silence, and once when it returns). A tick at which every agent
//! has a fresh sample (and a velocity) has the steering point `p^s = sum gamma_i p_i`,
//! `v^s = sum gamma_i v_i`; any other tick steps the pilot without one (a steering controller
//! holds the last `p^s`), counted as [`Reason::SteeringPointMissed`]: a partial sum with the
//! remaining weights would be a different point.
//!
//! **Start.** The virtual structure's time starts (t = 0 of a script) at the first tick with a
//! complete steering point; until then every tick publishes the rest command (f^F = 0,
//! tau^F = 0, identity q^F, omega^F = 0), so the agents hold their shape around wherever the
//! robots are.

use formation_core::pilot::{Pilot, SteeringCommand as CoreSteering};
use formation_core::robot::{lookahead_point, lookahead_velocity, yaw_of, PoseDifference};
use formation_core::steering_point::{body_to_world, weighted_sum};
use formation_core::vstruct::Quat;
use formation_msgs::{Accel, Header, Odometry, PoseStamped, SteeringCommand};
use nalgebra::Vector3;

use super::{Action, Health};
use crate::convert::{self, StepClock};
use crate::counters::Counters;
use crate::reason::Reason;

/// Tolerance on |q| - 1 of an odometry orientation (it is normalised before use).
pub const ORIENTATION_TOLERANCE: f64 = 1e-3;

/// Where the steering point comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measured {
    /// `agent_<i>/pose`, velocities by differencing.
    Poses,
    /// `agent_<i>/odom`, velocities from the twist.
    Odometry,
}

/// The rules (from pilot_node's validated settings).
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPilotRules {
    /// gamma (Theorem 1), one weight per agent (agent i is entry i - 1).
    pub gamma: Vec<f64>,
    /// The frame every sample must be in.
    pub world_frame: String,
    /// An agent whose newest sample arrived longer ago than this (s) is silent.
    pub sensor_timeout: f64,
    /// Distance (m) of each agent's controlled point ahead of its pose along its heading; 0:
    /// the pose itself.
    pub lookahead: f64,
}

/// An input of the machine. `agent` is numbered from 1.
#[derive(Debug, Clone, PartialEq)]
pub enum TimedPilotInput {
    /// A sample of `agent_<i>/pose`.
    Pose(usize, Box<Result<PoseStamped, String>>),
    /// A sample of `agent_<i>/odom`.
    Odometry(usize, Box<Result<Odometry, String>>),
    /// A sample of `formation/pilot/cmd` (operator).
    Operator(Result<Accel, String>),
}

/// What the machine returns.
pub type TimedPilotAction = Action<SteeringCommand>;

#[derive(Debug, Clone, PartialEq)]
struct Held {
    arrived: f64,
    /// The sample's own stamp, ns (differenced as integers: seconds since the epoch as f64
    /// resolve only 0.24 us, a 2.4e-5 relative error on a 10 ms period).
    stamp: i64,
    p: Vector3<f64>,
    v: Option<Vector3<f64>>,
    silent: bool,
    /// Poses: the differencing, over stamps counted from `origin` (ns).
    diff: PoseDifference,
    origin: i64,
}

/// The pilot's timer loop (module documentation).
#[derive(Debug, Clone)]
pub struct TimedPilotMachine {
    pilot: Pilot,
    clock: StepClock,
    measured: Measured,
    rules: TimedPilotRules,
    wall_at_zero_ns: i64,
    dt_ns: i64,
    agents: Vec<Option<Held>>,
    next_tick: u64,
    started: Option<u64>,
    last_tick: Option<u64>,
    steering_point: Option<(Vector3<f64>, Vector3<f64>)>,
    steps: u64,
    counters: Counters,
}

impl TimedPilotMachine {
    /// The loop of `pilot` measuring the steering point with `measured`; `wall_at_zero_ns`:
    /// the wall-clock time (ns since the epoch) at `now = 0`; `start`: `now` at creation (the
    /// first tick is the first grid step after it).
    pub fn new(
        pilot: Pilot,
        clock: StepClock,
        measured: Measured,
        rules: TimedPilotRules,
        wall_at_zero_ns: i64,
        start: f64,
    ) -> Self {
        let dt_ns = clock.stamp(1).to_nanos().max(1);
        let agents = vec![None; rules.gamma.len()];
        let mut m = TimedPilotMachine {
            pilot,
            clock,
            measured,
            rules,
            wall_at_zero_ns,
            dt_ns,
            agents,
            next_tick: 0,
            started: None,
            last_tick: None,
            steering_point: None,
            steps: 0,
            counters: Counters::default(),
        };
        m.next_tick = m.grid_step(start) + 1;
        m
    }

    /// The newest grid step at or before `now`.
    fn grid_step(&self, now: f64) -> u64 {
        let wall = self.wall_at_zero_ns + (now * 1e9).round() as i64;
        u64::try_from(wall.div_euclid(self.dt_ns)).unwrap_or(0)
    }

    /// `now` of grid step k.
    fn time_of(&self, k: u64) -> f64 {
        (k as i64 * self.dt_ns - self.wall_at_zero_ns) as f64 * 1e-9
    }

    /// Commands published (one per tick).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Steps of the virtual structure without a steering point (after the start), whatever
    /// the pilot's source.
    pub fn missed(&self) -> u64 {
        self.counters.get(Reason::SteeringPointMissed)
    }

    /// The steering point `(p^s, v^s)` of the last tick that had one.
    pub fn steering_point(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.steering_point
    }

    /// The grid step at which the virtual structure started.
    pub fn started(&self) -> Option<u64> {
        self.started
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Counts an event of the binary's (a failed publish).
    pub fn count(&mut self, reason: Reason) {
        self.counters.bump(reason);
    }

    fn drop_input(&mut self, reason: Reason, text: String, out: &mut Vec<TimedPilotAction>) {
        self.counters.bump(reason);
        out.push(Action::warn(reason, text));
    }

    /// The controlled point (and, for odometry, its velocity in the world frame) of a sample,
    /// or the reason to drop it.
    fn read(
        &self,
        header: &Header,
        pose: &formation_msgs::Pose,
        twist: Option<&formation_msgs::Twist>,
    ) -> Result<(Vector3<f64>, Option<Vector3<f64>>), (Reason, String)> {
        if header.frame_id != self.rules.world_frame {
            return Err((
                Reason::AgentPoseWrongFrame,
                format!(
                    "frame_id `{}` (expected `{}`)",
                    header.frame_id, self.rules.world_frame
                ),
            ));
        }
        let invalid = |text: String| Err((Reason::AgentPoseInvalid, text));
        let position = &pose.position;
        if !position.is_finite() {
            return invalid(format!(
                "non-finite position ({}, {}, {})",
                position.x, position.y, position.z
            ));
        }
        if !header.stamp.is_normalized() {
            return invalid(format!("stamp {:?} is not a time", header.stamp));
        }
        let p = Vector3::new(position.x, position.y, position.z);
        let l = self.rules.lookahead;
        let o = &pose.orientation;
        let q = Quat {
            x: o.x,
            y: o.y,
            z: o.z,
            w: o.w,
        };
        // the orientation matters for a look-ahead point and for an odometry twist
        let needs_heading = l > 0.0 || twist.is_some();
        if needs_heading && !(o.is_finite() && o.is_unit(ORIENTATION_TOLERANCE)) {
            return invalid(format!(
                "orientation ({}, {}, {}, {}) is not a unit quaternion",
                o.x, o.y, o.z, o.w
            ));
        }
        let yaw = yaw_of(&q).unwrap_or(0.0); // unit: always Some
        let point = if l > 0.0 {
            lookahead_point(&p, yaw, l)
        } else {
            p
        };
        let Some(tw) = twist else {
            return Ok((point, None));
        };
        if !tw.linear.is_finite() || !tw.angular.is_finite() {
            return invalid(format!(
                "non-finite twist (linear ({}, {}, {}), angular ({}, {}, {}))",
                tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z
            ));
        }
        let body = convert::vec3(&tw.linear);
        let v = if l > 0.0 {
            lookahead_velocity(yaw, &body, tw.angular.z, l)
        } else {
            body_to_world(&q, &body)
        };
        Ok((point, Some(v)))
    }

    fn take_sample(
        &mut self,
        now: f64,
        agent: usize,
        sample: Result<(Header, Vector3<f64>, Option<Vector3<f64>>), (Reason, String)>,
        out: &mut Vec<TimedPilotAction>,
    ) {
        let what = match self.measured {
            Measured::Poses => "pose",
            Measured::Odometry => "odometry",
        };
        let (header, p, v) = match sample {
            Ok(s) => s,
            Err((reason, e)) => {
                self.drop_input(reason, format!("dropped agent_{agent}'s {what}: {e}"), out);
                return;
            }
        };
        let stamp = header.stamp.to_nanos();
        let held = self.agents[agent - 1].take();
        if let Some(h) = &held {
            if stamp <= h.stamp {
                let text = format!(
                    "dropped agent_{agent}'s {what} stamped {:.6} s: not newer than the one held ({:.6} s)",
                    stamp as f64 * 1e-9,
                    h.stamp as f64 * 1e-9
                );
                self.agents[agent - 1] = held;
                self.drop_input(Reason::AgentPoseLate, text, out);
                return;
            }
        }
        let was_silent = held.as_ref().is_some_and(|h| h.silent);
        if was_silent {
            self.counters.bump(Reason::AgentPoseRecovered);
            out.push(Action::info(format!("agent_{agent}'s {what} is back")));
        }
        // poses: a fresh pair, not across a silence; stamps counted from the first one as
        // integers (seconds since the epoch as f64 resolve only 0.24 us)
        let (mut diff, origin) = match &held {
            Some(h) if !h.silent => (h.diff, h.origin),
            _ => (PoseDifference::new(), stamp),
        };
        let v = match self.measured {
            Measured::Odometry => v,
            Measured::Poses => diff.update((stamp - origin) as f64 * 1e-9, &p),
        };
        self.agents[agent - 1] = Some(Held {
            arrived: now,
            stamp,
            p,
            v,
            silent: false,
            diff,
            origin,
        });
    }

    /// Feeds one input received at `now` (s).
    pub fn on_input(&mut self, now: f64, input: TimedPilotInput) -> Vec<TimedPilotAction> {
        let mut out = Vec::new();
        if let TimedPilotInput::Pose(agent, _) | TimedPilotInput::Odometry(agent, _) = &input {
            if *agent == 0 || *agent > self.agents.len() {
                return out; // not subscribed by the binary
            }
        }
        match input {
            TimedPilotInput::Operator(r) => {
                let res = r.and_then(|m| convert::operator(&m)).and_then(|(f, tau)| {
                    self.pilot
                        .set_operator_command(f, tau)
                        .map_err(|e| e.to_string())
                });
                if let Err(e) = res {
                    self.drop_input(
                        Reason::OperatorCommandDropped,
                        format!("dropped an operator command: {e}"),
                        &mut out,
                    );
                }
            }
            TimedPilotInput::Pose(agent, r) => {
                let s = match *r {
                    Ok(m) => self
                        .read(&m.header, &m.pose, None)
                        .map(|(p, v)| (m.header, p, v)),
                    Err(e) => Err((Reason::AgentPoseUnreadable, format!("unreadable: {e}"))),
                };
                self.take_sample(now, agent, s, &mut out);
            }
            TimedPilotInput::Odometry(agent, r) => {
                let s = match *r {
                    Ok(m) => self
                        .read(&m.header, &m.pose.pose, Some(&m.twist.twist))
                        .map(|(p, v)| (m.header, p, v)),
                    Err(e) => Err((Reason::AgentPoseUnreadable, format!("unreadable: {e}"))),
                };
                self.take_sample(now, agent, s, &mut out);
            }
        }
        out
    }

    /// The steering point from the fresh samples of every agent, after marking the silent ones.
    fn measure(
        &mut self,
        now: f64,
        out: &mut Vec<TimedPilotAction>,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let timeout = self.rules.sensor_timeout;
        let what = match self.measured {
            Measured::Poses => "pose",
            Measured::Odometry => "odometry",
        };
        let mut complete = true;
        let mut ps = Vec::with_capacity(self.agents.len());
        let mut vs = Vec::with_capacity(self.agents.len());
        for (k, slot) in self.agents.iter_mut().enumerate() {
            let Some(h) = slot else {
                complete = false;
                continue;
            };
            if !h.silent && now - h.arrived > timeout {
                h.silent = true;
                self.counters.bump(Reason::AgentPoseTimeout);
                out.push(Action::warn_once(format!(
                    "agent_{}'s {what} is silent (none for {:.3} s, timeout {timeout} s): the steering point is held",
                    k + 1,
                    now - h.arrived
                )));
            }
            match (h.silent, h.v) {
                (false, Some(v)) => {
                    ps.push(h.p);
                    vs.push(v);
                }
                _ => complete = false,
            }
        }
        if !complete {
            return None;
        }
        let p = weighted_sum(&self.rules.gamma, &ps).ok()?;
        let v = weighted_sum(&self.rules.gamma, &vs).ok()?;
        Some((p, v))
    }

    /// Wakes the machine at `now` (s): the tick(s) due.
    pub fn on_tick(&mut self, now: f64) -> Vec<TimedPilotAction> {
        let mut out = Vec::new();
        let due = self.grid_step(now);
        if due < self.next_tick {
            return out; // early
        }
        if due > self.next_tick {
            self.counters.bump(Reason::Overrun);
            out.push(Action::warn(
                Reason::Overrun,
                format!(
                    "tick {} s late: stepping {} missed periods",
                    now - self.time_of(self.next_tick),
                    due - self.next_tick
                ),
            ));
        }
        let point = self.measure(now, &mut out);
        if self.started.is_none() && point.is_some() {
            self.started = Some(due);
            out.push(Action::info(format!(
                "every agent's {} is in: the virtual structure starts (steering point {:?})",
                match self.measured {
                    Measured::Poses => "pose",
                    Measured::Odometry => "odometry",
                },
                point
                    .map(|(p, _)| p.as_slice().to_vec())
                    .unwrap_or_default()
            )));
        }
        let cmd = match self.started {
            None => CoreSteering::default(),
            Some(k0) => {
                // periods missed by a late tick: the virtual structure keeps wall time
                for missed in self.next_tick.max(k0)..due {
                    let _ = self.pilot.step(self.clock.time(missed - k0), None);
                    self.counters.bump(Reason::SteeringPointMissed);
                }
                if point.is_none() {
                    self.counters.bump(Reason::SteeringPointMissed);
                } else {
                    self.steering_point = point;
                }
                self.pilot.step(self.clock.time(due - k0), point)
            }
        };
        out.push(Action::Publish(convert::steering_msg(
            self.clock.stamp(due),
            &cmd,
        )));
        self.steps += 1;
        self.last_tick = Some(due);
        self.next_tick = due + 1;
        out
    }

    /// When the machine next wants [`TimedPilotMachine::on_tick`] (s): the next grid step.
    pub fn poll_timeout(&self) -> Option<f64> {
        Some(self.time_of(self.next_tick))
    }

    /// The pilot's health at `now`.
    pub fn health(&self, now: f64) -> Health {
        let mut values = vec![("steps".to_string(), self.steps.to_string())];
        let mut waiting = Vec::new();
        let mut silent = Vec::new();
        for (k, slot) in self.agents.iter().enumerate() {
            match slot {
                None => waiting.push(k + 1),
                Some(h) => {
                    values.push((
                        format!("agent_{}_age_s", k + 1),
                        format!("{:.3}", now - h.arrived),
                    ));
                    if h.silent || now - h.arrived > self.rules.sensor_timeout {
                        silent.push(k + 1);
                    }
                }
            }
        }
        if let Some((p, _)) = self.steering_point {
            values.push((
                "steering_point".to_string(),
                format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z),
            ));
        }
        let degraded = if !waiting.is_empty() {
            Some(format!("no sample yet from agents {waiting:?}"))
        } else if !silent.is_empty() {
            Some(format!("silent agents {silent:?}: steering point held"))
        } else {
            None
        };
        Health { degraded, values }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::config;
    use formation_core::config::Segment;
    use formation_msgs::{Point, Pose, PoseWithCovariance, Quaternion, Time, Twist};

    const DT: f64 = 0.01;
    /// Wall clock at now = 0: 1.7e9 s and a bit, off the grid.
    const WALL0: i64 = 1_700_000_000_003_000_000;
    const SHAPE: [[f64; 2]; 4] = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];

    fn rules() -> TimedPilotRules {
        TimedPilotRules {
            gamma: vec![0.25; 4],
            world_frame: "world".into(),
            sensor_timeout: 5.0 * DT,
            lookahead: 0.0,
        }
    }

    fn machine_with(source: &config::Pilot, measured: Measured) -> TimedPilotMachine {
        let p = Pilot::new(source, 2, DT).unwrap();
        TimedPilotMachine::new(p, StepClock::new(DT), measured, rules(), WALL0, 0.0)
    }

    fn machine() -> TimedPilotMachine {
        machine_with(&config::Pilot::Hold, Measured::Poses)
    }

    fn stamp(t: f64) -> Time {
        Time::from_nanos(WALL0 + (t * 1e9).round() as i64).unwrap()
    }

    fn pose(agent: usize, t: f64, x: f64, y: f64) -> TimedPilotInput {
        TimedPilotInput::Pose(
            agent,
            Box::new(Ok(PoseStamped {
                header: Header::world(stamp(t)),
                pose: Pose {
                    position: Point::new(x, y, 0.0),
                    orientation: Quaternion::IDENTITY,
                },
            })),
        )
    }

    /// Every agent at its shape offset plus `c`, moving with `v`, at t; what they returned.
    fn feed_all(
        m: &mut TimedPilotMachine,
        now: f64,
        t: f64,
        c: [f64; 2],
        v: [f64; 2],
    ) -> Vec<TimedPilotAction> {
        let mut out = Vec::new();
        for (k, d) in SHAPE.iter().enumerate() {
            out.extend(m.on_input(
                now,
                pose(k + 1, t, d[0] + c[0] + v[0] * t, d[1] + c[1] + v[1] * t),
            ));
        }
        out
    }

    fn published(out: &[TimedPilotAction]) -> Vec<&SteeringCommand> {
        out.iter()
            .filter_map(|a| match a {
                Action::Publish(m) => Some(m),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn ticks_on_the_wall_clock_grid_once_per_period() {
        let mut m = machine();
        // wall time at now = 0 is 3 ms past a grid step: the first tick is 7 ms later
        let t1 = m.poll_timeout().unwrap();
        assert!((t1 - 0.007).abs() < 1e-9, "{t1}");
        assert!(m.on_tick(t1 - 0.001).is_empty(), "early wake-up: nothing");
        let out = m.on_tick(t1);
        let p = published(&out);
        assert_eq!(p.len(), 1);
        // stamped with the wall-clock time of the tick, on the grid
        let ns = p[0].header.stamp.to_nanos();
        assert_eq!(ns, WALL0 + 7_000_000);
        assert_eq!(ns % 10_000_000, 0);
        // then every dt
        let t2 = m.poll_timeout().unwrap();
        assert!((t2 - t1 - DT).abs() < 1e-9);
        assert!(m.on_tick(t1 + 0.5 * DT).is_empty());
        assert_eq!(published(&m.on_tick(t2 + 0.002)).len(), 1);
        assert_eq!(m.steps(), 2);
        assert_eq!(m.counters().get(Reason::Overrun), 0);
        // a wake-up 3.5 periods late publishes once, the newest step, and counts an overrun
        let t3 = m.poll_timeout().unwrap();
        let out = m.on_tick(t3 + 3.5 * DT);
        let p = published(&out);
        assert_eq!(p.len(), 1);
        assert_eq!(
            p[0].header.stamp.to_nanos(),
            WALL0 + 7_000_000 + 5 * 10_000_000
        );
        assert_eq!(m.counters().get(Reason::Overrun), 1);
        assert!((m.poll_timeout().unwrap() - (t3 + 4.0 * DT)).abs() < 1e-9);
    }

    #[test]
    fn rest_command_until_every_agent_is_in_then_the_steering_point() {
        let mut m = machine();
        let mut now = m.poll_timeout().unwrap();
        // three agents only: the rest command, not started
        for (k, d) in SHAPE.iter().enumerate().take(3) {
            m.on_input(now - 0.001, pose(k + 1, now, d[0], d[1]));
        }
        let out = m.on_tick(now);
        assert_eq!(published(&out)[0].linear_acceleration.x, 0.0);
        assert!(m.started().is_none());
        assert!(m.health(now).degraded.unwrap().contains("[4]"));
        // every agent, twice (a velocity by differencing needs two poses)
        for _ in 0..2 {
            now += DT;
            let out = feed_all(&mut m, now - 0.001, now, [0.5, -2.0], [0.3, 0.1]);
            assert!(out.is_empty(), "{out:?}");
            m.on_tick(now);
        }
        assert!(m.started().is_some());
        let (p, v) = m.steering_point().unwrap();
        assert!((p - Vector3::new(0.5 + 0.3 * now, -2.0 + 0.1 * now, 0.0)).norm() < 1e-9);
        assert!((v - Vector3::new(0.3, 0.1, 0.0)).norm() < 1e-9, "{v}");
        assert!(m.health(now).degraded.is_none());
    }

    #[test]
    fn a_silent_agent_holds_the_steering_point_and_is_counted_once() {
        let src = config::Pilot::Steering {
            num: vec![10.0, 3.0, 0.2],
            den: vec![1.0, 2.0, 0.0],
            reference: Vector3::zeros(),
        };
        let mut m = machine_with(&src, Measured::Poses);
        let mut now = m.poll_timeout().unwrap();
        for _ in 0..3 {
            feed_all(&mut m, now - 0.002, now, [1.0, 0.0], [0.0, 0.0]);
            let f = published(&m.on_tick(now))[0].linear_acceleration.x;
            now += DT;
            if m.started().is_some() {
                // p^s = (1, 0) to the right of the reference: pulled back
                assert!(f < 0.0, "{f}");
            }
        }
        let missed0 = m.counters().get(Reason::SteeringPointMissed);
        // agent 3 goes quiet; the others go on: silent after 5 periods (by arrival time)
        let quiet_since = now - DT - 0.002;
        let mut silent_at = None;
        for _ in 0..10 {
            for k in [1usize, 2, 4] {
                let d = SHAPE[k - 1];
                m.on_input(now - 0.002, pose(k, now, d[0] + 1.0, d[1]));
            }
            let out = m.on_tick(now);
            if silent_at.is_none() && m.counters().get(Reason::AgentPoseTimeout) == 1 {
                silent_at = Some(now);
                assert!(out
                    .iter()
                    .any(|a| matches!(a, Action::Log { text, .. } if text.contains("agent_3"))));
            }
            now += DT;
        }
        let silent_at = silent_at.expect("agent 3 never went silent");
        assert!(silent_at - quiet_since > 5.0 * DT && silent_at - quiet_since <= 6.0 * DT + 1e-9);
        assert_eq!(
            m.counters().get(Reason::AgentPoseTimeout),
            1,
            "once per silence"
        );
        // every tick since the silence stepped without a steering point
        let missed = m.counters().get(Reason::SteeringPointMissed) - missed0;
        assert!(missed >= 5, "{missed}");
        assert!(m.health(now).degraded.unwrap().contains("silent"));
        // back: counted, and after a fresh pair of poses the steering point is complete again
        for _ in 0..2 {
            feed_all(&mut m, now - 0.002, now, [1.0, 0.0], [0.0, 0.0]);
            m.on_tick(now);
            now += DT;
        }
        assert_eq!(m.counters().get(Reason::AgentPoseRecovered), 1);
        let before = m.counters().get(Reason::SteeringPointMissed);
        feed_all(&mut m, now - 0.002, now, [1.0, 0.0], [0.0, 0.0]);
        m.on_tick(now);
        assert_eq!(m.counters().get(Reason::SteeringPointMissed), before);
    }

    #[test]
    fn bad_samples_are_dropped_and_counted() {
        let mut m = machine();
        let now = m.poll_timeout().unwrap();
        let mut wrong = pose(1, now, 0.0, 0.0);
        if let TimedPilotInput::Pose(_, r) = &mut wrong {
            r.as_mut().as_mut().unwrap().header.frame_id = "map".into();
        }
        let out = m.on_input(now, wrong);
        assert_eq!(m.counters().get(Reason::AgentPoseWrongFrame), 1);
        assert!(
            matches!(&out[0], Action::Log { text, .. } if text.contains("map") && text.contains("agent_1"))
        );
        m.on_input(now, pose(2, now, f64::NAN, 0.0));
        assert_eq!(m.counters().get(Reason::AgentPoseInvalid), 1);
        m.on_input(
            now,
            TimedPilotInput::Pose(3, Box::new(Err("short buffer".into()))),
        );
        assert_eq!(m.counters().get(Reason::AgentPoseUnreadable), 1);
        // an older (or equal) stamp than the one held
        m.on_input(now, pose(4, now, 0.0, 0.0));
        m.on_input(now, pose(4, now - DT, 0.0, 0.0));
        m.on_input(now, pose(4, now, 0.0, 0.0));
        assert_eq!(m.counters().get(Reason::AgentPoseLate), 2);
        // out-of-range agents are ignored; nothing of it reached the steering point
        assert!(m.on_input(now, pose(9, now, 0.0, 0.0)).is_empty());
        m.on_tick(now);
        assert!(m.started().is_none() && m.steering_point().is_none());
        // the world frame is a rule: a pilot told `map` takes `map`
        let p = Pilot::new(&config::Pilot::Hold, 2, DT).unwrap();
        let mut r = rules();
        r.world_frame = "map".into();
        let mut m = TimedPilotMachine::new(p, StepClock::new(DT), Measured::Poses, r, WALL0, 0.0);
        m.on_input(now, pose(1, now, 0.0, 0.0));
        assert_eq!(m.counters().get(Reason::AgentPoseWrongFrame), 1);
    }

    fn odom(agent: usize, t: f64, p: [f64; 2], yaw: f64, v_body: [f64; 2]) -> TimedPilotInput {
        let q = Quat::from_axis_angle(&Vector3::z(), yaw);
        TimedPilotInput::Odometry(
            agent,
            Box::new(Ok(Odometry {
                header: Header::world(stamp(t)),
                child_frame_id: format!("agent_{agent}"),
                pose: PoseWithCovariance {
                    pose: Pose {
                        position: Point::new(p[0], p[1], 0.0),
                        orientation: Quaternion::new(q.x, q.y, q.z, q.w),
                    },
                    covariance: [0.0; 36],
                },
                twist: formation_msgs::TwistWithCovariance {
                    twist: Twist::new(
                        formation_msgs::Vector3::new(v_body[0], v_body[1], 0.0),
                        formation_msgs::Vector3::ZERO,
                    ),
                    covariance: [0.0; 36],
                },
            })),
        )
    }

    #[test]
    fn odometry_twists_are_rotated_to_the_world() {
        let mut m = machine_with(&config::Pilot::Hold, Measured::Odometry);
        let now = m.poll_timeout().unwrap();
        // every robot faces +y (yaw 90 deg) and drives forward at 0.4 m/s: world +y
        for (k, d) in SHAPE.iter().enumerate() {
            m.on_input(
                now,
                odom(k + 1, now, *d, std::f64::consts::FRAC_PI_2, [0.4, 0.0]),
            );
        }
        m.on_tick(now);
        let (p, v) = m
            .steering_point()
            .expect("one odometry sample each is enough");
        assert!(p.norm() < 1e-12);
        assert!((v - Vector3::new(0.0, 0.4, 0.0)).norm() < 1e-12, "{v}");
        // a non-unit orientation and a NaN twist are dropped
        let mut bad = odom(1, now + DT, [0.0, 0.0], 0.0, [0.0, 0.0]);
        if let TimedPilotInput::Odometry(_, r) = &mut bad {
            r.as_mut().as_mut().unwrap().pose.pose.orientation.w = 0.5;
        }
        m.on_input(now, bad);
        m.on_input(now, odom(2, now + DT, [0.0, 0.0], 0.0, [f64::NAN, 0.0]));
        assert_eq!(m.counters().get(Reason::AgentPoseInvalid), 2);
    }

    #[test]
    fn look_ahead_points_are_steered_when_asked() {
        let p = Pilot::new(&config::Pilot::Hold, 2, DT).unwrap();
        let mut r = rules();
        r.lookahead = 0.2;
        let mut m = TimedPilotMachine::new(p, StepClock::new(DT), Measured::Poses, r, WALL0, 0.0);
        let now = m.poll_timeout().unwrap();
        let yaw = std::f64::consts::FRAC_PI_2;
        let q = Quat::from_axis_angle(&Vector3::z(), yaw);
        for t in [now - DT, now] {
            for (k, d) in SHAPE.iter().enumerate() {
                let mut s = pose(k + 1, t, d[0], d[1]);
                if let TimedPilotInput::Pose(_, r) = &mut s {
                    r.as_mut().as_mut().unwrap().pose.orientation =
                        Quaternion::new(q.x, q.y, q.z, q.w);
                }
                assert!(m.on_input(now, s).is_empty());
            }
        }
        m.on_tick(now);
        // every robot faces +y: the look-ahead points, and their centroid, are 0.2 m up
        let (ps, _) = m.steering_point().unwrap();
        assert!((ps - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-12, "{ps}");
        // the heading is needed: a pose without a unit quaternion is dropped
        m.on_input(now, pose(1, now + DT, 0.0, 0.0));
        assert_eq!(
            m.counters().get(Reason::AgentPoseInvalid),
            0,
            "identity is a heading"
        );
        let mut bad = pose(1, now + 2.0 * DT, 0.0, 0.0);
        if let TimedPilotInput::Pose(_, r) = &mut bad {
            r.as_mut().as_mut().unwrap().pose.orientation = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        }
        m.on_input(now, bad);
        assert_eq!(m.counters().get(Reason::AgentPoseInvalid), 1);
        // odometry: a unicycle turning on the spot moves its look-ahead point sideways
        let p = Pilot::new(&config::Pilot::Hold, 2, DT).unwrap();
        let mut r = rules();
        r.lookahead = 0.2;
        let mut m =
            TimedPilotMachine::new(p, StepClock::new(DT), Measured::Odometry, r, WALL0, 0.0);
        for (k, d) in SHAPE.iter().enumerate() {
            let mut s = odom(k + 1, now, *d, 0.0, [0.0, 0.0]);
            if let TimedPilotInput::Odometry(_, r) = &mut s {
                r.as_mut().as_mut().unwrap().twist.twist.angular.z = 0.5;
            }
            m.on_input(now, s);
        }
        m.on_tick(now);
        let (ps, vs) = m.steering_point().unwrap();
        assert!((ps - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-12, "{ps}");
        assert!((vs - Vector3::new(0.0, 0.1, 0.0)).norm() < 1e-12, "{vs}");
    }

    #[test]
    fn a_script_starts_with_the_steering_point() {
        let script = config::Pilot::Script(vec![Segment {
            start: 0.0,
            end: 0.02,
            linear: Vector3::new(1.0, 0.0, 0.0),
            angular: Vector3::zeros(),
        }]);
        let mut m = machine_with(&script, Measured::Poses);
        let mut now = m.poll_timeout().unwrap();
        let mut fs = Vec::new();
        for k in 0..6 {
            if k >= 2 {
                feed_all(&mut m, now - 0.001, now, [0.0, 0.0], [0.0, 0.0]);
            }
            fs.push(published(&m.on_tick(now))[0].linear_acceleration.x);
            now += DT;
        }
        // rest while waiting (ticks 0-2: the first complete point needs two poses), then the
        // script's 0.02 s from its own t = 0
        assert_eq!(fs, vec![0.0, 0.0, 0.0, 1.0, 1.0, 0.0]);
    }

    #[test]
    fn a_late_tick_keeps_the_virtual_structure_on_wall_time() {
        // tau^F = 1 rad/s^2 from t = 0: omega^F at the step n after the start is n dt exactly
        let script = config::Pilot::Script(vec![Segment {
            start: 0.0,
            end: 100.0,
            linear: Vector3::zeros(),
            angular: Vector3::new(0.0, 0.0, 1.0),
        }]);
        let mut m = machine_with(&script, Measured::Poses);
        let mut now = m.poll_timeout().unwrap();
        for _ in 0..3 {
            feed_all(&mut m, now - 0.001, now, [0.0, 0.0], [0.0, 0.0]);
            m.on_tick(now);
            now += DT;
        }
        let k0 = m.started().unwrap();
        // poses go on arriving, but the pilot wakes 7 periods late once
        let late = now + 7.0 * DT;
        feed_all(&mut m, late - 0.001, late, [0.0, 0.0], [0.0, 0.0]);
        let out = m.on_tick(late);
        let cmd = published(&out)[0];
        let k = StepClock::new(DT).step_of(&cmd.header.stamp).unwrap();
        assert_eq!(m.counters().get(Reason::Overrun), 1);
        // the broadcast of step k carries omega^F(t_k) = (k - k0) dt: every missed period was
        // integrated, so the formation's attitude is where wall time says
        let want = (k - k0) as f64 * DT;
        assert!(
            (cmd.angular_velocity.z - want).abs() < 1e-12,
            "{} vs {want}",
            cmd.angular_velocity.z
        );
    }
}
