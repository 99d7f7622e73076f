// drivespace lockstep kernel: four or eight vehicle configurations per invocation,
// integrated side by side as one or two sets of vec4 lanes (independent dependency chains:
// a software rasteriser such as lavapipe runs each invocation's step loop as one SIMD chain
// and is latency-bound with one configuration per invocation), `step_count` steps per
// dispatch, state kept on the device between dispatches. `n_cells` is a multiple of 8 (the
// host pads).
//
// Composed with the generated structs (Settings, Params, State, GearParams, P4, pack,
// in_gear: src/sim/params.rs) and shaders/common.wgsl (zone_torque, table_torque, kahan) by
// src/sim/gpu/shader.rs. Mirrors src/model/dynamics.rs (accel_zones) and
// src/sim/reference.rs (step, clamp, event detection, the shift rule) in f32.
// Event times are finished on the CPU in f64 from the raw crossing record (step index and
// the values either side), with the same code the CPU simulators use.

// Crossing records hold the step + 1 of the crossing; 0 is "not reached", so a cleared
// (all-zero) state buffer is a car at standstill with every event still to find.
const NONE: u32 = 0u;

// Pipeline-overridable constants: one pipeline per combination, so the driver compiles
// only the code a scan uses. (A software rasteriser such as lavapipe runs both sides of a
// branch it cannot prove uniform; a settings field here cost it a factor of five.)
override INTEGRATOR: u32 = 0u;   // 0 Euler, 1 RK4
override CURVE: u32 = 0u;        // 0 analytic zones, 1 table
override N_SPEED: u32 = 1u;      // speed targets, 1..6
override N_DIST: u32 = 1u;       // distance targets, 1..2
override STOP_EARLY: bool = false;
override SIMPLE: bool = false;  // no wind, no tyre or battery limit, no launch ramp anywhere
override SETS: u32 = 2u;         // sets of four configurations per invocation, 1 or 2
override GEARS: bool = false;    // multi-speed gearboxes (binding 5 holds their gears)
override TWO: bool = false;      // two motors, one per axle (the b_* and grip fields of Params)
override CURVE_B: u32 = 0u;      // two motors: motor 1's curve, 0 analytic zones, 1 table

@group(0) @binding(0) var<uniform> cfg: Settings;
@group(0) @binding(1) var<storage, read> params: array<Params>;
@group(0) @binding(2) var<storage, read_write> states: array<State>;
@group(0) @binding(4) var<storage, read_write> unfinished: atomic<u32>;
@group(0) @binding(5) var<storage, read> gears: array<GearParams>;

// The full-throttle torque of four lanes (below w_max; the caller applies the cap).
fn torque_nm(p: P4, w: vec4<f32>) -> vec4<f32> {
    if (CURVE == 0u) {
        return zone_torque4(p.max_torque_nm, p.power_w, p.power_w2, w);
    }
    let n = cfg.n_table;
    return vec4(
        table_torque(n, p.table_scale.x, p.max_speed_rad_s.x, w.x),
        table_torque(n, p.table_scale.y, p.max_speed_rad_s.y, w.y),
        table_torque(n, p.table_scale.z, p.max_speed_rad_s.z, w.z),
        table_torque(n, p.table_scale.w, p.max_speed_rad_s.w, w.w),
    );
}

// Motor 1's full-throttle torque of four lanes (dynamics.rs: Coeffs::two_envelopes_nm): its
// zones, or its table (after motor 0's in the binding) read at most at its last point.
fn torque_b_nm(p: P4, w: vec4<f32>) -> vec4<f32> {
    if (CURVE_B == 0u) {
        return zone_torque4(p.b_max_torque_nm, p.b_power_w, p.b_power_w2, w);
    }
    let base = cfg.table_b_start;
    let n = cfg.n_table_b;
    let w_max = table[base + n - 1u].x;
    return vec4(
        table_torque_at(base, n, p.b_table_scale.x, w_max, w.x),
        table_torque_at(base, n, p.b_table_scale.y, w_max, w.y),
        table_torque_at(base, n, p.b_table_scale.z, w_max, w.z),
        table_torque_at(base, n, p.b_table_scale.w, w_max, w.w),
    );
}

