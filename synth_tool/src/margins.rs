//! Robustness margins of the loops that run (issue 11): command delays, actuator lags, and the
//! pilot's steering loop. The figures `synth_tool analyze --delay-margin --lag-margin --lag T`
//! prints. All of them are *measured* from eigenvalues; none is a certificate.
//!
//! **Loops.** A loop here is a set of modes `lambda` (with multiplicity) and one controller:
//!
//! * the formation: the nonzero Laplacian eigenvalues and the shared controller (20)-(21) (the
//!   modal blocks `M(lambda)`, ARCHITECTURE.md);
//! * the pilot's steering loop (Simulation 2): the steering point `p^s = (gamma (x) I) p` obeys
//!   `p^s'' = f^F` (Theorem 1; the feedforward (9) passes `f^F` to every agent, and
//!   `sum gamma_i eta_i = 0`), and the pilot closes `f^F = G_steer(s) (reference - p^s)` per
//!   axis (`formation_core::pilot`). That is exactly the modal block of the one mode
//!   `lambda = -1` (eta = -p^s) with the controller `(A, B, C, D)` of `G_steer`'s realization.
//!   The agents' actuator lags and command delays act on `f^F` as on every command (the lag is
//!   linear and the same for every agent), so the steering loop sees the same delay and lag.
//!
//! **Sampled loop** (`formation_core::sampled::loop_block`), over a discrete controller
//! `(Phi, Gamma, K, H, dt)` (continuous gains are discretized exactly at dt): poles z, stable
//! iff `max |z| < 1`; figures in rad/s as `s = ln(z) / dt` (dominant `max Re s`, worst damping
//! `min -Re s / |s|`) beside `max |z|`. Poles at z = 0 (`|z| < 1e-12`, dead-beat delay states)
//! are left out of the rad/s figures.
//!
//! * **Delay margin, whole periods**: the largest d (up to [`MAX_DELAY_PERIODS`]) such that the
//!   loop with d periods of input delay is stable for every delay 0..=d (each augmented
//!   exactly: state `(p, v, xi, u_{k-1}, ..., u_{k-d})`).
//! * **Smallest destabilising fraction**: input delay `theta in (0, dt)` (the command computed
//!   at t_k takes effect at t_k + theta; `u_{k-1}` acts for the first theta seconds of each
//!   period, `u_k` for the rest, augmented exactly). Scanned on [`FRACTION_SCAN`] equal steps of
//!   `(0, dt)`, the first unstable step then bisected to `dt * 1e-6`; "none up to one period"
//!   when every step is stable.
//! * **Lag margin**: the largest tau such that the loop is stable for every lag in `[0, tau]`:
//!   tau scanned on [`LAG_SCAN`] geometric steps from [`LAG_MIN`] to [`LAG_MAX`] s, the first
//!   unstable step bisected to [`LAG_RESOLUTION`] s. Continuous (`closed_loop::modal_block_lag`)
//!   and sampled (plant `(p, v, a)`, `a' = (u - a) / tau`, ZOH-exact).

use formation_core::closed_loop::LaplacianMode;
use formation_core::config::Pilot;
use formation_core::lti::DiscreteController;
use formation_core::sampled::{loop_block, LoopSpec};
use formation_core::{linalg, Controller, Formation, FormationModel, C64};
use serde::Serialize;

use crate::error::{Result, SynthError};

/// Largest whole-period delay examined.
pub const MAX_DELAY_PERIODS: usize = 100;
/// Equal steps of `(0, dt)` scanned for the smallest destabilising fraction.
pub const FRACTION_SCAN: usize = 100;
/// Smallest lag of the scan, s.
pub const LAG_MIN: f64 = 1e-4;
/// Largest lag examined, s.
pub const LAG_MAX: f64 = 10.0;
/// Geometric steps of the lag scan from [`LAG_MIN`] to [`LAG_MAX`].
pub const LAG_SCAN: usize = 200;
/// Resolution of the lag margin's bisection, s.
pub const LAG_RESOLUTION: f64 = 1e-6;
/// The real-time input delay reported beside the margin (commands arrive 0.3-2 ms after the
/// measurements), s.
pub const REALTIME_DELAY: f64 = 0.002;

