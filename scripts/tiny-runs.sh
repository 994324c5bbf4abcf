#!/usr/bin/env bash
# Many tiny runs (issue 26): RUNS runs of 1 m each at 5 cm (20 samples a run,
# 2 M samples for the default 100 000), run with each --memory-gb given;
# prints the job's own summary line (peak memory, samples/s) per budget.
#
#   scripts/tiny-runs.sh [RUNS] [MEMORY_GB ...]     (defaults 100000, then 0.5 and 4)
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-100000}
shift || true
BUDGETS=${*:-0.5 4}
cargo build --release --quiet
BIN=${CARGO_TARGET_DIR:-target}/release/trri
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
python3 - "$WORK/tiny.parquet" "$RUNS" <<'PY'
import sys, math
import pyarrow as pa, pyarrow.parquet as pq
path, runs = sys.argv[1], int(sys.argv[2])
n = 20
# A smooth road with a 0.5 mm bump per run: deterministic, plausible.
elev = [0.0005 * math.sin(2 * math.pi * k / n) for k in range(n)]
t = pa.table({
    "run_id": [f"R{i:06d}" for i in range(runs)],
    "left_elev": pa.array([elev] * runs, pa.list_(pa.float32())),
    "right_elev": pa.array([elev] * runs, pa.list_(pa.float32())),
    "dx_m": pa.array([0.05] * runs, pa.float64()),
})
meta = {b"left_elev": b"m"}
t = t.replace_schema_metadata(None)
fields = [f.with_metadata({"unit": "m"}) if f.name.endswith("_elev") else f for f in t.schema]
t = t.cast(pa.schema(fields))
pq.write_table(t, path, row_group_size=65536)
print(f"{path}: {runs} runs of {n} samples, {t.nbytes / 1e6:.1f} MB in memory")
PY
for gb in $BUDGETS; do
    "$BIN" run "$WORK/tiny.parquet" -o "$WORK/out-$gb" --interval 1 --memory-gb "$gb" 2>&1 | grep "^trri run:" | sed "s/^/--memory-gb $gb: /"
done
