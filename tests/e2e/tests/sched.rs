//! Real-time scheduling (`--rt-priority P`, `formation_ros::sched`) end to end:
//! `run_formation.sh --rt-priority P` runs every thread of every node (the node's own, RustDDS's
//! event loop and discovery, the MCAP writer, the signal thread) under SCHED_FIFO at P, read
//! back from `/proc/PID/task/TID/stat` while the formation steps; a node the kernel refuses it
//! (no CAP_SYS_NICE) exits at start-up saying what it needs, and a priority out of range is a
//! usage error. What the policy does to the loop latency is a benchmark
//! (`scripts/bench_runtime.sh --only rt100 --only rt100fifo`), not asserted here.

use formation_e2e::{bins, in_netns, node, out_dir, root};

/// The priority the test asks for (any of 1..=99 would do; not the default's 0).
const PRIORITY: u32 = 7;

#[test]
fn rt_priority_runs_every_thread_of_every_node_under_sched_fifo() {
    let dir = out_dir("rt_priority");
    let script = root().join("launch_scripts/run_formation.sh");
    // the launch in the background; once the plant steps, every thread of every process in
    // logs/pids as "name comm rt_priority policy" (fields 40 and 41 of stat, counted from the
    // end: comm may hold spaces); then the launch's status
    let probe = format!(
        r#"set -u
out="{out}"
"{script}" --realtime --scenario sim1 --duration 3 --rt-priority {PRIORITY} --out "$out" &
launch=$!
for _ in $(seq 400); do
    grep -q "stepping on the wall clock" "$out/logs/plant_sim.log" 2>/dev/null && break
    sleep 0.05
done
sleep 0.5
while read -r name pid; do
    for t in /proc/"$pid"/task/*; do
        echo "THREAD $name $(tr ' ' _ <"$t/comm") $(awk '{{print $(NF-12), $(NF-11)}}' "$t/stat")"
    done
done <"$out/logs/pids"
wait $launch
echo "LAUNCH $?"
"#,
        out = dir.display(),
        script = script.display()
    );
    let o = in_netns(&["bash", "-c", &probe]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stdout.contains("LAUNCH 0"),
        "the run with --rt-priority {PRIORITY} failed:\n{stdout}\n{stderr}"
    );
    let threads: Vec<Vec<&str>> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("THREAD "))
        .map(|l| l.split_whitespace().collect())
        .collect();
    // plant_sim, the pilot and the four agents of sim1, each a main thread, RustDDS's event
    // loop and discovery threads and the signal thread at least
    let mut per_node = std::collections::BTreeMap::<&str, usize>::new();
    for t in &threads {
        assert_eq!(t.len(), 4, "unreadable line {t:?}");
        assert_eq!(
            (t[2], t[3]),
            (PRIORITY.to_string().as_str(), "1"),
            "thread {} of {} is not SCHED_FIFO (policy 1) at {PRIORITY} (rt_priority, policy): \
             {t:?}\n{stdout}",
            t[1],
            t[0]
        );
        *per_node.entry(t[0]).or_default() += 1;
    }
    let names: Vec<&str> = per_node.keys().copied().collect();
    assert_eq!(
        names,
        [
            "agent_1",
            "agent_2",
            "agent_3",
            "agent_4",
            "pilot",
            "plant_sim"
        ],
        "{stdout}"
    );
    for (name, n) in &per_node {
        assert!(*n >= 4, "{name}: only {n} threads seen:\n{stdout}");
    }
    let summary = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    assert!(summary.contains("\"completed\": true"), "{summary}");
}

#[test]
fn a_node_refused_sched_fifo_exits_at_start_up_saying_what_it_needs() {
    // root without CAP_SYS_NICE (dropped from the bounding set, so the exec'ed node has none)
    for (b, extra) in [
        ("agent_node", &["--agents", "all"][..]),
        ("pilot_node", &[][..]),
        ("plant_sim", &[][..]),
    ] {
        let path = bins().join(b);
        let mut cmd = vec![
            "setpriv",
            "--bounding-set",
            "-sys_nice",
            path.to_str().unwrap(),
            "--realtime",
            "--rt-priority",
            "5",
        ];
        cmd.extend_from_slice(extra);
        let o = in_netns(&cmd);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{b}: {stderr}");
        assert!(
            stderr.contains("rt_priority 5: cannot run under SCHED_FIFO: Operation not permitted")
                && stderr.contains("CAP_SYS_NICE"),
            "{b}: {stderr}"
        );
    }
    // out of range, from the command line and from a parameter
    let (code, stderr) = node("plant_sim", &["--realtime", "--rt-priority", "100"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("rt_priority (command line) must be 0 (the default scheduler) or a SCHED_FIFO priority 1..=99, got 100"),
        "{stderr}"
    );
    let (code, stderr) = node(
        "agent_node",
        &["--agents", "all", "--ros-args", "-p", "rt_priority:=-1"],
    );
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("rt_priority (-p) must be 0"), "{stderr}");
}
