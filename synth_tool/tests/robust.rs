//! One controller for a set of plants (issue 11 parts 2-3): the actuator-lag set and the
//! single-edge-loss set of the paper's case reach their targets with a certificate over every
//! block, today's gains give the issue's figures on those sets, and `max_feedthrough` holds.

mod common;

use std::time::Instant;

use common::*;
use formation_core::config::Formulation;
use formation_core::{Controller, Formation, Gains, Region};
use synth_tool::certify::{self, Certificate};
use synth_tool::robust::{self, BlockSet, SetReport};
use synth_tool::{ccl, lmi, refine};

fn load(name: &str) -> Formation {
    let text = std::fs::read_to_string(root().join("config").join(name)).unwrap();
    Formation::from_yaml_str(&text, name).unwrap()
}

fn gains43() -> Controller {
    let text = std::fs::read_to_string(root().join("config/gains_paper.yaml")).unwrap();
    Gains::from_yaml_str(&text, "gains_paper.yaml")
        .unwrap()
        .continuous()
        .unwrap()
        .clone()
}

/// The refinement over the whole set from the file's initial controller (the paper's (43)),
/// then the certificate over every block and the analysis per graph and lag.
fn refine_over_set(
    f: &Formation,
    zeta: f64,
    iterations: usize,
) -> (Controller, Region, Certificate, SetReport) {
    let set = BlockSet::from_formation(f).unwrap();
    let space = lmi::ParamSpace::new(1, 3, true);
    let blocks = set.blocks(&space, Formulation::Modal).unwrap();
    let c0 = f.initial_controller.clone().unwrap();
    let rr = refine::refine(
        &space,
        &blocks,
        &c0,
        f.region.unwrap(),
        zeta,
        iterations,
        f.synthesis.as_ref().unwrap().max_feedthrough,
        &mut |_| {},
        Instant::now(),
    )
    .unwrap();
    let (c, region) = rr.accepted.expect("the refinement improves on (43)");
    let mats = ccl::block_matrices(&blocks, &space, &c);
    let poles = ccl::block_poles(&blocks, &space.theta(&c)).unwrap();
    let cert = certify::certify(&mats, &region, &poles);
    let report = robust::analyze_set(&set, &c, &f.shape).unwrap();
    // the blocks hold every pole of every (graph, lag): the certified region holds them all
    for gi in 0..set.graphs.len() {
        for &tau in &set.lags {
            for z in set.poles(&c, gi, tau).unwrap() {
                assert!(
                    region.contains(z),
                    "{} tau {tau}: {z}",
                    set.graphs[gi].label
                );
            }
        }
    }
    (c, region, cert, report)
}

#[test]
fn todays_gains_on_the_sets_give_the_issues_figures() {
    // issue 11: (43) with every single edge removed: worst damping 0.094, dominant -0.080 on
    // the graph without 4 <- 2; at tau = 0.1 s: -0.33 at damping 0.088
    let c = gains43();
    let f = load("paper_robust.yaml");
    let set = BlockSet::from_formation(&f).unwrap();
    assert_eq!(set.graphs.len(), 6);
    assert!(set.skipped_edges.is_empty());
    assert_eq!(set.distinct_spectra, 5);
    let r = robust::analyze_set(&set, &c, &f.shape).unwrap();
    assert!(
        (r.worst_damping.0 - 0.094).abs() < 1e-3,
        "{:?}",
        r.worst_damping
    );
    assert!(
        (r.worst_dominant.0 + 0.080).abs() < 1.5e-3,
        "{:?}",
        r.worst_dominant
    );
    assert_eq!(r.worst_dominant.1, "without 4<-2");
    // the steering point of the graph without 1 <- 2 is agent 1 (gamma = e_1): shape_1 - 0
    let g12 = r.graphs.iter().find(|g| g.label == "without 1<-2").unwrap();
    assert!((g12.steering_shift - 2f64.sqrt()).abs() < 1e-9);
    let f = load("paper_lags.yaml");
    let set = BlockSet::from_formation(&f).unwrap();
    let r = robust::analyze_set(&set, &c, &f.shape).unwrap();
    let at = |tau: f64| r.entries.iter().find(|e| e.lag == tau).unwrap();
    assert!((at(0.1).dominant_pole_real + 0.33).abs() < 5e-3);
    assert!((at(0.1).worst_damping - 0.088).abs() < 1e-3);
    assert!((at(0.0).dominant_pole_real + 0.617).abs() < 1e-3);
}

