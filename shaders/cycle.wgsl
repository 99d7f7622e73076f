// drivespace drive-cycle kernel: LANES vehicle configurations per invocation walk the shared
// trace side by side (every invocation reads the same interval at the same time: a broadcast
// read), a segment of `interval_count` intervals per dispatch, with their compensated sums
// kept on the device between segments.
//
// Composed with the generated structs (CycleSettings, CycleParams, CycleState:
// src/sim/params.rs) and shaders/common.wgsl (zone_torque, table_torque, loss_w, kahan) by
// src/sim/gpu/shader.rs. Mirrors src/model/energy.rs (`interval`, `CycleSums::add`) and
// src/sim/cycle.rs (`choose_gear`) in f32.

override CURVE: u32 = 0u;        // 0 analytic zones, 1 table
override N_GEARS: u32 = 1u;      // gears per configuration: params hold N_GEARS entries each
override BATTERY: bool = false;  // some configuration has a battery discharge limit
override MAP: u32 = 0u;          // an efficiency map: 0 none (the loss model), 1 both quadrants, 2 mirrored
override CIRCUIT: u32 = 0u;      // the battery's circuit: 0 none, 1 constant voltage, 2 OCV table
override RANGE: bool = false;    // the range run: the cycle again and again to the reserve
override TWO: bool = false;      // two motors, one per axle (the b_* fields of CycleParams)
override CURVE_B: u32 = 0u;      // two motors: motor 1's curve, 0 analytic zones, 1 table
override MAP_B: u32 = 0u;        // two motors: motor 1's efficiency map, as MAP
override LANES: u32 = 1u;        // configurations per invocation, 1..4 (see main)

@group(0) @binding(0) var<uniform> cs: CycleSettings;
@group(0) @binding(1) var<storage, read> params: array<CycleParams>;
// Per interval: (dt_s, mean speed, acceleration, sine of the grade).
@group(0) @binding(2) var<storage, read> trace: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> states: array<CycleState>;
// An efficiency map (lossmap.rs): n_map_speeds speeds [rad/s], n_map_torques torques [Nm],
// then the losses [W], speed-major.
@group(0) @binding(5) var<storage, read> lossmap: array<f32>;
// The open-circuit voltage table (battery.rs): n_ocv states of charge, then n_ocv voltages.
@group(0) @binding(6) var<storage, read> ocv: array<f32>;
// Range runs not over yet, counted after each segment.
@group(0) @binding(7) var<storage, read_write> unfinished: atomic<u32>;

// battery.rs: OcvTable::at — linear in the state of charge, held at the end points.
fn ocv_at(soc_in: f32) -> f32 {
    let n = cs.n_ocv;
    let s = clamp(soc_in, ocv[0], ocv[n - 1u]);
    // The first point above s, clamped to 1..n-1 (a fixed walk: the table is short).
    var hi = 1u;
    for (var k = 1u; k < n - 1u; k = k + 1u) {
        hi = select(hi, k + 1u, ocv[k] <= s);
    }
    let a = ocv[hi - 1u];
    let f = (s - a) / (ocv[hi] - a);
    return ocv[n + hi - 1u] + f * (ocv[n + hi] - ocv[n + hi - 1u]);
}

// energy.rs: through_circuit — (chemical energy drawn [J], charge drawn [C], current [A],
// terminal voltage [V]); the fifth value is 1 past the circuit's most power.
struct CircuitOut {
    energy: f32,
    charge: f32,
    current: f32,
    voltage: f32,
    over: bool,
}

fn through_circuit(p: CycleParams, p_b: f32, dt: f32, drawn: f32) -> CircuitOut {
    var u = p.ocv_scale_v;
    if (CIRCUIT == 2u) {
        u = p.ocv_scale_v * ocv_at(1.0 - drawn * p.inv_charge_c);
    }
    let r = p.battery_r_ohm;
    let disc = u * u - 4.0 * r * p_b;
    let ok = disc >= 0.0;
    var i = u / (2.0 * r);
    if (ok) {
        i = 2.0 * p_b / (u + sqrt(disc));
    }
    let p_c = u * i;
    var e = p_c * dt * p.sqrt_eta_b;
    if (p_c >= 0.0) {
        e = p_c * dt * p.inv_sqrt_eta_b;
    }
    return CircuitOut(e, e / u, i, u - r * i, !ok);
}

