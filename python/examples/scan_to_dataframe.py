"""A scan as a data frame: the Mini's grid of ratio x peak torque with WLTC and US06, then
the designs that reach 100 km/h in 8 s and follow both cycles, by consumption.

    python python/examples/scan_to_dataframe.py
"""

import pathlib

import drivespace

ROOT = pathlib.Path(__file__).resolve().parents[2]

scan = drivespace.load(ROOT / "scans" / "mini-cooper-se-range.toml", set={"scan.starts": 1})
table, summary = scan.scan()
print(f"{table.num_rows} cells, {table.num_columns} columns on {summary['backend_detail']}")

try:
    import polars as pl
except ImportError:
    pl = None

if pl is not None:
    df = pl.from_arrow(table)  # shares the Arrow buffers
    best = (
        df.filter((pl.col("t100_s") <= 8.0) & (pl.col("wltc3b_miss_s") == 0) & (pl.col("us06_miss_s") == 0))
        .sort("wltc3b_wh_per_km")
        .select(["vehicle.gear_ratio", "motor.max_torque_nm", "t100_s", "wltc3b_wh_per_km", "wltc3b_range_km"])
        .head(5)
    )
else:
    df = table.to_pandas()
    ok = (df["t100_s"] <= 8.0) & (df["wltc3b_miss_s"] == 0) & (df["us06_miss_s"] == 0)
    best = (
        df[ok]
        .sort_values("wltc3b_wh_per_km")[
            ["vehicle.gear_ratio", "motor.max_torque_nm", "t100_s", "wltc3b_wh_per_km", "wltc3b_range_km"]
        ]
        .head(5)
    )
print("the five most frugal designs with t100 <= 8 s:")
print(best)
opt = summary["objectives"]["frugal_8s"]["best"]
print(f"refined optimum of frugal_8s: {opt['x']}, {opt['wltc3b_wh_per_km']:.1f} Wh/km, feasible: {opt['feasible']}")
