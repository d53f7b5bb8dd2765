//! Weighted sensing graph, Laplacian (14), Assumption 1 and the steering vector gamma
//! (Theorem 1), and the design of weights for a desired gamma.
//!
//! Convention (the paper's): `alpha[i][j] > 0` iff agent `i` measures `delta_ij = p_i - p_j`.
//! Information flows from `j` to `i`. The Laplacian is `L = D - A` with `D = diag(row sums)`;
//! diagonal weights cancel in `L` and are ignored. Agents are indexed from 0 in code and named
//! from 1 (as in the paper) in every message.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};

use crate::error::{CoreError, Result};
use crate::linalg;

/// A validated weighted sensing graph: square, finite, nonnegative, zero diagonal, with a
/// directed spanning tree (Assumption 1). It cannot be constructed otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct SensingGraph {
    weights: DMatrix<f64>,
    /// [`SensingGraph::edges`], computed once: the plant's formation error of every step
    /// iterates them, and scanning the N x N weights each time was 5 % of plant_sim's step
    /// thread at N = 100 (perf).
    edges: Vec<(usize, usize)>,
}

impl SensingGraph {
    /// Validates a weights matrix. `source` names the input in error messages (a file name).
    pub fn new(weights: DMatrix<f64>, source: &str) -> Result<Self> {
        let n = weights.nrows();
        if n < 2 {
            return Err(CoreError::config(
                source,
                "weights",
                "need at least 2 agents",
            ));
        }
        if weights.ncols() != n {
            return Err(CoreError::config(
                source,
                "weights",
                format!("must be square, got {}x{}", n, weights.ncols()),
            ));
        }
        for i in 0..n {
            for j in 0..n {
                let w = weights[(i, j)];
                if !w.is_finite() {
                    return Err(CoreError::config(
                        source,
                        format!("weights[{i}][{j}]"),
                        format!(
                            "weight of agent {} measuring agent {} is not finite ({w})",
                            i + 1,
                            j + 1
                        ),
                    ));
                }
                if w < 0.0 {
                    return Err(CoreError::config(
                        source,
                        format!("weights[{i}][{j}]"),
                        format!(
                            "weight of agent {} measuring agent {} is negative ({w}); weights must be >= 0",
                            i + 1,
                            j + 1
                        ),
                    ));
                }
            }
        }
        let mut w = weights;
        for i in 0..n {
            w[(i, i)] = 0.0;
        }
        // the Laplacian's diagonal: finite weights can still overflow when summed
        for i in 0..n {
            let degree: f64 = w.row(i).iter().sum();
            if !degree.is_finite() {
                return Err(CoreError::config(
                    source,
                    format!("weights[{i}]"),
                    format!(
                        "the weights of agent {} sum to {degree} (they overflow): the Laplacian needs finite row sums",
                        i + 1
                    ),
                ));
            }
        }
        check_spanning_tree(&w)?;
        let edges = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .filter(|&(i, j)| i != j && w[(i, j)] > 0.0)
            .collect();
        Ok(SensingGraph { weights: w, edges })
    }

    /// Number of agents N.
    pub fn len(&self) -> usize {
        self.weights.nrows()
    }

    /// Always false (a graph has at least two agents); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The weights matrix (diagonal zeroed).
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.weights
    }

    /// Weight `alpha_ij` (0-based indices).
    pub fn weight(&self, i: usize, j: usize) -> f64 {
        self.weights[(i, j)]
    }

    /// Neighbours measured by agent `i` (0-based), sorted, with their weights.
    pub fn neighbours(&self, i: usize) -> Vec<(usize, f64)> {
        (0..self.len())
            .filter(|&j| j != i && self.weights[(i, j)] > 0.0)
            .map(|j| (j, self.weights[(i, j)]))
            .collect()
    }

    /// All measurement edges `(i, j)` (agent i measures p_i - p_j), sorted.
    pub fn edges(&self) -> &[(usize, usize)] {
        &self.edges
    }

    /// Laplacian (14): `L = D - A`.
    pub fn laplacian(&self) -> DMatrix<f64> {
        laplacian(&self.weights)
    }

    /// The row vector gamma of Theorem 1: `gamma L = 0`, `gamma 1 = 1`, as a column vector.
    pub fn gamma(&self) -> Result<DVector<f64>> {
        left_null_vector(&self.laplacian())
    }

    /// A 64-bit fingerprint (FNV-1a over the shape and the IEEE bits of every weight) written
    /// as 16 hex digits. Gains carry the fingerprint of the graph they were designed for.
    pub fn fingerprint(&self) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for b in bytes {
                h ^= u64::from(*b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(&(self.len() as u64).to_le_bytes());
        for i in 0..self.len() {
            for j in 0..self.len() {
                // +0.0 and -0.0 are the same weight
                let w = self.weights[(i, j)] + 0.0;
                eat(&w.to_bits().to_le_bytes());
            }
        }
        format!("{h:016x}")
    }
}

