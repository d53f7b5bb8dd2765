//! The nodes' allocator (`formation_ros`, "Memory"): every node binary allocates with jemalloc,
//! built with the decay times of the workspace's `.cargo/config.toml` (0 ms: freed pages go back
//! to the kernel at once, which keeps a long run's resident memory flat, scripts/soak.sh). A
//! build that lost those settings (a build outside the workspace, a changed feature) would
//! still run, with memory that creeps; this test says so. No DDS: the binaries only print their
//! help, and jemalloc its settings at exit (`MALLOC_CONF=stats_print:true`).

use std::process::Command;

use formation_e2e::bins;

#[test]
fn every_node_runs_jemalloc_with_freed_pages_returned_at_once() {
    for b in ["agent_node", "pilot_node", "plant_sim"] {
        let out = Command::new(bins().join(b))
            .arg("--help")
            .env("MALLOC_CONF", "stats_print:true")
            .output()
            .unwrap_or_else(|e| panic!("{b}: {e}"));
        assert!(out.status.success(), "{b} --help: {:?}", out.status);
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            text.contains("jemalloc statistics"),
            "{b}: no jemalloc statistics at exit: not built with jemalloc"
        );
        for opt in ["opt.dirty_decay_ms: 0 ", "opt.muzzy_decay_ms: 0 "] {
            assert!(
                text.contains(opt),
                "{b}: jemalloc runs without `{opt}` (.cargo/config.toml's \
                 JEMALLOC_SYS_WITH_MALLOC_CONF not applied):\n{}",
                text.lines()
                    .filter(|l| l.contains("decay_ms") || l.contains("malloc_conf"))
                    .collect::<Vec<_>>()
                    .join("\n")
            );
        }
    }
}
