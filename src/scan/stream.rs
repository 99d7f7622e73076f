//! Streaming evaluation: a grid of any size on bounded memory.
//!
//! Cells are evaluated in chunks of [`CHUNK_CELLS`] (a shard's, a scan's) or read a row group
//! at a time (a merge's parts). Each chunk's rows go straight to `grid.parquet` (one row
//! group per chunk) and `grid.csv`, are folded into the mergeable [`Reductions`], and the
//! cells the figures draw are copied out ([`Results`]). Nothing holds every cell.
//!
//! Two passes: the first sees every cell; what it cannot know before the end (the 2-D
//! slices through each objective's best cell of an N-D grid, the neighbours of the seed
//! candidates) is read back in a second pass over the row groups that hold those cells
//! (the grid file just written, or the parts), skipping the others by their cell range.

use rayon::prelude::*;

use super::drawn::DrawnCells;
use super::evaluate::{EvalTimings, Grid, MetricColumns};
use super::gridfile::{CHUNK_CELLS, MIN_CHUNK_CELLS, MemorySource, Source};
use super::reduce::Reductions;
use super::{Axis, Scan};
use crate::error::Result;
use crate::grid::GridShape;
use crate::metrics::Metrics;

/// Refuse a streamed run (a scan, a shard, a merge) of `total` cells in chunks of
/// `chunk_cells` whose peak memory would not fit, before any work: a chunk being evaluated
/// (or decoded), the rows the grid files' (or the part's) writer holds, the 2-D plane the
/// maps draw where `plane` (its columns, each objective and the traction ratio, 8 bytes
/// each), and a margin for the figures and the writers' buffers.
pub fn check_run_memory(scan: &Scan, total: usize, chunk_cells: usize, plane: bool) -> Result<()> {
    super::evaluate::check_one_run(scan, total)?;
    let g = scan.grid_spec()?;
    let cells = total.min(chunk_cells) as u64;
    // The writer holds a row group of CHUNK_CELLS cells at most, whatever the chunks, as
    // columns (the cell, the axes, every metric, every objective, a part's extra columns:
    // 9 bytes a value at most).
    let columns = 3 + g.axes.len() + scan.metric_names.entries.len() + scan.objectives.len() + scan.cycles.len();
    let rows = total.min(CHUNK_CELLS) as u64;
    let chunk = cells * super::evaluate::bytes_per_cell(scan.objectives.len()) as u64 + rows * 9 * columns as u64;
    let plane = if plane && g.axes.len() == 2 {
        let per_cell = super::drawn::map_metrics(scan, &g.axes).len() + 2 * scan.objectives.len() + 1;
        total as u64 * per_cell as u64 * 8
    } else {
        0
    };
    const MARGIN_BYTES: u64 = 32 << 20;
    let need = chunk + plane + MARGIN_BYTES;
    super::evaluate::check_memory_bytes(scan, &format!("{total} cells in chunks of {}", total.min(chunk_cells)), need)
}

/// The largest chunk, `chunk_cells` or a power-of-two fraction of it down to
/// [`MIN_CHUNK_CELLS`], with which a run of `total` cells fits in memory
/// ([`check_run_memory`]); the refusal of the smallest where none does. The files are the
/// same whatever the chunk: their row groups are set by the cells.
pub fn fitting_chunk(scan: &Scan, total: usize, chunk_cells: usize, plane: bool) -> Result<usize> {
    // A chunk larger than the run is the run.
    let mut chunk = chunk_cells.min(total.max(1));
    loop {
        match check_run_memory(scan, total, chunk, plane) {
            Ok(()) => return Ok(chunk),
            Err(e) if chunk / 2 < MIN_CHUNK_CELLS => return Err(e),
            Err(_) => chunk /= 2,
        }
    }
}

/// Most points a 1-D scan's line plots draw (a longer axis is drawn from every k-th point).
pub const LINE_POINTS: usize = 1 << 16;

