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

if [ "${PROFILE:-debug}" = release ]; then
    cargo build --workspace --bins --release
else
    cargo build --workspace --bins
fi
echo "setup: done"
