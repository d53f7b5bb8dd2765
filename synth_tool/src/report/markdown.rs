//! `report.md`: the formation, the initial and final regions and figures, the certificate,
//! the sampled-data check, the CCL statistics, the refinement, the final controller, the
//! final and initial formation poles, and the two figures with their captions.
//!
//! Poles, decay rates, region parameters and frequencies are in rad/s; damping ratios
//! `cos theta = -Re z / |z|` are dimensionless. Every number has a fixed precision
//! ([`formation_plot::num`]), so the text is deterministic apart from the timings.

use formation_core::{Formation, PoleAnalysis};
use formation_plot::{num, sci, short};
use nalgebra::DMatrix;

use crate::synth::SynthOutput;

fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

fn matrix_block(s: &mut String, name: &str, m: &DMatrix<f64>) {
    wl!(s, "{name} ({}x{}) =", m.nrows(), m.ncols());
    for i in 0..m.nrows() {
        let row: Vec<String> = (0..m.ncols())
            .map(|j| format!("{:>12}", num(m[(i, j)], 6)))
            .collect();
        wl!(s, "  [{} ]", row.join(""));
    }
}

fn region_cells(g: Option<[f64; 3]>) -> [String; 4] {
    match g {
        Some(g) => [
            num(g[0], 4),
            num(g[1], 4),
            num(g[2], 4),
            num(g[1] + g[2], 4),
        ],
        None => ["–".into(), "–".into(), "–".into(), "–".into()],
    }
}

fn poles_table(s: &mut String, poles: &[formation_core::C64]) {
    wl!(
        s,
        "| # | Re (rad/s) | Im (rad/s) | modulus (rad/s) | damping |"
    );
    wl!(s, "|---:|---:|---:|---:|---:|");
    for (k, z) in poles.iter().filter(|z| z.im >= 0.0).enumerate() {
        let m = z.norm();
        let d = if m > 0.0 { -z.re / m } else { f64::NAN };
        wl!(
            s,
            "| {} | {} | {} | {} | {} |",
            k + 1,
            num(z.re, 4),
            num(z.im, 4),
            num(m, 4),
            num(d, 4)
        );
    }
}

