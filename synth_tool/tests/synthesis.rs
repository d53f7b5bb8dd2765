//! Synthesis: agreement of the two formulations, certificates checked independently of the
//! solver, a solver failure survived, bad specifications reported, and the paper's shaping
//! reproduced (rho <= 29.54 and dominant pole <= -0.61).

mod common;

use clarabel::solver::SolverStatus;
use common::*;
use formation_core::config::{Formulation, Tighten};
use formation_core::{Formation, FormationModel, Gains, Region};
use synth_tool::ccl;
use synth_tool::lmi::{self, AffineBlock, Clarabel, Lyapunov, ParamSpace, SdpBackend, SdpOutcome};

fn paper() -> Formation {
    let text = std::fs::read_to_string(root().join("config/paper_case.yaml")).unwrap();
    Formation::from_yaml_str(&text, "paper_case.yaml").unwrap()
}

fn paper_gains() -> Gains {
    let text = std::fs::read_to_string(root().join("config/gains_paper.yaml")).unwrap();
    Gains::from_yaml_str(&text, "gains_paper.yaml").unwrap()
}

fn setup(formulation: Formulation) -> (FormationModel, ParamSpace, Vec<AffineBlock>) {
    let f = paper();
    let model = FormationModel::new(&f.graph).unwrap();
    let space = ParamSpace::new(1, 3, true);
    let blocks = lmi::blocks(&model, &space, formulation);
    (model, space, blocks)
}

#[test]
fn both_formulations_give_the_same_poles_and_verdicts() {
    let g = paper_gains();
    let (model, space, modal) = setup(Formulation::Modal);
    let (_, _, full) = setup(Formulation::Full);
    assert_eq!(
        modal.len(),
        2,
        "paper graph: one complex pair and one real eigenvalue"
    );
    assert_eq!(full.len(), 1);
    assert_eq!(full[0].dim(), 15);
    let th = space.theta(g.continuous().unwrap());
    let pm = ccl::block_poles(&modal, &th).unwrap();
    let pf = ccl::block_poles(&full, &th).unwrap();
    // modal realified blocks hold 5 + 10 = 15 poles, like the reduced realization
    assert!(synth_tool::analysis::max_matching_distance(&pm, &pf) < 1e-9);
    assert!(
        synth_tool::analysis::max_matching_distance(
            &pm,
            &model.formation_poles(g.continuous().unwrap()).unwrap()
        ) < 1e-9
    );
    for (region, want) in [
        (Region::new(28.0, -30.0, 29.54, "t", "r").unwrap(), true),
        (Region::new(28.0, -30.0, 29.30, "t", "r").unwrap(), false),
    ] {
        let mm = ccl::block_matrices(&modal, &space, g.continuous().unwrap());
        let mf = ccl::block_matrices(&full, &space, g.continuous().unwrap());
        let cm = synth_tool::certify::certify(&mm, &region, &pm);
        let cf = synth_tool::certify::certify(&mf, &region, &pf);
        assert_eq!(cm.certified, want, "modal {cm:?}");
        assert_eq!(cf.certified, want, "full {cf:?}");
    }
}

#[test]
fn certificate_is_checked_independently_of_the_solver() {
    let g = paper_gains();
    let (_, space, modal) = setup(Formulation::Modal);
    let region = Region::new(28.0, -30.0, 29.54, "t", "r").unwrap();
    let mats = ccl::block_matrices(&modal, &space, g.continuous().unwrap());
    let (status, ps) = lmi::certificate_sdp(&mats, &region, 1e-7, false);
    assert!(matches!(
        status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ));
    let ps = ps.unwrap();
    assert!(lmi::check_certificate(&mats, &region, &ps) > 0.0);
    // the eigenvalue check rejects P's that do not prove the claim: the same P's for a
    // region the poles are not in, and a P that is not positive definite
    let tight = Region::new(28.0, -30.0, 29.0, "t", "r").unwrap();
    assert!(lmi::check_certificate(&mats, &tight, &ps) < 0.0);
    let mut bad = ps.clone();
    bad[0][1] = -bad[0][1].clone();
    assert!(lmi::check_certificate(&mats, &region, &bad) < 0.0);
}

/// Clarabel, but the k-th SDP (1-based) reports a numerical error.
struct FailOnce {
    inner: Clarabel,
    calls: usize,
    fail_at: usize,
}