// dynamics.rs: Coeffs::launch_factor for step k: min(1, t_mid / launch_ramp_s) with
// t_mid = (k + 1/2) dt; 1 without a ramp.
fn launch4(p: P4, k: u32) -> vec4<f32> {
    let t_mid = (f32(k) + 0.5) * cfg.dt_s;
    let inv = p.inv_launch_ramp_1_s;
    return select(vec4(1.0), min(vec4(1.0), t_mid * inv), inv > vec4(0.0));
}

// dynamics.rs: battery_share, the factor on both motors' torques that keeps their electrical
// power within the battery's discharge limit (1 at standstill and without a limit).
fn battery_share4(p: P4, w_a: vec4<f32>, m_a: vec4<f32>, w_b: vec4<f32>, m_b: vec4<f32>) -> vec4<f32> {
    let q = max(p.battery_q0_w - (p.battery_fe * w_a + p.battery_ed * w_a * w_a)
        - (p.b_battery_fe * w_b + p.b_battery_ed * w_b * w_b), vec4(0.0));
    let b = m_a * (w_a + p.battery_inv) + m_b * (w_b + p.b_battery_inv);
    let a4 = p.battery_cu4 * m_a * m_a + p.b_battery_cu4 * m_b * m_b;
    let l = 2.0 * q / (b + sqrt(b * b + a4 * q));
    return select(vec4(1.0), min(l, vec4(1.0)), w_a > vec4(0.0));
}

// dynamics.rs: accel_two_with, both motors on their envelopes and, with the tyre limit, the
// least root of the four linear pieces (neither axle slipping, either alone, both).
fn accel_two(p: P4, v: vec4<f32>, ramp: vec4<f32>) -> vec4<f32> {
    let w_a = p.speed_factor * v;
    let w_b = p.b_speed_factor * v;
    let m_a0 = torque_nm(p, w_a);
    let m_b0 = torque_b_nm(p, w_b);
    var l = vec4(1.0);
    if (!SIMPLE) {
        l = battery_share4(p, w_a, m_a0, w_b, m_b0) * ramp;
    }
    let on = v <= p.v_cap_m_s;
    let m_a = select(vec4(0.0), m_a0 * l, on);
    let m_b = select(vec4(0.0), m_b0 * l, on);
    var rel = v;
    if (!SIMPLE) {
        rel = v - p.wind_speed_m_s;
    }
    let res = p.resist0_n + p.resist1_n_s_m * v + p.drag_kg_m * rel * abs(rel);
    let moving = v > vec4(0.0);
    let d_a = m_a * p.speed_factor - select(vec4(0.0), p.friction_force_n, moving);
    let d_b = m_b * p.b_speed_factor - select(vec4(0.0), p.b_friction_force_n, moving);
    var a = (d_a + d_b - res) * p.inv_mass_1_kg;
    if (!SIMPLE) {
        let a_slips = (p.grip_a_n + d_b - res) * p.inv_mass_a_slip_1_kg;
        let b_slips = (d_a + p.grip_b_n - res) * p.inv_mass_b_slip_1_kg;
        let both = (p.grip_a_n + p.grip_b_n - res) * p.inv_mass_1_kg;
        a = min(min(a, a_slips), min(b_slips, both));
    }
    return a;
}

// dynamics.rs: accel_zones_with (resistance_n, traction_n); `ramp` is the launch factor.
fn accel(p: P4, v: vec4<f32>, ramp: vec4<f32>) -> vec4<f32> {
    if (TWO) {
        return accel_two(p, v, ramp);
    }
    let w = p.speed_factor * v;
    // The speed cap in the body frame, on the number the clamp uses (see zone_torque).
    var m_t = torque_nm(p, w);
    // dynamics.rs: accel_zones_with — SIMPLE (no wind, no tyre or battery limit and no launch
    // ramp anywhere in the run) compiles those terms out; the result is the same.
    if (!SIMPLE) {
        m_t = min(m_t, battery_torque4(p.battery_q0_w, p.battery_fe, p.battery_ed, p.battery_cu4, p.battery_inv, w)) * ramp;
    }
    let m_e = select(vec4(0.0), m_t, v <= p.v_cap_m_s);
    var rel = v;
    if (!SIMPLE) {
        rel = v - p.wind_speed_m_s;
    }
    let res = p.resist0_n + p.resist1_n_s_m * v + p.drag_kg_m * rel * abs(rel);
    let fric = select(vec4(0.0), p.friction_force_n, v > vec4(0.0));
    var ft = m_e * p.speed_factor - fric;
    if (!SIMPLE) {
        ft = min(ft, p.traction_a_n - p.traction_b * res);
    }
    return (ft - res) * p.inv_mass_1_kg;
}

