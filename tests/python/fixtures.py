"""Writes test inventories with pyarrow (an independent Parquet writer).

usage: python3 fixtures.py OUTDIR

Profiles are deterministic pseudo-random walks (class C roughness) in mm.
Every file's purpose is in its name; see tests/integration/cli.rs.
"""
import json
import math
import random
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

DX = 0.25  # m


def walk(n, seed, sigma_mm=0.9):
    rng = random.Random(seed)
    y, out = 0.0, []
    for _ in range(n):
        y += rng.gauss(0.0, sigma_mm)
        out.append(y)
    return out


def runs():
    """(run_id, route, n, left_mm, right_mm)"""
    out = []
    for k, n in enumerate([2001, 1601, 1201]):  # 500 m, 400 m, 300 m at 0.25 m
        out.append((f"run-{k}", f"R{k % 2}", n, walk(n, 10 + k), walk(n, 100 + k)))
    return out


def elev_field(name, unit, item=pa.float64(), nested=True):
    meta = {"unit": unit} if unit else None
    t = pa.list_(pa.field("item", item)) if nested else item
    return pa.field(name, t, metadata=meta)


def wide_table(rs, unit="mm", scale=1.0, dx=DX):
    schema = pa.schema([
        pa.field("run_id", pa.string()),
        pa.field("route", pa.string()),
        pa.field("start_station_m", pa.float64()),
        pa.field("dx_m", pa.float64()),
        elev_field("left_elev", unit),
        elev_field("right_elev", unit),
    ])
    return pa.table({
        "run_id": [r[0] for r in rs],
        "route": [r[1] for r in rs],
        "start_station_m": [1000.0 * i for i, _ in enumerate(rs)],
        "dx_m": [dx] * len(rs),
        "left_elev": [[v * scale for v in r[3]] for r in rs],
        "right_elev": [[v * scale for v in r[4]] for r in rs],
    }, schema=schema)


