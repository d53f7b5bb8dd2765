//! Fault injection over DDS (ARCHITECTURE.md, "Fault policies"): a restarted agent in lockstep
//! and in real time, a stopped plant, a pilot outage, a silent sensor, a second steering
//! publisher, delayed commands. Every run is inside a private network namespace (`tests/e2e/run.sh --netns`), the
//! nodes restricted to loopback by the launch script. The rules themselves are unit-tested in
//! `formation_ros::machine` with a simulated clock; these runs show them end to end. Measured
//! figures (recovery times, drifts) are printed (`--nocapture`).

use std::time::Instant;

use formation_core::sim::{simulate_with, trajectory_csv, SimOptions};
use formation_e2e::runlog::{
    accounted_brake_episodes, errors, least_error_before, line_from, line_with, log, number_after,
    own_period_rewinds, recovered_at, sensor_gaps, summary, STALL_STEPS,
};
use formation_e2e::{launch, max_difference, paper, root};

/// Runs `body` (bash) in a private network namespace with `$BIN` (the node binaries),
/// `$SCRIPT` (run_formation.sh), `$OUT` (a fresh output directory) and `$PROBE` (diag_probe).
fn script(name: &str, body: &str) -> (std::process::Output, std::path::PathBuf) {
    let dir = formation_e2e::out_dir(name);
    let cmd = format!(
        "export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; BIN={bin}; SCRIPT={script}; OUT={out}; PROBE={probe}; \
         wait_stepping() {{ for i in $(seq 300); do grep -q 'stepping on the wall clock' $OUT/logs/plant_sim.log 2>/dev/null && return 0; sleep 0.05; done; return 1; }}; \
         pid_of() {{ awk -v n=\"$1\" '$1==n{{print $2}}' $OUT/logs/pids; }}; {body}",
        bin = formation_e2e::bins().display(),
        script = root().join("launch_scripts/run_formation.sh").display(),
        out = dir.display(),
        probe = env!("CARGO_BIN_EXE_diag_probe"),
    );
    let t = Instant::now();
    let o = formation_e2e::in_netns(&["bash", "-c", &cmd]);
    eprintln!("e2e {name}: {:.1} s", t.elapsed().as_secs_f64());
    (o, dir)
}