// One crossing record, four lanes: first step with x[k+1] >= goal (docs/model.md, section 4).
struct Ev {
    k: vec4<u32>,
    x0: vec4<f32>,
    x1: vec4<f32>,
}

fn ev_load(a: State, b: State, c: State, d: State, e: u32) -> Ev {
    return Ev(vec4(a.ev_k[e], b.ev_k[e], c.ev_k[e], d.ev_k[e]),
              vec4(a.ev_x0[e], b.ev_x0[e], c.ev_x0[e], d.ev_x0[e]),
              vec4(a.ev_x1[e], b.ev_x1[e], c.ev_x1[e], d.ev_x1[e]));
}

fn ev_store(st: ptr<function, State>, lane: u32, e: u32, ev: Ev) {
    (*st).ev_k[e] = ev.k[lane];
    (*st).ev_x0[e] = ev.x0[lane];
    (*st).ev_x1[e] = ev.x1[lane];
}

// The integration state of four configurations, as vec4 lanes.
struct S4 {
    v: vec4<f32>,
    s: vec4<f32>,
    s_comp: vec4<f32>,
    v_comp: vec4<f32>,
    v_peak: vec4<f32>,
    pending: vec4<u32>,
    e0: Ev,
    e1: Ev,
    e2: Ev,
    e3: Ev,
    e4: Ev,
    e5: Ev,
    d0: Ev,
    d1: Ev,
    dv0: vec4<f32>,
    dw0: vec4<f32>,
    dv1: vec4<f32>,
    dw1: vec4<f32>,
}

fn load4(i: u32) -> S4 {
    let s0 = states[i];
    let s1 = states[i + 1u];
    let s2 = states[i + 2u];
    let s3 = states[i + 3u];
    var q: S4;
    q.v = vec4(s0.v_m_s, s1.v_m_s, s2.v_m_s, s3.v_m_s);
    q.s = vec4(s0.s_m, s1.s_m, s2.s_m, s3.s_m);
    q.s_comp = vec4(s0.s_comp_m, s1.s_comp_m, s2.s_comp_m, s3.s_comp_m);
    q.v_comp = vec4(s0.v_comp_m_s, s1.v_comp_m_s, s2.v_comp_m_s, s3.v_comp_m_s);
    q.v_peak = vec4(s0.v_peak_m_s, s1.v_peak_m_s, s2.v_peak_m_s, s3.v_peak_m_s);
    q.pending = vec4(s0.pending, s1.pending, s2.pending, s3.pending);
    q.e0 = ev_load(s0, s1, s2, s3, 0u);
    q.e1 = ev_load(s0, s1, s2, s3, 1u);
    q.e2 = ev_load(s0, s1, s2, s3, 2u);
    q.e3 = ev_load(s0, s1, s2, s3, 3u);
    q.e4 = ev_load(s0, s1, s2, s3, 4u);
    q.e5 = ev_load(s0, s1, s2, s3, 5u);
    q.d0 = ev_load(s0, s1, s2, s3, 6u);
    q.d1 = ev_load(s0, s1, s2, s3, 7u);
    q.dv0 = vec4(s0.dv0[0], s1.dv0[0], s2.dv0[0], s3.dv0[0]);
    q.dw0 = vec4(s0.dv1[0], s1.dv1[0], s2.dv1[0], s3.dv1[0]);
    q.dv1 = vec4(s0.dv0[1], s1.dv0[1], s2.dv0[1], s3.dv0[1]);
    q.dw1 = vec4(s0.dv1[1], s1.dv1[1], s2.dv1[1], s3.dv1[1]);
    return q;
}