def long_table(rs, shuffle=True):
    rng = random.Random(5)
    ids, routes, st, le, ri = [], [], [], [], []
    for i, r in enumerate(rs):
        order = list(range(r[2]))
        if shuffle:
            rng.shuffle(order)  # rows unsorted within a run: the reader sorts them
        for j in order:
            ids.append(r[0]); routes.append(r[1]); st.append(1000.0 * i + j * DX)
            le.append(r[3][j]); ri.append(r[4][j])
    schema = pa.schema([
        pa.field("run_id", pa.string()), pa.field("route", pa.string()), pa.field("station_m", pa.float64()),
        elev_field("left_elev", "mm", nested=False), elev_field("right_elev", "mm", nested=False),
    ])
    return pa.table({"run_id": ids, "route": routes, "station_m": st, "left_elev": le, "right_elev": ri}, schema=schema)


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rs = runs()
    pq.write_table(wide_table(rs), out / "wide.parquet")
    pq.write_table(wide_table(rs, unit="m", scale=1e-3), out / "wide_m.parquet")
    pq.write_table(long_table(rs), out / "long.parquet")
    # The same run ids on other routes (duplicates across inventories), and a float passthrough column.
    t = wide_table(rs)
    t = t.set_column(1, "route", pa.array([f"Q{k}" for k in range(len(rs))]))
    t = t.append_column("district_code", pa.array([1.5 * k for k in range(len(rs))], pa.float64()))
    pq.write_table(t, out / "wide_rerouted.parquet")
    # Irregular stations in the wide layout: station_m lists, no dx_m.
    t = wide_table(rs[:1])
    st = [j * DX for j in range(rs[0][2])]
    t = t.drop(["dx_m"]).append_column("station_m", pa.array([st], pa.list_(pa.float64())))
    pq.write_table(t, out / "irregular.parquet")

    # One bad run among good ones: right path one sample short.
    bad = list(rs)
    bad.append(("bad-lengths", "R9", 1001, walk(1001, 7), walk(1000, 8)))
    pq.write_table(wide_table(bad), out / "bad_lengths.parquet")
    # dx <= 0 for one run.
    t = wide_table(rs)
    t = t.set_column(t.schema.get_field_index("dx_m"), "dx_m", pa.array([DX, -0.25, DX]))
    pq.write_table(t, out / "bad_dx.parquet")
    # All-NaN run.
    t = wide_table(rs[:2])
    lefts = t.column("left_elev").to_pylist(); rights = t.column("right_elev").to_pylist()
    lefts[1] = [float("nan")] * len(lefts[1]); rights[1] = [None] * len(rights[1])
    t = t.set_column(4, t.schema.field("left_elev"), pa.array(lefts, t.schema.field("left_elev").type))
    t = t.set_column(5, t.schema.field("right_elev"), pa.array(rights, t.schema.field("right_elev").type))
    pq.write_table(t, out / "all_nan.parquet")
    # Decreasing station inside a list column.
    t = wide_table(rs[:1]).drop(["dx_m"])
    st = [j * DX for j in range(rs[0][2])]
    st[500], st[501] = st[501], st[500]
    pq.write_table(t.append_column("station_m", pa.array([st], pa.list_(pa.float64()))), out / "decreasing_stations.parquet")
    # Duplicate station in the long layout.
    t = long_table(rs[:1], shuffle=False).to_pydict()
    t["station_m"][10] = t["station_m"][9]
    pq.write_table(pa.table(t, schema=long_table(rs[:1]).schema), out / "duplicate_stations_long.parquet")
    # Long layout with a one-row run beside a good one.
    t = long_table(rs[:1], shuffle=False).to_pydict()
    for k in t:
        t[k].append({"run_id": "lonely", "route": "R0", "station_m": 0.0, "left_elev": 1.0, "right_elev": 1.0}[k])
    pq.write_table(pa.table(t, schema=long_table(rs[:1]).schema), out / "long_one_row.parquet")
    # One wheel path entirely missing: the other is still computed.
    t = wide_table(rs[:1])
    lefts = [[None] * rs[0][2]]
    t = t.set_column(4, t.schema.field("left_elev"), pa.array(lefts, t.schema.field("left_elev").type))
    pq.write_table(t, out / "one_path_missing.parquet")
    # A passthrough column whose name the results use.
    t = wide_table(rs[:1])
    pq.write_table(t.append_column("status", pa.array(["surveyed"])), out / "clashing_column.parquet")
    # Elevations far beyond any road (mm data labelled m), beside a good run.
    pq.write_table(wide_table([rs[0], ("implausible", "R0", 1001, [v * 1e7 + 1e4 for v in walk(1001, 3)], [v * 1e7 + 1e4 for v in walk(1001, 4)])], unit="m", scale=1.0), out / "implausible.parquet")
    # Units: unknown and missing.
    pq.write_table(wide_table(rs[:1], unit="furlong"), out / "bad_unit.parquet")
    pq.write_table(wide_table(rs[:1], unit=None), out / "no_unit.parquet")
    # Wrong columns.
    pq.write_table(pa.table({"run_id": ["a"], "elevation": [1.0]}), out / "missing_columns.parquet")
    pq.write_table(pa.table({"id": ["a"], "left_elev": pa.array([[1.0]], pa.list_(pa.float64()))}), out / "no_run_id.parquet")
    # Empty inventory: the wide schema, no rows.
    pq.write_table(wide_table(rs).slice(0, 0), out / "empty.parquet")
    # Not Parquet, and a truncated Parquet file.
    (out / "not_parquet.parquet").write_text("run_id,left_elev\nA,1.0\n")
    data = (out / "wide.parquet").read_bytes()
    (out / "truncated.parquet").write_bytes(data[: len(data) // 2])
    # Segments for the wide file (run-0 is 0-500 m, run-1 1000-1400 m): the
    # last two reach past and lie beyond run-0's end.
    pq.write_table(pa.table({
        "run_id": ["run-0", "run-0", "run-1", "run-0", "run-0"],
        "from_m": [0.0, 250.0, 1100.0, 400.0, 800.0],
        "to_m": [200.0, 350.0, 1300.0, 700.0, 900.0],
        "segment_id": ["S1", "S2", "S3", "S4", "S5"],
    }), out / "segments.parquet")
    # Fleets.
    (out / "fleet_ok.toml").write_text(
        '[[vehicle]]\nname = "car"\npreset = "golden_car"\nspeeds_kmh = [80]\n\n'
        '[[vehicle]]\nname = "soft_truck"\nk1 = 200.0\nk2 = 118.0\nc = 4.7\nmu = 0.146\nms_kg = 4536.0\nspeeds_kmh = [40, 60, 80]\n')
    (out / "fleet_unknown_preset.toml").write_text('[[vehicle]]\nname = "tank"\npreset = "abrams"\nspeeds_kmh = [40]\n')
    (out / "fleet_negative.toml").write_text('[[vehicle]]\nname = "weird"\nk1 = -200.0\nk2 = 118.0\nc = 4.7\nmu = 0.146\nspeeds_kmh = [60]\n')
    # Issue 7: absurd geometry beside good runs (each must fail alone, with its limit).
    t = wide_table(rs + [("huge-dx", "R8", 1001, walk(1001, 21), walk(1001, 22)), ("dx-1e300", "R8", 1001, walk(1001, 23), walk(1001, 24)),
                         ("far-start", "R8", 1001, walk(1001, 25), walk(1001, 26))])
    t = t.set_column(t.schema.get_field_index("dx_m"), "dx_m", pa.array([DX, DX, DX, 1e6, 1e300, DX]))
    t = t.set_column(t.schema.get_field_index("start_station_m"), "start_station_m", pa.array([0.0, 1000.0, 2000.0, 0.0, 0.0, 1e300]))
    pq.write_table(t, out / "absurd_geometry.parquet")
    # Long layout: one run whose stations jump 1e8 m (a wrong unit, or a corrupt row).
    far = long_table(rs[:1], shuffle=False).to_pylist()
    far += [{"run_id": "far-apart", "route": "R9", "station_m": k * 1e8, "left_elev": float(k), "right_elev": float(k)} for k in range(5)]
    pq.write_table(pa.Table.from_pylist(far, schema=long_table(rs[:1]).schema), out / "far_stations_long.parquet")
    # A run id that would forge terminal lines and colours, on a run that fails.
    t = wide_table(rs[:1] + [("evil\n\x1b[31mrun", "R9", 1001, walk(1001, 27), walk(1001, 28))])
    t = t.set_column(t.schema.get_field_index("dx_m"), "dx_m", pa.array([DX, -1.0]))
    pq.write_table(t, out / "control_chars.parquet")
    # Uncompressed (dictionary-encoded), so that bytes patched into a page reach the decoder.
    pq.write_table(wide_table(rs), out / "wide_plain.parquet", compression="none", row_group_size=1)
    json.dump({"runs": [[r[0], r[2]] for r in rs], "dx": DX}, open(out / "fixtures.json", "w"))


if __name__ == "__main__":
    main(sys.argv[1])
