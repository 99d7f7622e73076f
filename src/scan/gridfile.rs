//! The grid's files as a stream (stage 3a's storage): `grid.parquet` and `grid.csv` written
//! a chunk at a time ([`GridFiles`], [`ParquetStream`]), the grid's columns of a chunk
//! ([`grid_columns`]), and the sources that read chunks back ([`Source`]: a grid in memory,
//! or Parquet files, a row group at a time, [`decode`]d into chunks). It imports nothing of
//! the stream's folds, the shards or the outputs, which all use it.

use std::ops::Range;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::Scan;
use super::evaluate::{EvalTimings, Grid, MetricColumns};
use crate::columnar::{Column, Data, GroupReader};
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::model::TopSpeedLimit;
use crate::text::push_f64;

/// Where the second pass reads cells from.
pub trait Source {
    /// Call `f(first, chunk)` for every chunk (in cell order) that holds one of `want`
    /// (sorted).
    fn chunks(&mut self, want: &[usize], f: &mut dyn FnMut(usize, &Grid)) -> Result<()>;
}

/// A grid in memory: one chunk.
pub struct MemorySource<'a>(pub &'a Grid);

impl Source for MemorySource<'_> {
    fn chunks(&mut self, want: &[usize], f: &mut dyn FnMut(usize, &Grid)) -> Result<()> {
        if !want.is_empty() {
            f(0, self.0);
        }
        Ok(())
    }
}

/// Parquet files of the grid's columns, each holding cells `first ..` in order: a scan's
/// `grid.parquet`, or a merge's parts (which carry the exact merge's extra columns).
pub struct ParquetSource<'a> {
    pub scan: &'a Scan,
    pub files: Vec<(PathBuf, usize)>,
    pub full_run: bool,
}

impl ParquetSource<'_> {
    /// Every chunk whose cells meet `want` (every chunk where `None`), in cell order.
    pub fn each(&self, want: Option<&[usize]>, f: &mut dyn FnMut(usize, &Grid) -> Result<()>) -> Result<()> {
        for (path, first) in &self.files {
            let r = GroupReader::open(path)?;
            let mut at = *first;
            for g in 0..r.groups() {
                let n = r.group_rows(g);
                let range = at..at + n;
                at += n;
                if let Some(w) = want {
                    let i = w.partition_point(|&c| c < range.start);
                    if w.get(i).is_none_or(|&c| c >= range.end) {
                        continue;
                    }
                }
                let chunk = decode(self.scan, path, r.group(g)?, range.clone(), self.full_run)?;
                f(range.start, &chunk)?;
            }
        }
        Ok(())
    }
}

impl Source for ParquetSource<'_> {
    fn chunks(&mut self, want: &[usize], f: &mut dyn FnMut(usize, &Grid)) -> Result<()> {
        // Nothing wanted: the files are not opened (a scan's may still be being written).
        if want.is_empty() {
            return Ok(());
        }
        self.each(Some(want), &mut |first, chunk| {
            f(first, chunk);
            Ok(())
        })
    }
}

fn bad(p: &Path, m: impl Into<String>) -> Error {
    Error::Invalid { path: p.to_path_buf(), message: m.into() }
}

