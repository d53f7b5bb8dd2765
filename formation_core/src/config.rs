//! Configuration files: raw serde structs (`deny_unknown_fields`) parsed from YAML, converted
//! into validated types that cannot be wrong. Every error names the file, the field and what is
//! wrong. The core reads no files: callers pass the text and the file name.
//!
//! * Formation file: graph weights, dof, shape, sample time, initial controller, pole region,
//!   `synthesis:` (offline design) and `scenarios:` (simulations).
//! * Gains file: `controller: {F, G, K, H}` (lists of rows) plus optional `design:` metadata
//!   written by `synth_tool` (graph fingerprint, region, achieved figures).

use std::collections::BTreeMap;

use nalgebra::{DMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::graph::SensingGraph;
use crate::linalg::{self, C64};
use crate::lti::{self, ControlLaw, Controller, DiscreteController};
use crate::poles::Region;

// ---------------------------------------------------------------- raw (serde) types

/// Raw formation file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawFormation {
    /// Free-form name.
    #[serde(default)]
    pub name: Option<String>,
    /// Degrees of freedom n per agent (1, 2 or 3).
    pub dof: usize,
    /// Weights alpha_ij, N rows of N.
    pub weights: Vec<Vec<f64>>,
    /// Desired offsets delta-bar_i from the steering point, N rows of `dof` (metres).
    pub shape: Vec<Vec<f64>>,
    /// Sample time of the agents and the plant (s).
    #[serde(default = "default_dt")]
    pub sample_time: f64,
    /// Initial controller for the synthesis (and a baseline for analysis).
    #[serde(default)]
    pub initial_controller: Option<RawInitialController>,
    /// Initial pole region.
    #[serde(default)]
    pub region: Option<RawRegion>,
    /// Synthesis settings.
    #[serde(default)]
    pub synthesis: Option<RawSynthesis>,
    /// Named simulation scenarios.
    #[serde(default)]
    pub scenarios: BTreeMap<String, RawScenario>,
}

fn default_dt() -> f64 {
    0.01
}

/// Raw pole region.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawRegion {
    /// Bandwidth radius r.
    pub r: f64,
    /// Centre qc (< 0).
    pub qc: f64,
    /// Radius rho.
    pub rho: f64,
}

/// Raw transfer function (descending powers of s).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawTransferFunction {
    /// Numerator coefficients.
    pub num: Vec<f64>,
    /// Denominator coefficients.
    pub den: Vec<f64>,
}

/// Raw state-space controller, matrices as lists of rows.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct RawStateSpace {
    /// F (q x q)
    pub F: Vec<Vec<f64>>,
    /// G (q x n)
    pub G: Vec<Vec<f64>>,
    /// K (n x q)
    pub K: Vec<Vec<f64>>,
    /// H (n x n)
    pub H: Vec<Vec<f64>>,
}

/// A pole: a real number or `[re, im]` (its conjugate is implied and must be listed too).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum RawPole {
    /// Real pole.
    Real(f64),
    /// Complex pole `[re, im]`.
    Complex([f64; 2]),
}

/// Raw initial controller: exactly one of the three forms.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct RawInitialController {
    /// SISO transfer function, realized in form (38) when den has a root at 0.
    #[serde(default)]
    pub transfer_function: Option<RawTransferFunction>,
    /// State space (F, G, K, H).
    #[serde(default)]
    pub state_space: Option<RawStateSpace>,
    /// Desired closed-loop poles of the single agent (SISO, pole placement).
    #[serde(default)]
    pub poles: Option<Vec<RawPole>>,
}

/// Raw synthesis section.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawSynthesis {
    /// Controller order q.
    pub order: usize,
    /// Keep structure (38) (integral action) fixed.
    #[serde(default = "yes")]
    pub integral_action: bool,
    /// `per_axis` (SISO design used on every axis) or `full` (n-DOF design).
    #[serde(default = "per_axis")]
    pub design: String,
    /// `modal` (default) or `full`.
    #[serde(default = "modal")]
    pub formulation: String,
    /// Performance-shaping schedule.
    pub shaping: RawShaping,
    /// Optional refinement stage.
    #[serde(default)]
    pub refine: Option<RawRefine>,
    /// Sampled-data check rate (s); defaults to the formation's sample time.
    #[serde(default)]
    pub check_dt: Option<f64>,
    /// Margin of the strict LMIs (`<= -margin I`), relative to the scaled LMI.
    #[serde(default = "default_margin")]
    pub lmi_margin: f64,
    /// Actuator lags tau (s) the controller is certified for at once (default `[0.0]`).
    #[serde(default)]
    pub actuator_lags: Option<Vec<f64>>,
    /// Bound h on the feedthrough, `|H| <= h` (spectral norm).
    #[serde(default)]
    pub max_feedthrough: Option<f64>,
    /// Extra sensing graphs (N x N weights) the controller is certified for.
    #[serde(default)]
    pub graphs: Vec<Vec<Vec<f64>>>,
    /// `none` (default) or `single_edge_loss`.
    #[serde(default)]
    pub robust: Option<String>,
    /// `continuous` (default: (F, G, K, H), certified for the continuous loop) or `discrete`
    /// ((Phi, Gamma, K, H) at the design period, certified for the sampled loop that runs).
    #[serde(default = "continuous")]
    pub domain: String,
    /// Refuse an initial controller that misses the initial region (default false: start
    /// from the smallest region of the shaping family that holds it, synth_tool's any start).
    #[serde(default)]
    pub strict_start: bool,
}

fn continuous() -> String {
    "continuous".into()
}
fn yes() -> bool {
    true
}
fn per_axis() -> String {
    "per_axis".into()
}
fn modal() -> String {
    "modal".into()
}
fn default_margin() -> f64 {
    1e-7
}

