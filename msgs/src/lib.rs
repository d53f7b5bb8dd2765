//! Serde mirrors of the ROS 2 (Jazzy) message types that the formation nodes exchange.
//!
//! Every struct here has the field names, field types and field **order** of its ROS 2 `.msg`
//! definition, so that serializing it with RustDDS's CDR serializer (what `ros2-client`
//! publishes with: little-endian plain CDR) gives the same bytes as a C++ or Python ROS 2 node.
//! CDR is positional: reordering fields, or turning a fixed array into a `Vec`, silently breaks
//! interoperability. The integration test `tests/cdr_interop.rs` together with
//! `tests/cdr_interop/run.sh` at the workspace root checks every type byte for byte against an
//! independent encoder (the `rosbags` Python package and its Jazzy type store).
//!
//! # Frames
//!
//! Frames follow [REP-103](https://www.ros.org/reps/rep-0103.html): right-handed, x forward,
//! y left, z up. The only inertial frame is [`WORLD_FRAME`] (`"world"`); every vector on
//! every topic below is expressed in it, and `header.frame_id` says so. Quaternions are
//! Hamilton, scalar last (`x, y, z, w`), as everywhere in ROS.
//!
//! # Units
//!
//! SI throughout: metres, seconds, m/s, m/s², radians, rad/s, rad/s². Time stamps are
//! [`builtin_interfaces::Time`] (seconds and nanoseconds); with `/use_sim_time` they carry the
//! simulated time published on `/clock`.
//!
//! # Topics
//!
//! Agents are numbered from 1, as in the paper.
//!
//! | topic | type | publisher -> subscribers |
//! |---|---|---|
//! | `/agent_<i>/relative_position/agent_<j>` | [`Vector3Stamped`] (p_i - p_j, world orientation) | plant_sim (sensor) -> agent i |
//! | `/agent_<i>/cmd_accel` | [`AccelStamped`] (u_i) | agent i -> plant_sim |
//! | `/agent_<i>/odom` | [`Odometry`] (ground truth) | plant_sim -> viewers |
//! | `/formation/steering` | [`SteeringCommand`] | pilot -> all agents |
//! | `/formation/steering_point` | [`Odometry`] (p^s, v^s) | plant_sim -> pilot |
//! | `/formation/markers` | [`MarkerArray`] | plant_sim -> RViz/Foxglove |
//! | `agent_<i>/pose` | [`PoseStamped`] | a robot or motion capture -> agents, pilot (`--sensing poses`) |
//! | `agent_<i>/cmd_vel` | [`Twist`] or [`TwistStamped`] (body frame) | agent i (`--output velocity/unicycle`) -> a robot |
//! | `/tf` | [`TFMessage`] (`world -> <ns>/agent_<i>`, `world -> <ns>/formation`) | plant_sim -> RViz, tf2 |
//! | `/clock` | [`Clock`] | plant_sim (simulated time) |
//! | `/rosout` | [`Log`] | every node |
//! | `/diagnostics` | [`DiagnosticArray`] (1 Hz of wall time, one status per node) | every node |
//!
//! # Type names and definitions
//!
//! Each type implements [`RosMessage`], which gives its ROS name
//! (`geometry_msgs/msg/Vector3`), its DDS name (`geometry_msgs::msg::dds_::Vector3_`) and its
//! complete message definition in the `ros2msg` encoding that rosbag2 writes into MCAP files
//! (top-level `.msg` text, then every dependency after a line of 80 `=` and a `MSG: pkg/Name`
//! line, in rosbag2's order). [`MESSAGE_TYPES`] lists them all.
//!
//! The only custom type, [`SteeringCommand`], is defined by
//! `msgs/ros/formation_msgs/msg/SteeringCommand.msg`, a colcon-buildable ROS 2 interface
//! package; its text is included here verbatim.
//!
//! # Example
//!
//! ```
//! use formation_msgs::{Header, RosMessage, Time, Vector3, Vector3Stamped};
//!
//! let delta = Vector3Stamped {
//!     header: Header::world(Time::from_secs_f64(-1.7)),
//!     vector: Vector3::new(1.0, -0.5, 0.0),
//! };
//! assert_eq!(delta.header.stamp, Time::new(-2, 300_000_000)); // ROS convention
//! assert_eq!(delta.header.stamp.to_secs_f64(), -1.7);
//! assert!(delta.vector.is_finite());
//! assert_eq!(Vector3Stamped::TYPE_NAME, "geometry_msgs/msg/Vector3Stamped");
//! assert_eq!(Vector3Stamped::DDS_TYPE_NAME, "geometry_msgs::msg::dds_::Vector3Stamped_");
//! assert!(Vector3Stamped::DEFINITION.contains("\nMSG: std_msgs/Header\n"));
//! ```
#![deny(missing_docs)]

use serde::{de::DeserializeOwned, Serialize};

/// Name of the inertial frame (REP-103) in which all positions, velocities and accelerations
/// on the formation topics are expressed.
pub const WORLD_FRAME: &str = "world";

/// The delimiter line that separates the dependent definitions in the `ros2msg` encoding
/// (exactly 80 `=` characters, without the newline).
pub const DEFINITION_DELIMITER: &str =
    "================================================================================";

/// A ROS 2 message type: names and definition text.
///
/// Implemented for every type of this crate; the associated constants are what a DDS or MCAP
/// writer needs to announce the type.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// ROS package, e.g. `"geometry_msgs"`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `"Vector3"`.
    const NAME: &'static str;
    /// Full ROS 2 name, e.g. `"geometry_msgs/msg/Vector3"` (what `ros2 topic info` shows).
    const TYPE_NAME: &'static str;
    /// DDS type name, e.g. `"geometry_msgs::msg::dds_::Vector3_"` (what goes into discovery;
    /// the same string `ros2_client::MessageTypeName::new(PACKAGE, NAME).dds_msg_type()` gives).
    const DDS_TYPE_NAME: &'static str;
    /// The `.msg` text of this type alone.
    const MSG_TEXT: &'static str;
    /// The complete definition in the `ros2msg` encoding: [`Self::MSG_TEXT`] followed by the
    /// `.msg` text of every type it depends on, recursively, each preceded by `"\n"`,
    /// [`DEFINITION_DELIMITER`], `"\n"` and `"MSG: pkg/Name\n"`, in the order rosbag2 uses
    /// (depth first, dependencies of each type sorted by name, each type once).
    const DEFINITION: &'static str;
}

/// Names and definition of one message type, as data (see [`MESSAGE_TYPES`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageTypeInfo {
    /// ROS package, e.g. `"geometry_msgs"`.
    pub package: &'static str,
    /// Type name inside the package, e.g. `"Vector3"`.
    pub name: &'static str,
    /// Full ROS 2 name, e.g. `"geometry_msgs/msg/Vector3"`.
    pub type_name: &'static str,
    /// DDS type name, e.g. `"geometry_msgs::msg::dds_::Vector3_"`.
    pub dds_type_name: &'static str,
    /// The `.msg` text of this type alone.
    pub msg_text: &'static str,
    /// The complete `ros2msg` definition (see [`RosMessage::DEFINITION`]).
    pub definition: &'static str,
}

impl MessageTypeInfo {
    /// The info of type `T`.
    pub const fn of<T: RosMessage>() -> Self {
        Self {
            package: T::PACKAGE,
            name: T::NAME,
            type_name: T::TYPE_NAME,
            dds_type_name: T::DDS_TYPE_NAME,
            msg_text: T::MSG_TEXT,
            definition: T::DEFINITION,
        }
    }

    /// The short name used in `.msg` field types and in `MSG:` lines, e.g.
    /// `"geometry_msgs/Vector3"`.
    pub fn short_name(&self) -> String {
        format!("{}/{}", self.package, self.name)
    }
}

/// Every message type of this crate.
pub const MESSAGE_TYPES: &[MessageTypeInfo] = &[
    MessageTypeInfo::of::<Time>(),
    MessageTypeInfo::of::<Duration>(),
    MessageTypeInfo::of::<Header>(),
    MessageTypeInfo::of::<ColorRGBA>(),
    MessageTypeInfo::of::<Vector3>(),
    MessageTypeInfo::of::<Point>(),
    MessageTypeInfo::of::<Quaternion>(),
    MessageTypeInfo::of::<Pose>(),
    MessageTypeInfo::of::<PoseWithCovariance>(),
    MessageTypeInfo::of::<Twist>(),
    MessageTypeInfo::of::<TwistWithCovariance>(),
    MessageTypeInfo::of::<Accel>(),
    MessageTypeInfo::of::<AccelStamped>(),
    MessageTypeInfo::of::<Vector3Stamped>(),
    MessageTypeInfo::of::<PoseStamped>(),
    MessageTypeInfo::of::<TwistStamped>(),
    MessageTypeInfo::of::<Transform>(),
    MessageTypeInfo::of::<TransformStamped>(),
    MessageTypeInfo::of::<TFMessage>(),
    MessageTypeInfo::of::<Odometry>(),
    MessageTypeInfo::of::<Clock>(),
    MessageTypeInfo::of::<CompressedImage>(),
    MessageTypeInfo::of::<UVCoordinate>(),
    MessageTypeInfo::of::<MeshFile>(),
    MessageTypeInfo::of::<Marker>(),
    MessageTypeInfo::of::<MarkerArray>(),
    MessageTypeInfo::of::<Log>(),
    MessageTypeInfo::of::<SteeringCommand>(),
    MessageTypeInfo::of::<KeyValue>(),
    MessageTypeInfo::of::<DiagnosticStatus>(),
    MessageTypeInfo::of::<DiagnosticArray>(),
];

