//! Figures: a heatmap (2-D scans) or a line plot (1-D) of every objective and of every
//! metric that varies, with iso-lines, Nelder–Mead paths and reference points; and a plot of
//! each Pareto front. Images are drawn in parallel and written atomically.

use std::path::Path;

use rayon::prelude::*;

use super::Image;
use super::files::ParetoFront;
use crate::error::Result;
use crate::metrics::MetricId;
use crate::model::params::ParamPath;
use crate::plot::canvas::{CYAN, Canvas, Color, MAGENTA, ORANGE, RED, WHITE};
use crate::plot::heatmap::{self, AxisMap, ContourOverlay, HeatmapSpec, SearchPath, contour_segments};
use crate::plot::lines::{self, LinePlot, Panel, Series};
use crate::plot::scatter::{self, Scatter};
use crate::scan::drawn::{DrawnCells, duplicates_an_axis, infeasible_cells};
use crate::scan::evaluate::{Grid, MetricColumns};
use crate::scan::inputs::fmt_sig;
use crate::scan::reduce::{Reductions, Sketch};
use crate::scan::refine::Refinement;
use crate::scan::stream::{Plane, Results};
use crate::scan::{Scan, Spacing};

/// Write a figure as `file` (PNG at `scale`) and beside it as SVG; returns the PNG.
fn save(cv: &Canvas, out: &Path, file: &str, scale: f32) -> Result<Vec<u8>> {
    let path = out.join(file);
    let png = cv.save_png(&path, scale)?;
    cv.save_svg(&path.with_extension("svg"), scale)?;
    Ok(png)
}

/// Objective `o` per cell as its maps show it, and which cells violate one of its
/// constraints: where the objective has constraints, only the cells that meet them carry a
/// value (there J is its own terms, in its unit); the penalties of the rest, thousands of
/// times the feasible values, would otherwise take the whole colour scale.
pub fn objective_values(scan: &Scan, grid: &Grid, o: usize) -> (Vec<Option<f64>>, Vec<bool>) {
    let valid: Vec<bool> = (0..grid.cells()).map(|c| grid.objective_valid(scan, o, c)).collect();
    objective_values_of(&grid.objectives[o], &valid, infeasible_cells(scan, o, &grid.metrics))
}

/// [`objective_values`] from the objective's values per cell, its validity
/// ([`MetricColumns::objective_validity`]) and its infeasible cells ([`infeasible_cells`]).
fn objective_values_of(values: &[f64], valid: &[bool], infeasible: Vec<bool>) -> (Vec<Option<f64>>, Vec<bool>) {
    let values = values
        .iter()
        .enumerate()
        .map(|(c, &v)| (valid[c] && !infeasible.get(c).copied().unwrap_or(false)).then_some(v))
        .collect();
    (values, infeasible)
}

/// What an objective's hatching stands for: every constraint a hatched cell fails.
pub fn hatch_label(scan: &Scan, o: usize) -> String {
    let failed: Vec<String> = scan.objectives[o]
        .objective
        .constraints()
        .iter()
        .map(|(m, v, lower)| {
            format!("{} {} {}", scan.metric_names.name_of(*m), if *lower { ">=" } else { "<=" }, fmt_sig(*v, 6))
        })
        .collect();
    format!("infeasible: fails {}", failed.join(" or "))
}

/// An objective's colour scale in colour units (log10 where the scale is log): the file's
/// `color_range`, else the robust default, else the whole range of its values.
pub fn objective_color_range(spec: &crate::scan::ObjectiveSpec, values: &[Option<f64>]) -> (f64, f64) {
    objective_color_range_of(spec, &Sketch::of(values))
}

/// [`objective_color_range`] of the values a sketch holds.
pub fn objective_color_range_of(spec: &crate::scan::ObjectiveSpec, values: &Sketch) -> (f64, f64) {
    let full = color_range_of(values, spec.log_color);
    match spec.color_range.or_else(|| robust_range(values, spec.log_color)) {
        Some((a, b)) if spec.log_color && a > 0.0 && b > a => (a.log10(), b.log10()),
        Some((a, b)) if !spec.log_color && b > a => (a, b),
        _ => full,
    }
}

fn axis_map(a: &crate::scan::Axis) -> AxisMap {
    AxisMap { first: a.min, last: a.max, n: a.points, log: a.spacing == Spacing::Log }
}

