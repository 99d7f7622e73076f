//! Grid arithmetic shared by the scan, the multi-start seeding and the plots: the value of
//! an axis point, and the mapping between a cell number and its axis indices. Axis 0 varies
//! fastest: cell `c` of a grid of shape `[n0, n1]` has indices `(c % n0, c / n0)`.

use serde::{Deserialize, Serialize};

/// How the points of an axis are spread between its ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Spacing {
    Linear,
    Log,
}

/// Point `j` of `n` on an axis from `min` to `max` (both ends included; `n == 1`: `min`).
pub fn axis_value(min: f64, max: f64, n: usize, j: usize, spacing: Spacing) -> f64 {
    let f = if n == 1 { 0.0 } else { j as f64 / (n - 1) as f64 };
    match spacing {
        Spacing::Linear => min + f * (max - min),
        Spacing::Log => (min.ln() + f * (max.ln() - min.ln())).exp(),
    }
}

/// The shape of a grid: points per axis, axis 0 fastest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridShape {
    pub dims: Vec<usize>,
}

impl GridShape {
    pub fn new(dims: &[usize]) -> Self {
        GridShape { dims: dims.to_vec() }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.dims.iter().product()
    }

    /// Axis indices of cell `c`.
    pub fn indices(&self, c: usize) -> Vec<usize> {
        let mut rest = c;
        self.dims
            .iter()
            .map(|&n| {
                let i = rest % n;
                rest /= n;
                i
            })
            .collect()
    }

    /// Cell of the axis indices `idx`.
    pub fn cell(&self, idx: &[usize]) -> usize {
        idx.iter().zip(&self.dims).rev().fold(0, |acc, (&i, &n)| acc * n + i)
    }

    /// `(x, y)` indices of cell `c` on a 1-D (y = 0) or 2-D grid.
    pub fn xy(&self, c: usize) -> (usize, usize) {
        let nx = self.dims[0];
        (c % nx, c / nx)
    }

    /// Points along x and y (y = 1 for a 1-D grid).
    pub fn nx_ny(&self) -> (usize, usize) {
        (self.dims[0], self.dims.get(1).copied().unwrap_or(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_indices_round_trip() {
        let g = GridShape::new(&[3, 4, 2]);
        assert_eq!(g.cells(), 24);
        for c in 0..24 {
            assert_eq!(g.cell(&g.indices(c)), c);
        }
        assert_eq!(g.indices(5), vec![2, 1, 0]);
        assert_eq!(GridShape::new(&[5, 2]).xy(7), (2, 1));
    }

    #[test]
    fn axis_ends_are_exact() {
        assert_eq!(axis_value(4.0, 16.0, 7, 0, Spacing::Linear), 4.0);
        assert_eq!(axis_value(4.0, 16.0, 7, 6, Spacing::Linear), 16.0);
        assert!((axis_value(1.0, 100.0, 3, 1, Spacing::Log) - 10.0).abs() < 1e-12);
    }
}
