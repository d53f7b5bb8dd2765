#!/usr/bin/env bash
# Makes a DDS Security (SROS2-layout) keystore for one formation with openssl alone (the ROS 2
# tooling, `ros2 security`, is not needed):
#
#   scripts/make_keystore.sh KEYSTORE [--agents N] [--agents-per-process K] [--namespace /NS]
#       [--enclave NAME PUB SUB]...
#
#   KEYSTORE/public/{identity_ca,permissions_ca}.cert.pem    the two CAs' certificates
#   KEYSTORE/private/{identity_ca,permissions_ca}.key.pem    their keys (keep them off robots)
#   KEYSTORE/enclaves/governance.{xml,p7s}                   the domain's rules, signed
#   KEYSTORE/enclaves/formation/<process>/                   one enclave per DDS participant:
#       cert.pem key.pem identity_ca.cert.pem permissions_ca.cert.pem governance.p7s
#       permissions.xml permissions.p7s   (rmw_dds_common's file names)
#
# The enclaves are the processes of launch_scripts/run_formation.sh --agents-per-process K for a
# formation of N agents (default 4 and 1): /formation/plant_sim, /formation/pilot, and
# /formation/agent_<i> or /formation/agents_<a>-<b> (a process hosting several agents is one DDS
# participant, so one enclave for all of them). Each enclave may publish and subscribe only the
# topics its process uses, as DDS topic names (`rt/` + the ROS name; services `rq/.../*Request`
# and `rr/.../*Reply`); only /formation/pilot may publish rt/formation/steering.
# --namespace /NS: the formation runs in /NS (run_formation.sh --namespace), so its relative
# topic names are /NS/agent_<i>/..., /NS/formation/... (the global ones stay).
# --enclave NAME PUB SUB (repeatable): one more enclave, e.g. a viewer or a test's participant,
# with comma-separated DDS topic patterns (fnmatch globs; `-` for none) it may publish and
# subscribe to.
#
# Governance (as `ros2 security create_keystore` writes it): no unauthenticated participants,
# join access control on, discovery and liveliness encrypted, RTPS messages signed, and every
# topic read- and write-access controlled with data and metadata encrypted.
# Identity keys are EC P-256, unencrypted PKCS#8 (RustDDS reads no password-protected key).
set -euo pipefail
die() { echo "make_keystore: $*" >&2; exit 2; }
command -v openssl >/dev/null || die "openssl not found (apt-get install openssl)"

KS="${1:-}"
[ -n "$KS" ] && [ "${KS#-}" = "$KS" ] || die "usage: make_keystore.sh KEYSTORE [--agents N] [--agents-per-process K] [--namespace /NS] [--enclave NAME PUB SUB]..."
shift
N=4
K=1
NS=""
EXTRA=()
while [ $# -gt 0 ]; do
    case "$1" in
        --agents) N="${2:?--agents needs a number}"; shift 2 ;;
        --agents-per-process) K="${2:?--agents-per-process needs a number}"; shift 2 ;;
        --namespace) NS="${2:?--namespace needs /NS}"; shift 2 ;;
        --enclave) [ $# -ge 4 ] || die "--enclave needs NAME PUB SUB"; EXTRA+=("$2" "$3" "$4"); shift 4 ;;
        *) die "unknown argument \`$1\`" ;;
    esac
done
[[ "$N" =~ ^[1-9][0-9]*$ ]] || die "--agents must be a positive integer, got \`$N\`"
[[ "$K" =~ ^[1-9][0-9]*$ ]] || die "--agents-per-process must be a positive integer, got \`$K\`"
if [ -n "$NS" ]; then
    [[ "$NS" =~ ^(/[A-Za-z_][A-Za-z0-9_]*)+$ ]] || die "--namespace must be absolute (/name), got \`$NS\`"
fi
# DDS topic-name prefix of the formation's relative names: rt/agent_1/... or rt/NS/agent_1/...
P="${NS#/}"
P="${P:+$P/}"

mkdir -p "$KS/public" "$KS/private" "$KS/enclaves"
chmod 700 "$KS/private"
KS="$(cd "$KS" && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

ca() { # name
    [ -f "$KS/private/$1.key.pem" ] && return 0
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -sha256 \
        -keyout "$KS/private/$1.key.pem" -out "$KS/public/$1.cert.pem" -days 3650 \
        -subj "/CN=formation_$1" >/dev/null 2>&1
}
ca identity_ca
ca permissions_ca

sign() { # in out
    openssl smime -sign -text -in "$1" -out "$2" -signer "$KS/public/permissions_ca.cert.pem" \
        -inkey "$KS/private/permissions_ca.key.pem"
}

cat >"$KS/enclaves/governance.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range><min>0</min><max>232</max></id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign "$KS/enclaves/governance.xml" "$KS/enclaves/governance.p7s"

topics_xml() { # comma-separated patterns
    local t
    [ "$1" = - ] && return 0
    IFS=, read -r -a ts <<<"$1"
    for t in "${ts[@]}"; do echo "          <topic>$t</topic>"; done
}

