"""A test plant that is not ours: N simulated robot bases on Eclipse Cyclone DDS.

Written against the `cyclonedds` Python binding (the libddsc of rmw_cyclonedds_cpp), sharing
no code with RustDDS or ros2-client: the ROS 2 types are declared by their DDS names
(tests/cyclone_interop/ros_dds.py) on `rt/` topics, as a stock ROS 2 robot driver would
appear on the wire.

Each robot i (numbered from 1):
  * subscribes `<ns>/agent_<i>/cmd_vel` (geometry_msgs/msg/Twist, body frame; with
    `--cmd-stamped` geometry_msgs/msg/TwistStamped), reliable, volatile, keep last 10 (what
    a diff_drive_controller asks for; it matches reliable and best-effort... writers offering
    reliable);
  * tracks the commanded velocity with a first-order lag, v' = (v_cmd - v) / lag
    (`--lag`, 0.1 s), on every commanded component;
  * moves with `--kinematics`
      holonomic  body velocity (linear.x, linear.y) and yaw rate angular.z, the body velocity
                 rotated by the yaw into the world frame;
      unicycle   x' = v cos(yaw), y' = v sin(yaw), yaw' = w from (linear.x, angular.z);
                 linear.y is ignored, as a differential-drive base does;
  * stops (commands zero, the lag brings it to rest) when its last command is older than
    `--cmd-timeout` (0.5 s), or before the first one, as real bases do;
  * publishes `<ns>/agent_<i>/pose` (geometry_msgs/msg/PoseStamped, frame_id `world`) at
    `--rate` (100 Hz), best effort, volatile, keep last 5 (the sensor-data profile), stamped
    with the wall-clock time of the state it carries; with `--odometry` also
    `<ns>/agent_<i>/odom` (nav_msgs/msg/Odometry, frame_id `world`, child_frame_id
    `agent_<i>`, the twist in the body frame as ROS has it: the lagged (vx, vy, w)).

Timing: a fixed-rate loop on the monotonic clock. Tick k integrates the state to t0 + k T
(T = 1 / rate, exact for the lag with the command held over each period) and publishes it
stamped wall0 + k T, wall0 the wall-clock time at t0; a tick that wakes more than one period
late integrates every period it missed (so simulated time is the monotonic time elapsed) and
is counted as an overrun in the summary. Commands that arrived before a tick act from it on.

Start: the positions of the formation YAML's scenario (`--scenario`, default sim1:
`initial_positions`, or the shape around `steering_point` when the scenario has none), plus
`--offset X,Y`; yaws from `--yaws` (radians; one value for all, or one per robot; default 0).

Outputs: `--csv` one row per tick (wall time, monotonic time, x_i, y_i, yaw_i of every robot,
and vx_i, vy_i in the world frame); `--summary` a JSON of the timing and command statistics.
With `--observe-steering` it also reads `<ns>/formation/steering` (the pilot's broadcast) and
adds the yaw of the newest q^F and whether one has arrived to each row (`formation_yaw`,
`steering_seen`), so that a verdict can compare the robots with the shape R(q^F) d_i the
agents were asked to hold; the robots themselves never use it.
Stops after `--duration` s, one second after the file `--stop` appears, or on SIGTERM/SIGINT.
"""

import argparse
import json
import math
import os
import signal
import sys
import time

import yaml

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "cyclone_interop"))

from cyclonedds.core import ReadCondition, SampleState, ViewState, InstanceState  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from ros_dds import (  # noqa: E402
    REALTIME_COMMAND, ROBOT_COMMAND, ROBOT_INPUT, Header, Odometry, Point, Pose,
    PoseStamped, PoseWithCovariance, Quaternion, SteeringCommand, Time, Twist, TwistStamped,
    TwistWithCovariance, Vector3,
)

WORLD = "world"


def fail(msg):
    print(f"robot_sim: {msg}", file=sys.stderr)
    sys.exit(2)