/// An objective's default colour scale: from its lowest reached value to its 95th
/// percentile (in log space on a log scale), so that the penalised corners of a landscape do
/// not wash out the region around the optimum. `None` where that is the full range anyway.
/// (The 95th percentile of the sketch: exact while it holds every value, else within its
/// bucket width, 0.1 %.)
fn robust_range(values: &Sketch, log: bool) -> Option<(f64, f64)> {
    let n = values.len(log);
    if n < 20 {
        return None;
    }
    let (lo, hi) = values.range(log)?;
    let p95 = values.rank((n - 1) * 95 / 100, log)?;
    (p95 > lo && p95 < hi).then_some((lo, p95))
}

/// [`heatmap::color_range`] of the values a sketch holds (log10 units when `log`).
fn color_range_of(values: &Sketch, log: bool) -> (f64, f64) {
    let r = values.range(log).map(|(a, b)| (Some(a), Some(b)));
    let (a, b) = r.unwrap_or((None, None));
    heatmap::color_range(&[a, b], log)
}

/// The colour range a map of the whole grid would have (in the values' units), for a map
/// drawn from a reduced raster: the raster leaves out cells, among them perhaps the lowest.
fn full_range(values: &Sketch, log: bool) -> (f64, f64) {
    let (lo, hi) = color_range_of(values, log);
    if log { (10f64.powf(lo), 10f64.powf(hi)) } else { (lo, hi) }
}

/// Metrics worth an image: those `scan.maps` chooses, not an axis duplicate, not constant
/// over the grid. Returns them and the constant ones (of all metrics) as `name = value`.
pub fn plotted_metrics(scan: &Scan, grid: &Grid) -> (Vec<(String, MetricId)>, Vec<String>) {
    plotted_metrics_of(scan, &grid.axes, &Reductions::of_grid(scan, grid))
}