/// A row group of the grid's columns (cells `cells`) as a chunk: metrics and objectives
/// from their columns (the exact merge's extra columns where the file has them), the
/// traction ratio from its column or, where absent, from the cells' configurations.
pub fn decode(scan: &Scan, p: &Path, cols: Vec<Column>, cells: std::ops::Range<usize>, full_run: bool) -> Result<Grid> {
    let g = scan.grid_spec()?;
    let n = cells.len();
    let col = |name: &str| cols.iter().find(|c| c.name == name);
    let f64s = |name: &str| -> Result<&Vec<Option<f64>>> {
        match col(name).map(|c| &c.data) {
            Some(Data::F64(v)) if v.len() == n => Ok(v),
            Some(Data::F64(v)) => Err(bad(p, format!("column {name:?} has {} rows, not {n}", v.len()))),
            _ => Err(bad(p, format!("has no column {name:?}"))),
        }
    };
    match col("cell").map(|c| &c.data) {
        Some(Data::I64(v)) if v.len() == n && v.iter().zip(cells.start as i64..).all(|(&c, k)| c == k) => {}
        _ => return Err(bad(p, format!("rows do not hold cells {cells:?} in order (column \"cell\")"))),
    }
    let lim = match col("vmax_limited_by").map(|c| &c.data) {
        Some(Data::Str(v)) if v.len() == n => v,
        _ => return Err(bad(p, "has no column \"vmax_limited_by\" of its length")),
    };
    let mut metrics: Vec<Metrics> = vec![Metrics::blank(); n];
    for (name, id, _) in &scan.metric_names.entries {
        for (k, x) in f64s(name)?.iter().enumerate() {
            metrics[k].set(*id, *x);
        }
    }
    for (j, c) in scan.cycles.iter().enumerate() {
        if let Ok(v) = f64s(&format!("_{}_missed_intervals", c.name)) {
            for (k, x) in v.iter().enumerate() {
                if let Some(cm) = metrics[k].cycles.get_mut(j) {
                    cm.missed_intervals = x.unwrap_or(0.0) as u32;
                }
            }
        }
    }
    for (k, l) in lim.iter().enumerate() {
        metrics[k].vmax_limited_by =
            TopSpeedLimit::parse(l).ok_or_else(|| bad(p, format!("vmax_limited_by {l:?} in row {k}")))?;
    }
    // The objectives as written (a published grid.parquet leaves out what a run that stopped
    // early does not give, which a penalty may use, so they are not recomputed from it).
    let objectives: Vec<Vec<f64>> = scan
        .objectives
        .iter()
        .map(|o| {
            let name = &o.objective.name;
            f64s(name)?
                .iter()
                .enumerate()
                .map(|(k, x)| x.ok_or_else(|| bad(p, format!("column {name:?} is null in row {k}"))))
                .collect::<Result<Vec<f64>>>()
        })
        .collect::<Result<_>>()?;
    let traction_ratio = match f64s("_traction_ratio") {
        Ok(t) => Some(t.iter().map(|x| x.unwrap_or(f64::NAN)).collect()),
        Err(_) => super::evaluate::traction_ratios(scan, cells)?,
    };
    Ok(Grid {
        axes: g.axes.clone(),
        values: g.axes.iter().map(|a| a.values()).collect(),
        metrics,
        objectives,
        full_run,
        traction_ratio,
        timings: EvalTimings { setup: 0.0, simulate: 0.0, cycles: 0.0, metrics_objectives: 0.0 },
    })
}

/// A Parquet file written a chunk at a time, one row group per chunk.
pub struct ParquetStream {
    path: PathBuf,
    metadata: Vec<(String, String)>,
    writer: Option<(crate::columnar::GroupWriter<std::io::BufWriter<std::fs::File>>, Vec<Column>)>,
}

impl ParquetStream {
    pub fn new(path: PathBuf, metadata: Vec<(String, String)>) -> Self {
        ParquetStream { path, metadata, writer: None }
    }

    fn werr(&self, e: impl std::fmt::Display) -> Error {
        Error::Write { path: self.path.clone(), source: std::io::Error::other(e.to_string()) }
    }

    pub fn write(&mut self, cols: Vec<Column>) -> Result<()> {
        if self.writer.is_none() {
            let f =
                std::fs::File::create(&self.path).map_err(|e| Error::Write { path: self.path.clone(), source: e })?;
            let w =
                crate::columnar::GroupWriter::new(std::io::BufWriter::with_capacity(1 << 20, f), &cols, &self.metadata)
                    .map_err(|e| self.werr(e))?;
            // The columns' names and types, for the empty group of a file without rows.
            let template = cols.iter().map(|c| Column { name: c.name.clone(), data: c.data.empty_like() }).collect();
            self.writer = Some((w, template));
        }
        let r = self.writer.as_mut().map(|(w, _)| w.write(&cols)).unwrap_or(Ok(()));
        r.map_err(|e| self.werr(e))
    }

    /// Close the file and flush it to disk.
    pub fn finish(self) -> Result<()> {
        let Some((w, template)) = self.writer else {
            return Err(self.werr("no rows were written"));
        };
        let path = self.path.clone();
        let werr = |e: std::io::Error| Error::Write { path: path.clone(), source: e };
        let buf =
            w.finish(&template).map_err(|e| Error::Write { path: path.clone(), source: std::io::Error::other(e) })?;
        let f = buf.into_inner().map_err(|e| werr(e.into_error()))?;
        f.sync_all().map_err(werr)
    }
}

/// `grid.parquet` and, where asked for, `grid.csv` of a grid, written chunk by chunk. The
/// Parquet file's row groups hold cells `k · CHUNK_CELLS …` whatever chunks the rows came
/// in (a scan's evaluation, a merge's parts), so that a merged grid's file is the
/// unsharded one, byte for byte.
pub struct GridFiles {
    parquet: ParquetStream,
    /// Rows not yet written: cells `pending_first ..`.
    pending: Vec<Column>,
    pending_first: usize,
    csv: Option<(PathBuf, std::io::BufWriter<std::fs::File>)>,
}

