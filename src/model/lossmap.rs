//! A measured motor + inverter efficiency map (docs/model.md, section 7): a speed × torque
//! grid of losses, read from CSV, interpolated bilinearly, and scaled with the motor's size
//! as sizing studies scale maps.

/// A loss map on a full speed × torque grid [W], for the motor it was measured on.
#[derive(Debug, Clone, PartialEq)]
pub struct LossMap {
    /// Grid speeds [rad/s], strictly increasing, at least 2.
    pub speeds_rad_s: Vec<f64>,
    /// Grid torques [Nm], strictly increasing, at least 2.
    pub torques_nm: Vec<f64>,
    /// Losses [W], speed-major: `loss_w[i * torques.len() + j]` at `(speeds[i], torques[j])`.
    pub loss_w: Vec<f64>,
    /// The map gives only motoring torques (≥ 0): generating at `−M` loses what motoring at
    /// `M` does (mirrored).
    pub mirrored: bool,
    /// The file line of each loss, in the order of `loss_w` (for the messages of
    /// [`LossMap::check_bounded`]).
    pub lines: Vec<usize>,
    /// The motor the map belongs to (the scan file's nominal motor): its peak torque,
    /// corner speed and rated power. A configuration of another size reads the map scaled.
    pub ref_torque_nm: f64,
    pub ref_speed_rad_s: f64,
    pub ref_power_w: f64,
}

/// What is wrong with a map file; the caller adds the file's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error(
        "line {line}: expected a header naming speed_rpm or speed_rad_s, torque_nm, and efficiency, efficiency_percent or loss_w (or `Speed (rpm)`, `Torque [Nm]`, `Loss (W)`, any case; commas, semicolons or tabs)"
    )]
    Header { line: usize },
    #[error("line {line}: expected {n} numbers")]
    Line { line: usize, n: usize },
    #[error("line {line}: {what} = {}: {why}", crate::model::registry::shown(*value))]
    Value { line: usize, what: &'static str, value: f64, why: &'static str },
    #[error(
        "line {line}: the grid is not in order: rows go speed by speed (increasing), torques increasing within each speed"
    )]
    Order { line: usize },
    #[error(
        "the grid is ragged: speed {speed_rad_s} rad/s has {got} torques, the first speed has {want} (every speed needs the same torques)"
    )]
    Ragged { speed_rad_s: f64, got: usize, want: usize },
    #[error("speed {speed_rad_s} rad/s lists torque {got} Nm where the first speed lists {want} Nm")]
    Torques { speed_rad_s: f64, got: f64, want: f64 },
    #[error("a map needs at least 2 speeds and 2 torques, got {speeds} x {torques}")]
    TooSmall { speeds: usize, torques: usize },
    #[error(
        "line {line}: the loss is {loss_w:e} W, beyond 2 x the motor's rated power + 10 x the shaft power there ({bound_w:e} W): no motor's map (a unit mistake?)"
    )]
    Unbounded { line: usize, loss_w: f64, bound_w: f64 },
    #[error(
        "the torques must span 0 (motoring only, mirrored) or run from negative to positive, got {min} .. {max} Nm"
    )]
    Quadrants { min: f64, max: f64 },
}

