//! Kinematics between the formation controller and real robots: what `agent_node --sensing
//! poses | odometry --output velocity | unicycle` computes besides the agent's own equations
//! ([`crate::agent`]). Pure functions and small state; time steps are inputs.
//!
//! ## Frames and units
//! Positions `p` (m) and velocities (m/s) in the inertial world frame (REP-103, `world` by
//! default); the yaw `theta` (rad) of a robot is its heading about the world z axis; the body
//! frame is x forward, y left, z up (REP-103). Planar rotation
//! `R(theta) = [[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]]` takes body vectors to world:
//! `v_world = R(theta) v_body` ([`world_from_body`]), `v_body = R(theta)^T v_world`
//! ([`body_from_world`]).
//!
//! * **Yaw from a quaternion** `q = (x, y, z, w)` (scalar last, as ROS):
//!   `theta = atan2(2 (w z + x y), w^2 + x^2 - y^2 - z^2)` ([`yaw_of`]); homogeneous in `q`,
//!   so a quaternion that is not quite unit gives the same yaw. For a robot with small roll
//!   and pitch.
//! * **Velocity setpoint** ([`VelocitySetpoint`]). The controller commands an acceleration
//!   `u_k` (m/s^2) held on `[t_k, t_k + dt)`; a velocity-driven robot is given the velocity the
//!   double integrator would have: with the integrator state `v_k` (the velocity setpoint),
//!   `a_k = clamp(u_k, max_accel)`, `v_{k+1} = clamp(v_k + a_k dt, max_speed)`, and the command
//!   held on the interval is the mean `c_k = (v_k + v_{k+1}) / 2`, which moves the point by
//!   exactly `v_k dt + a_k dt^2 / 2`, as the double integrator (1) does under a zero-order hold
//!   (so an ideal velocity-tracking robot samples like the plant the controller was designed
//!   for). `clamp(x, m)` scales `x` to norm `m` when `|x| > m`. The state is the clamped value
//!   (no wind-up: a long saturation does not store velocity beyond the limit). The state starts
//!   from the robot's measured velocity.
//! * **Holonomic robots** (`--output velocity`): `Twist.linear = R(theta)^T c_k` (body frame),
//!   `Twist.angular.z = 0`: the robot is steered as a point, its heading is left alone.
//! * **Differential-drive robots** (`--output unicycle`): `x' = v cos theta`, `y' = v sin
//!   theta`, `theta' = omega`. Through the look-ahead (near-identity) point at distance `l > 0`
//!   (m) ahead of the wheel axle, `p_l = p + l (cos theta, sin theta)` ([`lookahead_point`]),
//!   `p_l' = R(theta) diag(1, l) (v, omega)` ([`lookahead_velocity_of_unicycle`]), which is
//!   invertible for `l > 0`: for a desired look-ahead velocity `w`,
//!   `v = cos theta w_x + sin theta w_y`, `omega = (-sin theta w_x + cos theta w_y) / l`
//!   ([`unicycle_from_lookahead`]). The formation is then a formation of the look-ahead points
//!   (the agents' `delta_ij` are differences of look-ahead points, and the shape applies to
//!   them), and the velocity setpoint integrates `u` for the look-ahead point
//!   ([`VelocitySetpoint::step_unicycle`]): `(v, omega)` come from `c_k`, then
//!   `|v| <= max_speed` and `|omega| <= max_yaw_rate`; when a clamp acts, the state becomes the
//!   look-ahead velocity actually commanded (no wind-up). The robot's own point `p` trails the
//!   look-ahead point by `l` and turns in place when `w` points behind it.
//! * **Velocity from poses** ([`PoseDifference`]): `v ~ (p_k - p_{k-1}) / (s_k - s_{k-1})`
//!   over consecutive pose stamps `s` of one robot (one clock, so its offset cancels); the
//!   initial setpoint when no odometry twist is available.
//! * **Velocity from odometry**: ROS's `nav_msgs/Odometry` gives its twist in
//!   `child_frame_id` (the body): world velocity of the look-ahead point
//!   `R(theta) (v_x, v_y + l omega)` ([`lookahead_velocity`]), `l = 0` for the robot's point.

use nalgebra::Vector3;

use crate::error::{CoreError, Result};
use crate::vstruct::Quat;

