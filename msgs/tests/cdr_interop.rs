//! CDR wire format of every message type, as RustDDS (and so ros2-client 0.12) puts it on the
//! wire, checked against hand-computed bytes here and against an independent encoder (the
//! `rosbags` Python package with its ROS 2 Jazzy type store) by
//! `tests/cdr_interop/run.sh` at the workspace root.
//!
//! How ros2-client encodes: `Publisher<M>` wraps a RustDDS `no_key::DataWriterCdr<M>`, that is
//! a `DataWriter<M, CDRSerializerAdapter<M, LittleEndian>>`. The adapter's `to_bytes` gives
//! the CDR body (alignment counted from the start of the body) and its `output_encoding` the
//! representation identifier `CDR_LE` (00 01); RustDDS sends them as a `SerializedPayload`:
//! identifier, two option bytes 00 00, body, with no trailing padding. A `Subscription<M>`
//! decodes with `CDRDeserializerAdapter<M>` after checking the identifier. The helpers
//! [`wire_bytes`] and [`decode_wire`] do exactly that.
//!
//! `rosbags`' `Typestore.serialize_cdr` also returns the 4-byte encapsulation header
//! (00 01 00 00 for little endian) followed by the body, so the two byte strings are compared
//! whole, header included.
//!
//! Without environment variables this test checks known bytes and lengths and round trips.
//! With `CDR_INTEROP_DIR=<dir>`:
//! - `CDR_INTEROP_PHASE=export` (the default) writes `<dir>/manifest.json`,
//!   `<dir>/rust/<key>.bin` (wire bytes of each sample) and `<dir>/definitions/*.msg`;
//! - `CDR_INTEROP_PHASE=verify` reads `<dir>/rosbags/<key>.bin` (written by
//!   `tests/cdr_interop/check_cdr.py`), decodes each with RustDDS, compares with the sample and
//!   re-encodes, writes `<dir>/results_rust.json` and fails on any mismatch.
//!
//! The samples must stay identical to `SAMPLES` in `tests/cdr_interop/check_cdr.py`.

use std::{
    collections::{BTreeMap, BTreeSet},
    fmt::Debug,
    fs,
    path::{Path, PathBuf},
};

use formation_msgs::{
    Accel, AccelStamped, Clock, ColorRGBA, CompressedImage, DiagnosticArray, DiagnosticStatus,
    Duration, Header, KeyValue, Log, Marker, MarkerArray, MeshFile, Odometry, Point, Pose,
    PoseStamped, PoseWithCovariance, Quaternion, RosMessage, SteeringCommand, TFMessage, Time,
    Transform, TransformStamped, Twist, TwistStamped, TwistWithCovariance, UVCoordinate, Vector3,
    Vector3Stamped, MESSAGE_TYPES, WORLD_FRAME,
};
use rustdds::{
    bytes::Bytes,
    no_key::{DeserializerAdapter, SerializerAdapter},
    CDRDeserializerAdapter, CDRSerializerAdapter, RepresentationIdentifier, SerializedPayload,
};
use serde::{de::DeserializeOwned, Serialize};

/// The serialized payload RustDDS sends for `value`: 4-byte encapsulation header + CDR body.
fn wire_bytes<T: Serialize>(value: &T) -> Vec<u8> {
    let body = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::to_bytes(value)
        .expect("CDR serialization");
    let encoding = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::output_encoding();
    assert_eq!(encoding, RepresentationIdentifier::CDR_LE);
    Bytes::from(SerializedPayload::new_from_bytes(encoding, body)).to_vec()
}

/// Decodes a serialized payload the way a RustDDS reader does.
fn decode_wire<T: DeserializeOwned>(wire: &[u8]) -> Result<T, String> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(wire))
        .map_err(|e| format!("bad serialized payload: {e}"))?;
    let encoding = payload.representation_identifier;
    if !<CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::supported_encodings()
        .contains(&encoding)
    {
        return Err(format!(
            "unsupported representation identifier {encoding:?}"
        ));
    }
    <CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::from_bytes(&payload.value, encoding)
        .map_err(|e| format!("CDR decoding failed: {e}"))
}

type Check = Box<dyn Fn(&[u8]) -> Result<(), String>>;

/// One sample value, its type and its wire bytes, and a check for foreign bytes.
struct Sample {
    key: String,
    type_name: &'static str,
    wire: Vec<u8>,
    /// Decodes foreign bytes, compares with the sample value and re-encodes.
    check_foreign: Check,
}