/// Looks a type up in [`MESSAGE_TYPES`] by its full (`pkg/msg/Name`), short (`pkg/Name`) or
/// DDS (`pkg::msg::dds_::Name_`) name.
pub fn find_message_type(name: &str) -> Option<&'static MessageTypeInfo> {
    MESSAGE_TYPES.iter().find(|info| {
        info.type_name == name
            || info.dds_type_name == name
            || name
                .split_once('/')
                .is_some_and(|(package, rest)| package == info.package && rest == info.name)
    })
}

// ------------------------------------------------------------------------------------------
// Definition texts. Field lines are those of ROS 2 Jazzy (constants and default values
// included, comments left out); type references are written fully qualified (`pkg/Name`), which
// every .msg parser resolves the same way as the package-relative spelling.
// ------------------------------------------------------------------------------------------

macro_rules! msg_text {
    (Time) => {
        "int32 sec\nuint32 nanosec\n"
    };
    (Duration) => {
        "int32 sec\nuint32 nanosec\n"
    };
    (Header) => {
        "builtin_interfaces/Time stamp\nstring frame_id\n"
    };
    (ColorRGBA) => {
        "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"
    };
    (Vector3) => {
        "float64 x\nfloat64 y\nfloat64 z\n"
    };
    (Point) => {
        "float64 x\nfloat64 y\nfloat64 z\n"
    };
    (Quaternion) => {
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    };
    (Pose) => {
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
    };
    (PoseWithCovariance) => {
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n"
    };
    (Twist) => {
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
    };
    (TwistWithCovariance) => {
        "geometry_msgs/Twist twist\nfloat64[36] covariance\n"
    };
    (Accel) => {
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
    };
    (AccelStamped) => {
        "std_msgs/Header header\ngeometry_msgs/Accel accel\n"
    };
    (Vector3Stamped) => {
        "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n"
    };
    (PoseStamped) => {
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    };
    (TwistStamped) => {
        "std_msgs/Header header\ngeometry_msgs/Twist twist\n"
    };
    (Transform) => {
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
    };
    (TransformStamped) => {
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    };
    (TFMessage) => {
        "geometry_msgs/TransformStamped[] transforms\n"
    };
    (Odometry) => {
        "std_msgs/Header header\n\
         string child_frame_id\n\
         geometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n"
    };
    (Clock) => {
        "builtin_interfaces/Time clock\n"
    };
    (CompressedImage) => {
        "std_msgs/Header header\nstring format\nuint8[] data\n"
    };
    (UVCoordinate) => {
        "float32 u\nfloat32 v\n"
    };
    (MeshFile) => {
        "string filename\nuint8[] data\n"
    };
    (Marker) => {
        "int32 ARROW=0\n\
         int32 CUBE=1\n\
         int32 SPHERE=2\n\
         int32 CYLINDER=3\n\
         int32 LINE_STRIP=4\n\
         int32 LINE_LIST=5\n\
         int32 CUBE_LIST=6\n\
         int32 SPHERE_LIST=7\n\
         int32 POINTS=8\n\
         int32 TEXT_VIEW_FACING=9\n\
         int32 MESH_RESOURCE=10\n\
         int32 TRIANGLE_LIST=11\n\
         int32 ARROW_STRIP=12\n\
         int32 ADD=0\n\
         int32 MODIFY=0\n\
         int32 DELETE=2\n\
         int32 DELETEALL=3\n\
         std_msgs/Header header\n\
         string ns\n\
         int32 id\n\
         int32 type\n\
         int32 action\n\
         geometry_msgs/Pose pose\n\
         geometry_msgs/Vector3 scale\n\
         std_msgs/ColorRGBA color\n\
         builtin_interfaces/Duration lifetime\n\
         bool frame_locked\n\
         geometry_msgs/Point[] points\n\
         std_msgs/ColorRGBA[] colors\n\
         string texture_resource\n\
         sensor_msgs/CompressedImage texture\n\
         visualization_msgs/UVCoordinate[] uv_coordinates\n\
         string text\n\
         string mesh_resource\n\
         visualization_msgs/MeshFile mesh_file\n\
         bool mesh_use_embedded_materials\n"
    };
    (MarkerArray) => {
        "visualization_msgs/Marker[] markers\n"
    };
    (Log) => {
        "byte DEBUG=10\n\
         byte INFO=20\n\
         byte WARN=30\n\
         byte ERROR=40\n\
         byte FATAL=50\n\
         builtin_interfaces/Time stamp\n\
         uint8 level\n\
         string name\n\
         string msg\n\
         string file\n\
         string function\n\
         uint32 line\n"
    };
    (KeyValue) => {
        "string key\nstring value\n"
    };
    (DiagnosticStatus) => {
        "byte OK=0\n\
         byte WARN=1\n\
         byte ERROR=2\n\
         byte STALE=3\n\
         byte level\n\
         string name\n\
         string message\n\
         string hardware_id\n\
         diagnostic_msgs/KeyValue[] values\n"
    };
    (DiagnosticArray) => {
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n"
    };
    (SteeringCommand) => {
        include_str!("../ros/formation_msgs/msg/SteeringCommand.msg")
    };
}

/// Implements [`RosMessage`]. The dependency list (`pkg Name` pairs) must be in rosbag2's
/// order; the unit test `definitions_follow_rosbag2_order` recomputes it from the texts.
macro_rules! ros_message {
    ($ty:ident, $package:literal, $name:literal, [$($dep_package:ident $dep:ident),* $(,)?]) => {
        impl $crate::RosMessage for $ty {
            const PACKAGE: &'static str = $package;
            const NAME: &'static str = $name;
            const TYPE_NAME: &'static str = concat!($package, "/msg/", $name);
            const DDS_TYPE_NAME: &'static str = concat!($package, "::msg::dds_::", $name, "_");
            const MSG_TEXT: &'static str = msg_text!($ty);
            const DEFINITION: &'static str = concat!(
                msg_text!($ty)
                $(
                    , "\n================================================================================\n"
                    , "MSG: ", stringify!($dep_package), "/", stringify!($dep), "\n"
                    , msg_text!($dep)
                )*
            );
        }
    };
}

/// Serde for fixed-size arrays of any length, as a tuple: no length prefix in CDR (a ROS
/// `float64[36]` is 36 doubles and nothing else) and a plain array in JSON/YAML. serde's own
/// impls stop at 32 elements.
mod fixed_array {
    use std::{fmt, marker::PhantomData};

    use serde::{
        de::{self, IgnoredAny, SeqAccess, Visitor},
        ser::SerializeTuple,
        Deserialize, Deserializer, Serialize, Serializer,
    };

    pub(crate) fn serialize<S, T, const N: usize>(
        array: &[T; N],
        serializer: S,
    ) -> Result<S::Ok, S::Error>
    where
        S: Serializer,
        T: Serialize,
    {
        let mut tuple = serializer.serialize_tuple(N)?;
        for element in array {
            tuple.serialize_element(element)?;
        }
        tuple.end()
    }

    pub(crate) fn deserialize<'de, D, T, const N: usize>(
        deserializer: D,
    ) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de> + Copy + Default,
    {
        struct ArrayVisitor<T, const N: usize>(PhantomData<T>);

        impl<'de, T, const N: usize> Visitor<'de> for ArrayVisitor<T, N>
        where
            T: Deserialize<'de> + Copy + Default,
        {
            type Value = [T; N];

            fn expecting(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(formatter, "an array of exactly {N} elements")
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut array = [T::default(); N];
                for (index, slot) in array.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(index, &self))?;
                }
                if seq.next_element::<IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(N + 1, &self));
                }
                Ok(array)
            }
        }

        deserializer.deserialize_tuple(N, ArrayVisitor::<T, N>(PhantomData))
    }
}

