//! A 3-DOF formation: the paper's graph and weights, a regular tetrahedron as the shape (centroid
//! at the steering point, gamma = 1/4 each), the paper's SISO gains (43) used on every axis.
//! Convergence from out of formation, and rotations about axes other than z (which only a 3-DOF
//! formation allows): one about a fixed skew axis (closed-form virtual-structure step) and a
//! tumbling one (tau not parallel to omega: the RK4 step).

use std::time::Instant;

use formation_core::sim::{simulate, SimResult};
use formation_core::vstruct::Quat;
use formation_core::{Formation, Gains};
use nalgebra::Vector3;

/// The formation file `config/formation_3d.yaml`.
fn formation_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/formation_3d.yaml"
    ))
    .expect("config/formation_3d.yaml")
}

fn load() -> (Formation, Gains) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let g = std::fs::read_to_string(format!("{dir}/../config/gains_paper.yaml")).unwrap();
    (
        Formation::from_yaml_str(&formation_text(), "config/formation_3d.yaml").unwrap(),
        Gains::from_yaml_str(&g, "gains_paper.yaml").unwrap(),
    )
}

fn run(f: &Formation, g: &Gains, name: &str) -> SimResult {
    let sc = f.scenario(name).unwrap();
    let t0 = Instant::now();
    let r = simulate(f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    println!(
        "3-DOF {name}: {} steps in {:.1} ms; final max formation error {:.3e} m, peak {:.3e} m, \
         steering point {:?} -> {:?}",
        r.summary.steps,
        t0.elapsed().as_secs_f64() * 1e3,
        r.summary.max_final_formation_error,
        r.summary.peak_formation_error,
        r.summary.initial_steering_point.as_slice(),
        r.summary.final_steering_point.as_slice()
    );
    r
}

fn drift(r: &SimResult) -> f64 {
    let p0 = r.records[0].steering_point;
    r.records
        .iter()
        .map(|x| (x.steering_point - p0).norm())
        .fold(0.0, f64::max)
}

/// Worst `|(p_i - p_j) - R (shape_i - shape_j)|` over all pairs at the last record.
fn worst_pair(f: &Formation, r: &SimResult, q: &Quat) -> f64 {
    let last = r.records.last().unwrap();
    let rot = q.rotation();
    let mut worst = 0.0f64;
    for i in 0..4 {
        for j in 0..4 {
            worst = worst.max((last.p[i] - last.p[j] - rot * (f.shape[i] - f.shape[j])).norm());
        }
    }
    worst
}

/// Targets: final max formation error < 1e-3 m; the steering point is a free double integrator
/// (Theorem 1): `p^s(t) = p^s(0) + v^s(0) t` within 1e-9 m (the initial velocities are not zero).
#[test]
fn three_dof_formation_converges() {
    let (f, g) = load();
    let r = run(&f, &g, "converge");
    assert!(r.summary.peak_formation_error > 1.0);
    assert!(r.summary.max_final_formation_error < 1e-3);
    assert!(worst_pair(&f, &r, &Quat::IDENTITY) < 1e-3);
    let (p0, v0) = (r.records[0].steering_point, r.records[0].steering_velocity);
    assert!(
        (v0 - Vector3::new(0.025, 0.05, -0.075)).norm() < 1e-15,
        "{v0}"
    );
    let d = r
        .records
        .iter()
        .map(|x| (x.steering_point - (p0 + v0 * x.t)).norm())
        .fold(0.0, f64::max);
    println!("3-DOF converge: steering point off its straight line by at most {d:.3e} m");
    assert!(d < 1e-9, "{d}");
}

/// Rotation by 1.2 rad about the skew axis (1, 2, -1)/sqrt(6). Targets: the broadcast
/// orientation at the end is that rotation (1e-12) at rest, every pair's relative position equals
/// the rotated shape within 1e-3 m, the steering point stays within 1e-9 m.
#[test]
fn three_dof_rotation_about_a_skew_axis_keeps_the_shape() {
    let (f, g) = load();
    let r = run(&f, &g, "skew_axis");
    let last = r.records.last().unwrap();
    let axis = Vector3::new(1.0, 2.0, -1.0).normalize();
    let want = Quat::from_axis_angle(&axis, 1.2);
    assert!(
        (last.steering.q.rotation() - want.rotation()).norm() < 1e-12,
        "{:?}",
        last.steering.q
    );
    assert!(last.steering.omega.norm() < 1e-12);
    let w = worst_pair(&f, &r, &want);
    println!(
        "3-DOF skew_axis: worst pair error at 15 s {w:.3e} m, peak during the manoeuvre {:.3e} m",
        r.summary.peak_formation_error
    );
    assert!(w < 1e-3, "{w}");
    assert!(drift(&r) < 1e-9);
}

/// Tumbling manoeuvre (tau not parallel to omega). Targets: at rest after 4 s with a rotation of
/// more than 0.3 rad that is not about z; at the end every pair's relative position equals the
/// shape rotated by the broadcast orientation within 1e-3 m; steering point within 1e-9 m.
#[test]
fn three_dof_tumbling_rotation_keeps_the_shape() {
    let (f, g) = load();
    let r = run(&f, &g, "tumble");
    let last = r.records.last().unwrap();
    let q = last.steering.q;
    assert!(
        last.steering.omega.norm() < 1e-12,
        "{}",
        last.steering.omega
    );
    let angle = 2.0 * Vector3::new(q.x, q.y, q.z).norm().atan2(q.w.abs());
    println!(
        "3-DOF tumble: final orientation {q:?} ({angle:.4} rad), peak formation error {:.3e} m",
        r.summary.peak_formation_error
    );
    assert!(angle > 0.3);
    assert!(q.x.abs() > 0.05 || q.y.abs() > 0.05, "not about z: {q:?}");
    let w = worst_pair(&f, &r, &q);
    println!("3-DOF tumble: worst pair error at 15 s {w:.3e} m");
    assert!(w < 1e-3, "{w}");
    assert!(drift(&r) < 1e-9);
}
