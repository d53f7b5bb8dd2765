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

fn main() {
    if let Err(e) = run() {
        eprintln!("synth_tool: error: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Analyze {
            config,
            gains,
            json,
            dt,
        } => {
            let formation = load_formation(&config)?;
            let mut regions: Vec<(String, Region)> = Vec::new();
            let (controller, fingerprint) = match &gains {
                Some(g) => {
                    let gains = Gains::from_yaml_str(&read(g)?, &g.display().to_string())?;
                    gains.check_dimensions(&formation)?;
                    if let Some(r) = gains.meta.region {
                        regions.push((
                            "gains".into(),
                            Region::new(r.r, r.qc, r.rho, &gains.source, "design.region")?,
                        ));
                    }
                    (gains.controller, gains.meta.graph_fingerprint)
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
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", synth_tool::analysis::render_text(&report));
            }
            if report.fingerprint_matches == Some(false) {
                eprintln!("synth_tool: warning: the gains were designed for another graph (fingerprint differs)");
            }
            Ok(())
        }
    }
}
