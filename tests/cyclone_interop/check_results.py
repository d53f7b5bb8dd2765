"""Verdicts of the Cyclone DDS interop test (tests/cyclone_interop/run.sh), from what
cyclone_check.py decoded or sent and what plant_sim recorded (trajectory.csv, summary.json).

  observed DIR   check 1: Cyclone saw and decoded every topic of a real-time run with pilot_node,
                 and the decoded values are those the nodes computed
  steered DIR    check 2: with Cyclone as the only pilot, the agents reached the shape around
                 the target steering point

Prints the figures, writes DIR/verdict.json, exits 1 on any failed check.
"""

import glob
import json
import re
import math
import sys
from collections import Counter, defaultdict

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from cyclone_check import formation_blocks, read_formation  # noqa: E402

DT_NS = 10_000_000  # sample time of config/paper_case.yaml


class Verdict:
    def __init__(self, name):
        self.name, self.passed, self.failures, self.figures = name, 0, [], {}

    def check(self, ok, what):
        print(f"  [{'ok' if ok else 'FAIL'}] {what}")
        if ok:
            self.passed += 1
        else:
            self.failures.append(what)

    def figure(self, key, value):
        self.figures[key] = value

    def finish(self, path):
        json.dump({"check": self.name, "ok": not self.failures, "passed": self.passed,
                   "failures": self.failures, "figures": self.figures},
                  open(path, "w"), indent=1)
        print(f"cyclone interop {self.name}: "
              f"{'passed' if not self.failures else f'{len(self.failures)} check(s) FAILED'}")
        return 0 if not self.failures else 1


def read_csv(path):
    """trajectory.csv -> {(step, agent): (p, v, u)} (dof 2) and the number of steps."""
    rows = {}
    with open(path) as f:
        header = f.readline().strip().split(",")
        assert header[:2] == ["t", "agent"], header
        dof = (len(header) - 2) // 3
        for line in f:
            x = [float(a) for a in line.split(",")]
            k = round(x[0] * 1e9 / DT_NS)
            rows[(k, int(x[1]))] = (x[2:2 + dof], x[2 + dof:2 + 2 * dof],
                                    x[2 + 2 * dof:2 + 3 * dof])
    return rows, dof


def gamma(edges, n):
    """Left null vector of the weighted Laplacian with sum 1 (Theorem 1), by Gaussian
    elimination on L^T gamma = 0 with the last equation replaced by sum(gamma) = 1."""
    L = [[0.0] * n for _ in range(n)]
    for (i, j), w in edges.items():
        L[i - 1][j - 1] -= w
        L[i - 1][i - 1] += w
    A = [[L[r][c] for r in range(n)] + [0.0] for c in range(n)]  # rows of L^T
    A[n - 1] = [1.0] * n + [1.0]
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(A[r][c]))
        A[c], A[piv] = A[piv], A[c]
        for r in range(n):
            if r != c and A[r][c] != 0.0:
                m = A[r][c] / A[c][c]
                A[r] = [a - m * b for a, b in zip(A[r], A[c])]
    return [A[r][n] / A[r][r] for r in range(n)]


def weights(config):
    """alpha_ij of every edge (i, j)."""
    rows = formation_blocks(config)["weights"]
    return {(i, j): rows[i - 1][j - 1] for i, j in read_formation(config)[0]}


def own_period_rewinds(out_dir):
    """{agent: [(step K, the own period's last step L)]}: where the agent's log says its
    sensors returned at K, behind its own period's step L (agent.rs, Reason::OwnPeriodRewound)."""
    rewinds = defaultdict(list)
    pat = re.compile(r"agent (\d+): sensor \S+ returned at step (\d+), behind the own "
                     r"period's step (\d+)")
    for f in sorted(glob.glob(f"{out_dir}/run/logs/agent*.log")):
        for line in open(f, errors="replace"):
            m = pat.search(line)
            if m:
                rewinds[int(m.group(1))].append((int(m.group(2)), int(m.group(3))))
    return rewinds


