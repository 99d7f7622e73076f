//! Energy over a drive cycle: a backward-facing pass (the trace says what the car must do;
//! the model says what that costs the battery and whether the motor can deliver it).
//!
//! Per interval: force demand from the trace's mean speed and acceleration, motor torque
//! through the drive efficiency `eta_d = 1 − M_mu/M_max`, clipped to the full-throttle
//! envelope (the interval is *missed* when the demand exceeds it, or the mean speed exceeds
//! the speed cap), motor + inverter losses per unit of the motor's size, a regeneration
//! limit, auxiliaries and a battery with a round-trip efficiency. [`interval`] is the one
//! function the f64 reference, the CPU lockstep and the WGSL kernel (`shaders/cycle.wgsl`)
//! all compute; [`CycleCoeffs`] are its per-configuration constants, listed once in
//! [`for_each_cycle_coeff`].

use super::battery::{OcvTable, circuit};
use super::curve::{NO_BATTERY_LIMIT_W, battery_torque};
use super::dynamics::define_coeffs;
use super::lossmap::LossMap;
use super::trace::Interval;
use super::{Config, Curve, fmax, fmin};

/// A regeneration limit that never binds.
pub const NO_REGEN_LIMIT_W: f64 = 1e30;

/// The energy inputs of a resolved configuration, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    pub usable_j: Option<f64>,
    pub round_trip_efficiency: f64,
    pub aux_power_w: f64,
    pub regen_max_power_w: f64,
    /// Loss coefficients `[c_cu, c_inv, c_fe, c_ed, c_0]` (docs/model.md, section 7).
    pub losses: [f64; 5],
    /// The size the spin losses (`c_fe`, `c_ed`, `c_0`) scale with, `P_s` [W].
    pub spin_power_w: f64,
    /// Corner speed `w_N` of the loss model (`w_1`; for a table, the speed of peak power).
    pub corner_speed_rad_s: f64,
    /// The battery's discharge limit at its terminals [W] ([`NO_BATTERY_LIMIT_W`] for none).
    pub discharge_max_w: f64,
    /// Charger efficiency, wall to battery terminals.
    pub charger_efficiency: f64,
    /// Whether the battery has a circuit (a nominal voltage or an OCV table): currents and
    /// terminal voltages are computed, and the internal resistance's I²R loss.
    pub circuit: bool,
    pub internal_resistance_ohm: f64,
    /// The open-circuit voltage is `ocv_scale_v · table(SOC)` with a table, `ocv_scale_v`
    /// without; `ocv_mean_v` is its mean over the window (1 V each without a circuit, so
    /// that the charge count is the energy count).
    pub ocv_scale_v: f64,
    pub ocv_mean_v: f64,
    /// The state of charge at which the range run ends.
    pub reserve_soc: f64,
}

impl Energy {
    /// The loss model folded into per-configuration constants `[a_cu, a_inv, a_fe, a_ed, a_0]`:
    /// `P_loss = a_cu M² + a_fe w + a_ed w² + a_0 + a_inv |M|` with `a_cu = P_N c_cu / M_max²`,
    /// `a_inv = P_N c_inv / M_max`, and the spin terms on the size `P_s`:
    /// `a_fe = P_s c_fe / w_N`, `a_ed = P_s c_ed / w_N²`, `a_0 = P_s c_0`.
    pub fn loss_coeffs(&self, p_n_w: f64, max_torque_nm: f64) -> [f64; 5] {
        let (w_n, c, p_s) = (self.corner_speed_rad_s, &self.losses, self.spin_power_w);
        [
            p_n_w * c[0] / (max_torque_nm * max_torque_nm),
            p_n_w * c[1] / max_torque_nm,
            p_s * c[2] / w_n,
            p_s * c[3] / (w_n * w_n),
            p_s * c[4],
        ]
    }

    /// The motor's share of the discharge limit, `q0 = P_max - P_aux - a_0` [W]
    /// ([`NO_BATTERY_LIMIT_W`] without a limit): see [`super::curve::battery_torque`].
    pub fn battery_q0_w(&self, a_0: f64) -> f64 {
        if self.discharge_max_w >= NO_BATTERY_LIMIT_W {
            NO_BATTERY_LIMIT_W
        } else {
            self.discharge_max_w - self.aux_power_w - a_0
        }
    }

    /// Whether the battery limits the motor's power.
    pub fn has_discharge_limit(&self) -> bool {
        self.discharge_max_w < NO_BATTERY_LIMIT_W
    }
}

