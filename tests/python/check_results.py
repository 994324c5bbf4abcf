"""Reads trri results with pyarrow and DuckDB and checks them against an
independent pure-Python IRI (Sayers' quarter car, matrix exponential by
Taylor series with scaling and squaring).

usage: python3 check_results.py FIXTURE_DIR OUTDIR INTERVAL_M
Prints one line "checked N intervals ..." or raises AssertionError.
"""
import json
import math
import sys
from pathlib import Path

import duckdb
import pyarrow.parquet as pq


def matmul(a, b):
    n, m, p = len(a), len(b), len(b[0])
    return [[sum(a[i][k] * b[k][j] for k in range(m)) for j in range(p)] for i in range(n)]


def expm(a):
    norm = max(sum(abs(x) for x in row) for row in a)
    s = max(0, int(math.ceil(math.log2(norm / 0.1))) if norm > 0.1 else 0)
    x = [[v / 2 ** s for v in row] for row in a]
    n = len(a)
    result = [[float(i == j) for j in range(n)] for i in range(n)]
    term = [row[:] for row in result]
    for k in range(1, 20):
        term = [[v / k for v in row] for row in matmul(term, x)]
        result = [[result[i][j] + term[i][j] for j in range(n)] for i in range(n)]
    for _ in range(s):
        result = matmul(result, result)
    return result


def golden_car(dx, v=80 / 3.6):
    k1, k2, c, mu = 653.0, 63.3, 6.0, 0.15
    a = [[0, 1, 0, 0], [-k2, -c, k2, c], [0, 0, 0, 1], [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu]]
    b = [0, 0, 0, k1 / mu]
    dt = dx / v
    aug = [[a[i][j] * dt for j in range(4)] + [b[i] * dt] for i in range(4)] + [[0.0] * 5]
    e = expm(aug)
    return [row[:4] for row in e[:4]], [e[i][4] for i in range(4)]


