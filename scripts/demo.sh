#!/usr/bin/env bash
# Sets up a fresh machine (scripts/setup.sh) and runs the whole system on the default scenario:
# both publishers, both detectors and the logger, each its own process on a private multicast
# port, with a live line per detector and a summary against the truth. (The hot libraries are
# optimised in the default build too, so the demo shares the tests' build.)
#
#   bash scripts/demo.sh                 # 60 s
#   bash scripts/demo.sh --duration 0    # until Ctrl-C
#   bash scripts/demo.sh --scenario config/scenarios/wall_left.toml
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec target/debug/lhd-launch "$@"
