#!/usr/bin/env bash
# DDS Security (SROS2) of the formation: only the pilot may steer, nothing readable on the wire.
# Everything DDS runs inside a private network namespace (tests/e2e/run.sh --netns: root,
# `unshare -n`, only lo). Keystores are made by scripts/make_keystore.sh (openssl alone) in
# target/security/. The checks (tests/security/README.md):
#
#  1. lockstep: the secured formation's sim1 trajectory equals the plain one byte for byte;
#  2. capture: tcpdump on lo during both runs; every recorded sample searched for in the
#     captures (check_capture.py): found in the plain one (the control), none in the secured one;
#  3. real time, secured formation, while it runs:
#     - an unauthenticated participant (plain DDS, no security) and one with an identity from
#       another CA see no node and get no parameter answer (graph_probe), while a viewer with an
#       enclave of the keystore sees every node and lists the pilot's parameters;
#     - a plain second pilot and a second pilot with a valid identity but permissions signed by
#       another permissions CA (which grant it /formation/steering) publish steering for 3 s:
#       no agent sees a second steering writer (stats `unexpected_steering_publisher` 0, none of
#       the detection's messages), while the plain control run of the same second pilot is
#       detected by all 4 agents;
#     - a second pilot with the keystore's /intruder enclave (valid identity and permissions
#       without publish on rt/formation/steering) cannot create its steering writer: it exits 1
#       saying so;
#  4. the environment: Enforce with no keystore, a missing enclave or a corrupt permissions
#     file refuses to start, naming the variable and the file;
#  5. Cyclone DDS: the PyPI wheel (target/venv-cyclone, made by tests/cyclone_interop/run.sh)
#     has no DDS Security plugins: a plain participant works, a secured one is refused
#     (cyclone_probe.py). Not run when the venv is missing (said so, not counted).
#
#   tests/security/run.sh        builds the nodes and graph_probe, runs everything; outputs in
#                                target/security/; exit status is the verdict
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HERE="$ROOT/tests/security"
OUT="$ROOT/target/security"
BIN="${FORMATION_BIN_DIR:-$ROOT/target/release}"
SCRIPT="$ROOT/launch_scripts/run_formation.sh"
LOCKSTEP_SECONDS=10
REALTIME_SECONDS=16
die() { echo "security: $*" >&2; echo "security: FAILED"; exit 1; }

if [ "${1:-}" != --inside ]; then
    for t in openssl tcpdump python3; do
        command -v "$t" >/dev/null || die "$t not found (scripts/setup.sh installs it)"
    done
    cd "$ROOT"
    export OPENBLAS_NUM_THREADS=1
    if [ -z "${FORMATION_BIN_DIR:-}" ]; then   # scripts/test.sh has built them and says where
        cargo build --release -q -p agent_node -p pilot_node -p plant_sim
        cargo build --release -q -p formation_e2e --bin graph_probe --bin steering_pub
    fi
    [ -x "$BIN/graph_probe" ] && [ -x "$BIN/steering_pub" ] && [ -x "$BIN/agent_node" ] \
        || die "the node binaries, graph_probe and steering_pub are not all in $BIN"
    rm -rf "$OUT"
    mkdir -p "$OUT"
    # the formation's keystore, with a viewer and an intruder that may not steer
    common_pub="ros_discovery_info,rt/rosout,rt/parameter_events,rt/diagnostics"
    common_sub="ros_discovery_info,rt/parameter_events,rt/clock"
    bash scripts/make_keystore.sh "$OUT/keystore" --agents 4 --agents-per-process 4 \
        --enclave /viewer "ros_discovery_info,rt/rosout,rt/parameter_events,rq/*" \
        "ros_discovery_info,rt/rosout,rt/parameter_events,rt/clock,rr/*" \
        --enclave /intruder "$common_pub,rr/intruder/*Reply" \
        "$common_sub,rq/intruder/*Request,rt/formation/steering_point,rt/formation/pilot/cmd,rt/formation/steering"
    # another keystore (other CAs): a viewer, and an /intruder allowed to steer
    bash scripts/make_keystore.sh "$OUT/rogue" --agents 1 \
        --enclave /viewer "ros_discovery_info,rt/rosout,rt/parameter_events,rq/*" \
        "ros_discovery_info,rt/rosout,rt/parameter_events,rt/clock,rr/*" \
        --enclave /intruder "$common_pub,rr/intruder/*Reply,rt/formation/steering" \
        "$common_sub,rq/intruder/*Request,rt/formation/steering_point,rt/formation/pilot/cmd"
    # forged: the formation's identity for /intruder, the rogue CA's permissions for it
    f="$OUT/forged/enclaves/intruder"
    mkdir -p "$f"
    cp "$OUT/keystore/enclaves/intruder/"{cert.pem,key.pem,identity_ca.cert.pem} "$f/"
    cp "$OUT/rogue/enclaves/intruder/"{permissions.p7s,permissions_ca.cert.pem,governance.p7s} "$f/"
    exec "$ROOT/tests/e2e/run.sh" --netns bash "$0" --inside
