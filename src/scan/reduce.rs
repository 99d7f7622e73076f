//! Mergeable reductions of an evaluated grid: what the outputs need to know about every cell,
//! folded chunk by chunk ([`Reductions::of_chunk`]) and combined associatively
//! ([`Reductions::merge`]), so that a scan's chunks and a sharded scan's parts give the same
//! result in any grouping.
//!
//! * per objective: the best cell (with its metrics), how many cells reach every event it
//!   needs, the best [`SEED_CANDIDATES`] valid cells (the refinement's seeds are chosen among
//!   them), and its colour-scale values ([`Sketch`]);
//! * per metric: its lowest and highest value and how many cells have one;
//! * per Pareto pair: the non-dominated cells and a thinned cloud of every cell.

use rayon::prelude::*;
use std::collections::BTreeMap;

use super::evaluate::{Grid, MetricColumns};
use super::{ParetoPair, Scan};
use crate::metrics::Metrics;

/// Seed candidates kept per refined objective: the refinement's seeds are the distinct
/// cells among these (exactly those of the whole grid while the grid has no more valid
/// cells, or these hold enough local minima).
pub const SEED_CANDIDATES: usize = 1 << 18;

/// Colour-scale values kept exactly per objective; beyond, a relative-error sketch.
pub const EXACT_VALUES: usize = 1 << 20;

/// Cloud points per Pareto plot: grids with more cells show every k-th cell.
pub const CLOUD_POINTS: usize = 1 << 18;

/// Relative width of a sketch bucket (values within 0.1 % share one).
const GAMMA: f64 = 1.002;

/// The finite values of a series: exact up to [`EXACT_VALUES`], then counts in buckets of
/// relative width 0.1 % (separately for negative and positive values), with the exact lowest
/// and highest values of each sign. Quantiles of an exact sketch are exact; of a bucketed
/// one within 0.1 % of the value (clamped into the exact range).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sketch {
    exact: Option<Vec<f64>>,
    pos: BTreeMap<i32, u64>,
    neg: BTreeMap<i32, u64>,
    zeros: u64,
    /// Lowest and highest of all values, and of the positive ones.
    all: (f64, f64),
    positive: (f64, f64),
    n: u64,
    n_pos: u64,
}

fn bucket(x: f64) -> i32 {
    (x.abs().ln() / GAMMA.ln()).floor() as i32
}

fn widen(r: (f64, f64), x: f64) -> (f64, f64) {
    (r.0.min(x), r.1.max(x))
}

impl Sketch {
    pub fn new() -> Self {
        Sketch {
            exact: Some(Vec::new()),
            all: (f64::INFINITY, f64::NEG_INFINITY),
            positive: (f64::INFINITY, f64::NEG_INFINITY),
            ..Default::default()
        }
    }

    /// The sketch of the reached values of a series.
    pub fn of(values: &[Option<f64>]) -> Self {
        let mut s = Sketch::new();
        for v in values.iter().flatten() {
            s.add(*v);
        }
        s
    }

    fn count(&mut self, x: f64) {
        if x > 0.0 {
            *self.pos.entry(bucket(x)).or_default() += 1;
        } else if x < 0.0 {
            *self.neg.entry(bucket(x)).or_default() += 1;
        } else {
            self.zeros += 1;
        }
    }

