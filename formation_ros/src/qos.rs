//! The QoS of every topic, set explicitly on both ends (ros2-client's own defaults are depth 1
//! and best effort for readers, not ROS 2's). A reader never requests more than the writer
//! offers, so both sides use the same profile. README.md ("QoS") explains each choice.

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;

/// Lockstep data (`relative_position`, `cmd_accel`, `/formation/steering`,
/// `/formation/steering_point` without `--realtime`): reliable, transient local, keep last 16.
/// Reliable because one lost sample stalls the lockstep; transient local so that a node that
/// matches late (discovery takes ~0.1-1 s) still receives the samples of the current step,
/// which removes the start-up race without a handshake; at most one sample per topic is in
/// flight per step, so 16 is ample. Transient local is also what gives these writers the
/// vendored RustDDS's tail HEARTBEAT (vendor/README.md, patch 3): a lost sample is announced
/// 250 µs after the writer fell quiet, so it costs about a step instead of a periodic
/// HEARTBEAT (100 ms-1 s). The volatile profiles below have none, which is what real time
/// wants (the next sample 10 ms later reveals a loss).
pub const LOCKSTEP: QosProfile = QosProfile::publisher_default()
    .reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(std::time::Duration::from_millis(100)),
    })
    .durability(Durability::TransientLocal)
    .history(History::KeepLast { depth: 16 });

/// Real-time sensor data (`relative_position`, `/formation/steering_point` with `--realtime`):
/// ROS 2's `sensor_data` profile (best effort, volatile, keep last 5): a late sample is worth
/// less than the next one, and a lost one is detected and counted by the agent.
pub const REALTIME_SENSOR: QosProfile = QosProfile::subscription_default()
    .reliability(Reliability::BestEffort)
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 5 });

/// Real-time commands (`cmd_accel`, `/formation/steering` with `--realtime`): reliable,
/// volatile, keep last 5: commands are few and each one matters, but an old one is never
/// replayed to a late joiner.
pub const REALTIME_COMMAND: QosProfile = QosProfile::publisher_default()
    .reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(std::time::Duration::from_millis(10)),
    })
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 5 });

/// Viewer topics (`/agent_<i>/odom`, `/formation/markers`): ROS 2's default profile
/// (reliable, volatile, keep last 10), which is what `ros2 topic echo` and RViz request.
pub const VIEWER: QosProfile = QosProfile::publisher_default()
    .reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(std::time::Duration::from_millis(10)),
    })
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 10 });

/// `/clock`: rclcpp's `ClockQoS` (best effort, volatile, keep last 1).
pub const CLOCK: QosProfile = QosProfile::subscription_default()
    .reliability(Reliability::BestEffort)
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 1 });

/// The operator topic `/formation/pilot/cmd`: ROS 2's default profile, so `ros2 topic pub`
/// (reliable by default) matches it.
pub const OPERATOR: QosProfile = VIEWER;

/// `/diagnostics`: reliable, volatile, keep last 10 (what `diagnostic_updater` publishes with).
pub const DIAGNOSTICS: QosProfile = VIEWER;

/// `/tf`: rclcpp's `DynamicBroadcasterQoS` (what `tf2_ros::TransformBroadcaster` publishes
/// with and `tf2_ros::TransformListener` requests): reliable, volatile, keep last 100.
pub const TF: QosProfile = QosProfile::publisher_default()
    .reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(std::time::Duration::from_millis(10)),
    })
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 100 });

/// Readers of robots' own topics (`agent_<i>/pose`, `agent_<i>/odom` with `--sensing poses |
/// odometry`, the pilot's `--steering-point poses | odometry`): best effort, volatile, keep
/// last 5, which matches any publisher (a best-effort reader matches reliable and best-effort
/// writers, volatile matches any durability): motion-capture drivers and robot bases publish
/// with either.
pub const ROBOT_INPUT: QosProfile = REALTIME_SENSOR;

/// Velocity commands to robots (`agent_<i>/cmd_vel`): ROS 2's default profile (reliable,
/// volatile, keep last 10), which matches both the reliable readers of `diff_drive_controller`
/// and `teleop`-style best-effort ones.
pub const ROBOT_COMMAND: QosProfile = VIEWER;

/// The readers of the lockstep topics: LOCKSTEP with a deeper reader cache (keep last 1024).
/// A reader's KeepLast history is shared by every writer of the topic, so a burst of samples
/// from someone else's writer (the fault-injection test sends 300 at once) would push the
/// plant's real sample for the current step out of a 16-deep cache before the node takes it,
/// and the lockstep would stall. History depth is not matched between reader and writer, so
/// the writers keep 16 (what a late joiner is offered).
pub const LOCKSTEP_READER: QosProfile = QosProfile::publisher_default()
    .reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(std::time::Duration::from_millis(100)),
    })
    .durability(Durability::TransientLocal)
    .history(History::KeepLast { depth: 1024 });

/// The lockstep or real-time profile of a data topic.
pub fn data(realtime: bool, sensor: bool) -> QosProfile {
    match (realtime, sensor) {
        (false, _) => LOCKSTEP,
        (true, true) => REALTIME_SENSOR,
        (true, false) => REALTIME_COMMAND,
    }
}

/// The profile of a reader of a data topic: [`data`], with [`LOCKSTEP_READER`]'s deeper cache
/// in lockstep.
pub fn reader(realtime: bool, sensor: bool) -> QosProfile {
    if realtime {
        data(realtime, sensor)
    } else {
        LOCKSTEP_READER
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The vendored RustDDS gives a reliable writer its tail HEARTBEAT (the loss repair of the
    // lockstep) by durability alone (vendor/README.md, patch 3): the lockstep writers must be
    // transient local and reliable, and the real-time ones volatile (else each of their samples
    // costs a HEARTBEAT chain).
    #[test]
    fn only_the_lockstep_writers_are_transient_local() {
        assert_eq!(LOCKSTEP.durability, Durability::TransientLocal);
        assert!(matches!(LOCKSTEP.reliability, Reliability::Reliable { .. }));
        for (name, p) in [
            ("REALTIME_SENSOR", REALTIME_SENSOR),
            ("REALTIME_COMMAND", REALTIME_COMMAND),
            ("VIEWER", VIEWER),
            ("CLOCK", CLOCK),
            ("TF", TF),
        ] {
            assert_eq!(p.durability, Durability::Volatile, "{name}");
        }
        for sensor in [false, true] {
            assert_eq!(data(false, sensor), LOCKSTEP);
            assert_eq!(data(true, sensor).durability, Durability::Volatile);
        }
    }
}
