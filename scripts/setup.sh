#!/usr/bin/env bash
# Installs what the build and the tests need on a fresh Debian 12 machine, only when missing:
# BLAS/LAPACK for Clarabel's SDP cones, iproute2 for the private network namespaces of the DDS
# tests, nftables for the packet-loss tests (a rule in the namespace drops DDS datagrams),
# libssl-dev and pkg-config for DDS Security (RustDDS's `security` feature links OpenSSL),
# openssl for scripts/make_keystore.sh, tcpdump and zstd (the MCAP's chunks) for the capture
# check of tests/security.
# Idempotent and quiet when everything is there.
set -euo pipefail

need=()
for pkg in libopenblas-dev libgfortran-12-dev iproute2 util-linux nftables libssl-dev pkg-config \
    openssl tcpdump zstd make; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing ${need[*]}" >&2
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found: install a Rust toolchain (rustup, stable >= 1.88) first" >&2
  exit 1
fi
