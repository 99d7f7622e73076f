//! The cells a 2-D grid's figures draw, as stage 3a gathers them from the stream of chunks
//! ([`DrawnCells`]), and which metrics they may read ([`map_metrics`]); the figures and the
//! report only read them.

use super::Scan;
use super::evaluate::{Grid, MetricColumns};
use crate::metrics::{MetricId, Metrics};
use crate::model::params::ParamPath;

/// The cells whose `metrics` fail one of objective `o`'s constraints (empty where it has
/// none).
pub fn infeasible_cells(scan: &Scan, o: usize, metrics: &[Metrics]) -> Vec<bool> {
    let obj = &scan.objectives[o].objective;
    if obj.constraints().is_empty() {
        return vec![];
    }
    metrics.iter().map(|m| !obj.feasible(m, &scan.settings)).collect()
}

/// Whether metric `id` is an axis of the grid (the gear ratio or the peak torque), which a
/// map of its own would only repeat.
pub(crate) fn duplicates_an_axis(id: MetricId, axes: &[crate::scan::Axis]) -> bool {
    matches!(id, MetricId::GearRatio)
        && axes.iter().any(|a| matches!(a.path, ParamPath::GearRatio | ParamPath::GearRatio0))
        || matches!(id, MetricId::MaxTorque) && axes.iter().any(|a| a.path == ParamPath::MaxTorque)
}

/// Every metric a 2-D grid's maps over `axes` may read: each the file's map choice draws
/// (which of them vary is known only from the reductions over every cell), each contour's,
/// and each objective's terms (constraints among them).
pub fn map_metrics(scan: &Scan, axes: &[crate::scan::Axis]) -> Vec<MetricId> {
    let choice = scan.grid.as_ref().map(|g| g.maps.clone()).unwrap_or_default();
    let mut ids: Vec<MetricId> = scan
        .metric_names
        .entries
        .iter()
        .map(|e| e.1)
        .filter(|&id| !duplicates_an_axis(id, axes) && choice.draws(id))
        .collect();
    ids.extend(scan.grid.iter().flat_map(|g| g.contours.iter().map(|c| c.metric)));
    ids.extend(scan.objectives.iter().flat_map(|o| o.objective.terms.iter().map(|t| t.metric)));
    ids
}

/// The cells a 2-D grid's maps draw, as the maps read them: the columns of
/// [`map_metrics`] (as published), each objective's values and infeasible cells, and the
/// traction ratio, without each cell's whole metrics. A scan gathers its plane this way from
/// the stream of chunks ([`crate::scan::stream`]); [`DrawnCells::of_grid`] makes it of a
/// grid in memory.
pub struct DrawnCells {
    /// The drawn cells' axes (the raster's where the grid is reduced to it).
    pub axes: Vec<crate::scan::Axis>,
    pub cells: usize,
    pub columns: MetricColumns,
    /// `objectives[o][c]`, as [`Grid::objectives`].
    pub objectives: Vec<Vec<f64>>,
    /// Per objective, its [`infeasible_cells`].
    pub infeasible: Vec<Vec<bool>>,
    pub traction_ratio: Option<Vec<f64>>,
}

impl DrawnCells {
    /// The drawn cells of `grid`, every one of its cells.
    pub fn of_grid(scan: &Scan, grid: &Grid) -> DrawnCells {
        let wanted = map_metrics(scan, &grid.axes);
        DrawnCells {
            axes: grid.axes.clone(),
            cells: grid.cells(),
            columns: MetricColumns::of_wanted(scan, &grid.metrics, Some(grid.full_run), Some(&wanted)),
            objectives: grid.objectives.clone(),
            infeasible: (0..scan.objectives.len()).map(|o| infeasible_cells(scan, o, &grid.metrics)).collect(),
            traction_ratio: grid.traction_ratio.clone(),
        }
    }
}

/// Largest number of cells per axis the interactive maps carry.
pub const MAX_MAP_CELLS_PER_AXIS: usize = 160;

/// Indices of an axis of `n` points to carry: all, or every k-th (the last one included).
pub fn sample_axis(n: usize) -> Vec<usize> {
    if n <= MAX_MAP_CELLS_PER_AXIS {
        return (0..n).collect();
    }
    let step = n.div_ceil(MAX_MAP_CELLS_PER_AXIS);
    let mut v: Vec<usize> = (0..n).step_by(step).collect();
    if v.last() != Some(&(n - 1)) {
        v.push(n - 1);
    }
    v
}
