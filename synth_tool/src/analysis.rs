//! Pole analysis of a controller on a formation: the figures `synth_tool analyze` prints.

use formation_core::config::{DesignMode, Formation};
use formation_core::{Controller, FormationModel, PoleAnalysis, Region, C64};
use serde::Serialize;

use crate::error::Result;

/// One region verdict.
#[derive(Debug, Clone, Serialize)]
pub struct RegionCheck {
    /// Where the region comes from (`gains`, `formation`).
    pub source: String,
    /// r
    pub r: f64,
    /// qc
    pub qc: f64,
    /// rho
    pub rho: f64,
    /// sigma = qc + rho
    pub sigma: f64,
    /// All formation poles strictly inside.
    pub contains_all: bool,
    /// Smallest margin (positive = inside).
    pub margin: f64,
}

/// Everything the analysis reports (serialised as the `--json` object).
#[derive(Debug, Clone, Serialize)]
pub struct AnalysisReport {
    /// Number of agents N.
    pub agents: usize,
    /// Degrees of freedom of the formation.
    pub dof: usize,
    /// `per_axis` (poles are those of one axis, repeated on every axis) or `full`.
    pub design: String,
    /// Controller order q (of the design model).
    pub order: usize,
    /// gamma (Theorem 1).
    pub gamma: Vec<f64>,
    /// Laplacian eigenvalues `[re, im]` (including the 0).
    pub laplacian_eigenvalues: Vec<[f64; 2]>,
    /// Number of formation poles, (2n+q)(N-1).
    pub formation_pole_count: usize,
    /// All formation poles `[re, im]`.
    pub poles: Vec<[f64; 2]>,
    /// Largest real part.
    pub dominant_pole_real: f64,
    /// Smallest damping ratio.
    pub worst_damping: f64,
    /// Pole of smallest damping `[re, im]`.
    pub worst_damped_pole: [f64; 2],
    /// Largest modulus.
    pub max_modulus: f64,
    /// eig(F) `[re, im]`.
    pub controller_poles: Vec<[f64; 2]>,
    /// Largest real part of eig(F) apart from the integrators; must be < 0.
    pub controller_non_integrator_abscissa: f64,
    /// Largest distance between the modal and the reduced-realization poles (same set).
    pub formulation_agreement: f64,
    /// Region verdicts.
    pub regions: Vec<RegionCheck>,
    /// Transfer function (SISO only): numerator, denominator (descending).
    pub transfer_function: Option<(Vec<f64>, Vec<f64>)>,
    /// Fingerprint of the formation's graph.
    pub graph_fingerprint: String,
    /// Whether the gains' fingerprint (if any) matches.
    pub fingerprint_matches: Option<bool>,
    /// Sampled-data poles (ln z / dt) at `sampled_dt`, when requested.
    pub sampled: Option<SampledCheck>,
    /// Figures per graph and lag and the worst over the set, when the formation file has
    /// `synthesis.graphs`, `robust` or `actuator_lags` ([`crate::robust`]).
    pub set: Option<crate::robust::SetReport>,
    /// Damping floor certified by the conic-sector LMI ([`crate::certify::certified_damping`];
    /// None: not even stability certified) and the certificate's method.
    pub certified_damping: Option<(f64, crate::status::DampingMethod)>,
}

/// Sampled-data check at a deployment rate.
#[derive(Debug, Clone, Serialize)]
pub struct SampledCheck {
    /// Sample time, s.
    pub dt: f64,
    /// Equivalent continuous poles ln(z)/dt of the ZOH closed loop.
    pub poles: Vec<[f64; 2]>,
    /// Dominant real part.
    pub dominant_pole_real: f64,
    /// Worst damping.
    pub worst_damping: f64,
    /// Stays in each region?
    pub in_regions: Vec<bool>,
}

fn pair(z: &C64) -> [f64; 2] {
    [z.re, z.im]
}

/// The design model: SISO controllers are analysed per axis (n = 1), full ones as they are.
pub fn design_mode(c: &Controller, formation: &Formation) -> DesignMode {
    if c.dof() == 1 && formation.dof != 1 {
        DesignMode::PerAxis
    } else {
        DesignMode::Full
    }
}

