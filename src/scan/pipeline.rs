//! The `scan` command's pipeline: evaluate → refine → outputs, timed stage by stage.

use std::path::Path;
use std::time::Instant;

use super::Scan;
use super::evaluate::evaluate;
use super::outputs::{OutputOptions, Written, figures, files, html, report};
use super::refine::refine;
use super::summary::{ScanSummary, SummaryParts};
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
    pub t0: Instant,
}

impl<'a> RunOptions<'a> {
    /// Defaults on `backend`: no notice, early exit, default outputs, started now.
    pub fn new(backend: &'a Backend) -> Self {
        RunOptions { backend, notice: None, full: false, outputs: OutputOptions::default(), t0: Instant::now() }
    }
}

/// Run the scan and write every output into `out`; returns the summary that
/// `summary.json` holds.
///
/// The output folder is checked and locked before anything runs, the files are written
/// into a staging folder beside it, and the whole set replaces `out` at the end
/// ([`OutputSet`]): a failed or interrupted scan leaves `out` as it was.
pub fn run_scan(scan: &Scan, opts: &RunOptions<'_>, out: &Path) -> Result<ScanSummary> {
    run_scan_grid(scan, opts, out).map(|(s, _)| s)
}

/// [`run_scan`], returning the evaluated grid too.
pub fn run_scan_grid(scan: &Scan, opts: &RunOptions<'_>, out: &Path) -> Result<(ScanSummary, super::evaluate::Grid)> {
    scan.grid_spec()?;
    let set = OutputSet::prepare(out)?;
    let grid = evaluate(scan, opts.backend, opts.full, true)?;
    finish_scan(scan, &grid, opts, set, &[]).map(|s| (s, grid))
}

/// The scan without files: the grid evaluated, refined, and the summary that `summary.json`
/// would hold (without images or Pareto files, none being drawn). The Python binding's
/// `scan()`.
pub fn scan_in_memory(
    scan: &Scan,
    opts: &RunOptions<'_>,
) -> Result<(super::evaluate::Grid, Vec<super::refine::Refinement>, ScanSummary)> {
    let g = scan.grid_spec()?;
    let grid = evaluate(scan, opts.backend, opts.full, false)?;
    let t = Instant::now();
    let refs = refine(scan, &grid, g.starts);
    let single = super::refine::single_ratio_comparison(scan, &refs);
    let refine_s = t.elapsed().as_secs_f64();
    let summary = summarise(scan, &grid, &refs, &single, opts, (vec![], vec![]), [0.0, refine_s, 0.0]);
    Ok((grid, refs, summary))
}

/// The summary of a refined grid: `files` are the images and Pareto files written (none
/// in memory), `stage_s` the write, refine and image times [s].
fn summarise(
    scan: &Scan,
    grid: &super::evaluate::Grid,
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
        constant_metrics: figures::plotted_metrics(scan, grid).1,
        gearbox_gain: super::summary::GearboxGain::new(scan, refs, single),
        write_csv_s,
        refine_s,
        images_s,
        total_s: opts.t0.elapsed().as_secs_f64(),
    })
}

/// Everything after the evaluation, shared by `scan` and `merge`: the data files, the
/// refinement, the figures and both reports, written into the prepared output set and
/// committed. `carry` lists files to hard-link into the new set (the parts of a merged
/// scan, as `(source, name inside the set)`).
pub fn finish_scan(
    scan: &Scan,
    grid: &super::evaluate::Grid,
    opts: &RunOptions<'_>,
    set: OutputSet,
    carry: &[(std::path::PathBuf, String)],
) -> Result<ScanSummary> {
    let g = scan.grid_spec()?;
    let out = set.dir();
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
    super::shard::write_grid_parquet(scan, grid, &out.join("grid.parquet"))?;
    if grid.cells() <= CSV_MAX_CELLS || opts.outputs.write_csv {
        files::write_grid_csv(scan, grid, &out.join("grid.csv"))?;
    }
    let write_csv_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let refs = refine(scan, grid, g.starts);
    let single = super::refine::single_ratio_comparison(scan, &refs);
    let refine_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let fronts = files::pareto_fronts(scan, grid);
    let mut pareto = Vec::new();
    for f in &fronts {
        pareto.push(files::write_pareto_csv(grid, f, out)?);
    }
    let raster_px = (crate::plot::heatmap::PLOT_PX as f32 * opts.outputs.image_scale).round() as usize;
    let figs = figures::figures(scan, grid, &refs, &fronts, raster_px);
    let images = figures::write_figures(figs, out, opts.outputs.image_scale)?;
    let images_s = t.elapsed().as_secs_f64();

    let files = (images.iter().map(|(i, _)| i.file.clone()).collect(), pareto);
    let summary = summarise(scan, grid, &refs, &single, opts, files, [write_csv_s, refine_s, images_s]);
    let inputs = report::Inputs::of(scan);
    let w = Written { scan, grid, refs: &refs, summary: &summary, inputs: &inputs, images: &images };
    report::write_report(&w, out)?;
    html::write_report_html(&w, out)?;
    files::write_summary(&summary, out)?;
    set.commit()?;
    Ok(summary)
}