fi

# ---- inside the private namespace -------------------------------------------------------
cd "$ROOT"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_DOMAIN_ID ROS_SECURITY_ENABLE ROS_SECURITY_STRATEGY ROS_SECURITY_KEYSTORE ROS_SECURITY_ENCLAVE_OVERRIDE
KS="$OUT/keystore"
fail=0
check() { # description, condition (eval'd)
    if (eval "$2"); then echo "security: ok: $1"; else echo "security: FAIL: $1"; fail=1; fi
}
# ROS 2's security variables, as a command prefix (an external command, so `$!` is the node)
SEC=(env ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce)
count() { grep -c -- "$1" "$2" 2>/dev/null || true; }

# ---- 1, 2: lockstep, plain and secured, captured --------------------------------------------
lockstep() { # name, run_formation arguments...
    local name="$1"; shift
    tcpdump -i lo -U -B 16384 -w "$OUT/$name.pcap" udp 2>"$OUT/$name.tcpdump.log" & local T=$!
    for _ in $(seq 100); do grep -q listening "$OUT/$name.tcpdump.log" && break; sleep 0.05; done
    local t0=$SECONDS
    bash "$SCRIPT" --scenario sim1 --duration "$LOCKSTEP_SECONDS" --agents-per-process 4 \
        --out "$OUT/$name" "$@" >"$OUT/$name.log" 2>&1 || { kill -INT $T; die "$name run failed: $(tail -5 "$OUT/$name.log")"; }
    sleep 0.3
    kill -INT $T; wait $T || true
    echo "security: $name lockstep sim1 ${LOCKSTEP_SECONDS} s: $((SECONDS - t0)) s wall; $(grep -o 'done: .*steps/s)' "$OUT/$name/logs/plant_sim.log"); capture: $(grep 'captured\|dropped' "$OUT/$name.tcpdump.log" | tr '\n' ' ')"
}
lockstep plain
lockstep secured --secure "$KS"
check "secured lockstep sim1 trajectory equals the plain one byte for byte" \
    "cmp -s '$OUT/plain/trajectory.csv' '$OUT/secured/trajectory.csv'"
check "every secured node ran with DDS Security on, Enforce" \
    "[ \$(cat '$OUT'/secured/logs/*.log | grep -c 'DDS Security on (enclave /formation/.*, Enforce)') = 3 ]"
check "no capture dropped packets" "! grep -q '[1-9][0-9]* packets dropped by kernel' '$OUT/plain.tcpdump.log' '$OUT/secured.tcpdump.log'"
topics=(/formation/steering /agent_1/cmd_accel /agent_1/relative_position/agent_2 /formation/steering_point)
check "the plain capture holds the recorded samples (control)" \
    "python3 '$HERE/check_capture.py' '$OUT/plain/run.mcap' '$OUT/plain.pcap' present ${topics[*]} | tee '$OUT/capture_plain.txt' | sed 's/^/  /'; [ \${PIPESTATUS[0]} = 0 ]"
check "the secured capture holds none of them" \
    "python3 '$HERE/check_capture.py' '$OUT/secured/run.mcap' '$OUT/secured.pcap' absent ${topics[*]} | tee '$OUT/capture_secured.txt' | sed 's/^/  /'; [ \${PIPESTATUS[0]} = 0 ]"

# ---- 3: real time, intruders -----------------------------------------------------------------
wait_stepping() { # out dir
    for _ in $(seq 400); do grep -q 'stepping on the wall clock' "$1/logs/plant_sim.log" 2>/dev/null && return 0; sleep 0.05; done
    return 1
}
intruder() { # log, then env prefix...: steering_pub, a second writer on /formation/steering, 3 s
    local log="$1"; shift
    "$@" timeout 20 "$BIN/steering_pub" 3 >"$log" 2>&1
}
published() { grep -o 'published [0-9]* commands' "$1" | grep -o '[0-9]*'; }

# control: the plain formation detects a plain second pilot
R="$OUT/realtime_plain"
bash "$SCRIPT" --scenario sim1 --duration 8 --realtime --agents-per-process 4 --out "$R" >"$R.log" 2>&1 & L=$!
wait_stepping "$R" || die "the plain real-time formation did not start stepping: $(tail -5 "$R.log")"
sleep 1
intruder "$OUT/intruder_plain_vs_plain.log" env || true
wait $L || die "the plain real-time run failed: $(tail -5 "$R.log")"
check "control: all 4 agents of the plain formation detect the plain second writer ($(published "$OUT/intruder_plain_vs_plain.log") commands)" \
    "[ \$(count 'writers publish on the steering topic at once' '$R/logs/agents_1-4.log') = 4 ]"

