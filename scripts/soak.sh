#!/usr/bin/env bash
# Soak benchmark (a benchmark, not a test of the test command): a real-time formation of N = 20
# (scripts/gen_swarm_formation.py: 4 clusters of 5, gains synthesised for it by synth_tool)
# at 100 Hz for --seconds (default 600) of wall time, 4 agent processes of 5, in a private
# network namespace. Every 10 s the resident memory (VmRSS) of every process is sampled into
# <out>/rss.tsv. At the end it prints, per process, the resident memory after the first minute
# and at the end and its growth, and every counter of the run that is not zero (plant_sim's
# summary.json and each agent's exit stats). "After the first minute" is the highest sample of
# the second minute (60 to 120 s), "at the end" the highest of the minute before the last 10 s
# (in those the nodes stop: timeouts logged, plant_sim draws its figures): plant_sim's memory
# drops for a moment when a recording file is finished, and a single sample taken then would
# make any later one look like growth.
#
# Verdict (exit status 0 when both hold): resident memory flat (growth after the first minute
# under 1 % for every process), and no fault counted: at the end every counter is 0 but the
# start-up ones (no_steering_yet, no_command_yet, repeated_measurement,
# repeated_steering_point) and viewer_writes_without_subscriber. An agent's counters are taken
# as of its last input (`counters_at_last_input` of its exit stats): the sensor and steering
# timeouts it counts once the plant has stopped are the end of the run (both are printed).
#
# The recording is split into files of 60 s (plant_sim --record-split 60, as a long ros2 bag
# record is split with --max-bag-duration): one indexed MCAP file holds an index per chunk in
# memory until it is finished, which grows with the run. --plant-args replaces that default.
#
#   scripts/soak.sh [--seconds S] [--out DIR] [--plant-args "..."] [--rt-priority P]
#   (--plant-args e.g. "--record false"; --rt-priority P: every node under SCHED_FIFO at P,
#   run_formation.sh --rt-priority)
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
SECONDS_RUN=600
OUT="$ROOT/target/soak"
PLANT_ARGS="--record-split 60"
RT_PRIORITY=0
while [ $# -gt 0 ]; do
    case "$1" in
        --seconds) SECONDS_RUN="${2:?}"; shift 2 ;;
        --out) OUT="${2:?}"; shift 2 ;;
        --plant-args) PLANT_ARGS="${2?}"; shift 2 ;;
        --rt-priority) RT_PRIORITY="${2:?}"; shift 2 ;;
        -h|--help) sed -n '2,/^[^#]/p' "$0" | grep '^#' | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "soak: unknown argument \`$1\`" >&2; exit 2 ;;
    esac
done
export OPENBLAS_NUM_THREADS=1
if [ "${FORMATION_E2E_IN_NETNS:-}" != 1 ]; then
    cargo build --release -q -p agent_node -p pilot_node -p plant_sim -p synth_tool || exit 2
    rm -rf "$OUT"; mkdir -p "$OUT"
    python3 scripts/gen_swarm_formation.py --clusters 4 --size 5 --radius 8 --duration "$SECONDS_RUN" \
        >"$OUT/swarm20.yaml" || exit 2
    ./target/release/synth_tool synth --config "$OUT/swarm20.yaml" --out "$OUT/gains_swarm20.yaml" \
        --quiet || exit 2
    exec tests/e2e/run.sh --netns "$0" --seconds "$SECONDS_RUN" --out "$OUT" --plant-args "$PLANT_ARGS" \
        --rt-priority "$RT_PRIORITY"
fi

launch_scripts/run_formation.sh --config "$OUT/swarm20.yaml" --gains "$OUT/gains_swarm20.yaml" \
    --scenario converge --realtime --agents-per-process 5 --out "$OUT/run" --plant-args "$PLANT_ARGS" \
    --rt-priority "$RT_PRIORITY" >"$OUT/launch.log" 2>&1 &
L=$!
: >"$OUT/rss.tsv"; : >"$OUT/steal.tsv"
t0=$SECONDS
while kill -0 "$L" 2>/dev/null; do
    if [ -f "$OUT/run/logs/pids" ]; then
        while read -r name pid; do
            rss=$(awk '/^VmRSS:/{print $2}' "/proc/$pid/status" 2>/dev/null)
            [ -n "$rss" ] && printf '%s\t%s\t%s\n' "$((SECONDS - t0))" "$name" "$rss" >>"$OUT/rss.tsv"
        done <"$OUT/run/logs/pids"
        # the VM's steal time (jiffies, all CPUs; /proc/stat): a pause of the whole machine
        # shows here, as against a fault of the nodes
        printf '%s\t%s\n' "$((SECONDS - t0))" "$(awk '/^cpu /{print $9}' /proc/stat)" >>"$OUT/steal.tsv"
    fi
    for _ in $(seq 100); do kill -0 "$L" 2>/dev/null || break; sleep 0.1; done
