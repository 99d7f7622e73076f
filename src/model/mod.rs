//! The longitudinal EV model of Sieklucki (2021) (docs/model.md, sections 1–3).
//!
//! [`params`] holds the physical inputs as a scan file states them; [`Design::resolve`] turns
//! them, once, into a [`Config`] — every derived quantity (`m1`, coupled `m2` and `J1`, `P_N`,
//! `M_mu`, `v_cap`) computed in one place. [`dynamics`] is the pure right-hand side that the
//! CPU simulators and the WGSL kernel all mirror.

pub mod battery;
pub mod csv;
pub mod curve;
pub mod dynamics;
pub mod energy;
pub mod lossmap;
pub mod params;
pub mod plausible;
pub mod registry;
pub mod trace;

pub use curve::{Curve, TableError, TorqueTable, ZoneCurve};
pub use dynamics::Coeffs;
pub use params::{Design, DriveAxle, MotorKind};

/// `min` for numbers known not to be NaN: one instruction (`f64::min` also handles NaN,
/// which costs a compare and a blend per call in the vectorised hot loop).
#[inline(always)]
pub fn fmin(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// `max` for numbers known not to be NaN (see [`fmin`]).
#[inline(always)]
pub fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// Standard ¼ statute mile [m] (the paper prints 402.5 m).
pub const QUARTER_MILE_M: f64 = 402.336;
/// 100 km/h in m/s.
pub const V100_M_S: f64 = 100.0 / 3.6;
/// 1 mph in m/s.
pub const MPH_M_S: f64 = 0.44704;

/// Tyre traction limit (docs/model.md, section 1), resolved to SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Traction {
    pub friction_coefficient: f64,
    pub static_drive_axle_fraction: f64,
    pub cg_height_m: f64,
    pub wheelbase_m: f64,
    pub drive: DriveAxle,
}

/// One fully resolved vehicle configuration, SI units throughout.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The (first) gear's ratio `i`; `gear_ratios[0]`.
    pub gear_ratio: f64,
    /// Every gear's ratio, first gear first (one entry for a single-speed drive).
    pub gear_ratios: Vec<f64>,
    /// Time of one upshift [s].
    pub shift_time_s: f64,
    pub wheel_diameter_m: f64,
    /// Rotor inertia `J1` [kg·m²] (after couplings).
    pub rotor_inertia_kg_m2: f64,
    /// Rotor inertia seen on the body, `m1 = J1 · 4 i² / d_w²` [kg].
    pub m1_kg: f64,
    /// Body + driver `m2` [kg] (after couplings); carries rolling and grade resistance.
    pub m2_kg: f64,
    /// Rotating parts `m3` [kg].
    pub m3_kg: f64,
    /// `m = m1 + m2 + m3` [kg].
    pub m_total_kg: f64,
    /// Rated power `P_N` [W].
    pub p_n_w: f64,
    /// Coulomb friction torque of the drive on the motor shaft `M_mu` [Nm].
    pub friction_torque_nm: f64,
    pub drag_coefficient: f64,
    pub frontal_area_m2: f64,
    pub air_density_kg_m3: f64,
    /// Wind speed along the direction of travel (tailwind > 0) [m/s].
    pub wind_speed_m_s: f64,
    pub rolling_coefficient: f64,
    pub grade_rad: f64,
    pub gravity_m_s2: f64,
    pub curve: Curve,
    pub traction: Option<Traction>,
    /// Road load `F = A + B v + C v_rel²` without grade: from drag, area and rolling
    /// coefficient (`A = f0 m2 g`, `B = A · 3.6 c_r`, `C = ½ rho Cd A`) or coast-down data.
    pub road_a_n: f64,
    pub road_b_n_s_m: f64,
    pub road_c_kg_m: f64,
    /// A top-speed limiter [m/s], where the vehicle has one.
    pub speed_limit_m_s: Option<f64>,
    /// The motor's continuous power rating [W], where given.
    pub continuous_power_w: Option<f64>,
    /// Time over which the full-throttle torque ramps in linearly from standstill [s] (0: full
    /// torque from the first step).
    pub launch_ramp_s: f64,
    /// Battery, auxiliaries and losses for drive cycles.
    pub energy: energy::Energy,
    /// A measured efficiency map, in place of the loss model (docs/model.md, section 7).
    pub loss_map: Option<std::sync::Arc<lossmap::LossMap>>,
    /// The battery's open-circuit voltage table, where given (docs/model.md, section 7).
    pub ocv: Option<std::sync::Arc<battery::OcvTable>>,
    /// The motors of a `[[motors]]` file (their axles, clutches and the second motor); `None`
    /// for a `[motor]` file. The fields above describe motor 0 (`m1_kg` and the masses hold
    /// both rotors).
    pub motors: Option<std::sync::Arc<Motors>>,
}

