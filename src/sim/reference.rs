//! The scalar f64 reference simulator: one configuration, any curve, Euler or RK4, exactly
//! as docs/model.md (section 4) states the scheme. The optimiser evaluates it, and the lockstep CPU and GPU
//! scans are tested against it.

use super::events::{EVENT_SLOTS, NOT_REACHED, Outcome, RawRun, cross};
use super::gearbox::{GearState, Gearbox, TwoGearState};
use super::{Integrator, MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, SimSettings, StopRule};
use crate::model::{Coeffs, Config, Curve, fmax, fmin};

/// One sample of a trace (for `simulate --plot`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    pub t_s: f64,
    pub v_m_s: f64,
    pub s_m: f64,
    pub torque_nm: f64,
    /// Two motors: the second motor's torque [Nm] (0 with one motor).
    pub torque_b_nm: f64,
    /// Mechanical power of the motors [W].
    pub power_w: f64,
    /// The gear engaged (1 = first), or being shifted into.
    pub gear: u8,
    /// Whether a shift is under way (no torque reaches the wheels).
    pub shifting: bool,
}

/// Acceleration for any curve: the analytic path is [`crate::model::dynamics::accel_zones`];
/// tables go through the general net force.
/// `ramp` is the launch ramp's torque factor for the step ([`Coeffs::launch_factor`]);
/// `simple`: no wind, limits or ramp in any gear, so the lean body applies (bit-identical,
/// as in the lockstep).
#[inline(always)]
fn accel(c: &Coeffs, cfg: &Config, v: f64, ramp: f64, simple: bool) -> f64 {
    use crate::model::dynamics::{accel_two_from, accel_two_with, accel_zones_with};
    if c.two_motors() {
        if cfg.has_table() {
            let (m_a, m_b) = c.two_envelopes_nm(cfg, v);
            return accel_two_from::<true, true>(c, v, ramp, m_a, m_b);
        }
        return if simple {
            accel_two_with::<false, false>(c, v, 1.0)
        } else {
            accel_two_with::<true, true>(c, v, ramp)
        };
    }
    match cfg.curve {
        Curve::Zones(_) if simple => accel_zones_with::<false, false>(c, v, 1.0),
        Curve::Zones(_) => accel_zones_with::<true, true>(c, v, ramp),
        Curve::Table { .. } => c.net_force_ramped_n(cfg, v, ramp) * c.inv_mass_1_kg,
    }
}

/// An acceleration as a function of speed, for [`step_with`]: any closure, or a type whose
/// `at` is forced inline (the lockstep's two-motor lanes: a closure holding that body was
/// not inlined, which left the lane loop scalar).
pub trait AccelFn {
    fn at(&self, v: f64) -> f64;
}

impl<F: Fn(f64) -> f64> AccelFn for F {
    #[inline(always)]
    fn at(&self, v: f64) -> f64 {
        self(v)
    }
}

/// One step of the scheme for any acceleration function; returns `(v, s)` at
/// `t_{k+1}` before the speed clamp. The CPU lockstep inlines this same function per lane.
#[inline(always)]
pub fn step_with(accel: impl AccelFn, integrator: Integrator, dt: f64, v: f64, s: f64) -> (f64, f64) {
    match integrator {
        Integrator::Euler => (v + dt * accel.at(v), s + dt * v),
        Integrator::Rk4 => {
            let k1 = accel.at(v);
            let v2 = v + 0.5 * dt * k1;
            let k2 = accel.at(v2);
            let v3 = v + 0.5 * dt * k2;
            let k3 = accel.at(v3);
            let v4 = v + dt * k3;
            let k4 = accel.at(v4);
            (v + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), s + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4))
        }
    }
}

/// The speed limit and the no-roll-back floor, applied after every step.
#[inline(always)]
pub fn clamp_speed(v: f64, v_cap: f64) -> f64 {
    fmax(fmin(v, v_cap), 0.0)
}

/// Simulate one configuration from standstill. Speed is clamped to `[0, v_cap]`
/// after every step (the drive's speed limit; and on a grade the model does not roll back).
pub fn simulate(cfg: &Config, settings: &SimSettings, stop: StopRule) -> Outcome {
    if cfg.has_two_motor_gearbox() {
        return run(TwoDrive::new(cfg, settings.dt_s), settings, stop, |_, _, _, _| {});
    }
    run(OneDrive::new(cfg, settings.dt_s), settings, stop, |_, _, _, _| {})
}

