"""The Spark recipe (python/recipes/spark_shards.py) on local[2]: 3 shards,
one task each
(by run_id, and by a district-like passthrough column) merged equal one
machine's run on every column, and a failed shard is reported by number,
with nothing merged."""

from __future__ import annotations

import os
import time

import pytest

pytest.importorskip("pyspark", reason="PySpark is not installed (pip install pyspark); .ci/run installs it")

import spark_shards  # noqa: E402  (python/recipes, put on the path by conftest)
import trri  # noqa: E402
from conftest import assert_same_results  # noqa: E402


@pytest.fixture(scope="module")
def spark():
    s = spark_shards.session("local[2]")
    s.sparkContext.setLogLevel("ERROR")
    yield s
    s.stop()


@pytest.mark.parametrize("inventory, partition_by", [("bundled", None), ("network200", "route")])
def test_three_shards_on_spark_equal_one_machine(request, spark, tmp_path, inventory, partition_by):
    inv = request.getfixturevalue(inventory)
    t0 = time.perf_counter()
    trri.run(inv, tmp_path / "single", threads=1)
    single_s = time.perf_counter() - t0
    options = {"partition_by": partition_by} if partition_by else {}
    r = spark_shards.run_sharded(spark, [inv], str(tmp_path / "merged"), 3, str(tmp_path / "shards"), **options)
    assert sum(s["runs"] for s in r["shards"]) == r["merge"]["runs"]
    # Each shard in a task of its own.
    assert sorted(s["task"] for s in r["shards"]) == [0, 1, 2]
    assert_same_results(tmp_path / "single", tmp_path / "merged")
    cfg = trri.read_results(tmp_path / "merged").config["merged"]
    assert cfg["n"] == 3 and len(cfg["shards"]) == 3
    if partition_by:
        # Every route (district) on exactly one shard.
        import pyarrow.compute as pc

        seen = {}
        for k in range(1, 4):
            t = trri.read_results(spark_shards.shard_dir(str(tmp_path / "shards"), k, 3)).intervals
            for route in pc.unique(t["route"]).to_pylist():
                assert seen.setdefault(route, k) == k, f"route {route} on shards {seen[route]} and {k}"
        assert len(seen) > 1
    print(f"\n{inventory}: single machine {single_s:.2f} s, 3 shards on Spark local[2] {r['seconds']:.2f} s")


def test_a_failed_shard_is_reported_and_nothing_is_merged(spark, tmp_path, bundled):
    work = tmp_path / "shards"
    os.makedirs(work)
    open(spark_shards.shard_dir(str(work), 3, 3), "w").close()
    with pytest.raises(spark_shards.ShardFailed) as e:
        spark_shards.run_sharded(spark, [bundled], str(tmp_path / "merged"), 3, str(work))
    assert list(e.value.failures) == [3]
    assert "InputError" in e.value.failures[3] and "names a file" in e.value.failures[3]
    assert not (tmp_path / "merged").exists()


def test_spark_reads_each_row_of_a_result_directory_once(spark, tmp_path, bundled):
    """spark.read.parquet on the output directory skips `.trri/` (earlier and
    staging sets) and the `_` files; on one file it reads that table."""
    out = tmp_path / "out"
    trri.run(bundled, out, interval_m=500, threads=1)
    trri.run(bundled, out, interval_m=250, threads=1, overwrite=True)  # the replaced set stays in .trri/ for its grace period
    r = trri.read_results(out)
    iv, resp = r.intervals.num_rows, r.responses.num_rows
    assert spark.read.parquet(str(out / "intervals.parquet")).count() == iv
    assert spark.read.parquet(str(out / "responses.parquet")).count() == resp
    assert spark.read.parquet(str(out)).count() == iv + resp