// Write four states back; returns how many still have events to find.
fn store4(i: u32, q: S4, gq: GS4, steps: u32) -> u32 {
    var unfinished_here = 0u;
    for (var lane = 0u; lane < 4u; lane = lane + 1u) {
        var st: State;
        st.v_m_s = q.v[lane];
        st.s_m = q.s[lane];
        st.s_comp_m = q.s_comp[lane];
        st.v_comp_m_s = q.v_comp[lane];
        st.v_peak_m_s = q.v_peak[lane];
        st.steps = steps;
        st.pending = q.pending[lane];
        ev_store(&st, lane, 0u, q.e0);
        ev_store(&st, lane, 1u, q.e1);
        ev_store(&st, lane, 2u, q.e2);
        ev_store(&st, lane, 3u, q.e3);
        ev_store(&st, lane, 4u, q.e4);
        ev_store(&st, lane, 5u, q.e5);
        ev_store(&st, lane, 6u, q.d0);
        ev_store(&st, lane, 7u, q.d1);
        st.dv0[0] = q.dv0[lane];
        st.dv1[0] = q.dw0[lane];
        st.dv0[1] = q.dv1[lane];
        st.dv1[1] = q.dw1[lane];
        st.gear = gq.g[lane];
        st.shift_left = gq.left[lane];
        st.gear_b = gq.g_b[lane];
        st.shift_left_b = gq.left_b[lane];
        st.shift_k = gq.shift_k[lane];
        st.shift_v_m_s = gq.shift_v[lane];
        states[i + lane] = st;
        unfinished_here += select(0u, 1u, q.pending[lane] != 0u);
    }
    return unfinished_here;
}

// Events still to find per lane, from the crossing records (counted when needed, not per step).
fn remaining(q: S4) -> vec4<u32> {
    let none = vec4(NONE);
    let one = vec4(1u);
    let zero = vec4(0u);
    var r = select(zero, one, q.e0.k == none) + select(zero, one, q.d0.k == none);
    if (N_SPEED > 1u) { r += select(zero, one, q.e1.k == none); }
    if (N_SPEED > 2u) { r += select(zero, one, q.e2.k == none); }
    if (N_SPEED > 3u) { r += select(zero, one, q.e3.k == none); }
    if (N_SPEED > 4u) { r += select(zero, one, q.e4.k == none); }
    if (N_SPEED > 5u) { r += select(zero, one, q.e5.k == none); }
    if (N_DIST > 1u) { r += select(zero, one, q.d1.k == none); }
    return r;
}

// The gearboxes of four lanes.
struct G4 {
    a: GearParams,
    b: GearParams,
    c: GearParams,
    d: GearParams,
}

// Gear state of four lanes (reference.rs: GearState, plus the first upshift).
struct GS4 {
    g: vec4<u32>,
    left: vec4<u32>,
    shift_k: vec4<u32>,
    shift_v: vec4<f32>,
    // Two motors: motor 1's gear and shift (g, left are motor 0's).
    g_b: vec4<u32>,
    left_b: vec4<u32>,
}

fn gload4(i: u32) -> GS4 {
    let s0 = states[i];
    let s1 = states[i + 1u];
    let s2 = states[i + 2u];
    let s3 = states[i + 3u];
    return GS4(vec4(s0.gear, s1.gear, s2.gear, s3.gear),
               vec4(s0.shift_left, s1.shift_left, s2.shift_left, s3.shift_left),
               vec4(s0.shift_k, s1.shift_k, s2.shift_k, s3.shift_k),
               vec4(s0.shift_v_m_s, s1.shift_v_m_s, s2.shift_v_m_s, s3.shift_v_m_s),
               vec4(s0.gear_b, s1.gear_b, s2.gear_b, s3.gear_b),
               vec4(s0.shift_left_b, s1.shift_left_b, s2.shift_left_b, s3.shift_left_b));
}

// Lanes that shift: no torque, no friction, no tyre limit, the rotor decoupled (the
// speed cap stays the gear being engaged's). accel() then gives -R / (m2 + m3).
fn neutral(p: P4, q: G4, sh: vec4<bool>) -> P4 {
    var r = p;
    let z = vec4(0.0);
    r.max_torque_nm = select(p.max_torque_nm, z, sh);
    r.power_w = select(p.power_w, z, sh);
    r.power_w2 = select(p.power_w2, z, sh);
    r.table_scale = select(p.table_scale, z, sh);
    r.friction_force_n = select(p.friction_force_n, z, sh);
    let inv_n = vec4(q.a.inv_mass_neutral, q.b.inv_mass_neutral, q.c.inv_mass_neutral, q.d.inv_mass_neutral);
    r.inv_mass_1_kg = select(p.inv_mass_1_kg, inv_n, sh);
    r.traction_a_n = select(p.traction_a_n, vec4(1e30), sh);
    r.traction_b = select(p.traction_b, z, sh);
    return r;
}