def start_positions(config, scenario):
    """Initial (x, y) of every robot from the formation YAML (the layout of config.rs:
    `scenarios.<name>.initial_positions`, else `shape` around `steering_point`)."""
    try:
        with open(config) as f:
            doc = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as e:
        fail(f"{config}: {e}")
    if not isinstance(doc, dict):
        fail(f"{config}: not a formation file (a mapping)")
    if doc.get("dof") != 2:
        fail(f"{config}: dof is {doc.get('dof')!r}; the robots move in the plane (dof 2)")
    scenarios = doc.get("scenarios") or {}
    if scenario not in scenarios:
        fail(f"{config}: no scenario `{scenario}` (has: {', '.join(sorted(scenarios))})")
    sc = scenarios[scenario] or {}
    shape = doc.get("shape")
    if not isinstance(shape, list) or not shape:
        fail(f"{config}: `shape` must be a list of rows")
    rows = sc.get("initial_positions")
    what = f"{config}: scenarios.{scenario}.initial_positions"
    if rows is None:
        centre = sc.get("steering_point") or [0.0, 0.0]
        rows = [[r[0] + centre[0], r[1] + centre[1]] for r in shape]
        what = f"{config}: shape around scenarios.{scenario}.steering_point"
    if len(rows) != len(shape):
        fail(f"{what}: {len(rows)} rows for {len(shape)} agents")
    out = []
    for k, r in enumerate(rows):
        if not (isinstance(r, list) and len(r) == 2
                and all(isinstance(x, (int, float)) and math.isfinite(x) for x in r)):
            fail(f"{what}, row {k + 1}: expected two finite numbers, got {r!r}")
        out.append((float(r[0]), float(r[1])))
    return out


def numbers(text, what, count=None):
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        fail(f"{what}: `{text}` is not a comma-separated list of numbers")
    if not all(math.isfinite(v) for v in vals) or (count is not None and len(vals) != count):
        fail(f"{what}: expected {count or 'some'} finite numbers, got `{text}`")
    return vals


def topic_name(namespace, i, leaf):
    """DDS topic of `<ns>/agent_<i>/<leaf>` (ROS name `/x` is DDS `rt/x`)."""
    ns = namespace.strip("/")
    return f"rt/{ns + '/' if ns else ''}agent_{i}/{leaf}"


def lag_step(v, c, h, lag):
    """Exact first-order lag over h with the command c held: (v(h), integral of v over h)."""
    e = math.exp(-h / lag)
    return c + (v - c) * e, c * h + (v - c) * lag * (1.0 - e)


def quat_z(yaw):
    return Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