fn sample<T>(variant: &str, value: T) -> Sample
where
    T: RosMessage + PartialEq + Debug + 'static,
{
    let wire = wire_bytes(&value);
    let expected_wire = wire.clone();
    Sample {
        key: format!("{}__{variant}", T::TYPE_NAME.replace('/', "__")),
        type_name: T::TYPE_NAME,
        wire,
        check_foreign: Box::new(move |foreign: &[u8]| {
            let decoded: T = decode_wire(foreign)?;
            if decoded != value {
                return Err(format!("decoded {decoded:?}\n  expected {value:?}"));
            }
            let again = wire_bytes(&decoded);
            if again != foreign {
                return Err(format!(
                    "re-encoding differs: {}",
                    first_difference(&again, foreign)
                ));
            }
            if again != expected_wire {
                return Err("re-encoding differs from the Rust sample bytes".into());
            }
            Ok(())
        }),
    }
}

fn first_difference(a: &[u8], b: &[u8]) -> String {
    let at = a
        .iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .unwrap_or(a.len().min(b.len()));
    let window = |v: &[u8]| hex(&v[at.saturating_sub(8)..(at + 8).min(v.len())]);
    format!(
        "lengths {} vs {}, first difference at byte {at}: {} vs {}",
        a.len(),
        b.len(),
        window(a),
        window(b)
    )
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

// ---- Sample values (mirrored in tests/cdr_interop/check_cdr.py) ----------------------------

fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
    Header::new(Time::new(sec, nanosec), frame_id)
}

fn pose() -> Pose {
    Pose {
        position: Point::new(10.0, -0.5, std::f64::consts::PI),
        orientation: Quaternion::new(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
    }
}

fn twist() -> Twist {
    Twist::new(Vector3::new(0.5, -1.25, 0.0), Vector3::new(0.0, 0.0, 0.3))
}

fn pose_with_covariance() -> PoseWithCovariance {
    PoseWithCovariance {
        pose: pose(),
        covariance: std::array::from_fn(|i| i as f64 * 0.5 - 3.0),
    }
}

fn twist_with_covariance() -> TwistWithCovariance {
    TwistWithCovariance {
        twist: twist(),
        covariance: std::array::from_fn(|i| 0.01 * i as f64),
    }
}

fn marker_full() -> Marker {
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
        points: vec![
            Point::new(1.0, 2.0, 3.0),
            Point::new(-1.0, 0.5, 0.0),
            Point::new(0.0, 0.0, -7.5),
        ],
        colors: vec![
            ColorRGBA::new(1.0, 0.0, 0.0, 1.0),
            ColorRGBA::new(0.0, 1.0, 0.0, 0.5),
            ColorRGBA::new(0.0, 0.0, 1.0, 0.25),
        ],
        texture_resource: "embedded://tex".into(),
        texture: CompressedImage {
            header: header(1, 2, "cam"),
            format: "png".into(),
            data: vec![1, 2, 3, 4, 5],
        },
        uv_coordinates: vec![
            UVCoordinate { u: 0.0, v: 0.5 },
            UVCoordinate { u: 1.0, v: 0.25 },
        ],
        text: "agent \u{fc} 3".into(),
        mesh_resource: String::new(),
        mesh_file: MeshFile {
            filename: "a.stl".into(),
            data: vec![9, 8, 7],
        },
        mesh_use_embedded_materials: true,
    }
}

fn marker_text() -> Marker {
    Marker {
        header: header(7, 8, WORLD_FRAME),
        ns: "labels".into(),
        id: -1,
        r#type: Marker::TEXT_VIEW_FACING,
        action: Marker::MODIFY,
        scale: Vector3::new(0.0, 0.0, 0.3),
        color: ColorRGBA::new(1.0, 1.0, 1.0, 1.0),
        text: "p^s".into(),
        ..Marker::default()
    }
}

