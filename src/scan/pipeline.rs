//! The `scan` command's pipeline: evaluate → refine → outputs, timed stage by stage.

use std::path::Path;
use std::time::Instant;

use super::Scan;
use super::evaluate::evaluate;
use super::gridfile::{CHUNK_CELLS, GridFiles, MemorySource, ParquetSource};
use super::outputs::{OutputOptions, Written, figures, files, html, report};
use super::progress::progress_bar;
use super::refine::refine_from;
use super::stream::{Collector, Results};
use super::summary::{ScanSummary, SummaryParts};
use crate::columnar::Column;
use crate::error::Result;
use crate::io::OutputSet;
use crate::sim::select::Backend;

/// Largest grid written as `grid.csv` without `--csv` (`grid.parquet` is always written).
pub const CSV_MAX_CELLS: usize = 1_000_000;

/// How a scan runs and writes, beyond the scan itself: the backend (and the notice its
/// choice printed), whether every cell runs to `t_end`, the output options, and when the
/// command started (for the total time).
#[derive(Clone, Copy)]
pub struct RunOptions<'a> {
    pub backend: &'a Backend,
    pub notice: Option<&'a str>,
    pub full: bool,
    pub outputs: OutputOptions,
    pub streaming: Streaming,
    pub t0: Instant,
}

/// How a scan streams: the cells evaluated at once, and the largest grid whose refined
/// objectives are kept per cell for the seeds (beyond, a second pass reads the seeds'
/// neighbours back). The outputs do not depend on either.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Streaming {
    pub chunk_cells: usize,
    pub values_kept_cells: usize,
}

impl Default for Streaming {
    fn default() -> Self {
        Streaming { chunk_cells: CHUNK_CELLS, values_kept_cells: super::stream::VALUES_KEPT_CELLS }
    }
}

impl<'a> RunOptions<'a> {
    /// Defaults on `backend`: no notice, early exit, default outputs, started now.
    pub fn new(backend: &'a Backend) -> Self {
        RunOptions {
            backend,
            notice: None,
            full: false,
            outputs: OutputOptions::default(),
            streaming: Streaming::default(),
            t0: Instant::now(),
        }
    }
}

/// Run the scan and write every output into `out`; returns the summary that
/// `summary.json` holds.
///
/// The output folder is checked and locked before anything runs, the files are written
/// into a staging folder beside it, and the whole set replaces `out` at the end
/// ([`OutputSet`]): a failed or interrupted scan leaves `out` as it was. The grid is
/// evaluated in chunks of [`CHUNK_CELLS`] cells, each written to `grid.parquet` (and
/// `grid.csv`) and folded into the reductions as it comes ([`super::stream`]): memory is set
/// by a chunk and the figures' pixels, not by the grid.
pub fn run_scan(scan: &Scan, opts: &RunOptions<'_>, out: &Path) -> Result<ScanSummary> {
    let total = scan.grid_spec()?.shape().cells();
    super::evaluate::check_one_run(scan, total)?;
    // The whole run's memory is checked once, before the output folder is touched; where
    // the chunks do not fit, smaller ones are taken (the same results, in more row groups).
    let chunk_cells = super::stream::fitting_chunk(scan, total, opts.streaming.chunk_cells.max(1), true)?;
    let set = OutputSet::prepare(out)?;
    let dir = set.dir().to_path_buf();
    let mut files = GridFiles::create(scan, &dir, total <= CSV_MAX_CELLS || opts.outputs.write_csv)?;
    let mut collect = Collector::new(scan, raster_px(opts), opts.streaming.values_kept_cells)?;
    // One chunk shows its own progress bar; several share one over the whole grid.
    let one_chunk = total <= chunk_cells;
    let bar = if one_chunk { indicatif::ProgressBar::hidden() } else { progress_bar(total as u64) };
    // The grid files are written on a thread of their own, a chunk's columns at a time,
    // while the next chunk is evaluated and, after the last, while the searches run and the
    // figures are drawn. The channel holds one chunk: the writer is at most two behind,
    // which bounds the memory.
    std::thread::scope(|sc| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, Vec<Column>)>(1);
        let writer = sc.spawn(move || -> Result<f64> {
            let mut busy_s = 0.0;
            for (first, cols) in rx {
                let t = Instant::now();
                files.write_columns(first, cols)?;
                busy_s += t.elapsed().as_secs_f64();
            }
            let t = Instant::now();
            files.finish()?;
            Ok(busy_s + t.elapsed().as_secs_f64())
        });
        let join = move || writer.join().unwrap_or_else(|e| std::panic::resume_unwind(e));
        let mut only: Option<super::evaluate::Grid> = None;
        for start in (0..total).step_by(chunk_cells) {
            let end = (start + chunk_cells).min(total);
            let chunk = super::evaluate::evaluate_chunk(scan, opts.backend, opts.full, one_chunk, start..end)?;
            // The chunk's metric columns are made once: the folds read them, then they go
            // into its grid files' columns.
            let columns = super::evaluate::MetricColumns::of(scan, &chunk.metrics, Some(chunk.full_run));
            collect.take_columns(scan, start, &chunk, &columns);
            let cols = super::gridfile::grid_columns_of(scan, &chunk, start..end, columns);
            if tx.send((start, cols)).is_err() {
                // The writer stopped, which it does only on an error: it says which.
                drop(tx);
                let stopped = || crate::error::Error::Write {
                    path: dir.join("grid.parquet"),
                    source: std::io::Error::other("the grid files' writer stopped"),
                };
                return Err(join().err().unwrap_or_else(stopped));
            }
            bar.inc((end - start) as u64);
            // A grid of one chunk stays in memory for the second pass.
            only = one_chunk.then_some(chunk);
        }
        drop(tx);
        bar.finish_and_clear();
        // Where the second pass reads grid.parquet back, the file is finished first.
        let mut join = Some(join);
        let written = match only.is_none() && collect.reads_back() {
            true => join.take().map(|j| j()).transpose()?,
            false => None,
        };
        let results = match &only {
            Some(grid) => collect.finish(scan, &mut MemorySource(grid))?,
            None => {
                let full_run = collect.full_run();
                let mut src = ParquetSource { scan, files: vec![(dir.join("grid.parquet"), 0)], full_run };
                collect.finish(scan, &mut src)?
            }
        };
        finish_outputs(scan, results, opts, set, &[], move || match join {
            Some(j) => j(),
            None => Ok(written.unwrap_or_default()),
        })
    })
}

