//! Fuzzing the message decoders: every type of `formation_msgs::MESSAGE_TYPES` decoded from a
//! serialized payload the way a ros2-client `Subscription` decodes it (RustDDS's
//! `SerializedPayload` and `CDRDeserializerAdapter`, through [`formation_ros::bag::decode_cdr`]),
//! and the validation the nodes apply to what they decode (`formation_ros::convert`:
//! measurement, steering, command, odometry). 10,000 cases per message type.
//!
//! Inputs: arbitrary bytes, and mutations of a valid encoding of each type: bit flips, bytes
//! set, truncation, extension, insertion and deletion, the encapsulation header changed, and
//! aligned 32-bit words (the length prefixes among them) set to huge or off-by-one values.
//! Never a panic; a decoding error names the message type; a decoded value re-encodes to bytes
//! that decode to the same value; a validation error names the field.

use std::cell::Cell;
use std::time::{Duration as StdDuration, Instant};

use formation_msgs::{
    Accel, AccelStamped, Clock, ColorRGBA, CompressedImage, DiagnosticArray, DiagnosticStatus,
    Duration, Header, KeyValue, Log, Marker, MarkerArray, MeshFile, Odometry, Point, Pose,
    PoseStamped, PoseWithCovariance, Quaternion, RosMessage, SteeringCommand, TFMessage, Time,
    Transform, TransformStamped, Twist, TwistStamped, TwistWithCovariance, UVCoordinate, Vector3,
    Vector3Stamped, MESSAGE_TYPES, WORLD_FRAME,
};
use formation_ros::bag::{cdr_bytes, decode_cdr};
use formation_ros::convert;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

const CASES: u32 = 10_000;

fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
    Header::new(Time::new(sec, nanosec), frame_id)
}

fn pose() -> Pose {
    Pose {
        position: Point::new(10.0, -0.5, 3.0),
        orientation: Quaternion::new(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
    }
}

fn twist() -> Twist {
    Twist::new(Vector3::new(0.5, -1.25, 0.0), Vector3::new(0.0, 0.0, 0.3))
}

fn pose_cov() -> PoseWithCovariance {
    PoseWithCovariance {
        pose: pose(),
        covariance: std::array::from_fn(|i| i as f64 * 0.5 - 3.0),
    }
}

fn twist_cov() -> TwistWithCovariance {
    TwistWithCovariance {
        twist: twist(),
        covariance: std::array::from_fn(|i| 0.01 * i as f64),
    }
}

fn image() -> CompressedImage {
    CompressedImage {
        header: header(5, 6, "camera"),
        format: "png".into(),
        data: vec![0x89, b'P', b'N', b'G', 0, 255, 7],
    }
}

fn mesh() -> MeshFile {
    MeshFile {
        filename: "m.stl".into(),
        data: vec![1, 2, 3],
    }
}

fn marker() -> Marker {
    Marker {
        header: header(7, 8, WORLD_FRAME),
        ns: "agents".into(),
        id: 3,
        r#type: Marker::SPHERE_LIST,
        action: Marker::ADD,
        pose: pose(),
        scale: Vector3::new(0.2, 0.2, 0.2),
        color: ColorRGBA::new(1.0, 0.5, 0.0, 0.75),
        lifetime: Duration::new(1, 500_000_000),
        frame_locked: true,
        points: vec![Point::new(1.0, 2.0, 3.0), Point::new(-1.0, 0.5, 0.0)],
        colors: vec![ColorRGBA::new(1.0, 0.0, 0.0, 1.0)],
        texture_resource: "embedded://tex".into(),
        texture: image(),
        uv_coordinates: vec![UVCoordinate { u: 0.0, v: 0.5 }],
        text: "agent \u{fc} 3".into(),
        mesh_resource: String::new(),
        mesh_file: mesh(),
        mesh_use_embedded_materials: true,
    }
}

fn status() -> DiagnosticStatus {
    DiagnosticStatus {
        level: DiagnosticStatus::WARN,
        name: "/agent_3".into(),
        message: "edge 3<-1 silent".into(),
        hardware_id: "host/42".into(),
        values: vec![
            KeyValue::new("sensor_timeout", "2"),
            KeyValue::new("age_steering_s", "0.010"),
        ],
    }
}

fn steering() -> SteeringCommand {
    SteeringCommand {
        header: header(9, 10_000_000, WORLD_FRAME),
        linear_acceleration: Vector3::new(0.1, -0.2, 0.0),
        angular_acceleration: Vector3::new(0.0, 0.0, 0.05),
        orientation: Quaternion::new(0.0, 0.0, 0.14943813247359922, 0.9887710779360422),
        angular_velocity: Vector3::new(0.0, 0.0, 0.3),
    }
}

/// Validation of a decoded message as the nodes apply it; `Ok(None)` for types the nodes do
/// not validate beyond decoding. An error must name a field of the message.
type Validate<T> = fn(&T) -> Option<(Result<(), String>, &'static [&'static str])>;

