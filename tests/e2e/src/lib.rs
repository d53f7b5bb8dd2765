//! Helpers of the end-to-end tests: build the node binaries, run the launch script or a node
//! inside a private network namespace (`tests/e2e/run.sh --netns`, so no DDS packet can leave
//! the namespace's loopback), read the outputs, and compute the in-process reference with
//! `formation_core::sim::simulate`.

#![deny(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::Instant;

use formation_core::{Formation, Gains};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("workspace root")
}

/// Builds the three node binaries once per test process (release profile), and returns their
/// directory.
pub fn bins() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut c = Command::new(cargo);
        // the variables cargo sets for this test process: `ring`'s build script reruns when
        // CARGO_MANIFEST_DIR changes, so passing them on rebuilt ring, RustDDS and every node
        // (about 3 minutes) here and again in the next plain `cargo build`
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy().into_owned();
            if k.starts_with("CARGO_MANIFEST_")
                || k.starts_with("CARGO_PKG_")
                || k.starts_with("CARGO_BIN_")
                || [
                    "CARGO_CRATE_NAME",
                    "CARGO_PRIMARY_PACKAGE",
                    "CARGO_TARGET_TMPDIR",
                    "CARGO_RUSTC_CURRENT_DIR",
                ]
                .contains(&k.as_str())
            {
                c.env_remove(&k);
            }
        }
        let st = c
            .current_dir(root())
            .env("OPENBLAS_NUM_THREADS", "1")
            // the workspace's every target, as `cargo test --release --workspace` builds them:
            // one feature set, so after the test command's build (scripts/test.sh) this builds
            // nothing; `-p agent_node -p pilot_node -p plant_sim` resolves other features and
            // rebuilt every crate under the nodes
            .args(["build", "--release", "-q", "--workspace", "--all-targets"])
            .status()
            .expect("cargo build");
        assert!(st.success(), "building the node binaries failed");
        std::env::var("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|_| root().join("target"))
            .join("release")
    })
}

/// A fresh output directory under `target/e2e/<name>`.
pub fn out_dir(name: &str) -> PathBuf {
    let d = root().join("target/e2e").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create out dir");
    d
}

/// Real-time runs of one test binary take this lock exclusively, lockstep runs share it.
static MACHINE: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// A run's hold on the machine ([`slot`]); released when dropped.
pub enum Slot {
    /// A real-time run: nothing else of this test binary runs.
    Alone(std::sync::RwLockWriteGuard<'static, ()>),
    /// A lockstep run: shared with the other lockstep runs.
    Shared(std::sync::RwLockReadGuard<'static, ()>),
}

/// Waits until a run may start: a real-time run (`realtime`) has the machine to itself within
/// this test binary, lockstep runs share it. Real-time nodes keep wall-clock deadlines of a
/// few periods (the 5-period timeouts of the fault policies), and a second formation sharing
/// the 2 cores stalls them by more than that; lockstep runs only get slower. A poisoned lock
/// (a test that panicked holding it) is taken anyway.
pub fn slot(realtime: bool) -> Slot {
    if realtime {
        Slot::Alone(MACHINE.write().unwrap_or_else(|e| e.into_inner()))
    } else {
        Slot::Shared(MACHINE.read().unwrap_or_else(|e| e.into_inner()))
    }
}

/// Runs `cmd` (program and arguments) inside a private network namespace, from the workspace
/// root, with the node binaries' directory in `FORMATION_BIN_DIR`.
/// A command line that says `--realtime` runs alone ([`slot`]).
pub fn in_netns(cmd: &[&str]) -> Output {
    let _slot = slot(cmd.iter().any(|a| a.contains("--realtime")));
    let mut c = Command::new(root().join("tests/e2e/run.sh"));
    c.current_dir(root())
        .env("FORMATION_BIN_DIR", bins())
        .env_remove("ROS_DOMAIN_ID")
        .arg("--netns")
        .args(cmd);
    c.output().expect("run tests/e2e/run.sh --netns")
}

/// The result of one launch-script run.
pub struct Run {
    /// Its output directory.
    pub dir: PathBuf,
    /// Exit status and output of the launch script.
    pub output: Output,
    /// Wall time, s.
    pub seconds: f64,
}

impl Run {
    /// The launch script's stderr.
    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.output.stderr).into_owned()
    }