#[test]
fn lag_set_certified_dominant_at_most_minus_0_64_with_damping_0_37_at_every_lag() {
    let f = load("paper_lags.yaml");
    let (_, region, cert, r) = refine_over_set(&f, 0.37, 8);
    assert!(cert.certified, "{cert:?}");
    assert!(
        region.sigma() <= -0.64,
        "certified sigma {}",
        region.sigma()
    );
    assert_eq!(r.entries.len(), 3);
    for e in &r.entries {
        assert!(e.worst_damping >= 0.37, "{e:?}");
        assert!(e.dominant_pole_real <= region.sigma(), "{e:?}");
    }
}

#[test]
fn single_edge_loss_certified_dominant_at_most_minus_0_45_with_damping_0_37_on_all_graphs() {
    let f = load("paper_robust.yaml");
    let (_, region, cert, r) = refine_over_set(&f, 0.37, 20);
    assert!(cert.certified, "{cert:?}");
    assert!(
        region.sigma() <= -0.45,
        "certified sigma {}",
        region.sigma()
    );
    assert_eq!(r.entries.len(), 6);
    assert!(r.worst_damping.0 >= 0.37, "{:?}", r.worst_damping);
    assert!(r.worst_dominant.0 <= region.sigma());
}

#[test]
fn max_feedthrough_holds_through_ccl_and_refinement() {
    let text = std::fs::read_to_string(root().join("config/paper_case.yaml"))
        .unwrap()
        .replace(
            "  formulation: modal\n",
            "  formulation: modal\n  max_feedthrough: 10\n",
        );
    let f = Formation::from_yaml_str(&text, "paper_h10.yaml").unwrap();
    let ov = synth_tool::synth::Overrides {
        refine_min_damping: Some(0.5),
        ..Default::default()
    };
    let res =
        synth_tool::synth::synthesize(&f, &ov, &mut lmi::Clarabel::default(), &mut |_| {}).unwrap();
    assert!(res.certificate.certified);
    let h = lmi::feedthrough_norm(&res.controller.h);
    assert!(h <= 10.0, "|H| = {h}");
    // the CCL result on its own too
    assert!(lmi::feedthrough_norm(&res.ccl.controller.h) <= 10.0);
    // peak commands are reported for every scenario
    assert_eq!(res.peak_commands.len(), f.scenarios.len());
    assert!(res
        .peak_commands
        .iter()
        .all(|p| p.peak_u.is_finite() && p.peak_u > 0.0));
}

#[test]
fn the_ccl_sdp_keeps_a_tight_feedthrough_bound() {
    // one CCL step from G_r (H = 0) with |H| <= 0.5 in the SDP: the step's H obeys it
    let f = load("paper_case.yaml");
    let set = BlockSet::from_formation(&f).unwrap();
    let space = lmi::ParamSpace::new(1, 3, true);
    let blocks = set.blocks(&space, Formulation::Modal).unwrap();
    let c0 = f.initial_controller.clone().unwrap();
    let region0 = f.region.unwrap();
    let th = space.theta(&c0);
    let lin = ccl::initial_lyapunov(&blocks, &th, &region0).unwrap();
    let target = region0.with_rho(29.90).unwrap();
    let bound = lmi::FeedthroughBound::new(&space, 0.5);
    use synth_tool::lmi::SdpBackend;
    let mut be = lmi::Clarabel::default();
    let free = be.ccl_step(&blocks, &target, &lin, 1e-7, false);
    let bounded = be.ccl_step_bounded(&blocks, &target, &lin, 1e-7, false, Some(&bound));
    assert!(free.usable() && bounded.usable());
    let hb = bound.excess(&bounded.theta) + 0.5;
    assert!(hb <= 0.5, "|H| = {hb}");
    // and the bound is active: without it the step moves H further
    let hf = bound.excess(&free.theta) + 0.5;
    assert!(
        hf > 0.5,
        "unbounded step |H| = {hf} (the test needs an active bound)"
    );
}