/// Raw shaping schedule.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawShaping {
    /// Which bound to tighten: `rho` (the paper), `sigma` (decay along discs with a damping
    /// floor), `r` (bandwidth) or `damping` (raise the floor at fixed sigma).
    pub tighten: String,
    /// Initial step of the tightened quantity.
    pub step: f64,
    /// Smallest step before the schedule stops (bisection on failure halves the step).
    #[serde(default = "default_min_step")]
    pub min_step: f64,
    /// Step growth factor after a success (1 keeps it constant, as the paper).
    #[serde(default = "one")]
    pub grow: f64,
    /// Outer (performance-shaping) iteration limit.
    #[serde(default = "default_outer")]
    pub max_iterations: usize,
    /// CCL steps allowed per target before it counts as failed.
    #[serde(default = "default_ccl")]
    pub ccl_steps: usize,
    /// Damping floor zeta for `sigma` shaping (the discs are `rho = |qc| sqrt(1-zeta^2)`).
    #[serde(default)]
    pub min_damping: Option<f64>,
    /// Stop once the tightened quantity reaches this value.
    #[serde(default)]
    pub target: Option<f64>,
    /// Extrapolate along each CCL step (`theta + a (theta - theta_prev)`, a = 1, 2, 4, 8) and
    /// accept the first that passes the pole test; `false` is plain CCL as in the paper.
    #[serde(default = "yes")]
    pub extrapolate: bool,
}

fn default_min_step() -> f64 {
    1e-3
}
fn one() -> f64 {
    1.0
}
fn default_outer() -> usize {
    200
}
fn default_ccl() -> usize {
    8
}

/// Raw refinement settings.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawRefine {
    /// Run the refinement stage after CCL.
    #[serde(default)]
    pub enabled: bool,
    /// Damping floor zeta kept by the refinement.
    pub min_damping: f64,
    /// Iteration budget of the optimiser.
    #[serde(default = "default_refine_iters")]
    pub max_iterations: usize,
}

fn default_refine_iters() -> usize {
    400
}

/// Raw scenario.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// Length of the run, s.
    pub duration: f64,
    /// Initial steering point (the shape is centred there), dof entries; default origin.
    #[serde(default)]
    pub steering_point: Option<Vec<f64>>,
    /// Initial absolute positions (N rows of dof); default: in formation.
    #[serde(default)]
    pub initial_positions: Option<Vec<Vec<f64>>>,
    /// Initial velocities (N rows of dof); default zero.
    #[serde(default)]
    pub initial_velocities: Option<Vec<Vec<f64>>>,
    /// Constant disturbances f_i switched on at `start`.
    #[serde(default)]
    pub disturbances: Option<RawDisturbances>,
    /// Source of the steering accelerations.
    #[serde(default)]
    pub pilot: Option<RawPilot>,
    /// Gaussian sensor noise on every relative measurement.
    #[serde(default)]
    pub sensor_noise: Option<RawNoise>,
}

/// Raw disturbances.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawDisturbances {
    /// Switch-on time, s.
    pub start: f64,
    /// Per-agent accelerations (N rows of dof), m/s^2.
    pub accelerations: Vec<Vec<f64>>,
}

/// Raw noise.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    /// Standard deviation per component, m.
    pub stddev: f64,
    /// Seed of the generator.
    #[serde(default)]
    pub seed: u64,
}

/// Raw pilot.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct RawPilot {
    /// Piecewise-constant accelerations.
    #[serde(default)]
    pub script: Option<Vec<RawSegment>>,
    /// Steering controller closing the loop on the steering point.
    #[serde(default)]
    pub steering_controller: Option<RawSteering>,
    /// Listen to the operator topic.
    #[serde(default)]
    pub operator: bool,
}

/// Raw manoeuvre segment: constant f^F and tau^F on `[start, end)`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawSegment {
    /// Start, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
    /// f^F (3 entries or dof entries), m/s^2.
    #[serde(default)]
    pub linear: Option<Vec<f64>>,
    /// tau^F (3 entries), rad/s^2.
    #[serde(default)]
    pub angular: Option<Vec<f64>>,
}

/// Raw steering controller (per axis).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawSteering {
    /// Numerator (descending powers).
    pub num: Vec<f64>,
    /// Denominator (descending powers).
    pub den: Vec<f64>,
    /// Reference for the steering point, dof entries.
    pub reference: Vec<f64>,
}

/// Raw gains file.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawGains {
    /// The continuous controller (exactly one of `controller`, `controller_discrete`).
    #[serde(default)]
    pub controller: Option<RawStateSpace>,
    /// The discrete controller (exactly one of `controller`, `controller_discrete`).
    #[serde(default)]
    pub controller_discrete: Option<RawDiscreteStateSpace>,
    /// Metadata written by synth_tool.
    #[serde(default)]
    pub design: Option<GainsMeta>,
}

/// Raw discrete controller `xi+ = Phi xi + Gamma eta`, `u = K xi + H eta` at period `dt`,
/// matrices as lists of rows.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct RawDiscreteStateSpace {
    /// Design period, s (must equal the formation's `sample_time` where it runs).
    pub dt: f64,
    /// Phi (q x q)
    pub Phi: Vec<Vec<f64>>,
    /// Gamma (q x n)
    pub Gamma: Vec<Vec<f64>>,
    /// K (n x q)
    pub K: Vec<Vec<f64>>,
    /// H (n x n)
    pub H: Vec<Vec<f64>>,
}

/// Raw z-plane region of a discrete design: the discs `D(0, radius)` and `D(c, rho)` at period
/// `dt` (s).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawZRegion {
    /// Period, s.
    pub dt: f64,
    /// Radius of `D(0, radius)` (exp(sigma dt) for a decay sigma).
    pub radius: f64,
    /// Centre of the second disc (real, in (0, 1)).
    pub c: f64,
    /// Radius of the second disc (`c - rho > 0`).
    pub rho: f64,
    /// An optional third disc `[c3, rho3]` (same conditions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub third: Option<[f64; 2]>,
}

/// Metadata of a gains file (all optional).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct GainsMeta {
    /// Where the gains come from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Fingerprint of the weights the gains were designed for ([`SensingGraph::fingerprint`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph_fingerprint: Option<String>,
    /// `per_axis` or `full`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design: Option<String>,
    /// Certified region.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<RawRegion>,
    /// Certified z-plane region of a discrete design (`controller_discrete:`): every sampled
    /// formation pole lies in `D(0, radius) ∩ D(c, rho)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_region: Option<RawZRegion>,
    /// Damping floor certified (for disc families).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certified_damping: Option<f64>,
    /// Achieved dominant pole real part.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dominant_pole_real: Option<f64>,
    /// Achieved worst damping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_damping: Option<f64>,
    /// Achieved largest modulus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_modulus: Option<f64>,
    /// Whether the certificate SDP and its eigenvalue check passed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certified: Option<bool>,
    /// Counters and solver statistics (iterations, SDPs, seconds, ...).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub statistics: BTreeMap<String, f64>,
    /// Free-form notes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