/// The per-configuration constants of [`interval`], listed once (as
/// [`super::dynamics::for_each_coeff`] lists the acceleration's): the struct, the CPU
/// lockstep's arrays and the GPU twin are generated from this list.
macro_rules! for_each_cycle_coeff {
    ($m:ident $(, $a:tt)*) => {
        $m! { $($a),* ;
            /// `k = 2 i / d_w` [rad/m].
            speed_factor,
            /// `1/k` [m/rad].
            inv_speed_factor,
            /// Total mass `m` [kg].
            mass_kg,
            /// `½ rho Cd A` [kg/m].
            drag_kg_m,
            wind_speed_m_s,
            /// Speed-independent resistance on the vehicle's own grade,
            /// `f0 m2 g + m2 g sin(alpha)` [N] (used where the trace has no grade).
            resist0_n,
            /// `f0 m2 g` [N] (used with the trace's grade).
            rolling0_n,
            /// `f0 m2 g · 3.6/161` [N·s/m].
            rolling1_n_s_m,
            /// `m2 g` [N] (times the sine of the trace's grade).
            m2g_n,
            /// `eta_d = 1 − M_mu/M_max`.
            drive_eff,
            inv_drive_eff,
            /// Envelope (analytic curves): `M_max`, `P`, `P w_2`, `w_max`.
            max_torque_nm,
            power_w,
            power_w2,
            max_speed_rad_s,
            /// Speed cap `w_max / k` [m/s].
            v_cap_m_s,
            /// The loss model folded into per-configuration constants:
            /// `P_loss = a_cu M² + a_fe w + a_ed w² + a_0` with `a_cu = P_N c_cu / M_max²`,
            /// `a_fe = P_N c_fe / w_N`, `a_ed = P_N c_ed / w_N²`, `a_0 = P_N c_0`.
            loss_cu,
            loss_fe,
            loss_ed,
            loss_0,
            /// `a_inv = P_N c_inv / M_max` (the inverter's loss per unit of current, as
            /// torque) [W/Nm].
            loss_inv,
            /// `4 a_cu` and `q0 = P_max - P_aux - a_0` of the battery's discharge limit
            /// ([`super::curve::battery_torque`]; `q0` = [`NO_BATTERY_LIMIT_W`] for none).
            loss_cu4,
            battery_q0_w,
            /// An efficiency map's scale ([`LossMap::scale`]): speed, torque and loss factors
            /// (unused without a map).
            map_w_scale,
            map_m_scale,
            map_p_scale,
            /// Regeneration limit [W] ([`NO_REGEN_LIMIT_W`] for none).
            regen_max_w,
            aux_power_w,
            /// `√eta_b` (charging) and `1/√eta_b` (discharging).
            sqrt_eta_b,
            inv_sqrt_eta_b,
            /// The battery's circuit ([`super::battery`]): internal resistance [ohm], the
            /// open-circuit voltage's scale [V] (the voltage itself without a table; 1 without
            /// a circuit), `1/Q_usable` [1/C] and the charge drawn at the reserve,
            /// `(1 − SOC_reserve) Q_usable` [C] (both 0 without a usable energy).
            battery_r_ohm,
            ocv_scale_v,
            inv_charge_c,
            range_charge_c,
            /// The second motor of a two-motor configuration ([`interval_two_with`]): `k_b`
            /// (0: one motor), `eta_d` and its inverse, envelope (`M_max`, `P`, `P w_2`) and
            /// loss model (`a_cu`, `a_fe`, `a_ed`, `a_0`, `a_inv`).
            b_speed_factor,
            b_drive_eff,
            b_inv_drive_eff,
            b_max_torque_nm,
            b_power_w,
            b_power_w2,
            b_loss_cu,
            b_loss_fe,
            b_loss_ed,
            b_loss_0,
            b_loss_inv,
            /// Motor 1's efficiency map's scale (as `map_w_scale`, `map_m_scale`, `map_p_scale`
            /// for motor 0; unused without one).
            b_map_w_scale,
            b_map_m_scale,
            b_map_p_scale,
            /// Each motor's rotor as a mass on the body, `J k²` [kg] (motor 0's, motor 1's; 0
            /// without): what a change of gear spins up or down ([`sync_power_w`]).
            rotor_mass_kg,
            b_rotor_mass_kg,
            /// What an idle motor costs, as a factor on its spin losses: 1 where it keeps
            /// turning with the wheels, 0 where a clutch disconnects it.
            a_idle_spin,
            b_idle_spin,
            /// 1 where motor 0 drives the front axle (the front share's numerator), else 0.
            a_front,
        }
    };
}
pub(crate) use for_each_cycle_coeff;
for_each_cycle_coeff!(define_coeffs, CycleCoeffs);

