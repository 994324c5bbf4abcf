#!/usr/bin/env bash
# Runs each fuzz target for SECONDS (default 600) on one core, one after the
# other, and prints per target the executions, coverage and corpus size that
# libFuzzer reports. A crash is copied into fuzz/regressions/<target>/ (which
# `cargo test` replays on stable) and makes the script exit 1.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     targets: erd text inventory fleet fleet_table segments
#
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
set -uo pipefail
cd "$(dirname "$0")/../fuzz"
seconds="${1:-600}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(erd text inventory fleet fleet_table segments)
export CARGO_TARGET_DIR="${FUZZ_TARGET_DIR:-$HOME/.cache/trri-fuzz-target}"
mkdir -p logs
status=0
cargo +nightly fuzz build --sanitizer none >/dev/null 2>logs/build.log || { tail -20 logs/build.log; exit 2; }
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "artifacts/$t"
    # 2 GB RSS and 64 KiB inputs: an input that makes trri allocate beyond
    # reason, or loop, is a crash (its limits must refuse it first).
    cargo +nightly fuzz run --sanitizer none "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$seconds" -rss_limit_mb=2048 -max_len=65536 -timeout=20 -print_final_stats=1 \
        >"logs/$t.log" 2>&1
    rc=$?
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$')
    cov=$(grep -o 'cov: [0-9]*' "logs/$t.log" | tail -1 | grep -o '[0-9]*')
    ft=$(grep -o 'ft: [0-9]*' "logs/$t.log" | tail -1 | grep -o '[0-9]*')
    units=$(find "corpus/$t" -type f | wc -l)
    if [ $rc -ne 0 ]; then
        status=1
        mkdir -p "regressions/$t"
        for a in artifacts/"$t"/*; do [ -f "$a" ] && cp "$a" "regressions/$t/" && echo "  crash kept as fuzz/regressions/$t/$(basename "$a")"; done
    fi
    printf '%-10s %6ss  rc=%d  execs=%s  cov=%s  ft=%s  corpus=%s\n' "$t" "$seconds" "$rc" "${execs:-?}" "${cov:-?}" "${ft:-?}" "$units"
done
exit $status
