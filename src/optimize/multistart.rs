//! Multi-start refinement seeds: the best distinct cells of a grid.
//!
//! Cells are ranked by value; a cell is a seed if it is a local minimum of the grid (no
//! better neighbour among its 8, or 2 in 1-D) — so cells in the basin of a better cell count
//! once. If fewer than `k` local minima exist, the best remaining cells at least `r` cells
//! (Chebyshev distance, r = max(2, n/20)) from every seed fill the list.

use crate::grid::GridShape;

/// Up to `k` seed cells of `values` (grid of `shape`, cell `ix + nx * iy`); cells with
/// `valid[c] == false` are never seeds.
pub fn select_starts(values: &[f64], valid: &[bool], shape: &[usize], k: usize) -> Vec<usize> {
    let mut order: Vec<(f64, usize)> =
        (0..values.len()).filter(|&c| valid[c] && values[c].is_finite()).map(|c| (values[c], c)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    select_starts_among(&order, |c| valid[c].then_some(values[c]), shape, k)
}

/// The neighbours a seed must not be worse than: every cell around it (3^N − 1) up to
/// three axes; beyond, the 2N cells along the axes (3^6 − 1 = 728 per cell would make
/// seeding a scan of its own).
pub struct Neighbours {
    shape: GridShape,
    /// Cells between neighbours along each axis.
    strides: Vec<usize>,
    offsets: Vec<Vec<i64>>,
}

/// Axes whose indices [`Neighbours::of`] holds on the stack (a scan has at most 6).
const INLINE_AXES: usize = 8;

impl Neighbours {
    pub fn new(shape: &[usize]) -> Self {
        let n_ax = shape.len();
        let offsets: Vec<Vec<i64>> = if n_ax <= 3 {
            (0..3usize.pow(n_ax as u32))
                .map(|m| (0..n_ax).map(|j| (m / 3usize.pow(j as u32) % 3) as i64 - 1).collect::<Vec<i64>>())
                .filter(|o| o.iter().any(|&d| d != 0))
                .collect()
        } else {
            (0..n_ax)
                .flat_map(|j| [-1i64, 1].map(|d| (0..n_ax).map(|i| if i == j { d } else { 0 }).collect::<Vec<i64>>()))
                .collect()
        };
        let strides = shape.iter().scan(1, |s, &n| Some(std::mem::replace(s, *s * n))).collect();
        Neighbours { shape: GridShape::new(shape), strides, offsets }
    }

    /// The neighbours of cell `c` inside the grid. Without allocating (up to
    /// [`INLINE_AXES`] axes): seeding asks this of every candidate cell.
    pub fn of(&self, c: usize) -> impl Iterator<Item = usize> + '_ {
        let dims = &self.shape.dims;
        let mut inline = [0usize; INLINE_AXES];
        let heap = if dims.len() > INLINE_AXES {
            self.shape.indices(c)
        } else {
            let mut rest = c;
            for (i, &n) in inline.iter_mut().zip(dims) {
                *i = rest % n;
                rest /= n;
            }
            Vec::new()
        };
        self.offsets.iter().filter_map(move |off| {
            let idx = if dims.len() > INLINE_AXES { &heap[..] } else { &inline[..dims.len()] };
            let mut cell = c as i64;
            for j in 0..dims.len() {
                let u = idx[j] as i64 + off[j];
                if u < 0 || u >= dims[j] as i64 {
                    return None;
                }
                cell += off[j] * self.strides[j] as i64;
            }
            Some(cell as usize)
        })
    }
}

/// [`select_starts`] among `order`, the best valid cells as `(value, cell)` ascending (all
/// of them, or the best of them: then the seeds are the local minima among these, filled
/// from these). `value_of(c)` is the value of any cell, `None` where it is not valid.
pub fn select_starts_among(
    order: &[(f64, usize)],
    value_of: impl Fn(usize) -> Option<f64>,
    shape: &[usize],
    k: usize,
) -> Vec<usize> {
    let grid = GridShape::new(shape);
    let nbs = Neighbours::new(shape);
    let is_local_min = |v: f64, c: usize| nbs.of(c).all(|o| !value_of(o).is_some_and(|w| w < v || (w == v && o < c)));
    let mut seeds: Vec<usize> = order.iter().filter(|&&(v, c)| is_local_min(v, c)).map(|p| p.1).take(k).collect();
    let r = 2.max(shape.iter().copied().max().unwrap_or(1) as i64 / 20);
    // Chebyshev distance at least `r`, axis by axis (no index lists made per pair).
    let far = |a: usize, b: usize| {
        let (mut a, mut b) = (a, b);
        grid.dims.iter().any(|&n| {
            let d = (a % n) as i64 - (b % n) as i64;
            (a, b) = (a / n, b / n);
            d.abs() >= r
        })
    };
    for &(_, c) in order {
        if seeds.len() >= k {
            break;
        }
        if seeds.iter().all(|&s| far(s, c)) {
            seeds.push(c);
        }
    }
    seeds
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_basins_give_two_seeds_not_neighbours() {
        // 1-D: minima at 2 (value 0) and 8 (value 1); neighbours of 2 are not seeds.
        let v = [5.0, 2.0, 0.0, 0.5, 3.0, 4.0, 3.0, 2.0, 1.0, 2.0];
        let s = select_starts(&v, &[true; 10], &[10], 2);
        assert_eq!(s, vec![2, 8]);
        // Asking for more fills with distant cells only (r = 2): 0 is the best left ≥ 2 away.
        let s = select_starts(&v, &[true; 10], &[10], 3);
        assert_eq!(s.len(), 3);
        assert!(!s.contains(&3) && !s.contains(&1));
    }

    #[test]
    fn invalid_cells_are_skipped_in_2d() {
        // 3 x 3, the best value is invalid.
        let v = [0.0, 5.0, 5.0, 5.0, 4.0, 5.0, 5.0, 5.0, 1.0];
        let mut ok = [true; 9];
        ok[0] = false;
        let s = select_starts(&v, &ok, &[3, 3], 1);
        assert_eq!(s, vec![8]);
    }

    #[test]
    fn four_axes_find_both_basins() {
        // 5^4 cells, minima at (1,1,1,1) (value 0) and (4,3,2,0) (value 1).
        let shape = [5, 5, 5, 5];
        let g = GridShape::new(&shape);
        let v: Vec<f64> = (0..g.cells())
            .map(|c| {
                let i = g.indices(c);
                let d = |p: [usize; 4]| i.iter().zip(p).map(|(a, b)| (*a as f64 - b as f64).powi(2)).sum::<f64>();
                d([1, 1, 1, 1]).min(1.0 + d([4, 3, 2, 0]))
            })
            .collect();
        let s = select_starts(&v, &vec![true; v.len()], &shape, 2);
        assert_eq!(s, vec![g.cell(&[1, 1, 1, 1]), g.cell(&[4, 3, 2, 0])]);
    }
}