/// Conversions shared by [`builtin_interfaces::Time`] and [`builtin_interfaces::Duration`]
/// (same layout: `int32 sec`, `uint32 nanosec` with `0 <= nanosec < 1e9`, value
/// `sec + nanosec * 1e-9`, so -1.7 s is `{sec: -2, nanosec: 300_000_000}`).
mod sec_nanosec {
    pub(crate) const NANOS_PER_SEC: i64 = 1_000_000_000;
    pub(crate) const MAX_NANOSEC: u32 = 999_999_999;

    pub(crate) fn to_nanos(sec: i32, nanosec: u32) -> i64 {
        i64::from(sec) * NANOS_PER_SEC + i64::from(nanosec)
    }

    pub(crate) fn from_nanos(nanos: i64) -> Option<(i32, u32)> {
        let sec = i32::try_from(nanos.div_euclid(NANOS_PER_SEC)).ok()?;
        // rem_euclid is in [0, 1e9): fits u32.
        let nanosec = u32::try_from(nanos.rem_euclid(NANOS_PER_SEC)).ok()?;
        Some((sec, nanosec))
    }

    pub(crate) fn to_secs_f64(sec: i32, nanosec: u32) -> f64 {
        // The integer nanosecond count is exact in an f64 below 2^53 ns (104 days), and one
        // correctly rounded division then gives the f64 nearest to the true value.
        to_nanos(sec, nanosec) as f64 / 1e9
    }

    pub(crate) fn from_secs_f64(secs: f64) -> Option<(i32, u32)> {
        if !secs.is_finite() {
            return None;
        }
        let mut whole = secs.floor();
        // Exact for |secs| >= 1 (a multiple of ulp(secs) below 1); for -1 < secs < 0 the
        // rounding error is below 1e-16 s, far below the nanosecond being resolved.
        let fraction = secs - whole;
        let mut nanos = (fraction * 1e9).round();
        if nanos >= 1e9 {
            nanos -= 1e9;
            whole += 1.0;
        }
        if !(f64::from(i32::MIN)..=f64::from(i32::MAX)).contains(&whole) {
            return None;
        }
        Some((whole as i32, nanos as u32))
    }

    pub(crate) fn saturating_from_secs_f64(secs: f64) -> (i32, u32) {
        match from_secs_f64(secs) {
            Some(value) => value,
            None if secs.is_nan() => (0, 0),
            None if secs > 0.0 => (i32::MAX, MAX_NANOSEC),
            None => (i32::MIN, 0),
        }
    }
}

macro_rules! sec_nanosec_impl {
    ($ty:ident, $what:literal) => {
        impl $ty {
            /// Zero.
            pub const ZERO: Self = Self { sec: 0, nanosec: 0 };
            /// The largest representable value.
            pub const MAX: Self = Self { sec: i32::MAX, nanosec: $crate::sec_nanosec::MAX_NANOSEC };
            /// The smallest representable value.
            pub const MIN: Self = Self { sec: i32::MIN, nanosec: 0 };

            /// From seconds and nanoseconds as they go on the wire (not normalized).
            pub const fn new(sec: i32, nanosec: u32) -> Self {
                Self { sec, nanosec }
            }

            #[doc = concat!("The ", $what, " as a signed count of nanoseconds.")]
            pub fn to_nanos(self) -> i64 {
                $crate::sec_nanosec::to_nanos(self.sec, self.nanosec)
            }

            #[doc = concat!("The ", $what, " of a signed nanosecond count (normalized); `None` \
                             outside the range of `int32` seconds.")]
            pub fn from_nanos(nanos: i64) -> Option<Self> {
                $crate::sec_nanosec::from_nanos(nanos).map(|(sec, nanosec)| Self { sec, nanosec })
            }

            #[doc = concat!("The ", $what, " in seconds. Correctly rounded (the nearest f64) \
                             for |t| < 2^53 ns, about 104 days.")]
            pub fn to_secs_f64(self) -> f64 {
                $crate::sec_nanosec::to_secs_f64(self.sec, self.nanosec)
            }

            #[doc = concat!("The ", $what, " nearest to `secs`, rounded to the nanosecond \
                             (normalized: `0 <= nanosec < 1e9`, negative values have negative \
                             `sec`). `None` for NaN, infinities and values outside `int32` \
                             seconds.\n\nExact on the nanosecond grid: for every value `t` \
                             with |t| < 2^23 s (about 97 days), \
                             `try_from_secs_f64(t.to_secs_f64()) == Some(t)`.")]
            pub fn try_from_secs_f64(secs: f64) -> Option<Self> {
                $crate::sec_nanosec::from_secs_f64(secs).map(|(sec, nanosec)| Self { sec, nanosec })
            }

            #[doc = concat!("Like [`Self::try_from_secs_f64`], but saturating: NaN gives \
                             zero, values beyond the range give [`Self::MAX`] or [`Self::MIN`].")]
            pub fn from_secs_f64(secs: f64) -> Self {
                let (sec, nanosec) = $crate::sec_nanosec::saturating_from_secs_f64(secs);
                Self { sec, nanosec }
            }

            /// True when `nanosec < 1e9`, as ROS requires.
            pub fn is_normalized(self) -> bool {
                self.nanosec <= $crate::sec_nanosec::MAX_NANOSEC
            }
        }
    };
}

// ------------------------------------------------------------------------------------------
// The message types, one module per ROS package.
// ------------------------------------------------------------------------------------------

/// `builtin_interfaces`: time stamps and durations.
pub mod builtin_interfaces {
    use serde::{Deserialize, Serialize};

    /// `builtin_interfaces/msg/Time`: a point in (ROS or simulated) time.
    ///
    /// The derived order is chronological for normalized values.
    #[derive(
        Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default,
    )]
    pub struct Time {
        /// Seconds (floor of the time: negative for times before the epoch).
        pub sec: i32,
        /// Nanoseconds to add to `sec`, in `[0, 1e9)`.
        pub nanosec: u32,
    }
    sec_nanosec_impl!(Time, "time");
    ros_message!(Time, "builtin_interfaces", "Time", []);

    /// `builtin_interfaces/msg/Duration`: a signed time span (same layout as [`Time`]).
    #[derive(
        Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default,
    )]
    pub struct Duration {
        /// Seconds (floor of the duration).
        pub sec: i32,
        /// Nanoseconds to add to `sec`, in `[0, 1e9)`.
        pub nanosec: u32,
    }
    sec_nanosec_impl!(Duration, "duration");
    ros_message!(Duration, "builtin_interfaces", "Duration", []);
}

/// `std_msgs`: header and color.
pub mod std_msgs {
    use serde::{Deserialize, Serialize};

    use crate::builtin_interfaces::Time;

    /// `std_msgs/msg/Header`: time stamp and frame of stamped data.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct Header {
        /// Time of the data (simulated time with `/use_sim_time`).
        pub stamp: Time,
        /// Frame the data is expressed in; [`crate::WORLD_FRAME`] on the formation topics.
        pub frame_id: String,
    }
    ros_message!(Header, "std_msgs", "Header", [builtin_interfaces Time]);

    impl Header {
        /// A header with the given stamp and frame.
        pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
            Self {
                stamp,
                frame_id: frame_id.into(),
            }
        }

        /// A header in the [`crate::WORLD_FRAME`].
        pub fn world(stamp: Time) -> Self {
            Self::new(stamp, crate::WORLD_FRAME)
        }
    }

    /// `std_msgs/msg/ColorRGBA`: a color, each channel in `[0, 1]`.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct ColorRGBA {
        /// Red.
        pub r: f32,
        /// Green.
        pub g: f32,
        /// Blue.
        pub b: f32,
        /// Alpha (opacity; 0 is invisible).
        pub a: f32,
    }
    ros_message!(ColorRGBA, "std_msgs", "ColorRGBA", []);

    impl ColorRGBA {
        /// A color from its channels.
        pub const fn new(r: f32, g: f32, b: f32, a: f32) -> Self {
            Self { r, g, b, a }
        }
    }
}

/// `geometry_msgs`: vectors, points, orientations and their stamped and covariance forms.
pub mod geometry_msgs {
    use serde::{Deserialize, Serialize};

    use crate::std_msgs::Header;

    /// `geometry_msgs/msg/Vector3`: a free vector (m, m/s, m/s², rad/s, ...).
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct Vector3 {
        /// x component.
        pub x: f64,
        /// y component.
        pub y: f64,
        /// z component.
        pub z: f64,
    }
    ros_message!(Vector3, "geometry_msgs", "Vector3", []);

