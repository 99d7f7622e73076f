"""drivespace in Python: the engine behind the `drivespace` command, as a library.

    import drivespace
    scan = drivespace.load("scans/mini-cooper-se-range.toml", set={"vehicle.body_mass_kg": 1400})
    scan.simulate(cycles=["udds"])          # the metrics, as `drivespace simulate --json`
    table, summary = scan.scan()            # the grid as a pyarrow Table, and summary.json
    scan.optimize("frugal_8s")              # Nelder-Mead, as `drivespace optimize --json`
    scan.evaluate(x)                        # (n, d) design points in one lockstep run

Every quantity is in SI under the names grid.csv uses (`t100_s`, `vmax_m_s`,
`wltc3b_wh_per_km`). Bad input raises `drivespace.InputError` (a `DrivespaceError`) with the
CLI's one-line message and `path`, `key` and `value` attributes.
"""

from __future__ import annotations

import json
import os
import warnings as _warnings
from typing import Any, Mapping, Sequence

import numpy as np

from . import _native
from ._native import DrivespaceError, InputError

__all__ = ["DrivespaceError", "InputError", "Scan", "load", "toml_value"]


def toml_value(v: Any) -> str:
    """A Python value as the TOML text a `--set` takes."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        i = int(v)
        if not -(2**63) <= i < 2**63:
            raise InputError(f"set: {v!r} is outside the 64-bit integer range of TOML (give a float)")
        return repr(i)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not np.isfinite(f):
            raise InputError(f"set: {v!r} is not a finite number")
        return repr(f)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise InputError(f"set: {v!r}: a number, bool, string, list or dict")


def _toml_string(s: str) -> str:
    """A TOML basic string: any Unicode text as it is, with the quote, the backslash and
    the control characters escaped (TOML's rule; JSON's escapes differ for DEL and for
    characters beyond the BMP)."""
    out = []
    for c in s:
        o = ord(c)
        if 0xD800 <= o <= 0xDFFF:
            raise InputError(f"set: {s!r} holds a lone surrogate (U+{o:04X}), which is not text")
        if c in '"\\':
            out.append("\\" + c)
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04X}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _toml_key(k: Any) -> str:
    """A key of an inline table: bare where TOML allows it, else quoted."""
    k = str(k)
    if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k):
        return k
    return _toml_string(k)


def _column(kind: str, payload: Any) -> Any:
    if kind == "f64":
        return np.frombuffer(payload, dtype="<f8")
    if kind == "i64":
        return np.frombuffer(payload, dtype="<i8")
    return payload


def _columns(cols: Sequence[tuple[str, str, Any]]) -> dict[str, Any]:
    return {name: _column(kind, payload) for name, kind, payload in cols}


def _table(cols: dict[str, Any]):
    """A pyarrow Table over the NumPy columns (no copy of the values; NaN is null)."""
    import pyarrow as pa

    arrays = {}
    for name, v in cols.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            arrays[name] = pa.array(v, mask=np.isnan(v))
        else:
            arrays[name] = pa.array(v)
    return pa.table(arrays)


class Scan:
    """A scan file as loaded (with its overrides). Made by :func:`load`."""

    def __init__(self, native: Any):
        self._native = native

    @property
    def name(self) -> str:
        return self._native.name

    @property
    def warnings(self) -> list[str]:
        """Inputs far outside production cars, with the likely unit mistake."""
        return list(self._native.warnings)

    @property
    def metric_names(self) -> list[str]:
        return list(self._native.metric_names())

    @property
    def objective_names(self) -> list[str]:
        return list(self._native.objective_names())

    @property
    def design_variables(self) -> list[dict[str, Any]]:
        """The file's `[[design]]` variables: path, min, max and start."""
        return [dict(path=p, min=lo, max=hi, start=s) for p, lo, hi, s in self._native.design_variables()]

    @property
    def axes(self) -> list[dict[str, Any]]:
        """The file's scan axes: path, min, max and points."""
        return [dict(path=p, min=lo, max=hi, points=n) for p, lo, hi, n in self._native.axes()]

    def simulate(self, cycles: Sequence[str] = ()) -> dict[str, Any]:
        """The nominal design's metrics, as `drivespace simulate --json` prints them
        (None where an event is not reached); `cycles` are driven besides the file's."""
        return json.loads(self._native.simulate_json(list(cycles)))

    def optimize(self, objective: str, start: Sequence[float] | None = None) -> dict[str, Any]:
        """Nelder-Mead on one objective, as `drivespace optimize --json` prints it."""
        s = None if start is None else [float(v) for v in start]
        return json.loads(self._native.optimize_json(objective, s))

    def scan(self, backend: str = "auto", full: bool = False, out: str | None = None,
             adapter: str | None = None):
        """Evaluate the file's grid and refine each objective: returns the grid as a pyarrow
        Table (grid.parquet's columns; `.to_pandas()`, or `polars.from_arrow(t)` without a
        copy) and the summary (summary.json, as a dict). With `out`, the CLI's outputs
        (figures, reports, grid files) are written to that folder too."""
        cols, summary = self._native.scan(backend, adapter, full, None if out is None else str(out))
        return _table(_columns(cols)), json.loads(summary)

    def evaluate(self, x: Any, paths: Sequence[str] | None = None, backend: str = "auto",
                 full: bool = False, adapter: str | None = None) -> dict[str, np.ndarray]:
        """Every metric and objective of the design points `x`, an (n, d) array with one
        column per design variable of the file (or per path of `paths`), in one lockstep
        run on `backend` (the GIL released while it runs). Returns a dict of NumPy arrays
        of length n under grid.csv's names (NaN where an event is not reached), the points'
        own columns first. A point that does not resolve (a negative mass) raises
        InputError naming its row."""
        if np.ma.isMaskedArray(x) and np.ma.getmaskarray(x).any():
            rows = sorted(set(np.argwhere(np.ma.getmaskarray(x)).reshape(-1, np.ndim(x))[:, 0].tolist()))
            raise InputError(f"x: masked values in rows {rows[:10]}: fill or drop them (a mask is not a value)")
        a = np.ascontiguousarray(np.asarray(np.ma.getdata(x), dtype="<f8"))
        if a.ndim == 1:
            a = a.reshape(1, -1)
        if a.ndim != 2:
            raise InputError(f"x: an (n, d) array, not one of shape {a.shape}")
        p = None if paths is None else [str(v) for v in paths]
        d = len(p) if p is not None else len(self._native.design_variables())
        if a.shape[1] != d:
            names = p if p is not None else [v[0] for v in self._native.design_variables()]
            raise InputError(f"x: {a.shape[1]} columns for {d} design variables ({', '.join(names)})")
        cols = self._native.evaluate(a.tobytes(), a.shape[0], p, backend, adapter, full)
        return _columns(cols)


def load(path: str, set: Mapping[str, Any] | None = None) -> Scan:
    """Load a scan file, with overrides as `--set` gives them: `{"vehicle.gear_ratio": 9,
    "scan.starts": 0}` (values as Python numbers, bools, strings, lists or dicts)."""
    sets = [f"{k}={toml_value(v)}" for k, v in (set or {}).items()]
    s = Scan(_native.load(os.fsdecode(os.fspath(path)), sets))
    for w in s.warnings:
        _warnings.warn(w, stacklevel=2)
    return s
