//! Pole regions and pole analysis.
//!
//! The region of section 6 is the intersection of the discs `D(0, r)` (bandwidth: natural
//! frequency at most r, rad/s) and `D(qc, rho)` (qc < 0; decay rate bound `sigma = qc + rho < 0`
//! and damping floor `cos(theta) = (r^2 + qc^2 - rho^2) / (2 r |qc|)` at the corner where the
//! two circles meet). A disc `D(qc, rho)` lies inside the sector of damping `zeta` exactly when
//! `rho <= |qc| sqrt(1 - zeta^2)`.

use crate::error::{CoreError, Result};
use crate::linalg::C64;
use crate::lti::Controller;

/// The pole region `D(0, r) ∩ D(qc, rho)`. Construction validates `r > 0`, `rho > 0`, `qc < 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    r: f64,
    qc: f64,
    rho: f64,
}

impl Region {
    /// Validates the parameters; `source`/`field` locate them in errors.
    pub fn new(r: f64, qc: f64, rho: f64, source: &str, field: &str) -> Result<Self> {
        for (name, v) in [("r", r), ("qc", qc), ("rho", rho)] {
            if !v.is_finite() {
                return Err(CoreError::config(
                    source,
                    format!("{field}.{name}"),
                    format!("must be finite, got {v}"),
                ));
            }
        }
        if r <= 0.0 {
            return Err(CoreError::config(
                source,
                format!("{field}.r"),
                format!("must be > 0, got {r}"),
            ));
        }
        if rho <= 0.0 {
            return Err(CoreError::config(
                source,
                format!("{field}.rho"),
                format!("must be > 0, got {rho}"),
            ));
        }
        if qc >= 0.0 {
            return Err(CoreError::config(
                source,
                format!("{field}.qc"),
                format!("must be < 0, got {qc}"),
            ));
        }
        Ok(Region { r, qc, rho })
    }

    /// The disc `D(qc, rho)` with decay bound `sigma` and damping floor `zeta` (0 <= zeta < 1):
    /// `rho = |qc| sqrt(1 - zeta^2)`, `qc + rho = sigma`.
    pub fn from_decay_damping(
        r: f64,
        sigma: f64,
        zeta: f64,
        source: &str,
        field: &str,
    ) -> Result<Self> {
        if !(sigma < 0.0 && sigma.is_finite()) {
            return Err(CoreError::config(
                source,
                format!("{field}.sigma"),
                format!("must be < 0, got {sigma}"),
            ));
        }
        if !(0.0..1.0).contains(&zeta) {
            return Err(CoreError::config(
                source,
                format!("{field}.zeta"),
                format!("must be in [0, 1), got {zeta}"),
            ));
        }
        let s = (1.0 - zeta * zeta).sqrt();
        let a = -sigma / (1.0 - s);
        Region::new(r, -a, s * a, source, field)
    }

    /// Bandwidth radius r.
    pub fn r(&self) -> f64 {
        self.r
    }
    /// Centre qc of the second disc.
    pub fn qc(&self) -> f64 {
        self.qc
    }
    /// Radius rho of the second disc.
    pub fn rho(&self) -> f64 {
        self.rho
    }
    /// Decay-rate bound `sigma = qc + rho`.
    pub fn sigma(&self) -> f64 {
        self.qc + self.rho
    }
    /// Damping floor guaranteed by the disc alone, `sqrt(1 - (rho/qc)^2)` when `rho < |qc|`.
    pub fn disc_damping(&self) -> f64 {
        let t = self.rho / self.qc.abs();
        if t < 1.0 {
            (1.0 - t * t).sqrt()
        } else {
            0.0
        }
    }
    /// The paper's `cos(theta)` at the circles' intersection (section 6).
    pub fn corner_damping(&self) -> f64 {
        (self.r * self.r + self.qc * self.qc - self.rho * self.rho) / (2.0 * self.r * self.qc.abs())
    }
    /// Whether `z` lies strictly inside both discs.
    pub fn contains(&self, z: C64) -> bool {
        self.margin(z) > 0.0
    }
    /// Signed margin: `min(r - |z|, rho - |z - qc|)`; positive inside.
    pub fn margin(&self, z: C64) -> f64 {
        let a = self.r - z.norm();
        let b = self.rho - (z - C64::new(self.qc, 0.0)).norm();
        a.min(b)
    }
    /// Returns a copy with another rho.
    pub fn with_rho(&self, rho: f64) -> Result<Self> {
        Region::new(self.r, self.qc, rho, "region", "rho")
    }
}

