//! Stage 4, refine: Nelder–Mead (fminsearch semantics) on one objective — over the design
//! variables for `optimize` ([`optimize`]), or over the scan's axes inside the scanned box
//! from the best distinct cells of the grid ([`refine`]). Every evaluation is one f64
//! reference run ([`metrics_at`]). This is the one place to change how optima are searched.

use rayon::prelude::*;

use super::Scan;
use super::evaluate::{Grid, metrics_at};
use crate::metrics::Metrics;
use crate::model::params::ParamPath;
use crate::optimize::multistart::select_starts;
use crate::optimize::{Termination, bounded, clamp_into};
use crate::sim::StopRule;

/// Result of one Nelder–Mead search.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum {
    pub start: Vec<f64>,
    pub x: Vec<f64>,
    pub objective: f64,
    pub metrics: Metrics,
    pub iterations: usize,
    pub evaluations: usize,
    pub termination: Termination,
    pub path: Vec<Vec<f64>>,
    /// The variables (by index) at one of their bounds, `"min"` or `"max"`: the optimum may
    /// lie beyond the searched box.
    pub on_bound: Vec<(usize, &'static str)>,
}

/// Refinement of one objective: every start's optimum and the best of them.
#[derive(Debug, Clone)]
pub struct Refinement {
    pub objective: usize,
    /// The grid cells the searches started from.
    pub starts: Vec<usize>,
    pub optima: Vec<Optimum>,
    /// Index of the best of `optima`.
    pub best: usize,
}

impl Refinement {
    pub fn best(&self) -> &Optimum {
        &self.optima[self.best]
    }
}

/// Nelder–Mead over the design variables from `start` (bounded: see
/// [`crate::optimize::bounded`]).
pub fn optimize(scan: &Scan, objective: usize, start: &[f64]) -> Optimum {
    let paths: Vec<ParamPath> = scan.design_vars.iter().map(|d| d.path).collect();
    let lo: Vec<f64> = scan.design_vars.iter().map(|d| d.min).collect();
    let hi: Vec<f64> = scan.design_vars.iter().map(|d| d.max).collect();
    optimize_over(scan, objective, &paths, &lo, &hi, start)
}

/// Nelder–Mead over any numeric keys within `[lo, hi]`.
pub fn optimize_over(
    scan: &Scan,
    objective: usize,
    paths: &[ParamPath],
    lo: &[f64],
    hi: &[f64],
    start: &[f64],
) -> Optimum {
    let obj = &scan.objectives[objective].objective;
    let stop = if obj.needs_full_run() { StopRule::RunToEnd } else { StopRule::AllEvents };
    let f = |x: &[f64]| match metrics_at(scan, paths, x, stop) {
        Some(m) => obj.value(&m, &scan.settings),
        None => 1e12,
    };
    let r = scan.optimizer.minimize(bounded(lo, hi, f), start);
    let x = clamp_into(&r.x, lo, hi);
    let metrics = metrics_at(scan, paths, &x, StopRule::RunToEnd).expect("a point inside validated bounds resolves");
    // Within 1e-6 of the range of a bound counts as on it.
    let on_bound = (0..x.len())
        .filter_map(|j| {
            let tol = 1e-6 * (hi[j] - lo[j]);
            if x[j] <= lo[j] + tol {
                Some((j, "min"))
            } else if x[j] >= hi[j] - tol {
                Some((j, "max"))
            } else {
                None
            }
        })
        .collect();
    Optimum {
        start: start.to_vec(),
        objective: obj.value(&metrics, &scan.settings),
        on_bound,
        x,
        metrics,
        iterations: r.iterations,
        evaluations: r.evaluations,
        termination: r.termination,
        path: r.path.iter().map(|p| clamp_into(p, lo, hi)).collect(),
    }
}

/// Nelder–Mead from the `k` best distinct cells of each refined objective, over the scan's
/// axes within the scanned box; starts run in parallel. An objective that no cell reaches
/// (every event it needs missed) is not refined.
pub fn refine(scan: &Scan, grid: &Grid, k: usize) -> Vec<Refinement> {
    let Some(g) = &scan.grid else { return vec![] };
    let seeds: Vec<(usize, Vec<usize>)> = g
        .refine
        .iter()
        .map(|&o| {
            let valid: Vec<bool> = (0..grid.cells()).map(|c| grid.objective_valid(scan, o, c)).collect();
            (o, select_starts(&grid.objectives[o], &valid, &grid.shape(), k))
        })
        .collect();
    refine_from(scan, &seeds, |c| grid.point(c))
}

