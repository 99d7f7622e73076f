#!/usr/bin/env bash
# One run, on this machine (any x86-64), of the C anchors and `drivespace bench`, so that the
# ratios compare figures taken together. Every C anchor runs as one process per core, at the
# same time, and the figures are added; drivespace runs on its rayon pool (every core).
#
# For each instruction-set level this CPU has (AVX-512, AVX2 + FMA, the SSE2 baseline):
# the hand-vectorised C kernels (hand.c: acceleration; cycle.c: WLTC 3b) in f64 and in f32,
# then `DRIVESPACE_SIMD=<level> drivespace bench --backend cpu` and `--backend cpu-f32`, and
# the ratios. Last, where a Vulkan adapter exists, `drivespace bench --backend gpu` against the
# auto-vectorised C f32 kernel.
#
# On a shared machine the figures move by more than the margins between them. Noise only
# slows a run, so each figure is the best of ROUNDS (default 3), and the rounds alternate
# the C kernels and drivespace, so that a slow spell falls on both.
set -euo pipefail
rounds="${ROUNDS:-3}"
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
# The larger of two figures (the first may be empty).
best() { python3 -c 'import sys; print("%.3e" % max(float(x) for x in sys.argv[1:] if x))' "$@"; }

# The auto-vectorised anchors of the f32 and block kernels (gcc's default width).
gcc -O3 -march=native -ffp-contract=off -fno-trapping-math -DREAL=float -o "$tmp/mem32" "$here/ref.c" -lm
gcc -O3 -march=native -ffp-contract=off -fno-trapping-math -DL=64 -o "$tmp/blk64" "$here/blk.c" -lm
printf '%-62s %s\n' "C f32, stepped through memory (auto-vectorised)" "$(all_cores config-steps/s "$tmp/mem32")"
printf '%-62s %s\n' "C f64, block of 64 lanes (auto-vectorised)" "$(all_cores config-steps/s "$tmp/blk64")"

# "C hand": contracted to FMA where the level has it (gcc's default in GNU C); "no FMA": the
# same kernel with -ffp-contract=off, the IEEE operations drivespace runs (it keeps every
# product and sum rounded, so that each level gives the reference's result bit for bit).
printf '\n%-9s %-20s %11s %11s %11s %6s %6s\n' level workload "C hand" "C no FMA" drivespace ratio "no FMA"
for lv in "${levels[@]}"; do
  case $lv in
    avx512) isa=512; f="-mavx512f -mavx512dq -mavx512vl -mavx2 -mfma"; nv=4; nvc=2 ;;
    avx2) isa=256; f="-mavx2 -mfma"; nv=4; nvc=4 ;;
    baseline) isa=128; f="-msse2"; nv=4; nvc=1 ;;
  esac
  # The block sizes are the best of NV = 1, 2, 4, 8 measured on the machine of BENCHMARKS.md.
  gcc -O3 $f -ffp-contract=fast -DISA=$isa -DNV=$nv -o "$tmp/hand-$lv" "$here/hand.c"
  gcc -O3 $f -ffp-contract=fast -DISA=$isa -DNV=$nvc -o "$tmp/cycle-$lv" "$here/cycle.c" -lm
  gcc -O3 $f -ffp-contract=off -DISA=$isa -DNV=$nv -o "$tmp/hand-nofma-$lv" "$here/hand.c"
  gcc -O3 $f -ffp-contract=off -DISA=$isa -DNV=$nvc -o "$tmp/cycle-nofma-$lv" "$here/cycle.c" -lm
  c_acc= c_cyc= n_acc= n_cyc= d_acc= d_cyc=
  for _ in $(seq "$rounds"); do
    c_acc="$(best "$c_acc" "$(all_cores config-steps/s "$tmp/hand-$lv")")"
    c_cyc="$(best "$c_cyc" "$(all_cores config-intervals/s "$tmp/cycle-$lv" "$trace")")"
    n_acc="$(best "$n_acc" "$(all_cores config-steps/s "$tmp/hand-nofma-$lv")")"
    n_cyc="$(best "$n_cyc" "$(all_cores config-intervals/s "$tmp/cycle-nofma-$lv" "$trace")")"
    DRIVESPACE_SIMD=$lv "$bin" bench --backend cpu --reps 3 --json 2>/dev/null >"$tmp/ds-$lv.json"
    d_acc="$(best "$d_acc" "$(json cpu <"$tmp/ds-$lv.json")")"
    d_cyc="$(best "$d_cyc" "$(json cpu-cycle <"$tmp/ds-$lv.json")")"
  done
  row() { printf '%-9s %-20s %11s %11s %11s %6.2f %6.2f\n' "$lv" "$1" "$2" "$3" "$4" "$(python3 -c "print($4/$2)")" "$(python3 -c "print($4/$3)")"; }
  row "acceleration (f64)" "$c_acc" "$n_acc" "$d_acc"
  row "cycle WLTC 3b (f64)" "$c_cyc" "$n_cyc" "$d_cyc"
  # f32: "C hand" is the kernel with the compensated (Kahan) sums drivespace's cpu-f32 and the
  # GPU kernels keep, without FMA (-ffp-contract=off: the compensation needs its roundings);
  # "C no Kahan" the plain f32 sums, the ceiling without the compensation.
  gcc -O3 $f -ffp-contract=off -DF32 -DISA=$isa -DNV=4 -o "$tmp/hand32-$lv" "$here/hand.c"
  gcc -O3 $f -ffp-contract=off -DF32 -DNOKAHAN -DISA=$isa -DNV=4 -o "$tmp/hand32nk-$lv" "$here/hand.c"
  gcc -O3 $f -ffp-contract=off -DF32 -DISA=$isa -DNV=$nvc -o "$tmp/cycle32-$lv" "$here/cycle.c" -lm
  gcc -O3 $f -ffp-contract=off -DF32 -DNOKAHAN -DISA=$isa -DNV=$nvc -o "$tmp/cycle32nk-$lv" "$here/cycle.c" -lm
  c_acc= c_cyc= n_acc= n_cyc= d_acc= d_cyc=
  for _ in $(seq "$rounds"); do
    c_acc="$(best "$c_acc" "$(all_cores config-steps/s "$tmp/hand32-$lv")")"
    n_acc="$(best "$n_acc" "$(all_cores config-steps/s "$tmp/hand32nk-$lv")")"
    c_cyc="$(best "$c_cyc" "$(all_cores config-intervals/s "$tmp/cycle32-$lv" "$trace")")"
    n_cyc="$(best "$n_cyc" "$(all_cores config-intervals/s "$tmp/cycle32nk-$lv" "$trace")")"
    DRIVESPACE_SIMD=$lv "$bin" bench --backend cpu-f32 --reps 3 --json 2>/dev/null >"$tmp/ds32-$lv.json"
    d_acc="$(best "$d_acc" "$(json cpu-f32 <"$tmp/ds32-$lv.json")")"
    d_cyc="$(best "$d_cyc" "$(json cpu-f32-cycle <"$tmp/ds32-$lv.json")")"
  done
  row "acceleration (f32)" "$c_acc" "$n_acc" "$d_acc"
  row "cycle WLTC 3b (f32)" "$c_cyc" "$n_cyc" "$d_cyc"