    /// `summary.json`.
    pub fn summary(&self) -> serde_json::Value {
        let text = std::fs::read_to_string(self.dir.join("summary.json")).unwrap_or_else(|e| {
            panic!(
                "{}: no summary.json ({e}); stderr:\n{}",
                self.dir.display(),
                self.stderr()
            )
        });
        serde_json::from_str(&text).expect("summary.json is JSON")
    }

    /// `trajectory.csv` as text.
    pub fn csv(&self) -> String {
        std::fs::read_to_string(self.dir.join("trajectory.csv")).expect("trajectory.csv")
    }

    /// The messages of `run.mcap` in file order: (topic, log time in ns, CDR payload), read
    /// with the `mcap` crate's streaming reader; panics unless the file has a summary
    /// section (it was finished).
    pub fn mcap_messages(&self) -> Vec<(String, u64, Vec<u8>)> {
        let path = self.dir.join("run.mcap");
        let data = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            mcap::Summary::read(&data).expect("MCAP summary").is_some(),
            "{}: no summary section",
            path.display()
        );
        mcap::MessageStream::new(&data)
            .expect("MCAP")
            .map(|m| {
                let m = m.expect("MCAP message");
                (m.channel.topic.clone(), m.log_time, m.data.to_vec())
            })
            .collect()
    }

    /// The text of an SVG figure of the run directory.
    pub fn svg(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name))
            .unwrap_or_else(|e| panic!("{}: {e}", self.dir.join(name).display()))
    }

    /// The text of a node's log (`logs/<name>.log`).
    pub fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join("logs").join(format!("{name}.log")))
            .unwrap_or_default()
    }

    /// Panics with the logs unless the launch script succeeded.
    pub fn assert_ok(&self) {
        if !self.output.status.success() {
            let mut logs = String::new();
            if let Ok(rd) = std::fs::read_dir(self.dir.join("logs")) {
                for e in rd.flatten() {
                    let t = std::fs::read_to_string(e.path()).unwrap_or_default();
                    let tail: Vec<&str> = t.lines().rev().take(15).collect();
                    logs.push_str(&format!(
                        "--- {}\n{}\n",
                        e.path().display(),
                        tail.into_iter().rev().collect::<Vec<_>>().join("\n")
                    ));
                }
            }
            panic!(
                "launch script failed ({}):\n{}\n{logs}",
                self.output.status,
                self.stderr()
            );
        }
    }
}

/// Runs `launch_scripts/run_formation.sh` with `args` (plus `--out`) in a private network
/// namespace.
pub fn launch(name: &str, args: &[&str]) -> Run {
    let dir = out_dir(name);
    let script = root().join("launch_scripts/run_formation.sh");
    let mut cmd: Vec<&str> = vec![script.to_str().unwrap()];
    cmd.extend_from_slice(args);
    let d = dir.to_str().unwrap().to_string();
    cmd.extend_from_slice(&["--out", &d]);
    let t = Instant::now();
    let output = in_netns(&cmd);
    let seconds = t.elapsed().as_secs_f64();
    eprintln!("e2e {name}: launch script took {seconds:.1} s");
    Run {
        dir,
        output,
        seconds,
    }
}

/// The paper's formation and gains.
pub fn paper() -> (Formation, Gains) {
    let r = root();
    let f = Formation::from_yaml_str(
        &std::fs::read_to_string(r.join("config/paper_case.yaml")).unwrap(),
        "config/paper_case.yaml",
    )
    .unwrap();
    let g = Gains::from_yaml_str(
        &std::fs::read_to_string(r.join("config/gains_paper.yaml")).unwrap(),
        "config/gains_paper.yaml",
    )
    .unwrap();
    (f, g)
}

/// `formation_core::sim::simulate` of a paper scenario, as `trajectory_csv` text.
pub fn reference_csv(scenario: &str) -> String {
    let (f, g) = paper();
    let sc = f.scenario(scenario).unwrap().clone();
    let r = formation_core::sim::simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
    formation_core::sim::trajectory_csv(&r)
}

