#!/usr/bin/env bash
# Kills a `trri run` with SIGKILL at N random moments (default 10) and checks
# after each that the output directory holds a complete, verifiable result
# set: the previous one or the new one, never a mix (both files carry the
# same configuration, and `trri info OUTDIR` verifies every file against the
# manifest); then that the next run leaves no debris. The moments are uniform
# over each job's own duration; as many again fall in its last tenth, where
# the files are finished and the set is published.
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
timed() { local t0; t0=$(date +%s.%N); job "$1"; python3 -c "print(round($(date +%s.%N) - $t0, 2))"; }
full100=$(timed 100)
old="$(state)"
full25=$(timed 25)
new="$(state)"
echo "full jobs: ${full25} s (--interval 25: [$new]) and ${full100} s (--interval 100: [$old])"
fail=0
for k in $(seq 1 $((2 * kills))); do
    interval=$([ $((k % 2)) -eq 0 ] && echo 100 || echo 25)
    full=$([ "$interval" = 100 ] && echo "$full100" || echo "$full25")
    prior="$(state)"
    # The first KILLS moments uniform over the job, the rest in its last tenth.
    at=$(python3 -c "import random; random.seed($k); f = $full; print(round(random.uniform(0, 1.02 * f) if $k <= $kills else random.uniform(0.9 * f, 1.02 * f), 3))")
    "$bin" run "$work/net.parquet" -o "$out" --fleet "$work/fleet.toml" --interval "$interval" --overwrite >/dev/null 2>&1 &
    pid=$!
    sleep "$at"
    kill -9 "$pid" 2>/dev/null && killed=yes || killed="no (finished)"
    wait "$pid" 2>/dev/null || true
    now="$(state)" || { fail=1; now="?"; }
    debris=$(find "$out/.trri/sets" "$out/.trri/staging" -maxdepth 1 -mindepth 1 2>/dev/null | wc -l)
    verdict=ok
    [ "$now" = "$prior" ] || [ "$now" = "$([ "$interval" = 100 ] && echo "$old" || echo "$new")" ] || { verdict=MIX; fail=1; }
    echo "kill $k at ${at} s (killed: $killed): current set [$now], was [$prior], entries in .trri/sets and staging: $debris — $verdict"
done
# Kills aimed at the publication itself: the moment the staging set has its
# manifest, or a complete set exists that is not yet current (polled).
for k in $(seq 1 "$kills"); do
    prior="$(state)"
    python3 - "$bin" "$work" "$out" "$k" <<'PY'
import os, signal, subprocess, sys, time
bin, work, out, k = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
interval = "100" if k % 2 == 0 else "25"
p = subprocess.Popen([bin, "run", f"{work}/net.parquet", "-o", out, "--fleet", f"{work}/fleet.toml", "--interval", interval, "--overwrite"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
store = f"{out}/.trri"
sets, staging, moment = f"{store}/sets", f"{store}/staging", None
replaced = f"{store}/replaced"
while p.poll() is None and moment is None:
    current = os.path.basename(os.readlink(f"{store}/current")) if os.path.islink(f"{store}/current") else None
    for name in os.listdir(staging) if os.path.isdir(staging) else []:
        if os.path.exists(f"{staging}/{name}/manifest.json"):
            moment = "manifest written"
    for name in os.listdir(sets) if os.path.isdir(sets) else []:
        # A set that is neither current nor a replaced one kept for readers: renamed in, not yet current.
        if name != current and not os.path.exists(f"{replaced}/{name}"):
            moment = "set complete, not yet current"
    if moment is None:
        time.sleep(0.0002)
if moment:
    p.send_signal(signal.SIGKILL)
p.wait()
print(f"publication kill {k} (--interval {interval}): {moment or 'missed: the job finished first'}")
PY
    now="$(state)" || { fail=1; now="?"; }
    echo "  current set [$now], was [$prior]"
done
# The next run, with no grace period for replaced sets, leaves the current set only.
TRRI_REPLACED_GRACE_S=0 job 100
left=$(find "$out/.trri/sets" -maxdepth 1 -mindepth 1 | wc -l); tmp=$(find "$out/.trri" -maxdepth 1 -name '*.tmp' | wc -l)
staged=$(find "$out/.trri/staging" -maxdepth 1 -mindepth 1 2>/dev/null | wc -l)
echo "after a clean run: $left set(s) in .trri/sets, $staged staging, $tmp temporary links"
[ "$left" -eq 1 ] && [ "$tmp" -eq 0 ] && [ "$staged" -eq 0 ] || fail=1
exit $fail
