//! Virtual structure (3)-(10): the formation's orientation as a quaternion driven by the pilot's
//! angular acceleration, and each agent's reference offset, velocity and acceleration.
//!
//! Conventions: quaternions are scalar-last `q = (x, y, z, w)` (ROS order) with the Hamilton
//! product; `omega` (rad/s) and `tau` (rad/s^2) are expressed in the inertial `world` frame, so
//! `q' = 1/2 (omega, 0) (x) q` — which is (3) with `Omega^q` of (6) acting on `(x, y, z, w)` — and
//! `R(q)' = Omega(omega) R(q)` as (8) needs. Positions in metres.

use nalgebra::{Matrix3, Vector3};

/// Unit quaternion, scalar last.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quat {
    /// x (vector part)
    pub x: f64,
    /// y (vector part)
    pub y: f64,
    /// z (vector part)
    pub z: f64,
    /// w (scalar part)
    pub w: f64,
}

impl Default for Quat {
    fn default() -> Self {
        Quat::IDENTITY
    }
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// Rotation of `angle` radians about a unit `axis`.
    pub fn from_axis_angle(axis: &Vector3<f64>, angle: f64) -> Quat {
        let n = axis.norm();
        if n == 0.0 || angle == 0.0 {
            return Quat::IDENTITY;
        }
        let (s, c) = (0.5 * angle).sin_cos();
        let a = axis / n * s;
        Quat {
            x: a.x,
            y: a.y,
            z: a.z,
            w: c,
        }
    }

    /// Hamilton product `self (x) other`.
    pub fn mul(&self, o: &Quat) -> Quat {
        let (a1, b1, c1, d1) = (self.w, self.x, self.y, self.z);
        let (a2, b2, c2, d2) = (o.w, o.x, o.y, o.z);
        Quat {
            w: a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2,
            x: a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2,
            y: a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2,
            z: a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2,
        }
    }

    /// Euclidean norm.
    pub fn norm(&self) -> f64 {
        (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt()
    }

    /// Normalised copy.
    pub fn normalized(&self) -> Quat {
        let n = self.norm();
        Quat {
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
            w: self.w / n,
        }
    }

    /// Rotation matrix `R(q)` (active rotation of vectors expressed in `world`).
    pub fn rotation(&self) -> Matrix3<f64> {
        let q = self.normalized();
        let (x, y, z, w) = (q.x, q.y, q.z, q.w);
        Matrix3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        )
    }

    /// Kinematics (3): `q' = 1/2 Omega^q(omega) q = 1/2 (omega, 0) (x) q`.
    pub fn derivative(&self, omega: &Vector3<f64>) -> Quat {
        let p = Quat {
            x: omega.x,
            y: omega.y,
            z: omega.z,
            w: 0.0,
        }
        .mul(self);
        Quat {
            x: 0.5 * p.x,
            y: 0.5 * p.y,
            z: 0.5 * p.z,
            w: 0.5 * p.w,
        }
    }

    /// Finite components?
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite() && self.w.is_finite()
    }
}

/// Skew matrix (5): `Omega(w) v = w x v`.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Rotational state of the virtual structure.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VirtualStructure {
    /// Orientation q^F.
    pub q: Quat,
    /// Angular velocity omega^F (world frame), rad/s.
    pub omega: Vector3<f64>,
}

/// Reference of one agent relative to the steering point: (7), (8), (9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentReference {
    /// delta*_i = R delta-bar_i (7)
    pub position: Vector3<f64>,
    /// delta*_i' (8)
    pub velocity: Vector3<f64>,
    /// delta*_i'' (9)
    pub acceleration: Vector3<f64>,
}

impl VirtualStructure {
    /// Advances (3)-(4) by `dt` with constant `tau`. Exact (closed form) when `tau` is parallel
    /// to `omega` or either is zero — always the case in the plane; otherwise 8 substeps of
    /// classical RK4 on (q, omega) with renormalisation (local error O(h^5)).
    pub fn step(&self, tau: &Vector3<f64>, dt: f64) -> VirtualStructure {
        let omega_next = self.omega + tau * dt;
        let cross = self.omega.cross(tau).norm();
        let scale = self.omega.norm() * tau.norm();
        if cross <= 1e-12 * scale.max(f64::MIN_POSITIVE) || scale == 0.0 {
            // Fixed axis u: rotation angle = |omega| dt + 1/2 |tau| dt^2 along u (signed).
            let axis = if self.omega.norm() > 0.0 {
                self.omega.normalize()
            } else if tau.norm() > 0.0 {
                tau.normalize()
            } else {
                return VirtualStructure {
                    q: self.q,
                    omega: omega_next,
                };
            };
            let angle = self.omega.dot(&axis) * dt + 0.5 * tau.dot(&axis) * dt * dt;
            let dq = Quat::from_axis_angle(&axis, angle);
            return VirtualStructure {
                q: dq.mul(&self.q).normalized(),
                omega: omega_next,
            };
        }
        let sub = 8;
        let h = dt / sub as f64;
        let mut q = self.q;
        let mut w = self.omega;
        let add = |q: &Quat, d: &Quat, s: f64| Quat {
            x: q.x + s * d.x,
            y: q.y + s * d.y,
            z: q.z + s * d.z,
            w: q.w + s * d.w,
        };
        for _ in 0..sub {
            let k1 = q.derivative(&w);
            let k2 = add(&q, &k1, h / 2.0).derivative(&(w + tau * (h / 2.0)));
            let k3 = add(&q, &k2, h / 2.0).derivative(&(w + tau * (h / 2.0)));
            let k4 = add(&q, &k3, h).derivative(&(w + tau * h));
            let mut next = q;
            for (k, c) in [(k1, 1.0), (k2, 2.0), (k3, 2.0), (k4, 1.0)] {
                next = add(&next, &k, h * c / 6.0);
            }
            q = next.normalized();
            w += tau * h;
        }
        VirtualStructure {
            q,
            omega: omega_next,
        }
    }