// lossmap.rs: locate — the cell of axis [base, base + n) holding x (clamped) and the
// fraction along it.
fn map_locate(base: u32, n: u32, x_in: f32) -> vec2<f32> {
    let x = clamp(x_in, lossmap[base], lossmap[base + n - 1u]);
    // The first point above x, clamped to 1..n-1 (at most 32 halvings).
    var lo = 1u;
    var hi = n - 1u;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (lossmap[base + mid] <= x) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    let a = lossmap[base + lo - 1u];
    let b = lossmap[base + lo];
    return vec2(f32(lo - 1u), (x - a) / (b - a));
}

// lossmap.rs: LossMap::at — bilinear in the map's own coordinates (motor 0's map).
fn map_at(m_in: f32, w: f32) -> f32 {
    return map_at_in(0u, cs.n_map_speeds, cs.n_map_torques, MAP == 2u, m_in, w);
}

// LossMap::at of the map at `start` in the binding, `ns` speeds × `nt` torques.
fn map_at_in(start: u32, ns: u32, nt: u32, mirrored: bool, m_in: f32, w: f32) -> f32 {
    var m = m_in;
    if (mirrored) {
        m = abs(m_in);
    }
    let cw = map_locate(start, ns, w);
    let ct = map_locate(start + ns, nt, m);
    let i = u32(cw.x);
    let j = u32(ct.x);
    let base = start + ns + nt;
    let l00 = lossmap[base + i * nt + j];
    let l01 = lossmap[base + i * nt + j + 1u];
    let l10 = lossmap[base + (i + 1u) * nt + j];
    let l11 = lossmap[base + (i + 1u) * nt + j + 1u];
    let lo = l00 + ct.y * (l01 - l00);
    let hi = l10 + ct.y * (l11 - l10);
    return lo + cw.y * (hi - lo);
}

// energy.rs: CycleCoeffs::loss_with and b_loss_with, each motor's loss: its map read scaled,
// or its loss model; none at standstill.
fn loss_a(p: CycleParams, m: f32, w: f32) -> f32 {
    if (MAP != 0u) {
        return select(0.0, p.map_p_scale * map_at(m * p.map_m_scale, w * p.map_w_scale), w > 0.0);
    }
    return loss_w1(p.loss_cu, p.loss_fe, p.loss_ed, p.loss_0, p.loss_inv, m, w);
}

// energy.rs: interval_two_mapped's search — motor 0's share x of the wheel force u at n + 1
// points of [x0, x1] (torque per newton ga, gb): (the least power of both, its x).
fn split_search(p: CycleParams, x0: f32, x1: f32, n: u32, u: f32, ga: f32, gb: f32, w_a: f32, w_b: f32) -> vec2<f32> {
    let step = (x1 - x0) / f32(n);
    var best = 1e30;
    var at = x0;
    for (var j = 0u; j <= n; j = j + 1u) {
        let x = min(x0 + step * f32(j), x1);
        let pw = power_a(p, ga * x, w_a) + power_b(p, gb * (u - x), w_b);
        if (pw < best) {
            best = pw;
            at = x;
        }
    }
    return vec2(best, at);
}

// Each motor's electrical power at torque m and speed w: mechanical plus loss.
fn power_a(p: CycleParams, m: f32, w: f32) -> f32 {
    return m * w + loss_a(p, m, w);
}

fn power_b(p: CycleParams, m: f32, w: f32) -> f32 {
    return m * w + loss_b(p, m, w);
}

