#!/usr/bin/env bash
# One run, on this machine (any x86-64), of the C anchors and `drivespace bench`, so that the
# ratios compare figures taken together. Every C anchor runs as one process per core, at the
# same time, and the figures are added; drivespace runs on its rayon pool (every core).
#
# For each instruction-set level this CPU has (AVX-512, AVX2 + FMA, the SSE2 baseline):
# the hand-vectorised C kernels (hand.c: acceleration; cycle.c: WLTC 3b), then
# `DRIVESPACE_SIMD=<level> drivespace bench --backend cpu`, and the ratio of the two.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/.."
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cores="$(nproc)"
flags="$(grep -m1 '^flags' /proc/cpuinfo)"
has() { [[ " $flags " == *" $1 "* ]]; }
levels=()
if has avx512f && has avx512dq && has avx512vl && has avx2 && has fma; then levels+=(avx512); fi
if has avx2 && has fma; then levels+=(avx2); fi
levels+=(baseline)
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $cores cores; levels: ${levels[*]}"

cargo build --release --quiet --manifest-path "$root/Cargo.toml"
bin="$root/target/release/drivespace"
trace="$root/data/cycles/wltc3b.csv"

# Every core at once; prints the sum of the processes' figures.
all_cores() {
  local unit="$1"; shift
  for _ in $(seq "$cores"); do "$@" & done | awk -v u="$unit" '{for(i=1;i<=NF;i++) if($i==u) s+=$(i-1)} END {printf "%.3e\n", s}'
  wait
}
# A figure of drivespace's JSON: key, then field.
json() { python3 -c 'import json,sys; print("%.3e" % json.load(sys.stdin)[sys.argv[1]]["config_steps_per_s"])' "$1"; }

# The auto-vectorised anchors of the f32 and block kernels (gcc's default width).
gcc -O3 -march=native -ffp-contract=off -fno-trapping-math -DREAL=float -o "$tmp/mem32" "$here/ref.c" -lm
gcc -O3 -march=native -ffp-contract=off -fno-trapping-math -DL=64 -o "$tmp/blk64" "$here/blk.c" -lm
printf '%-62s %s\n' "C f32, stepped through memory (auto-vectorised)" "$(all_cores config-steps/s "$tmp/mem32")"
printf '%-62s %s\n' "C f64, block of 64 lanes (auto-vectorised)" "$(all_cores config-steps/s "$tmp/blk64")"

printf '\n%-9s %-22s %12s %12s %7s\n' level workload "C hand" drivespace ratio
for lv in "${levels[@]}"; do
  case $lv in
    avx512) isa=512; f="-mavx512f -mavx512dq -mavx512vl -mavx2 -mfma"; nv=4; nvc=2 ;;
    avx2) isa=256; f="-mavx2 -mfma"; nv=4; nvc=4 ;;
    baseline) isa=128; f="-msse2"; nv=4; nvc=1 ;;
  esac
  # The block sizes are the best of NV = 1, 2, 4, 8 measured on the machine of BENCHMARKS.md.
  gcc -O3 $f -ffp-contract=fast -DISA=$isa -DNV=$nv -o "$tmp/hand-$lv" "$here/hand.c"
  gcc -O3 $f -ffp-contract=fast -DISA=$isa -DNV=$nvc -o "$tmp/cycle-$lv" "$here/cycle.c" -lm
  c_acc="$(all_cores config-steps/s "$tmp/hand-$lv")"
  c_cyc="$(all_cores config-intervals/s "$tmp/cycle-$lv" "$trace")"
  DRIVESPACE_SIMD=$lv "$bin" bench --backend cpu --reps 3 --json 2>/dev/null >"$tmp/ds-$lv.json"
  d_acc="$(json cpu <"$tmp/ds-$lv.json")"
  d_cyc="$(json cpu-cycle <"$tmp/ds-$lv.json")"
  printf '%-9s %-22s %12s %12s %7.2f\n' "$lv" "acceleration (f64)" "$c_acc" "$d_acc" "$(python3 -c "print($d_acc/$c_acc)")"
  printf '%-9s %-22s %12s %12s %7.2f\n' "$lv" "cycle WLTC 3b (f64)" "$c_cyc" "$d_cyc" "$(python3 -c "print($d_cyc/$c_cyc)")"
done
