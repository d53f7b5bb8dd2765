//! The LMIs of section 6 as Clarabel SDPs.
//!
//! Decision variables: the free entries `theta` of (F, G, K, H) (structure (38) fixed when
//! integral action is on) and, for every block `b` (a modal block `M(lambda_k)` or the whole
//! reduced realization) and every disc `l` (`D(0, r)`, `D(qc, rho)`), symmetric `P_bl`, `Q_bl`.
//!
//! * (37), scaled: `[[s P, -(A - c I)^T], [-(A - c I), s Q]] - eps I >= 0` with `(c, s) = (0, r)`
//!   or `(qc, rho)`. With `Q = P^-1` this is `s^2 P - (A - cI)^T P (A - cI) > 0`.
//! * (39): `[[P, I], [I, Q]] >= 0`.
//! * (40): minimise `sum tr(P Q_k + Q P_k)`.
//!
//! Clarabel's `PSDTriangleConeT(d)` takes the upper triangle column by column, off-diagonal
//! entries scaled by `sqrt(2)`; constraints read `A x + s = b`, `s` in the cone, so an LMI
//! `S0 + sum x_i S_i >= 0` has `b = svec(S0)` and column `i` of `A` equal to `-svec(S_i)`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use formation_core::config::{DesignMode, Formulation};
use formation_core::{Controller, FormationModel, Region};
use nalgebra::DMatrix;

/// Which entries of (F, G, K, H) are decision variables.
#[derive(Debug, Clone)]
pub struct ParamSpace {
    /// Axes n of the design model.
    pub n: usize,
    /// Order q.
    pub q: usize,
    /// Structure (38) kept.
    pub integral: bool,
    /// (matrix 0..4 = F, G, K, H; row; col) for each free parameter.
    pub free: Vec<(u8, usize, usize)>,
}

impl ParamSpace {
    /// Free entries for order q, n axes, with or without structure (38).
    pub fn new(n: usize, q: usize, integral: bool) -> Self {
        let mut free = Vec::new();
        let r0 = if integral { n } else { 0 };
        for i in r0..q {
            for j in 0..q {
                free.push((0, i, j));
            }
        }
        for i in r0..q {
            for j in 0..n {
                free.push((1, i, j));
            }
        }
        for i in 0..n {
            for j in 0..q {
                free.push((2, i, j));
            }
        }
        for i in 0..n {
            for j in 0..n {
                free.push((3, i, j));
            }
        }
        ParamSpace {
            n,
            q,
            integral,
            free,
        }
    }

    /// Number of free parameters.
    pub fn len(&self) -> usize {
        self.free.len()
    }

    /// Whether there are no free parameters.
    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }

    /// The fixed part: zeros, plus `G = [I; 0]` under structure (38).
    pub fn fixed(&self) -> Controller {
        let mut g = DMatrix::zeros(self.q, self.n);
        if self.integral {
            for i in 0..self.n {
                g[(i, i)] = 1.0;
            }
        }
        Controller {
            f: DMatrix::zeros(self.q, self.q),
            g,
            k: DMatrix::zeros(self.n, self.q),
            h: DMatrix::zeros(self.n, self.n),
        }
    }

    /// Controller from a parameter vector.
    pub fn controller(&self, theta: &[f64]) -> Controller {
        let mut c = self.fixed();
        for (t, &(m, i, j)) in theta.iter().zip(self.free.iter()) {
            match m {
                0 => c.f[(i, j)] = *t,
                1 => c.g[(i, j)] = *t,
                2 => c.k[(i, j)] = *t,
                _ => c.h[(i, j)] = *t,
            }
        }
        c
    }

    /// Parameter vector of a controller (its fixed entries are ignored).
    pub fn theta(&self, c: &Controller) -> Vec<f64> {
        self.free
            .iter()
            .map(|&(m, i, j)| match m {
                0 => c.f[(i, j)],
                1 => c.g[(i, j)],
                2 => c.k[(i, j)],
                _ => c.h[(i, j)],
            })
            .collect()
    }
}

/// A matrix affine in the parameters: `A(theta) = A0 + sum theta_i A_i`.
#[derive(Debug, Clone)]
pub struct AffineBlock {
    /// Constant part.
    pub a0: DMatrix<f64>,
    /// One matrix per parameter.
    pub ai: Vec<DMatrix<f64>>,
    /// Multiplicity (how many times this block's poles occur), for reporting.
    pub label: String,
}

impl AffineBlock {
    /// Size of the block.
    pub fn dim(&self) -> usize {
        self.a0.nrows()
    }
    /// Evaluates at `theta`.
    pub fn eval(&self, theta: &[f64]) -> DMatrix<f64> {
        let mut a = self.a0.clone();
        for (t, m) in theta.iter().zip(self.ai.iter()) {
            if *t != 0.0 {
                a += m * *t;
            }
        }
        a
    }
}

