//! Many agents (issue 9, part 2): the 100-agent swarm (`config/swarm100.yaml`, gains
//! `config/gains_swarm100.yaml`) in lockstep over DDS, 10 agent processes of 10 agents, equals
//! `formation_core::sim::simulate` of the same scenario to the bit. Also the guard of RustDDS
//! patch 6 (vendor/README.md): plant_sim creates its ~320 entities while the agents' 1 100
//! endpoints are being discovered. Speed and scale figures are benchmarks
//! (`scripts/bench_runtime.sh --only lock100 ...`), not asserted here.

use formation_core::config::Gains;
use formation_core::Formation;
use formation_e2e::{launch, root};

/// Simulated seconds of the run (300 lockstep steps of 100 agents).
const DURATION: f64 = 3.0;

#[test]
fn swarm100_lockstep_over_dds_equals_the_in_process_simulation() {
    let r = root();
    let f = Formation::from_yaml_str(
        &std::fs::read_to_string(r.join("config/swarm100.yaml")).unwrap(),
        "config/swarm100.yaml",
    )
    .unwrap();
    let g = Gains::from_yaml_str(
        &std::fs::read_to_string(r.join("config/gains_swarm100.yaml")).unwrap(),
        "config/gains_swarm100.yaml",
    )
    .unwrap();
    assert_eq!(f.agents(), 100);
    let mut sc = f.scenario("converge").unwrap().clone();
    sc.duration = DURATION;
    let reference =
        formation_core::sim::simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
    let d = format!("{DURATION}");
    let run = launch(
        "swarm100_lockstep",
        &[
            "--config",
            "config/swarm100.yaml",
            "--gains",
            "config/gains_swarm100.yaml",
            "--scenario",
            "converge",
            "--duration",
            &d,
            "--agents-per-process",
            "10",
        ],
    );
    run.assert_ok();
    let s = run.summary();
    eprintln!(
        "e2e swarm100: {} steps of 100 agents at {} steps/s (10 agent processes), max error {} m after {DURATION} s",
        s["steps"], s["steps_per_second"], s["final_formation_error"]
    );
    assert_eq!(s["steps"], 300);
    let csv = run.csv();
    assert!(
        csv == formation_core::sim::trajectory_csv(&reference),
        "the DDS run differs from the in-process simulation (max difference {})",
        formation_e2e::max_difference(&csv, &formation_core::sim::trajectory_csv(&reference))
    );
}
