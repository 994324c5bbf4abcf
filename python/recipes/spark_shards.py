"""A TRRI job as N shards on Spark, merged into the set one machine writes.

The driver builds a small table, one row per shard (shard, n, inventory
paths, output directory), repartitions it to one partition per shard and runs
``mapInArrow``: each task's Python worker calls ``trri.run(..., shard=(k, n))``, and the engine
reads the inventories itself from storage every executor sees. Only that
table and one summary row per shard travel through Spark, never the samples.
With ``--partition-by district`` every run of a district lands on one shard.
A shard that fails is reported in its row and the driver raises
``ShardFailed`` naming it; nothing is merged.

Here: ``local[2]``. In production: ``spark-submit --master yarn|k8s://…``
(or ``--master``), inventories and ``--work-dir`` on shared storage.

    python python/recipes/spark_shards.py datasets/demo-network.parquet \\
        -o out-spark/ --shards 3 --work-dir /tmp/trri-shards [--master local[2]]
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any, Dict, Optional, Sequence

import pyarrow as pa

import trri
from trri.shards import ShardFailed, argument_parser, job_options, merge_shards, options_of, report, shard_dir

__all__ = ["run_sharded", "session", "ShardFailed", "shard_dir"]

# One row per shard back from the executors.
RESULT_SCHEMA = "shard int, out_dir string, runs long, failed_runs long, seconds double, error string, task int"


def _run_shard_row(row: Dict[str, Any]) -> Dict[str, Any]:
    """One shard, on this executor: the engine's summary, or its message."""
    import trri  # on the executor
    from pyspark import TaskContext

    k, n = row["shard"], row["n"]
    start = time.perf_counter()
    try:
        s = trri.run(json.loads(row["inventories"]), row["out_dir"], shard=(k, n), overwrite=True, **json.loads(row["options"]))
        out = {"runs": s["runs"], "failed_runs": len(s["failed"]), "error": None}
    except trri.TrriError as e:
        # The engine's message, for the driver to report by shard.
        out = {"runs": 0, "failed_runs": 0, "error": f"{type(e).__name__}: {e}"}
    return dict(out, shard=k, out_dir=row["out_dir"], seconds=time.perf_counter() - start, task=TaskContext.get().partitionId())


def _compute_shards(batches):
    """mapInArrow: the shard rows of this task's partition (one each, see run_sharded)."""
    for batch in batches:
        rows = [_run_shard_row(r) for r in batch.to_pylist()]
        yield pa.RecordBatch.from_pylist(rows, schema=pa.schema(
            [("shard", pa.int32()), ("out_dir", pa.string()), ("runs", pa.int64()), ("failed_runs", pa.int64()),
             ("seconds", pa.float64()), ("error", pa.string()), ("task", pa.int32())]
        ))


def run_sharded(
    spark: Any,
    inventories: Sequence[str],
    out_dir: str,
    n_shards: int,
    work_dir: str,
    threads_per_shard: int = 1,
    overwrite: bool = False,
    **options: Any,
) -> Dict[str, Any]:
    """Runs every shard as one Spark task, then merges on the driver.

    ``options`` are ``trri.run``'s (fleet, interval_m, partition_by, …).
    Returns {"shards": [row per shard], "merge": merge summary, "seconds": …}.
    """
    if n_shards < 1:
        raise ValueError("n_shards must be ≥ 1")
    start = time.perf_counter()
    inventories = [os.path.abspath(os.fspath(p)) for p in inventories]
    work_dir = os.path.abspath(work_dir)
    options = job_options(options, threads_per_shard)
    rows = [(k, n_shards, json.dumps(inventories), shard_dir(work_dir, k, n_shards), json.dumps(options)) for k in range(1, n_shards + 1)]
    # Executors import this module for _compute_shard (the trri wheel itself must be installed there).
    spark.sparkContext.addPyFile(os.path.abspath(__file__))
    # One partition, hence one task, per shard, and no shuffle (a groupBy's
    # small partitions can be merged by adaptive execution into one task that
    # runs every shard in turn).
    rdd = spark.sparkContext.parallelize(rows, n_shards)
    table = spark.createDataFrame(rdd, "shard int, n int, inventories string, out_dir string, options string")
    result = table.mapInArrow(_compute_shards, schema=RESULT_SCHEMA).collect()
    got = {r["shard"]: r.asDict() for r in result}
    failures = {k: r["error"] for k, r in got.items() if r["error"]}
    summaries = {k: r for k, r in got.items() if not r["error"]}
    merged = merge_shards(summaries, failures, n_shards, work_dir, out_dir, overwrite)
    return {"shards": [got[k] for k in sorted(got)], "merge": merged, "seconds": time.perf_counter() - start}


def session(master: str = "local[2]") -> Any:
    from pyspark.sql import SparkSession

    # Executors' Python is the driver's (where the trri wheel is installed).
    os.environ.setdefault("PYSPARK_PYTHON", sys.executable)
    os.environ.setdefault("PYSPARK_DRIVER_PYTHON", sys.executable)

    return (
        SparkSession.builder.master(master)
        .appName("trri-shards")
        .config("spark.ui.enabled", "false")
        .config("spark.sql.shuffle.partitions", "8")
        .getOrCreate()
    )


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argument_parser(__doc__)
    ap.add_argument("--master", default="local[2]")
    a = ap.parse_args(argv)
    spark = session(a.master)
    try:
        r = run_sharded(spark, a.inventories, a.output, a.shards, a.work_dir, a.threads_per_shard, a.overwrite, **options_of(a))
    except (ShardFailed, trri.TrriError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        spark.stop()
    print(report("spark", a.shards, r, a.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
