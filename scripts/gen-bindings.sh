#!/usr/bin/env bash
# Emits C, C++, Python and Java bindings of lcmtypes/*.lcm with upstream lcm-gen:
#
#   scripts/gen-bindings.sh OUTDIR
#
# OUTDIR/c (.c and .h), OUTDIR/cpp (.hpp), OUTDIR/python (package lhd), OUTDIR/java (sources)
# and OUTDIR/java/lhd_types.jar (compiled against /usr/share/java/lcm.jar, or $LCM_JAR).
# Rust types are not emitted here: they are the `lhd-msgs` crate (generated at build time),
# and `cargo run -p lcm-gen --bin lcm-gen-rs -- -o FILE.rs lcmtypes/*.lcm` writes the same code.
set -euo pipefail

if [ $# -ne 1 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
    awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
    [ $# -eq 1 ] && exit 0 || exit 2
fi
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$1"
LCM_JAR="${LCM_JAR:-/usr/share/java/lcm.jar}"
command -v lcm-gen >/dev/null || { echo "gen-bindings.sh: lcm-gen not found (apt-get install liblcm-bin)" >&2; exit 1; }

mkdir -p "$OUT/c" "$OUT/cpp" "$OUT/python" "$OUT/java"
types=("$ROOT"/lcmtypes/*.lcm)
lcm-gen -c --c-cpath "$OUT/c" --c-hpath "$OUT/c" "${types[@]}" >/dev/null
lcm-gen -x --cpp-hpath "$OUT/cpp" "${types[@]}" >/dev/null
lcm-gen -p --ppath "$OUT/python" "${types[@]}" >/dev/null
lcm-gen -j --jpath "$OUT/java" "${types[@]}" >/dev/null
if command -v javac >/dev/null && command -v jar >/dev/null && [ -f "$LCM_JAR" ]; then
    classes="$(mktemp -d)"
    trap 'rm -rf "$classes"' EXIT
    find "$OUT/java" -name '*.java' > "$classes/sources"
    javac -nowarn -cp "$LCM_JAR" -d "$classes" @"$classes/sources"
    jar cf "$OUT/java/lhd_types.jar" -C "$classes" .
else
    echo "gen-bindings.sh: javac/jar or $LCM_JAR missing: Java sources only, no jar" >&2
fi
echo "gen-bindings.sh: C, C++, Python and Java bindings of ${#types[@]} files in $OUT"
