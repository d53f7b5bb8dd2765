//! Why an input was dropped, or what fault was handled: one typed reason, which is also the key
//! of every counter ([`crate::counters::Counters`]) in the logs, in `summary.json` and on
//! `/diagnostics`. The key is the reason's snake_case name ([`Reason::key`]); it never changes
//! with the wording of a log message.

use std::fmt;

/// Severity of a reason on `/diagnostics`: a node that counted a [`Severity::Warn`] reason in
/// the last report period reports WARN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// Bookkeeping: expected in normal operation (a repeated sample during warm-up, a viewer
    /// write skipped).
    Info,
    /// A fault handled: a dropped sample, a stale input, a braked agent.
    Warn,
}

macro_rules! reasons {
    ($( $(#[doc = $doc:literal])* $variant:ident => $key:literal, $sev:ident; )*) => {
        /// A dropped input or a handled fault (module documentation).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Reason {
            $( $(#[doc = $doc])* $variant, )*
        }

        impl Reason {
            /// Every reason, in declaration order.
            pub const ALL: &'static [Reason] = &[$(Reason::$variant),*];

            /// The counter key (snake_case, stable).
            pub const fn key(self) -> &'static str {
                match self { $(Reason::$variant => $key,)* }
            }

            /// Whether it is a fault (WARN on `/diagnostics`) or bookkeeping.
            pub const fn severity(self) -> Severity {
                match self { $(Reason::$variant => Severity::$sev,)* }
            }
        }
    };
}

reasons! {
    // ---- measurements (agent_node) ----
    /// A relative-position sample that could not be decoded.
    MeasurementUnreadable => "dropped_measurement_unreadable", Warn;
    /// A measurement stamped off the sample grid (lockstep and `--sensing relative`).
    MeasurementOffGrid => "dropped_measurement_off_grid", Warn;
    /// A measurement with NaN/inf or a frame other than `world`.
    MeasurementInvalid => "dropped_measurement_invalid", Warn;
    /// A measurement for a step already computed.
    MeasurementLate => "late_measurement", Warn;
    /// Real time: a measurement stamped further ahead of the stream than the time elapsed
    /// allows (a stamp far in the future).
    MeasurementFuture => "dropped_measurement_future", Warn;
    /// A second measurement of one edge for one step.
    MeasurementDuplicate => "duplicate_measurement", Warn;
    /// Step 0 repeated by the plant's real-time warm-up (answered again).
    MeasurementRepeated => "repeated_measurement", Info;
    /// An edge whose last sample is older than `sensor_timeout`: its term is dropped from
    /// eta_p,i (counted once per silence).
    SensorTimeout => "sensor_timeout", Warn;
    /// A silent edge that delivered again (counted once per return).
    SensorRecovered => "sensor_recovered", Info;
    /// Real time: the sensors returned at a step behind the agent's own period (the plant had
    /// stalled): the agent follows the plant's steps again, its command stamps go back once.
    OwnPeriodRewound => "own_period_rewound", Info;
    /// A step computed with at least one edge dropped.
    StepWithoutEdge => "steps_without_edge", Warn;
    /// An input set of a step discarded because too many were pending.
    IncompleteSetDiscarded => "discarded_incomplete_set", Warn;
    /// Real time: an incomplete input set overtaken by a newer complete one.
    IncompleteSetOvertaken => "incomplete_set_overtaken", Info;
    /// Real time: a complete measurement set before any steering command.
    NoSteeringYet => "no_steering_yet", Info;
    /// A step whose inputs the controller refused.
    ControllerRejected => "rejected_by_controller", Warn;
    // ---- steering (agent_node, plant_sim) ----
    /// A steering sample that could not be decoded.
    SteeringUnreadable => "dropped_steering_unreadable", Warn;
    /// A steering command stamped off the sample grid.
    SteeringOffGrid => "dropped_steering_off_grid", Warn;
    /// A steering command with NaN/inf or a non-unit quaternion.
    SteeringInvalid => "dropped_steering_invalid", Warn;
    /// A steering command for a step already done (or older than the one held).
    SteeringLate => "late_steering", Warn;
    /// A second steering command for one step.
    SteeringDuplicate => "duplicate_steering", Warn;
    /// Real time: a steering command stamped further ahead than the time elapsed allows.
    SteeringFuture => "dropped_steering_future", Warn;
    /// Lockstep plant: a steering command for a step it is not at.
    SteeringUnexpectedStamp => "dropped_steering_unexpected_stamp", Warn;
    /// Real time: a step computed with a steering command older than `steering_timeout`
    /// (replaced by f^F = 0, tau^F = 0, omega^F = 0 and the last q^F).
    SteeringTimeout => "steering_timeout", Warn;
    /// A matched writer on the steering topic beyond the first (someone else is steering).
    UnexpectedSteeringPublisher => "unexpected_steering_publisher", Warn;
    // ---- commands (plant_sim) ----
    /// A command sample that could not be decoded.
    CommandUnreadable => "dropped_command_unreadable", Warn;
    /// A command stamped off the sample grid.
    CommandOffGrid => "dropped_command_off_grid", Warn;
    /// A command with NaN/inf.
    CommandInvalid => "dropped_command_invalid", Warn;
    /// Lockstep: a command for a step the plant is not at yet.
    CommandUnexpectedStamp => "dropped_command_unexpected_stamp", Warn;
    /// A command for a step already done (or older than the one held).
    CommandLate => "late_command", Warn;
    /// A second command of one agent for one step.
    CommandDuplicate => "duplicate_command", Warn;
    /// Real time: an agent-step braked because its last command is older than
    /// `command_timeout`.
    CommandTimeout => "command_timeout", Warn;
    /// Real time: an agent-step with no command received yet (zero applied).
    NoCommandYet => "no_command_yet", Info;
    /// Real time: a tick that came more than one period late.
    Overrun => "overrun", Warn;
    // ---- steering point and operator (pilot_node) ----
    /// A steering-point sample that could not be decoded.
    SteeringPointUnreadable => "dropped_steering_point_unreadable", Warn;
    /// A steering point stamped off the sample grid.
    SteeringPointOffGrid => "dropped_steering_point_off_grid", Warn;
    /// A steering point with NaN/inf.
    SteeringPointInvalid => "dropped_steering_point_invalid", Warn;
    /// A steering point for a step already answered.
    SteeringPointLate => "late_steering_point", Warn;
    /// A second steering point for one step.
    SteeringPointDuplicate => "duplicate_steering_point", Warn;
    /// Real time: a steering point stamped further ahead than the time elapsed allows.
    SteeringPointFuture => "dropped_steering_point_future", Warn;
    /// Step 0 repeated by the plant's real-time warm-up (answered again).
    SteeringPointRepeated => "repeated_steering_point", Info;
    /// Real time: a step without a steering point (lost sample); the pilot held the last one.
    SteeringPointMissed => "missed_steering_point", Warn;
    /// An operator command that could not be used.
    OperatorCommandDropped => "dropped_operator_command", Warn;
    // ---- any node ----
    /// A DDS write that failed.
    PublishFailed => "publish_failed", Warn;
    /// A viewer topic (odometry, markers, `/clock`) not written to DDS: no reader matched.
    ViewerWriteSkipped => "viewer_writes_without_subscriber", Info;
    /// Test hook: a NaN sample published on purpose.
    InjectedNan => "injected_nan", Info;
    // ---- robot inputs and outputs (agent_node --sensing poses | odometry, --output ...) ----
    /// A robot pose or odometry sample that could not be decoded.
    RobotInputUnreadable => "dropped_robot_input_unreadable", Warn;
    /// A robot pose or odometry sample with NaN/inf or a zero quaternion.
    RobotInputInvalid => "dropped_robot_input_invalid", Warn;
    /// A robot pose or odometry sample in a frame other than `world_frame`.
    RobotInputWrongFrame => "dropped_robot_input_wrong_frame", Warn;
    /// A tick with the agent's own pose older than `sensor_timeout` (or none yet): a zero
    /// velocity command (none with `--output accel`).
    OwnPoseStale => "own_pose_stale", Warn;
    /// A tick whose acceleration command exceeded `max_accel` (clamped).
    SaturatedAccel => "saturated_accel", Warn;
    /// A tick whose velocity setpoint hit `max_speed` (clamped).
    SaturatedSpeed => "saturated_speed", Warn;
    /// A tick whose unicycle yaw rate hit `max_yaw_rate` (clamped).
    SaturatedYawRate => "saturated_yaw_rate", Warn;
    // ---- agents' poses and odometry (pilot_node --steering-point poses | odometry) ----
    /// An `agent_<i>/pose` or `agent_<i>/odom` sample that could not be decoded.
    AgentPoseUnreadable => "dropped_agent_pose_unreadable", Warn;
    /// An agent's pose or odometry in a frame other than the world frame.
    AgentPoseWrongFrame => "dropped_agent_pose_wrong_frame", Warn;
    /// An agent's pose or odometry with NaN/inf (or a non-unit orientation).
    AgentPoseInvalid => "dropped_agent_pose_invalid", Warn;
    /// An agent's pose or odometry stamped no later than the one held.
    AgentPoseLate => "late_agent_pose", Warn;
    /// An agent whose newest pose arrived more than `sensor_timeout` ago (counted once per
    /// silence): the steering point is held.
    AgentPoseTimeout => "agent_pose_timeout", Warn;
    /// A silent agent's pose that arrived again (counted once per return).
    AgentPoseRecovered => "agent_pose_recovered", Info;
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_snake_case() {
        let mut keys: Vec<&str> = Reason::ALL.iter().map(|r| r.key()).collect();
        assert!(keys
            .iter()
            .all(|k| k.chars().all(|c| c.is_ascii_lowercase() || c == '_')));
        keys.sort_unstable();
        let n = keys.len();
        keys.dedup();
        assert_eq!(keys.len(), n, "duplicate counter key");
        assert_eq!(Reason::CommandTimeout.to_string(), "command_timeout");
    }
}