fn samples() -> Vec<Sample> {
    vec![
        sample("basic", Time::new(1_700_000_123, 456_789_012)),
        sample("negative", Time::new(-2, 300_000_000)),
        sample("basic", Duration::new(5, 250_000_000)),
        sample("world", header(12, 345_678_901, WORLD_FRAME)),
        sample("empty_frame", header(0, 0, "")),
        sample("long_frame", header(-1, 999_999_999, "agent_1/base_link")),
        sample("basic", ColorRGBA::new(0.125, 0.5, 0.75, 1.0)),
        sample("basic", Vector3::new(1.5, -2.25, 0.001)),
        sample("basic", Point::new(10.0, -0.5, std::f64::consts::PI)),
        sample(
            "basic",
            Quaternion::new(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
        ),
        sample("default", Quaternion::default()),
        sample("basic", pose()),
        sample("basic", pose_with_covariance()),
        sample("basic", twist()),
        sample("basic", twist_with_covariance()),
        sample(
            "basic",
            Accel::new(Vector3::new(0.1, 0.2, -9.81), Vector3::new(0.0, 0.0, -0.05)),
        ),
        sample(
            "basic",
            AccelStamped {
                header: header(3, 141_592_653, WORLD_FRAME),
                accel: Accel::new(Vector3::new(-0.75, 0.25, 0.0), Vector3::ZERO),
            },
        ),
        sample(
            "basic",
            Vector3Stamped {
                header: header(2, 500_000_000, WORLD_FRAME),
                vector: Vector3::new(-1.0, 2.0, 0.0),
            },
        ),
        sample(
            "basic",
            PoseStamped {
                header: header(1_765_800_000, 123_456_789, WORLD_FRAME),
                pose: pose(),
            },
        ),
        sample(
            "basic",
            TwistStamped {
                header: header(7, 8, "team_a/agent_2"),
                twist: twist(),
            },
        ),
        sample("basic", transform()),
        sample("basic", transform_stamped()),
        sample(
            "two",
            TFMessage {
                transforms: vec![
                    transform_stamped(),
                    TransformStamped {
                        header: header(4, 0, WORLD_FRAME),
                        child_frame_id: "formation".into(),
                        transform: Transform::default(),
                    },
                ],
            },
        ),
        sample("empty", TFMessage::default()),
        sample(
            "basic",
            Odometry {
                header: header(100, 5, WORLD_FRAME),
                child_frame_id: "agent_3".into(),
                pose: pose_with_covariance(),
                twist: twist_with_covariance(),
            },
        ),
        sample(
            "basic",
            Clock {
                clock: Time::new(42, 1),
            },
        ),
        sample(
            "basic",
            CompressedImage {
                header: header(5, 6, "camera"),
                format: "png".into(),
                data: vec![0x89, b'P', b'N', b'G', 0, 255, 7],
            },
        ),
        sample("basic", UVCoordinate { u: 0.25, v: 0.75 }),
        sample(
            "basic",
            MeshFile {
                filename: "m.stl".into(),
                data: vec![1, 2, 3],
            },
        ),
        sample("full", marker_full()),
        sample("text", marker_text()),
        sample("default", Marker::default()),
        sample(
            "two",
            MarkerArray {
                markers: vec![marker_full(), marker_text()],
            },
        ),
        sample("empty", MarkerArray::default()),
        sample(
            "basic",
            Log {
                stamp: Time::new(3, 4),
                level: Log::WARN,
                name: "agent_node".into(),
                msg: "stale input from agent_2".into(),
                file: "agent_node/src/main.rs".into(),
                function: "on_measurement".into(),
                line: 123,
            },
        ),
        sample(
            "basic",
            SteeringCommand {
                header: header(9, 10, WORLD_FRAME),
                linear_acceleration: Vector3::new(0.1, -0.2, 0.0),
                angular_acceleration: Vector3::new(0.0, 0.0, 0.05),
                orientation: Quaternion::new(0.0, 0.0, 0.14943813247359922, 0.9887710779360422),
                angular_velocity: Vector3::new(0.0, 0.0, 0.3),
            },
        ),
        sample("default", SteeringCommand::default()),
        sample("basic", KeyValue::new("dropped_measurement_invalid", "3")),
        sample("basic", diagnostic_status()),
        sample(
            "two",
            DiagnosticArray {
                header: header(11, 12, ""),
                status: vec![diagnostic_status(), DiagnosticStatus::default()],
            },
        ),
        sample("empty", DiagnosticArray::default()),
    ]
}

fn transform() -> Transform {
    Transform {
        translation: Vector3::new(1.25, -3.5, 0.0),
        rotation: Quaternion::new(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
    }
}

fn transform_stamped() -> TransformStamped {
    TransformStamped {
        header: header(12, 500_000_000, WORLD_FRAME),
        child_frame_id: "team_a/agent_1".into(),
        transform: transform(),
    }
}

fn diagnostic_status() -> DiagnosticStatus {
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

// ---- Tests that need nothing outside this crate -------------------------------------------

const LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

fn with_header(body: &[u8]) -> Vec<u8> {
    let mut out = LE_HEADER.to_vec();
    out.extend_from_slice(body);
    out
}

#[test]
fn known_bytes_computed_by_hand() {
    // Vector3 (1, -2, 0.5): three little-endian doubles, no padding.
    let mut body = Vec::new();
    for x in [1.0_f64, -2.0, 0.5] {
        body.extend_from_slice(&x.to_le_bytes());
    }
    assert_eq!(
        wire_bytes(&Vector3::new(1.0, -2.0, 0.5)),
        with_header(&body)
    );
    assert_eq!(
        &body[..8],
        &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f],
        "1.0 as an IEEE double"
    );

    // Time {sec: -2, nanosec: 300_000_000}.
    assert_eq!(
        wire_bytes(&Time::new(-2, 300_000_000)),
        with_header(&[0xfe, 0xff, 0xff, 0xff, 0x00, 0xa3, 0xe1, 0x11])
    );

    // Header {stamp {1, 2}, "ab"}: string = u32 length including the NUL, bytes, NUL.
    assert_eq!(
        wire_bytes(&header(1, 2, "ab")),
        with_header(&[1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0])
    );

    // Empty string: length 1 and a lone NUL.
    assert_eq!(
        wire_bytes(&header(0, 0, "")),
        with_header(&[0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0])
    );

    // Log: the u8 level is followed by 3 bytes of padding before the next string length.
    let log = Log {
        stamp: Time::new(1, 2),
        level: Log::DEBUG,
        name: "n".into(),
        msg: String::new(),
        file: "f".into(),
        function: String::new(),
        line: 7,
    };
    #[rustfmt::skip]
    let expected = [
        1, 0, 0, 0, 2, 0, 0, 0,  // stamp
        10, 0, 0, 0,             // level, padding
        2, 0, 0, 0, b'n', 0,     // name
        0, 0,                    // padding
        1, 0, 0, 0, 0,           // msg ""
        0, 0, 0,                 // padding
        2, 0, 0, 0, b'f', 0,     // file
        0, 0,                    // padding
        1, 0, 0, 0, 0,           // function ""
        0, 0, 0,                 // padding
        7, 0, 0, 0,              // line
    ];
    assert_eq!(wire_bytes(&log), with_header(&expected));

    // MeshFile: uint8[] is a u32 count and the raw bytes (not a sequence of padded elements).
    assert_eq!(
        wire_bytes(&MeshFile {
            filename: "a".into(),
            data: vec![9, 8, 7]
        }),
        with_header(&[2, 0, 0, 0, b'a', 0, 0, 0, 3, 0, 0, 0, 9, 8, 7])
    );

    // Bools are one byte; Marker's trailing bool is the last byte.
    let marker = wire_bytes(&Marker {
        mesh_use_embedded_materials: true,
        ..Marker::default()
    });
    assert_eq!(marker.last(), Some(&1));
}

#[test]
fn known_lengths() {
    // Fixed arrays carry no length prefix: 7 doubles of pose + 36 of covariance.
    assert_eq!(
        wire_bytes(&pose_with_covariance()).len(),
        4 + 7 * 8 + 36 * 8
    );
    assert_eq!(
        wire_bytes(&twist_with_covariance()).len(),
        4 + 6 * 8 + 36 * 8
    );
    // Header with "world": 8 (stamp) + 4 + 6 = 18, padded to 24 before the doubles.
    let stamped = Vector3Stamped {
        header: header(2, 0, WORLD_FRAME),
        vector: Vector3::ZERO,
    };
    assert_eq!(wire_bytes(&stamped).len(), 4 + 24 + 24);
    // Odometry: header 18 -> 20, child "agent_3" 4 + 8 -> 32, pose 344 -> 376, twist 336 -> 712.
    let odometry = Odometry {
        header: header(100, 5, WORLD_FRAME),
        child_frame_id: "agent_3".into(),
        pose: pose_with_covariance(),
        twist: twist_with_covariance(),
    };
    assert_eq!(wire_bytes(&odometry).len(), 4 + 712);
    // SteeringCommand: header with "world" 18 -> 24, then 3 + 3 + 4 + 3 doubles; with the
    // default empty frame_id the header is 13 -> 16.
    let steering = SteeringCommand {
        header: Header::world(Time::ZERO),
        ..Default::default()
    };
    assert_eq!(wire_bytes(&steering).len(), 4 + 24 + 13 * 8);
    assert_eq!(
        wire_bytes(&SteeringCommand::default()).len(),
        4 + 16 + 13 * 8
    );
    assert_eq!(wire_bytes(&Clock::default()).len(), 4 + 8);
}

#[test]
fn every_sample_round_trips_through_rustdds() {
    for sample in samples() {
        (sample.check_foreign)(&sample.wire).unwrap_or_else(|e| panic!("{}: {e}", sample.key));
    }
}

#[test]
fn samples_cover_every_type_and_keys_are_unique() {
    let samples = samples();
    let keys: BTreeSet<&str> = samples.iter().map(|s| s.key.as_str()).collect();
    assert_eq!(keys.len(), samples.len(), "duplicate sample key");
    let covered: BTreeSet<&str> = samples.iter().map(|s| s.type_name).collect();
    let all: BTreeSet<&str> = MESSAGE_TYPES.iter().map(|info| info.type_name).collect();
    assert_eq!(covered, all);
}

#[test]
fn truncated_or_foreign_payloads_are_rejected() {
    let wire = wire_bytes(&marker_full());
    assert!(decode_wire::<Marker>(&wire[..wire.len() - 1]).is_err());
    assert!(decode_wire::<Marker>(&wire[..3]).is_err());
    let mut xcdr2 = wire.clone();
    xcdr2[1] = 0x07; // CDR2_LE: not what ros2-client speaks
    assert!(decode_wire::<Marker>(&xcdr2).is_err());
    let mut truncated_header = wire_bytes(&Vector3Stamped::default());
    truncated_header.truncate(4 + 12);
    assert!(decode_wire::<Vector3Stamped>(&truncated_header).is_err());
    // A bool byte other than 0 or 1 is an error, not silently true.
    let mut bad_bool = wire_bytes(&Marker::default());
    *bad_bool.last_mut().unwrap() = 2;
    assert!(decode_wire::<Marker>(&bad_bool).is_err());
    assert!(decode_wire::<Marker>(&wire_bytes(&Marker::default())).is_ok());
}

// ---- Exchange with the Python side ----------------------------------------------------------

#[test]
fn interop_exchange() {
    let Some(dir) = std::env::var_os("CDR_INTEROP_DIR").map(PathBuf::from) else {
        eprintln!("CDR_INTEROP_DIR not set: run tests/cdr_interop/run.sh for the rosbags check");
        return;
    };
    match std::env::var("CDR_INTEROP_PHASE").as_deref() {
        Ok("export") | Err(_) => export(&dir),
        Ok("verify") => verify(&dir),
        Ok(other) => panic!("CDR_INTEROP_PHASE must be export or verify, not {other:?}"),
    }
}

fn export(dir: &Path) {
    fs::create_dir_all(dir.join("rust")).unwrap();
    fs::create_dir_all(dir.join("definitions")).unwrap();
    let mut samples_json = Vec::new();
    for sample in samples() {
        fs::write(
            dir.join("rust").join(format!("{}.bin", sample.key)),
            &sample.wire,
        )
        .unwrap();
        samples_json.push(serde_json::json!({"key": sample.key, "type_name": sample.type_name}));
    }
    let mut types_json = Vec::new();
    for info in MESSAGE_TYPES {
        let file = format!("{}.msg", info.type_name.replace('/', "__"));
        fs::write(dir.join("definitions").join(&file), info.definition).unwrap();
        types_json.push(serde_json::json!({
            "type_name": info.type_name,
            "dds_type_name": info.dds_type_name,
            "definition_file": format!("definitions/{file}"),
        }));
    }
    let manifest = serde_json::json!({"samples": samples_json, "types": types_json});
    fs::write(
        dir.join("manifest.json"),
        serde_json::to_string_pretty(&manifest).unwrap(),
    )
    .unwrap();
    eprintln!(
        "cdr_interop: exported {} samples to {}",
        samples_json.len(),
        dir.display()
    );
}

fn verify(dir: &Path) {
    let mut results = BTreeMap::new();
    for sample in samples() {
        let path = dir.join("rosbags").join(format!("{}.bin", sample.key));
        let outcome = match fs::read(&path) {
            Ok(foreign) => (sample.check_foreign)(&foreign),
            Err(e) => Err(format!("cannot read {}: {e}", path.display())),
        };
        results.insert(
            format!("rustdds decodes rosbags bytes: {}", sample.key),
            outcome.err(),
        );
    }
    fs::write(
        dir.join("results_rust.json"),
        serde_json::to_string_pretty(&results).unwrap(),
    )
    .unwrap();
    let failures: Vec<String> = results
        .iter()
        .filter_map(|(name, error)| error.as_ref().map(|e| format!("{name}: {e}")))
        .collect();
    assert!(failures.is_empty(), "mismatches:\n{}", failures.join("\n"));
}