/// What to compute.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarginOptions {
    /// The delay margin, the smallest destabilising fraction, the figures at one period and at
    /// [`REALTIME_DELAY`].
    pub delay_margin: bool,
    /// The lag margins.
    pub lag_margin: bool,
    /// Lags (s) at which to report the figures.
    pub lags: Vec<f64>,
    /// Sample time of the sampled loop (s); default the formation's `sample_time` (a discrete
    /// controller's own dt wins and must agree when given).
    pub dt: Option<f64>,
}

/// Pole figures of one loop.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Figures {
    /// Largest real part, rad/s (sampled: of ln(z)/dt).
    pub dominant: f64,
    /// Smallest damping ratio `-Re s / |s|`.
    pub worst_damping: f64,
    /// Largest modulus: |s| (rad/s) continuous, |z| sampled.
    pub max_modulus: f64,
    /// Continuous: dominant < 0; sampled: max |z| < 1.
    pub stable: bool,
}

/// A margin found by scan and bisection.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Margin {
    /// The largest value for which the loop stays stable from 0 up to it (`None`: unstable
    /// already at 0); `Some(upper)` with `bounded == false` when stable up to the scan's upper
    /// end.
    pub value: Option<f64>,
    /// Whether an unstable value was found within the scan.
    pub bounded: bool,
    /// Resolution of `value` (bisection bracket width), in the same unit.
    pub resolution: f64,
}

/// Delay robustness of a sampled loop.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DelayReport {
    /// Largest d <= [`MAX_DELAY_PERIODS`] stable for every delay 0..=d (`None`: unstable at 0).
    pub periods: Option<usize>,
    /// Whether `periods` reached [`MAX_DELAY_PERIODS`] (the margin may be larger).
    pub periods_at_limit: bool,
    /// The smallest destabilising input delay theta in (0, dt), s (`None`: none up to one
    /// period on the scan).
    pub smallest_destabilising_fraction: Option<f64>,
    /// Its resolution, s.
    pub fraction_resolution: f64,
    /// Figures with one whole period of delay.
    pub at_one_period: Figures,
    /// Figures with [`REALTIME_DELAY`] of delay (`None` when it is not shorter than dt).
    pub at_realtime_delay: Option<Figures>,
}

/// Figures at one lag.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct LagFigures {
    /// tau, s.
    pub tau: f64,
    /// Continuous loop (when the controller is continuous).
    pub continuous: Option<Figures>,
    /// Sampled loop.
    pub sampled: Figures,
}

/// Everything about one loop.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LoopReport {
    /// `formation`, or `steering (scenario NAME)`.
    pub name: String,
    /// Number of poles of the loop (one axis for a per-axis controller).
    pub pole_count: usize,
    /// Continuous loop without lag (when the controller is continuous).
    pub continuous: Option<Figures>,
    /// Sampled loop without delay or lag.
    pub sampled: Figures,
    /// Delay robustness (with `--delay-margin`).
    pub delay: Option<DelayReport>,
    /// Continuous lag margin, s (with `--lag-margin`, continuous controller).
    pub lag_margin_continuous: Option<Margin>,
    /// Sampled lag margin, s (with `--lag-margin`).
    pub lag_margin_sampled: Option<Margin>,
    /// Figures at each `--lag`.
    pub lags: Vec<LagFigures>,
}

/// The `margins` object of `analyze --json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MarginsReport {
    /// Sample time of the sampled loops, s.
    pub dt: f64,
    /// The formation first, then every distinct steering loop of the scenarios.
    pub loops: Vec<LoopReport>,
}

