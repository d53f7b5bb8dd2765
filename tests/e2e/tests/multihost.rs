//! Many hosts (issue 9, part 1): one formation over three hosts, network namespaces joined by
//! veth pairs and a bridge inside one outer private namespace (`launch_scripts/run_multihost.sh`:
//! host A plant_sim + pilot, B agents 1-2, C agents 3-4, discovery by multicast over the
//! bridge; no route out of the outer namespace). Measured figures are printed (`--nocapture`).

use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

use formation_e2e::runlog::{
    brake_episodes, errors, least_error_before, line_from, log, number_after, recovered_at,
    sensor_gaps, summary, STALL_STEPS,
};
use formation_e2e::{bins, launch, out_dir, reference_csv, root};

fn multihost(name: &str, args: &[&str]) -> (Output, std::path::PathBuf) {
    let dir = out_dir(name);
    let _slot = formation_e2e::slot(args.contains(&"--realtime"));
    let t = Instant::now();
    let o = Command::new(root().join("launch_scripts/run_multihost.sh"))
        .current_dir(root())
        .env("FORMATION_BIN_DIR", bins())
        .env_remove("ROS_DOMAIN_ID")
        .args(args)
        .arg("--out")
        .arg(&dir)
        .output()
        .expect("run launch_scripts/run_multihost.sh");
    eprintln!("e2e {name}: {:.1} s", t.elapsed().as_secs_f64());
    assert!(
        o.status.success(),
        "run_multihost.sh failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr),
        log(&dir, "plant_sim")
    );
    (o, dir)
}

/// Each node's log says which host (network namespace) it was started on.
fn assert_hosts(dir: &Path) {
    for (node, host) in [
        ("plant_sim", "A"),
        ("pilot", "A"),
        ("agent_1", "B"),
        ("agent_2", "B"),
        ("agent_3", "C"),
        ("agent_4", "C"),
    ] {
        let text = log(dir, node);
        assert!(
            text.contains(&format!("run_multihost: node {node} on host {host}")),
            "{node} not on host {host}:\n{text}"
        );
        assert!(
            text.contains("discovery all interfaces"),
            "{node} must not be restricted to loopback"
        );
    }
}

#[test]
fn three_hosts_lockstep_sim1_is_byte_identical_to_one_host() {
    let (_, dir) = multihost("multihost_sim1", &["--scenario", "sim1"]);
    assert_hosts(&dir);
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv");
    let one = launch("multihost_sim1_one_host", &["--scenario", "sim1"]);
    one.assert_ok();
    let s = summary(&dir);
    eprintln!(
        "e2e multihost sim1: {} steps at {:.0} steps/s over three hosts, {} on one host",
        s.steps,
        s.steps_per_second,
        one.summary()["steps_per_second"]
    );
    assert_eq!(s.steps, 2000);
    assert!(
        csv.as_bytes() == one.csv().as_bytes(),
        "three hosts and one host differ"
    );
    assert!(
        csv == reference_csv("sim1"),
        "and both equal the simulation"
    );
}

