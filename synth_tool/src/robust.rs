//! One controller for a set of plants: sensing graphs and actuator lags (issue 11, parts 2-3).
//!
//! The set is every pair (graph, lag tau) of
//! * graphs: the formation's `weights`, the extra `synthesis.graphs`, and with
//!   `synthesis.robust: single_edge_loss` every graph obtained by removing one sensing edge
//!   (i <- j) of `weights` that still has a directed spanning tree (Assumption 1; edges whose
//!   removal breaks it are skipped and counted);
//! * lags: `synthesis.actuator_lags` (default `[0.0]`), a first-order lag
//!   `a' = (u - a) / tau` between the commanded and the applied acceleration.
//!
//! The formation poles of graph `g` at lag `tau` are the union over the distinct nonzero
//! eigenvalues `lambda_k` of `L_g` of `eig(M_tau(lambda_k))`
//! ([`formation_core::closed_loop::modal_block_lag`]: state (p, v, a, xi), size `3n + q`;
//! `tau = 0` is `M(lambda)` of size `2n + q`, the paper's (26) block-diagonalised). Each block is
//! affine in (F, G, K, H), so the same (37), (39), (40) hold for every block of the set at once:
//! one SDP certifies one controller for all of them. A block depends only on `(lambda, tau)`, so
//! blocks of identical eigenvalues are merged across graphs ([`BlockSpec::graphs`] says whose
//! they are); graphs with identical spectra (on the paper's graph (41), dropping 1<-2 and
//! dropping 3<-1) count once in [`BlockSet::distinct_spectra`].
//!
//! The set is a list of [`BlockSpec`]s `(graphs, lag, lambda, multiplicity)`;
//! [`BlockSet::blocks`] builds the continuous [`AffineBlock`]s, and
//! [`BlockSet::build_blocks`] any other affine block of `(lambda, tau)` (a sampled block at `dt`
//! for the discrete design).
//!
//! A reduced graph has its own steering vector gamma' (Theorem 1), so its steering point
//! `p^s' = sum gamma'_i p_i` differs from the designed one: in formation (`p_i = p^s + shape_i`)
//! by `sum_i (gamma'_i - gamma_i) shape_i` ([`GraphInfo::steering_shift`], metres).

use formation_core::closed_loop::{modal_block_lag, LaplacianMode};
use formation_core::config::{Formation, Formulation, Robust};
use formation_core::linalg::{self, C64};
use formation_core::{Controller, FormationModel, PoleAnalysis, SensingGraph};
use nalgebra::{DMatrix, Vector3};
use serde::Serialize;

use crate::error::{Result, SynthError};
use crate::lmi::{self, AffineBlock, ParamSpace};

/// One graph of the set.
#[derive(Debug, Clone)]
pub struct SetGraph {
    /// `main`, `graphs[k]`, or `without i<-j` (agents from 1).
    pub label: String,
    /// The graph.
    pub graph: SensingGraph,
    /// Its Laplacian data (gamma, modes).
    pub model: FormationModel,
    /// The edge (i, j) (0-based; i measured j) removed from the main graph, for
    /// `single_edge_loss`.
    pub removed_edge: Option<(usize, usize)>,
}

/// One block of the set: the modal block of `lambda` at lag `lag`.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockSpec {
    /// Indices (into [`BlockSet::graphs`]) of the graphs having this eigenvalue.
    pub graphs: Vec<usize>,
    /// Actuator lag tau, s (0: ideal double integrator).
    pub lag: f64,
    /// Laplacian eigenvalue (Im > 0 stands for a conjugate pair; the block is realified).
    pub lambda: C64,
    /// Largest algebraic multiplicity of `lambda` among those graphs.
    pub multiplicity: usize,
}