/// The affine block of a matrix function `f` of the controller that is affine in the free
/// parameters of `space` (a modal block, continuous or sampled, or a reduced realization):
/// `a0 = f(fixed part)`, `ai = f(controller(e_i)) - a0`.
pub fn affine_block(
    space: &ParamSpace,
    f: &dyn Fn(&Controller) -> DMatrix<f64>,
    label: String,
) -> AffineBlock {
    let c0 = space.fixed();
    let a0 = f(&c0);
    let ai = (0..space.len())
        .map(|k| {
            let mut e = vec![0.0; space.len()];
            e[k] = 1.0;
            // controller(e_k) includes the fixed part, and f is affine: the difference is
            // the linear term of parameter k
            f(&space.controller(&e)) - &a0
        })
        .collect();
    AffineBlock { a0, ai, label }
}

/// The blocks whose spectra are the formation poles, affine in the parameters.
pub fn blocks(
    model: &FormationModel,
    space: &ParamSpace,
    formulation: Formulation,
) -> Vec<AffineBlock> {
    let build =
        |f: &dyn Fn(&Controller) -> DMatrix<f64>, label: String| affine_block(space, f, label);
    match formulation {
        Formulation::Modal => model
            .modes
            .iter()
            .map(|m| {
                build(
                    &|c: &Controller| formation_core::closed_loop::modal_block(m.lambda, c),
                    format!(
                        "lambda = {:.6}{:+.6}i (x{})",
                        m.lambda.re, m.lambda.im, m.multiplicity
                    ),
                )
            })
            .collect(),
        Formulation::Full => vec![build(
            &|c: &Controller| model.reduced(c),
            "reduced realization".into(),
        )],
    }
}

/// Linearization point and result of one CCL step: `P_bl`, `Q_bl` for each block and disc.
#[derive(Debug, Clone)]
pub struct Lyapunov {
    /// `p[b][l]`
    pub p: Vec<[DMatrix<f64>; 2]>,
    /// `q[b][l]`
    pub q: Vec<[DMatrix<f64>; 2]>,
}

impl Lyapunov {
    /// CCL objective value `sum tr(P Q)` over blocks and discs (2 * sum of sizes when PQ = I).
    pub fn trace_pq(&self) -> f64 {
        let mut t = 0.0;
        for (pb, qb) in self.p.iter().zip(self.q.iter()) {
            for l in 0..2 {
                t += (&pb[l] * &qb[l]).trace();
            }
        }
        t
    }
}

/// Outcome of one SDP: data, never an error.
#[derive(Debug, Clone)]
pub struct SdpOutcome {
    /// Solver status.
    pub status: SolverStatus,
    /// Parameters found (when solved).
    pub theta: Vec<f64>,
    /// Lyapunov matrices found (when solved).
    pub lyap: Option<Lyapunov>,
    /// Objective value.
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solve time, s.
    pub solve_time: f64,
    /// Variables and cones (for statistics).
    pub size: (usize, usize),
}

impl SdpOutcome {
    /// Solved or almost solved.
    pub fn usable(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    }
}

/// `synthesis.max_feedthrough`: the convex constraint `|H| <= h` (spectral norm) on the
/// decision variables, `[[h I, H], [H^T, h I]] >= 0`; for a SISO design the two linear
/// inequalities `-h <= H <= h`.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedthroughBound {
    /// The bound h > 0.
    pub h: f64,
    /// Axes n (H is n x n).
    pub n: usize,
    /// `cols[i][j]`: the parameter index of `H(i, j)`.
    pub cols: Vec<Vec<usize>>,
}

impl FeedthroughBound {
    /// The bound `h` on the H entries of `space` (all of them are free parameters).
    pub fn new(space: &ParamSpace, h: f64) -> Self {
        let n = space.n;
        let mut cols = vec![vec![usize::MAX; n]; n];
        for (k, &(m, i, j)) in space.free.iter().enumerate() {
            if m == 3 {
                cols[i][j] = k;
            }
        }
        FeedthroughBound { h, n, cols }
    }

    /// `|H| - h` for the controller of `theta` (spectral norm; `<= 0` when the bound holds).
    pub fn excess(&self, theta: &[f64]) -> f64 {
        let hm = DMatrix::from_fn(self.n, self.n, |i, j| theta[self.cols[i][j]]);
        feedthrough_norm(&hm) - self.h
    }
}