/// [`plotted_metrics`] of a grid over `axes` from its reductions.
pub fn plotted_metrics_of(
    scan: &Scan,
    axes: &[crate::scan::Axis],
    stats: &Reductions,
) -> (Vec<(String, MetricId)>, Vec<String>) {
    let mut out = Vec::new();
    let mut constant = Vec::new();
    let choice = scan.grid.as_ref().map(|g| g.maps.clone()).unwrap_or_default();
    // A list is drawn in its own order.
    let mut entries: Vec<(usize, &(String, MetricId, &'static str))> =
        scan.metric_names.entries.iter().enumerate().collect();
    if let crate::scan::MapChoice::Only(ids) = &choice {
        entries.sort_by_key(|e| ids.iter().position(|i| *i == e.1.1).unwrap_or(usize::MAX));
    }
    for (k, (name, id, _)) in entries {
        if duplicates_an_axis(*id, axes) {
            continue;
        }
        let span = stats.metrics[k];
        if span.n == 0 && id.needs_full_run() {
            continue; // not simulated (early exit)
        }
        let (lo, hi) = (span.lo, span.hi);
        if span.n > 0 && hi - lo <= 1e-12 * lo.abs().max(1.0) && span.n == stats.cells {
            constant.push(format!("{name} = {}", crate::scan::inputs::fmt_sig(lo, 6)));
            continue;
        }
        if choice.draws(*id) {
            out.push((name.clone(), *id));
        }
    }
    (out, constant)
}

/// The iso-lines of a 2-D grid's maps: the file's contours and the traction limit on every
/// map, and on each objective's map its own constraint boundaries (one colour each; a
/// boundary a file contour already draws at the same level is not drawn twice). Metric maps
/// show no constraints: which objective's would they be? The shared lines are found once
/// for every map that draws them.
struct ContourParts {
    /// The file's contours, in the file's order.
    file: Vec<ContourOverlay>,
    traction: Option<ContourOverlay>,
    /// `(metric, level)` of every file contour, so that a constraint at a level already
    /// drawn is not drawn twice.
    drawn: Vec<(MetricId, u64)>,
    /// The cells per axis of a 2-D grid with a `[scan]` section (`None`: no lines at all).
    raster: Option<(usize, usize)>,
}

impl ContourParts {
    fn of(scan: &Scan, cells: &DrawnCells) -> ContourParts {
        let empty = ContourParts { file: vec![], traction: None, drawn: vec![], raster: None };
        let Some(g) = &scan.grid else { return empty };
        if cells.axes.len() != 2 {
            return empty;
        }
        let (nx, ny) = (cells.axes[0].points, cells.axes[1].points);
        let colors: [Color; 4] = [WHITE, CYAN, ORANGE, MAGENTA];
        // One task per contour family (its values read once), in the file's order.
        let file: Vec<Vec<ContourOverlay>> = g
            .contours
            .par_iter()
            .enumerate()
            .map(|(k, c)| {
                let values = cells.columns.made(scan, c.metric);
                let shown = |level: f64| {
                    let v = level * c.label_scale;
                    if v.fract() == 0.0 { format!("{v:.0}") } else { format!("{v:.1}") }
                };
                let family = c.label.replace("{}", &c.values.iter().map(|v| shown(*v)).collect::<Vec<_>>().join(", "));
                c.values
                    .iter()
                    .map(|&level| ContourOverlay {
                        segments: contour_segments(values, nx, ny, level),
                        label: c.label.replace("{}", &shown(level)),
                        color: colors[k % colors.len()],
                        family: family.clone(),
                    })
                    .collect()
            })
            .collect();
        let traction = cells.traction_ratio.as_ref().map(|r| {
            let values: Vec<Option<f64>> = r.iter().map(|v| Some(*v)).collect();
            ContourOverlay {
                segments: contour_segments(&values, nx, ny, 1.0),
                label: "traction limit at launch".into(),
                family: "traction limit at launch".into(),
                color: RED,
            }
        });
        let drawn = g.contours.iter().flat_map(|c| c.values.iter().map(move |v| (c.metric, v.to_bits()))).collect();
        ContourParts { file: file.into_iter().flatten().collect(), traction, drawn, raster: Some((nx, ny)) }
    }

    /// A metric map's iso-lines: the file's contours, then the traction limit.
    fn metric_maps(&self) -> Vec<ContourOverlay> {
        self.file.iter().cloned().chain(self.traction.clone()).collect()
    }

    /// Objective `o`'s map: the file's contours, the objective's own constraint boundaries
    /// (each metric and bound once, one colour each), then the traction limit.
    fn objective_map(&self, scan: &Scan, columns: &MetricColumns, o: usize) -> Vec<ContourOverlay> {
        let mut out = self.file.clone();
        let Some((nx, ny)) = self.raster else { return out };
        let mut seen = self.drawn.clone();
        let constraint_colors: [Color; 3] = [RED, [255, 105, 180], [255, 215, 0]];
        let mut k_constraint = 0;
        for (metric, value, lower) in scan.objectives[o].objective.constraints() {
            if seen.contains(&(metric, value.to_bits())) {
                continue;
            }
            seen.push((metric, value.to_bits()));
            let color = constraint_colors[k_constraint % constraint_colors.len()];
            k_constraint += 1;
            let values = columns.made(scan, metric);
            let label = format!(
                "{} {} {value} (constraint)",
                scan.metric_names.name_of(metric),
                if lower { ">=" } else { "<=" }
            );
            out.push(ContourOverlay {
                segments: contour_segments(values, nx, ny, value),
                family: label.clone(),
                label,
                color,
            });
        }
        out.extend(self.traction.clone());
        out
    }
}

/// A figure of the scan: its file name and caption, and its drawing.
pub struct Figure {
    pub image: Image,
    pub canvas: Canvas,
}

/// Every figure of a scan (heatmaps or line plots, and the Pareto plots), drawn in parallel
/// (recording only: rasterising happens in [`write_figures`]).
/// `raster_px`: the heatmaps' plot width in pixels at the output scale (grids with more
/// points are drawn from the cells the plot shows: [`reduce_to_raster`]).
pub fn figures(
    scan: &Scan,
    res: &Results,
    plane: Option<Plane>,
    refs: &[Refinement],
    fronts: &[ParetoFront],
    raster_px: usize,
) -> Vec<Figure> {
    let mut out: Vec<Figure> = match plane {
        Some(Plane::Map(cells)) => specs_of(
            scan,
            Drawn { axes: &res.axes, reduced: res.plane_reduced, stats: &res.stats },
            cells,
            refs,
            None,
            true,
            raster_px,
        )
        .into_par_iter()
        .map(|(image, spec)| Figure { image, canvas: heatmap::render(&spec).0 })
        .collect(),
        Some(Plane::Line(plane)) => line_plots(scan, &plane, refs)
            .into_par_iter()
            .map(|(image, p)| Figure { image, canvas: lines::render(&p).0 })
            .collect(),
        None => slice_specs_px(scan, res, refs, raster_px)
            .into_par_iter()
            .map(|(image, spec)| Figure { image, canvas: heatmap::render(&spec).0 })
            .collect(),
    };
    out.extend(
        pareto_plots(scan, res.cells(), fronts, refs)
            .into_iter()
            .map(|(image, s)| Figure { image, canvas: scatter::render(&s) }),
    );
    out
}

/// Write every figure as PNG (at `image_scale`) and SVG, in parallel; returns each image
/// with its PNG bytes.
pub fn write_figures(figs: Vec<Figure>, out: &Path, image_scale: f32) -> Result<Vec<(Image, Vec<u8>)>> {
    let done: Vec<Result<(Image, Vec<u8>)>> = figs
        .into_par_iter()
        .map(|f| save(&f.canvas, out, &f.image.file, image_scale).map(|png| (f.image, png)))
        .collect();
    done.into_iter().collect()
}

/// A short file-name form of an axis path (`vehicle.gear_ratios[1]` → `gear_ratios1`,
/// `motors[1].gear_ratio` → `motor1_gear_ratio`: the motor stays in the name).
fn axis_tag(p: ParamPath) -> String {
    let name = p.name();
    let motor = name.strip_prefix("motors[").and_then(|r| r.split_once(']')).map(|(k, _)| format!("motor{k}_"));
    let last = name.rsplit('.').next().unwrap_or("axis");
    motor.unwrap_or_default() + &last.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>()
}

/// The 2-D slice of an N-D grid through cell `through`, over axes `a` (x) and `b` (y): a
/// grid of its own, and its cells' numbers in the full grid.
pub fn slice_grid(grid: &Grid, a: usize, b: usize, through: usize) -> (Grid, Vec<usize>) {
    let shape = grid.grid_shape();
    let fixed = shape.indices(through);
    let mut cells = Vec::with_capacity(grid.axes[a].points * grid.axes[b].points);
    let mut idx = fixed.clone();
    for j in 0..grid.axes[b].points {
        for i in 0..grid.axes[a].points {
            idx[a] = i;
            idx[b] = j;
            cells.push(shape.cell(&idx));
        }
    }
    let slice = Grid {
        axes: vec![grid.axes[a].clone(), grid.axes[b].clone()],
        values: vec![grid.values[a].clone(), grid.values[b].clone()],
        metrics: cells.iter().map(|&c| grid.metrics[c].clone()).collect(),
        objectives: grid.objectives.iter().map(|v| cells.iter().map(|&c| v[c]).collect()).collect(),
        full_run: grid.full_run,
        traction_ratio: grid.traction_ratio.as_ref().map(|t| cells.iter().map(|&c| t[c]).collect()),
        timings: grid.timings,
    };
    (slice, cells)
}

/// The heatmaps of a scan of more than two axes: for each view (axis pair) and objective,
/// the 2-D slice through that objective's best cell, named
/// `heatmap_<objective>_<x>-<y>.png`; and the metrics on the slice through the first
/// objective's best cell, `heatmap_<metric>_<x>-<y>.png`. Paths and reference points are
/// projected onto the slice.
pub fn slice_specs(scan: &Scan, grid: &Grid, refs: &[Refinement]) -> Vec<(Image, HeatmapSpec)> {
    match Results::of_grid(scan, grid, heatmap::PLOT_PX) {
        Ok(res) => slice_specs_px(scan, &res, refs, heatmap::PLOT_PX),
        Err(_) => vec![],
    }
}

/// [`slice_specs`] for a plot `raster_px` pixels across.
fn slice_specs_px(scan: &Scan, res: &Results, refs: &[Refinement], raster_px: usize) -> Vec<(Image, HeatmapSpec)> {
    let Some(g) = scan.grid.as_ref() else { return vec![] };
    let mut out = Vec::new();
    for view in &res.slices {
        let (a, b, o, through) = (view.a, view.b, view.objective, view.through);
        let spec = &scan.objectives[o];
        let tag = format!("{}-{}", axis_tag(res.axes[a].path), axis_tag(res.axes[b].path));
        {
            let slice = &view.grid;
            let at = res.point(through);
            let fixed: Vec<String> = (0..res.axes.len())
                .filter(|&j| j != a && j != b)
                .map(|j| format!("{} = {}", res.axes[j].path.name(), crate::scan::inputs::fmt_sig(at[j], 5)))
                .collect();
            // The scan as seen on the slice: two axes, reference points and searches projected.
            let mut s2 = scan.clone();
            let mut off_slice = 0;
            if let Some(g2) = s2.grid.as_mut() {
                g2.axes = vec![g.axes[a].clone(), g.axes[b].clone()];
                // A reference point lies on the slice where each of its other coordinates
                // is nearest the slice's grid value on that axis; the others are not drawn.
                let fixed_idx = res.grid_shape().indices(through);
                let all = g2.reference_points.len();
                g2.reference_points.retain(|r| {
                    (0..res.axes.len())
                        .filter(|&j| j != a && j != b)
                        .all(|j| nearest_index(&res.values[j], r.x[j]) == fixed_idx[j])
                });
                off_slice = all - g2.reference_points.len();
                for r in &mut g2.reference_points {
                    r.x = vec![r.x[a], r.x[b]];
                }
            }
            let proj: Vec<Refinement> = refs
                .iter()
                .map(|r| {
                    let mut r = r.clone();
                    for p in &mut r.optima {
                        p.x = vec![p.x[a], p.x[b]];
                        p.path = p.path.iter().map(|q| vec![q[a], q[b]]).collect();
                    }
                    r
                })
                .collect();
            // Objective o's own map; the metrics only on the first objective's slice.
            for (mut img, mut h) in specs_of_grid(&s2, slice, &proj, Some(o), o == 0, raster_px) {
                let stem = img.file.trim_end_matches(".png").to_string();
                img.file = format!("{stem}_{tag}.png");
                let mut note = format!("slice at {} (the best cell of {})", fixed.join(", "), spec.objective.name);
                if off_slice > 0 {
                    note.push_str(&format!("; {off_slice} reference point(s) off this slice not drawn"));
                }
                h.subtitle = format!("{}; {note}", h.subtitle);
                img.caption = format!("{}; {note}", img.caption);
                out.push((img, h));
            }
        }
    }
    out
}

/// The index of the grid value nearest `x` (the first of equals).
fn nearest_index(values: &[f64], x: f64) -> usize {
    let mut best = 0;
    for (k, v) in values.iter().enumerate() {
        if (v - x).abs() < (values[best] - x).abs() {
            best = k;
        }
    }
    best
}

/// The heatmaps of a 2-D scan: every objective, then every metric that varies.
pub fn heatmap_specs(scan: &Scan, grid: &Grid, refs: &[Refinement]) -> Vec<(Image, HeatmapSpec)> {
    specs_of_grid(scan, grid, refs, None, true, heatmap::PLOT_PX)
}

/// A 2-D grid as its maps draw it: the full grid's `axes`, whether the cells drawn are
/// one per pixel (`reduced`) rather than every cell, and the reductions over every cell (the
/// colour scales and which metrics vary come from these).
#[derive(Clone, Copy)]
pub struct Drawn<'a> {
    pub axes: &'a [crate::scan::Axis],
    pub reduced: bool,
    pub stats: &'a Reductions,
}

/// [`specs_of`] of a whole 2-D grid in memory (reduced to the raster here where larger).
fn specs_of_grid(
    scan: &Scan,
    grid: &Grid,
    refs: &[Refinement],
    only: Option<usize>,
    metrics: bool,
    raster_px: usize,
) -> Vec<(Image, HeatmapSpec)> {
    let stats = Reductions::of_grid(scan, grid);
    let reduced = reduce_to_raster(grid, raster_px);
    let cells = DrawnCells::of_grid(scan, reduced.as_ref().unwrap_or(grid));
    let d = Drawn { axes: &grid.axes, reduced: reduced.is_some(), stats: &stats };
    specs_of(scan, d, cells, refs, only, metrics, raster_px)
}

/// A fraction of a raster's plot (cell centres at `(k + ½)/p`) to the fraction of the full
/// axis of `n` cells at the same place between the cells the raster shows (the identity
/// where the axis is not reduced).
fn raster_map(n: usize, px: usize, rows: bool) -> impl Fn(f64) -> f64 {
    let idx = heatmap::raster_indices(n, px, rows);
    move |f: f64| match &idx {
        None => f,
        Some(idx) => {
            let p = idx.len();
            let u = (f * p as f64 - 0.5).clamp(0.0, (p - 1) as f64);
            let k = (u.floor() as usize).min(p - 2);
            let t = u - k as f64;
            let full = idx[k] as f64 + t * (idx[k + 1] as f64 - idx[k] as f64);
            (full + 0.5) / n as f64
        }
    }
}

/// A 2-D grid with more points on an axis than the plot has pixels, reduced to the cells the
/// plot shows, one per pixel ([`heatmap::raster_indices`]: the raster is the one drawing
/// every cell gives); `None` where the grid fits. The drawing and its iso-lines come from
/// this raster (colour scales from every cell), so that a heatmap's drawing costs what its
/// pixels cost, not its cells.
pub fn reduce_to_raster(grid: &Grid, px: usize) -> Option<Grid> {
    let (nx, ny) = (grid.axes[0].points, grid.axes[1].points);
    let (ix, iy) = (heatmap::raster_indices(nx, px, false), heatmap::raster_indices(ny, px, true));
    if ix.is_none() && iy.is_none() {
        return None;
    }
    let ix = ix.unwrap_or_else(|| (0..nx).collect());
    let iy = iy.unwrap_or_else(|| (0..ny).collect());
    let cells: Vec<usize> = iy.iter().flat_map(|&j| ix.iter().map(move |&i| i + nx * j)).collect();
    let mut axes = grid.axes.clone();
    axes[0].points = ix.len();
    axes[1].points = iy.len();
    Some(Grid {
        axes,
        values: vec![ix.iter().map(|&i| grid.values[0][i]).collect(), iy.iter().map(|&j| grid.values[1][j]).collect()],
        metrics: cells.iter().map(|&c| grid.metrics[c].clone()).collect(),
        objectives: grid.objectives.iter().map(|v| cells.iter().map(|&c| v[c]).collect()).collect(),
        full_run: grid.full_run,
        traction_ratio: grid.traction_ratio.as_ref().map(|t| cells.iter().map(|&c| t[c]).collect()),
        timings: grid.timings,
    })
}

/// The heatmaps of a 2-D grid: of objective `only` (every objective where `None`), then,
/// with `metrics`, of every metric that varies.
#[allow(clippy::too_many_arguments)]
fn specs_of(
    scan: &Scan,
    drawn: Drawn<'_>,
    mut cells: DrawnCells,
    refs: &[Refinement],
    only: Option<usize>,
    metrics: bool,
    raster_px: usize,
) -> Vec<(Image, HeatmapSpec)> {
    let g = scan.grid.as_ref().expect("grid");
    let Drawn { axes, reduced, stats } = drawn;
    // Values are placed by the full grid's axes; they are drawn from the raster.
    let (xm, ym) = (axis_map(&axes[0]), axis_map(&axes[1]));
    let (xl, yl) = (axes[0].path.label().to_string(), axes[1].path.label().to_string());
    let raster = reduced.then(|| (cells.axes[0].points, cells.axes[1].points));
    // Iso-lines are found on the raster and placed where they cross the full grid (between
    // the cells the raster samples, interpolated along each axis).
    let place = |mut c: Vec<ContourOverlay>| {
        if reduced {
            let (nx, ny) = (axes[0].points, axes[1].points);
            let (ix, iy) = (raster_map(nx, raster_px, false), raster_map(ny, raster_px, true));
            for o in &mut c {
                for (a, b) in &mut o.segments {
                    for p in [a, b] {
                        *p = (ix(p.0), iy(p.1));
                    }
                }
            }
        }
        c
    };
    let plotted = if metrics { plotted_metrics_of(scan, axes, stats).0 } else { Vec::new() };
    // The metrics the maps read come as columns ([`map_metrics`]); the validity of each
    // objective from its terms' columns.
    let valid = cells.columns.made_validity(scan, cells.cells);
    let parts = ContourParts::of(scan, &cells);
    let overlays = place(parts.metric_maps());
    // Each map's values are read, and its spec built, in a task of its own.
    let objectives: Vec<usize> = (0..scan.objectives.len()).filter(|o| only.is_none_or(|k| k == *o)).collect();
    let mut specs: Vec<(String, HeatmapSpec, String)> = objectives
        .into_par_iter()
        .map(|o| {
        let spec = &scan.objectives[o];
        let name = &spec.objective.name;
        let r = refs.iter().find(|r| r.objective == o);
        let paths = r
            .map(|r| {
                r.optima.iter().map(|p| SearchPath { points: p.path.iter().map(|q| (q[0], q[1])).collect() }).collect()
            })
            .unwrap_or_default();
        let best = r.map(|r| (r.optima[r.best].x[0], r.optima[r.best].x[1]));
        let references = g
            .reference_points
            .iter()
            .filter(|p| p.objective.as_ref().is_none_or(|n| n == name))
            .map(|p| (p.label.clone(), p.x[0], p.x[1]))
            .collect();
        // With constraints: the feasible cells on the colour scale, the rest hatched over
        // the grey of no value.
        let (values, infeasible) = objective_values_of(&cells.objectives[o], &valid[o], cells.infeasible[o].clone());
        let grey_label = if infeasible.iter().any(|&b| b) {
            "not reached, or infeasible (hatched)".to_string()
        } else {
            "not reached".to_string()
        };
        let all = &stats.objectives[o].colour;
        let color_range = match reduced {
            false => spec.color_range.or_else(|| robust_range(all, spec.log_color)),
            true => spec
                .color_range
                .or_else(|| robust_range(all, spec.log_color))
                .or_else(|| Some(full_range(all, spec.log_color))),
        };
        let hatch_label = hatch_label(scan, o);
        let formula = spec.objective.formula(&scan.metric_names);
        (
            format!("heatmap_{name}.png"),
            HeatmapSpec {
                title: format!("{name} - {}", scan.name),
                subtitle: format!("J = {formula}"),
                x_label: xl.clone(),
                y_label: yl.clone(),
                bar_label: format!("{name} [{}]", spec.objective.unit(&scan.metric_names).unwrap_or("-")),
                x: xm,
                y: ym,
                values,
                log_color: spec.log_color,
                contours: place(parts.objective_map(scan, &cells.columns, o)),
                paths,
                best,
                references,
                dots: vec![],
                grey_label,
                color_range,
                infeasible,
                hatch_label,
                raster,
            },
            format!("Objective {name}: J = {formula}; Nelder-Mead paths from the best distinct cells, the overall best (star) and reference points"),
        )
        })
        .collect();
    // The iso-lines and the objectives' maps are made: each metric map takes its column.
    let taken: Vec<Vec<Option<f64>>> = plotted.iter().map(|(_, id)| cells.columns.take_made(scan, *id)).collect();
    specs.par_extend(plotted.into_par_iter().zip(taken).map(|((name, id), mut values)| {
        // Engineering units for people (km/h, kW); the iso-lines are computed in SI.
        let (label, scale) = scan.metric_names.display_of(id);
        values.iter_mut().flatten().for_each(|v| *v *= scale);
        let color_range = reduced.then(|| {
            let k = scan.metric_names.entries.iter().position(|e| e.1 == id).unwrap_or(0);
            let span = stats.metrics[k];
            let ends = if span.n > 0 { [Some(span.lo * scale), Some(span.hi * scale)] } else { [None, None] };
            heatmap::color_range(&ends, false)
        });
        (
            format!("heatmap_{name}.png"),
            HeatmapSpec {
                title: format!("{label} - {}", scan.name),
                subtitle: format!("{name}, per cell"),
                x_label: xl.clone(),
                y_label: yl.clone(),
                bar_label: label.clone(),
                x: xm,
                y: ym,
                values,
                log_color: false,
                contours: overlays.clone(),
                paths: vec![],
                best: None,
                references: vec![],
                infeasible: vec![],
                hatch_label: String::new(),
                dots: vec![],
                grey_label: "not reached".into(),
                color_range,
                raster,
            },
            format!("Metric {name}: {label}"),
        )
    }));
    specs.into_iter().map(|(file, spec, caption)| (Image { file, caption }, spec)).collect()
}

/// The line plots of a 1-D scan: every objective, then every metric that varies.
pub fn line_plots(scan: &Scan, grid: &Grid, refs: &[Refinement]) -> Vec<(Image, LinePlot)> {
    let g = scan.grid.as_ref().expect("grid");
    let x = &grid.values[0];
    let xl = grid.axes[0].path.label().to_string();
    let refv: Vec<(f64, String, Color)> =
        g.reference_points.iter().map(|p| (p.x[0], p.label.clone(), MAGENTA)).collect();
    let mut plots: Vec<(String, LinePlot, String)> = Vec::new();
    for (o, spec) in scan.objectives.iter().enumerate() {
        let name = &spec.objective.name;
        let pts =
            (0..x.len()).map(|c| (x[c], grid.objective_valid(scan, o, c).then_some(grid.objectives[o][c]))).collect();
        let r = refs.iter().find(|r| r.objective == o);
        let markers = r
            .map(|r| {
                r.optima
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        (p.x[0], p.objective, if k == r.best { format!("best {:.3}", p.x[0]) } else { String::new() })
                    })
                    .collect()
            })
            .unwrap_or_default();
        let mut vlines: Vec<(f64, String, Color)> = refv
            .iter()
            .filter(|v| {
                g.reference_points.iter().any(|p| p.label == v.1 && p.objective.as_ref().is_none_or(|n| n == name))
            })
            .cloned()
            .collect();
        if let Some(r) = r {
            vlines.push((r.optima[r.best].x[0], "optimum".into(), RED));
        }
        let formula = spec.objective.formula(&scan.metric_names);
        plots.push((
            format!("line_{name}.png"),
            LinePlot {
                title: format!("{name} - {}", scan.name),
                subtitle: format!("J = {formula}"),
                legend: vec![],
                x_label: xl.clone(),
                panels: vec![Panel {
                    y_label: format!("{name} [{}]", spec.objective.unit(&scan.metric_names).unwrap_or("-")),
                    series: vec![Series { points: pts, color: [31, 119, 180] }],
                    vlines,
                    markers,
                }],
            },
            format!("Objective {name} along {}: J = {formula}", grid.axes[0].path.name()),
        ));
    }
    let (metrics, _) = plotted_metrics(scan, grid);
    for (name, id) in metrics {
        let (label, scale) = scan.metric_names.display_of(id);
        let pts = (0..x.len()).map(|c| (x[c], grid.metric(c, id).map(|v| v * scale))).collect();
        plots.push((
            format!("line_{name}.png"),
            LinePlot {
                title: format!("{label} - {}", scan.name),
                subtitle: name.clone(),
                legend: vec![],
                x_label: xl.clone(),
                panels: vec![Panel {
                    y_label: label.clone(),
                    series: vec![Series { points: pts, color: [31, 119, 180] }],
                    vlines: refv.clone(),
                    markers: vec![],
                }],
            },
            format!("Metric {name}: {label}"),
        ));
    }
    plots.into_iter().map(|(file, p, caption)| (Image { file, caption }, p)).collect()
}