/// The yaw (rad, in `(-pi, pi]`) of a quaternion about the world z axis (module docs); `None`
/// for a zero or non-finite quaternion.
pub fn yaw_of(q: &Quat) -> Option<f64> {
    if !q.is_finite() || q.norm() == 0.0 {
        return None;
    }
    let s = 2.0 * (q.w * q.z + q.x * q.y);
    let c = q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z;
    Some(s.atan2(c))
}

/// The quaternion of a pure yaw `theta` (rad) about z.
pub fn yaw_quaternion(theta: f64) -> Quat {
    let (s, c) = (0.5 * theta).sin_cos();
    Quat {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// `R(theta) v`: a body-frame vector in the world frame (z unchanged).
pub fn world_from_body(theta: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = theta.sin_cos();
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// `R(theta)^T v`: a world-frame vector in the body frame (z unchanged).
pub fn body_from_world(theta: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = theta.sin_cos();
    Vector3::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z)
}

/// The look-ahead point `p + l (cos theta, sin theta, 0)` (m).
pub fn lookahead_point(p: &Vector3<f64>, theta: f64, l: f64) -> Vector3<f64> {
    let (s, c) = theta.sin_cos();
    p + Vector3::new(l * c, l * s, 0.0)
}

/// World velocity (m/s) of the look-ahead point at `l` (m) of a body moving with body-frame
/// linear velocity `body_linear` (m/s) and yaw rate `yaw_rate` (rad/s):
/// `R(theta) (v_x, v_y + l omega, v_z)`. With `l = 0`, the body's world velocity.
pub fn lookahead_velocity(
    theta: f64,
    body_linear: &Vector3<f64>,
    yaw_rate: f64,
    l: f64,
) -> Vector3<f64> {
    world_from_body(
        theta,
        &Vector3::new(body_linear.x, body_linear.y + l * yaw_rate, body_linear.z),
    )
}

/// `p_l' = R(theta) diag(1, l) (v, omega)`: the look-ahead velocity (m/s, world) of a unicycle
/// driving at `v` (m/s) and turning at `omega` (rad/s).
pub fn lookahead_velocity_of_unicycle(theta: f64, v: f64, omega: f64, l: f64) -> Vector3<f64> {
    lookahead_velocity(theta, &Vector3::new(v, 0.0, 0.0), omega, l)
}

/// A unicycle command: forward speed `v` (m/s, body x) and yaw rate `omega` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnicycleCommand {
    /// Forward speed, m/s.
    pub v: f64,
    /// Yaw rate, rad/s.
    pub omega: f64,
}

/// The inverse of [`lookahead_velocity_of_unicycle`] for `l > 0`: the `(v, omega)` that move
/// the look-ahead point with world velocity `w` (m/s): `v = cos theta w_x + sin theta w_y`,
/// `omega = (-sin theta w_x + cos theta w_y) / l`.
pub fn unicycle_from_lookahead(theta: f64, w: &Vector3<f64>, l: f64) -> UnicycleCommand {
    let b = body_from_world(theta, w);
    UnicycleCommand {
        v: b.x,
        omega: b.y / l,
    }
}

/// `x` scaled to norm `max` if longer, and whether it was.
pub fn clamp_norm(x: &Vector3<f64>, max: f64) -> (Vector3<f64>, bool) {
    let n = x.norm();
    if n > max {
        (x * (max / n), true)
    } else {
        (*x, false)
    }
}

/// The robot's limits: all finite and > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest speed of the commanded point, m/s (and `|v|` of a unicycle).
    pub max_speed: f64,
    /// Largest acceleration of the commanded point, m/s^2.
    pub max_accel: f64,
    /// Largest yaw rate of a unicycle, rad/s.
    pub max_yaw_rate: f64,
}

impl Limits {
    /// Checked limits; the error names the field.
    pub fn new(max_speed: f64, max_accel: f64, max_yaw_rate: f64) -> Result<Self> {
        for (name, v, unit) in [
            ("max_speed", max_speed, "m/s"),
            ("max_accel", max_accel, "m/s^2"),
            ("max_yaw_rate", max_yaw_rate, "rad/s"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::numerical(
                    "robot limits",
                    format!("{name} must be finite and > 0 {unit}, got {v}"),
                ));
            }
        }
        Ok(Limits {
            max_speed,
            max_accel,
            max_yaw_rate,
        })
    }
}