impl BlockSpec {
    /// Label for reports: `lambda = a+bi (xm), tau = t s, graphs ...`.
    pub fn label(&self, set: &BlockSet) -> String {
        format!(
            "lambda = {:.6}{:+.6}i (x{}), tau = {} s, graphs: {}",
            self.lambda.re,
            self.lambda.im,
            self.multiplicity,
            self.lag,
            self.graphs
                .iter()
                .map(|&g| set.graphs[g].label.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

/// The plants one controller is designed and certified for.
#[derive(Debug, Clone)]
pub struct BlockSet {
    /// Graphs (the first is the formation's own `weights`).
    pub graphs: Vec<SetGraph>,
    /// Actuator lags, s.
    pub lags: Vec<f64>,
    /// The distinct blocks.
    pub specs: Vec<BlockSpec>,
    /// Number of distinct Laplacian spectra among the graphs.
    pub distinct_spectra: usize,
    /// Edges (i, j) of the main graph whose removal breaks the spanning tree (skipped).
    pub skipped_edges: Vec<(usize, usize)>,
}

fn same_modes(a: &[LaplacianMode], b: &[LaplacianMode], tol: f64) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x.multiplicity == y.multiplicity && (x.lambda - y.lambda).norm() <= tol)
}

impl BlockSet {
    /// The set of `graphs` (label, graph, removed edge) x `lags`.
    pub fn new(
        graphs: Vec<(String, SensingGraph, Option<(usize, usize)>)>,
        lags: Vec<f64>,
        skipped_edges: Vec<(usize, usize)>,
    ) -> Result<Self> {
        if graphs.is_empty() || lags.is_empty() {
            return Err(SynthError::Spec(
                "a block set needs at least one graph and one lag".into(),
            ));
        }
        let graphs = graphs
            .into_iter()
            .map(|(label, graph, removed_edge)| {
                Ok(SetGraph {
                    model: FormationModel::new(&graph)?,
                    label,
                    graph,
                    removed_edge,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let scale = graphs
            .iter()
            .map(|g| g.model.laplacian.norm())
            .fold(1.0, f64::max);
        let tol = 1e-8 * scale;
        let mut reps: Vec<usize> = Vec::new();
        for (gi, g) in graphs.iter().enumerate() {
            if !reps
                .iter()
                .any(|&r| same_modes(&graphs[r].model.modes, &g.model.modes, tol))
            {
                reps.push(gi);
            }
        }
        let mut specs: Vec<BlockSpec> = Vec::new();
        for &lag in &lags {
            for (gi, g) in graphs.iter().enumerate() {
                for m in &g.model.modes {
                    match specs
                        .iter_mut()
                        .find(|s| s.lag == lag && (s.lambda - m.lambda).norm() <= tol)
                    {
                        Some(s) => {
                            if !s.graphs.contains(&gi) {
                                s.graphs.push(gi);
                            }
                            s.multiplicity = s.multiplicity.max(m.multiplicity);
                        }
                        None => specs.push(BlockSpec {
                            graphs: vec![gi],
                            lag,
                            lambda: m.lambda,
                            multiplicity: m.multiplicity,
                        }),
                    }
                }
            }
        }
        Ok(BlockSet {
            graphs,
            lags,
            specs,
            distinct_spectra: reps.len(),
            skipped_edges,
        })
    }

    /// The set configured in `formation.synthesis` (`graphs`, `robust`, `actuator_lags`); the
    /// formation's graph at lag 0 alone without a `synthesis:` section.
    pub fn from_formation(formation: &Formation) -> Result<Self> {
        let main = formation.graph.clone();
        let mut graphs = vec![("main".to_string(), main.clone(), None)];
        let mut skipped = Vec::new();
        let mut lags = vec![0.0];
        if let Some(spec) = &formation.synthesis {
            lags = spec.actuator_lags.clone();
            for (k, g) in spec.graphs.iter().enumerate() {
                graphs.push((format!("graphs[{k}]"), g.clone(), None));
            }
            if spec.robust == Robust::SingleEdgeLoss {
                let (with, without) = single_edge_loss(&main);
                graphs.extend(
                    with.into_iter().map(|((i, j), g)| {
                        (format!("without {}<-{}", i + 1, j + 1), g, Some((i, j)))
                    }),
                );
                skipped = without;
            }
        }
        Self::new(graphs, lags, skipped)
    }

    /// Whether the set is the formation's graph at lag 0 alone (today's synthesis).
    pub fn is_plain(&self) -> bool {
        self.graphs.len() == 1 && self.lags == [0.0]
    }

    /// Builds one affine block per spec with `f(spec, controller)` affine in the controller:
    /// the continuous blocks ([`BlockSet::blocks`]) or, for the discrete design, the sampled
    /// block of `(spec.lambda, spec.lag)` at `dt`.
    pub fn build_blocks(
        &self,
        space: &ParamSpace,
        f: &dyn Fn(&BlockSpec, &Controller) -> DMatrix<f64>,
    ) -> Vec<AffineBlock> {
        self.specs
            .iter()
            .map(|s| lmi::affine_block(space, &|c: &Controller| f(s, c), s.label(self)))
            .collect()
    }

    /// The continuous blocks of the set for `formulation`: `modal`, one block
    /// `M_tau(lambda)` per spec; `full`, the reduced realization of each graph (lag 0 only).
    pub fn blocks(&self, space: &ParamSpace, formulation: Formulation) -> Result<Vec<AffineBlock>> {
        match formulation {
            Formulation::Modal => {
                Ok(self.build_blocks(space, &|s, c| modal_block_lag(s.lambda, c, s.lag)))
            }
            Formulation::Full => {
                if self.lags.iter().any(|&t| t != 0.0) {
                    return Err(SynthError::Spec(
                        "formulation `full` has no actuator-lag realization: use `formulation: modal` with `synthesis.actuator_lags`".into(),
                    ));
                }
                Ok(self
                    .graphs
                    .iter()
                    .map(|g| {
                        lmi::affine_block(
                            space,
                            &|c: &Controller| g.model.reduced(c),
                            format!("reduced realization of {}", g.label),
                        )
                    })
                    .collect())
            }
        }
    }

    /// Formation poles of graph `g` at lag `tau` (with multiplicity), sorted.
    pub fn poles(&self, c: &Controller, g: usize, tau: f64) -> Result<Vec<C64>> {
        let mut out = Vec::new();
        for m in &self.graphs[g].model.modes {
            let ev = linalg::eigenvalues(&modal_block_lag(m.lambda, c, tau))?;
            for _ in 0..m.multiplicity {
                out.extend_from_slice(&ev);
            }
        }
        linalg::sort_complex(&mut out);
        Ok(out)
    }
}

/// The graphs of `single_edge_loss`: for each edge (i, j) of `graph` (agent i measures j), the
/// graph without it, when it keeps a directed spanning tree; and the edges that do not.
#[allow(clippy::type_complexity)]
pub fn single_edge_loss(
    graph: &SensingGraph,
) -> (Vec<((usize, usize), SensingGraph)>, Vec<(usize, usize)>) {
    let mut with = Vec::new();
    let mut without = Vec::new();
    for &(i, j) in graph.edges() {
        let mut w = graph.weights().clone();
        w[(i, j)] = 0.0;
        match SensingGraph::new(w, "single_edge_loss") {
            Ok(g) => with.push(((i, j), g)),
            Err(_) => without.push((i, j)),
        }
    }
    (with, without)
}

/// Figures of one (graph, lag) pair.
#[derive(Debug, Clone, Serialize)]
pub struct SetEntry {
    /// Graph label.
    pub graph: String,
    /// Lag tau, s.
    pub lag: f64,
    /// Largest real part of the formation poles.
    pub dominant_pole_real: f64,
    /// Smallest damping ratio.
    pub worst_damping: f64,
    /// Largest modulus.
    pub max_modulus: f64,
    /// Every formation pole in the open left half-plane.
    pub stable: bool,
}

/// One graph's data.
#[derive(Debug, Clone, Serialize)]
pub struct GraphInfo {
    /// Label.
    pub label: String,
    /// Removed edge `[i, j]` (agents from 1), for `single_edge_loss`.
    pub removed_edge: Option<[usize; 2]>,
    /// gamma of this graph.
    pub gamma: Vec<f64>,
    /// `|sum_i (gamma'_i - gamma_i) shape_i|`, m: how far this graph's steering point is from
    /// the main graph's when in formation.
    pub steering_shift: f64,
    /// Distinct nonzero Laplacian eigenvalues `[re, im]` (Im >= 0) and multiplicities.
    pub modes: Vec<([f64; 2], usize)>,
}

/// The analysis of a controller over a set (`analyze` with a set configured).
#[derive(Debug, Clone, Serialize)]
pub struct SetReport {
    /// Graphs.
    pub graphs: Vec<GraphInfo>,
    /// Lags, s.
    pub lags: Vec<f64>,
    /// One entry per (graph, lag).
    pub entries: Vec<SetEntry>,
    /// Number of distinct blocks (merged across graphs).
    pub blocks: usize,
    /// Number of distinct Laplacian spectra.
    pub distinct_spectra: usize,
    /// Edges of the main graph whose removal breaks the spanning tree, `[i, j]` from 1.
    pub skipped_edges: Vec<[usize; 2]>,
    /// Worst dominant real part over the set and the (graph, lag) where it is.
    pub worst_dominant: (f64, String, f64),
    /// Worst damping over the set and where.
    pub worst_damping: (f64, String, f64),
    /// Largest modulus over the set.
    pub max_modulus: f64,
    /// Largest steering-point shift over the graphs, m.
    pub max_steering_shift: f64,
}

/// Analyses `c` over every (graph, lag) of `set`; `shape` are the formation's offsets.
pub fn analyze_set(set: &BlockSet, c: &Controller, shape: &[Vector3<f64>]) -> Result<SetReport> {
    let gamma0 = &set.graphs[0].model.gamma;
    let graphs: Vec<GraphInfo> = set
        .graphs
        .iter()
        .map(|g| {
            let d: Vector3<f64> = shape
                .iter()
                .zip(g.model.gamma.iter().zip(gamma0.iter()))
                .map(|(s, (a, b))| s * (a - b))
                .sum();
            GraphInfo {
                label: g.label.clone(),
                removed_edge: g.removed_edge.map(|(i, j)| [i + 1, j + 1]),
                gamma: g.model.gamma.iter().copied().collect(),
                steering_shift: d.norm(),
                modes: g
                    .model
                    .modes
                    .iter()
                    .map(|m| ([m.lambda.re, m.lambda.im], m.multiplicity))
                    .collect(),
            }
        })
        .collect();
    let mut entries = Vec::new();
    for gi in 0..set.graphs.len() {
        for &tau in &set.lags {
            let pa = PoleAnalysis::new(set.poles(c, gi, tau)?, c)?;
            entries.push(SetEntry {
                graph: set.graphs[gi].label.clone(),
                lag: tau,
                dominant_pole_real: pa.dominant_pole_real,
                worst_damping: pa.worst_damping,
                max_modulus: pa.max_modulus,
                stable: pa.dominant_pole_real < 0.0,
            });
        }
    }
    let worst_by = |key: &dyn Fn(&SetEntry) -> f64| {
        let e = entries
            .iter()
            .max_by(|a, b| key(a).total_cmp(&key(b)))
            .expect("a set has an entry");
        (e.graph.clone(), e.lag)
    };
    let (gd, ld) = worst_by(&|e| e.dominant_pole_real);
    let (gz, lz) = worst_by(&|e| -e.worst_damping);
    let dom = entries
        .iter()
        .map(|e| e.dominant_pole_real)
        .fold(f64::NEG_INFINITY, f64::max);
    let zeta = entries
        .iter()
        .map(|e| e.worst_damping)
        .fold(f64::INFINITY, f64::min);
    Ok(SetReport {
        lags: set.lags.clone(),
        blocks: set.specs.len(),
        distinct_spectra: set.distinct_spectra,
        skipped_edges: set
            .skipped_edges
            .iter()
            .map(|&(i, j)| [i + 1, j + 1])
            .collect(),
        worst_dominant: (dom, gd, ld),
        worst_damping: (zeta, gz, lz),
        max_modulus: entries.iter().map(|e| e.max_modulus).fold(0.0, f64::max),
        max_steering_shift: graphs.iter().map(|g| g.steering_shift).fold(0.0, f64::max),
        entries,
        graphs,
    })
}

/// The set report as text (appended to `analyze`'s output).
pub fn render_text(r: &SetReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "set: {} graphs ({} distinct Laplacian spectra{}), lags {:?} s, {} distinct blocks",
        r.graphs.len(),
        r.distinct_spectra,
        if r.skipped_edges.is_empty() {
            String::new()
        } else {
            format!(
                "; {} edges skipped, their loss breaks the spanning tree: {}",
                r.skipped_edges.len(),
                r.skipped_edges
                    .iter()
                    .map(|e| format!("{}<-{}", e[0], e[1]))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        },
        r.lags,
        r.blocks
    );
    for g in &r.graphs {
        let _ = writeln!(
            s,
            "  graph {:<14} gamma {:?}, steering point moves {:.4} m",
            g.label,
            g.gamma
                .iter()
                .map(|x| (x * 1e4).round() / 1e4)
                .collect::<Vec<_>>(),
            g.steering_shift
        );
    }
    let _ = writeln!(
        s,
        "  {:<16} {:>7} {:>10} {:>9} {:>9}  stable",
        "graph", "tau s", "dominant", "damping", "|z|max"
    );
    for e in &r.entries {
        let _ = writeln!(
            s,
            "  {:<16} {:>7} {:>10.4} {:>9.4} {:>9.3}  {}",
            e.graph,
            e.lag,
            e.dominant_pole_real,
            e.worst_damping,
            e.max_modulus,
            if e.stable { "yes" } else { "NO" }
        );
    }
    let _ = writeln!(
        s,
        "worst over the set: dominant {:.4} ({} at tau {} s), damping {:.4} ({} at tau {} s), largest modulus {:.3}",
        r.worst_dominant.0,
        r.worst_dominant.1,
        r.worst_dominant.2,
        r.worst_damping.0,
        r.worst_damping.1,
        r.worst_damping.2,
        r.max_modulus
    );
    s
}

/// Peak command of one scenario in the in-process simulation.
#[derive(Debug, Clone, Serialize)]
pub struct PeakCommand {
    /// Scenario name.
    pub scenario: String,
    /// `max_k max_i |u_i(t_k)|` (Euclidean norm over the axes), m/s^2.
    pub peak_u: f64,
    /// Agent (from 1) and time (s) of the peak.
    pub at: (usize, f64),
}

/// Peak |u| of every scenario of `formation` with `c` ([`formation_core::sim`], the formation's
/// sample time, ideal plant).
pub fn peak_commands(formation: &Formation, c: &Controller) -> Result<Vec<PeakCommand>> {
    let mut out = Vec::new();
    for (name, sc) in &formation.scenarios {
        let res = formation_core::sim::simulate(formation, c, sc, formation.sample_time)?;
        let mut best = PeakCommand {
            scenario: name.clone(),
            peak_u: 0.0,
            at: (1, 0.0),
        };
        for rec in &res.records {
            for (i, u) in rec.u.iter().enumerate() {
                if u.norm() > best.peak_u {
                    best.peak_u = u.norm();
                    best.at = (i + 1, rec.t);
                }
            }
        }
        out.push(best);
    }
    Ok(out)
}

/// Markdown for the synthesis report: the set figures of the final controller, the
/// feedthrough bound and the peak commands per scenario.
pub fn markdown_section(
    set: Option<&SetReport>,
    max_feedthrough: Option<f64>,
    h: f64,
    peaks: &[PeakCommand],
) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    if let Some(r) = set {
        let _ = writeln!(s, "## Set of plants\n");
        let _ = writeln!(
            s,
            "{} graphs ({} distinct Laplacian spectra), lags {:?} s: {} blocks, all in the SDPs and the certificate.{}\n",
            r.graphs.len(),
            r.distinct_spectra,
            r.lags,
            r.blocks,
            if r.skipped_edges.is_empty() {
                String::new()
            } else {
                format!(
                    " Skipped (their loss breaks the spanning tree): {}.",
                    r.skipped_edges
                        .iter()
                        .map(|e| format!("{}<-{}", e[0], e[1]))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        );
        let _ = writeln!(
            s,
            "| graph | tau (s) | dominant | worst damping (measured) | max modulus | steering point moves (m) |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for e in &r.entries {
            let shift = r
                .graphs
                .iter()
                .find(|g| g.label == e.graph)
                .map_or(0.0, |g| g.steering_shift);
            let _ = writeln!(
                s,
                "| {} | {} | {:.4} | {:.4} | {:.3} | {:.4} |",
                e.graph, e.lag, e.dominant_pole_real, e.worst_damping, e.max_modulus, shift
            );
        }
        let _ = writeln!(
            s,
            "\nWorst over the set: dominant {:.4} ({}, tau {} s), damping {:.4} ({}, tau {} s).\n",
            r.worst_dominant.0,
            r.worst_dominant.1,
            r.worst_dominant.2,
            r.worst_damping.0,
            r.worst_damping.1,
            r.worst_damping.2
        );
    }
    let _ = writeln!(s, "## Commands\n");
    let _ = writeln!(
        s,
        "Feedthrough |H| = {h:.4}{}. Peak |u| of every scenario in the in-process simulation (ideal plant, sample time of the formation file):\n",
        match max_feedthrough {
            Some(b) => format!(" (bound `max_feedthrough` = {b})"),
            None => " (no bound)".into(),
        }
    );
    let _ = writeln!(s, "| scenario | peak \\|u\\| (m/s^2) | agent | t (s) |");
    let _ = writeln!(s, "|---|---|---|---|");
    for p in peaks {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {:.2} |",
            p.scenario, p.peak_u, p.at.0, p.at.1
        );
    }
    s
}

/// `synthesis.max_feedthrough`: the initial controller must satisfy `|H| <= h`. When it does
/// not, its H is scaled down to `h` (times 1 - 1e-9); that controller is the start when every
/// pole of the set still lies in the initial region (the returned note says so), otherwise
/// the synthesis stops with an error naming both figures.
pub fn fit_feedthrough(
    initial: &Controller,
    max_feedthrough: Option<f64>,
    blocks: &[AffineBlock],
    space: &ParamSpace,
    region0: &formation_core::Region,
    strict_start: bool,
) -> Result<(Controller, Option<String>)> {
    let Some(h) = max_feedthrough else {
        return Ok((initial.clone(), None));
    };
    let h0 = lmi::feedthrough_norm(&initial.h);
    if h0 <= h {
        return Ok((initial.clone(), None));
    }
    let mut c = initial.clone();
    c.h *= h / h0 * (1.0 - 1e-9);
    let poles = crate::ccl::block_poles(blocks, &space.theta(&c))?;
    if poles.iter().all(|z| region0.contains(*z)) {
        Ok((
            c,
            Some(format!(
                "the initial controller's |H| = {h0:.4} exceeds synthesis.max_feedthrough = {h}: H scaled down to |H| = {h}, every pole of the set still in the initial region"
            )),
        ))
    } else if !strict_start {
        // any start (crate::start): the synthesis begins from the smallest region holding them
        Ok((
            c,
            Some(format!(
                "the initial controller's |H| = {h0:.4} exceeds synthesis.max_feedthrough = {h}: H scaled down to |H| = {h}; its poles leave the initial region, so the synthesis starts from the smallest region of the shaping family holding them"
            )),
        ))
    } else {
        Err(SynthError::Spec(format!(
            "the initial controller's |H| = {h0:.4} exceeds synthesis.max_feedthrough = {h}, and with H scaled down to |H| = {h} its poles leave the initial region: give an initial controller with |H| <= {h}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Formation {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/paper_case.yaml"
        ))
        .unwrap();
        Formation::from_yaml_str(&text, "paper_case.yaml").unwrap()
    }

    #[test]
    fn single_edge_loss_of_the_paper_graph_has_five_graphs_and_four_new_spectra() {
        let f = paper();
        let (with, without) = single_edge_loss(&f.graph);
        // edges 1<-2, 2<-3, 2<-4, 3<-1, 4<-2: each loss keeps a spanning tree
        assert_eq!(with.len(), 5);
        assert!(without.is_empty());
        let mut graphs = vec![("main".to_string(), f.graph.clone(), None)];
        graphs.extend(
            with.into_iter()
                .map(|(e, g)| (format!("{e:?}"), g, Some(e))),
        );
        let set = BlockSet::new(graphs, vec![0.0], vec![]).unwrap();
        // dropping 1<-2 and dropping 3<-1 give the same spectrum: 6 graphs, 5 spectra
        let i12 = set
            .graphs
            .iter()
            .position(|g| g.removed_edge == Some((0, 1)))
            .unwrap();
        let i31 = set
            .graphs
            .iter()
            .position(|g| g.removed_edge == Some((2, 0)))
            .unwrap();
        let tol = 1e-9;
        assert!(same_modes(
            &set.graphs[i12].model.modes,
            &set.graphs[i31].model.modes,
            tol
        ));
        assert_eq!(set.distinct_spectra, 5);
        // merged blocks: no two specs share (lambda, lag)
        for (a, s) in set.specs.iter().enumerate() {
            for t in &set.specs[a + 1..] {
                assert!(s.lag != t.lag || (s.lambda - t.lambda).norm() > tol);
            }
        }
    }

    #[test]
    fn block_set_poles_are_the_poles_computed_per_graph_and_lag() {
        let f = paper();
        let c = f.initial_controller.clone().unwrap();
        let (with, _) = single_edge_loss(&f.graph);
        let mut graphs = vec![("main".to_string(), f.graph.clone(), None)];
        graphs.extend(
            with.into_iter()
                .map(|(e, g)| (format!("{e:?}"), g, Some(e))),
        );
        let lags = vec![0.0, 0.05, 0.1];
        let set = BlockSet::new(graphs.clone(), lags.clone(), vec![]).unwrap();
        let space = ParamSpace::new(1, 3, true);
        let blocks = set.blocks(&space, Formulation::Modal).unwrap();
        let th = space.theta(&c);
        let mut from_blocks = Vec::new();
        for b in &blocks {
            from_blocks.extend(linalg::eigenvalues(&b.eval(&th)).unwrap());
        }
        // independently: each graph's full closed loop (26) with the lag, state (p, v, a, xi)
        // per agent, minus the steering modes (0, 0 and the lag's -1/tau) and eig(F)
        for (_, g, _) in &graphs {
            let l = g.laplacian();
            let n = l.nrows();
            for &tau in &lags {
                let z = closed_loop_lag_full(&l, &c, tau);
                let ev = linalg::eigenvalues(&z).unwrap();
                let fp = c.poles().unwrap();
                // every pole of this (graph, lag) not from the steering/controller modes is a
                // pole of some block of the set at this lag
                let mut extra: Vec<C64> = vec![C64::new(0.0, 0.0); 2];
                if tau > 0.0 {
                    extra.push(C64::new(-1.0 / tau, 0.0));
                }
                extra.extend(fp);
                let mut rest = ev.clone();
                for x in &extra {
                    let k = rest
                        .iter()
                        .enumerate()
                        .min_by(|a, b| (a.1 - x).norm().total_cmp(&(b.1 - x).norm()))
                        .unwrap()
                        .0;
                    rest.remove(k);
                }
                let dim = if tau > 0.0 { 6 } else { 5 };
                assert_eq!(rest.len(), dim * (n - 1));
                for z in &rest {
                    let d = from_blocks
                        .iter()
                        .map(|y| (y - z).norm())
                        .fold(f64::INFINITY, f64::min);
                    assert!(d < 1e-4 * (1.0 + z.norm()), "pole {z} at tau {tau}: {d}");
                }
                // and the per-graph poles of the set are exactly those
                let gi = set.graphs.iter().position(|sg| sg.graph == *g).unwrap();
                let mine = set.poles(&c, gi, tau).unwrap();
                assert_eq!(mine.len(), rest.len());
            }
        }
    }

    /// The whole loop of N agents with the lag, state (p, v, a, xi) stacked by agent: written
    /// out directly, not from the modal blocks.
    fn closed_loop_lag_full(l: &DMatrix<f64>, c: &Controller, tau: f64) -> DMatrix<f64> {
        let n = l.nrows();
        let q = c.order();
        let per = if tau > 0.0 { 3 + q } else { 2 + q };
        let mut a = DMatrix::zeros(per * n, per * n);
        for i in 0..n {
            let o = per * i;
            a[(o, o + 1)] = 1.0;
            let xi = if tau > 0.0 { o + 3 } else { o + 2 };
            // u_i = K xi_i + H sum_j l_ij p_j ; xi_i' = F xi_i + G sum_j l_ij p_j
            let urow = if tau > 0.0 { o + 2 } else { o + 1 };
            let s = if tau > 0.0 { 1.0 / tau } else { 1.0 };
            if tau > 0.0 {
                a[(o + 1, o + 2)] = 1.0;
                a[(o + 2, o + 2)] = -1.0 / tau;
            }
            for k in 0..q {
                a[(urow, xi + k)] += s * c.k[(0, k)];
                for m in 0..q {
                    a[(xi + k, xi + m)] = c.f[(k, m)];
                }
            }
            for j in 0..n {
                let lij = l[(i, j)];
                if lij == 0.0 {
                    continue;
                }
                a[(urow, per * j)] += s * c.h[(0, 0)] * lij;
                for k in 0..q {
                    a[(xi + k, per * j)] += c.g[(k, 0)] * lij;
                }
            }
        }
        a
    }
}
