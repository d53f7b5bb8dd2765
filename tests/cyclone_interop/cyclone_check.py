"""Cyclone DDS side of the interop test (tests/cyclone_interop/run.sh).

A DDS participant of Eclipse Cyclone DDS (the `cyclonedds` Python binding, which bundles the
libddsc that rmw_cyclonedds_cpp is built on) that knows nothing of RustDDS: it declares the ROS 2
message types the way rosidl generates them for DDS (struct names `pkg::msg::dds_::Name_`,
fields in the .msg order, plain CDR = XCDR1), on the ROS topic names with the `rt/` prefix, with
the QoS that formation_ros/src/qos.rs gives each topic in real-time mode.

  observe  subscribe to /clock, /formation/steering, /formation/steering_point, every
           /agent_<i>/cmd_accel, /agent_<i>/odom, /agent_<i>/relative_position/agent_<j>, /tf,
           /formation/markers and /rosout until the run ends; write every decoded sample (JSON lines) and a summary
  steer    be the pilot: answer each /formation/steering_point (p^s, v^s) stamped t_k with a
           SteeringCommand stamped t_k whose f^F = -kp (p^s - target) - kd v^s moves the
           steering point to the target; identity attitude, zero angular velocity/acceleration

Both stop one second after the file `--stop` appears (run.sh creates it when plant_sim has
exited), or after `--seconds` at the latest.
The checks of the decoded values are in check_results.py, so this file only talks DDS.
"""

import argparse
import json
import math
import os
import sys
import time

from cyclonedds.core import Policy, ReadCondition, SampleState, ViewState, InstanceState
from cyclonedds.core import WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from ros_dds import (
    CLOCK, LOCKSTEP, REALTIME_COMMAND, REALTIME_SENSOR, ROSOUT, TF, VIEWER, AccelStamped, Clock,
    Header, Log, MarkerArray, Odometry, Quaternion, SteeringCommand, Time, Vector3,
    TFMessage, Vector3Stamped,
)


def formation_blocks(path):
    """The `weights:` and `shape:` blocks (rows of numbers) of a formation YAML, written as
    block sequences of flow sequences, the layout of config/*.yaml."""
    blocks, current = {}, None
    with open(path) as f:
        for line in f:
            text = line.split("#")[0].rstrip()
            if not text:
                continue
            if not text[0].isspace():
                key = text.split(":")[0]
                current = key if key in ("weights", "shape") else None
                if current:
                    blocks[current] = []
            elif current and text.strip().startswith("- ["):
                row = text.strip()[2:].strip("[]")
                blocks[current].append([float(x) for x in row.split(",")])
    return blocks


def read_formation(path):
    """Edges (i, j) of the sensing graph, numbered from 1, and the shape rows."""
    blocks = formation_blocks(path)
    edges = [
        (i + 1, j + 1)
        for i, row in enumerate(blocks["weights"])
        for j, w in enumerate(row)
        if w > 0
    ]
    return edges, blocks["shape"]


def stamp_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def vec(v):
    return [v.x, v.y, v.z]