# the secured formation
S="$OUT/realtime_secured"
bash "$SCRIPT" --scenario sim1 --duration "$REALTIME_SECONDS" --realtime --agents-per-process 4 \
    --out "$S" --secure "$KS" >"$S.log" 2>&1 & L=$!
wait_stepping "$S" || die "the secured real-time formation did not start stepping: $(tail -5 "$S.log")"
sleep 1
PROBE="$BIN/graph_probe"
# the viewer: 6 s of listening, then up to 10 s for the pilot's parameter service and 10 s for
# its answer (in one of 13 runs, 2026-12-25, 5 s and 5 s were not enough: the secured
# handshakes of the viewer with the formation's participants finish at different times)
"${SEC[@]}" ROS_SECURITY_KEYSTORE="$KS" ROS_SECURITY_ENCLAVE_OVERRIDE=/viewer "$PROBE" 6 /pilot >"$OUT/probe_viewer.json" 2>"$OUT/probe_viewer.log" & P1=$!
FORMATION_PROBE_CALL_TIMEOUT=1 "$PROBE" 5 /pilot >"$OUT/probe_plain.json" 2>"$OUT/probe_plain.log" & P2=$!
FORMATION_PROBE_CALL_TIMEOUT=1 "${SEC[@]}" ROS_SECURITY_KEYSTORE="$OUT/rogue" ROS_SECURITY_ENCLAVE_OVERRIDE=/viewer "$PROBE" 5 /pilot >"$OUT/probe_rogue.json" 2>"$OUT/probe_rogue.log" & P3=$!
intruder "$OUT/intruder_plain.log" env || true
intruder "$OUT/intruder_forged.log" "${SEC[@]}" ROS_SECURITY_KEYSTORE="$OUT/forged" ROS_SECURITY_ENCLAVE_OVERRIDE=/intruder || true
set +e
"${SEC[@]}" ROS_SECURITY_KEYSTORE="$KS" ROS_SECURITY_ENCLAVE_OVERRIDE=/intruder timeout 20 "$BIN/steering_pub" 3 \
    >"$OUT/intruder_unpermitted_pub.log" 2>&1
rc_unpermitted_pub=$?
"${SEC[@]}" ROS_SECURITY_KEYSTORE="$KS" ROS_SECURITY_ENCLAVE_OVERRIDE=/intruder timeout 20 "$BIN/pilot_node" --scenario sim1 --realtime --source hold \
    --ros-args -r __node:=intruder >"$OUT/intruder_unpermitted.log" 2>&1
rc_unpermitted=$?
set -e
wait $P1 $P2 $P3 || true
wait $L || die "the secured real-time run failed: $(tail -5 "$S.log")"
agents="$S/logs/agents_1-4.log"
stats() { grep -o "agent $1: stopping; stats .*" "$agents" | grep -o '"counters":{[^}]*}' | grep -o '"unexpected_steering_publisher":[0-9]*' | cut -d: -f2; }
check "the secured real-time run completed" "grep -q '\"completed\": true' '$S/summary.json'"
check "no agent of the secured formation saw a second steering writer (detection messages)" \
    "[ \$(count 'writers publish on the steering topic at once' '$agents') = 0 ]"
check "every agent's stats: unexpected_steering_publisher 0 (or absent) for agents 1-4" \
    "for i in 1 2 3 4; do grep -q \"agent \$i: stopping; stats\" '$agents' || exit 1; v=\$(stats \$i); [ -z \"\$v\" ] || [ \"\$v\" = 0 ] || exit 1; done"
check "the plain second writer published ($(published "$OUT/intruder_plain.log") commands)" \
    "[ \"\$(published '$OUT/intruder_plain.log')\" -gt 100 ]"
check "the forged-permissions second writer was secured and published ($(published "$OUT/intruder_forged.log") commands)" \
    "grep -q 'DDS Security on (enclave /intruder, Enforce)' '$OUT/intruder_forged.log' && [ \"\$(published '$OUT/intruder_forged.log')\" -gt 100 ]"
check "steering_pub with the /intruder enclave (valid, no publish permission on steering) cannot create its writer: exit 1" \
    "[ $rc_unpermitted_pub = 1 ] && grep -q 'not allowed by security: Not allowed to create a DataWriter to topic rt/formation/steering' '$OUT/intruder_unpermitted_pub.log'"
check "a pilot_node with the /intruder enclave (no publish permission) cannot create its steering writer: exit 1, says why" \
    "[ $rc_unpermitted = 1 ] && grep -q 'not allowed by security: Not allowed to create a DataWriter to topic rt/formation/steering' '$OUT/intruder_unpermitted.log'"
