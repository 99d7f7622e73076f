// Shared by scan.wgsl and cycle.wgsl (src/sim/gpu/shader.rs composes each kernel from the
// generated structs, this file and the kernel's own file). Mirrors src/model/curve.rs
// (zone_torque, battery_torque, TorqueTable::torque_nm) and src/model/energy.rs (CycleCoeffs::loss_w).

// A table curve's points (w [rad/s], torque [Nm]), shared by every configuration.
@group(0) @binding(3) var<storage, read> table: array<vec2<f32>>;

// curve.rs: TorqueTable::torque_nm at min(w, w_max), times `scale`; `n` points in `table`.
fn table_torque(n: u32, scale: f32, w_max: f32, w_in: f32) -> f32 {
    return table_torque_at(0u, n, scale, w_max, w_in);
}

// table_torque of the table of `n` points at `base` in `table` (two motors: motor 1's table
// follows motor 0's).
fn table_torque_at(base: u32, n: u32, scale: f32, w_max: f32, w_in: f32) -> f32 {
    let w = min(w_in, w_max);
    if (w <= table[base].x) {
        return scale * table[base].y;
    }
    if (w > table[base + n - 1u].x) {
        return 0.0;
    }
    // Binary search for the first point at or above w (as curve.rs does): lo ends in
    // [1, n - 1]; at most 32 halvings of a u32 range, so the loop is bounded.
    var lo = 1u;
    var hi = n - 1u;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (table[base + mid].x < w) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    let a = table[base + lo - 1u];
    let b = table[base + lo];
    let f = (w - a.x) / (b.x - a.x);
    return scale * (a.y + f * (b.y - a.y));
}

// Everything below is instantiated twice: $T = f32 with suffix 1, $T = vec4<f32> with
// suffix 4 (zone_torque1 / zone_torque4, ...).
// @widths

// curve.rs: zone_torque (below w_max; the caller applies the cap).
fn zone_torque$S(m_max: $T, p: $T, p2: $T, w: $T) -> $T {
    let inv_w = 1.0 / max(w, $T(1e-6));
    return min(min(m_max, p * inv_w), p2 * inv_w * inv_w);
}

// energy.rs: CycleCoeffs::loss_w, the motor + inverter loss [W] at torque m and speed w
// (none at standstill).
fn loss_w$S(cu: $T, fe: $T, ed: $T, c0: $T, inv: $T, m: $T, w: $T) -> $T {
    return select($T(0.0), cu * m * m + fe * w + ed * w * w + c0 + inv * abs(m), w > $T(0.0));
}

// curve.rs: battery_torque, the torque the battery's discharge limit allows at motor speed w
// (unlimited at standstill).
fn battery_torque$S(q0: $T, fe: $T, ed: $T, cu4: $T, inv: $T, w: $T) -> $T {
    let q = max(q0 - (fe * w + ed * w * w), $T(0.0));
    let b = w + inv;
    let m = 2.0 * q / (b + sqrt(b * b + cu4 * q));
    return select($T(1e30), m, w > $T(0.0));
}

// A compensated (Kahan) sum and its compensation.
struct Kahan$S {
    sum: $T,
    comp: $T,
}

// sum + x, compensated: in f32 a rounding bias of half an ulp per step adds up over
// thousands of steps; the compensation keeps the sum within an ulp or so of the f64 sum.
// `one` is 1.0, opaque to the compiler, so that (t - sum) - y is not simplified to 0.
fn kahan$S(sum: $T, comp: $T, x: $T, one: f32) -> Kahan$S {
    let y = x - comp;
    let t = sum + y;
    return Kahan$S(t, (t * one - sum) - y);
}