/// One loop to examine: modes, the continuous controller (if any) and the discrete one.
#[derive(Debug, Clone)]
pub struct LoopModel {
    /// Name in the report.
    pub name: String,
    /// Modes (lambda, multiplicity).
    pub modes: Vec<LaplacianMode>,
    /// Continuous controller.
    pub continuous: Option<Controller>,
    /// The controller the sampled loop runs.
    pub discrete: DiscreteController,
}

/// Figures of continuous poles.
pub fn figures_s(poles: &[C64]) -> Figures {
    let mut f = Figures {
        dominant: f64::NEG_INFINITY,
        worst_damping: f64::INFINITY,
        max_modulus: 0.0,
        stable: true,
    };
    for s in poles {
        f.dominant = f.dominant.max(s.re);
        let m = s.norm();
        f.max_modulus = f.max_modulus.max(m);
        if m > 0.0 {
            f.worst_damping = f.worst_damping.min(-s.re / m);
        }
    }
    f.stable = f.dominant < 0.0;
    f
}

/// Figures of sampled poles z at `dt` (module documentation).
pub fn figures_z(z: &[C64], dt: f64) -> Figures {
    let max_z = z.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let s: Vec<C64> = z
        .iter()
        .filter(|z| z.norm() >= 1e-12)
        .map(|z| z.ln() / dt)
        .collect();
    let mut f = figures_s(&s);
    f.max_modulus = max_z;
    f.stable = max_z < 1.0;
    f
}