// ---------------------------------------------------------------- validated types

/// How the controller acts on the n axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DesignMode {
    /// One SISO controller per axis (the paper's case).
    PerAxis,
    /// One n-DOF controller.
    Full,
}

/// LMI formulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// One LMI on the reduced closed loop.
    Full,
    /// One LMI set per distinct nonzero Laplacian eigenvalue.
    Modal,
}

/// Time domain of the synthesis (`synthesis.domain`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Domain {
    /// Design (F, G, K, H); the agents discretize it at their sample time.
    #[default]
    Continuous,
    /// Design (Phi, Gamma, K, H) for the sampled loop at one period (`synth --discrete`).
    Discrete,
}

/// Which bound the shaping loop tightens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tighten {
    /// Decrease rho (the paper).
    Rho,
    /// Decrease sigma along the discs with a damping floor.
    Sigma,
    /// Decrease r.
    R,
    /// Raise the damping floor at fixed sigma.
    Damping,
}

/// Validated shaping schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Shaping {
    /// Tightened quantity.
    pub tighten: Tighten,
    /// Initial step (> 0).
    pub step: f64,
    /// Smallest step (> 0).
    pub min_step: f64,
    /// Growth after success (>= 1).
    pub grow: f64,
    /// Outer iteration limit.
    pub max_iterations: usize,
    /// CCL steps per target.
    pub ccl_steps: usize,
    /// Damping floor for `sigma`.
    pub min_damping: Option<f64>,
    /// Stop value.
    pub target: Option<f64>,
    /// Extrapolate along CCL steps (see [`RawShaping::extrapolate`]).
    pub extrapolate: bool,
}

/// Validated refinement settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Refine {
    /// Run it.
    pub enabled: bool,
    /// Damping floor.
    pub min_damping: f64,
    /// Iteration budget.
    pub max_iterations: usize,
}

/// Validated synthesis settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthesisSpec {
    /// Order q.
    pub order: usize,
    /// Structure (38).
    pub integral_action: bool,
    /// Per-axis or full.
    pub design: DesignMode,
    /// LMI formulation.
    pub formulation: Formulation,
    /// Shaping.
    pub shaping: Shaping,
    /// Refinement.
    pub refine: Option<Refine>,
    /// Sampled-data check rate.
    pub check_dt: f64,
    /// LMI margin.
    pub lmi_margin: f64,
    /// Actuator lags tau >= 0 (s), each adding its modal blocks; `[0.0]` is the ideal plant.
    pub actuator_lags: Vec<f64>,
    /// Bound h > 0 on `|H|` (spectral norm), if any.
    pub max_feedthrough: Option<f64>,
    /// Extra sensing graphs (same N as `weights`, each with a directed spanning tree).
    pub graphs: Vec<SensingGraph>,
    /// Graphs added automatically.
    pub robust: Robust,
    /// Continuous or discrete design.
    pub domain: Domain,
    /// Refuse an initial controller outside the initial region (no any start).
    pub strict_start: bool,
}

/// Graphs added to the synthesis set automatically (`synthesis.robust`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Robust {
    /// None.
    None,
    /// Every graph obtained by removing one sensing edge that keeps a directed spanning tree.
    SingleEdgeLoss,
}

/// Validated pilot.
#[derive(Debug, Clone, PartialEq)]
pub enum Pilot {
    /// f^F = 0, tau^F = 0.
    Hold,
    /// Piecewise-constant manoeuvre.
    Script(Vec<Segment>),
    /// Steering controller per axis on the steering point.
    Steering {
        /// Numerator (descending).
        num: Vec<f64>,
        /// Denominator (descending).
        den: Vec<f64>,
        /// Reference (3D, zero-padded).
        reference: Vector3<f64>,
    },
    /// Operator topic.
    Operator,
}

/// Validated manoeuvre segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Start, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
    /// f^F, 3D.
    pub linear: Vector3<f64>,
    /// tau^F, 3D.
    pub angular: Vector3<f64>,
}

/// Validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name (key in the file).
    pub name: String,
    /// Description.
    pub description: String,
    /// Duration, s.
    pub duration: f64,
    /// Initial positions (N, 3D).
    pub initial_positions: Vec<Vector3<f64>>,
    /// Initial velocities (N, 3D).
    pub initial_velocities: Vec<Vector3<f64>>,
    /// Disturbance switch-on time and per-agent values.
    pub disturbances: Option<(f64, Vec<Vector3<f64>>)>,
    /// Pilot.
    pub pilot: Pilot,
    /// Noise (stddev, seed).
    pub sensor_noise: Option<(f64, u64)>,
}

/// A validated formation file.
#[derive(Debug, Clone)]
pub struct Formation {
    /// Name.
    pub name: String,
    /// File it came from.
    pub source: String,
    /// Graph.
    pub graph: SensingGraph,
    /// dof n.
    pub dof: usize,
    /// Shape offsets delta-bar_i (3D, zero-padded).
    pub shape: Vec<Vector3<f64>>,
    /// Sample time, s.
    pub sample_time: f64,
    /// Initial controller (design model: SISO if per-axis).
    pub initial_controller: Option<Controller>,
    /// Initial region.
    pub region: Option<Region>,
    /// Synthesis settings.
    pub synthesis: Option<SynthesisSpec>,
    /// Scenarios by name.
    pub scenarios: BTreeMap<String, Scenario>,
}

/// A validated gains file.
#[derive(Debug, Clone)]
pub struct Gains {
    /// Controller as written (SISO for per-axis gains): continuous (`controller:`) or discrete
    /// (`controller_discrete:`).
    pub law: ControlLaw,
    /// Metadata.
    pub meta: GainsMeta,
    /// File it came from.
    pub source: String,
}

// ---------------------------------------------------------------- conversion helpers

