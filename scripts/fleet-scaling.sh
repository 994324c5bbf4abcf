#!/usr/bin/env bash
# Run time of `trri run` against fleet size (1, 16, 64, 256 variants) for
# both fleet methods on both backends (README, "Fleets at scale").
#
#   scripts/fleet-scaling.sh [LANE_KM] [DX_M] [INTERVAL_M]   (defaults 200 0.25 160.9344)
#   BACKENDS=cpu scripts/fleet-scaling.sh ...                (one backend only)
#   EXTRA="--indices fleet" scripts/fleet-scaling.sh ...     (more `trri run` options for every job)
#   BACKENDS=cpu EXTRA="--indices fleet" scripts/fleet-scaling.sh 200 0.025 1000
#                                         (issue 24's fleet-only job: 25 mm, 1 km intervals)
#
# Builds the release binary, writes a synthetic network to a temporary
# directory, and prints one line per job: wall time, the time the writer
# thread was busy (it overlaps the computation; on 2 cores it includes
# waiting for a core), writing's share of the job's CPU time (writer and
# encoding threads, closing the files), result rows and peak memory. The GPU rows use whatever adapter wgpu finds (here llvmpipe, a
# CPU rasteriser: it shows the path works, not GPU speed); they are skipped
# when there is none. Each job's input is read into the page cache first,
# untimed: a machine that drops idle files' pages would otherwise time reading
# the virtual disk, the short spectral jobs most. The last line per backend is
# the spectral method's speed-up over the time method at 256 variants.
set -euo pipefail
cd "$(dirname "$0")/.."
LANE_KM=${1:-200}
DX=${2:-0.25}
INTERVAL=${3:-160.9344}
cargo build --release --quiet
BIN=${CARGO_TARGET_DIR:-target}/release/trri
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
"$BIN" synth -o "$WORK/net.parquet" --lane-km "$LANE_KM" --dx "$DX" --seed 11 2>&1 | tail -1
fleet() { # $1 tyre stiffnesses, $2 speeds: a quarter truck swept over k1 and speed
  cat > "$WORK/fleet$(( $1 * $2 )).toml" <<TOML
[[vehicle]]
name = "truck"
k1 = { from = 300, to = 900, steps = $1 }
k2 = 118
c = 4.7
mu = 0.146
ms_kg = 4536
speeds_kmh = { from = 50, to = 110, steps = $2 }
TOML
}
fleet 1 1; sed -i 's/k1 = .*/k1 = 600/; s/speeds_kmh = .*/speeds_kmh = [80]/' "$WORK/fleet1.toml"
fleet 4 4; fleet 16 4; fleet 64 4
backends="cpu"
if "$BIN" bench --list 2>/dev/null | grep -q .; then backends="cpu gpu"; fi
backends=${BACKENDS:-$backends}
printf '%-8s %-4s %8s %9s %9s %7s %10s %8s\n' method back variants "wall s" "write s" "write%" "rows" "peak GB"
declare -A wall_at_256
for backend in $backends; do
  for method in time spectral; do
    for v in 1 16 64 256; do
      cat "$WORK/net.parquet" > /dev/null
      line=$("$BIN" run "$WORK/net.parquet" -o "$WORK/out" --fleet "$WORK/fleet$v.toml" --method "$method" \
        --backend "$backend" --interval "$INTERVAL" --overwrite ${EXTRA:-} 2>&1 | grep '^trri run:')
      wall=$(sed -E 's/.* in ([0-9.]+) s .*/\1/' <<<"$line")
      write=$(sed -E 's/.*writing ([0-9.]+) s.*/\1/' <<<"$line")
      share=$(sed -E "s/.*, ([0-9]+) % of the job's CPU time.*/\1/" <<<"$line")
      peak=$(sed -E 's/.*peak memory ([0-9.]+) GB.*/\1/' <<<"$line")
      rows=$(python3 -c "import pyarrow.parquet as pq; print(pq.ParquetFile('$WORK/out/responses.parquet').metadata.num_rows)" 2>/dev/null || echo "?")
      printf '%-8s %-4s %8s %9s %9s %7s %10s %8s\n' "$method" "$backend" "$v" "$wall" "$write" "$share" "$rows" "$peak"
      if [ "$v" = 256 ]; then wall_at_256[$method]=$wall; fi
    done
  done
  python3 -c "print(f'$backend: spectral {${wall_at_256[time]} / ${wall_at_256[spectral]}:.1f}x faster than time at 256 variants')"
done
