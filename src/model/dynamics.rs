//! The right-hand side of the equation of motion (paper eq. 5), as per-configuration
//! constants ([`Coeffs`]) and one pure, branch-free function of speed ([`Coeffs::accel`]).
//!
//! `m dv/dt = F_T − (F_D + F_r + F_g)`, with `F_T = (M_e(w) − M_mu sign(w)) · 2i/d_w` clipped
//! to the tyre limit when that option is on. The WGSL kernel (`shaders/scan.wgsl`) and the
//! CPU lockstep (`sim::cpu`) mirror [`accel_zones`] line by line; the motor-frame form
//! (eq. 13) is [`Coeffs::motor_frame_dw_dt`], kept for the test that both frames agree.

use super::curve::{NO_BATTERY_LIMIT_W, battery_torque};
use super::{Config, Curve, DriveAxle};

/// A traction limit that never binds (used when the option is off).
pub const NO_TRACTION_LIMIT_N: f64 = 1e30;

/// The per-configuration coefficients of the body-frame dynamics, listed once, in the order
/// the WGSL `Params` struct holds them. `for_each_coeff!(m)` expands to
/// `m! { /// doc  name, ... }`: [`Coeffs`] here, the CPU lockstep's structure-of-arrays
/// (`sim::cpu`) and the GPU's `GpuParams` (`sim::params`) are all generated from it, so a
/// coefficient added here is a compile error until the places that construct a `Coeffs` set
/// it, and a layout-test failure until `shaders/scan.wgsl` declares it (tests/gpu.rs).
macro_rules! for_each_coeff {
    ($m:ident $(, $a:tt)*) => {
        $m! { $($a),* ;
            /// `k = 2 i / d_w` [rad/m].
            speed_factor,
            /// Peak torque `M_max` [Nm] (analytic curves).
            max_torque_nm,
            /// Constant power of zone 2, `P = M_max w_1` [W] (analytic curves).
            power_w,
            /// `P · w_2` [W·rad/s] (analytic curves).
            power_w2,
            /// `w_max` [rad/s].
            max_speed_rad_s,
            /// Friction torque seen as a force on the body, `M_mu · k` [N].
            friction_force_n,
            /// Speed-independent resistance `f0 m2 g + m2 g sin(alpha)` [N].
            resist0_n,
            /// Rolling resistance per m/s, `f0 m2 g · 3.6/161` [N·s/m].
            resist1_n_s_m,
            /// `½ rho Cd A` [kg/m].
            drag_kg_m,
            /// Wind along the direction of travel (tailwind > 0) [m/s].
            wind_speed_m_s,
            /// `1/m` [1/kg].
            inv_mass_1_kg,
            /// Speed cap `w_max / k` [m/s].
            v_cap_m_s,
            /// Traction limit `F ≤ a − b·R` as a function of the resistance `R` (the load
            /// transfer solved in closed form); `a` = [`NO_TRACTION_LIMIT_N`] when off.
            traction_a_n,
            /// `b` of the traction limit; 0 when off.
            traction_b,
            /// The battery's discharge limit as a torque limit
            /// ([`super::curve::battery_torque`]): `q0 = P_max - P_aux - a_0` [W]
            /// ([`NO_BATTERY_LIMIT_W`] when none), `a_fe`, `a_ed` and `4 a_cu` of the loss model.
            battery_q0_w,
            battery_fe,
            battery_ed,
            battery_cu4,
            /// `a_inv` of the loss model (with a limit; 0 without).
            battery_inv,
            /// `1 / launch_ramp_s` [1/s]: the torque ramps in linearly over the first
            /// `launch_ramp_s` of a full-throttle run; 0 when there is no ramp.
            inv_launch_ramp_1_s,
            /// The second motor of a two-motor configuration ([`accel_two_with`]): its
            /// `k_b = 2 i_b / d_w` [rad/m] (0: one motor), envelope (`M_max`, `P`, `P w_2`),
            /// friction as a force `M_mu,b k_b` [N] and its terms of the battery limit
            /// (`a_fe`, `a_ed`, `4 a_cu`, `a_inv`; 0 without a limit).
            b_speed_factor,
            b_max_torque_nm,
            b_power_w,
            b_power_w2,
            b_friction_force_n,
            b_battery_fe,
            b_battery_ed,
            b_battery_cu4,
            b_battery_inv,
            /// Two driven axles with the tyre limit: the grip of motor 0's and motor 1's
            /// axle at rest, `mu m2 g x` [N] ([`NO_TRACTION_LIMIT_N`] when off), and
            /// `1 / (m - s beta)` for each axle slipping alone (`s` = +1 rear, −1 front,
            /// `beta = mu m2 h / L`) [1/kg].
            grip_a_n,
            grip_b_n,
            inv_mass_a_slip_1_kg,
            inv_mass_b_slip_1_kg,
        }
    };
}
pub(crate) use for_each_coeff;