enclave() { # name (/a/b) publish-patterns subscribe-patterns
    local name="$1" pub="$2" sub="$3" dir
    [[ "$name" =~ ^(/[A-Za-z0-9_.-]+)+$ ]] || die "enclave name must be absolute (/a/b), got \`$name\`"
    dir="$KS/enclaves${name}"
    mkdir -p "$dir"
    openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -sha256 \
        -keyout "$dir/key.pem" -out "$tmp/req.pem" -subj "/CN=${name//\//\\/}" >/dev/null 2>&1
    openssl x509 -req -in "$tmp/req.pem" -CA "$KS/public/identity_ca.cert.pem" \
        -CAkey "$KS/private/identity_ca.key.pem" -set_serial "0x$(openssl rand -hex 8)" \
        -days 3650 -sha256 -out "$dir/cert.pem" 2>/dev/null
    chmod 600 "$dir/key.pem"
    cp "$KS/public/identity_ca.cert.pem" "$KS/public/permissions_ca.cert.pem" "$dir/"
    cp "$KS/enclaves/governance.p7s" "$dir/"
    {
        cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$name">
      <subject_name>CN=$name</subject_name>
      <validity>
        <not_before>$(date -u +%Y-%m-%dT%H:%M:%S -d '-1 day')</not_before>
        <not_after>$(date -u +%Y-%m-%dT%H:%M:%S -d '+10 years')</not_after>
      </validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
EOF
        if [ "$pub" != - ]; then
            echo "        <publish>"; echo "          <topics>"
            topics_xml "$pub" | sed 's/^/  /'
            echo "          </topics>"; echo "        </publish>"
        fi
        if [ "$sub" != - ]; then
            echo "        <subscribe>"; echo "          <topics>"
            topics_xml "$sub" | sed 's/^/  /'
            echo "          </topics>"; echo "        </subscribe>"
        fi
        cat <<EOF
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
    } >"$dir/permissions.xml"
    sign "$dir/permissions.xml" "$dir/permissions.p7s"
}

# what every node of ours uses: ros2-client's graph topic, /rosout, /parameter_events,
# /diagnostics, /clock (use_sim_time), and its parameter services (server side)
common_pub="ros_discovery_info,rt/rosout,rt/parameter_events,rt/diagnostics"
common_sub="ros_discovery_info,rt/parameter_events,rt/clock"
services() { # node names...: server side of the parameter services of these nodes
    local n pub="" sub=""
    for n in "$@"; do
        pub+=",rr/${P}$n/*Reply"; sub+=",rq/${P}$n/*Request"
    done
    SVC_PUB="$pub"; SVC_SUB="$sub"
}

# plant_sim: the sensors, the ground truth, the viewers' topics, /clock and /tf; it reads every
# command, and the steering broadcast (recorded)
services plant_sim
pub="$common_pub$SVC_PUB,rt/${P}agent_*/relative_position/agent_*,rt/${P}agent_*/odom"
pub+=",rt/${P}formation/steering_point,rt/${P}formation/markers,rt/clock,rt/tf"
sub="$common_sub$SVC_SUB,rt/${P}agent_*/cmd_accel,rt/${P}formation/steering"
enclave /formation/plant_sim "$pub" "$sub"

# the pilot: the only one that may publish the steering broadcast
services pilot
enclave /formation/pilot "$common_pub$SVC_PUB,rt/${P}formation/steering" \
    "$common_sub$SVC_SUB,rt/${P}formation/steering_point,rt/${P}formation/pilot/cmd,rt/${P}agent_*/pose"

# agent processes, K agents each: their own measurements in, their own commands out
a=1
while [ "$a" -le "$N" ]; do
    b=$(( a + K - 1 )); [ "$b" -gt "$N" ] && b=$N
    if [ "$a" -eq "$b" ]; then name="agent_$a"; else name="agents_$a-$b"; fi
    names=(); pub="$common_pub"; sub="$common_sub,rt/${P}formation/steering"
    for ((i = a; i <= b; i++)); do
        names+=("agent_$i")
        pub+=",rt/${P}agent_$i/cmd_accel,rt/${P}agent_$i/cmd_vel"
        sub+=",rt/${P}agent_$i/relative_position/agent_*,rt/${P}agent_*/odom,rt/${P}agent_*/pose"
    done
    services "${names[@]}"
    enclave "/formation/$name" "$pub$SVC_PUB" "$sub$SVC_SUB"
    a=$(( b + 1 ))
done

i=0
while [ $i -lt ${#EXTRA[@]} ]; do
    enclave "${EXTRA[$i]}" "${EXTRA[$((i + 1))]}" "${EXTRA[$((i + 2))]}"
    i=$(( i + 3 ))
done
echo "make_keystore: $KS (enclaves: $(cd "$KS/enclaves" && find . -name cert.pem | sed 's|^\.||; s|/cert.pem$||' | sort | tr '\n' ' '))" >&2
