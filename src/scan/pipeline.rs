//! The `scan` command's pipeline: evaluate → refine → outputs, timed stage by stage.

use std::path::Path;
use std::time::Instant;

use super::Scan;
use super::evaluate::evaluate;
use super::outputs::{Image, figures, files, html, report};
use super::refine::refine;
use super::summary::ScanSummary;
use crate::error::Result;
use crate::io::OutputSet;
use crate::sim::select::Backend;

/// Largest grid written as `grid.csv` without `--csv` (`grid.parquet` is always written).
pub const CSV_MAX_CELLS: usize = 1_000_000;

/// Run the scan on `backend` and write every output into `out`; returns the summary that
/// `summary.json` holds. `full` runs every cell to `t_end`; `t0` is when the command
/// started (for the total time).
///
/// The output folder is checked and locked before anything runs, the files are written
/// into a staging folder beside it, and the whole set replaces `out` at the end
/// ([`OutputSet`]): a failed or interrupted scan leaves `out` as it was.
pub fn run_scan(
    scan: &Scan,
    backend: &Backend,
    notice: Option<&str>,
    out: &Path,
    full: bool,
    t0: Instant,
) -> Result<ScanSummary> {
    scan.grid_spec()?;
    let set = OutputSet::prepare(out)?;
    let grid = evaluate(scan, backend, full, true)?;
    finish_scan(scan, &grid, backend, notice, set, &[], t0)
}

/// Everything after the evaluation, shared by `scan` and `merge`: the data files, the
/// refinement, the figures and both reports, written into the prepared output set and
/// committed. `carry` lists files to hard-link into the new set (the parts of a merged
/// scan, as `(source, name inside the set)`).
pub fn finish_scan(
    scan: &Scan,
    grid: &super::evaluate::Grid,
    backend: &Backend,
    notice: Option<&str>,
    set: OutputSet,
    carry: &[(std::path::PathBuf, String)],
    t0: Instant,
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
    if grid.cells() <= CSV_MAX_CELLS || scan.write_csv {
        files::write_grid_csv(scan, grid, &out.join("grid.csv"))?;
    }
    let t_csv = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let refs = refine(scan, grid, g.starts);
    let single = super::refine::single_ratio_comparison(scan, &refs);
    let t_refine = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let fronts = files::pareto_fronts(scan, grid);
    let mut pareto = Vec::new();
    for f in &fronts {
        pareto.push(files::write_pareto_csv(grid, f, out)?);
    }
    let pngs = figures::write_figures(scan, figures::figures(scan, grid, &refs, &fronts), out)?;
    let images: Vec<Image> = pngs.iter().map(|(i, _)| i.clone()).collect();
    let t_images = t.elapsed().as_secs_f64();

    let mut s = ScanSummary::new(scan, grid, &refs, backend, notice);
    s.images = images.iter().map(|i| i.file.clone()).collect();
    s.pareto = pareto;
    s.constant_metrics = figures::plotted_metrics(scan, grid).1;
    s.gearbox_gain = super::summary::GearboxGain::new(scan, &refs, &single);
    s.timings_s.write_csv = t_csv;
    s.timings_s.refine = t_refine;
    s.timings_s.images = t_images;
    s.timings_s.total = t0.elapsed().as_secs_f64();
    let inputs = report::Inputs::of(scan);
    report::write_report(scan, &s, &refs, &inputs, &images, out)?;
    html::write_report_html(scan, &s, grid, &refs, &inputs, &pngs, out)?;
    files::write_summary(&s, out)?;
    set.commit()?;
    Ok(s)
}