/// The deepest nesting of YAML flow collections (`[`, `{`) given to the YAML parser.
/// serde_yaml refuses any document nested 128 deep, but only after its parser has scanned the
/// whole text, and that scan takes time quadratic in the flow nesting depth (100,000 `[` in
/// a 100 kB file took 40 s); so deeper text is refused before parsing. The count
/// ([`check_flow_depth`]) can also see brackets inside scalars, hence twice serde_yaml's limit.
pub const MAX_FLOW_DEPTH: usize = 256;

/// Refuses YAML text whose flow collections nest deeper than [`MAX_FLOW_DEPTH`], with a
/// message giving the line. Counts each `[` or `{` that can open a collection (at the start
/// of a line or after `[`, `{`, `,`, `:`, `-`, `?` and spaces), each `]` or `}` closes one.
pub fn check_flow_depth(text: &str) -> std::result::Result<(), String> {
    let mut depth = 0usize;
    let mut line = 1usize;
    // the last byte other than a space or tab, and whether the line has one yet
    let mut prev: Option<u8> = None;
    for b in text.bytes() {
        match b {
            b'[' | b'{' if prev.is_none_or(|p| b"[{,:-?".contains(&p)) => {
                depth += 1;
                if depth > MAX_FLOW_DEPTH {
                    return Err(format!(
                        "line {line}: collections nested more than {MAX_FLOW_DEPTH} deep"
                    ));
                }
                prev = Some(b);
            }
            // inside a scalar (`a[b`): a character like any other
            b'[' | b'{' => prev = Some(b'a'),
            b']' | b'}' => {
                depth = depth.saturating_sub(1);
                prev = Some(b);
            }
            b'\n' => {
                line += 1;
                prev = None;
            }
            b' ' | b'\t' | b'\r' => {}
            other => prev = Some(other),
        }
    }
    Ok(())
}

fn parse_yaml<T: for<'de> Deserialize<'de>>(text: &str, source: &str) -> Result<T> {
    let parse_error = |msg: String| CoreError::Parse {
        file: source.to_string(),
        msg,
    };
    check_flow_depth(text).map_err(parse_error)?;
    serde_yaml::from_str(text).map_err(|e| parse_error(e.to_string()))
}

/// The numerical routines behind validation (spanning tree, gamma, realizations) report errors
/// without a file: give them the file and the field whose values they were computed from, so
/// that every error of a loader names its input.
fn in_field<'a>(source: &'a str, field: &'a str) -> impl Fn(CoreError) -> CoreError + 'a {
    move |e| match e {
        e @ (CoreError::Config { .. } | CoreError::Parse { .. }) => e,
        other => CoreError::config(source, field, other.to_string()),
    }
}

/// Validates a list of rows as a finite rows x cols matrix (`cols: None` = any, rectangular).
pub fn matrix(
    rows: &[Vec<f64>],
    source: &str,
    field: &str,
    nrows: Option<usize>,
    ncols: Option<usize>,
) -> Result<DMatrix<f64>> {
    if let Some(r) = nrows {
        if rows.len() != r {
            return Err(CoreError::config(
                source,
                field,
                format!("expected {r} rows, got {}", rows.len()),
            ));
        }
    }
    if rows.is_empty() {
        return Err(CoreError::config(source, field, "must not be empty"));
    }
    let c = ncols.unwrap_or(rows[0].len());
    for (i, row) in rows.iter().enumerate() {
        if row.len() != c {
            return Err(CoreError::config(
                source,
                format!("{field}[{i}]"),
                format!("expected {c} entries, got {}", row.len()),
            ));
        }
        for (j, x) in row.iter().enumerate() {
            if !x.is_finite() {
                return Err(CoreError::config(
                    source,
                    format!("{field}[{i}][{j}]"),
                    format!("must be finite, got {x}"),
                ));
            }
        }
    }
    Ok(linalg::from_rows(rows))
}

/// Rounds values that print as -0.000000 to 0 for messages.
fn clean(x: f64) -> f64 {
    if x.abs() < 5e-7 {
        0.0
    } else {
        x
    }
}

fn finite_vec(v: &[f64], source: &str, field: &str, len: Option<usize>) -> Result<()> {
    if let Some(l) = len {
        if v.len() != l {
            return Err(CoreError::config(
                source,
                field,
                format!("expected {l} entries, got {}", v.len()),
            ));
        }
    }
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(CoreError::config(
                source,
                format!("{field}[{i}]"),
                format!("must be finite, got {x}"),
            ));
        }
    }
    Ok(())
}

fn vec3(v: &[f64]) -> Vector3<f64> {
    crate::vstruct::embed(v)
}

fn rows3(
    rows: &[Vec<f64>],
    n_agents: usize,
    dof: usize,
    source: &str,
    field: &str,
) -> Result<Vec<Vector3<f64>>> {
    let m = matrix(rows, source, field, Some(n_agents), Some(dof))?;
    Ok((0..n_agents)
        .map(|i| vec3(&m.row(i).iter().copied().collect::<Vec<_>>()))
        .collect())
}

/// Converts a raw discrete state-space into a discrete controller (errors name
/// `controller_discrete.*`).
pub fn discrete_state_space(
    raw: &RawDiscreteStateSpace,
    source: &str,
) -> Result<DiscreteController> {
    let f = "controller_discrete";
    let phi = matrix(&raw.Phi, source, &format!("{f}.Phi"), None, None)?;
    let h = matrix(&raw.H, source, &format!("{f}.H"), None, None)?;
    let g = matrix(&raw.Gamma, source, &format!("{f}.Gamma"), None, None)?;
    let k = matrix(&raw.K, source, &format!("{f}.K"), None, None)?;
    DiscreteController::new(phi, g, k, h, raw.dt, source)
}

/// Converts a raw state-space into a controller, naming `field` in errors.
pub fn state_space(raw: &RawStateSpace, source: &str, field: &str) -> Result<Controller> {
    let f = matrix(&raw.F, source, &format!("{field}.F"), None, None)?;
    let h = matrix(&raw.H, source, &format!("{field}.H"), None, None)?;
    let g = matrix(&raw.G, source, &format!("{field}.G"), None, None)?;
    let k = matrix(&raw.K, source, &format!("{field}.K"), None, None)?;
    Controller::new(f, g, k, h, source).map_err(|e| match in_field(source, field)(e) {
        CoreError::Config {
            file,
            field: fld,
            msg,
        } => CoreError::Config {
            file,
            field: fld.replacen("controller", field, 1),
            msg,
        },
        other => other,
    })
}

