"""The Ray recipe (python/recipes/ray_shards.py) on a local Ray instance:
3 shards merged equal one machine's run on every column, and a failed shard
is reported by number, with nothing merged."""

from __future__ import annotations

import os
import time

import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install ray); .ci/run installs it")

import ray_shards  # noqa: E402  (python/recipes, put on the path by conftest)
import trri  # noqa: E402
from conftest import assert_same_results  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


@pytest.mark.parametrize("inventory", ["bundled", "network200"])
def test_three_shards_on_ray_equal_one_machine(request, tmp_path, inventory):
    inv = request.getfixturevalue(inventory)
    t0 = time.perf_counter()
    trri.run(inv, tmp_path / "single", threads=1)
    single_s = time.perf_counter() - t0
    r = ray_shards.run_sharded([inv], str(tmp_path / "merged"), 3, str(tmp_path / "shards"))
    assert [s["runs"] for s in r["shards"]] and sum(s["runs"] for s in r["shards"]) == r["merge"]["runs"]
    assert_same_results(tmp_path / "single", tmp_path / "merged")
    merged = trri.read_results(tmp_path / "merged").config["merged"]
    assert merged["n"] == 3 and len(merged["shards"]) == 3
    print(f"\n{inventory}: single machine {single_s:.2f} s, 3 shards on Ray {r['seconds']:.2f} s")


def test_a_failed_shard_is_reported_and_nothing_is_merged(tmp_path, bundled):
    work = tmp_path / "shards"
    os.makedirs(work)
    # Shard 2's output directory is a file: that shard's trri.run refuses it.
    open(ray_shards.shard_dir(str(work), 2, 3), "w").close()
    with pytest.raises(ray_shards.ShardFailed) as e:
        ray_shards.run_sharded([bundled], str(tmp_path / "merged"), 3, str(work))
    assert list(e.value.failures) == [2]
    assert "InputError" in e.value.failures[2] and "names a file" in e.value.failures[2]
    assert "shard 2/3" in str(e.value)
    assert not (tmp_path / "merged").exists()
