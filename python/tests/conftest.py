"""Fixtures of the Python package's tests: the bundled network, a synthetic
200 lane-km network (written by the `trri` binary), and an equality check of
two result sets on every column, bit for bit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pytest

import trri

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python" / "recipes"))


def trri_bin() -> str:
    """The command line built from this tree (TRRI_BIN, else the release build)."""
    if os.environ.get("TRRI_BIN"):
        return os.environ["TRRI_BIN"]
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    path = target / "release" / "trri"
    if not path.exists():
        pytest.fail(f"{path}: no trri binary; build it with `cargo build --release` or set TRRI_BIN")
    return str(path)


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([trri_bin(), *args], capture_output=True, text=True)


@pytest.fixture(scope="session")
def bundled() -> str:
    return str(REPO / "datasets" / "demo-network.parquet")


@pytest.fixture(scope="session")
def network200(tmp_path_factory) -> str:
    """200 lane-km of ISO 8608 classes A–E at 0.25 m, over 6 routes."""
    path = tmp_path_factory.mktemp("net") / "net200.parquet"
    o = cli("synth", "-o", str(path), "--lane-km", "200", "--dx", "0.25", "--seed", "11", "--routes", "6")
    assert o.returncode == 0, o.stderr
    return str(path)


def _plain(a: pa.ChunkedArray) -> pa.Array:
    a = a.combine_chunks() if a.num_chunks != 1 else a.chunk(0)
    if pa.types.is_dictionary(a.type):
        a = a.dictionary_decode()
    return a


def assert_same_results(expected_dir, got_dir) -> None:
    """Every column of both files equal, row for row and bit for bit (NaN
    included), with the same names, types and units."""
    e, g = trri.read_results(expected_dir), trri.read_results(got_dir)
    for name in ("intervals", "responses"):
        a, b = getattr(e, name), getattr(g, name)
        assert a.schema.names == b.schema.names, f"{name}: columns"
        assert a.num_rows == b.num_rows, f"{name}: rows"
        assert a.num_rows > 0, f"{name}: no rows to compare"
        for field, other in zip(a.schema, b.schema):
            assert field.type == other.type, f"{name}.{field.name}: type"
            assert (field.metadata or {}).get(b"unit") == (other.metadata or {}).get(b"unit"), f"{name}.{field.name}: unit"
            x, y = _plain(a[field.name]), _plain(b[field.name])
            if pa.types.is_floating(x.type):
                # Bit patterns: NaN equals NaN, -0.0 differs from 0.0.
                x, y = x.view(pa.int64()), y.view(pa.int64())
            assert x.equals(y), f"{name}.{field.name} differs"
