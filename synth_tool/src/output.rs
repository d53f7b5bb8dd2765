//! The gains YAML, the JSON dump of a run and the one-line summary.

use std::collections::BTreeMap;

use formation_core::config::{GainsMeta, RawRegion};
use formation_core::{Formation, Gains};
use serde_json::json;

use crate::error::Result;
use crate::status::DampingBy;
use crate::synth::SynthOutput;

/// Gains file text: `controller: {F, G, K, H}` plus `design:` metadata.
pub fn gains_yaml(formation: &Formation, res: &SynthOutput) -> Result<String> {
    let mut stats = BTreeMap::new();
    let s = &res.ccl.stats;
    stats.insert("outer_iterations".into(), s.outer_iterations as f64);
    stats.insert("accepted_iterations".into(), s.accepted as f64);
    stats.insert("extrapolated_iterations".into(), s.extrapolated as f64);
    stats.insert("sdps".into(), s.sdps as f64);
    stats.insert("sdp_failures".into(), s.sdp_failures as f64);
    stats.insert("sdp_almost_solved".into(), s.sdp_almost as f64);
    stats.insert("interior_point_iterations".into(), s.ip_iterations as f64);
    stats.insert("solver_seconds".into(), round(s.solver_seconds, 4));
    stats.insert("sdp_variables".into(), s.sdp_size.0 as f64);
    stats.insert("sdp_cones".into(), s.sdp_size.1 as f64);
    stats.insert("ccl_seconds".into(), round(s.seconds, 4));
    stats.insert("total_seconds".into(), round(res.seconds, 4));
    if let Some(r) = &res.refine {
        stats.insert("refine_evaluations".into(), r.evaluations as f64);
        stats.insert("refine_seconds".into(), round(r.seconds, 4));
    }
    let meta = GainsMeta {
        source: Some(format!(
            "synth_tool {} from {} ({} formulation{})",
            env!("CARGO_PKG_VERSION"),
            formation.source,
            match res.formulation {
                formation_core::config::Formulation::Modal => "modal",
                formation_core::config::Formulation::Full => "full",
            },
            if res.refine.as_ref().is_some_and(|r| r.accepted.is_some()) {
                ", refined"
            } else {
                ""
            }
        )),
        graph_fingerprint: Some(formation.graph.fingerprint()),
        design: Some(if res.controller.dof() == 1 && formation.dof > 1 {
            "per_axis".into()
        } else {
            "full".into()
        }),
        region: Some(RawRegion {
            r: res.region.r(),
            qc: res.region.qc(),
            rho: res.region.rho(),
        }),
        z_region: None,
        certified_damping: res
            .certificate
            .best_damping(res.damping_floor)
            .map(|(z, _)| round_down(z, 4)),
        dominant_pole_real: Some(res.analysis.dominant_pole_real),
        worst_damping: Some(res.analysis.worst_damping),
        max_modulus: Some(res.analysis.max_modulus),
        certified: Some(res.certificate.certified),
        statistics: stats,
        notes: Some(format!(
            "ccl stopped: {}; {}{}",
            res.ccl.stop_reason,
            damping_note(res),
            res.ccl
                .start
                .as_ref()
                .map_or(String::new(), |st| format!("; {}", st.describe()))
        )),
    };
    Ok(Gains::to_yaml(&res.controller, &meta)?)
}

/// Which certificate gives `design.certified_damping` (the larger of the conic sector's and the
/// certified disc's floor), and the worst damping measured from the poles.
pub fn damping_note(res: &SynthOutput) -> String {
    let c = &res.certificate;
    let which = match c.best_damping(res.damping_floor) {
        Some((z, DampingBy::Disc)) => format!("certified damping {z:.4} by the region's disc"),
        Some((z, _)) => format!(
            "certified damping {z:.4} by the conic sector (Chilali-Gahinet, {} certificate)",
            c.damping_method
        ),
        None => "damping not certified".into(),
    };
    let disc = match res.damping_floor {
        Some(f) if c.certified => format!(", disc floor {f:.4}"),
        _ => String::new(),
    };
    format!(
        "{which}{disc}, sector {}, measured damping {:.4}",
        c.certified_damping
            .map_or("not certified".to_string(), |z| format!("{z:.4}")),
        c.measured_damping
    )
}