def record(topic, sample):
    """A decoded sample as a JSON-able dict."""
    if isinstance(sample, Clock):
        return {"topic": topic, "ns": stamp_ns(sample.clock)}
    if isinstance(sample, Log):
        return {"topic": topic, "ns": stamp_ns(sample.stamp), "name": sample.name,
                "level": int(sample.level), "msg": sample.msg[:200]}
    if isinstance(sample, TFMessage):
        ts = sample.transforms
        return {"topic": topic, "ns": stamp_ns(ts[0].header.stamp) if ts else -1,
                "transforms": [{"ns": stamp_ns(t.header.stamp), "parent": t.header.frame_id,
                                "child": t.child_frame_id, "t": vec(t.transform.translation),
                                "q": [t.transform.rotation.x, t.transform.rotation.y,
                                      t.transform.rotation.z, t.transform.rotation.w]}
                               for t in ts]}
    if isinstance(sample, MarkerArray):
        ms = sample.markers
        return {"topic": topic, "ns": stamp_ns(ms[0].header.stamp) if ms else -1,
                "markers": len(ms), "namespaces": sorted({m.ns for m in ms}),
                "frames": sorted({m.header.frame_id for m in ms}),
                "points": sum(len(m.points) for m in ms),
                "finite": all(math.isfinite(c) for m in ms
                              for c in vec(m.pose.position) + vec(m.scale)
                              + [c for pt in m.points for c in vec(pt)])}
    out = {"topic": topic, "ns": stamp_ns(sample.header.stamp), "frame": sample.header.frame_id}
    if isinstance(sample, SteeringCommand):
        out.update(
            f=vec(sample.linear_acceleration),
            tau=vec(sample.angular_acceleration),
            q=[sample.orientation.x, sample.orientation.y, sample.orientation.z,
               sample.orientation.w],
            omega=vec(sample.angular_velocity),
        )
    elif isinstance(sample, AccelStamped):
        out.update(linear=vec(sample.accel.linear), angular=vec(sample.accel.angular))
    elif isinstance(sample, Odometry):
        o = sample.pose.pose.orientation
        out.update(
            child=sample.child_frame_id,
            p=vec(sample.pose.pose.position),
            q=[o.x, o.y, o.z, o.w],
            v=vec(sample.twist.twist.linear),
            w=vec(sample.twist.twist.angular),
            cov_finite=all(math.isfinite(c) for c in
                           list(sample.pose.covariance) + list(sample.twist.covariance)),
            cov_len=(len(sample.pose.covariance), len(sample.twist.covariance)),
        )
    elif isinstance(sample, Vector3Stamped):
        out.update(d=vec(sample.vector))
    return out


class Readers:
    def __init__(self, dp, specs):
        self.readers = []
        self.ws = WaitSet(dp)
        for topic, ty, q in specs:
            r = DataReader(dp, Topic(dp, "rt" + topic, ty, qos=q), qos=q)
            cond = ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)
            self.ws.attach(cond)
            self.readers.append((topic, r, cond))

    def poll(self, timeout_ms):
        """Waits for data (at most timeout_ms), then takes everything there is."""
        self.ws.wait(duration(milliseconds=timeout_ms))
        got = []
        for topic, r, cond in self.readers:
            for s in r.take(N=256, condition=cond):
                if getattr(s, "sample_info", None) is not None and not s.sample_info.valid_data:
                    continue
                got.append((topic, s))
        return got

    def matched(self, seen):
        """Updates `seen` (topic -> writer count, type names and QoS that discovery announced
        for the matched writers) with the writers matched now."""
        for topic, r, _ in self.readers:
            handles = r.get_matched_publications()
            if len(handles) <= seen.get(topic, {}).get("writers", 0):
                continue
            data = [r.get_matched_publication_data(h) for h in handles]
            seen[topic] = {
                "writers": len(handles),
                "type_names": sorted({d.type_name for d in data if d is not None}),
                "qos": sorted({str(qos_summary(d.qos)) for d in data if d is not None}),
            }


def qos_summary(q):
    """Reliability and durability of a discovered endpoint's QoS (the request/offer policies
    that decide matching; history is not part of discovery data)."""
    out = []
    for name in ("Reliability", "Durability"):
        try:
            out.append(str(q[getattr(Policy, name)]))
        except (KeyError, AttributeError, TypeError):
            out.append(f"{name}: not announced")
    return ", ".join(out)


def observe(args, dp):
    edges, shape = read_formation(args.config)
    n = len(shape)
    specs = [("/clock", Clock, CLOCK),
             ("/formation/steering", SteeringCommand, REALTIME_COMMAND),
             ("/formation/steering_point", Odometry, REALTIME_SENSOR)]
    for i in range(1, n + 1):
        specs.append((f"/agent_{i}/cmd_accel", AccelStamped, REALTIME_COMMAND))
        specs.append((f"/agent_{i}/odom", Odometry, VIEWER))
    for i, j in edges:
        specs.append((f"/agent_{i}/relative_position/agent_{j}", Vector3Stamped,
                      REALTIME_SENSOR))
    specs.append(("/formation/markers", MarkerArray, VIEWER))
    specs.append(("/tf", TFMessage, TF))
    specs.append(("/rosout", Log, ROSOUT))
    readers = Readers(dp, specs)
    ready(args)
    start, count, matched, polls = time.monotonic(), 0, {}, 0
    with open(args.samples, "w") as out:
        while time.monotonic() - start < args.seconds:
            got = readers.poll(50)
            now = time.monotonic()
            for topic, s in got:
                out.write(json.dumps(record(topic, s)) + "\n")
                count += 1
            if got and polls % 20 == 0:
                # remember who was matched while data flowed (writers go away at the end)
                readers.matched(matched)
            polls += 1
            if stopping(args, now):
                break
    json.dump({"samples": count, "matched_writers": matched, "agents": n,
               "edges": edges, "seconds": time.monotonic() - start},
              open(args.summary, "w"), indent=1)
    print(f"cyclone observe: {count} samples decoded", file=sys.stderr)