    /// `geometry_msgs/msg/Point`: a position, m.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct Point {
        /// x coordinate.
        pub x: f64,
        /// y coordinate.
        pub y: f64,
        /// z coordinate.
        pub z: f64,
    }
    ros_message!(Point, "geometry_msgs", "Point", []);

    macro_rules! xyz_impl {
        ($ty:ident) => {
            impl $ty {
                /// All components zero.
                pub const ZERO: Self = Self {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                };

                /// From components.
                pub const fn new(x: f64, y: f64, z: f64) -> Self {
                    Self { x, y, z }
                }

                /// True when no component is NaN or infinite.
                pub fn is_finite(&self) -> bool {
                    self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
                }

                /// Components as an array.
                pub const fn to_array(self) -> [f64; 3] {
                    [self.x, self.y, self.z]
                }
            }

            impl From<[f64; 3]> for $ty {
                fn from([x, y, z]: [f64; 3]) -> Self {
                    Self { x, y, z }
                }
            }

            impl From<$ty> for [f64; 3] {
                fn from(value: $ty) -> Self {
                    value.to_array()
                }
            }
        };
    }
    xyz_impl!(Vector3);
    xyz_impl!(Point);

    /// `geometry_msgs/msg/Quaternion`: an orientation, Hamilton convention, scalar last.
    ///
    /// As in ROS 2 (`float64 w 1` in the definition), the default is the identity rotation,
    /// not all zeros.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
    pub struct Quaternion {
        /// x (vector part).
        pub x: f64,
        /// y (vector part).
        pub y: f64,
        /// z (vector part).
        pub z: f64,
        /// w (scalar part).
        pub w: f64,
    }
    ros_message!(Quaternion, "geometry_msgs", "Quaternion", []);

    impl Default for Quaternion {
        fn default() -> Self {
            Self::IDENTITY
        }
    }

    impl Quaternion {
        /// The identity rotation (0, 0, 0, 1).
        pub const IDENTITY: Self = Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        };

        /// From components, scalar last.
        pub const fn new(x: f64, y: f64, z: f64, w: f64) -> Self {
            Self { x, y, z, w }
        }

        /// True when no component is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.x.is_finite() && self.y.is_finite() && self.z.is_finite() && self.w.is_finite()
        }

        /// Euclidean norm.
        pub fn norm(&self) -> f64 {
            (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt()
        }

        /// True when finite and of unit norm within `tolerance`.
        pub fn is_unit(&self, tolerance: f64) -> bool {
            self.is_finite() && (self.norm() - 1.0).abs() <= tolerance
        }

        /// Components as an array, scalar last.
        pub const fn to_array(self) -> [f64; 4] {
            [self.x, self.y, self.z, self.w]
        }
    }

    /// `geometry_msgs/msg/Pose`: position and orientation.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct Pose {
        /// Position, m.
        pub position: Point,
        /// Orientation.
        pub orientation: Quaternion,
    }
    ros_message!(Pose, "geometry_msgs", "Pose", [geometry_msgs Point, geometry_msgs Quaternion]);

    impl Pose {
        /// True when no component is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.position.is_finite() && self.orientation.is_finite()
        }
    }

    /// `geometry_msgs/msg/PoseWithCovariance`: a pose with its 6x6 covariance.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
    pub struct PoseWithCovariance {
        /// The pose.
        pub pose: Pose,
        /// Row-major 6x6 covariance of (x, y, z, rotation about x, about y, about z).
        /// A fixed array: in CDR 36 doubles without a length prefix.
        #[serde(with = "crate::fixed_array")]
        pub covariance: [f64; 36],
    }
    ros_message!(
        PoseWithCovariance,
        "geometry_msgs",
        "PoseWithCovariance",
        [geometry_msgs Pose, geometry_msgs Point, geometry_msgs Quaternion]
    );

    impl Default for PoseWithCovariance {
        fn default() -> Self {
            Self {
                pose: Pose::default(),
                covariance: [0.0; 36],
            }
        }
    }

    impl PoseWithCovariance {
        /// True when no component of pose or covariance is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.pose.is_finite() && self.covariance.iter().all(|c| c.is_finite())
        }
    }

    /// `geometry_msgs/msg/Twist`: linear and angular velocity.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct Twist {
        /// Linear velocity, m/s.
        pub linear: Vector3,
        /// Angular velocity, rad/s.
        pub angular: Vector3,
    }
    ros_message!(Twist, "geometry_msgs", "Twist", [geometry_msgs Vector3]);

    impl Twist {
        /// From linear and angular parts.
        pub const fn new(linear: Vector3, angular: Vector3) -> Self {
            Self { linear, angular }
        }

        /// True when no component is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.linear.is_finite() && self.angular.is_finite()
        }
    }

    /// `geometry_msgs/msg/TwistWithCovariance`: a twist with its 6x6 covariance.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
    pub struct TwistWithCovariance {
        /// The twist.
        pub twist: Twist,
        /// Row-major 6x6 covariance of (vx, vy, vz, wx, wy, wz).
        /// A fixed array: in CDR 36 doubles without a length prefix.
        #[serde(with = "crate::fixed_array")]
        pub covariance: [f64; 36],
    }
    ros_message!(
        TwistWithCovariance,
        "geometry_msgs",
        "TwistWithCovariance",
        [geometry_msgs Twist, geometry_msgs Vector3]
    );

    impl Default for TwistWithCovariance {
        fn default() -> Self {
            Self {
                twist: Twist::default(),
                covariance: [0.0; 36],
            }
        }
    }

    impl TwistWithCovariance {
        /// True when no component of twist or covariance is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.twist.is_finite() && self.covariance.iter().all(|c| c.is_finite())
        }
    }

    /// `geometry_msgs/msg/Accel`: linear and angular acceleration.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct Accel {
        /// Linear acceleration, m/s².
        pub linear: Vector3,
        /// Angular acceleration, rad/s².
        pub angular: Vector3,
    }
    ros_message!(Accel, "geometry_msgs", "Accel", [geometry_msgs Vector3]);

    impl Accel {
        /// From linear and angular parts.
        pub const fn new(linear: Vector3, angular: Vector3) -> Self {
            Self { linear, angular }
        }

        /// True when no component is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.linear.is_finite() && self.angular.is_finite()
        }
    }

    /// `geometry_msgs/msg/AccelStamped`: the command u_i on `/agent_<i>/cmd_accel`.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct AccelStamped {
        /// Stamp t_k and frame (`world`).
        pub header: Header,
        /// The acceleration.
        pub accel: Accel,
    }
    ros_message!(
        AccelStamped,
        "geometry_msgs",
        "AccelStamped",
        [geometry_msgs Accel, geometry_msgs Vector3, std_msgs Header, builtin_interfaces Time]
    );

    impl AccelStamped {
        /// True when no component of the acceleration is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.accel.is_finite()
        }
    }

    /// `geometry_msgs/msg/Vector3Stamped`: the measurement delta_ij = p_i - p_j.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct Vector3Stamped {
        /// Stamp t_k and frame (`world`).
        pub header: Header,
        /// The vector.
        pub vector: Vector3,
    }
    ros_message!(
        Vector3Stamped,
        "geometry_msgs",
        "Vector3Stamped",
        [geometry_msgs Vector3, std_msgs Header, builtin_interfaces Time]
    );

    impl Vector3Stamped {
        /// True when no component of the vector is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.vector.is_finite()
        }
    }

    /// `geometry_msgs/msg/PoseStamped`: a robot's pose on `agent_<i>/pose` (as motion-capture
    /// drivers publish it), in `header.frame_id` (the world frame).
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct PoseStamped {
        /// Stamp (the robot's clock) and frame of the pose.
        pub header: Header,
        /// The pose.
        pub pose: Pose,
    }
    ros_message!(
        PoseStamped,
        "geometry_msgs",
        "PoseStamped",
        [geometry_msgs Pose, geometry_msgs Point, geometry_msgs Quaternion, std_msgs Header, builtin_interfaces Time]
    );

    impl PoseStamped {
        /// True when no component of the pose is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.pose.is_finite()
        }
    }

    /// `geometry_msgs/msg/TwistStamped`: a velocity command (`agent_<i>/cmd_vel` with
    /// `--cmd-vel-stamped`, as Jazzy's diff_drive_controller takes it).
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct TwistStamped {
        /// Stamp and frame of the twist (the robot's body frame).
        pub header: Header,
        /// The twist.
        pub twist: Twist,
    }
    ros_message!(
        TwistStamped,
        "geometry_msgs",
        "TwistStamped",
        [geometry_msgs Twist, geometry_msgs Vector3, std_msgs Header, builtin_interfaces Time]
    );

    impl TwistStamped {
        /// True when no component of the twist is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.twist.is_finite()
        }
    }

    /// `geometry_msgs/msg/Transform`: translation and rotation of a child frame in its parent.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct Transform {
        /// Translation, m.
        pub translation: Vector3,
        /// Rotation.
        pub rotation: Quaternion,
    }
    ros_message!(
        Transform,
        "geometry_msgs",
        "Transform",
        [geometry_msgs Quaternion, geometry_msgs Vector3]
    );

    /// `geometry_msgs/msg/TransformStamped`: one edge of the TF tree.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct TransformStamped {
        /// Stamp and parent frame.
        pub header: Header,
        /// Child frame.
        pub child_frame_id: String,
        /// The child frame in the parent.
        pub transform: Transform,
    }
    ros_message!(
        TransformStamped,
        "geometry_msgs",
        "TransformStamped",
        [geometry_msgs Transform, geometry_msgs Quaternion, geometry_msgs Vector3, std_msgs Header, builtin_interfaces Time]
    );
}