/// Simulate to `t_end` and record every step (t, v, s, motor torque and power, gear).
pub fn simulate_trace(cfg: &Config, settings: &SimSettings) -> (Outcome, Vec<TracePoint>) {
    let mut pts = Vec::with_capacity(settings.n_steps() as usize + 1);
    // The torque the motor delivers: the envelope, cut by the tyre limit where it binds; held
    // at the speed cap (the clamp), only what holds the speed there: resistance and friction.
    // While shifting, none.
    let point = |t: f64, v: f64, s: f64, c: &Coeffs, st: &GearState| {
        let k = c.speed_factor;
        if c.two_motors() {
            let (m_a, m_b) = c.two_torques_nm(cfg, v);
            let power_w = (m_a * k + m_b * c.b_speed_factor) * v;
            return TracePoint {
                t_s: t,
                v_m_s: v,
                s_m: s,
                torque_nm: m_a,
                torque_b_nm: m_b,
                power_w,
                gear: 1,
                shifting: false,
            };
        }
        let shifting = st.shift_left > 0;
        let w = fmin(k * v, c.max_speed_rad_s);
        let envelope = if v <= c.v_cap_m_s && !shifting { cfg.curve.torque_nm(w) } else { 0.0 };
        let fric = if v > 0.0 && !shifting { cfg.friction_torque_nm } else { 0.0 };
        let res = c.resistance_n(v);
        let m = fmin(envelope, (c.traction_n(envelope, v, res) / k) + fric);
        let m = if v >= c.v_cap_m_s && !shifting { fmin(m, res / k + fric) } else { m };
        TracePoint {
            t_s: t,
            v_m_s: v,
            s_m: s,
            torque_nm: m,
            torque_b_nm: 0.0,
            power_w: m * k * v,
            gear: st.gear as u8 + 1,
            shifting,
        }
    };
    if cfg.has_two_motor_gearbox() {
        // Each motor's torque in its state (none while it shifts); the gear shown is motor
        // 0's (motor 1's where motor 0 has one gear).
        let drive = TwoDrive::new(cfg, settings.dt_s);
        let two_point = |t: f64, v: f64, s: f64, d: &TwoDrive| {
            let (cfg_now, c) = (&d.now.0, &d.now.1);
            let (m_a, m_b) = c.two_torques_nm(cfg_now, v);
            let shown = if d.n[0] > 1 { 0 } else { 1 };
            TracePoint {
                t_s: t,
                v_m_s: v,
                s_m: s,
                torque_nm: m_a,
                torque_b_nm: m_b,
                power_w: (m_a * c.speed_factor + m_b * c.b_speed_factor) * v,
                gear: d.state.gear[shown] as u8 + 1,
                shifting: d.state.shift_left[shown] > 0,
            }
        };
        pts.push(two_point(0.0, 0.0, 0.0, &drive));
        let out = run(drive, settings, StopRule::RunToEnd, |t, v, s, d| pts.push(two_point(t, v, s, d)));
        return (out, pts);
    }
    let gb = Gearbox::new(cfg, settings.dt_s);
    pts.push(point(0.0, 0.0, 0.0, &gb.gear[0], &GearState::default()));
    // Each point shows the state the step ending there was taken in.
    let out = run(OneDrive::new(cfg, settings.dt_s), settings, StopRule::RunToEnd, |t, v, s, d| {
        let (c, _) = d.step_state.coeffs(&d.gb);
        pts.push(point(t, v, s, c, &d.step_state))
    });
    (out, pts)
}

/// What the scheme steps: the shift rule before a step, the step itself (in the engaged
/// gear, or in neutral during a shift, clamped to the state's speed cap) and the bookkeeping
/// after it. One motor's gearbox ([`OneDrive`]) or two motors' ([`TwoDrive`]).
trait Drive {
    /// Whether there is more than one gear (the first upshift is then an event).
    fn has_gears(&self) -> bool;
    /// The launch ramp's factor for a step of midpoint `t_mid`.
    fn launch(&self, t_mid: f64) -> f64;
    /// Before a step at speed `v`: the shift rule; whether an upshift began.
    fn before_step(&mut self, v: f64, ramp: f64) -> bool;
    /// The step from `(v, s)`: the new `(v, s)`, the speed clamped to the state's cap.
    fn step(&self, settings: &SimSettings, v: f64, s: f64, ramp: f64) -> (f64, f64);
    fn after_step(&mut self);
}