/// The Markdown report.
pub(super) fn render_markdown(
    formation: &Formation,
    out: &SynthOutput,
    initial: &PoleAnalysis,
) -> String {
    let mut s = String::new();
    wl!(s, "# Synthesis report: {}", formation.name);
    wl!(s);
    wl!(
        s,
        "Formation file `{}`, formulation {:?}, wall time {} s. Poles, decay rates, the region \
         parameters and frequencies are in rad/s; damping ratios cos θ = −Re z / |z| are \
         dimensionless.",
        formation.source,
        out.formulation,
        num(out.seconds, 1)
    );
    wl!(s);

    // formation
    let n = formation.graph.len();
    wl!(s, "## Formation");
    wl!(s);
    wl!(s, "| quantity | value |");
    wl!(s, "|---|---|");
    wl!(s, "| agents N | {n} |");
    wl!(s, "| degrees of freedom n | {} |", formation.dof);
    wl!(
        s,
        "| graph fingerprint | `{}` |",
        formation.graph.fingerprint()
    );
    wl!(s, "| sample time (s) | {} |", short(formation.sample_time));
    wl!(s);
    wl!(
        s,
        "Sensing weights α_ij (agent i measures p_i − p_j when α_ij > 0):"
    );
    wl!(s);
    let head: Vec<String> = (1..=n).map(|j| format!("j = {j}")).collect();
    wl!(s, "| α_ij | {} |", head.join(" | "));
    wl!(s, "|---|{}", "---:|".repeat(n));
    for i in 0..n {
        let row: Vec<String> = (0..n)
            .map(|j| short(formation.graph.weight(i, j)))
            .collect();
        wl!(s, "| i = {} | {} |", i + 1, row.join(" | "));
    }
    wl!(s);

    // initial and final figures
    let g0 = formation.region.as_ref().map(|r| [r.r(), r.qc(), r.rho()]);
    let g1 = Some([out.region.r(), out.region.qc(), out.region.rho()]);
    let (c0, c1) = (region_cells(g0), region_cells(g1));
    wl!(s, "## Initial and final controller");
    wl!(s);
    wl!(s, "| quantity | initial | final |");
    wl!(s, "|---|---:|---:|");
    let rows = [
        "region r (rad/s)",
        "region qc (rad/s)",
        "region ρ (rad/s)",
        "decay bound σ = qc + ρ (rad/s)",
    ];
    for (k, label) in rows.iter().enumerate() {
        wl!(s, "| {label} | {} | {} |", c0[k], c1[k]);
    }
    wl!(
        s,
        "| damping floor | – | {} |",
        out.damping_floor.map_or("–".into(), |z| num(z, 4))
    );
    wl!(
        s,
        "| dominant pole real part (rad/s) | {} | {} |",
        num(initial.dominant_pole_real, 4),
        num(out.analysis.dominant_pole_real, 4)
    );
    wl!(
        s,
        "| worst damping | {} | {} |",
        num(initial.worst_damping, 4),
        num(out.analysis.worst_damping, 4)
    );
    wl!(
        s,
        "| largest pole modulus (rad/s) | {} | {} |",
        num(initial.max_modulus, 4),
        num(out.analysis.max_modulus, 4)
    );
    wl!(s);

    // certificate
    let cert = &out.certificate;
    wl!(s, "## Certificate");
    wl!(s);
    wl!(
        s,
        "- region certified: r = {}, qc = {}, ρ = {} (rad/s)",
        num(cert.region[0], 4),
        num(cert.region[1], 4),
        num(cert.region[2], 4)
    );
    wl!(s, "- certificate SDP status: {}", cert.sdp_status);
    wl!(
        s,
        "- smallest normalised eigenvalue of the LMIs at the returned P: {}",
        sci(cert.min_eigenvalue, 3)
    );
    wl!(
        s,
        "- every pole strictly inside the region: {}",
        yes_no(cert.poles_inside)
    );
    wl!(s, "- **certified: {}**", yes_no(cert.certified));
    s.push_str(&crate::certify::markdown_section(cert, out.damping_floor));
    wl!(s);
    if let Some(start) = &out.ccl.start {
        s.push_str(&crate::start::markdown_section(start));
    }

    // sampled-data check
    wl!(s, "## Sampled-data check");
    wl!(s);
    match &out.sampled {
        Some(sc) => {
            wl!(
                s,
                "Zero-order-hold closed loop at dt = {} s, equivalent continuous poles ln(z)/dt:",
                short(sc.dt)
            );
            wl!(s);
            wl!(
                s,
                "- dominant pole real part: {} rad/s",
                num(sc.dominant_pole_real, 4)
            );
            wl!(s, "- worst damping: {}", num(sc.worst_damping, 4));
            let inside: Vec<&str> = sc.in_regions.iter().map(|b| yes_no(*b)).collect();
            wl!(
                s,
                "- inside the final region: {}",
                if inside.is_empty() {
                    "–".into()
                } else {
                    inside.join(", ")
                }
            );
        }
        None => wl!(s, "Not run."),
    }
    wl!(s);

    // CCL
    let st = &out.ccl.stats;
    wl!(s, "## CCL statistics");
    wl!(s);
    wl!(s, "| counter | value |");
    wl!(s, "|---|---:|");
    wl!(s, "| SDPs solved | {} |", st.sdps);
    wl!(s, "| SDP failures | {} |", st.sdp_failures);
    wl!(s, "| AlmostSolved outcomes | {} |", st.sdp_almost);
    wl!(s, "| outer iterations | {} |", st.outer_iterations);
    wl!(s, "| accepted targets | {} |", st.accepted);
    wl!(
        s,
        "| of which reached by extrapolating a CCL step | {} |",
        st.extrapolated
    );
    wl!(s, "| interior-point iterations | {} |", st.ip_iterations);
    wl!(s, "| solver time (s) | {} |", num(st.solver_seconds, 2));
    wl!(s, "| CCL wall time (s) | {} |", num(st.seconds, 2));
    wl!(
        s,
        "| SDP size (variables, cones) | {}, {} |",
        st.sdp_size.0,
        st.sdp_size.1
    );
    wl!(s);
    wl!(
        s,
        "Stop reason: {}. Target reached: {}.",
        out.ccl.stop_reason,
        yes_no(out.ccl.target_reached)
    );
    wl!(s);

    // refinement
    wl!(s, "## Refinement");
    wl!(s);
    match &out.refine {
        Some(r) => {
            wl!(s, "| quantity | value |");
            wl!(s, "|---|---:|");
            wl!(s, "| σ before (rad/s) | {} |", num(r.sigma_before, 4));
            wl!(s, "| σ after (rad/s) | {} |", num(r.sigma_after, 4));
            wl!(s, "| objective evaluations | {} |", r.evaluations);
            wl!(s, "| restarts recorded | {} |", r.history.len());
            wl!(s, "| time (s) | {} |", num(r.seconds, 2));
            wl!(s, "| result accepted | {} |", yes_no(r.accepted.is_some()));
        }
        None => wl!(s, "Not run."),
    }
    wl!(s);

    // controller
    let k = &out.controller;
    wl!(s, "## Final controller");
    wl!(s);
    wl!(s, "ξ' = F ξ + G η, u = K ξ + H η (design model):");
    wl!(s);
    wl!(s, "```text");
    matrix_block(&mut s, "F", &k.f);
    matrix_block(&mut s, "G", &k.g);
    matrix_block(&mut s, "K", &k.k);
    matrix_block(&mut s, "H", &k.h);
    wl!(s, "```");
    wl!(s);
    let cp: Vec<String> = out
        .analysis
        .controller_poles
        .iter()
        .map(|z| {
            if z.im == 0.0 {
                num(z.re, 4)
            } else {
                format!(
                    "{} {} {}i",
                    num(z.re, 4),
                    if z.im < 0.0 { "-" } else { "+" },
                    num(z.im.abs(), 4)
                )
            }
        })
        .collect();
    wl!(
        s,
        "Controller poles eig(F) (rad/s): {}.",
        if cp.is_empty() {
            "–".into()
        } else {
            cp.join(", ")
        }
    );
    wl!(s);

    // the set of plants (graphs x actuator lags) and the commands
    let spec = formation.synthesis.as_ref();
    s.push_str(&crate::robust::markdown_section(
        out.set.as_ref(),
        spec.and_then(|sp| sp.max_feedthrough),
        crate::lmi::feedthrough_norm(&out.controller.h),
        &out.peak_commands,
    ));

    // poles
    wl!(s, "## Final formation poles (Im ≥ 0)");
    wl!(s);
    poles_table(&mut s, &out.analysis.poles);
    wl!(s);
    wl!(s, "## Initial formation poles (Im ≥ 0)");
    wl!(s);
    poles_table(&mut s, &initial.poles);
    wl!(s);

    // figures
    let accepted = out.history.iter().filter(|it| it.accepted).count();
    wl!(s, "## Figures");
    wl!(s);
    wl!(s, "![Formation poles and pole regions](poles.svg)");
    wl!(s);
    wl!(
        s,
        "Formation poles in the complex plane (rad/s): discs D(0, r) and D(qc, ρ) of the final \
         region (intersection shaded), the initial D(qc, ρ) dashed, initial poles light grey, \
         final poles dark, and the path of each pole over the {accepted} accepted iterations; \
         the right panel zooms on the dominant poles (dashed box in the full view)."
    );
    wl!(s);
    wl!(
        s,
        "![Convergence of the dominant pole and of the damping](convergence.svg)"
    );
    wl!(s);
    wl!(
        s,
        "Top: real part of the dominant pole and the region's decay bound σ = qc + ρ (dashed) \
         per accepted iteration. Bottom: worst damping cos θ{}.",
        if out.damping_floor.is_some() {
            " and the damping floor (dashed)"
        } else {
            ""
        }
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::C64;

    #[test]
    fn matrices_are_written_row_by_row_with_6_decimals() {
        let mut s = String::new();
        matrix_block(
            &mut s,
            "K",
            &DMatrix::from_row_slice(2, 2, &[1.0, -0.5, 0.0, -0.0000001]),
        );
        assert_eq!(
            s,
            "K (2x2) =\n  [    1.000000   -0.500000 ]\n  [    0.000000    0.000000 ]\n"
        );
    }

    #[test]
    fn pole_tables_list_the_upper_half_plane() {
        let mut s = String::new();
        poles_table(
            &mut s,
            &[
                C64::new(-1.0, 2.0),
                C64::new(-1.0, -2.0),
                C64::new(-3.0, 0.0),
                C64::new(0.0, 0.0),
            ],
        );
        let rows: Vec<&str> = s.lines().collect();
        assert_eq!(rows.len(), 2 + 3, "{s}");
        assert_eq!(rows[2], "| 1 | -1.0000 | 2.0000 | 2.2361 | 0.4472 |");
        assert_eq!(rows[3], "| 2 | -3.0000 | 0.0000 | 3.0000 | 1.0000 |");
        // a pole at the origin has no damping ratio
        assert_eq!(rows[4], "| 3 | 0.0000 | 0.0000 | 0.0000 | NaN |");
        assert_eq!(region_cells(None), ["–", "–", "–", "–"].map(String::from));
        assert_eq!(region_cells(Some([28.0, -8.0, 7.5]))[3], "-0.5000");
    }
}