/// `tf2_msgs`: the TF tree on `/tf`.
pub mod tf2_msgs {
    use serde::{Deserialize, Serialize};

    use crate::geometry_msgs::TransformStamped;

    /// `tf2_msgs/msg/TFMessage`: a batch of transforms on `/tf` (plant_sim: `world ->
    /// <ns>/agent_<i>` and `world -> <ns>/formation`).
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct TFMessage {
        /// The transforms.
        pub transforms: Vec<TransformStamped>,
    }
    ros_message!(
        TFMessage,
        "tf2_msgs",
        "TFMessage",
        [geometry_msgs TransformStamped, geometry_msgs Transform, geometry_msgs Quaternion, geometry_msgs Vector3, std_msgs Header, builtin_interfaces Time]
    );
}

/// `nav_msgs`: odometry.
pub mod nav_msgs {
    use serde::{Deserialize, Serialize};

    use crate::{
        geometry_msgs::{PoseWithCovariance, TwistWithCovariance},
        std_msgs::Header,
    };

    /// `nav_msgs/msg/Odometry`: pose and twist of a body (ground truth of an agent, or the
    /// steering point p^s, v^s).
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct Odometry {
        /// Stamp and the frame of `pose` (`world`).
        pub header: Header,
        /// Frame of the body whose motion this is (frame of `twist` in ROS; here the twist is
        /// expressed in `world` like everything else, see the crate docs).
        pub child_frame_id: String,
        /// Pose in `header.frame_id`.
        pub pose: PoseWithCovariance,
        /// Velocity.
        pub twist: TwistWithCovariance,
    }
    ros_message!(
        Odometry,
        "nav_msgs",
        "Odometry",
        [
            geometry_msgs PoseWithCovariance,
            geometry_msgs Pose,
            geometry_msgs Point,
            geometry_msgs Quaternion,
            geometry_msgs TwistWithCovariance,
            geometry_msgs Twist,
            geometry_msgs Vector3,
            std_msgs Header,
            builtin_interfaces Time,
        ]
    );

    impl Odometry {
        /// True when no number in pose, twist or covariances is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.pose.is_finite() && self.twist.is_finite()
        }
    }
}

/// `rosgraph_msgs`: the simulated clock.
pub mod rosgraph_msgs {
    use serde::{Deserialize, Serialize};

    use crate::builtin_interfaces::Time;

    /// `rosgraph_msgs/msg/Clock`: one tick of simulated time on `/clock`.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct Clock {
        /// The current simulated time.
        pub clock: Time,
    }
    ros_message!(Clock, "rosgraph_msgs", "Clock", [builtin_interfaces Time]);
}

/// `sensor_msgs`: the compressed image embedded in [`crate::Marker`].
pub mod sensor_msgs {
    use serde::{Deserialize, Serialize};

    use crate::std_msgs::Header;

    /// `sensor_msgs/msg/CompressedImage`: an encoded (png, jpeg) image.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct CompressedImage {
        /// Stamp and camera frame.
        pub header: Header,
        /// Encoding, e.g. `"png"` or `"jpeg"`.
        pub format: String,
        /// The encoded image bytes.
        pub data: Vec<u8>,
    }
    ros_message!(
        CompressedImage,
        "sensor_msgs",
        "CompressedImage",
        [std_msgs Header, builtin_interfaces Time]
    );
}

/// `visualization_msgs`: RViz / Foxglove markers.
pub mod visualization_msgs {
    use serde::{Deserialize, Serialize};

    use crate::{
        builtin_interfaces::Duration,
        geometry_msgs::{Point, Pose, Vector3},
        sensor_msgs::CompressedImage,
        std_msgs::{ColorRGBA, Header},
    };

    /// `visualization_msgs/msg/UVCoordinate`: a texture coordinate.
    #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
    pub struct UVCoordinate {
        /// u, in `[0, 1]`.
        pub u: f32,
        /// v, in `[0, 1]`.
        pub v: f32,
    }
    ros_message!(UVCoordinate, "visualization_msgs", "UVCoordinate", []);

    /// `visualization_msgs/msg/MeshFile`: a mesh sent inside a marker.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct MeshFile {
        /// File name; its extension tells the format.
        pub filename: String,
        /// The file contents.
        pub data: Vec<u8>,
    }
    ros_message!(MeshFile, "visualization_msgs", "MeshFile", []);

    /// `visualization_msgs/msg/Marker` (Jazzy layout, with texture and mesh fields).
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct Marker {
        /// Stamp and frame of `pose` and `points`.
        pub header: Header,
        /// Namespace; with `id` names the marker.
        pub ns: String,
        /// Id within the namespace.
        pub id: i32,
        /// Shape: one of [`Marker::ARROW`] ... [`Marker::ARROW_STRIP`].
        pub r#type: i32,
        /// [`Marker::ADD`] (= [`Marker::MODIFY`]), [`Marker::DELETE`] or [`Marker::DELETEALL`].
        pub action: i32,
        /// Pose of the marker in `header.frame_id`.
        pub pose: Pose,
        /// Size, m (meaning depends on the type).
        pub scale: Vector3,
        /// Color of the whole marker.
        pub color: ColorRGBA,
        /// Time until the marker is removed; zero keeps it forever.
        pub lifetime: Duration,
        /// Re-transform into its frame at every frame.
        pub frame_locked: bool,
        /// Points of list and strip types, m.
        pub points: Vec<Point>,
        /// Per-point colors: empty or as many as `points`.
        pub colors: Vec<ColorRGBA>,
        /// Texture URI, or `embedded://name` to use `texture`.
        pub texture_resource: String,
        /// Embedded texture.
        pub texture: CompressedImage,
        /// Texture coordinate of each vertex.
        pub uv_coordinates: Vec<UVCoordinate>,
        /// Text of [`Marker::TEXT_VIEW_FACING`] markers.
        pub text: String,
        /// Mesh URI of [`Marker::MESH_RESOURCE`] markers, or `embedded://name`.
        pub mesh_resource: String,
        /// Embedded mesh.
        pub mesh_file: MeshFile,
        /// Use the mesh's own materials.
        pub mesh_use_embedded_materials: bool,
    }
    ros_message!(
        Marker,
        "visualization_msgs",
        "Marker",
        [
            builtin_interfaces Duration,
            geometry_msgs Point,
            geometry_msgs Pose,
            geometry_msgs Quaternion,
            geometry_msgs Vector3,
            sensor_msgs CompressedImage,
            std_msgs Header,
            builtin_interfaces Time,
            std_msgs ColorRGBA,
            visualization_msgs MeshFile,
            visualization_msgs UVCoordinate,
        ]
    );

    impl Marker {
        /// Type: arrow.
        pub const ARROW: i32 = 0;
        /// Type: cube.
        pub const CUBE: i32 = 1;
        /// Type: sphere.
        pub const SPHERE: i32 = 2;
        /// Type: cylinder.
        pub const CYLINDER: i32 = 3;
        /// Type: line strip through `points`.
        pub const LINE_STRIP: i32 = 4;
        /// Type: one line per pair of `points`.
        pub const LINE_LIST: i32 = 5;
        /// Type: a cube at each point.
        pub const CUBE_LIST: i32 = 6;
        /// Type: a sphere at each point.
        pub const SPHERE_LIST: i32 = 7;
        /// Type: points.
        pub const POINTS: i32 = 8;
        /// Type: text facing the camera.
        pub const TEXT_VIEW_FACING: i32 = 9;
        /// Type: mesh from `mesh_resource`.
        pub const MESH_RESOURCE: i32 = 10;
        /// Type: triangles, three `points` each.
        pub const TRIANGLE_LIST: i32 = 11;
        /// Type: arrow strip (not implemented by RViz).
        pub const ARROW_STRIP: i32 = 12;
        /// Action: add or modify.
        pub const ADD: i32 = 0;
        /// Action: same value as [`Marker::ADD`].
        pub const MODIFY: i32 = 0;
        /// Action: delete the marker with this `ns` and `id`.
        pub const DELETE: i32 = 2;
        /// Action: delete all markers (of `ns`, if given).
        pub const DELETEALL: i32 = 3;
    }

    /// `visualization_msgs/msg/MarkerArray`: the scene on `/formation/markers`.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct MarkerArray {
        /// The markers.
        pub markers: Vec<Marker>,
    }
    ros_message!(
        MarkerArray,
        "visualization_msgs",
        "MarkerArray",
        [
            visualization_msgs Marker,
            builtin_interfaces Duration,
            geometry_msgs Point,
            geometry_msgs Pose,
            geometry_msgs Quaternion,
            geometry_msgs Vector3,
            sensor_msgs CompressedImage,
            std_msgs Header,
            builtin_interfaces Time,
            std_msgs ColorRGBA,
            visualization_msgs MeshFile,
            visualization_msgs UVCoordinate,
        ]
    );
}

