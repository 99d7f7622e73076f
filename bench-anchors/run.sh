#!/usr/bin/env bash
# One run, on this machine, of the C anchors (one process per core, at the same time) and
# `drivespace bench`, so that the SPEC §10 ratios compare figures taken together.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
flags="-O3 -march=native -ffp-contract=off -fno-trapping-math"
gcc $flags -DREAL=float -o "$tmp/mem32" "$here/ref.c" -lm
gcc $flags -mprefer-vector-width=512 -DREAL=float -o "$tmp/mem32w" "$here/ref.c" -lm
gcc $flags -mprefer-vector-width=512 -DL=64 -o "$tmp/blk64" "$here/blk.c" -lm
gcc -O3 -march=native -ffp-contract=fast -DNV=4 -o "$tmp/hand" "$here/hand.c"
both() { ( "$1" & "$1" & wait ) | awk -v n="$2" '{for(i=1;i<=NF;i++) if($i=="config-steps/s") s+=$(i-1)} END {printf "%-58s %.3e config-steps/s (2 processes)\n", n, s}'; }
both "$tmp/mem32" "C f32, stepped through memory (gcc default width)"
both "$tmp/mem32w" "C f32, stepped through memory (512-bit)"
both "$tmp/blk64" "C f64, block of 64 lanes (512-bit, auto-vectorised)"
both "$tmp/hand" "C f64, hand-vectorised AVX-512, FMA"
cargo run --release --quiet --manifest-path "$here/../Cargo.toml" -- bench 2>/dev/null
