"""The Python package against the CLI it wraps: the same numbers for the same points,
errors as exceptions with the CLI's message, and the examples run."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import drivespace

ROOT = pathlib.Path(__file__).resolve().parents[2]
RANGE = str(ROOT / "scans" / "mini-cooper-se-range.toml")
MINI = str(ROOT / "scans" / "mini-cooper-se.toml")
# The CLI of the same checkout (cargo test --release or cargo build --release builds it).
CLI = os.environ.get("DRIVESPACE_CLI", str(ROOT / "target" / "release" / "drivespace"))
# A small grid: the CLI's grid.csv and evaluate() of its points are compared cell by cell.
SMALL = {
    "scan.axes": [
        {"path": "vehicle.gear_ratio", "min": 4.0, "max": 14.0, "points": 9},
        {"path": "motor.max_torque_nm", "min": 150.0, "max": 500.0, "points": 7},
    ],
    "scan.starts": 1,
}


def cli(*args):
    r = subprocess.run([CLI, *args], capture_output=True, text=True, cwd=ROOT)
    return r.returncode, r.stdout, r.stderr


def sets(d):
    out = []
    for k, v in d.items():
        out += ["--set", f"{k}={drivespace.toml_value(v)}"]
    return out


def read_csv(path):
    lines = pathlib.Path(path).read_text().splitlines()
    head = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    return head, rows


def test_simulate_equals_the_cli_json():
    scan = drivespace.load(RANGE, set={"vehicle.body_mass_kg": 1400.0})
    got = scan.simulate(cycles=["udds"])
    code, out, err = cli("simulate", RANGE, "--set", "vehicle.body_mass_kg=1400.0", "--cycle", "udds", "--json")
    assert code == 0, err
    want = json.loads(out)
    assert got == want
    assert got["udds_wh_per_km"] > 0 and got["t100_s"] > 0


def test_evaluate_equals_the_cli_grid(tmp_path):
    code, _, err = cli("scan", RANGE, "--backend", "cpu", "--out", str(tmp_path / "out"), *sets(SMALL))
    assert code == 0, err
    head, rows = read_csv(tmp_path / "out" / "grid.csv")
    scan = drivespace.load(RANGE, set=SMALL)
    axes = [a["path"] for a in scan.axes]
    x = np.array([[float(r[head.index(a)]) for a in axes] for r in rows])
    got = scan.evaluate(x, paths=axes, backend="cpu")
    compared = 0
    for name in scan.metric_names + scan.objective_names:
        col = head.index(name)
        want = np.array([float(r[col]) if r[col] else np.nan for r in rows])
        g = got[name]
        assert np.array_equal(np.isnan(g), np.isnan(want)), name
        ok = ~np.isnan(want)
        # The CSV prints the shortest text that reads back as the same f64.
        assert np.array_equal(g[ok], want[ok]), name
        compared += 1
    assert compared > 20
    assert list(got["vmax_limited_by"]) == [r[head.index("vmax_limited_by")] for r in rows]


def test_evaluate_over_the_design_variables_and_in_bulk():
    scan = drivespace.load(RANGE)
    names = [d["path"] for d in scan.design_variables]
    assert names == ["motor.max_torque_nm", "vehicle.gear_ratio"]
    rng = np.random.default_rng(7)
    x = np.column_stack([rng.uniform(150, 500, 2000), rng.uniform(4, 14, 2000)])
    r = scan.evaluate(x, backend="cpu")
    assert r["t100_s"].shape == (2000,) and np.array_equal(r["vehicle.gear_ratio"], x[:, 1])
    # One point alone gives what it gives among the many (lockstep lanes are independent).
    one = scan.evaluate(x[123], backend="cpu")
    for k in ("t100_s", "wltc3b_wh_per_km", "frugal_8s"):
        assert one[k][0] == r[k][123], k
    # A quicker car (more torque) at the same ratio.
    pair = scan.evaluate([[250.0, 9.0], [400.0, 9.0]], backend="cpu")
    assert pair["t100_s"][1] < pair["t100_s"][0]


def test_scan_returns_the_grid_and_summary(tmp_path):
    scan = drivespace.load(RANGE, set=SMALL)
    table, summary = scan.scan(backend="cpu")
    assert table.num_rows == 63 and "t100_s" in table.column_names and "cell" not in table.column_names
    assert set(summary["objectives"]) == {"frugal_8s", "quickest_200km"}
    # Not reached is null, not NaN.
    t100 = table.column("t100_s")
    assert t100.null_count == int(np.isnan(np.array(t100.to_pylist(), dtype=float)).sum())
    # With out=, the CLI's outputs are written as well.
    table2, _ = scan.scan(backend="cpu", out=str(tmp_path / "o"))
    assert (tmp_path / "o" / "grid.parquet").exists() and (tmp_path / "o" / "report.html").exists()
    assert table2.column("frugal_8s").equals(table.column("frugal_8s"))


def test_optimize_equals_the_cli_json():
    scan = drivespace.load(RANGE)
    got = scan.optimize("frugal_8s")
    code, out, err = cli("optimize", RANGE, "--objective", "frugal_8s", "--json")
    assert code == 0, err
    assert got == json.loads(out)
    assert got["feasible"] is True


def test_errors_carry_the_cli_message_file_key_and_value(tmp_path):
    with pytest.raises(drivespace.InputError) as e:
        drivespace.load(RANGE, set={"vehicle.body_mass_kg": -5})
    code, _, err = cli("validate", RANGE, "--set", "vehicle.body_mass_kg=-5")
    assert code == 2 and str(e.value) in err
    assert (e.value.path, e.value.key, e.value.value) == (RANGE, "vehicle.body_mass_kg", "-5")
    assert isinstance(e.value, drivespace.DrivespaceError)
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \"x\"\n[vehicle\n")
    with pytest.raises(drivespace.InputError) as e:
        drivespace.load(str(bad))
    assert str(bad) in str(e.value)
    with pytest.raises(drivespace.InputError, match="no such file|cannot read"):
        drivespace.load(str(tmp_path / "missing.toml"))
    scan = drivespace.load(RANGE)
    with pytest.raises(drivespace.InputError, match="must be finite"):
        scan.evaluate([[np.nan, 9.0]])
    with pytest.raises(drivespace.InputError, match="2 columns for 1 design"):
        scan.evaluate([[300.0, 9.0]], paths=["vehicle.gear_ratio"])
    with pytest.raises(drivespace.InputError, match="not a numeric key"):
        scan.evaluate([[300.0]], paths=["vehicle.colour"])
    with pytest.raises(drivespace.InputError, match="point 1 .*body_mass_kg"):
        scan.evaluate([[1400.0], [-3.0]], paths=["vehicle.body_mass_kg"])
    with pytest.raises(drivespace.InputError, match="backend"):
        scan.evaluate([[300.0, 9.0]], backend="tpu")
    with pytest.raises(drivespace.InputError, match="no such objective|unknown objective|objective"):
        scan.optimize("nope")


def test_the_examples_run(tmp_path):
    pytest.importorskip("pymoo")
    pytest.importorskip("matplotlib")
    env = dict(os.environ, DRIVESPACE_EXAMPLE_QUICK="1", MPLBACKEND="Agg")
    for ex in ["nsga2_speed_vs_consumption.py", "scan_to_dataframe.py"]:
        r = subprocess.run([sys.executable, str(ROOT / "python" / "examples" / ex), str(tmp_path)],
                           capture_output=True, text=True, env=env, cwd=tmp_path)
        assert r.returncode == 0, ex + "\n" + r.stdout + r.stderr
    assert (tmp_path / "nsga2_front.png").stat().st_size > 10_000


def test_sharded_parts_are_ready_to_query(tmp_path):
    """The parts of a sharded scan read as one dataset, with row-group statistics (min, max,
    null count) on every column for predicate pushdown: what DuckDB and polars use."""
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    small = {"scan.axes": [
        {"path": "vehicle.gear_ratio", "min": 4.0, "max": 16.0, "points": 12},
        {"path": "motor.max_torque_nm", "min": 150.0, "max": 700.0, "points": 10},
        {"path": "vehicle.body_mass_kg", "min": 1250.0, "max": 1650.0, "points": 3},
    ]}
    four = str(ROOT / "scans" / "mini-cooper-se-4d.toml")
    views = {"scan.views": [["vehicle.gear_ratio", "motor.max_torque_nm"]]}
    for i in range(3):
        code, _, err = cli("scan", four, "--backend", "cpu", "--shard", f"{i}/3", "--out", str(tmp_path / "o"),
                           *sets({**small, **views}))
        assert code == 0, err
    parts = sorted((tmp_path / "o" / "parts").glob("*.parquet"))
    assert len(parts) == 3
    table = ds.dataset([str(p) for p in parts], format="parquet").to_table()
    assert table.num_rows == 12 * 10 * 3
    assert sorted(table.column("cell").to_pylist()) == list(range(360))
    for p in parts:
        md = pq.ParquetFile(p).metadata
        for g in range(md.num_row_groups):
            for c in range(md.num_columns):
                st = md.row_group(g).column(c).statistics
                assert st is not None and st.has_min_max, (p.name, md.row_group(g).column(c).path_in_schema)
    quick = ds.dataset([str(p) for p in parts], format="parquet").to_table(filter=ds.field("t100_s") <= 6.0)
    t100 = np.array(table.column("t100_s").to_pylist(), dtype=float)
    assert quick.num_rows == int(np.sum(t100 <= 6.0)) > 0


def test_two_motor_files_and_their_paths():
    awd = str(ROOT / "scans" / "cars" / "tesla-model3-lr-awd.toml")
    scan = drivespace.load(awd, set={"motors[1].gear_ratio": 10.0})
    got = scan.simulate(cycles=["wltc3b"])
    code, out, err = cli("simulate", awd, "--set", "motors[1].gear_ratio=10.0", "--cycle", "wltc3b", "--json")
    assert code == 0, err
    assert got == json.loads(out)
    assert got["motor1_gear_ratio"] == 10.0 and 0.0 < got["wltc3b_front_share"] < 1.0
    # Both motors' ratios as evaluate's paths: a point equals its simulate().
    r = scan.evaluate([[9.03, 10.0], [7.0, 12.0]], paths=["motors[0].gear_ratio", "motors[1].gear_ratio"],
                      backend="cpu")
    assert r["t100_s"][0] == got["t100_s"]
    assert r["motor1_gear_ratio"][1] == 12.0


def test_errors_carry_key_and_value_as_data():
    # A --set-style error: the key is the set's path, not the scan file's name.
    with pytest.raises(drivespace.InputError) as e:
        drivespace.load(MINI, set={"vehicle.no_such_key": 5})
    assert e.value.key == "vehicle.no_such_key" and e.value.value == "5", (e.value.key, e.value.value)
    with pytest.raises(drivespace.InputError) as e:
        drivespace.load(MINI, set={"scan.starts": "many"})
    assert e.value.key == "scan.starts", e.value.key
    # An evaluate error names the point's key and value as data, as its message does.
    scan = drivespace.load(RANGE)
    with pytest.raises(drivespace.InputError) as e:
        scan.evaluate([[1400.0], [-3.0]], paths=["vehicle.body_mass_kg"])
    assert (e.value.key, e.value.value) == ("vehicle.body_mass_kg", "-3"), (e.value.key, e.value.value)
    # The same path twice is refused, not one column dropped.
    with pytest.raises(drivespace.InputError, match="given twice") as e:
        scan.evaluate([[1400.0, 1500.0]], paths=["vehicle.body_mass_kg", "vehicle.body_mass_kg"])
    assert e.value.key == "vehicle.body_mass_kg"


def test_set_values_arrive_as_given():
    # Non-ASCII text (beyond the BMP too) arrives as text, not as escaped JSON.
    text = "café 🚗 \"quoted\" back\\slash tab\t del\x7f"
    summary = drivespace.load(MINI, set={**SMALL, "objectives.j3.description": text}).scan(backend="cpu")[1]
    assert summary["objectives"]["j3"]["description"] == text
    # The CLI takes the same text from toml_value.
    code, _, err = cli("validate", MINI, "--set", f"objectives.j3.description={drivespace.toml_value(text)}")
    assert code == 0, err
    # An int beyond 64 bits is refused with a reason, not "invalid type: a string".
    with pytest.raises(drivespace.InputError, match="64-bit"):
        drivespace.load(MINI, set={"vehicle.body_mass_kg": 2**70})
    with pytest.raises(drivespace.InputError, match="surrogate"):
        drivespace.load(MINI, set={"description": "\ud800"})
    # A path as bytes or as a PathLike is the path it names.
    assert drivespace.load(MINI.encode()).name == drivespace.load(pathlib.Path(MINI)).name


def test_evaluate_refuses_masked_values():
    scan = drivespace.load(RANGE)
    x = np.ma.masked_array([[300.0, 9.0], [300.0, 10.0]], mask=[[False, False], [True, False]])
    with pytest.raises(drivespace.InputError, match="masked values in rows \\[1\\]"):
        scan.evaluate(x, backend="cpu")
    # A masked array with nothing masked is its data.
    clear = np.ma.masked_array([[300.0, 9.0]], mask=False)
    assert scan.evaluate(clear, backend="cpu")["t100_s"][0] == scan.evaluate([[300.0, 9.0]], backend="cpu")["t100_s"][0]
    # The native call checks its byte count without wrapping.
    with pytest.raises(drivespace.InputError, match="bytes for"):
        scan._native.evaluate(b"\0" * 16, 2**62, None, "cpu", None, False)


def test_ctrl_c_interrupts_a_long_evaluate_promptly():
    import signal
    import threading
    import time

    scan = drivespace.load(RANGE)
    rng = np.random.default_rng(3)
    # Measure a piece, then size the batch to take at least 20 s.
    probe = np.column_stack([rng.uniform(150, 500, 2000), rng.uniform(4, 14, 2000)])
    t = time.perf_counter()
    scan.evaluate(probe, backend="cpu")
    per_point = (time.perf_counter() - t) / 2000
    n = max(int(20.0 / per_point), 200_000)
    x = np.column_stack([rng.uniform(150, 500, n), rng.uniform(4, 14, n)])
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    t = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        scan.evaluate(x, backend="cpu")
    elapsed = time.perf_counter() - t
    timer.cancel()
    # The signal came at 1 s; it is delivered after the piece at hand (16,384 points), well
    # before the batch would end (20 s or more).
    assert elapsed < 1.0 + 16_384 * per_point + 3.0, (elapsed, per_point, n)