/// Grids of up to this many cells keep each refined objective's value per cell (8 bytes a
/// cell and objective), so that the seeds' neighbours need no second pass.
pub const VALUES_KEPT_CELLS: usize = 1 << 21;

/// Cells copied out of the stream into one view, in the view's order.
struct Gather {
    /// `(cell, position in the view)`, by cell.
    order: Vec<(usize, usize)>,
    /// The view's order is the cells' order (a plane, reduced to the raster or not): the
    /// metrics are appended as the chunks come, not written over blanks made first.
    sequential: bool,
    metrics: Vec<Metrics>,
    objectives: Vec<Vec<f64>>,
    traction: Option<Vec<f64>>,
    /// A 2-D plane gathered as its maps read it: columns instead of `metrics`.
    columns: Option<ColumnPlane>,
}

/// Write `v` at position `p` of `out`: appended where `p` is next (a view in the cells'
/// order, as a 2-D plane is), else over `blank`s grown to it.
fn put<T: Copy>(out: &mut Vec<T>, p: usize, v: T, blank: T) {
    if p == out.len() {
        out.push(v);
    } else {
        if p > out.len() {
            out.resize(p + 1, blank);
        }
        out[p] = v;
    }
}

/// The metric columns and infeasible cells of a plane ([`DrawnCells`]), gathered a chunk's
/// columns at a time: 16 bytes a cell for each metric the maps may read, rather than every
/// cell's whole metrics (392 bytes), most of which no map reads.
struct ColumnPlane {
    /// Per entry of the scan's metric names, whether its column is gathered, and its value
    /// at each position of the view (empty where not gathered).
    made: Vec<bool>,
    values: Vec<Vec<Option<f64>>>,
    /// Per objective, whether each position fails one of its constraints (empty where it
    /// has none).
    infeasible: Vec<Vec<bool>>,
}

impl Gather {
    fn new(cells: &[usize], n_objectives: usize) -> Self {
        Self::with(cells, n_objectives, true)
    }

    /// A gather of `cells`, with their metrics or (`metrics` false) without.
    fn with(cells: &[usize], n_objectives: usize, metrics: bool) -> Self {
        let mut order: Vec<(usize, usize)> = cells.iter().copied().enumerate().map(|(p, c)| (c, p)).collect();
        order.sort_unstable();
        let sequential = order.iter().enumerate().all(|(i, &(_, p))| i == p);
        Gather {
            order,
            sequential,
            metrics: match (metrics, sequential) {
                (false, _) => Vec::new(),
                (true, true) => Vec::with_capacity(cells.len()),
                (true, false) => vec![Metrics::blank(); cells.len()],
            },
            objectives: vec![vec![f64::NAN; cells.len()]; n_objectives],
            traction: None,
            columns: None,
        }
    }

    /// A gather of `cells` as the maps read them ([`DrawnCells`]): the columns of `wanted`
    /// and each objective's infeasible cells, no metrics.
    fn of_columns(scan: &Scan, cells: &[usize], wanted: &[crate::metrics::MetricId]) -> Self {
        let n = cells.len();
        let made: Vec<bool> = scan.metric_names.entries.iter().map(|e| wanted.contains(&e.1)).collect();
        // Reserved, not filled: each chunk's take writes its part (first touches of the
        // memory included) beside the chunk's reductions, not all of it here before the
        // first chunk.
        let values = made.iter().map(|&m| if m { Vec::with_capacity(n) } else { Vec::new() }).collect();
        let infeasible = scan
            .objectives
            .iter()
            .map(|o| if o.objective.constraints().is_empty() { Vec::new() } else { Vec::with_capacity(n) })
            .collect();
        let mut g = Gather::with(cells, scan.objectives.len(), false);
        g.columns = Some(ColumnPlane { made, values, infeasible });
        g
    }

