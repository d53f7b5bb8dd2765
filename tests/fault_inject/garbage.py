"""Cyclone DDS side of the fault-injection test (tests/fault_inject/run.sh).

An independent DDS stack (Eclipse Cyclone DDS through its Python binding, the `cyclonedds`
wheel with libddsc) joins a running formation and

  * publishes garbage on our topic names with our types (the IDL of
    tests/cyclone_interop/ros_dds.py): NaN, inf, 1e308 where it overflows a norm, stamps
    far in the future / negative / not normalized / off the sample grid, a wrong frame_id;
  * publishes on three of our topics under our DDS type name but with another layout (a
    `sequence<octet>`, so the bytes after the first four are ours): truncated CDR, a string
    length of 0xFFFFFFF0, a frame_id that is not UTF-8 -- samples that cannot be deserialized;
  * declares a writer with a different DDS type name (std_msgs::msg::dds_::String_) on one of
    our topics and records whether anything matched it;
  * subscribes to /diagnostics (diagnostic_msgs/msg/DiagnosticArray) and records every node's
    statuses (level, message, counters) while the run goes on.

Every garbage variant is one the nodes must drop before it can reach formation_core
(formation_ros/README.md, "Bad input"), whatever step they are at, so a lockstep run stays
bit-identical to a clean one; each variant declares the counter (reason key) its reader must
bump. The expected counts per node are written to the summary for check.py to compare.

Injection starts once every garbage writer is matched by its readers and /clock shows the run
stepping, and is paced in rounds (each round writes every variant once on its topic).
The script stops one second after `--stop` appears or after `--seconds`.
"""

import argparse
import json
import os
import struct
import sys
import time
from dataclasses import dataclass

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "cyclone_interop"))
sys.dont_write_bytecode = True  # no __pycache__ left in the other test's directory

from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, ViewState, InstanceState  # noqa: E402
from cyclonedds.core import WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import sequence, uint8  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from ros_dds import (  # noqa: E402  (the ROS 2 types as rosidl names them for DDS)
    Accel, AccelStamped, Clock, Header, Odometry, Point, Pose, PoseWithCovariance, Quaternion,
    SteeringCommand, Time, Twist, TwistWithCovariance, Vector3, Vector3Stamped, XCDR1, CLOCK,
)


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header
    status: sequence[DiagnosticStatus]


# a different DDS type name on one of our topic names
@dataclass
class RosString(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


# our DDS type names, another layout: the reader sees sec = len(data), then `data`
@dataclass
class SpoofAccelStamped(IdlStruct, typename="geometry_msgs::msg::dds_::AccelStamped_"):
    data: sequence[uint8]


@dataclass
class SpoofVector3Stamped(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3Stamped_"):
    data: sequence[uint8]


@dataclass
class SpoofSteeringCommand(IdlStruct, typename="formation_msgs::msg::dds_::SteeringCommand_"):
    data: sequence[uint8]


# writers: reliable, transient local (matches the lockstep readers, which request it, and the
# real-time ones), a history deep enough that no injected sample is overwritten before every
# reader has it
GARBAGE_QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=500)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(2000),
    XCDR1,
)
DIAGNOSTICS_QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(100),
    XCDR1,
)

NAN = float("nan")
INF = float("inf")
BIG = 1e308
DT_NS = 10_000_000  # the paper's case: 100 Hz
FAR_SEC = 2**31 - 1  # 2038-01-19, the largest int32 second


def grid(k):
    return Time(sec=(k * DT_NS) // 1_000_000_000, nanosec=(k * DT_NS) % 1_000_000_000)


# stamps the step grid refuses (convert::StepClock::step_of)
FAR_OFF_GRID = Time(sec=FAR_SEC, nanosec=999_999_999)  # far future, 9.99 ms off the grid
UNNORMALIZED = Time(sec=1, nanosec=1_500_000_000)  # nanosec >= 1e9
NEGATIVE = Time(sec=-5, nanosec=0)
HALF_STEP = Time(sec=0, nanosec=5_000_000)  # between steps 0 and 1


def hdr(stamp, frame="world"):
    return Header(stamp=stamp, frame_id=frame)


def v3(x, y, z=0.0):
    return Vector3(x, y, z)


def odom(stamp, frame, p, v):
    return Odometry(
        header=hdr(stamp, frame), child_frame_id="formation",
        pose=PoseWithCovariance(pose=Pose(position=Point(*p), orientation=Quaternion(0.0, 0.0, 0.0, 1.0)),
                                covariance=[0.0] * 36),
        twist=TwistWithCovariance(twist=Twist(linear=v3(*v), angular=v3(0, 0, 0)),
                                  covariance=[0.0] * 36))


def steering(stamp, frame="world", f=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0, 1.0), w=(0.0, 0.0, 0.0)):
    return SteeringCommand(header=hdr(stamp, frame), linear_acceleration=v3(*f),
                           angular_acceleration=v3(0, 0, 0), orientation=Quaternion(*q),
                           angular_velocity=v3(*w))


