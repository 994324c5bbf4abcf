#!/usr/bin/env bash
# Backend figures on a GPU machine with no Rust toolchain and no network:
# unpacks the Vulkan loader that scripts/fetch-vulkan-loader.sh put in .gl/,
# lists the adapters, checks the GPU against the CPU on the test workload and
# times both backends on the fleet workload (64 vehicles × 3 speeds over a
# synthetic network). A few minutes in all.
#
#   bash scripts/gpu-bench.sh [DIR]      (DIR holds trri and *.deb; default .gl)
#   LANE_KM=2000 bash scripts/gpu-bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-.gl}
bin="$dir/trri"
[ -x "$bin" ] || { echo "no $bin: run scripts/fetch-vulkan-loader.sh where the toolchain is" >&2; exit 2; }
shopt -s nullglob
debs=("$dir"/*.deb)
if [ ${#debs[@]} -gt 0 ] && [ "${TRRI_NO_UNPACK:-}" = "" ]; then
    for f in "${debs[@]}"; do dpkg -x "$f" /; done
    ldconfig
fi
# NVIDIA's driver ships its Vulkan ICD outside the loader's default search path on some machines.
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -e "$icd" ] && [ -z "${VK_DRIVER_FILES:-}" ]; then
    export VK_DRIVER_FILES=$icd
fi
echo "== adapters"
"$bin" bench --list
nproc
echo "== agreement and throughput on a small workload"
"$bin" bench --backend both --lane-km 20 --repeat 1
echo "== fleet workload: 64 vehicles × 3 speeds over ${LANE_KM:-1000} lane-km"
"$bin" bench --backend both --lane-km "${LANE_KM:-1000}" --vehicles 64 --speeds 40,70,100 --repeat "${REPEAT:-3}"