/// Analyses controller `c` on `formation`. `regions` are (label, region) pairs to check.
pub fn analyze(
    formation: &Formation,
    c: &Controller,
    regions: &[(String, Region)],
    fingerprint: Option<&str>,
    sampled_dt: Option<f64>,
) -> Result<AnalysisReport> {
    let model = FormationModel::new(&formation.graph)?;
    let poles = model.formation_poles(c)?;
    let reduced = model.formation_poles_reduced(c)?;
    let agreement = max_matching_distance(&poles, &reduced);
    let pa = PoleAnalysis::new(poles, c)?;
    let lap_ev = formation_core::linalg::eigenvalues(&model.laplacian)?;
    let regions_out = regions
        .iter()
        .map(|(label, r)| RegionCheck {
            source: label.clone(),
            r: r.r(),
            qc: r.qc(),
            rho: r.rho(),
            sigma: r.sigma(),
            contains_all: pa.in_region(r),
            margin: pa.region_margin(r),
        })
        .collect();
    let sampled = match sampled_dt {
        Some(dt) => {
            let sp = crate::sampled::sampled_poles(&model, c, dt)?;
            let spa = PoleAnalysis::new(sp, c)?;
            Some(SampledCheck {
                dt,
                poles: spa.poles.iter().map(pair).collect(),
                dominant_pole_real: spa.dominant_pole_real,
                worst_damping: spa.worst_damping,
                in_regions: regions.iter().map(|(_, r)| spa.in_region(r)).collect(),
            })
        }
        None => None,
    };
    let set = crate::robust::BlockSet::from_formation(formation)?;
    let set = (!set.is_plain())
        .then(|| crate::robust::analyze_set(&set, c, &formation.shape))
        .transpose()?;
    Ok(AnalysisReport {
        agents: formation.agents(),
        dof: formation.dof,
        design: match design_mode(c, formation) {
            DesignMode::PerAxis => "per_axis".into(),
            DesignMode::Full => "full".into(),
        },
        order: c.order(),
        gamma: model.gamma.iter().copied().collect(),
        laplacian_eigenvalues: lap_ev.iter().map(pair).collect(),
        formation_pole_count: pa.poles.len(),
        poles: pa.poles.iter().map(pair).collect(),
        dominant_pole_real: pa.dominant_pole_real,
        worst_damping: pa.worst_damping,
        worst_damped_pole: pair(&pa.worst_damped_pole),
        max_modulus: pa.max_modulus,
        controller_poles: pa.controller_poles.iter().map(pair).collect(),
        controller_non_integrator_abscissa: formation_core::poles::non_integrator_abscissa(c)?,
        formulation_agreement: agreement,
        regions: regions_out,
        transfer_function: if c.dof() == 1 {
            c.transfer_function().ok()
        } else {
            None
        },
        graph_fingerprint: formation.graph.fingerprint(),
        fingerprint_matches: fingerprint.map(|f| f == formation.graph.fingerprint()),
        sampled,
        set,
        certified_damping: crate::certify::gains_certified_damping(&model, c)
            .map(|(z, v)| (z, v.method)),
    })
}