def steer(args, dp):
    target = ([float(x) for x in args.target.split(",")] + [0.0, 0.0])[:3]
    dof = len(read_formation(args.config)[1][0])
    command_qos = LOCKSTEP if args.lockstep else REALTIME_COMMAND
    sensor_qos = LOCKSTEP if args.lockstep else REALTIME_SENSOR
    topic = Topic(dp, "rt/formation/steering", SteeringCommand, qos=command_qos)
    writer = DataWriter(dp, topic, qos=command_qos)
    readers = Readers(dp, [("/formation/steering_point", Odometry, sensor_qos),
                           ("/clock", Clock, CLOCK)])
    ready(args)
    start, answered, clocks, newest, matched = time.monotonic(), 0, 0, -1, 0
    log = open(args.samples, "w")
    while time.monotonic() - start < args.seconds:
        got = readers.poll(20)
        now = time.monotonic()
        for name, s in got:
            if name == "/clock":
                clocks += 1
                continue
            k_ns = stamp_ns(s.header.stamp)
            if k_ns < newest:
                continue  # best effort: an older sample overtaken by a newer one
            newest = k_ns
            p, v = vec(s.pose.pose.position), vec(s.twist.twist.linear)
            f = [-args.kp * (p[a] - target[a]) - args.kd * v[a] for a in range(3)]
            f[dof:] = [0.0] * (3 - dof)
            cmd = SteeringCommand(
                header=Header(stamp=Time(sec=s.header.stamp.sec, nanosec=s.header.stamp.nanosec),
                              frame_id="world"),
                linear_acceleration=Vector3(*f),
                angular_acceleration=Vector3(0.0, 0.0, 0.0),
                orientation=Quaternion(0.0, 0.0, 0.0, 1.0),
                angular_velocity=Vector3(0.0, 0.0, 0.0),
            )
            writer.write(cmd)
            answered += 1
            if answered % 100 == 1:
                matched = max(matched, len(writer.get_matched_subscriptions()))
            log.write(json.dumps({"ns": k_ns, "p": p, "v": v, "f": f}) + "\n")
        if stopping(args, now):
            break
    log.close()
    json.dump({"answered": answered, "clock_samples": clocks,
               "matched_readers": matched,
               "seconds": time.monotonic() - start},
              open(args.summary, "w"), indent=1)
    print(f"cyclone steer: answered {answered} steering points", file=sys.stderr)


_stop_seen = []


def stopping(args, now):
    """True one second after the stop file appeared (late samples still drain meanwhile)."""
    if not _stop_seen and args.stop and os.path.exists(args.stop):
        _stop_seen.append(now)
    return bool(_stop_seen) and now - _stop_seen[0] > 1.0


def ready(args):
    """Tells run.sh that the entities exist (it starts the Rust nodes after this)."""
    if args.ready:
        with open(args.ready, "w") as f:
            f.write("ready\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=["observe", "steer"])
    ap.add_argument("--config", default="config/paper_case.yaml")
    ap.add_argument("--samples", required=True, help="JSON lines of the decoded/sent samples")
    ap.add_argument("--summary", required=True)
    ap.add_argument("--ready", help="file to create once the DDS entities exist")
    ap.add_argument("--seconds", type=float, default=60.0, help="give up after this long")
    ap.add_argument("--stop", help="stop one second after this file appears")
    ap.add_argument("--target", default="3,-2", help="steer: steering point target, m")
    ap.add_argument("--kp", type=float, default=4.0)
    ap.add_argument("--kd", type=float, default=4.0)
    ap.add_argument("--lockstep", action="store_true",
                    help="steer: lockstep QoS (reliable, transient local, keep last 16)")
    args = ap.parse_args()
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    dp = DomainParticipant(domain)
    (observe if args.mode == "observe" else steer)(args, dp)


if __name__ == "__main__":
    main()