// Before step k (reference.rs: Gearbox::target, GearState::before_step): lanes not
// shifting go up while the next gear pulls at least as hard or the current one is at its
// cap; a lane that goes up starts a shift (and records its first upshift).
fn shift_rule(p: P4, q: G4, st: ptr<function, GS4>, v: vec4<f32>, k: u32) {
    let n = vec4(q.a.n, q.b.n, q.c.n, q.d.n);
    let idle = (*st).left == vec4(0u);
    var t = (*st).g;
    for (var it = 0u; it < 3u; it = it + 1u) {
        let can = idle & (t + vec4(1u) < n);
        if (!any(can)) {
            break;
        }
        let tn = min(t + vec4(1u), n - vec4(1u));
        let pt = in_gear(p, q, t);
        let pn = in_gear(p, q, tn);
        let ramp = launch4(p, k);
        let up = can & ((v >= pt.v_cap_m_s) | (accel(pn, v, ramp) >= accel(pt, v, ramp)));
        if (!any(up)) {
            break;
        }
        t = select(t, tn, up);
    }
    let started = t > (*st).g;
    let first = started & ((*st).shift_k == vec4(NONE));
    (*st).shift_k = select((*st).shift_k, vec4(k + 1u), first);
    (*st).shift_v = select((*st).shift_v, v, first);
    let steps = vec4(q.a.shift_steps, q.b.shift_steps, q.c.shift_steps, q.d.shift_steps);
    (*st).left = select((*st).left, steps, started);
    (*st).g = t;
}

// With gearboxes the first upshift is an event too (an early stop waits for it).
fn shift_pending(st: GS4) -> vec4<u32> {
    if (!GEARS) {
        return vec4(0u);
    }
    return select(vec4(0u), vec4(1u), st.shift_k == vec4(NONE));
}

// One step of four multi-speed configurations: the rule, the step in the gear (or in
// neutral), then one shift step fewer to go.
fn advance_gears(p: P4, q: G4, st: ptr<function, GS4>, s4: ptr<function, S4>, k: u32) {
    shift_rule(p, q, st, (*s4).v, k);
    let sh = (*st).left > vec4(0u);
    advance(neutral(in_gear(p, q, (*st).g), q, sh), s4, k);
    (*st).left = select((*st).left, (*st).left - vec4(1u), sh);
}