impl GridFiles {
    /// Files in `dir` (the staging folder of an output set).
    pub fn create(scan: &Scan, dir: &Path, csv: bool) -> Result<GridFiles> {
        let parquet = ParquetStream::new(dir.join("grid.parquet"), vec![("drivespace.scan".into(), scan.name.clone())]);
        let csv = match csv {
            false => None,
            true => {
                use std::io::Write;
                let p = dir.join("grid.csv");
                let f = std::fs::File::create(&p).map_err(|e| Error::Write { path: p.clone(), source: e })?;
                let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
                let header = grid_csv_header(scan, &scan.grid_spec()?.axes);
                w.write_all(header.as_bytes()).map_err(|e| Error::Write { path: p.clone(), source: e })?;
                Some((p, w))
            }
        };
        Ok(GridFiles { parquet, csv, pending: Vec::new(), pending_first: 0 })
    }

    /// Write the chunk of cells `first ..`.
    pub fn write(&mut self, scan: &Scan, first: usize, chunk: &Grid) -> Result<()> {
        self.write_columns(first, grid_columns(scan, chunk, first..first + chunk.cells(), false))
    }

    /// Write the columns ([`grid_columns`]) of the cells `first ..`.
    pub fn write_columns(&mut self, first: usize, cols: Vec<Column>) -> Result<()> {
        // grid.csv holds the same columns (but `cell`), formatted from them.
        if let Some((p, w)) = self.csv.as_mut() {
            write_grid_csv_rows(&cols, w).map_err(|e| Error::Write { path: p.clone(), source: e })?;
        }
        // Rows left of the last group are joined by the new ones; none left, the new
        // columns are taken as they are (not copied onto the empty ones).
        if self.pending.first().is_none_or(|c| c.data.is_empty()) {
            self.pending = cols;
            self.pending_first = first;
        } else {
            for (a, b) in self.pending.iter_mut().zip(cols) {
                a.data.append(b.data);
            }
        }
        // Every complete group of cells k·CHUNK_CELLS … (k+1)·CHUNK_CELLS − 1 is written.
        loop {
            let rows = self.pending.first().map_or(0, |c| c.data.len());
            let end = (self.pending_first / CHUNK_CELLS + 1) * CHUNK_CELLS;
            let take = end - self.pending_first;
            if rows < take {
                break;
            }
            let rest: Vec<Column> = self
                .pending
                .iter_mut()
                .map(|c| Column { name: c.name.clone(), data: c.data.split_off(take) })
                .collect();
            let group = std::mem::replace(&mut self.pending, rest);
            self.parquet.write(group)?;
            self.pending_first = end;
        }
        Ok(())
    }

    pub fn finish(mut self) -> Result<()> {
        if self.pending.first().is_some_and(|c| !c.data.is_empty()) {
            self.parquet.write(std::mem::take(&mut self.pending))?;
        }
        self.parquet.finish()?;
        if let Some((p, w)) = self.csv {
            let f = w.into_inner().map_err(|e| Error::Write { path: p.clone(), source: e.into_error() })?;
            f.sync_all().map_err(|e| Error::Write { path: p, source: e })?;
        }
        Ok(())
    }
}

/// The grid's columns for cells `cells` (metrics and objectives indexed from
/// `cells.start`): `cell`, the axes, every metric, `vmax_limited_by`, every objective.
/// `raw`: metrics as simulated (a part, for an exact merge), else as published (quantities
/// that need a run to `t_end` are null when the cells stopped early, as in grid.csv).
pub fn grid_columns(scan: &Scan, grid: &Grid, cells: Range<usize>, raw: bool) -> Vec<Column> {
    let mc = MetricColumns::of(scan, &grid.metrics[..cells.len()], (!raw).then_some(grid.full_run));
    grid_columns_of(scan, grid, cells, mc)
}

/// [`grid_columns`] with the metric columns made already (a chunk's, which its folds read
/// first).
pub fn grid_columns_of(scan: &Scan, grid: &Grid, cells: Range<usize>, metrics: MetricColumns) -> Vec<Column> {
    let first = cells.start;
    let local = |c: usize| c - first;
    let mut cols = vec![Column { name: "cell".into(), data: Data::I64(cells.clone().map(|c| c as i64).collect()) }];
    // Axis j's index in cell c: (c / stride_j) mod n_j, with the first axis fastest.
    let mut stride = 1;
    for (a, v) in grid.axes.iter().zip(&grid.values) {
        let n = a.points;
        let data = Data::F64(cells.clone().map(|c| Some(v[(c / stride) % n])).collect());
        cols.push(Column { name: a.path.name().into(), data });
        stride *= n;
    }
    let (a, b) = (local(cells.start), local(cells.end));
    let objectives: Vec<&[f64]> = grid.objectives.iter().map(|v| &v[a..b]).collect();
    cols.extend(result_columns_of(scan, &grid.metrics[a..b], &objectives, metrics));
    cols
}