done
echo
echo "f64 rows: C hand = with FMA, C no FMA = without; f32 rows: C hand = Kahan sums, no FMA;"
echo "C no FMA column = plain f32 sums (no Kahan). ratio = drivespace / C hand."
echo "Each figure: the best of $rounds rounds (ROUNDS), C and drivespace alternating."

# The WGSL kernels on the machine's Vulkan adapter (lavapipe where there is no GPU) against
# the auto-vectorised C f32 kernel, run again just before so that the two are side by side;
# the cycle kernel beside the hand-vectorised C f32 cycle kernel of the first level.
echo
if "$bin" bench --backend gpu --reps 3 --json 2>/dev/null >"$tmp/gpu.json"; then
  c_mem= c_cyc= g_acc= g_cyc=
  for r in $(seq "$rounds"); do
    c_mem="$(best "$c_mem" "$(all_cores config-steps/s "$tmp/mem32")")"
    c_cyc="$(best "$c_cyc" "$(all_cores config-intervals/s "$tmp/cycle32-${levels[0]}" "$trace")")"
    [[ $r == 1 ]] || "$bin" bench --backend gpu --reps 3 --json 2>/dev/null >"$tmp/gpu.json"
    g_acc="$(best "$g_acc" "$(json gpu <"$tmp/gpu.json")")"
    g_cyc="$(best "$g_cyc" "$(json gpu-cycle <"$tmp/gpu.json")")"
  done
  adapter="$(python3 -c 'import json,sys; print(json.load(sys.stdin)["gpu"]["detail"])' <"$tmp/gpu.json")"
  echo "gpu: $adapter"
  printf '%-30s %11s %11s %6s\n' workload "C f32" drivespace ratio
  printf '%-30s %11s %11s %6.2f\n' "acceleration (C auto-vec.)" "$c_mem" "$g_acc" "$(python3 -c "print($g_acc/$c_mem)")"
  printf '%-30s %11s %11s %6.2f\n' "cycle WLTC 3b (C hand, ${levels[0]})" "$c_cyc" "$g_cyc" "$(python3 -c "print($g_cyc/$c_cyc)")"
else
  echo "gpu: no adapter (drivespace bench --backend gpu failed); the WGSL rows are skipped"
fi
