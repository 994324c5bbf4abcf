#!/usr/bin/env bash
# The test command (README): the engine's tests (`cargo test --release`),
# then the Python package's: the wheel is built with maturin, installed into a
# fresh virtual environment with Ray, PySpark and pytest, and its tests run
# there (python/tests: the binding, and the Ray and Spark recipes).
# Needs python3 with pyarrow and duckdb, and Java 17 for Spark (`.ci/run`
# installs what a fresh machine lacks).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"

cargo test --release

# Build tools live in a cached environment; the wheel is tested in a new one.
cache="${XDG_CACHE_HOME:-$HOME/.cache}/trri-python"
build_env="$cache/build-venv"
if [ ! -x "$build_env/bin/maturin" ]; then
    python3 -m venv "$build_env"
    "$build_env/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.9,<2"
fi
wheels="$(mktemp -d)"
test_env="$(mktemp -d)/venv"
trap 'rm -rf "$wheels" "$(dirname "$test_env")"' EXIT
start=$(date +%s)
"$build_env/bin/maturin" build --release --quiet -m python/Cargo.toml -o "$wheels"
wheel="$(ls "$wheels"/trri-*.whl)"
built=$(date +%s)
python3 -m venv "$test_env"
"$test_env/bin/pip" install --quiet --disable-pip-version-check "$wheel" pytest "ray>=2.9" "pyspark>=4.0" "pandas<3"
installed=$(date +%s)
echo "python: wheel $(basename "$wheel") built in $((built - start)) s, installed with Ray and PySpark in $((installed - built)) s"
# From outside the source tree, so that `import trri` is the installed wheel.
cd python/tests
TRRI_BIN="$CARGO_TARGET_DIR/release/trri" TRRI_WHEEL="$wheel" \
    "$test_env/bin/python" -m pytest -q -rs -p no:cacheprovider -W ignore::FutureWarning .