fn loss_b(p: CycleParams, m: f32, w: f32) -> f32 {
    if (MAP_B != 0u) {
        let l = map_at_in(cs.map_b_start, cs.n_map_b_speeds, cs.n_map_b_torques, MAP_B == 2u,
            m * p.b_map_m_scale, w * p.b_map_w_scale);
        return select(0.0, p.b_map_p_scale * l, w > 0.0);
    }
    return loss_w1(p.b_loss_cu, p.b_loss_fe, p.b_loss_ed, p.b_loss_0, p.b_loss_inv, m, w);
}

// The full-throttle envelope (a table is read at min(w, w_max)).
fn envelope(p: CycleParams, w: f32) -> f32 {
    if (CURVE == 0u) {
        return zone_torque1(p.max_torque_nm, p.power_w, p.power_w2, w);
    }
    return table_torque(cs.n_table, p.table_scale, p.max_speed_rad_s, w);
}

// Motor 1's envelope (two motors): its zones, or its table (after motor 0's in the binding)
// read at most at its last point.
fn envelope_b(p: CycleParams, w: f32) -> f32 {
    if (CURVE_B == 0u) {
        return zone_torque1(p.b_max_torque_nm, p.b_power_w, p.b_power_w2, w);
    }
    let base = cs.table_b_start;
    let n = cs.n_table_b;
    return table_torque_at(base, n, p.b_table_scale, table[base + n - 1u].x, w);
}

// energy.rs: demand_n, the wheel force the interval asks for.
fn demand(p: CycleParams, iv: vec4<f32>) -> f32 {
    let v = iv.y;
    let rel = v - p.wind_speed_m_s;
    var resist = p.resist0_n;
    if (cs.has_grade == 1u) {
        resist = p.rolling0_n + p.m2g_n * iv.w;
    }
    return p.mass_kg * iv.z + p.drag_kg_m * rel * abs(rel) + (resist + p.rolling1_n_s_m * v);
}

// One interval of energy.rs `interval`: (battery energy, battery power, motor torque,
// 1 if missed else 0).
fn interval(p: CycleParams, iv: vec4<f32>) -> vec4<f32> {
    let v = iv.y;
    let force = demand(p, iv);
    let w = p.speed_factor * v;
    let m_net = force * p.inv_speed_factor;
    var m_demand = m_net * p.drive_eff;
    if (m_net > 0.0) {
        m_demand = m_net * p.inv_drive_eff;
    }
    var env = envelope(p, w);
    if (BATTERY) {
        env = min(env, battery_torque1(p.battery_q0_w, p.loss_fe, p.loss_ed, p.loss_cu4, p.loss_inv, w));
    }
    let over_cap = v > p.v_cap_m_s;
    let missed = over_cap || m_demand > env;
    var m = min(max(m_demand, -env), env);
    if (over_cap) {
        m = 0.0;
    }
    var loss = loss_w1(p.loss_cu, p.loss_fe, p.loss_ed, p.loss_0, p.loss_inv, m, w);
    if (MAP != 0u) {
        // energy.rs: CycleCoeffs::loss_with — the map read scaled, none at standstill.
        loss = select(0.0, p.map_p_scale * map_at(m * p.map_m_scale, w * p.map_w_scale), w > 0.0);
    }
    let p_m = max(m * w + loss, -p.regen_max_w);
    let p_b = p_m + p.aux_power_w;
    var de = p_b * iv.x * p.sqrt_eta_b;
    if (p_b >= 0.0) {
        de = p_b * iv.x * p.inv_sqrt_eta_b;
    }
    return vec4(de, p_b, m, select(0.0, 1.0, missed));
}

// energy.rs: interval_two_with — the least-power split of the wheel force between two motors
// (both turning at the clamped optimum of the quadratic, motor 0 alone, motor 1 alone,
// both idle while coasting). Returns the interval as `interval` does, and the traction
// energy at the wheels in total and on the front axle.
struct TwoOut {
    o: vec4<f32>,
    traction: f32,
    front: f32,
    // Both motors' tractive force, M_0 k_0 + M_1 k_1 (the gear choice's when none follows).
    force: f32,
}

