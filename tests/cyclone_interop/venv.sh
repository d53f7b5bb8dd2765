# Sourced by the tests that talk Cyclone DDS from Python (tests/cyclone_interop/run.sh,
# tests/foreign_robot/run.sh): `cyclone_venv VENV [PKG==VERSION...]` makes sure VENV is a
# Python venv holding the `cyclonedds` wheel at $CYCLONEDDS_PIN (libddsc bundled) and each
# extra pinned package, installing python3-venv (apt) and the wheels (pip, binary only) when
# missing. Prints what it installs on stderr; returns non-zero when an install fails.
CYCLONEDDS_PIN=11.0.1 # the release pip installs on CPython 3.11 (manylinux wheel, libddsc bundled)

cyclone_venv() {
    local venv="$1" pin name want have
    shift
    # python3 with venv (Debian splits ensurepip into python3-venv)
    if ! command -v python3 >/dev/null || ! python3 -c 'import ensurepip, venv' 2>/dev/null; then
        echo "cyclone_venv: installing python3 python3-venv" >&2
        local sudo=
        [ "$(id -u)" -ne 0 ] && sudo=sudo
        $sudo apt-get update -qq || return 1
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq python3 python3-venv >/dev/null || return 1
    fi
    if [ ! -x "$venv/bin/python" ]; then
        echo "cyclone_venv: creating venv $venv" >&2
        python3 -m venv "$venv" || { echo "cyclone_venv: python3 -m venv $venv failed" >&2; return 1; }
    fi
    for pin in "cyclonedds==$CYCLONEDDS_PIN" "$@"; do
        name="${pin%%==*}"
        want="${pin#*==}"
        have="$("$venv/bin/python" -c "import importlib.metadata as m; print(m.version('$name'))" 2>/dev/null || true)"
        [ "$have" = "$want" ] && continue
        echo "cyclone_venv: installing $pin into $venv" >&2
        "$venv/bin/python" -m pip install -q --disable-pip-version-check --only-binary=:all: "$pin" \
            || { echo "cyclone_venv: pip install $pin failed" >&2; return 1; }
    done
}