    /// Add a value (non-finite values are left out).
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        self.n += 1;
        self.all = widen(self.all, x);
        if x > 0.0 {
            self.n_pos += 1;
            self.positive = widen(self.positive, x);
        }
        match &mut self.exact {
            Some(v) if v.len() < EXACT_VALUES => v.push(x),
            Some(_) => {
                let v = self.exact.take().unwrap_or_default();
                for y in v {
                    self.count(y);
                }
                self.count(x);
            }
            None => self.count(x),
        }
    }

    pub fn merge(&mut self, other: Sketch) {
        self.n += other.n;
        self.n_pos += other.n_pos;
        self.all = widen(widen(self.all, other.all.0), other.all.1);
        self.positive = widen(widen(self.positive, other.positive.0), other.positive.1);
        match (self.exact.take(), other.exact) {
            (Some(mut a), Some(b)) if a.len() + b.len() <= EXACT_VALUES => {
                a.extend(b);
                self.exact = Some(a);
            }
            (a, b) => {
                for y in a.into_iter().flatten().chain(b.into_iter().flatten()) {
                    self.count(y);
                }
                for (k, n) in other.pos {
                    *self.pos.entry(k).or_default() += n;
                }
                for (k, n) in other.neg {
                    *self.neg.entry(k).or_default() += n;
                }
                self.zeros += other.zeros;
            }
        }
    }

    /// How many values (`positive`: only those above zero).
    pub fn len(&self, positive: bool) -> u64 {
        if positive { self.n_pos } else { self.n }
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Lowest and highest value (`positive`: of those above zero); `None` without any.
    pub fn range(&self, positive: bool) -> Option<(f64, f64)> {
        let r = if positive { self.positive } else { self.all };
        (r.0 <= r.1).then_some(r)
    }

    /// Whether the values are held exactly.
    pub fn is_exact(&self) -> bool {
        self.exact.is_some()
    }

    /// The value of rank `k` (0-based, ascending) among the values (`positive`: those above
    /// zero).
    pub fn rank(&self, k: u64, positive: bool) -> Option<f64> {
        let (lo, hi) = self.range(positive)?;
        if let Some(v) = &self.exact {
            let mut v: Vec<f64> = v.iter().copied().filter(|x| !positive || *x > 0.0).collect();
            let k = (k as usize).min(v.len().checked_sub(1)?);
            return Some(*v.select_nth_unstable_by(k, f64::total_cmp).1);
        }
        let mid = |b: i32| GAMMA.powf(b as f64 + 0.5);
        let mut seen = 0u64;
        let mut found = None;
        if !positive {
            for (&b, &n) in self.neg.iter().rev() {
                seen += n;
                if seen > k {
                    found = Some(-mid(b));
                    break;
                }
            }
            if found.is_none() {
                seen += self.zeros;
                if seen > k {
                    found = Some(0.0);
                }
            }
        }
        if found.is_none() {
            for (&b, &n) in &self.pos {
                seen += n;
                if seen > k {
                    found = Some(mid(b));
                    break;
                }
            }
        }
        Some(found.unwrap_or(hi).clamp(lo, hi))
    }
}

/// Lowest and highest value of a metric over the cells that have one, and their number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub lo: f64,
    pub hi: f64,
    pub n: usize,
}

impl Default for Span {
    fn default() -> Self {
        Span { lo: f64::INFINITY, hi: f64::NEG_INFINITY, n: 0 }
    }
}

impl Span {
    fn add(&mut self, x: f64) {
        self.lo = self.lo.min(x);
        self.hi = self.hi.max(x);
        self.n += 1;
    }

    fn merge(&mut self, o: Span) {
        self.lo = self.lo.min(o.lo);
        self.hi = self.hi.max(o.hi);
        self.n += o.n;
    }
}

/// The best cell of an objective: lowest value, the lower cell number among equals.
#[derive(Debug, Clone, PartialEq)]
pub struct Best {
    pub cell: usize,
    pub value: f64,
    pub metrics: Metrics,
}

/// What is known of one objective over every cell.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectiveStats {
    pub best: Option<Best>,
    /// Cells that reach every event the objective needs.
    pub reaching: usize,
    /// The best valid cells, as `(value, cell)`, ascending (at most [`SEED_CANDIDATES`]).
    pub candidates: Vec<(f64, usize)>,
    /// The values its maps colour: cells that reach its events and meet its constraints.
    pub colour: Sketch,
}

/// One point of a Pareto front: the cell and both metrics as published.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontPoint {
    pub cell: usize,
    pub a: f64,
    pub b: f64,
}

