//! The gear state of a run: a configuration's gearbox as the simulators step it
//! ([`Gearbox`]: the coefficients in each gear and while shifting) and the shift rule
//! ([`GearState`]).

use crate::model::dynamics::NO_TRACTION_LIMIT_N;
use crate::model::{Coeffs, Config, MAX_GEARS};

/// A configuration's gearbox as the simulators step it: the coefficients in each gear, and
/// while shifting into each gear (no torque, no friction, the rotor decoupled: mass
/// `m2 + m3`; the speed cap that of the gear being engaged).
#[derive(Debug, Clone)]
pub struct Gearbox {
    pub n: usize,
    pub gear: [Coeffs; MAX_GEARS],
    pub neutral: [Coeffs; MAX_GEARS],
    /// Steps a shift lasts, `round(shift_time_s / dt)`.
    pub shift_steps: u32,
}

impl Gearbox {
    pub fn new(cfg: &Config, dt: f64) -> Gearbox {
        let n = cfg.gears().clamp(1, MAX_GEARS);
        let first = cfg.coeffs();
        let mut gear = [first; MAX_GEARS];
        for (g, slot) in gear.iter_mut().enumerate().take(n).skip(1) {
            *slot = cfg.in_gear(g).coeffs();
        }
        let inv_decoupled = 1.0 / (cfg.m2_kg + cfg.m3_kg);
        let neutral = gear.map(|c| Coeffs {
            max_torque_nm: 0.0,
            power_w: 0.0,
            power_w2: 0.0,
            friction_force_n: 0.0,
            inv_mass_1_kg: inv_decoupled,
            traction_a_n: NO_TRACTION_LIMIT_N,
            traction_b: 0.0,
            ..c
        });
        Gearbox { n, gear, neutral, shift_steps: (cfg.shift_time_s / dt).round() as u32 }
    }

    /// The gear to be in at speed `v`, coming from gear `g` at full throttle: up while the
    /// next gear accelerates at least as hard, or the current one is at its speed cap
    /// (several gears at once where the rule still holds; never down).
    #[inline(always)]
    pub fn target(&self, g: usize, v: f64, accel: impl Fn(&Coeffs, f64) -> f64) -> usize {
        let mut t = g;
        while t + 1 < self.n && (v >= self.gear[t].v_cap_m_s || accel(&self.gear[t + 1], v) >= accel(&self.gear[t], v))
        {
            t += 1;
        }
        t
    }
}

/// Gear state of one run: the gear engaged (or being engaged) and the steps of the shift
/// still to go.
#[derive(Debug, Clone, Copy, Default)]
pub struct GearState {
    pub gear: usize,
    pub shift_left: u32,
}

impl GearState {
    /// Before step k: apply the shift rule (not during a shift). Returns whether an upshift
    /// began.
    #[inline(always)]
    pub fn before_step(&mut self, gb: &Gearbox, v: f64, accel: impl Fn(&Coeffs, f64) -> f64) -> bool {
        if gb.n <= 1 || self.shift_left > 0 {
            return false;
        }
        let t = gb.target(self.gear, v, accel);
        if t > self.gear {
            self.gear = t;
            self.shift_left = gb.shift_steps;
            return true;
        }
        false
    }

    /// The coefficients of this step, and whether it is a shift step.
    #[inline(always)]
    pub fn coeffs<'a>(&self, gb: &'a Gearbox) -> (&'a Coeffs, bool) {
        if self.shift_left > 0 { (&gb.neutral[self.gear], true) } else { (&gb.gear[self.gear], false) }
    }

    /// After the step.
    #[inline(always)]
    pub fn after_step(&mut self) {
        self.shift_left = self.shift_left.saturating_sub(1);
    }
}

/// Each motor's gear (0 = first) and the steps of its shift still to go.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TwoGearState {
    pub gear: [usize; 2],
    pub shift_left: [u32; 2],
}
