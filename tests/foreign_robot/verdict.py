"""Verdicts of tests/foreign_robot/run.sh, from what robot_sim.py and drive_check.py measured.

  drive DIR                     check 0: robot_sim.py alone, driven over Cyclone (DIR/drive.json)
  formation DIR --kind K ...    a closed-loop run: DIR/robots.csv (robot_sim's trajectory, with
                                the pilot's q^F observed) and DIR/robots.json (its timing)

Formation error, as the project defines it (formation_core::sim::formation_errors): at each
row, max over the sensing graph's edges (i, j) of |(p_i - p_j) - R(q^F)(d_i - d_j)|, with
q^F the newest steering broadcast the robots' process had seen (identity before the first).
p_i is the robot's pose, or with `--lookahead l` (unicycles) its look-ahead point
p_i + l (cos yaw_i, sin yaw_i), the point agent_node --output unicycle places in the shape.
Time is robot_sim's monotonic time since its start, so discovery and start-up count against
the run.

Each verdict prints one line per check, writes DIR/verdict.json ({"passed", "failures",
"figures"}) and exits 1 when a check failed.
"""

import argparse
import csv
import json
import math
import sys

import yaml


class Verdict:
    def __init__(self, name):
        self.name, self.passed, self.failures, self.figures = name, 0, [], {}

    def check(self, ok, text):
        print(f"  [{'ok' if ok else 'FAIL'}] {text}")
        if ok:
            self.passed += 1
        else:
            self.failures.append(text)

    def finish(self, d):
        with open(f"{d}/verdict.json", "w") as f:
            json.dump({"name": self.name, "passed": self.passed, "failures": self.failures,
                       "figures": self.figures}, f, indent=1)
        print(f"foreign robot {self.name}: {'passed' if not self.failures else 'FAILED'}")
        sys.exit(1 if self.failures else 0)


def drive(args):
    v = Verdict(f"drive {args.dir.rsplit('/', 1)[-1]}")
    m = json.load(open(f"{args.dir}/drive.json"))
    if "error" in m:
        v.check(False, m["error"])
        v.finish(args.dir)
    v.figures = m
    v.check(all(99.0 <= r <= 101.0 for r in m["rates_hz"]),
            f"every robot publishes its pose at 100 Hz (one over the median stamp spacing: "
            f"{', '.join(f'{r:.2f}' for r in m['rates_hz'])} Hz)")
    sp = m["stamp_spacing_s"]
    gaps = sum(s["not_one_period"] for s in sp)
    total = sum(s["count"] for s in sp)
    v.check(all(s["nonincreasing"] == 0 and s["off_grid"] == 0 for s in sp)
            and gaps <= 0.01 * total,
            f"stamps on the 10 ms grid of the fixed-rate loop, increasing; {gaps} of {total} "
            f"spacings longer than one period (late ticks, at most 1 %)")
    age = m["stamp_age_s"]
    # a stall of this shared machine (60-150 ms) delays the samples of its moment: the bound is
    # on the 99th percentile, the max is reported
    v.check(0.0 <= age["min"] and age["median"] < 0.01 and age["p99"] < 0.05,
            f"stamps are the wall clock: received {age['min'] * 1e3:.2f} to "
            f"{age['max'] * 1e3:.2f} ms after their stamp (median {age['median'] * 1e3:.2f} ms, "
            f"99th percentile {age['p99'] * 1e3:.2f} ms)")
    v.check(m["frames"] == ["world"], f"frame_id world ({m['frames']})")
    v.check(m["max_quaternion_norm_error"] < 1e-12,
            f"unit quaternions (|q| - 1 up to {m['max_quaternion_norm_error']:.1e})")
    v.check(max(m["goal_errors_m"]) < 0.02,
            f"{m['kinematics']} robots driven by Twist reach goals 1.1 m away to "
            f"{max(m['goal_errors_m']) * 1e3:.1f} mm (the commands move them as the kinematics say)")
    v.check(max(m["drift_after_timeout_m"]) < 0.01,
            f"after the commands stop (last one 0.5 m/s), the robots stop: "
            f"{max(m['drift_after_timeout_m']) * 1e3:.2f} mm moved in the 0.5 s after timeout + "
            f"5 lags (a robot still driving moves 250 mm)")
    v.finish(args.dir)