fn interval_two(p: CycleParams, iv: vec4<f32>) -> TwoOut {
    let v = iv.y;
    let force = demand(p, iv);
    let w_a = p.speed_factor * v;
    let w_b = p.b_speed_factor * v;
    let e_a = envelope(p, w_a);
    let e_b = envelope_b(p, w_b);
    let driving = force > 0.0;
    let sgn = select(-1.0, 1.0, driving);
    let inv_kb = 1.0 / p.b_speed_factor;
    let g_a = select(p.inv_speed_factor * p.drive_eff, p.inv_speed_factor * p.inv_drive_eff, driving);
    let g_b = select(inv_kb * p.b_drive_eff, inv_kb * p.b_inv_drive_eff, driving);
    let cap_a = e_a / g_a;
    let cap_b = e_b / g_b;
    let over_cap = v > p.v_cap_m_s;
    var missed = over_cap || (driving && abs(force) > cap_a + cap_b);
    var u = min(abs(force), cap_a + cap_b);
    if (over_cap) {
        u = 0.0;
    }
    let moving = v > 0.0;
    let spin_a = select(0.0, p.loss_fe * w_a + p.loss_ed * w_a * w_a + p.loss_0, moving);
    let spin_b = select(0.0, p.b_loss_fe * w_b + p.b_loss_ed * w_b * w_b + p.b_loss_0, moving);
    // No power and no loss at standstill (as loss_w).
    let on = select(0.0, 1.0, moving);
    let q_a = on * p.loss_cu * g_a * g_a;
    let q_b = on * p.b_loss_cu * g_b * g_b;
    let l_a = on * (sgn * g_a * w_a + p.loss_inv * g_a);
    let l_b = on * (sgn * g_b * w_b + p.b_loss_inv * g_b);
    let lo = max(0.0, u - cap_b);
    let hi = min(u, cap_a);
    var best: f32;
    var u_a: f32;
    var idle_a: f32;
    var idle_b: f32;
    var only_a: f32;
    var only_b: f32;
    if (MAP == 0u && MAP_B == 0u) {
        let star = (2.0 * q_b * u + l_b - l_a) / max(2.0 * (q_a + q_b), 1e-30);
        let u_both = min(max(star, lo), hi);
        let ub = u - u_both;
        best = q_a * u_both * u_both + l_a * u_both + q_b * ub * ub + l_b * ub + spin_a + spin_b;
        u_a = u_both;
        idle_a = p.a_idle_spin * spin_a;
        idle_b = p.b_idle_spin * spin_b;
        only_a = q_a * u * u + l_a * u + spin_a + idle_b;
        only_b = q_b * u * u + l_b * u + spin_b + idle_a;
    } else {
        // energy.rs: interval_two_mapped — the split grid (32 coarse cells, then 16 fine
        // points over the two cells around the best), and each motor alone.
        let coarse = split_search(p, lo, hi, 32u, u, sgn * g_a, sgn * g_b, w_a, w_b);
        let step = (hi - lo) / 32.0;
        let fine = split_search(p, max(lo, coarse.y - step), min(hi, coarse.y + step), 16u, u, sgn * g_a, sgn * g_b,
            w_a, w_b);
        best = fine.x;
        u_a = fine.y;
        idle_a = p.a_idle_spin * loss_a(p, 0.0, w_a);
        idle_b = p.b_idle_spin * loss_b(p, 0.0, w_b);
        only_a = power_a(p, sgn * g_a * u, w_a) + idle_b;
        only_b = power_b(p, sgn * g_b * u, w_b) + idle_a;
    }
    if (u <= cap_a && only_a < best) {
        best = only_a;
        u_a = u;
    }
    if (u <= cap_b && only_b < best) {
        best = only_b;
        u_a = 0.0;
    }
    if (u == 0.0 && idle_a + idle_b < best) {
        best = idle_a + idle_b;
        u_a = 0.0;
    }
    var p_m = max(best, -p.regen_max_w);
    if (BATTERY) {
        missed = missed || p_m > p.battery_q0_w + p.loss_0;
        p_m = min(p_m, p.battery_q0_w + p.loss_0);
    }
    let p_b = p_m + p.aux_power_w;
    var de = p_b * iv.x * p.sqrt_eta_b;
    if (p_b >= 0.0) {
        de = p_b * iv.x * p.inv_sqrt_eta_b;
    }
    let wheel_j = select(0.0, v * iv.x, driving);
    let u_front = select(u - u_a, u_a, p.a_front > 0.0);
    let m_a = sgn * g_a * u_a;
    let m_b = sgn * g_b * (u - u_a);
    let tractive = m_a * p.speed_factor + m_b * p.b_speed_factor;
    return TwoOut(vec4(de, p_b, m_a, select(0.0, 1.0, missed)), u * wheel_j, u_front * wheel_j, tractive);
}