/// A Pareto pair's non-dominated cells and its cloud.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrontSet {
    /// Non-dominated cells, by cell number.
    pub front: Vec<FrontPoint>,
    /// `(cell, a, b)` of every `stride`-th cell (`None`: not reached), by cell number.
    pub cloud: Vec<(usize, Option<f64>, Option<f64>)>,
}

/// Every reduction of a grid (or of a part of it).
#[derive(Debug, Clone, PartialEq)]
pub struct Reductions {
    pub cells: usize,
    pub objectives: Vec<ObjectiveStats>,
    /// Per entry of the scan's metric names, in their order.
    pub metrics: Vec<Span>,
    /// Per Pareto pair of the scan, in its order.
    pub fronts: Vec<FrontSet>,
}

fn signed(x: Option<f64>, max: bool) -> f64 {
    x.map_or(f64::NAN, |v| if max { -v } else { v })
}

/// The non-dominated points of a set (both minimised after `pair`'s signs), by cell.
fn non_dominated(points: Vec<FrontPoint>, pair: &ParetoPair) -> Vec<FrontPoint> {
    let pts: Vec<(f64, f64)> =
        points.iter().map(|p| (signed(Some(p.a), pair.a.1), signed(Some(p.b), pair.b.1))).collect();
    let mut keep: Vec<FrontPoint> = super::pareto::front(&pts).into_iter().map(|i| points[i]).collect();
    keep.sort_by_key(|p| p.cell);
    keep
}

/// The order of seed candidates: by value, then cell. Cells are distinct, so no two
/// candidates are equal and an unstable sort gives the one order.
fn candidate_order(a: &(f64, usize), b: &(f64, usize)) -> std::cmp::Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
}

/// Keep the `n` smallest `(value, cell)` pairs, ascending.
fn smallest(v: Vec<(f64, usize)>, n: usize) -> Vec<(f64, usize)> {
    // As one integer each, the value's total order above the cell ([`candidate_order`]):
    // integer comparisons sort in about half the comparator's time.
    let mut keys: Vec<u128> =
        v.into_iter().map(|(x, c)| (u128::from(super::pareto::total_key(x)) << 64) | c as u128).collect();
    if keys.len() > n {
        keys.select_nth_unstable(n);
        keys.truncate(n);
    }
    keys.sort_unstable();
    keys.into_iter().map(|k| (super::pareto::from_total_key((k >> 64) as u64), k as u64 as usize)).collect()
}

/// [`smallest`] of two ascending lists (of distinct cells): merged in one pass.
fn smallest_of_sorted(a: Vec<(f64, usize)>, b: Vec<(f64, usize)>, n: usize) -> Vec<(f64, usize)> {
    let mut out = Vec::with_capacity((a.len() + b.len()).min(n));
    let (mut a, mut b) = (a.into_iter().peekable(), b.into_iter().peekable());
    while out.len() < n {
        let next = match (a.peek(), b.peek()) {
            (Some(x), Some(y)) => match candidate_order(x, y).is_le() {
                true => a.next(),
                false => b.next(),
            },
            (Some(_), None) => a.next(),
            (None, _) => b.next(),
        };
        match next {
            Some(c) => out.push(c),
            None => break,
        }
    }
    out
}

/// Every `stride`-th cell is in a Pareto plot's cloud.
pub fn cloud_stride(cells: usize) -> usize {
    cells.div_ceil(CLOUD_POINTS).max(1)
}

impl Reductions {
    /// The reductions of nothing (the identity of [`Reductions::merge`]).
    pub fn empty(scan: &Scan) -> Self {
        Reductions {
            cells: 0,
            objectives: scan
                .objectives
                .iter()
                .map(|_| ObjectiveStats { best: None, reaching: 0, candidates: vec![], colour: Sketch::new() })
                .collect(),
            metrics: vec![Span::default(); scan.metric_names.entries.len()],
            fronts: scan.grid.iter().flat_map(|g| g.pareto.iter().map(|_| FrontSet::default())).collect(),
        }
    }