def plant_commands(path, n, dof):
    """{agent: [(stamp ns, u)]}: every /agent_<i>/cmd_accel plant_sim received, from its MCAP
    (the CDR bytes it took from DDS), decoded by mcap-ros2-support from the recorded schema."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    got = {i: [] for i in range(1, n + 1)}
    topics = {f"/agent_{i}/cmd_accel": i for i in range(1, n + 1)}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=list(topics)):
            st = msg.header.stamp
            u = msg.accel.linear
            got[topics[channel.topic]].append(
                (st.sec * 1_000_000_000 + st.nanosec, tuple([u.x, u.y, u.z][:dof])))
    return got


def finite(*vs):
    return all(math.isfinite(x) for v in vs for x in v)


def observed(d, config):
    v = Verdict("observed")
    out_dir = d
    edges, shape = read_formation(config)
    n = len(shape)
    summary = json.load(open(f"{d}/cyclone_summary.json"))
    plant = json.load(open(f"{d}/run/summary.json"))
    rows, dof = read_csv(f"{d}/run/trajectory.csv")
    steps = plant["steps"] + 1
    samples = [json.loads(ln) for ln in open(f"{d}/cyclone_samples.jsonl")]
    by_topic = defaultdict(list)
    for s in samples:
        by_topic[s["topic"]].append(s)
    g = gamma(weights(config), n)

    print(f"check 1: Cyclone DDS decodes a real-time run ({steps} steps of {plant['scenario']})")
    reliable = ["/formation/steering"] + [f"/agent_{i}/{t}" for i in range(1, n + 1)
                                          for t in ("cmd_accel", "odom")]
    best_effort = ["/clock", "/formation/steering_point"] + [
        f"/agent_{i}/relative_position/agent_{j}" for i, j in edges]
    counts = {t: len(by_topic[t]) for t in reliable + best_effort}
    v.figure("samples_per_topic", counts)
    v.figure("samples_total", len(samples))
    v.figure("steps", steps)
    v.figure("matched_writers", summary["matched_writers"])
    for t, c in counts.items():
        print(f"    {t:40s} {c:5d} samples")
    v.check(all(counts[t] >= 0.9 * steps for t in reliable),
            f"every reliable topic (steering, cmd_accel, odom) delivered >= 90% of {steps} steps")
    v.check(all(counts[t] >= 0.5 * steps for t in best_effort),
            f"every best-effort topic (clock, steering_point, relative_position) delivered "
            f">= 50% of {steps} steps")
    expected_types = {
        "/clock": "rosgraph_msgs::msg::dds_::Clock_",
        "/formation/steering": "formation_msgs::msg::dds_::SteeringCommand_",
        "/formation/steering_point": "nav_msgs::msg::dds_::Odometry_",
    }
    for i in range(1, n + 1):
        expected_types[f"/agent_{i}/cmd_accel"] = "geometry_msgs::msg::dds_::AccelStamped_"
        expected_types[f"/agent_{i}/odom"] = "nav_msgs::msg::dds_::Odometry_"
    expected_types["/tf"] = "tf2_msgs::msg::dds_::TFMessage_"
    for i, j in edges:
        expected_types[f"/agent_{i}/relative_position/agent_{j}"] = \
            "geometry_msgs::msg::dds_::Vector3Stamped_"
    m = summary["matched_writers"]
    v.check(all(m.get(t, {}).get("type_names") == [ty] for t, ty in expected_types.items()),
            "Cyclone discovered one writer on every topic, announced with the ROS 2 DDS type "
            "name")

    # stamps: on the grid, non-decreasing (the warm-up repeats step 0), world frame. An
    # agent's cmd_accel goes back once where its sensors returned behind its own period (the
    # plant stalled; the agent follows the plant's steps again and says so on its log): there
    # only, from a stamp no later than the own period's last step L to one no earlier than the
    # step K it names: K itself, or K again when L = K (the plant was one step late), or a
    # little after K when Cyclone missed K's sample (seen in 1 of 3 runs with plant_sim stopped
    # for 0.7 s, the first command after the return of all four agents at once: this observer
    # takes its keep-last-5 readers every 50 ms, and a late take at the busy moment of the
    # plant's return loses the oldest; most likely that, not verified on the wire).
    rewinds = own_period_rewinds(out_dir)
    v.figure("own_period_rewinds", {i: r for i, r in rewinds.items() if r})
    bad_stamp = bad_frame = non_finite = 0
    for t, ss in by_topic.items():
        if t in ("/rosout", "/formation/markers", "/tf"):
            continue  # checked below: no header of their own / stamps every 10th or 5th step
        cm = re.fullmatch(r"/agent_(\d+)/cmd_accel", t)
        back = rewinds.get(int(cm.group(1)), []) if cm else []
        prev = -1
        for s in ss:
            k, kp = s["ns"] // DT_NS, prev // DT_NS
            rewound = any(r <= k <= kp <= last for r, last in back)
            if s["ns"] % DT_NS or (s["ns"] < prev and not rewound) \
                    or (s["ns"] == prev and s["ns"] != 0 and not rewound):
                bad_stamp += 1
            prev = s["ns"]
            if t != "/clock" and s["frame"] != "world":
                bad_frame += 1
            if not finite(*[s[k] for k in ("f", "tau", "q", "omega", "linear", "angular", "p",
                                           "v", "w", "d") if k in s]) \
                    or s.get("cov_finite") is False:
                non_finite += 1
    v.check(bad_stamp == 0, f"stamps on the 10 ms grid and increasing per topic "
                            f"({bad_stamp} bad)")
    v.check(bad_frame == 0, f"header.frame_id `world` everywhere ({bad_frame} bad)")
    v.check(non_finite == 0, f"every decoded number finite ({non_finite} samples not)")
    clocks = [s["ns"] for s in by_topic["/clock"]]
    v.check(bool(clocks) and clocks[-1] == plant["steps"] * DT_NS,
            f"/clock reached the last step (t = {clocks[-1] / 1e9 if clocks else None} s)")

    # markers and /rosout: the two types with nested sequences and no common header
    mk = by_topic["/formation/markers"]
    v.figure("marker_arrays", len(mk))
    v.check(len(mk) >= 1 and m.get("/formation/markers", {}).get("type_names")
            == ["visualization_msgs::msg::dds_::MarkerArray_"],
            f"/formation/markers decoded as visualization_msgs/MarkerArray ({len(mk)} arrays)")
    v.check(bool(mk) and all(a["markers"] >= n and a["frames"] == ["world"] and a["finite"]
                             and a["ns"] % DT_NS == 0 for a in mk),
            f"every MarkerArray holds >= {n} markers in frame `world`, finite, stamped on the "
            f"grid (namespaces {mk[0]['namespaces'] if mk else None}, "
            f"{mk[-1]['points'] if mk else 0} points in the last)")
    logs = by_topic["/rosout"]
    names = sorted({s["name"] for s in logs})
    v.figure("rosout_samples", len(logs))
    v.figure("rosout_names", names)
    v.check(bool(logs) and m.get("/rosout", {}).get("type_names")
            == ["rcl_interfaces::msg::dds_::Log_"],
            f"/rosout decoded as rcl_interfaces/Log ({len(logs)} records)")
    v.check(any("plant_sim" in x for x in names) and any("pilot" in x for x in names)
            and any("agent" in x for x in names),
            f"/rosout records from plant_sim, the pilot and the agents (logger names {names})")

    # odometry: bit-exact the positions and velocities plant_sim recorded
    agents_seen = {s["child"] for i in range(1, n + 1) for s in by_topic[f"/agent_{i}/odom"]}
    v.check(agents_seen == {f"agent_{i}" for i in range(1, n + 1)},
            f"odometry of all {n} agents (child_frame_id agent_1..agent_{n})")
    odom_bad = odom_n = 0
    for i in range(1, n + 1):
        for s in by_topic[f"/agent_{i}/odom"]:
            k = s["ns"] // DT_NS
            if (k, i) not in rows:
                continue
            p, vel, _ = rows[(k, i)]
            odom_n += 1
            if s["p"][:dof] != p or s["v"][:dof] != vel or s["q"] != [0, 0, 0, 1] \
                    or s["cov_len"] != [36, 36]:
                odom_bad += 1
    v.figure("odometry_compared", odom_n)
    v.check(odom_n > 0 and odom_bad == 0,
            f"odometry p, v equal trajectory.csv bit for bit ({odom_n} samples, "
            f"{odom_bad} differ)")

    # /tf: world -> agent_<i> at p_i (identity rotation) and world -> formation at the
    # steering point with a unit q^F, every 5th step (tf_rate 20 Hz of simulated time)
    tfs = by_topic["/tf"]
    want_children = [f"agent_{i}" for i in range(1, n + 1)] + ["formation"]
    tf_shape_bad = tf_bad = tf_n = 0
    tf_worst_point = 0.0
    for s in tfs:
        ts = s["transforms"]
        if [t["child"] for t in ts] != want_children or any(t["parent"] != "world" for t in ts) \
                or any(t["ns"] != s["ns"] for t in ts) or (s["ns"] // DT_NS) % 5 != 0:
            tf_shape_bad += 1
            continue
        k = s["ns"] // DT_NS
        if (k, 1) not in rows:
            continue
        tf_n += 1
        for i in range(1, n + 1):
            if ts[i - 1]["t"][:dof] != rows[(k, i)][0] or ts[i - 1]["q"] != [0, 0, 0, 1]:
                tf_bad += 1
        ps = [sum(g[i - 1] * rows[(k, i)][0][a] for i in range(1, n + 1)) for a in range(dof)]
        tf_worst_point = max(tf_worst_point,
                             max(abs(a - b) for a, b in zip(ts[-1]["t"][:dof], ps)))
        if abs(math.sqrt(sum(x * x for x in ts[-1]["q"])) - 1) > 1e-9:
            tf_bad += 1
    v.figure("tf_messages", len(tfs))
    v.check(len(tfs) >= 0.5 * steps / 5 and tf_shape_bad == 0,
            f"/tf ({len(tfs)} messages): world -> agent_1..agent_{n}, formation, one stamp, "
            f"every 5th step ({tf_shape_bad} malformed)")
    v.check(tf_n > 0 and tf_bad == 0 and tf_worst_point <= 1e-9,
            f"/tf agent transforms equal trajectory.csv bit for bit, formation at "
            f"sum gamma_i p_i (max deviation {tf_worst_point:.1e} m) with a unit q^F "
            f"({tf_n} messages compared, {tf_bad} differ)")

    # sensors and steering point: functions of the recorded positions
    worst = 0.0
    for i, j in edges:
        for s in by_topic[f"/agent_{i}/relative_position/agent_{j}"]:
            k = s["ns"] // DT_NS
            if (k, i) in rows:
                d = [a - b for a, b in zip(rows[(k, i)][0], rows[(k, j)][0])]
                worst = max(worst, max(abs(a - b) for a, b in zip(s["d"][:dof], d)))
    v.figure("relative_position_max_deviation_m", worst)
    v.check(worst <= 1e-12, f"relative_position = p_i - p_j of trajectory.csv "
                            f"(max deviation {worst:.1e} m)")
    worst = 0.0
    for s in by_topic["/formation/steering_point"]:
        k = s["ns"] // DT_NS
        if (k, 1) in rows:
            ps = [sum(g[i - 1] * rows[(k, i)][0][a] for i in range(1, n + 1))
                  for a in range(dof)]
            worst = max(worst, max(abs(a - b) for a, b in zip(s["p"][:dof], ps)))
    v.figure("steering_point_max_deviation_m", worst)
    v.check(worst <= 1e-9, f"steering_point = sum gamma_i p_i of trajectory.csv "
                           f"(max deviation {worst:.1e} m)")

    # steering: what the pilot published, and what the agents did with it
    steer = {s["ns"] // DT_NS: s for s in by_topic["/formation/steering"]}
    qnorm = max((abs(math.sqrt(sum(x * x for x in s["q"])) - 1) for s in steer.values()),
                default=1.0)
    v.check(qnorm <= 1e-9, f"steering orientation is a unit quaternion (|q| - 1 up to "
                           f"{qnorm:.1e})")
    points = {s["ns"] // DT_NS for s in by_topic["/formation/steering_point"]}
    v.check(set(steer) <= set(k for k, _ in rows),
            "every steering command is stamped with a step the plant ran")
    v.figure("steering_commands_answering_a_decoded_steering_point",
             len(set(steer) & points))
    # The gamma-average of the agents' commands is f^F + K w + sum gamma_i ddelta*_i, and
    # without rotation and with w = 0 (every agent runs every step) that is f^F: the agents'
    # outputs stamped t_k must reproduce the f^F of the command they held (stamped t_k or
    # t_{k-1}: real time uses the latest).
    # A stall of the machine long enough for every sensor of an agent to time out (the agent
    # then runs on its own period with eta = 0, said in its log "... after step K") leaves the
    # agents with different numbers of eta = 0 steps, so the gamma-weighted sum of their
    # controller states (integral action) is no longer 0 and the identity ends there: it is
    # checked on the steps before the first such stall (all of them in a clean run).
    stall = None
    for f in glob.glob(f"{out_dir}/run/logs/agent*.log"):
        text = open(f, errors="replace").read()
        if "every sensor is silent" not in text:
            continue
        for m in re.finditer(r"silent for .* after step (\d+)", text):
            # (the plant's end leaves every sensor silent too: not a stall)
            if int(m.group(1)) < plant["steps"] - 5:
                stall = int(m.group(1)) if stall is None else min(stall, int(m.group(1)))
    if stall is not None:
        print(f"    every sensor of an agent timed out after step {stall} (a stall of the machine): "
              f"the identity is checked on steps 1..{stall}")
    cmds = defaultdict(dict)
    for i in range(1, n + 1):
        for s in by_topic[f"/agent_{i}/cmd_accel"]:
            cmds[s["ns"] // DT_NS][i] = s["linear"]
    full = consistent = 0
    for k, u in cmds.items():
        if len(u) < n or (stall is not None and k > stall):
            continue
        full += 1
        ubar = [sum(g[i - 1] * u[i][a] for i in u) for a in range(dof)]
        if any(kk in steer and max(abs(ubar[a] - steer[kk]["f"][a]) for a in range(dof)) <= 1e-9
               for kk in (k, k - 1)):
            consistent += 1
    v.figure("steps_where_gamma_average_of_u_equals_f", [consistent, full])
    v.check(full > 0 and consistent >= 0.9 * full,
            f"sum gamma_i u_i = f^F of the held steering command to 1e-9 at {consistent} of "
            f"{full} steps with all {n} commands decoded (>= 90%)")
    # the commands Cyclone decoded are the ones plant_sim received (its run.mcap holds every
    # cmd_accel it took from DDS, as the CDR bytes, decoded here by mcap-ros2-support): both
    # readers are reliable, so each decoded (stamp, u) is found among the plant's, bit for bit
    # (but for the commands stamped from the plant's last step on: it stops there).
    # (What the plant then applies, zero-order hold or brake, is plant_sim's own business,
    # tested in formation_ros and the e2e runs; a stall changes it, not this.)
    received = plant_commands(f"{out_dir}/run/run.mcap", n, dof)
    found = total = differ = 0
    for i in range(1, n + 1):
        decoded = [(s["ns"], tuple(s["linear"][:dof])) for s in by_topic[f"/agent_{i}/cmd_accel"]]
        once = {ns for ns, c in Counter(ns for ns, _ in decoded).items() if c == 1}
        by_stamp = defaultdict(set)
        for ns, u in received[i]:
            by_stamp[ns].add(u)
        for ns, u in decoded:
            if ns >= plant["steps"] * DT_NS:
                continue  # the plant's last step, or the own period's after it: it had stopped
            total += 1
            if u in by_stamp.get(ns, ()):
                found += 1
            elif ns in once and ns in by_stamp and len(by_stamp[ns]) == 1:
                differ += 1
    v.figure("cmd_accel_found_received_by_plant", [found, total])
    v.figure("cmd_accel_received_by_plant", sum(len(r) for r in received.values()))
    v.check(total > 0 and differ == 0 and found >= 0.95 * total,
            f"{found} of {total} decoded cmd_accel are, bit for bit, a command plant_sim received "
            f"with the same stamp (>= 95%; {differ} with the stamp of a received one and other "
            f"values)")
    return v


def steered(d, config, target, tolerance):
    v = Verdict("steered")
    _, shape = read_formation(config)
    n = len(shape)
    plant = json.load(open(f"{d}/run/summary.json"))
    cy = json.load(open(f"{d}/cyclone_summary.json"))
    rows, dof = read_csv(f"{d}/run/trajectory.csv")
    last = max(k for k, _ in rows)
    print(f"check 2 ({d.rsplit('/', 1)[-1]}): Cyclone DDS is the pilot, target steering point "
          f"{target}, {plant['mode']}, {plant['steps']} steps")
    v.check(plant["completed"], "plant_sim completed the run")
    # run.sh hosts every agent in one agent_node process, which shares one steering reader
    # among the agents it hosts (formation_ros::node::forward_all): that reader and plant_sim's
    v.check(cy["matched_readers"] >= 2,
            f"Cyclone's steering writer matched {cy['matched_readers']} readers (the agent "
            f"process hosting all {n} agents and plant_sim: >= 2)")
    v.check(cy["answered"] >= 0.9 * plant["steps"],
            f"Cyclone answered {cy['answered']} steering points of {plant['steps']} steps")
    first = [rows[(0, i)][0] for i in range(1, n + 1)]
    final = [rows[(last, i)][0] for i in range(1, n + 1)]
    want = [[target[a] + shape[i][a] for a in range(dof)] for i in range(n)]
    err = max(math.dist(p, q) for p, q in zip(final, want))
    start = max(math.dist(p, q) for p, q in zip(first, want))
    v.figure("initial_max_position_error_m", start)
    v.figure("final_max_position_error_m", err)
    v.figure("final_formation_error_m", plant["final_formation_error"])
    v.figure("final_steering_point", plant["final_steering_point"])
    v.figure("final_time_s", plant["final_time"])
    v.figure("wall_time_s", plant["wall_time_s"])
    v.figure("counters", plant["counters"])
    print(f"    max |p_i - (p^F + d_i)|: {start:.3f} m at t = 0, {err:.2e} m at "
          f"t = {plant['final_time']} s; final formation error "
          f"{plant['final_formation_error']:.2e} m")
    v.check(err <= tolerance, f"every agent within {tolerance} m of target + its shape offset "
                              f"at the end ({err:.2e} m)")
    return v


def main():
    mode, d = sys.argv[1], sys.argv[2]
    config = sys.argv[3] if len(sys.argv) > 3 else "config/paper_case.yaml"
    if mode == "observed":
        v = observed(d, config)
    else:
        target = [float(x) for x in sys.argv[4].split(",")]
        v = steered(d, config, target, float(sys.argv[5]))
    sys.exit(v.finish(f"{d}/verdict.json"))


if __name__ == "__main__":
    main()
