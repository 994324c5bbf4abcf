#!/usr/bin/env python3
"""Writes datasets/demo-network-next-season.parquet: the bundled demo network
one season later, for the README's `trri compare` walk-through.

Deterministic (seeded). What changes, by construction:
  * every run: survey_date one year on; elevations as measured before plus
    0.1 mm of fresh measurement noise (a new survey never repeats exactly);
  * R002-NB-0001 (a smooth run): 1500-1900 m deteriorated (added random roughness,
    as after a winter of frost heave and patching);
  * R003-NB-0001: not surveyed this season (so it is in one season only).

Usage: python3 scripts/next-season.py [IN.parquet] [OUT.parquet]
"""
import math
import random
import sys

import pyarrow as pa
import pyarrow.parquet as pq

src = sys.argv[1] if len(sys.argv) > 1 else "datasets/demo-network.parquet"
dst = sys.argv[2] if len(sys.argv) > 2 else "datasets/demo-network-next-season.parquet"
t = pq.read_table(src)
rows = t.to_pylist()
rng = random.Random(2026)
out = []
for r in rows:
    if r["run_id"] == "R003-NB-0001":
        continue
    dx = r["dx_m"]
    y, m = r["survey_date"].split("-", 1)
    r["survey_date"] = f"{int(y) + 1}-{m}"
    for side in ("left_elev", "right_elev"):
        e = r[side]
        if e is None:
            continue
        e = [v + rng.gauss(0.0, 1e-4) if v is not None else None for v in e]
        if r["run_id"] == "R002-NB-0001":
            # Added roughness over 1500-1900 m: a random walk of slopes (ISO class D-like).
            walk, step = 0.0, math.sqrt((2 * math.pi * 0.1) ** 2 * 1024e-6 / (2 * dx)) * dx
            for k in range(len(e)):
                x = r["start_station_m"] + k * dx
                if 1500.0 <= x < 1900.0 and e[k] is not None:
                    walk += rng.gauss(0.0, step)
                    e[k] += walk
        r[side] = e
    out.append(r)
pq.write_table(pa.Table.from_pylist(out, schema=t.schema), dst, compression="zstd")
print(f"{dst}: {len(out)} runs (one season after {src})")