    /// [`Gather::take`] of a column gather: the chunk's `columns` (all made, as published)
    /// give the plane's, its cells' metrics the infeasible cells.
    fn take_columns(&mut self, scan: &Scan, first: usize, chunk: &Grid, columns: &MetricColumns) {
        let (from, to) = self.span(first, chunk);
        let sel = &self.order[from..to];
        let plane = self.columns.as_mut().expect("a column gather");
        plane.values.par_iter_mut().zip(&plane.made).zip(&columns.values).filter(|((_, m), _)| **m).for_each(
            |((out, _), col)| {
                for &(c, p) in sel {
                    put(out, p, col[c - first], None);
                }
            },
        );
        for (o, inf) in plane.infeasible.iter_mut().enumerate() {
            let obj = &scan.objectives[o].objective;
            if obj.constraints().is_empty() {
                continue;
            }
            for &(c, p) in sel {
                put(inf, p, !obj.feasible(&chunk.metrics[c - first], &scan.settings), false);
            }
        }
        self.take_objectives(first, chunk, from..to);
    }

    /// The cells of a column gather over (reduced) `axes`.
    fn into_cells(self, scan: &Scan, axes: Vec<Axis>) -> DrawnCells {
        let mut plane = self.columns.expect("a column gather");
        // Positions no chunk reached (none, once the stream is complete) as unreached.
        let n = self.order.len();
        plane.values.iter_mut().zip(&plane.made).filter(|(_, m)| **m).for_each(|(v, _)| v.resize(n, None));
        for (o, inf) in plane.infeasible.iter_mut().enumerate() {
            if !scan.objectives[o].objective.constraints().is_empty() {
                inf.resize(n, false);
            }
        }
        DrawnCells {
            axes,
            cells: self.order.len(),
            columns: MetricColumns::from_parts(plane.values, plane.made),
            objectives: self.objectives,
            infeasible: plane.infeasible,
            traction_ratio: self.traction,
        }
    }

    fn take(&mut self, first: usize, chunk: &Grid) {
        let (from, to) = self.span(first, chunk);
        if self.sequential && from != self.metrics.len() {
            // A chunk out of order (not how the stream comes): blanks for the rest first.
            self.metrics.resize(self.order.len(), Metrics::blank());
            self.sequential = false;
        }
        for &(c, p) in &self.order[from..to] {
            let k = c - first;
            if self.sequential {
                self.metrics.push(chunk.metrics[k].clone());
            } else {
                self.metrics[p] = chunk.metrics[k].clone();
            }
        }
        self.take_objectives(first, chunk, from..to);
    }

    /// The entries of `order` among the chunk's cells `first ..`: `order[from..to]`.
    fn span(&self, first: usize, chunk: &Grid) -> (usize, usize) {
        let end = first + chunk.cells();
        let from = self.order.partition_point(|p| p.0 < first);
        (from, from + self.order[from..].partition_point(|p| p.0 < end))
    }

    /// Each objective's value and the traction ratio of the cells `order[span]`.
    fn take_objectives(&mut self, first: usize, chunk: &Grid, span: std::ops::Range<usize>) {
        let sel = &self.order[span];
        for (o, v) in self.objectives.iter_mut().enumerate() {
            for &(c, p) in sel {
                v[p] = chunk.objectives[o][c - first];
            }
        }
        if let Some(t) = &chunk.traction_ratio {
            let n = self.order.len();
            let out = self.traction.get_or_insert_with(|| vec![f64::NAN; n]);
            for &(c, p) in sel {
                out[p] = t[c - first];
            }
        }
    }

    fn into_grid(mut self, axes: Vec<Axis>, values: Vec<Vec<f64>>, full_run: bool, timings: EvalTimings) -> Grid {
        self.metrics.resize(self.order.len(), Metrics::blank());
        Grid {
            axes,
            values,
            metrics: self.metrics,
            objectives: self.objectives,
            full_run,
            traction_ratio: self.traction,
            timings,
        }
    }
}

