//! Scaling of the synthesis with the number of agents: prints a Markdown table.
//!
//! For each N and graph family (directed ring with 2, 4, 8, ... random chords per agent; random
//! geometric graph with its radius widened by 1.3, 1.3^2, ...: the sparsest on which the
//! paper's initial controller stabilises every mode for some scaling of the weights), the
//! weights are scaled so that the paper's initial controller G_r(s) stabilises every mode
//! (least flat start region, then largest decay, over a grid of scalings), the initial region is `r = 3 max|z|` (the
//! bandwidth LMI stays inactive), the least flat decay disc through every pole that certifies
//! half the initial decay (`qc = -1.07 r`, the paper's ratio, moved left by factors 1.5), and
//! the paper's shaping (tighten rho at fixed qc, steps of 10 % of the initial decay growing by
//! 1.25, at most 4 CCL steps per target, 40 outer iterations) runs until the certified decay
//! has doubled (`sigma0 -> 2 sigma0`): a complete synthesis per row. `modal` runs for every N;
//! `full` runs one SDP (one CCL step, to price it) up to `SCALING_FULL_MAX` agents (default 8: at N = 8 its
//! single block is 35×35 and one SDP takes tens of seconds). `SCALING_NS` overrides the list of N
//! (comma separated). Run: `cargo bench -p synth_tool --bench scaling`.

use std::time::Instant;

use formation_core::config::{Formulation, Shaping, SynthesisSpec, Tighten};
use formation_core::{FormationModel, SensingGraph};
use nalgebra::DMatrix;
use synth_tool::ccl;
use synth_tool::lmi::{self, Clarabel, ParamSpace};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Directed ring (agent i measures i + 1) plus `chords` random directed chords per agent.
fn ring_chords(n: usize, seed: u64, chords: usize) -> DMatrix<f64> {
    let mut rng = Rng(seed);
    let mut w = DMatrix::zeros(n, n);
    for i in 0..n {
        w[(i, (i + 1) % n)] = 1.0;
        for _ in 0..chords {
            let j = (rng.next() % n as u64) as usize;
            if j != i {
                w[(i, j)] = 0.5;
            }
        }
    }
    w
}

/// Random geometric graph in the unit square: agents within `radius` measure each other, with
/// `radius = sqrt(2.5 ln N / N) * widen` (grown further until a spanning tree exists).
fn random_geometric(n: usize, seed: u64, widen: f64) -> DMatrix<f64> {
    let mut rng = Rng(seed);
    let pts: Vec<(f64, f64)> = (0..n).map(|_| (rng.unit(), rng.unit())).collect();
    let mut radius = (2.5 * (n as f64).ln() / n as f64).sqrt() * widen;
    loop {
        let w = DMatrix::from_fn(n, n, |i, j| {
            let d = ((pts[i].0 - pts[j].0).powi(2) + (pts[i].1 - pts[j].1).powi(2)).sqrt();
            if i != j && d < radius {
                1.0
            } else {
                0.0
            }
        });
        if formation_core::graph::check_spanning_tree(&w).is_ok() {
            return w;
        }
        radius *= 1.2;
    }
}

/// The scaling of the weights for which `init` stabilises every mode with the least flat start
/// region (then the best decay): flat discs make the SDPs ill-conditioned.
fn best_scaling(w0: &DMatrix<f64>, init: &formation_core::Controller) -> Option<f64> {
    let mut best: Option<(f64, usize, f64)> = None;
    for k in 0..121 {
        let kappa = 10f64.powf(-2.0 + 4.0 * k as f64 / 120.0);
        let g = SensingGraph::new(w0 * kappa, "bench").ok()?;
        let Ok(m) = FormationModel::new(&g) else {
            continue;
        };
        let Ok(p) = m.formation_poles(init) else {
            continue;
        };
        let Some((_, flat)) = ccl::start_region(&p) else {
            continue;
        };
        let dom = p.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        if best.is_none_or(|(_, bf, bd)| (flat, dom) < (bf, bd)) {
            best = Some((kappa, flat, dom));
        }
    }
    best.map(|b| b.0)
}

