//! Writes the MCAP recording of a short in-process run (`formation_core::sim::simulate` of the
//! paper's Simulation 1, the messages built by the same `convert` functions the plant uses) and
//! reads it back with the `mcap` crate's reader: schemas, channels, message counts, times, and
//! the decoded CDR equal to the recorded values (and the bytes to what a publisher sends).

use std::collections::BTreeMap;
use std::path::PathBuf;

use formation_core::{Formation, Gains};
use formation_msgs::{AccelStamped, Clock, Odometry, RosMessage, SteeringCommand, Vector3Stamped};
use formation_ros::bag::{cdr_bytes, decode_cdr, Recorder};
use formation_ros::convert::{self, StepClock};
use formation_ros::{qos, topics};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn paper_run(duration: f64) -> (Formation, formation_core::sim::SimResult) {
    let text = std::fs::read_to_string(root().join("config/paper_case.yaml")).unwrap();
    let f = Formation::from_yaml_str(&text, "config/paper_case.yaml").unwrap();
    let text = std::fs::read_to_string(root().join("config/gains_paper.yaml")).unwrap();
    let g = Gains::from_yaml_str(&text, "config/gains_paper.yaml").unwrap();
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = duration;
    let r = formation_core::sim::simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
    (f, r)
}

/// A formation topic in the root namespace, as plant_sim records it.
fn abs(topic: &str) -> String {
    topics::resolve("/", topic)
}

