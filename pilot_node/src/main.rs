//! `pilot_node`: NOT IMPLEMENTED YET (skeleton). The ROS 2 runtime is tracked as its own issue; this
//! binary refuses to run rather than pretend to work.

const HELP: &str = "pilot_node: SKELETON, NOT IMPLEMENTED YET.
The ROS 2 runtime (agent_node, pilot_node, plant_sim) is not built yet; this binary does nothing
and exits with status 2. Use `synth_tool analyze` / `synth_tool synth` for the offline half.";

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{HELP}");
    } else {
        eprintln!("{HELP}");
    }
    std::process::exit(2);
}
