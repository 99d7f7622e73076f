//! The scalar f64 reference simulator: one configuration, any curve, Euler or RK4, exactly
//! as docs/model.md (section 4) states the scheme. The optimiser evaluates it, and the lockstep CPU and GPU
//! scans are tested against it.

use super::{EventMode, Integrator, MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, SimSettings, StopRule};
use crate::model::{Coeffs, Config, Curve, fmax, fmin};

/// Events and end state of one run. `None` = not reached within `t_end`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub speed_event_s: [Option<f64>; MAX_SPEED_TARGETS],
    /// Time and speed at each distance target.
    pub distance_event: [Option<(f64, f64)>; MAX_DISTANCE_TARGETS],
    /// Speed at the last simulated step (at `t_end` unless stopped early) [m/s].
    pub v_end_m_s: f64,
    pub s_end_m: f64,
    pub v_peak_m_s: f64,
    pub steps_run: u32,
}

/// One sample of a trace (for `simulate --plot`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    pub t_s: f64,
    pub v_m_s: f64,
    pub s_m: f64,
    pub torque_nm: f64,
    pub power_w: f64,
}

/// Acceleration for any curve: the analytic path is [`crate::model::dynamics::accel_zones`];
/// tables go through the general net force.
#[inline(always)]
fn accel(c: &Coeffs, cfg: &Config, v: f64) -> f64 {
    match cfg.curve {
        Curve::Zones(_) => c.accel(v),
        Curve::Table { .. } => c.net_force_n(cfg, v) * c.inv_mass_1_kg,
    }
}

/// One step of the scheme for any acceleration function; returns `(v, s)` at
/// `t_{k+1}` before the speed clamp. The CPU lockstep inlines this same function per lane.
#[inline(always)]
pub fn step_with(accel: impl Fn(f64) -> f64, integrator: Integrator, dt: f64, v: f64, s: f64) -> (f64, f64) {
    match integrator {
        Integrator::Euler => (v + dt * accel(v), s + dt * v),
        Integrator::Rk4 => {
            let k1 = accel(v);
            let v2 = v + 0.5 * dt * k1;
            let k2 = accel(v2);
            let v3 = v + 0.5 * dt * k2;
            let k3 = accel(v3);
            let v4 = v + dt * k3;
            let k4 = accel(v4);
            (v + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), s + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4))
        }
    }
}

/// The speed limit and the no-roll-back floor, applied after every step.
#[inline(always)]
pub fn clamp_speed(v: f64, v_cap: f64) -> f64 {
    fmax(fmin(v, v_cap), 0.0)
}

/// Time of an event whose crossing happened in step `k` (value `x0` at `t_k`, `x1` at
/// `t_{k+1}`), and the fraction of the step at which it happened: linear interpolation, or
/// `t_{k+1}` (fraction 1) in sample mode. Shared by every simulator, so all finish events
/// with the same f64 arithmetic.
#[inline]
pub fn event_time(sample: bool, dt: f64, k: u32, x0: f64, x1: f64, target: f64) -> (f64, f64) {
    if sample {
        ((k + 1) as f64 * dt, 1.0)
    } else {
        let f = (target - x0) / (x1 - x0);
        (k as f64 * dt + dt * f, f)
    }
}

/// Simulate one configuration from standstill. Speed is clamped to `[0, v_cap]`
/// after every step (the drive's speed limit; and on a grade the model does not roll back).
pub fn simulate(cfg: &Config, settings: &SimSettings, stop: StopRule) -> Outcome {
    run(cfg, settings, stop, |_, _, _| {})
}

/// Simulate to `t_end` and record every step (t, v, s, motor torque and power).
pub fn simulate_trace(cfg: &Config, settings: &SimSettings) -> (Outcome, Vec<TracePoint>) {
    let mut pts = Vec::with_capacity(settings.n_steps() as usize + 1);
    let c = cfg.coeffs();
    let k = c.speed_factor;
    // The torque the motor delivers: the envelope, cut by the tyre limit where it binds; held
    // at the speed cap (the clamp), only what holds the speed there: resistance and friction.
    let point = |t: f64, v: f64, s: f64| {
        let w = fmin(k * v, c.max_speed_rad_s);
        let envelope = if v <= c.v_cap_m_s { cfg.curve.torque_nm(w) } else { 0.0 };
        let fric = if v > 0.0 { cfg.friction_torque_nm } else { 0.0 };
        let res = c.resistance_n(v);
        let m = fmin(envelope, (c.traction_n(envelope, v, res) / k) + fric);
        let m = if v >= c.v_cap_m_s { fmin(m, res / k + fric) } else { m };
        TracePoint { t_s: t, v_m_s: v, s_m: s, torque_nm: m, power_w: m * k * v }
    };
    pts.push(point(0.0, 0.0, 0.0));
    let out = run(cfg, settings, StopRule::RunToEnd, |t, v, s| pts.push(point(t, v, s)));
    (out, pts)
}

fn run(cfg: &Config, settings: &SimSettings, stop: StopRule, mut on_step: impl FnMut(f64, f64, f64)) -> Outcome {
    let c = cfg.coeffs();
    let dt = settings.dt_s;
    let n = settings.n_steps();
    let ns = settings.speed_targets_m_s.len().min(MAX_SPEED_TARGETS);
    let nd = settings.distance_targets_m.len().min(MAX_DISTANCE_TARGETS);
    let mut out = Outcome {
        speed_event_s: [None; MAX_SPEED_TARGETS],
        distance_event: [None; MAX_DISTANCE_TARGETS],
        v_end_m_s: 0.0,
        s_end_m: 0.0,
        v_peak_m_s: 0.0,
        steps_run: 0,
    };
    let sample = settings.events == EventMode::Sample;
    let (mut v, mut s) = (0.0f64, 0.0f64);
    let mut pending = ns + nd;
    for k in 0..n {
        let (vn, sn) = step_with(|x| accel(&c, cfg, x), settings.integrator, dt, v, s);
        let vn = clamp_speed(vn, c.v_cap_m_s);
        let t_next = (k + 1) as f64 * dt;
        for (j, &target) in settings.speed_targets_m_s[..ns].iter().enumerate() {
            if out.speed_event_s[j].is_none() && vn >= target {
                out.speed_event_s[j] = Some(event_time(sample, dt, k, v, vn, target).0);
                pending -= 1;
            }
        }
        for (j, &d) in settings.distance_targets_m[..nd].iter().enumerate() {
            if out.distance_event[j].is_none() && sn >= d {
                let (t, f) = event_time(sample, dt, k, s, sn, d);
                out.distance_event[j] = Some((t, v + f * (vn - v)));
                pending -= 1;
            }
        }
        v = vn;
        s = sn;
        out.v_peak_m_s = out.v_peak_m_s.max(v);
        out.steps_run = k + 1;
        on_step(t_next, v, s);
        if pending == 0 && stop == StopRule::AllEvents {
            break;
        }
    }
    out.v_end_m_s = v;
    out.s_end_m = s;
    out
}
