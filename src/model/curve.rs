//! Full-throttle torque–speed envelopes `M_e(w)` of the motor (docs/model.md, section 2).
//!
//! The two analytic families (two-zone PMSM, three-zone induction) are both written as one
//! three-zone curve — constant torque to `w_1`, constant power `P = M_max w_1` to `w_2`,
//! `M = P w_2 / w²` to `w_max`, zero above — so the CPU lockstep and the WGSL kernel need a
//! single branch-free formula: `M = min(M_max, P/w, P w_2/w²)` for `0 < w ≤ w_max`. A PMSM is
//! the case `w_2 = w_max`. A measured curve is a [`TorqueTable`].

use std::sync::Arc;

/// Three-zone analytic envelope (PMSM: `constant_power_end_rad_s == max_speed_rad_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneCurve {
    pub max_torque_nm: f64,
    /// End of the constant-torque zone, `w_N` (PMSM) or `w_1` (induction) [rad/s].
    pub base_speed_rad_s: f64,
    /// End of the constant-power zone, `w_2` [rad/s].
    pub constant_power_end_rad_s: f64,
    /// Speed limit of the motor [rad/s]; torque is zero above.
    pub max_speed_rad_s: f64,
}

impl ZoneCurve {
    /// Corner power `P_N = M_max · w_N` [W].
    pub fn power_w(&self) -> f64 {
        self.max_torque_nm * self.base_speed_rad_s
    }

    /// Torque at motor speed `w` (w ≥ 0); zero above `w_max`.
    #[inline(always)]
    pub fn torque_nm(&self, w_rad_s: f64) -> f64 {
        if w_rad_s <= self.max_speed_rad_s {
            zone_torque(self.max_torque_nm, self.power_w(), self.power_w() * self.constant_power_end_rad_s, w_rad_s)
        } else {
            0.0
        }
    }
}

/// The branch-free three-zone formula shared by every analytic curve, below `w_max`: `p_w`
/// is the constant power, `p_w2` is `P · w_2`. One division. Mirrored in
/// `shaders/scan.wgsl`. (The `w ≤ w_max` limit is applied by the caller: the simulators test
/// it in the body frame, `v ≤ v_cap`, on the very number the speed clamp uses, so a car held
/// at the cap keeps its torque instead of losing it to the rounding of `k · v_cap`.)
#[inline(always)]
pub fn zone_torque(max_torque_nm: f64, p_w: f64, p_w2: f64, w: f64) -> f64 {
    let inv_w = 1.0 / super::fmax(w, 1e-6);
    super::fmin(super::fmin(max_torque_nm, p_w * inv_w), p_w2 * inv_w * inv_w)
}

/// A battery limit that never binds (no `battery.max_discharge_power_kw`).
pub const NO_BATTERY_LIMIT_W: f64 = 1e30;

/// The torque [Nm] the battery's discharge limit allows at motor speed `w`: the `M >= 0` with
/// `M w + P_loss(M, w) = P_max - P_aux`, i.e. `a_cu M² + (w + a_inv) M - q = 0` with
/// `q = q0 - a_fe w - a_ed w²` (at least 0) and `q0 = P_max - P_aux - a_0`, in the form
/// without cancellation `M = 2q / (b + √(b² + 4 a_cu q))`, `b = w + a_inv`; `cu4 = 4 a_cu`.
/// Unlimited at
/// standstill, where the loss model has no loss. One division and one square root; mirrored
/// in `shaders/common.wgsl`. With `q0 =` [`NO_BATTERY_LIMIT_W`] it is far above any envelope,
/// so `min(envelope, this)` is the envelope bit for bit.
#[inline(always)]
pub fn battery_torque(q0: f64, fe: f64, ed: f64, cu4: f64, inv: f64, w: f64) -> f64 {
    let q = super::fmax(q0 - (fe * w + ed * w * w), 0.0);
    let b = w + inv;
    let m = 2.0 * q / (b + (b * b + cu4 * q).sqrt());
    if w > 0.0 { m } else { NO_BATTERY_LIMIT_W }
}

