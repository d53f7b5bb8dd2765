//! The nodes' protocols as sans-IO state machines (ARCHITECTURE.md, "Step machines"): each is
//! fed its inputs (decoded samples, or why they could not be decoded) and the time `now`
//! (seconds of a monotonic clock, an input like any other), and returns what to do
//! ([`Action`]s: publish, log); it also says when it next wants to be woken
//! (`poll_timeout`). Which inputs complete a step, lateness, staleness, timeouts, fault
//! policies and what is counted live here, and only here; the binaries move bytes between DDS
//! and these machines, and the unit tests drive them with a simulated clock.
//!
//! * [`agent::AgentMachine`]: one agent's controller loop (agent_node);
//! * [`plant::PlantMachine`]: the plant, the sensors' timing and the commands' bookkeeping
//!   (plant_sim);
//! * [`pilot::PilotMachine`]: the pilot's answers to the steering point (pilot_node);
//! * [`pilot_timer::TimedPilotMachine`]: the pilot on its own timer, the steering point
//!   measured on the robots' poses or odometry (pilot_node `--steering-point poses |
//!   odometry`);
//! * [`robot::RobotAgentMachine`]: one agent on real robots, poses in, velocity commands out
//!   (agent_node `--sensing poses | odometry`).

pub mod agent;
pub mod pilot;
pub mod pilot_timer;
pub mod plant;
pub mod robot;

use crate::reason::Reason;

/// Severity of a log line an [`Action::Log`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Information (a state change: joined, recovered).
    Info,
    /// A warning: a fault. With a `limit` the binary rate-limits it per reason.
    Warn,
}

/// What a machine asks its binary to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action<P> {
    /// Publish this message.
    Publish(P),
    /// Log `text` at `level`; with `limit: Some(reason)`, at most once per second per reason
    /// (repeated faults), else always (state changes, said once).
    Log {
        /// Severity.
        level: Level,
        /// Rate-limit key.
        limit: Option<Reason>,
        /// The line.
        text: String,
    },
}

impl<P> Action<P> {
    /// A rate-limited warning about `reason`.
    pub fn warn(reason: Reason, text: String) -> Self {
        Action::Log {
            level: Level::Warn,
            limit: Some(reason),
            text,
        }
    }

    /// A warning said once (a state change into a fault).
    pub fn warn_once(text: String) -> Self {
        Action::Log {
            level: Level::Warn,
            limit: None,
            text,
        }
    }

    /// An information line (said once).
    pub fn info(text: String) -> Self {
        Action::Log {
            level: Level::Info,
            limit: None,
            text,
        }
    }
}

/// A node's health for `/diagnostics` ([`crate::diagnostics`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Health {
    /// Whether a fault is active now (a silent sensor, a stale steering command, a braked
    /// agent), which makes the status WARN even when no counter grew.
    pub degraded: Option<String>,
    /// Key/values beyond the counters: input ages, steps, state.
    pub values: Vec<(String, String)>,
}
