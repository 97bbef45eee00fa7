#!/usr/bin/env bash
# Installs what lhd-guard needs on a fresh Debian 12 machine (when missing), then builds every
# program. Safe to run again: it installs nothing that is already there.
#
#   bash scripts/setup.sh            # install + build (debug profile, as the tests use)
#   PROFILE=release bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian packages: LCM (library, lcm-gen, lcm-logger/logplayer, lcm.jar, docs), glib (lcm.pc needs
# it), libclang for bindgen, jchart2d for lcm-spy, Xvfb + imagemagick for the lcm-spy screenshot test,
# the DejaVu font for lhd-eval's plots.
PACKAGES=(liblcm-dev liblcm-bin liblcm-java liblcm-doc libglib2.0-dev libclang-dev
          libjchart2d-java pkg-config xvfb imagemagick fonts-dejavu-core)

missing=()
for p in "${PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if ((${#missing[@]})); then
    echo "setup: installing Debian packages: ${missing[*]}"
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

for tool in cargo java javac lcm-gen lcm-logger lcm-logplayer; do
    command -v "$tool" >/dev/null || { echo "setup: '$tool' not found after install" >&2; exit 1; }
done

# UDP receive buffers. A subscriber that does not ask for a buffer gets net.core.rmem_default
# (212,992 bytes on Debian): Java LCM never asks, so lcm-spy showed LIDAR_POINTS (1.4 MB clouds at
# 10 Hz) at 0.00 Hz; lcm-logger with a URL without recv_buf_size kept 6 of 117 clouds. Measured
# here: a Java subscriber got 0 of 100 clouds with the default, 1 with 2 MiB, 100 with 4 MiB.
# Raised (never lowered) to 8 MiB, and rmem_max (what recv_buf_size may ask) with it, for now and
# for every boot (/etc/sysctl.d/60-lhd-guard.conf). Needs root; otherwise it says what to run.
RMEM_BYTES=8388608
rmem_note=""
for key in net.core.rmem_default net.core.rmem_max; do
    now="$(sysctl -n "$key" 2>/dev/null || echo 0)"
    if [ "$now" -ge "$RMEM_BYTES" ]; then continue; fi
    if [ "$(id -u)" -eq 0 ]; then
        sysctl -q -w "$key=$RMEM_BYTES"
        echo "setup: raised $key from $now to $RMEM_BYTES bytes (UDP receive buffer for 1.4 MB point clouds)"
        rmem_note=1
    elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
        sudo sysctl -q -w "$key=$RMEM_BYTES"
        echo "setup: raised $key from $now to $RMEM_BYTES bytes (sudo)"
        rmem_note=1
    else
        echo "setup: WARNING: $key is $now bytes; lcm-spy and subscribers that do not ask for a" >&2
        echo "setup: larger buffer lose point clouds. As root: sysctl -w $key=$RMEM_BYTES" >&2
    fi
done
if [ -n "$rmem_note" ] && [ -d /etc/sysctl.d ] && [ -w /etc/sysctl.d ]; then
    printf '# lhd-guard (scripts/setup.sh): UDP receive buffers for 1.4 MB point clouds at 10 Hz.\nnet.core.rmem_default = %s\nnet.core.rmem_max = %s\n' \
        "$RMEM_BYTES" "$RMEM_BYTES" > /etc/sysctl.d/60-lhd-guard.conf
    echo "setup: kept for every boot in /etc/sysctl.d/60-lhd-guard.conf"
fi

# A one-off build keeps no incremental caches: they are half of a fresh target/ (about 2 GB of
# 5 GB measured on a clean clone), and a full disk fails the build. Set CARGO_INCREMENTAL=1 to keep them.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
if [ "${PROFILE:-debug}" = release ]; then
    cargo build --workspace --bins --release
else
    cargo build --workspace --bins
fi
echo "setup: done"
