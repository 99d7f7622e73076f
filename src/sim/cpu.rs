//! CPU fallback: configurations integrated in lockstep, in blocks of [`LANES`] held as
//! structure-of-arrays, blocks spread over cores with rayon.
//!
//! Two kernels, both the reference scheme in the same f64 operations and order, so both
//! reproduce the reference bit for bit (tests/cpu_lockstep.rs, at every SIMD level):
//! - [`block_vec`], written with the explicit vectors of [`super::vector`] (8, 4 or 2 lanes
//!   at AVX-512, AVX2, SSE2), for the common case: Euler, one motor, one speed, no wind, no
//!   limits, no launch ramp. Sub-blocks of [`NV`] vectors keep their state in registers.
//! - [`block`], whose per-lane body is [`step_with`] over [`accel_zones`] and
//!   [`clamp_speed`], all `#[inline(always)]`, written branch-free so that LLVM vectorises
//!   the lane loop: every other case (RK4, gearboxes, two motors, wind, limits).
//!
//! Each is compiled for AVX-512, AVX2 or baseline x86-64 and picked at run time. Events are
//! recorded as crossings ([`RawRun`]) and finished in f64 like every other simulator's.
//! Table curves, whose interpolation search does not vectorise, run the scalar reference
//! per configuration (still parallel).

use super::soa::define_soa;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicU8, AtomicUsize, Ordering};

use rayon::prelude::*;

use super::events::{EVENT_SLOTS, NOT_REACHED, RawRun, cross};
use super::gearbox::{GearState, Gearbox};
use super::reference::{clamp_speed, step_with};
use super::simd::{Isa, Kernel, dispatch};
use super::vector::{Elem, Simd, Vf32, Vf64, unroll};
use super::{Integrator, MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, Outcome, SimSettings, StopRule, simulate};
use crate::model::dynamics::{accel_two_with, accel_zones_with, all_simple, for_each_coeff};
use crate::model::{Coeffs, Config, fmax};

/// Configurations per block: eight AVX-512 vectors of f64, enough independent chains to hide
/// the latency of the one division per step (measured: 32 lanes 1.1e9, 64 lanes 1.3e9,
/// 128 lanes 1.2e9 config-steps/s on the 2-core reference machine).
pub const LANES: usize = 64;
/// How often (in steps) a block checks whether all its lanes reached every event.
const EXIT_CHECK_STEPS: u32 = 16;
/// Blocks per rayon task.
const BLOCKS_PER_TASK: usize = 8;

for_each_coeff!(define_soa, Soa, Coeffs);
// The coefficients the lean kernel [`block_vec`] reads.
define_soa!(LeanSoa, Coeffs, LANES, subset; speed_factor, v_cap_m_s, max_torque_nm, power_w, power_w2, resist0_n,
    resist1_n_s_m, drag_kg_m, friction_force_n, inv_mass_1_kg);
/// The coefficients the lean kernels read (the f32 kernel checks only these fit f32).
pub const LEAN_COEFFS: &[&str] = LeanSoa::<f64>::FIELDS;

/// A lane's acceleration: the lean body where `SIMPLE`, the two-motor one where `TWO`. A
/// function, forced inline, rather than a closure: a closure holding the two-motor body was
/// not inlined (one call per lane and step, the loop left scalar).
#[inline(always)]
fn lane_accel<const SIMPLE: bool, const TWO: bool>(c: &Coeffs, x: f64, ramp: f64) -> f64 {
    match (TWO, SIMPLE) {
        (true, true) => accel_two_with::<false, false>(c, x, 1.0),
        (true, false) => accel_two_with::<true, true>(c, x, ramp),
        (false, true) => accel_zones_with::<false, false>(c, x, 1.0),
        (false, false) => accel_zones_with::<true, true>(c, x, ramp),
    }
}

/// A lane's [`lane_accel`] for [`step_with`], its `at` forced inline.
struct Lane<'a, const SIMPLE: bool, const TWO: bool> {
    c: &'a Coeffs,
    ramp: f64,
}

impl<const SIMPLE: bool, const TWO: bool> super::reference::AccelFn for Lane<'_, SIMPLE, TWO> {
    #[inline(always)]
    fn at(&self, v: f64) -> f64 {
        lane_accel::<SIMPLE, TWO>(self.c, v, self.ramp)
    }
}