/// `rcl_interfaces`: log records on `/rosout`.
pub mod rcl_interfaces {
    use serde::{Deserialize, Serialize};

    use crate::builtin_interfaces::Time;

    /// `rcl_interfaces/msg/Log`: one log record on `/rosout`.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct Log {
        /// Time of the record.
        pub stamp: Time,
        /// Severity: [`Log::DEBUG`] ... [`Log::FATAL`].
        pub level: u8,
        /// Logger name (usually the node name).
        pub name: String,
        /// The message.
        pub msg: String,
        /// Source file.
        pub file: String,
        /// Function.
        pub function: String,
        /// Line in `file`.
        pub line: u32,
    }
    ros_message!(Log, "rcl_interfaces", "Log", [builtin_interfaces Time]);

    impl Log {
        /// Severity: debug.
        pub const DEBUG: u8 = 10;
        /// Severity: info.
        pub const INFO: u8 = 20;
        /// Severity: warning.
        pub const WARN: u8 = 30;
        /// Severity: error.
        pub const ERROR: u8 = 40;
        /// Severity: fatal.
        pub const FATAL: u8 = 50;
    }
}

/// `formation_msgs`: the custom message of this project (see
/// `msgs/ros/formation_msgs/msg/SteeringCommand.msg`).
pub mod formation {
    use serde::{Deserialize, Serialize};

    use crate::{
        geometry_msgs::{Quaternion, Vector3},
        std_msgs::Header,
    };

    /// `formation_msgs/msg/SteeringCommand`: the pilot's broadcast on `/formation/steering`.
    ///
    /// All vectors in the `world` frame, SI units; see the `.msg` file for the full text.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct SteeringCommand {
        /// Stamp t_k and frame (`world`).
        pub header: Header,
        /// f^F: linear acceleration of the virtual structure, m/s².
        pub linear_acceleration: Vector3,
        /// tau^F: angular acceleration of the virtual structure, rad/s².
        pub angular_acceleration: Vector3,
        /// q^F: orientation of the virtual structure (unit quaternion).
        pub orientation: Quaternion,
        /// omega^F: angular velocity of the virtual structure, rad/s.
        pub angular_velocity: Vector3,
    }
    ros_message!(
        SteeringCommand,
        "formation_msgs",
        "SteeringCommand",
        [geometry_msgs Quaternion, geometry_msgs Vector3, std_msgs Header, builtin_interfaces Time]
    );

    impl SteeringCommand {
        /// True when no number in the command is NaN or infinite.
        pub fn is_finite(&self) -> bool {
            self.linear_acceleration.is_finite()
                && self.angular_acceleration.is_finite()
                && self.orientation.is_finite()
                && self.angular_velocity.is_finite()
        }

        /// True when finite and `orientation` has unit norm within `tolerance`: what an agent
        /// should check before using the command.
        pub fn is_valid(&self, tolerance: f64) -> bool {
            self.is_finite() && self.orientation.is_unit(tolerance)
        }
    }
}

/// `diagnostic_msgs`: the health of every node on `/diagnostics` (rqt_robot_monitor,
/// `diagnostic_aggregator`, `ros2 topic echo /diagnostics`).
pub mod diagnostic_msgs {
    use serde::{Deserialize, Serialize};

    use crate::std_msgs::Header;

    /// `diagnostic_msgs/msg/KeyValue`: one named value of a status.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Eq, Default)]
    pub struct KeyValue {
        /// Name of the value (a counter, an input's age, ...).
        pub key: String,
        /// The value, as text.
        pub value: String,
    }
    ros_message!(KeyValue, "diagnostic_msgs", "KeyValue", []);

    impl KeyValue {
        /// `key: value`.
        pub fn new(key: impl Into<String>, value: impl Into<String>) -> Self {
            KeyValue {
                key: key.into(),
                value: value.into(),
            }
        }
    }

    /// `diagnostic_msgs/msg/DiagnosticStatus`: the state of one component (here: one node).
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Eq, Default)]
    pub struct DiagnosticStatus {
        /// [`DiagnosticStatus::OK`] ... [`DiagnosticStatus::STALE`] (a ROS `byte`).
        pub level: u8,
        /// Component name (here: the node's fully qualified name).
        pub name: String,
        /// One line on the state.
        pub message: String,
        /// Hardware identifier (here: the process, `host/pid`).
        pub hardware_id: String,
        /// Counters and input ages.
        pub values: Vec<KeyValue>,
    }
    ros_message!(
        DiagnosticStatus,
        "diagnostic_msgs",
        "DiagnosticStatus",
        [diagnostic_msgs KeyValue]
    );

    impl DiagnosticStatus {
        /// Level: everything works.
        pub const OK: u8 = 0;
        /// Level: working, with a fault being handled (stale input, dropped samples, ...).
        pub const WARN: u8 = 1;
        /// Level: not working.
        pub const ERROR: u8 = 2;
        /// Level: no recent information.
        pub const STALE: u8 = 3;
    }

    /// `diagnostic_msgs/msg/DiagnosticArray`: what one publisher says on `/diagnostics`.
    #[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
    pub struct DiagnosticArray {
        /// Wall-clock stamp of the report.
        pub header: Header,
        /// One status per node of the process.
        pub status: Vec<DiagnosticStatus>,
    }
    ros_message!(
        DiagnosticArray,
        "diagnostic_msgs",
        "DiagnosticArray",
        [
            diagnostic_msgs DiagnosticStatus,
            diagnostic_msgs KeyValue,
            std_msgs Header,
            builtin_interfaces Time,
        ]
    );
}

pub use builtin_interfaces::{Duration, Time};
pub use diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
pub use formation::SteeringCommand;
pub use geometry_msgs::{
    Accel, AccelStamped, Point, Pose, PoseStamped, PoseWithCovariance, Quaternion, Transform,
    TransformStamped, Twist, TwistStamped, TwistWithCovariance, Vector3, Vector3Stamped,
};
pub use nav_msgs::Odometry;
pub use rcl_interfaces::Log;
pub use rosgraph_msgs::Clock;
pub use sensor_msgs::CompressedImage;
pub use std_msgs::{ColorRGBA, Header};
pub use tf2_msgs::TFMessage;
pub use visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};

#[cfg(test)]
mod tests {
    use std::collections::{BTreeSet, HashSet};

    use super::*;

    // ---- Time and Duration -------------------------------------------------------------

    #[test]
    fn time_from_secs_follows_ros_convention() {
        assert_eq!(Time::try_from_secs_f64(0.0), Some(Time::new(0, 0)));
        assert_eq!(
            Time::try_from_secs_f64(1.7),
            Some(Time::new(1, 700_000_000))
        );
        // ROS: -1.7 s is {sec: -2, nanosec: 3e8}.
        assert_eq!(
            Time::try_from_secs_f64(-1.7),
            Some(Time::new(-2, 300_000_000))
        );
        assert_eq!(Time::try_from_secs_f64(-0.0), Some(Time::ZERO));
        assert_eq!(
            Time::try_from_secs_f64(-1e-9),
            Some(Time::new(-1, 999_999_999))
        );
        assert_eq!(Time::try_from_secs_f64(1e-9), Some(Time::new(0, 1)));
        // Rounds to the nearest nanosecond, carrying into the seconds.
        assert_eq!(
            Time::try_from_secs_f64(2.999_999_999_9),
            Some(Time::new(3, 0))
        );
        assert_eq!(
            Time::try_from_secs_f64(-2.000_000_000_1),
            Some(Time::new(-2, 0))
        );
        assert_eq!(Time::try_from_secs_f64(0.4e-9), Some(Time::ZERO));
        assert_eq!(Time::try_from_secs_f64(0.6e-9), Some(Time::new(0, 1)));
    }

    #[test]
    fn time_to_secs() {
        assert_eq!(Time::new(1, 500_000_000).to_secs_f64(), 1.5);
        assert_eq!(Time::new(-2, 500_000_000).to_secs_f64(), -1.5);
        assert_eq!(Time::new(-2, 300_000_000).to_secs_f64(), -1.7);
        assert_eq!(Time::new(12, 345_678_901).to_secs_f64(), 12.345_678_901);
        assert_eq!(Duration::new(0, 1).to_secs_f64(), 1e-9);
    }