impl Formation {
    /// Parses and validates a formation file's text; `source` (the file name) goes into errors.
    pub fn from_yaml_str(text: &str, source: &str) -> Result<Self> {
        let raw: RawFormation = parse_yaml(text, source)?;
        Self::from_raw(raw, source)
    }

    /// Validates a raw formation.
    pub fn from_raw(raw: RawFormation, source: &str) -> Result<Self> {
        if !(1..=3).contains(&raw.dof) {
            return Err(CoreError::config(
                source,
                "dof",
                format!("must be 1, 2 or 3, got {}", raw.dof),
            ));
        }
        let n_agents = raw.weights.len();
        let w = matrix(&raw.weights, source, "weights", None, Some(n_agents))?;
        let graph = SensingGraph::new(w, source).map_err(in_field(source, "weights"))?;
        let shape = rows3(&raw.shape, n_agents, raw.dof, source, "shape")?;
        // The offsets are relative to the steering point p^s = sum_i gamma_i p_i, so in
        // formation sum_i gamma_i shape_i must vanish; otherwise a rotation of the virtual
        // structure would accelerate the steering point through the feedforward (9).
        let gamma = graph.gamma().map_err(in_field(source, "weights"))?;
        let centroid: Vector3<f64> = shape.iter().zip(gamma.iter()).map(|(d, g)| d * *g).sum();
        let scale = shape.iter().map(|d| d.norm()).fold(1.0, f64::max);
        if centroid.norm() > 1e-9 * scale {
            return Err(CoreError::config(
                source,
                "shape",
                format!(
                    "the gamma-weighted centroid of the shape is ({:.6}, {:.6}, {:.6}), not 0: the offsets are relative to the steering point p^s = sum gamma_i p_i (gamma = {:?}), so sum gamma_i shape_i must be 0; subtract the centroid from every row",
                    clean(centroid.x),
                    clean(centroid.y),
                    clean(centroid.z),
                    gamma.iter().map(|g| (g * 1e6).round() / 1e6).collect::<Vec<_>>()
                ),
            ));
        }
        if !(raw.sample_time.is_finite() && raw.sample_time > 0.0 && raw.sample_time <= 1.0) {
            return Err(CoreError::config(
                source,
                "sample_time",
                format!("must be in (0, 1] s, got {}", raw.sample_time),
            ));
        }
        let region = raw
            .region
            .map(|r| Region::new(r.r, r.qc, r.rho, source, "region"))
            .transpose()?;
        let synthesis = raw
            .synthesis
            .as_ref()
            .map(|s| synthesis(s, source, raw.sample_time))
            .transpose()?
            .map(|mut spec| {
                let s = raw.synthesis.as_ref().expect("synthesis section present");
                set_spec(&mut spec, s, source, n_agents)?;
                Ok::<_, CoreError>(spec)
            })
            .transpose()?;
        let integral = synthesis.as_ref().is_none_or(|s| s.integral_action);
        let initial_controller = raw
            .initial_controller
            .as_ref()
            .map(|ic| initial_controller(ic, source, integral))
            .transpose()
            .map_err(in_field(source, "initial_controller"))?;
        if let (Some(c), Some(s)) = (&initial_controller, &synthesis) {
            if c.order()
                != s.order
                    * if s.design == DesignMode::Full {
                        1
                    } else {
                        c.dof()
                    }
            {
                return Err(CoreError::config(
                    source,
                    "synthesis.order",
                    format!(
                        "is {} but the initial controller has order {}",
                        s.order,
                        c.order()
                    ),
                ));
            }
            if s.integral_action && !c.has_integral_structure() {
                return Err(CoreError::config(source, "initial_controller", "synthesis.integral_action is on but the initial controller is not in form (38) (first F rows zero, G = [I; ...])"));
            }
            let want_n = if s.design == DesignMode::PerAxis {
                1
            } else {
                raw.dof
            };
            if c.dof() != want_n {
                return Err(CoreError::config(
                    source,
                    "initial_controller",
                    format!(
                        "design `{}` needs an n = {want_n} controller, got n = {}",
                        if want_n == 1 { "per_axis" } else { "full" },
                        c.dof()
                    ),
                ));
            }
        }
        if let Some(c) = &initial_controller {
            crate::closed_loop::check_controller_dof(c, raw.dof, source).map_err(|e| match e {
                CoreError::Config { file, msg, .. } => CoreError::Config {
                    file,
                    field: "initial_controller".into(),
                    msg,
                },
                other => other,
            })?;
        }
        let mut scenarios = BTreeMap::new();
        for (name, s) in &raw.scenarios {
            let sc = scenario(name, s, source, n_agents, raw.dof, &shape)?;
            scenarios.insert(name.clone(), sc);
        }
        Ok(Formation {
            name: raw.name.unwrap_or_else(|| "formation".into()),
            source: source.to_string(),
            graph,
            dof: raw.dof,
            shape,
            sample_time: raw.sample_time,
            initial_controller,
            region,
            synthesis,
            scenarios,
        })
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.graph.len()
    }

    /// Looks up a scenario by name, with an error listing the known ones.
    pub fn scenario(&self, name: &str) -> Result<&Scenario> {
        self.scenarios.get(name).ok_or_else(|| {
            CoreError::config(
                &self.source,
                "scenarios",
                format!(
                    "no scenario `{name}`; known: {:?}",
                    self.scenarios.keys().collect::<Vec<_>>()
                ),
            )
        })
    }
}

fn initial_controller(
    ic: &RawInitialController,
    source: &str,
    integral: bool,
) -> Result<Controller> {
    let field = "initial_controller";
    let count = [
        ic.transfer_function.is_some(),
        ic.state_space.is_some(),
        ic.poles.is_some(),
    ]
    .iter()
    .filter(|&&b| b)
    .count();
    if count != 1 {
        return Err(CoreError::config(
            source,
            field,
            format!(
                "give exactly one of `transfer_function`, `state_space`, `poles` (got {count})"
            ),
        ));
    }
    if let Some(tf) = &ic.transfer_function {
        check_tf_order(&tf.den, source, &format!("{field}.transfer_function.den"))?;
        return lti::controller_from_tf(&tf.num, &tf.den, source);
    }
    if let Some(ss) = &ic.state_space {
        return state_space(ss, source, "initial_controller.state_space");
    }
    let poles: Vec<C64> = ic
        .poles
        .as_ref()
        .expect("counted above")
        .iter()
        .map(|p| match p {
            RawPole::Real(x) => C64::new(*x, 0.0),
            RawPole::Complex([a, b]) => C64::new(*a, *b),
        })
        .collect();
    lti::controller_from_poles(&poles, integral, source)
}