/// Which limits acted in one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Saturation {
    /// `|u| > max_accel`.
    pub accel: bool,
    /// The setpoint (or the unicycle's `|v|`) hit `max_speed`.
    pub speed: bool,
    /// The unicycle's `|omega|` hit `max_yaw_rate`.
    pub yaw_rate: bool,
}

impl Saturation {
    /// Whether any limit acted.
    pub fn any(&self) -> bool {
        self.accel || self.speed || self.yaw_rate
    }
}

/// The velocity setpoint of the commanded point (the robot's point, or its look-ahead point):
/// the integrator of the acceleration commands, clamped (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocitySetpoint {
    v: Vector3<f64>,
}

impl VelocitySetpoint {
    /// Starts at the measured velocity `v0` (m/s, world), clamped to `max_speed` (and whether
    /// it was). A non-finite `v0` starts at 0.
    pub fn new(v0: &Vector3<f64>, limits: &Limits) -> (Self, bool) {
        let v0 = if v0.iter().all(|x| x.is_finite()) {
            *v0
        } else {
            Vector3::zeros()
        };
        let (v, clamped) = clamp_norm(&v0, limits.max_speed);
        (VelocitySetpoint { v }, clamped)
    }

    /// The setpoint `v_k` (m/s, world).
    pub fn value(&self) -> Vector3<f64> {
        self.v
    }

    /// One step with acceleration `u` (m/s^2, world) over `dt` (s): the command velocity
    /// `c_k = (v_k + v_{k+1}) / 2` (m/s, world) for `[t_k, t_k + dt)`, and the limits that
    /// acted. A non-finite `u` is taken as 0.
    pub fn step(
        &mut self,
        u: &Vector3<f64>,
        dt: f64,
        limits: &Limits,
    ) -> (Vector3<f64>, Saturation) {
        let u = if u.iter().all(|x| x.is_finite()) {
            *u
        } else {
            Vector3::zeros()
        };
        let (a, accel) = clamp_norm(&u, limits.max_accel);
        let (next, speed) = clamp_norm(&(self.v + a * dt), limits.max_speed);
        let c = (self.v + next) * 0.5;
        self.v = next;
        (
            c,
            Saturation {
                accel,
                speed,
                yaw_rate: false,
            },
        )
    }

    /// One step for a unicycle whose look-ahead point (at `l` > 0 m, yaw `theta`) this setpoint
    /// is: [`VelocitySetpoint::step`], then `(v, omega)` of the command velocity
    /// ([`unicycle_from_lookahead`]) clamped to `max_speed` and `max_yaw_rate`; when either
    /// clamp acts, the state becomes the look-ahead velocity that the clamped `(v, omega)`
    /// give (no wind-up).
    pub fn step_unicycle(
        &mut self,
        u: &Vector3<f64>,
        dt: f64,
        theta: f64,
        l: f64,
        limits: &Limits,
    ) -> (UnicycleCommand, Saturation) {
        let (c, mut sat) = self.step(u, dt, limits);
        let mut cmd = unicycle_from_lookahead(theta, &c, l);
        if cmd.v.abs() > limits.max_speed {
            cmd.v = cmd.v.signum() * limits.max_speed;
            sat.speed = true;
        }
        if cmd.omega.abs() > limits.max_yaw_rate {
            cmd.omega = cmd.omega.signum() * limits.max_yaw_rate;
            sat.yaw_rate = true;
        }
        if sat.yaw_rate {
            let mut w = lookahead_velocity_of_unicycle(theta, cmd.v, cmd.omega, l);
            w.z = 0.0;
            self.v = w;
        }
        (cmd, sat)
    }
}

/// A velocity estimate by differencing consecutive positions of one robot over their stamps
/// (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseDifference {
    last: Option<(f64, Vector3<f64>)>,
    velocity: Option<Vector3<f64>>,
}

impl PoseDifference {
    /// No sample yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes the position `p` (m) stamped `t` (s, the robot's clock) and returns the estimate
    /// `(p - p_last) / (t - t_last)`. A stamp that does not advance (a repeated sample, a
    /// clock that jumped back) restarts the estimate: `None` until the next sample.
    pub fn update(&mut self, t: f64, p: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.velocity = match self.last {
            Some((t0, p0)) if t > t0 => Some((p - p0) / (t - t0)),
            _ => None,
        };
        self.last = Some((t, *p));
        self.velocity
    }