def accel(stamp, frame="world", lin=(0.0, 0.0, 0.0), ang=(0.0, 0.0, 0.0)):
    return AccelStamped(header=hdr(stamp, frame), accel=Accel(linear=v3(*lin), angular=v3(*ang)))


def meas(stamp, frame="world", d=(0.0, 0.0, 0.0)):
    return Vector3Stamped(header=hdr(stamp, frame), vector=v3(*d))


# Each variant: (name, build(k) -> sample, reason key its reader counts). k is a step number
# near the run's current one, so grid stamps land on past, present and future steps alike.
MEASUREMENT = [
    ("nan_vector", lambda k: meas(grid(k), d=(NAN, 0.5)), "dropped_measurement_invalid"),
    ("inf_vector", lambda k: meas(grid(k + 3), d=(0.5, INF)), "dropped_measurement_invalid"),
    ("frame_map_1e308", lambda k: meas(grid(k + 1), "map", (BIG, -BIG, BIG)), "dropped_measurement_invalid"),
    ("frame_base_link", lambda k: meas(grid(k), "agent_2", (1.0, 1.0)), "dropped_measurement_invalid"),
    ("far_future_off_grid_1e308", lambda k: meas(FAR_OFF_GRID, d=(BIG, BIG)), "dropped_measurement_off_grid"),
    ("unnormalized_stamp", lambda k: meas(UNNORMALIZED, d=(1.0, 1.0)), "dropped_measurement_off_grid"),
    ("negative_stamp", lambda k: meas(NEGATIVE, d=(1.0, 1.0)), "dropped_measurement_off_grid"),
    ("half_step_nan", lambda k: meas(HALF_STEP, d=(NAN, NAN)), "dropped_measurement_off_grid"),
]
STEERING = [
    ("nan_force", lambda k: steering(grid(k), f=(NAN, 0.0)), "dropped_steering_invalid"),
    ("inf_omega", lambda k: steering(grid(k + 1), w=(0.0, 0.0, INF)), "dropped_steering_invalid"),
    ("quaternion_1e308", lambda k: steering(grid(k + 2), q=(BIG, BIG, 0.0, 0.0)), "dropped_steering_invalid"),
    ("quaternion_not_unit", lambda k: steering(grid(k), q=(0.0, 0.0, 0.0, 2.0)), "dropped_steering_invalid"),
    ("frame_map", lambda k: steering(grid(k), "map"), "dropped_steering_invalid"),
    ("far_future_off_grid", lambda k: steering(FAR_OFF_GRID, f=(BIG, BIG)), "dropped_steering_off_grid"),
    ("half_step", lambda k: steering(HALF_STEP), "dropped_steering_off_grid"),
]
COMMAND = [
    ("nan_linear", lambda k: accel(grid(k), lin=(NAN, 0.0)), "dropped_command_invalid"),
    ("inf_angular", lambda k: accel(grid(k + 1), ang=(0.0, 0.0, -INF)), "dropped_command_invalid"),
    ("frame_map_1e308", lambda k: accel(grid(k), "map", (BIG, BIG)), "dropped_command_invalid"),
    ("far_future_off_grid_1e308", lambda k: accel(FAR_OFF_GRID, lin=(BIG, -BIG)), "dropped_command_off_grid"),
    ("unnormalized_stamp", lambda k: accel(UNNORMALIZED), "dropped_command_off_grid"),
    ("negative_stamp", lambda k: accel(NEGATIVE), "dropped_command_off_grid"),
]
STEERING_POINT = [
    ("nan_position", lambda k: odom(grid(k), "world", (NAN, 0.0, 0.0), (0.0, 0.0, 0.0)), "dropped_steering_point_invalid"),
    ("inf_velocity", lambda k: odom(grid(k + 1), "world", (0.0, 0.0, 0.0), (INF, 0.0, 0.0)), "dropped_steering_point_invalid"),
    ("frame_odom_1e308", lambda k: odom(grid(k), "odom", (BIG, BIG, 0.0), (0.0, 0.0, 0.0)), "dropped_steering_point_invalid"),
    ("far_future_off_grid", lambda k: odom(FAR_OFF_GRID, "world", (1.0, 1.0, 0.0), (0.0, 0.0, 0.0)), "dropped_steering_point_off_grid"),
    ("half_step", lambda k: odom(HALF_STEP, "world", (1.0, 1.0, 0.0), (0.0, 0.0, 0.0)), "dropped_steering_point_off_grid"),
]