/// A 2-D slice of an N-D grid through the best cell of an objective.
pub struct SliceView {
    /// The axes it spans (x, y).
    pub a: usize,
    pub b: usize,
    pub objective: usize,
    /// The cell it passes through.
    pub through: usize,
    /// Its cells, x fastest (a grid of its own over axes `a` and `b`).
    pub grid: Grid,
}

/// The cells the HTML report's interactive map carries: every cell of its view, or every
/// k-th on an axis of more points ([`super::drawn::sample_axis`]).
pub struct MapView {
    /// The axes of the view (`bx` is absent on a 1-D scan).
    pub ax: usize,
    pub bx: usize,
    /// The axis indices sampled.
    pub sx: Vec<usize>,
    pub sy: Vec<usize>,
    /// The cell the view passes through (N-D: the first objective's best cell).
    pub through: usize,
    /// The cells, `sx` fastest (metrics and objectives only; its axes are the full grid's).
    pub grid: Grid,
}

/// The cells a scan of one or two axes plots.
pub enum Plane {
    /// A 1-D scan's line: its cells as a grid.
    Line(Grid),
    /// A 2-D scan's maps: their cells as the maps read them.
    Map(DrawnCells),
}

/// What the outputs read of an evaluated grid: its axes, the reductions over every cell,
/// the cells its figures draw, and the refinement's seeds.
pub struct Results {
    pub axes: Vec<Axis>,
    /// Axis values, per axis.
    pub values: Vec<Vec<f64>>,
    pub full_run: bool,
    pub timings: EvalTimings,
    pub stats: Reductions,
    /// A scan of one or two axes: the cells its plots draw (every cell; a 2-D grid with more
    /// points on an axis than its maps have pixels, one cell per pixel:
    /// [`crate::plot::heatmap::raster_indices`]; a 1-D grid of more than [`LINE_POINTS`],
    /// every k-th cell and the last). The figures take it out.
    pub plane: Option<Plane>,
    /// Whether `plane` is reduced to the raster.
    pub plane_reduced: bool,
    pub map: MapView,
    /// More than two axes: per view and objective, the slice through its best cell.
    pub slices: Vec<SliceView>,
    /// Per refined objective (by index), the cells its searches start from.
    pub seeds: Vec<(usize, Vec<usize>)>,
}

impl Results {
    pub fn cells(&self) -> usize {
        self.stats.cells
    }

    pub fn shape(&self) -> Vec<usize> {
        self.axes.iter().map(|a| a.points).collect()
    }

    pub fn grid_shape(&self) -> GridShape {
        GridShape::new(&self.shape())
    }

    /// Axis values of cell `c`.
    pub fn point(&self, c: usize) -> Vec<f64> {
        super::evaluate::cell_point(&self.grid_shape(), &self.values, c)
    }

    pub fn best_cell(&self, o: usize) -> usize {
        self.stats.best_cell(o)
    }

    /// The results of a whole grid in memory (the Python binding's scans, and tests).
    pub fn of_grid(scan: &Scan, grid: &Grid, raster_px: usize) -> Result<Results> {
        let mut c = Collector::new(scan, raster_px, VALUES_KEPT_CELLS)?;
        c.take(scan, 0, grid);
        c.finish(scan, &mut MemorySource(grid))
    }
}

/// The cells of the 2-D slice of a grid of `shape` through cell `through`, over axes `a`
/// (x, fastest) and `b`.
pub fn slice_cells(shape: &GridShape, a: usize, b: usize, through: usize) -> Vec<usize> {
    let mut idx = shape.indices(through);
    let mut cells = Vec::with_capacity(shape.dims[a] * shape.dims[b]);
    for j in 0..shape.dims[b] {
        for i in 0..shape.dims[a] {
            idx[a] = i;
            idx[b] = j;
            cells.push(shape.cell(&idx));
        }
    }
    cells
}

/// The HTML map's view being gathered.
struct MapGather {
    ax: usize,
    bx: usize,
    sx: Vec<usize>,
    sy: Vec<usize>,
    gather: Gather,
}