/// A plot of each Pareto front: every cell, the front, and the refined optima.
pub fn pareto_plots(scan: &Scan, cells: usize, fronts: &[ParetoFront], refs: &[Refinement]) -> Vec<(Image, Scatter)> {
    let mut out = Vec::new();
    for f in fronts {
        let (pair, na, nb, front) = (&f.pair, &f.name_a, &f.name_b, &f.front);
        let base = f.base();
        let ((la, sa), (lb, sb)) = (scan.metric_names.display_of(pair.a.0), scan.metric_names.display_of(pair.b.0));
        let markers = refs
            .iter()
            .map(|r| {
                let o = r.best();
                (
                    o.metrics.value(pair.a.0).unwrap_or(f64::NAN) * sa,
                    o.metrics.value(pair.b.0).unwrap_or(f64::NAN) * sb,
                    scan.objectives[r.objective].objective.name.clone(),
                )
            })
            .collect();
        let sc = Scatter {
            title: format!("Pareto front {na} vs {nb} - {}", scan.name),
            subtitle: format!(
                "{} {na}, {} {nb}; {} non-dominated of {} cells{}",
                if pair.a.1 { "max" } else { "min" },
                if pair.b.1 { "max" } else { "min" },
                front.len(),
                cells,
                pair.subject_to.map_or(String::new(), |o| format!(
                    ", among those meeting {}'s constraints",
                    scan.objectives[o].objective.name
                ))
            ),
            x_label: la,
            y_label: lb,
            cloud: f.cloud.iter().map(|(a, b)| (a.unwrap_or(f64::NAN) * sa, b.unwrap_or(f64::NAN) * sb)).collect(),
            front: front.iter().map(|p| (p.a * sa, p.b * sb)).collect(),
            markers,
            overlay: vec![],
        };
        let image = Image {
            file: format!("{base}.png"),
            caption: format!("Pareto front of {na} vs {nb} ({} cells, data in {base}.csv)", front.len()),
        };
        out.push((image, sc));
    }
    out
}
