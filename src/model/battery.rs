//! The battery's circuit (docs/model.md, section 7): an open-circuit voltage against state
//! of charge (a table, or a constant nominal voltage) behind an internal resistance.
//!
//! Per interval the terminals must deliver `P_t` (motor + auxiliaries). With open-circuit
//! voltage `U` and resistance `R` the current solves `U I − R I² = P_t`:
//! `I = 2 P_t / (U + √(U² − 4 R P_t))` (the root that tends to `P_t/U` as `R → 0`, stable
//! for charging too), the chemical power is `U I = P_t + R I²` and the terminal voltage
//! `U − R I`. Past the most the circuit can deliver, `U²/(4R)`, the interval is held at
//! that power and counted as missed. The state of charge is a charge count:
//! `SOC = 1 − Q_drawn / Q_usable`, with `Q_usable = E_usable / Ū` where `Ū` is the mean
//! open-circuit voltage over the window, so that the usable energy at zero current is
//! exactly `E_usable`.

/// An open-circuit voltage table [V] against state of charge (0–1), as read from CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct OcvTable {
    /// States of charge, strictly increasing, within [0, 1], at least 2.
    pub soc: Vec<f64>,
    /// Open-circuit voltage at each [V], positive.
    pub voltage_v: Vec<f64>,
}

/// What is wrong with an OCV file; the caller adds the file's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OcvError {
    #[error(
        "line {line}: expected a header naming soc or soc_percent, and voltage_v (or `SOC (%)`, `Voltage [V]`, any case; commas, semicolons or tabs)"
    )]
    Header { line: usize },
    #[error("line {line}: expected 2 numbers")]
    Line { line: usize },
    #[error("line {line}: {what} = {}: {why}", crate::model::registry::shown(*value))]
    Value { line: usize, what: &'static str, value: f64, why: &'static str },
    #[error("line {line}: the states of charge must increase strictly")]
    Order { line: usize },
    #[error("an OCV table needs at least 2 points, got {0}")]
    TooSmall(usize),
}

impl OcvTable {
    /// Read a table from CSV: a header naming `soc` (0–1) or `soc_percent`, and `voltage_v`
    /// (in either order), then one row per point, states of charge increasing. Blank lines
    /// and `#` comments are skipped.
    pub fn parse_csv(text: &str) -> Result<OcvTable, OcvError> {
        use crate::model::csv::{self, Header, Sep};
        let mut cols: Option<(usize, f64, usize)> = None;
        let (mut soc, mut voltage_v) = (Vec::new(), Vec::new());
        let mut sep = Sep::Comma;
        for (line, text_line) in csv::lines(text) {
            let n = line - 1;
            let Some((sc, scale, vc)) = cols else {
                // The header, by the one rule of every table file ([`csv::Header`]).
                sep = Sep::of(text_line);
                let heads: Vec<Header> = sep.cells(text_line).iter().map(|c| Header::of(c)).collect();
                let find = |q: &str, units: &[&str]| heads.iter().position(|h| h.is(q, units));
                let bad = OcvError::Header { line };
                let (sc, scale) = match (find("soc", &csv::SHARE), find("soc", &csv::PERCENT)) {
                    (Some(j), None) => (j, 1.0),
                    (None, Some(j)) => (j, 0.01),
                    _ => return Err(bad),
                };
                let vc = find("voltage", &["v"]).ok_or(bad.clone())?;
                if heads.len() != 2 {
                    return Err(bad);
                }
                cols = Some((sc, scale, vc));
                continue;
            };
            let nums: Option<Vec<f64>> = sep.cells(text_line).iter().map(|c| sep.number(c)).collect();
            let nums = nums.filter(|v| v.len() == 2).ok_or(OcvError::Line { line: n + 1 })?;
            let (s, u) = (nums[sc] * scale, nums[vc]);
            let value = |what, value: f64, why| OcvError::Value { line: n + 1, what, value, why };
            if !(0.0..=1.0).contains(&s) {
                return Err(value("soc", nums[sc], "must be within 0..1 (0..100 as soc_percent)"));
            }
            if !(u.is_finite() && u > 0.0) {
                return Err(value("voltage_v", u, "must be finite and > 0"));
            }
            if !crate::model::registry::in_input_scale(u) || u < crate::model::registry::INPUT_MIN_MAGNITUDE {
                return Err(value("voltage_v", u, "is out of scale (a voltage is 1e-9 to 1e9 V)"));
            }
            if soc.last().is_some_and(|&l| s <= l) {
                return Err(OcvError::Order { line: n + 1 });
            }
            soc.push(s);
            voltage_v.push(u);
        }
        if cols.is_none() {
            return Err(OcvError::Header { line: 1 });
        }
        if soc.len() < 2 {
            return Err(OcvError::TooSmall(soc.len()));
        }
        Ok(OcvTable { soc, voltage_v })
    }

