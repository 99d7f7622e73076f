//! Data files: `grid.csv` (one row per cell), the Pareto fronts' CSVs and `summary.json`.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::Result;
use crate::io::write_atomic;
use crate::scan::evaluate::Grid;
use crate::scan::reduce::{FrontPoint, FrontSet, Reductions};
use crate::scan::stream::Results;
use crate::scan::summary::ScanSummary;
use crate::scan::{ParetoPair, Scan};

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
