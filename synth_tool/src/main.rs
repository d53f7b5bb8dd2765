//! `synth_tool`: analysis and synthesis of the shared formation controller.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use formation_core::{Formation, Gains, Region};

#[derive(Parser)]
#[command(
    name = "synth_tool",
    version,
    about = "Pole-region analysis and CCL synthesis of the shared formation controller"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Pole analysis of a gains file on a formation file.
    Analyze {
        /// Formation YAML (graph, shape, region).
        #[arg(long)]
        config: PathBuf,
        /// Gains YAML (`controller: {F, G, K, H}`); without it, the formation's initial controller.
        #[arg(long)]
        gains: Option<PathBuf>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Also check the sampled-data closed loop at this sample time (s).
        #[arg(long)]
        dt: Option<f64>,
        /// Margins of the sampled loops: whole periods and fraction of a period of command delay.
        #[arg(long)]
        delay_margin: bool,
        /// Largest actuator lag a' = (u - a)/tau keeping every loop stable (continuous, sampled).
        #[arg(long)]
        lag_margin: bool,
        /// Figures at this actuator lag, s (repeatable).
        #[arg(long = "lag", value_name = "TAU")]
        lags: Vec<f64>,
    },
    /// CCL pole-region synthesis configured by the formation file's `synthesis:` section.
    Synth {
        /// Formation YAML with `initial_controller`, `region` and `synthesis`.
        #[arg(long)]
        config: PathBuf,
        /// Gains YAML to write.
        #[arg(long)]
        out: PathBuf,
        /// Directory for the Markdown report and SVG figures.
        #[arg(long)]
        report: Option<PathBuf>,
        /// No progress lines on stderr.
        #[arg(long)]
        quiet: bool,
        /// LMI formulation: `modal` (default of the file) or `full`.
        #[arg(long)]
        formulation: Option<String>,
        /// Run the refinement stage after CCL.
        #[arg(long)]
        refine: bool,
        /// Damping floor kept by the refinement (implies --refine).
        #[arg(long)]
        min_damping: Option<f64>,
        /// Sample time of the sampled-data check (s); default: the file's. With --discrete: the
        /// design period (default: the formation's `sample_time`).
        #[arg(long)]
        dt: Option<f64>,
        /// Also write the run (history, statistics) as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Design the discrete controller (Phi, Gamma, K, H) of the sampled loop at --dt and
        /// certify the sampled loop (also `synthesis.domain: discrete`); writes
        /// `controller_discrete:`.
        #[arg(long)]
        discrete: bool,
        /// Refuse an initial controller that misses the initial region (default: start from
        /// the smallest region of the shaping family it satisfies).
        #[arg(long)]
        strict_start: bool,
    },
    /// The paper's comparison with Zhang and Chen (2017) (section 7, Figs. 7 and 9): runs a
    /// scenario with the gains and with the observer-based baseline, in process.
    Compare {
        /// Formation YAML (graph, shape, sample time, scenarios).
        #[arg(long)]
        config: PathBuf,
        /// Gains YAML (`controller: {F, G, K, H}`) of the paper's controller.
        #[arg(long)]
        gains: PathBuf,
        /// Scenario of the formation file (`sim1`, `sim2`, ...).
        #[arg(long)]
        scenario: String,
        /// Output directory: compare.json, compare_errors.svg, compare.csv.
        #[arg(long)]
        out: PathBuf,
    },
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

fn load_formation(path: &Path) -> Result<Formation> {
    Ok(Formation::from_yaml_str(
        &read(path)?,
        &path.display().to_string(),
    )?)
}