/// The result columns of evaluated configurations: every metric, `vmax_limited_by`, every
/// objective (`objectives[o][k]`). `published`: where given, whether every run went on to
/// `t_end` (if not, the quantities that need it are null, as in grid.csv); `None` keeps the
/// metrics as simulated. The grid's columns and the Python binding's `evaluate` share it.
pub fn result_columns(
    scan: &Scan,
    metrics: &[crate::metrics::Metrics],
    objectives: &[&[f64]],
    published: Option<bool>,
) -> Vec<Column> {
    result_columns_of(scan, metrics, objectives, MetricColumns::of(scan, metrics, published))
}

fn result_columns_of(
    scan: &Scan,
    metrics: &[crate::metrics::Metrics],
    objectives: &[&[f64]],
    columns: MetricColumns,
) -> Vec<Column> {
    let entries = &scan.metric_names.entries;
    let mut cols: Vec<Column> = entries
        .iter()
        .zip(columns.values)
        .map(|((n, _, _), v)| Column { name: n.clone(), data: Data::F64(v) })
        .collect();
    cols.push(Column {
        name: "vmax_limited_by".into(),
        data: Data::Str(metrics.iter().map(|m| std::borrow::Cow::Borrowed(m.vmax_limited_by.as_str())).collect()),
    });
    for (o, spec) in scan.objectives.iter().enumerate() {
        let v = objectives[o].iter().map(|x| Some(*x)).collect();
        cols.push(Column { name: spec.objective.name.clone(), data: Data::F64(v) });
    }
    cols
}

/// The header of `grid.csv`: axis columns (named by path), every metric,
/// `vmax_limited_by`, every objective.
pub fn grid_csv_header(scan: &Scan, axes: &[crate::scan::Axis]) -> String {
    let mut header: Vec<String> = axes.iter().map(|a| a.path.name().to_string()).collect();
    for (n, _, _) in &scan.metric_names.entries {
        header.push(n.clone());
    }
    header.push("vmax_limited_by".into());
    for o in &scan.objectives {
        header.push(o.objective.name.clone());
    }
    header.join(",") + "\n"
}

/// The rows of `grid.csv` from a chunk's columns ([`crate::scan::gridfile::grid_columns`]):
/// every column but `cell`, in order (a null is an empty field, numbers as std's Display
/// writes them, by the faster [`push_f64`]), formatted in parallel and written in order.
pub fn write_grid_csv_rows(cols: &[Column], out: &mut dyn std::io::Write) -> std::io::Result<()> {
    let cols: Vec<&Column> = cols.iter().filter(|c| c.name != "cell").collect();
    // The rows `range` as text. A number equal to the last one written in its column (a
    // column that is constant, or changes with a slow axis only: a third of the Mini scan's
    // columns) is copied from where that was written, not formatted again.
    let rows = |range: std::ops::Range<usize>| -> Vec<u8> {
        let mut buf = Vec::with_capacity(range.len() * 400);
        let mut last: Vec<Option<(u64, std::ops::Range<usize>)>> = vec![None; cols.len()];
        for k in range {
            for (j, c) in cols.iter().enumerate() {
                if j > 0 {
                    buf.push(b',');
                }
                match &c.data {
                    Data::F64(v) => {
                        if let Some(x) = v[k] {
                            match &last[j] {
                                Some((bits, at)) if *bits == x.to_bits() => buf.extend_from_within(at.clone()),
                                _ => {
                                    let from = buf.len();
                                    push_f64(&mut buf, x);
                                    last[j] = Some((x.to_bits(), from..buf.len()));
                                }
                            }
                        }
                    }
                    Data::I64(v) => {
                        use std::io::Write;
                        let _ = write!(buf, "{}", v[k]);
                    }
                    Data::Str(v) => buf.extend_from_slice(v[k].as_bytes()),
                }
            }
            buf.push(b'\n');
        }
        buf
    };
    const BATCH: usize = 1 << 16;
    const TASK: usize = 4096;
    let n = cols.first().map_or(0, |c| c.data.len());
    for start in (0..n).step_by(BATCH) {
        let end = (start + BATCH).min(n);
        let parts: Vec<Vec<u8>> =
            (start..end).into_par_iter().step_by(TASK).map(|from| rows(from..(from + TASK).min(end))).collect();
        for p in parts {
            out.write_all(&p)?;
        }
    }
    Ok(())
}

/// Cells evaluated at once (about 3 kB each while they run: 190 MB).
pub const CHUNK_CELLS: usize = 1 << 16;

/// The smallest chunk a run under a memory limit falls back to.
pub const MIN_CHUNK_CELLS: usize = 4096;
