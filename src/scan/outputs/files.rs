//! Data files: `grid.csv` (one row per cell), the Pareto fronts' CSVs and `summary.json`.

use std::fmt::Write as _;
use std::path::Path;

use rayon::prelude::*;

use crate::error::Result;
use crate::io::{write_atomic, write_atomic_with};
use crate::metrics::MetricId;
use crate::scan::evaluate::{Grid, cell_point};
use crate::scan::summary::ScanSummary;
use crate::scan::{ParetoPair, Scan, pareto};

/// Write `grid.csv`: axis columns (named by path), every metric, `vmax_limited_by`, every
/// objective; unreached (or not simulated) values are empty fields.
pub fn write_grid_csv(scan: &Scan, grid: &Grid, path: &Path) -> Result<()> {
    let mut header: Vec<String> = grid.axes.iter().map(|a| a.path.name().to_string()).collect();
    for (n, _, _) in &scan.metric_names.entries {
        header.push(n.clone());
    }
    header.push("vmax_limited_by".into());
    for o in &scan.objectives {
        header.push(o.objective.name.clone());
    }
    let shape = grid.grid_shape();
    // Rows are formatted in parallel, a batch at a time, and streamed in order.
    let row = |c: usize, buf: &mut Vec<u8>| -> std::io::Result<()> {
        use std::io::Write;
        for (j, v) in cell_point(&shape, &grid.values, c).iter().enumerate() {
            if j == 0 { write!(buf, "{v}")? } else { write!(buf, ",{v}")? }
        }
        for (_, id, _) in &scan.metric_names.entries {
            match grid.metric(c, *id) {
                Some(v) => write!(buf, ",{v}")?,
                None => buf.push(b','),
            }
        }
        write!(buf, ",{}", grid.metrics[c].vmax_limited_by.as_str())?;
        for o in &grid.objectives {
            write!(buf, ",{}", o[c])?;
        }
        buf.push(b'\n');
        Ok(())
    };
    const BATCH: usize = 1 << 16;
    write_atomic_with(path, |out| {
        writeln!(out, "{}", header.join(","))?;
        let n = grid.cells();
        for start in (0..n).step_by(BATCH) {
            let end = (start + BATCH).min(n);
            let parts: Vec<Vec<u8>> = (start..end)
                .into_par_iter()
                .chunks(4096)
                .map(|cells| {
                    let mut buf = Vec::with_capacity(cells.len() * 400);
                    for c in cells {
                        row(c, &mut buf)?;
                    }
                    Ok(buf)
                })
                .collect::<std::io::Result<_>>()?;
            for p in parts {
                out.write_all(&p)?;
            }
        }
        Ok(())
    })
}

/// The Pareto front of one metric pair over the grid.
pub struct ParetoFront {
    pub pair: ParetoPair,
    pub name_a: String,
    pub name_b: String,
    /// `(a, b)` per cell, `None` where not reached.
    pub raw: Vec<(Option<f64>, Option<f64>)>,
    /// Non-dominated cells, by increasing (signed) `a`.
    pub front: Vec<usize>,
    /// The objective whose constraints the front's cells meet, where it is subject to one.
    pub subject_to: Option<String>,
}

impl ParetoFront {
    pub fn new(scan: &Scan, grid: &Grid, pair: &ParetoPair) -> Self {
        let name_a = scan.metric_names.name_of(pair.a.0).to_string();
        let name_b = scan.metric_names.name_of(pair.b.0).to_string();
        let sign = |max: bool| if max { -1.0 } else { 1.0 };
        let get = |c: usize, id: MetricId| grid.metric(c, id);
        let raw: Vec<(Option<f64>, Option<f64>)> =
            (0..grid.cells()).map(|c| (get(c, pair.a.0), get(c, pair.b.0))).collect();
        // Subject to an objective: only the cells that meet its constraints compete.
        let meets = |c: usize| {
            pair.subject_to.is_none_or(|o| scan.objectives[o].objective.feasible(&grid.metrics[c], &scan.settings))
        };
        let pts: Vec<(f64, f64)> = raw
            .iter()
            .enumerate()
            .map(|(c, (a, b))| match meets(c) {
                true => (a.map_or(f64::NAN, |v| sign(pair.a.1) * v), b.map_or(f64::NAN, |v| sign(pair.b.1) * v)),
                false => (f64::NAN, f64::NAN),
            })
            .collect();
        let mut front = pareto::front(&pts);
        front.sort_by(|&i, &j| pts[i].0.total_cmp(&pts[j].0));
        let subject_to = pair.subject_to.map(|o| scan.objectives[o].objective.name.clone());
        ParetoFront { pair: pair.clone(), name_a, name_b, raw, front, subject_to }
    }

    /// File name stem: `pareto_<a>_<b>`, with `_subject_to_<objective>` for a constrained front.
    pub fn base(&self) -> String {
        crate::scan::fronts::base(&self.name_a, &self.name_b, self.subject_to.as_deref())
    }
}

/// Every front the scan file asks for.
pub fn pareto_fronts(scan: &Scan, grid: &Grid) -> Vec<ParetoFront> {
    scan.grid.as_ref().map(|g| g.pareto.iter().map(|p| ParetoFront::new(scan, grid, p)).collect()).unwrap_or_default()
}

/// Write `<base>.csv`: the front's cells (axis values, then both metrics); returns the name.
pub fn write_pareto_csv(grid: &Grid, f: &ParetoFront, out: &Path) -> Result<String> {
    let mut csv = String::new();
    let axes: Vec<&str> = grid.axes.iter().map(|a| a.path.name()).collect();
    let _ = writeln!(csv, "{},{},{}", axes.join(","), f.name_a, f.name_b);
    for &c in &f.front {
        let x: Vec<String> = grid.point(c).iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(csv, "{},{},{}", x.join(","), f.raw[c].0.unwrap_or(f64::NAN), f.raw[c].1.unwrap_or(f64::NAN));
    }
    let name = format!("{}.csv", f.base());
    write_atomic(&out.join(&name), csv.as_bytes())?;
    Ok(name)
}

/// Write `summary.json`.
pub fn write_summary(summary: &ScanSummary, out: &Path) -> Result<()> {
    write_atomic(&out.join("summary.json"), summary.to_json().as_bytes())
}