/// Block-independent settings.
#[derive(Clone, Copy)]
struct BlockSettings {
    dt: f64,
    n_steps: u32,
    stop_early: bool,
    speed: [f64; MAX_SPEED_TARGETS],
    dist: [f64; MAX_DISTANCE_TARGETS],
}

/// Integrate one block of LANES configurations (analytic curves). `NS`/`ND`: number of
/// speed/distance targets, as constants so the event loops unroll. `GEARS`: the lanes have
/// multi-speed gearboxes (`gb`, one per lane); each lane then takes its coefficients from
/// its gear state, with the reference's shift rule before every step.
#[inline(always)]
fn block<const RK4: bool, const NS: usize, const ND: usize, const SIMPLE: bool, const GEARS: bool, const TWO: bool>(
    c: &Soa,
    gb: &[Gearbox],
    b: &BlockSettings,
) -> [RawRun; LANES] {
    const NOT: f64 = NOT_REACHED;
    let mut v = [0.0f64; LANES];
    let mut s = [0.0f64; LANES];
    let mut peak = [0.0f64; LANES];
    let mut ek = [[NOT; LANES]; EVENT_SLOTS];
    let mut ex0 = [[0.0f64; LANES]; EVENT_SLOTS];
    let mut ex1 = [[0.0f64; LANES]; EVENT_SLOTS];
    let mut dv0 = [[0.0f64; LANES]; MAX_DISTANCE_TARGETS];
    let mut dv1 = [[0.0f64; LANES]; MAX_DISTANCE_TARGETS];
    let mut gs = [GearState::default(); LANES];
    let mut shift_v = [NOT; LANES];
    let integ = if RK4 { Integrator::Rk4 } else { Integrator::Euler };
    let dt = b.dt;
    let mut steps = b.n_steps;
    let acc = |c: &Coeffs, x: f64, ramp: f64| lane_accel::<SIMPLE, TWO>(c, x, ramp);
    for k in 0..b.n_steps {
        let kf = k as f64;
        let t_mid = (kf + 0.5) * dt;
        for l in 0..LANES {
            let (v0, s0) = (v[l], s[l]);
            // The launch ramp's factor (the same in every gear); 1 in the lean body.
            let ramp = if SIMPLE { 1.0 } else { c.lane(l).launch_factor(t_mid) };
            let (cl, shifting) = if GEARS {
                let g = &gb[l.min(gb.len() - 1)];
                if gs[l].before_step(g, v0, |c, x| acc(c, x, ramp)) && shift_v[l] == NOT {
                    shift_v[l] = v0;
                }
                let (c, sh) = gs[l].coeffs(g);
                gs[l].after_step();
                (*c, sh)
            } else {
                (c.lane(l), false)
            };
            let (vn, sn) = if GEARS && shifting {
                step_with(|x| cl.coast_accel(x), integ, dt, v0, s0)
            } else {
                step_with(Lane::<SIMPLE, TWO> { c: &cl, ramp }, integ, dt, v0, s0)
            };
            let vn = clamp_speed(vn, cl.v_cap_m_s);
            for j in 0..NS {
                cross((&mut ek[j][l], &mut ex0[j][l], &mut ex1[j][l]), kf, v0, vn, b.speed[j]);
            }
            for j in 0..ND {
                let e = MAX_SPEED_TARGETS + j;
                let hit = cross((&mut ek[e][l], &mut ex0[e][l], &mut ex1[e][l]), kf, s0, sn, b.dist[j]);
                dv0[j][l] = if hit { v0 } else { dv0[j][l] };
                dv1[j][l] = if hit { vn } else { dv1[j][l] };
            }
            v[l] = vn;
            s[l] = sn;
            peak[l] = fmax(peak[l], vn);
        }
        if b.stop_early && k % EXIT_CHECK_STEPS == EXIT_CHECK_STEPS - 1 {
            let mut done = true;
            for j in (0..NS).chain(MAX_SPEED_TARGETS..MAX_SPEED_TARGETS + ND) {
                done &= ek[j].iter().all(|&x| x != NOT);
            }
            // With gearboxes, the first upshift is an event too.
            if GEARS {
                done &= shift_v.iter().all(|&x| x != NOT);
            }
            if done {
                steps = k + 1;
                break;
            }
        }
    }
    let events = Events { ek: &ek, ex0: &ex0, ex1: &ex1, dv0: &dv0, dv1: &dv1 };
    std::array::from_fn(|l| {
        let mut r = events.run(l, v[l], s[l], peak[l], steps);
        if GEARS && shift_v[l] != NOT {
            r.shift_v = Some(shift_v[l]);
        }
        r
    })
}

