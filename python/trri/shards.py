"""What every cluster recipe of a sharded job shares (python/recipes/): where
shard k of n writes, the error for failed shards, the merge, and the command
line of a recipe script. The cluster engine only decides where each
``trri.run(..., shard=(k, n))`` runs."""

from __future__ import annotations

import argparse
import os
from typing import Any, Dict, Mapping, Sequence

from . import merge


class ShardFailed(RuntimeError):
    """One or more shards failed; ``failures`` maps shard k to its error text.
    Nothing was merged."""

    def __init__(self, failures: Mapping[int, str], n: int):
        self.failures = dict(failures)
        lines = "\n".join(f"  shard {k}/{n}: {why}" for k, why in sorted(self.failures.items()))
        super().__init__(f"{len(self.failures)} of {n} shards failed (nothing was merged):\n{lines}")


def shard_dir(work_dir: str, k: int, n: int) -> str:
    """Where shard ``k`` of ``n`` writes its result set."""
    return os.path.join(work_dir, f"shard-{k}-of-{n}")


def job_options(options: Mapping[str, Any], threads_per_shard: int) -> Dict[str, Any]:
    """``trri.run`` options for a shard task: file paths made absolute (a
    worker's working directory is not the driver's), the task's thread count."""
    if threads_per_shard < 1:
        raise ValueError("threads_per_shard must be ≥ 1")
    out = dict(options, threads=threads_per_shard)
    for key in ("fleet", "segments"):
        if out.get(key) is not None:
            out[key] = os.path.abspath(os.fspath(out[key]))
    return out


def merge_shards(summaries: Mapping[int, Any], failures: Mapping[int, str], n: int, work_dir: str, out_dir: str, overwrite: bool) -> Dict[str, Any]:
    """Raises ``ShardFailed`` for failed or missing shards, else merges every
    shard's set into ``out_dir``."""
    failures = dict(failures)
    failures.update({k: "no result came back" for k in range(1, n + 1) if k not in summaries and k not in failures})
    if failures:
        raise ShardFailed(failures, n)
    return merge([shard_dir(work_dir, k, n) for k in range(1, n + 1)], out_dir, overwrite=overwrite)


def argument_parser(description: str) -> argparse.ArgumentParser:
    """A recipe script's command line: inventories, -o, --shards, --work-dir,
    --threads-per-shard, --overwrite and the common job options."""
    ap = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inventories", nargs="+")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--shards", type=int, default=3)
    ap.add_argument("--work-dir", required=True, help="where the shards' result sets go (shared storage on a cluster)")
    ap.add_argument("--threads-per-shard", type=int, default=1)
    ap.add_argument("--fleet")
    ap.add_argument("--interval-m", type=float)
    ap.add_argument("--partition-by")
    ap.add_argument("--overwrite", action="store_true")
    return ap


def options_of(args: argparse.Namespace) -> Dict[str, Any]:
    """The job options a recipe's command line gave."""
    given = {"fleet": args.fleet, "interval_m": args.interval_m, "partition_by": args.partition_by}
    return {k: v for k, v in given.items() if v is not None}


def report(engine: str, n: int, result: Mapping[str, Any], out_dir: str) -> str:
    m = result["merge"]
    return (
        f"{engine}: {n} shards, {m['runs']} runs, {m['interval_rows']} interval rows, "
        f"{m['response_rows']} response rows in {result['seconds']:.2f} s → {out_dir}"
    )
