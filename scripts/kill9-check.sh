#!/usr/bin/env bash
# Kills a `trri run` with SIGKILL at N random moments (default 10) and checks
# after each that the output directory holds a complete, verifiable result
# set: the previous one or the new one, never a mix (both files carry the
# same configuration, and `trri info OUTDIR` verifies every file against the
# manifest); then that the next run leaves no debris.
#
#   scripts/kill9-check.sh [KILLS] [LANE_KM]     (needs a release build and python3 with pyarrow)
set -euo pipefail
cd "$(dirname "$0")/.."
kills="${1:-10}"
lane_km="${2:-100}"
bin="${TRRI_BIN:-${CARGO_TARGET_DIR:-$HOME/.cache/trri-target}/release/trri}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin" synth -o "$work/net.parquet" --lane-km "$lane_km" --dx 0.05 >/dev/null 2>&1
python3 - "$work/fleet.toml" <<'PY'
import sys
with open(sys.argv[1], "w") as f:
    for i in range(8):
        f.write(f'[[vehicle]]\nname = "v{i}"\nk1 = {200 + 80 * i}.0\nk2 = 118.0\nc = {4 + 0.5 * i}\nmu = 0.146\nspeeds_kmh = [40, 60, 80, 100]\n\n')
PY
out="$work/out"
job() { "$bin" run "$work/net.parquet" -o "$out" --fleet "$work/fleet.toml" --interval "$1" --overwrite >/dev/null 2>&1; }
state() {  # rows and interval of the current set; fails on a mixed or unverifiable set
    "$bin" info "$out" >/dev/null 2>"$work/info.err" || { echo "NOT VERIFIED: $(cat "$work/info.err")"; return 1; }
    python3 -c "
import json, pyarrow.parquet as pq
a = pq.read_schema('$out/intervals.parquet').metadata[b'trri.config']
b = pq.read_schema('$out/responses.parquet').metadata[b'trri.config']
assert a == b, 'MIXED SET'
print(pq.ParquetFile('$out/intervals.parquet').metadata.num_rows, json.loads(a)['reporting']['interval_m'])"
}
job 100
old="$(state)"
start=$(date +%s.%N); job 25; full=$(python3 -c "print(round($(date +%s.%N) - $start, 2))")
new="$(state)"
echo "full job: ${full} s; sets: [$old] and [$new]"
fail=0
for k in $(seq 1 "$kills"); do
    interval=$([ $((k % 2)) -eq 0 ] && echo 100 || echo 25)
    prior="$(state)"
    at=$(python3 -c "import random; random.seed($k); print(round(random.uniform(0, 1.05 * $full), 3))")
    "$bin" run "$work/net.parquet" -o "$out" --fleet "$work/fleet.toml" --interval "$interval" --overwrite >/dev/null 2>&1 &
    pid=$!
    sleep "$at"
    kill -9 "$pid" 2>/dev/null && killed=yes || killed="no (finished)"
    wait "$pid" 2>/dev/null || true
    now="$(state)" || { fail=1; now="?"; }
    debris=$(find "$out/sets" -maxdepth 1 -mindepth 1 | wc -l)
    verdict=ok
    [ "$now" = "$prior" ] || [ "$now" = "$([ "$interval" = 100 ] && echo "$old" || echo "$new")" ] || { verdict=MIX; fail=1; }
    echo "kill $k at ${at} s (killed: $killed): current set [$now], was [$prior], entries in sets/: $debris — $verdict"
done
job 100
left=$(find "$out/sets" -maxdepth 1 -mindepth 1 | wc -l); tmp=$(find "$out" -maxdepth 1 -name '*.tmp' | wc -l)
echo "after a clean run: $left set(s) in sets/, $tmp temporary files"
[ "$left" -eq 1 ] && [ "$tmp" -eq 0 ] || fail=1
exit $fail