/// Laplacian `D - A` of a weights matrix (diagonal ignored).
pub fn laplacian(w: &DMatrix<f64>) -> DMatrix<f64> {
    let n = w.nrows();
    let mut l = DMatrix::zeros(n, n);
    for i in 0..n {
        let mut d = 0.0;
        for j in 0..n {
            if i != j {
                l[(i, j)] = -w[(i, j)];
                d += w[(i, j)];
            }
        }
        l[(i, i)] = d;
    }
    l
}

/// Agents reachable from `root` along information flow (j -> i when i measures j).
fn reachable_from(w: &DMatrix<f64>, root: usize) -> Vec<bool> {
    let n = w.nrows();
    let mut seen = vec![false; n];
    let mut q = VecDeque::from([root]);
    seen[root] = true;
    while let Some(j) = q.pop_front() {
        for i in 0..n {
            if !seen[i] && i != j && w[(i, j)] > 0.0 {
                seen[i] = true;
                q.push_back(i);
            }
        }
    }
    seen
}

/// Assumption 1: some agent reaches every other along information flow.
pub fn check_spanning_tree(w: &DMatrix<f64>) -> Result<()> {
    let n = w.nrows();
    let mut best = (0usize, 0usize, Vec::new());
    for root in 0..n {
        let seen = reachable_from(w, root);
        let count = seen.iter().filter(|&&s| s).count();
        if count == n {
            return Ok(());
        }
        if count > best.1 {
            best = (root, count, seen);
        }
    }
    let unreachable = best
        .2
        .iter()
        .enumerate()
        .filter(|(_, &s)| !s)
        .map(|(i, _)| i + 1)
        .collect();
    Err(CoreError::NoSpanningTree {
        root: best.0 + 1,
        unreachable,
    })
}

/// Left null vector of a Laplacian normalised to sum 1, from `[L^T; 1^T] g = [0; 1]` in the
/// least-squares sense. Fails if the null space is not one-dimensional.
pub fn left_null_vector(l: &DMatrix<f64>) -> Result<DVector<f64>> {
    let n = l.nrows();
    let mut a = DMatrix::zeros(n + 1, n);
    a.view_mut((0, 0), (n, n)).copy_from(&l.transpose());
    a.row_mut(n).fill(1.0);
    let mut b = DVector::zeros(n + 1);
    b[n] = 1.0;
    let svd = linalg::svd(&a, "gamma")?;
    let smin = svd
        .singular_values
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let smax = svd.singular_values.iter().copied().fold(0.0, f64::max);
    if smin <= 1e-12 * smax {
        return Err(CoreError::numerical(
            "gamma",
            "the Laplacian's zero eigenvalue is not simple (Assumption 1 fails)",
        ));
    }
    let mut g = svd
        .solve(&b, 1e-14)
        .map_err(|e| CoreError::numerical("gamma", e))?;
    // The least-squares solve meets `gamma 1 = 1` only to the conditioning of the system
    // (1e-12 was seen on a 3-agent graph); gamma is defined up to scale, so normalise exactly.
    let sum = g.sum();
    if !(sum.is_finite() && sum.abs() > f64::EPSILON) {
        return Err(CoreError::numerical(
            "gamma",
            format!("left null vector sums to {sum:e}"),
        ));
    }
    g /= sum;
    let res = (l.transpose() * &g).norm();
    if res > 1e-9 * (1.0 + l.norm()) {
        return Err(CoreError::numerical(
            "gamma",
            format!("residual |gamma L| = {res:e}"),
        ));
    }
    Ok(g)
}