    #[test]
    fn time_out_of_range_and_non_finite() {
        assert_eq!(Time::try_from_secs_f64(f64::NAN), None);
        assert_eq!(Time::try_from_secs_f64(f64::INFINITY), None);
        assert_eq!(Time::try_from_secs_f64(f64::NEG_INFINITY), None);
        assert_eq!(Time::try_from_secs_f64(2_147_483_648.0), None);
        assert_eq!(Time::try_from_secs_f64(-2_147_483_648.5), None);
        assert_eq!(Time::try_from_secs_f64(-2_147_483_648.0), Some(Time::MIN));
        assert_eq!(
            Time::try_from_secs_f64(2_147_483_647.5),
            Some(Time::new(i32::MAX, 500_000_000))
        );

        assert_eq!(Time::from_secs_f64(f64::NAN), Time::ZERO);
        assert_eq!(Time::from_secs_f64(f64::INFINITY), Time::MAX);
        assert_eq!(Time::from_secs_f64(1e300), Time::MAX);
        assert_eq!(Time::from_secs_f64(f64::NEG_INFINITY), Time::MIN);
        assert_eq!(Time::from_secs_f64(-1e300), Time::MIN);
        assert_eq!(Time::from_secs_f64(-1.25), Time::new(-2, 750_000_000));
    }

    #[test]
    fn nanos_round_trip() {
        for nanos in [
            0_i64,
            1,
            -1,
            999_999_999,
            1_000_000_000,
            -1_000_000_001,
            1_234_567_890_123,
        ] {
            let time = Time::from_nanos(nanos).unwrap();
            assert!(time.is_normalized());
            assert_eq!(time.to_nanos(), nanos);
        }
        assert_eq!(Time::from_nanos(-1), Some(Time::new(-1, 999_999_999)));
        assert_eq!(Time::from_nanos(Time::MAX.to_nanos()), Some(Time::MAX));
        assert_eq!(Time::from_nanos(Time::MIN.to_nanos()), Some(Time::MIN));
        assert_eq!(Time::from_nanos(Time::MAX.to_nanos() + 1), None);
        assert_eq!(Time::from_nanos(Time::MIN.to_nanos() - 1), None);
        assert!(!Time::new(0, 1_000_000_000).is_normalized());
    }

