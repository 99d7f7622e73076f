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
    let grid = GridShape::new(shape);
    let (nx, ny) = grid.nx_ny();
    let mut order: Vec<usize> = (0..values.len()).filter(|&c| valid[c] && values[c].is_finite()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
    let xy = |c: usize| {
        let (x, y) = grid.xy(c);
        (x as i64, y as i64)
    };
    let is_local_min = |c: usize| {
        let (x, y) = xy(c);
        for dy in -1..=1i64 {
            for dx in -1..=1i64 {
                let (u, v) = (x + dx, y + dy);
                if (dx, dy) == (0, 0) || u < 0 || v < 0 || u >= nx as i64 || v >= ny as i64 {
                    continue;
                }
                let o = grid.cell(&[u as usize, v as usize]);
                if valid[o] && (values[o] < values[c] || (values[o] == values[c] && o < c)) {
                    return false;
                }
            }
        }
        true
    };
    let mut seeds: Vec<usize> = order.iter().copied().filter(|&c| is_local_min(c)).take(k).collect();
    let r = 2.max(nx.max(ny) as i64 / 20);
    for &c in &order {
        if seeds.len() >= k {
            break;
        }
        let (x, y) = xy(c);
        if seeds.iter().all(|&s| {
            let (u, v) = xy(s);
            (u - x).abs().max((v - y).abs()) >= r
        }) {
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
}
