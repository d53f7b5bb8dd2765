//! End-to-end tests over DDS. Every DDS process runs inside a private network namespace
//! (`tests/e2e/run.sh --netns`: `unshare -n`, `lo` with multicast), with the nodes also
//! restricted to loopback by the launch script (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST): no
//! DDS traffic can reach any other address. Needs root (as CI and the dev machines run).

use std::time::Instant;

use formation_e2e::{final_positions, launch, max_difference, node, out_dir, paper, reference_csv};

/// The `counters` of every `stopping; stats {...}` line of a log (one per agent).
fn exit_counters(log: &str) -> Vec<serde_json::Value> {
    log.lines()
        .filter_map(|l| l.split_once("stopping; stats "))
        .filter_map(|(_, json)| serde_json::from_str::<serde_json::Value>(json.trim()).ok())
        .map(|v| v["counters"].clone())
        .collect()
}

/// (1) and (6): the lockstep run of sim1 over DDS equals `formation_core::sim::simulate`, and
/// two runs (one process per agent, then all agents in one process) give identical bytes.
#[test]
fn lockstep_sim1_equals_in_process_simulation_and_is_reproducible() {
    let t = Instant::now();
    let a = launch(
        "sim1_k1",
        &["--scenario", "sim1", "--agents-per-process", "1"],
    );
    a.assert_ok();
    let reference = reference_csv("sim1");
    let csv = a.csv();
    let diff = max_difference(&csv, &reference);
    let s = a.summary();
    eprintln!(
        "e2e sim1: max |DDS - in-process| = {diff:e}, {} steps/s (N = 4, one process per agent)",
        s["steps_per_second"]
    );
    assert!(diff < 1e-9, "largest difference {diff}");
    assert_eq!(s["steps"], 2000);
    assert_eq!(s["completed"], true);
    check_recording(&a, &csv, 2000);

    let b = launch(
        "sim1_k4",
        &["--scenario", "sim1", "--agents-per-process", "4"],
    );
    b.assert_ok();
    eprintln!(
        "e2e sim1 (all agents in one process): {} steps/s",
        b.summary()["steps_per_second"]
    );
    assert!(
        csv.as_bytes() == b.csv().as_bytes(),
        "two lockstep runs differ (max difference {})",
        max_difference(&csv, &b.csv())
    );
    eprintln!(
        "e2e test sim1 + reproducibility: {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

/// The recording of a lockstep run of the paper's case (4 agents, 5 sensing edges, dof 2,
/// markers every 10 steps): every topic once per step, log times in order on the grid, every
/// odometry and command equal to the CSV, and the figures with one path per agent and edge.
fn check_recording(run: &formation_e2e::Run, csv: &str, steps: u64) {
    use formation_msgs::{AccelStamped, Odometry};
    use formation_ros::bag::decode_cdr;
    let (n, edges, dt_ns) = (4usize, 5usize, 10_000_000u64);
    let msgs = run.mcap_messages();
    let mut counts: std::collections::BTreeMap<&str, u64> = Default::default();
    let (_, rows) = formation_e2e::parse_csv(csv);
    let mut last = 0;
    for (topic, t, data) in &msgs {
        *counts.entry(topic.as_str()).or_default() += 1;
        assert!(
            *t >= last && t % dt_ns == 0,
            "{topic}: log time {t} after {last}"
        );
        last = *t;
        let k = (t / dt_ns) as usize;
        let agent = |suffix: &str| {
            topic
                .strip_prefix("/agent_")
                .and_then(|s| s.strip_suffix(suffix))
                .map(|i| i.parse::<usize>().unwrap())
        };
        if let Some(i) = agent("/odom") {
            let o: Odometry = decode_cdr(data).unwrap();
            let row = &rows[k * n + i - 1];
            assert_eq!(row[1] as usize, i);
            let p = &o.pose.pose.position;
            let v = &o.twist.twist.linear;
            assert_eq!(
                [p.x, p.y, v.x, v.y],
                [row[2], row[3], row[4], row[5]],
                "{topic} step {k}"
            );
        } else if let Some(i) = agent("/cmd_accel") {
            let a: AccelStamped = decode_cdr(data).unwrap();
            let row = &rows[k * n + i - 1];
            assert_eq!(
                [a.accel.linear.x, a.accel.linear.y],
                [row[6], row[7]],
                "{topic} step {k}"
            );
        }
    }
    let per_step = 3 + 2 * n + edges;
    for (topic, c) in &counts {
        let want = if *topic == "/formation/markers" {
            steps / 10 + 1
        } else if *topic == "/tf" {
            // tf_rate 20 Hz of simulated time: every 5th step
            steps / 5 + 1
        } else {
            steps + 1
        };
        assert_eq!(*c, want, "{topic}");
    }
    // the per-step topics, the markers and /tf
    assert_eq!(counts.len(), per_step + 2, "{counts:?}");
    let traj = run.svg("trajectories.svg");
    assert_eq!(traj.matches(r#"<path class="agent""#).count(), n);
    let errs = run.svg("formation_errors.svg");
    assert_eq!(errs.matches(r#"<path class="edge""#).count(), edges);
    let s = run.summary();
    // nobody subscribed to the viewer topics in this run: plant_sim recorded every odometry,
    // /clock, marker and /tf message above but wrote none of them to DDS
    // (formation_ros::matched)
    assert_eq!(
        s["counters"]["viewer_writes_without_subscriber"],
        (steps + 1) * (n as u64 + 1) + steps / 10 + 1 + steps / 5 + 1,
        "{s}"
    );
    eprintln!(
        "e2e recording: {} messages, {} bytes, {:.3} s writing",
        msgs.len(),
        s["recording"]["bytes"],
        s["recording"]["write_seconds"].as_f64().unwrap_or(f64::NAN)
    );
}

/// (2): sim2 for 60 s: the formation rejects the disturbances and the steering controller
/// brings the steering point back to (0, 0).
#[test]
fn sim2_rejects_disturbances_and_returns_to_the_origin() {
    let t = Instant::now();
    let r = launch(
        "sim2",
        &[
            "--scenario",
            "sim2",
            "--duration",
            "60",
            "--agents-per-process",
            "2",
        ],
    );
    r.assert_ok();
    let s = r.summary();
    let err = s["final_formation_error"].as_f64().unwrap();
    let sp: Vec<f64> = s["final_steering_point"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let sp_norm = (sp[0] * sp[0] + sp[1] * sp[1]).sqrt();
    eprintln!(
        "e2e sim2: final formation error {err:e} m, peak {}, final steering point {sp:?} (|.| = {sp_norm:e}), {} steps/s",
        s["peak_formation_error"], s["steps_per_second"]
    );
    assert_eq!(s["steps"], 6000);
    assert!(
        s["peak_formation_error"].as_f64().unwrap() > 0.1,
        "the disturbances did act"
    );
    assert!(err < 1e-3, "final formation error {err}");
    assert!(sp_norm < 1e-2, "final steering point {sp:?}");
    let diff = max_difference(&r.csv(), &reference_csv("sim2"));
    eprintln!("e2e sim2: max |DDS - in-process| = {diff:e}");
    assert!(diff < 1e-9, "{diff}");
    check_recording(&r, &r.csv(), 6000);
    eprintln!("e2e test sim2: {:.1} s", t.elapsed().as_secs_f64());
}

/// (3): the scripted quarter turn: the final relative positions are the shape turned by 90
/// degrees about z.
#[test]
fn rotate_turns_the_shape_by_a_quarter_turn() {
    let t = Instant::now();
    let r = launch(
        "rotate",
        &["--scenario", "rotate", "--agents-per-process", "4"],
    );
    r.assert_ok();
    let (f, _) = paper();
    let p = final_positions(&r.csv(), 2);
    let mut worst = 0.0f64;
    for i in 0..4 {
        for j in 0..4 {
            let d = f.shape[i] - f.shape[j];
            // R_z(90 deg) (dx, dy) = (-dy, dx)
            let want = [-d.y, d.x];
            let got = [p[i][0] - p[j][0], p[i][1] - p[j][1]];
            worst = worst.max(((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt());
        }
    }
    eprintln!("e2e rotate: largest error of the turned shape {worst:e} m");
    assert!(worst < 1e-3, "{worst}");
    eprintln!("e2e test rotate: {:.1} s", t.elapsed().as_secs_f64());
}

/// (4): a NaN measurement and a NaN steering point (plant_sim --inject-nan-at) and a NaN
/// steering command (pilot_node --inject-nan-at) are dropped and counted, and the run
/// completes — identical to the clean run, since nothing bad reached a controller.
#[test]
fn nan_inputs_are_dropped_counted_and_the_run_completes() {
    let t = Instant::now();
    let r = launch(
        "nan",
        &[
            "--scenario",
            "sim1",
            "--duration",
            "5",
            "--agents-per-process",
            "4",
            "--plant-args",
            "--inject-nan-at 100",
            "--pilot-args",
            "--inject-nan-at 200",
        ],
    );
    r.assert_ok();
    let s = r.summary();
    assert_eq!(s["counters"]["injected_nan"], 1, "{s}");
    let agents = r.log("agents_1-4");
    let pilot = r.log("pilot");
    // agent 1 measures agent 2 (the first edge): one NaN measurement dropped
    assert!(
        agents.contains("agent 1: dropped measurement delta_12 at step 100: non-finite"),
        "{agents}"
    );
    assert!(
        agents.contains("\"dropped_measurement_invalid\":1"),
        "{agents}"
    );
    // every agent dropped the NaN steering command of step 200
    assert_eq!(
        exit_counters(&agents)
            .iter()
            .filter(|c| c["dropped_steering_invalid"] == 1)
            .count(),
        4,
        "{agents}"
    );
    assert!(
        pilot.contains("dropped the steering point of step 100"),
        "{pilot}"
    );
    assert!(
        pilot.contains("\"dropped_steering_point_invalid\":1"),
        "{pilot}"
    );
    // nothing bad reached a controller: the run equals the clean one
    let reference = reference_csv("sim1");
    let n_rows = 1 + 501 * 4;
    let clean: String = reference
        .lines()
        .take(n_rows)
        .map(|l| format!("{l}\n"))
        .collect();
    let diff = max_difference(&r.csv(), &clean);
    assert!(diff < 1e-9, "{diff}");
    eprintln!("e2e test nan: {:.1} s", t.elapsed().as_secs_f64());
}

/// (5): bad configuration, bad gains and an unknown agent give a clear error naming the
/// file/field/agent and a non-zero exit status, before any DDS traffic.
#[test]
fn bad_config_gains_and_agent_index_are_refused_clearly() {
    let t = Instant::now();
    let dir = out_dir("bad_input");
    let root = formation_e2e::root();
    let cfg = root.join("config/paper_case.yaml");
    let cfg = cfg.to_str().unwrap();
    let gains = root.join("config/gains_paper.yaml");
    let gains = gains.to_str().unwrap();
    let text = std::fs::read_to_string(gains).unwrap();
    let fp = dir.join("gains_other_graph.yaml");
    std::fs::write(
        &fp,
        text.replace(
            "design:\n",
            "design:\n  graph_fingerprint: \"0000000000000000\"\n",
        ),
    )
    .unwrap();
    let dims = dir.join("gains_3dof.yaml");
    std::fs::write(
        &dims,
        "controller:\n  F: [[-1.0]]\n  G: [[1.0, 0.0, 0.0]]\n  K: [[1.0], [0.0], [0.0]]\n  H: [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]\n",
    )
    .unwrap();
    let bad_cfg = dir.join("bad_case.yaml");
    std::fs::write(
        &bad_cfg,
        std::fs::read_to_string(cfg)
            .unwrap()
            .replace("sample_time: 0.01", "sample_time: -0.01"),
    )
    .unwrap();
    let fp = fp.to_str().unwrap();
    let dims = dims.to_str().unwrap();
    let bad_cfg = bad_cfg.to_str().unwrap();
    // an output directory where run.mcap cannot be created (a directory of that name)
    let blocked = dir.join("blocked");
    std::fs::create_dir_all(blocked.join("run.mcap")).unwrap();
    let blocked = blocked.to_str().unwrap();
    let blocked_mcap = format!("{blocked}/run.mcap");
    let cases: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        (
            "agent_node",
            vec!["--config", "/nonexistent/formation.yaml", "--agent", "1"],
            vec!["/nonexistent/formation.yaml", "cannot read"],
        ),
        (
            "plant_sim",
            vec!["--config", "/nonexistent/formation.yaml"],
            vec!["/nonexistent/formation.yaml"],
        ),
        (
            "pilot_node",
            vec!["--config", bad_cfg],
            vec![bad_cfg, "sample_time"],
        ),
        (
            "agent_node",
            vec![
                "--config",
                cfg,
                "--gains",
                "/nonexistent/gains.yaml",
                "--agent",
                "1",
            ],
            vec!["/nonexistent/gains.yaml"],
        ),
        (
            "agent_node",
            vec!["--config", cfg, "--gains", fp, "--agent", "1"],
            vec![fp, "graph_fingerprint"],
        ),
        (
            "agent_node",
            vec!["--config", cfg, "--gains", dims, "--agent", "1"],
            vec![dims, "controller.H"],
        ),
        (
            "agent_node",
            vec!["--config", cfg, "--gains", gains, "--agent", "7"],
            vec!["agent 7", "1..=4"],
        ),
        (
            "agent_node",
            vec!["--config", cfg, "--gains", gains, "--agents", "3..9"],
            vec!["agent 5", "1..=4"],
        ),
        (
            "agent_node",
            vec!["--config", cfg, "--gains", gains],
            vec!["--agent"],
        ),
        (
            "plant_sim",
            vec!["--config", cfg, "--scenario", "nope"],
            vec!["nope", "sim1"],
        ),
        ("plant_sim", vec!["--bogus"], vec!["--bogus"]),
        (
            "plant_sim",
            vec!["--config", cfg, "--record-split", "-1"],
            vec!["record_split", "got -1"],
        ),
        (
            "plant_sim",
            vec!["--config", cfg, "--out", blocked],
            vec![&blocked_mcap, "cannot create"],
        ),
        (
            "pilot_node",
            vec!["--ros-args", "-p", "scenaro:=sim1"],
            vec!["scenaro"],
        ),
    ];
    for (bin, args, want) in cases {
        let (code, err) = node(bin, &args);
        assert_ne!(code, 0, "{bin} {args:?} succeeded");
        for w in want {
            assert!(err.contains(w), "{bin} {args:?}: error lacks `{w}`:\n{err}");
        }
        assert!(
            !err.contains("DDS domain"),
            "{bin} {args:?} opened DDS before failing:\n{err}"
        );
        eprintln!(
            "e2e bad input: {bin} {args:?} -> exit {code}: {}",
            err.lines().last().unwrap_or("")
        );
    }
    eprintln!("e2e test bad input: {:.1} s", t.elapsed().as_secs_f64());
}

/// A crashed node is named by the launch script, which stops everything and fails.
#[test]
fn launch_script_names_a_crashed_node() {
    let t = Instant::now();
    let r = launch(
        "crash",
        &[
            "--scenario",
            "sim1",
            "--agents-per-process",
            "4",
            "--agent-args",
            "--bogus-flag",
        ],
    );
    assert!(!r.output.status.success());
    let err = r.stderr();
    assert!(err.contains("node agents_1-4 exited"), "{err}");
    eprintln!("e2e test crash: {:.1} s", t.elapsed().as_secs_f64());
}

/// ROS 2 conventions on the real binaries: `-r __node:=`, `-r __ns:=`, `--params-file` in the
/// `node: ros__parameters:` format (selected by the remapped node name), `-p`, `--log-level`.
/// Every node is moved to `/fleet` by its own `-r __ns:=` (topics are relative names, so a
/// node moved alone would no longer meet the others).
#[test]
fn ros_args_rename_nodes_and_params_files_set_parameters() {
    let t = Instant::now();
    let dir = out_dir("ros_args_params");
    let p = dir.join("params.yaml");
    std::fs::write(
        &p,
        "/**:\n  ros__parameters:\n    use_sim_time: true\n/fleet/sim:\n  ros__parameters:\n    duration: 2.0\n    markers_every: 0\n",
    )
    .unwrap();
    let plant_args = format!(
        "--ros-args -r __node:=sim -r __ns:=/fleet --params-file {}",
        p.display()
    );
    let r = launch(
        "ros_args",
        &[
            "--scenario",
            "sim1",
            "--agents-per-process",
            "4",
            "--plant-args",
            &plant_args,
            "--pilot-args",
            "--ros-args -r __ns:=/fleet -p source:=scenario",
            "--agent-args",
            "--ros-args --log-level warn -r __ns:=/fleet",
        ],
    );
    r.assert_ok();
    assert_eq!(r.summary()["steps"], 200, "duration from the params file");
    let plant = r.log("plant_sim");
    assert!(plant.contains("] [fleet.sim]: "), "{plant}");
    let recorded: std::collections::BTreeSet<String> =
        r.mcap_messages().into_iter().map(|(t, _, _)| t).collect();
    assert!(
        recorded.contains("/fleet/agent_1/cmd_accel")
            && recorded.contains("/fleet/formation/steering")
            && recorded.contains("/clock"),
        "{recorded:?}"
    );
    assert!(plant.contains("markers_every=0"), "{plant}");
    assert!(r.log("pilot").contains("] [fleet.pilot]: "));
    assert!(!r.log("agents_1-4").contains("[INFO]"), "--log-level warn");
    eprintln!("e2e test ros-args: {:.1} s", t.elapsed().as_secs_f64());
}

/// Real-time mode: the plant steps on the wall clock holding the last commands, the agents
/// compute on each complete measurement set; the run completes at about 100 steps/s, and
/// missing or stale inputs are counted (the start-up transient before every node matched).
#[test]
fn realtime_mode_runs_on_the_wall_clock() {
    let t = Instant::now();
    let r = launch(
        "realtime",
        &[
            "--scenario",
            "sim1",
            "--duration",
            "3",
            "--realtime",
            "--agents-per-process",
            "4",
        ],
    );
    r.assert_ok();
    let s = r.summary();
    eprintln!("e2e realtime: {s}");
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["steps"], 300);
    let rate = s["steps_per_second"].as_f64().unwrap();
    assert!((80.0..=101.0).contains(&rate), "{rate} steps/s");
    // the formation still converges from the sim1 start (3.9 m error at t = 0)
    assert!(s["final_formation_error"].as_f64().unwrap() < 1.0, "{s}");
    let agents = r.log("agents_1-4");
    assert_eq!(agents.matches("stopping; stats").count(), 4, "{agents}");
    eprintln!("e2e test realtime: {:.1} s", t.elapsed().as_secs_f64());
}

/// SIGTERM (or Ctrl-C) to the launch script stops every node it started, and it says so.
#[test]
fn launch_script_stops_everything_when_interrupted() {
    let t = Instant::now();
    let dir = out_dir("interrupted");
    let script = formation_e2e::root().join("launch_scripts/run_formation.sh");
    let cmd = format!(
        "{} --scenario sim2 --agents-per-process 2 --out {} & P=$!; sleep 2; kill -TERM $P; wait $P; echo rc=$?",
        script.display(),
        dir.display()
    );
    let o = formation_e2e::in_netns(&["bash", "-c", &cmd]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stdout.contains("rc=130"), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("interrupted, stopping every node"),
        "{stderr}"
    );
    for name in ["agents_1-2", "agents_3-4", "pilot"] {
        let log = std::fs::read_to_string(dir.join("logs").join(format!("{name}.log"))).unwrap();
        assert!(
            log.contains("stopping; stats"),
            "{name} was not stopped cleanly:\n{log}"
        );
    }
    let plant = std::fs::read_to_string(dir.join("logs/plant_sim.log")).unwrap();
    assert!(plant.contains("interrupted at step"), "{plant}");
    // the recording and the figures were completed on the way out
    let run = formation_e2e::Run {
        dir: dir.clone(),
        output: o,
        seconds: 0.0,
    };
    let msgs = run.mcap_messages();
    let summary = run.summary();
    assert_eq!(summary["completed"], false);
    assert_eq!(
        summary["recording"]["messages"].as_u64(),
        Some(msgs.len() as u64)
    );
    assert!(!msgs.is_empty());
    for f in ["trajectories.svg", "formation_errors.svg", "positions.svg"] {
        assert!(run.svg(f).trim_end().ends_with("</svg>"), "{f}");
    }
    eprintln!("e2e test interrupted: {:.1} s", t.elapsed().as_secs_f64());
}

/// The nodes are on the ROS 2 graph (`ros_discovery_info`, what `ros2 node list` reads) and
/// serve their settings as read-only parameters (what `ros2 param list/get/set` call).
#[test]
fn nodes_are_on_the_graph_and_serve_their_parameters() {
    let t = Instant::now();
    let dir = out_dir("graph");
    let script = formation_e2e::root().join("launch_scripts/run_formation.sh");
    let probe = env!("CARGO_BIN_EXE_graph_probe");
    let cmd = format!(
        "{} --scenario sim1 --duration 600 --realtime --agents-per-process 2 --out {} >/dev/null 2>&1 & P=$!; \
         ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST FORMATION_PROBE_EXPECT=/agent_1,/agent_2,/agent_3,/agent_4,/pilot,/plant_sim {probe} 20 /plant_sim scenario duration; kill -TERM $P; wait $P",
        script.display(),
        dir.display()
    );
    let o = formation_e2e::in_netns(&["bash", "-c", &cmd]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| {
            panic!(
                "no probe output:\n{stdout}\n{}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    eprintln!("e2e graph: {v}");
    let nodes: Vec<&str> = v["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    for want in [
        "/agent_1",
        "/agent_2",
        "/agent_3",
        "/agent_4",
        "/pilot",
        "/plant_sim",
    ] {
        assert!(nodes.contains(&want), "{want} not on the graph: {nodes:?}");
    }
    let params: Vec<&str> = v["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    for want in ["config", "scenario", "duration", "realtime", "use_sim_time"] {
        assert!(params.contains(&want), "{want} not a parameter: {params:?}");
    }
    assert_eq!(v["values"]["scenario"], "sim1");
    assert_eq!(v["values"]["duration"], "600.0");
    // get_parameter_types / describe_parameters (ros2 param describe): string and double,
    // read-only, with the setting's help as description
    assert_eq!(v["types"], serde_json::json!([4, 3]), "{v}");
    let d = &v["descriptors"];
    assert_eq!(d[0]["name"], "scenario", "{v}");
    assert_eq!(d[0]["read_only"], true, "{v}");
    assert!(
        d[0]["description"].as_str().unwrap().contains("scenario"),
        "{v}"
    );
    assert_eq!(d[1]["type"], 3, "{v}");
    let loggers: Vec<&str> = v["rosout_loggers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    for want in ["agent_1", "pilot", "plant_sim"] {
        assert!(
            loggers.contains(&want),
            "{want} not logging to /rosout: {loggers:?}"
        );
    }
    assert_eq!(v["set"]["successful"], false);
    assert!(
        v["set"]["reason"].as_str().unwrap().contains("read-only"),
        "{v}"
    );
    eprintln!("e2e test graph: {:.1} s", t.elapsed().as_secs_f64());
}

/// An operator pilot (`--source operator`) applies the commands published on
/// `/formation/pilot/cmd`: a constant f^F = (0.3, 0) m/s^2 moves the steering point along +x
/// while the formation keeps its shape.
#[test]
fn operator_commands_steer_the_formation() {
    let t = Instant::now();
    let dir = out_dir("operator");
    let script = formation_e2e::root().join("launch_scripts/run_formation.sh");
    let op = env!("CARGO_BIN_EXE_operator_pub");
    let cmd = format!(
        "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST {op} 4 0.3 0 0 & {} --scenario sim1 --duration 4 --realtime \
         --agents-per-process 4 --pilot-args '--source operator' --out {}; rc=$?; wait; exit $rc",
        script.display(),
        dir.display()
    );
    let o = formation_e2e::in_netns(&["bash", "-c", &cmd]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let x0 = s["initial_steering_point"][0].as_f64().unwrap();
    let x1 = s["final_steering_point"][0].as_f64().unwrap();
    let y0 = s["initial_steering_point"][1].as_f64().unwrap();
    let y1 = s["final_steering_point"][1].as_f64().unwrap() - y0;
    eprintln!("e2e operator: steering point x {x0} -> {x1}, y moved {y1}; {s}");
    // 0.3 m/s^2 for most of 4 s: up to 2.4 m
    assert!(x1 - x0 > 0.5, "{s}");
    assert!(y1.abs() < 0.2, "{s}");
    eprintln!("e2e test operator: {:.1} s", t.elapsed().as_secs_f64());
}

/// Real time: when the pilot and one agent process stop in the middle of a run, the plant
/// holds agent 4's last command for `command_timeout`, then brakes it (counted per step), the
/// other agents replace the timed-out steering command (counted per step, said once each),
/// and the run completes.
#[test]
fn realtime_stale_inputs_are_detected_and_counted() {
    let t = Instant::now();
    let dir = out_dir("realtime_stale");
    let bin = formation_e2e::bins().display().to_string();
    let d = dir.display().to_string();
    let cmd = format!(
        "export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; \
         {bin}/agent_node --agents 1..3 --realtime > {d}/agents.log 2>&1 & A=$!; \
         {bin}/agent_node --agent 4 --realtime > {d}/agent4.log 2>&1 & B=$!; \
         {bin}/pilot_node --scenario sim1 --realtime > {d}/pilot.log 2>&1 & P=$!; \
         (sleep 2; kill -TERM $P $B) & \
         {bin}/plant_sim --scenario sim1 --duration 4 --realtime --out {d} > {d}/plant.log 2>&1; rc=$?; \
         kill -TERM $A; wait; exit $rc"
    );
    let o = formation_e2e::in_netns(&["bash", "-c", &cmd]);
    let plant = std::fs::read_to_string(dir.join("plant.log")).unwrap_or_default();
    assert!(o.status.success(), "{plant}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    eprintln!("e2e realtime stale: plant counters {}", s["counters"]);
    assert!(
        s["counters"]["command_timeout"].as_u64().unwrap_or(0) > 50,
        "{s}"
    );
    assert_eq!(
        plant.matches("the command of agent 4").count(),
        1,
        "{plant}"
    );
    assert!(plant.contains("braking it"), "{plant}");
    let agents = std::fs::read_to_string(dir.join("agents.log")).unwrap();
    assert_eq!(
        exit_counters(&agents)
            .iter()
            .filter(|c| c.get("steering_timeout").is_some())
            .count(),
        3,
        "{agents}"
    );
    assert_eq!(
        agents.matches("until the pilot returns").count(),
        3,
        "{agents}"
    );
    eprintln!(
        "e2e test realtime stale: {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

/// The 3-DOF formation of `config/formation_3d.yaml` (tetrahedron, the paper's SISO gains on
/// every axis) tumbling about changing axes over DDS: equal to the in-process simulation, and
/// the shape is kept.
#[test]
fn three_dof_tumble_over_dds_equals_in_process_simulation() {
    let t = Instant::now();
    let r = launch(
        "tumble_3d",
        &[
            "--config",
            "config/formation_3d.yaml",
            "--scenario",
            "tumble",
            "--agents-per-process",
            "4",
        ],
    );
    r.assert_ok();
    let root = formation_e2e::root();
    let f = formation_core::Formation::from_yaml_str(
        &std::fs::read_to_string(root.join("config/formation_3d.yaml")).unwrap(),
        "config/formation_3d.yaml",
    )
    .unwrap();
    let (_, g) = paper();
    let sc = f.scenario("tumble").unwrap().clone();
    let sim =
        formation_core::sim::simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
    let reference = formation_core::sim::trajectory_csv(&sim);
    let csv = r.csv();
    assert!(csv.starts_with("t,agent,px,py,pz,"), "3-DOF columns");
    let diff = max_difference(&csv, &reference);
    let err = r.summary()["final_formation_error"].as_f64().unwrap();
    eprintln!("e2e tumble_3d: max |DDS - in-process| = {diff:e}, final formation error {err:e} m");
    assert!(diff < 1e-9, "largest difference {diff}");
    assert!(err < 1e-3, "final formation error {err}");
    eprintln!("e2e test tumble_3d: {:.1} s", t.elapsed().as_secs_f64());
}