impl SdpBackend for FailOnce {
    fn ccl_step(
        &mut self,
        blocks: &[AffineBlock],
        region: &Region,
        lin: &Lyapunov,
        margin: f64,
        use_r: bool,
    ) -> SdpOutcome {
        self.calls += 1;
        let mut out = self.inner.ccl_step(blocks, region, lin, margin, use_r);
        if self.calls == self.fail_at {
            out.status = SolverStatus::NumericalError;
            out.lyap = None;
        }
        out
    }
}

#[test]
fn a_solver_failure_mid_run_is_survived() {
    let f = paper();
    let mut spec = f.synthesis.clone().unwrap();
    spec.shaping.tighten = Tighten::Rho;
    spec.shaping.step = 0.01;
    spec.shaping.grow = 1.0;
    spec.shaping.max_iterations = 4;
    spec.shaping.ccl_steps = 4;
    spec.shaping.target = None;
    let (model, space, blocks) = setup(Formulation::Modal);
    let mut backend = FailOnce {
        inner: Clarabel::default(),
        calls: 0,
        fail_at: 2,
    };
    let res = ccl::run_ccl(
        &model,
        &space,
        &blocks,
        &spec,
        f.initial_controller.as_ref().unwrap(),
        f.region.unwrap(),
        &mut backend,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(res.stats.sdp_failures, 1);
    assert!(res
        .history
        .iter()
        .any(|it| it.solver_notes.iter().any(|n| n.contains("NumericalError"))));
    // the run went on after the failure and its result holds
    assert!(res.stats.accepted >= 1, "{:?}", res.stop_reason);
    let poles = model.formation_poles(&res.controller).unwrap();
    assert!(poles.iter().all(|z| res.region.contains(*z)));
    assert!(res.region.rho() < 29.95);
}

#[test]
fn one_ccl_step_in_each_formulation_tightens_the_region() {
    let f = paper();
    for formulation in [Formulation::Modal, Formulation::Full] {
        let mut spec = f.synthesis.clone().unwrap();
        spec.shaping.tighten = Tighten::Rho;
        spec.shaping.step = 0.02;
        spec.shaping.max_iterations = 1;
        spec.shaping.ccl_steps = 6;
        spec.shaping.target = None;
        let (model, space, blocks) = setup(formulation);
        let res = ccl::run_ccl(
            &model,
            &space,
            &blocks,
            &spec,
            f.initial_controller.as_ref().unwrap(),
            f.region.unwrap(),
            &mut Clarabel::default(),
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(
            res.stats.accepted, 1,
            "{formulation:?}: {}",
            res.stop_reason
        );
        assert!((res.region.rho() - 29.93).abs() < 1e-12);
        let poles = model.formation_poles(&res.controller).unwrap();
        assert!(
            poles.iter().all(|z| res.region.contains(*z)),
            "{formulation:?}"
        );
        assert!(
            res.controller.has_integral_structure(),
            "structure (38) is kept"
        );
    }
}

#[test]
fn a_region_the_initial_controller_misses_is_reported_with_the_smallest_one() {
    let (d, cfg) = config_variant(
        "bad-region",
        "paper_case.yaml",
        &[(
            "region: {r: 28.0, qc: -30.0, rho: 29.95}",
            "region: {r: 28.0, qc: -30.0, rho: 29.5}",
        )],
    );
    let out = synth_tool(&[
        "synth",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        d.join("g.yaml").to_str().unwrap(),
        "--quiet",
        "--strict-start",
    ]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    // the smallest rho holding the initial controller's poles with qc = -30 is 29.9026 (sigma -0.0974)
    assert!(
        e.contains("not all in the initial region")
            && e.contains("smallest region")
            && e.contains("rho = 29.90"),
        "{e}"
    );
}

#[test]
fn gains_yaml_round_trips_through_the_golden_format() {
    // Gains::to_yaml of the paper's gains with fixed metadata is byte-identical to the golden file.
    let g = paper_gains();
    let f = paper();
    let meta = formation_core::config::GainsMeta {
        source: Some("golden".into()),
        graph_fingerprint: Some(f.graph.fingerprint()),
        design: Some("per_axis".into()),
        region: Some(formation_core::config::RawRegion {
            r: 28.0,
            qc: -30.0,
            rho: 29.54,
        }),
        ..Default::default()
    };
    let text = Gains::to_yaml(g.continuous().unwrap(), &meta).unwrap();
    let path = root().join("synth_tool/tests/golden/gains_paper.yaml");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let golden =
        std::fs::read_to_string(&path).expect("golden file (regenerate with UPDATE_GOLDEN=1)");
    assert_eq!(text, golden);
    let back = Gains::from_yaml_str(&text, "golden").unwrap();
    assert_eq!(back.law, g.law);
    back.check_fingerprint(&f).unwrap();
}

#[test]
fn paper_shaping_reaches_the_papers_point() {
    // tighten rho only from 29.95 with r = 28, qc = -30, until the dominant pole is at least
    // as good as the paper's -0.61 with rho <= 29.54 (the paper: 82 iterations to 29.54).
    let (g, run) = synth_run(
        "paper-shaping",
        &["--config", "config/paper_shaping_rho.yaml"],
    );
    let rho = run["region"][2].as_f64().unwrap();
    let dom = run["dominant_pole_real"].as_f64().unwrap();
    assert!(rho <= 29.54, "rho {rho}");
    assert!(dom <= -0.61, "dominant {dom}");
    assert_eq!(run["certificate"]["certified"], true);
    // the written gains analyse to the same figures and carry the graph's fingerprint
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        g.to_str().unwrap(),
        "--json",
    ]);
    assert!((v["dominant_pole_real"].as_f64().unwrap() - dom).abs() < 1e-9);
    assert_eq!(v["fingerprint_matches"], true);
}

#[test]
fn paper_shaping_reaches_the_papers_point_in_the_full_formulation() {
    let (_, run) = synth_run(
        "paper-shaping-full",
        &[
            "--config",
            "config/paper_shaping_rho.yaml",
            "--formulation",
            "full",
        ],
    );
    assert!(run["region"][2].as_f64().unwrap() <= 29.54);
    assert!(run["dominant_pole_real"].as_f64().unwrap() <= -0.61);
    assert_eq!(run["certificate"]["certified"], true);
}

#[test]
fn plain_ccl_without_extrapolation_reaches_the_papers_point() {
    // section 6 exactly: every accepted controller is an SDP solution (extrapolate: false)
    let (_, cfg) = config_variant(
        "plain-ccl",
        "paper_shaping_rho.yaml",
        &[(
            "    ccl_steps: 4\n",
            "    ccl_steps: 4\n    extrapolate: false\n",
        )],
    );
    let (_, run) = synth_run("plain-ccl-run", &["--config", cfg.to_str().unwrap()]);
    assert!(run["region"][2].as_f64().unwrap() <= 29.54);
    assert!(run["dominant_pole_real"].as_f64().unwrap() <= -0.61);
    assert_eq!(run["certificate"]["certified"], true);
    assert_eq!(run["ccl_stats"]["extrapolated"], 0, "{}", run["ccl_stats"]);
}

#[test]
fn default_shaping_beats_the_paper_on_both_counts_with_a_certified_floor() {
    // config/paper_case.yaml: damping-aware discs, CCL alone (no refinement)
    let (_, run) = synth_run("default-shaping", &["--config", "config/paper_case.yaml"]);
    let dom = run["dominant_pole_real"].as_f64().unwrap();
    let damp = run["worst_damping"].as_f64().unwrap();
    assert!(dom <= -0.61, "dominant {dom}");
    assert!(damp >= 0.37, "damping {damp}");
    // the certified region itself guarantees them: sigma <= -0.61 and disc damping >= 0.37
    assert!(run["sigma"].as_f64().unwrap() <= -0.61);
    assert!(run["damping_floor"].as_f64().unwrap() >= 0.37);
    assert_eq!(run["certificate"]["certified"], true);
    // the larger of the disc's floor and the sector's certified damping
    assert!(run["certified_damping"].as_f64().unwrap() >= run["damping_floor"].as_f64().unwrap());
    assert_eq!(run["target_reached"], true);
    // extrapolated CCL steps are what make it fast; they are counted
    assert!(run["ccl_stats"]["extrapolated"].as_u64().unwrap() > 0);
}

#[test]
fn refinement_reaches_three_times_the_papers_decay_with_damping_half_certified() {
    let (g, run) = synth_run(
        "refine",
        &[
            "--config",
            "config/paper_case.yaml",
            "--refine",
            "--min-damping",
            "0.5",
        ],
    );
    let dom = run["dominant_pole_real"].as_f64().unwrap();
    assert!(dom <= -2.0, "dominant {dom}");
    assert!(run["worst_damping"].as_f64().unwrap() >= 0.5);
    assert!(run["max_modulus"].as_f64().unwrap() < 28.0);
    assert_eq!(run["region"][0].as_f64().unwrap(), 28.0, "r is kept");
    assert!(
        run["sigma"].as_f64().unwrap() <= -2.0,
        "the certified region itself has sigma <= -2"
    );
    assert_eq!(
        run["certificate"]["certified"], true,
        "{}",
        run["certificate"]
    );
    // the damping floor is certified too, by the conic sector (the disc certifies only 0.04):
    // within two bisection steps of the measured worst damping, never above it
    let cd = run["certified_damping"].as_f64().unwrap();
    let wd = run["worst_damping"].as_f64().unwrap();
    assert!(cd >= 0.498 && cd < wd, "certified {cd}, measured {wd}");
    assert_eq!(run["certified_damping_by"], "sector");
    // independently of the synthesis: the written gains analyse to the same figures, and the
    // controller's own poles apart from the integrator are stable
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        g.to_str().unwrap(),
        "--json",
    ]);
    assert!((v["dominant_pole_real"].as_f64().unwrap() - dom).abs() < 1e-9);
    assert!(v["controller_non_integrator_abscissa"].as_f64().unwrap() < 0.0);
    assert_eq!(v["regions"][0]["contains_all"], true);
}