/// Read a map from CSV: a header naming the columns (`speed_rpm` or `speed_rad_s`,
/// `torque_nm`, and one of `efficiency` (0–1), `efficiency_percent` or `loss_w`, in any order),
/// then one row per grid point, speed by speed in increasing order and torques increasing
/// within each speed. Blank lines and `#` comments are skipped. An efficiency `eta` becomes
/// the loss `|M w| (1/eta − 1)` when motoring and `|M w| (1 − eta)` when generating (0 where
/// `M w = 0`). The reference motor is set by the caller.
pub fn parse_map_csv(text: &str) -> Result<LossMap, MapError> {
    #[derive(Clone, Copy)]
    enum Value {
        Efficiency(f64),
        Loss,
    }
    let mut cols: Option<(usize, f64, usize, usize, Value, usize)> = None;
    let mut sep = Sep::Comma;
    let mut rows: Vec<(usize, f64, f64, f64)> = Vec::new();
    for (line, text_line) in csv::lines(text) {
        let Some((ws, scale, mt, vc, kind, ncols)) = cols else {
            // The header, by the one rule of every table file ([`csv::Header`]).
            sep = Sep::of(text_line);
            let heads: Vec<Header> = sep.cells(text_line).iter().map(|c| Header::of(c)).collect();
            let find = |q: &str, units: &[&str]| heads.iter().position(|h| h.is(q, units));
            let bad = MapError::Header { line };
            let (ws, scale) = match (find("speed", &csv::RAD_S), find("speed", &csv::RPM)) {
                (Some(j), None) => (j, 1.0),
                (None, Some(j)) => (j, std::f64::consts::PI / 30.0),
                _ => return Err(bad),
            };
            let mt = find("torque", &csv::NM).ok_or(bad.clone())?;
            let (vc, kind) =
                match (find("efficiency", &csv::SHARE), find("efficiency", &csv::PERCENT), find("loss", &["w"])) {
                    (Some(j), None, None) => (j, Value::Efficiency(1.0)),
                    (None, Some(j), None) => (j, Value::Efficiency(0.01)),
                    (None, None, Some(j)) => (j, Value::Loss),
                    _ => return Err(bad),
                };
            if heads.len() != 3 {
                return Err(bad);
            }
            cols = Some((ws, scale, mt, vc, kind, heads.len()));
            continue;
        };
        let n = line - 1;
        let nums: Option<Vec<f64>> = sep.cells(text_line).iter().map(|c| sep.number(c)).collect();
        let nums = nums.filter(|v| v.len() == ncols).ok_or(MapError::Line { line: n + 1, n: ncols })?;
        let (w, m, x) = (nums[ws] * scale, nums[mt], nums[vc]);
        let value = |what, value: f64, why| MapError::Value { line: n + 1, what, value, why };
        if !w.is_finite() || w < 0.0 {
            return Err(value("speed", nums[ws], "must be finite and >= 0"));
        }
        if !m.is_finite() {
            return Err(value("torque_nm", m, "must be finite"));
        }
        let scale_why = "is out of scale (a physical input is at most 1e9 in its unit)";
        if !in_input_scale(nums[ws]) {
            return Err(value("speed", nums[ws], scale_why));
        }
        if !in_input_scale(m) {
            return Err(value("torque_nm", m, scale_why));
        }
        let loss = match kind {
            Value::Loss => {
                if !x.is_finite() || x < 0.0 {
                    return Err(value("loss_w", x, "must be finite and >= 0"));
                }
                if !in_input_scale(x) {
                    return Err(value("loss_w", x, scale_why));
                }
                x
            }
            Value::Efficiency(s) => {
                let eta = x * s;
                if !(eta > 0.0 && eta <= 1.0) {
                    return Err(value("efficiency", x, "must be in (0, 1] (or (0, 100] as efficiency_percent)"));
                }
                let p = (m * w).abs();
                if p == 0.0 {
                    0.0
                } else if m > 0.0 {
                    p * (1.0 / eta - 1.0)
                } else {
                    p * (1.0 - eta)
                }
            }
        };
        rows.push((n + 1, w, m, loss));
    }
    if cols.is_none() {
        return Err(MapError::Header { line: 1 });
    }
    // Speed by speed, torques increasing within each.
    let mut speeds: Vec<f64> = Vec::new();
    let mut torques: Vec<f64> = Vec::new();
    let mut loss_w = Vec::with_capacity(rows.len());
    let lines = rows.iter().map(|r| r.0).collect();
    let mut count = 0usize;
    for (k, &(line, w, m, l)) in rows.iter().enumerate() {
        let new_speed = speeds.last() != Some(&w);
        if new_speed {
            if let Some(&last) = speeds.last() {
                if w < last {
                    return Err(MapError::Order { line });
                }
                if speeds.len() == 1 {
                    torques = rows[..k].iter().map(|r| r.2).collect();
                }
                if count != torques.len() {
                    return Err(MapError::Ragged { speed_rad_s: last, got: count, want: torques.len() });
                }
            }
            speeds.push(w);
            count = 0;
        } else if k > 0 && m <= rows[k - 1].2 {
            return Err(MapError::Order { line });
        }
        if speeds.len() > 1 {
            match torques.get(count) {
                Some(&t) if t == m => {}
                Some(&t) => return Err(MapError::Torques { speed_rad_s: w, got: m, want: t }),
                None => return Err(MapError::Ragged { speed_rad_s: w, got: count + 1, want: torques.len() }),
            }
        }
        loss_w.push(l);
        count += 1;
    }
    if speeds.len() == 1 {
        torques = rows.iter().map(|r| r.2).collect();
    }
    if let Some(&last) = speeds.last()
        && count != torques.len()
    {
        return Err(MapError::Ragged { speed_rad_s: last, got: count, want: torques.len() });
    }
    if speeds.len() < 2 || torques.len() < 2 {
        return Err(MapError::TooSmall { speeds: speeds.len(), torques: torques.len() });
    }
    let (min, max) = (torques[0], torques[torques.len() - 1]);
    let mirrored = min >= 0.0;
    if (mirrored && min != 0.0) || (!mirrored && max <= 0.0) {
        return Err(MapError::Quadrants { min, max });
    }
    Ok(LossMap {
        speeds_rad_s: speeds,
        torques_nm: torques,
        loss_w,
        lines,
        mirrored,
        ref_torque_nm: f64::NAN,
        ref_speed_rad_s: f64::NAN,
        ref_power_w: f64::NAN,
    })
}

