//! `drivespace._native`: the Python binding's Rust half. A thin layer over the library: it
//! loads a scan file, runs what the CLI runs (`simulate --json`, `optimize --json`, `scan`)
//! and the batch evaluator ([`drivespace::scan::evaluate::evaluate_points`]), and hands
//! columns to Python as little-endian bytes that NumPy reads without another copy. The
//! Python package (`python/drivespace/__init__.py`) builds the user's objects from them.
//!
//! Every library error becomes a Python exception with the CLI's one-line message, and the
//! file, key and value as attributes; nothing here panics on bad input.

use std::path::PathBuf;

use drivespace::columnar::Data;
use drivespace::model::params::ParamPath;
use drivespace::scan::Scan;
use drivespace::sim::select::{Backend, BackendChoice};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyList};

create_exception!(
    _native,
    DrivespaceError,
    PyException,
    "A drivespace run failed (a GPU error, an output that could not be written)."
);
create_exception!(
    _native,
    InputError,
    DrivespaceError,
    "Bad input: a scan file, key, value or argument that drivespace refuses (the CLI's exit code 2)."
);

/// The exception for a library error: the same one-line message as the CLI's, with `path`,
/// `key` and `value` attributes from the error's data (None where it carries none).
fn py_err(py: Python<'_>, e: drivespace::Error) -> PyErr {
    use drivespace::Error as E;
    let message = e.to_string();
    let path = match e.unkeyed() {
        E::Read { path, .. }
        | E::Write { path, .. }
        | E::Output { path, .. }
        | E::Parse { path, .. }
        | E::Invalid { path, .. } => Some(path.display().to_string()),
        _ => None,
    };
    let (key, value) = match e.key_value() {
        Some((k, v)) => (Some(k.to_string()), v.map(str::to_string)),
        None => (None, None),
    };
    let err = if e.is_input() { InputError::new_err(message) } else { DrivespaceError::new_err(message) };
    keyed_err(py, err, path, key, value)
}

/// `err` with its `path`, `key` and `value` attributes set.
fn keyed_err(py: Python<'_>, err: PyErr, path: Option<String>, key: Option<String>, value: Option<String>) -> PyErr {
    let v = err.value(py);
    // Setting attributes on a fresh exception instance cannot fail; were it to, the message
    // still carries everything.
    let _ = v.setattr("path", path);
    let _ = v.setattr("key", key);
    let _ = v.setattr("value", value);
    err
}

fn input_error(message: String) -> PyErr {
    InputError::new_err(message)
}

/// Backends chosen so far, by (name, adapter): choosing one opens and probes the adapters
/// (tens of milliseconds), which an optimiser's every `evaluate` call must not pay.
type Chosen = Vec<((String, Option<String>), (Backend, Option<String>))>;
static BACKENDS: std::sync::Mutex<Chosen> = std::sync::Mutex::new(Vec::new());

fn backend(py: Python<'_>, name: &str, adapter: Option<&str>) -> PyResult<(Backend, Option<String>)> {
    let choice = match name {
        "auto" => BackendChoice::Auto,
        "cpu" => BackendChoice::Cpu,
        "cpu-f32" => BackendChoice::CpuF32,
        "gpu" => BackendChoice::Gpu,
        other => {
            return Err(input_error(format!("backend = {other:?}: one of \"auto\", \"cpu\", \"cpu-f32\", \"gpu\"")));
        }
    };
    let key = (name.to_string(), adapter.map(str::to_string));
    let mut chosen = BACKENDS.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((_, b)) = chosen.iter().find(|(k, _)| *k == key) {
        return Ok(b.clone());
    }
    let b = drivespace::sim::select::select(choice, adapter).map_err(|e| py_err(py, e))?;
    chosen.push((key, b.clone()));
    Ok(b)
}

/// Points `evaluate` runs between two checks for signals (about 0.1-0.5 s of work on two
/// cores for an acceleration run with two drive cycles).
const EVALUATE_PIECE_POINTS: usize = 16_384;

/// Columns handed to Python: `(name, kind, payload)`.
type Columns<'py> = Vec<(String, &'static str, Bound<'py, PyAny>)>;

fn f64_bytes<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyAny> {
    PyBytes::new(py, bytemuck::cast_slice(v)).into_any()
}