    /// The open-circuit voltage at `soc`: linear between points, held at the end points
    /// outside them.
    #[inline]
    pub fn at(&self, soc: f64) -> f64 {
        let n = self.soc.len();
        let s = soc.clamp(self.soc[0], self.soc[n - 1]);
        let hi = self.soc.partition_point(|&a| a <= s).clamp(1, n - 1);
        let (a, b) = (self.soc[hi - 1], self.soc[hi]);
        let f = (s - a) / (b - a);
        self.voltage_v[hi - 1] + f * (self.voltage_v[hi] - self.voltage_v[hi - 1])
    }

    /// The mean open-circuit voltage over SOC 0..1 (the table held flat outside its points).
    pub fn mean_v(&self) -> f64 {
        let (s, u) = (&self.soc, &self.voltage_v);
        let n = s.len();
        let mut area = s[0] * u[0] + (1.0 - s[n - 1]) * u[n - 1];
        for k in 1..n {
            area += (s[k] - s[k - 1]) * 0.5 * (u[k] + u[k - 1]);
        }
        area
    }
}

/// One interval of the circuit: open-circuit voltage `u` [V], resistance `r` [ohm],
/// terminal power `p_t` [W]. Returns `(current [A], chemical power [W], within the
/// circuit's most power)`.
#[inline(always)]
pub fn circuit(u: f64, r: f64, p_t: f64) -> (f64, f64, bool) {
    let disc = u * u - 4.0 * r * p_t;
    let ok = disc >= 0.0;
    // Past the most power the current of the most power, U / 2R.
    let i = if ok { 2.0 * p_t / (u + disc.sqrt()) } else { u / (2.0 * r) };
    (i, u * i, ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_percent_and_interpolates() {
        let t = OcvTable::parse_csv("# pack\nvoltage_v, soc_percent\n300, 0\n400, 100\n").unwrap();
        assert_eq!(t.soc, vec![0.0, 1.0]);
        assert_eq!(t.at(0.25), 325.0);
        assert_eq!(t.at(-1.0), 300.0);
        assert_eq!(t.mean_v(), 350.0);
        let held = OcvTable { soc: vec![0.5, 1.0], voltage_v: vec![300.0, 400.0] };
        assert_eq!(held.mean_v(), 0.5 * 300.0 + 0.5 * 350.0);
    }

    #[test]
    fn refuses_bad_tables() {
        assert_eq!(OcvTable::parse_csv("soc,volts\n0,1\n"), Err(OcvError::Header { line: 1 }));
        assert_eq!(OcvTable::parse_csv("soc,voltage_v\n0,300\n0,310\n"), Err(OcvError::Order { line: 3 }));
        assert!(matches!(OcvTable::parse_csv("soc,voltage_v\n1.5,300\n"), Err(OcvError::Value { line: 2, .. })));
        assert!(matches!(OcvTable::parse_csv("soc,voltage_v\n0.5,-3\n"), Err(OcvError::Value { .. })));
        assert_eq!(OcvTable::parse_csv("soc,voltage_v\n0.5,300\n"), Err(OcvError::TooSmall(1)));
        assert_eq!(OcvTable::parse_csv("soc,voltage_v\n0.5\n"), Err(OcvError::Line { line: 2 }));
    }

    #[test]
    fn circuit_closed_forms() {
        // No resistance: I = P/U, no loss.
        assert_eq!(circuit(400.0, 0.0, 40e3), (100.0, 40e3, true));
        // U I - R I^2 = P at the root taken; charging gives a negative current.
        for p in [-50e3, 10e3, 90e3] {
            let (i, pc, ok) = circuit(400.0, 0.1, p);
            assert!(ok);
            assert!((400.0 * i - 0.1 * i * i - p).abs() < 1e-6 * p.abs());
            assert!((pc - (p + 0.1 * i * i)).abs() < 1e-6 * p.abs());
        }
        // Beyond U^2 / 4R = 400 kW: held at the most power, flagged.
        let (i, pc, ok) = circuit(400.0, 0.1, 500e3);
        assert!(!ok);
        assert_eq!(i, 2000.0);
        assert_eq!(pc, 800e3);
    }
}