/// Spectral norm `|H|` (largest singular value; `|H|` itself for SISO).
pub fn feedthrough_norm(h: &DMatrix<f64>) -> f64 {
    if h.len() == 1 {
        return h[(0, 0)].abs();
    }
    h.singular_values().iter().copied().fold(0.0, f64::max)
}

/// Anything that solves the CCL step SDP (Clarabel in production; a failing wrapper in tests).
pub trait SdpBackend {
    /// [`SdpBackend::ccl_step`] with the feedthrough bound as a constraint of the SDP. The
    /// default ignores the bound (the caller still tests it on every candidate).
    fn ccl_step_bounded(
        &mut self,
        blocks: &[AffineBlock],
        region: &Region,
        lin: &Lyapunov,
        margin: f64,
        use_r: bool,
        bound: Option<&FeedthroughBound>,
    ) -> SdpOutcome {
        let _ = bound;
        self.ccl_step(blocks, region, lin, margin, use_r)
    }

    /// Solves one CCL step: minimise (40) at the linearization point `lin` subject to (37)
    /// and (39) for `region`. With `use_r == false` the bandwidth disc `D(0, r)` is left out of
    /// the SDP (its P, Q are returned unchanged from `lin`): the caller does so only while no
    /// pole is near that circle, and still tests it on the candidate's poles.
    fn ccl_step(
        &mut self,
        blocks: &[AffineBlock],
        region: &Region,
        lin: &Lyapunov,
        margin: f64,
        use_r: bool,
    ) -> SdpOutcome;
}

/// Clarabel with faer's sparse LDL^T, one thread.
#[derive(Debug, Clone, Default)]
pub struct Clarabel {
    /// Print Clarabel's own log.
    pub verbose: bool,
}

fn tri(m: usize) -> usize {
    m * (m + 1) / 2
}

/// svec index of (i, j), i <= j, in a cone of any size.
fn sidx(i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    j * (j + 1) / 2 + i
}

/// Sparse builder for `A x + s = b`.
struct Builder {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    offset: usize,
}

const SQRT2: f64 = std::f64::consts::SQRT_2;

impl Builder {
    fn new() -> Self {
        Builder {
            rows: Vec::new(),
            cols: Vec::new(),
            vals: Vec::new(),
            b: Vec::new(),
            cones: Vec::new(),
            offset: 0,
        }
    }
    /// A nonnegative cone of `d` rows; row `k` is `b_k - (A x)_k >= 0`.
    fn open_nonneg(&mut self, d: usize) -> usize {
        let o = self.offset;
        self.cones.push(SupportedConeT::NonnegativeConeT(d));
        self.offset += d;
        self.b.resize(self.offset, 0.0);
        o
    }
    /// Row `row` of a nonnegative cone gets `coef * x[col]`.
    fn lin(&mut self, row: usize, col: usize, coef: f64) {
        self.rows.push(row);
        self.cols.push(col);
        self.vals.push(-coef);
    }
    /// `|H| <= h` as constraints on the parameter columns.
    fn feedthrough(&mut self, bound: &FeedthroughBound) {
        // a hair inside the bound: the solver's solution then satisfies `|H| <= h` exactly
        let h = bound.h * (1.0 - 1e-6);
        if bound.n == 1 {
            // h - H >= 0, h + H >= 0
            let o = self.open_nonneg(2);
            let col = bound.cols[0][0];
            self.lin(o, col, -1.0);
            self.lin(o + 1, col, 1.0);
            self.b[o] = h;
            self.b[o + 1] = h;
            return;
        }
        let n = bound.n;
        let o = self.open(2 * n);
        for k in 0..2 * n {
            self.cst(o, k, k, h);
        }
        for i in 0..n {
            for j in 0..n {
                self.var(o, i, n + j, bound.cols[i][j], 1.0);
            }
        }
    }
    fn open(&mut self, d: usize) -> usize {
        let o = self.offset;
        self.cones.push(SupportedConeT::PSDTriangleConeT(d));
        self.offset += tri(d);
        self.b.resize(self.offset, 0.0);
        o
    }
    /// S(i, j) gets `coef * x[col]` (and S(j, i) by symmetry).
    fn var(&mut self, o: usize, i: usize, j: usize, col: usize, coef: f64) {
        if coef == 0.0 {
            return;
        }
        let sc = if i == j { 1.0 } else { SQRT2 };
        self.rows.push(o + sidx(i, j));
        self.cols.push(col);
        self.vals.push(-coef * sc);
    }
    /// S(i, j) gets the constant `v`.
    fn cst(&mut self, o: usize, i: usize, j: usize, v: f64) {
        let sc = if i == j { 1.0 } else { SQRT2 };
        self.b[o + sidx(i, j)] += v * sc;
    }
}