def formation(path):
    with open(path) as f:
        doc = yaml.safe_load(f)
    w, shape = doc["weights"], [list(r) for r in doc["shape"]]
    edges = [(i, j) for i, row in enumerate(w) for j, a in enumerate(row) if a > 0]
    return w, shape, edges


def gamma_of(w):
    """gamma L = 0, gamma 1 = 1 (Theorem 1): L^T gamma = 0 with the last equation replaced by
    sum gamma = 1, by Gaussian elimination with partial pivoting."""
    n = len(w)
    lap = [[(sum(w[i]) if i == j else 0.0) - w[i][j] for j in range(n)] for i in range(n)]
    a = [[lap[j][i] for j in range(n)] + [0.0] for i in range(n)]
    a[-1] = [1.0] * n + [1.0]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(a[r][c]))
        a[c], a[p] = a[p], a[c]
        for r in range(n):
            if r != c and a[c][c] != 0:
                f = a[r][c] / a[c][c]
                a[r] = [x - f * y for x, y in zip(a[r], a[c])]
    return [a[i][n] / a[i][i] for i in range(n)]


def rows(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def points(data, n, lookahead):
    """Rewrites x_i, y_i as the controlled points (the look-ahead points of unicycles)."""
    for r in data:
        for i in range(1, n + 1):
            r[f"x_{i}"] += lookahead * math.cos(r[f"yaw_{i}"])
            r[f"y_{i}"] += lookahead * math.sin(r[f"yaw_{i}"])
    return data


def error_of(r, n, shape, edges):
    yaw = r.get("formation_yaw", 0.0)
    if not math.isfinite(yaw) or not r.get("steering_seen", 0.0):
        yaw = 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    worst = 0.0
    for i, j in edges:
        dx, dy = shape[i][0] - shape[j][0], shape[i][1] - shape[j][1]
        ex = r[f"x_{i + 1}"] - r[f"x_{j + 1}"] - (c * dx - s * dy)
        ey = r[f"y_{i + 1}"] - r[f"y_{j + 1}"] - (s * dx + c * dy)
        worst = max(worst, math.hypot(ex, ey))
    return worst


def closed_loop(args):
    v = Verdict(args.dir.rsplit("/", 1)[-1])
    w, shape, edges = formation(args.config)
    n = len(shape)
    gamma = gamma_of(w)
    raw = rows(f"{args.dir}/robots.csv")
    first_pose = dict(raw[0])
    data = points(raw, n, args.lookahead)
    summary = json.load(open(f"{args.dir}/robots.json"))
    if not data:
        v.check(False, "robot_sim wrote no trajectory")
        v.finish(args.dir)
    t = [r["mono_time"] for r in data]
    err = [error_of(r, n, shape, edges) for r in data]

    def at(time_s):
        k = min(range(len(t)), key=lambda i: abs(t[i] - time_s))
        return k

    def ps(r):
        return (sum(g * r[f"x_{i + 1}"] for i, g in enumerate(gamma)),
                sum(g * r[f"y_{i + 1}"] for i, g in enumerate(gamma)))

    v.figures.update(error_start_m=err[0], seconds=t[-1], gamma=gamma,
                     overruns=summary["overruns"], ticks=summary["ticks"],
                     max_wake_late_s=summary["max_wake_late_s"])
    # every run: the robots were commanded all along, in real time
    v.check(t[-1] >= args.duration - 0.02, f"robot_sim ran {t[-1]:.2f} s of {args.duration} s")
    v.check(all(c > 0 for c in summary["commands"]) and summary["dropped_commands"] == [0] * n,
            f"every robot was commanded over Cyclone ({summary['commands']} Twist, "
            f"{sum(summary['dropped_commands'])} dropped as non-finite)")
    v.check(summary["command_timeouts"] == [0] * n,
            f"no robot stopped for a command older than 0.5 s (timeouts {summary['command_timeouts']})")
    v.check(summary["overruns"] <= 0.01 * summary["ticks"],
            f"real time: {summary['overruns']} of {summary['ticks']} robot ticks overran one period "
            f"(max wake-up {summary['max_wake_late_s'] * 1e3:.1f} ms late)")
    seen = [r.get("steering_seen", 0.0) for r in data]
    v.check(any(seen), "the pilot's steering broadcast reached the robots' process")
    if args.kind == "sim1":
        k = at(args.at)
        v.figures.update(error_at_m=err[k], at_s=t[k])
        v.check(err[0] > 1.0, f"sim1 starts out of formation (error {err[0]:.3f} m)")
        v.check(err[k] < args.tol,
                f"formation error {err[k] * 1e3:.1f} mm at t = {t[k]:.2f} s (< {args.tol * 1e3:.0f} mm)")
    elif args.kind == "rotate":
        yaw_end = data[-1].get("formation_yaw", float("nan"))
        k0 = at(args.skip)
        peak = max(err[k0:])
        kp = k0 + err[k0:].index(peak)
        v.figures.update(peak_error_m=peak, peak_at_s=t[kp], error_end_m=err[-1],
                         formation_yaw_end=yaw_end)
        v.check(abs(yaw_end - math.pi / 2) < 1e-3,
                f"the pilot turned q^F by {math.degrees(yaw_end):.3f} deg (the script's 90)")
        v.check(peak < args.tol,
                f"shape held through the turn: peak formation error {peak * 1e3:.1f} mm at "
                f"t = {t[kp]:.2f} s (< {args.tol * 1e3:.0f} mm, after the first {args.skip} s)")
        v.check(err[-1] < args.final_tol,
                f"in the turned shape at the end: {err[-1] * 1e3:.1f} mm (< {args.final_tol * 1e3:.0f} mm)")
    elif args.kind == "offset":
        ox, oy = (float(x) for x in args.offset.split(","))
        p0, p1 = ps(data[0]), ps(data[-1])
        d0, d1 = math.hypot(*ps(first_pose)), math.hypot(*p1)
        k = at(args.at)
        dk = math.hypot(*ps(data[k]))
        v.figures.update(steering_point_start=p0, steering_point_end=p1,
                         distance_start_m=d0, distance_end_m=d1, distance_at_m=dk, at_s=t[k],
                         error_end_m=err[-1])
        v.check(abs(d0 - math.hypot(ox, oy)) < 0.01,
                f"the formation starts offset: the robots' centroid {d0:.3f} m from (0, 0) "
                f"(controlled points: p^s = ({p0[0]:.3f}, {p0[1]:.3f}) m)")
        v.check(dk < args.tol,
                f"the steering controller brought p^s to ({ps(data[k])[0] * 1e3:.1f}, "
                f"{ps(data[k])[1] * 1e3:.1f}) mm of (0, 0) at t = {t[k]:.2f} s "
                f"(|p^s| < {args.tol * 1e3:.0f} mm)")
        v.check(err[-1] < args.final_tol,
                f"in formation at the end: {err[-1] * 1e3:.1f} mm (< {args.final_tol * 1e3:.0f} mm)")
    v.finish(args.dir)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("drive")
    d.add_argument("dir")
    f = sub.add_parser("formation")
    f.add_argument("dir")
    f.add_argument("--config", required=True)
    f.add_argument("--kind", choices=["sim1", "rotate", "offset"], required=True)
    f.add_argument("--duration", type=float, required=True, help="robot_sim's --duration, s")
    f.add_argument("--at", type=float, default=20.0, help="sim1/offset: time of the check, s")
    f.add_argument("--tol", type=float, required=True, help="m")
    f.add_argument("--final-tol", type=float, default=0.05, help="m")
    f.add_argument("--skip", type=float, default=1.0, help="rotate: s before the peak is taken")
    f.add_argument("--offset", default="0,0", help="offset: robot_sim's --offset")
    f.add_argument("--lookahead", type=float, default=0.0,
                   help="m: the controlled point is this far ahead of the pose (unicycles)")
    args = ap.parse_args()
    (drive if args.cmd == "drive" else closed_loop)(args)


if __name__ == "__main__":
    main()
