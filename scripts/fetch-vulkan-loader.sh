#!/usr/bin/env bash
# Prepares, on a machine with the toolchain and the Debian archive, what
# scripts/gpu-check.sh needs on a GPU machine that has neither: the release
# binary and Debian's Vulkan loader (libvulkan1, amd64) as a .deb, in .gl/
# (ignored by git; a device run carries it).
set -euo pipefail
cd "$(dirname "$0")/.."
out=.gl
mkdir -p "$out" /tmp/amd64/partial
grep -qx '/.gl/' .git/info/exclude 2>/dev/null || echo /.gl/ >>.git/info/exclude
o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
# shellcheck disable=SC2086
apt-get $o update -qq
# shellcheck disable=SC2086
(cd "$out" && apt-get $o download libvulkan1)
cargo build --release --bin trri
cp "${CARGO_TARGET_DIR:-target}/release/trri" "$out/trri"
ls -l "$out"
