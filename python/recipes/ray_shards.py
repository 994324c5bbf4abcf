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

import os
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

import ray

import trri
from trri.shards import ShardFailed, argument_parser, job_options, merge_shards, options_of, report, shard_dir

__all__ = ["run_sharded", "ShardFailed", "shard_dir"]


@ray.remote
def _run_shard(inventories: List[str], out_dir: str, k: int, n: int, options: Dict[str, Any]) -> Dict[str, Any]:
    # On a Ray worker: the engine reads the inventories from the shared path.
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
    inventories = [os.path.abspath(os.fspath(p)) for p in inventories]
    work_dir = os.path.abspath(work_dir)
    task = _run_shard.options(num_cpus=threads_per_shard)
    opts = job_options(options, threads_per_shard)
    refs = {k: task.remote(inventories, shard_dir(work_dir, k, n_shards), k, n_shards, opts) for k in range(1, n_shards + 1)}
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
    merged = merge_shards(summaries, failures, n_shards, work_dir, out_dir, overwrite)
    return {"shards": [summaries[k] for k in sorted(summaries)], "merge": merged, "seconds": time.perf_counter() - start}


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argument_parser(__doc__)
    ap.add_argument("--address", default=os.environ.get("RAY_ADDRESS"), help="Ray cluster address; default: a local instance")
    a = ap.parse_args(argv)
    if a.address:
        ray.init(address=a.address)
    else:
        ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    try:
        r = run_sharded(a.inventories, a.output, a.shards, a.work_dir, a.threads_per_shard, a.overwrite, **options_of(a))
    except (ShardFailed, trri.TrriError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        ray.shutdown()
    print(report("ray", a.shards, r, a.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