fn with_multiplicity(
    modes: &[LaplacianMode],
    mut block_ev: impl FnMut(C64) -> Result<Vec<C64>>,
) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for m in modes {
        let ev = block_ev(m.lambda)?;
        for _ in 0..m.multiplicity {
            out.extend_from_slice(&ev);
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

impl LoopModel {
    /// Continuous poles with lag tau (0: none). Requires the continuous controller.
    pub fn poles_s(&self, c: &Controller, tau: f64) -> Result<Vec<C64>> {
        with_multiplicity(&self.modes, |l| {
            Ok(linalg::eigenvalues(
                &formation_core::closed_loop::modal_block_lag(l, c, tau),
            )?)
        })
    }

    /// Sampled poles z of the loop `spec`.
    pub fn poles_z(&self, spec: &LoopSpec) -> Result<Vec<C64>> {
        with_multiplicity(&self.modes, |l| {
            Ok(linalg::eigenvalues(&loop_block(l, &self.discrete, spec)?)?)
        })
    }

    /// Sampled figures of the loop `spec`.
    pub fn sampled(&self, spec: &LoopSpec) -> Result<Figures> {
        Ok(figures_z(&self.poles_z(spec)?, self.discrete.dt))
    }

    fn sampled_stable(&self, spec: &LoopSpec) -> Result<bool> {
        Ok(self.sampled(spec)?.stable)
    }

    /// The delay robustness (module documentation).
    pub fn delay(&self) -> Result<DelayReport> {
        let dt = self.discrete.dt;
        let at = |d: usize, theta: f64| LoopSpec {
            delay_periods: d,
            fraction: theta,
            lag: 0.0,
        };
        let mut periods = None;
        for d in 0..=MAX_DELAY_PERIODS {
            if self.sampled_stable(&at(d, 0.0))? {
                periods = Some(d);
            } else {
                break;
            }
        }
        let stable_at = |theta: f64| self.sampled_stable(&at(0, theta));
        let resolution = dt * 1e-6;
        let mut fraction = None;
        if stable_at(0.0)? {
            let mut lo = 0.0;
            for j in 1..FRACTION_SCAN {
                let theta = dt * j as f64 / FRACTION_SCAN as f64;
                if !stable_at(theta)? {
                    fraction = Some(bisect(lo, theta, resolution, &stable_at)?);
                    break;
                }
                lo = theta;
            }
            // the end of the period is one whole period of delay
            if fraction.is_none() && !self.sampled_stable(&at(1, 0.0))? {
                let hi = dt * (1.0 - 1e-9);
                if !stable_at(hi)? {
                    fraction = Some(bisect(lo, hi, resolution, &stable_at)?);
                }
            }
        } else {
            fraction = Some(0.0);
        }
        Ok(DelayReport {
            periods,
            periods_at_limit: periods == Some(MAX_DELAY_PERIODS),
            smallest_destabilising_fraction: fraction,
            fraction_resolution: resolution,
            at_one_period: self.sampled(&at(1, 0.0))?,
            at_realtime_delay: if REALTIME_DELAY < dt {
                Some(self.sampled(&at(0, REALTIME_DELAY))?)
            } else {
                None
            },
        })
    }

    /// The lag margin of the continuous loop (`Some` with a continuous controller).
    pub fn lag_margin_continuous(&self) -> Result<Option<Margin>> {
        let Some(c) = &self.continuous else {
            return Ok(None);
        };
        let stable = |tau: f64| -> Result<bool> { Ok(figures_s(&self.poles_s(c, tau)?).stable) };
        lag_margin(&stable).map(Some)
    }

    /// The lag margin of the sampled loop.
    pub fn lag_margin_sampled(&self) -> Result<Margin> {
        let stable = |tau: f64| {
            self.sampled_stable(&LoopSpec {
                lag: tau,
                ..LoopSpec::default()
            })
        };
        lag_margin(&stable)
    }

    /// Figures at lag tau.
    pub fn at_lag(&self, tau: f64) -> Result<LagFigures> {
        Ok(LagFigures {
            tau,
            continuous: match &self.continuous {
                Some(c) => Some(figures_s(&self.poles_s(c, tau)?)),
                None => None,
            },
            sampled: self.sampled(&LoopSpec {
                lag: tau,
                ..LoopSpec::default()
            })?,
        })
    }

    /// Everything `opts` asks for about this loop.
    pub fn report(&self, opts: &MarginOptions) -> Result<LoopReport> {
        let pole_count = self.poles_z(&LoopSpec::default())?.len();
        Ok(LoopReport {
            name: self.name.clone(),
            pole_count,
            continuous: match &self.continuous {
                Some(c) => Some(figures_s(&self.poles_s(c, 0.0)?)),
                None => None,
            },
            sampled: self.sampled(&LoopSpec::default())?,
            delay: if opts.delay_margin {
                Some(self.delay()?)
            } else {
                None
            },
            lag_margin_continuous: if opts.lag_margin {
                self.lag_margin_continuous()?
            } else {
                None
            },
            lag_margin_sampled: if opts.lag_margin {
                Some(self.lag_margin_sampled()?)
            } else {
                None
            },
            lags: opts
                .lags
                .iter()
                .map(|&t| self.at_lag(t))
                .collect::<Result<_>>()?,
        })
    }
}

/// Largest stable point of `[lo, hi]` given `stable(lo)` and not `stable(hi)`, to `resolution`.
fn bisect(
    mut lo: f64,
    mut hi: f64,
    resolution: f64,
    stable: &dyn Fn(f64) -> Result<bool>,
) -> Result<f64> {
    while hi - lo > resolution {
        let mid = 0.5 * (lo + hi);
        if stable(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(hi)
}

fn lag_margin(stable: &dyn Fn(f64) -> Result<bool>) -> Result<Margin> {
    let none = Margin {
        value: None,
        bounded: true,
        resolution: LAG_RESOLUTION,
    };
    if !stable(0.0)? {
        return Ok(none);
    }
    let ratio = (LAG_MAX / LAG_MIN).powf(1.0 / (LAG_SCAN - 1) as f64);
    let mut lo = 0.0;
    for j in 0..LAG_SCAN {
        let tau = LAG_MIN * ratio.powi(j as i32);
        if !stable(tau)? {
            let mut lo = lo;
            let mut hi = tau;
            while hi - lo > LAG_RESOLUTION {
                let mid = 0.5 * (lo + hi);
                if stable(mid)? {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Ok(Margin {
                value: Some(lo),
                bounded: true,
                resolution: LAG_RESOLUTION,
            });
        }
        lo = tau;
    }
    Ok(Margin {
        value: Some(LAG_MAX),
        bounded: false,
        resolution: LAG_RESOLUTION,
    })
}

/// The continuous controller `(F, G, K, H) = (A, B, C, D)` of the steering controller `num/den`
/// (`formation_core::pilot::realize_tf`; SISO).
pub fn steering_controller(num: &[f64], den: &[f64]) -> Result<Controller> {
    let (a, b, c, d) = formation_core::pilot::realize_tf(num, den)?;
    Ok(Controller {
        f: a,
        g: b,
        k: c,
        h: nalgebra::DMatrix::from_element(1, 1, d),
    })
}

/// The loops of `formation` with the formation controller (`continuous`, or `discrete` when
/// the gains are discrete; continuous gains are discretized at the sample time): the formation
/// and every distinct steering controller of its scenarios (module documentation).
pub fn loops(
    formation: &Formation,
    continuous: Option<&Controller>,
    discrete: Option<&DiscreteController>,
    dt: Option<f64>,
) -> Result<Vec<LoopModel>> {
    let dt = match (discrete, dt) {
        (Some(d), Some(dt)) if d.dt != dt => {
            return Err(SynthError::Spec(format!(
                "--dt {dt} differs from the discrete gains' dt {}",
                d.dt
            )))
        }
        (Some(d), _) => d.dt,
        (None, Some(dt)) => dt,
        (None, None) => formation.sample_time,
    };
    let disc = match (discrete, continuous) {
        (Some(d), _) => d.clone(),
        (None, Some(c)) => c.discretize(dt)?,
        (None, None) => {
            return Err(SynthError::Spec(
                "margins: no controller given (continuous or discrete)".into(),
            ))
        }
    };
    let model = FormationModel::new(&formation.graph)?;
    let mut out = vec![LoopModel {
        name: "formation".into(),
        modes: model.modes.clone(),
        continuous: continuous.cloned(),
        discrete: disc,
    }];
    let mut seen: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    for (name, sc) in &formation.scenarios {
        if let Pilot::Steering { num, den, .. } = &sc.pilot {
            if seen.iter().any(|(n, d)| n == num && d == den) {
                continue;
            }
            seen.push((num.clone(), den.clone()));
            let c = steering_controller(num, den)?;
            out.push(LoopModel {
                name: format!("steering (scenario {name})"),
                modes: vec![LaplacianMode {
                    lambda: C64::new(-1.0, 0.0),
                    multiplicity: 1,
                }],
                discrete: c.discretize(dt)?,
                continuous: Some(c),
            });
        }
    }
    Ok(out)
}

/// The margins report of `formation` with its controller (see [`loops`]).
pub fn margins(
    formation: &Formation,
    continuous: Option<&Controller>,
    discrete: Option<&DiscreteController>,
    opts: &MarginOptions,
) -> Result<MarginsReport> {
    for &t in &opts.lags {
        if !(t.is_finite() && t >= 0.0) {
            return Err(SynthError::Spec(format!(
                "--lag must be finite and >= 0 s, got {t}"
            )));
        }
    }
    let loops = loops(formation, continuous, discrete, opts.dt)?;
    let dt = loops[0].discrete.dt;
    Ok(MarginsReport {
        dt,
        loops: loops
            .iter()
            .map(|l| l.report(opts))
            .collect::<Result<_>>()?,
    })
}

fn fig(f: &Figures, sampled: bool) -> String {
    format!(
        "dominant {:+.4} rad/s, worst damping {:.4}, max {} {:.4}{}",
        f.dominant,
        f.worst_damping,
        if sampled { "|z|" } else { "|s|" },
        f.max_modulus,
        if f.stable { "" } else { "  UNSTABLE" }
    )
}

fn margin_text(m: &Margin) -> String {
    match (m.value, m.bounded) {
        (None, _) => "none (unstable without lag)".into(),
        (Some(v), true) => format!("{v:.6} s (bisection to {:.0e} s)", m.resolution),
        (Some(v), false) => format!("stable for every lag up to {v} s (the scan's end)"),
    }
}

/// Human-readable rendering (printed after `analyze`'s own text).
pub fn render_text(r: &MarginsReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "margins (measured from eigenvalues, not certified; sampled loops at dt = {} s, figures ln(z)/dt):",
        r.dt
    );
    for l in &r.loops {
        let _ = writeln!(s, "  {} ({} poles):", l.name, l.pole_count);
        if let Some(c) = &l.continuous {
            let _ = writeln!(s, "    continuous: {}", fig(c, false));
        }
        let _ = writeln!(s, "    sampled:    {}", fig(&l.sampled, true));
        if let Some(d) = &l.delay {
            let _ = writeln!(
                s,
                "    delay margin: {}",
                match d.periods {
                    None => "none (unstable without delay)".to_string(),
                    Some(p) => format!(
                        "{p} whole period{} ({:.4} s){}",
                        if p == 1 { "" } else { "s" },
                        p as f64 * r.dt,
                        if d.periods_at_limit {
                            " or more (the limit examined)"
                        } else {
                            ""
                        }
                    ),
                }
            );
            let _ = writeln!(
                s,
                "    smallest destabilising fraction of one period: {}",
                match d.smallest_destabilising_fraction {
                    None => "none up to one period".to_string(),
                    Some(t) => format!(
                        "{:.6} s = {:.4} dt (to {:.0e} s)",
                        t,
                        t / r.dt,
                        d.fraction_resolution
                    ),
                }
            );
            let _ = writeln!(
                s,
                "    one period of delay: {}",
                fig(&d.at_one_period, true)
            );
            if let Some(f) = &d.at_realtime_delay {
                let _ = writeln!(
                    s,
                    "    {} ms of delay:       {}",
                    REALTIME_DELAY * 1e3,
                    fig(f, true)
                );
            }
        }
        if let Some(m) = &l.lag_margin_continuous {
            let _ = writeln!(s, "    lag margin, continuous: {}", margin_text(m));
        }
        if let Some(m) = &l.lag_margin_sampled {
            let _ = writeln!(s, "    lag margin, sampled:    {}", margin_text(m));
        }
        for lf in &l.lags {
            if let Some(c) = &lf.continuous {
                let _ = writeln!(s, "    lag {} s, continuous: {}", lf.tau, fig(c, false));
            }
            let _ = writeln!(
                s,
                "    lag {} s, sampled:    {}",
                lf.tau,
                fig(&lf.sampled, true)
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::{Formation, Gains};

    fn load(gains: &str) -> (Formation, Gains) {
        let dir = env!("CARGO_MANIFEST_DIR");
        let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
        let g = std::fs::read_to_string(format!("{dir}/../config/{gains}")).unwrap();
        (
            Formation::from_yaml_str(&f, "paper_case.yaml").unwrap(),
            Gains::from_yaml_str(&g, gains).unwrap(),
        )
    }

    /// The steering loop is the double integrator under G_steer: its continuous poles are the
    /// roots of s^2 den(s) + num(s) (here s^4 + 2 s^3 + 10 s^2 + 3 s + 0.2).
    #[test]
    fn steering_loop_poles_are_the_characteristic_polynomial_roots() {
        let (f, g) = load("gains_paper.yaml");
        let loops = loops(&f, Some(g.continuous().unwrap()), None, None).unwrap();
        let st = loops
            .iter()
            .find(|l| l.name.starts_with("steering"))
            .expect("sim2 has a steering controller");
        let c = st.continuous.as_ref().unwrap();
        let poles = st.poles_s(c, 0.0).unwrap();
        assert_eq!(poles.len(), 4);
        for s in &poles {
            let p = s.powi(4) + s.powi(3) * 2.0 + s.powi(2) * 10.0 + s * 3.0 + 0.2;
            assert!(p.norm() < 1e-9 * (1.0 + s.norm().powi(4)), "{s} {p}");
        }
    }

    /// The fractional delay's bounds: theta -> 0 is the undelayed loop and theta -> dt the loop
    /// one period late (their spectral radii agree; the fractional block has n more poles, at
    /// or near 0).
    #[test]
    fn fractional_delay_joins_the_whole_periods() {
        let (f, g) = load("gains_paper.yaml");
        let l = &loops(&f, Some(g.continuous().unwrap()), None, None).unwrap()[0];
        let dt = l.discrete.dt;
        let r = |spec: LoopSpec| l.sampled(&spec).unwrap().max_modulus;
        let frac = |theta: f64| {
            r(LoopSpec {
                fraction: theta,
                ..LoopSpec::default()
            })
        };
        let whole = |d: usize| {
            r(LoopSpec {
                delay_periods: d,
                ..LoopSpec::default()
            })
        };
        assert!((frac(1e-9 * dt) - whole(0)).abs() < 1e-6);
        assert!((frac(dt * (1.0 - 1e-9)) - whole(1)).abs() < 1e-6);
        assert!(whole(0) < frac(0.5 * dt) && frac(0.5 * dt) < whole(1));
    }

    /// The sampled lag loop converges to the continuous one as dt -> 0, and the lag margins
    /// bracket a change of stability.
    #[test]
    fn sampled_lag_converges_and_the_margin_brackets_the_change() {
        let (f, g) = load("gains_paper.yaml");
        let fine = &loops(&f, Some(g.continuous().unwrap()), None, Some(1e-4)).unwrap()[0];
        let c = fine.continuous.clone().unwrap();
        let cont = figures_s(&fine.poles_s(&c, 0.1).unwrap());
        let samp = fine.at_lag(0.1).unwrap().sampled;
        assert!(
            (cont.dominant - samp.dominant).abs() < 1e-3,
            "{cont:?} {samp:?}"
        );
        let l = &loops(&f, Some(g.continuous().unwrap()), None, None).unwrap()[0];
        let m = l.lag_margin_continuous().unwrap().unwrap();
        let tau = m.value.unwrap();
        assert!(m.bounded && tau > 0.1, "{m:?}");
        assert!(l.at_lag(tau).unwrap().continuous.unwrap().stable);
        assert!(
            !l.at_lag(tau + 2.0 * m.resolution)
                .unwrap()
                .continuous
                .unwrap()
                .stable
        );
    }

    /// A discrete controller gives the same sampled figures as the continuous one it came from.
    #[test]
    fn discrete_gains_give_the_same_sampled_figures() {
        let (f, g) = load("gains_paper.yaml");
        let d = g.continuous().unwrap().discretize(f.sample_time).unwrap();
        let opts = MarginOptions {
            delay_margin: true,
            lag_margin: false,
            lags: vec![0.05],
            dt: None,
        };
        let a = margins(&f, Some(g.continuous().unwrap()), None, &opts).unwrap();
        let b = margins(&f, None, Some(&d), &opts).unwrap();
        assert_eq!(a.loops[0].sampled, b.loops[0].sampled);
        assert_eq!(a.loops[0].delay, b.loops[0].delay);
        assert_eq!(a.loops[0].lags[0].sampled, b.loops[0].lags[0].sampled);
        assert!(b.loops[0].continuous.is_none());
        assert!(margins(
            &f,
            None,
            Some(&d),
            &MarginOptions {
                dt: Some(0.02),
                ..opts
            }
        )
        .is_err());
    }
}