// Two motors with gearboxes (reference.rs: two_state): lane by lane motor 0 in gear ga and
// motor 1 in gear gb; a shifting motor (sa, sb) gives no torque and no friction, and its
// rotor leaves the mass.
fn in_gears2(p: P4, q: G4, ga: vec4<u32>, gb: vec4<u32>, sa: vec4<bool>, sb: vec4<bool>) -> P4 {
    var r = p;
    let z = vec4(0.0);
    r.speed_factor = vec4(q.a.speed_factor[ga.x], q.b.speed_factor[ga.y], q.c.speed_factor[ga.z], q.d.speed_factor[ga.w]);
    let fa = vec4(q.a.friction_force_n[ga.x], q.b.friction_force_n[ga.y], q.c.friction_force_n[ga.z], q.d.friction_force_n[ga.w]);
    r.friction_force_n = select(fa, z, sa);
    r.b_speed_factor = vec4(q.a.b_speed_factor_g[gb.x], q.b.b_speed_factor_g[gb.y], q.c.b_speed_factor_g[gb.z], q.d.b_speed_factor_g[gb.w]);
    let fb = vec4(q.a.b_friction_force_g_n[gb.x], q.b.b_friction_force_g_n[gb.y], q.c.b_friction_force_g_n[gb.z], q.d.b_friction_force_g_n[gb.w]);
    r.b_friction_force_n = select(fb, z, sb);
    r.max_torque_nm = select(p.max_torque_nm, z, sa);
    r.power_w = select(p.power_w, z, sa);
    r.power_w2 = select(p.power_w2, z, sa);
    r.table_scale = select(p.table_scale, z, sa);
    r.b_max_torque_nm = select(p.b_max_torque_nm, z, sb);
    r.b_power_w = select(p.b_power_w, z, sb);
    r.b_power_w2 = select(p.b_power_w2, z, sb);
    r.b_table_scale = select(p.b_table_scale, z, sb);
    let m1a = vec4(q.a.m1_a_kg[ga.x], q.b.m1_a_kg[ga.y], q.c.m1_a_kg[ga.z], q.d.m1_a_kg[ga.w]);
    let m1b = vec4(q.a.m1_b_kg[gb.x], q.b.m1_b_kg[gb.y], q.c.m1_b_kg[gb.z], q.d.m1_b_kg[gb.w]);
    let m = vec4(q.a.m_rest_kg, q.b.m_rest_kg, q.c.m_rest_kg, q.d.m_rest_kg) + select(m1a, z, sa) + select(m1b, z, sb);
    let sbeta = vec4(q.a.s_beta_kg, q.b.s_beta_kg, q.c.s_beta_kg, q.d.s_beta_kg);
    r.inv_mass_1_kg = 1.0 / m;
    r.inv_mass_a_slip_1_kg = 1.0 / (m - sbeta);
    r.inv_mass_b_slip_1_kg = 1.0 / (m + sbeta);
    let cap_a = vec4(q.a.cap_a_m_s[ga.x], q.b.cap_a_m_s[ga.y], q.c.cap_a_m_s[ga.z], q.d.cap_a_m_s[ga.w]);
    let cap_b = vec4(q.a.cap_b_m_s[gb.x], q.b.cap_b_m_s[gb.y], q.c.cap_b_m_s[gb.z], q.d.cap_b_m_s[gb.w]);
    let lim = vec4(q.a.v_limit_m_s, q.b.v_limit_m_s, q.c.v_limit_m_s, q.d.v_limit_m_s);
    r.v_cap_m_s = min(min(cap_a, cap_b), lim);
    return r;
}

// One motor's gear of four lanes in the two-motor rule: from gear t (lanes `can`), up while
// the next gear pulls at least as hard or the motor is at its own cap in gear t (`cap` per
// gear); the other motor held in its gear and state (reference.rs: TwoDrive::target).
fn two_target(p: P4, q: G4, st: GS4, motor: u32, can: vec4<bool>, v: vec4<f32>, ramp: vec4<f32>) -> vec4<u32> {
    let sa = st.left > vec4(0u);
    let sb = st.left_b > vec4(0u);
    var t = select(st.g_b, st.g, motor == 0u);
    let n = select(vec4(q.a.n_b, q.b.n_b, q.c.n_b, q.d.n_b), vec4(q.a.n, q.b.n, q.c.n, q.d.n), motor == 0u);
    var go = can & (t + vec4(1u) < n);
    for (var it = 0u; it < 3u; it = it + 1u) {
        if (!any(go)) {
            break;
        }
        let tn = min(t + vec4(1u), n - vec4(1u));
        var here: P4;
        var up: P4;
        var cap: vec4<f32>;
        if (motor == 0u) {
            here = in_gears2(p, q, t, st.g_b, sa, sb);
            up = in_gears2(p, q, tn, st.g_b, sa, sb);
            cap = vec4(q.a.cap_a_m_s[t.x], q.b.cap_a_m_s[t.y], q.c.cap_a_m_s[t.z], q.d.cap_a_m_s[t.w]);
        } else {
            here = in_gears2(p, q, st.g, t, sa, sb);
            up = in_gears2(p, q, st.g, tn, sa, sb);
            cap = vec4(q.a.cap_b_m_s[t.x], q.b.cap_b_m_s[t.y], q.c.cap_b_m_s[t.z], q.d.cap_b_m_s[t.w]);
        }
        go = go & ((v >= cap) | (accel(up, v, ramp) >= accel(here, v, ramp)));
        t = select(t, tn, go);
        go = go & (t + vec4(1u) < n);
    }
    return t;
}

