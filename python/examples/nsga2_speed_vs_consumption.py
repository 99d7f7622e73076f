"""NSGA-II (pymoo) with drivespace as its evaluation engine: 0-100 km/h time against WLTC
consumption for the Mini Cooper SE over final drive ratio x peak torque x battery size,
with at least 200 km of WLTC range and both cycles followed.

Each generation is one call of `Scan.evaluate`: the whole population in one lockstep run.
The battery's mass goes with its size (an estimate, below), so a bigger battery buys range
at the price of mass: slower and thirstier.

    python python/examples/nsga2_speed_vs_consumption.py [OUT_DIR]

writes OUT_DIR/nsga2_front.png and nsga2_front.csv (default out/python/).
"""

import os
import pathlib
import sys
import time

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

import drivespace

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "python"
QUICK = os.environ.get("DRIVESPACE_EXAMPLE_QUICK") == "1"

FILE = ROOT / "scans" / "mini-cooper-se-range.toml"
BODY_KG = 1450.0       # the file's vehicle.body_mass_kg, with its 28.9 kWh battery
USABLE_KWH = 28.9      # the file's battery.usable_kwh
# [E] pack mass per usable kWh: about 130 Wh/kg usable at pack level for a 2020 NMC pack.
KG_PER_KWH = 7.5

PATHS = ["vehicle.gear_ratio", "motor.max_torque_nm", "battery.usable_kwh", "vehicle.body_mass_kg"]
LOWER = np.array([4.0, 150.0, 20.0])
UPPER = np.array([14.0, 500.0, 60.0])


class MiniDesign(Problem):
    """x = (gear ratio, peak torque [Nm], usable battery [kWh]); minimise t100 and WLTC
    consumption subject to 200 km of WLTC range and no missed trace on WLTC or US06."""

    def __init__(self, scan):
        super().__init__(n_var=3, n_obj=2, n_ieq_constr=3, xl=LOWER, xu=UPPER)
        self.scan = scan
        self.calls = 0
        self.seconds = 0.0

    def _evaluate(self, x, out, *args, **kwargs):
        mass = BODY_KG + KG_PER_KWH * (x[:, 2] - USABLE_KWH)
        t = time.perf_counter()
        r = self.scan.evaluate(np.column_stack([x, mass]), paths=PATHS)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        t100 = np.nan_to_num(r["t100_s"], nan=60.0)  # never reaching 100 km/h: far off
        out["F"] = np.column_stack([t100, r["wltc3b_wh_per_km"]])
        out["G"] = np.column_stack([
            200.0 - np.nan_to_num(r["wltc3b_range_km"], nan=0.0),
            r["wltc3b_miss_s"],
            r["us06_miss_s"],
        ])


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    scan = drivespace.load(FILE)
    problem = MiniDesign(scan)
    pop, gens = (24, 4) if QUICK else (80, 40)
    res = minimize(problem, NSGA2(pop_size=pop), ("n_gen", gens), seed=1, verbose=False)
    order = np.argsort(res.F[:, 0])
    X, F = res.X[order], res.F[order]
    n_points = problem.calls * pop
    print(f"NSGA-II: {gens} generations of {pop}, {problem.calls} evaluate calls, "
          f"{problem.seconds:.2f} s in drivespace ({1e6 * problem.seconds / n_points:.0f} us per design)")
    print(f"{len(F)} non-dominated designs:")
    print("  ratio  torque_nm  battery_kwh  t100_s  wltc3b_wh_per_km")
    lines = ["gear_ratio,max_torque_nm,usable_kwh,t100_s,wltc3b_wh_per_km"]
    for x, f in zip(X, F):
        print(f"  {x[0]:5.2f}  {x[1]:9.0f}  {x[2]:11.1f}  {f[0]:6.2f}  {f[1]:16.1f}")
        lines.append(",".join(f"{v:.6g}" for v in [*x, *f]))
    (OUT / "nsga2_front.csv").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.2), dpi=100)
    sc = ax.scatter(F[:, 0], F[:, 1], c=X[:, 2], cmap="viridis", s=36, edgecolors="black", linewidths=0.4)
    ax.plot(F[:, 0], F[:, 1], color="grey", lw=0.8, zorder=0)
    fig.colorbar(sc, ax=ax, label="usable battery [kWh]")
    ax.set_xlabel("0-100 km/h time t100 [s]")
    ax.set_ylabel("WLTC consumption [Wh/km]")
    ax.set_title("Mini Cooper SE: NSGA-II over ratio x torque x battery (drivespace.evaluate)")
    ax.text(0.99, 0.98, "WLTC range >= 200 km, WLTC and US06 followed", transform=ax.transAxes,
            ha="right", va="top", fontsize=9, color="dimgrey")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(OUT / "nsga2_front.png")
    print(f"written: {OUT / 'nsga2_front.png'}, {OUT / 'nsga2_front.csv'}")


if __name__ == "__main__":
    main()
