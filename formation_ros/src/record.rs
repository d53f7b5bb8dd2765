//! Figures that `formation_core::sim::simulate` computes inline, computed here from the same
//! core functions so the plant reports exactly what the in-process simulation reports.

use formation_core::agent::reference_offset;
use formation_core::sim::{SimResult, SimSummary, StepRecord};
use formation_core::Formation;
use nalgebra::Vector3;

use formation_core::pilot::SteeringCommand;

/// Formation errors `e_ij = (p_i - p_j) - R(q^F)(delta-bar_i - delta-bar_j)` for every graph
/// edge (`formation.graph.edges()` order), zero beyond dof (as in `sim::simulate`).
pub fn formation_errors(
    formation: &Formation,
    p: &[Vector3<f64>],
    steering: &SteeringCommand,
) -> Vec<Vector3<f64>> {
    let r = steering.q.rotation();
    formation
        .graph
        .edges()
        .iter()
        .map(|&(i, j)| {
            let mut e =
                p[i] - p[j] - reference_offset(&r, &formation.shape[i], &formation.shape[j]);
            for a in formation.dof..3 {
                e[a] = 0.0;
            }
            e
        })
        .collect()
}

/// `max_ij |e_ij|` of a record.
pub fn max_error(r: &StepRecord) -> f64 {
    r.formation_errors
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max)
}

/// The run's figures, as `sim::simulate` computes them (`steps` = records - 1).
pub fn summary(first: &StepRecord, last: &StepRecord, steps: usize, peak: f64) -> SimSummary {
    SimSummary {
        steps,
        final_time: last.t,
        initial_steering_point: first.steering_point,
        final_steering_point: last.steering_point,
        max_final_formation_error: max_error(last),
        peak_formation_error: peak,
    }
}

/// CSV rows of one record in `sim::trajectory_csv`'s format, without the header line (built
/// by `trajectory_csv` itself on a one-record result, so the format cannot drift).
pub fn csv_rows(dof: usize, dt: f64, record: &StepRecord, header: bool) -> String {
    let one = SimResult {
        dof,
        dt,
        edges: Vec::new(),
        records: vec![record.clone()],
        summary: summary(record, record, 0, 0.0),
    };
    let text = formation_core::sim::trajectory_csv(&one);
    if header {
        text
    } else {
        text.split_once('\n')
            .map(|(_, rest)| rest.to_string())
            .unwrap_or_default()
    }
}