/// A map's loss at any point is at most this many times its motor's rated power plus
/// [`MAX_LOSS_PER_SHAFT_POWER`] times the shaft power there: a motor and inverter that lose
/// more turn their rating into heat (an efficiency of 9 % when motoring at the rating).
pub const MAX_LOSS_PER_RATED_POWER: f64 = 2.0;
/// See [`MAX_LOSS_PER_RATED_POWER`].
pub const MAX_LOSS_PER_SHAFT_POWER: f64 = 10.0;

use crate::model::csv::{self, Header, Sep};
use crate::model::registry::in_input_scale;

/// The cell of a sorted axis holding `x` (clamped into the axis) and the fraction along it.
#[inline]
fn locate(axis: &[f64], x: f64) -> (usize, f64) {
    let n = axis.len();
    let x = x.clamp(axis[0], axis[n - 1]);
    // The first point above x, in 1..n-1.
    let hi = axis.partition_point(|&a| a <= x).clamp(1, n - 1);
    let (a, b) = (axis[hi - 1], axis[hi]);
    (hi - 1, (x - a) / (b - a))
}

impl LossMap {
    /// The map's loss [W] at its own coordinates: bilinear inside the grid, held at the
    /// nearest edge outside it; `|M|` where the map is mirrored.
    pub fn at(&self, m: f64, w: f64) -> f64 {
        let m = if self.mirrored { m.abs() } else { m };
        let (i, fw) = locate(&self.speeds_rad_s, w);
        let (j, fm) = locate(&self.torques_nm, m);
        let nt = self.torques_nm.len();
        let l = |a: usize, b: usize| self.loss_w[a * nt + b];
        let lo = l(i, j) + fm * (l(i, j + 1) - l(i, j));
        let hi = l(i + 1, j) + fm * (l(i + 1, j + 1) - l(i + 1, j));
        lo + fw * (hi - lo)
    }

    /// Refuse a map whose loss at some point exceeds the physical bound
    /// (`MAX_LOSS_PER_RATED_POWER · P_ref + MAX_LOSS_PER_SHAFT_POWER · |M w|`) of its reference
    /// motor, naming the line. Every configuration reads the map scaled by `P_N / P_ref`, so
    /// the scaled losses obey the same bound against their own motor's rating.
    pub fn check_bounded(&self) -> Result<(), MapError> {
        let nt = self.torques_nm.len();
        for (k, &l) in self.loss_w.iter().enumerate() {
            let (w, m) = (self.speeds_rad_s[k / nt], self.torques_nm[k % nt]);
            let bound = MAX_LOSS_PER_RATED_POWER * self.ref_power_w + MAX_LOSS_PER_SHAFT_POWER * (m * w).abs();
            // (NaN is beyond every bound.)
            if l.is_nan() || l > bound {
                return Err(MapError::Unbounded {
                    line: self.lines.get(k).copied().unwrap_or(0),
                    loss_w: l,
                    bound_w: bound,
                });
            }
        }
        Ok(())
    }

    /// The scale of a motor of peak torque `m_max`, corner speed `w_n` and rated power `p_n`
    /// against the map's: `(speed factor, torque factor, loss factor)`. The map is read at
    /// `w · w_ref / w_N` and `M · M_ref / M_max`, and its loss multiplied by `P_N / P_ref`
    /// (docs/model.md, section 7).
    pub fn scale(&self, m_max: f64, w_n: f64, p_n: f64) -> [f64; 3] {
        [self.ref_speed_rad_s / w_n, self.ref_torque_nm / m_max, p_n / self.ref_power_w]
    }
}