impl CycleCoeffs {
    pub fn new(cfg: &Config) -> Self {
        let c = cfg.coeffs();
        let e = &cfg.energy;
        let m_max = cfg.curve.peak_torque_nm();
        let eta_d = 1.0 - cfg.friction_torque_nm / m_max;
        let g = cfg.gravity_m_s2;
        let f0m2g = cfg.road_a_n;
        let sqrt_eta_b = e.round_trip_efficiency.sqrt();
        let [loss_cu, loss_inv, loss_fe, loss_ed, loss_0] = e.loss_coeffs(cfg.p_n_w, m_max);
        let map_scale = match &cfg.loss_map {
            Some(map) => map.scale(m_max, e.corner_speed_rad_s, cfg.p_n_w),
            None => [0.0; 3],
        };
        CycleCoeffs {
            speed_factor: c.speed_factor,
            inv_speed_factor: 1.0 / c.speed_factor,
            mass_kg: cfg.m_total_kg,
            drag_kg_m: c.drag_kg_m,
            wind_speed_m_s: c.wind_speed_m_s,
            resist0_n: c.resist0_n,
            rolling0_n: f0m2g,
            rolling1_n_s_m: c.resist1_n_s_m,
            m2g_n: cfg.m2_kg * g,
            drive_eff: eta_d,
            inv_drive_eff: 1.0 / eta_d,
            max_torque_nm: c.max_torque_nm,
            power_w: c.power_w,
            power_w2: c.power_w2,
            max_speed_rad_s: c.max_speed_rad_s,
            v_cap_m_s: c.v_cap_m_s,
            loss_cu,
            loss_fe,
            loss_ed,
            loss_0,
            loss_inv,
            loss_cu4: 4.0 * loss_cu,
            battery_q0_w: e.battery_q0_w(loss_0),
            map_w_scale: map_scale[0],
            map_m_scale: map_scale[1],
            map_p_scale: map_scale[2],
            regen_max_w: e.regen_max_power_w,
            aux_power_w: e.aux_power_w,
            sqrt_eta_b,
            inv_sqrt_eta_b: 1.0 / sqrt_eta_b,
            battery_r_ohm: e.internal_resistance_ohm,
            ocv_scale_v: e.ocv_scale_v,
            inv_charge_c: e.usable_j.map_or(0.0, |u| e.ocv_mean_v / u),
            range_charge_c: e.usable_j.map_or(0.0, |u| (1.0 - e.reserve_soc) * u / e.ocv_mean_v),
            b_speed_factor: 0.0,
            b_drive_eff: 1.0,
            b_inv_drive_eff: 1.0,
            b_max_torque_nm: 0.0,
            b_power_w: 0.0,
            b_power_w2: 0.0,
            b_loss_cu: 0.0,
            b_loss_fe: 0.0,
            b_loss_ed: 0.0,
            b_loss_0: 0.0,
            b_loss_inv: 0.0,
            b_map_w_scale: 0.0,
            b_map_m_scale: 0.0,
            b_map_p_scale: 0.0,
            rotor_mass_kg: cfg.rotor_inertia_kg_m2 * c.speed_factor * c.speed_factor,
            b_rotor_mass_kg: 0.0,
            a_idle_spin: 1.0,
            b_idle_spin: 1.0,
            a_front: 0.0,
        }
        .with_motors(cfg)
    }

    /// The second motor's constants, the clutches and the axle of a `[[motors]]`
    /// configuration (unchanged for a `[motor]` one).
    fn with_motors(mut self, cfg: &Config) -> Self {
        let Some(m) = &cfg.motors else { return self };
        self.a_front = (m.axles[0] == super::DriveAxle::Front) as u8 as f64;
        self.a_idle_spin = if m.disconnect[0] { 0.0 } else { 1.0 };
        self.b_idle_spin = if m.disconnect[1] { 0.0 } else { 1.0 };
        if let Some(b) = &m.second {
            let c = cfg.coeffs();
            let eta = 1.0 - b.friction_torque_nm / b.curve.peak_torque_nm();
            let [cu, inv, fe, ed, c0] = b.loss_coeffs(&cfg.energy);
            self.b_speed_factor = c.b_speed_factor;
            self.b_drive_eff = eta;
            self.b_inv_drive_eff = 1.0 / eta;
            (self.b_max_torque_nm, self.b_power_w, self.b_power_w2) = (c.b_max_torque_nm, c.b_power_w, c.b_power_w2);
            (self.b_loss_cu, self.b_loss_fe, self.b_loss_ed, self.b_loss_0, self.b_loss_inv) = (cu, fe, ed, c0, inv);
            self.b_rotor_mass_kg = b.m1_kg;
            if let Some(map) = &b.loss_map {
                [self.b_map_w_scale, self.b_map_m_scale, self.b_map_p_scale] =
                    map.scale(b.curve.peak_torque_nm(), b.corner_speed_rad_s, b.p_n_w);
            }
        }
        self
    }

    /// Whether this is a two-motor configuration.
    #[inline(always)]
    pub fn two_motors(&self) -> bool {
        self.b_speed_factor > 0.0
    }
}

impl CycleCoeffs {
    /// Motor + inverter loss [W] at torque `m` [Nm] and speed `w` [rad/s]: the one loss
    /// formula (the WGSL twin is `loss_w` in `shaders/common.wgsl`); none at standstill.
    #[inline(always)]
    pub fn loss_w(&self, m: f64, w: f64) -> f64 {
        // Computed, then selected (not branched on): a lockstep of lanes then needs no
        // if-conversion, which the vectoriser does not do at 256 bits.
        let loss =
            self.loss_cu * m * m + self.loss_fe * w + self.loss_ed * w * w + self.loss_0 + self.loss_inv * m.abs();
        if w > 0.0 { loss } else { 0.0 }
    }

    /// The loss [W] at `(m, w)`: the loss model's, or where the configuration has one, its
    /// efficiency map's, read at the scaled coordinates and scaled (none at standstill either
    /// way).
    #[inline(always)]
    pub fn loss_with(&self, map: Option<&LossMap>, m: f64, w: f64) -> f64 {
        match map {
            None => self.loss_w(m, w),
            Some(map) if w > 0.0 => self.map_p_scale * map.at(m * self.map_m_scale, w * self.map_w_scale),
            Some(_) => 0.0,
        }
    }

