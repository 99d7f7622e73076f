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
    let g = scan.grid_spec()?;
    let set = OutputSet::prepare(out)?;
    let out = set.dir();
    let grid = evaluate(scan, backend, full, true)?;
    let t = Instant::now();
    files::write_grid_csv(scan, &grid, &out.join("grid.csv"))?;
    let t_csv = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let refs = refine(scan, &grid, g.starts);
    let single = super::refine::single_ratio_comparison(scan, &refs);
    let t_refine = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let fronts = files::pareto_fronts(scan, &grid);
    let mut pareto = Vec::new();
    for f in &fronts {
        pareto.push(files::write_pareto_csv(&grid, f, out)?);
    }
    let pngs = figures::write_figures(scan, figures::figures(scan, &grid, &refs, &fronts), out)?;
    let images: Vec<Image> = pngs.iter().map(|(i, _)| i.clone()).collect();
    let t_images = t.elapsed().as_secs_f64();

    let mut s = ScanSummary::new(scan, &grid, &refs, backend, notice);
    s.images = images.iter().map(|i| i.file.clone()).collect();
    s.pareto = pareto;
    s.constant_metrics = figures::plotted_metrics(scan, &grid).1;
    s.gearbox_gain = super::summary::GearboxGain::new(scan, &refs, &single);
    s.timings_s.write_csv = t_csv;
    s.timings_s.refine = t_refine;
    s.timings_s.images = t_images;
    s.timings_s.total = t0.elapsed().as_secs_f64();
    report::write_report(scan, &s, &refs, &images, out)?;
    let inputs = report::Inputs::of(scan);
    html::write_report_html(scan, &s, &grid, &refs, &inputs, &pngs, out)?;
    files::write_summary(&s, out)?;
    set.commit()?;
    Ok(s)
}