// One interval of the configuration in cell i (its gear chosen where it has several):
// (battery energy, battery power, motor torque, 1 if missed else 0), the gear, and with two
// motors the traction energy in total and on the front axle.
struct Step {
    o: vec4<f32>,
    gear: u32,
    traction: f32,
    front: f32,
}

// energy.rs: sync_power_w and with_sync — a change of gear state at the interval's start
// speed v0 spins each rotor up (drawn through its drive) or down (recovered through it): the
// interval's battery power and energy `o` with it.
// `was` holds the rotor masses (motor 0's, motor 1's) of the state left.
fn with_sync(o: vec4<f32>, was: vec2<f32>, now: CycleParams, iv: vec4<f32>) -> vec4<f32> {
    let v0 = iv.y - 0.5 * iv.z * iv.x;
    let de_a = 0.5 * (now.rotor_mass_kg - was.x) * v0 * v0;
    let de_b = 0.5 * (now.b_rotor_mass_kg - was.y) * v0 * v0;
    let e_a = de_a * select(now.drive_eff, now.inv_drive_eff, de_a > 0.0);
    let e_b = de_b * select(now.b_drive_eff, now.b_inv_drive_eff, de_b > 0.0);
    var r = o;
    r.y = o.y + (e_a + e_b) / iv.x;
    r.x = r.y * iv.x * select(now.sqrt_eta_b, now.inv_sqrt_eta_b, r.y >= 0.0);
    return r;
}

// `Gears` (generated: array<CycleParams, model::MAX_GEARS>) holds one configuration's
// coefficients in each of its gears (gear pairs with two motors), read from the storage
// buffer once per segment: read in every interval, lane by lane, they cost lavapipe five
// times the kernel's arithmetic. Entries from N_GEARS on are unused.

// The rotor masses (motor 0's, motor 1's) in gear state g, by a select per gear (the loop's
// bound is a pipeline constant, so it unrolls and every index is constant: an indexed
// private array would be a per-lane gather).
fn rotors(gp: Gears, g: u32) -> vec2<f32> {
    var r = vec2(gp[0].rotor_mass_kg, gp[0].b_rotor_mass_kg);
    for (var k = 1u; k < N_GEARS; k = k + 1u) {
        r = select(r, vec2(gp[k].rotor_mass_kg, gp[k].b_rotor_mass_kg), g == k);
    }
    return r;
}

// A two-motor interval in gear pair g, coming from pair prev.
fn interval_two_from(gp: Gears, g: u32, prev: u32, iv: vec4<f32>) -> TwoOut {
    var t = interval_two(gp[g], iv);
    if (g != prev) {
        t.o = with_sync(t.o, rotors(gp, prev), gp[g], iv);
    }
    return t;
}