/// Lockstep: agent 3's process exits at step 500 before publishing it; `--respawn` starts it
/// again; the plant waits; the new process joins at step 500 with xi = 0. The run equals the
/// in-process simulation with agent 3's state reset before step 500 — and, with agents 3 and 4
/// in one process, with both reset.
#[test]
fn lockstep_restarted_agent_rejoins_with_state_zero_as_the_simulation_says() {
    let t = Instant::now();
    let (f, g) = paper();
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 10.0;
    for (k, process, resets) in [
        ("1", "agent_3", vec![(500, 2)]),
        ("2", "agents_3-4", vec![(500, 2), (500, 3)]),
    ] {
        let r = launch(
            &format!("restart_lockstep_k{k}"),
            &[
                "--scenario",
                "sim1",
                "--duration",
                "10",
                "--agents-per-process",
                k,
                "--respawn",
                "--respawn-delay",
                "0.2",
                "--agent-args",
                "--exit-at 3@500",
            ],
        );
        r.assert_ok();
        let reference = simulate_with(
            &f,
            g.continuous().unwrap(),
            &sc,
            f.sample_time,
            &SimOptions {
                resets: resets.clone(),
                ..SimOptions::default()
            },
        )
        .unwrap();
        let diff = max_difference(&r.csv(), &trajectory_csv(&reference));
        let plain =
            formation_core::sim::simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
        let moved = max_difference(&r.csv(), &trajectory_csv(&plain));
        let l = r.log(process);
        eprintln!(
            "e2e restart lockstep ({process}): max |DDS - simulation with resets {resets:?}| = {diff:e}; differs from the run without restart by {moved:.3e}; {}",
            line_with(&l, "joining the lockstep").unwrap_or("no join line")
        );
        assert!(diff < 1e-9, "{diff}");
        assert!(moved > 1e-6, "the restart must change the run");
        assert!(l.contains("exiting at step 500"), "{l}");
        assert!(l.contains("=== respawn 1 of"), "{l}");
        assert!(l.contains("joining the lockstep at step 500"), "{l}");
        assert!(r
            .stderr()
            .contains(&format!("node {process} exited (status 3)")));
        assert!(summary(&r.dir).completed);
    }
    eprintln!(
        "e2e test restart lockstep: {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

/// Real time, sim2: agent 3 is killed (SIGKILL) 20 s into the run and respawned 1 s later.
/// The plant holds its last command for command_timeout, then brakes it; the new process starts
/// from xi = 0 and rejoins; the formation error returns below 1 cm (and stays there for 1 s).
/// The run lasts 38 s: 6.9 s of recovery after the return in a quiet run, 13.4 s with node
/// processes stopped for 60-150 ms every 1.5-4 s (each stop a short brake episode).
#[test]
fn realtime_killed_agent_is_braked_then_rejoins_and_the_formation_recovers() {
    let (o, dir) = script(
        "kill_realtime",
        "$SCRIPT --scenario sim2 --duration 38 --realtime --respawn --respawn-delay 1 --out $OUT & L=$!; \
         wait_stepping || exit 9; sleep 20; kill -KILL $(pid_of agent_3); wait $L",
    );
    let plant = log(&dir, "plant_sim");
    assert!(
        o.status.success(),
        "{}\n{plant}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&dir);
    assert!(s.completed, "{s:?}");
    // every brake episode the plant logged: the kill's (agent 3, 20 s into the run, out for
    // the respawn delay of 1 s and its start-up), and any an agent's stall on this loaded
    // machine caused (a few steps each); every braked agent-step is in one of them
    let dt = s.dt;
    let episodes = accounted_brake_episodes(&plant, &s);
    let braked = s.count("command_timeout");
    let kill = *episodes
        .iter()
        .filter(|e| e.0 == 3)
        .max_by_key(|e| e.2 - e.1)
        .expect("agent 3 braked");
    let (_, braked_at, returned) = kill;
    assert!(
        (returned - braked_at) as f64 * dt >= 1.0 && braked_at as f64 * dt > 15.0,
        "the kill's episode is the longest of agent 3: {episodes:?}"
    );
    let (brake, _) = line_from(&plant, "the command of agent 3", "old at step ", braked_at)
        .expect("braking said");
    let last = number_after(brake, "(step ").unwrap();
    let (back, _) =
        line_from(&plant, "agent 3 commands again", "at step ", braked_at).expect("release said");
    // held for command_timeout (5 periods), braked from the next step on
    assert!(braked_at - last == 6, "{brake} / {back}");
    let others: Vec<_> = episodes.iter().filter(|e| **e != kill).collect();
    let e = errors(&std::fs::read_to_string(dir.join("trajectory.csv")).unwrap());
    let at = |k: u64| e[k as usize];
    // converged before the kill: below 1 cm at some step of the 10 s before it
    let before = least_error_before(&e, last as usize, 1000);
    let at_kill = at(last).1;
    let peak = e[last as usize..].iter().map(|x| x.1).fold(0.0, f64::max);
    // back below 1 cm, and held there for 1 s
    let settled = recovered_at(&e, returned as usize, 0.01, 100).unwrap_or(e.len());
    let recovery = settled as f64 * dt - returned as f64 * dt;
    let drift = e[last as usize..]
        .iter()
        .map(|x| (x.2[0] - at(last).2[0]).hypot(x.2[1] - at(last).2[1]))
        .fold(0.0, f64::max);
    eprintln!(
        "e2e kill realtime: last command of agent 3 at t = {:.2} s, braked from {:.2} s, commands again at {:.2} s (outage {:.2} s, {braked} braked agent-steps in all, other episodes (agent, from, to) {others:?}); formation error {before:.2e} m at least in the 10 s before, {at_kill:.2e} m at the kill, peak {peak:.3} m after; below 1 cm again {recovery:.2} s after the return (t = {:.2} s); steering point moved {drift:.3} m at most, final steering point error {:.3e} m",
        last as f64 * dt,
        braked_at as f64 * dt,
        returned as f64 * dt,
        (returned - last) as f64 * dt,
        settled as f64 * dt,
        s.final_steering_point_error
    );
    assert!(before < 0.01, "converged before the kill: {before}");
    assert!(
        peak > 0.01 && peak > 10.0 * at_kill,
        "the kill must disturb the formation: {at_kill} -> {peak}"
    );
    assert!(settled < e.len(), "recovered before the end: {s:?}");
    let agent = log(&dir, "agent_3");
    assert!(agent.contains("=== respawn 1 of agent_3"), "{agent}");
}

/// Real time, sim2: plant_sim is stopped (SIGSTOP) for 0.7 s 20 s into the run, as a loaded
/// machine or a debugger stalls one process, and continued. Two things must hold afterwards:
/// the plant's DDS participant lives on (its event loop used to end on the EINTR that
/// epoll_wait returns after a stop, vendor/README.md patch 7: the plant then stepped on deaf
/// and mute, every agent braked to the end), and every agent, whose own period ran ~70 steps
/// ahead of the stopped plant, follows the plant's steps again at once (before, it waited for
/// the plant to catch up and was braked for as long as the stop). The formation recovers.
#[test]
fn realtime_stopped_plant_is_followed_again_at_once() {
    let (o, dir) = script(
        "stopped_plant",
        "$SCRIPT --scenario sim2 --duration 30 --realtime --out $OUT & L=$!; \
         wait_stepping || exit 9; sleep 20; P=$(pid_of plant_sim); kill -STOP $P; sleep 0.7; kill -CONT $P; wait $L",
    );
    let plant = log(&dir, "plant_sim");
    assert!(
        o.status.success(),
        "{}\n{plant}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&dir);
    assert!(s.completed, "{s:?}");
    let dt = s.dt;
    let mut resumed = Vec::new();
    for i in 1..=4 {
        let agent = log(&dir, &format!("agent_{i}"));
        // every rewind the agent logged (a stall of the loaded machine may add a short one):
        // the stop's is the one furthest behind the own period
        let rewinds = own_period_rewinds(&agent, i);
        let &(k, own) = rewinds
            .iter()
            .max_by_key(|(k, own)| own - k)
            .unwrap_or_else(|| {
                panic!("agent {i} said where it followed the plant again:\n{agent}")
            });
        // the own period ran on for the stop (0.7 s = 70 steps; at least 30 on a loaded machine)
        assert!(own >= k + 30, "agent {i}: {rewinds:?}");
        assert!(
            agent.contains(&format!("\"own_period_rewound\":{}", rewinds.len())),
            "agent {i} counted each rewind: {agent}"
        );
        resumed.push(k);
    }
    let k = *resumed.iter().min().unwrap();
    // the plant commands every agent again within a stall's few steps of its return: no brake
    // episode longer than that, and none that ends after the run (a deaf plant brakes to the end)
    let episodes = accounted_brake_episodes(&plant, &s);
    assert!(
        episodes
            .iter()
            .all(|&(_, from, to)| to - from <= STALL_STEPS),
        "every brake episode is stall-length: {episodes:?}"
    );
    let e = errors(&std::fs::read_to_string(dir.join("trajectory.csv")).unwrap());
    // converged before the stop: below 1 cm at some step of the 10 s before it
    let before = least_error_before(&e, k as usize, 1000);
    let peak = e[k as usize..].iter().map(|x| x.1).fold(0.0, f64::max);
    let settled = recovered_at(&e, k as usize, 0.01, 100);
    eprintln!(
        "e2e stopped plant: resumed at step {k} (t = {:.2} s), agents followed again at steps {resumed:?}; brake episodes {episodes:?}; formation error {before:.2e} m before, peak {peak:.3e} m after, below 1 cm for 1 s from {:?} s",
        k as f64 * dt,
        settled.map(|x| x as f64 * dt)
    );
    assert!(before < 0.01, "converged before the stop: {before}");
    assert!(settled.is_some(), "recovered before the end");
}

/// Real time, sim2: the pilot is killed at t = 5 s and respawned 3 s later. The agents notice
/// the stale steering command after steering_timeout, hold the shape with f^F = tau^F = 0 and
/// the last q^F, say so once, and follow the returned pilot.
#[test]
fn realtime_pilot_outage_keeps_the_shape_and_the_returned_pilot_is_followed() {
    let (o, dir) = script(
        "pilot_outage",
        "$SCRIPT --scenario sim2 --duration 16 --realtime --agents-per-process 4 --respawn --respawn-delay 3 --out $OUT & L=$!; \
         wait_stepping || exit 9; sleep 5; kill -KILL $(pid_of pilot); wait $L",
    );
    let agents = log(&dir, "agents_1-4");
    assert!(
        o.status.success(),
        "{}\n{agents}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&dir);
    assert!(s.completed);
    // the kill is 5 s into the run (a start-up hiccup of the loaded machine is not it); every
    // agent says it, and the return
    let (_, k_gone) =
        line_from(&agents, "until the pilot returns", "old at step ", 400).expect("timeout said");
    let (_, k_back) =
        line_from(&agents, "following the pilot", "at step ", k_gone).expect("return said");
    for i in 1..=4 {
        let mine = format!("agent {i}: the steering command");
        assert!(
            line_from(&agents, &mine, "old at step ", 400).is_some(),
            "agent {i}: {agents}"
        );
    }
    let e = errors(&std::fs::read_to_string(dir.join("trajectory.csv")).unwrap());
    let dt = s.dt;
    let during = e[k_gone as usize..k_back as usize]
        .iter()
        .map(|x| x.1)
        .fold(0.0, f64::max);
    let err_ref = |x: &(f64, f64, [f64; 2])| x.2[0].hypot(x.2[1]);
    let (at_back, at_end) = (err_ref(&e[k_back as usize]), err_ref(e.last().unwrap()));
    eprintln!(
        "e2e pilot outage: steering timed out at t = {:.2} s, pilot followed again at {:.2} s; formation error {:.3e} m at the outage, at most {during:.3e} m during it, {:.3e} m at the end; steering point {at_back:.3} m from (0, 0) when the pilot returned, {at_end:.3} m at the end",
        k_gone as f64 * dt,
        k_back as f64 * dt,
        e[k_gone as usize].1,
        s.final_formation_error
    );
    assert!(
        ((k_back - k_gone) as f64 * dt - 3.0).abs() < 1.5,
        "outage of about 3 s"
    );
    // the shape is kept: the formation error goes on decaying through the outage
    assert!(during <= e[k_gone as usize].1 * 1.05 + 1e-3, "{during}");
    // and it converges: below 1 cm at some step of the run's last 4 s (not necessarily at its
    // very end: a stall's brake of every agent 1.5 s before it left sim2 2.1 cm off at 16 s
    // in the fresh-clone run on 55ecade, logged as its own brake episode)
    let converged = least_error_before(&e, e.len(), 400);
    assert!(
        converged < 0.01,
        "{converged} m at least in the last 4 s; {s:?}"
    );
    // the returned pilot steers the point back towards (0, 0)
    assert!(at_end < at_back, "{at_back} -> {at_end}");
}

/// Real time, sim2: the sensor 2<-4 publishes nothing for 3 s. Agent 2 drops that edge after
/// sensor_timeout (computing with 2<-3 alone, counted), says so on /rosout and /diagnostics,
/// and takes it back when it returns; the formation stays bounded and recovers.
#[test]
fn realtime_silent_sensor_is_dropped_from_eta_and_taken_back() {
    let (o, dir) = script(
        "silent_sensor",
        "$PROBE 11 > $OUT/diagnostics.jsonl 2>$OUT/probe.log & D=$!; \
         $SCRIPT --scenario sim2 --duration 12 --realtime --agents-per-process 4 \
           --plant-args '--silence-sensor 2,4 --silence-at 5 --silence-for 3' --out $OUT; rc=$?; wait $D; exit $rc",
    );
    let agents = log(&dir, "agents_1-4");
    assert!(
        o.status.success(),
        "{}\n{agents}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (_, silent_after) =
        line_from(&agents, "sensor 2<-4 silent", "after step ", 450).expect("silence said");
    assert!(
        silent_after < 520,
        "detected within sensor_timeout of t = 5 s: {silent_after}"
    );
    assert!(
        agents.contains("sensor 2<-4 delivers again (step 8"),
        "returned at t = 8 s: {agents}"
    );
    // agent 2 keeps 2<-3 through the silence of 2<-4: a stall of this loaded machine longer
    // than sensor_timeout may silence 2<-3 too (and with it every sensor of agent 2), but
    // only for the stall, never for the 3 s of the silence (nor is the end of the run, when
    // the plant stops publishing, a gap)
    let s = summary(&dir);
    let gaps = sensor_gaps(&agents, "2<-3", s.steps as u64);
    assert!(
        gaps.iter()
            .all(|&(from, to)| to.is_some_and(|to| to <= from + STALL_STEPS)),
        "agent 2 keeps 2<-3 but for stalls of at most 0.25 s: silent (after step, back at step) {gaps:?}"
    );
    assert!(
        !gaps.iter().any(|g| (500..800).contains(&g.0))
            || agents.contains("every sensor is silent"),
        "agent 2 with 2<-3 and 2<-4 both silent says so: {gaps:?}"
    );
    // steps_without_edge, from agent 2's last /diagnostics status before the end of the run
    // (its exit stats also count the own period it runs on after the plant stops, for as long
    // as the launch script takes to stop it: 9 steps in the CI run on 306596c)
    let diag = std::fs::read_to_string(dir.join("diagnostics.jsonl")).unwrap_or_default();
    let statuses: Vec<serde_json::Value> = diag
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let value = |v: &serde_json::Value, key: &str| -> Option<u64> {
        v["values"][key].as_str().and_then(|x| x.parse().ok())
    };
    let (at, without) = statuses
        .iter()
        .filter(|v| v["name"] == "/agent_2")
        .filter_map(|v| {
            Some((
                value(v, "next_step")?,
                value(v, "steps_without_edge").unwrap_or(0),
            ))
        })
        .filter(|&(next, _)| next <= s.steps as u64)
        .max_by_key(|&(next, _)| next)
        .expect("a /diagnostics status of agent 2");
    assert!(
        at > 810,
        "agent 2's last /diagnostics status before the end is at step {at}, not after the silence"
    );
    // it counts the steps computed while an edge was silent: the silence of 2<-4 (3 s less
    // sensor_timeout: 296 steps) and any stall of either sensor, all logged as gaps (after
    // step, back at step), up to that status; and the steps a stall's own period computed
    // without any edge that the plant's returned samples then had computed again (the CI run
    // on 5f80a9f: a stall in the silence silenced 2<-3 too, one rewind, 303 counted)
    let gaps_24 = sensor_gaps(&agents, "2<-4", s.steps as u64);
    let mut without_edge = std::collections::BTreeSet::new();
    for &(from, to) in gaps.iter().chain(&gaps_24) {
        without_edge.extend(from + 1..to.unwrap_or(at).min(at));
    }
    let rewinds = own_period_rewinds(&agents, 2);
    let rewound: u64 = rewinds
        .iter()
        .filter(|&&(k, _)| k < at)
        .map(|&(k, l)| l + 1 - k)
        .sum();
    let bound = without_edge.len() as u64 + rewound;
    assert!(
        (250..=bound).contains(&without),
        "agent 2 counted {without} steps without an edge up to step {at}; its sensors were silent for {} steps (gaps 2<-3 {:?}, 2<-4 {:?}), rewinds {rewinds:?}",
        without_edge.len(),
        gaps,
        gaps_24,
    );
    let warned = statuses.iter().any(|v| {
        v["name"] == "/agent_2"
            && v["level"] == 1
            && v["message"].as_str().unwrap_or("").contains("2<-4 silent")
    });
    assert!(
        warned,
        "no WARN status of /agent_2 on /diagnostics:\n{diag}"
    );
    let ok_names: std::collections::BTreeSet<String> = statuses
        .iter()
        .map(|v| v["name"].as_str().unwrap_or("").to_string())
        .collect();
    for node in [
        "/agent_1",
        "/agent_2",
        "/agent_3",
        "/agent_4",
        "/pilot",
        "/plant_sim",
    ] {
        assert!(
            ok_names.contains(node),
            "{node} not on /diagnostics: {ok_names:?}"
        );
    }
    let e = errors(&std::fs::read_to_string(dir.join("trajectory.csv")).unwrap());
    let k0 = (5.0 / s.dt) as usize;
    let during = e[k0..k0 + 300].iter().map(|x| x.1).fold(0.0, f64::max);
    eprintln!(
        "e2e silent sensor: agent 2 computed {without} steps without 2<-4 (2<-3 silent in stalls: {gaps:?}); formation error {:.3e} m at the silence, at most {during:.3e} m during it, {:.3e} m at the end ({} /diagnostics statuses)",
        e[k0].1,
        s.final_formation_error,
        statuses.len()
    );
    assert!(during < 1.0, "bounded: {during}");
    assert!(s.final_formation_error < e[k0 + 300].1.max(0.01), "{s:?}");
}

/// Real time: a second pilot (another node, `--source hold`) publishes on
/// /formation/steering for 2 s. The agents see two writers at once, say so on /rosout and on
/// /diagnostics, and see one again when it stops.
#[test]
fn realtime_second_steering_publisher_is_detected() {
    let (o, dir) = script(
        "second_pilot",
        "$PROBE 7 > $OUT/diagnostics.jsonl 2>$OUT/probe.log & D=$!; \
         $SCRIPT --scenario sim1 --duration 7 --realtime --agents-per-process 4 --out $OUT & L=$!; \
         wait_stepping || exit 9; sleep 2; \
         $BIN/pilot_node --scenario sim1 --realtime --source hold --ros-args -r __node:=intruder > $OUT/logs/intruder.log 2>&1 & I=$!; \
         sleep 2; kill -TERM $I; wait $I; wait $L; rc=$?; wait $D; exit $rc",
    );
    let agents = log(&dir, "agents_1-4");
    assert!(
        o.status.success(),
        "{}\n{agents}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        agents
            .matches("writers publish on the steering topic at once")
            .count(),
        4,
        "{agents}"
    );
    assert_eq!(
        agents
            .matches("one writer on the steering topic again")
            .count(),
        4,
        "{agents}"
    );
    let diag = std::fs::read_to_string(dir.join("diagnostics.jsonl")).unwrap_or_default();
    let warned = diag.lines().any(|l| {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        v["level"] == 1
            && v["message"]
                .as_str()
                .unwrap_or("")
                .contains("several writers")
    });
    assert!(warned, "{diag}");
    let stats = line_with(&agents, "agent 1: stopping; stats").unwrap();
    eprintln!("e2e second pilot: detected by all 4 agents; {stats}");
    assert_eq!(
        number_after(stats, "\"unexpected_steering_publisher\":"),
        Some(1)
    );
}

/// Lockstep, commands applied d steps late (`plant_sim --command-delay-steps d`): the run equals
/// the in-process simulation with the same delay, and the loop behaves as its delay margin
/// (`formation_core::sampled::delay_margin`) predicts: stable at the margin, unstable one
/// period beyond.
#[test]
fn lockstep_delayed_commands_follow_the_delay_margin() {
    let t = Instant::now();
    let (f, g) = paper();
    let model = formation_core::FormationModel::new(&f.graph).unwrap();
    let margin =
        formation_core::sampled::delay_margin(&model, g.continuous().unwrap(), f.sample_time, 50)
            .unwrap()
            .expect("stable without delay");
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 40.0;
    let mut finals = Vec::new();
    for d in [margin, margin + 1] {
        let ds = d.to_string();
        let plant_args = format!("--command-delay-steps {ds}");
        let r = launch(
            &format!("delay_{d}"),
            &[
                "--scenario",
                "sim1",
                "--duration",
                "40",
                "--agents-per-process",
                "4",
                "--plant-args",
                &plant_args,
            ],
        );
        r.assert_ok();
        let reference = simulate_with(
            &f,
            g.continuous().unwrap(),
            &sc,
            f.sample_time,
            &SimOptions {
                command_delay_steps: d,
                ..SimOptions::default()
            },
        )
        .unwrap();
        let diff = max_difference(&r.csv(), &trajectory_csv(&reference));
        let s = summary(&r.dir);
        eprintln!(
            "e2e delay {d} steps ({} s; margin {margin}): max |DDS - simulation| = {diff:e}, final formation error {:.3e} m after 40 s",
            d as f64 * f.sample_time,
            s.final_formation_error
        );
        assert!(diff < 1e-9, "{diff}");
        finals.push(s.final_formation_error);
    }
    assert!(finals[0] < 0.1, "stable at the margin: {finals:?}");
    assert!(finals[1] > 1.0, "unstable beyond it: {finals:?}");
    eprintln!("e2e test delay: {:.1} s", t.elapsed().as_secs_f64());
}