/// A torque table that cannot be used; the caller adds the file and key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("a torque table needs at least 2 points, got {0}")]
    TooFewPoints(usize),
    #[error("point {point}: speed {} rad/s must be finite, >= 0 and at most 1e9", super::registry::shown(*speed_rad_s))]
    Speed { point: usize, speed_rad_s: f64 },
    #[error("point {point}: torque {} Nm must be finite, >= 0 and at most 1e9", super::registry::shown(*torque_nm))]
    Torque { point: usize, torque_nm: f64 },
    #[error("point {point}: speeds must increase strictly ({previous_rad_s} then {speed_rad_s} rad/s)")]
    NotIncreasing { point: usize, previous_rad_s: f64, speed_rad_s: f64 },
    /// A CSV line that is not two numbers (its content is not echoed: the file may be any
    /// readable file).
    #[error("line {line}: expected two numbers `w_rad_s,torque_nm`")]
    CsvLine { line: usize },
    /// A header that does not name the two columns.
    #[error("line {line}: the header must name a speed column (w_rad_s or speed_rpm) and torque_nm, and nothing else")]
    CsvHeader { line: usize },
}

/// A measured curve: points `(w [rad/s], M [Nm])`, linear between points, zero above the last
/// point, constant at the first point's torque below it.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueTable {
    pub speeds_rad_s: Vec<f64>,
    pub torques_nm: Vec<f64>,
}

impl TorqueTable {
    /// Build and check a table: at least two points, speeds strictly increasing from ≥ 0,
    /// torques finite and ≥ 0. The message names the offending point.
    pub fn new(points: &[(f64, f64)]) -> Result<Self, TableError> {
        if points.len() < 2 {
            return Err(TableError::TooFewPoints(points.len()));
        }
        for (k, &(w, m)) in points.iter().enumerate() {
            let scaled = super::registry::in_input_scale;
            if !w.is_finite() || w < 0.0 || !scaled(w) {
                return Err(TableError::Speed { point: k, speed_rad_s: w });
            }
            if !m.is_finite() || m < 0.0 || !scaled(m) {
                return Err(TableError::Torque { point: k, torque_nm: m });
            }
            if k > 0 && w <= points[k - 1].0 {
                return Err(TableError::NotIncreasing { point: k, previous_rad_s: points[k - 1].0, speed_rad_s: w });
            }
        }
        Ok(Self {
            speeds_rad_s: points.iter().map(|p| p.0).collect(),
            torques_nm: points.iter().map(|p| p.1).collect(),
        })
    }

    pub fn peak_torque_nm(&self) -> f64 {
        self.torques_nm.iter().cloned().fold(0.0, f64::max)
    }

    pub fn max_speed_rad_s(&self) -> f64 {
        *self.speeds_rad_s.last().expect("table has >= 2 points")
    }

    /// Peak power of the curve over its points' segments [W] (evaluated at the points, where
    /// a piecewise-linear torque curve's power can peak only at a point or inside a segment;
    /// segments are sampled finely).
    pub fn peak_power_w(&self) -> f64 {
        let mut best: f64 = 0.0;
        for k in 0..self.speeds_rad_s.len() - 1 {
            for j in 0..=16 {
                let w = self.speeds_rad_s[k] + (self.speeds_rad_s[k + 1] - self.speeds_rad_s[k]) * j as f64 / 16.0;
                best = best.max(w * self.torque_nm(w));
            }
        }
        best
    }

    /// The speed where [`TorqueTable::peak_power_w`] is found (the loss model's corner speed).
    pub fn peak_power_speed_rad_s(&self) -> f64 {
        let (mut best, mut at) = (0.0f64, self.speeds_rad_s[0]);
        for k in 0..self.speeds_rad_s.len() - 1 {
            for j in 0..=16 {
                let w = self.speeds_rad_s[k] + (self.speeds_rad_s[k + 1] - self.speeds_rad_s[k]) * j as f64 / 16.0;
                if w * self.torque_nm(w) > best {
                    best = w * self.torque_nm(w);
                    at = w;
                }
            }
        }
        at
    }

    /// Unscaled torque at `w`.
    pub fn torque_nm(&self, w: f64) -> f64 {
        let ws = &self.speeds_rad_s;
        let ms = &self.torques_nm;
        if w <= ws[0] {
            return ms[0];
        }
        if w > ws[ws.len() - 1] {
            return 0.0;
        }
        // The first point at or above w (binary search, as the shader does): k >= 1 since
        // w > ws[0], and k <= n - 1 since w <= ws[n - 1].
        let k = ws.partition_point(|&x| x < w);
        let f = (w - ws[k - 1]) / (ws[k] - ws[k - 1]);
        ms[k - 1] + f * (ms[k] - ms[k - 1])
    }
}