/// The heatmaps' plot width in pixels at the output scale.
fn raster_px(opts: &RunOptions<'_>) -> usize {
    (crate::plot::heatmap::PLOT_PX as f32 * opts.outputs.image_scale).round() as usize
}

/// [`run_scan`] holding the whole grid in memory, which it returns too (the Python
/// binding's `scan(out=...)`, whose arrays are the grid).
pub fn run_scan_grid(scan: &Scan, opts: &RunOptions<'_>, out: &Path) -> Result<(ScanSummary, super::evaluate::Grid)> {
    scan.grid_spec()?;
    let set = OutputSet::prepare(out)?;
    let grid = evaluate(scan, opts.backend, opts.full, true)?;
    let t = Instant::now();
    let dir = set.dir().to_path_buf();
    let mut files = GridFiles::create(scan, &dir, grid.cells() <= CSV_MAX_CELLS || opts.outputs.write_csv)?;
    files.write(scan, 0, &grid)?;
    files.finish()?;
    let write_s = t.elapsed().as_secs_f64();
    let results = Results::of_grid(scan, &grid, raster_px(opts))?;
    finish_outputs(scan, results, opts, set, &[], || Ok(write_s)).map(|s| (s, grid))
}

/// The scan without files: the grid evaluated, refined, and the summary that `summary.json`
/// would hold (without images or Pareto files, none being drawn). The Python binding's
/// `scan()`.
pub fn scan_in_memory(
    scan: &Scan,
    opts: &RunOptions<'_>,
) -> Result<(super::evaluate::Grid, Vec<super::refine::Refinement>, ScanSummary)> {
    scan.grid_spec()?;
    let grid = evaluate(scan, opts.backend, opts.full, false)?;
    let results = Results::of_grid(scan, &grid, raster_px(opts))?;
    let t = Instant::now();
    let refs = refine_from(scan, &results.seeds, |c| results.point(c));
    let single = super::refine::single_ratio_comparison(scan, &refs);
    let refine_s = t.elapsed().as_secs_f64();
    let summary = summarise(scan, &results, &refs, &single, opts, (vec![], vec![]), [0.0, refine_s, 0.0]);
    Ok((grid, refs, summary))
}

/// The summary of a refined grid: `files` are the images and Pareto files written (none
/// in memory), `stage_s` the write, refine and image times [s].
fn summarise(
    scan: &Scan,
    grid: &Results,
    refs: &[super::refine::Refinement],
    single: &[super::refine::SingleRatio],
    opts: &RunOptions<'_>,
    (images, pareto): (Vec<String>, Vec<String>),
    [write_csv_s, refine_s, images_s]: [f64; 3],
) -> ScanSummary {
    ScanSummary::new(SummaryParts {
        scan,
        grid,
        refs,
        backend: opts.backend,
        notice: opts.notice,
        images,
        pareto,
        constant_metrics: figures::plotted_metrics_of(scan, &grid.axes, &grid.stats).1,
        gearbox_gain: super::summary::GearboxGain::new(scan, refs, single),
        write_csv_s,
        refine_s,
        images_s,
        total_s: opts.t0.elapsed().as_secs_f64(),
    })
}

