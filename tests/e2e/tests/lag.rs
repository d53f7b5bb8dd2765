//! Actuator lag over DDS: `plant_sim --actuator-lag tau` gives every agent the first-order lag
//! `a' = (u - a) / tau` between its command and its applied acceleration
//! (`formation_core::plant::Plant::set_actuator_lag`). A lockstep run with the lag equals the
//! in-process simulation with `SimOptions::actuator_lag` bit for bit. Run inside a private
//! network namespace (`tests/e2e/run.sh --netns`).

use std::time::Instant;

use formation_core::sim::{simulate_with, trajectory_csv, SimOptions};
use formation_e2e::{launch, max_difference, paper};

/// sim2 (steering controller, disturbances from t = 1 s) for 10 s with tau = 0.05 s: the DDS
/// trajectory is the in-process one, bit for bit, and differs from the run without lag.
#[test]
fn lockstep_with_actuator_lag_equals_the_simulation_bit_for_bit() {
    let t = Instant::now();
    let (f, g) = paper();
    let mut sc = f.scenario("sim2").unwrap().clone();
    sc.duration = 10.0;
    let tau = 0.05;
    let run = |lag: f64| {
        let r = simulate_with(
            &f,
            g.continuous().unwrap(),
            &sc,
            f.sample_time,
            &SimOptions {
                actuator_lag: lag,
                ..SimOptions::default()
            },
        )
        .unwrap();
        trajectory_csv(&r)
    };
    let (reference, ideal) = (run(tau), run(0.0));
    let plant_args = format!("--actuator-lag {tau}");
    let r = launch(
        "actuator_lag",
        &[
            "--scenario",
            "sim2",
            "--duration",
            "10",
            "--agents-per-process",
            "4",
            "--plant-args",
            &plant_args,
        ],
    );
    r.assert_ok();
    let csv = r.csv();
    let diff = max_difference(&csv, &reference);
    let effect = max_difference(&reference, &ideal);
    eprintln!(
        "e2e actuator lag {tau} s: max |DDS - simulation| = {diff:e}; max |lag - no lag| = {effect:.4} (m, m/s, m/s^2)"
    );
    assert_eq!(diff, 0.0, "not bit-identical: {diff}");
    assert!(effect > 1e-3, "the lag changes the run: {effect}");
    let log = std::fs::read_to_string(r.dir.join("logs/plant_sim.log")).unwrap_or_default();
    assert!(
        log.contains("actuator lag 0.05 s"),
        "plant_sim logs its lag"
    );
    eprintln!("e2e test actuator lag: {:.1} s", t.elapsed().as_secs_f64());
}