# stamps ON the grid, far in the future (step 214748364700, year 2038), finite values, frame
# world: dropped by the nodes' "far ahead" rules (formation_ros/README.md, "Stamps far in the
# future"); the reason can differ per reader (a dict reader -> key)
FAR_ON_GRID = Time(sec=FAR_SEC, nanosec=0)
AGENTS = [f"/agent_{i}" for i in range(1, 5)]
FAR_FUTURE_ON_GRID = {
    "/agent_1/relative_position/agent_2": ("far_future_on_grid", lambda k: meas(FAR_ON_GRID, d=(0.5, 0.5)),
                                           "dropped_measurement_future"),
    "/formation/steering": ("far_future_on_grid", lambda k: steering(FAR_ON_GRID, f=(0.5, 0.0)),
                            {**{a: "dropped_steering_future" for a in AGENTS},
                             "/plant_sim": "dropped_steering_unexpected_stamp"}),
    "/agent_1/cmd_accel": ("far_future_on_grid", lambda k: accel(FAR_ON_GRID, lin=(0.5, 0.0)),
                           "dropped_command_unexpected_stamp"),
    "/formation/steering_point": ("far_future_on_grid", lambda k: odom(FAR_ON_GRID, "world", (1.0, 0.25, 0.0), (0.0, 0.0, 0.0)),
                                  "dropped_steering_point_future"),
}


def spoof_bytes(kind):
    """Bytes after the first four (which the reader takes as header.stamp.sec = their count)
    of a sample that cannot be deserialized as a Header-led message."""
    u32 = lambda x: struct.pack("<I", x)  # noqa: E731
    if kind == "empty":
        return b""  # ends before header.stamp.nanosec
    if kind == "short":
        return b"\x01\x02\x03"  # ends inside nanosec
    if kind == "huge_string_length":
        return u32(0) + u32(0xFFFFFFF0) + b"world\x00\x00\x00"  # frame_id length 4 GiB
    if kind == "not_utf8_frame":
        return u32(0) + u32(4) + b"\xff\xfe\xfd\x00" + struct.pack("<ddd", 1.0, 2.0, 3.0) * 5
    if kind == "truncated_body":
        return u32(0) + u32(6) + b"world\x00" + b"\x00\x00" + struct.pack("<d", 1.0) + b"\x00\x00\x00"
    raise ValueError(kind)


SPOOF_KINDS = ["empty", "short", "huge_string_length", "not_utf8_frame", "truncated_body"]


def stamp_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