// Before step k: both motors' rules on the state at the start of the step (a motor that goes
// up starts its shift; the first upshift of either is recorded), then the step in the state,
// then one shift step fewer to go for each shifting motor.
fn advance_two_gears(p: P4, q: G4, st: ptr<function, GS4>, s4: ptr<function, S4>, k: u32) {
    let v = (*s4).v;
    let ramp = launch4(p, k);
    let s0 = *st;
    let ta = two_target(p, q, s0, 0u, s0.left == vec4(0u), v, ramp);
    let tb = two_target(p, q, s0, 1u, s0.left_b == vec4(0u), v, ramp);
    let up_a = ta > s0.g;
    let up_b = tb > s0.g_b;
    let first = (up_a | up_b) & (s0.shift_k == vec4(NONE));
    (*st).shift_k = select(s0.shift_k, vec4(k + 1u), first);
    (*st).shift_v = select(s0.shift_v, v, first);
    (*st).left = select(s0.left, vec4(q.a.shift_steps, q.b.shift_steps, q.c.shift_steps, q.d.shift_steps), up_a);
    (*st).left_b = select(s0.left_b, vec4(q.a.shift_steps_b, q.b.shift_steps_b, q.c.shift_steps_b, q.d.shift_steps_b), up_b);
    (*st).g = ta;
    (*st).g_b = tb;
    let sa = (*st).left > vec4(0u);
    let sb = (*st).left_b > vec4(0u);
    advance(in_gears2(p, q, ta, tb, sa, sb), s4, k);
    (*st).left = select((*st).left, (*st).left - vec4(1u), sa);
    (*st).left_b = select((*st).left_b, (*st).left_b - vec4(1u), sb);
}