/// The largest order of a transfer function in a formation file (the bound of
/// `synthesis.order`). Realizing one costs the eigenvalues of its companion matrix, cubic in
/// the order: a 15 kB file with a 5,000-coefficient denominator would take minutes.
pub const MAX_TF_ORDER: usize = 20;

fn check_tf_order(den: &[f64], source: &str, field: &str) -> Result<()> {
    if den.len() > MAX_TF_ORDER + 1 {
        return Err(CoreError::config(
            source,
            field,
            format!(
                "order {} is above the largest supported, {MAX_TF_ORDER} ({} coefficients)",
                den.len() - 1,
                MAX_TF_ORDER + 1
            ),
        ));
    }
    Ok(())
}

/// Validates the set keys of `synthesis` (issue 11 parts 2-3): `actuator_lags`,
/// `max_feedthrough`, `graphs`, `robust`.
fn set_spec(spec: &mut SynthesisSpec, s: &RawSynthesis, source: &str, n: usize) -> Result<()> {
    if let Some(lags) = &s.actuator_lags {
        if lags.is_empty() {
            return Err(CoreError::config(
                source,
                "synthesis.actuator_lags",
                "must not be empty (omit it for the ideal plant, [0.0])",
            ));
        }
        for (k, &t) in lags.iter().enumerate() {
            if !(t.is_finite() && t >= 0.0) {
                return Err(CoreError::config(
                    source,
                    format!("synthesis.actuator_lags[{k}]"),
                    format!("must be finite and >= 0 s, got {t}"),
                ));
            }
        }
        spec.actuator_lags = lags.clone();
    }
    if let Some(h) = s.max_feedthrough {
        if !(h.is_finite() && h > 0.0) {
            return Err(CoreError::config(
                source,
                "synthesis.max_feedthrough",
                format!("must be finite and > 0, got {h}"),
            ));
        }
        spec.max_feedthrough = Some(h);
    }
    for (k, rows) in s.graphs.iter().enumerate() {
        let field = format!("synthesis.graphs[{k}]");
        let w = matrix(rows, source, &field, Some(n), Some(n)).map_err(|e| match e {
            CoreError::Config {
                file,
                field: f,
                msg,
            } if f == field || f.starts_with(&field) => CoreError::Config {
                file,
                field: f,
                msg: format!("{msg} (the main `weights` have N = {n} agents)"),
            },
            other => other,
        })?;
        let g = SensingGraph::new(w, source).map_err(|e| match e {
            CoreError::Config {
                file,
                field: f,
                msg,
            } => CoreError::Config {
                file,
                field: format!("{field}{}", f.strip_prefix("weights").unwrap_or(&f)),
                msg,
            },
            other => CoreError::config(source, field.clone(), other.to_string()),
        })?;
        spec.graphs.push(g);
    }
    spec.robust = match s.robust.as_deref() {
        None | Some("none") => Robust::None,
        Some("single_edge_loss") => Robust::SingleEdgeLoss,
        Some(other) => {
            return Err(CoreError::config(
                source,
                "synthesis.robust",
                format!("must be `none` or `single_edge_loss`, got `{other}`"),
            ))
        }
    };
    Ok(())
}

fn synthesis(s: &RawSynthesis, source: &str, dt: f64) -> Result<SynthesisSpec> {
    let f = |x: &str| format!("synthesis.{x}");
    if s.order == 0 || s.order > 20 {
        return Err(CoreError::config(
            source,
            f("order"),
            format!("must be in 1..=20, got {}", s.order),
        ));
    }
    let design = match s.design.as_str() {
        "per_axis" => DesignMode::PerAxis,
        "full" => DesignMode::Full,
        other => {
            return Err(CoreError::config(
                source,
                f("design"),
                format!("must be `per_axis` or `full`, got `{other}`"),
            ))
        }
    };
    let domain = match s.domain.as_str() {
        "continuous" => Domain::Continuous,
        "discrete" => Domain::Discrete,
        other => {
            return Err(CoreError::config(
                source,
                f("domain"),
                format!("must be `continuous` or `discrete`, got `{other}`"),
            ))
        }
    };
    let formulation = match s.formulation.as_str() {
        "modal" => Formulation::Modal,
        "full" => Formulation::Full,
        other => {
            return Err(CoreError::config(
                source,
                f("formulation"),
                format!("must be `modal` or `full`, got `{other}`"),
            ))
        }
    };
    let sh = &s.shaping;
    let tighten = match sh.tighten.as_str() {
        "rho" => Tighten::Rho,
        "sigma" => Tighten::Sigma,
        "r" => Tighten::R,
        "damping" => Tighten::Damping,
        other => {
            return Err(CoreError::config(
                source,
                f("shaping.tighten"),
                format!("must be one of `rho`, `sigma`, `r`, `damping`, got `{other}`"),
            ))
        }
    };
    for (name, v) in [("step", sh.step), ("min_step", sh.min_step)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CoreError::config(
                source,
                f(&format!("shaping.{name}")),
                format!("must be finite and > 0, got {v}"),
            ));
        }
    }
    if !(sh.grow.is_finite() && sh.grow >= 1.0) {
        return Err(CoreError::config(
            source,
            f("shaping.grow"),
            format!("must be >= 1, got {}", sh.grow),
        ));
    }
    if sh.ccl_steps == 0 {
        return Err(CoreError::config(
            source,
            f("shaping.ccl_steps"),
            "must be >= 1",
        ));
    }
    if let Some(z) = sh.min_damping {
        if !(0.0..1.0).contains(&z) {
            return Err(CoreError::config(
                source,
                f("shaping.min_damping"),
                format!("must be in [0, 1), got {z}"),
            ));
        }
    }
    if let Some(t) = sh.target {
        if !t.is_finite() {
            return Err(CoreError::config(
                source,
                f("shaping.target"),
                "must be finite",
            ));
        }
    }
    let refine = s
        .refine
        .as_ref()
        .map(|r| {
            if !(0.0..1.0).contains(&r.min_damping) {
                return Err(CoreError::config(
                    source,
                    f("refine.min_damping"),
                    format!("must be in [0, 1), got {}", r.min_damping),
                ));
            }
            Ok(Refine {
                enabled: r.enabled,
                min_damping: r.min_damping,
                max_iterations: r.max_iterations,
            })
        })
        .transpose()?;
    let check_dt = s.check_dt.unwrap_or(dt);
    if !(check_dt.is_finite() && check_dt > 0.0) {
        return Err(CoreError::config(
            source,
            f("check_dt"),
            format!("must be > 0, got {check_dt}"),
        ));
    }
    if !(s.lmi_margin.is_finite() && s.lmi_margin >= 0.0 && s.lmi_margin < 1.0) {
        return Err(CoreError::config(
            source,
            f("lmi_margin"),
            format!("must be in [0, 1), got {}", s.lmi_margin),
        ));
    }
    Ok(SynthesisSpec {
        order: s.order,
        integral_action: s.integral_action,
        design,
        formulation,
        shaping: Shaping {
            tighten,
            step: sh.step,
            min_step: sh.min_step,
            grow: sh.grow,
            max_iterations: sh.max_iterations,
            ccl_steps: sh.ccl_steps,
            min_damping: sh.min_damping,
            target: sh.target,
            extrapolate: sh.extrapolate,
        },
        refine,
        check_dt,
        lmi_margin: s.lmi_margin,
        actuator_lags: vec![0.0],
        max_feedthrough: None,
        graphs: Vec::new(),
        robust: Robust::None,
        domain,
        strict_start: s.strict_start,
    })
}