    /// Motor 1's loss [W] at `(m, w)` (two motors): [`CycleCoeffs::loss_with`] with its own
    /// loss model or map.
    #[inline(always)]
    pub fn b_loss_with(&self, map: Option<&LossMap>, m: f64, w: f64) -> f64 {
        match map {
            None if w > 0.0 => {
                self.b_loss_cu * m * m
                    + self.b_loss_fe * w
                    + self.b_loss_ed * w * w
                    + self.b_loss_0
                    + self.b_loss_inv * m.abs()
            }
            Some(map) if w > 0.0 => self.b_map_p_scale * map.at(m * self.b_map_m_scale, w * self.b_map_w_scale),
            _ => 0.0,
        }
    }

    /// Whether the battery's discharge limit can bind (see [`interval_with`]).
    pub fn has_battery_limit(&self) -> bool {
        self.battery_q0_w != NO_BATTERY_LIMIT_W
    }

    /// The torque the battery's discharge limit allows at `w` (see
    /// [`super::curve::battery_torque`]).
    #[inline(always)]
    pub fn battery_torque_nm(&self, w: f64) -> f64 {
        battery_torque(self.battery_q0_w, self.loss_fe, self.loss_ed, self.loss_cu4, self.loss_inv, w)
    }
}

/// One interval's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalOut {
    /// Motor torque delivered [Nm] (negative: braking by the motor).
    pub torque_nm: f64,
    pub motor_speed_rad_s: f64,
    pub loss_w: f64,
    /// Battery power `P_b` [W] (negative: charging).
    pub battery_w: f64,
    /// Energy drawn from the battery `ΔE` [J] (negative: returned).
    pub energy_j: f64,
    pub missed: bool,
    /// Battery current [A] and terminal voltage [V] (with a circuit; 0 without).
    pub current_a: f64,
    pub voltage_v: f64,
    /// Two motors: the second motor's torque [Nm] and speed [rad/s], and the traction energy
    /// at the wheels [J] in total and on the front axle (0 while braking; 0 for one motor).
    pub torque_b_nm: f64,
    pub motor_speed_b_rad_s: f64,
    pub traction_j: f64,
    pub front_traction_j: f64,
}

/// The wheel force an interval asks for [N]: inertia, drag (with the wind where `WIND`),
/// rolling resistance and grade (the trace's `sin(grade)` where given, else the vehicle's).
#[inline(always)]
pub fn demand_n<const WIND: bool>(c: &CycleCoeffs, iv: &Interval, grade: Option<f64>) -> f64 {
    let v = iv.v_mean_m_s;
    let rel = if WIND { v - c.wind_speed_m_s } else { v };
    let resist = match grade {
        Some(sg) => c.rolling0_n + c.m2g_n * sg,
        None => c.resist0_n,
    };
    c.mass_kg * iv.accel_m_s2 + c.drag_kg_m * rel * rel.abs() + (resist + c.rolling1_n_s_m * v)
}

/// One interval of the backward-facing model. `grade` is the trace's `sin(grade)` where it
/// has one (`None`: the vehicle's own grade, folded into `resist0_n`). `envelope(w)` is the
/// full-throttle torque (the caller passes [`super::curve::zone_torque`] for analytic
/// curves, which is continuous at `w_max`, or the table with `w` held at `w_max`, which
/// drops to 0 above; above the speed cap the interval is missed either way). `WIND = false` drops the wind term for a configuration
/// without wind (bit-identical: `v − 0 = v`), `BATTERY = false` the battery's discharge limit
/// for one without (bit-identical: the limit is then far above any envelope; with it, the
/// envelope is `min(M_e(w), battery_torque(w))`, so that `P_b <= P_max`). Reciprocals are precomputed:
/// `M_n = F · (1/k)`, `M = M_n · (1/eta_d)`; the loss model is folded into constants
/// ([`Energy::loss_coeffs`]), or `map` (the configuration's efficiency map) gives the loss.
#[inline(always)]
pub fn interval_with<const WIND: bool, const BATTERY: bool>(
    c: &CycleCoeffs,
    iv: &Interval,
    grade: Option<f64>,
    envelope: impl Fn(f64) -> f64,
    map: Option<&LossMap>,
) -> IntervalOut {
    let v = iv.v_mean_m_s;
    let force = demand_n::<WIND>(c, iv, grade);
    let w = c.speed_factor * v;
    let m_net = force * c.inv_speed_factor;
    let m_demand = m_net * if m_net > 0.0 { c.inv_drive_eff } else { c.drive_eff };
    let e = if BATTERY { fmin(envelope(w), c.battery_torque_nm(w)) } else { envelope(w) };
    let over_cap = v > c.v_cap_m_s;
    // `|`, not `||`: both sides are computed anyway, and a select keeps the lanes' loop
    // free of branches.
    let missed = over_cap | (m_demand > e);
    let m = if over_cap { 0.0 } else { fmin(fmax(m_demand, -e), e) };
    let loss = c.loss_with(map, m, w);
    let p_m = fmax(m * w + loss, -c.regen_max_w);
    let p_b = p_m + c.aux_power_w;
    let energy = p_b * iv.dt_s * if p_b >= 0.0 { c.inv_sqrt_eta_b } else { c.sqrt_eta_b };
    IntervalOut {
        torque_nm: m,
        motor_speed_rad_s: w,
        loss_w: loss,
        battery_w: p_b,
        energy_j: energy,
        missed,
        current_a: 0.0,
        voltage_v: 0.0,
        torque_b_nm: 0.0,
        motor_speed_b_rad_s: 0.0,
        traction_j: 0.0,
        front_traction_j: 0.0,
    }
}