fn step(gp: Gears, iv: vec4<f32>, prev: u32) -> Step {
    let p0 = gp[0];
    if (TWO) {
        var t = interval_two_from(gp, 0u, prev, iv);
        var k = 0u;
        if (N_GEARS > 1u) {
            // sim/cycle.rs: choose_gears_two — the least battery power of the gear pairs that
            // follow the trace; if none does, the most tractive force. Ties: the first pair.
            var have_best = t.o.w == 0.0;
            var best = t;
            var strong = t;
            var kb = 0u;
            var ks = 0u;
            for (var g = 1u; g < N_GEARS; g = g + 1u) {
                let tg = interval_two_from(gp, g, prev, iv);
                if (tg.o.w == 0.0) {
                    if (!have_best || tg.o.y < best.o.y) {
                        best = tg;
                        kb = g;
                        have_best = true;
                    }
                } else if (strong.o.w == 0.0 || tg.force > strong.force) {
                    strong = tg;
                    ks = g;
                }
            }
            if (have_best) {
                t = best;
                k = kb;
            } else {
                t = strong;
                k = ks;
            }
        }
        return Step(t.o, k, t.traction, t.front);
    }
    var o = interval(p0, iv);
    if (N_GEARS > 1u && prev != 0u) {
        o = with_sync(o, rotors(gp, prev), p0, iv);
    }
    var k = 0u;
    if (N_GEARS > 1u) {
        // sim/cycle.rs: choose_gear — the least battery power of the gears that follow
        // the trace; if none does, the most tractive force. Ties: the lower gear.
        var best = 0u;
        var found = o.w == 0.0;
        var strongest = 0u;
        var f_best = o.z * p0.speed_factor;
        var so = o;
        var bo = o;
        for (var g = 1u; g < N_GEARS; g = g + 1u) {
            let pg = gp[g];
            var og = interval(pg, iv);
            if (g != prev) {
                og = with_sync(og, rotors(gp, prev), pg, iv);
            }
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
        k = strongest;
        o = so;
        if (found) {
            k = best;
            o = bo;
        }
    }
    return Step(o, k, 0.0, 0.0);
}

// One interval (trace entry iv, index j within the cycle) of a configuration with
// coefficients gp: its running sums st, advanced.
fn advance(st_in: CycleState, gp: Gears, iv: vec4<f32>, j: u32) -> CycleState {
    var st = st_in;
    let p0 = gp[0];
    let sp = step(gp, iv, st.prev_gear);
    st.prev_gear = sp.gear;
    var o = sp.o;
    if (N_GEARS > 1u && !RANGE && !TWO) {
        let d = iv.y * iv.x;
        st.gear_m = st.gear_m + select(vec4(0.0), vec4(d), vec4(sp.gear) == vec4(0u, 1u, 2u, 3u));
    }
    // The charge drawn so far (compensated), and this interval's.
    let drawn = st.charge_c - st.charge_comp;
    var dq = o.x;
    if (CIRCUIT != 0u) {
        let c = through_circuit(p0, o.y, iv.x, drawn);
        o.x = c.energy;
        dq = c.charge;
        if (c.over) {
            o.w = 1.0;
        }
        st.peak_current_a = max(st.peak_current_a, c.current);
        if (st.min_voltage_v == 0.0 || c.voltage < st.min_voltage_v) {
            st.min_voltage_v = c.voltage;
        }
    }
    let q = kahan1(st.charge_c, st.charge_comp, dq, cs.one);
    st.charge_c = q.sum;
    st.charge_comp = q.comp;
    if (RANGE) {
        // sim/cycle.rs: range_to_reserve.
        let dd = iv.y * iv.x;
        if (drawn + dq >= p0.range_charge_c) {
            st.range_m = (st.dist_m - st.dist_comp) + dd * (p0.range_charge_c - drawn) / dq;
            st.done = 1u;
        }
        let dist = kahan1(st.dist_m, st.dist_comp, dd, cs.one);
        st.dist_m = dist.sum;
        st.dist_comp = dist.comp;
        if (j + 1u == cs.n_intervals && st.done == 0u) {
            if (q.sum - q.comp <= st.charge_start_c) {
                st.done = 2u;
            }
            st.charge_start_c = q.sum - q.comp;
        }
        return st;
    }
    if (TWO) {
        st.traction_j = st.traction_j + sp.traction;
        st.front_traction_j = st.front_traction_j + sp.front;
    }
    let de = o.x;
    let e = kahan1(st.energy_j, st.energy_comp, de, cs.one);
    st.energy_j = e.sum;
    st.energy_comp = e.comp;
    if (de < 0.0) {
        let r = kahan1(st.regen_j, st.regen_comp, -de, cs.one);
        st.regen_j = r.sum;
        st.regen_comp = r.comp;
    }
    if (o.w != 0.0) {
        let ms = kahan1(st.missed_s, st.missed_comp, iv.x, cs.one);
        st.missed_s = ms.sum;
        st.missed_comp = ms.comp;
        st.missed = st.missed + 1u;
    }
    return st;
}

// The coefficients of the configuration in cell i, in each of its gears.
fn load_gears(i: u32) -> Gears {
    var gp: Gears;
    for (var g = 0u; g < N_GEARS; g = g + 1u) {
        gp[g] = params[i * N_GEARS + g];
    }
    return gp;
}

// Advance lane st (coefficients gp) by interval j unless its range run is over.
fn lane(st: CycleState, gp: Gears, iv: vec4<f32>, j: u32) -> CycleState {
    if (RANGE && st.done != 0u) {
        return st;
    }
    return advance(st, gp, iv, j);
}

// 1 if the lane's range run is still going.
fn running(st: CycleState) -> u32 {
    return select(0u, 1u, RANGE && st.done == 0u);
}

// LANES configurations per invocation (the host pads the cells to a multiple of it): their
// intervals side by side, independent chains in one invocation, as in the acceleration
// kernel's vec4 lanes (a software rasteriser such as lavapipe runs an invocation's loop as
// one SIMD chain). Every lane's state and coefficients stay in the invocation for the whole
// segment; the lanes are separate variables. Where an interval runs a search loop (a torque
// table, an efficiency map, the OCV table), the host asks for one lane: several copies of
// such a loop in one invocation gave wrong sums on lavapipe (src/sim/gpu/cycle_kernel.rs:
// `lanes`).
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i0 = gid.x * LANES;
    if (i0 >= cs.n_cells) {
        return;
    }
    var st0 = states[i0];
    var st1: CycleState;
    var st2: CycleState;
    var st3: CycleState;
    let gp0 = load_gears(i0);
    var gp1: Gears;
    var gp2: Gears;
    var gp3: Gears;
    if (LANES > 1u) {
        st1 = states[i0 + 1u];
        gp1 = load_gears(i0 + 1u);
    }
    if (LANES > 2u) {
        st2 = states[i0 + 2u];
        gp2 = load_gears(i0 + 2u);
    }
    if (LANES > 3u) {
        st3 = states[i0 + 3u];
        gp3 = load_gears(i0 + 3u);
    }
    let end = cs.interval_begin + cs.interval_count;
    for (var k = cs.interval_begin; k < end; k = k + 1u) {
        var j = k;
        if (RANGE) {
            var live = running(st0);
            if (LANES > 1u) { live += running(st1); }
            if (LANES > 2u) { live += running(st2); }
            if (LANES > 3u) { live += running(st3); }
            if (live == 0u) {
                break;
            }
            j = k % cs.n_intervals;
        }
        let iv = trace[j];
        st0 = lane(st0, gp0, iv, j);
        if (LANES > 1u) { st1 = lane(st1, gp1, iv, j); }
        if (LANES > 2u) { st2 = lane(st2, gp2, iv, j); }
        if (LANES > 3u) { st3 = lane(st3, gp3, iv, j); }
    }
    states[i0] = st0;
    var unfinished_here = running(st0);
    if (LANES > 1u) {
        states[i0 + 1u] = st1;
        unfinished_here += running(st1);
    }
    if (LANES > 2u) {
        states[i0 + 2u] = st2;
        unfinished_here += running(st2);
    }
    if (LANES > 3u) {
        states[i0 + 3u] = st3;
        unfinished_here += running(st3);
    }
    if (unfinished_here != 0u) {
        atomicAdd(&unfinished, unfinished_here);
    }
}