/// Column of a symmetric matrix variable's entry (i, j) given its base column.
fn scol(base: usize, i: usize, j: usize) -> usize {
    base + sidx(i, j)
}

fn sym_from(x: &[f64], base: usize, m: usize) -> DMatrix<f64> {
    DMatrix::from_fn(m, m, |i, j| x[scol(base, i, j)])
}

/// What [`solve`] returns: Clarabel's solution, with the problem's cone count.
struct SdpSolution {
    /// Clarabel's status (`NumericalError` when the solver could not be set up).
    status: SolverStatus,
    /// The primal variables (zeros when the solver could not be set up).
    x: Vec<f64>,
    /// Objective value (NaN when the solver could not be set up).
    objective: f64,
    /// Interior-point iterations.
    iterations: u32,
    /// Solver time, s.
    solve_time: f64,
    /// Cones of the problem.
    cones: usize,
}

fn solve(n_var: usize, cost: Vec<f64>, bld: Builder, verbose: bool) -> SdpSolution {
    let p = CscMatrix::<f64>::zeros((n_var, n_var));
    let a = CscMatrix::new_from_triplets(bld.offset, n_var, bld.rows, bld.cols, bld.vals);
    // faer's supernodal LDL^T factors the dense Hessian blocks of the PSD cones with dense
    // kernels (QDLDL is column by column): about 2x faster per SDP on the paper's case. No
    // chordal decomposition: every cone is a dense LMI block already.
    let settings = DefaultSettingsBuilder::default()
        .verbose(verbose)
        .max_iter(200)
        .presolve_enable(false)
        .direct_solve_method("faer".into())
        .chordal_decomposition_enable(false)
        .max_threads(1)
        .build()
        .expect("valid Clarabel settings");
    let ncones = bld.cones.len();
    match DefaultSolver::new(&p, &cost, &a, &bld.b, &bld.cones, settings) {
        Ok(mut solver) => {
            solver.solve();
            let s = &solver.solution;
            SdpSolution {
                status: s.status,
                x: s.x.clone(),
                objective: s.obj_val,
                iterations: s.iterations,
                solve_time: s.solve_time,
                cones: ncones,
            }
        }
        Err(_) => SdpSolution {
            status: SolverStatus::NumericalError,
            x: vec![0.0; n_var],
            objective: f64::NAN,
            iterations: 0,
            solve_time: 0.0,
            cones: ncones,
        },
    }
}

impl SdpBackend for Clarabel {
    fn ccl_step(
        &mut self,
        blocks: &[AffineBlock],
        region: &Region,
        lin: &Lyapunov,
        margin: f64,
        use_r: bool,
    ) -> SdpOutcome {
        self.ccl_step_bounded(blocks, region, lin, margin, use_r, None)
    }