/// A block's event records, lane-major arrays as the kernels keep them, in the kernel's
/// element `E` (f64, or f32 for the f32 kernel).
struct Events<'a, E> {
    ek: &'a [[E; LANES]; EVENT_SLOTS],
    ex0: &'a [[E; LANES]; EVENT_SLOTS],
    ex1: &'a [[E; LANES]; EVENT_SLOTS],
    dv0: &'a [[E; LANES]; MAX_DISTANCE_TARGETS],
    dv1: &'a [[E; LANES]; MAX_DISTANCE_TARGETS],
}

impl<E: Elem> Events<'_, E> {
    /// Lane `l`'s crossing record, with its end state.
    #[inline(always)]
    fn run(&self, l: usize, v: E, s: E, peak: E, steps: u32) -> RawRun {
        let mut r = RawRun::empty(v.into(), s.into(), peak.into(), steps);
        for e in 0..EVENT_SLOTS {
            let k: f64 = self.ek[e][l].into();
            if k != NOT_REACHED {
                r.ev_k[e] = k as u32;
                r.ev_x0[e] = self.ex0[e][l].into();
                r.ev_x1[e] = self.ex1[e][l].into();
            }
        }
        for j in 0..MAX_DISTANCE_TARGETS {
            r.dv0[j] = self.dv0[j][l].into();
            r.dv1[j] = self.dv1[j][l].into();
        }
        r
    }
}

/// Vectors per sub-block of the explicit kernel [`block_vec`]: enough independent chains to
/// hide the division's latency, few enough that the state stays in registers (measured on the
/// machine of BENCHMARKS.md, as the C anchor `bench-anchors/hand.c`: 4 at every level).
const NV: usize = 4;

