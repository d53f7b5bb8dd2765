//! Names that move with the namespace (issue 12, part 1): two formations, `/team_a` and
//! `/team_b`, run at the same time on one ROS domain in one private network namespace, each
//! with its own plant_sim, pilot and agents (one process per agent: 12 DDS participants on
//! one host, found by multicast on the namespace's loopback). Only `/team_a`'s plant_sim
//! publishes `/clock` (`--no-clock` for the other). Each run must equal its solo run
//! (`formation_core::sim::simulate`, which the solo DDS run equals to the bit, see `e2e.rs`),
//! which it cannot if a single sample crossed over: the two scenarios differ (sim1, and sim2
//! with its disturbances), so a foreign measurement or command would change the numbers, and
//! a foreign stamp would be counted as dropped.

use formation_e2e::{in_netns, max_difference, out_dir, reference_csv_for, root, Run};
use formation_msgs::TFMessage;
use formation_ros::bag::decode_cdr;

/// Seconds of simulated time of each run (2000 lockstep steps).
const DURATION: f64 = 20.0;

fn run_dir(name: &str) -> std::path::PathBuf {
    out_dir(name)
}

#[test]
fn two_formations_share_a_domain_without_crossing_over() {
    let script = root().join("launch_scripts/run_formation.sh");
    let script = script.to_str().unwrap();
    let (a, b) = (run_dir("ns_team_a"), run_dir("ns_team_b"));
    let d = format!("{DURATION}");
    // both launch scripts at once in the same network namespace; each one's status is kept
    let both = format!(
        "{script} --namespace /team_a --scenario sim1 --duration {d} --out {a} & pa=$!; \
         {script} --namespace /team_b --no-clock --scenario sim2 --duration {d} --out {b} & pb=$!; \
         wait $pa; ra=$?; wait $pb; rb=$?; echo \"status team_a $ra team_b $rb\" >&2; \
         [ $ra -eq 0 ] && [ $rb -eq 0 ]",
        a = a.display(),
        b = b.display()
    );
    let t = std::time::Instant::now();
    let output = in_netns(&["bash", "-c", &both]);
    let seconds = t.elapsed().as_secs_f64();
    let runs = [
        Run {
            dir: a,
            output: output.clone(),
            seconds,
        },
        Run {
            dir: b,
            output,
            seconds,
        },
    ];
    for run in &runs {
        run.assert_ok();
    }
    for (run, ns, scenario, clock) in [
        (&runs[0], "/team_a", "sim1", true),
        (&runs[1], "/team_b", "sim2", false),
    ] {
        let csv = run.csv();
        let reference = reference_csv_for(scenario, DURATION);
        let diff = max_difference(&csv, &reference);
        let s = run.summary();
        eprintln!(
            "namespaces {ns} ({scenario}): max |DDS - solo| = {diff:e}, {} steps/s, counters {}",
            s["steps_per_second"], s["counters"]
        );
        assert_eq!(s["completed"], true, "{ns}: {s}");
        assert_eq!(s["steps"], 2000, "{ns}");
        assert!(
            csv == reference,
            "{ns}: the run differs from its solo run (max difference {diff})"
        );
        // nothing foreign reached the plant: no sample dropped, late, duplicated or repeated;
        // the only count of a clean lockstep run is that of viewer writes without a reader
        let counters = s["counters"].as_object().expect("counters").clone();
        for (key, value) in &counters {
            assert!(
                key == "viewer_writes_without_subscriber" || value == 0,
                "{ns}: {key} = {value}"
            );
        }
        // every recorded topic is the formation's own (or global), and the frames carry the
        // namespace
        let msgs = run.mcap_messages();
        let own = format!("{ns}/");
        let mut topics: Vec<String> = msgs.iter().map(|(t, _, _)| t.clone()).collect();
        topics.dedup();
        topics.sort();
        topics.dedup();
        for topic in &topics {
            assert!(
                topic.starts_with(&own) || topic == "/tf" || topic == "/clock",
                "{ns}: recorded topic {topic}"
            );
        }
        assert_eq!(
            topics.iter().any(|t| t == "/clock"),
            clock,
            "{ns}: /clock published iff not --no-clock: {topics:?}"
        );
        let frame_prefix = &ns[1..];
        let tf = msgs
            .iter()
            .find(|(t, _, _)| t == "/tf")
            .map(|(_, _, data)| decode_cdr::<TFMessage>(data).expect("TFMessage"))
            .expect("a /tf message in the recording");
        let children: Vec<&str> = tf
            .transforms
            .iter()
            .map(|t| t.child_frame_id.as_str())
            .collect();
        assert_eq!(
            children,
            [
                format!("{frame_prefix}/agent_1"),
                format!("{frame_prefix}/agent_2"),
                format!("{frame_prefix}/agent_3"),
                format!("{frame_prefix}/agent_4"),
                format!("{frame_prefix}/formation"),
            ],
            "{ns}"
        );
        assert!(tf.transforms.iter().all(|t| t.header.frame_id == "world"));
    }
    eprintln!("namespaces: both formations in {seconds:.1} s");
}