    /// Exact on the nanosecond grid: Time -> f64 -> Time is the identity for |t| < 2^23 s.
    #[test]
    fn secs_round_trip_is_exact_on_the_nanosecond_grid() {
        let limit: i64 = (1 << 23) * 1_000_000_000;
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            // xorshift64*: deterministic, no dependency.
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            state.wrapping_mul(0x2545_F491_4F6C_DD1D)
        };
        let mut cases: Vec<i64> = vec![0, 1, -1, 999_999_999, -999_999_999, limit - 1, 1 - limit];
        for _ in 0..200_000 {
            let r = next();
            // Mix magnitudes: uniform over the full range and small values.
            let magnitude = if r & 1 == 0 {
                limit
            } else {
                1_000_000_000 * (1 + (r >> 60) as i64)
            };
            cases.push(((r >> 1) % (2 * magnitude as u64)) as i64 - magnitude);
        }
        for nanos in cases {
            let time = Time::from_nanos(nanos).unwrap();
            let secs = time.to_secs_f64();
            assert_eq!(
                Time::try_from_secs_f64(secs),
                Some(time),
                "nanos {nanos}, secs {secs}"
            );
            let duration = Duration::from_nanos(nanos).unwrap();
            assert_eq!(Duration::from_secs_f64(duration.to_secs_f64()), duration);
        }
    }

    #[test]
    fn time_orders_chronologically() {
        let times: Vec<Time> = [-2.5, -1.0, -0.1, 0.0, 1e-9, 0.5, 3.0]
            .iter()
            .map(|&s| Time::from_secs_f64(s))
            .collect();
        assert!(times.windows(2).all(|pair| pair[0] < pair[1]));
    }

    // ---- Types and definitions --------------------------------------------------------

    #[test]
    fn type_names() {
        assert_eq!(Vector3::TYPE_NAME, "geometry_msgs/msg/Vector3");
        assert_eq!(Vector3::DDS_TYPE_NAME, "geometry_msgs::msg::dds_::Vector3_");
        assert_eq!(
            SteeringCommand::TYPE_NAME,
            "formation_msgs/msg/SteeringCommand"
        );
        assert_eq!(
            SteeringCommand::DDS_TYPE_NAME,
            "formation_msgs::msg::dds_::SteeringCommand_"
        );
        assert_eq!(Clock::DDS_TYPE_NAME, "rosgraph_msgs::msg::dds_::Clock_");
        assert_eq!(Log::TYPE_NAME, "rcl_interfaces/msg/Log");

        let names: HashSet<&str> = MESSAGE_TYPES.iter().map(|info| info.type_name).collect();
        assert_eq!(
            names.len(),
            MESSAGE_TYPES.len(),
            "duplicate type in MESSAGE_TYPES"
        );
        for info in MESSAGE_TYPES {
            assert_eq!(
                info.type_name,
                format!("{}/msg/{}", info.package, info.name)
            );
            assert_eq!(
                info.dds_type_name,
                format!("{}::msg::dds_::{}_", info.package, info.name)
            );
        }
        assert_eq!(
            find_message_type("nav_msgs/msg/Odometry"),
            Some(&MessageTypeInfo::of::<Odometry>())
        );
        assert_eq!(
            find_message_type("nav_msgs/Odometry").map(|i| i.name),
            Some("Odometry")
        );
        assert_eq!(
            find_message_type("std_msgs::msg::dds_::Header_").map(|i| i.name),
            Some("Header")
        );
        assert_eq!(find_message_type("nav_msgs/msg/Path"), None);
        assert_eq!(find_message_type("Odometry"), None);
    }

    #[test]
    fn steering_command_text_is_the_ros_package_file() {
        assert_eq!(
            SteeringCommand::MSG_TEXT,
            include_str!("../ros/formation_msgs/msg/SteeringCommand.msg")
        );
        let fields: Vec<(String, String)> = field_lines(SteeringCommand::MSG_TEXT)
            .map(|(ty, name)| (ty.to_owned(), name.to_owned()))
            .collect();
        let expected = [
            ("std_msgs/Header", "header"),
            ("geometry_msgs/Vector3", "linear_acceleration"),
            ("geometry_msgs/Vector3", "angular_acceleration"),
            ("geometry_msgs/Quaternion", "orientation"),
            ("geometry_msgs/Vector3", "angular_velocity"),
        ];
        let expected: Vec<(String, String)> = expected
            .iter()
            .map(|(t, n)| (t.to_string(), n.to_string()))
            .collect();
        assert_eq!(fields, expected);
    }

    /// (type, name) of every field and constant line, comments removed.
    fn field_lines(text: &str) -> impl Iterator<Item = (&str, &str)> {
        text.lines().filter_map(|line| {
            let line = line.split('#').next().unwrap_or("");
            let mut words = line.split_whitespace();
            let ty = words.next()?;
            let name = words.next()?;
            Some((ty, name.split('=').next().unwrap_or(name)))
        })
    }

    const PRIMITIVES: &[&str] = &[
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
        "uint32", "int64", "uint64", "string", "wstring",
    ];

    /// Non-primitive field types of a .msg text, as rosbag2 collects them: a sorted set of
    /// `pkg/Name`, package-relative names resolved in `package`.
    fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
        field_lines(text)
            .map(|(ty, _)| ty.split('[').next().unwrap_or(ty))
            .map(|ty| ty.split("<=").next().unwrap_or(ty))
            .filter(|ty| !PRIMITIVES.contains(ty))
            .map(|ty| {
                if ty.contains('/') {
                    ty.to_owned()
                } else {
                    format!("{package}/{ty}")
                }
            })
            .collect()
    }

    /// The full definition computed the way rosbag2's LocalMessageDefinitionSource does.
    fn rosbag2_definition(root: &MessageTypeInfo) -> String {
        fn append(info: &MessageTypeInfo, seen: &mut HashSet<String>, out: &mut String) {
            for dep in dependencies(info.msg_text, info.package) {
                if seen.insert(dep.clone()) {
                    let dep_info = find_message_type(&dep)
                        .unwrap_or_else(|| panic!("{} depends on unknown {dep}", info.type_name));
                    out.push('\n');
                    out.push_str(DEFINITION_DELIMITER);
                    out.push_str("\nMSG: ");
                    out.push_str(&dep);
                    out.push('\n');
                    out.push_str(dep_info.msg_text);
                    append(dep_info, seen, out);
                }
            }
        }
        let mut out = root.msg_text.to_owned();
        append(root, &mut HashSet::new(), &mut out);
        out
    }

    #[test]
    fn definitions_follow_rosbag2_order() {
        for info in MESSAGE_TYPES {
            let expected = rosbag2_definition(info);
            assert_eq!(
                info.definition,
                expected,
                "{}: DEFINITION differs from the rosbag2 construction; the MSG: lines should \
                 be {:?}",
                info.type_name,
                expected
                    .lines()
                    .filter(|l| l.starts_with("MSG: "))
                    .collect::<Vec<_>>()
            );
        }
    }

    #[test]
    fn definitions_are_well_formed() {
        assert_eq!(DEFINITION_DELIMITER.len(), 80);
        assert!(DEFINITION_DELIMITER.bytes().all(|b| b == b'='));
        for info in MESSAGE_TYPES {
            assert!(info.definition.starts_with(info.msg_text));
            assert!(info.msg_text.ends_with('\n'), "{}", info.type_name);
            // Every section of the definition names a known type once, never the root.
            let sections: Vec<&str> = info
                .definition
                .split(&format!("\n{DEFINITION_DELIMITER}\n"))
                .collect();
            let mut seen = HashSet::new();
            for section in &sections[1..] {
                let (header, body) = section.split_once('\n').expect("MSG: line");
                let name = header.strip_prefix("MSG: ").expect("MSG: prefix");
                let dep = find_message_type(name).expect("known dependency");
                assert_eq!(body, dep.msg_text);
                assert_ne!(dep.type_name, info.type_name);
                assert!(
                    seen.insert(name),
                    "{} listed twice in {}",
                    name,
                    info.type_name
                );
            }
            // All transitive dependencies are there.
            let mut needed = dependencies(info.msg_text, info.package);
            for name in seen.iter() {
                let dep = find_message_type(name).unwrap();
                needed.extend(dependencies(dep.msg_text, dep.package));
            }
            let seen: BTreeSet<String> = seen.iter().map(|s| s.to_string()).collect();
            assert_eq!(seen, needed, "{}", info.type_name);
        }
        // Spot check one by hand.
        assert_eq!(
            Vector3Stamped::DEFINITION,
            "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n\n\
             ================================================================================\n\
             MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n\n\
             ================================================================================\n\
             MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\n\
             ================================================================================\n\
             MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
        );
    }

    /// Keys of the top-level JSON object, in order of appearance.
    fn top_level_keys(json: &str) -> Vec<String> {
        let (mut depth, mut in_string, mut escaped) = (0_usize, false, false);
        let mut keys = Vec::new();
        let mut current: Option<String> = None;
        let mut expect_key = false;
        for c in json.chars() {
            if in_string {
                if escaped {
                    escaped = false;
                } else if c == '\\' {
                    escaped = true;
                } else if c == '"' {
                    in_string = false;
                    if let Some(key) = current.take() {
                        keys.push(key);
                    }
                    continue;
                }
                if let Some(key) = current.as_mut() {
                    key.push(c);
                }
                continue;
            }
            match c {
                '"' => {
                    in_string = true;
                    if depth == 1 && expect_key {
                        current = Some(String::new());
                        expect_key = false;
                    }
                }
                '{' | '[' => {
                    depth += 1;
                    expect_key = depth == 1;
                }
                '}' | ']' => depth -= 1,
                ',' if depth == 1 => expect_key = true,
                _ => {}
            }
        }
        keys
    }

    /// The field names of each definition are those of the Rust struct, in order (checked
    /// through serde's own view of the struct).
    #[test]
    fn definition_fields_match_struct_fields() {
        fn check<T: RosMessage + Default>() {
            let text_fields: Vec<&str> = field_lines(T::MSG_TEXT)
                .filter(|(_, name)| name.chars().any(|c| c.is_ascii_lowercase()))
                .map(|(_, name)| name)
                .collect();
            // serde_json writes struct fields in declaration order (its Map would sort them).
            let json = serde_json::to_string(&T::default()).unwrap();
            assert_eq!(text_fields, top_level_keys(&json), "{}", T::TYPE_NAME);
        }
        check::<Time>();
        check::<Duration>();
        check::<Header>();
        check::<ColorRGBA>();
        check::<Vector3>();
        check::<Point>();
        check::<Quaternion>();
        check::<Pose>();
        check::<PoseWithCovariance>();
        check::<Twist>();
        check::<TwistWithCovariance>();
        check::<Accel>();
        check::<AccelStamped>();
        check::<Vector3Stamped>();
        check::<Odometry>();
        check::<Clock>();
        check::<CompressedImage>();
        check::<UVCoordinate>();
        check::<MeshFile>();
        check::<Marker>();
        check::<MarkerArray>();
        check::<Log>();
        check::<SteeringCommand>();
    }

    #[test]
    fn marker_constants_match_definition() {
        let constants: Vec<(&str, i32)> = Marker::MSG_TEXT
            .lines()
            .filter_map(|line| line.strip_prefix("int32 "))
            .filter_map(|rest| rest.split_once('='))
            .map(|(name, value)| (name, value.parse().unwrap()))
            .collect();
        let rust = [
            ("ARROW", Marker::ARROW),
            ("CUBE", Marker::CUBE),
            ("SPHERE", Marker::SPHERE),
            ("CYLINDER", Marker::CYLINDER),
            ("LINE_STRIP", Marker::LINE_STRIP),
            ("LINE_LIST", Marker::LINE_LIST),
            ("CUBE_LIST", Marker::CUBE_LIST),
            ("SPHERE_LIST", Marker::SPHERE_LIST),
            ("POINTS", Marker::POINTS),
            ("TEXT_VIEW_FACING", Marker::TEXT_VIEW_FACING),
            ("MESH_RESOURCE", Marker::MESH_RESOURCE),
            ("TRIANGLE_LIST", Marker::TRIANGLE_LIST),
            ("ARROW_STRIP", Marker::ARROW_STRIP),
            ("ADD", Marker::ADD),
            ("MODIFY", Marker::MODIFY),
            ("DELETE", Marker::DELETE),
            ("DELETEALL", Marker::DELETEALL),
        ];
        assert_eq!(constants, rust);
        let levels: Vec<u8> = Log::MSG_TEXT
            .lines()
            .filter_map(|line| line.strip_prefix("byte "))
            .map(|rest| rest.split_once('=').unwrap().1.parse().unwrap())
            .collect();
        assert_eq!(
            levels,
            [Log::DEBUG, Log::INFO, Log::WARN, Log::ERROR, Log::FATAL]
        );
    }

    // ---- Helpers -----------------------------------------------------------------------

    #[test]
    fn defaults_match_ros() {
        assert_eq!(Quaternion::default(), Quaternion::IDENTITY);
        assert_eq!(Pose::default().orientation, Quaternion::IDENTITY);
        assert_eq!(PoseWithCovariance::default().covariance, [0.0; 36]);
        assert_eq!(Marker::default().action, Marker::ADD);
        assert_eq!(Header::world(Time::new(3, 4)).frame_id, WORLD_FRAME);
    }

    #[test]
    fn finiteness_checks() {
        assert!(Vector3::new(1.0, -2.0, 3.0).is_finite());
        assert!(!Vector3::new(1.0, f64::NAN, 3.0).is_finite());
        assert!(!Point::new(f64::INFINITY, 0.0, 0.0).is_finite());
        assert!(Quaternion::IDENTITY.is_unit(1e-12));
        assert!(!Quaternion::new(0.0, 0.0, 0.0, 2.0).is_unit(1e-6));
        assert!(!Quaternion::new(f64::NAN, 0.0, 0.0, 1.0).is_unit(1e-6));

        let mut command = SteeringCommand::default();
        assert!(command.is_valid(1e-9));
        command.angular_velocity.z = f64::NEG_INFINITY;
        assert!(!command.is_finite());
        let mut odom = Odometry::default();
        assert!(odom.is_finite());
        odom.twist.covariance[35] = f64::NAN;
        assert!(!odom.is_finite());
        let mut accel = AccelStamped::default();
        accel.accel.angular.y = f64::NAN;
        assert!(!accel.is_finite());
        assert_eq!(
            <[f64; 3]>::from(Vector3::from([1.0, 2.0, 3.0])),
            [1.0, 2.0, 3.0]
        );
    }

    #[test]
    fn covariance_is_a_plain_array_in_json() {
        let mut pose = PoseWithCovariance::default();
        pose.covariance[7] = 0.5;
        let json = serde_json::to_value(&pose).unwrap();
        let covariance = json["covariance"].as_array().unwrap();
        assert_eq!(covariance.len(), 36);
        assert_eq!(covariance[7], 0.5);
        let back: PoseWithCovariance = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(back, pose);

        let mut short = json.clone();
        short["covariance"].as_array_mut().unwrap().pop();
        assert!(serde_json::from_value::<PoseWithCovariance>(short).is_err());
        let mut long = json;
        long["covariance"].as_array_mut().unwrap().push(1.0.into());
        assert!(serde_json::from_value::<PoseWithCovariance>(long).is_err());
    }
}