/// Columns as `(name, kind, payload)`: kind "f64" (bytes, NaN where there is no value),
/// "i64" (bytes) or "str" (a list).
fn columns<'py>(py: Python<'py>, cols: Vec<drivespace::columnar::Column>) -> PyResult<Columns<'py>> {
    cols.into_iter()
        .map(|c| {
            Ok(match c.data {
                Data::F64(v) => {
                    let v: Vec<f64> = v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect();
                    (c.name, "f64", f64_bytes(py, &v))
                }
                Data::I64(v) => (c.name, "i64", PyBytes::new(py, bytemuck::cast_slice(&v)).into_any()),
                Data::Str(v) => (c.name, "str", PyList::new(py, v)?.into_any()),
            })
        })
        .collect()
}

/// A scan file as loaded, with its `--set` overrides.
#[pyclass(frozen, module = "drivespace._native")]
struct NativeScan {
    scan: Scan,
    path: PathBuf,
    sets: Vec<String>,
}

#[pyfunction]
#[pyo3(signature = (path, sets = Vec::new()))]
fn load(py: Python<'_>, path: PathBuf, sets: Vec<String>) -> PyResult<NativeScan> {
    let scan = Scan::load(&path, &sets).map_err(|e| py_err(py, e))?;
    Ok(NativeScan { scan, path, sets })
}

#[pymethods]
impl NativeScan {
    #[getter]
    fn name(&self) -> String {
        self.scan.name.clone()
    }