/// `x` rounded down to `d` decimals (a certified floor must not be rounded up).
fn round_down(x: f64, d: i32) -> f64 {
    let p = 10f64.powi(d);
    (x * p).floor() / p
}

fn round(x: f64, d: i32) -> f64 {
    let p = 10f64.powi(d);
    (x * p).round() / p
}

/// JSON of a whole run (history, statistics, certificate, sampled-data check).
pub fn run_json(res: &SynthOutput) -> serde_json::Value {
    json!({
        "set": res.set,
        "peak_commands": res.peak_commands,
        "feedthrough": crate::lmi::feedthrough_norm(&res.controller.h),
        "feedthrough_note": res.feedthrough_note,
        "region": [res.region.r(), res.region.qc(), res.region.rho()],
        "sigma": res.region.sigma(),
        "damping_floor": res.damping_floor,
        "certified_damping": res.certificate.best_damping(res.damping_floor).map(|b| b.0),
        "certified_damping_by": res.certificate.best_damping(res.damping_floor).map(|b| b.1),
        "sector_certified_damping": res.certificate.certified_damping,
        "measured_damping": res.analysis.worst_damping,
        "start": res.ccl.start,
        "dominant_pole_real": res.analysis.dominant_pole_real,
        "worst_damping": res.analysis.worst_damping,
        "max_modulus": res.analysis.max_modulus,
        "poles": res.analysis.poles.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>(),
        "certificate": res.certificate,
        "sampled": res.sampled,
        "ccl_stats": res.ccl.stats,
        "ccl_stop_reason": res.ccl.stop_reason,
        "target_reached": res.ccl.target_reached,
        "refine": res.refine.as_ref().map(|r| json!({"sigma_before": r.sigma_before, "sigma_after": r.sigma_after, "evaluations": r.evaluations, "seconds": r.seconds, "accepted": r.accepted.is_some()})),
        "seconds": res.seconds,
        "history": res.history,
    })
}

/// One summary line.
pub fn summary(res: &SynthOutput) -> String {
    format!(
        "synth_tool: region r = {:.3}, qc = {:.4}, rho = {:.4} (sigma = {:.4}{}), dominant pole {:.4}, measured damping {:.4}, certified damping {}, |z|max {:.3}; {} outer iterations ({} accepted, {} by extrapolation), {} SDPs ({} failed), {:.2} s; certificate: {}",
        res.region.r(),
        res.region.qc(),
        res.region.rho(),
        res.region.sigma(),
        res.damping_floor.map_or(String::new(), |z| format!(", damping floor {z:.3}")),
        res.analysis.dominant_pole_real,
        res.analysis.worst_damping,
        res.certificate
            .best_damping(res.damping_floor)
            .map_or("none".to_string(), |(z, by)| format!(
                "{z:.4} ({})",
                if by == DampingBy::Disc {
                    "disc"
                } else {
                    "conic sector"
                }
            )),
        res.analysis.max_modulus,
        res.ccl.stats.outer_iterations,
        res.ccl.stats.accepted,
        res.ccl.stats.extrapolated,
        res.ccl.stats.sdps,
        res.ccl.stats.sdp_failures,
        res.seconds,
        if res.certificate.certified { "certified" } else { "NOT certified" }
    ) + &res.sampled.as_ref().map_or(String::new(), |sd| {
        format!(
            "; sampled at dt = {} s: dominant {:.4}, worst damping {:.4}, {}",
            sd.dt,
            sd.dominant_pole_real,
            sd.worst_damping,
            if sd.in_regions.iter().all(|&b| b) { "inside the region" } else { "NOT inside the region" }
        )
    })
}