fn no_validation<T>(_: &T) -> Option<(Result<(), String>, &'static [&'static str])> {
    None
}

/// One decoder target: the message type, a valid encoding, and the check of one input.
struct Target {
    type_name: &'static str,
    valid: Vec<u8>,
    check: Box<dyn Fn(&[u8]) -> Result<bool, TestCaseError>>,
}

fn target<T>(sample: T, validate: Validate<T>) -> Target
where
    T: RosMessage + PartialEq + std::fmt::Debug + 'static,
{
    let valid = cdr_bytes(&sample).expect("the sample encodes");
    let decoded: T = decode_cdr(&valid).expect("the sample decodes");
    assert_eq!(decoded, sample, "{}: sample round trip", T::TYPE_NAME);
    Target {
        type_name: T::TYPE_NAME,
        valid,
        check: Box::new(move |bytes: &[u8]| {
            let value: T = match decode_cdr(bytes) {
                Ok(v) => v,
                Err(e) => {
                    prop_assert!(
                        e.contains(T::TYPE_NAME),
                        "decoding error does not name the type {}: {}",
                        T::TYPE_NAME,
                        e
                    );
                    return Ok(false);
                }
            };
            // what decodes re-encodes, and the re-encoding decodes to the same bytes again
            let again = cdr_bytes(&value).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let twice: T = decode_cdr(&again)
                .map_err(|e| TestCaseError::fail(format!("re-encoded value fails: {e}")))?;
            let again2 = cdr_bytes(&twice).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(
                &again,
                &again2,
                "{}: re-encoding is not stable",
                T::TYPE_NAME
            );
            if let Some((Err(e), fields)) = validate(&value) {
                prop_assert!(
                    fields.iter().any(|f| e.contains(f)),
                    "{}: validation error names no field ({:?}): {}",
                    T::TYPE_NAME,
                    fields,
                    e
                );
            }
            Ok(true)
        }),
    }
}

fn transform_stamped() -> TransformStamped {
    TransformStamped {
        header: header(12, 500_000_000, WORLD_FRAME),
        child_frame_id: "team_a/agent_1".into(),
        transform: Transform {
            translation: Vector3::new(1.0, 2.0, 0.0),
            rotation: Quaternion::new(0.0, 0.0, 0.0, 1.0),
        },
    }
}

