//! Prints `robust::markdown_section` for a formation file and a gains file: the figures over
//! the formation's set of graphs and lags and the peak |u| of every scenario.
//!
//! `cargo run --release -p synth_tool --example set_figures -- FORMATION.yaml GAINS.yaml`

use formation_core::{Formation, Gains};
use synth_tool::robust;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: set_figures FORMATION.yaml GAINS.yaml");
        std::process::exit(2);
    }
    let run = || -> Result<String, Box<dyn std::error::Error>> {
        let f = Formation::from_yaml_str(&std::fs::read_to_string(&args[1])?, &args[1])?;
        let g = Gains::from_yaml_str(&std::fs::read_to_string(&args[2])?, &args[2])?;
        let c = g.continuous()?.clone();
        let set = robust::BlockSet::from_formation(&f)?;
        let report = (!set.is_plain())
            .then(|| robust::analyze_set(&set, &c, &f.shape))
            .transpose()?;
        let peaks = robust::peak_commands(&f, &c)?;
        Ok(robust::markdown_section(
            report.as_ref(),
            f.synthesis.as_ref().and_then(|s| s.max_feedthrough),
            synth_tool::lmi::feedthrough_norm(&c.h),
            &peaks,
        ))
    };
    match run() {
        Ok(s) => print!("{s}"),
        Err(e) => {
            eprintln!("set_figures: {e}");
            std::process::exit(1);
        }
    }
}