/// A resolved envelope.
#[derive(Debug, Clone, PartialEq)]
pub enum Curve {
    Zones(ZoneCurve),
    /// A table scaled by `scale` (torque multiplied; speeds unchanged).
    Table {
        table: Arc<TorqueTable>,
        scale: f64,
    },
}

impl Curve {
    #[inline]
    pub fn torque_nm(&self, w_rad_s: f64) -> f64 {
        match self {
            Curve::Zones(z) => z.torque_nm(w_rad_s),
            Curve::Table { table, scale } => scale * table.torque_nm(w_rad_s),
        }
    }

    pub fn max_speed_rad_s(&self) -> f64 {
        match self {
            Curve::Zones(z) => z.max_speed_rad_s,
            Curve::Table { table, .. } => table.max_speed_rad_s(),
        }
    }

    pub fn peak_torque_nm(&self) -> f64 {
        match self {
            Curve::Zones(z) => z.max_torque_nm,
            Curve::Table { table, scale } => scale * table.peak_torque_nm(),
        }
    }

    /// Rated (corner) power `P_N` [W]: `M_max w_N` for analytic curves, the peak power of a
    /// table.
    pub fn power_w(&self) -> f64 {
        match self {
            Curve::Zones(z) => z.power_w(),
            Curve::Table { table, scale } => scale * table.peak_power_w(),
        }
    }

    /// Whether the envelope can only fall with speed (then net force is monotone and the
    /// steady top speed has a single root).
    pub fn is_non_increasing(&self) -> bool {
        match self {
            Curve::Zones(_) => true,
            Curve::Table { table, .. } => table.torques_nm.windows(2).all(|p| p[1] <= p[0]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pmsm() -> ZoneCurve {
        ZoneCurve {
            max_torque_nm: 300.0,
            base_speed_rad_s: 400.0,
            constant_power_end_rad_s: 1200.0,
            max_speed_rad_s: 1200.0,
        }
    }

    #[test]
    fn pmsm_two_zones() {
        let c = pmsm();
        assert_eq!(c.torque_nm(0.0), 300.0);
        assert_eq!(c.torque_nm(399.0), 300.0);
        assert_eq!(c.torque_nm(400.0), 300.0);
        assert!((c.torque_nm(800.0) - 150.0).abs() < 1e-12);
        assert!((c.torque_nm(1200.0) - 100.0).abs() < 1e-12);
        assert_eq!(c.torque_nm(1200.1), 0.0);
    }

    #[test]
    fn induction_three_zones() {
        let c = ZoneCurve {
            max_torque_nm: 600.0,
            base_speed_rad_s: 511.666_666_666_666_7,
            constant_power_end_rad_s: 1028.0,
            max_speed_rad_s: 1658.0,
        };
        let p = 307_000.0;
        assert!((c.power_w() - p).abs() < 1e-6);
        assert_eq!(c.torque_nm(300.0), 600.0);
        assert!((c.torque_nm(800.0) - p / 800.0).abs() < 1e-9);
        assert!((c.torque_nm(1028.0) - p / 1028.0).abs() < 1e-9);
        assert!((c.torque_nm(1400.0) - p * 1028.0 / (1400.0 * 1400.0)).abs() < 1e-9);
        assert_eq!(c.torque_nm(1700.0), 0.0);
    }

    #[test]
    fn table_interpolates_and_scales() {
        let t = Arc::new(TorqueTable::new(&[(0.0, 200.0), (100.0, 200.0), (300.0, 100.0)]).unwrap());
        let c = Curve::Table { table: t.clone(), scale: 2.0 };
        assert_eq!(c.torque_nm(50.0), 400.0);
        assert!((c.torque_nm(200.0) - 300.0).abs() < 1e-12);
        assert_eq!(c.torque_nm(301.0), 0.0);
        assert_eq!(c.peak_torque_nm(), 400.0);
        assert!(TorqueTable::new(&[(0.0, 1.0), (0.0, 2.0)]).is_err());
        assert!(TorqueTable::new(&[(0.0, 1.0)]).is_err());
        assert!(TorqueTable::new(&[(0.0, f64::NAN), (1.0, 2.0)]).is_err());
    }
}