    fn ccl_step_bounded(
        &mut self,
        blocks: &[AffineBlock],
        region: &Region,
        lin: &Lyapunov,
        margin: f64,
        use_r: bool,
        bound: Option<&FeedthroughBound>,
    ) -> SdpOutcome {
        let nth = blocks.first().map_or(0, |b| b.ai.len());
        // variable layout
        let mut base = Vec::new(); // base[b][l] = (pbase, qbase)
        let mut n_var = nth;
        for b in blocks {
            let t = tri(b.dim());
            let mut pair = [(usize::MAX, usize::MAX); 2];
            for (l, slot) in pair.iter_mut().enumerate() {
                if l == 0 && !use_r {
                    continue;
                }
                *slot = (n_var, n_var + t);
                n_var += 2 * t;
            }
            base.push(pair);
        }
        let mut cost = vec![0.0; n_var];
        let mut bld = Builder::new();
        let discs = [(0.0, region.r()), (region.qc(), region.rho())];
        for (bi, b) in blocks.iter().enumerate() {
            let m = b.dim();
            for (l, &(c, s)) in discs.iter().enumerate() {
                if l == 0 && !use_r {
                    continue;
                }
                let (pb, qb) = base[bi][l];
                // objective: tr(P Qk) + tr(Q Pk)
                for j in 0..m {
                    for i in 0..=j {
                        let w = if i == j { 1.0 } else { 2.0 };
                        cost[scol(pb, i, j)] += w * lin.q[bi][l][(i, j)];
                        cost[scol(qb, i, j)] += w * lin.p[bi][l][(i, j)];
                    }
                }
                // (37) scaled
                let o = bld.open(2 * m);
                for j in 0..m {
                    for i in 0..=j {
                        bld.var(o, i, j, scol(pb, i, j), s);
                        bld.var(o, m + i, m + j, scol(qb, i, j), s);
                    }
                }
                // off-diagonal block: top-right (i, m + j) = -(A - cI)^T[i][j] = -(A - cI)[j][i]
                for i in 0..m {
                    for j in 0..m {
                        let a0 = b.a0[(j, i)] - if i == j { c } else { 0.0 };
                        if a0 != 0.0 {
                            bld.cst(o, i, m + j, -a0);
                        }
                        for (k, ak) in b.ai.iter().enumerate() {
                            bld.var(o, i, m + j, k, -ak[(j, i)]);
                        }
                    }
                }
                for k in 0..2 * m {
                    bld.cst(o, k, k, -margin);
                }
                // (39)
                let o = bld.open(2 * m);
                for j in 0..m {
                    for i in 0..=j {
                        bld.var(o, i, j, scol(pb, i, j), 1.0);
                        bld.var(o, m + i, m + j, scol(qb, i, j), 1.0);
                    }
                }
                for i in 0..m {
                    bld.cst(o, i, m + i, 1.0);
                }
            }
        }
        if let Some(bound) = bound {
            bld.feedthrough(bound);
        }
        let SdpSolution {
            status,
            x,
            objective,
            iterations,
            solve_time,
            cones,
        } = solve(n_var, cost, bld, self.verbose);
        let usable = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
            && x.iter().all(|v| v.is_finite());
        let pick = |bi: usize, l: usize, q: bool, m: usize| -> DMatrix<f64> {
            let (pb, qb) = base[bi][l];
            if pb == usize::MAX {
                // disc left out of this SDP: keep the linearization point's matrices
                if q {
                    lin.q[bi][l].clone()
                } else {
                    lin.p[bi][l].clone()
                }
            } else {
                sym_from(&x, if q { qb } else { pb }, m)
            }
        };
        let lyap = usable.then(|| Lyapunov {
            p: blocks
                .iter()
                .enumerate()
                .map(|(bi, b)| [pick(bi, 0, false, b.dim()), pick(bi, 1, false, b.dim())])
                .collect(),
            q: blocks
                .iter()
                .enumerate()
                .map(|(bi, b)| [pick(bi, 0, true, b.dim()), pick(bi, 1, true, b.dim())])
                .collect(),
        });
        SdpOutcome {
            status: if usable {
                status
            } else if matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                SolverStatus::NumericalError
            } else {
                status
            },
            theta: x[..nth].to_vec(),
            lyap,
            objective,
            iterations,
            solve_time,
            size: (n_var, cones),
        }
    }
}

/// Certificate for a fixed controller: for each block and disc, `P >= I` with
/// `s^2 P - (A - cI)^T P (A - cI) >= margin I`, one convex SDP in the P's alone (minimising
/// their traces). Returns the P's when the solver succeeds.
pub fn certificate_sdp(
    mats: &[DMatrix<f64>],
    region: &Region,
    margin: f64,
    verbose: bool,
) -> (SolverStatus, Option<Vec<[DMatrix<f64>; 2]>>) {
    certificate_sdp_discs(mats, &region_discs(region), margin, verbose)
}

/// The two discs `(c, s)` of an s-plane region, `D(0, r)` and `D(qc, rho)`, in the order of
/// the Lyapunov pairs.
pub fn region_discs(region: &Region) -> [(f64, f64); 2] {
    [(0.0, region.r()), (region.qc(), region.rho())]
}

/// [`certificate_sdp`] for any two discs `D(c, s)`: s-plane discs of a [`Region`] or z-plane
/// discs of a sampled loop (`discrete::ZRegion`); the LMI is the Stein form of the disc either
/// way.
pub fn certificate_sdp_discs(
    mats: &[DMatrix<f64>],
    discs: &[(f64, f64); 2],
    margin: f64,
    verbose: bool,
) -> (SolverStatus, Option<Vec<[DMatrix<f64>; 2]>>) {
    let mut n_var = 0;
    let mut bases = Vec::new();
    for a in mats {
        let t = tri(a.nrows());
        bases.push([n_var, n_var + t]);
        n_var += 2 * t;
    }
    let mut cost = vec![0.0; n_var];
    let mut bld = Builder::new();
    for (bi, a) in mats.iter().enumerate() {
        let m = a.nrows();
        for (l, &(c, s)) in discs.iter().enumerate() {
            let pb = bases[bi][l];
            for i in 0..m {
                cost[scol(pb, i, i)] = 1.0;
            }
            // P - I >= 0
            let o = bld.open(m);
            for j in 0..m {
                for i in 0..=j {
                    bld.var(o, i, j, scol(pb, i, j), 1.0);
                }
                bld.cst(o, j, j, -1.0);
            }
            // S(P) - margin I >= 0 with the normalised Stein operator S (linear in P): the
            // coefficient of p_uv is S(E_uv), E_uv = e_u e_v^T + e_v e_u^T (u != v)
            let o = bld.open(m);
            for v in 0..m {
                for u in 0..=v {
                    let col = scol(pb, u, v);
                    let mut e = DMatrix::zeros(m, m);
                    e[(u, v)] = 1.0;
                    e[(v, u)] = 1.0;
                    let se = stein_operator(a, c, s, &e);
                    for j in 0..m {
                        for i in 0..=j {
                            if se[(i, j)] != 0.0 {
                                bld.var(o, i, j, col, se[(i, j)]);
                            }
                        }
                    }
                }
            }
            for k in 0..m {
                bld.cst(o, k, k, -margin);
            }
        }
    }
    let SdpSolution { status, x, .. } = solve(n_var, cost, bld, verbose);
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
        || x.iter().any(|v| !v.is_finite())
    {
        return (status, None);
    }
    let ps = mats
        .iter()
        .enumerate()
        .map(|(bi, a)| {
            [
                sym_from(&x, bases[bi][0], a.nrows()),
                sym_from(&x, bases[bi][1], a.nrows()),
            ]
        })
        .collect();
    (status, Some(ps))
}

