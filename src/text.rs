//! Small text helpers: the "did you mean" of a misspelt name (input checks), and the fast
//! writing of numbers into tables (`grid.csv`).

/// Edit distance (Levenshtein) between two short ASCII names.
fn distance(a: &str, b: &str) -> usize {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + (ca != cb) as usize).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// The candidate `name` most likely meant: one that starts with it (an abbreviation of at
/// least 4 characters), or the nearest within a third of its length (at least 1 edit);
/// case is ignored. `None` where nothing is close.
pub fn did_you_mean<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let lower = name.to_ascii_lowercase();
    let mut best: Option<(usize, &'a str)> = None;
    for c in candidates {
        let cl = c.to_ascii_lowercase();
        let d = if lower.len() >= 4 && cl.starts_with(&lower) { 0 } else { distance(&lower, &cl) };
        if d <= (lower.len() / 3).max(1) && best.is_none_or(|(b, _)| d < b) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// Append `v` to `buf` exactly as `write!(buf, "{v}")` writes it (std's `Display`: the
/// shortest digits that read back as `v`, positional, no exponent, `-0`, `NaN`, `inf`), at
/// a fraction of the cost: the digits come from `zmij` (Schubfach, shortest round trip,
/// as std's), laid out here. `grid.csv` writes millions of numbers, and std's formatter
/// was a tenth of the Mini scan's time.
#[inline]
pub fn push_f64(buf: &mut Vec<u8>, v: f64) {
    if !v.is_finite() {
        buf.extend_from_slice(if v.is_nan() {
            b"NaN"
        } else if v > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return;
    }
    let a = v.abs();
    // Whole numbers below 2^53 are their own shortest digits: std writes the integer.
    if a < 9e15 && v != 0.0 && v.fract() == 0.0 {
        use std::io::Write;
        let _ = write!(buf, "{}", v as i64);
        return;
    }
    let mut b = zmij::Buffer::new();
    let s = b.format_finite(v).as_bytes();
    // Most numbers: zmij writes those from 1e-5 to 1e16 positionally as std does, but for
    // the ".0" it keeps on whole numbers (the range is narrowed here, so that no rounding
    // at its ends matters); and they have too many binary digits to be a tie (below).
    if (2e-5..1e15).contains(&a) && !few_binary_digits(v) {
        buf.extend_from_slice(s.strip_suffix(b".0").unwrap_or(s));
        return;
    }
    lay_out(buf, v, s);
}

/// [`push_f64`] of a number zmij writes with an exponent, or that may be a tie: its digits
/// `s` (zmij's text) laid out positionally.
#[inline(never)]
fn lay_out(buf: &mut Vec<u8>, v: f64, s: &[u8]) {
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    // Mantissa digits and the decimal exponent of their first digit's place.
    let (mant, exp) = match s.iter().position(|&c| c == b'e') {
        Some(e) => (&s[..e], parse_exp(&s[e + 1..])),
        None => (s, 0),
    };
    let mut digits = [0u8; 24];
    let mut n = 0;
    let mut point = mant.len() as i32;
    for (k, &c) in mant.iter().enumerate() {
        if c == b'.' {
            point = k as i32;
        } else {
            digits[n] = c;
            n += 1;
        }
    }
    // Strip leading zeros ("0.001"), moving the point with them, and trailing zeros after
    // the point ("1.0"): what remains is the significant digits.
    let mut lead = 0;
    while lead + 1 < n && digits[lead] == b'0' {
        lead += 1;
    }
    let mut end = n;
    while end > lead + 1 && digits[end - 1] == b'0' {
        end -= 1;
    }
    let sig = &digits[lead..end];
    let point = point - lead as i32 + exp;
    // Where `v` lies exactly halfway between two shortest candidates, zmij rounds to the
    // even digit and std up: std writes those (rare: a value of few binary digits).
    if sig != b"0" && !not_a_tie(v.abs(), sig, point) {
        use std::io::Write;
        let _ = write!(buf, "{v}");
        return;
    }
    if neg {
        buf.push(b'-');
    }
    if sig == b"0" {
        buf.push(b'0');
    } else if point <= 0 {
        buf.extend_from_slice(b"0.");
        buf.extend(std::iter::repeat_n(b'0', (-point) as usize));
        buf.extend_from_slice(sig);
    } else if point as usize >= sig.len() {
        buf.extend_from_slice(sig);
        buf.extend(std::iter::repeat_n(b'0', point as usize - sig.len()));
    } else {
        let p = point as usize;
        buf.extend_from_slice(&sig[..p]);
        buf.push(b'.');
        buf.extend_from_slice(&sig[p..]);
    }
}

/// Whether `v` (finite) has fewer than 26 binary digits after the point. With 26 or more
/// (m odd × 2^-26 or finer), the exact decimal significand m × 5^26… has 19 digits or more,
/// and a midpoint between two shortest candidates has at most 18: such a `v` is no tie.
#[inline]
fn few_binary_digits(v: f64) -> bool {
    let (m, e) = binary(v);
    m == 0 || e + (m.trailing_zeros() as i32) >= -25
}

/// `|v| = m × 2^e` exactly (`v` finite; subnormals included).
#[inline]
fn binary(v: f64) -> (u64, i32) {
    let bits = v.to_bits();
    let (frac, biased) = (bits & ((1u64 << 52) - 1), ((bits >> 52) & 0x7ff) as i32);
    if biased == 0 { (frac, -1074) } else { (frac | 1 << 52, biased - 1075) }
}

/// Whether `v` (positive, finite) is certainly not exactly halfway between the digits `sig`
/// (whose first digit is at the decimal place `point`: `0.sig × 10^point`) and the next
/// `sig` up; `false` where it is, or where the exact check would not fit in 128 bits.
fn not_a_tie(v: f64, sig: &[u8], point: i32) -> bool {
    let (m, e) = binary(v);
    let m = m as u128;
    if !few_binary_digits(v) {
        return true;
    }
    if sig.len() > 17 {
        return false;
    }
    // The midpoint: d × 10^k, with d the digits and a 5 after them.
    let d = sig.iter().fold(0u128, |a, &c| a * 10 + (c - b'0') as u128) * 10 + 5;
    let k = point - sig.len() as i32 - 1;
    if k >= 0 {
        // Both sides integers: m × 2^e against d × 10^k (< 10^38 for k ≤ 20).
        if k > 20 {
            return false;
        }
        let rhs = d * 10u128.pow(k as u32);
        if e >= 0 {
            e <= 74 && m << e != rhs
        } else {
            let r = -e;
            r < 64 && (m & ((1u128 << r) - 1) != 0 || m >> r != rhs)
        }
    } else {
        // m × 5^j × 2^(j+e) against d, with j = −k (m × 5^j < 2^116 for j ≤ 27).
        let j = -k;
        if j > 27 {
            return false;
        }
        let t = m * 5u128.pow(j as u32);
        let s = j + e;
        if s >= 0 {
            s <= 10 && t << s != d
        } else {
            let r = -s;
            r >= 128 || t & ((1u128 << r) - 1) != 0 || t >> r != d
        }
    }
}

/// The exponent after an `e` (`+20`, `-7`, `5`).
fn parse_exp(s: &[u8]) -> i32 {
    let (sign, d) = match s.split_first() {
        Some((b'-', d)) => (-1, d),
        Some((b'+', d)) => (1, d),
        _ => (1, s),
    };
    sign * d.iter().fold(0i32, |a, &c| a * 10 + (c - b'0') as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_typos_and_abbreviations() {
        let keys = ["drag_coefficient", "frontal_area_m2", "body_mass_kg", "rotating_mass_kg"];
        assert_eq!(did_you_mean("drag_coef", keys), Some("drag_coefficient"));
        assert_eq!(did_you_mean("body_mas_kg", keys), Some("body_mass_kg"));
        assert_eq!(did_you_mean("frontal_aera_m2", keys), Some("frontal_area_m2"));
        assert_eq!(did_you_mean("colour", keys), None);
        assert_eq!(did_you_mean("WLTC3b", ["wltc3b", "udds", "hwfet", "us06"]), Some("wltc3b"));
        assert_eq!(did_you_mean("hwfett", ["wltc3b", "udds", "hwfet", "us06"]), Some("hwfet"));
        assert_eq!(distance("kitten", "sitting"), 3);
    }

    fn same_as_std(v: f64) {
        let mut a = Vec::new();
        super::push_f64(&mut a, v);
        assert_eq!(String::from_utf8(a).unwrap(), format!("{v}"), "bits {:#x}", v.to_bits());
    }

    #[test]
    fn push_f64_writes_what_display_writes() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.5,
            10.0,
            100.0,
            1e15,
            1e16,
            1e17,
            1e21,
            1e22,
            1e23,
            1e300,
            1e308,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            5e-324,
            1e-7,
            1.5e-7,
            123.456,
            f64::from_bits(1e23f64.to_bits() - 1),
            0.30000000000000004,
            2.0f64.powi(53),
            2.0f64.powi(63),
            4.35,
            1234567.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::EPSILON,
            f64::from_bits(0x42d5_ea58_d816_0528),
            0.125,
            2.5,
            1e23 + 2.0f64.powi(24),
        ] {
            same_as_std(v);
        }
        // Random bit patterns (every exponent), and values of the sizes a grid holds
        // (a uniform mantissa times a power of ten), 2 million of each.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..2_000_000 {
            same_as_std(f64::from_bits(next()));
            let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let e = (next() % 40) as i32 - 20;
            same_as_std(u * 10f64.powi(e));
            same_as_std((u * 1e6).round() / 1e3);
            // Few binary digits: where the exact value can fall halfway between two
            // shortest candidates.
            let few = (next() >> (next() % 64)) as f64 * 2f64.powi((next() % 140) as i32 - 70);
            same_as_std(few);
            same_as_std(-few);
            // Whole numbers, up to and past 2^53.
            let whole = (next() >> (next() % 64)) as f64;
            same_as_std(whole);
            same_as_std(-whole.trunc());
        }
    }
}