/// A sharded scan's parts merged: read a row group at a time (each part's SHA-256 verified
/// first), written as one `grid.parquet` (and `grid.csv`), reduced, and finished as a scan
/// is. Memory does not grow with the grid. `carry` as for [`finish_outputs`].
pub fn merge_parts(
    scan: &Scan,
    out: &Path,
    manifests: &[super::shard::Manifest],
    opts: &RunOptions<'_>,
    set: OutputSet,
    carry: &[(std::path::PathBuf, String)],
) -> Result<ScanSummary> {
    let total = scan.grid_spec()?.shape().cells();
    super::stream::check_run_memory(scan, total, CHUNK_CELLS, true)?;
    let files_in = super::shard::verified_parts(scan, out, manifests)?;
    let dir = set.dir().to_path_buf();
    let t = Instant::now();
    let mut files = GridFiles::create(scan, &dir, total <= CSV_MAX_CELLS || opts.outputs.write_csv)?;
    let mut collect = Collector::new(scan, raster_px(opts), opts.streaming.values_kept_cells)?;
    let mut src = ParquetSource { scan, files: files_in, full_run: manifests[0].full_run };
    src.each(None, &mut |first, chunk| {
        let columns = super::evaluate::MetricColumns::of(scan, &chunk.metrics, Some(chunk.full_run));
        collect.take_columns(scan, first, chunk, &columns);
        files.write_columns(first, super::gridfile::grid_columns_of(scan, chunk, first..first + chunk.cells(), columns))
    })?;
    files.finish()?;
    let results = collect.finish(scan, &mut src)?;
    let write_s = t.elapsed().as_secs_f64();
    finish_outputs(scan, results, opts, set, carry, || Ok(write_s))
}

/// Everything after the evaluation, shared by `scan` and `merge`: the refinement, the
/// figures and both reports, written into the prepared output set beside the grid files,
/// and committed. `carry` lists files to hard-link into the new set (the parts of a merged
/// scan, as `(source, name inside the set)`). `grid_files` waits for the grid files (which
/// may still be being written while the searches run and the figures are drawn) and gives
/// the time spent writing them [s].
pub fn finish_outputs(
    scan: &Scan,
    mut results: Results,
    opts: &RunOptions<'_>,
    set: OutputSet,
    carry: &[(std::path::PathBuf, String)],
    grid_files: impl FnOnce() -> Result<f64>,
) -> Result<ScanSummary> {
    let out = set.dir();
    // The figures take the plane; everything after them reads the rest.
    let plane = results.plane.take();
    let res = &results;
    for (src, name) in carry {
        let dst = out.join(name);
        if let Some(d) = dst.parent() {
            std::fs::create_dir_all(d).map_err(|e| crate::error::Error::Write { path: d.to_path_buf(), source: e })?;
        }
        if std::fs::hard_link(src, &dst).is_err() {
            std::fs::copy(src, &dst).map_err(|e| crate::error::Error::Write { path: dst.clone(), source: e })?;
        }
    }
    let t = Instant::now();
    let refs = refine_from(scan, &res.seeds, |c| res.point(c));
    let single = super::refine::single_ratio_comparison(scan, &refs);
    let refine_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let fronts = files::pareto_fronts_of(scan, &res.stats);
    let mut pareto = Vec::new();
    for f in &fronts {
        pareto.push(files::write_pareto_csv(res, f, out)?);
    }
    let figs = figures::figures(scan, res, plane, &refs, &fronts, raster_px(opts));
    let images = figures::write_figures(figs, out, opts.outputs.image_scale)?;
    let images_s = t.elapsed().as_secs_f64();
    let write_csv_s = grid_files()?;

    let files = (images.iter().map(|(i, _)| i.file.clone()).collect(), pareto);
    let summary = summarise(scan, res, &refs, &single, opts, files, [write_csv_s, refine_s, images_s]);
    let inputs = report::Inputs::of(scan);
    let w = Written { scan, grid: res, refs: &refs, summary: &summary, inputs: &inputs, images: &images };
    report::write_report(&w, out)?;
    html::write_report_html(&w, out)?;
    files::write_summary(&summary, out)?;
    set.commit()?;
    Ok(summary)
}