/// Real time, sim2: host C's link is down for 2 s, 15 s into the run. Agents 3 and 4 (on C)
/// detect the stale sensors and steering command, the plant brakes them, agents 1 and 2 keep
/// computing every step, and after the link returns the formation recovers below 1 cm (held
/// for 1 s; machine stalls elsewhere in the run brake an agent for a step or two, and in sim2,
/// under constant disturbances, each such brake kicks the formation by about a centimetre).
#[test]
fn realtime_link_cut_of_one_host_is_detected_and_the_formation_recovers() {
    let (_, dir) = multihost(
        "multihost_cut",
        &[
            "--scenario",
            "sim2",
            "--duration",
            "45",
            "--realtime",
            "--cut",
            "C:15:2",
        ],
    );
    assert_hosts(&dir);
    let events = std::fs::read_to_string(dir.join("logs/link_events")).unwrap_or_default();
    assert!(
        events.contains("down C") && events.contains("up C"),
        "{events}"
    );
    let s = summary(&dir);
    assert!(s.completed, "{s:?}");
    let plant = log(&dir, "plant_sim");
    let dt = s.dt;
    // the cut is 15 s in, for 2 s: agents 3 and 4 (host C) braked for it, each its longest
    // brake episode; agents 1 and 2 (host B) never braked during it (a stall of this loaded
    // machine elsewhere in the run, a step or two of braking, is not the cut)
    let episodes = brake_episodes(&plant, s.steps as u64);
    let mut returned = 0;
    let mut braked_at = u64::MAX;
    for i in [3, 4] {
        let &(_, at, back) = episodes
            .iter()
            .filter(|e| e.0 == i)
            .max_by_key(|e| e.2 - e.1)
            .unwrap_or_else(|| panic!("agent {i} braked:\n{plant}"));
        assert!(
            (back - at) as f64 * dt >= 1.5 && (at as f64 * dt - 15.0).abs() < 1.0,
            "agent {i}: the cut's episode from {at} to {back}:\n{plant}"
        );
        braked_at = braked_at.min(at);
        returned = returned.max(back);
    }
    // (a stall: at most STALL_STEPS steps, where the cut is 200)
    for &(i, from, to) in episodes.iter().filter(|e| e.0 <= 2) {
        assert!(
            to + 20 <= braked_at || from >= returned + 20 || to - from <= STALL_STEPS,
            "agent {i} (host B) braked for the cut (steps {from}..{to}):\n{plant}"
        );
    }
    for i in [3, 4] {
        let a = log(&dir, &format!("agent_{i}"));
        assert!(
            line_from(&a, "silent for", "after step ", 1000).is_some(),
            "agent {i} detected its silent sensors:\n{a}"
        );
        assert!(
            line_from(&a, "steering command (step", "(step ", 1000).is_some(),
            "agent {i} detected the stale steering command:\n{a}"
        );
    }
    // agents 1 and 2 (host B) keep computing through the cut: no input of theirs goes stale
    // for it (a stall of the shared machine may silence one for a few steps, during the cut
    // or not: it says so again when the input returns, within STALL_STEPS), and every step
    // computed
    let window = braked_at.saturating_sub(20)..returned + 20;
    for i in [1, 2] {
        let a = log(&dir, &format!("agent_{i}"));
        let edges: std::collections::BTreeSet<&str> = a
            .lines()
            .filter_map(|l| l.split_once(": sensor ")?.1.split_once(" silent for"))
            .map(|(edge, _)| edge)
            .collect();
        for edge in edges {
            for (after, back) in sensor_gaps(&a, edge, s.steps as u64) {
                assert!(
                    !window.contains(&after) || back.is_some_and(|b| b <= after + STALL_STEPS),
                    "agent {i} (host B): sensor {edge} silent for the cut: after step {after}, back at {back:?}"
                );
            }
        }
        for line in a.lines().filter(|l| l.contains("steering command (step")) {
            let k = number_after(line, "(step ").unwrap_or(0);
            if window.contains(&k) {
                let back = line_from(&a, "following the pilot", "at step ", k).map(|(_, r)| r);
                assert!(
                    back.is_some_and(|r| r <= k + STALL_STEPS),
                    "agent {i} (host B): the steering command stale for the cut: {line} (back at {back:?})"
                );
            }
        }
        let steps = line_from(&a, "stopping; stats", "\"steps\":", 0)
            .map(|(_, k)| k)
            .unwrap_or(0);
        assert!(
            steps + 5 >= s.steps as u64,
            "agent {i} computed {steps} steps"
        );
    }
    let e = errors(&std::fs::read_to_string(dir.join("trajectory.csv")).unwrap());
    // converged before the cut: below 1 cm at some step of the 10 s before it (a stall's brake
    // shortly before the cut, logged as its own episode, kicks sim2's formation by a few cm
    // that decay with the dominant pole's 1.6 s: the CI run on 43def04 was 1.2 cm off in all
    // of the last 2 s); the cut's peak must dwarf the error it met
    let at_cut = e[braked_at as usize - 10].1;
    let before = least_error_before(&e, braked_at as usize - 10, 990);
    let peak = e[braked_at as usize..]
        .iter()
        .map(|x| x.1)
        .fold(0.0, f64::max);
    // back below 1 cm, and held there for 1 s
    let settled = recovered_at(&e, returned as usize, 0.01, 100).unwrap_or(e.len());
    let recovery = (settled as f64 - returned as f64) * dt;
    let others = episodes
        .iter()
        .filter(|e| e.2 <= braked_at || e.1 >= returned)
        .count();
    eprintln!(
        "e2e multihost link cut: host C braked from t = {:.2} s to {:.2} s ({} braked agent-steps); formation error {before:.2e} m at least in the 10 s before the cut, {at_cut:.2e} m at it, peak {peak:.3} m; below 1 cm again (for 1 s) {recovery:.2} s after the return; final {:.2e} m; {others} brake episodes of machine stalls elsewhere in the run",
        braked_at as f64 * dt,
        returned as f64 * dt,
        s.count("command_timeout"),
        s.final_formation_error
    );
    assert!(before < 0.01, "converged before the cut: {before}");
    assert!(
        peak > 0.01 && peak > 10.0 * at_cut,
        "the cut must disturb the formation: {at_cut} -> {peak}"
    );
    assert!(settled < e.len(), "recovered: {s:?}");
}