#[allow(clippy::too_many_arguments)]
fn synth_cmd(
    config: &Path,
    out: &Path,
    report: Option<&Path>,
    quiet: bool,
    formulation: Option<&str>,
    refine: bool,
    min_damping: Option<f64>,
    dt: Option<f64>,
    json: Option<&Path>,
    discrete: bool,
    strict_start: bool,
) -> Result<()> {
    use formation_core::config::Formulation;
    let formation = load_formation(config)?;
    let discrete = discrete
        || formation
            .synthesis
            .as_ref()
            .is_some_and(|s| s.domain == formation_core::config::Domain::Discrete);
    if discrete {
        return discrete_cmd(&formation, out, report, quiet, min_damping, dt, json);
    }
    let formulation = match formulation {
        None => None,
        Some("modal") => Some(Formulation::Modal),
        Some("full") => Some(Formulation::Full),
        Some(other) => anyhow::bail!("--formulation must be `modal` or `full`, got `{other}`"),
    };
    if let Some(z) = min_damping {
        anyhow::ensure!(
            (0.0..1.0).contains(&z),
            "--min-damping must be in [0, 1), got {z}"
        );
    }
    if let Some(dt) = dt {
        anyhow::ensure!(dt.is_finite() && dt > 0.0, "--dt must be > 0, got {dt}");
    }
    let ov = synth_tool::synth::Overrides {
        formulation,
        refine_min_damping: min_damping,
        refine,
        dt,
        strict_start,
    };
    let mut backend = synth_tool::lmi::Clarabel::default();
    let mut progress = |it: &synth_tool::ccl::Iteration| {
        if it.iteration == 0 && it.stage == synth_tool::status::Stage::Start {
            // the any-start region: one line, also with --quiet
            eprintln!("synth_tool: {}", it.solver_notes.join("; "));
            return;
        }
        if !quiet {
            eprintln!(
                "[{:>3}] {:<6} {:<8} r={:.3} qc={:.4} rho={:.4} sigma={:+.4}  dominant={:+.4} damping={:.4} |z|max={:.3} steps={} t={:.2}s{}",
                it.iteration,
                it.stage,
                if it.accepted { "accepted" } else { "rejected" },
                it.region[0],
                it.region[1],
                it.region[2],
                it.region[1] + it.region[2],
                it.dominant_pole_real,
                it.worst_damping,
                it.max_modulus,
                it.ccl_steps,
                it.elapsed,
                if it.solver_notes.is_empty() { String::new() } else { format!(" solver: {}", it.solver_notes.join(",")) }
            );
        }
    };
    let res = synth_tool::synth::synthesize(&formation, &ov, &mut backend, &mut progress)?;
    let text = synth_tool::output::gains_yaml(&formation, &res)?;
    std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
    if let Some(j) = json {
        std::fs::write(
            j,
            serde_json::to_string_pretty(&synth_tool::output::run_json(&res))?,
        )
        .with_context(|| format!("cannot write {}", j.display()))?;
    }
    if let Some(dir) = report {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let model = formation_core::FormationModel::new(&formation.graph)?;
        let init = formation
            .initial_controller
            .clone()
            .expect("synthesis checked it");
        let initial = formation_core::PoleAnalysis::new(model.formation_poles(&init)?, &init)?;
        synth_tool::report::write_report(dir, &formation, &res, &initial)?;
    }
    eprintln!("{}", synth_tool::output::summary(&res));
    if !res.certificate.certified {
        anyhow::bail!("the final controller could not be certified in {:?}; gains written to {} for inspection", res.certificate.region, out.display());
    }
    if let Some(target) = formation.synthesis.as_ref().and_then(|s| s.shaping.target) {
        if !res.ccl.target_reached && res.refine.is_none() {
            anyhow::bail!("specification not met: target {target} not reached ({}); best region reached: r = {}, qc = {}, rho = {} (sigma = {:.4}), written to {}", res.ccl.stop_reason, res.region.r(), res.region.qc(), res.region.rho(), res.region.sigma(), out.display());
        }
    }
    Ok(())
}

