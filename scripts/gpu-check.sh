#!/usr/bin/env bash
# The GPU machine's one check (issue 20), from a release binary and Debian's
# Vulkan loader alone (no toolchain, no network there): unpacks the loader
# that scripts/fetch-vulkan-loader.sh put in .gl/, lists the adapters, and
#   1. times both backends with `trri bench` at three sizes (the fleet
#      workload: 64 vehicles × 3 speeds, 25 mm, 0.1-mi intervals), with the
#      GPU's counters (readback, uploads, device time);
#   2. times `trri run` with 256 fleet variants, time and spectral method,
#      on both backends (README's "Fleets at scale" rows);
#   3. checks `trri run` parity of both result files, GPU against CPU
#      (`trri bench --parity`, the bundled network, 16 fleet entries).
# Everything goes to one small results file (and the terminal). Under 5
# minutes on a 16-core machine with an H100; on llvmpipe use small SIZES.
#
#   bash scripts/gpu-check.sh [RESULTS]        (default: $OUT/gpu-check.txt, else gpu-check.txt)
#   DIR=.gl SIZES="20 200 2000" FLEET_KM=200 bash scripts/gpu-check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${DIR:-.gl}
results=${1:-${OUT:-.}/gpu-check.txt}
sizes=${SIZES:-20 200 2000}
fleet_km=${FLEET_KM:-200}
bin="$dir/trri"
[ -x "$bin" ] || bin=${TRRI_BIN:-}
[ -n "$bin" ] && [ -x "$bin" ] || { echo "no $dir/trri (or TRRI_BIN): run scripts/fetch-vulkan-loader.sh where the toolchain is" >&2; exit 2; }
shopt -s nullglob
debs=("$dir"/*.deb)
if [ ${#debs[@]} -gt 0 ] && [ -z "${TRRI_NO_UNPACK:-}" ]; then
    for f in "${debs[@]}"; do dpkg -x "$f" /; done
    ldconfig
fi
# NVIDIA's driver ships its Vulkan ICD outside the loader's default search path on some machines.
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -e "$icd" ] && [ -z "${VK_DRIVER_FILES:-}" ]; then
    export VK_DRIVER_FILES=$icd
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
: >"$results"
say() { echo "$*" | tee -a "$results"; }
# Runs a step, its output to the terminal and the results (XDG notices dropped).
step() { say "\$ $*"; "$@" 2>&1 | grep -v XDG_RUNTIME_DIR | tee -a "$results"; }
start=$(date +%s)
say "== machine: $(nproc) cores; $(date -u +%FT%TZ)"
command -v nvidia-smi >/dev/null && step nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv
step "$bin" bench --list
say "== 1. trri bench at ${sizes// /, } lane-km (64 vehicles × 3 speeds, 25 mm)"
for km in $sizes; do
    step "$bin" bench --backend both --lane-km "$km" --dx 0.025 --vehicles 64 --speeds 40,70,100 --repeat 3
done
say "== 2. trri run, 256 fleet variants over $fleet_km lane-km at 0.25 m (0.1-mi intervals)"
"$bin" synth -o "$work/net.parquet" --lane-km "$fleet_km" --dx 0.25 --seed 11 --roughness iso-classes 2>&1 | tail -1 | tee -a "$results"
cat >"$work/fleet256.toml" <<TOML
[[vehicle]]
name = "truck"
k1 = { from = 300, to = 900, steps = 64 }
k2 = 118
c = 4.7
mu = 0.146
ms_kg = 4536
speeds_kmh = { from = 50, to = 110, steps = 4 }
TOML
for backend in cpu gpu; do
    for method in time spectral; do
        say "-- $method method, $backend backend"
        "$bin" run "$work/net.parquet" -o "$work/out" --fleet "$work/fleet256.toml" --method "$method" \
            --backend "$backend" --interval 0.1mi --overwrite 2>&1 | grep -E '^(trri run|gpu|backend):' | tee -a "$results"
    done
done
say "== 3. trri run parity, GPU against CPU (bundled network, 16 fleet entries)"
step "$bin" bench --parity datasets/demo-network.parquet --fleet datasets/fleets/sixteen-entries.toml
say "== done in $(( $(date +%s) - start )) s; results in $results"