#[test]
fn mcap_of_a_short_run_reads_back_exactly() {
    let (f, run) = paper_run(0.5);
    let n = f.agents();
    let steps = run.records.len();
    assert_eq!(steps, 51);
    let clock = StepClock::new(f.sample_time);
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bag_roundtrip.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    let ch_clock = rec.channel::<Clock>(topics::CLOCK, &qos::CLOCK).unwrap();
    let ch_sp = rec
        .channel::<Odometry>(&abs(topics::STEERING_POINT), &qos::LOCKSTEP)
        .unwrap();
    let ch_steer = rec
        .channel::<SteeringCommand>(&abs(topics::STEERING), &qos::LOCKSTEP)
        .unwrap();
    let ch_odom: Vec<_> = (1..=n)
        .map(|i| {
            rec.channel::<Odometry>(&abs(&topics::odom(i)), &qos::VIEWER)
                .unwrap()
        })
        .collect();
    let ch_cmd: Vec<_> = (1..=n)
        .map(|i| {
            rec.channel::<AccelStamped>(&abs(&topics::cmd_accel(i)), &qos::LOCKSTEP)
                .unwrap()
        })
        .collect();
    let ch_rel: Vec<_> = run
        .edges
        .iter()
        .map(|&(i, j)| {
            rec.channel::<Vector3Stamped>(
                &abs(&topics::relative_position(i + 1, j + 1)),
                &qos::LOCKSTEP,
            )
            .unwrap()
        })
        .collect();
    assert!(rec.channel::<Clock>(topics::CLOCK, &qos::CLOCK).is_err());

    // what each topic should carry: topic -> [(log time, bytes)]
    let mut expected: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    let mut put = |topic: &str, t: u64, bytes: Vec<u8>| {
        expected
            .entry(topic.to_string())
            .or_default()
            .push((t, bytes))
    };
    for (k, r) in run.records.iter().enumerate() {
        let stamp = clock.stamp(k as u64);
        let t = stamp.to_nanos() as u64;
        let m = Clock { clock: stamp };
        rec.write(&ch_clock, t, t, &m).unwrap();
        put(topics::CLOCK, t, cdr_bytes(&m).unwrap());
        let m = convert::odometry(
            stamp,
            "steering_point",
            &r.steering_point,
            &r.steering_velocity,
        );
        rec.write(&ch_sp, t, t, &m).unwrap();
        put(&abs(topics::STEERING_POINT), t, cdr_bytes(&m).unwrap());
        let m = convert::steering_msg(stamp, &r.steering);
        rec.write(&ch_steer, t, t, &m).unwrap();
        put(&abs(topics::STEERING), t, cdr_bytes(&m).unwrap());
        for i in 0..n {
            let m = convert::odometry(stamp, &format!("agent_{}", i + 1), &r.p[i], &r.v[i]);
            rec.write(&ch_odom[i], t, t, &m).unwrap();
            put(ch_odom[i].topic(), t, cdr_bytes(&m).unwrap());
            // serialized once, then written as bytes
            let bytes = cdr_bytes(&convert::command_msg(stamp, &r.u[i])).unwrap();
            rec.write_bytes(&ch_cmd[i], t, t, &bytes).unwrap();
            put(ch_cmd[i].topic(), t, bytes);
        }
        for (e, &(i, j)) in run.edges.iter().enumerate() {
            let m = convert::measurement_msg(stamp, &(r.p[i] - r.p[j]));
            rec.write(&ch_rel[e], t, t, &m).unwrap();
            put(ch_rel[e].topic(), t, cdr_bytes(&m).unwrap());
        }
    }
    let topics_count = 3 + 2 * n + run.edges.len();
    assert_eq!(rec.messages(), (steps * topics_count) as u64);
    let size = rec.finish().unwrap();
    assert!(rec.finish().is_err(), "finishing twice is refused");
    assert!(rec.write(&ch_clock, 0, 0, &Clock::default()).is_err());

    let data = std::fs::read(&path).unwrap();
    assert_eq!(data.len() as u64, size);
    let header_profile = {
        // the header record follows the 8-byte magic: opcode 0x01, u64 length, then the
        // profile as a u32-length-prefixed string
        let len = u32::from_le_bytes(data[17..21].try_into().unwrap()) as usize;
        String::from_utf8(data[21..21 + len].to_vec()).unwrap()
    };
    assert_eq!(header_profile, "ros2");
    // summary: schemas and channels as the ros2 profile wants them
    let summary = mcap::Summary::read(&data)
        .unwrap()
        .expect("a summary section");
    assert!(
        !summary.chunk_indexes.is_empty(),
        "chunked, with chunk indexes"
    );
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(stats.message_count, (steps * topics_count) as u64);
    assert_eq!(stats.channel_count as usize, topics_count);
    assert_eq!(stats.schema_count, 5, "one schema per message type");
    assert_eq!(stats.message_start_time, 0);
    assert_eq!(
        stats.message_end_time,
        clock.stamp(steps as u64 - 1).to_nanos() as u64
    );
    for ch in summary.channels.values() {
        assert_eq!(ch.message_encoding, "cdr", "{}", ch.topic);
        assert!(ch.metadata["offered_qos_profiles"].starts_with("- history: "));
        let schema = ch.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "ros2msg");
        let want = if ch.topic == topics::CLOCK {
            (Clock::TYPE_NAME, Clock::DEFINITION)
        } else if ch.topic.ends_with("/cmd_accel") {
            (AccelStamped::TYPE_NAME, AccelStamped::DEFINITION)
        } else if ch.topic == abs(topics::STEERING) {
            (SteeringCommand::TYPE_NAME, SteeringCommand::DEFINITION)
        } else if ch.topic.contains("/relative_position/") {
            (Vector3Stamped::TYPE_NAME, Vector3Stamped::DEFINITION)
        } else {
            (Odometry::TYPE_NAME, Odometry::DEFINITION)
        };
        assert_eq!(schema.name, want.0, "{}", ch.topic);
        assert_eq!(&schema.data[..], want.1.as_bytes(), "{}", ch.topic);
        assert_eq!(stats.channel_message_counts[&ch.id], steps as u64);
    }

    // every message: in order, bytes as published, decodes to the recorded values
    let mut last = 0u64;
    let mut got: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    let dt_ns = clock.stamp(1).to_nanos() as u64;
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last, "log times non-decreasing");
        last = m.log_time;
        assert_eq!(m.publish_time, m.log_time);
        got.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.to_vec()));
        let k = (m.log_time / dt_ns) as usize;
        let r = &run.records[k];
        let topic = m.channel.topic.as_str();
        let agent = |suffix: &str| {
            topic
                .strip_prefix("/agent_")
                .and_then(|s| s.strip_suffix(suffix))
                .map(|i| i.parse::<usize>().unwrap() - 1)
        };
        if let Some(i) = agent("/odom") {
            let o: Odometry = decode_cdr(&m.data).unwrap();
            let (p, v) = convert::odometry_state(&o).unwrap();
            assert_eq!((p, v), (r.p[i], r.v[i]), "{topic} at step {k}");
            assert_eq!(o.header.stamp, clock.stamp(k as u64));
        } else if let Some(i) = agent("/cmd_accel") {
            let a: AccelStamped = decode_cdr(&m.data).unwrap();
            assert_eq!(convert::command(&a).unwrap(), r.u[i], "{topic} at step {k}");
        } else if topic == abs(topics::STEERING) {
            let s: SteeringCommand = decode_cdr(&m.data).unwrap();
            assert_eq!(convert::steering(&s).unwrap(), r.steering);
        } else if topic == abs(topics::STEERING_POINT) {
            let o: Odometry = decode_cdr(&m.data).unwrap();
            let (p, v) = convert::odometry_state(&o).unwrap();
            assert_eq!((p, v), (r.steering_point, r.steering_velocity));
        } else if topic == topics::CLOCK {
            let c: Clock = decode_cdr(&m.data).unwrap();
            assert_eq!(c.clock.to_nanos() as u64, m.log_time);
        } else {
            let d: Vector3Stamped = decode_cdr(&m.data).unwrap();
            let e = run
                .edges
                .iter()
                .position(|&(i, j)| abs(&topics::relative_position(i + 1, j + 1)) == topic)
                .expect("an edge topic");
            let (i, j) = run.edges[e];
            assert_eq!(convert::measurement(&d).unwrap(), r.p[i] - r.p[j]);
        }
    }
    assert_eq!(got, expected, "bytes and times per topic");
}

#[test]
fn a_recording_dropped_without_finish_is_still_readable_by_streaming() {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bag_dropped.mcap");
    {
        let mut rec = Recorder::create(&path).unwrap();
        let ch = rec.channel::<Clock>(topics::CLOCK, &qos::CLOCK).unwrap();
        for k in 0..10u64 {
            let m = Clock {
                clock: formation_msgs::Time::from_nanos(k as i64 * 10_000_000).unwrap(),
            };
            rec.write(&ch, k * 10_000_000, k * 10_000_000, &m).unwrap();
        }
    }
    let data = std::fs::read(&path).unwrap();
    let times: Vec<u64> = mcap::MessageStream::new(&data)
        .unwrap()
        .map(|m| m.unwrap().log_time)
        .collect();
    assert_eq!(
        times,
        (0..10u64).map(|k| k * 10_000_000).collect::<Vec<_>>()
    );
}
