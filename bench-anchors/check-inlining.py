#!/usr/bin/env python3
"""Check that each per-level entry of the one SIMD dispatch (src/sim/simd.rs: run_avx512,
run_avx2, run_baseline; one instance per lockstep kernel) has its kernel compiled into it.

For every instance: its size, how many instructions touch zmm / ymm registers, and every call
left inside it, with calls through the GOT resolved to their symbol. A kernel that was not
inlined shows up as a call into a function compiled for the baseline.

Usage: bench-anchors/check-inlining.py [path/to/drivespace]  (default target/release/drivespace)
"""
import bisect, collections, re, subprocess, sys

binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/drivespace"
run = lambda *a: subprocess.run(a, check=True, capture_output=True, text=True).stdout
syms = []
for line in run("nm", "-C", "-n", "--defined-only", binary).splitlines():
    parts = line.split(" ", 2)
    if len(parts) == 3:
        syms.append((int(parts[0], 16), parts[2]))
addrs = [a for a, _ in syms]

def name_at(x):
    i = bisect.bisect_right(addrs, x) - 1
    return re.sub(r"::h[0-9a-f]{16}$", "", syms[i][1]) if i >= 0 else hex(x)

got = {}
for line in run("objdump", "-R", binary).splitlines():
    m = re.match(r"([0-9a-f]+) R_X86_64_(?:RELATIVE\s+\*ABS\*\+0x([0-9a-f]+)|\w+\s+(\S+))", line)
    if m:
        got[int(m.group(1), 16)] = name_at(int(m.group(2), 16)) if m.group(2) else m.group(3)

entries = [(a, n) for a, n in syms if re.fullmatch(r"drivespace::sim::simd::run_(avx512|avx2|baseline)", n)]
for addr, name in entries:
    end = addrs[bisect.bisect_right(addrs, addr)]
    body = run("objdump", "-d", "--no-show-raw-insn", f"--start-address={addr}", f"--stop-address={end}", binary)
    insns = [l for l in body.splitlines() if re.match(r"\s+[0-9a-f]+:\t", l)]
    calls = collections.Counter()
    for l in insns:
        if "\tcall" not in l:
            continue
        m = re.search(r"call\s+[0-9a-f]+ <([^>]+)>", l)
        if m:
            calls[re.sub(r"::h[0-9a-f]{16}", "", m.group(1))] += 1
            continue
        m = re.search(r"# ([0-9a-f]+) <", l)
        calls[got.get(int(m.group(1), 16), "GOT") if m else "indirect (register: memcpy/memset)"] += 1
    zmm = sum("zmm" in l for l in insns)
    ymm = sum("ymm" in l for l in insns)
    print(f"{name.rsplit('::', 1)[1]} @{addr:#x}: {len(insns)} instructions, {zmm} with zmm, {ymm} with ymm")
    for c, n in sorted(calls.items(), key=lambda kv: -kv[1]):
        print(f"    {n:4d} x {c}")