fn scenario(
    name: &str,
    s: &RawScenario,
    source: &str,
    n: usize,
    dof: usize,
    shape: &[Vector3<f64>],
) -> Result<Scenario> {
    let f = |x: &str| format!("scenarios.{name}.{x}");
    if !(s.duration.is_finite() && s.duration > 0.0) {
        return Err(CoreError::config(
            source,
            f("duration"),
            format!("must be finite and > 0, got {}", s.duration),
        ));
    }
    let sp = match &s.steering_point {
        Some(v) => {
            finite_vec(v, source, &f("steering_point"), Some(dof))?;
            vec3(v)
        }
        None => Vector3::zeros(),
    };
    let initial_positions = match &s.initial_positions {
        Some(rows) => rows3(rows, n, dof, source, &f("initial_positions"))?,
        None => shape.iter().map(|d| d + sp).collect(),
    };
    let initial_velocities = match &s.initial_velocities {
        Some(rows) => rows3(rows, n, dof, source, &f("initial_velocities"))?,
        None => vec![Vector3::zeros(); n],
    };
    let disturbances = match &s.disturbances {
        Some(d) => {
            if !d.start.is_finite() || d.start < 0.0 {
                return Err(CoreError::config(
                    source,
                    f("disturbances.start"),
                    "must be finite and >= 0",
                ));
            }
            Some((
                d.start,
                rows3(
                    &d.accelerations,
                    n,
                    dof,
                    source,
                    &f("disturbances.accelerations"),
                )?,
            ))
        }
        None => None,
    };
    let pilot = match &s.pilot {
        None => Pilot::Hold,
        Some(p) => {
            let count = [
                p.script.is_some(),
                p.steering_controller.is_some(),
                p.operator,
            ]
            .iter()
            .filter(|&&b| b)
            .count();
            if count > 1 {
                return Err(CoreError::config(
                    source,
                    f("pilot"),
                    "give at most one of `script`, `steering_controller`, `operator`",
                ));
            }
            if let Some(segs) = &p.script {
                let mut out = Vec::new();
                for (i, sg) in segs.iter().enumerate() {
                    let fs = f(&format!("pilot.script[{i}]"));
                    if !(sg.start.is_finite()
                        && sg.end.is_finite()
                        && sg.start >= 0.0
                        && sg.end > sg.start)
                    {
                        return Err(CoreError::config(
                            source,
                            fs,
                            format!("needs 0 <= start < end, got [{}, {})", sg.start, sg.end),
                        ));
                    }
                    let lin = sg.linear.clone().unwrap_or_default();
                    if !lin.is_empty() {
                        finite_vec(&lin, source, &format!("{fs}.linear"), Some(dof))?;
                    }
                    let ang = sg.angular.clone().unwrap_or_default();
                    if !ang.is_empty() {
                        finite_vec(&ang, source, &format!("{fs}.angular"), Some(3))?;
                        if dof < 3 && (ang[0] != 0.0 || ang[1] != 0.0) {
                            return Err(CoreError::config(source, format!("{fs}.angular"), "a formation with dof < 3 can only rotate about z: x and y must be 0"));
                        }
                        if dof == 1 && ang[2] != 0.0 {
                            return Err(CoreError::config(
                                source,
                                format!("{fs}.angular"),
                                "a 1-DOF formation cannot rotate",
                            ));
                        }
                    }
                    out.push(Segment {
                        start: sg.start,
                        end: sg.end,
                        linear: vec3(&lin),
                        angular: vec3(&ang),
                    });
                }
                Pilot::Script(out)
            } else if let Some(sc) = &p.steering_controller {
                let fs = f("pilot.steering_controller");
                finite_vec(&sc.num, source, &format!("{fs}.num"), None)?;
                finite_vec(&sc.den, source, &format!("{fs}.den"), None)?;
                finite_vec(&sc.reference, source, &format!("{fs}.reference"), Some(dof))?;
                check_tf_order(&sc.den, source, &format!("{fs}.den"))?;
                if sc.den.is_empty() || sc.den[0] == 0.0 || sc.num.len() > sc.den.len() {
                    return Err(CoreError::config(source, fs, "transfer function must be proper with a nonzero leading denominator coefficient"));
                }
                Pilot::Steering {
                    num: sc.num.clone(),
                    den: sc.den.clone(),
                    reference: vec3(&sc.reference),
                }
            } else if p.operator {
                Pilot::Operator
            } else {
                Pilot::Hold
            }
        }
    };
    let sensor_noise = match &s.sensor_noise {
        Some(nz) => {
            if !(nz.stddev.is_finite() && nz.stddev >= 0.0) {
                return Err(CoreError::config(
                    source,
                    f("sensor_noise.stddev"),
                    "must be finite and >= 0",
                ));
            }
            Some((nz.stddev, nz.seed))
        }
        None => None,
    };
    Ok(Scenario {
        name: name.to_string(),
        description: s.description.clone().unwrap_or_default(),
        duration: s.duration,
        initial_positions,
        initial_velocities,
        disturbances,
        pilot,
        sensor_noise,
    })
}

