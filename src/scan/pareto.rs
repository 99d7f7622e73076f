//! Pareto front of two competing metrics over grid cells (both minimised; a maximised
//! metric is negated by the caller).

/// Indices of the non-dominated points: no other point is ≤ in both and < in one.
/// O(n log n): sort by (a, b), sweep keeping the running minimum of b. The points are sorted
/// with their indices, not through them (an index sort reads a point at random for every
/// comparison: most of a chunk's reductions went there); ties keep index order.
pub fn front(points: &[(f64, f64)]) -> Vec<usize> {
    // Sorted as integers in the values' total order (`f64::total_cmp`): plain integer
    // comparisons, about half the time of the comparator.
    let mut sorted: Vec<(u64, u64, usize)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.0.is_finite() && p.1.is_finite())
        .map(|(i, &(a, b))| (total_key(a), total_key(b), i))
        .collect();
    sorted.sort_unstable();
    let mut out = Vec::new();
    let (mut min_b, mut min_b_a) = (f64::INFINITY, f64::INFINITY);
    for (a, b, i) in sorted {
        let (a, b) = (from_total_key(a), from_total_key(b));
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

/// An integer whose order is [`f64::total_cmp`]'s: the sign bit set for positive values,
/// every bit flipped for negative ones.
pub fn total_key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 { !b } else { b | (1 << 63) }
}

/// The value of a [`total_key`], bit for bit.
pub fn from_total_key(k: u64) -> f64 {
    f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k })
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

    /// The keys order as `total_cmp` does and give every value back, bit for bit.
    #[test]
    fn total_keys_keep_the_order_and_the_bits() {
        let xs = [
            f64::NEG_INFINITY,
            -1e300,
            -1.5,
            -f64::MIN_POSITIVE,
            -0.0,
            0.0,
            f64::MIN_POSITIVE,
            1.0,
            1e300,
            f64::INFINITY,
            f64::NAN,
            -f64::NAN,
        ];
        for &a in &xs {
            assert_eq!(from_total_key(total_key(a)).to_bits(), a.to_bits());
            for &b in &xs {
                assert_eq!(total_key(a).cmp(&total_key(b)), a.total_cmp(&b), "{a} vs {b}");
            }
        }
    }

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
