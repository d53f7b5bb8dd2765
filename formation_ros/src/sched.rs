//! Real-time scheduling of a node's process: the setting `rt_priority` (`--rt-priority P`, or
//! `-p rt_priority:=P`) of agent_node, pilot_node and plant_sim.
//!
//! `P` = 0 (the default) leaves the process under the kernel's default scheduler
//! (SCHED_OTHER). `P` in 1..=99 puts it under SCHED_FIFO at static priority `P`, which is what
//! real-time ROS 2 deployments do for their control loops: a thread that becomes runnable
//! preempts every SCHED_OTHER thread at once, instead of waiting for the fair scheduler to
//! give it the CPU. On a loaded machine that is the difference between a command that leaves
//! the moment its measurement arrives and one that waits a time slice (README, "Many agents").
//!
//! [`apply`] sets the policy of the calling thread only. It is called once the settings are
//! read and before the DDS participant exists, so that every thread the node starts afterwards
//! (RustDDS's event loop and discovery, the MCAP writer, the signal thread) inherits it: POSIX
//! threads inherit the policy of the thread that creates them (glibc's default attribute is
//! `PTHREAD_INHERIT_SCHED`).
//!
//! The kernel's real-time throttling (`/proc/sys/kernel/sched_rt_runtime_us`, 0.95 s of each
//! second by default) still leaves the rest of the machine some time if a node spins; the nodes
//! do not spin (they sleep on their timers and inputs). SCHED_FIFO needs CAP_SYS_NICE (root)
//! or an `rtprio` limit of at least `P` (`ulimit -r`, `/etc/security/limits.conf`); without
//! either, the node refuses to start and says so, rather than run silently without it.

use thread_priority::{
    set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ScheduleParams,
    ThreadPriority, ThreadSchedulePolicy,
};

use crate::error::{Error, Result};
use crate::settings::Settings;

/// The name of the setting.
pub const SETTING: &str = "rt_priority";

/// A SCHED_FIFO static priority, 1..=99.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtPriority(u8);

impl RtPriority {
    /// `value` as a priority: `None` for 0 (the default scheduler), `Some` for 1..=99, a usage
    /// error naming `origin` (where the value came from) otherwise.
    pub fn from_value(value: i64, origin: &str) -> Result<Option<RtPriority>> {
        match value {
            0 => Ok(None),
            1..=99 => Ok(Some(RtPriority(value as u8))),
            _ => Err(Error::usage(format!(
                "{SETTING} ({origin}) must be 0 (the default scheduler) or a SCHED_FIFO priority 1..=99, got {value}"
            ))),
        }
    }

    /// The priority.
    pub fn get(self) -> u8 {
        self.0
    }
}

/// The node's `rt_priority` setting, validated ([`RtPriority::from_value`]).
pub fn from_settings(settings: &Settings) -> Result<Option<RtPriority>> {
    RtPriority::from_value(settings.integer(SETTING), settings.origin(SETTING))
}

/// What each node does with its `rt_priority` setting, once its settings are read and before
/// it starts any thread: [`from_settings`], then [`apply`] unless it is 0. Returns the
/// priority applied.
pub fn apply_setting(settings: &Settings) -> Result<Option<RtPriority>> {
    let p = from_settings(settings)?;
    if let Some(p) = p {
        apply(p)?;
    }
    Ok(p)
}

/// Puts the calling thread under SCHED_FIFO at `p` (module documentation: call it before the
/// node starts any thread). A refusal by the kernel is a runtime error that says what is
/// needed.
pub fn apply(p: RtPriority) -> Result<()> {
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    let priority = ThreadPriority::from_posix(ScheduleParams {
        sched_priority: i32::from(p.0),
    });
    set_thread_priority_and_policy(thread_native_id(), priority, policy).map_err(|e| {
        let why = match e {
            thread_priority::Error::OS(code) => std::io::Error::from_raw_os_error(code).to_string(),
            other => other.to_string(),
        };
        Error::runtime(format!(
            "{SETTING} {}: cannot run under SCHED_FIFO: {why}; it needs CAP_SYS_NICE (root) or an rtprio limit of at least {} (ulimit -r, /etc/security/limits.conf), or {SETTING} 0",
            p.0, p.0
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_is_the_default_scheduler_and_1_to_99_are_fifo_priorities() {
        assert_eq!(RtPriority::from_value(0, "default").unwrap(), None);
        assert_eq!(
            RtPriority::from_value(1, "--rt-priority")
                .unwrap()
                .map(RtPriority::get),
            Some(1)
        );
        assert_eq!(
            RtPriority::from_value(99, "--rt-priority")
                .unwrap()
                .map(RtPriority::get),
            Some(99)
        );
    }

    #[test]
    fn a_priority_outside_0_to_99_is_a_usage_error_naming_where_it_came_from() {
        for v in [-1, 100, 1000, i64::MAX, i64::MIN] {
            let e = RtPriority::from_value(v, "-p rt_priority:=").unwrap_err();
            assert_eq!(e.exit_code(), 2, "{e}");
            let text = e.to_string();
            assert!(text.contains("rt_priority (-p rt_priority:=)"), "{text}");
            assert!(text.contains(&format!("got {v}")), "{text}");
        }
    }
}