/// One interval of a two-motor configuration (analytic curves, the loss model): the demand
/// as [`interval_with`] computes it, then the split of the wheel force between the axles that
/// draws the least electrical power. In magnitudes `u = |F|`, motor `k` carrying `u_k` draws
/// `P_k = A_k u_k² + c_k u_k + spin_k(w_k)` (torque `M_k = g_k u_k`, `g_k = 1/(k_k eta_k)`
/// driving and `eta_k/k_k` braking; `A_k = a_cu g_k²`, `c_k = ± g_k w_k + a_inv g_k`). The
/// least of three candidates is taken, exact for this model (no split grid): the optimum of
/// the convex quadratic with both motors turning, clamped to what each envelope allows;
/// motor 0 alone (motor 1 idle: its spin losses, or none where its clutch disconnects it);
/// motor 1 alone. Coasting, both idle. Driving beyond both envelopes is missed (both at
/// their envelopes); braking beyond them goes to the friction brakes. The battery limit:
/// missed where the least power exceeds `P_max − P_aux`.
#[inline(always)]
pub fn interval_two_with<const WIND: bool, const BATTERY: bool>(
    c: &CycleCoeffs,
    iv: &Interval,
    grade: Option<f64>,
    envelope_a: impl Fn(f64) -> f64,
    envelope_b: impl Fn(f64) -> f64,
) -> IntervalOut {
    interval_two_core::<WIND, BATTERY>(c, iv, grade, envelope_a, envelope_b, None)
}

/// Coarse points of the split grid a two-motor interval with an efficiency map searches
/// ([`interval_two_mapped`]), and the fine points around the coarse best.
pub const SPLIT_COARSE: u32 = 32;
pub const SPLIT_FINE: u32 = 16;

/// [`interval_two_with`] where either motor has an efficiency map (`maps`: motor 0's, motor
/// 1's; `None` for the loss model). The loss is then no quadratic, and the split with both
/// motors turning is searched on a grid: motor 0's share of the wheel force over its feasible
/// range `[lo, hi]` at [`SPLIT_COARSE`] + 1 points, then [`SPLIT_FINE`] + 1 points over the two
/// coarse cells around the best: a resolution of `(hi − lo) / 256`. Each motor alone (the
/// other idle: its map at zero torque, or nothing with a clutch) and both idle are compared
/// as without a map.
#[inline(always)]
pub fn interval_two_mapped(
    c: &CycleCoeffs,
    iv: &Interval,
    grade: Option<f64>,
    envelope_a: impl Fn(f64) -> f64,
    envelope_b: impl Fn(f64) -> f64,
    maps: [Option<&LossMap>; 2],
) -> IntervalOut {
    match maps {
        [None, None] => interval_two_core::<true, true>(c, iv, grade, envelope_a, envelope_b, None),
        m => interval_two_core::<true, true>(c, iv, grade, envelope_a, envelope_b, Some(m)),
    }
}