/// Largest distance in a greedy nearest matching of two pole sets (inf if sizes differ).
pub fn max_matching_distance(a: &[C64], b: &[C64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    let mut used = vec![false; b.len()];
    let mut worst: f64 = 0.0;
    for x in a {
        let mut best = (usize::MAX, f64::INFINITY);
        for (i, y) in b.iter().enumerate() {
            let d = (x - y).norm();
            if !used[i] && d < best.1 {
                best = (i, d);
            }
        }
        if best.0 == usize::MAX {
            return f64::INFINITY;
        }
        used[best.0] = true;
        worst = worst.max(best.1);
    }
    worst
}

/// Human-readable rendering of a report.
pub fn render_text(r: &AnalysisReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let fmtc = |p: &[f64; 2]| {
        if p[1] == 0.0 {
            format!("{:.4}", p[0])
        } else {
            format!(
                "{:.4} {} {:.4}i",
                p[0],
                if p[1] < 0.0 { '-' } else { '+' },
                p[1].abs()
            )
        }
    };
    let _ = writeln!(
        s,
        "formation: N = {} agents, dof = {}, graph fingerprint {}",
        r.agents, r.dof, r.graph_fingerprint
    );
    let _ = writeln!(
        s,
        "gamma: {:?}",
        r.gamma
            .iter()
            .map(|x| (x * 1e6).round() / 1e6)
            .collect::<Vec<_>>()
    );
    let _ = writeln!(
        s,
        "Laplacian eigenvalues: {}",
        r.laplacian_eigenvalues
            .iter()
            .map(fmtc)
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "controller: order q = {}, design {}{}",
        r.order,
        r.design,
        if r.design == "per_axis" {
            " (poles below are one axis'; every axis has the same)"
        } else {
            ""
        }
    );
    if let Some((num, den)) = &r.transfer_function {
        let round = |v: &[f64]| {
            v.iter()
                .map(|x| (x * 1e4).round() / 1e4 + 0.0)
                .collect::<Vec<_>>()
        };
        let _ = writeln!(
            s,
            "  transfer function: num {:?} / den {:?}",
            round(num),
            round(den)
        );
    }
    let _ = writeln!(
        s,
        "  eig(F): {}",
        r.controller_poles
            .iter()
            .map(fmtc)
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "  eig(F) apart from the integrator: max real part {:.4} ({})",
        r.controller_non_integrator_abscissa,
        if r.controller_non_integrator_abscissa < 0.0 {
            "stable: a gamma-average of controller states decays"
        } else {
            "NOT stable: a nonzero gamma-average of controller states would drift the steering point"
        }
    );
    let _ = writeln!(s, "formation poles ({}):", r.formation_pole_count);
    for p in &r.poles {
        let m = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let real = p[1].abs() <= 1e-7 * m.max(1.0);
        if real || p[1] > 0.0 {
            let shown = if real {
                format!("{:.4}", p[0])
            } else {
                format!("{:.4} +/- {:.4}i", p[0], p[1])
            };
            let _ = writeln!(
                s,
                "  {shown:>26}   |z| = {m:8.4}  damping {:.4}",
                if m > 0.0 { -p[0] / m } else { 0.0 }
            );
        }
    }
    let _ = writeln!(s, "dominant pole real part: {:.4}", r.dominant_pole_real);
    let _ = writeln!(
        s,
        "worst damping: {:.4} (at {})",
        r.worst_damping,
        fmtc(&r.worst_damped_pole)
    );
    let _ = writeln!(
        s,
        "certified damping (conic sector LMI, re-checked by eigenvalues): {}",
        r.certified_damping
            .as_ref()
            .map_or("none".to_string(), |(z, m)| format!(
                "{z:.4} ({m} certificate; measured {:.4})",
                r.worst_damping
            ))
    );
    let _ = writeln!(s, "largest modulus: {:.4}", r.max_modulus);
    let _ = writeln!(
        s,
        "modal vs reduced realization: poles agree to {:.2e}",
        r.formulation_agreement
    );
    for reg in &r.regions {
        let _ = writeln!(
            s,
            "region ({}): D(0, {}) ∩ D({}, {}), sigma = {:.4}: {} (margin {:.4})",
            reg.source,
            reg.r,
            reg.qc,
            reg.rho,
            reg.sigma,
            if reg.contains_all {
                "all poles inside"
            } else {
                "NOT all poles inside"
            },
            reg.margin
        );
    }
    if let Some(m) = r.fingerprint_matches {
        let _ = writeln!(
            s,
            "gains' graph fingerprint: {}",
            if m {
                "matches"
            } else {
                "DIFFERS (gains designed for another graph)"
            }
        );
    }
    if let Some(sd) = &r.sampled {
        let _ = writeln!(
            s,
            "sampled-data check at dt = {} s: dominant {:.4}, worst damping {:.4}, in regions: {:?}",
            sd.dt, sd.dominant_pole_real, sd.worst_damping, sd.in_regions
        );
    }
    if let Some(set) = &r.set {
        s.push_str(&crate::robust::render_text(set));
    }
    s
}