// One step of four configurations (reference.rs: step_with, clamp_speed, event detection).
fn advance(p: P4, q: ptr<function, S4>, k: u32) {
    let dt = cfg.dt_s;
    let v = (*q).v;
    let s = (*q).s;
    let kv = vec4(k + 1u);
    let none = vec4(NONE);
    let tg = cfg.speed_targets_m_s;
    let td = cfg.dist_targets_m;
    var dv: vec4<f32>;
    var ds: vec4<f32>;
    let ramp = launch4(p, k);
    if (INTEGRATOR == 0u) {
        dv = dt * accel(p, v, ramp);
        ds = dt * v;
    } else {
        let q1 = accel(p, v, ramp);
        let v2 = v + 0.5 * dt * q1;
        let q2 = accel(p, v2, ramp);
        let v3 = v + 0.5 * dt * q2;
        let q3 = accel(p, v3, ramp);
        let v4 = v + dt * q3;
        let q4 = accel(p, v4, ramp);
        dv = dt / 6.0 * (q1 + 2.0 * q2 + 2.0 * q3 + q4);
        ds = dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
    }
    // v += dv and s += ds, compensated (Kahan): in f32, a rounding bias of half an ulp per
    // step adds up over thousands of steps (mm/s in v, cm in s).
    let cv = kahan4(v, (*q).v_comp, dv, cfg.one);
    let vs = cv.sum;
    (*q).v_comp = cv.comp;
    // reference.rs: clamp_speed. (The compensation left over when the speed is clamped is an
    // ulp-sized remainder of the unclamped sum; carrying it is harmless.)
    let vn = max(min(vs, p.v_cap_m_s), vec4(0.0));
    let ks = kahan4(s, (*q).s_comp, ds, cfg.one);
    let sn = ks.sum;
    (*q).s_comp = ks.comp;
    // events: first step with x[k+1] >= target
    var h = ((*q).e0.k == none) & (vn >= vec4(tg.x));
    (*q).e0 = Ev(select((*q).e0.k, kv, h), select((*q).e0.x0, v, h), select((*q).e0.x1, vn, h));
    if (N_SPEED > 1u) {
        h = ((*q).e1.k == none) & (vn >= vec4(tg.y));
        (*q).e1 = Ev(select((*q).e1.k, kv, h), select((*q).e1.x0, v, h), select((*q).e1.x1, vn, h));
    }
    if (N_SPEED > 2u) {
        h = ((*q).e2.k == none) & (vn >= vec4(tg.z));
        (*q).e2 = Ev(select((*q).e2.k, kv, h), select((*q).e2.x0, v, h), select((*q).e2.x1, vn, h));
    }
    if (N_SPEED > 3u) {
        h = ((*q).e3.k == none) & (vn >= vec4(tg.w));
        (*q).e3 = Ev(select((*q).e3.k, kv, h), select((*q).e3.x0, v, h), select((*q).e3.x1, vn, h));
    }
    if (N_SPEED > 4u) {
        h = ((*q).e4.k == none) & (vn >= vec4(cfg.speed_targets_hi_m_s.x));
        (*q).e4 = Ev(select((*q).e4.k, kv, h), select((*q).e4.x0, v, h), select((*q).e4.x1, vn, h));
    }
    if (N_SPEED > 5u) {
        h = ((*q).e5.k == none) & (vn >= vec4(cfg.speed_targets_hi_m_s.y));
        (*q).e5 = Ev(select((*q).e5.k, kv, h), select((*q).e5.x0, v, h), select((*q).e5.x1, vn, h));
    }
    h = ((*q).d0.k == none) & (sn >= vec4(td.x));
    (*q).d0 = Ev(select((*q).d0.k, kv, h), select((*q).d0.x0, s, h), select((*q).d0.x1, sn, h));
    (*q).dv0 = select((*q).dv0, v, h);
    (*q).dw0 = select((*q).dw0, vn, h);
    if (N_DIST > 1u) {
        h = ((*q).d1.k == none) & (sn >= vec4(td.y));
        (*q).d1 = Ev(select((*q).d1.k, kv, h), select((*q).d1.x0, s, h), select((*q).d1.x1, sn, h));
        (*q).dv1 = select((*q).dv1, v, h);
        (*q).dw1 = select((*q).dw1, vn, h);
    }
    (*q).v = vn;
    (*q).s = sn;
    (*q).v_peak = max((*q).v_peak, vn);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // SETS sets of four configurations per invocation, as vec4 lanes: more independent
    // chains per invocation. (Two sets miscompile for table curves on lavapipe — Mesa 22.3,
    // LLVM 15: wrong speeds when advance() with the table's search loop is inlined twice —
    // so the host asks for one set there; tests/gpu.rs catches it.)
    let i = gid.x * 4u * SETS;
    if (i >= cfg.n_cells) {
        return;
    }
    var a = load4(i);
    var b: S4;
    if (SETS > 1u) {
        b = load4(i + 4u);
    }
    // Gear state and gearboxes (left at zero without GEARS).
    var ga: GS4;
    var gb: GS4;
    var qa: G4;
    var qb: G4;
    if (GEARS) {
        ga = gload4(i);
        qa = G4(gears[i], gears[i + 1u], gears[i + 2u], gears[i + 3u]);
        if (SETS > 1u) {
            gb = gload4(i + 4u);
            qb = G4(gears[i + 4u], gears[i + 5u], gears[i + 6u], gears[i + 7u]);
        }
    }
    if (STOP_EARLY && all(remaining(a) + shift_pending(ga) == vec4(0u))
        && (SETS == 1u || all(remaining(b) + shift_pending(gb) == vec4(0u)))) {
        return;
    }
    let pa = pack(params[i], params[i + 1u], params[i + 2u], params[i + 3u]);
    var pb: P4;
    if (SETS > 1u) {
        pb = pack(params[i + 4u], params[i + 5u], params[i + 6u], params[i + 7u]);
    }
    var steps = states[i].steps;
    for (var j = 0u; j < cfg.step_count; j = j + 1u) {
        let k = cfg.step_begin + j;
        if (GEARS && TWO) {
            advance_two_gears(pa, qa, &ga, &a, k);
            if (SETS > 1u) {
                advance_two_gears(pb, qb, &gb, &b, k);
            }
        } else if (GEARS) {
            advance_gears(pa, qa, &ga, &a, k);
            if (SETS > 1u) {
                advance_gears(pb, qb, &gb, &b, k);
            }
        } else {
            advance(pa, &a, k);
            if (SETS > 1u) {
                advance(pb, &b, k);
            }
        }
        steps = k + 1u;
        if (STOP_EARLY && all(remaining(a) + shift_pending(ga) == vec4(0u))
            && (SETS == 1u || all(remaining(b) + shift_pending(gb) == vec4(0u)))) {
            break;
        }
    }
    a.pending = remaining(a) + shift_pending(ga);
    var unfinished_here = store4(i, a, ga, steps);
    if (SETS > 1u) {
        b.pending = remaining(b) + shift_pending(gb);
        unfinished_here += store4(i + 4u, b, gb, steps);
    }
    if (unfinished_here != 0u) {
        atomicAdd(&unfinished, unfinished_here);
    }
}