/// The axles and clutches of a `[[motors]]` file's motors, and its second motor.
#[derive(Debug, Clone, PartialEq)]
pub struct Motors {
    /// Motor 0's axle, and motor 1's (the other axle).
    pub axles: [DriveAxle; 2],
    /// Whether each motor has a clutch that disconnects it when idle in a drive cycle.
    pub disconnect: [bool; 2],
    /// Motor 1, where the file gives two.
    pub second: Option<SecondMotor>,
}

/// Motor 1 of a two-motor (all-wheel-drive) configuration, resolved, SI.
#[derive(Debug, Clone, PartialEq)]
pub struct SecondMotor {
    /// Its (first) gear's ratio, `gear_ratios[0]`.
    pub gear_ratio: f64,
    /// Its gearbox's ratios, first gear first (one for a single-speed drive), and shift time.
    pub gear_ratios: Vec<f64>,
    pub shift_time_s: f64,
    pub rotor_inertia_kg_m2: f64,
    /// Its rotor seen on the body, `J k²` [kg] (included in the configuration's `m1_kg`).
    pub m1_kg: f64,
    /// Rated (peak) power `P_N` [W].
    pub p_n_w: f64,
    pub friction_torque_nm: f64,
    /// Its envelope (an analytic curve).
    pub curve: Curve,
    /// Its loss coefficients, spin-loss size and corner speed ([`energy::Energy`]'s for motor 0).
    pub losses: [f64; 5],
    pub spin_power_w: f64,
    pub corner_speed_rad_s: f64,
    /// Its measured efficiency map, in place of its loss model (cycles).
    pub loss_map: Option<std::sync::Arc<lossmap::LossMap>>,
}

impl SecondMotor {
    /// `2 i / d_w` [rad/m].
    pub fn speed_factor(&self, wheel_diameter_m: f64) -> f64 {
        2.0 * self.gear_ratio / wheel_diameter_m
    }

    /// Its loss model folded into constants (as [`energy::Energy::loss_coeffs`] folds motor 0's).
    pub fn loss_coeffs(&self, e: &energy::Energy) -> [f64; 5] {
        energy::Energy {
            losses: self.losses,
            spin_power_w: self.spin_power_w,
            corner_speed_rad_s: self.corner_speed_rad_s,
            ..*e
        }
        .loss_coeffs(self.p_n_w, self.curve.peak_torque_nm())
    }
}

impl Config {
    /// `2 i / d_w`: motor speed per body speed [rad/m].
    pub fn speed_factor(&self) -> f64 {
        2.0 * self.gear_ratio / self.wheel_diameter_m
    }

    /// The speed cap: the drive's `w_max d_w / (2 i)` [m/s] (the lower of both motors'), or
    /// the limiter where lower.
    pub fn speed_cap_m_s(&self) -> f64 {
        let motor = self.motor_speed_cap_m_s();
        match self.speed_limit_m_s {
            Some(l) if l < motor => l,
            _ => motor,
        }
    }

    /// The motors' own speed cap [m/s]: the lower of each motor's `w_max / k`.
    fn motor_speed_cap_m_s(&self) -> f64 {
        let a = self.curve.max_speed_rad_s() / self.speed_factor();
        match self.second() {
            Some(b) => a.min(b.curve.max_speed_rad_s() / b.speed_factor(self.wheel_diameter_m)),
            None => a,
        }
    }

    /// Whether the limiter, not the motor's speed, sets the speed cap.
    pub fn limiter_binds(&self) -> bool {
        self.speed_limit_m_s.is_some_and(|l| l < self.motor_speed_cap_m_s())
    }

    /// Whether either motor's envelope is a table (then the simulators take the reference's
    /// general path on the CPU).
    pub fn has_table(&self) -> bool {
        matches!(self.curve, Curve::Table { .. })
            || self.second().is_some_and(|b| matches!(b.curve, Curve::Table { .. }))
    }

    /// Whether either motor has an efficiency map (then cycles take the reference on the CPU).
    pub fn has_map(&self) -> bool {
        self.loss_map.is_some() || self.second().is_some_and(|b| b.loss_map.is_some())
    }

    /// The second motor of a two-motor configuration.
    pub fn second(&self) -> Option<&SecondMotor> {
        self.motors.as_ref().and_then(|m| m.second.as_ref())
    }