/// [`refine`] from seeds already chosen (per refined objective, its start cells; `point(c)`
/// the axis values of cell `c`): what a streamed grid's [`crate::scan::stream::Results`]
/// hold.
pub fn refine_from(
    scan: &Scan,
    seeds: &[(usize, Vec<usize>)],
    point: impl Fn(usize) -> Vec<f64> + Sync,
) -> Vec<Refinement> {
    let Some(g) = &scan.grid else { return vec![] };
    let paths = g.paths();
    let lo: Vec<f64> = g.axes.iter().map(|a| a.min).collect();
    let hi: Vec<f64> = g.axes.iter().map(|a| a.max).collect();
    seeds
        .iter()
        .filter_map(|(o, starts)| {
            let (o, starts) = (*o, starts.clone());
            if starts.is_empty() {
                return None;
            }
            let optima: Vec<Optimum> =
                starts.par_iter().map(|&c| optimize_over(scan, o, &paths, &lo, &hi, &point(c))).collect();
            let best =
                (0..optima.len()).min_by(|&a, &b| optima[a].objective.total_cmp(&optima[b].objective)).unwrap_or(0);
            Some(Refinement { objective: o, starts, optima, best })
        })
        .collect()
}

/// The best single-speed drive of a multi-speed scan's car, for one objective: the same car
/// with one ratio (no extra gear mass, no shift), Nelder–Mead over that ratio from the best
/// of a sweep.
#[derive(Debug, Clone)]
pub struct SingleRatio {
    pub objective: usize,
    /// The ratio range searched: from the lowest to the highest ratio the scan allows.
    pub range: (f64, f64),
    pub optimum: Optimum,
}

/// Points of the sweep that seeds the single-ratio search.
const SINGLE_RATIO_SWEEP: usize = 96;

/// For a scan of a multi-speed car, the best single ratio of each refined objective
/// (empty for a single-speed car).
pub fn single_ratio_comparison(scan: &Scan, refs: &[Refinement]) -> Vec<SingleRatio> {
    let Some(ratios) = scan.nominal.gear_ratios().filter(|r| r.len() > 1) else { return vec![] };
    // The range: every bound the scan puts on a ratio, and the file's ratios.
    let mut lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    let mut hi = ratios.iter().copied().fold(0.0, f64::max);
    let bounds = scan
        .design_vars
        .iter()
        .map(|d| (d.path, d.min, d.max))
        .chain(scan.grid.iter().flat_map(|g| g.axes.iter().map(|a| (a.path, a.min.min(a.max), a.min.max(a.max)))));
    for (p, a, b) in bounds {
        if p.gear_index().is_some() {
            lo = lo.min(a);
            hi = hi.max(b);
        }
    }
    let first = ratios[0];
    let mut single = scan.clone();
    single.nominal.inputs.clear(ParamPath::GearRatios);
    single.nominal.set(ParamPath::GearRatio, first);
    let paths = [ParamPath::GearRatio];
    refs.par_iter()
        .map(|r| {
            let o = r.objective;
            let obj = &single.objectives[o].objective;
            let stop = if obj.needs_full_run() { StopRule::RunToEnd } else { StopRule::AllEvents };
            let sweep: Vec<(f64, f64)> = (0..SINGLE_RATIO_SWEEP)
                .map(|k| {
                    let i = lo + (hi - lo) * k as f64 / (SINGLE_RATIO_SWEEP - 1) as f64;
                    let j = metrics_at(&single, &paths, &[i], stop)
                        .map_or(f64::INFINITY, |m| obj.value(&m, &single.settings));
                    (i, j)
                })
                .collect();
            let start = sweep.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map_or(ratios[0], |p| p.0);
            SingleRatio {
                objective: o,
                range: (lo, hi),
                optimum: optimize_over(&single, o, &paths, &[lo], &[hi], &[start]),
            }
        })
        .collect()
}