/// The HTML map's view through cell `through`: axes, sampled indices and cells.
fn map_cells(scan: &Scan, shape: &GridShape, through: usize) -> MapGather {
    use super::drawn::sample_axis;
    let (ax, bx) = scan.grid.as_ref().and_then(|g| g.views.first().copied()).unwrap_or((0, 1));
    let at = shape.indices(through);
    let (sx, sy) = (sample_axis(shape.dims[ax]), sample_axis(shape.dims.get(bx).copied().unwrap_or(1)));
    let mut cells = Vec::with_capacity(sx.len() * sy.len());
    for &iy in &sy {
        for &ix in &sx {
            let mut idx = at.clone();
            idx[ax] = ix;
            if let Some(slot) = idx.get_mut(bx) {
                *slot = iy;
            }
            cells.push(shape.cell(&idx));
        }
    }
    MapGather { ax, bx, sx, sy, gather: Gather::new(&cells, scan.objectives.len()) }
}

/// The plane of a 1-D or 2-D grid being gathered: its cells, and its (reduced) axes.
struct PlaneGather {
    gather: Gather,
    axes: Vec<Axis>,
    values: Vec<Vec<f64>>,
    reduced: bool,
}

/// The first pass: every chunk folded in, in cell order.
pub struct Collector {
    stats: Reductions,
    total: usize,
    axes: Vec<Axis>,
    values: Vec<Vec<f64>>,
    shape: GridShape,
    /// 1-D and 2-D grids: the plane's cells and its (reduced) axes.
    plane: Option<PlaneGather>,
    map: Option<MapGather>,
    full_run: bool,
    timings: EvalTimings,
    seen: usize,
    /// Grids of at most [`VALUES_KEPT_CELLS`]: per refined objective, its value in every
    /// cell (NaN where the cell is not valid).
    kept: Option<Vec<Vec<f64>>>,
}

impl Collector {
    /// `values_kept_cells`: [`crate::scan::pipeline::Streaming::values_kept_cells`].
    pub fn new(scan: &Scan, raster_px: usize, values_kept_cells: usize) -> Result<Collector> {
        let g = scan.grid_spec()?;
        let shape = g.shape();
        let values: Vec<Vec<f64>> = g.axes.iter().map(|a| a.values()).collect();
        let n_obj = scan.objectives.len();
        let plane = match g.axes.len() {
            1 => {
                // A line of more points than a plot shows is drawn from every k-th (and the
                // last), so that a 1-D scan's memory is bounded too.
                let n = shape.cells();
                let step = n.div_ceil(LINE_POINTS).max(1);
                let mut cells: Vec<usize> = (0..n).step_by(step).collect();
                if cells.last() != Some(&(n - 1)) {
                    cells.push(n - 1);
                }
                let mut axes = g.axes.clone();
                axes[0].points = cells.len();
                let vals = vec![cells.iter().map(|&c| values[0][c]).collect()];
                Some(PlaneGather { gather: Gather::new(&cells, n_obj), axes, values: vals, reduced: step > 1 })
            }
            2 => {
                let (nx, ny) = (shape.dims[0], shape.dims[1]);
                let (ix, iy) = (
                    crate::plot::heatmap::raster_indices(nx, raster_px, false),
                    crate::plot::heatmap::raster_indices(ny, raster_px, true),
                );
                let reduced = ix.is_some() || iy.is_some();
                let ix = ix.unwrap_or_else(|| (0..nx).collect());
                let iy = iy.unwrap_or_else(|| (0..ny).collect());
                let cells: Vec<usize> = iy.iter().flat_map(|&j| ix.iter().map(move |&i| i + nx * j)).collect();
                let mut axes = g.axes.clone();
                axes[0].points = ix.len();
                axes[1].points = iy.len();
                let vals = vec![ix.iter().map(|&i| values[0][i]).collect(), iy.iter().map(|&j| values[1][j]).collect()];
                let wanted = crate::scan::drawn::map_metrics(scan, &g.axes);
                Some(PlaneGather { gather: Gather::of_columns(scan, &cells, &wanted), axes, values: vals, reduced })
            }
            _ => None,
        };
        let map = (g.axes.len() <= 2).then(|| map_cells(scan, &shape, 0));
        let total = shape.cells();
        Ok(Collector {
            stats: Reductions::empty(scan),
            total,
            axes: g.axes.clone(),
            values,
            shape,
            plane,
            map,
            full_run: false,
            timings: EvalTimings { setup: 0.0, simulate: 0.0, cycles: 0.0, metrics_objectives: 0.0 },
            seen: 0,
            kept: (total <= values_kept_cells).then(|| vec![vec![f64::NAN; total]; g.refine.len()]),
        })
    }

