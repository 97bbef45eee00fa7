#!/usr/bin/env bash
# Sets up a fresh machine (scripts/setup.sh) and runs every test of the workspace:
# unit and property tests, conformance tests against lcm-gen, and the system tests in tests/
# that run the real programs over multicast on loopback (each on its own port).
#
#   bash scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."

# Same build settings as setup.sh's, so the tests reuse its build (see setup.sh on incremental).
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
bash scripts/setup.sh

# Doc examples first (nextest does not run them), so the run ends with nextest's summary line.
cargo test --workspace --doc --quiet
if cargo nextest --version >/dev/null 2>&1; then
    # Retries once: system tests share two cores with each other; a retried pass is reported.
    cargo nextest run --workspace --no-fail-fast --retries 1
else
    cargo test --workspace --no-fail-fast
fi