def interval_bounds(length, interval):
    """Fixed intervals covering [0, length]: a tail shorter than half an interval joins the one before."""
    n_full = int(length // interval + 1e-9)
    bounds = [(k * interval, (k + 1) * interval) for k in range(n_full)]
    tail = length - n_full * interval
    if tail >= 0.5 * interval or not bounds:
        bounds.append((n_full * interval, length))  # partial last interval, real end
    elif tail > 1e-9:
        bounds[-1] = (bounds[-1][0], length)
    return bounds


def iri_intervals(y, dx, length, interval):
    """IRI [m/km] per interval for a profile y [m] at dx = 0.25 m (no enveloping needed: base 1)."""
    st, pr = golden_car(dx)
    lead = 0.5 * 80 / 3.6
    if lead <= (len(y) - 1) * dx:
        i = int(lead / dx)
        yl = y[i] + (lead / dx - i) * (y[i + 1] - y[i])
        s0 = (yl - y[0]) / lead
    else:  # shorter than the lead-in: the slope over all of it (UMTRI)
        s0 = (y[-1] - y[0]) / ((len(y) - 1) * dx)
    z = [s0, 0.0, s0, 0.0]
    bounds = interval_bounds(length, interval)
    sums = [0.0] * len(bounds)
    counts = [0] * len(bounds)
    for k in range(len(y) - 1):
        s = (y[k + 1] - y[k]) / dx
        z = [sum(st[r][j] * z[j] for j in range(4)) + pr[r] * s for r in range(4)]
        x = (k + 0.5) * dx  # the midpoint of the step's span [x_k, x_k+1], from the run start
        # [from, to); the last interval also holds its end station.
        for i, (lo, hi) in enumerate(bounds):
            if lo <= x < hi or (i == len(bounds) - 1 and lo <= x <= hi + 1e-9):
                sums[i] += abs(z[2] - z[0])
                counts[i] += 1
                break
    return [1000 * s / c if c else None for s, c in zip(sums, counts)]


def main(fixtures, outdir, interval):
    fixtures, outdir, interval = Path(fixtures), Path(outdir), float(interval)
    iv = pq.read_table(outdir / "intervals.parquet")
    rs = pq.read_table(outdir / "responses.parquet")
    # Units in field metadata, configuration in file metadata.
    for t in (iv, rs):
        for f in t.schema:
            if f.type in ("double", "uint32") or str(f.type) in ("double", "uint32"):
                assert f.metadata and b"unit" in f.metadata, f"{f.name} has no unit metadata"
    assert iv.schema.field("iri_left_m_per_km").metadata[b"unit"] == b"m/km"
    assert iv.schema.field("trri_m_s2").metadata[b"unit"] == b"m/s2"
    meta = pq.read_metadata(outdir / "intervals.parquet").metadata
    config = json.loads(meta[b"trri.config"])
    assert config["reporting"]["interval_m"] == interval, config["reporting"]
    assert config["format_version"] == 5, config.get("format_version")
    assert config["method"] == "time", config.get("method")
    # The configuration is in the Arrow schema's metadata too: what pyarrow's
    # read_schema / read_table and DuckDB's parquet_kv_metadata show.
    for name in ("intervals.parquet", "responses.parquet"):
        schema_md = pq.read_schema(outdir / name).metadata
        assert schema_md and json.loads(schema_md[b"trri.config"]) == config, f"{name}: read_schema shows no trri.config"
        assert pq.read_table(outdir / name).schema.metadata[b"trri.config"] == schema_md[b"trri.config"]
        keys = {k for (k,) in duckdb.sql(f"select key from parquet_kv_metadata('{outdir / name}')").fetchall()}
        assert b"trri.config" in keys, keys
    assert {v["name"] for v in config["fleet"]} >= {"golden_car", "trri_truck"}
    # Row counts: independent expectation per run.
    fx = json.load(open(fixtures / "fixtures.json"))
    dx = fx["dx"]
    con = duckdb.connect()
    counts = dict(con.sql(f"select run_id, count(*) from '{outdir}/intervals.parquet' group by run_id").fetchall())
    wide = pq.read_table(fixtures / "wide.parquet").to_pylist()
    checked = 0
    worst = 0.0
    for run in wide:
        length = (len(run["left_elev"]) - 1) * dx
        expect = len(interval_bounds(length, interval))
        assert counts[run["run_id"]] == expect, (run["run_id"], counts[run["run_id"]], expect)
        for side in ("left", "right"):
            y = [v * 1e-3 for v in run[f"{side}_elev"]]
            want = iri_intervals(y, dx, length, interval)
            got = con.sql(
                f"select iri_{side}_m_per_km from '{outdir}/intervals.parquet' where run_id = '{run['run_id']}' order by interval_index"
            ).fetchall()
            for (g,), w in zip(got, want):
                rel = abs(g - w) / w
                worst = max(worst, rel)
                assert rel < 1e-4, (run["run_id"], side, g, w)
                checked += 1
    # Responses: one row per interval x path x fleet entry.
    n_iv = iv.num_rows
    n_fleet = len(config["fleet"])
    assert rs.num_rows == n_iv * 3 * n_fleet, (rs.num_rows, n_iv, n_fleet)
    paths = {r[0] for r in con.sql(f"select distinct wheel_path from '{outdir}/responses.parquet'").fetchall()}
    assert paths == {"left", "right", "mean"}, paths
    # Every response row says how it was computed; strings read back as strings.
    assert str(rs.schema.field("vehicle").type) == "string" and str(rs.schema.field("run_id").type) == "string"
    flags = con.sql(f"select distinct status, flags from '{outdir}/responses.parquet'").fetchall()
    assert flags == [("ok", "time")], flags
    # RMS >= mean absolute value of any signal: stroke-rate RMS >= ARV, in SQL.
    assert rs.schema.field("stroke_rate_rms_m_s").metadata[b"unit"] == b"m/s"
    bad = con.sql(f"select count(*) from '{outdir}/responses.parquet' where stroke_rate_rms_m_s < arv_m_s * (1 - 1e-6)").fetchall()[0][0]
    assert bad == 0, bad
    # HRI <= MRI everywhere, in SQL.
    bad = con.sql(f"select count(*) from '{outdir}/intervals.parquet' where hri_m_per_km > mri_m_per_km * (1 + 1e-9)").fetchall()[0][0]
    assert bad == 0
    print(f"checked {checked} interval IRIs against pure-Python reference (worst rel {worst:.1e}), {n_iv} intervals, {rs.num_rows} responses")


if __name__ == "__main__":
    main(*sys.argv[1:4])