    /// Motor `k` of a two-motor configuration as a one-motor car of the same masses and road
    /// load (the other motor carried along, disconnected: no torque, no loss): its curve,
    /// ratio, friction, loss model and, with a tyre limit, its own axle. For a one-motor configuration (or `k = 0`) the
    /// configuration without its second motor. What the motor map of motor `k` and the
    /// "either motor alone" comparisons draw on.
    pub fn motor_alone(&self, k: usize) -> Config {
        let mut c = self.clone();
        c.motors = None;
        if let (1, Some(b)) = (k, self.second()) {
            c.gear_ratio = b.gear_ratio;
            c.gear_ratios = vec![b.gear_ratio];
            c.curve = b.curve.clone();
            c.rotor_inertia_kg_m2 = b.rotor_inertia_kg_m2;
            c.friction_torque_nm = b.friction_torque_nm;
            c.p_n_w = b.p_n_w;
            c.energy.losses = b.losses;
            c.energy.spin_power_w = b.spin_power_w;
            c.energy.corner_speed_rad_s = b.corner_speed_rad_s;
            c.loss_map = b.loss_map.clone();
            // Driving its own axle: the other axle's share of the weight.
            if let (Some(t), Some(m)) = (&mut c.traction, &self.motors) {
                t.drive = m.axles[1];
                t.static_drive_axle_fraction = 1.0 - t.static_drive_axle_fraction;
            }
        }
        c
    }

    /// The rated power of every motor together [W].
    pub fn total_power_w(&self) -> f64 {
        self.p_n_w + self.second().map_or(0.0, |b| b.p_n_w)
    }

    pub fn coeffs(&self) -> Coeffs {
        Coeffs::new(self)
    }

    /// Number of gears.
    pub fn gears(&self) -> usize {
        self.gear_ratios.len()
    }

    /// Each motor's number of gears: motor 0's, motor 1's (1 without a second motor).
    pub fn motor_gears(&self) -> [usize; 2] {
        [self.gear_ratios.len(), self.second().map_or(1, |b| b.gear_ratios.len())]
    }

    /// The gear states a drive cycle chooses from and the top speed and gradeability range
    /// over: each gear of a one-motor car; each pair of gears of two motors (motor 0's gear
    /// major, see [`Config::in_state`]).
    pub fn gear_states(&self) -> usize {
        let [a, b] = self.motor_gears();
        a * b
    }

    /// Gear state `j` (see [`Config::gear_states`]).
    pub fn in_state(&self, j: usize) -> Config {
        match self.second() {
            None => self.in_gear(j),
            Some(b) => self.in_gears(j / b.gear_ratios.len(), j % b.gear_ratios.len()),
        }
    }

    /// Whether this is a two-motor configuration with a gearbox on either motor.
    pub fn has_two_motor_gearbox(&self) -> bool {
        self.second().is_some() && self.gear_states() > 1
    }

    /// A two-motor configuration with motor 0 in gear `ga` and motor 1 in gear `gb` (0 =
    /// first): both ratios, both rotors' masses `J_k k_k²` and the total mass. `self` exactly
    /// for `(0, 0)`.
    pub fn in_gears(&self, ga: usize, gb: usize) -> Config {
        let Some(b) = self.second() else { return self.in_gear(ga) };
        let (ia, ib) =
            (self.gear_ratios[ga.min(self.gear_ratios.len() - 1)], b.gear_ratios[gb.min(b.gear_ratios.len() - 1)]);
        if ia == self.gear_ratio && ib == b.gear_ratio {
            return self.clone();
        }
        let mut c = self.clone();
        c.gear_ratio = ia;
        let k = c.speed_factor();
        let mut motors = (**self.motors.as_ref().expect("two motors")).clone();
        let second = motors.second.as_mut().expect("two motors");
        second.gear_ratio = ib;
        let kb = second.speed_factor(c.wheel_diameter_m);
        second.m1_kg = second.rotor_inertia_kg_m2 * kb * kb;
        c.m1_kg = c.rotor_inertia_kg_m2 * k * k + second.m1_kg;
        c.m_total_kg = c.m1_kg + c.m2_kg + c.m3_kg;
        c.motors = Some(std::sync::Arc::new(motors));
        c
    }

    /// This configuration with gear `g` (0 = first) engaged: its ratio, its rotor mass
    /// `m1_g = J1 k_g²` and total mass. For `g = 0` of a single-speed drive, `self` exactly.
    /// (Two motors: motor 0 in gear `g`, motor 1 in its first; see [`Config::in_gears`].)
    pub fn in_gear(&self, g: usize) -> Config {
        if self.second().is_some() {
            return self.in_gears(g, 0);
        }
        let mut c = self.clone();
        let i = self.gear_ratios[g.min(self.gear_ratios.len() - 1)];
        if i != self.gear_ratio {
            c.gear_ratio = i;
            let k = c.speed_factor();
            c.m1_kg = c.rotor_inertia_kg_m2 * k * k;
            c.m_total_kg = c.m1_kg + c.m2_kg + c.m3_kg;
        }
        c
    }

