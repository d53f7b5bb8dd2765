#!/usr/bin/env bash
# Stall injector: stops the formation's node processes (agent_node, plant_sim, pilot_node,
# wherever they run on this machine) now and then with SIGSTOP, as a loaded machine or a VM's
# steal time does, and continues them with SIGCONT. Each stall takes every node at once (a VM
# stall) or one node chosen at random (a descheduled process), half the time each.
#
# A development tool, not a test of the test command: run it beside real-time tests to check
# that their assertions attribute stalls (brake episodes, sensor gaps, rewinds) instead of
# charging them to the injected fault, e.g.
#
#   tests/e2e/stall_inject.sh & S=$!
#   cargo test --release -p formation_e2e --test faults --test e2e --test loss --test multihost
#   kill $S
#
#   tests/e2e/stall_inject.sh [--every MIN MAX] [--for MIN MAX] [--log FILE]
#     --every  seconds between stalls, uniform in [MIN, MAX] (default 1.5 4)
#     --for    length of a stall in seconds, uniform in [MIN, MAX] (default 0.06 0.15; the
#              stalls this VM shows are 60-80 ms, README "Machine stalls")
#     --log    one line per stall: time, what was stopped, how long (default target/stalls.log)
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
EVERY=(1.5 4) FOR=(0.06 0.15) LOG="$ROOT/target/stalls.log"
while [ $# -gt 0 ]; do
    case "$1" in
        --every) EVERY=("${2:?}" "${3:?}"); shift 3 ;;
        --for) FOR=("${2:?}" "${3:?}"); shift 3 ;;
        --log) LOG="${2:?}"; shift 2 ;;
        -h|--help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "stall_inject: unknown argument \`$1\` (see --help)" >&2; exit 2 ;;
    esac
done
uniform() { awk -v a="$1" -v b="$2" -v s="$RANDOM" 'BEGIN { srand(s); printf "%.3f", a + (b - a) * rand() }'; }
mkdir -p "$(dirname "$LOG")" && : >"$LOG" || { echo "stall_inject: cannot write $LOG" >&2; exit 2; }
stopped=""
trap '[ -n "$stopped" ] && kill -CONT $stopped 2>/dev/null; exit 0' INT TERM
while true; do
    sleep "$(uniform "${EVERY[@]}")"
    pids=$(pgrep -x 'agent_node|plant_sim|pilot_node' | tr '\n' ' ')
    [ -z "$pids" ] && continue
    d=$(uniform "${FOR[@]}")
    if [ $((RANDOM % 2)) = 0 ]; then
        stopped=$pids what=all
    else
        stopped=$(echo $pids | tr ' ' '\n' | shuf -n1) what=$(ps -o comm= -p "$stopped")
    fi
    kill -STOP $stopped 2>/dev/null
    sleep "$d"
    kill -CONT $stopped 2>/dev/null
    stopped=""
    echo "$(date +%T.%N | cut -c1-12) stopped ${what:-?} for ${d} s" >>"$LOG"
done