    /// The last estimate.
    pub fn velocity(&self) -> Option<Vector3<f64>> {
        self.velocity
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn limits() -> Limits {
        Limits::new(1.0, 2.0, 1.5).unwrap()
    }

    #[test]
    fn yaw_of_pure_yaw_and_scaled_quaternions() {
        for theta in [0.0, 0.3, -2.0, PI - 1e-9, -PI / 2.0] {
            let q = yaw_quaternion(theta);
            assert!((yaw_of(&q).unwrap() - theta).abs() < 1e-12, "{theta}");
            let q2 = Quat {
                x: 3.0 * q.x,
                y: 3.0 * q.y,
                z: 3.0 * q.z,
                w: 3.0 * q.w,
            };
            assert!((yaw_of(&q2).unwrap() - theta).abs() < 1e-12);
        }
        assert_eq!(
            yaw_of(&Quat {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 0.0
            }),
            None
        );
        assert_eq!(
            yaw_of(&Quat {
                x: 0.0,
                y: 0.0,
                z: f64::NAN,
                w: 1.0
            }),
            None
        );
        // agrees with the rotation matrix's heading
        let q = Quat::from_axis_angle(&Vector3::new(0.0, 0.0, 1.0), 1.1);
        let r = q.rotation();
        assert!((yaw_of(&q).unwrap() - r[(1, 0)].atan2(r[(0, 0)])).abs() < 1e-12);
    }

    #[test]
    fn body_and_world_by_hand() {
        // heading +90 degrees: body x is world y
        let w = world_from_body(PI / 2.0, &Vector3::new(1.0, 0.0, 0.5));
        assert!((w - Vector3::new(0.0, 1.0, 0.5)).norm() < 1e-15);
        let b = body_from_world(PI / 2.0, &Vector3::new(0.0, 1.0, 0.5));
        assert!((b - Vector3::new(1.0, 0.0, 0.5)).norm() < 1e-15);
        let p = lookahead_point(&Vector3::new(1.0, 2.0, 0.0), PI, 0.2);
        assert!((p - Vector3::new(0.8, 2.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn the_setpoint_integrates_at_the_midpoint_and_clamps() {
        let l = limits();
        let (mut s, c) = VelocitySetpoint::new(&Vector3::new(0.2, 0.0, 0.0), &l);
        assert!(!c);
        // a = 1 m/s^2 over 0.1 s: v 0.2 -> 0.3, command 0.25
        let (cmd, sat) = s.step(&Vector3::new(1.0, 0.0, 0.0), 0.1, &l);
        assert!((cmd.x - 0.25).abs() < 1e-15 && (s.value().x - 0.3).abs() < 1e-15);
        assert!(!sat.any());
        // a = 10 m/s^2 is clamped to 2
        let (_, sat) = s.step(&Vector3::new(0.0, 10.0, 0.0), 0.1, &l);
        assert!(sat.accel && !sat.speed);
        assert!((s.value() - Vector3::new(0.3, 0.2, 0.0)).norm() < 1e-15);
        // long push: the speed is held at 1, and one step back reduces it at once
        for _ in 0..100 {
            s.step(&Vector3::new(2.0, 0.0, 0.0), 0.1, &l);
        }
        assert!((s.value().norm() - 1.0).abs() < 1e-12);
        let before = s.value().x;
        s.step(&Vector3::new(-2.0, 0.0, 0.0), 0.1, &l);
        assert!(s.value().x < before - 0.1, "no wind-up");
        let (s, c) = VelocitySetpoint::new(&Vector3::new(3.0, 4.0, 0.0), &l);
        assert!(c && (s.value().norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn limits_are_checked_by_name() {
        assert!(Limits::new(0.0, 1.0, 1.0)
            .unwrap_err()
            .to_string()
            .contains("max_speed"));
        assert!(Limits::new(1.0, f64::NAN, 1.0)
            .unwrap_err()
            .to_string()
            .contains("max_accel"));
        assert!(Limits::new(1.0, 1.0, -1.0)
            .unwrap_err()
            .to_string()
            .contains("max_yaw_rate"));
    }

    #[test]
    fn pose_difference_over_stamps() {
        let mut d = PoseDifference::new();
        assert_eq!(d.update(100.0, &Vector3::new(1.0, 0.0, 0.0)), None);
        let v = d.update(100.5, &Vector3::new(1.5, -1.0, 0.0)).unwrap();
        assert!((v - Vector3::new(1.0, -2.0, 0.0)).norm() < 1e-12);
        // a repeated stamp restarts
        assert_eq!(d.update(100.5, &Vector3::new(1.5, -1.0, 0.0)), None);
        assert_eq!(d.velocity(), None);
    }

    /// A unicycle driven with (v, omega) from the map moves its look-ahead point with w (the
    /// near-identity diffeomorphism, integrated): Euler steps of 1 ms over 1 s.
    #[test]
    fn the_unicycle_map_moves_the_lookahead_point_as_asked() {
        let l = 0.3;
        let w = Vector3::new(0.4, -0.2, 0.0);
        let (mut p, mut th) = (Vector3::new(0.0, 0.0, 0.0), 2.5);
        let start = lookahead_point(&p, th, l);
        let h = 1e-4;
        for _ in 0..10_000 {
            let c = unicycle_from_lookahead(th, &w, l);
            p += Vector3::new(c.v * th.cos(), c.v * th.sin(), 0.0) * h;
            th += c.omega * h;
        }
        let moved = lookahead_point(&p, th, l) - start;
        assert!((moved - w).norm() < 1e-3, "{moved}");
    }

    fn v3() -> impl Strategy<Value = Vector3<f64>> {
        (-50.0..50.0f64, -50.0..50.0f64, -5.0..5.0f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
    }

    proptest! {
        #[test]
        fn body_world_round_trip(theta in -10.0..10.0f64, v in v3()) {
            let b = body_from_world(theta, &world_from_body(theta, &v));
            prop_assert!((b - v).norm() <= 1e-12 * (1.0 + v.norm()));
        }

        /// The unicycle map is the inverse of the look-ahead kinematics, both ways.
        #[test]
        fn unicycle_map_inverts_the_lookahead_kinematics(
            theta in -10.0..10.0f64, l in 0.01..2.0f64,
            v in -5.0..5.0f64, omega in -5.0..5.0f64, wx in -5.0..5.0f64, wy in -5.0..5.0f64,
        ) {
            let c = unicycle_from_lookahead(theta, &lookahead_velocity_of_unicycle(theta, v, omega, l), l);
            prop_assert!((c.v - v).abs() < 1e-9 && (c.omega - omega).abs() < 1e-9 / l);
            let w = Vector3::new(wx, wy, 0.0);
            let c = unicycle_from_lookahead(theta, &w, l);
            let back = lookahead_velocity_of_unicycle(theta, c.v, c.omega, l);
            prop_assert!((back - w).norm() < 1e-9);
        }

        /// The setpoint and the command never exceed max_speed, the applied acceleration never
        /// exceeds max_accel, and a unicycle's (v, omega) stay within their limits; the state
        /// after a long saturation responds to the first opposite command (no wind-up).
        #[test]
        fn clamps_are_never_exceeded(
            us in proptest::collection::vec(v3(), 1..60), v0 in v3(),
            speed in 0.1..3.0f64, accel in 0.1..10.0f64, yaw in 0.1..4.0f64,
            theta in -4.0..4.0f64, l in 0.05..1.0f64, dt in 0.001..0.2f64,
        ) {
            let lim = Limits::new(speed, accel, yaw).unwrap();
            let (mut s, _) = VelocitySetpoint::new(&v0, &lim);
            let (mut su, _) = VelocitySetpoint::new(&v0, &lim);
            let tol = 1e-12;
            for u in &us {
                let before = s.value();
                let (c, _) = s.step(u, dt, &lim);
                prop_assert!(s.value().norm() <= speed * (1.0 + tol));
                prop_assert!(c.norm() <= speed * (1.0 + tol));
                prop_assert!((s.value() - before).norm() <= accel * dt * (1.0 + 1e-9));
                let (cu, _) = su.step_unicycle(u, dt, theta, l, &lim);
                prop_assert!(cu.v.abs() <= speed * (1.0 + tol));
                prop_assert!(cu.omega.abs() <= yaw * (1.0 + tol));
                prop_assert!(su.value().norm() <= speed * (1.0 + tol));
            }
            // no wind-up: one step against the setpoint reduces it by accel dt (or to 0)
            let v = s.value();
            if v.norm() > 0.0 {
                let (_, _) = s.step(&(-v / v.norm() * 1e6), dt, &lim);
                let expect = (v.norm() - accel * dt).abs().min(speed);
                prop_assert!((s.value().norm() - expect).abs() <= 1e-9 * (1.0 + v.norm()));
            }
        }
    }
}
