#!/usr/bin/env python3
"""Independent check of a plant_sim run directory (tests/mcap_check/run.sh runs it).

Opens <dir>/run.mcap (or, with `--split S`, the split recording run_0.mcap, run_1.mcap, ...
that summary.json lists, each file holding the log times of one S-second slot) with the PyPI
`mcap` reader and decodes every message with `mcap-ros2-support` (its own ros2msg parser and
CDR decoder, from the schema text in each file), then checks against <dir>/trajectory.csv and
<dir>/summary.json (counts and values over the files together):

* header profile `ros2`; every schema `ros2msg` named pkg/msg/Name, every channel `cdr` with
  `offered_qos_profiles`; a summary section with statistics and chunk indexes; zstd chunks;
* message counts per topic: steps + 1 for /clock, every relative_position, the steering point,
  every odom, every cmd_accel and /formation/steering; markers every `--markers-every` steps; /tf every `--tf-every`;
  the statistics' count equals the messages read;
* log times non-decreasing in file order and on the k*dt grid; published messages' header
  stamps equal their log time;
* /agent_<i>/odom position and linear velocity and /agent_<i>/cmd_accel linear acceleration
  equal the CSV's p, v, u to 1e-12;
* the SVG figures parse as XML with one `agent` path per agent (trajectories), one `edge` path
  per sensing edge (formation_errors) and one `agent` path per agent and axis (positions).

Last line: `mcap_check: N passed, M failed`; exit status 1 on any failure.
"""
import argparse
import csv
import json
import re
import sys
import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

TOL = 1e-12
results = []


def check(name, ok, detail=""):
    results.append((name, bool(ok), detail))
    print(f"{'ok  ' if ok else 'FAIL'} {name}{': ' + detail if detail and not ok else ''}")


