//! The in-process references of the runtime's fault runs (`sim::simulate_with`): a controller
//! reset mid-run and a command delay. These are what the DDS fault tests compare against.

use formation_core::sim::{simulate, simulate_with, trajectory_csv, SimOptions};
use formation_core::{Formation, Gains};

fn load() -> (Formation, Gains) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
    let g = std::fs::read_to_string(format!("{dir}/../config/gains_paper.yaml")).unwrap();
    (
        Formation::from_yaml_str(&f, "paper_case.yaml").unwrap(),
        Gains::from_yaml_str(&g, "gains_paper.yaml").unwrap(),
    )
}

#[test]
fn no_events_is_simulate() {
    let (f, g) = load();
    let sc = f.scenario("sim1").unwrap();
    let a = simulate(&f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    let b = simulate_with(
        &f,
        g.continuous().unwrap(),
        sc,
        f.sample_time,
        &SimOptions::default(),
    )
    .unwrap();
    assert_eq!(trajectory_csv(&a), trajectory_csv(&b));
}

/// Agent 3's state reset before step 500 of sim1: identical before, different from step 500
/// on, and the formation converges again (the pilot of sim1 is scripted, so the steering
/// point keeps the drift the reset gave it: ARCHITECTURE.md).
#[test]
fn a_reset_changes_the_run_from_its_step_and_the_formation_recovers() {
    let (f, g) = load();
    let sc = f.scenario("sim1").unwrap();
    let plain = simulate(&f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    let opts = SimOptions {
        resets: vec![(500, 2)],
        ..SimOptions::default()
    };
    let reset = simulate_with(&f, g.continuous().unwrap(), sc, f.sample_time, &opts).unwrap();
    for k in 0..=500 {
        assert_eq!(plain.records[k].p, reset.records[k].p, "step {k}");
    }
    assert_ne!(plain.records[500].u[2], reset.records[500].u[2]);
    assert_eq!(plain.records[500].u[0], reset.records[500].u[0]);
    let drift = (reset.summary.final_steering_point - plain.summary.final_steering_point).norm();
    println!(
        "reset of agent 3 at step 500: final formation error {:.3e} m (plain {:.3e}), steering \
         point moved {drift:.3e} m by the reset",
        reset.summary.max_final_formation_error, plain.summary.max_final_formation_error
    );
    assert!(drift > 0.0, "a reset moves the steering point");
    assert!(reset.summary.max_final_formation_error < 1e-2);
}

/// A command delay of d steps: the applied command at step k is the one computed at k - d;
/// one step of delay keeps the paper's loop stable.
#[test]
fn a_command_delay_applies_old_commands() {
    let (f, g) = load();
    let sc = f.scenario("sim1").unwrap();
    let plain = simulate(&f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    let opts = SimOptions {
        command_delay_steps: 2,
        ..SimOptions::default()
    };
    let d = simulate_with(&f, g.continuous().unwrap(), sc, f.sample_time, &opts).unwrap();
    // first two applied commands are zero, and step 0..1 positions equal (same start)
    assert!(d.records[0]
        .u
        .iter()
        .chain(&d.records[1].u)
        .all(|u| u.norm() == 0.0));
    assert_eq!(plain.records[0].p, d.records[0].p);
    assert_ne!(plain.records[5].p, d.records[5].p);
    println!(
        "delay 2 steps: final formation error {:.3e} m (plain {:.3e})",
        d.summary.max_final_formation_error, plain.summary.max_final_formation_error
    );
    assert!(d.summary.max_final_formation_error < 1e-2);
}