    /// The reductions of a chunk: `chunk` holds cells `first ..` of a grid of `total` cells.
    pub fn of_chunk(scan: &Scan, chunk: &Grid, first: usize, total: usize) -> Self {
        let columns = MetricColumns::of(scan, &chunk.metrics, Some(chunk.full_run));
        let valid = columns.objective_validity(scan, chunk);
        Reductions::of_columns(scan, chunk, &columns, &valid, first, total)
    }

    /// [`Reductions::of_chunk`] from the chunk's metric columns (as published: made with
    /// `Some(chunk.full_run)`) and each objective's validity per cell
    /// ([`MetricColumns::objective_validity`]), which the grid files and the kept values
    /// use too.
    pub fn of_columns(
        scan: &Scan,
        chunk: &Grid,
        columns: &MetricColumns,
        valid: &[Vec<bool>],
        first: usize,
        total: usize,
    ) -> Self {
        let n = chunk.cells();
        let mut r = Reductions::empty(scan);
        r.cells = n;
        // Each objective, metric and front is a task of its own (each the same fold).
        r.objectives.par_iter_mut().enumerate().for_each(|(o, st)| {
            let obj = &scan.objectives[o].objective;
            let values = &chunk.objectives[o];
            let valid = &valid[o];
            let mut best: Option<usize> = None;
            let mut cand = Vec::new();
            let constrained = !obj.constraints().is_empty();
            for k in 0..n {
                if best.is_none_or(|b| values[k].total_cmp(&values[b]).is_lt()) {
                    best = Some(k);
                }
                if !valid[k] {
                    continue;
                }
                st.reaching += 1;
                if values[k].is_finite() {
                    cand.push((values[k], first + k));
                }
                if !constrained || obj.feasible(&chunk.metrics[k], &scan.settings) {
                    st.colour.add(values[k]);
                }
            }
            st.best = best.map(|k| Best { cell: first + k, value: values[k], metrics: chunk.metrics[k].clone() });
            st.candidates = smallest(cand, SEED_CANDIDATES);
        });
        r.metrics = columns
            .values
            .par_iter()
            .map(|col| {
                let mut span = Span::default();
                col.iter().flatten().for_each(|&v| span.add(v));
                span
            })
            .collect();
        let stride = cloud_stride(total);
        let pairs: Vec<ParetoPair> = scan.grid.iter().flat_map(|g| g.pareto.iter().cloned()).collect();
        r.fronts.par_iter_mut().zip(&pairs).for_each(|(set, pair)| {
            let (ca, cb) = (columns.values_of(scan, chunk, pair.a.0), columns.values_of(scan, chunk, pair.b.0));
            let mut pts = Vec::new();
            for k in 0..n {
                let (a, b) = (ca[k], cb[k]);
                let c = first + k;
                if c.is_multiple_of(stride) {
                    set.cloud.push((c, a, b));
                }
                let meets = pair
                    .subject_to
                    .is_none_or(|o| scan.objectives[o].objective.feasible(&chunk.metrics[k], &scan.settings));
                if let (true, Some(a), Some(b)) = (meets, a, b)
                    && a.is_finite()
                    && b.is_finite()
                {
                    pts.push(FrontPoint { cell: c, a, b });
                }
            }
            set.front = non_dominated(pts, pair);
        });
        r
    }

    /// The reductions of every cell of a whole grid in memory.
    pub fn of_grid(scan: &Scan, grid: &Grid) -> Self {
        Reductions::of_chunk(scan, grid, 0, grid.cells())
    }