/// One motor and its gearbox (a single-speed drive is one gear).
struct OneDrive<'a> {
    cfg: &'a Config,
    gb: Gearbox,
    gs: GearState,
    /// The state the last step was taken in (for traces).
    step_state: GearState,
    simple: bool,
}

impl<'a> OneDrive<'a> {
    fn new(cfg: &'a Config, dt: f64) -> Self {
        let gb = Gearbox::new(cfg, dt);
        let simple = crate::model::dynamics::all_simple(&gb.gear[..gb.n]);
        OneDrive { cfg, gb, gs: GearState::default(), step_state: GearState::default(), simple }
    }
}

impl Drive for OneDrive<'_> {
    fn has_gears(&self) -> bool {
        self.gb.n > 1
    }

    fn launch(&self, t_mid: f64) -> f64 {
        self.gb.gear[0].launch_factor(t_mid)
    }

    #[inline(always)]
    fn before_step(&mut self, v: f64, ramp: f64) -> bool {
        let (cfg, simple) = (self.cfg, self.simple);
        self.gs.before_step(&self.gb, v, |c, x| accel(c, cfg, x, ramp, simple))
    }

    #[inline(always)]
    fn step(&self, settings: &SimSettings, v: f64, s: f64, ramp: f64) -> (f64, f64) {
        let (c, shifting) = self.gs.coeffs(&self.gb);
        let (vn, sn) = if shifting {
            step_with(|x| c.coast_accel(x), settings.integrator, settings.dt_s, v, s)
        } else {
            step_with(|x| accel(c, self.cfg, x, ramp, self.simple), settings.integrator, settings.dt_s, v, s)
        };
        (clamp_speed(vn, c.v_cap_m_s), sn)
    }

    #[inline(always)]
    fn after_step(&mut self) {
        self.step_state = self.gs;
        self.gs.after_step();
    }
}

/// Two motors, either or both with a gearbox (docs/model.md, section 7c): each motor's own
/// gear and shift. While a motor shifts it gives no torque and no friction and its rotor is
/// decoupled (its mass leaves `m`); the other drives on. Each motor's shift rule is the
/// one-motor rule with the other motor held in its state: up while its next gear pulls at
/// least as hard, or at its own speed cap `w_max / k` in its gear.
pub(crate) struct TwoDrive<'a> {
    cfg: &'a Config,
    n: [usize; 2],
    shift_steps: [u32; 2],
    pub(crate) state: TwoGearState,
    /// The state's configuration (a shifting table motor's table scaled to 0) and
    /// coefficients, recomputed when the state changes.
    pub(crate) now: (Config, Coeffs),
    /// The state with motor `k` one gear up (where it has one), for its shift rule.
    up: [Option<(Config, Coeffs)>; 2],
    /// Each motor's own speed cap in each of its gears [m/s].
    caps: [Vec<f64>; 2],
}

impl<'a> TwoDrive<'a> {
    pub(crate) fn new(cfg: &'a Config, dt: f64) -> Self {
        let b = cfg.second().expect("two motors");
        let steps = |t: f64| (t / dt).round() as u32;
        let n = cfg.motor_gears();
        let caps = std::array::from_fn(|k| {
            (0..n[k])
                .map(|g| own_cap_m_s(&cfg.in_gears(if k == 0 { g } else { 0 }, if k == 1 { g } else { 0 }), k))
                .collect()
        });
        let mut d = TwoDrive {
            cfg,
            n,
            shift_steps: [steps(cfg.shift_time_s), steps(b.shift_time_s)],
            state: TwoGearState::default(),
            now: two_state(cfg, [0, 0], [false; 2]),
            up: [None, None],
            caps,
        };
        d.refresh();
        d
    }

    /// Recompute the state's coefficients and each motor's next gear's.
    fn refresh(&mut self) {
        let st = self.state;
        let shifting = st.shift_left.map(|l| l > 0);
        self.now = two_state(self.cfg, st.gear, shifting);
        self.up = std::array::from_fn(|k| {
            (st.gear[k] + 1 < self.n[k]).then(|| {
                let mut g = st.gear;
                g[k] += 1;
                two_state(self.cfg, g, shifting)
            })
        });
    }