/// The lean Euler block (one motor, one speed, no wind, no limits, no launch ramp) with
/// explicit vectors `V`: the block's [`LANES`] in sub-blocks of [`NV`] vectors, each
/// sub-block's speed, distance, peak and event steps held in registers for all its steps.
/// An event's values either side are written only in a step where some lane of the vector
/// crosses. Stopping early, the whole block stops at the step [`block`] stops at.
///
/// In f64 (`KAHAN = false`): the same operations in the same order as [`block`] with
/// `SIMPLE` (the reference's [`accel_zones_with`], Euler, [`clamp_speed`], [`cross`]), so bit
/// for bit its result. In f32 (`KAHAN = true`, the `cpu-f32` backend): the GPU kernel's
/// `advance` (`shaders/scan.wgsl`) with its compensated (Kahan) sums of speed and distance.
#[inline(always)]
fn block_vec<V: Simd, const NS: usize, const ND: usize, const KAHAN: bool>(
    c: &LeanSoa<V::E>,
    b: &BlockSettings,
    out: &mut [MaybeUninit<Outcome>],
    s: &SimSettings,
) {
    let f = V::E::of_f64;
    let not = f(NOT_REACHED);
    let z = f(0.0);
    let mut v_out = [z; LANES];
    let mut s_out = [z; LANES];
    let mut vc_out = [z; LANES];
    let mut sc_out = [z; LANES];
    let mut peak_out = [z; LANES];
    let mut ek_out = [[not; LANES]; EVENT_SLOTS];
    let mut ex0 = [[z; LANES]; EVENT_SLOTS];
    let mut ex1 = [[z; LANES]; EVENT_SLOTS];
    let mut dv0 = [[z; LANES]; MAX_DISTANCE_TARGETS];
    let mut dv1 = [[z; LANES]; MAX_DISTANCE_TARGETS];
    let (zero, eps, one) = (V::splat_f64(0.0), V::splat_f64(1e-6), V::splat_f64(1.0));
    let dt = V::splat_f64(b.dt);
    let speed: [V; NS] = std::array::from_fn(|j| V::splat_f64(b.speed[j]));
    let dist: [V; ND] = std::array::from_fn(|j| V::splat_f64(b.dist[j]));
    let sub = NV * V::W;
    // Stopping early, the block stops as a whole, as [`block`] does: at the first check step
    // where all its lanes are done, so that a lane's end state does not depend on which
    // lanes share its sub-block. Each sub-block first runs until it is done (pass 0); those
    // done before the last then run on to the block's step (pass 1, no event left).
    let mut reached = [0u32; LANES];
    let mut block_steps = b.n_steps;
    for pass in 0..2 {
        if pass == 1 {
            if !b.stop_early {
                break;
            }
            block_steps = reached[..LANES / sub].iter().copied().max().unwrap_or(0);
        }
        for (i, o) in (0..LANES).step_by(sub).enumerate() {
            let (k0, k1) = if pass == 0 { (0, b.n_steps) } else { (reached[i], block_steps) };
            if k0 >= k1 {
                continue;
            }
            let check = pass == 0 && b.stop_early;
            let at = |j: usize| o + j * V::W;
            let mut v: [V; NV] = std::array::from_fn(|j| V::load(&v_out[at(j)..]));
            let mut s: [V; NV] = std::array::from_fn(|j| V::load(&s_out[at(j)..]));
            let mut vc: [V; NV] = std::array::from_fn(|j| V::load(&vc_out[at(j)..]));
            let mut sc: [V; NV] = std::array::from_fn(|j| V::load(&sc_out[at(j)..]));
            let mut peak: [V; NV] = std::array::from_fn(|j| V::load(&peak_out[at(j)..]));
            // Lanes that have not reached each speed and distance event (none left in pass 1).
            let pending = if pass == 0 { zero.eq(zero) } else { zero.lt(zero) };
            let mut pend = [[pending; NV]; NS];
            let mut pend_d = [[pending; NV]; ND];
            let mut steps = k1;
            for k in k0..k1 {
                let kf = V::splat_f64(k as f64);
                // Unrolled, so that each vector's state is its own registers.
                // Stage by stage over the sub-block's vectors, so that the independent
                // chains sit side by side in the instruction stream.
                macro_rules! each {
                    ($j:ident => $e:expr) => {{
                        const _: () = assert!(NV == 4);
                        [{ let $j = 0usize; $e }, { let $j = 1usize; $e }, { let $j = 2usize; $e }, { let $j = 3usize; $e }]
                    }};
                }
                let ld = |f: &[V::E; LANES], j: usize| V::load(&f[at(j)..]);
                // accel_zones_with::<false, false>: zone_torque, the speed cap, resistance,
                // friction.
                let sf = each!(j => ld(&c.speed_factor, j));
                let v_cap = each!(j => ld(&c.v_cap_m_s, j));
                let (v0, s0) = (v, s);
                let w = each!(j => sf[j].mul(v0[j]));
                let inv_w = each!(j => one.div(w[j].max(eps)));
                let m1 = each!(j => ld(&c.max_torque_nm, j).min(ld(&c.power_w, j).mul(inv_w[j])));
                let m2 = each!(j => ld(&c.power_w2, j).mul(inv_w[j]).mul(inv_w[j]));
                let m_e = each!(j => V::select(v0[j].le(v_cap[j]), m1[j].min(m2[j]), zero));
                let res = each!(j => ld(&c.resist0_n, j)
                    .add(ld(&c.resist1_n_s_m, j).mul(v0[j]))
                    .add(ld(&c.drag_kg_m, j).mul(v0[j]).mul(v0[j].abs())));
                let fric = each!(j => V::select(v0[j].gt(zero), ld(&c.friction_force_n, j), zero));
                let ft = each!(j => m_e[j].mul(sf[j]).sub(fric[j]));
                let a = each!(j => ft[j].sub(res[j]).mul(ld(&c.inv_mass_1_kg, j)));
                let dv = each!(j => dt.mul(a[j]));
                let ds = each!(j => dt.mul(v0[j]));
                let (vn, sn) = if KAHAN {
                    // sum + x compensated, as the kernel's `kahan`: y = x - c, t = sum + y,
                    // c' = (t - sum) - y.
                    let yv = each!(j => dv[j].sub(vc[j]));
                    let ys = each!(j => ds[j].sub(sc[j]));
                    let tv = each!(j => v0[j].add(yv[j]));
                    let ts = each!(j => s0[j].add(ys[j]));
                    vc = each!(j => tv[j].sub(v0[j]).sub(yv[j]));
                    sc = each!(j => ts[j].sub(s0[j]).sub(ys[j]));
                    (tv, ts)
                } else {
                    (each!(j => v0[j].add(dv[j])), each!(j => s0[j].add(ds[j])))
                };
                let vn = each!(j => vn[j].min(v_cap[j]).max(zero));
                unroll!(j < NV => {
                    let l = at(j);
                    let (v0, s0, vn, sn) = (v0[j], s0[j], vn[j], sn[j]);
                    // The lanes crossing an event in this step; one branch per vector, rarely
                    // taken, writes what they record.
                    let hs: [V::M; NS] = std::array::from_fn(|e| V::and(pend[e][j], vn.ge(speed[e])));
                    let hd: [V::M; ND] = std::array::from_fn(|e| V::and(pend_d[e][j], sn.ge(dist[e])));
                    let any = hs.iter().chain(hd.iter()).fold(hs[0], |a, &h| V::or(a, h));
                    if V::any(any) {
                        for e in 0..NS {
                            let h = hs[e];
                            pend[e][j] = V::and_not(pend[e][j], h);
                            V::select(h, kf, V::load(&ek_out[e][l..])).store(&mut ek_out[e][l..]);
                            V::select(h, v0, V::load(&ex0[e][l..])).store(&mut ex0[e][l..]);
                            V::select(h, vn, V::load(&ex1[e][l..])).store(&mut ex1[e][l..]);
                        }
                        for e in 0..ND {
                            let (h, slot) = (hd[e], MAX_SPEED_TARGETS + e);
                            pend_d[e][j] = V::and_not(pend_d[e][j], h);
                            V::select(h, kf, V::load(&ek_out[slot][l..])).store(&mut ek_out[slot][l..]);
                            V::select(h, s0, V::load(&ex0[slot][l..])).store(&mut ex0[slot][l..]);
                            V::select(h, sn, V::load(&ex1[slot][l..])).store(&mut ex1[slot][l..]);
                            V::select(h, v0, V::load(&dv0[e][l..])).store(&mut dv0[e][l..]);
                            V::select(h, vn, V::load(&dv1[e][l..])).store(&mut dv1[e][l..]);
                        }
                    }
                    v[j] = vn;
                    s[j] = sn;
                    peak[j] = peak[j].max(vn);
                });
                if check && k % EXIT_CHECK_STEPS == EXIT_CHECK_STEPS - 1 {
                    let mut done = true;
                    for p in pend.iter().chain(pend_d.iter()) {
                        for &m in p {
                            done &= !V::any(m);
                        }
                    }
                    if done {
                        steps = k + 1;
                        break;
                    }
                }
            }
            for j in 0..NV {
                let l = at(j);
                v[j].store(&mut v_out[l..]);
                s[j].store(&mut s_out[l..]);
                peak[j].store(&mut peak_out[l..]);
                if KAHAN {
                    vc[j].store(&mut vc_out[l..]);
                    sc[j].store(&mut sc_out[l..]);
                }
            }
            reached[i] = steps;
        }
    }
    // Each lane finished straight into its slot (no block-sized record array to copy).
    let events = Events { ek: &ek_out, ex0: &ex0, ex1: &ex1, dv0: &dv0, dv1: &dv1 };
    for (l, o) in out.iter_mut().enumerate() {
        o.write(events.run(l, v_out[l], s_out[l], peak_out[l], block_steps).finish(s));
    }
}