/// Weight design: given which measurements exist (`pattern[i][j]`, agent i measures j), a
/// desired steering vector `gamma` (all entries > 0, summing to 1) and nominal weights, returns
/// nonnegative weights on the pattern with `gamma L = 0`, as close as possible (least squares)
/// to the nominal ones. The condition is linear in the weights: with `w_ij = gamma_i alpha_ij`
/// it says that `w` is a circulation (inflow = outflow at every agent), so a positive solution
/// exists exactly when the pattern is strongly connected. When the nearest solution has a
/// negative weight it is blended with a strictly positive circulation (one unit of flow around
/// a shortest cycle through every edge) until every weight is positive.
pub fn design_weights(
    pattern: &DMatrix<bool>,
    gamma: &DVector<f64>,
    nominal: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    let n = pattern.nrows();
    let what = "weight design";
    if pattern.ncols() != n || gamma.len() != n || nominal.shape() != (n, n) {
        return Err(CoreError::dimension(
            what,
            format!("{n}x{n} pattern, gamma of {n}"),
            "other",
        ));
    }
    if gamma.iter().any(|g| !(g.is_finite() && *g > 0.0)) {
        return Err(CoreError::Infeasible {
            what: what.into(),
            msg: "every entry of the desired gamma must be finite and > 0".into(),
        });
    }
    let gsum: f64 = gamma.iter().sum();
    if (gsum - 1.0).abs() > 1e-9 {
        return Err(CoreError::Infeasible {
            what: what.into(),
            msg: format!("desired gamma must sum to 1, sums to {gsum}"),
        });
    }
    let edges: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter(|&(i, j)| i != j && pattern[(i, j)])
        .collect();
    // Strong connectivity (needed for a positive gamma).
    let adj = DMatrix::from_fn(
        n,
        n,
        |i, j| if pattern[(i, j)] && i != j { 1.0 } else { 0.0 },
    );
    for root in 0..n {
        let seen = reachable_from(&adj, root);
        if let Some(miss) = seen.iter().position(|s| !s) {
            return Err(CoreError::Infeasible {
                what: what.into(),
                msg: format!(
                    "a gamma with all entries > 0 needs a strongly connected graph; agent {} \
                     does not reach agent {}",
                    root + 1,
                    miss + 1
                ),
            });
        }
    }
    // Constraint matrix C alpha = 0 (rows: agents, columns: edges).
    let m = edges.len();
    let mut c = DMatrix::zeros(n, m);
    for (e, &(i, k)) in edges.iter().enumerate() {
        c[(i, e)] += gamma[i];
        c[(k, e)] -= gamma[i];
    }
    let x0 = DVector::from_iterator(m, edges.iter().map(|&(i, j)| nominal[(i, j)]));
    let cct_pinv = linalg::pinv(&(&c * c.transpose()))?;
    let x = &x0 - c.transpose() * (cct_pinv * (&c * &x0));
    // Strictly positive circulation covering every edge.
    let mut flow = DVector::<f64>::zeros(m);
    for &(i, k) in &edges {
        // information edge i measures k; as a flow edge i -> k. Close the cycle k -> ... -> i.
        let path = shortest_path(&edges, n, k, i)
            .ok_or_else(|| CoreError::numerical(what, "cycle search failed"))?;
        let mut cyc = vec![(i, k)];
        cyc.extend(path.windows(2).map(|w| (w[0], w[1])));
        for (a, b) in cyc {
            let e = edges
                .iter()
                .position(|&x| x == (a, b))
                .expect("edge on path exists");
            flow[e] += 1.0;
        }
    }
    let cover: DVector<f64> = DVector::from_iterator(
        m,
        edges
            .iter()
            .enumerate()
            .map(|(e, &(i, _))| flow[e] / gamma[i]),
    );
    let scale = x0.iter().map(|v| v.abs()).sum::<f64>().max(1e-300) / cover.sum();
    let cover: DVector<f64> = cover * scale;
    let floor = 1e-3 * cover.min();
    let mut t = 0.0f64;
    for e in 0..m {
        if x[e] < floor {
            // (1-t) x + t cover >= floor
            t = t.max((floor - x[e]) / (cover[e] - x[e]));
        }
    }
    let sol = &x * (1.0 - t) + &cover * t;
    let mut out = DMatrix::zeros(n, n);
    for (e, &(i, j)) in edges.iter().enumerate() {
        out[(i, j)] = sol[e];
    }
    Ok(out)
}

