#!/usr/bin/env bash
# Starts lcm-spy with lhd-guard's message types.
#
#   scripts/lcm-spy.sh [--lcm-url URL] [other lcm-spy options]
#
# Debian's /usr/bin/lcm-spy does not start on Java 17 (it passes -Xincgc), so this script runs
# lcm.spy.Spy directly. It first (re)builds build/lhd_types.jar from lcmtypes/*.lcm with
# `lcm-gen -j` and `javac` when the jar is missing or older than any definition.
# Without --lcm-url, LCM_DEFAULT_URL or LCM's default udpm://239.255.76.67:7667?ttl=0 is used.
# Java LCM never sets its socket's receive buffer: it gets net.core.rmem_default, which must hold
# a few 1.4 MB point clouds (scripts/setup.sh raises it to 8 MiB as root); the script warns when
# it is below 4 MiB, as LIDAR_POINTS is then shown at 0 Hz.
# Environment: LCM_JAR (default /usr/share/java/lcm.jar), JCHART2D_JAR
# (default /usr/share/java/jchart2d.jar), LHD_TYPES_JAR (default build/lhd_types.jar);
# for tests: LCM_SPY_MAIN (default lcm.spy.Spy) and LCM_SPY_EXTRA_CP (appended to the classpath).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
LCM_JAR="${LCM_JAR:-/usr/share/java/lcm.jar}"
JCHART2D_JAR="${JCHART2D_JAR:-/usr/share/java/jchart2d.jar}"
TYPES_JAR="${LHD_TYPES_JAR:-$ROOT/build/lhd_types.jar}"

url="${LCM_DEFAULT_URL:-}"
args=()
while [ $# -gt 0 ]; do
    case "$1" in
        --lcm-url) url="$2"; shift 2 ;;
        --lcm-url=*) url="${1#--lcm-url=}"; shift ;;
        -l) url="$2"; shift 2 ;;
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) args+=("$1"); shift ;;
    esac
done

for f in "$LCM_JAR" "$JCHART2D_JAR"; do
    [ -f "$f" ] || { echo "lcm-spy.sh: $f not found (apt-get install liblcm-java libjchart2d-java)" >&2; exit 1; }
done
for tool in lcm-gen javac jar java; do
    command -v "$tool" >/dev/null || { echo "lcm-spy.sh: $tool not found" >&2; exit 1; }
done

# Measured: a Java subscriber got 0 of 100 clouds with Debian's 212,992 bytes, 100 with 4 MiB.
RMEM_NEEDED=4194304
rmem="$(cat /proc/sys/net/core/rmem_default 2>/dev/null || echo 0)"
if [ "$rmem" -lt "$RMEM_NEEDED" ]; then
    echo "lcm-spy.sh: WARNING: net.core.rmem_default is $rmem bytes: lcm-spy will show LIDAR_POINTS" >&2
    echo "lcm-spy.sh: at about 0 Hz (its 1.4 MB clouds do not fit). Fix, as root: bash scripts/setup.sh" >&2
    echo "lcm-spy.sh: or sysctl -w net.core.rmem_default=8388608" >&2
fi

stale=0
if [ ! -f "$TYPES_JAR" ]; then
    stale=1
else
    for f in "$ROOT"/lcmtypes/*.lcm; do
        if [ "$f" -nt "$TYPES_JAR" ]; then stale=1; fi
    done
fi
if [ "$stale" = 1 ]; then
    work="$(mktemp -d)"
    trap 'rm -rf "$work"' EXIT
    mkdir -p "$work/src" "$work/classes" "$(dirname "$TYPES_JAR")"
    lcm-gen -j --jpath "$work/src" "$ROOT"/lcmtypes/*.lcm >/dev/null
    find "$work/src" -name '*.java' > "$work/sources"
    javac -nowarn -cp "$LCM_JAR" -d "$work/classes" @"$work/sources"
    jar cf "$TYPES_JAR.tmp" -C "$work/classes" .
    mv "$TYPES_JAR.tmp" "$TYPES_JAR"
    echo "lcm-spy.sh: built $TYPES_JAR" >&2
fi

spy_args=()
if [ -n "$url" ]; then spy_args+=("--lcm-url=$url"); fi
cp="$LCM_JAR:$JCHART2D_JAR:$TYPES_JAR${LCM_SPY_EXTRA_CP:+:$LCM_SPY_EXTRA_CP}"
exec java -Djava.net.preferIPv4Stack=true -cp "$cp" "${LCM_SPY_MAIN:-lcm.spy.Spy}" \
    ${spy_args[@]+"${spy_args[@]}"} ${args[@]+"${args[@]}"}