/// `analyze` of `controller_discrete:` gains: z-plane figures, ln(z)/dt, the certificate of the
/// gains' z region.
fn analyze_discrete_cmd(
    formation: &Formation,
    gains: &Gains,
    d: &formation_core::DiscreteController,
    json: bool,
    margin_opts: &synth_tool::margins::MarginOptions,
) -> Result<()> {
    let region = gains
        .meta
        .z_region
        .as_ref()
        .map(synth_tool::discrete::ZRegion::from_raw)
        .transpose()?;
    let a = synth_tool::discrete::analyze_discrete(formation, d, region.as_ref())?;
    // delay and lag margins and the steering loop, of the discrete controller as it runs
    let margins = synth_tool::margins::margins(formation, None, Some(d), margin_opts)?;
    if json {
        let mut v = serde_json::to_value(&a)?;
        v["margins"] = serde_json::to_value(&margins)?;
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", synth_tool::discrete::analysis_text(&a));
        print!("{}", synth_tool::margins::render_text(&margins));
    }
    if let Err(e) = gains.discrete_at(formation) {
        eprintln!("synth_tool: warning: {e}");
    }
    if let Err(e) = gains.check_fingerprint(formation) {
        eprintln!("synth_tool: warning: {e}");
    }
    Ok(())
}