/// Parses CSV text into its header and numeric rows.
pub fn parse_csv(text: &str) -> (String, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default().to_string();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().expect("number"))
                .collect()
        })
        .collect();
    (header, rows)
}

/// The largest absolute difference between two CSVs of the same shape (panics otherwise).
pub fn max_difference(a: &str, b: &str) -> f64 {
    let (ha, ra) = parse_csv(a);
    let (hb, rb) = parse_csv(b);
    assert_eq!(ha, hb, "headers differ");
    assert_eq!(ra.len(), rb.len(), "row counts differ");
    let mut worst = 0.0f64;
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!(x.len(), y.len());
        for (p, q) in x.iter().zip(y) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

/// Positions of every agent in the last record of a trajectory CSV (`dof` axes).
pub fn final_positions(text: &str, dof: usize) -> Vec<Vec<f64>> {
    let (_, rows) = parse_csv(text);
    let t_last = rows.last().expect("rows")[0];
    rows.iter()
        .filter(|r| r[0] == t_last)
        .map(|r| r[2..2 + dof].to_vec())
        .collect()
}

/// Runs one node binary with `args` in a private network namespace; returns (exit code,
/// stderr).
pub fn node(bin: &str, args: &[&str]) -> (i32, String) {
    let path = bins().join(bin);
    let mut cmd: Vec<&str> = vec![path.to_str().unwrap()];
    cmd.extend_from_slice(args);
    let o = in_netns(&cmd);
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Runs `cmd` like [`in_netns`], but first adds an nftables rule in the private namespace that
/// drops `loss_percent` % of the UDP datagrams to ports 7400-7700 (the DDS ports of domain 0:
/// discovery and user traffic) at random, on the input hook (which loopback traffic passes);
/// and, when `timeout_s` is given, stops `cmd` (SIGTERM, through `timeout`) after that many
/// seconds. Panics when `nft` is missing (`scripts/setup.sh` installs nftables).
pub fn in_netns_lossy(loss_percent: u32, timeout_s: Option<u32>, cmd: &[&str]) -> Output {
    assert!(loss_percent <= 100, "loss {loss_percent} %");
    let script = format!(
        "set -e; command -v nft >/dev/null || {{ echo 'nft not found (apt-get install nftables)' >&2; exit 97; }}; \
         nft add table inet formation_loss; \
         nft add chain inet formation_loss in '{{ type filter hook input priority 0; }}'; \
         nft add rule inet formation_loss in udp dport 7400-7700 numgen random mod 100 lt {loss_percent} drop; \
         set +e; exec \"$@\""
    );
    let timeout = timeout_s.map(|s| s.to_string());
    let mut full: Vec<&str> = vec!["sh", "-c", &script, "sh"];
    if let Some(t) = &timeout {
        full.extend_from_slice(&["timeout", "-s", "TERM", t]);
    }
    full.extend_from_slice(cmd);
    in_netns(&full)
}

/// [`launch`] with `loss_percent` % of the DDS datagrams dropped at random
/// ([`in_netns_lossy`]), the launch script stopped after `timeout_s` seconds.
pub fn launch_lossy(name: &str, loss_percent: u32, timeout_s: u32, args: &[&str]) -> Run {
    let dir = out_dir(name);
    let script = root().join("launch_scripts/run_formation.sh");
    let mut cmd: Vec<&str> = vec![script.to_str().unwrap()];
    cmd.extend_from_slice(args);
    let d = dir.to_str().unwrap().to_string();
    cmd.extend_from_slice(&["--out", &d]);
    let t = Instant::now();
    let output = in_netns_lossy(loss_percent, Some(timeout_s), &cmd);
    let seconds = t.elapsed().as_secs_f64();
    eprintln!("e2e {name} ({loss_percent} % loss): launch script took {seconds:.1} s");
    Run {
        dir,
        output,
        seconds,
    }
}

/// `formation_core::sim::simulate` of a paper scenario cut to `duration` seconds, as
/// `trajectory_csv` text (what a run with `--duration` gives).
pub fn reference_csv_for(scenario: &str, duration: f64) -> String {
    let (f, g) = paper();
    let mut sc = f.scenario(scenario).unwrap().clone();
    sc.duration = duration;
    let r = formation_core::sim::simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
    formation_core::sim::trajectory_csv(&r)
}

/// Reading a run's outputs for the fault and multi-host tests: node logs, summary.json, the
/// formation error per step, numbers in log lines.
pub mod runlog {
    use std::path::Path;

    use formation_ros::summary::RunSummary;

    use crate::{paper, parse_csv};

    /// The text of node `name`'s log in `dir/logs`.
    pub fn log(dir: &Path, name: &str) -> String {
        std::fs::read_to_string(dir.join("logs").join(format!("{name}.log"))).unwrap_or_default()
    }

    /// The run's `summary.json` (panics with the reason when it cannot be read).
    pub fn summary(dir: &Path) -> RunSummary {
        RunSummary::read(&dir.join("summary.json")).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Per step of a trajectory CSV of the paper's case (dof 2, attitude fixed): t, the largest
    /// formation error over the sensing edges (m), and the steering point (m).
    pub fn errors(csv: &str) -> Vec<(f64, f64, [f64; 2])> {
        let (f, _) = paper();
        let n = f.agents();
        let gamma = f.graph.gamma().expect("gamma");
        let (_, rows) = parse_csv(csv);
        rows.chunks(n)
            .map(|step| {
                let p = |i: usize| [step[i][2], step[i][3]];
                let mut worst = 0.0f64;
                for &(i, j) in f.graph.edges() {
                    let e = [
                        p(i)[0] - p(j)[0] - (f.shape[i].x - f.shape[j].x),
                        p(i)[1] - p(j)[1] - (f.shape[i].y - f.shape[j].y),
                    ];
                    worst = worst.max(e[0].hypot(e[1]));
                }
                let mut ps = [0.0; 2];
                for (i, g) in gamma.iter().enumerate() {
                    ps[0] += g * p(i)[0];
                    ps[1] += g * p(i)[1];
                }
                (step[0][0], worst, ps)
            })
            .collect()
    }

    /// The first number after `key` in `text` (e.g. `"(step "` -> the step).
    pub fn number_after(text: &str, key: &str) -> Option<u64> {
        let at = text.find(key)? + key.len();
        let digits: String = text[at..]
            .chars()
            .take_while(|c| c.is_ascii_digit())
            .collect();
        digits.parse().ok()
    }

    /// Every brake episode in a real-time plant_sim log, in the order they began: (agent from
    /// 1, first braked step, the step its command counted again, or `last_step + 1` when the
    /// run ended braked). The plant counts `command_timeout` once per agent and braked step,
    /// so the lengths of the episodes add up to that counter.
    pub fn brake_episodes(plant_log: &str, last_step: u64) -> Vec<(u64, u64, u64)> {
        let mut episodes: Vec<(u64, u64, Option<u64>)> = Vec::new();
        for l in plant_log.lines() {
            if l.contains("): braking it") {
                if let (Some(a), Some(k)) = (
                    number_after(l, "the command of agent "),
                    number_after(l, "old at step "),
                ) {
                    episodes.push((a, k, None));
                }
            } else if l.contains(" commands again (step ") {
                if let (Some(a), Some(k)) =
                    (number_after(l, "]: agent "), number_after(l, " at step "))
                {
                    if let Some(e) = episodes
                        .iter_mut()
                        .rev()
                        .find(|e| e.0 == a && e.2.is_none())
                    {
                        e.2 = Some(k);
                    }
                }
            }
        }
        episodes
            .into_iter()
            .map(|(a, from, to)| (a, from, to.unwrap_or(last_step + 1)))
            .collect()
    }

    /// [`brake_episodes`] of a real-time run, checked to add up to the plant's `command_timeout`
    /// counter: every braked agent-step is in one of them (panics naming them otherwise).
    pub fn accounted_brake_episodes(plant_log: &str, s: &RunSummary) -> Vec<(u64, u64, u64)> {
        let episodes = brake_episodes(plant_log, s.steps as u64);
        let total: u64 = episodes.iter().map(|&(_, from, to)| to - from).sum();
        assert_eq!(
            s.count("command_timeout"),
            total,
            "the plant's command_timeout counter against the logged brake episodes {episodes:?}"
        );
        episodes
    }

    /// The least formation error of [`errors`] in the `window` steps before step `k`: "converged
    /// before a fault" is this below a bound. Not the error at the fault itself: a stall's
    /// brake shortly before it (its own brake episode) kicks sim2's formation by a few cm that
    /// decay with the dominant pole's 1.6 s.
    pub fn least_error_before(e: &[(f64, f64, [f64; 2])], k: usize, window: usize) -> f64 {
        e[k.saturating_sub(window)..k]
            .iter()
            .map(|x| x.1)
            .fold(f64::INFINITY, f64::min)
    }

    /// The longest a stall of this 2-core VM silences an input or brakes an agent, in steps of
    /// the 100 Hz loop (measured: 60-80 ms; README, "Machine stalls"). Every injected fault
    /// of the real-time tests lasts far longer (1-3 s).
    pub const STALL_STEPS: u64 = 25;

    /// The rewinds of agent `agent`'s own period in an agent_node log (a log of one agent or
    /// of a process of several): (the plant's step it followed again, the own period's last
    /// step). The steps from the first to the second were computed twice, once on the own
    /// period (every sensor silent: without any edge) and once on the plant's returned samples.
    pub fn own_period_rewinds(agent_log: &str, agent: usize) -> Vec<(u64, u64)> {
        let mine = format!("agent {agent}: sensor {agent}<-");
        agent_log
            .lines()
            .filter(|l| l.contains(&mine) && l.contains("behind the own period's step"))
            .filter_map(|l| {
                Some((
                    number_after(l, "returned at step ")?,
                    number_after(l, "behind the own period's step ")?,
                ))
            })
            .collect()
    }

    /// The silences of sensor `edge` (`"2<-3"`) in an agent_node log: (the last step before
    /// it, the step it delivers again, `None` if it never does). A silence that starts at or
    /// after `last_step` is the end of the run (the plant stopped) and is left out.
    pub fn sensor_gaps(agent_log: &str, edge: &str, last_step: u64) -> Vec<(u64, Option<u64>)> {
        let silent = format!("sensor {edge} silent for");
        let back = format!("sensor {edge} delivers again (step ");
        let mut gaps = Vec::new();
        for l in agent_log.lines() {
            if l.contains(&silent) {
                if let Some(after) = number_after(l, "after step ") {
                    gaps.push((after, None));
                }
            } else if l.contains(&back) {
                if let Some(g) = gaps.last_mut().filter(|g| g.1.is_none()) {
                    g.1 = number_after(l, &back);
                }
            }
        }
        gaps.retain(|g| g.0 < last_step);
        gaps
    }

    /// The first step at or after `from` from which the formation error of [`errors`] stays
    /// below `below` (m) for `hold` steps: when a formation has recovered from a fault. A
    /// later, unrelated disturbance (a stall of the loaded machine braking an agent for a
    /// step or two, logged as its own brake episode) does not undo it.
    pub fn recovered_at(
        e: &[(f64, f64, [f64; 2])],
        from: usize,
        below: f64,
        hold: usize,
    ) -> Option<usize> {
        (from..e.len().saturating_sub(hold)).find(|&k| e[k..k + hold].iter().all(|x| x.1 < below))
    }

    /// The line of `text` containing `needle`.
    pub fn line_with<'a>(text: &'a str, needle: &str) -> Option<&'a str> {
        text.lines().find(|l| l.contains(needle))
    }

    /// The first line of `text` containing `needle` whose number after `key` is at least `from`
    /// (the fault injected, not a scheduling hiccup of the shared machine at start-up).
    pub fn line_from<'a>(
        text: &'a str,
        needle: &str,
        key: &str,
        from: u64,
    ) -> Option<(&'a str, u64)> {
        text.lines()
            .filter(|l| l.contains(needle))
            .filter_map(|l| number_after(l, key).map(|k| (l, k)))
            .find(|(_, k)| *k >= from)
    }
}
