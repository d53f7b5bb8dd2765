//! Between messages and `formation_core` values, and between stamps and steps.
//!
//! Time: the plant's step k is at `t_k = k dt` (s, [`StepClock::time`], the same `f64` as
//! `formation_core::plant::Plant::time`), stamped as `k * dt_ns` nanoseconds
//! ([`StepClock::stamp`]); a stamp is read back as a step only when it lies exactly on that
//! grid ([`StepClock::step_of`]), so every node agrees on which step a message belongs to.

use formation_core::pilot::SteeringCommand as CoreSteering;
use formation_core::vstruct::Quat;
use formation_msgs::{
    Accel, AccelStamped, Header, Odometry, Point, Pose, PoseWithCovariance, Quaternion,
    SteeringCommand, Time, Transform, TransformStamped, Twist, TwistWithCovariance, Vector3,
    Vector3Stamped, WORLD_FRAME,
};
use nalgebra::Vector3 as V3;

/// Tolerance on |q| - 1 for a steering command's quaternion.
pub const QUATERNION_TOLERANCE: f64 = 1e-6;

/// Step <-> stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepClock {
    dt: f64,
    dt_ns: i64,
}

impl StepClock {
    /// For sample time `dt` (s, > 0, at least 1 ns).
    pub fn new(dt: f64) -> Self {
        StepClock {
            dt,
            dt_ns: ((dt * 1e9).round() as i64).max(1),
        }
    }

    /// Sample time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// `t_k = k dt`, s.
    pub fn time(&self, k: u64) -> f64 {
        k as f64 * self.dt
    }

    /// The stamp of step k.
    pub fn stamp(&self, k: u64) -> Time {
        Time::from_nanos(k as i64 * self.dt_ns).unwrap_or(Time::MAX)
    }

    /// The step of a stamp, if it lies on the grid (and is not negative).
    pub fn step_of(&self, stamp: &Time) -> Option<u64> {
        let ns = stamp.to_nanos();
        if ns < 0 || !stamp.is_normalized() || ns % self.dt_ns != 0 {
            return None;
        }
        Some((ns / self.dt_ns) as u64)
    }
}

/// Message vector to nalgebra.
pub fn vec3(v: &Vector3) -> V3<f64> {
    V3::new(v.x, v.y, v.z)
}

/// nalgebra to message vector.
pub fn msg_vec(v: &V3<f64>) -> Vector3 {
    Vector3::new(v.x, v.y, v.z)
}

fn frame_ok(h: &Header) -> bool {
    h.frame_id.is_empty() || h.frame_id == WORLD_FRAME
}

/// The error for the first non-finite vector of `fields` (name, vector), naming the field.
fn finite(fields: &[(&str, &Vector3)]) -> Result<(), String> {
    match fields.iter().find(|(_, v)| !v.is_finite()) {
        Some((name, v)) => Err(format!("non-finite {name} ({}, {}, {})", v.x, v.y, v.z)),
        None => Ok(()),
    }
}

/// A relative-position measurement as `delta_ij`, or why it is unusable.
pub fn measurement(m: &Vector3Stamped) -> Result<V3<f64>, String> {
    if !frame_ok(&m.header) {
        return Err(format!(
            "frame_id `{}` (expected `{WORLD_FRAME}`)",
            m.header.frame_id
        ));
    }
    if !m.vector.is_finite() {
        return Err(format!(
            "non-finite vector ({}, {}, {})",
            m.vector.x, m.vector.y, m.vector.z
        ));
    }
    Ok(vec3(&m.vector))
}

/// A measurement message.
pub fn measurement_msg(stamp: Time, d: &V3<f64>) -> Vector3Stamped {
    Vector3Stamped {
        header: Header::world(stamp),
        vector: msg_vec(d),
    }
}

/// The steering broadcast as `formation_core` uses it, or why it is unusable.
pub fn steering(m: &SteeringCommand) -> Result<CoreSteering, String> {
    if !frame_ok(&m.header) {
        return Err(format!(
            "frame_id `{}` (expected `{WORLD_FRAME}`)",
            m.header.frame_id
        ));
    }
    finite(&[
        ("linear_acceleration", &m.linear_acceleration),
        ("angular_acceleration", &m.angular_acceleration),
        ("angular_velocity", &m.angular_velocity),
    ])?;
    if !m.orientation.is_finite() {
        let q = &m.orientation;
        return Err(format!(
            "non-finite orientation ({}, {}, {}, {})",
            q.x, q.y, q.z, q.w
        ));
    }
    if !m.orientation.is_unit(QUATERNION_TOLERANCE) {
        return Err(format!(
            "orientation is not a unit quaternion (norm {})",
            m.orientation.norm()
        ));
    }
    let q = &m.orientation;
    Ok(CoreSteering {
        f: vec3(&m.linear_acceleration),
        tau: vec3(&m.angular_acceleration),
        q: Quat {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        },
        omega: vec3(&m.angular_velocity),
    })
}

/// The steering message of a `formation_core` command.
pub fn steering_msg(stamp: Time, s: &CoreSteering) -> SteeringCommand {
    SteeringCommand {
        header: Header::world(stamp),
        linear_acceleration: msg_vec(&s.f),
        angular_acceleration: msg_vec(&s.tau),
        orientation: Quaternion::new(s.q.x, s.q.y, s.q.z, s.q.w),
        angular_velocity: msg_vec(&s.omega),
    }
}

