#!/usr/bin/env bash
# Runtime benchmarks of the ROS 2 nodes, all inside a private network namespace (loopback only,
# `tests/e2e/run.sh --netns`). Prints a Markdown table of medians over --repeats runs:
#
#   * the machine's references, no DDS (`ref`): the in-process simulation of swarm100 (one
#     thread, steps/s and us per agent-step) and a pipe round trip between two processes (p50/p99,
#     the cost of a cross-process wake-up), printed first so that tables measured on different
#     machines can be compared (their speeds differed by up to 5x on lock100 here);
#   * raw DDS round trip: bench_probe ping/pong between two processes, AccelStamped with the
#     command topics' QoS (lockstep and real-time profiles), p50/p99 over --samples samples;
#   * lockstep steps/s (plant_sim's summary.json) for the paper's N=4 (one process per agent,
#     scenario sim1) and for N=50 (config/bench_ring50.yaml, one agent process hosting all 50);
#   * real-time loop latency p50/p99, N=4 (sim1), measured twice: by the plant (plant_sim's
#     `command_latency` in summary.json: from the tick publishing step k to each command stamped
#     t_k received) and by a third process (bench_probe rtlat: the first measurement of step k
#     it receives -> the command of step k it receives), a cross-check of the two;
#   * CPU per agent: on-CPU time of all threads of the agent processes
#     (/proc/PID/task/*/schedstat) from the plant's first step to its exit, divided by agents
#     and steps (lockstep) or by agents and wall time (real time);
#   * many agents (config/swarm100.yaml, 100 agents, config/gains_swarm100.yaml): lockstep
#     steps/s with 10 agent processes of 10 (`lock100`, target >= 150), one process of 100
#     (`lock100x1`) and one process per agent (`lock100x100`); real time at 100 Hz with 10
#     processes of 10 (`rt100`, --rt-seconds): overruns (plant_sim's `overrun` counter, target
#     < 1 % of the steps), loop latency p50/p99 (the plant's, as for N=4; target p99 <= 5 ms;
#     with --probe-many also bench_probe's, whose process then receives every sample of the
#     run beside the nodes), agent CPU (% of one core) and resident memory (VmRSS) per agent;
#     `rt100fifo`: the same with every node under SCHED_FIFO (`--rt-priority`, 10 unless
#     --rt-priority P says otherwise; --rt-priority P also applies to every other real-time
#     run, whose rows then say "SCHED_FIFO P"); `rtmax`: real
#     time with 10 processes for N = 20, 40, ..., 100 (swarm formations of N/5 clusters of 5 from
#     scripts/gen_swarm_formation.py, gains (43)), the largest N with < 1 % overruns and
#     latency p99 <= 5 ms;
#   * under packet loss (`lossy`): an nftables rule in the namespace drops 5 % or 20 % of the
#     DDS datagrams (UDP 7400-7700) at random. Lockstep N=4 steps/s at 0, 5 and 20 % (sim1,
#     --steps-loss steps; the repeats interleave the three), and real time N=4 (sim1,
#     --rt-seconds) at 0, 5 and 20 %: RMS over the run of the formation error
#     max_ij |e_ij| (trajectory.csv), and RMS of its difference from the clean run's;
#   * DDS Security's cost (`sec`): the raw round trip (lockstep command QoS) and lockstep N=4
#     steps/s (sim1, --steps4 steps, one process per agent), plain and secured (SROS2 keystore
#     made by scripts/make_keystore.sh in OUT/keystore, each process its enclave, Enforce), the
#     repeats interleaving the two.
#
# Protocol of one formation run: the agent processes start first; the pilot and the plant join
# when every agent node exists plus --settle seconds (default 1); plant_sim's steps/s counts
# from the moment every node answered step 0. So the figures are the stepping, not start-up or
# discovery.
#
#   scripts/bench_runtime.sh [--repeats R] [--steps4 S] [--steps50 S] [--rt-seconds T]
#                            [--samples N] [--settle S] [--steps-loss S] [--out DIR]
#                            [--steps100 S] [--probe-many] [--only ref|rtt|lock4|lock50|lock50np|rt|lock100|
#                             lock100x1|lock100x100|rt100|rt100fifo|rtmax|lossy|sec]...
#                            [--rt-priority P]
#
# lock50np is lock50 with the agents' parameter services off (an ablation: ros2-client gives each
# node's spinner 6 service readers and a /clock reader, and RustDDS matches every received
# submessage against every reader of the participant). FORMATION_BIN_DIR=DIR benchmarks the
# node binaries in DIR instead of target/release (no build). BENCH_PLANT_ARGS="..." adds arguments
# to every plant_sim (ablations, e.g. "--odom-every 0 --record false").
#
# Defaults: R=5, S4=10000, S50=2500, S100=2000, T=10, N=2000, steps-loss 2000, out target/bench. Needs
# root (unshare -n) and, for `lossy`, nft (nftables).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
REPEATS=5
STEPS4=10000
STEPS50=2500
STEPS100=2000
RT_SECONDS=10
SAMPLES=2000
SETTLE=1
STEPSLOSS=2000
OUT="$ROOT/target/bench"
PROBE_MANY=0
RTPRIO=0
ONLY=()
die() { echo "bench_runtime: $*" >&2; exit 2; }
ARGS=("$@")
while [ $# -gt 0 ]; do
    case "$1" in
        --repeats) REPEATS="${2:?}"; shift 2 ;;
        --steps4) STEPS4="${2:?}"; shift 2 ;;
        --steps50) STEPS50="${2:?}"; shift 2 ;;
        --steps100) STEPS100="${2:?}"; shift 2 ;;
        --rt-seconds) RT_SECONDS="${2:?}"; shift 2 ;;
        --samples) SAMPLES="${2:?}"; shift 2 ;;
        --settle) SETTLE="${2:?}"; shift 2 ;;
        --out) OUT="${2:?}"; shift 2 ;;
        --only) ONLY+=("${2:?}"); shift 2 ;;
        --steps-loss) STEPSLOSS="${2:?}"; shift 2 ;;
        --probe-many) PROBE_MANY=1; shift ;;
        --rt-priority) RTPRIO="${2:?}"; shift 2 ;;
        -h|--help) sed -n '2,/^set -uo/p' "$0" | grep '^#' | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument \`$1\`" ;;
    esac
done
want() { [ ${#ONLY[@]} -eq 0 ] && return 0; local o; for o in "${ONLY[@]}"; do [ "$o" = "$1" ] && return 0; done; return 1; }

BIN="${FORMATION_BIN_DIR:-$ROOT/target/release}"
if [ "${FORMATION_E2E_IN_NETNS:-}" != 1 ] && [ -z "${FORMATION_BIN_DIR:-}" ]; then
    echo "bench_runtime: building (cargo build --release)" >&2
    OPENBLAS_NUM_THREADS=1 cargo build --release -q -p agent_node -p pilot_node -p plant_sim \
        -p formation_e2e --bin bench_probe || die "build failed"
fi
if [ "${FORMATION_E2E_IN_NETNS:-}" != 1 ]; then
    exec "$ROOT/tests/e2e/run.sh" --netns "$0" "${ARGS[@]}"
fi
for b in plant_sim pilot_node agent_node bench_probe; do [ -x "$BIN/$b" ] || die "$BIN/$b missing"; done
mkdir -p "$OUT"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_DOMAIN_ID

median() { sort -g | awk '{a[NR]=$1} END{if(NR==0){print "n/a"} else if(NR%2){print a[(NR+1)/2]} else {print (a[NR/2]+a[NR/2+1])/2}}'; }
range() { sort -g | awk 'NR==1{lo=$1} {hi=$1} END{if(NR) printf "%s-%s", lo, hi}'; }
# on-CPU nanoseconds of a process, all its threads
# The sampling below runs beside the nodes on the same cores, so it forks as little as it can:
# one awk per sample over every process's files (a fork per process and a `date` and a `sleep`
# per 50 ms cost a third of one core at N = 100, measured), bash's clock and a builtin wait.
agents_cpu_ns() { # on-CPU ns of the processes, all their threads, summed
    local f=() p x
    for p in "$@"; do for x in /proc/"$p"/task/*/schedstat; do [ -e "$x" ] && f+=("$x"); done; done
    [ ${#f[@]} -eq 0 ] && { echo 0; return; }
    awk '{s+=$1} END{printf "%.0f\n", s}' "${f[@]}" 2>/dev/null || echo 0
}
exec {SNOOZE_FD}<> <(:)
snooze() { read -rt "$1" -u "$SNOOZE_FD" || :; } # sleep without a fork
# resident memory (kB) of processes, summed
rss_kb() {
    local f=() p
    for p in "$@"; do [ -e /proc/"$p"/status ] && f+=(/proc/"$p"/status); done
    [ ${#f[@]} -eq 0 ] && { echo 0; return; }
    awk '/^VmRSS:/{s+=$2} END{print s+0}' "${f[@]}" 2>/dev/null || echo 0
}
key() { awk -v k="$1" '$1==k{print $2}' "$2"; }
json() { grep -o "\"$1\": *[-0-9.e+]*" "$2" | head -1 | sed 's/.*: *//'; }
json_int() { json "$1" "$2" | awk '{printf "%.0f\n", $1}'; } # a number of summary.json, rounded

# DDS Security of the nodes of run_formation and of bench_probe (`sec`): with SECURE_KS set,
# sec_env ENCLAVE sets SENV to the command prefix that secures a node with that enclave
SECURE_KS=""
SENV=()
sec_env() {
    SENV=()
    if [ -n "$SECURE_KS" ]; then
        SENV=(env ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce "ROS_SECURITY_KEYSTORE=$SECURE_KS" "ROS_SECURITY_ENCLAVE_OVERRIDE=$1")
    fi
}

PIDS=()
stop_all() {
    local p
    for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null; done
    for p in "${PIDS[@]}"; do
        for _ in $(seq 100); do kill -0 "$p" 2>/dev/null || break; snooze 0.05; done
        kill -KILL "$p" 2>/dev/null
        wait "$p" 2>/dev/null
    done
    PIDS=()
}
trap 'stop_all; exit 130' INT TERM

# one formation run: config gains scenario steps per_process realtime(0/1) dir [agent args]
# [probe(0/1), default: realtime]
# leaves dir/summary.json, dir/cpu (agent on-CPU seconds), dir/rtlat (with the probe)
run_formation() {
    local config="$1" gains="$2" scenario="$3" steps="$4" k="$5" rt="$6" dir="$7" extra="${8:-}" withprobe="${9:-$6}"
    rm -rf "$dir"; mkdir -p "$dir/logs"
    local n dt mode=()
    n=$(awk '/^weights:/{w=1;next} w&&/^[[:space:]]*-/{n++;next} w&&/^[^[:space:]#]/{exit} END{print n+0}' "$config")
    dt=$(awk '/^sample_time:/{print $2}' "$config"); dt=${dt:-0.01}
    [ "$rt" = 1 ] && mode=(--realtime)
    [ "$rt" = 1 ] && [ "$RTPRIO" != 0 ] && mode+=(--rt-priority "$RTPRIO")
    local agents=() a=1 b
    while [ $a -le "$n" ]; do
        b=$((a + k - 1)); [ $b -gt "$n" ] && b=$n
        if [ $a -eq $b ]; then sec_env "/formation/agent_$a"; else sec_env "/formation/agents_$a-$b"; fi
        "${SENV[@]}" "$BIN/agent_node" --config "$config" --gains "$gains" --agents "$a..$b" "${mode[@]}" $extra >"$dir/logs/agents_$a-$b.log" 2>&1 &
        agents+=($!); PIDS+=($!)
        a=$((b + 1))
    done
    # the pilot and the plant join once every agent node exists, plus SETTLE seconds: the
    # benchmark measures the stepping, not the start-up (see the README: when they join while
    # a 50-node process is still creating its entities, the ros_discovery_info updates of
    # every entity are delivered and repaired to them for several seconds)
    local t0=$SECONDS
    while [ $((SECONDS - t0)) -lt 30 ]; do
        [ "$(cat "$dir"/logs/agents_*.log | grep -c " of $n: neighbours")" -ge "$n" ] && break
        snooze 0.05
    done
    sleep "$SETTLE"
    sec_env /formation/pilot
    "${SENV[@]}" "$BIN/pilot_node" --config "$config" --scenario "$scenario" "${mode[@]}" >"$dir/logs/pilot.log" 2>&1 &
    PIDS+=($!)
    local probe=""
    if [ "$withprobe" = 1 ]; then
        "$BIN/bench_probe" rtlat "$config" >"$dir/rtlat" 2>"$dir/logs/rtlat.log" &
        probe=$!
    fi
    local duration
    duration=$(awk -v s="$steps" -v dt="$dt" 'BEGIN{printf "%.6f", s*dt}')
    sec_env /formation/plant_sim
    "${SENV[@]}" "$BIN/plant_sim" --config "$config" --scenario "$scenario" --duration "$duration" --out "$dir" "${mode[@]}" ${BENCH_PLANT_ARGS:-} >"$dir/logs/plant_sim.log" 2>&1 &
    local plant=$!
    PIDS+=($plant)
    # CPU of the agent processes in the stepping phase only (not start-up and discovery): from
    # the plant's "running" / "stepping on the wall clock" line to its exit
    # and, every 0.25 s (real time: 1 s), "wall-time rows-of-trajectory.csv agent-CPU-ns" into dir/progress
    local cpu0="" next=0 now
    : >"$dir/progress"
    while kill -0 "$plant" 2>/dev/null; do
        if [ -z "$cpu0" ] && grep -q -e 'every node answered step 0' -e 'stepping on the wall clock' "$dir/logs/plant_sim.log" 2>/dev/null; then
            cpu0=$(agents_cpu_ns "${agents[@]}")
        fi
        now=${EPOCHREALTIME/./}000
        if [ -n "$cpu0" ] && [ "$now" -ge "$next" ]; then
            # the rows of trajectory.csv only in lockstep (the second half's rate)
            local rows=0
            [ "$rt" = 1 ] || rows=$(wc -l <"$dir/trajectory.csv" 2>/dev/null || echo 0)
            echo "$now $rows $(agents_cpu_ns "${agents[@]}")" >>"$dir/progress"
            rss_kb "${agents[@]}" >"$dir/rss"
            # lockstep: every 0.25 s (the second half's rate); real time: every 1 s, since
            # each sample's awk forks on the cores the loop's latency is measured on
            if [ "$rt" = 1 ]; then next=$((now + 1000000000)); else next=$((now + 250000000)); fi
        fi
        snooze 0.05
    done
    wait "$plant"
    local rc=$?
    local cpu1
    cpu1=$(agents_cpu_ns "${agents[@]}")
    awk -v a="${cpu0:-0}" -v b="$cpu1" 'BEGIN{print (b-a)/1e9}' >"$dir/cpu"
    if [ -n "$probe" ]; then
        kill -TERM "$probe"; wait "$probe" 2>/dev/null
    fi
    stop_all
    if [ $rc -ne 0 ] || ! grep -q '"completed": true' "$dir/summary.json" 2>/dev/null; then
        echo "bench_runtime: run in $dir failed (plant_sim status $rc):" >&2
        tail -n 5 "$dir/logs/plant_sim.log" >&2
        return 1
    fi
}

# steady state of a run (dir, agents): steps/s and agent CPU us per agent-step over the second
# half of its stepping, from dir/progress (trajectory.csv has one row per agent and step)
steady() {
    awk -v n="$2" '{t[NR]=$1; l[NR]=$2; c[NR]=$3} END{
        if (NR < 4) { print "n/a n/a"; exit }
        m = 1; while (t[m] < t[1] + (t[NR] - t[1]) / 2) m++
        steps = (l[NR] - l[m]) / n; dt = (t[NR] - t[m]) / 1e9
        if (steps <= 0 || dt <= 0) { print "n/a n/a"; exit }
        printf "%.1f %.1f\n", steps / dt, (c[NR] - c[m]) / 1e3 / (steps * n) }' "$1/progress"
}

ROWS=()
row() { ROWS+=("| $1 | $2 | $3 | $4 |"); }
met() { # value op target
    awk -v v="$1" -v t="$3" -v op="$2" 'BEGIN{ if (v=="n/a") {print "n/a"; exit} ok = (op==">=") ? (v>=t) : (v<=t); print ok ? "yes" : "no" }'
}

# the machine's own references (no DDS), so that runs on different machines can be compared:
# the in-process simulation of swarm100 (one thread) and a pipe round trip between two processes
if want ref; then
    : >"$OUT/ref.sps"; : >"$OUT/ref.us"; : >"$OUT/pipe.p50"; : >"$OUT/pipe.p99"
    for r in $(seq "$REPEATS"); do
        "$BIN/bench_probe" cpuref config/swarm100.yaml config/gains_swarm100.yaml converge 2000 \
            >"$OUT/ref.$r" 2>&1 || { echo "ref run $r failed: $(tail -n 1 "$OUT/ref.$r")" >&2; continue; }
        "$BIN/bench_probe" pipe "$SAMPLES" >"$OUT/pipe.$r" 2>&1 || { echo "pipe run $r failed" >&2; continue; }
        key cpuref_steps_per_s "$OUT/ref.$r" >>"$OUT/ref.sps"
        key cpuref_us_per_agent_step "$OUT/ref.$r" >>"$OUT/ref.us"
        key pipe_p50_us "$OUT/pipe.$r" >>"$OUT/pipe.p50"; key pipe_p99_us "$OUT/pipe.$r" >>"$OUT/pipe.p99"
        echo "ref run $r: in-process swarm100 $(key cpuref_steps_per_s "$OUT/ref.$r") steps/s, pipe round trip p50 $(key pipe_p50_us "$OUT/pipe.$r") us" >&2
    done
    row "machine reference: in-process simulation of swarm100 (N=100, one thread, 2000 steps)" "-" \
        "$(median <"$OUT/ref.sps") steps/s, $(median <"$OUT/ref.us") us per agent-step" "$(range <"$OUT/ref.sps")"
    row "machine reference: pipe round trip between two processes ($SAMPLES samples)" "-" \
        "p50 $(median <"$OUT/pipe.p50") us, p99 $(median <"$OUT/pipe.p99") us" \
        "p50 $(range <"$OUT/pipe.p50"), p99 $(range <"$OUT/pipe.p99")"
fi

if want rtt; then
    for q in lockstep realtime; do
        : >"$OUT/rtt_$q.p50"; : >"$OUT/rtt_$q.p99"
        for r in $(seq "$REPEATS"); do
            "$BIN/bench_probe" pong "$q" 2>/dev/null &
            PIDS+=($!)
            "$BIN/bench_probe" ping "$q" "$SAMPLES" >"$OUT/rtt_$q.$r" 2>&1
            stop_all
            key rtt_p50_us "$OUT/rtt_$q.$r" >>"$OUT/rtt_$q.p50"
            key rtt_p99_us "$OUT/rtt_$q.$r" >>"$OUT/rtt_$q.p99"
            echo "rtt $q run $r: p50 $(key rtt_p50_us "$OUT/rtt_$q.$r") us, p99 $(key rtt_p99_us "$OUT/rtt_$q.$r") us" >&2
        done
        row "raw DDS round trip, $q command QoS (2 processes, $SAMPLES samples)" "-" \
            "p50 $(median <"$OUT/rtt_$q.p50") us, p99 $(median <"$OUT/rtt_$q.p99") us" \
            "p50 $(range <"$OUT/rtt_$q.p50"), p99 $(range <"$OUT/rtt_$q.p99")"
    done
fi

lockstep() { # label config gains scenario steps per_process agents target tag [agent args]
    local label="$1" config="$2" gains="$3" scenario="$4" steps="$5" k="$6" n="$7" target="$8" tag="$9" extra="${10:-}"
    : >"$OUT/$tag.sps"; : >"$OUT/$tag.cpu"; : >"$OUT/$tag.ss"; : >"$OUT/$tag.sscpu"
    for r in $(seq "$REPEATS"); do
        run_formation "$config" "$gains" "$scenario" "$steps" "$k" 0 "$OUT/$tag.$r" "$extra" || continue
        local sps cpu ss
        sps=$(json steps_per_second "$OUT/$tag.$r/summary.json")
        cpu=$(awk -v c="$(cat "$OUT/$tag.$r/cpu")" -v n="$n" -v s="$steps" 'BEGIN{printf "%.1f", c*1e6/(n*s)}')
        read -r ss sscpu < <(steady "$OUT/$tag.$r" "$n")
        echo "$sps" >>"$OUT/$tag.sps"; echo "$cpu" >>"$OUT/$tag.cpu"
        echo "$ss" >>"$OUT/$tag.ss"; echo "$sscpu" >>"$OUT/$tag.sscpu"
        echo "$tag run $r: $sps steps/s (second half $ss), agent CPU $cpu us per agent-step (second half $sscpu)" >&2
    done
    local m s2
    m=$(median <"$OUT/$tag.sps"); s2=$(median <"$OUT/$tag.ss")
    row "$label: steps/s, whole run (plant summary)" ">= $target" "$(printf '%.0f' "$m" 2>/dev/null || echo "$m") ($(met "$m" ">=" "$target"))" \
        "$(range <"$OUT/$tag.sps" | awk -F- '{printf "%.0f-%.0f", $1, $2}')"
    row "$label: steps/s, second half of the run" ">= $target" "$(printf '%.0f' "$s2" 2>/dev/null || echo "$s2") ($(met "$s2" ">=" "$target"))" \
        "$(range <"$OUT/$tag.ss" | awk -F- '{printf "%.0f-%.0f", $1, $2}')"
    row "$label: agent CPU per agent-step, whole run / second half" "-" \
        "$(median <"$OUT/$tag.cpu") us / $(median <"$OUT/$tag.sscpu") us" "$(range <"$OUT/$tag.cpu") / $(range <"$OUT/$tag.sscpu")"
}

if want lock4; then
    lockstep "lockstep N=4 (paper sim1, 4 agent processes, $STEPS4 steps)" config/paper_case.yaml \
        config/gains_paper.yaml sim1 "$STEPS4" 1 4 2000 lock4
fi
if want lock4np; then
    lockstep "lockstep N=4, agents without parameter services (--parameter-services false)" \
        config/paper_case.yaml config/gains_paper.yaml sim1 "$STEPS4" 1 4 2000 lock4np \
        "--parameter-services false"
fi
if want lock50; then
    lockstep "lockstep N=50 (bench_ring50, 1 agent process, $STEPS50 steps)" config/bench_ring50.yaml \
        config/gains_paper.yaml bench "$STEPS50" 50 50 200 lock50
fi
if want lock50np; then
    lockstep "lockstep N=50, agents without parameter services (--parameter-services false)" \
        config/bench_ring50.yaml config/gains_paper.yaml bench "$STEPS50" 50 50 200 lock50np \
        "--parameter-services false"
fi
if want rt; then
    : >"$OUT/rt.p50"; : >"$OUT/rt.p99"; : >"$OUT/rt.set50"; : >"$OUT/rt.set99"; : >"$OUT/rt.cpu"
    : >"$OUT/rt.pl50"; : >"$OUT/rt.pl99"
    steps=$(awk -v t="$RT_SECONDS" 'BEGIN{printf "%d", t/0.01}')
    for r in $(seq "$REPEATS"); do
        run_formation config/paper_case.yaml config/gains_paper.yaml sim1 "$steps" 1 1 "$OUT/rt.$r" || continue
        f="$OUT/rt.$r/rtlat"
        key lat_p50_us "$f" >>"$OUT/rt.p50"; key lat_p99_us "$f" >>"$OUT/rt.p99"
        key set_p50_us "$f" >>"$OUT/rt.set50"; key set_p99_us "$f" >>"$OUT/rt.set99"
        json_int p50_us "$OUT/rt.$r/summary.json" >>"$OUT/rt.pl50"; json_int p99_us "$OUT/rt.$r/summary.json" >>"$OUT/rt.pl99"
        wall=$(json wall_time_s "$OUT/rt.$r/summary.json")
        awk -v c="$(cat "$OUT/rt.$r/cpu")" -v w="$wall" 'BEGIN{printf "%.2f\n", 100*c/(4*w)}' >>"$OUT/rt.cpu"
        echo "rt run $r: latency (probe) p50 $(key lat_p50_us "$f") us, p99 $(key lat_p99_us "$f") us ($(key lat_samples "$f") samples); (plant) p50 $(tail -n1 "$OUT/rt.pl50") us, p99 $(tail -n1 "$OUT/rt.pl99") us" >&2
    done
    p50=$(median <"$OUT/rt.p50"); p99=$(median <"$OUT/rt.p99")
    ok=$(awk -v a="$p50" -v b="$p99" 'BEGIN{print (a<=2000 && b<=2000) ? "yes" : "no"}')
    row "real time N=4 (sim1, 100 Hz, ${RT_SECONDS} s): plant publishes step k -> command k (bench_probe)" "p50, p99 <= 2 ms" \
        "p50 $p50 us, p99 $p99 us ($ok)" "p50 $(range <"$OUT/rt.p50"), p99 $(range <"$OUT/rt.p99")"
    row "real time N=4: tick of step k -> command k received (the plant's command_latency)" "-" \
        "p50 $(median <"$OUT/rt.pl50") us, p99 $(median <"$OUT/rt.pl99") us" \
        "p50 $(range <"$OUT/rt.pl50"), p99 $(range <"$OUT/rt.pl99")"
    row "real time N=4: agent's last measurement of step k -> command k" "-" \
        "p50 $(median <"$OUT/rt.set50") us, p99 $(median <"$OUT/rt.set99") us" \
        "p50 $(range <"$OUT/rt.set50"), p99 $(range <"$OUT/rt.set99")"
    row "real time N=4: agent CPU per agent" "-" "$(median <"$OUT/rt.cpu") % of one core" "$(range <"$OUT/rt.cpu")"
fi

if want lock100; then
    lockstep "lockstep N=100 (swarm100, 10 agent processes of 10, $STEPS100 steps)" config/swarm100.yaml \
        config/gains_swarm100.yaml converge "$STEPS100" 10 100 150 lock100
fi
if want lock100x1; then
    lockstep "lockstep N=100 (swarm100, 1 agent process of 100, $STEPS100 steps)" config/swarm100.yaml \
        config/gains_swarm100.yaml converge "$STEPS100" 100 100 0 lock100x1
fi
if want lock100x100; then
    lockstep "lockstep N=100 (swarm100, 100 agent processes, $STEPS100 steps)" config/swarm100.yaml \
        config/gains_swarm100.yaml converge "$STEPS100" 1 100 0 lock100x100
fi
# real time, N agents in processes of K: overrun %, latency p50/p99, CPU % and RSS MB per agent
# of each repeat into $OUT/TAG.{over,p50,p99,cpu,rss}
realtime_many() { # config gains scenario k n tag
    local config="$1" gains="$2" scenario="$3" k="$4" n="$5" tag="$6" steps r f wall over
    steps=$(awk -v t="$RT_SECONDS" 'BEGIN{printf "%d", t/0.01}')
    for x in over p50 p99 pp50 pp99 cpu rss; do : >"$OUT/$tag.$x"; done
    for r in $(seq "$REPEATS"); do
        run_formation "$config" "$gains" "$scenario" "$steps" "$k" 1 "$OUT/$tag.$r" "" "$PROBE_MANY" || continue
        f="$OUT/$tag.$r/summary.json"
        over=$(grep -o '"overrun": *[0-9]*' "$f" | sed 's/.*: *//')
        awk -v o="${over:-0}" -v s="$steps" 'BEGIN{printf "%.3f\n", 100*o/s}' >>"$OUT/$tag.over"
        json_int p50_us "$f" >>"$OUT/$tag.p50"; json_int p99_us "$f" >>"$OUT/$tag.p99"
        if [ "$PROBE_MANY" = 1 ]; then
            key lat_p50_us "$OUT/$tag.$r/rtlat" >>"$OUT/$tag.pp50"; key lat_p99_us "$OUT/$tag.$r/rtlat" >>"$OUT/$tag.pp99"
        fi
        wall=$(json wall_time_s "$OUT/$tag.$r/summary.json")
        awk -v c="$(cat "$OUT/$tag.$r/cpu")" -v w="$wall" -v n="$n" 'BEGIN{printf "%.2f\n", 100*c/(n*w)}' >>"$OUT/$tag.cpu"
        awk -v m="$(cat "$OUT/$tag.$r/rss" 2>/dev/null || echo 0)" -v n="$n" 'BEGIN{printf "%.2f\n", m/1024/n}' >>"$OUT/$tag.rss"
        echo "$tag run $r: overruns $(tail -n1 "$OUT/$tag.over") %, latency (plant) p50 $(tail -n1 "$OUT/$tag.p50") us, p99 $(tail -n1 "$OUT/$tag.p99") us$([ "$PROBE_MANY" = 1 ] && echo ", (probe) p50 $(tail -n1 "$OUT/$tag.pp50") us, p99 $(tail -n1 "$OUT/$tag.pp99") us"), agent CPU $(tail -n1 "$OUT/$tag.cpu") %, RSS $(tail -n1 "$OUT/$tag.rss") MB per agent" >&2
    done
}
# rt100's rows for TAG, its runs' scheduling named in LABEL
rt100_rows() { # tag label
    local tag="$1" label="$2" o p99
    realtime_many config/swarm100.yaml config/gains_swarm100.yaml converge 10 100 "$tag"
    o=$(median <"$OUT/$tag.over"); p99=$(median <"$OUT/$tag.p99")
    row "real time N=100 (swarm100, 100 Hz, 10 processes of 10, ${RT_SECONDS} s, $label): overrun steps" "< 1 %" \
        "$o % ($(awk -v v="$o" 'BEGIN{print (v != "n/a" && v < 1) ? "yes" : "no"}'))" "$(range <"$OUT/$tag.over")"
    row "real time N=100, $label: tick of step k -> command k received (the plant's command_latency)" "p99 <= 5 ms" \
        "p50 $(median <"$OUT/$tag.p50") us, p99 $p99 us ($(met "$p99" "<=" 5000))" \
        "p50 $(range <"$OUT/$tag.p50"), p99 $(range <"$OUT/$tag.p99")"
    if [ "$PROBE_MANY" = 1 ]; then
        row "real time N=100, $label: plant publishes step k -> command k (bench_probe, a 13th process receiving every sample)" "-" \
            "p50 $(median <"$OUT/$tag.pp50") us, p99 $(median <"$OUT/$tag.pp99") us" \
            "p50 $(range <"$OUT/$tag.pp50"), p99 $(range <"$OUT/$tag.pp99")"
    fi
    row "real time N=100, $label: agent CPU / resident memory per agent" "-" \
        "$(median <"$OUT/$tag.cpu") % of one core / $(median <"$OUT/$tag.rss") MB" \
        "$(range <"$OUT/$tag.cpu") / $(range <"$OUT/$tag.rss")"
}
sched_label() { if [ "$RTPRIO" = 0 ]; then echo "default scheduler"; else echo "SCHED_FIFO $RTPRIO"; fi; }
if want rt100; then
    rt100_rows rt100 "$(sched_label)"
fi
# rt100 with every node under SCHED_FIFO (--rt-priority, 10 unless given)
if want rt100fifo; then
    saved=$RTPRIO
    [ "$RTPRIO" = 0 ] && RTPRIO=10
    rt100_rows rt100fifo "$(sched_label)"
    RTPRIO=$saved
fi
if want rtmax; then
    largest=0
    for n in 20 40 60 80 100; do
        cfg="$OUT/swarm$n.yaml"
        python3 "$ROOT/scripts/gen_swarm_formation.py" --clusters $((n / 5)) --size 5 \
            --radius $((n / 6 + 5)) >"$cfg" || die "gen_swarm_formation.py failed"
        realtime_many "$cfg" config/gains_paper.yaml converge $((n / 10)) "$n" "rtmax$n"
        o=$(median <"$OUT/rtmax$n.over")
        row "real time N=$n (swarm of $((n / 5)) clusters of 5, 100 Hz, 10 processes, ${RT_SECONDS} s): overruns, latency p99, agent CPU" \
            "-" "$o %, p99 $(median <"$OUT/rtmax$n.p99") us, $(median <"$OUT/rtmax$n.cpu") %" "$(range <"$OUT/rtmax$n.over")"
        p99=$(median <"$OUT/rtmax$n.p99")
        if awk -v v="$o" -v p="$p99" 'BEGIN{exit !(v != "n/a" && v < 1 && p != "n/a" && p <= 5000)}'; then largest=$n; else break; fi
    done
    row "largest N holding 100 Hz (< 1 % overruns, latency p99 <= 5 ms) with 10 agent processes" "-" "$largest" "-"
fi

# drop $1 % of the DDS datagrams arriving in this namespace (0: none)
set_loss() {
    nft delete table inet bench_loss 2>/dev/null
    [ "$1" = 0 ] && return 0
    nft add table inet bench_loss &&
        nft add chain inet bench_loss in '{ type filter hook input priority 0; }' &&
        nft add rule inet bench_loss in udp dport 7400-7700 numgen random mod 100 lt "$1" drop
}
# per record of a paper-case trajectory.csv (steering point fixed, no rotation): max over the
# sensing edges of |(p_i - p_j) - (shape_i - shape_j)|, one line "t error" per record
formation_errors() { # config csv
    awk -F'[][, ]+' '
        FNR == NR { if ($0 ~ /^weights:/) {sec = "w"; next} if ($0 ~ /^shape:/) {sec = "s"; next}
                    if ($0 !~ /^ *- *\[/) { if ($0 ~ /^[a-z]/) sec = ""; next }
                    if (sec == "w") { wi++; for (k = 3; k < NF; k++) w[wi, k - 2] = $k; n = wi }
                    if (sec == "s") { si++; sx[si] = $3; sy[si] = $4 }
                    next }
        FNR == 1 { next }
        { t = $1; px[$2] = $3; py[$2] = $4; cnt++
          if (cnt == n) { m = 0
              for (i = 1; i <= n; i++) for (j = 1; j <= n; j++) if (i != j && w[i, j] > 0) {
                  ex = px[i] - px[j] - (sx[i] - sx[j]); ey = py[i] - py[j] - (sy[i] - sy[j])
                  e = sqrt(ex * ex + ey * ey); if (e > m) m = e }
              print t, m; cnt = 0 } }' "$1" FS=, "$2"
}
if want lossy; then
    for l in 0 5 20; do : >"$OUT/lockloss$l.sps"; : >"$OUT/rtloss$l.rms"; : >"$OUT/rtloss$l.drms"; done
    for r in $(seq "$REPEATS"); do
        for l in 0 5 20; do
            set_loss "$l" || die "nft failed (apt-get install nftables)"
            if run_formation config/paper_case.yaml config/gains_paper.yaml sim1 "$STEPSLOSS" 1 0 "$OUT/lockloss$l.$r"; then
                json steps_per_second "$OUT/lockloss$l.$r/summary.json" >>"$OUT/lockloss$l.sps"
                echo "lockloss $l % run $r: $(json steps_per_second "$OUT/lockloss$l.$r/summary.json") steps/s" >&2
            fi
            set_loss 0
        done
    done
    steps=$(awk -v t="$RT_SECONDS" 'BEGIN{printf "%d", t/0.01}')
    for r in $(seq "$REPEATS"); do
        for l in 0 5 20; do
            set_loss "$l" || die "nft failed (apt-get install nftables)"
            run_formation config/paper_case.yaml config/gains_paper.yaml sim1 "$steps" 4 1 "$OUT/rtloss$l.$r"
            ok=$?
            set_loss 0
            [ $ok = 0 ] || continue
            formation_errors config/paper_case.yaml "$OUT/rtloss$l.$r/trajectory.csv" >"$OUT/rtloss$l.$r/errors"
            awk '{s += $2 * $2; n++} END{printf "%.4f\n", sqrt(s / n)}' "$OUT/rtloss$l.$r/errors" >>"$OUT/rtloss$l.rms"
            if [ -f "$OUT/rtloss0.$r/errors" ]; then
                # records on the same time grid (t = k dt), matched by t
                awk 'FNR == NR {c[$1] = $2; next} ($1 in c) {d = $2 - c[$1]; s += d * d; n++}
                     END{if (n) printf "%.4f\n", sqrt(s / n)}' "$OUT/rtloss0.$r/errors" "$OUT/rtloss$l.$r/errors" >>"$OUT/rtloss$l.drms"
            fi
            echo "rtloss $l % run $r: formation error RMS $(tail -n1 "$OUT/rtloss$l.rms") m" >&2
        done
    done
    clean=$(median <"$OUT/lockloss0.sps")
    row "lockstep N=4 (sim1, $STEPSLOSS steps, 1 process per agent), no loss: steps/s" "-" \
        "$(printf '%.0f' "$clean" 2>/dev/null || echo "$clean")" "$(range <"$OUT/lockloss0.sps" | awk -F- '{printf "%.0f-%.0f", $1, $2}')"
    for l in 5 20; do
        m=$(median <"$OUT/lockloss$l.sps")
        frac=$([ "$l" = 5 ] && echo 0.5 || echo 0.25)
        share=$(awk -v m="$m" -v c="$clean" 'BEGIN{ if (m == "n/a" || c == "n/a" || c == 0) print "n/a"; else printf "%.2f", m / c }')
        row "lockstep N=4, $l % of the DDS datagrams dropped: steps/s (share of no loss)" ">= $frac of no loss" \
            "$(printf '%.0f' "$m" 2>/dev/null || echo "$m") ($share, $(met "$share" ">=" "$frac"))" \
            "$(range <"$OUT/lockloss$l.sps" | awk -F- '{printf "%.0f-%.0f", $1, $2}')"
    done
    for l in 0 5 20; do
        label="real time N=4 (sim1, ${RT_SECONDS} s), $l % loss: formation error RMS"
        val="$(median <"$OUT/rtloss$l.rms") m"
        rng="$(range <"$OUT/rtloss$l.rms")"
        if [ "$l" != 0 ]; then
            label="$label, RMS of its difference from the clean run"
            val="$val, $(median <"$OUT/rtloss$l.drms") m"
            rng="$rng, $(range <"$OUT/rtloss$l.drms")"
        fi
        row "$label" "-" "$val" "$rng"
    done
fi

if want sec; then
    rm -rf "$OUT/keystore"
    c_pub="ros_discovery_info,rt/rosout,rt/parameter_events"
    c_sub="ros_discovery_info,rt/parameter_events,rt/clock"
    bash scripts/make_keystore.sh "$OUT/keystore" --agents 4 --agents-per-process 1 \
        --enclave /bench/ping "$c_pub,rt/bench/ping" "$c_sub,rt/bench/pong" \
        --enclave /bench/pong "$c_pub,rt/bench/pong" "$c_sub,rt/bench/ping" 2>/dev/null \
        || die "scripts/make_keystore.sh failed"
    for v in plain secured; do : >"$OUT/sec_rtt_$v.p50"; : >"$OUT/sec_rtt_$v.p99"; : >"$OUT/sec_lock4_$v.sps"; done
    for r in $(seq "$REPEATS"); do
        for v in plain secured; do
            SECURE_KS=""; [ $v = secured ] && SECURE_KS="$OUT/keystore"
            sec_env /bench/pong
            "${SENV[@]}" "$BIN/bench_probe" pong lockstep 2>/dev/null &
            PIDS+=($!)
            sec_env /bench/ping
            "${SENV[@]}" "$BIN/bench_probe" ping lockstep "$SAMPLES" >"$OUT/sec_rtt_$v.$r" 2>&1
            stop_all
            key rtt_p50_us "$OUT/sec_rtt_$v.$r" >>"$OUT/sec_rtt_$v.p50"
            key rtt_p99_us "$OUT/sec_rtt_$v.$r" >>"$OUT/sec_rtt_$v.p99"
            if run_formation config/paper_case.yaml config/gains_paper.yaml sim1 "$STEPS4" 1 0 "$OUT/sec_lock4_$v.$r"; then
                json steps_per_second "$OUT/sec_lock4_$v.$r/summary.json" >>"$OUT/sec_lock4_$v.sps"
            fi
            echo "sec $v run $r: rtt p50 $(key rtt_p50_us "$OUT/sec_rtt_$v.$r") us, p99 $(key rtt_p99_us "$OUT/sec_rtt_$v.$r") us; lockstep N=4 $(tail -n1 "$OUT/sec_lock4_$v.sps") steps/s" >&2
        done
    done
    SECURE_KS=""
    for v in plain secured; do
        row "raw DDS round trip, lockstep command QoS, $v (2 processes, $SAMPLES samples)" "-" \
            "p50 $(median <"$OUT/sec_rtt_$v.p50") us, p99 $(median <"$OUT/sec_rtt_$v.p99") us" \
            "p50 $(range <"$OUT/sec_rtt_$v.p50"), p99 $(range <"$OUT/sec_rtt_$v.p99")"
    done
    for v in plain secured; do
        m=$(median <"$OUT/sec_lock4_$v.sps")
        row "lockstep N=4 (sim1, $STEPS4 steps, 1 process per agent), $v: steps/s" "-" \
            "$(printf '%.0f' "$m" 2>/dev/null || echo "$m")" "$(range <"$OUT/sec_lock4_$v.sps" | awk -F- '{printf "%.0f-%.0f", $1, $2}')"
    done
fi

echo
echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'); load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "Command: scripts/bench_runtime.sh --repeats $REPEATS --steps4 $STEPS4 --steps50 $STEPS50 --steps100 $STEPS100 --rt-seconds $RT_SECONDS --samples $SAMPLES --steps-loss $STEPSLOSS (medians of $REPEATS runs)"
echo
echo "| benchmark | target | median | range over runs |"
echo "|---|---|---|---|"
for r in "${ROWS[@]}"; do echo "$r"; done
