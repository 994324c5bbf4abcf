"""A TRRI job as N shards on Ray, merged into the set one machine writes.

Each Ray task runs ``trri.run(..., shard=(k, n))`` on its worker: the engine
reads the inventories itself from storage every worker sees, and only paths
and the shard's summary (a small dict) travel through Ray. The driver then
runs ``trri.merge``. A shard that fails stops the job with ``ShardFailed``
naming it; nothing is merged.

Here (no cluster): a local Ray instance on this machine.
In production: ``--address ray://head:10001`` (or ``RAY_ADDRESS``), with the
inventories and ``--work-dir`` on shared storage (NFS, Lustre, a mounted bucket).

    python python/recipes/ray_shards.py datasets/demo-network.parquet \\
        -o out-ray/ --shards 3 --work-dir /tmp/trri-shards [--address ray://…]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

import ray

import trri


class ShardFailed(RuntimeError):
    """One or more shards failed; ``failures`` maps shard k to its error text."""

    def __init__(self, failures: Dict[int, str], n: int):
        self.failures = failures
        lines = "\n".join(f"  shard {k}/{n}: {why}" for k, why in sorted(failures.items()))
        super().__init__(f"{len(failures)} of {n} shards failed (nothing was merged):\n{lines}")


def shard_dir(work_dir: str, k: int, n: int) -> str:
    return os.path.join(work_dir, f"shard-{k}-of-{n}")


@ray.remote
def _run_shard(inventories: List[str], out_dir: str, k: int, n: int, options: Dict[str, Any]) -> Dict[str, Any]:
    # Runs on a Ray worker: the engine reads the inventories from the shared path.
    return trri.run(inventories, out_dir, shard=(k, n), overwrite=True, **options)


def run_sharded(
    inventories: Sequence[str],
    out_dir: str,
    n_shards: int,
    work_dir: str,
    threads_per_shard: int = 1,
    overwrite: bool = False,
    **options: Any,
) -> Dict[str, Any]:
    """Runs every shard as a Ray task (Ray must be initialised), then merges.

    ``options`` are ``trri.run``'s (fleet, interval_m, partition_by, …).
    Returns {"shards": [summary per shard], "merge": merge summary, "seconds": …}.
    """
    if n_shards < 1:
        raise ValueError("n_shards must be ≥ 1")
    start = time.perf_counter()
    inventories = [os.fspath(p) for p in inventories]
    task = _run_shard.options(num_cpus=threads_per_shard)
    refs = {
        k: task.remote(inventories, shard_dir(work_dir, k, n_shards), k, n_shards, dict(options, threads=threads_per_shard))
        for k in range(1, n_shards + 1)
    }
    summaries: Dict[int, Dict[str, Any]] = {}
    failures: Dict[int, str] = {}
    for k, ref in refs.items():
        try:
            summaries[k] = ray.get(ref)
        except ray.exceptions.RayTaskError as e:
            # The engine's own exception (trri.InputError, …) when it raised one.
            cause = e.as_instanceof_cause()
            failures[k] = f"{type(cause).__name__}: {cause}" if isinstance(cause, trri.TrriError) else str(e)
        except ray.exceptions.RayError as e:  # a worker that died, a lost node
            failures[k] = f"{type(e).__name__}: {e}"
    if failures:
        raise ShardFailed(failures, n_shards)
    dirs = [shard_dir(work_dir, k, n_shards) for k in sorted(summaries)]
    merged = trri.merge(dirs, out_dir, overwrite=overwrite)
    return {"shards": [summaries[k] for k in sorted(summaries)], "merge": merged, "seconds": time.perf_counter() - start}


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inventories", nargs="+")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--shards", type=int, default=3)
    ap.add_argument("--work-dir", required=True, help="where the shards' result sets go (shared storage on a cluster)")
    ap.add_argument("--address", default=os.environ.get("RAY_ADDRESS"), help="Ray cluster address; default: a local instance")
    ap.add_argument("--threads-per-shard", type=int, default=1)
    ap.add_argument("--fleet")
    ap.add_argument("--interval-m", type=float)
    ap.add_argument("--partition-by")
    ap.add_argument("--overwrite", action="store_true")
    a = ap.parse_args(argv)
    if a.address:
        ray.init(address=a.address)
    else:
        ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    options = {k: v for k, v in {"fleet": a.fleet, "interval_m": a.interval_m, "partition_by": a.partition_by}.items() if v is not None}
    try:
        r = run_sharded(a.inventories, a.output, a.shards, a.work_dir, a.threads_per_shard, a.overwrite, **options)
    except (ShardFailed, trri.TrriError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        ray.shutdown()
    m = r["merge"]
    print(f"ray: {a.shards} shards, {m['runs']} runs, {m['interval_rows']} interval rows, {m['response_rows']} response rows in {r['seconds']:.2f} s → {a.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