fn targets() -> Vec<Target> {
    vec![
        target(Time::new(1_700_000_123, 456_789_012), no_validation),
        target(Duration::new(5, 250_000_000), no_validation),
        target(header(-1, 999_999_999, "agent_1/base_link"), no_validation),
        target(ColorRGBA::new(0.125, 0.5, 0.75, 1.0), no_validation),
        target(Vector3::new(1.5, -2.25, 0.001), no_validation),
        target(Point::new(10.0, -0.5, 3.0), no_validation),
        target(
            Quaternion::new(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
            no_validation,
        ),
        target(pose(), no_validation),
        target(pose_cov(), no_validation),
        target(twist(), no_validation),
        target(twist_cov(), no_validation),
        target(
            Accel::new(Vector3::new(0.1, 0.2, -9.81), Vector3::new(0.0, 0.0, -0.05)),
            |m| Some((convert::operator(m).map(|_| ()), &["linear", "angular"][..])),
        ),
        target(
            AccelStamped {
                header: header(3, 141_592_653, WORLD_FRAME),
                accel: Accel::new(Vector3::new(-0.75, 0.25, 0.0), Vector3::ZERO),
            },
            |m| {
                Some((
                    convert::command(m).map(|_| ()),
                    &["frame_id", "accel.linear", "accel.angular"][..],
                ))
            },
        ),
        target(
            Vector3Stamped {
                header: header(2, 500_000_000, WORLD_FRAME),
                vector: Vector3::new(-1.0, 2.0, 0.0),
            },
            |m| {
                Some((
                    convert::measurement(m).map(|_| ()),
                    &["frame_id", "vector"][..],
                ))
            },
        ),
        target(
            PoseStamped {
                header: header(1_765_800_000, 1, WORLD_FRAME),
                pose: pose(),
            },
            no_validation,
        ),
        target(
            TwistStamped {
                header: header(7, 8, "agent_2"),
                twist: twist(),
            },
            no_validation,
        ),
        target(
            Transform {
                translation: Vector3::new(1.25, -3.5, 0.0),
                rotation: Quaternion::new(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
            },
            no_validation,
        ),
        target(transform_stamped(), no_validation),
        target(
            TFMessage {
                transforms: vec![transform_stamped(), transform_stamped()],
            },
            no_validation,
        ),
        target(
            Odometry {
                header: header(100, 5, WORLD_FRAME),
                child_frame_id: "agent_3".into(),
                pose: pose_cov(),
                twist: twist_cov(),
            },
            |m| {
                Some((
                    convert::odometry_state(m).map(|_| ()),
                    &["frame_id", "pose.pose.position", "twist.twist.linear"][..],
                ))
            },
        ),
        target(
            Clock {
                clock: Time::new(42, 1),
            },
            no_validation,
        ),
        target(image(), no_validation),
        target(UVCoordinate { u: 0.25, v: 0.75 }, no_validation),
        target(mesh(), no_validation),
        target(marker(), no_validation),
        target(
            MarkerArray {
                markers: vec![marker(), Marker::default()],
            },
            no_validation,
        ),
        target(
            Log {
                stamp: Time::new(3, 4),
                level: Log::WARN,
                name: "agent_node".into(),
                msg: "stale input from agent_2".into(),
                file: "agent_node/src/main.rs".into(),
                function: "on_measurement".into(),
                line: 123,
            },
            no_validation,
        ),
        target(steering(), |m| {
            Some((
                convert::steering(m).map(|_| ()),
                &[
                    "frame_id",
                    "linear_acceleration",
                    "angular_acceleration",
                    "orientation",
                    "angular_velocity",
                ][..],
            ))
        }),
        target(
            KeyValue::new("dropped_measurement_invalid", "3"),
            no_validation,
        ),
        target(status(), no_validation),
        target(
            DiagnosticArray {
                header: header(11, 12, ""),
                status: vec![status(), DiagnosticStatus::default()],
            },
            no_validation,
        ),
    ]
}

/// Hostile values for an aligned 32-bit word (length prefixes, counts, enum tags).
const WORDS: &[u32] = &[
    0,
    1,
    2,
    3,
    4,
    0x7f,
    0xff,
    0xffff,
    0x0010_0000,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
];

/// Encapsulation headers: CDR_BE, CDR_LE, PL_CDR_BE, PL_CDR_LE, XCDR2 variants, junk.
const HEADERS: &[[u8; 4]] = &[
    [0, 0, 0, 0],
    [0, 1, 0, 0],
    [0, 2, 0, 0],
    [0, 3, 0, 0],
    [0, 6, 0, 0],
    [0, 7, 0, 0],
    [0, 10, 0, 0],
    [0, 11, 0, 0],
    [0, 1, 0xff, 0xff],
    [0xff, 0xff, 0, 0],
];

/// One byte-level mutation; positions are reduced modulo the length.
#[derive(Debug, Clone)]
enum ByteOp {
    FlipBit(usize, u8),
    SetByte(usize, u8),
    Truncate(usize),
    Extend(Vec<u8>),
    Insert(usize, Vec<u8>),
    Delete(usize, u8),
    Header(usize),
    /// Set the i-th aligned word of the body (little endian, big endian when `bool`) to
    /// `WORDS[j]`, or to the word's own value plus one when j is past the table.
    Word(usize, usize, bool),
}

fn byte_op() -> impl Strategy<Value = ByteOp> {
    let ix = any::<usize>();
    prop_oneof![
        1 => (ix, 0u8..8).prop_map(|(i, b)| ByteOp::FlipBit(i, b)),
        1 => (ix, any::<u8>()).prop_map(|(i, b)| ByteOp::SetByte(i, b)),
        1 => ix.prop_map(ByteOp::Truncate),
        1 => proptest::collection::vec(any::<u8>(), 1..16).prop_map(ByteOp::Extend),
        1 => (ix, proptest::collection::vec(any::<u8>(), 1..8)).prop_map(|(i, b)| ByteOp::Insert(i, b)),
        1 => (ix, 1u8..8).prop_map(|(i, n)| ByteOp::Delete(i, n)),
        1 => ix.prop_map(ByteOp::Header),
        4 => (ix, 0..WORDS.len() + 2, any::<bool>()).prop_map(|(i, j, be)| ByteOp::Word(i, j, be)),
    ]
}

fn apply(bytes: &mut Vec<u8>, op: &ByteOp) {
    let len = bytes.len();
    match op {
        ByteOp::FlipBit(i, b) if len > 0 => bytes[i % len] ^= 1 << b,
        ByteOp::SetByte(i, v) if len > 0 => bytes[i % len] = *v,
        ByteOp::Truncate(i) => bytes.truncate(i % (len + 1)),
        ByteOp::Extend(b) => bytes.extend_from_slice(b),
        ByteOp::Insert(i, b) => {
            let at = i % (len + 1);
            bytes.splice(at..at, b.iter().copied());
        }
        ByteOp::Delete(i, n) if len > 0 => {
            let at = i % len;
            bytes.drain(at..(at + usize::from(*n)).min(len));
        }
        ByteOp::Header(h) if len >= 4 => bytes[..4].copy_from_slice(&HEADERS[h % HEADERS.len()]),
        ByteOp::Word(i, j, be) if len >= 8 => {
            let words = (len - 4) / 4;
            let at = 4 + 4 * (i % words);
            let old = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
            let w = WORDS.get(*j).copied().unwrap_or(old.wrapping_add(1));
            let b = if *be {
                w.to_be_bytes()
            } else {
                w.to_le_bytes()
            };
            bytes[at..at + 4].copy_from_slice(&b);
        }
        _ => {}
    }
}

/// Inputs for one type: arbitrary bytes (a valid header in front half the time) or 1 to 4
/// mutations of the valid encoding.
fn inputs(valid: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let mutated = proptest::collection::vec(byte_op(), 1..=4).prop_map(move |ops| {
        let mut b = valid.clone();
        for op in &ops {
            apply(&mut b, op);
        }
        b
    });
    let arbitrary = (
        any::<bool>(),
        proptest::collection::vec(any::<u8>(), 0..300),
    )
        .prop_map(|(h, mut b)| {
            if h {
                b.splice(0..0, [0, 1, 0, 0]);
            }
            b
        });
    prop_oneof![1 => arbitrary, 4 => mutated]
}

#[test]
fn the_targets_cover_every_message_type() {
    let covered: Vec<&str> = targets().iter().map(|t| t.type_name).collect();
    for info in MESSAGE_TYPES {
        assert!(
            covered.contains(&info.type_name),
            "{} has no fuzz target",
            info.type_name
        );
    }
}

#[test]
fn decoders_never_panic_and_errors_name_the_type() {
    let seed = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_cd12);
    let mut total = 0u64;
    let start = Instant::now();
    for t in targets() {
        let mut runner = TestRunner::new(Config {
            cases: CASES,
            failure_persistence: None,
            rng_seed: RngSeed::Fixed(seed),
            ..Config::default()
        });
        let (runs, decoded) = (Cell::new(0u64), Cell::new(0u64));
        let slowest = Cell::new(StdDuration::ZERO);
        let result = runner.run(&inputs(t.valid.clone()), |bytes| {
            runs.set(runs.get() + 1);
            let at = Instant::now();
            let ok = (t.check)(&bytes)?;
            slowest.set(slowest.get().max(at.elapsed()));
            decoded.set(decoded.get() + u64::from(ok));
            Ok(())
        });
        if let Err(e) = result {
            panic!("fuzz cdr {}: {e}", t.type_name);
        }
        assert!(
            runs.get() >= u64::from(CASES),
            "{}: cases skipped",
            t.type_name
        );
        assert!(
            slowest.get() < StdDuration::from_millis(500),
            "{}: a case took {:?}",
            t.type_name,
            slowest.get()
        );
        eprintln!(
            "fuzz cdr {}: {} cases, {} decoded, slowest {:.2} ms",
            t.type_name,
            runs.get(),
            decoded.get(),
            slowest.get().as_secs_f64() * 1e3
        );
        total += runs.get();
    }
    eprintln!(
        "fuzz cdr: {total} cases over {} types in {:.1} s",
        MESSAGE_TYPES.len(),
        start.elapsed().as_secs_f64()
    );
}