done
wait "$L"
status=$?
[ $status -eq 0 ] || { echo "soak: the run failed (status $status):" >&2; tail -n 20 "$OUT/launch.log" >&2; exit 1; }

echo "Soak: N = 20 real time at 100 Hz for $SECONDS_RUN s (4 agent processes of 5), $(nproc) cores, load average at the end $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| process | RSS after the first minute (max of 60-120 s) | RSS at the end (max of the minute before the last 10 s) | growth |"
echo "|---|---|---|---|"
flat=1
end=$(awk -F'\t' '$1>e{e=$1} END{print e+0}' "$OUT/rss.tsv")
for name in $(cut -f2 "$OUT/rss.tsv" | sort -u); do
    read -r first last < <(awk -F'\t' -v n="$name" -v e="$end" '$2==n && $1>=60 && $1<120 && $3>f {f=$3}
        $2==n && $1>e-70 && $1<=e-10 && $3>l {l=$3} END{print f+0, l+0}' "$OUT/rss.tsv")
    g=$(awk -v a="$first" -v b="$last" 'BEGIN{ if (a>0) printf "%.2f", 100*(b-a)/a; else print "n/a" }')
    echo "| $name | $((first / 1024)) MiB ($first kB) | $((last / 1024)) MiB ($last kB) | $g % |"
    awk -v g="$g" 'BEGIN{exit !(g != "n/a" && g < 1)}' || flat=0
done
echo
allowed='^(no_steering_yet|no_command_yet|repeated_measurement|repeated_steering_point|viewer_writes_without_subscriber)$'
bad=0
echo "Counters (nonzero):"
# summary.json is pretty-printed: its counters span lines (a grep per line found none, so the
# plant's counters were not checked before 2026-12-25)
plant=$(tr -d '\n' <"$OUT/run/summary.json" | grep -o '"counters": *{[^}]*}' | sed 's/"counters": *//; s/  */ /g')
echo "- plant_sim: $plant"
for kv in $(echo "$plant" | tr -d '{} "' | tr ',' ' '); do
    k=${kv%%:*}; [[ "$k" =~ $allowed ]] || bad=1
done
# each overrun is logged since 2026-12-25 (at most one line per second): when they happened
if grep -q 'tick of step .* late' "$OUT/run/logs/plant_sim.log" 2>/dev/null; then
    echo "- plant_sim's overruns logged (at most one line per second):"
    grep 'tick of step .* late' "$OUT/run/logs/plant_sim.log" | head -n 20 | sed 's/^/    /'
fi
for f in "$OUT"/run/logs/agents_*.log "$OUT/run/logs/pilot.log"; do
    # an agent's verdict counts what it had counted at its last input: the sensor and steering
    # timeouts after it are the silence once the plant and the pilot stopped (both printed)
    while read -r line; do
        echo "- $(basename "$f" .log): ${line#stopping; stats }"
        c=$(echo "$line" | grep -o '"counters_at_last_input":{[^}]*}' | sed 's/"counters_at_last_input"://')
        [ -n "$c" ] || c=$(echo "$line" | grep -o '"counters":{[^}]*}' | sed 's/"counters"://')
        for kv in $(echo "$c" | tr -d '{} "' | tr ',' ' '); do
            k=${kv%%:*}; [ -n "$k" ] && { [[ "$k" =~ $allowed ]] || echo "$k" >>"$OUT/unexpected"; }
        done
    done < <(grep -o 'stopping; stats .*' "$f")
done
[ -s "$OUT/unexpected" ] && bad=1
echo
echo "the VM's steal time: $(awk -F'\t' 'NR>1 && $2-p>m {m=$2-p; at=$1} {p=$2} END{printf "at most %d jiffies (%s per CPU and s, %s CPUs) in a 10 s sample, at %s s", m+0, "'"$(getconf CLK_TCK)"'", "'"$(nproc)"'", at+0}' "$OUT/steal.tsv")"
if [ -f "$OUT/run/summary.json" ]; then
    echo "loop latency (plant_sim's command_latency): $(tr -d '\n' <"$OUT/run/summary.json" | grep -o '"command_latency": *{[^}]*}' | sed 's/"command_latency": *//; s/  */ /g')"
fi
echo "final formation error: $(grep -o '"final_formation_error": *[-0-9.e]*' "$OUT/run/summary.json" | sed 's/.*: *//') m"
if [ $flat = 1 ] && [ $bad = 0 ]; then
    echo "soak: passed (resident memory flat, no fault counter)"
    exit 0
fi
echo "soak: FAILED (memory flat: $flat; unexpected counters: $(sort -u "$OUT/unexpected" 2>/dev/null | tr '\n' ' '))"
exit 1
