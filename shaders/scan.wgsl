// drivespace lockstep kernel: one vehicle configuration per invocation, `step_count` steps
// per dispatch, state kept on the device between dispatches.
//
// Mirrors src/model/dynamics.rs (accel_zones, Coeffs::resistance_n, Coeffs::traction_n),
// src/model/curve.rs (zone_torque, TorqueTable::torque_nm) and src/sim/reference.rs (step,
// clamp, event detection) line by line, in f32. The structs mirror src/sim/params.rs
// (#[repr(C)] bytemuck); tests/gpu_layout.rs checks sizes and offsets with naga.
// Event times are finished on the CPU in f64 from the raw crossing record (step index and
// the values either side), with the same code the CPU simulators use.

const NONE: u32 = 0xffffffffu;

// Pipeline-overridable constants: one pipeline per combination, so the driver compiles
// only the code a scan uses. (A software rasteriser such as lavapipe runs both sides of a
// branch it cannot prove uniform; a settings field here cost it a factor of five.)
override INTEGRATOR: u32 = 0u;   // 0 Euler, 1 RK4
override CURVE: u32 = 0u;        // 0 analytic zones, 1 table
override N_SPEED: u32 = 1u;      // speed targets, 1..4
override N_DIST: u32 = 1u;       // distance targets, 1..2
override STOP_EARLY: bool = false;

struct Settings {
    dt_s: f32,
    step_begin: u32,
    step_count: u32,
    n_cells: u32,
    integrator: u32,      // 0 Euler, 1 RK4
    stop_early: u32,      // 1: a cell stops once every event is reached
    n_table: u32,         // points in `table` (0: analytic curves only)
    n_speed: u32,
    n_dist: u32,
    one: f32,             // 1.0, opaque to the compiler: keeps the Kahan sums from being
                          // simplified away ((s + y) - s -> y is legal for inexact floats)
    _pad1: u32,
    _pad2: u32,
    speed_targets_m_s: vec4<f32>,
    dist_targets_m: vec4<f32>,
}

struct Params {
    speed_factor: f32,    // k = 2 i / d_w
    max_torque_nm: f32,
    power_w: f32,         // P
    power_w2: f32,        // P w_2
    max_speed_rad_s: f32,
    friction_force_n: f32,
    resist0_n: f32,
    resist1_n_s_m: f32,
    drag_kg_m: f32,
    wind_speed_m_s: f32,
    inv_mass_1_kg: f32,
    v_cap_m_s: f32,
    traction_a_n: f32,
    traction_b: f32,
    table_scale: f32,
    curve_kind: u32,      // 0 zones, 1 table
}

struct State {
    v_m_s: f32,
    s_m: f32,
    s_comp_m: f32,        // Kahan compensation of s (f32 sums of ~1e3 small steps)
    v_peak_m_s: f32,
    steps: u32,
    pending: u32,
    v_comp_m_s: f32,      // Kahan compensation of v
    _pad0: u32,
    ev_k: array<u32, 8>,  // step of each crossing: speed targets 0..4, distances 4..6
    ev_x0: array<f32, 8>, // value before (v or s)
    ev_x1: array<f32, 8>, // value after
    dv0: array<f32, 4>,   // speed before/after at distance crossings
    dv1: array<f32, 4>,
}

@group(0) @binding(0) var<uniform> cfg: Settings;
@group(0) @binding(1) var<storage, read> params: array<Params>;
@group(0) @binding(2) var<storage, read_write> states: array<State>;
@group(0) @binding(3) var<storage, read> table: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read_write> unfinished: atomic<u32>;

// curve.rs: zone_torque / TorqueTable::torque_nm (below w_max; the caller applies the cap)
fn torque_nm(p: Params, w_in: f32) -> f32 {
    if (CURVE == 0u) {
        let inv_w = 1.0 / max(w_in, 1e-6);
        return min(min(p.max_torque_nm, p.power_w * inv_w), p.power_w2 * inv_w * inv_w);
    }
    // dynamics.rs: net_force_n holds w within the table at the cap.
    let n = cfg.n_table;
    let w = min(w_in, p.max_speed_rad_s);
    if (w <= table[0].x) {
        return p.table_scale * table[0].y;
    }
    if (w > table[n - 1u].x) {
        return 0.0;
    }
    var k = 1u;
    while (table[k].x < w) {
        k = k + 1u;
    }
    let a = table[k - 1u];
    let b = table[k];
    let f = (w - a.x) / (b.x - a.x);
    return p.table_scale * (a.y + f * (b.y - a.y));
}

// dynamics.rs: accel_zones (resistance_n, traction_n)
fn accel(p: Params, v: f32) -> f32 {
    // The speed cap in the body frame, on the number the clamp uses (see zone_torque).
    let w = p.speed_factor * v;
    let m_e = select(0.0, torque_nm(p, w), v <= p.v_cap_m_s);
    let rel = v - p.wind_speed_m_s;
    let res = p.resist0_n + p.resist1_n_s_m * v + p.drag_kg_m * rel * abs(rel);
    let fric = select(0.0, p.friction_force_n, v > 0.0);
    let ft = min(m_e * p.speed_factor - fric, p.traction_a_n - p.traction_b * res);
    return (ft - res) * p.inv_mass_1_kg;
}

// One speed crossing: first step with v[k+1] >= target (SPEC §5). Scalars, not arrays:
// dynamically indexed private arrays become memory traffic on many drivers.
fn speed_event(ek: ptr<function, u32>, x0: ptr<function, f32>, x1: ptr<function, f32>,
               goal: f32, k: u32, v: f32, vn: f32) -> u32 {
    if (*ek == NONE && vn >= goal) {
        *ek = k;
        *x0 = v;
        *x1 = vn;
        return 1u;
    }
    return 0u;
}

