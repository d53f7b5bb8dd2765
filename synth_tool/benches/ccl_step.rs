//! Criterion benchmark: one CCL step (one SDP) of the paper's case in each formulation, from
//! the initial controller's Stein certificate, target rho = 29.93.

use criterion::{criterion_group, criterion_main, Criterion};
use formation_core::config::Formulation;
use formation_core::{Formation, FormationModel, Region};
use synth_tool::ccl;
use synth_tool::lmi::{self, Clarabel, ParamSpace, SdpBackend};

fn bench(c: &mut Criterion) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/paper_case.yaml"
    ))
    .unwrap();
    let f = Formation::from_yaml_str(&text, "paper_case.yaml").unwrap();
    let model = FormationModel::new(&f.graph).unwrap();
    let space = ParamSpace::new(1, 3, true);
    let init = f.initial_controller.clone().unwrap();
    let region0 = f.region.unwrap();
    let target = Region::new(28.0, -30.0, 29.93, "bench", "region").unwrap();
    let mut group = c.benchmark_group("ccl_step_paper_case");
    group.sample_size(10);
    for (name, form) in [("modal", Formulation::Modal), ("full", Formulation::Full)] {
        let blocks = lmi::blocks(&model, &space, form);
        let lin = ccl::initial_lyapunov(&blocks, &space.theta(&init), &region0).unwrap();
        for use_r in [false, true] {
            let id = format!("{name}{}", if use_r { "_with_r_disc" } else { "" });
            group.bench_function(id, |b| {
                b.iter(|| {
                    let out = Clarabel::default().ccl_step(&blocks, &target, &lin, 1e-7, use_r);
                    assert!(out.usable());
                    out
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