    /// Reference (7)-(9) for an agent whose constant offset from the steering point is
    /// `shape` (delta-bar_i), under angular acceleration `tau`.
    pub fn reference(&self, shape: &Vector3<f64>, tau: &Vector3<f64>) -> AgentReference {
        let r = self.q.rotation();
        let rs = r * shape;
        let w = skew(&self.omega);
        AgentReference {
            position: rs,
            velocity: w * rs,
            acceleration: (skew(tau) * rs) + w * (w * rs),
        }
    }
}

/// Feedforward (10): `u_i^F = delta*_i'' + f^F`.
pub fn feedforward(reference: &AgentReference, f: &Vector3<f64>) -> Vector3<f64> {
    reference.acceleration + f
}

/// Embeds an n-vector (n <= 3) into 3D with zeros.
pub fn embed(v: &[f64]) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for (k, x) in v.iter().take(3).enumerate() {
        out[k] = *x;
    }
    out
}

/// First `n` components of a 3D vector (the plane is x-y; rotation about z keeps it).
pub fn project(v: &Vector3<f64>, n: usize) -> Vec<f64> {
    v.iter().take(n).copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn rotation_derivative_matches_skew_times_rotation() {
        // R' = Omega(omega) R, checked with a central difference (tolerance 1e-7).
        let q = Quat::from_axis_angle(&Vector3::new(0.3, -0.5, 0.8), 0.7);
        let omega = Vector3::new(0.4, -1.1, 0.6);
        let h = 1e-5;
        let qp = Quat {
            x: q.x + h * q.derivative(&omega).x,
            y: q.y + h * q.derivative(&omega).y,
            z: q.z + h * q.derivative(&omega).z,
            w: q.w + h * q.derivative(&omega).w,
        };
        let qm = Quat {
            x: q.x - h * q.derivative(&omega).x,
            y: q.y - h * q.derivative(&omega).y,
            z: q.z - h * q.derivative(&omega).z,
            w: q.w - h * q.derivative(&omega).w,
        };
        let rdot = (qp.rotation() - qm.rotation()) / (2.0 * h);
        let want = skew(&omega) * q.rotation();
        assert!((rdot - want).norm() < 1e-7, "{rdot} vs {want}");
    }

    #[test]
    fn planar_step_is_exact() {
        // constant tau about z from rest: angle = tau t^2 / 2
        let mut vs = VirtualStructure::default();
        let tau = Vector3::new(0.0, 0.0, 0.2);
        for _ in 0..100 {
            vs = vs.step(&tau, 0.01);
        }
        let angle = 0.5 * 0.2 * 1.0;
        let want = Quat::from_axis_angle(&Vector3::z(), angle);
        assert!((vs.q.z - want.z).abs() < 1e-13 && (vs.q.w - want.w).abs() < 1e-13);
        assert!((vs.omega.z - 0.2).abs() < 1e-14);
    }

    #[test]
    fn general_step_agrees_with_fine_integration() {
        let vs0 = VirtualStructure {
            q: Quat::from_axis_angle(&Vector3::x(), 0.3),
            omega: Vector3::new(0.5, 0.1, -0.2),
        };
        let tau = Vector3::new(-0.3, 0.7, 0.4);
        let coarse = vs0.step(&tau, 0.1);
        let mut fine = vs0;
        for _ in 0..100 {
            fine = fine.step(&tau, 0.001);
        }
        let d = (coarse.q.rotation() - fine.q.rotation()).norm();
        assert!(d < 1e-9, "{d}");
    }

    #[test]
    fn reference_derivatives_are_consistent() {
        // d/dt of position equals velocity, d/dt of velocity equals acceleration (1e-6).
        let shape = Vector3::new(1.0, -1.0, 0.5);
        let tau = Vector3::new(0.0, 0.0, 0.3);
        let vs = VirtualStructure {
            q: Quat::from_axis_angle(&Vector3::z(), 0.4),
            omega: Vector3::new(0.0, 0.0, 0.7),
        };
        let h = 1e-5;
        let a = vs.step(&tau, h).reference(&shape, &tau);
        let b = vs.step(&tau, -h).reference(&shape, &tau);
        let r = vs.reference(&shape, &tau);
        assert!(((a.position - b.position) / (2.0 * h) - r.velocity).norm() < 1e-6);
        assert!(((a.velocity - b.velocity) / (2.0 * h) - r.acceleration).norm() < 1e-6);
    }

    proptest! {
        #[test]
        fn quaternion_norm_is_preserved(
            wx in -2.0f64..2.0, wy in -2.0f64..2.0, wz in -2.0f64..2.0,
            tx in -1.0f64..1.0, ty in -1.0f64..1.0, tz in -1.0f64..1.0,
            dt in 0.001f64..0.2, steps in 1usize..50)
        {
            let mut vs = VirtualStructure { q: Quat::IDENTITY, omega: Vector3::new(wx, wy, wz) };
            let tau = Vector3::new(tx, ty, tz);
            for _ in 0..steps { vs = vs.step(&tau, dt); }
            prop_assert!((vs.q.norm() - 1.0).abs() < 1e-12);
        }
    }
}
