//! The steering point of Theorem 1 from the robots' own measurements: `p^s = sum_i gamma_i p_i`
//! and `v^s = sum_i gamma_i v_i` (m, m/s, world frame), with `gamma L = 0`, `gamma 1 = 1`
//! ([`crate::graph::SensingGraph::gamma`]).
//!
//! Where the velocities come from:
//! * **poses** (`geometry_msgs/msg/PoseStamped`): differentiated, `v_i = (p_i(t_1) - p_i(t_0))
//!   / (t_1 - t_0)` over the robot's own stamps of two consecutive poses
//!   ([`crate::robot::PoseDifference`]);
//! * **odometry** (`nav_msgs/msg/Odometry`): the twist, which ROS gives in the body frame
//!   (`child_frame_id`), rotated into the world frame by the pose's orientation
//!   ([`body_to_world`]).
//!
//! Quaternions are scalar-last `(x, y, z, w)` ([`Quat`]); yaw, look-ahead points and planar
//! frames are [`crate::robot`]'s.

use nalgebra::Vector3;

use crate::error::{CoreError, Result};
use crate::vstruct::Quat;

/// `sum_i w_i x_i`: the steering point `p^s` (or `v^s`) of the agents' positions (or
/// velocities) `xs` with the weights `gamma`. Refused when the counts differ or a value is not
/// finite.
pub fn weighted_sum(gamma: &[f64], xs: &[Vector3<f64>]) -> Result<Vector3<f64>> {
    if gamma.len() != xs.len() {
        return Err(CoreError::dimension(
            "steering point",
            format!("{} values (one per agent)", gamma.len()),
            xs.len().to_string(),
        ));
    }
    let mut s = Vector3::zeros();
    for (g, x) in gamma.iter().zip(xs) {
        s += x * *g;
    }
    if !s.iter().all(|v| v.is_finite()) {
        return Err(CoreError::numerical(
            "steering point",
            format!("not finite: {:?}", s.as_slice()),
        ));
    }
    Ok(s)
}

/// A body-frame vector (a twist's linear part, expressed in `child_frame_id`) in the world
/// frame: `R(q) v`, `q` the body's orientation in the world (normalised first).
pub fn body_to_world(q: &Quat, v: &Vector3<f64>) -> Vector3<f64> {
    q.rotation() * v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_sum_is_the_gamma_average() {
        let xs = [
            Vector3::new(1.0, 1.0, 0.0),
            Vector3::new(-1.0, 1.0, 0.0),
            Vector3::new(-1.0, -1.0, 0.0),
            Vector3::new(3.0, -1.0, 0.0),
        ];
        let s = weighted_sum(&[0.25; 4], &xs).unwrap();
        assert!((s - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
        let s = weighted_sum(&[0.5, 0.0, 0.0, 0.5], &xs).unwrap();
        assert_eq!(s, Vector3::new(2.0, 0.0, 0.0));
        assert!(weighted_sum(&[0.5, 0.5], &xs).is_err());
        let mut bad = xs;
        bad[2].y = f64::NAN;
        assert!(weighted_sum(&[0.25; 4], &bad).is_err());
    }

    #[test]
    fn body_velocities_turn_with_the_yaw() {
        // facing +y (yaw 90 deg): forward in the body is +y in the world
        let q = Quat::from_axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2);
        let v = body_to_world(&q, &Vector3::new(1.0, 0.0, 0.0));
        assert!((v - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15, "{v}");
        // body +y (left) is world -x then
        let v = body_to_world(&q, &Vector3::new(0.0, 2.0, 0.0));
        assert!((v - Vector3::new(-2.0, 0.0, 0.0)).norm() < 1e-15, "{v}");
        // a non-normalised quaternion is normalised first
        let q2 = Quat {
            x: 0.0,
            y: 0.0,
            z: 2.0 * q.z,
            w: 2.0 * q.w,
        };
        assert!((body_to_world(&q2, &Vector3::x()) - Vector3::y()).norm() < 1e-15);
    }
}
