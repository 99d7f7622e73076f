//! Pareto front of two competing metrics over grid cells (both minimised; a maximised
//! metric is negated by the caller).

/// Indices of the non-dominated points: no other point is ≤ in both and < in one.
/// O(n log n): sort by (a, b), sweep keeping the running minimum of b. The points are sorted
/// with their indices, not through them (an index sort reads a point at random for every
/// comparison: most of a chunk's reductions went there); ties keep index order.
pub fn front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut sorted: Vec<(f64, f64, usize)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.0.is_finite() && p.1.is_finite())
        .map(|(i, &(a, b))| (a, b, i))
        .collect();
    sorted.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)).then(x.2.cmp(&y.2)));
    let mut out = Vec::new();
    let (mut min_b, mut min_b_a) = (f64::INFINITY, f64::INFINITY);
    for (a, b, i) in sorted {
        let dominated = min_b < b || (min_b == b && min_b_a < a);
        if !dominated {
            out.push(i);
        }
        if b < min_b {
            min_b = b;
            min_b_a = a;
        }
    }
    out.sort_unstable();
    out
}

/// The O(n²) definition, for tests.
pub fn front_brute_force(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (a, b) = points[i];
            a.is_finite()
                && b.is_finite()
                && !points.iter().any(|&(c, d)| c.is_finite() && d.is_finite() && c <= a && d <= b && (c < a || d < b))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force_on_a_synthetic_grid_with_ties() {
        // A 40 x 40 grid of (t100-like, power-like) values with many ties and duplicates.
        let mut pts = Vec::new();
        let mut x: u64 = 12345;
        for _ in 0..1600 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let a = ((x >> 33) % 50) as f64 / 7.0;
            let b = ((x >> 13) % 40) as f64 + 100.0 / (1.0 + a);
            pts.push((a, b.round()));
        }
        pts.push((f64::NAN, 0.0));
        pts.push(pts[10]);
        assert_eq!(front(&pts), front_brute_force(&pts));
        assert!(!front(&pts).is_empty());
    }
}