    /// Motor `k`'s target gear at `v` from the current state (the other motor as it is).
    fn target(&self, k: usize, v: f64, ramp: f64) -> usize {
        let st = self.state;
        let shifting = st.shift_left.map(|l| l > 0);
        let (here, up) = match &self.up[k] {
            Some(up) => (accel_two_state(&self.now.1, &self.now.0, v, ramp), accel_two_state(&up.1, &up.0, v, ramp)),
            None => return st.gear[k],
        };
        if !(v >= self.caps[k][st.gear[k]] || up >= here) {
            return st.gear[k];
        }
        // Up at least one gear; further while the rule still holds (rare: computed afresh).
        let mut t = st.gear[k] + 1;
        while t + 1 < self.n[k] {
            let mut g = st.gear;
            g[k] = t;
            let at = |g: [usize; 2]| {
                let (cfg, c) = two_state(self.cfg, g, shifting);
                accel_two_state(&c, &cfg, v, ramp)
            };
            let mut next = g;
            next[k] = t + 1;
            if !(v >= self.caps[k][t] || at(next) >= at(g)) {
                break;
            }
            t += 1;
        }
        t
    }
}

impl Drive for TwoDrive<'_> {
    fn has_gears(&self) -> bool {
        true
    }

    fn launch(&self, t_mid: f64) -> f64 {
        self.now.1.launch_factor(t_mid)
    }

    fn before_step(&mut self, v: f64, ramp: f64) -> bool {
        // Both rules on the state at the start of the step.
        let targets: [usize; 2] = std::array::from_fn(|k| {
            if self.state.shift_left[k] == 0 { self.target(k, v, ramp) } else { self.state.gear[k] }
        });
        let mut began = false;
        for (k, &t) in targets.iter().enumerate() {
            if t > self.state.gear[k] {
                self.state.gear[k] = t;
                self.state.shift_left[k] = self.shift_steps[k];
                began = true;
            }
        }
        if began {
            self.refresh();
        }
        began
    }

    fn step(&self, settings: &SimSettings, v: f64, s: f64, ramp: f64) -> (f64, f64) {
        let (cfg, c) = (&self.now.0, &self.now.1);
        let (vn, sn) = step_with(|x| accel_two_state(c, cfg, x, ramp), settings.integrator, settings.dt_s, v, s);
        (clamp_speed(vn, c.v_cap_m_s), sn)
    }

    fn after_step(&mut self) {
        let before = self.state.shift_left.map(|l| l > 0);
        self.state.shift_left = self.state.shift_left.map(|l| l.saturating_sub(1));
        if before != self.state.shift_left.map(|l| l > 0) {
            self.refresh();
        }
    }
}

/// Motor `k`'s own speed cap in `cfg`'s gears, `w_max,k / k_k` [m/s].
fn own_cap_m_s(cfg: &Config, k: usize) -> f64 {
    match (k, cfg.second()) {
        (1, Some(b)) => b.curve.max_speed_rad_s() / b.speed_factor(cfg.wheel_diameter_m),
        _ => cfg.curve.max_speed_rad_s() / cfg.speed_factor(),
    }
}

/// A two-motor state: the configuration in gears `g` and its coefficients, each shifting
/// motor without torque, friction or rotor (its mass leaves `m`); the configuration returned
/// has a shifting table motor's table scaled to 0 (the envelope the trace and acceleration
/// read). Mirrored by the kernel's `in_gears2`.
pub fn two_state(cfg: &Config, g: [usize; 2], shifting: [bool; 2]) -> (Config, Coeffs) {
    let mut geared = cfg.in_gears(g[0], g[1]);
    let mut c = geared.coeffs();
    if shifting == [false; 2] {
        return (geared, c);
    }
    let b_m1 = geared.second().map_or(0.0, |b| b.m1_kg);
    let mut m = geared.m_total_kg;
    if shifting[0] {
        (c.max_torque_nm, c.power_w, c.power_w2, c.friction_force_n) = (0.0, 0.0, 0.0, 0.0);
        m -= geared.m1_kg - b_m1;
        if let Curve::Table { scale, .. } = &mut geared.curve {
            *scale = 0.0;
        }
    }
    if shifting[1] {
        (c.b_max_torque_nm, c.b_power_w, c.b_power_w2, c.b_friction_force_n) = (0.0, 0.0, 0.0, 0.0);
        m -= b_m1;
        let mut motors = (**geared.motors.as_ref().expect("two motors")).clone();
        if let Some(Curve::Table { scale, .. }) = motors.second.as_mut().map(|b| &mut b.curve) {
            *scale = 0.0;
        }
        geared.motors = Some(std::sync::Arc::new(motors));
    }
    let sb = crate::model::dynamics::slip_beta(&geared);
    c.inv_mass_1_kg = 1.0 / m;
    c.inv_mass_a_slip_1_kg = 1.0 / (m - sb);
    c.inv_mass_b_slip_1_kg = 1.0 / (m + sb);
    (geared, c)
}