/// `synth --discrete`: the sampled-loop design of `synth_tool::discrete`.
fn discrete_cmd(
    formation: &Formation,
    out: &Path,
    report: Option<&Path>,
    quiet: bool,
    min_damping: Option<f64>,
    dt: Option<f64>,
    json: Option<&Path>,
) -> Result<()> {
    if let Some(z) = min_damping {
        anyhow::ensure!(
            (0.0..1.0).contains(&z),
            "--min-damping must be in [0, 1), got {z}"
        );
    }
    if let Some(dt) = dt {
        anyhow::ensure!(dt.is_finite() && dt > 0.0, "--dt must be > 0, got {dt}");
    }
    let opts = synth_tool::discrete::DiscreteOptions {
        dt,
        min_damping,
        ..Default::default()
    };
    let mut backend = synth_tool::lmi::Clarabel::default();
    let mut progress = |it: &synth_tool::ccl::Iteration| {
        if !quiet {
            eprintln!(
                "[{:>3}] {:<8} {:<8} dominant={:+.4} damping={:.4} |s|max={:.3} t={:.2}s {}",
                it.iteration,
                it.stage,
                if it.accepted { "accepted" } else { "rejected" },
                it.dominant_pole_real,
                it.worst_damping,
                it.max_modulus,
                it.elapsed,
                it.solver_notes.join(",")
            );
        }
    };
    let res =
        synth_tool::discrete::synthesize_discrete(formation, &opts, &mut backend, &mut progress)?;
    let text = synth_tool::discrete::gains_yaml(formation, &res)?;
    std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
    if let Some(j) = json {
        let v = serde_json::json!({
            "dt": res.controller.dt,
            "certificate": res.certificate,
            "measured": {
                "dominant_pole_real": res.measured.0,
                "worst_damping": res.measured.1,
                "max_modulus": res.measured.2,
                "max_abs_z": res.max_abs_z,
                "phi_radius": res.phi_radius,
            },
            "poles_s": res.poles_s.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>(),
            "poles_z": res.poles_z.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>(),
            "history": res.refine.history,
            "refine_evaluations": res.refine.evaluations,
            "stop_reason": res.refine.stop_reason,
            "notes": res.notes,
            "seconds": res.seconds,
        });
        std::fs::write(j, serde_json::to_string_pretty(&v)?)
            .with_context(|| format!("cannot write {}", j.display()))?;
    }
    if let Some(dir) = report {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let p = dir.join("report.md");
        std::fs::write(&p, synth_tool::discrete::markdown_section(&res))
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    eprintln!("{}", synth_tool::discrete::summary(&res));
    if !res.certificate.certified {
        anyhow::bail!(
            "the sampled loop could not be certified in {:?}; gains written to {} for inspection",
            res.certificate.region,
            out.display()
        );
    }
    Ok(())
}

fn compare_cmd(config: &Path, gains: &Path, scenario: &str, out: &Path) -> Result<()> {
    let formation = load_formation(config)?;
    let gains = Gains::from_yaml_str(&read(gains)?, &gains.display().to_string())?;
    gains.check_dimensions(&formation)?;
    if let Err(e) = gains.check_fingerprint(&formation) {
        eprintln!("synth_tool: warning: {e}");
    }
    let sc = formation.scenario(scenario)?;
    let cmp = synth_tool::compare::compare(&formation, gains.continuous()?, sc)?;
    let json = synth_tool::compare::to_json(&cmp, &config.display().to_string(), &gains.source);
    synth_tool::compare::write(out, &cmp, &json, &formation.name)?;
    // the summary is informative only: a closed stdout (`| head`) is not an error
    use std::io::Write as _;
    let mut so = std::io::stdout().lock();
    let _ = write!(so, "{}", synth_tool::compare::summary(&cmp));
    let _ = writeln!(so, "written to {}", out.display());
    Ok(())
}

fn main() {
    // OpenBLAS spins a thread pool for the tiny dense products inside Clarabel's PSD cones,
    // which on this 2-core machine costs more system time than it saves. The variable is read
    // when the library loads, before main: re-execute once with it set unless the caller chose.
    if std::env::var_os("OPENBLAS_NUM_THREADS").is_none() {
        if let Ok(exe) = std::env::current_exe() {
            let status = std::process::Command::new(exe)
                .args(std::env::args_os().skip(1))
                .env("OPENBLAS_NUM_THREADS", "1")
                .status();
            match status {
                Ok(s) => std::process::exit(s.code().unwrap_or(1)),
                Err(e) => eprintln!(
                    "synth_tool: warning: could not re-execute with OPENBLAS_NUM_THREADS=1: {e}"
                ),
            }
        }
    }
    if let Err(e) = run() {
        eprintln!("synth_tool: error: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Compare {
            config,
            gains,
            scenario,
            out,
        } => compare_cmd(&config, &gains, &scenario, &out),
        Cmd::Synth {
            config,
            out,
            report,
            quiet,
            formulation,
            refine,
            min_damping,
            dt,
            json,
            discrete,
            strict_start,
        } => synth_cmd(
            &config,
            &out,
            report.as_deref(),
            quiet,
            formulation.as_deref(),
            refine,
            min_damping,
            dt,
            json.as_deref(),
            discrete,
            strict_start,
        ),
        Cmd::Analyze {
            config,
            gains,
            json,
            dt,
            delay_margin,
            lag_margin,
            lags,
        } => {
            let formation = load_formation(&config)?;
            let margin_opts = synth_tool::margins::MarginOptions {
                delay_margin,
                lag_margin,
                lags,
                dt,
            };
            let mut regions: Vec<(String, Region)> = Vec::new();
            let (controller, fingerprint) = match &gains {
                Some(g) => {
                    let gains = Gains::from_yaml_str(&read(g)?, &g.display().to_string())?;
                    gains.check_dimensions(&formation)?;
                    if let formation_core::ControlLaw::Discrete(d) = &gains.law {
                        return analyze_discrete_cmd(&formation, &gains, d, json, &margin_opts);
                    }
                    if let Some(r) = gains.meta.region {
                        regions.push((
                            "gains".into(),
                            Region::new(r.r, r.qc, r.rho, &gains.source, "design.region")?,
                        ));
                    }
                    (gains.continuous()?.clone(), gains.meta.graph_fingerprint)
                }
                None => {
                    let c = formation.initial_controller.clone().with_context(|| {
                        format!(
                            "{}: no --gains given and the formation has no `initial_controller`",
                            config.display()
                        )
                    })?;
                    (c, None)
                }
            };
            if let Some(r) = formation.region {
                regions.push(("formation".into(), r));
            }
            if let Some(dt) = dt {
                anyhow::ensure!(dt.is_finite() && dt > 0.0, "--dt must be > 0, got {dt}");
            }
            let report = synth_tool::analysis::analyze(
                &formation,
                &controller,
                &regions,
                fingerprint.as_deref(),
                dt,
            )?;
            let margins =
                synth_tool::margins::margins(&formation, Some(&controller), None, &margin_opts)?;
            if json {
                let mut v = serde_json::to_value(&report)?;
                v["margins"] = serde_json::to_value(&margins)?;
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{}", synth_tool::analysis::render_text(&report));
                print!("{}", synth_tool::margins::render_text(&margins));
            }
            if report.fingerprint_matches == Some(false) {
                eprintln!("synth_tool: warning: the gains were designed for another graph (fingerprint differs)");
            }
            Ok(())
        }
    }
}