#[test]
fn an_unreachable_specification_states_the_best_region_and_fails() {
    let (d, cfg) = config_variant(
        "infeasible",
        "paper_shaping_rho.yaml",
        &[
            ("target: 29.38", "target: 20.0"),
            ("max_iterations: 200", "max_iterations: 2"),
        ],
    );
    let g = d.join("g.yaml");
    let out = synth_tool(&[
        "synth",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        g.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("specification not met")
            && e.contains("best region reached")
            && e.contains("target 20"),
        "{e}"
    );
    // the best gains reached are still written, and they are certified for the region stated
    let written = std::fs::read_to_string(&g).unwrap();
    assert!(written.contains("certified: true"), "{written}");
}

#[test]
fn constraint_generation_over_many_modes_keeps_every_pole_in_the_region() {
    // 12 agents, every pair measuring each other with unequal symmetric weights: distinct real
    // modes, more than ccl::ACTIVE_BLOCKS, so each SDP holds only the modes nearest the boundary
    let n = 12;
    let init = paper().initial_controller.unwrap();
    let path = |kappa: f64| {
        nalgebra::DMatrix::from_fn(n, n, |i, j| {
            if i != j {
                kappa * (1.0 + 0.1 * ((i + j) % 5) as f64 + 0.01 * ((i * j) % 7) as f64)
            } else {
                0.0
            }
        })
    };
    // a scaling of the weights on which the paper's G_r(s) stabilises every mode
    let (model, poles) = (0..60)
        .map(|k| 10f64.powf(-2.0 + k as f64 / 20.0))
        .find_map(|k| {
            let g = formation_core::SensingGraph::new(path(k), "test").ok()?;
            let m = FormationModel::new(&g).ok()?;
            let p = m.formation_poles(&init).ok()?;
            p.iter().all(|z| z.re < 0.0).then_some((m, p))
        })
        .expect("a stabilising scaling");
    let space = ParamSpace::new(1, 3, true);
    let blocks = lmi::blocks(&model, &space, Formulation::Modal);
    assert!(blocks.len() > ccl::ACTIVE_BLOCKS, "{} blocks", blocks.len());
    let (region0, _) = ccl::start_region(&poles).expect("a start region");
    let mut spec = paper().synthesis.unwrap();
    spec.shaping.tighten = Tighten::Rho;
    spec.shaping.step = 0.1 * region0.sigma().abs();
    spec.shaping.grow = 1.25;
    spec.shaping.max_iterations = 40;
    spec.shaping.min_damping = None;
    spec.shaping.target = Some(region0.rho() - region0.sigma().abs());
    let res = ccl::run_ccl(
        &model,
        &space,
        &blocks,
        &spec,
        &init,
        region0,
        &mut Clarabel::default(),
        &mut |_| {},
    )
    .unwrap();
    assert!(res.target_reached, "{}", res.stop_reason);
    assert!(res.region.sigma() <= 2.0 * region0.sigma() + 1e-12);
    // every mode's poles, not only the active ones, are in the region, and certified
    let poles = model.formation_poles(&res.controller).unwrap();
    assert!(poles.iter().all(|z| res.region.contains(*z)));
    let mats = ccl::block_matrices(&blocks, &space, &res.controller);
    let cert = synth_tool::certify::certify(&mats, &res.region, &poles);
    assert!(cert.certified, "{cert:?}");
}