/// Integrate a run of blocks with a chosen monomorphisation. `gb`: the gearboxes of
/// multi-speed configurations (one per configuration), or empty.
#[inline(always)]
fn blocks_generic<V: Vf64>(
    coeffs: &[Coeffs],
    gb: &[Gearbox],
    b: &BlockSettings,
    rk4: bool,
    ns: usize,
    nd: usize,
    out: &mut Output<'_>,
) {
    macro_rules! go {
        ($rk:literal, $ns:literal, $nd:literal) => {{
            let s = out.s;
            for (j, chunk) in coeffs.chunks(LANES).enumerate() {
                // (The full copy only for the kernels that read it.)
                let soa = || Soa::new(chunk);
                // No wind and no tyre limit in any lane (any gear): the leaner, bit-identical body.
                let r = if !gb.is_empty() {
                    let g = &gb[j * LANES..(j * LANES + chunk.len())];
                    if g.iter().all(|g| all_simple(&g.gear[..g.n])) {
                        block::<$rk, $ns, $nd, true, true, false>(&soa(), g, b)
                    } else {
                        block::<$rk, $ns, $nd, false, true, false>(&soa(), g, b)
                    }
                } else if chunk[0].two_motors() {
                    // Two motors (a scan's configurations all have one or all two).
                    if all_simple(chunk) {
                        block::<$rk, $ns, $nd, true, false, true>(&soa(), &[], b)
                    } else {
                        block::<$rk, $ns, $nd, false, false, true>(&soa(), &[], b)
                    }
                } else if all_simple(chunk) {
                    if $rk {
                        block::<$rk, $ns, $nd, true, false, false>(&soa(), &[], b)
                    } else {
                        block_vec::<V, $ns, $nd, false>(&LeanSoa::new(chunk), b, out.slots(j, chunk.len()), s);
                        continue;
                    }
                } else {
                    block::<$rk, $ns, $nd, false, false, false>(&soa(), &[], b)
                };
                out.put(j, &r[..chunk.len()]);
            }
        }};
    }
    if rk4 { with_targets!(go(true) ns, nd) } else { with_targets!(go(false) ns, nd) }
}