fn shortest_path(edges: &[(usize, usize)], n: usize, from: usize, to: usize) -> Option<Vec<usize>> {
    let mut prev = vec![usize::MAX; n];
    let mut q = VecDeque::from([from]);
    prev[from] = from;
    while let Some(a) = q.pop_front() {
        if a == to {
            let mut path = vec![to];
            let mut cur = to;
            while cur != from {
                cur = prev[cur];
                path.push(cur);
            }
            path.reverse();
            return Some(path);
        }
        for &(x, y) in edges {
            if x == a && prev[y] == usize::MAX {
                prev[y] = a;
                q.push_back(y);
            }
        }
    }
    None
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    pub(crate) fn paper_weights() -> DMatrix<f64> {
        DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0,
            ],
        )
    }

    #[test]
    fn paper_gamma_is_uniform() {
        let g = SensingGraph::new(paper_weights(), "test").unwrap();
        let gamma = g.gamma().unwrap();
        for k in 0..4 {
            assert!((gamma[k] - 0.25).abs() < 1e-12);
        }
    }

    #[test]
    fn no_spanning_tree_names_the_unreachable_agents() {
        // agents 1,2 measure each other; 3 and 4 measure each other: two islands
        let w = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0,
            ],
        );
        let e = SensingGraph::new(w, "f.yaml").unwrap_err();
        assert_eq!(
            e,
            CoreError::NoSpanningTree {
                root: 1,
                unreachable: vec![3, 4]
            }
        );
        assert!(e.to_string().contains("[3, 4]"));
    }

    #[test]
    fn negative_and_nan_weights_are_rejected_with_position() {
        let mut w = paper_weights();
        w[(1, 2)] = -0.5;
        let e = SensingGraph::new(w, "cfg.yaml").unwrap_err().to_string();
        assert!(
            e.contains("cfg.yaml") && e.contains("weights[1][2]") && e.contains("negative"),
            "{e}"
        );
        let mut w = paper_weights();
        w[(3, 1)] = f64::NAN;
        let e = SensingGraph::new(w, "cfg.yaml").unwrap_err().to_string();
        assert!(
            e.contains("weights[3][1]") && e.contains("not finite"),
            "{e}"
        );
    }

    #[test]
    fn weight_design_recovers_the_papers_weights() {
        let w = paper_weights();
        let pattern = w.map(|x| x > 0.0);
        let gamma = DVector::from_element(4, 0.25);
        // The paper's weights are a solution: designing with them as nominal returns them.
        let d = design_weights(&pattern, &gamma, &w).unwrap();
        assert!((&d - &w).norm() < 1e-12, "{d}");
        // From uniform nominal weights the design is another solution with the same gamma.
        let ones = pattern.map(|b| if b { 1.0 } else { 0.0 });
        let d = design_weights(&pattern, &gamma, &ones).unwrap();
        let g = SensingGraph::new(d, "design").unwrap().gamma().unwrap();
        assert!((g - gamma).norm() < 1e-12);
    }

    #[test]
    fn weight_design_for_nonuniform_gamma() {
        let w = paper_weights();
        let pattern = w.map(|x| x > 0.0);
        let gamma = DVector::from_vec(vec![0.4, 0.3, 0.2, 0.1]);
        let d = design_weights(&pattern, &gamma, &w).unwrap();
        assert!(d.iter().all(|&x| x >= 0.0));
        for (i, j) in [(0, 1), (1, 2), (1, 3), (2, 0), (3, 1)] {
            assert!(d[(i, j)] > 0.0);
        }
        let g = SensingGraph::new(d, "design").unwrap().gamma().unwrap();
        assert!((g - gamma).norm() < 1e-10);
    }

    #[test]
    fn weight_design_refuses_a_graph_that_is_not_strongly_connected() {
        // chain 1 <- 2 <- 3 (leader-follower): gamma concentrates on the root
        let pattern = DMatrix::from_row_slice(
            3,
            3,
            &[false, false, false, true, false, false, false, true, false],
        );
        let gamma = DVector::from_element(3, 1.0 / 3.0);
        let e = design_weights(&pattern, &gamma, &DMatrix::from_element(3, 3, 1.0)).unwrap_err();
        assert!(e.to_string().contains("strongly connected"), "{e}");
    }

    /// Random weights on a ring (guarantees a spanning tree) plus random chords.
    pub(crate) fn arb_graph() -> impl Strategy<Value = DMatrix<f64>> {
        (3usize..9).prop_flat_map(|n| {
            (
                proptest::collection::vec(0.1f64..2.0, n),
                proptest::collection::vec(prop_oneof![Just(0.0), 0.1f64..2.0], n * n),
            )
                .prop_map(move |(ring, chords)| {
                    DMatrix::from_fn(n, n, |i, j| {
                        if i == j {
                            0.0
                        } else if j == (i + 1) % n {
                            ring[i]
                        } else {
                            chords[i * n + j] * 0.5
                        }
                    })
                })
        })
    }

    proptest! {
        #[test]
        fn laplacian_annihilates_ones_and_gamma(w in arb_graph()) {
            let g = SensingGraph::new(w, "prop").unwrap();
            let l = g.laplacian();
            let ones = DVector::from_element(g.len(), 1.0);
            prop_assert!((&l * &ones).norm() < 1e-12);
            let gamma = g.gamma().unwrap();
            prop_assert!((l.transpose() * &gamma).norm() < 1e-9);
            prop_assert!((gamma.sum() - 1.0).abs() < 1e-12);
        }
    }
}