    /// Warnings about inputs far outside production cars (as the CLI prints them).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.scan.warnings.clone()
    }

    /// Every metric's name, in grid.csv's order.
    fn metric_names(&self) -> Vec<String> {
        self.scan.metric_names.entries.iter().map(|e| e.0.clone()).collect()
    }

    fn objective_names(&self) -> Vec<String> {
        self.scan.objectives.iter().map(|o| o.objective.name.clone()).collect()
    }

    /// The file's `[[design]]` variables: (path, min, max, start).
    fn design_variables(&self) -> Vec<(String, f64, f64, f64)> {
        self.scan.design_vars.iter().map(|d| (d.path.name().to_string(), d.min, d.max, d.start)).collect()
    }

    /// The file's scan axes: (path, min, max, points); empty without a `[scan]` section.
    fn axes(&self) -> Vec<(String, f64, f64, usize)> {
        self.scan
            .grid
            .as_ref()
            .map(|g| g.axes.iter().map(|a| (a.path.name().to_string(), a.min, a.max, a.points)).collect())
            .unwrap_or_default()
    }

    /// `drivespace simulate --json` as a JSON text, with `cycles` driven besides the file's.
    #[pyo3(signature = (cycles = Vec::new()))]
    fn simulate_json(&self, py: Python<'_>, cycles: Vec<String>) -> PyResult<String> {
        let scan = if cycles.is_empty() {
            self.scan.clone()
        } else {
            Scan::load_nominal(&self.path, &self.sets, &cycles).map_err(|e| py_err(py, e))?
        };
        let r = py.detach(|| {
            drivespace::scan::api::nominal_metrics(&scan).map(|m| drivespace::scan::api::simulate_json(&scan, &m))
        });
        Ok(r.map_err(|e| py_err(py, e))?.to_string())
    }

    /// `drivespace optimize --json` as a JSON text.
    #[pyo3(signature = (objective, start = None))]
    fn optimize_json(&self, py: Python<'_>, objective: &str, start: Option<Vec<f64>>) -> PyResult<String> {
        let scan = &self.scan;
        let r = py.detach(|| drivespace::scan::api::optimize(scan, objective, start));
        let (k, o) = r.map_err(|e| py_err(py, e))?;
        Ok(drivespace::scan::api::optimum_json(scan, k, &o).to_string())
    }

    /// The grid on `backend`: its columns (grid.parquet's, without the cell number) and the
    /// summary as a JSON text. With `out`, every output the CLI writes goes there too.
    #[pyo3(signature = (backend = "auto", adapter = None, full = false, out = None))]
    fn scan<'py>(
        &self,
        py: Python<'py>,
        backend: &str,
        adapter: Option<&str>,
        full: bool,
        out: Option<PathBuf>,
    ) -> PyResult<(Columns<'py>, String)> {
        let (b, notice) = self::backend(py, backend, adapter)?;
        let scan = &self.scan;
        let r = py.detach(|| {
            let mut opts = drivespace::scan::pipeline::RunOptions::new(&b);
            opts.notice = notice.as_deref();
            opts.full = full;
            match &out {
                Some(dir) => drivespace::scan::pipeline::run_scan_grid(scan, &opts, dir),
                None => drivespace::scan::pipeline::scan_in_memory(scan, &opts).map(|(g, _, s)| (s, g)),
            }
        });
        let (summary, grid) = r.map_err(|e| py_err(py, e))?;
        let cols = drivespace::scan::gridfile::grid_columns(scan, &grid, 0..grid.cells(), false);
        let cols = cols.into_iter().filter(|c| c.name != "cell").collect();
        Ok((columns(py, cols)?, summary.to_json()))
    }

    /// Every metric and objective of `n` design points in one lockstep run: `x` holds the
    /// points as `n * d` little-endian f64 (row-major), a value per path of `paths` (the
    /// file's design variables where None). Columns as [`NativeScan::scan`] gives them.
    #[pyo3(signature = (x, n, paths = None, backend = "auto", adapter = None, full = false))]
    #[allow(clippy::too_many_arguments)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        x: &[u8],
        n: usize,
        paths: Option<Vec<String>>,
        backend: &str,
        adapter: Option<&str>,
        full: bool,
    ) -> PyResult<Columns<'py>> {
        let scan = &self.scan;
        let paths: Vec<ParamPath> = match paths {
            None => scan.design_vars.iter().map(|d| d.path).collect(),
            Some(names) => names
                .iter()
                .map(|p| {
                    ParamPath::parse(p).ok_or_else(|| {
                        input_error(format!(
                            "paths: {p:?} is not a numeric key; one of {}",
                            ParamPath::all_names().join(", ")
                        ))
                    })
                })
                .collect::<PyResult<_>>()?,
        };
        if let Some((j, p)) = paths.iter().enumerate().find(|(j, p)| paths[..*j].contains(p)) {
            let first = paths.iter().position(|q| q == p).unwrap_or(0);
            return Err(keyed_err(
                py,
                input_error(format!(
                    "paths: {:?} is given twice (columns {first} and {j}); each column of x sets its own key",
                    p.name()
                )),
                None,
                Some(p.name().to_string()),
                None,
            ));
        }
        if paths.is_empty() {
            return Err(input_error(format!(
                "{}: design: no design variables ([[design]]); name the columns of x with paths=[...]",
                self.path.display()
            )));
        }
        let d = paths.len();
        if n.checked_mul(d).and_then(|v| v.checked_mul(8)) != Some(x.len()) {
            return Err(input_error(format!("x: {} bytes for {n} points of {d} values (f64)", x.len())));
        }
        let flat: Vec<f64> = x.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect();
        if let Some(k) = flat.iter().position(|v| !v.is_finite()) {
            return Err(input_error(format!("x[{}, {}] = {}: must be finite", k / d, k % d, flat[k])));
        }
        let xs: Vec<Vec<f64>> = flat.chunks_exact(d).map(<[f64]>::to_vec).collect();
        let (b, _) = self::backend(py, backend, adapter)?;
        // In pieces, with the signals checked between them: a Ctrl-C raises
        // KeyboardInterrupt after the piece at hand, not when the whole batch is done.
        let mut e: Option<drivespace::scan::evaluate::Evaluated> = None;
        for (k, piece) in xs.chunks(EVALUATE_PIECE_POINTS).enumerate() {
            let first = k * EVALUATE_PIECE_POINTS;
            let r =
                py.detach(|| drivespace::scan::evaluate::evaluate_points_from(scan, &b, &paths, piece, full, first));
            let part = r.map_err(|e| py_err(py, e))?;
            py.check_signals()?;
            match &mut e {
                None => e = Some(part),
                Some(all) => {
                    all.metrics.extend(part.metrics);
                    for (a, p) in all.objectives.iter_mut().zip(part.objectives) {
                        a.extend(p);
                    }
                }
            }
        }
        let e = e.ok_or_else(|| input_error("x: no points (n = 0)".into()))?;
        // The points' own columns, then the grid's result columns.
        let mut cols: Vec<drivespace::columnar::Column> = paths
            .iter()
            .enumerate()
            .map(|(j, p)| drivespace::columnar::Column {
                name: p.name().to_string(),
                data: Data::F64(xs.iter().map(|x| Some(x[j])).collect()),
            })
            .collect();
        let objectives: Vec<&[f64]> = e.objectives.iter().map(Vec::as_slice).collect();
        cols.extend(drivespace::scan::gridfile::result_columns(scan, &e.metrics, &objectives, Some(e.full_run)));
        columns(py, cols)
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_class::<NativeScan>()?;
    m.add("DrivespaceError", m.py().get_type::<DrivespaceError>())?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    Ok(())
}