/// The Stein operator of the disc `D(c, s)`, `s^2 P - (A - cI)^T P (A - cI)`, expanded as
/// `(s - c)(s + c) P + c (A^T P + P A) - A^T P A` (no cancellation between `s^2` and `c^2`
/// for flat discs with `|c|` large) and divided by `|(s - c)(s + c)| + 2 |c| |A| + |A|^2`.
pub fn stein_operator(a: &DMatrix<f64>, c: f64, s: f64, p: &DMatrix<f64>) -> DMatrix<f64> {
    let an = a.norm();
    let w = ((s - c) * (s + c)).abs() + 2.0 * c.abs() * an + an * an;
    let at = a.transpose();
    (p * ((s - c) * (s + c)) + (&at * p + p * a) * c - &at * p * a) / w
}

/// Solves `S(P) = I` for the normalised Stein operator of the disc `D(c, s)` (see
/// [`stein_operator`]): a positive definite solution exists exactly when every eigenvalue of
/// `a` lies strictly inside the disc, and it is then that disc's certificate.
pub fn stein_solution(a: &DMatrix<f64>, c: f64, s: f64) -> Option<DMatrix<f64>> {
    let m = a.nrows();
    let an = a.norm();
    let w = ((s - c) * (s + c)).abs() + 2.0 * c.abs() * an + an * an;
    let i = DMatrix::<f64>::identity(m, m);
    let at = a.transpose();
    // vec(A^T P) = (I (x) A^T) vec P, vec(P A) = (A^T (x) I) vec P, vec(A^T P A) = (A^T (x) A^T) vec P
    let op = (DMatrix::<f64>::identity(m * m, m * m) * ((s - c) * (s + c))
        + (i.kronecker(&at) + at.kronecker(&i)) * c
        - at.kronecker(&at))
        / w;
    let rhs = nalgebra::DVector::from_column_slice(i.as_slice());
    let sol = op.lu().solve(&rhs)?;
    let p = DMatrix::from_column_slice(m, m, sol.as_slice());
    let p = (&p + p.transpose()) * 0.5;
    p.iter().all(|x| x.is_finite()).then_some(p)
}

/// Independent check of a certificate with eigenvalues: `P > 0` and
/// `s^2 P - (A - cI)^T P (A - cI) > 0` for both discs of every block. Returns the smallest
/// eigenvalue found over all those matrices, normalised by the largest eigenvalue of P.
pub fn check_certificate(mats: &[DMatrix<f64>], region: &Region, ps: &[[DMatrix<f64>; 2]]) -> f64 {
    check_certificate_discs(mats, &region_discs(region), ps)
}

/// [`check_certificate`] for any two discs `D(c, s)` (see [`certificate_sdp_discs`]).
pub fn check_certificate_discs(
    mats: &[DMatrix<f64>],
    discs: &[(f64, f64); 2],
    ps: &[[DMatrix<f64>; 2]],
) -> f64 {
    let mut worst = f64::INFINITY;
    for (a, pb) in mats.iter().zip(ps.iter()) {
        let m = a.nrows();
        for (l, &(c, s)) in discs.iter().enumerate() {
            let p = &pb[l];
            let _ = m;
            let pmax = formation_core::linalg::max_sym_eigenvalue(p).max(1e-300);
            let lmin_p = formation_core::linalg::min_sym_eigenvalue(p) / pmax;
            let stein = stein_operator(a, c, s, p);
            let lmin_s = formation_core::linalg::min_sym_eigenvalue(&stein) / pmax;
            worst = worst.min(lmin_p).min(lmin_s);
        }
    }
    worst
}