/// The acceleration of a two-motor state ([`two_state`]): both envelopes (any curves), the
/// limits and the ramp.
#[inline]
fn accel_two_state(c: &Coeffs, cfg: &Config, v: f64, ramp: f64) -> f64 {
    let (m_a, m_b) = c.two_envelopes_nm(cfg, v);
    crate::model::dynamics::accel_two_from::<true, true>(c, v, ramp, m_a, m_b)
}

/// The scheme with a drive ([`Drive`]): before each step the shift rule (more than one
/// gear), then the step in the engaged gear (or in neutral during a shift) and the clamp to
/// that state's speed cap. With one gear this is exactly the single-ratio scheme.
fn run<D: Drive>(
    mut drive: D,
    settings: &SimSettings,
    stop: StopRule,
    mut on_step: impl FnMut(f64, f64, f64, &D),
) -> Outcome {
    let dt = settings.dt_s;
    let n = settings.n_steps();
    let ns = settings.speed_targets_m_s.len().min(MAX_SPEED_TARGETS);
    let nd = settings.distance_targets_m.len().min(MAX_DISTANCE_TARGETS);
    // The crossing record, finished into event times by the same RawRun::finish as the
    // lockstep's and the GPU's.
    let mut ek = [NOT_REACHED; EVENT_SLOTS];
    let (mut ex0, mut ex1) = ([0.0; EVENT_SLOTS], [0.0; EVENT_SLOTS]);
    let (mut dv0, mut dv1) = ([0.0; MAX_DISTANCE_TARGETS], [0.0; MAX_DISTANCE_TARGETS]);
    let (mut v, mut s, mut v_peak, mut steps) = (0.0f64, 0.0f64, 0.0f64, 0u32);
    let mut shift_v = None;
    // With a gearbox the first upshift is an event too: an early stop waits for it.
    let mut pending = ns + nd + drive.has_gears() as usize;
    for k in 0..n {
        let t_mid = (k as f64 + 0.5) * dt;
        let ramp = drive.launch(t_mid);
        if drive.before_step(v, ramp) && shift_v.is_none() {
            shift_v = Some(v);
            pending -= 1;
        }
        let (vn, sn) = drive.step(settings, v, s, ramp);
        drive.after_step();
        let kf = k as f64;
        for (j, &target) in settings.speed_targets_m_s[..ns].iter().enumerate() {
            pending -= cross((&mut ek[j], &mut ex0[j], &mut ex1[j]), kf, v, vn, target) as usize;
        }
        for (j, &d) in settings.distance_targets_m[..nd].iter().enumerate() {
            let e = MAX_SPEED_TARGETS + j;
            if cross((&mut ek[e], &mut ex0[e], &mut ex1[e]), kf, s, sn, d) {
                (dv0[j], dv1[j]) = (v, vn);
                pending -= 1;
            }
        }
        v = vn;
        s = sn;
        v_peak = v_peak.max(v);
        steps = k + 1;
        on_step((k + 1) as f64 * dt, v, s, &drive);
        if pending == 0 && stop == StopRule::AllEvents {
            break;
        }
    }
    let mut r = RawRun::empty(v, s, v_peak, steps);
    for e in 0..EVENT_SLOTS {
        if ek[e] != NOT_REACHED {
            (r.ev_k[e], r.ev_x0[e], r.ev_x1[e]) = (ek[e] as u32, ex0[e], ex1[e]);
        }
    }
    (r.dv0, r.dv1, r.shift_v) = (dv0, dv1, shift_v);
    r.finish(settings)
}