/// `$go!($($pre,)* NS, ND)` with the run's numbers of speed and distance targets as
/// constants, so that the kernels' event loops unroll.
macro_rules! with_targets {
    ($go:ident ($($pre:tt),*) $ns:expr, $nd:expr) => {
        match ($ns, $nd) {
            (1, 1) => $go!($($pre,)* 1, 1),
            (2, 1) => $go!($($pre,)* 2, 1),
            (3, 1) => $go!($($pre,)* 3, 1),
            (4, 1) => $go!($($pre,)* 4, 1),
            (5, 1) => $go!($($pre,)* 5, 1),
            (6, 1) => $go!($($pre,)* 6, 1),
            (1, 2) => $go!($($pre,)* 1, 2),
            (2, 2) => $go!($($pre,)* 2, 2),
            (3, 2) => $go!($($pre,)* 3, 2),
            (4, 2) => $go!($($pre,)* 4, 2),
            (5, 2) => $go!($($pre,)* 5, 2),
            _ => $go!($($pre,)* 6, 2),
        }
    };
}
use with_targets;

/// The lean blocks in f32 with explicit vectors `V` ([`block_vec`] with its compensated
/// sums): the `cpu-f32` backend. Each block is checked as it is copied: lean (no wind,
/// limits or launch ramp), and every coefficient the kernel reads within f32's range; the
/// first block that is not stops every task ([`Output::refuse`]).
#[inline(always)]
fn blocks_f32<V: Vf32>(coeffs: &[Coeffs], b: &BlockSettings, ns: usize, nd: usize, out: &mut Output<'_>) {
    macro_rules! go {
        ($ns:literal, $nd:literal) => {{
            let s = out.s;
            for (j, chunk) in coeffs.chunks(LANES).enumerate() {
                if out.refused.load(Ordering::Relaxed) != F32_RAN {
                    return;
                }
                if !all_simple(chunk) {
                    return out.refuse(F32_NOT_LEAN);
                }
                let (soa, fits) = LeanSoa::<f32>::new_f32(chunk);
                if !fits {
                    return out.refuse(F32_UNFIT);
                }
                block_vec::<V, $ns, $nd, true>(&soa, b, out.slots(j, chunk.len()), s);
            }
        }};
    }
    with_targets!(go() ns, nd)
}

/// [`Output::refused`]: every block ran.
const F32_RAN: u8 = 0;
/// [`Output::refused`]: a block had a coefficient f32 cannot hold.
const F32_UNFIT: u8 = 1;
/// [`Output::refused`]: a block was not lean (wind, limits or a launch ramp).
const F32_NOT_LEAN: u8 = 2;

/// Where a task's blocks write their outcomes: block `j`'s lanes finished (event times in
/// f64) straight into its slots, each slot written once (the result is not filled first).
struct Output<'a> {
    out: &'a mut [MaybeUninit<Outcome>],
    s: &'a SimSettings,
    /// [`F32_RAN`], or why an f32 kernel stopped ([`F32_UNFIT`], [`F32_NOT_LEAN`]): then
    /// every task stops at its next block, and the result is not used.
    refused: &'a AtomicU8,
}

