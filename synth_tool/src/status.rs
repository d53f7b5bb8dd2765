//! Statuses of a synthesis run as enums (as Clarabel's `SolverStatus` is), not strings: the
//! stage of a history entry, why a loop stopped, and where a certificate's matrices come from.
//! Each serializes as the text the JSON/YAML outputs always printed (`snake_case` names, or
//! the [`std::fmt::Display`] text for [`StopReason`]), so readers of `--json`, the gains file's
//! `design:` notes and the report see the same words.

use std::fmt;

use serde::{Serialize, Serializer};

/// Stage of a history entry ([`crate::ccl::Iteration::stage`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// The initial controller (the first entry).
    Initial,
    /// The announcement of, and the approach leg from, an any-start region ([`crate::start`]).
    Start,
    /// A CCL shaping iteration.
    Ccl,
    /// A restart of the pole-based refinement ([`crate::refine`]).
    Refine,
    /// A decay target of the sampled-loop refinement ([`crate::discrete`]).
    RefineZ,
}

impl Stage {
    /// The name printed in the outputs (`initial`, `start`, `ccl`, `refine`, `refine_z`).
    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Initial => "initial",
            Stage::Start => "start",
            Stage::Ccl => "ccl",
            Stage::Refine => "refine",
            Stage::RefineZ => "refine_z",
        }
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

/// Why a shaping leg, a CCL run or a refinement stopped. Serializes as its
/// [`std::fmt::Display`] text.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// The leg's target (sigma, rho or r, as the family tightens) was reached.
    TargetReached {
        /// The target.
        target: f64,
    },
    /// The family's next region (at this parameter) is not a valid region.
    InvalidRegion {
        /// The family parameter of the invalid region.
        at: f64,
    },
    /// The step fell below the leg's smallest step: the next tighter target was not reached.
    StepTooSmall {
        /// The leg's `min_step`.
        min_step: f64,
    },
    /// `shaping.max_iterations` outer iterations were run.
    IterationLimit,
    /// No leg was run (an empty plan).
    NoLegs,
    /// The refinement's decay target was bracketed to its resolution.
    DecayBracketed {
        /// Largest decay target met.
        lo: f64,
        /// Smallest decay target failed.
        hi: f64,
    },
    /// The refinement ran out of iterations while every target tried was met.
    StillImproving,
    /// The pole-based refinement met no decay target with the damping floor.
    NoController {
        /// The damping floor.
        zeta: f64,
    },
    /// The sampled-loop refinement met no decay target with the damping floor.
    NoSampledController {
        /// The damping floor.
        zeta: f64,
    },
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::TargetReached { target } => write!(f, "target {target} reached"),
            StopReason::InvalidRegion { at } => write!(f, "next region at {at} is not valid"),
            StopReason::StepTooSmall { min_step } => write!(
                f,
                "step below min_step {min_step} (the next tighter target was not reached)"
            ),
            StopReason::IterationLimit => f.write_str("iteration limit reached"),
            StopReason::NoLegs => f.write_str("no shaping leg to run"),
            StopReason::DecayBracketed { lo, hi } => {
                write!(f, "decay target bracketed in [{lo:.4}, {hi:.4}]")
            }
            StopReason::StillImproving => {
                f.write_str("iteration limit reached while still improving")
            }
            StopReason::NoController { zeta } => {
                write!(f, "no controller with damping >= {zeta} was found")
            }
            StopReason::NoSampledController { zeta } => {
                write!(
                    f,
                    "no sampled-loop controller with damping >= {zeta} was found"
                )
            }
        }
    }
}

impl Serialize for StopReason {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Where the verified Lyapunov matrices of a region certificate come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CertMethod {
    /// The certificate SDP's solution.
    Sdp,
    /// The Stein equations' solutions (the SDP solver did not give verified P's).
    Stein,
    /// Neither passed the eigenvalue check.
    None,
}

impl fmt::Display for CertMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(match self {
            CertMethod::Sdp => "sdp",
            CertMethod::Stein => "stein",
            CertMethod::None => "none",
        })
    }
}

/// Where the verified conic-sector (damping) certificates come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingMethod {
    /// The sector SDP's solution for every block.
    Sdp,
    /// The rotated blocks' Lyapunov equations for every block.
    Lyapunov,
    /// Some blocks from each.
    #[serde(rename = "sdp+lyapunov")]
    SdpLyapunov,
    /// No damping floor was certified.
    None,
}

impl fmt::Display for DampingMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(match self {
            DampingMethod::Sdp => "sdp",
            DampingMethod::Lyapunov => "lyapunov",
            DampingMethod::SdpLyapunov => "sdp+lyapunov",
            DampingMethod::None => "none",
        })
    }
}

/// Which certificate gives a design's certified damping floor
/// ([`crate::certify::Certificate::best_damping`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingBy {
    /// The conic-sector LMI.
    Sector,
    /// The certified region's disc.
    Disc,
}

impl fmt::Display for DampingBy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(match self {
            DampingBy::Sector => "sector",
            DampingBy::Disc => "disc",
        })
    }
}

/// Serializes a Clarabel status as its name (`Solved`, `AlmostSolved`, ...).
pub fn serialize_solver_status<S: Serializer>(
    st: &clarabel::solver::SolverStatus,
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{st:?}"))
}

/// One value per disc pair of a certificate (the sampled-loop certificate certifies its region
/// pair by pair); displayed and serialized as the values' [`std::fmt::Display`] texts joined by
/// `+` (`sdp+stein`, `Solved+Solved`).
#[derive(Debug, Clone, PartialEq)]
pub struct PerPair<T>(pub Vec<T>);

impl<T: fmt::Display> fmt::Display for PerPair<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("+")?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

impl<T: fmt::Display> Serialize for PerPair<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_print_and_serialize_as_the_outputs_always_did() {
        let j = |v: serde_json::Value| v.as_str().unwrap().to_string();
        assert_eq!(j(serde_json::to_value(Stage::RefineZ).unwrap()), "refine_z");
        assert_eq!(Stage::Start.to_string(), "start");
        assert_eq!(
            j(serde_json::to_value(DampingMethod::SdpLyapunov).unwrap()),
            "sdp+lyapunov"
        );
        let why = StopReason::DecayBracketed {
            lo: 2.0,
            hi: 2.00347,
        };
        assert_eq!(
            why.to_string(),
            "decay target bracketed in [2.0000, 2.0035]"
        );
        assert_eq!(j(serde_json::to_value(why).unwrap()), why.to_string());
        assert_eq!(
            StopReason::TargetReached { target: -2.5 }.to_string(),
            "target -2.5 reached"
        );
        let st = PerPair(vec![
            clarabel::solver::SolverStatus::Solved,
            clarabel::solver::SolverStatus::AlmostSolved,
        ]);
        assert_eq!(j(serde_json::to_value(&st).unwrap()), "Solved+AlmostSolved");
        assert_eq!(
            j(serde_json::to_value(DampingBy::Sector).unwrap()),
            "sector"
        );
        let m = PerPair(vec![CertMethod::Sdp, CertMethod::Stein]);
        assert_eq!(m.to_string(), "sdp+stein");
    }
}