    /// Combine with the reductions of other cells (associative: any grouping of the same
    /// cells gives the same result).
    pub fn merge(&mut self, other: Reductions, scan: &Scan) {
        self.cells += other.cells;
        for (a, b) in self.objectives.iter_mut().zip(other.objectives) {
            a.reaching += b.reaching;
            a.best = match (a.best.take(), b.best) {
                (Some(x), Some(y)) => {
                    let y_first = y.value.total_cmp(&x.value).then(y.cell.cmp(&x.cell)).is_lt();
                    Some(if y_first { y } else { x })
                }
                (x, y) => x.or(y),
            };
            a.candidates = smallest_of_sorted(std::mem::take(&mut a.candidates), b.candidates, SEED_CANDIDATES);
            a.colour.merge(b.colour);
        }
        for (a, b) in self.metrics.iter_mut().zip(other.metrics) {
            a.merge(b);
        }
        let pairs: Vec<ParetoPair> = scan.grid.iter().flat_map(|g| g.pareto.iter().cloned()).collect();
        for ((a, b), pair) in self.fronts.iter_mut().zip(other.fronts).zip(&pairs) {
            let mut f = std::mem::take(&mut a.front);
            f.extend(b.front);
            a.front = non_dominated(f, pair);
            a.cloud.extend(b.cloud);
            a.cloud.sort_by_key(|p| p.0);
        }
    }

    /// The best cell of objective `o` (cell 0 of an empty grid).
    pub fn best_cell(&self, o: usize) -> usize {
        self.objectives[o].best.as_ref().map_or(0, |b| b.cell)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values of both signs over 12 decades, with zeros and repeats (a fixed LCG).
    fn values(n: usize) -> Vec<f64> {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        (0..n)
            .map(|k| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                match k % 10 {
                    0 => 0.0,
                    1 => -(10f64.powf(6.0 * u - 3.0)),
                    2 => 42.0,
                    _ => 10f64.powf(12.0 * u - 4.0),
                }
            })
            .collect()
    }

    fn sorted(v: &[f64], positive: bool) -> Vec<f64> {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| !positive || *x > 0.0).collect();
        s.sort_by(f64::total_cmp);
        s
    }

    #[test]
    fn an_exact_sketch_gives_exact_ranks() {
        let v = values(10_000);
        let mut s = Sketch::new();
        v.iter().for_each(|x| s.add(*x));
        s.add(f64::NAN);
        assert!(s.is_exact());
        for positive in [false, true] {
            let want = sorted(&v, positive);
            assert_eq!(s.len(positive), want.len() as u64);
            assert_eq!(s.range(positive), Some((want[0], want[want.len() - 1])));
            for k in [0, 1, want.len() / 2, (want.len() - 1) * 95 / 100, want.len() - 1] {
                assert_eq!(s.rank(k as u64, positive), Some(want[k]), "rank {k}");
            }
        }
    }

    /// Beyond 2^20 values the ranks come from buckets: within 0.1 % of the exact value (or
    /// exact, for zero), inside the exact range; and merging sketches of any split of the
    /// values gives the sketch of all of them.
    #[test]
    fn a_bucketed_sketch_is_within_its_bucket_width_and_merges_exactly() {
        let v = values(3 * EXACT_VALUES);
        let mut all = Sketch::new();
        v.iter().for_each(|x| all.add(*x));
        assert!(!all.is_exact());
        for positive in [false, true] {
            let want = sorted(&v, positive);
            for q in [0.0, 0.05, 0.25, 0.5, 0.9, 0.95, 0.99, 1.0] {
                let k = ((want.len() - 1) as f64 * q) as usize;
                let got = all.rank(k as u64, positive).unwrap();
                let tol = 1.1e-3 * want[k].abs();
                assert!((got - want[k]).abs() <= tol, "q {q}, positive {positive}: {got} against {}", want[k]);
            }
        }
        for cuts in [[EXACT_VALUES / 2, EXACT_VALUES], [10, 2 * EXACT_VALUES + 7], [EXACT_VALUES, 2 * EXACT_VALUES]] {
            let mut merged = Sketch::new();
            let mut from = 0;
            for to in cuts.into_iter().chain([v.len()]) {
                let mut part = Sketch::new();
                v[from..to].iter().for_each(|x| part.add(*x));
                merged.merge(part);
                from = to;
            }
            assert_eq!(merged, all, "cuts {cuts:?}");
        }
    }
}