#[inline(always)]
fn interval_two_core<const WIND: bool, const BATTERY: bool>(
    c: &CycleCoeffs,
    iv: &Interval,
    grade: Option<f64>,
    envelope_a: impl Fn(f64) -> f64,
    envelope_b: impl Fn(f64) -> f64,
    maps: Option<[Option<&LossMap>; 2]>,
) -> IntervalOut {
    let v = iv.v_mean_m_s;
    let force = demand_n::<WIND>(c, iv, grade);
    let (w_a, w_b) = (c.speed_factor * v, c.b_speed_factor * v);
    let (e_a, e_b) = (envelope_a(w_a), envelope_b(w_b));
    let driving = force > 0.0;
    let sign = if driving { 1.0 } else { -1.0 };
    // Torque per newton at the wheels, each motor.
    let g_a = if driving { c.inv_speed_factor * c.inv_drive_eff } else { c.inv_speed_factor * c.drive_eff };
    let inv_kb = 1.0 / c.b_speed_factor;
    let g_b = if driving { inv_kb * c.b_inv_drive_eff } else { inv_kb * c.b_drive_eff };
    let (cap_a, cap_b) = (e_a / g_a, e_b / g_b);
    let u = force.abs();
    let over_cap = v > c.v_cap_m_s;
    let missed = over_cap || (driving && u > cap_a + cap_b);
    let u = if over_cap { 0.0 } else { fmin(u, cap_a + cap_b) };
    let moving = v > 0.0;
    let spin_a = if moving { c.loss_fe * w_a + c.loss_ed * w_a * w_a + c.loss_0 } else { 0.0 };
    let spin_b = if moving { c.b_loss_fe * w_b + c.b_loss_ed * w_b * w_b + c.b_loss_0 } else { 0.0 };
    // No power and no loss at standstill (as [`CycleCoeffs::loss_w`]).
    let on = if moving { 1.0 } else { 0.0 };
    let (q_a, q_b) = (on * c.loss_cu * g_a * g_a, on * c.b_loss_cu * g_b * g_b);
    let (l_a, l_b) = (on * (sign * g_a * w_a + c.loss_inv * g_a), on * (sign * g_b * w_b + c.b_loss_inv * g_b));
    let p_a = |x: f64| q_a * x * x + l_a * x;
    let p_b = |x: f64| q_b * x * x + l_b * x;
    // Both turning: the quadratic's optimum, clamped to [u − cap_b, cap_a] within [0, u].
    let lo = fmax(0.0, u - cap_b);
    let hi = fmin(u, cap_a);
    let star = (2.0 * q_b * u + l_b - l_a) / fmax(2.0 * (q_a + q_b), 1e-300);
    let u_both = fmin(fmax(star, lo), hi);
    let both = p_a(u_both) + p_b(u - u_both) + spin_a + spin_b;
    let idle_a = c.a_idle_spin * spin_a;
    let idle_b = c.b_idle_spin * spin_b;
    let only_a = if u <= cap_a { p_a(u) + spin_a + idle_b } else { f64::INFINITY };
    let only_b = if u <= cap_b { p_b(u) + spin_b + idle_a } else { f64::INFINITY };
    let none = if u == 0.0 { idle_a + idle_b } else { f64::INFINITY };
    // With a map: the general power of each motor, searched on the split grid.
    let (both, u_both, only_a, only_b, none) = match maps {
        None => (both, u_both, only_a, only_b, none),
        Some([map_a, map_b]) => {
            let power_a = |x: f64| {
                let m = sign * g_a * x;
                m * w_a + c.loss_with(map_a, m, w_a)
            };
            let power_b = |x: f64| {
                let m = sign * g_b * x;
                m * w_b + c.b_loss_with(map_b, m, w_b)
            };
            let both_at = |x: f64| power_a(x) + power_b(u - x);
            let search = |from: f64, to: f64, n: u32| {
                let step = (to - from) / n as f64;
                let (mut best, mut at) = (f64::INFINITY, from);
                for j in 0..=n {
                    let x = fmin(from + step * j as f64, to);
                    let p = both_at(x);
                    if p < best {
                        (best, at) = (p, x);
                    }
                }
                (best, at, step)
            };
            let (_, x0, step) = search(lo, hi, SPLIT_COARSE);
            let (both, u_both, _) = search(fmax(lo, x0 - step), fmin(hi, x0 + step), SPLIT_FINE);
            let idle_a = c.a_idle_spin * c.loss_with(map_a, 0.0, w_a);
            let idle_b = c.b_idle_spin * c.b_loss_with(map_b, 0.0, w_b);
            let only_a = if u <= cap_a { power_a(u) + idle_b } else { f64::INFINITY };
            let only_b = if u <= cap_b { power_b(u) + idle_a } else { f64::INFINITY };
            let none = if u == 0.0 { idle_a + idle_b } else { f64::INFINITY };
            (both, u_both, only_a, only_b, none)
        }
    };
    // The least; ties go to both turning, then motor 0 alone.
    let (mut best, mut u_a) = (both, u_both);
    if only_a < best {
        (best, u_a) = (only_a, u);
    }
    if only_b < best {
        (best, u_a) = (only_b, 0.0);
    }
    if none < best {
        (best, u_a) = (none, 0.0);
    }
    let u_b = u - u_a;
    let p_m = fmax(best, -c.regen_max_w);
    // The battery limit at the terminals, `P_max − P_aux = q0 + a_0`: missed beyond it, and
    // no more drawn than it allows.
    let missed = missed || (BATTERY && p_m > c.battery_q0_w + c.loss_0);
    let p_m = if BATTERY { fmin(p_m, c.battery_q0_w + c.loss_0) } else { p_m };
    let p_b = p_m + c.aux_power_w;
    let energy = p_b * iv.dt_s * if p_b >= 0.0 { c.inv_sqrt_eta_b } else { c.sqrt_eta_b };
    let wheel_j = if driving { v * iv.dt_s } else { 0.0 };
    let u_front = if c.a_front > 0.0 { u_a } else { u_b };
    IntervalOut {
        torque_nm: sign * g_a * u_a,
        motor_speed_rad_s: w_a,
        loss_w: best - sign * (g_a * u_a * w_a + g_b * u_b * w_b),
        battery_w: p_b,
        energy_j: energy,
        missed,
        current_a: 0.0,
        voltage_v: 0.0,
        torque_b_nm: sign * g_b * u_b,
        motor_speed_b_rad_s: w_b,
        traction_j: u * wheel_j,
        front_traction_j: u_front * wheel_j,
    }
}