class Robot:
    """One base: pose (x, y, yaw), lagged body velocity (vx, vy, w), last command."""

    def __init__(self, x, y, yaw, kinematics, lag):
        self.x, self.y, self.yaw = x, y, yaw
        self.vx = self.vy = self.w = 0.0  # body frame
        self.kinematics, self.lag = kinematics, lag
        self.cmd = (0.0, 0.0, 0.0)
        self.cmd_at = None  # monotonic arrival time of the last command
        self.stopped = True

    def command(self, twist, now):
        self.cmd = (twist.linear.x, twist.linear.y if self.kinematics == "holonomic" else 0.0,
                    twist.angular.z)
        self.cmd_at = now

    def step(self, h, now, timeout):
        """Advances by h (s) with the command (or zero if it is older than `timeout`) held.
        Returns True when the robot has just stopped for a command timeout."""
        live = self.cmd_at is not None and now - self.cmd_at <= timeout
        just_stopped = not live and not self.stopped and self.cmd_at is not None
        self.stopped = not live
        cx, cy, cw = self.cmd if live else (0.0, 0.0, 0.0)
        self.vx, sx = lag_step(self.vx, cx, h, self.lag)
        self.vy, sy = lag_step(self.vy, cy, h, self.lag)
        self.w, sw = lag_step(self.w, cw, h, self.lag)
        mid = self.yaw + 0.5 * sw  # the yaw at mid-period rotates the body displacement
        c, s = math.cos(mid), math.sin(mid)
        self.x += c * sx - s * sy
        self.y += s * sx + c * sy
        self.yaw = math.atan2(math.sin(self.yaw + sw), math.cos(self.yaw + sw))
        return just_stopped

    def world_velocity(self):
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return c * self.vx - s * self.vy, s * self.vx + c * self.vy


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="config/paper_case.yaml", help="formation YAML")
    ap.add_argument("--scenario", default="sim1", help="scenario whose start to take")
    ap.add_argument("--offset", default="0,0", help="X,Y added to every start position, m")
    ap.add_argument("--yaws", default="0", help="start yaw(s), rad: one, or one per robot")
    ap.add_argument("--kinematics", choices=["holonomic", "unicycle"], default="holonomic")
    ap.add_argument("--namespace", default="/", help="ROS namespace of the formation")
    ap.add_argument("--duration", type=float, default=0.0, help="s; 0: until stopped")
    ap.add_argument("--rate", type=float, default=100.0, help="pose rate and step rate, Hz")
    ap.add_argument("--lag", type=float, default=0.1, help="velocity lag time constant, s")
    ap.add_argument("--cmd-timeout", type=float, default=0.5,
                    help="stop when the last command is older than this, s")
    ap.add_argument("--cmd-stamped", action="store_true",
                    help="commands are geometry_msgs/msg/TwistStamped")
    ap.add_argument("--odometry", action="store_true",
                    help="also publish agent_<i>/odom (nav_msgs/msg/Odometry, body-frame twist)")
    ap.add_argument("--observe-steering", action="store_true",
                    help="record the yaw of the pilot's q^F in the CSV (never used by the robots)")
    ap.add_argument("--csv", help="trajectory, one row per tick")
    ap.add_argument("--summary", help="JSON of timing and command statistics")
    ap.add_argument("--ready", help="file to create once the DDS entities exist")
    ap.add_argument("--stop", help="stop one second after this file appears")
    args = ap.parse_args()
    for name in ("rate", "lag", "cmd_timeout"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            fail(f"--{name.replace('_', '-')} must be > 0, got {v}")
    if not (math.isfinite(args.duration) and args.duration >= 0):
        fail(f"--duration must be >= 0, got {args.duration}")
    if not all(part.isidentifier() for part in args.namespace.strip("/").split("/") if part) \
            or not args.namespace.startswith("/"):
        fail(f"--namespace `{args.namespace}`: an absolute ROS namespace (/ or /name/...)")

    starts = start_positions(args.config, args.scenario)
    n = len(starts)
    ox, oy = numbers(args.offset, "--offset", 2)
    yaws = numbers(args.yaws, "--yaws")
    if len(yaws) == 1:
        yaws *= n
    if len(yaws) != n:
        fail(f"--yaws: {len(yaws)} values for {n} robots")
    robots = [Robot(x + ox, y + oy, yaw, args.kinematics, args.lag)
              for (x, y), yaw in zip(starts, yaws)]

    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    cmd_type = TwistStamped if args.cmd_stamped else Twist
    writers, odom_writers, readers = [], [], []
    for i in range(1, n + 1):
        pt = Topic(dp, topic_name(args.namespace, i, "pose"), PoseStamped, qos=ROBOT_INPUT)
        writers.append(DataWriter(dp, pt, qos=ROBOT_INPUT))
        if args.odometry:
            ot = Topic(dp, topic_name(args.namespace, i, "odom"), Odometry, qos=ROBOT_INPUT)
            odom_writers.append(DataWriter(dp, ot, qos=ROBOT_INPUT))
        ct = Topic(dp, topic_name(args.namespace, i, "cmd_vel"), cmd_type, qos=ROBOT_COMMAND)
        r = DataReader(dp, ct, qos=ROBOT_COMMAND)
        readers.append((r, ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)))

    steering = None
    formation_yaw, steering_seen = float("nan"), 0
    if args.observe_steering:
        ns = args.namespace.strip("/")
        st = Topic(dp, f"rt/{ns + '/' if ns else ''}formation/steering", SteeringCommand,
                   qos=REALTIME_COMMAND)
        steering = DataReader(dp, st, qos=REALTIME_COMMAND)

    stop_now = []
    signal.signal(signal.SIGTERM, lambda *_: stop_now.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop_now.append(1))
    csv = open(args.csv, "w") if args.csv else None
    if csv:
        cols = ["wall_time", "mono_time"]
        for i in range(1, n + 1):
            cols += [f"x_{i}", f"y_{i}", f"yaw_{i}", f"vx_{i}", f"vy_{i}"]
        if steering is not None:
            cols += ["formation_yaw", "steering_seen"]
        csv.write(",".join(cols) + "\n")
    if args.ready:
        with open(args.ready, "w") as f:
            f.write("ready\n")
    print(f"robot_sim: {n} {args.kinematics} robots in namespace {args.namespace}, "
          f"{args.rate:g} Hz, lag {args.lag:g} s, start {args.scenario} + ({ox:g}, {oy:g})",
          file=sys.stderr)

    period = 1.0 / args.rate
    t0 = time.monotonic()
    wall0 = time.time_ns()
    done = 0  # periods integrated
    ticks = overruns = 0
    max_late = 0.0
    cmds = [0] * n
    dropped = [0] * n
    timeouts = [0] * n
    stop_seen = None
    while not stop_now:
        target = t0 + (done + 1) * period
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        now = time.monotonic()
        due = int((now - t0) / period)
        if due <= done:
            continue  # woke early (sleep granularity)
        max_late = max(max_late, now - target)
        if due - done > 1:
            overruns += 1
        ticks += 1
        for k, (r, cond) in enumerate(readers):
            for s in r.take(N=64, condition=cond):
                info = getattr(s, "sample_info", None)
                if info is not None and not info.valid_data:
                    continue
                tw = s.twist if args.cmd_stamped else s
                vals = [tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y,
                        tw.angular.z]
                if not all(math.isfinite(v) for v in vals):
                    dropped[k] += 1
                    continue
                cmds[k] += 1
                robots[k].command(tw, now)
        if steering is not None:
            for m in steering.take(N=64):
                info = getattr(m, "sample_info", None)
                if info is not None and not info.valid_data:
                    continue
                q = m.orientation
                formation_yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y),
                                           1.0 - 2.0 * (q.y * q.y + q.z * q.z))
                steering_seen = 1
        for _ in range(due - done):
            for k, rb in enumerate(robots):
                if rb.step(period, now, args.cmd_timeout):
                    timeouts[k] += 1
        done = due
        stamp_ns = wall0 + round(done * period * 1e9)
        stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        for k, (w, rb) in enumerate(zip(writers, robots)):
            pose = Pose(position=Point(rb.x, rb.y, 0.0), orientation=quat_z(rb.yaw))
            w.write(PoseStamped(header=Header(stamp=stamp, frame_id=WORLD), pose=pose))
            if odom_writers:
                twist = Twist(linear=Vector3(rb.vx, rb.vy, 0.0), angular=Vector3(0.0, 0.0, rb.w))
                odom_writers[k].write(Odometry(
                    header=Header(stamp=stamp, frame_id=WORLD), child_frame_id=f"agent_{k + 1}",
                    pose=PoseWithCovariance(pose=pose, covariance=[0.0] * 36),
                    twist=TwistWithCovariance(twist=twist, covariance=[0.0] * 36)))
        if csv:
            row = [f"{stamp_ns / 1e9:.6f}", f"{done * period:.6f}"]
            for rb in robots:
                vx, vy = rb.world_velocity()
                row += [f"{rb.x:.6f}", f"{rb.y:.6f}", f"{rb.yaw:.6f}", f"{vx:.6f}", f"{vy:.6f}"]
            if steering is not None:
                row += [f"{formation_yaw:.6f}", str(steering_seen)]
            csv.write(",".join(row) + "\n")
        if args.duration and done * period >= args.duration:
            break
        if args.stop and stop_seen is None and os.path.exists(args.stop):
            stop_seen = now
        if stop_seen is not None and now - stop_seen > 1.0:
            break
    if csv:
        csv.close()
    summary = {
        "robots": n, "kinematics": args.kinematics, "rate_hz": args.rate, "lag_s": args.lag,
        "seconds": done * period, "ticks": ticks, "periods": done, "overruns": overruns,
        "max_wake_late_s": max_late, "commands": cmds, "dropped_commands": dropped,
        "command_timeouts": timeouts, "wall_start_ns": wall0,
    }
    if args.summary:
        with open(args.summary, "w") as f:
            json.dump(summary, f, indent=1)
    print(f"robot_sim: {done * period:.2f} s, {ticks} ticks, {overruns} overruns, "
          f"max late {max_late * 1e3:.1f} ms, commands {cmds}, timeouts {timeouts}",
          file=sys.stderr)


if __name__ == "__main__":
    main()
