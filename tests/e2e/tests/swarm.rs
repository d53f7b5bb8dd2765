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

/// `key value` lines of a probe's output as a map.
fn keys(out: &str) -> std::collections::BTreeMap<String, f64> {
    out.lines()
        .filter_map(|l| {
            let (k, v) = l.split_once(' ')?;
            Some((k.to_string(), v.trim().parse().ok()?))
        })
        .collect()
}

/// The machine references of `scripts/bench_runtime.sh --only ref` report consistent figures
/// (no speed is asserted: that is the benchmark's), and a missing file is named, exit 1.
#[test]
fn machine_references_of_the_benchmark_report_consistent_figures() {
    let probe = env!("CARGO_BIN_EXE_bench_probe");
    let r = root();
    let run = |args: &[&str]| {
        std::process::Command::new(probe)
            .args(args)
            .current_dir(&r)
            .output()
            .unwrap()
    };
    let o = run(&[
        "cpuref",
        "config/swarm100.yaml",
        "config/gains_swarm100.yaml",
        "converge",
        "50",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let k = keys(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(k["cpuref_agents"], 100.0);
    let (sps, us) = (k["cpuref_steps_per_s"], k["cpuref_us_per_agent_step"]);
    assert!(sps.is_finite() && sps > 0.0, "{k:?}");
    // both from the same time, rounded to 0.1 steps/s and 0.01 us
    let expect = 1e6 / (sps * 100.0);
    assert!((us - expect).abs() <= 0.006 + 1e-3 * expect, "{k:?}");

    let o = run(&["pipe", "300"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let k = keys(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(k["pipe_samples"], 300.0);
    let (p50, p99, max) = (k["pipe_p50_us"], k["pipe_p99_us"], k["pipe_max_us"]);
    assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{k:?}");

    let o = run(&[
        "cpuref",
        "config/no_such.yaml",
        "config/gains_swarm100.yaml",
        "converge",
        "50",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("config/no_such.yaml"));
}