/// Design model of a controller for the formation: per-axis designs use n = 1.
pub fn design_dof(design: DesignMode, dof: usize) -> usize {
    match design {
        DesignMode::PerAxis => 1,
        DesignMode::Full => dof,
    }
}

// ------------------------------------------------------------------ conic sector (damping)

/// The rotated block of the conic sector of damping `zeta` (Chilali and Gahinet 1996), with
/// `theta = arccos(zeta)`: `A_s = [[sin(theta) A, cos(theta) A], [-cos(theta) A, sin(theta) A]]`,
/// the real form of `e^{-i(pi/2 - theta)} A`. Its spectrum is every eigenvalue `z` of `A`
/// turned by `-(pi/2 - theta)` and by `+(pi/2 - theta)` (A is real, its spectrum is closed under
/// conjugation), so `A_s` is Hurwitz exactly when every eigenvalue of `A` lies strictly inside
/// the sector `|Im z| < -tan(theta) Re z`, i.e. has damping `-Re z / |z| > zeta`. With
/// `X = diag(P, P)`, `A_s X + X A_s^T` is the sector LMI
/// `[[sin(theta) (A P + P A^T), cos(theta) (A P - P A^T)], [cos(theta) (P A^T - A P), sin(theta) (A P + P A^T)]]`.
pub fn sector_rotated(a: &DMatrix<f64>, zeta: f64) -> DMatrix<f64> {
    let s = (1.0 - zeta * zeta).max(0.0).sqrt();
    let c = zeta;
    let m = a.nrows();
    let mut out = DMatrix::zeros(2 * m, 2 * m);
    out.view_mut((0, 0), (m, m)).copy_from(&(a * s));
    out.view_mut((m, m), (m, m)).copy_from(&(a * s));
    out.view_mut((0, m), (m, m)).copy_from(&(a * c));
    out.view_mut((m, 0), (m, m)).copy_from(&(a * -c));
    out
}

/// `X` of the sector LMI from a certificate: `diag(P, P)` for an `m x m` `P` (the form of the
/// SDP), the matrix itself when it is already `2m x 2m` (the Lyapunov-equation candidate).
fn sector_x(m: usize, p: &DMatrix<f64>) -> DMatrix<f64> {
    if p.nrows() == 2 * m {
        return p.clone();
    }
    let mut x = DMatrix::zeros(2 * m, 2 * m);
    x.view_mut((0, 0), (m, m)).copy_from(p);
    x.view_mut((m, m), (m, m)).copy_from(p);
    x
}

/// Normalisation of the sector LMI of `a`: `2 |A|_F` bounds the norm of `A_s X + X A_s^T` by
/// `2 |A|_F |X|`.
fn sector_scale(a: &DMatrix<f64>) -> f64 {
    (2.0 * a.norm()).max(1e-300)
}

/// The sector LMI `-(A_s X + X A_s^T) / (2 |A|_F)` of [`sector_rotated`] at a certificate `p`
/// (`m x m`, used as `diag(P, P)`, or `2m x 2m`): positive definite iff the inequality holds.
pub fn sector_lmi(a: &DMatrix<f64>, zeta: f64, p: &DMatrix<f64>) -> DMatrix<f64> {
    let m = a.nrows();
    let x = sector_x(m, p);
    let r = sector_rotated(a, zeta);
    -(&r * &x + &x * r.transpose()) / sector_scale(a)
}

/// Independent eigenvalue check of a sector certificate: the smallest of `lambda_min(X)` and
/// `lambda_min(-(A_s X + X A_s^T)) / (2 |A|_F)`, both divided by `lambda_max(X)`, over the
/// blocks (each in `[-1, 1]`; positive: the damping of every eigenvalue exceeds `zeta`).
pub fn check_sector(mats: &[DMatrix<f64>], zeta: f64, ps: &[DMatrix<f64>]) -> f64 {
    let mut worst = f64::INFINITY;
    if mats.len() != ps.len() {
        return f64::NEG_INFINITY;
    }
    for (a, p) in mats.iter().zip(ps) {
        let m = a.nrows();
        if p.nrows() != m && p.nrows() != 2 * m {
            return f64::NEG_INFINITY;
        }
        let x = sector_x(m, p);
        let xmax = formation_core::linalg::max_sym_eigenvalue(&x);
        if !(xmax > 0.0 && xmax.is_finite()) {
            return f64::NEG_INFINITY;
        }
        let lx = formation_core::linalg::min_sym_eigenvalue(&x) / xmax;
        let ll = formation_core::linalg::min_sym_eigenvalue(&sector_lmi(a, zeta, p)) / xmax;
        if !(lx.is_finite() && ll.is_finite()) {
            return f64::NEG_INFINITY;
        }
        worst = worst.min(lx).min(ll);
    }
    worst
}