def stamp_ns(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", required=True)
    ap.add_argument("--markers-every", type=int, default=10)
    ap.add_argument("--tf-every", type=int, default=5,
                    help="steps between /tf messages (plant_sim's tf_rate 20 Hz at dt 0.01 s)")
    ap.add_argument("--split", type=float, default=0.0,
                    help="plant_sim's record_split, s (0: one file run.mcap)")
    a = ap.parse_args()
    d = Path(a.dir)
    summary = json.loads((d / "summary.json").read_text())
    n = summary["agents"]
    dof = summary["dof"]
    steps = summary["steps"]
    dt_ns = round(summary["dt"] * 1e9)
    if a.split > 0:
        split_ns = round(a.split * 1e9)
        slots = steps * dt_ns // split_ns + 1
        bags = [f"run_{k}.mcap" for k in range(slots)]
    else:
        split_ns = None
        bags = ["run.mcap"]
    check("summary lists the files", all(f in summary.get("files", []) for f in
          ["trajectory.csv", *bags, "trajectories.svg", "formation_errors.svg",
           "positions.svg", "summary.json"]), str(summary.get("files")))
    check("summary's recording files", summary["recording"]["files"] == bags,
          f'{summary["recording"]["files"]} != {bags}')
    sizes = sum((d / b).stat().st_size for b in bags if (d / b).exists())
    check("summary's recording size is the files'", summary["recording"]["bytes"] == sizes,
          f'{summary["recording"]["bytes"]} != {sizes}')

    # ---- CSV: (t_ns, agent) -> row
    rows = {}
    with open(d / "trajectory.csv") as f:
        r = csv.DictReader(f)
        for row in r:
            k = round(float(row["t"]) * 1e9 / dt_ns)
            rows[(k, int(row["agent"]))] = {key: float(v) for key, v in row.items()}
    axes = "xyz"[:dof]

    # ---- MCAP: each file complete (header, schemas, channels, summary), the counts and values
    # over all of them
    counts = Counter()
    last_log = -1
    monotone = True
    on_grid = True
    stamp_ok = True
    in_slot = True
    mism = []
    compared = 0
    types = None
    for slot, bag in enumerate(bags):
        with open(d / bag, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            check(f"{bag}: profile ros2", header.profile == "ros2", header.profile)
            summ = reader.get_summary()
            check(f"{bag}: summary section with statistics and chunk indexes",
                  summ is not None and summ.statistics is not None and len(summ.chunk_indexes) > 0)
            comp = sorted({c.compression for c in summ.chunk_indexes})
            check(f"{bag}: chunks zstd-compressed (decoded by the zstandard package)",
                  comp == ["zstd"], str(comp))
            for s in summ.schemas.values():
                check(f"{bag}: schema {s.name}", s.encoding == "ros2msg"
                      and re.fullmatch(r"[a-z][a-z0-9_]*/msg/[A-Za-z0-9]+", s.name) is not None
                      and len(s.data) > 0, f"{s.name} {s.encoding}")
            bad = [c.topic for c in summ.channels.values()
                   if c.message_encoding != "cdr" or "offered_qos_profiles" not in c.metadata]
            check(f"{bag}: channels: cdr with offered_qos_profiles", not bad, str(bad))
            these = {c.topic: summ.schemas[c.schema_id].name for c in summ.channels.values()}
            if types is None:
                types = these
            check(f"{bag}: the same channels as the first file", these == types)

            in_file = 0
            for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=False):
                in_file += 1
                t = channel.topic
                counts[t] += 1
                if message.log_time < last_log:
                    monotone = False
                last_log = message.log_time
                if split_ns is not None and message.log_time // split_ns != slot:
                    in_slot = False
                if message.log_time % dt_ns != 0:
                    on_grid = False
                k = message.log_time // dt_ns
                published = not t.endswith("/cmd_accel") and t != "/formation/steering"
                if published:
                    st = msg.clock if t == "/clock" else (
                        msg.markers[0].header if t == "/formation/markers" else
                        msg.transforms[0].header if t == "/tf" else msg.header)
                    ns = st.sec * 1_000_000_000 + st.nanosec if t == "/clock" else stamp_ns(st)
                    if ns != message.log_time or message.publish_time != message.log_time:
                        stamp_ok = False
                m = re.fullmatch(r"/agent_(\d+)/(odom|cmd_accel)", t)
                if m:
                    i = int(m.group(1))
                    row = rows.get((k, i))
                    if row is None:
                        mism.append(f"{t} at step {k}: no CSV row")
                        continue
                    if m.group(2) == "odom":
                        p = msg.pose.pose.position
                        v = msg.twist.twist.linear
                        pairs = [(getattr(p, ax), row["p" + ax]) for ax in axes] + \
                                [(getattr(v, ax), row["v" + ax]) for ax in axes]
                    else:
                        if stamp_ns(msg.header) != k * dt_ns:
                            mism.append(f"{t} stamped {stamp_ns(msg.header)} logged at step {k}")
                        u = msg.accel.linear
                        pairs = [(getattr(u, ax), row["u" + ax]) for ax in axes]
                    for got, want in pairs:
                        compared += 1
                        if not abs(got - want) <= TOL:
                            mism.append(f"{t} at step {k}: {got!r} != {want!r}")
            check(f"{bag}: statistics message count", summ.statistics.message_count == in_file,
                  f"{summ.statistics.message_count} != {in_file}")
    check("log times non-decreasing", monotone)
    check("log times on the k*dt grid", on_grid)
    if split_ns is not None:
        check(f"each file holds the log times of its {a.split} s slot", in_slot)
    check("published stamps equal log and publish times", stamp_ok)
    check(f"odom and cmd_accel equal trajectory.csv to {TOL} ({compared} values)",
          not mism and compared == 2 * (steps + 1) * n * dof + (steps + 1) * n * dof,
          "; ".join(mism[:5]) + f" (compared {compared})")

    rel = sorted(t for t in types if "/relative_position/" in t)
    expected = {"/clock": steps + 1, "/formation/steering_point": steps + 1,
                "/formation/steering": steps + 1,
                "/formation/markers": len(range(0, steps + 1, a.markers_every)),
                "/tf": len(range(0, steps + 1, a.tf_every))}
    for i in range(1, n + 1):
        expected[f"/agent_{i}/odom"] = steps + 1
        expected[f"/agent_{i}/cmd_accel"] = steps + 1
    for t in rel:
        expected[t] = steps + 1
    check("a relative_position channel per sensing edge", len(rel) > 0, str(rel))
    wrong = {t: (counts.get(t, 0), c) for t, c in expected.items() if counts.get(t, 0) != c}
    extra = set(counts) - set(expected)
    check(f"message counts ({steps + 1} steps x {len(expected)} topics)", not wrong and not extra,
          f"(got, want): {wrong}, unexpected {extra}")
    want_types = {"/clock": "rosgraph_msgs/msg/Clock", "/formation/steering_point": "nav_msgs/msg/Odometry",
                  "/formation/steering": "formation_msgs/msg/SteeringCommand",
                  "/formation/markers": "visualization_msgs/msg/MarkerArray",
                  "/tf": "tf2_msgs/msg/TFMessage"}
    for i in range(1, n + 1):
        want_types[f"/agent_{i}/odom"] = "nav_msgs/msg/Odometry"
        want_types[f"/agent_{i}/cmd_accel"] = "geometry_msgs/msg/AccelStamped"
    for t in rel:
        want_types[t] = "geometry_msgs/msg/Vector3Stamped"
    check("channel types", types == want_types, str(set(types.items()) ^ set(want_types.items())))

    # ---- SVG figures
    def paths(name, cls):
        root = ET.parse(d / name).getroot()
        return [p for p in root.iter("{http://www.w3.org/2000/svg}path") if p.get("class") == cls
                and p.get("d", "").startswith("M")]
    check("trajectories.svg: one path per agent", len(paths("trajectories.svg", "agent")) == n)
    check("trajectories.svg: the steering point's path",
          len(paths("trajectories.svg", "steering")) == 1)
    check("formation_errors.svg: one path per sensing edge",
          len(paths("formation_errors.svg", "edge")) == len(rel))
    check("positions.svg: one path per agent and axis",
          len(paths("positions.svg", "agent")) == n * dof)

    failed = [r for r in results if not r[1]]
    for name, _, detail in failed:
        print(f"mcap_check: FAILED {name}: {detail}", file=sys.stderr)
    print(f"mcap_check: {len(results) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