impl Output<'_> {
    /// Block `j`'s first `n` slots.
    #[inline(always)]
    fn slots(&mut self, j: usize, n: usize) -> &mut [MaybeUninit<Outcome>] {
        &mut self.out[j * LANES..j * LANES + n]
    }

    #[inline(always)]
    fn put(&mut self, j: usize, r: &[RawRun]) {
        let s = self.s;
        for (o, r) in self.slots(j, r.len()).iter_mut().zip(r) {
            o.write(r.finish(s));
        }
    }

    /// Stop the f32 run, for `why`.
    #[cold]
    fn refuse(&self, why: u8) {
        self.refused.store(why, Ordering::Relaxed);
    }
}

/// One rayon task's blocks, as a [`Kernel`] for the one SIMD dispatch.
struct Blocks<'a> {
    coeffs: &'a [Coeffs],
    gb: &'a [Gearbox],
    b: &'a BlockSettings,
    rk4: bool,
    ns: usize,
    nd: usize,
    /// The f32 lean kernel (lean Euler runs only).
    f32: bool,
    out: Output<'a>,
}

impl Kernel for Blocks<'_> {
    type Out = ();
    #[inline(always)]
    fn run<S: Isa>(mut self) {
        if self.f32 {
            blocks_f32::<S::F32>(self.coeffs, self.b, self.ns, self.nd, &mut self.out);
        } else {
            blocks_generic::<S::F64>(self.coeffs, self.gb, self.b, self.rk4, self.ns, self.nd, &mut self.out);
        }
    }
}

/// Lanes of one vector of the lean kernels at the level they run with, `[f64, f32]`: the
/// dispatched level's own vector types say (8 and 16 at AVX-512, 4 and 8 at AVX2, 2 and 4
/// at SSE2, 1 and 1 elsewhere).
pub fn vector_lanes() -> [usize; 2] {
    struct Lanes;
    impl Kernel for Lanes {
        type Out = [usize; 2];
        #[inline(always)]
        fn run<S: Isa>(self) -> [usize; 2] {
            [<S::F64 as Simd>::W, <S::F32 as Simd>::W]
        }
    }
    dispatch(Lanes)
}

/// The instruction set the lockstep kernels run with ([`super::simd::level`]).
pub fn simd_level() -> &'static str {
    super::simd::level().name()
}

