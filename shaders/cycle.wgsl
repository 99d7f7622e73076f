// drivespace drive-cycle kernel: one vehicle configuration per invocation walks the shared
// trace (every invocation reads the same interval at the same time: a broadcast read), a
// segment of `interval_count` intervals per dispatch, with its compensated sums kept on the
// device between segments.
//
// Mirrors src/model/energy.rs (`interval`, `CycleSums::add`) line by line, in f32, and
// src/model/curve.rs (zone_torque, TorqueTable::torque_nm). The structs mirror
// src/sim/params.rs (GpuCycleSettings, GpuCycleParams, GpuCycleState); tests/gpu.rs checks
// their layout with naga.

override CURVE: u32 = 0u;        // 0 analytic zones, 1 table
override N_GEARS: u32 = 1u;      // gears per configuration: params hold N_GEARS entries each

struct CycleSettings {
    n_cells: u32,
    n_table: u32,          // points in `table` (0: analytic curves)
    interval_begin: u32,
    interval_count: u32,
    has_grade: u32,        // 1: the trace's grade, 0: each configuration's own
    one: f32,              // 1.0, opaque to the compiler: keeps the Kahan sums intact
    _pad0: u32,
    _pad1: u32,
}

// One per configuration: the coefficients of energy.rs's list, in its order.
struct CycleParams {
    speed_factor: f32,
    inv_speed_factor: f32,
    mass_kg: f32,
    drag_kg_m: f32,
    wind_speed_m_s: f32,
    resist0_n: f32,
    rolling0_n: f32,
    rolling1_n_s_m: f32,
    m2g_n: f32,
    drive_eff: f32,
    inv_drive_eff: f32,
    max_torque_nm: f32,
    power_w: f32,
    power_w2: f32,
    max_speed_rad_s: f32,
    v_cap_m_s: f32,
    loss_cu: f32,
    loss_fe: f32,
    loss_ed: f32,
    loss_0: f32,
    regen_max_w: f32,
    aux_power_w: f32,
    sqrt_eta_b: f32,
    inv_sqrt_eta_b: f32,
    table_scale: f32,
    curve_kind: u32,       // informational: the CURVE override decides
}

// Kahan sums (value, compensation) and the missed count.
struct CycleState {
    energy_j: f32,
    energy_comp: f32,
    regen_j: f32,
    regen_comp: f32,
    missed_s: f32,
    missed_comp: f32,
    missed: u32,
    _pad: u32,
    gear_m: vec4<f32>,     // distance driven in each gear (multi-speed gearboxes)
}

@group(0) @binding(0) var<uniform> cs: CycleSettings;
@group(0) @binding(1) var<storage, read> params: array<CycleParams>;
// Per interval: (dt_s, mean speed, acceleration, sine of the grade).
@group(0) @binding(2) var<storage, read> trace: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> table: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read_write> states: array<CycleState>;

// The full-throttle envelope (a table is read at min(w, w_max)).
fn envelope(p: CycleParams, w_in: f32) -> f32 {
    if (CURVE == 0u) {
        let w = w_in;
        let inv_w = 1.0 / max(w, 1e-6);
        return min(min(p.max_torque_nm, p.power_w * inv_w), p.power_w2 * inv_w * inv_w);
    }
    let n = cs.n_table;
    let w = min(w_in, p.max_speed_rad_s);
    if (w <= table[0].x) {
        return p.table_scale * table[0].y;
    }
    if (w > table[n - 1u].x) {
        return 0.0;
    }
    var lo = 1u;
    var hi = n - 1u;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (table[mid].x < w) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    let a = table[lo - 1u];
    let b = table[lo];
    let f = (w - a.x) / (b.x - a.x);
    return p.table_scale * (a.y + f * (b.y - a.y));
}

// s.x += x with compensation in s.y.
fn kahan(s: vec2<f32>, x: f32) -> vec2<f32> {
    let y = x - s.y;
    let t = s.x + y;
    return vec2(t, ((t - s.x) * cs.one) - y);
}

// One interval of energy.rs `interval`: (battery energy, battery power, motor torque,
// 1 if missed else 0).
fn interval(p: CycleParams, iv: vec4<f32>) -> vec4<f32> {
    let v = iv.y;
    let rel = v - p.wind_speed_m_s;
    var resist = p.resist0_n;
    if (cs.has_grade == 1u) {
        resist = p.rolling0_n + p.m2g_n * iv.w;
    }
    let force = p.mass_kg * iv.z + p.drag_kg_m * rel * abs(rel) + (resist + p.rolling1_n_s_m * v);
    let w = p.speed_factor * v;
    let m_net = force * p.inv_speed_factor;
    var m_demand = m_net * p.drive_eff;
    if (m_net > 0.0) {
        m_demand = m_net * p.inv_drive_eff;
    }
    let env = envelope(p, w);
    let over_cap = v > p.v_cap_m_s;
    let missed = over_cap || m_demand > env;
    var m = min(max(m_demand, -env), env);
    if (over_cap) {
        m = 0.0;
    }
    var loss = 0.0;
    if (w > 0.0) {
        loss = p.loss_cu * m * m + p.loss_fe * w + p.loss_ed * w * w + p.loss_0;
    }
    let p_m = max(m * w + loss, -p.regen_max_w);
    let p_b = p_m + p.aux_power_w;
    var de = p_b * iv.x * p.sqrt_eta_b;
    if (p_b >= 0.0) {
        de = p_b * iv.x * p.inv_sqrt_eta_b;
    }
    return vec4(de, p_b, m, select(0.0, 1.0, missed));
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= cs.n_cells) {
        return;
    }
    let st = states[i];
    var e = vec2(st.energy_j, st.energy_comp);
    var r = vec2(st.regen_j, st.regen_comp);
    var ms = vec2(st.missed_s, st.missed_comp);
    var mn = st.missed;
    var gear_m = st.gear_m;
    let end = cs.interval_begin + cs.interval_count;
    for (var j = cs.interval_begin; j < end; j = j + 1u) {
        let iv = trace[j];
        var o = interval(params[i * N_GEARS], iv);
        if (N_GEARS > 1u) {
            // sim/cycle.rs: choose_gear — the least battery power of the gears that follow
            // the trace; if none does, the most tractive force. Ties: the lower gear.
            var best = 0u;
            var found = o.w == 0.0;
            var strongest = 0u;
            var f_best = o.z * params[i * N_GEARS].speed_factor;
            var so = o;
            var bo = o;
            for (var g = 1u; g < N_GEARS; g = g + 1u) {
                let pg = params[i * N_GEARS + g];
                let og = interval(pg, iv);
                if (og.w == 0.0) {
                    if (!found || og.y < bo.y) {
                        best = g;
                        bo = og;
                        found = true;
                    }
                } else {
                    let f = og.z * pg.speed_factor;
                    if (so.w == 0.0 || f > f_best) {
                        strongest = g;
                        so = og;
                        f_best = f;
                    }
                }
            }
            var k = strongest;
            o = so;
            if (found) {
                k = best;
                o = bo;
            }
            let d = iv.y * iv.x;
            gear_m = gear_m + select(vec4(0.0), vec4(d), vec4(k) == vec4(0u, 1u, 2u, 3u));
        }
        let de = o.x;
        e = kahan(e, de);
        if (de < 0.0) {
            r = kahan(r, -de);
        }
        if (o.w != 0.0) {
            ms = kahan(ms, iv.x);
            mn = mn + 1u;
        }
    }
    states[i] = CycleState(e.x, e.y, r.x, r.y, ms.x, ms.y, mn, 0u, gear_m);
}
