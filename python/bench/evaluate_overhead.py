"""Per-call cost of `Scan.evaluate` against the CLI's evaluation of the same cells.

    python python/bench/evaluate_overhead.py [FILE]

For n = 1, 10^3 and 10^5 points (the cells of a 40 x 25 and a 400 x 250 grid over gear
ratio x peak torque), the median of 5 calls of evaluate on the CPU lockstep, and the
evaluation stage (set-up, simulation, cycles, metrics) of `drivespace scan --starts 0` over
the same grid, read from its summary.json. Prints a Markdown table.
"""

import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

import drivespace

ROOT = pathlib.Path(__file__).resolve().parents[2]
FILE = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "scans" / "mini-cooper-se.toml")
CLI = os.environ.get("DRIVESPACE_CLI", str(ROOT / "target" / "release" / "drivespace"))
AXES = ["vehicle.gear_ratio", "motor.max_torque_nm"]


def grid(nx, ny):
    g = np.linspace(4.0, 16.0, nx)
    m = np.linspace(150.0, 700.0, ny)
    gg, mm = np.meshgrid(g, m)  # axis 0 fastest, as the scan numbers cells
    return np.column_stack([gg.ravel(), mm.ravel()])


def cli_eval_s(nx, ny):
    with tempfile.TemporaryDirectory() as d:
        axes = (f'scan.axes=[{{path="{AXES[0]}",min=4.0,max=16.0,points={nx}}},'
                f'{{path="{AXES[1]}",min=150.0,max=700.0,points={ny}}}]')
        t = time.perf_counter()
        subprocess.run([CLI, "scan", FILE, "--backend", "cpu", "--starts", "0", "--out", d + "/o", "--set", axes],
                       check=True, capture_output=True)
        wall = time.perf_counter() - t
        s = json.loads(pathlib.Path(d, "o", "summary.json").read_text())["timings_s"]
        return s["setup"] + s["simulate"] + s["cycles"] + s["metrics_objectives"], wall


scan = drivespace.load(FILE)
scan.evaluate(grid(2, 1)[:1], paths=AXES, backend="cpu")  # the backend chosen once
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
print(f"{FILE}, CPU lockstep, {cpu}, {os.cpu_count()} cores")
print("| points | evaluate (median of 5) | per point | CLI scan: evaluation stage | CLI scan: whole command |")
print("|---|---|---|---|---|")
for n, shape in [(1, None), (1000, (40, 25)), (100000, (400, 250))]:
    x = grid(*shape) if shape else grid(2, 1)[:1]
    times = []
    for _ in range(5):
        t = time.perf_counter()
        scan.evaluate(x, paths=AXES, backend="cpu")
        times.append(time.perf_counter() - t)
    med = sorted(times)[2]
    if shape:
        ev, wall = cli_eval_s(*shape)
        cli = f"{ev * 1e3:.2f} ms | {wall * 1e3:.0f} ms"
    else:
        cli = "- | -"
    print(f"| {n} | {med * 1e3:.3f} ms | {med / n * 1e6:.2f} us | {cli} |")