impl Gains {
    /// Parses and validates a gains file's text.
    pub fn from_yaml_str(text: &str, source: &str) -> Result<Self> {
        let raw: RawGains = parse_yaml(text, source)?;
        let law = match (&raw.controller, &raw.controller_discrete) {
            (Some(c), None) => ControlLaw::Continuous(state_space(c, source, "controller")?),
            (None, Some(d)) => ControlLaw::Discrete(discrete_state_space(d, source)?),
            (Some(_), Some(_)) => {
                return Err(CoreError::config(
                    source,
                    "controller",
                    "give exactly one of `controller` (continuous) and `controller_discrete`, not both",
                ))
            }
            (None, None) => {
                return Err(CoreError::config(
                    source,
                    "controller",
                    "missing: give `controller: {F, G, K, H}` (continuous) or `controller_discrete: {dt, Phi, Gamma, K, H}`",
                ))
            }
        };
        Ok(Gains {
            law,
            meta: raw.design.unwrap_or_default(),
            source: source.to_string(),
        })
    }

    /// The continuous controller, or an error naming the file when the gains are discrete
    /// (for the continuous-time analyses: poles, regions, the comparison).
    pub fn continuous(&self) -> Result<&Controller> {
        match &self.law {
            ControlLaw::Continuous(c) => Ok(c),
            ControlLaw::Discrete(d) => Err(CoreError::config(
                &self.source,
                "controller_discrete",
                format!(
                    "these gains are a discrete controller (dt = {} s); this needs a continuous `controller:`",
                    d.dt
                ),
            )),
        }
    }

    /// The discrete controller that runs `formation` at its `sample_time`: a continuous
    /// controller discretized exactly (ZOH), a discrete one as is, refused (naming both
    /// periods, this file and the formation file) when its `dt` is not the sample time.
    pub fn discrete_at(&self, formation: &Formation) -> Result<DiscreteController> {
        self.law
            .at_sample_time(formation.sample_time, &self.source)
            .map_err(|e| match e {
                CoreError::Config { file, field, msg } => CoreError::Config {
                    file,
                    field,
                    msg: format!("{msg} (formation file {})", formation.source),
                },
                other => other,
            })
    }

    /// Checks that the gains fit a formation (dimensions). Returns whether they are per-axis.
    pub fn check_dimensions(&self, formation: &Formation) -> Result<bool> {
        let n = self.law.dof();
        let c = Controller {
            f: DMatrix::zeros(1, 1),
            g: DMatrix::zeros(1, n),
            k: DMatrix::zeros(n, 1),
            h: DMatrix::zeros(n, n),
        };
        let field = match self.law {
            ControlLaw::Continuous(_) => "controller.H",
            ControlLaw::Discrete(_) => "controller_discrete.H",
        };
        crate::closed_loop::check_controller_dof(&c, formation.dof, &self.source).map_err(|e| {
            match e {
                CoreError::Config { msg, .. } => CoreError::config(
                    &self.source,
                    field,
                    format!("{msg} (formation file {})", formation.source),
                ),
                other => other,
            }
        })
    }

    /// Checks the graph fingerprint (if the gains carry one) against the formation's graph.
    pub fn check_fingerprint(&self, formation: &Formation) -> Result<()> {
        match &self.meta.graph_fingerprint {
            Some(fp) if *fp != formation.graph.fingerprint() => Err(CoreError::config(
                &self.source,
                "design.graph_fingerprint",
                format!(
                    "gains were designed for graph {fp}, but {} has graph {}: redesign the gains for this graph",
                    formation.source,
                    formation.graph.fingerprint()
                ),
            )),
            _ => Ok(()),
        }
    }

    /// Serialises gains (with metadata) as YAML: the controller's matrices one row per line in
    /// flow style (shortest round-trip decimal of each f64), then the `design:` metadata.
    pub fn to_yaml(controller: &Controller, meta: &GainsMeta) -> Result<String> {
        Self::yaml_with(
            "controller:\n",
            &[
                ("F", &controller.f),
                ("G", &controller.g),
                ("K", &controller.k),
                ("H", &controller.h),
            ],
            meta,
        )
    }

    /// As [`Gains::to_yaml`] for a discrete controller: `controller_discrete: {dt, Phi, Gamma,
    /// K, H}` (shortest round-trip decimals, so it parses back bit for bit).
    pub fn to_yaml_discrete(controller: &DiscreteController, meta: &GainsMeta) -> Result<String> {
        let head = format!("controller_discrete:\n  dt: {:?}\n", controller.dt);
        Self::yaml_with(
            &head,
            &[
                ("Phi", &controller.phi),
                ("Gamma", &controller.gamma),
                ("K", &controller.k),
                ("H", &controller.h),
            ],
            meta,
        )
    }

    fn yaml_with(head: &str, mats: &[(&str, &DMatrix<f64>)], meta: &GainsMeta) -> Result<String> {
        use std::fmt::Write;
        let mut out = String::from(head);
        for &(name, m) in mats {
            let _ = writeln!(out, "  {name}:");
            for i in 0..m.nrows() {
                let row: Vec<String> = (0..m.ncols())
                    .map(|j| format!("{:?}", m[(i, j)] + 0.0))
                    .collect();
                let _ = writeln!(out, "    - [{}]", row.join(", "));
            }
        }
        #[derive(Serialize)]
        struct Meta<'a> {
            design: &'a GainsMeta,
        }
        let meta = serde_yaml::to_string(&Meta { design: meta })
            .map_err(|e| CoreError::numerical("gains YAML", e.to_string()))?;
        out.push_str(&meta);
        Ok(out)
    }
}