fn main() {
    let ns: Vec<usize> = std::env::var("SCALING_NS")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![8, 16, 32, 64, 128]);
    let full_max: usize = std::env::var("SCALING_FULL_MAX")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(8);
    let init = formation_core::lti::controller_from_tf(
        &[-84.88, -86.5776, -35.6496],
        &[1.0, 10.20, 41.61, 0.0],
        "bench",
    )
    .unwrap();
    let space = ParamSpace::new(1, 3, true);
    println!("| graph | N | edges | modes | formulation | SDP variables | PSD cones | SDPs | s per SDP | accepted | sigma start -> end | doubled | total s |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &n in &ns {
        for gname in ["ring+chords", "random geometric"] {
            // the sparsest graph of the family (fewest chords, smallest radius) on which the
            // initial controller stabilises every mode for some scaling of the weights
            let mut found = None;
            for level in 0..6usize {
                let w0 = if gname == "ring+chords" {
                    ring_chords(n, 7 + n as u64, 2 << level)
                } else {
                    random_geometric(n, 11 + n as u64, 1.3f64.powi(level as i32))
                };
                if let Some(k) = best_scaling(&w0, &init) {
                    found = Some((w0, k, level));
                    break;
                }
            }
            let Some((w0, kappa, level)) = found else {
                println!("| {gname} | {n} | – | – | – | – | – | – | – | – | – | the initial controller stabilises no scaling of this graph (up to 64 chords / radius x3.7) | – |");
                continue;
            };
            let edges = w0.iter().filter(|x| **x > 0.0).count();
            let gname = if gname == "ring+chords" {
                format!("ring + {} chords/agent", 2 << level)
            } else {
                format!("random geometric, radius x{:.2}", 1.3f64.powi(level as i32))
            };
            let g = SensingGraph::new(&w0 * kappa, "bench").unwrap();
            let model = FormationModel::new(&g).unwrap();
            let poles = model.formation_poles(&init).unwrap();
            let (region0, _) = ccl::start_region(&poles).expect("checked above");
            for form in [Formulation::Modal, Formulation::Full] {
                if form == Formulation::Full && n > full_max {
                    continue;
                }
                let spec = SynthesisSpec {
                    order: 3,
                    integral_action: true,
                    design: formation_core::config::DesignMode::PerAxis,
                    formulation: form,
                    shaping: Shaping {
                        tighten: Tighten::Rho,
                        step: 0.1 * region0.sigma().abs(),
                        min_step: 1e-9,
                        grow: 1.25,
                        // full: one SDP (its cost per SDP is the point)
                        max_iterations: if form == Formulation::Full { 1 } else { 40 },
                        ccl_steps: if form == Formulation::Full { 1 } else { 4 },
                        min_damping: None,
                        // double the certified decay: sigma0 -> 2 sigma0
                        target: Some(region0.rho() - region0.sigma().abs()),
                        extrapolate: true,
                    },
                    refine: None,
                    check_dt: 0.01,
                    lmi_margin: 1e-7,
                    actuator_lags: vec![0.0],
                    max_feedthrough: None,
                    graphs: Vec::new(),
                    robust: formation_core::config::Robust::None,
                    domain: formation_core::config::Domain::Continuous,
                    strict_start: false,
                };
                let blocks = lmi::blocks(&model, &space, form);
                let t = Instant::now();
                let res = ccl::run_ccl(
                    &model,
                    &space,
                    &blocks,
                    &spec,
                    &init,
                    region0,
                    &mut Clarabel::default(),
                    &mut |it| {
                        eprintln!(
                            "  [{gname} N={n} {form:?}] iteration {} {} sigma {:.4} steps {} t {:.1}s {:?}",
                            it.iteration,
                            if it.accepted { "accepted" } else { "rejected" },
                            it.region[1] + it.region[2],
                            it.ccl_steps,
                            it.elapsed,
                            it.solver_notes
                        )
                    },
                );
                let secs = t.elapsed().as_secs_f64();
                match res {
                    Ok(res) => {
                        let s = &res.stats;
                        println!(
                            "| {gname} | {n} | {edges} | {} | {} | {} | {} | {} | {:.3} | {} | {:.4} -> {:.4} | {} | {:.2} |",
                            model.modes.len(),
                            if form == Formulation::Modal { "modal" } else { "full" },
                            s.sdp_size.0,
                            s.sdp_size.1,
                            s.sdps,
                            s.solver_seconds / s.sdps.max(1) as f64,
                            s.accepted,
                            region0.sigma(),
                            res.region.sigma(),
                            if form == Formulation::Full {
                                "– (1 SDP)"
                            } else if res.target_reached {
                                "yes"
                            } else {
                                "**no**"
                            },
                            secs
                        );
                    }
                    Err(e) => println!("| {gname} | {n} | {edges} | {} | {form:?} | – | – | – | – | – | error: {e} | – | {secs:.2} |", model.modes.len()),
                }
            }
        }
    }
}