/// Integrate analytic-curve configurations in lockstep; `progress` is told the number of
/// configurations done after each task.
pub fn run_lockstep(
    coeffs: &[Coeffs],
    s: &SimSettings,
    stop: StopRule,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<Outcome> {
    run_lockstep_with(coeffs, &[], s, stop, progress, false).expect("the f64 kernels run every block")
}

/// What [`run_lockstep_f32`] did.
#[derive(Debug)]
pub enum F32Run {
    /// Every configuration, integrated in f32.
    Ran(Vec<Outcome>),
    /// Some configuration is not lean (wind, limits or a launch ramp): the f64 lockstep
    /// runs such a batch.
    NotLean,
    /// Every configuration is lean, but a coefficient the kernel reads does not fit f32
    /// (the caller names it).
    Unfit,
}

/// [`run_lockstep`] in f32 with compensated sums (the `cpu-f32` backend), where
/// [`lean_f32_settings`] holds. Whether each configuration is lean (no wind, limits or
/// launch ramp) and fits f32 is checked block by block as the kernel copies it, not in a
/// pass of its own; the first block that fails stops the run.
pub fn run_lockstep_f32(coeffs: &[Coeffs], s: &SimSettings, stop: StopRule, progress: &(dyn Fn(u64) + Sync)) -> F32Run {
    debug_assert!(lean_f32_settings(coeffs, s));
    match run_lockstep_with(coeffs, &[], s, stop, progress, true) {
        Ok(out) => F32Run::Ran(out),
        Err(F32_NOT_LEAN) => F32Run::NotLean,
        // A block that does not fit may stop the run before a block that is not lean is
        // reached; not lean wins (the f64 lockstep runs any coefficient).
        Err(_) if !coeffs.par_iter().all(Coeffs::is_simple) => F32Run::NotLean,
        Err(_) => F32Run::Unfit,
    }
}

/// Whether the settings and kind of drive let the f32 kernel run a batch: Euler, one motor,
/// and a step count the f32 step index holds exactly (2^24). Each configuration must also be
/// lean (checked as it runs, [`run_lockstep_f32`]).
pub fn lean_f32_settings(coeffs: &[Coeffs], s: &SimSettings) -> bool {
    s.integrator == Integrator::Euler && s.n_steps() <= 1 << 24 && !coeffs.first().is_some_and(Coeffs::two_motors)
}

/// [`run_lockstep`] for multi-speed configurations: one [`Gearbox`] per configuration.
pub fn run_lockstep_gears(
    gearboxes: &[Gearbox],
    s: &SimSettings,
    stop: StopRule,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<Outcome> {
    let coeffs: Vec<Coeffs> = gearboxes.iter().map(|g| g.gear[0]).collect();
    run_lockstep_with(&coeffs, gearboxes, s, stop, progress, false).expect("the f64 kernels run every block")
}

fn run_lockstep_with(
    coeffs: &[Coeffs],
    gearboxes: &[Gearbox],
    s: &SimSettings,
    stop: StopRule,
    progress: &(dyn Fn(u64) + Sync),
    f32: bool,
) -> Result<Vec<Outcome>, u8> {
    let mut speed = [f64::INFINITY; MAX_SPEED_TARGETS];
    let mut dist = [f64::INFINITY; MAX_DISTANCE_TARGETS];
    let ns = s.speed_targets_m_s.len().clamp(1, MAX_SPEED_TARGETS);
    let nd = s.distance_targets_m.len().clamp(1, MAX_DISTANCE_TARGETS);
    speed[..s.speed_targets_m_s.len().min(ns)]
        .copy_from_slice(&s.speed_targets_m_s[..s.speed_targets_m_s.len().min(ns)]);
    dist[..s.distance_targets_m.len().min(nd)]
        .copy_from_slice(&s.distance_targets_m[..s.distance_targets_m.len().min(nd)]);
    let b = BlockSettings { dt: s.dt_s, n_steps: s.n_steps(), stop_early: stop == StopRule::AllEvents, speed, dist };
    let rk4 = s.integrator == Integrator::Rk4;
    // Each task finishes its own crossing records (event times in f64), in parallel.
    let task = LANES * BLOCKS_PER_TASK;
    // Each task writes its outcomes into its own slots of the one result, each slot once:
    // the result is not filled first. (A fill on this thread was a fifth of a short run's
    // time, and a parallel one still a third of the fixed cost: a fresh result this large
    // is a fresh mapping, and the fill paid its page faults before the tasks wrote it again.)
    let n = coeffs.len();
    let mut out: Vec<Outcome> = Vec::with_capacity(n);
    let refused = AtomicU8::new(F32_RAN);
    let written = AtomicUsize::new(0);
    out.spare_capacity_mut()[..n].par_chunks_mut(task).zip(coeffs.par_chunks(task)).enumerate().for_each(
        |(j, (o, chunk))| {
            let gb = if gearboxes.is_empty() { &[][..] } else { &gearboxes[j * task..j * task + chunk.len()] };
            dispatch(Blocks {
                coeffs: chunk,
                gb,
                b: &b,
                rk4,
                ns,
                nd,
                f32,
                out: Output { out: o, s, refused: &refused },
            });
            progress(chunk.len() as u64);
            written.fetch_add(chunk.len(), Ordering::Relaxed);
        },
    );
    match refused.into_inner() {
        F32_RAN => {
            // Every block of every task wrote each of its lanes' slots (the blocks of a task
            // are its chunks of LANES; a task that returns early refuses the run).
            assert_eq!(written.into_inner(), n, "every configuration's outcome written");
            // SAFETY: the first n slots are initialised (above), and n <= capacity.
            unsafe { out.set_len(n) };
            Ok(out)
        }
        why => Err(why),
    }
}

/// Per-configuration scalar reference over all configurations (any curve), parallel: the
/// baseline of `bench` and the path for table curves.
pub fn run_scalar(
    configs: &[Config],
    s: &SimSettings,
    stop: StopRule,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<Outcome> {
    configs
        .par_chunks(256)
        .map(|chunk| {
            let r: Vec<Outcome> = chunk.iter().map(|c| simulate(c, s, stop)).collect();
            progress(chunk.len() as u64);
            r
        })
        .flatten_iter()
        .collect()
}