class Writer:
    """One garbage writer: its topic, variants, readers (node names) and expectations."""

    def __init__(self, dp, topic, ty, variants, readers, reliable_readers):
        self.topic, self.variants, self.readers = topic, variants, readers
        self.typename = ty.__idl_typename__ if hasattr(ty, "__idl_typename__") else ty.__name__
        self.layout = ty.__name__
        self.reliable = reliable_readers  # whether every reader is reliable (exact counts)
        self.writer = DataWriter(dp, Topic(dp, "rt" + topic, ty, qos=GARBAGE_QOS), qos=GARBAGE_QOS)
        self.sent = {}
        self.extra = []  # (name, reason) of samples written outside the rounds (probes)

    def matched(self):
        return len(self.writer.get_matched_subscriptions())

    def write_round(self, k):
        for name, build, reason in self.variants:
            self.writer.write(build(k))
            self.sent[name] = self.sent.get(name, 0) + 1


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["lockstep", "realtime"], required=True)
    ap.add_argument("--summary", required=True)
    ap.add_argument("--diagnostics", required=True, help="JSON lines of every status seen")
    ap.add_argument("--ready", required=True)
    ap.add_argument("--stop", required=True)
    ap.add_argument("--seconds", type=float, default=80.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--interval", type=float, default=0.1, help="s between rounds")
    ap.add_argument("--match-timeout", type=float, default=25.0)
    ap.add_argument("--before-start-far-future", action="store_true",
                    help="probe: write one far-future on-grid sample per topic before any node is up "
                         "(the transient-local history delivers it on matching)")
    ap.add_argument("--distinct-future-steps", type=int, default=0,
                    help="probe: in the first round, this many finite measurements to agent 1 stamped on "
                         "distinct grid steps from 1e6 on")
    ap.add_argument("--far-future-on-grid", action="store_true",
                    help="probe: also one finite sample per round stamped on the grid in 2038 on each topic "
                         "(dropped as far ahead: dropped_*_future / *_unexpected_stamp)")
    args = ap.parse_args()
    realtime = args.mode == "realtime"
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    dp = DomainParticipant(domain)
    dp_spoof = DomainParticipant(domain)  # other layouts under our type names

    agents = [f"/agent_{i}" for i in range(1, 5)]
    # readers: relative_position and steering_point are best effort in real time (SENSOR)
    writers = [
        Writer(dp, "/agent_1/relative_position/agent_2", Vector3Stamped, MEASUREMENT, ["/agent_1"], not realtime),
        Writer(dp, "/formation/steering", SteeringCommand, STEERING, agents + ["/plant_sim"], True),
        Writer(dp, "/agent_1/cmd_accel", AccelStamped, COMMAND, ["/plant_sim"], True),
        Writer(dp, "/formation/steering_point", Odometry, STEERING_POINT, ["/pilot"], not realtime),
    ]
    def spoof(topic, cls, reason, readers, reliable):
        variants = [(kind, (lambda kind: lambda k: cls(data=list(spoof_bytes(kind))))(kind), reason)
                    for kind in SPOOF_KINDS]
        return Writer(dp_spoof, topic, cls, variants, readers, reliable)

    if args.far_future_on_grid:
        for w in writers:
            w.variants.append(FAR_FUTURE_ON_GRID[w.topic])
    spoofs = [
        spoof("/agent_2/cmd_accel", SpoofAccelStamped, "dropped_command_unreadable", ["/plant_sim"], True),
        spoof("/agent_3/relative_position/agent_1", SpoofVector3Stamped, "dropped_measurement_unreadable",
              ["/agent_3"], not realtime),
        spoof("/formation/steering", SpoofSteeringCommand, "dropped_steering_unreadable",
              agents + ["/plant_sim"], True),
    ]
    # a different DDS type name on our topic: agent 4's only sensor
    wrong_topic = "/agent_4/relative_position/agent_2"
    wrong = DataWriter(dp, Topic(dp, "rt" + wrong_topic, RosString, qos=GARBAGE_QOS), qos=GARBAGE_QOS)

    diag_reader = DataReader(dp, Topic(dp, "rt/diagnostics", DiagnosticArray, qos=DIAGNOSTICS_QOS), qos=DIAGNOSTICS_QOS)
    clock_reader = DataReader(dp, Topic(dp, "rt/clock", Clock, qos=CLOCK), qos=CLOCK)
    ws = WaitSet(dp)
    diag_cond = ReadCondition(diag_reader, SampleState.Any | ViewState.Any | InstanceState.Any)
    clock_cond = ReadCondition(clock_reader, SampleState.Any | ViewState.Any | InstanceState.Any)
    ws.attach(diag_cond)
    ws.attach(clock_cond)
    probes_written = 0
    if args.before_start_far_future:
        for w in writers:
            name, build, reason = FAR_FUTURE_ON_GRID[w.topic]
            w.writer.write(build(0))
            w.sent["before_start_" + name] = w.sent.get("before_start_" + name, 0) + 1
            w.extra.append(("before_start_" + name, reason))
            probes_written += 1
    with open(args.ready, "w") as f:
        f.write("ready\n")

    t0 = time.monotonic()
    diag_out = open(args.diagnostics, "w")
    diag_arrays = 0
    step = -1  # newest /clock step seen
    state = "matching"  # -> waiting_clock -> injecting -> done
    rounds_done, next_round = 0, 0.0
    inject_steps = [None, None]
    inject_times = [None, None]
    matched_at_start = {}
    wrong_matched_max = 0
    wrong_written = 0
    stop_seen = None
    notes = []
    all_writers = writers + spoofs

    def poll(timeout_s):
        nonlocal diag_arrays, step
        ws.wait(duration(milliseconds=int(timeout_s * 1000)))
        now = time.monotonic() - t0
        for s in diag_reader.take(N=64, condition=diag_cond):
            info = getattr(s, "sample_info", None)
            if info is not None and not info.valid_data:
                continue
            diag_arrays += 1
            for st in s.status:
                diag_out.write(json.dumps({
                    "t": round(now, 3), "name": st.name, "level": int(st.level),
                    "message": st.message, "values": {kv.key: kv.value for kv in st.values},
                }) + "\n")
        for s in clock_reader.take(N=64, condition=clock_cond):
            info = getattr(s, "sample_info", None)
            if info is not None and not info.valid_data:
                continue
            step = max(step, stamp_ns(s.clock) // DT_NS)
        return now

    while True:
        now = poll(0.02)
        if now > args.seconds:
            notes.append(f"gave up after {args.seconds} s")
            break
        if stop_seen is None and os.path.exists(args.stop):
            stop_seen = now
        if stop_seen is not None and now - stop_seen > 1.0:
            break
        if state == "matching":
            if all(w.matched() >= len(w.readers) for w in all_writers):
                matched_at_start = {f"{w.topic} ({w.typename})": w.matched() for w in all_writers}
                state = "waiting_clock"
            elif now > args.match_timeout:
                notes.append("not every garbage writer was matched: " + ", ".join(
                    f"{w.topic}: {w.matched()}/{len(w.readers)}" for w in all_writers))
                state = "done"
        if state == "waiting_clock" and step >= 1:
            state = "injecting"
            inject_steps[0], inject_times[0] = step, now
            next_round = now
        if state == "injecting" and now >= next_round:
            k = max(step, 0)
            for w in all_writers:
                w.write_round(k)
            wrong.write(RosString(data="a std_msgs/String on a Vector3Stamped topic"))
            if rounds_done == 0 and args.distinct_future_steps:
                for i in range(args.distinct_future_steps):
                    writers[0].writer.write(meas(grid(1_000_000 + i), d=(0.5, 0.5)))
                    probes_written += 1
                writers[0].sent["distinct_future"] = args.distinct_future_steps
                writers[0].extra.append(("distinct_future", "dropped_measurement_future"))
            wrong_written += 1
            rounds_done += 1
            next_round = now + args.interval
            if rounds_done >= args.rounds:
                state = "done"
                inject_steps[1], inject_times[1] = step, now
        wrong_matched_max = max(wrong_matched_max, len(wrong.get_matched_subscriptions()))
    diag_out.close()

    # expected counters per node: every reader of a topic counts every sample once
    expected = {}
    exact = {}
    per_topic = []
    for w in all_writers:
        for name, reason in [(v[0], v[2]) for v in w.variants] + w.extra:
            n = w.sent.get(name, 0)
            if reason is None:
                continue  # no counter expected
            for r in w.readers:
                key = reason[r] if isinstance(reason, dict) else reason
                expected.setdefault(r, {})
                expected[r][key] = expected[r].get(key, 0) + n
                exact.setdefault(r, {})
                exact[r][key] = exact[r].get(key, True) and w.reliable
        per_topic.append({"topic": w.topic, "type": w.typename, "layout": w.layout,
                          "readers": w.readers, "reliable_readers": w.reliable,
                          "matched_at_end": w.matched(), "sent": w.sent})
    summary = {
        "mode": args.mode,
        "rounds": rounds_done,
        "samples_injected": sum(sum(w.sent.values()) for w in all_writers),
        "samples_injected_per_reader": sum(sum(w.sent.values()) * len(w.readers) for w in all_writers),
        "topics": per_topic,
        "expected": expected,
        "exact": exact,
        "matched_at_start": matched_at_start,
        "injected_during_steps": inject_steps,
        "injected_during_s": inject_times,
        "wrong_type": {"topic": wrong_topic, "type_name": "std_msgs::msg::dds_::String_",
                       "written": wrong_written, "matched_readers_max": wrong_matched_max},
        "diagnostic_arrays": diag_arrays,
        "last_clock_step": step,
        "seconds": time.monotonic() - t0,
        "notes": notes,
        "probe_samples_written": probes_written,
    }
    with open(args.summary, "w") as f:
        json.dump(summary, f, indent=1)
    print(f"garbage: {summary['samples_injected']} samples injected in {rounds_done} rounds "
          f"(steps {inject_steps}), {diag_arrays} /diagnostics arrays; {'; '.join(notes)}", file=sys.stderr)


if __name__ == "__main__":
    main()