# the formation's nodes and /rosout loggers a probe saw, and the pilot's parameters it listed
# (unauthenticated participants do see each other: the probe and the plain second pilot)
jq_nodes() { python3 -c "import json,re,sys; d=json.load(open(sys.argv[1])); f=lambda n: re.fullmatch('/?(agent_[0-9]+|pilot|plant_sim)', n); print(len([n for n in d['nodes'] if f(n)]), len(d['parameters']), len([n for n in d['rosout_loggers'] if f(n)]))" "$1"; }
# when the viewer first heard each logger and got the parameter list (s after it started)
jq_times() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print('heard', ', '.join(f'{k} {v:.1f} s' for k, v in d['rosout_first_heard_s'].items()) or 'none', '; listed after', 'never' if d['parameters_listed_after_s'] is None else f\"{d['parameters_listed_after_s']:.1f} s\")" "$1"; }
check "control: the viewer (an enclave of the keystore) sees the formation's /rosout and lists the pilot's parameters: $(jq_nodes "$OUT/probe_viewer.json" 2>/dev/null) ($(jq_times "$OUT/probe_viewer.json" 2>/dev/null))" \
    "read -r _ p l < <(jq_nodes '$OUT/probe_viewer.json') && [ \$p -gt 0 ] && [ \$l -gt 0 ]"
check "an unauthenticated (plain) participant sees no node, no log, no parameter: $(jq_nodes "$OUT/probe_plain.json" 2>/dev/null)" \
    "[ \"\$(jq_nodes '$OUT/probe_plain.json')\" = '0 0 0' ]"
check "a participant with an identity from another CA sees nothing: $(jq_nodes "$OUT/probe_rogue.json" 2>/dev/null)" \
    "[ \"\$(jq_nodes '$OUT/probe_rogue.json')\" = '0 0 0' ]"

# ---- 4: the environment -----------------------------------------------------------------------
refuse() { # description, expected text, env assignments...
    local what="$1" text="$2"; shift 2
    set +e
    timeout 20 env "$@" "$BIN/agent_node" --agent 1 >"$OUT/refuse.log" 2>&1
    local rc=$?
    set -e
    check "$what: exit 1, message names $text" "[ $rc = 1 ] && grep -qF -- '$text' '$OUT/refuse.log'"
}
sec=(ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce)
refuse "Enforce without ROS_SECURITY_KEYSTORE" "ROS_SECURITY_KEYSTORE is not set" "${sec[@]}"
refuse "Enforce with a missing keystore" "ROS_SECURITY_KEYSTORE=\`$OUT/none\`: no such directory" \
    "${sec[@]}" ROS_SECURITY_KEYSTORE="$OUT/none"
refuse "Enforce with a missing enclave" "$KS/enclaves/formation/agent_9" \
    "${sec[@]}" ROS_SECURITY_KEYSTORE="$KS" ROS_SECURITY_ENCLAVE_OVERRIDE=/formation/agent_9
cp -r "$KS/enclaves/formation/agents_1-4" "$OUT/keystore/enclaves/corrupt"
echo garbage >"$OUT/keystore/enclaves/corrupt/permissions.p7s"
refuse "Enforce with a corrupt permissions file" "$KS/enclaves/corrupt" \
    "${sec[@]}" ROS_SECURITY_KEYSTORE="$KS" ROS_SECURITY_ENCLAVE_OVERRIDE=/corrupt
refuse "ROS_SECURITY_ENABLE with a value rcl would read as false" "ROS_SECURITY_ENABLE=\`1\`" \
    ROS_SECURITY_ENABLE=1

# ---- 5: Cyclone DDS (the PyPI wheel of tests/cyclone_interop) and DDS Security ------------------
# the wheel ships libddsc without the security plugins (libdds_security_auth/ac/crypto), so no
# Cyclone participant can join the secured domain and the interop check runs plain only; this
# asserts that fact (README), so a wheel with the plugins fails here and asks for a secured check
VENV="${CYCLONE_VENV:-$ROOT/target/venv-cyclone}"
if [ -x "$VENV/bin/python" ]; then
    "$VENV/bin/python" "$HERE/cyclone_probe.py" "$KS/enclaves/viewer" >"$OUT/cyclone_probe.txt" 2>&1 || true
    sed 's/^/  /' "$OUT/cyclone_probe.txt"
    check "Cyclone wheel: a plain participant works (control), a secured one is refused (no security plugins)" \
        "grep -q 'plain participant ok' '$OUT/cyclone_probe.txt' && grep -q 'secured participant refused' '$OUT/cyclone_probe.txt'"
else
    echo "security: NOT RUN (not counted): the Cyclone wheel probe (no $VENV; tests/cyclone_interop/run.sh makes it)"
fi

if [ $fail = 0 ]; then echo "security: all checks passed"; else echo "security: FAILED"; exit 1; fi