    /// The top gear (the one that sets the speed cap; both motors' top gears for two).
    pub fn top_gear(&self) -> Config {
        self.in_state(self.gear_states() - 1)
    }

    /// The top gear's speed cap [m/s]: [`Config::top_gear`]'s, without the copy where there
    /// is one gear state (then the top gear is this configuration).
    pub fn top_speed_cap_m_s(&self) -> f64 {
        match self.gear_states() {
            1 => self.speed_cap_m_s(),
            _ => self.top_gear().speed_cap_m_s(),
        }
    }
}

/// Most gears of a gearbox.
pub const MAX_GEARS: usize = 4;

/// Which limit sets the top speed (docs/model.md, section 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopSpeedLimit {
    /// Net force reaches zero below the motor speed limit.
    Power,
    /// The car is still accelerating when the motor reaches `w_max`.
    Speed,
    /// The car is still accelerating when it reaches its top-speed limiter.
    Limiter,
    /// Net force reaches zero where the battery's discharge limit, not the motor, sets the
    /// torque.
    Battery,
}

impl TopSpeedLimit {
    /// The inverse of [`TopSpeedLimit::as_str`].
    pub fn parse(s: &str) -> Option<TopSpeedLimit> {
        [TopSpeedLimit::Power, TopSpeedLimit::Speed, TopSpeedLimit::Limiter, TopSpeedLimit::Battery]
            .into_iter()
            .find(|l| l.as_str() == s)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            TopSpeedLimit::Power => "power",
            TopSpeedLimit::Speed => "speed",
            TopSpeedLimit::Limiter => "limiter",
            TopSpeedLimit::Battery => "battery",
        }
    }
}

/// Steady top speed: the speed where net force reaches zero, or `v_cap` if the car still
/// accelerates there. Bisection to 1e-12 m/s; where the envelope can rise with speed (a
/// table), the first sign change is located on a 256-point scan before bisecting.
pub fn steady_top_speed(cfg: &Config) -> (f64, TopSpeedLimit) {
    if cfg.gear_states() > 1 {
        // The fastest of the gears' steady speeds (normally the top gear's).
        return (0..cfg.gear_states())
            .map(|g| steady_top_speed_one(&cfg.in_state(g)))
            .fold((0.0, TopSpeedLimit::Power), |a, b| if b.0 > a.0 { b } else { a });
    }
    steady_top_speed_one(cfg)
}

fn steady_top_speed_one(cfg: &Config) -> (f64, TopSpeedLimit) {
    let c = cfg.coeffs();
    let v_cap = c.v_cap_m_s;
    let net = |v: f64| c.net_force_n(cfg, v);
    if net(v_cap) >= 0.0 {
        return (v_cap, if cfg.limiter_binds() { TopSpeedLimit::Limiter } else { TopSpeedLimit::Speed });
    }
    let v = top_speed_of(net, v_cap, !cfg.curve.is_non_increasing());
    let battery = c.battery_binds(cfg, v);
    (v, if battery { TopSpeedLimit::Battery } else { TopSpeedLimit::Power })
}

/// The steepest grade [%] the car can hold at speed `v` [m/s] at full throttle, without
/// accelerating, in its best gear: `sin α = (F − R_0(v)) / (m2 g)`, where `F` is the traction
/// force at `v` (the envelope and the battery limit at `w = k v`, less the friction, within
/// the tyre limit `F = R` of the load-transfer form, `a_t / (1 + b_t)`) and `R_0` the road
/// load without grade; `100 tan α`. `v = 0` is a standing start (the friction already acts).
/// `None` where no gear reaches `v`. Capped at [`MAX_GRADE_PERCENT`]: a drive strong enough
/// for `sin α ≥ 1` could hold any grade in this model (without `[traction]` nothing else
/// limits it). The vehicle's own `grade_percent` does not enter; rolling resistance is the
/// model's (no `cos α`).
pub fn max_grade_percent(cfg: &Config, v: f64) -> Option<f64> {
    max_grades_percent(cfg, [v])[0]
}

