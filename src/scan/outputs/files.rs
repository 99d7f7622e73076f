//! Data files: `grid.csv` (one row per cell), the Pareto fronts' CSVs and `summary.json`.

use std::fmt::Write as _;
use std::path::Path;

use rayon::prelude::*;

use crate::columnar::{Column, Data};
use crate::error::Result;
use crate::io::write_atomic;
use crate::scan::evaluate::Grid;
use crate::scan::reduce::{FrontPoint, FrontSet, Reductions};
use crate::scan::stream::Results;
use crate::scan::summary::ScanSummary;
use crate::scan::{ParetoPair, Scan};
use crate::text::push_f64;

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

/// The rows of `grid.csv` from a chunk's columns ([`crate::scan::shard::grid_columns`]):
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

/// The Pareto front of one metric pair over the grid.
pub struct ParetoFront {
    pub pair: ParetoPair,
    pub name_a: String,
    pub name_b: String,
    /// `(a, b)` of the cells the plot's cloud shows (every cell, or every k-th of a grid of
    /// more than [`crate::scan::reduce::CLOUD_POINTS`]), `None` where not reached.
    pub cloud: Vec<(Option<f64>, Option<f64>)>,
    /// Non-dominated cells, by increasing (signed) `a`, then cell.
    pub front: Vec<FrontPoint>,
    /// The objective whose constraints the front's cells meet, where it is subject to one.
    pub subject_to: Option<String>,
}

impl ParetoFront {
    /// Front `k` of the scan file from its reduction.
    pub fn new(scan: &Scan, pair: &ParetoPair, set: &FrontSet) -> Self {
        let name_a = scan.metric_names.name_of(pair.a.0).to_string();
        let name_b = scan.metric_names.name_of(pair.b.0).to_string();
        let sign = |max: bool, v: f64| if max { -v } else { v };
        let mut front = set.front.clone();
        front.sort_by(|p, q| sign(pair.a.1, p.a).total_cmp(&sign(pair.a.1, q.a)).then(p.cell.cmp(&q.cell)));
        let subject_to = pair.subject_to.map(|o| scan.objectives[o].objective.name.clone());
        let cloud = set.cloud.iter().map(|&(_, a, b)| (a, b)).collect();
        ParetoFront { pair: pair.clone(), name_a, name_b, cloud, front, subject_to }
    }

    /// File name stem: `pareto_<a>_<b>`, with `_subject_to_<objective>` for a constrained front.
    pub fn base(&self) -> String {
        crate::scan::fronts::base(&self.name_a, &self.name_b, self.subject_to.as_deref())
    }
}

/// Every front the scan file asks for, from the reductions.
pub fn pareto_fronts_of(scan: &Scan, stats: &Reductions) -> Vec<ParetoFront> {
    scan.grid
        .as_ref()
        .map(|g| g.pareto.iter().zip(&stats.fronts).map(|(p, set)| ParetoFront::new(scan, p, set)).collect())
        .unwrap_or_default()
}

/// Every front the scan file asks for, over a whole grid in memory.
pub fn pareto_fronts(scan: &Scan, grid: &Grid) -> Vec<ParetoFront> {
    pareto_fronts_of(scan, &Reductions::of_grid(scan, grid))
}

/// Write `<base>.csv`: the front's cells (axis values, then both metrics); returns the name.
pub fn write_pareto_csv(res: &Results, f: &ParetoFront, out: &Path) -> Result<String> {
    let mut csv = String::new();
    let axes: Vec<&str> = res.axes.iter().map(|a| a.path.name()).collect();
    let _ = writeln!(csv, "{},{},{}", axes.join(","), f.name_a, f.name_b);
    for p in &f.front {
        let x: Vec<String> = res.point(p.cell).iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(csv, "{},{},{}", x.join(","), p.a, p.b);
    }
    let name = format!("{}.csv", f.base());
    write_atomic(&out.join(&name), csv.as_bytes())?;
    Ok(name)
}

/// Write `summary.json`.
pub fn write_summary(summary: &ScanSummary, out: &Path) -> Result<()> {
    write_atomic(&out.join("summary.json"), summary.to_json().as_bytes())
}