    /// Whether the chunks so far ran every cell to `t_end`.
    pub fn full_run(&self) -> bool {
        self.full_run
    }

    /// Whether [`Collector::finish`] reads cells back (the seeds' neighbours of a grid too
    /// large to keep the refined objectives per cell; the slices and map of an N-D grid):
    /// where not, its source is never asked for a cell.
    pub fn reads_back(&self) -> bool {
        self.kept.is_none() || self.axes.len() > 2
    }

    /// Fold in the chunk of cells `first ..` (chunks come in cell order).
    pub fn take(&mut self, scan: &Scan, first: usize, chunk: &Grid) {
        let columns = MetricColumns::of(scan, &chunk.metrics, Some(chunk.full_run));
        self.take_columns(scan, first, chunk, &columns);
    }

    /// [`Collector::take`] with the chunk's metric columns made already (as published:
    /// `Some(chunk.full_run)`), which its grid files' columns are made of afterwards.
    pub fn take_columns(&mut self, scan: &Scan, first: usize, chunk: &Grid, columns: &MetricColumns) {
        let total = self.total;
        let valid = columns.objective_validity(scan, chunk);
        // The reductions, the refined objectives kept per cell and the views' copies are
        // independent: they run side by side.
        let (kept, plane, map) = (&mut self.kept, &mut self.plane, &mut self.map);
        let (reduced, ()) = rayon::join(
            || Reductions::of_columns(scan, chunk, columns, &valid, first, total),
            || {
                if let (Some(v), Some(g)) = (kept.as_mut(), scan.grid.as_ref()) {
                    v.par_iter_mut().zip(&g.refine).for_each(|(vals, &o)| {
                        for (k, _) in valid[o].iter().enumerate().filter(|(_, ok)| **ok) {
                            vals[first + k] = chunk.objectives[o][k];
                        }
                    });
                }
                if let Some(p) = plane.as_mut() {
                    match p.gather.columns.is_some() {
                        true => p.gather.take_columns(scan, first, chunk, columns),
                        false => p.gather.take(first, chunk),
                    }
                }
                if let Some(m) = map.as_mut() {
                    m.gather.take(first, chunk);
                }
            },
        );
        self.stats.merge(reduced, scan);
        self.seen = first + chunk.cells();
        self.full_run = chunk.full_run;
        let t = &mut self.timings;
        t.setup += chunk.timings.setup;
        t.simulate += chunk.timings.simulate;
        t.cycles += chunk.timings.cycles;
        t.metrics_objectives += chunk.timings.metrics_objectives;
    }