/// [`max_grade_percent`] at each speed of `vs`, each gear's coefficients made once for all.
pub fn max_grades_percent<const N: usize>(cfg: &Config, vs: [f64; N]) -> [Option<f64>; N] {
    let mut best: [Option<f64>; N] = [None; N];
    for cg in gears_of(cfg) {
        let cg = &*cg;
        let c = cg.coeffs();
        for (b, &v) in best.iter_mut().zip(&vs) {
            if v > c.v_cap_m_s {
                continue;
            }
            let f = c.steady_drive_force_n(cg, v);
            let rel = v - c.wind_speed_m_s;
            let r0 = cg.road_a_n + c.resist1_n_s_m * v + c.drag_kg_m * rel * rel.abs();
            let x = (f - r0) / (cg.m2_kg * cg.gravity_m_s2);
            *b = Some(b.map_or(x, |y| y.max(x)));
        }
    }
    best.map(|x| {
        x.map(|x| if x >= 1.0 { MAX_GRADE_PERCENT } else { (100.0 * x.max(-1.0).asin().tan()).min(MAX_GRADE_PERCENT) })
    })
}

/// The most [`max_grade_percent`] reports (84.3°).
pub const MAX_GRADE_PERCENT: f64 = 1000.0;

/// The sustained top speed on the motor's continuous rating `P_cont` [W]: the steady speed
/// with the torque also held to `P_cont / w` (in its best gear), as [`steady_top_speed`].
pub fn sustained_top_speed(cfg: &Config, continuous_w: f64) -> f64 {
    gears_of(cfg)
        .map(|cg| {
            let cg = &*cg;
            let c = cg.coeffs();
            let net = |v: f64| {
                let w = fmin(c.speed_factor * v, c.max_speed_rad_s);
                let cap = if w > 0.0 { continuous_w / w } else { f64::INFINITY };
                let m = fmin(c.full_torque_nm(cg, w), cap);
                let m = if v <= c.v_cap_m_s { m } else { 0.0 };
                let res = c.resistance_n(v);
                c.traction_n(m, v, res) - res
            };
            top_speed_of(net, c.v_cap_m_s, !cg.curve.is_non_increasing())
        })
        .fold(0.0, f64::max)
}

/// `cfg` in each of its gears: itself (not a copy) for a single-speed drive, so that the
/// metrics computed per configuration allocate nothing.
fn gears_of(cfg: &Config) -> impl Iterator<Item = std::borrow::Cow<'_, Config>> {
    let n = cfg.gear_states();
    (0..n).map(move |g| if n == 1 { std::borrow::Cow::Borrowed(cfg) } else { std::borrow::Cow::Owned(cfg.in_state(g)) })
}

/// The first speed in `[0, v_cap]` where `net` turns negative (`v_cap` if it never does, 0
/// if it is not positive at standstill): where the envelope can rise with speed (`scan`, a
/// table), the first sign change is located on a 256-point scan first; then bisection to
/// 1e-12 m/s.
fn top_speed_of(net: impl Fn(f64) -> f64, v_cap: f64, scan: bool) -> f64 {
    if net(v_cap) >= 0.0 {
        return v_cap;
    }
    if net(0.0) <= 0.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, v_cap);
    if scan {
        let n = 256;
        for j in 1..=n {
            let v = v_cap * j as f64 / n as f64;
            if net(v) < 0.0 {
                hi = v;
                lo = v_cap * (j - 1) as f64 / n as f64;
                break;
            }
        }
    }
    for _ in 0..200 {
        if hi - lo <= 1e-12 {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if net(mid) >= 0.0 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The lowest speed [m/s] at or below the speed cap where the battery's discharge limit, not
/// the motor's envelope, sets the full-throttle torque, in any gear (`None`: it never does,
/// or there is no limit). Located on a 128-point scan of each gear's speed range and
/// refined by bisection to 1e-9 m/s (about 170 evaluations: it is computed per configuration).
pub fn battery_limited_from(cfg: &Config) -> Option<f64> {
    if !cfg.energy.has_discharge_limit() {
        return None;
    }
    gears_of(cfg)
        .filter_map(|cg| {
            let cg = &*cg;
            let c = cg.coeffs();
            let binds = |v: f64| c.battery_binds(cg, v);
            let n = 128;
            let v_cap = c.v_cap_m_s;
            let j = (1..=n).find(|&j| binds(v_cap * j as f64 / n as f64))?;
            let (mut lo, mut hi) = (v_cap * (j - 1) as f64 / n as f64, v_cap * j as f64 / n as f64);
            while hi - lo > 1e-9 {
                let mid = 0.5 * (lo + hi);
                if binds(mid) { hi = mid } else { lo = mid }
            }
            Some(hi)
        })
        .reduce(f64::min)
}