/// Bound on the sector certificates of [`sector_sdp`]: `I <= P <= SECTOR_P_BOUND I`.
pub const SECTOR_P_BOUND: f64 = 1e4;

/// Sector certificate SDP for fixed blocks, one convex SDP in the P's alone: for each block a
/// symmetric `P` with `I <= P <= SECTOR_P_BOUND I` and
/// `-(A_s diag(P, P) + diag(P, P) A_s^T) / (2 |A|_F) >= t I` ([`sector_rotated`]),
/// maximising the sum of the margins `t <= 1` (a certificate deep inside the feasible set, so
/// that the solver's tolerance does not eat it: minimising trace P instead ends on the
/// boundary). Returns the P's when the solver succeeds; they are data for [`check_sector`],
/// not a verdict.
pub fn sector_sdp(
    mats: &[DMatrix<f64>],
    zeta: f64,
    verbose: bool,
) -> (SolverStatus, Option<Vec<DMatrix<f64>>>) {
    let mut n_var = 0;
    let mut bases = Vec::new();
    for a in mats {
        bases.push(n_var);
        n_var += tri(a.nrows()) + 1;
    }
    let mut cost = vec![0.0; n_var];
    let mut bld = Builder::new();
    for (bi, a) in mats.iter().enumerate() {
        let m = a.nrows();
        let pb = bases[bi];
        let tcol = pb + tri(m);
        cost[tcol] = -1.0;
        // P - I >= 0 and bound I - P >= 0
        let o = bld.open(m);
        let o2 = bld.open(m);
        for j in 0..m {
            for i in 0..=j {
                bld.var(o, i, j, scol(pb, i, j), 1.0);
                bld.var(o2, i, j, scol(pb, i, j), -1.0);
            }
            bld.cst(o, j, j, -1.0);
            bld.cst(o2, j, j, SECTOR_P_BOUND);
        }
        // sector LMI (linear in P): the coefficient of p_uv is its value at E_uv; minus t I
        let o = bld.open(2 * m);
        for v in 0..m {
            for u in 0..=v {
                let col = scol(pb, u, v);
                let mut e = DMatrix::zeros(m, m);
                e[(u, v)] = 1.0;
                e[(v, u)] = 1.0;
                let le = sector_lmi(a, zeta, &e);
                for j in 0..2 * m {
                    for i in 0..=j {
                        if le[(i, j)] != 0.0 {
                            bld.var(o, i, j, col, le[(i, j)]);
                        }
                    }
                }
            }
        }
        for k in 0..2 * m {
            bld.var(o, k, k, tcol, -1.0);
        }
        // t <= 1
        let o = bld.open(1);
        bld.cst(o, 0, 0, 1.0);
        bld.var(o, 0, 0, tcol, -1.0);
    }
    let SdpSolution { status, x, .. } = solve(n_var, cost, bld, verbose);
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
        || x.iter().any(|v| !v.is_finite())
    {
        return (status, None);
    }
    let ps = mats
        .iter()
        .enumerate()
        .map(|(bi, a)| sym_from(&x, bases[bi], a.nrows()))
        .collect();
    (status, Some(ps))
}

/// The Lyapunov-equation candidate of the sector of damping `zeta`: the solution `X` (`2m x 2m`)
/// of `A_s X + X A_s^T = -I` ([`sector_rotated`]), which is positive definite exactly when
/// `A_s` is Hurwitz, i.e. when every eigenvalue of `a` has damping above `zeta` (Lyapunov's
/// theorem applied to `A_s`). Used when the SDP solver struggles; checked by
/// [`check_sector`] like any other certificate. None when the linear system is singular.
pub fn sector_lyapunov(a: &DMatrix<f64>, zeta: f64) -> Option<DMatrix<f64>> {
    let r = sector_rotated(a, zeta);
    let n = r.nrows();
    let i = DMatrix::<f64>::identity(n, n);
    // vec(R X) = (I (x) R) vec X, vec(X R^T) = (R (x) I) vec X
    let op = i.kronecker(&r) + r.kronecker(&i);
    let rhs = -nalgebra::DVector::from_column_slice(i.as_slice());
    let sol = op.lu().solve(&rhs)?;
    let x = DMatrix::from_column_slice(n, n, sol.as_slice());
    let x = (&x + x.transpose()) * 0.5;
    x.iter().all(|v| v.is_finite()).then_some(x)
}