/// Generate a coefficient struct `$s` (all `f64`, with its field names and values) from a
/// list such as [`for_each_coeff`]'s.
macro_rules! define_coeffs {
    ($(#[$sdoc:meta])* $s:ident ; $($(#[$doc:meta])* $name:ident),* $(,)?) => {
        $(#[$sdoc])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $s {
            $($(#[$doc])* pub $name: f64,)*
        }

        impl $s {
            /// The coefficient names, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            /// `(name, value)` of every coefficient, in declaration order.
            pub fn named_values(&self) -> [(&'static str, f64); Self::NAMES.len()] {
                [$((stringify!($name), self.$name)),*]
            }
        }
    };
}
pub(crate) use define_coeffs;
for_each_coeff!(define_coeffs, Coeffs);

impl Coeffs {
    pub fn new(cfg: &Config) -> Self {
        let k = cfg.speed_factor();
        let g = cfg.gravity_m_s2;
        let m2 = cfg.m2_kg;
        let m = cfg.m_total_kg;
        let [max_torque_nm, power_w, power_w2] = zone_coeffs(&cfg.curve);
        let max_speed_rad_s = cfg.curve.max_speed_rad_s();
        // Load transfer: N = m2 g x + s m2 h a / L with a = (F − R)/m and s = +1 (rear drive)
        // or −1 (front). Setting F = mu N and solving for F gives F = (A − B R) with
        // A = mu m2 g x / (1 − s mu m2 h/(L m)) and B = s mu m2 h/(L m) / (1 − s mu m2 h/(L m)).
        let (traction_a_n, traction_b) = match cfg.traction {
            None => (NO_TRACTION_LIMIT_N, 0.0),
            Some(t) => {
                let s = match t.drive {
                    DriveAxle::Rear => 1.0,
                    DriveAxle::Front => -1.0,
                };
                let q = s * t.friction_coefficient * m2 * t.cg_height_m / (t.wheelbase_m * m);
                let a = t.friction_coefficient * m2 * g * t.static_drive_axle_fraction / (1.0 - q);
                (a, q / (1.0 - q))
            }
        };
        let [a_cu, a_inv, a_fe, a_ed, a_0] = cfg.energy.loss_coeffs(cfg.p_n_w, cfg.curve.peak_torque_nm());
        let limited = cfg.energy.has_discharge_limit();
        let second = cfg.second();
        let [b_cu, b_inv, b_fe, b_ed, b_0] = second.map_or([0.0; 5], |b| b.loss_coeffs(&cfg.energy));
        let (b_speed_factor, b_zone) = match second {
            Some(b) => (b.speed_factor(cfg.wheel_diameter_m), zone_coeffs(&b.curve)),
            None => (0.0, [0.0; 3]),
        };
        // Two driven axles: each axle's grip mu N with N = m2 g x + s m2 h a / L.
        let (mut traction_a_n, mut traction_b) = (traction_a_n, traction_b);
        let (grip_a_n, grip_b_n, inv_mass_a_slip_1_kg, inv_mass_b_slip_1_kg) = match (second, cfg.traction) {
            (Some(_), Some(t)) => {
                (traction_a_n, traction_b) = (NO_TRACTION_LIMIT_N, 0.0);
                let grip = t.friction_coefficient * m2 * g;
                let x = t.static_drive_axle_fraction;
                let sb = slip_beta(cfg);
                (grip * x, grip * (1.0 - x), 1.0 / (m - sb), 1.0 / (m + sb))
            }
            _ => (NO_TRACTION_LIMIT_N, NO_TRACTION_LIMIT_N, 1.0 / m, 1.0 / m),
        };
        // The battery limit's share of the spin losses: both motors' constant terms.
        let a_0 = a_0 + if limited { b_0 } else { 0.0 };
        Coeffs {
            speed_factor: k,
            max_torque_nm,
            power_w,
            power_w2,
            max_speed_rad_s,
            friction_force_n: cfg.friction_torque_nm * k,
            resist0_n: cfg.road_a_n + m2 * g * cfg.grade_rad.sin(),
            resist1_n_s_m: cfg.road_b_n_s_m,
            drag_kg_m: cfg.road_c_kg_m,
            wind_speed_m_s: cfg.wind_speed_m_s,
            inv_mass_1_kg: 1.0 / m,
            v_cap_m_s: cfg.speed_cap_m_s(),
            traction_a_n,
            traction_b,
            battery_q0_w: cfg.energy.battery_q0_w(a_0),
            battery_fe: if limited { a_fe } else { 0.0 },
            battery_ed: if limited { a_ed } else { 0.0 },
            battery_cu4: if limited { 4.0 * a_cu } else { 0.0 },
            battery_inv: if limited { a_inv } else { 0.0 },
            inv_launch_ramp_1_s: if cfg.launch_ramp_s > 0.0 { 1.0 / cfg.launch_ramp_s } else { 0.0 },
            b_speed_factor,
            b_max_torque_nm: b_zone[0],
            b_power_w: b_zone[1],
            b_power_w2: b_zone[2],
            b_friction_force_n: second.map_or(0.0, |b| b.friction_torque_nm * b_speed_factor),
            b_battery_fe: if limited { b_fe } else { 0.0 },
            b_battery_ed: if limited { b_ed } else { 0.0 },
            b_battery_cu4: if limited { 4.0 * b_cu } else { 0.0 },
            b_battery_inv: if limited { b_inv } else { 0.0 },
            grip_a_n,
            grip_b_n,
            inv_mass_a_slip_1_kg,
            inv_mass_b_slip_1_kg,
        }
    }

    /// Whether this is a two-motor configuration.
    #[inline(always)]
    pub fn two_motors(&self) -> bool {
        self.b_speed_factor > 0.0
    }

    /// The launch ramp's torque factor for the step `[t_k, t_k + dt]`, given its midpoint
    /// `t_mid = (k + 1/2) dt`: `min(1, t_mid / launch_ramp_s)` (the ramp's mean over the step,
    /// exact except in the step where it ends), 1 without a ramp.
    #[inline(always)]
    pub fn launch_factor(&self, t_mid: f64) -> f64 {
        if self.inv_launch_ramp_1_s > 0.0 { super::fmin(1.0, t_mid * self.inv_launch_ramp_1_s) } else { 1.0 }
    }

    /// Whether the battery's discharge limit, not the envelope, sets the full-throttle torque
    /// at body speed `v` (of either motor: the shared factor of [`battery_share`]).
    pub fn battery_binds(&self, cfg: &Config, v: f64) -> bool {
        let w = self.speed_factor * v;
        if !self.two_motors() {
            return w > 0.0 && self.battery_torque_nm(w) < cfg.curve.torque_nm(w);
        }
        let w_b = self.b_speed_factor * v;
        let (m_a, m_b) = self.two_envelopes_nm(cfg, v);
        w > 0.0 && battery_share(self, w, m_a, w_b, m_b) < 1.0
    }

    /// The drive force [N] at full throttle at speed `v` holding a steady speed (`a = 0`):
    /// each motor's force less its friction, within its axle's grip at rest (the tyre limit
    /// of the load-transfer form at `F = R`, `a_t / (1 + b_t)`, for one driven axle).
    pub fn steady_drive_force_n(&self, cfg: &Config, v: f64) -> f64 {
        let w = super::fmin(self.speed_factor * v, self.max_speed_rad_s);
        if !self.two_motors() {
            let m = self.full_torque_nm(cfg, w);
            return super::fmin(
                m * self.speed_factor - self.friction_force_n,
                self.traction_a_n / (1.0 + self.traction_b),
            );
        }
        let w_b = self.b_speed_factor * v;
        let (m_a, m_b) = self.two_envelopes_nm(cfg, v);
        let l = battery_share(self, w, m_a, w_b, m_b);
        let d_a = m_a * l * self.speed_factor - self.friction_force_n;
        let d_b = m_b * l * self.b_speed_factor - self.b_friction_force_n;
        super::fmin(d_a, self.grip_a_n) + super::fmin(d_b, self.grip_b_n)
    }

    /// The torques [Nm] both motors of a two-motor configuration deliver at full throttle at
    /// speed `v` (no launch ramp): their envelopes under the battery factor, each cut where
    /// its axle's tyres slip (the axle force `min(D_k, grip_k + s_k beta a)` at the
    /// acceleration [`accel_two_with`] gives, friction added back), and at the speed cap only
    /// what holds the speed, shared in proportion. For traces and plots.
    pub fn two_torques_nm(&self, cfg: &Config, v: f64) -> (f64, f64) {
        let (m_a, m_b) = self.two_envelopes_nm(cfg, v);
        let a = accel_two_from::<true, true>(self, v, 1.0, m_a, m_b);
        let (w_a, w_b) = (self.speed_factor * v, self.b_speed_factor * v);
        let l = battery_share(self, w_a, m_a, w_b, m_b);
        let (m_a, m_b) = if v <= self.v_cap_m_s { (m_a * l, m_b * l) } else { (0.0, 0.0) };
        let moving = v > 0.0;
        let fric_a = if moving { self.friction_force_n } else { 0.0 };
        let fric_b = if moving { self.b_friction_force_n } else { 0.0 };
        let m = 1.0 / self.inv_mass_1_kg;
        // grip_k + s_k beta a, with s_k beta = m − 1/inv_mass_k_slip.
        let f_a =
            super::fmin(m_a * self.speed_factor - fric_a, self.grip_a_n + (m - 1.0 / self.inv_mass_a_slip_1_kg) * a);
        let f_b =
            super::fmin(m_b * self.b_speed_factor - fric_b, self.grip_b_n + (m - 1.0 / self.inv_mass_b_slip_1_kg) * a);
        let (mut t_a, mut t_b) = ((f_a + fric_a) / self.speed_factor, (f_b + fric_b) / self.b_speed_factor);
        if v >= self.v_cap_m_s {
            let res = self.resistance_n(v);
            let drive = t_a * self.speed_factor + t_b * self.b_speed_factor;
            let hold = res + fric_a + fric_b;
            if drive > hold && drive > 0.0 {
                (t_a, t_b) = (t_a * hold / drive, t_b * hold / drive);
            }
        }
        (t_a, t_b)
    }

    /// Both motors' full-throttle envelopes [Nm] at body speed `v` of a two-motor
    /// configuration, for any curves: an analytic curve through the zone formula on these
    /// coefficients (what the lockstep inlines, so bit for bit the same), a table through
    /// `cfg`, read at most at its last point (as the kernels do). Neither battery limit nor ramp.
    #[inline]
    pub fn two_envelopes_nm(&self, cfg: &Config, v: f64) -> (f64, f64) {
        let (w_a, w_b) = (self.speed_factor * v, self.b_speed_factor * v);
        let m_a = match &cfg.curve {
            t @ Curve::Table { .. } => t.torque_nm(super::fmin(w_a, t.max_speed_rad_s())),
            Curve::Zones(_) => super::curve::zone_torque(self.max_torque_nm, self.power_w, self.power_w2, w_a),
        };
        let m_b = match cfg.second().map(|b| &b.curve) {
            Some(t @ Curve::Table { .. }) => t.torque_nm(super::fmin(w_b, t.max_speed_rad_s())),
            _ => super::curve::zone_torque(self.b_max_torque_nm, self.b_power_w, self.b_power_w2, w_b),
        };
        (m_a, m_b)
    }

    /// The torque the battery's discharge limit allows at motor speed `w`.
    #[inline(always)]
    pub fn battery_torque_nm(&self, w: f64) -> f64 {
        battery_torque(self.battery_q0_w, self.battery_fe, self.battery_ed, self.battery_cu4, self.battery_inv, w)
    }

    /// Resistance `F_D + F_r + F_g` [N] at body speed `v`.
    #[inline(always)]
    pub fn resistance_n(&self, v: f64) -> f64 {
        self.resistance_with::<true>(v)
    }

    /// [`Coeffs::resistance_n`] with the wind term compiled in or out (`WIND = false` is bit
    /// for bit the same where the wind is 0: `v - 0.0 == v`): the one resistance formula.
    #[inline(always)]
    pub fn resistance_with<const WIND: bool>(&self, v: f64) -> f64 {
        let rel = if WIND { v - self.wind_speed_m_s } else { v };
        self.resist0_n + self.resist1_n_s_m * v + self.drag_kg_m * rel * rel.abs()
    }

    /// Acceleration with no drive force (during a shift the motor is decoupled):
    /// `−(F_D + F_r + F_g) / m`, `m` being this set's mass (`m2 + m3` in neutral).
    #[inline(always)]
    pub fn coast_accel(&self, v: f64) -> f64 {
        -self.resistance_n(v) * self.inv_mass_1_kg
    }

    /// Tractive force from a motor torque `m_e` at body speed `v`, friction and tyre limit
    /// applied, given the resistance `res` [N].
    #[inline(always)]
    pub fn traction_n(&self, m_e: f64, v: f64, res: f64) -> f64 {
        let fric = if v > 0.0 { self.friction_force_n } else { 0.0 };
        super::fmin(m_e * self.speed_factor - fric, self.traction_a_n - self.traction_b * res)
    }

    /// Net force [N] at speed `v` for any curve (the table is evaluated through `cfg`) at full
    /// torque; torque is zero above the speed cap (tested in the body frame, see `zone_torque`).
    pub fn net_force_n(&self, cfg: &Config, v: f64) -> f64 {
        self.net_force_ramped_n(cfg, v, 1.0)
    }

    /// The full-throttle torque at motor speed `w <= w_max` for any curve (the table is
    /// evaluated through `cfg`): the envelope, or the battery's limit where that is lower.
    pub fn full_torque_nm(&self, cfg: &Config, w: f64) -> f64 {
        super::fmin(cfg.curve.torque_nm(w), self.battery_torque_nm(w))
    }

    /// [`Coeffs::net_force_n`] with the torque times the launch factor `ramp`.
    pub fn net_force_ramped_n(&self, cfg: &Config, v: f64, ramp: f64) -> f64 {
        if self.two_motors() {
            let (m_a, m_b) = self.two_envelopes_nm(cfg, v);
            return accel_two_from::<true, true>(self, v, ramp, m_a, m_b) / self.inv_mass_1_kg;
        }
        let res = self.resistance_n(v);
        let w = super::fmin(self.speed_factor * v, self.max_speed_rad_s);
        let m_e = self.full_torque_nm(cfg, w) * ramp;
        let m_e = if v <= self.v_cap_m_s { m_e } else { 0.0 };
        self.traction_n(m_e, v, res) - res
    }

    /// Acceleration [m/s²] for an analytic (zone) curve: the hot-loop function.
    #[inline(always)]
    pub fn accel(&self, v: f64) -> f64 {
        accel_zones(self, v)
    }

    /// Motor-frame form (eq. 13): `dw/dt = (M_e − M_m) / J`, with
    /// `J = J1 + (m2 + m3) d_w²/(4 i²)` and `M_m = M_mu sign(w) + R d_w/(2i)`.
    pub fn motor_frame_dw_dt(cfg: &Config, w: f64) -> f64 {
        let k = cfg.speed_factor();
        let v = w / k;
        let j = cfg.rotor_inertia_kg_m2 + (cfg.m2_kg + cfg.m3_kg) / (k * k);
        let c = Coeffs::new(cfg);
        let sign = if w > 0.0 { 1.0 } else { 0.0 };
        let load = cfg.friction_torque_nm * sign + c.resistance_n(v) / k;
        (cfg.curve.torque_nm(w) - load) / j
    }
}

/// `s beta` of a two-motor configuration with the tyre limit (`beta = mu m2 h / L`, `s` = +1
/// where motor 0 drives the rear axle, −1 the front): an axle slipping alone moves the mass
/// its load transfer acts on to `m ∓ s beta`. 0 without the limit or a second motor.
pub fn slip_beta(cfg: &Config) -> f64 {
    match (cfg.second(), cfg.traction) {
        (Some(_), Some(t)) => {
            let s = match t.drive {
                DriveAxle::Rear => 1.0,
                DriveAxle::Front => -1.0,
            };
            s * (t.friction_coefficient * cfg.m2_kg * t.cg_height_m / t.wheelbase_m)
        }
        _ => 0.0,
    }
}

/// `[M_max, P, P w_2]` of an analytic curve (zeros for a table, which is evaluated apart).
fn zone_coeffs(curve: &Curve) -> [f64; 3] {
    match curve {
        Curve::Zones(z) => [z.max_torque_nm, z.power_w(), z.power_w() * z.constant_power_end_rad_s],
        Curve::Table { .. } => [0.0; 3],
    }
}

/// The factor `λ ≤ 1` on both motors' torques `m_a`, `m_b` (at motor speeds `w_a`, `w_b`) that
/// keeps their electrical power within the battery's discharge limit: the `λ` with
/// `Σ (a_cu λ² M² + (w + a_inv) λ M + a_fe w + a_ed w²) = P_max − P_aux − Σ a_0`, in the form
/// without cancellation (as [`super::curve::battery_torque`] for one motor, which it equals
/// there: `λ M = M_b`). 1 at standstill and without a limit.
#[inline(always)]
pub fn battery_share(c: &Coeffs, w_a: f64, m_a: f64, w_b: f64, m_b: f64) -> f64 {
    let q = super::fmax(
        c.battery_q0_w
            - (c.battery_fe * w_a + c.battery_ed * w_a * w_a)
            - (c.b_battery_fe * w_b + c.b_battery_ed * w_b * w_b),
        0.0,
    );
    let b = m_a * (w_a + c.battery_inv) + m_b * (w_b + c.b_battery_inv);
    let a4 = c.battery_cu4 * m_a * m_a + c.b_battery_cu4 * m_b * m_b;
    let l = 2.0 * q / (b + (b * b + a4 * q).sqrt());
    if w_a > 0.0 { super::fmin(l, 1.0) } else { 1.0 }
}

/// Body acceleration of a two-motor configuration (analytic curves), the twin of
/// [`accel_zones_with`]: both motors on their envelopes (`λ` of [`battery_share`] and the
/// launch ramp on both), friction of each, and with the tyre limit each axle's force
/// `F_k = min(D_k, grip_k + s_k beta a)` under load transfer. The acceleration then solves
/// `m a = F_a(a) + F_b(a) − R`: the right side less `m a` is concave and decreasing in `a`,
/// so its root is the least of the roots of its four linear pieces (neither axle slipping,
/// either alone, both) — closed form, no iteration.
#[inline(always)]
pub fn accel_two_with<const WIND: bool, const LIMITS: bool>(c: &Coeffs, v: f64, ramp: f64) -> f64 {
    let (w_a, w_b) = (c.speed_factor * v, c.b_speed_factor * v);
    let m_a = super::curve::zone_torque(c.max_torque_nm, c.power_w, c.power_w2, w_a);
    let m_b = super::curve::zone_torque(c.b_max_torque_nm, c.b_power_w, c.b_power_w2, w_b);
    accel_two_from::<WIND, LIMITS>(c, v, ramp, m_a, m_b)
}

/// [`accel_two_with`] for envelopes `m_a`, `m_b` [Nm] given at speed `v` (any curves: the
/// reference passes [`Coeffs::two_envelopes_nm`]).
#[inline(always)]
pub fn accel_two_from<const WIND: bool, const LIMITS: bool>(c: &Coeffs, v: f64, ramp: f64, m_a: f64, m_b: f64) -> f64 {
    let (w_a, w_b) = (c.speed_factor * v, c.b_speed_factor * v);
    let l = if LIMITS { battery_share(c, w_a, m_a, w_b, m_b) * ramp } else { 1.0 };
    let on = v <= c.v_cap_m_s;
    let m_a = if on { m_a * l } else { 0.0 };
    let m_b = if on { m_b * l } else { 0.0 };
    let res = c.resistance_with::<WIND>(v);
    let moving = v > 0.0;
    let d_a = m_a * c.speed_factor - if moving { c.friction_force_n } else { 0.0 };
    let d_b = m_b * c.b_speed_factor - if moving { c.b_friction_force_n } else { 0.0 };
    let free = (d_a + d_b - res) * c.inv_mass_1_kg;
    if LIMITS {
        let a_slips = (c.grip_a_n + d_b - res) * c.inv_mass_a_slip_1_kg;
        let b_slips = (d_a + c.grip_b_n - res) * c.inv_mass_b_slip_1_kg;
        let both = (c.grip_a_n + c.grip_b_n - res) * c.inv_mass_1_kg;
        super::fmin(super::fmin(free, a_slips), super::fmin(b_slips, both))
    } else {
        free
    }
}

/// Body acceleration for an analytic curve: the one function the lockstep CPU path inlines
/// per lane and the shader mirrors. One division (inside the zone formula).
#[inline(always)]
pub fn accel_zones(c: &Coeffs, v: f64) -> f64 {
    accel_zones_with::<true, true>(c, v, 1.0)
}

/// [`accel_zones`] with the wind term and the limits (tyres, battery) compiled in or out. With
/// `WIND = false` for a configuration whose wind is 0 and `LIMITS = false` for one without
/// either limit, the result is bit for bit the general one (`v - 0.0 == v`,
/// `min(F, 1e30 - 0·R) == F`, and the battery's torque without a limit is far above the
/// envelope); the lockstep uses this to save the operations per step. `ramp` is the launch
/// ramp's torque factor ([`Coeffs::launch_factor`]; `LIMITS = false` needs it to be 1).
#[inline(always)]
pub fn accel_zones_with<const WIND: bool, const LIMITS: bool>(c: &Coeffs, v: f64, ramp: f64) -> f64 {
    let w = c.speed_factor * v;
    let m_e = super::curve::zone_torque(c.max_torque_nm, c.power_w, c.power_w2, w);
    let m_e = if LIMITS { super::fmin(m_e, c.battery_torque_nm(w)) * ramp } else { m_e };
    let m_e = if v <= c.v_cap_m_s { m_e } else { 0.0 };
    let res = c.resistance_with::<WIND>(v);
    let fric = if v > 0.0 { c.friction_force_n } else { 0.0 };
    let ft = m_e * c.speed_factor - fric;
    let ft = if LIMITS { super::fmin(ft, c.traction_a_n - c.traction_b * res) } else { ft };
    (ft - res) * c.inv_mass_1_kg
}

impl Coeffs {
    /// Whether the wind term, both limits (tyres, battery) and the launch ramp vanish (see
    /// [`accel_zones_with`]). The one place
    /// that decides it: the CPU lockstep (per block) and the GPU kernel (per run, through
    /// [`all_simple`]) both ask here.
    pub fn is_simple(&self) -> bool {
        self.wind_speed_m_s == 0.0
            && self.grip_a_n == NO_TRACTION_LIMIT_N
            && self.grip_b_n == NO_TRACTION_LIMIT_N
            && self.traction_b == 0.0
            && self.traction_a_n == NO_TRACTION_LIMIT_N
            && self.battery_q0_w == NO_BATTERY_LIMIT_W
            && self.inv_launch_ramp_1_s == 0.0
    }
}

/// Whether every configuration of a batch may take the body without wind and tyre-limit
/// terms (bit-identical where [`Coeffs::is_simple`] holds).
pub fn all_simple(coeffs: &[Coeffs]) -> bool {
    coeffs.iter().all(Coeffs::is_simple)
}