/// [`interval_with`] or, for a two-motor configuration (`TWO`), [`interval_two_with`]: the one
/// interval function of the lockstep, with its envelope for analytic curves.
#[inline(always)]
pub fn interval_zones<const WIND: bool, const BATTERY: bool, const TWO: bool>(
    c: &CycleCoeffs,
    iv: &Interval,
    grade: Option<f64>,
) -> IntervalOut {
    if TWO {
        interval_two_with::<WIND, BATTERY>(
            c,
            iv,
            grade,
            |w| super::curve::zone_torque(c.max_torque_nm, c.power_w, c.power_w2, w),
            |w| super::curve::zone_torque(c.b_max_torque_nm, c.b_power_w, c.b_power_w2, w),
        )
    } else {
        interval_with::<WIND, BATTERY>(
            c,
            iv,
            grade,
            |w| super::curve::zone_torque(c.max_torque_nm, c.power_w, c.power_w2, w),
            None,
        )
    }
}

/// The battery's circuit on one interval's terminal power `o.battery_w`, after
/// [`interval_with`] (configurations with a circuit, see [`super::battery`]): the
/// open-circuit voltage at the state of charge `1 − drawn_c / Q_usable` (the table's, scaled,
/// or the constant one), the current, the chemical energy drawn (`U I dt`, through `√eta_b`
/// as without a circuit), the terminal voltage; past the circuit's most power the interval
/// is missed. Returns the charge drawn [C].
#[inline(always)]
pub fn through_circuit(c: &CycleCoeffs, ocv: Option<&OcvTable>, o: &mut IntervalOut, dt_s: f64, drawn_c: f64) -> f64 {
    let u = match ocv {
        Some(t) => c.ocv_scale_v * t.at(1.0 - drawn_c * c.inv_charge_c),
        None => c.ocv_scale_v,
    };
    let (i, p_c, ok) = circuit(u, c.battery_r_ohm, o.battery_w);
    o.energy_j = p_c * dt_s * if p_c >= 0.0 { c.inv_sqrt_eta_b } else { c.sqrt_eta_b };
    o.current_a = i;
    o.voltage_v = u - c.battery_r_ohm * i;
    o.missed |= !ok;
    o.energy_j / u
}

/// [`interval_with`] for any configuration (wind and battery limit included).
#[inline(always)]
pub fn interval(c: &CycleCoeffs, iv: &Interval, grade: Option<f64>, envelope: impl Fn(f64) -> f64) -> IntervalOut {
    interval_mapped(c, iv, grade, envelope, None)
}

/// [`interval`] with the configuration's efficiency map, where it has one.
#[inline(always)]
pub fn interval_mapped(
    c: &CycleCoeffs,
    iv: &Interval,
    grade: Option<f64>,
    envelope: impl Fn(f64) -> f64,
    map: Option<&LossMap>,
) -> IntervalOut {
    interval_with::<true, true>(c, iv, grade, envelope, map)
}

/// The envelope of `cfg`'s curve at `w ≤ w_max`, for [`interval`] (any curve; the lockstep
/// inlines the zone formula instead).
pub fn envelope_of(cfg: &Config) -> impl Fn(f64) -> f64 + '_ {
    envelope_of_curve(&cfg.curve)
}

/// The envelope of `curve` at `w ≤ w_max` (see [`envelope_of`]; motor 1's, for two motors).
pub fn envelope_of_curve(curve: &Curve) -> impl Fn(f64) -> f64 + '_ {
    move |w| match curve {
        Curve::Zones(z) => {
            super::curve::zone_torque(z.max_torque_nm, z.power_w(), z.power_w() * z.constant_power_end_rad_s, w)
        }
        Curve::Table { table, scale } => scale * table.torque_nm(fmin(w, table.max_speed_rad_s())),
    }
}

/// The electrical power [W] that a change of gear state from `from` to `to` at the start of
/// interval `iv` costs, spread over the interval (docs/model.md, section 7a): each rotor's
/// kinetic energy changes by `½ (J k_to² − J k_from²) v0²` at the interval's start speed `v0`,
/// which the motor supplies (through its drive, `/ eta_d`) or recovers (`· eta_d`): a
/// motor-synchronised shift. 0 where the state does not change.
#[inline(always)]
pub fn sync_power_w(from: &CycleCoeffs, to: &CycleCoeffs, iv: &Interval) -> f64 {
    let v0 = iv.v_mean_m_s - 0.5 * iv.accel_m_s2 * iv.dt_s;
    let e = |dm: f64, eta: f64, inv_eta: f64| {
        let de = 0.5 * dm * v0 * v0;
        de * if de > 0.0 { inv_eta } else { eta }
    };
    let e_a = e(to.rotor_mass_kg - from.rotor_mass_kg, to.drive_eff, to.inv_drive_eff);
    let e_b = e(to.b_rotor_mass_kg - from.b_rotor_mass_kg, to.b_drive_eff, to.b_inv_drive_eff);
    (e_a + e_b) / iv.dt_s
}

/// `o` with the power `p_w` [W] of a change of gear ([`sync_power_w`]) drawn too: its battery
/// power and energy.
#[inline(always)]
pub fn with_sync(c: &CycleCoeffs, mut o: IntervalOut, p_w: f64, dt_s: f64) -> IntervalOut {
    o.battery_w += p_w;
    o.energy_j = o.battery_w * dt_s * if o.battery_w >= 0.0 { c.inv_sqrt_eta_b } else { c.sqrt_eta_b };
    o
}