/// An acceleration command `u_i` (linear part), or why it is unusable.
pub fn command(m: &AccelStamped) -> Result<V3<f64>, String> {
    if !frame_ok(&m.header) {
        return Err(format!(
            "frame_id `{}` (expected `{WORLD_FRAME}`)",
            m.header.frame_id
        ));
    }
    finite(&[
        ("accel.linear", &m.accel.linear),
        ("accel.angular", &m.accel.angular),
    ])?;
    Ok(vec3(&m.accel.linear))
}

/// The command message of `u_i`.
pub fn command_msg(stamp: Time, u: &V3<f64>) -> AccelStamped {
    AccelStamped {
        header: Header::world(stamp),
        accel: Accel::new(msg_vec(u), Vector3::ZERO),
    }
}

/// An operator command `(f^F, tau^F)`, or why it is unusable.
pub fn operator(m: &Accel) -> Result<(V3<f64>, V3<f64>), String> {
    finite(&[("linear", &m.linear), ("angular", &m.angular)])?;
    Ok((vec3(&m.linear), vec3(&m.angular)))
}

/// Odometry of a point at `p` (m) moving with `v` (m/s), world frame, identity orientation.
pub fn odometry(stamp: Time, child: &str, p: &V3<f64>, v: &V3<f64>) -> Odometry {
    Odometry {
        header: Header::world(stamp),
        child_frame_id: child.to_string(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point::new(p.x, p.y, p.z),
                orientation: Quaternion::IDENTITY,
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: Twist::new(msg_vec(v), Vector3::ZERO),
            covariance: [0.0; 36],
        },
    }
}

/// The transform `world -> child` of a frame at `p` (m) with attitude `q`, stamped `stamp`.
pub fn transform(stamp: Time, child: &str, p: &V3<f64>, q: &Quat) -> TransformStamped {
    TransformStamped {
        header: Header::world(stamp),
        child_frame_id: child.to_string(),
        transform: Transform {
            translation: msg_vec(p),
            rotation: Quaternion::new(q.x, q.y, q.z, q.w),
        },
    }
}

/// Position and velocity of an odometry message, or why it is unusable.
pub fn odometry_state(m: &Odometry) -> Result<(V3<f64>, V3<f64>), String> {
    if !frame_ok(&m.header) {
        return Err(format!(
            "frame_id `{}` (expected `{WORLD_FRAME}`)",
            m.header.frame_id
        ));
    }
    let p = &m.pose.pose.position;
    let v = &m.twist.twist.linear;
    if !p.is_finite() {
        return Err(format!(
            "non-finite pose.pose.position ({}, {}, {})",
            p.x, p.y, p.z
        ));
    }
    finite(&[("twist.twist.linear", v)])?;
    Ok((V3::new(p.x, p.y, p.z), vec3(v)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_round_trip_on_the_grid() {
        let c = StepClock::new(0.01);
        for k in [0u64, 1, 99, 100, 6000, 123_456] {
            assert_eq!(c.step_of(&c.stamp(k)), Some(k));
            assert_eq!(c.time(k), k as f64 * 0.01);
        }
        assert_eq!(c.step_of(&Time::new(0, 5_000_000)), None);
        assert_eq!(c.step_of(&Time::new(-1, 0)), None);
    }

    #[test]
    fn bad_messages_are_refused() {
        let mut m = measurement_msg(Time::ZERO, &V3::new(1.0, 2.0, 0.0));
        assert_eq!(measurement(&m).unwrap(), V3::new(1.0, 2.0, 0.0));
        m.vector.y = f64::NAN;
        assert!(measurement(&m).unwrap_err().contains("non-finite"));
        m.vector.y = 0.0;
        m.header.frame_id = "map".into();
        assert!(measurement(&m).unwrap_err().contains("map"));
        let s = CoreSteering::default();
        let mut sm = steering_msg(Time::ZERO, &s);
        assert_eq!(steering(&sm).unwrap(), s);
        sm.orientation.w = 2.0;
        assert!(steering(&sm).is_err());
        sm.orientation.w = f64::INFINITY;
        assert!(steering(&sm).is_err());
        let mut c = command_msg(Time::ZERO, &V3::new(0.5, 0.0, 0.0));
        assert!(command(&c).is_ok());
        c.accel.angular.x = f64::NAN;
        assert!(command(&c).unwrap_err().contains("accel.angular"));
        sm.orientation.w = 1.0;
        sm.angular_velocity.z = f64::INFINITY;
        assert!(steering(&sm).unwrap_err().contains("angular_velocity"));
        let mut o = odometry(Time::ZERO, "agent_1", &V3::zeros(), &V3::zeros());
        assert!(odometry_state(&o).is_ok());
        o.twist.twist.linear.y = f64::NAN;
        assert!(odometry_state(&o)
            .unwrap_err()
            .contains("twist.twist.linear"));
        o.pose.pose.position.x = f64::NEG_INFINITY;
        assert!(odometry_state(&o)
            .unwrap_err()
            .contains("pose.pose.position"));
        let op = Accel::new(Vector3::ZERO, Vector3::new(0.0, f64::NAN, 0.0));
        assert!(operator(&op).unwrap_err().contains("angular"));
    }
}