    /// The second pass and the results.
    pub fn finish(self, scan: &Scan, source: &mut dyn Source) -> Result<Results> {
        let stats = self.stats;
        let g = scan.grid_spec()?;
        let n_obj = scan.objectives.len();
        // N-D: the slices through each objective's best cell and the map's view.
        let mut slices: Vec<(usize, usize, usize, usize, Gather)> = Vec::new();
        if self.axes.len() > 2 {
            for &(a, b) in &g.views {
                for o in 0..n_obj {
                    let through = stats.best_cell(o);
                    slices.push((a, b, o, through, Gather::new(&slice_cells(&self.shape, a, b, through), n_obj)));
                }
            }
        }
        let map_in_pass2 = self.map.is_none();
        let mut map = match self.map {
            Some(m) => m,
            None => map_cells(scan, &self.shape, stats.best_cell(0)),
        };
        // The seeds: the distinct cells among each refined objective's candidates, which
        // needs their neighbours' values.
        let nbs = crate::optimize::multistart::Neighbours::new(&self.shape.dims);
        let mut neighbour_cells: Vec<usize> = match self.kept {
            Some(_) => vec![],
            None => g
                .refine
                .iter()
                .flat_map(|&o| stats.objectives[o].candidates.iter().flat_map(|&(_, c)| nbs.of(c)))
                .collect(),
        };
        neighbour_cells.sort_unstable();
        neighbour_cells.dedup();
        let mut neighbour_values: Vec<Vec<Option<f64>>> = vec![vec![None; neighbour_cells.len()]; n_obj];
        let mut want: Vec<usize> = neighbour_cells.clone();
        for s in &slices {
            want.extend(s.4.order.iter().map(|p| p.0));
        }
        if map_in_pass2 {
            want.extend(map.gather.order.iter().map(|p| p.0));
        }
        want.sort_unstable();
        want.dedup();
        source.chunks(&want, &mut |first, chunk| {
            for s in &mut slices {
                s.4.take(first, chunk);
            }
            if map_in_pass2 {
                map.gather.take(first, chunk);
            }
            let end = first + chunk.cells();
            let from = neighbour_cells.partition_point(|&c| c < first);
            for (i, &c) in neighbour_cells.iter().enumerate().skip(from).take_while(|(_, c)| **c < end) {
                for &o in &g.refine {
                    neighbour_values[o][i] =
                        chunk.objective_valid(scan, o, c - first).then_some(chunk.objectives[o][c - first]);
                }
            }
        })?;
        // Each refined objective's seeds on a task of its own (each looks through up to
        // every valid cell for local minima).
        let seeds = g
            .refine
            .par_iter()
            .enumerate()
            .map(|(r, &o)| {
                let kept = self.kept.as_ref().map(|v| &v[r]);
                let value_of = |c: usize| match kept {
                    Some(v) => Some(v[c]).filter(|x| !x.is_nan()),
                    None => neighbour_cells.binary_search(&c).ok().and_then(|i| neighbour_values[o][i]),
                };
                let s = crate::optimize::multistart::select_starts_among(
                    &stats.objectives[o].candidates,
                    value_of,
                    &self.shape.dims,
                    g.starts,
                );
                (o, s)
            })
            .collect();
        let (full_run, timings) = (self.full_run, self.timings);
        let (plane, plane_reduced) = match self.plane {
            Some(p) if p.gather.columns.is_some() => (Some(Plane::Map(p.gather.into_cells(scan, p.axes))), p.reduced),
            Some(p) => (Some(Plane::Line(p.gather.into_grid(p.axes, p.values, full_run, timings))), p.reduced),
            None => (None, false),
        };
        let slices = slices
            .into_iter()
            .map(|(a, b, objective, through, ga)| SliceView {
                a,
                b,
                objective,
                through,
                grid: ga.into_grid(
                    vec![self.axes[a].clone(), self.axes[b].clone()],
                    vec![self.values[a].clone(), self.values[b].clone()],
                    full_run,
                    timings,
                ),
            })
            .collect();
        let MapGather { ax, bx, sx, sy, gather: mg } = map;
        let map = MapView {
            ax,
            bx,
            sx,
            sy,
            through: if self.axes.len() > 2 { stats.best_cell(0) } else { 0 },
            grid: mg.into_grid(self.axes.clone(), self.values.clone(), full_run, timings),
        };
        debug_assert_eq!(self.seen, self.total);
        Ok(Results {
            axes: self.axes,
            values: self.values,
            full_run,
            timings,
            stats,
            plane,
            plane_reduced,
            map,
            slices,
            seeds,
        })
    }
}