fn distance_event(ek: ptr<function, u32>, x0: ptr<function, f32>, x1: ptr<function, f32>,
                  v0: ptr<function, f32>, v1: ptr<function, f32>,
                  goal: f32, k: u32, s: f32, sn: f32, v: f32, vn: f32) -> u32 {
    if (*ek == NONE && sn >= goal) {
        *ek = k;
        *x0 = s;
        *x1 = sn;
        *v0 = v;
        *v1 = vn;
        return 1u;
    }
    return 0u;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= cfg.n_cells) {
        return;
    }
    let st0 = states[i];
    if (STOP_EARLY && st0.pending == 0u) {
        return;
    }
    let p = params[i];
    let dt = cfg.dt_s;
    var v = st0.v_m_s;
    var s = st0.s_m;
    var s_comp = st0.s_comp_m;
    var v_comp = st0.v_comp_m_s;
    var v_peak = st0.v_peak_m_s;
    var steps = st0.steps;
    var pending = st0.pending;
    var k0 = st0.ev_k[0]; var a0 = st0.ev_x0[0]; var b0 = st0.ev_x1[0];
    var k1 = st0.ev_k[1]; var a1 = st0.ev_x0[1]; var b1 = st0.ev_x1[1];
    var k2 = st0.ev_k[2]; var a2 = st0.ev_x0[2]; var b2 = st0.ev_x1[2];
    var k3 = st0.ev_k[3]; var a3 = st0.ev_x0[3]; var b3 = st0.ev_x1[3];
    var kd0 = st0.ev_k[4]; var sa0 = st0.ev_x0[4]; var sb0 = st0.ev_x1[4]; var va0 = st0.dv0[0]; var vb0 = st0.dv1[0];
    var kd1 = st0.ev_k[5]; var sa1 = st0.ev_x0[5]; var sb1 = st0.ev_x1[5]; var va1 = st0.dv0[1]; var vb1 = st0.dv1[1];
    let tg = cfg.speed_targets_m_s;
    let td = cfg.dist_targets_m;
    for (var j = 0u; j < cfg.step_count; j = j + 1u) {
        let k = cfg.step_begin + j;
        // reference.rs: step_with
        var dv: f32;
        var ds: f32;
        if (INTEGRATOR == 0u) {
            dv = dt * accel(p, v);
            ds = dt * v;
        } else {
            let q1 = accel(p, v);
            let v2 = v + 0.5 * dt * q1;
            let q2 = accel(p, v2);
            let v3 = v + 0.5 * dt * q2;
            let q3 = accel(p, v3);
            let v4 = v + dt * q3;
            let q4 = accel(p, v4);
            dv = dt / 6.0 * (q1 + 2.0 * q2 + 2.0 * q3 + q4);
            ds = dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
        }
        // v += dv and s += ds, compensated (Kahan): in f32, a rounding bias of half an ulp
        // per step adds up over thousands of steps (mm/s in v, cm in s); the compensation
        // keeps both within an ulp or so of the f64 sums.
        let yv = dv - v_comp;
        var vn = v + yv;
        v_comp = (vn * cfg.one - v) - yv;
        // reference.rs: clamp_speed (a clamped speed is exact: no compensation to carry)
        let vc = max(min(vn, p.v_cap_m_s), 0.0);
        if (vc != vn) {
            v_comp = 0.0;
        }
        vn = vc;
        let y = ds - s_comp;
        let sn = s + y;
        s_comp = (sn * cfg.one - s) - y;
        // events (uniform branches on the number of targets)
        var hits = speed_event(&k0, &a0, &b0, tg.x, k, v, vn);
        if (N_SPEED > 1u) { hits += speed_event(&k1, &a1, &b1, tg.y, k, v, vn); }
        if (N_SPEED > 2u) { hits += speed_event(&k2, &a2, &b2, tg.z, k, v, vn); }
        if (N_SPEED > 3u) { hits += speed_event(&k3, &a3, &b3, tg.w, k, v, vn); }
        hits += distance_event(&kd0, &sa0, &sb0, &va0, &vb0, td.x, k, s, sn, v, vn);
        if (N_DIST > 1u) { hits += distance_event(&kd1, &sa1, &sb1, &va1, &vb1, td.y, k, s, sn, v, vn); }
        pending -= hits;
        v = vn;
        s = sn;
        v_peak = max(v_peak, vn);
        steps = k + 1u;
        if (STOP_EARLY && pending == 0u) {
            break;
        }
    }
    var st: State;
    st.v_m_s = v;
    st.s_m = s;
    st.s_comp_m = s_comp;
    st.v_comp_m_s = v_comp;
    st.v_peak_m_s = v_peak;
    st.steps = steps;
    st.pending = pending;
    st.ev_k[0] = k0; st.ev_x0[0] = a0; st.ev_x1[0] = b0;
    st.ev_k[1] = k1; st.ev_x0[1] = a1; st.ev_x1[1] = b1;
    st.ev_k[2] = k2; st.ev_x0[2] = a2; st.ev_x1[2] = b2;
    st.ev_k[3] = k3; st.ev_x0[3] = a3; st.ev_x1[3] = b3;
    st.ev_k[4] = kd0; st.ev_x0[4] = sa0; st.ev_x1[4] = sb0; st.dv0[0] = va0; st.dv1[0] = vb0;
    st.ev_k[5] = kd1; st.ev_x0[5] = sa1; st.ev_x1[5] = sb1; st.dv0[1] = va1; st.dv1[1] = vb1;
    st.ev_k[6] = NONE;
    st.ev_k[7] = NONE;
    states[i] = st;
    if (pending != 0u) {
        atomicAdd(&unfinished, 1u);
    }
}