/// Summary of a set of formation poles.
#[derive(Debug, Clone, PartialEq)]
pub struct PoleAnalysis {
    /// All formation poles, sorted (real, then imaginary part).
    pub poles: Vec<C64>,
    /// Largest real part (the dominant pole's real part).
    pub dominant_pole_real: f64,
    /// Smallest damping ratio `-Re z / |z|` over the poles.
    pub worst_damping: f64,
    /// The pole of smallest damping (Im >= 0 representative).
    pub worst_damped_pole: C64,
    /// Largest modulus.
    pub max_modulus: f64,
    /// Eigenvalues of F.
    pub controller_poles: Vec<C64>,
}

impl PoleAnalysis {
    /// Summarises `poles` for controller `c`.
    pub fn new(poles: Vec<C64>, c: &Controller) -> Result<Self> {
        let dominant_pole_real = poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        let mut worst_damping = f64::INFINITY;
        let mut worst_damped_pole = C64::new(0.0, 0.0);
        for z in &poles {
            let m = z.norm();
            let d = if m > 0.0 { -z.re / m } else { 0.0 };
            if d < worst_damping - 1e-15
                || (d <= worst_damping + 1e-15 && z.im > worst_damped_pole.im)
            {
                worst_damping = d.min(worst_damping);
                worst_damped_pole = C64::new(z.re, z.im.abs());
            }
        }
        let max_modulus = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
        Ok(PoleAnalysis {
            poles,
            dominant_pole_real,
            worst_damping,
            worst_damped_pole,
            max_modulus,
            controller_poles: c.poles()?,
        })
    }

    /// Whether every pole is strictly inside `region`.
    pub fn in_region(&self, region: &Region) -> bool {
        self.poles.iter().all(|z| region.contains(*z))
    }

    /// Smallest region margin over the poles (positive: all inside).
    pub fn region_margin(&self, region: &Region) -> f64 {
        self.poles
            .iter()
            .map(|z| region.margin(*z))
            .fold(f64::INFINITY, f64::min)
    }

    /// The smallest `rho` (for the region's `r` and `qc`) that holds every pole, and whether
    /// `r` itself holds them.
    pub fn smallest_rho(&self, qc: f64) -> f64 {
        self.poles
            .iter()
            .map(|z| (z - C64::new(qc, 0.0)).norm())
            .fold(0.0, f64::max)
    }
}

/// eig(F) apart from the integrator(s) of structure (38) (the first n eigenvalues at 0): the
/// largest real part of the rest. Must be < 0 for the gamma-average of controller states to
/// decay (ARCHITECTURE.md). Returns `-inf` when F has only the integrators.
pub fn non_integrator_abscissa(c: &Controller) -> Result<f64> {
    let n = c.dof();
    let q = c.order();
    if c.has_integral_structure() {
        // eig(F) = {0 (n times)} ∪ eig(F~) with F~ the lower-right block
        let ft = c.f.view((n, n), (q - n, q - n)).into_owned();
        Ok(crate::linalg::eigenvalues(&ft)?
            .iter()
            .map(|z| z.re)
            .fold(f64::NEG_INFINITY, f64::max))
    } else {
        Ok(c.poles()?
            .iter()
            .map(|z| z.re)
            .fold(f64::NEG_INFINITY, f64::max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_parameters_and_membership() {
        let reg = Region::new(28.0, -30.0, 29.54, "t", "region").unwrap();
        assert!((reg.sigma() + 0.46).abs() < 1e-12);
        assert!(reg.contains(C64::new(-0.617, 0.373)));
        assert!(!reg.contains(C64::new(-0.3, 0.0)));
        assert!(!reg.contains(C64::new(-27.0, 9.0))); // outside D(0, 28)
    }

    #[test]
    fn decay_damping_disc_lies_in_sector() {
        let reg = Region::from_decay_damping(28.0, -2.0, 0.5, "t", "s").unwrap();
        assert!((reg.sigma() + 2.0).abs() < 1e-12);
        assert!((reg.disc_damping() - 0.5).abs() < 1e-12);
        // boundary points of the disc have damping >= 0.5
        for k in 0..360 {
            let t = (k as f64).to_radians();
            let z = C64::new(reg.qc() + reg.rho() * t.cos(), reg.rho() * t.sin());
            assert!(-z.re / z.norm() >= 0.5 - 1e-12);
        }
    }

    #[test]
    fn bad_region_is_rejected_with_field() {
        let e = Region::new(28.0, 5.0, 1.0, "f.yaml", "region")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("f.yaml") && e.contains("region.qc") && e.contains("< 0"),
            "{e}"
        );
        let e = Region::new(f64::NAN, -5.0, 1.0, "f.yaml", "region")
            .unwrap_err()
            .to_string();
        assert!(e.contains("region.r") && e.contains("finite"), "{e}");
    }
}