/// The sums over a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleSums {
    /// Σ ΔE [J].
    pub energy_j: f64,
    /// Energy returned to the battery, Σ −ΔE over the intervals where ΔE < 0 [J].
    pub regen_j: f64,
    /// Σ Δt of missed intervals [s].
    pub missed_s: f64,
    /// Number of missed intervals.
    pub missed: u32,
    /// Distance driven in each gear [m] (multi-speed gearboxes; zero otherwise).
    pub gear_m: [f64; super::MAX_GEARS],
    /// With a circuit: the highest discharge current [A] and the lowest terminal voltage
    /// [V] (0: none seen).
    pub peak_current_a: f64,
    pub min_voltage_v: f64,
    /// Two motors: traction energy at the wheels [J], in total and on the front axle.
    pub traction_j: f64,
    pub front_traction_j: f64,
}

impl CycleSums {
    #[inline(always)]
    pub fn add(&mut self, iv: &Interval, o: &IntervalOut) {
        self.energy_j += o.energy_j;
        self.regen_j += if o.energy_j < 0.0 { -o.energy_j } else { 0.0 };
        self.missed_s += if o.missed { iv.dt_s } else { 0.0 };
        self.missed += o.missed as u32;
        self.traction_j += o.traction_j;
        self.front_traction_j += o.front_traction_j;
    }

    /// Record an interval's current and terminal voltage (configurations with a circuit).
    #[inline(always)]
    pub fn add_circuit(&mut self, o: &IntervalOut) {
        self.peak_current_a = fmax(self.peak_current_a, o.current_a);
        if self.min_voltage_v == 0.0 || o.voltage_v < self.min_voltage_v {
            self.min_voltage_v = o.voltage_v;
        }
    }
}

/// The metrics of one cycle, SI (what `<cycle>_…` names).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleMetrics {
    pub wh: f64,
    pub wh_per_km: f64,
    /// Energy from the wall to put the cycle's net battery energy back [Wh/km]:
    /// `wh_per_km / (√eta_b · eta_charger)`.
    pub wall_wh_per_km: f64,
    pub miss_s: f64,
    pub regen_wh: f64,
    /// Range to the reserve state of charge, driving the cycle repeatedly from full (see
    /// [`crate::sim::cycle::range_to_reserve`]), where the usable energy is given and the
    /// reserve is reached.
    pub range_km: Option<f64>,
    /// Usable energy over the one cycle's consumption, where the usable energy is given and
    /// the consumption is positive.
    pub range_estimate_km: Option<f64>,
    /// With a battery circuit: the highest discharge current [A], the lowest terminal
    /// voltage [V].
    pub peak_current_a: Option<f64>,
    pub min_voltage_v: Option<f64>,
    pub missed_intervals: u32,
    /// Share of the distance driven in each gear (multi-speed gearboxes).
    pub gear_share: [f64; super::MAX_GEARS],
    /// Two motors: the front axle's share of the traction energy at the wheels (0 where the
    /// cycle asks for none).
    pub front_share: f64,
}

impl CycleMetrics {
    /// The metrics of one cycle's sums and, where the range run was made, its distance to
    /// the reserve [m].
    pub fn new(s: &CycleSums, distance_m: f64, e: &Energy, range_m: Option<f64>) -> Self {
        let wh = s.energy_j / 3600.0;
        let wh_per_km = wh / (distance_m / 1000.0);
        let usable_j = e.usable_j;
        CycleMetrics {
            wh,
            wh_per_km,
            wall_wh_per_km: wh_per_km / (e.round_trip_efficiency.sqrt() * e.charger_efficiency),
            miss_s: s.missed_s,
            regen_wh: s.regen_j / 3600.0,
            range_km: range_m.map(|m| m / 1000.0),
            range_estimate_km: usable_j.filter(|_| wh_per_km > 0.0).map(|j| j / 3600.0 / wh_per_km),
            peak_current_a: e.circuit.then_some(s.peak_current_a),
            min_voltage_v: e.circuit.then_some(s.min_voltage_v),
            missed_intervals: s.missed,
            gear_share: s.gear_m.map(|d| if distance_m > 0.0 { d / distance_m } else { 0.0 }),
            front_share: if s.traction_j > 0.0 { s.front_traction_j / s.traction_j } else { 0.0 },
        }
    }
}

/// Motor + inverter efficiency at torque `m` and speed `w` (`None` at standstill or zero
/// torque): motoring `M w / (M w + P_loss)`, generating `(|M w| − P_loss) / |M w|` (can be
/// negative where the losses exceed what is recovered).
pub fn efficiency(c: &CycleCoeffs, map: Option<&LossMap>, m: f64, w: f64) -> Option<f64> {
    let p = m * w;
    if w <= 0.0 || p == 0.0 {
        return None;
    }
    let loss = c.loss_with(map, m, w);
    Some(if p > 0.0 { p / (p + loss) } else { (-p - loss) / -p })
}
