"""Check 0 of tests/foreign_robot/run.sh: robot_sim.py on its own, driven over Cyclone DDS by
this script (a second Cyclone participant, no Rust code involved).

For `--seconds` it reads every `agent_<i>/pose` and sends `agent_<i>/cmd_vel` at 50 Hz from a
proportional law towards the goal p_i(0) + (dx, dy) (`--move`):
  holonomic  body command = R(-yaw) k (goal - p), |v| <= 1 m/s, angular.z = 0;
  unicycle   turn towards the goal, drive when facing it (v = k d cos(heading error)).
Then it goes silent for 1.5 s (longer than the robots' 0.5 s command timeout) and watches.

It writes a JSON of what it measured (`--out`): pose rate and stamp spacing per robot,
clock offset of the stamps from this process's wall clock at arrival, frames, quaternion
norms, the distance of every robot to its goal when the commands stop, and how far each one
moved during the silence after the command timeout plus five lag constants (a robot that does
not stop keeps drifting at the commanded speed). The verdicts are in verdict.py.
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "cyclone_interop"))

from cyclonedds.core import ReadCondition, SampleState, ViewState, InstanceState  # noqa: E402
from cyclonedds.core import WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from ros_dds import ROBOT_COMMAND, ROBOT_INPUT, PoseStamped, Twist, Vector3  # noqa: E402


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--kinematics", choices=["holonomic", "unicycle"], default="holonomic")
    ap.add_argument("--move", default="1.0,-0.5", help="dx,dy of every goal from its start, m")
    ap.add_argument("--seconds", type=float, default=6.0, help="driving time, s")
    ap.add_argument("--gain", type=float, default=1.5)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    dx, dy = (float(v) for v in args.move.split(","))
    n = args.robots
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    ws = WaitSet(dp)
    readers, writers = [], []
    for i in range(1, n + 1):
        r = DataReader(dp, Topic(dp, f"rt/agent_{i}/pose", PoseStamped, qos=ROBOT_INPUT),
                       qos=ROBOT_INPUT)
        c = ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)
        ws.attach(c)
        readers.append((r, c))
        writers.append(DataWriter(dp, Topic(dp, f"rt/agent_{i}/cmd_vel", Twist,
                                            qos=ROBOT_COMMAND), qos=ROBOT_COMMAND))
    last = [None] * n  # (x, y, yaw)
    goal = [None] * n
    stamps = [[] for _ in range(n)]
    offsets = []
    frames, qnorm_err = set(), [0.0]

    def poll(ms):
        ws.wait(duration(milliseconds=ms))
        for k, (r, c) in enumerate(readers):
            for s in r.take(N=64, condition=c):
                info = getattr(s, "sample_info", None)
                if info is not None and not info.valid_data:
                    continue
                ns = s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec
                stamps[k].append(ns)
                offsets.append(time.time_ns() - ns)
                frames.add(s.header.frame_id)
                q = s.pose.orientation
                qnorm_err[0] = max(qnorm_err[0],
                                   abs(math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2) - 1.0))
                last[k] = (s.pose.position.x, s.pose.position.y, yaw_of(q))
                if goal[k] is None:
                    goal[k] = (last[k][0] + dx, last[k][1] + dy)

    # wait for every robot's first pose (discovery)
    t_start = time.monotonic()
    while any(g is None for g in goal):
        poll(50)
        if time.monotonic() - t_start > 10:
            json.dump({"error": "no pose from some robots within 10 s",
                       "seen": [g is not None for g in goal]}, open(args.out, "w"))
            sys.exit(1)
    for k in range(n):
        stamps[k].clear()
    offsets.clear()
    t_drive = time.monotonic()
    next_cmd = t_drive
    while time.monotonic() - t_drive < args.seconds:
        poll(5)
        now = time.monotonic()
        if now < next_cmd:
            continue
        next_cmd += 0.02
        for k in range(n):
            x, y, yaw = last[k]
            ex, ey = goal[k][0] - x, goal[k][1] - y
            if args.kinematics == "holonomic":
                vx, vy = args.gain * ex, args.gain * ey
                sp = math.hypot(vx, vy)
                if sp > 1.0:
                    vx, vy = vx / sp, vy / sp
                c, s = math.cos(yaw), math.sin(yaw)
                lin = Vector3(c * vx + s * vy, -s * vx + c * vy, 0.0)
                ang = Vector3(0.0, 0.0, 0.0)
            else:
                d = math.hypot(ex, ey)
                herr = math.atan2(ey, ex) - yaw
                herr = math.atan2(math.sin(herr), math.cos(herr))
                v = min(1.0, args.gain * d) * max(0.0, math.cos(herr)) if d > 0.005 else 0.0
                w = max(-2.0, min(2.0, 3.0 * herr)) if d > 0.005 else 0.0
                lin, ang = Vector3(v, 0.0, 0.0), Vector3(0.0, 0.0, w)
            writers[k].write(Twist(linear=lin, angular=ang))
    t_stop = time.monotonic()
    # a last, deliberately wrong command the robots keep for 0.5 s, then must drop: 0.5 m/s
    for k in range(n):
        writers[k].write(Twist(linear=Vector3(0.5, 0.0, 0.0), angular=Vector3(0.0, 0.0, 0.0)))
    poll(5)
    at_stop = list(last)
    errors = [math.hypot(goal[k][0] - at_stop[k][0], goal[k][1] - at_stop[k][1])
              for k in range(n)]
    # silence: the timeout (0.5 s) plus 5 lag constants (0.5 s): the robots must be at rest
    settle = None
    while time.monotonic() - t_stop < 1.5:
        poll(10)
        if settle is None and time.monotonic() - t_stop >= 1.0:
            settle = list(last)
    drift = [math.hypot(last[k][0] - settle[k][0], last[k][1] - settle[k][1]) for k in range(n)]
    spacing = []
    rates = []
    for k in range(n):
        st = stamps[k]
        d = [(b - a) / 1e9 for a, b in zip(st, st[1:])]
        spacing.append({"min": min(d), "max": max(d), "mean": sum(d) / len(d),
                        "count": len(d),
                        "nonincreasing": sum(1 for x in d if x <= 0),
                        "not_one_period": sum(1 for x in d if abs(x - 0.01) > 1e-6),
                        "off_grid": sum(1 for x in d if abs(x / 0.01 - round(x / 0.01)) > 1e-4)})
        # the loop's rate: one over its median stamp spacing (a stall of this shared machine
        # makes one late tick, a longer spacing, counted in not_one_period; over the whole span
        # a 100 ms stall in 6 s would read 98.3 Hz)
        rates.append(1.0 / sorted(d)[len(d) // 2])
    out = {
        "kinematics": args.kinematics, "robots": n, "drive_s": t_stop - t_drive,
        "rates_hz": rates, "stamp_spacing_s": spacing,
        "stamp_age_s": {"min": min(offsets) / 1e9, "max": max(offsets) / 1e9,
                        "median": sorted(offsets)[len(offsets) // 2] / 1e9,
                        "p99": sorted(offsets)[(99 * len(offsets)) // 100] / 1e9},
        "frames": sorted(frames), "max_quaternion_norm_error": qnorm_err[0],
        "goal_errors_m": errors, "drift_after_timeout_m": drift,
    }
    json.dump(out, open(args.out, "w"), indent=1)
    print(f"drive_check: {json.dumps(out)}", file=sys.stderr)


if __name__ == "__main__":
    main()
