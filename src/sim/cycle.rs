//! Drive cycles on the CPU: the f64 reference per configuration ([`simulate_cycle`],
//! [`cycle_trace`]) and the lockstep over blocks of [`LANES`] configurations
//! ([`run_cycle_lockstep`]), both through the one [`interval`] function, so the lockstep
//! reproduces the reference bit for bit. The trace is shared by every lane: each interval is
//! read once per block and broadcast. Table curves run the reference per configuration
//! (still parallel).

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use super::simd::{Isa, Kernel, dispatch};
use super::soa::define_soa;
use super::vector::{Elem, Simd, Vf64, unroll};
use crate::model::curve::zone_torque;
use crate::model::energy::{
    CycleCoeffs, CycleSums, IntervalOut, envelope_of, envelope_of_curve, for_each_cycle_coeff, interval_mapped,
    interval_two_mapped, interval_with, interval_zones, sync_power_w, through_circuit, with_sync,
};
use crate::model::lossmap::LossMap;
use crate::model::trace::Interval;
use crate::model::{Config, fmax};

for_each_cycle_coeff!(define_soa, CycleSoa, CycleCoeffs);
// The coefficients the lean kernel [`block_vec`] reads.
define_soa!(CycleLeanSoa, CycleCoeffs, VLANES, subset; mass_kg, drag_kg_m, resist0_n, rolling1_n_s_m, speed_factor,
    inv_speed_factor, inv_drive_eff, drive_eff, max_torque_nm, power_w, power_w2, v_cap_m_s, loss_cu, loss_fe, loss_ed,
    loss_0, loss_inv, regen_max_w, aux_power_w, inv_sqrt_eta_b, sqrt_eta_b);
/// The coefficients the lean kernels read (the f32 kernel checks only these fit f32).
pub const LEAN_COEFFS: &[&str] = CycleLeanSoa::<f64>::FIELDS;

/// Call `$f::<GRADE, WIND, BATTERY, TWO>(args)` with the four flags known at run time, so
/// that each combination compiles its own body (the terms a block does not need drop out;
/// `TWO`: two motors).
macro_rules! by_flags {
    ($f:ident, ($g:expr, $w:expr, $b:expr, $t:expr), $($arg:expr),*) => {
        match ($g, $w, $b, $t) {
            (true, true, true, true) => $f::<true, true, true, true>($($arg),*),
            (true, true, true, false) => $f::<true, true, true, false>($($arg),*),
            (true, true, false, true) => $f::<true, true, false, true>($($arg),*),
            (true, true, false, false) => $f::<true, true, false, false>($($arg),*),
            (true, false, true, true) => $f::<true, false, true, true>($($arg),*),
            (true, false, true, false) => $f::<true, false, true, false>($($arg),*),
            (true, false, false, true) => $f::<true, false, false, true>($($arg),*),
            (true, false, false, false) => $f::<true, false, false, false>($($arg),*),
            (false, true, true, true) => $f::<false, true, true, true>($($arg),*),
            (false, true, true, false) => $f::<false, true, true, false>($($arg),*),
            (false, true, false, true) => $f::<false, true, false, true>($($arg),*),
            (false, true, false, false) => $f::<false, true, false, false>($($arg),*),
            (false, false, true, true) => $f::<false, false, true, true>($($arg),*),
            (false, false, true, false) => $f::<false, false, true, false>($($arg),*),
            (false, false, false, true) => $f::<false, false, false, true>($($arg),*),
            (false, false, false, false) => $f::<false, false, false, false>($($arg),*),
        }
    };
}

/// Configurations per block: one AVX-512 vector of f64, so that a block's coefficients and
/// sums stay in registers across the whole trace (measured: 8 lanes 1.4e9, 16 lanes
/// 1.2e9, 64 lanes 8.3e8 config-intervals/s on the 2-core reference machine).
pub const LANES: usize = 8;
/// Blocks per rayon task.
const BLOCKS_PER_TASK: usize = 64;

fn grade(iv: &Interval, has_grade: bool) -> Option<f64> {
    if has_grade { Some(iv.sin_grade) } else { None }
}

/// Longest range run [m] (100 000 km): a configuration that has not reached the reserve
/// by then has no range (`None`).
pub const MAX_RANGE_M: f64 = 1e8;

/// Most repetitions of a cycle of `distance_m` in a range run: enough for [`MAX_RANGE_M`].
#[inline]
pub fn max_repetitions(distance_m: f64) -> f64 {
    if distance_m > 0.0 { (MAX_RANGE_M / distance_m).ceil().min(1e9) } else { 1.0 }
}

/// One configuration's interval, as the f64 reference computes it for any curve, efficiency
/// map, gearbox and battery circuit: the one step of [`simulate_cycle`], [`cycle_trace`] and
/// [`range_to_reserve`].
pub struct Stepper<'a> {
    cfg: &'a Config,
    c: &'a CycleCoeffs,
    /// Every gear's coefficients (multi-speed gearboxes; empty for one speed).
    gears: Vec<CycleCoeffs>,
    has_grade: bool,
    /// The gear state of the interval before (a change of gear spins the rotors).
    prev: std::cell::Cell<usize>,
}

impl<'a> Stepper<'a> {
    pub fn new(cfg: &'a Config, c: &'a CycleCoeffs, has_grade: bool) -> Self {
        let gears = if cfg.gear_states() > 1 { gear_coeffs(cfg) } else { Vec::new() };
        Stepper { cfg, c, gears, has_grade, prev: std::cell::Cell::new(0) }
    }

    /// Interval `iv` with `drawn_c` drawn from the battery before it: the gear (0 = first),
    /// the result and the charge it draws [C] (without a circuit, the energy [J]: see
    /// [`crate::model::energy::through_circuit`]).
    #[inline]
    pub fn step(&self, iv: &Interval, drawn_c: f64) -> (usize, IntervalOut, f64) {
        let env = envelope_of(self.cfg);
        let g = grade(iv, self.has_grade);
        let (k, mut o) = if self.c.two_motors() {
            let b = self.cfg.second().expect("a two-motor configuration");
            let maps = [self.cfg.loss_map.as_deref(), b.loss_map.as_deref()];
            let env_b = envelope_of_curve(&b.curve);
            if self.gears.len() > 1 {
                choose_gears_two(&self.gears, iv, self.prev.get(), |c| {
                    interval_two_mapped(c, iv, g, &env, &env_b, maps)
                })
            } else {
                (0, interval_two_mapped(self.c, iv, g, &env, &env_b, maps))
            }
        } else if self.gears.len() > 1 {
            choose_gear(&self.gears, iv, g, &env, self.cfg.loss_map.as_deref(), self.prev.get())
        } else {
            (0, interval_mapped(self.c, iv, g, &env, self.cfg.loss_map.as_deref()))
        };
        self.prev.set(k);
        let q = if self.cfg.energy.circuit {
            through_circuit(self.c, self.cfg.ocv.as_deref(), &mut o, iv.dt_s, drawn_c)
        } else {
            o.energy_j
        };
        (k, o, q)
    }
}

/// The sums of one configuration over the intervals (any curve), from a full battery.
pub fn simulate_cycle(cfg: &Config, c: &CycleCoeffs, intervals: &[Interval], has_grade: bool) -> CycleSums {
    let st = Stepper::new(cfg, c, has_grade);
    let mut s = CycleSums::default();
    let mut drawn = 0.0;
    for iv in intervals {
        let (k, o, q) = st.step(iv, drawn);
        s.add(iv, &o);
        if cfg.energy.circuit {
            s.add_circuit(&o);
        }
        // The distance by gear of a one-motor gearbox (two motors' gear pairs are not counted).
        if cfg.gears() > 1 && cfg.second().is_none() {
            s.gear_m[k] += iv.v_mean_m_s * iv.dt_s;
        }
        drawn += q;
    }
    s
}

/// The range run: the cycle driven again and again from a full battery until the charge
/// drawn reaches the reserve, `(1 − SOC_reserve) Q_usable` (for a battery without a circuit,
/// the energy drawn reaches `(1 − SOC_reserve) E_usable`), as multi-cycle range tests drive
/// it. Returns the distance [m], interpolated within the interval that crosses; `None`
/// without a usable energy, where a whole cycle draws no net charge (the reserve is never
/// reached) or beyond [`MAX_RANGE_M`].
///
/// Where an interval's charge does not depend on the state of charge (no OCV table) every
/// repetition draws the same, and [`range_two_pass`] finds the same crossing in two passes
/// instead of one per repetition; otherwise [`range_repeated`] drives every repetition.
pub fn range_to_reserve(cfg: &Config, c: &CycleCoeffs, intervals: &[Interval], has_grade: bool) -> Option<f64> {
    cfg.energy.usable_j?;
    let st = Stepper::new(cfg, c, has_grade);
    if cfg.ocv.is_some() {
        range_repeated(&st, c.range_charge_c, intervals)
    } else {
        range_two_pass(|iv| st.step(iv, 0.0).2, c.range_charge_c, intervals)
    }
}

/// [`range_to_reserve`] by driving every repetition: the charge drawn so far sets the state
/// of charge of each interval.
pub fn range_repeated(st: &Stepper<'_>, limit_c: f64, intervals: &[Interval]) -> Option<f64> {
    let (mut q, mut d) = (0.0f64, 0.0f64);
    for _ in 0..max_repetitions(crate::model::trace::distance_m(intervals)) as u64 {
        let q_start = q;
        match walk_to(limit_c, q, d, intervals, |iv, q| st.step(iv, q).2) {
            Ok(at) => return Some(at),
            Err((q_end, d_end)) => (q, d) = (q_end, d_end),
        }
        if q <= q_start {
            return None;
        }
    }
    None
}

/// One pass over the cycle from charge `q` [C] and distance `d` [m] drawn and driven:
/// `Ok(distance)` where the charge reaches `limit_c` (interpolated within the interval),
/// else `Err((charge, distance))` at the cycle's end. `charge(iv, q)`: the interval's charge
/// with `q` drawn before it.
#[inline(always)]
fn walk_to(
    limit_c: f64,
    mut q: f64,
    mut d: f64,
    intervals: &[Interval],
    charge: impl Fn(&Interval, f64) -> f64,
) -> Result<f64, (f64, f64)> {
    for iv in intervals {
        let dq = charge(iv, q);
        let dd = iv.v_mean_m_s * iv.dt_s;
        let q1 = q + dq;
        if q1 >= limit_c {
            return Ok(d + dd * (limit_c - q) / dq);
        }
        q = q1;
        d += dd;
    }
    Err((q, d))
}

/// [`range_to_reserve`] where every repetition draws the same (`charge(iv)` per interval):
/// the first pass gives the charge of one cycle `Q_c`, the highest charge drawn within it
/// `Q_peak` and its distance `D`; the crossing lies in the first repetition `k` with
/// `k Q_c + Q_peak >= limit`, and the second pass walks that repetition from `k Q_c`, `k D`
/// (and the next, should rounding put it there). The lockstep computes the same, lane by
/// lane, bit for bit.
pub fn range_two_pass(charge: impl Fn(&Interval) -> f64, limit_c: f64, intervals: &[Interval]) -> Option<f64> {
    let (mut q, mut peak, mut dist) = (0.0f64, f64::NEG_INFINITY, 0.0f64);
    for iv in intervals {
        q += charge(iv);
        peak = fmax(peak, q);
        dist += iv.v_mean_m_s * iv.dt_s;
    }
    let k = first_repetition(q, peak, limit_c)?;
    for k in [k, k + 1.0] {
        if k >= max_repetitions(dist) {
            return None;
        }
        if let Ok(at) = walk_to(limit_c, k * q, k * dist, intervals, |iv, _| charge(iv)) {
            return Some(at);
        }
    }
    None
}

/// The first repetition (0 = the first cycle) in which the charge drawn can reach `limit`,
/// from one cycle's charge `q_c` and highest charge within it `peak`; `None` where no
/// repetition reaches it (a cycle draws no net charge and the first does not reach it).
#[inline(always)]
fn first_repetition(q_c: f64, peak: f64, limit: f64) -> Option<f64> {
    if peak >= limit {
        Some(0.0)
    } else if q_c > 0.0 {
        Some(((limit - peak) / q_c).ceil())
    } else {
        None
    }
}

/// The ideal economy choice of a multi-speed gearbox in one interval: of the gears that
/// follow the trace, the one that needs the least battery power; where none can, the one
/// that delivers the most tractive force (the interval is missed). Ties go to the lower
/// gear. Returns the gear (0 = first) and its result.
#[inline]
pub fn choose_gear(
    gears: &[CycleCoeffs],
    iv: &Interval,
    g: Option<f64>,
    env: impl Fn(f64) -> f64,
    map: Option<&LossMap>,
    prev: usize,
) -> (usize, IntervalOut) {
    choose_gear_with::<true, true>(gears, iv, g, env, map, prev)
}

/// [`choose_gear`] with the wind term and the battery limit compiled in or out (see
/// [`interval_with`]); `map`: the configuration's efficiency map (every gear drives the same
/// motor, so every gear reads it alike).
#[inline(always)]
pub fn choose_gear_with<const WIND: bool, const BATTERY: bool>(
    gears: &[CycleCoeffs],
    iv: &Interval,
    g: Option<f64>,
    env: impl Fn(f64) -> f64,
    map: Option<&LossMap>,
    prev: usize,
) -> (usize, IntervalOut) {
    let mut best: Option<(usize, IntervalOut)> = None;
    let mut strongest: Option<(usize, IntervalOut, f64)> = None;
    for (k, c) in gears.iter().enumerate() {
        let o = interval_with::<WIND, BATTERY>(c, iv, g, &env, map);
        // A change of gear also spins the rotor up or down.
        let o = if k == prev { o } else { with_sync(c, o, sync_power_w(&gears[prev], c, iv), iv.dt_s) };
        if !o.missed {
            if best.as_ref().is_none_or(|b| o.battery_w < b.1.battery_w) {
                best = Some((k, o));
            }
        } else {
            let force = o.torque_nm * c.speed_factor;
            if strongest.as_ref().is_none_or(|s| force > s.2) {
                strongest = Some((k, o, force));
            }
        }
    }
    match (best, strongest) {
        (Some(b), _) => b,
        (None, Some((k, o, _))) => (k, o),
        (None, None) => (prev, interval_with::<WIND, BATTERY>(&gears[prev], iv, g, &env, map)),
    }
}

/// A block of multi-speed analytic-curve configurations over every interval: per lane the
/// gear choice of [`choose_gear`] (bit for bit the reference's).
#[inline(always)]
fn block_gears<const GRADE: bool, const WIND: bool, const BATTERY: bool>(
    gears: &[Vec<CycleCoeffs>],
    intervals: &[Interval],
) -> Vec<CycleSums> {
    let mut sums = vec![CycleSums::default(); gears.len()];
    // Each lane's gear in the interval before.
    let mut prev = vec![0usize; gears.len()];
    for iv in intervals {
        let g = if GRADE { Some(iv.sin_grade) } else { None };
        for (l, gl) in gears.iter().enumerate() {
            let c0 = &gl[0];
            let (k, o) = choose_gear_with::<WIND, BATTERY>(
                gl,
                iv,
                g,
                |w| zone_torque(c0.max_torque_nm, c0.power_w, c0.power_w2, w),
                None,
                prev[l],
            );
            prev[l] = k;
            sums[l].add(iv, &o);
            sums[l].gear_m[k] += iv.v_mean_m_s * iv.dt_s;
        }
    }
    sums
}

/// Multi-speed analytic-curve configurations in blocks of [`LANES`], parallel.
pub fn run_cycle_lockstep_gears(configs: &[Config], intervals: &[Interval], has_grade: bool) -> Vec<CycleSums> {
    configs
        .par_chunks(LANES)
        .with_min_len(4)
        .flat_map_iter(|chunk| {
            let gears: Vec<Vec<CycleCoeffs>> = chunk.iter().map(gear_coeffs).collect();
            dispatch(GearBlocks { gears: &gears, intervals, has_grade })
        })
        .collect()
}

/// A block of multi-speed configurations, as a [`Kernel`] for the one SIMD dispatch.
struct GearBlocks<'a> {
    gears: &'a [Vec<CycleCoeffs>],
    intervals: &'a [Interval],
    has_grade: bool,
}

impl Kernel for GearBlocks<'_> {
    type Out = Vec<CycleSums>;
    #[inline(always)]
    fn run<S: Isa>(self) -> Vec<CycleSums> {
        let (gears, intervals) = (self.gears, self.intervals);
        let wind = gears.iter().flatten().any(|c| c.wind_speed_m_s != 0.0);
        let battery = gears.iter().flatten().any(CycleCoeffs::has_battery_limit);
        match (self.has_grade, wind, battery) {
            (true, true, true) => block_gears::<true, true, true>(gears, intervals),
            (true, true, false) => block_gears::<true, true, false>(gears, intervals),
            (true, false, true) => block_gears::<true, false, true>(gears, intervals),
            (true, false, false) => block_gears::<true, false, false>(gears, intervals),
            (false, true, true) => block_gears::<false, true, true>(gears, intervals),
            (false, true, false) => block_gears::<false, true, false>(gears, intervals),
            (false, false, true) => block_gears::<false, false, true>(gears, intervals),
            (false, false, false) => block_gears::<false, false, false>(gears, intervals),
        }
    }
}

/// The cycle coefficients of every gear state of `cfg` (each gear of one motor; each pair of
/// gears of two motors, motor 0's gear major: [`Config::in_state`]).
pub fn gear_coeffs(cfg: &Config) -> Vec<CycleCoeffs> {
    (0..cfg.gear_states()).map(|g| CycleCoeffs::new(&cfg.in_state(g))).collect()
}

/// The gear pair of a two-motor interval (as [`choose_gear`] for one motor): the least
/// battery power of the pairs that follow the trace (each with its best split, and the
/// rotors' spin-up or down from the pair `prev` of the interval before); if none does, the
/// most tractive force. Ties: the first pair. `interval(c)` is the interval in a pair.
#[inline]
pub fn choose_gears_two(
    gears: &[CycleCoeffs],
    iv: &Interval,
    prev: usize,
    interval: impl Fn(&CycleCoeffs) -> IntervalOut,
) -> (usize, IntervalOut) {
    let mut best: Option<(usize, IntervalOut)> = None;
    let mut strongest: Option<(usize, IntervalOut, f64)> = None;
    for (k, c) in gears.iter().enumerate() {
        let o = interval(c);
        let o = if k == prev { o } else { with_sync(c, o, sync_power_w(&gears[prev], c, iv), iv.dt_s) };
        if !o.missed {
            if best.as_ref().is_none_or(|b| o.battery_w < b.1.battery_w) {
                best = Some((k, o));
            }
        } else {
            let force = o.torque_nm * c.speed_factor + o.torque_b_nm * c.b_speed_factor;
            if strongest.as_ref().is_none_or(|s| force > s.2) {
                strongest = Some((k, o, force));
            }
        }
    }
    match (best, strongest) {
        (Some(b), _) => b,
        (None, Some((k, o, _))) => (k, o),
        (None, None) => (prev, interval(&gears[prev])),
    }
}

/// One interval of a cycle as [`cycle_trace`] records it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    pub iv: Interval,
    pub out: IntervalOut,
    /// Battery energy drawn since the start [J].
    pub energy_j: f64,
    /// The gear (0 = first; always 0 for a single-speed drive).
    pub gear: usize,
    /// State of charge after the interval, from full (`None` without a usable energy).
    pub soc: Option<f64>,
}

/// One row per interval of a cycle driven from a full battery.
pub fn cycle_trace(cfg: &Config, c: &CycleCoeffs, intervals: &[Interval], has_grade: bool) -> Vec<TraceRow> {
    let st = Stepper::new(cfg, c, has_grade);
    let (mut e, mut drawn) = (0.0, 0.0);
    let usable = cfg.energy.usable_j.is_some();
    intervals
        .iter()
        .map(|iv| {
            let (gear, out, q) = st.step(iv, drawn);
            e += out.energy_j;
            drawn += q;
            let soc = usable.then_some(1.0 - drawn * c.inv_charge_c);
            TraceRow { iv: *iv, out, energy_j: e, gear, soc }
        })
        .collect()
}

/// One block of analytic-curve configurations over every interval. `WIND = false` where no
/// lane has wind, `BATTERY = false` where none has a discharge limit (bit-identical, see
/// [`interval_with`]).
#[inline(always)]
fn block<const GRADE: bool, const WIND: bool, const BATTERY: bool, const TWO: bool>(
    c: &CycleSoa,
    intervals: &[Interval],
) -> [CycleSums; LANES] {
    let mut energy = [0.0f64; LANES];
    let mut regen = [0.0f64; LANES];
    let mut missed_s = [0.0f64; LANES];
    let mut missed = [0u32; LANES];
    let mut traction = [0.0f64; LANES];
    let mut front = [0.0f64; LANES];
    for iv in intervals {
        let g = if GRADE { Some(iv.sin_grade) } else { None };
        for l in 0..LANES {
            let cl = c.lane(l);
            let o = interval_zones::<WIND, BATTERY, TWO>(&cl, iv, g);
            // As CycleSums::add, lane by lane.
            energy[l] += o.energy_j;
            regen[l] += if o.energy_j < 0.0 { -o.energy_j } else { 0.0 };
            missed_s[l] += if o.missed { iv.dt_s } else { 0.0 };
            missed[l] += o.missed as u32;
            if TWO {
                traction[l] += o.traction_j;
                front[l] += o.front_traction_j;
            }
        }
    }
    std::array::from_fn(|l| CycleSums {
        energy_j: energy[l],
        regen_j: regen[l],
        missed_s: missed_s[l],
        missed: missed[l],
        traction_j: if TWO { traction[l] } else { 0.0 },
        front_traction_j: if TWO { front[l] } else { 0.0 },
        ..CycleSums::default()
    })
}

/// Configurations per block of the explicit f64 kernel [`block_vec`]: 2 AVX-512, 4 AVX2 or 8
/// SSE2 vectors, each with its coefficients and sums in registers (as the C anchor
/// `bench-anchors/cycle.c`, whose best block is 2, 4 and 1–8 vectors at those levels).
pub const VLANES: usize = 16;
/// The same for the f32 kernel: as many vectors of twice the lanes.
pub const VLANES_F32: usize = 32;

/// The lean block (one motor, no grade, no wind, no discharge limit) with explicit vectors
/// `V`. In f64 (`KAHAN = false`): [`interval_zones`] and [`CycleSums::add`] in the same
/// operations and order, so bit for bit the reference's sums. In f32 (`KAHAN = true`, the
/// `cpu-f32` backend): the GPU kernel's `interval` (`shaders/cycle.wgsl`) with its compensated
/// (Kahan) sums of energy, regeneration and missed time, finished as its state is
/// (`sum - compensation`, in f64).
#[inline(always)]
fn block_vec<V: Simd, const N: usize, const KAHAN: bool>(
    c: &CycleLeanSoa<V::E, N>,
    intervals: &[Interval],
) -> [CycleSums; N] {
    const MAXV: usize = 16;
    let nv = N / V::W;
    let (zero, eps, one) = (V::splat_f64(0.0), V::splat_f64(1e-6), V::splat_f64(1.0));
    let mut energy = [zero; MAXV];
    let mut regen = [zero; MAXV];
    let mut missed_s = [zero; MAXV];
    let mut missed = [zero; MAXV];
    // The compensations (f32 only).
    let mut energy_c = [zero; MAXV];
    let mut regen_c = [zero; MAXV];
    let mut missed_c = [zero; MAXV];
    // sum + x, compensated as the kernel's `kahan` (y = x - c, t = sum + y, c' = (t - sum) - y),
    // where `m` is set; else unchanged.
    let kahan = |sum: &mut V, comp: &mut V, x: V, m: V::M| {
        let y = x.sub(*comp);
        let t = sum.add(y);
        *comp = V::select(m, t.sub(*sum).sub(y), *comp);
        *sum = V::select(m, t, *sum);
    };
    let every = zero.eq(zero);
    for iv in intervals {
        let (v, a, dt) = (V::splat_f64(iv.v_mean_m_s), V::splat_f64(iv.accel_m_s2), V::splat_f64(iv.dt_s));
        let v_abs = v.abs();
        unroll!(j < nv => {
            let l = j * V::W;
            let ld = |x: &[V::E; N]| V::load(&x[l..]);
            // demand_n::<false> without a grade.
            let force = ld(&c.mass_kg)
                .mul(a)
                .add(ld(&c.drag_kg_m).mul(v).mul(v_abs))
                .add(ld(&c.resist0_n).add(ld(&c.rolling1_n_s_m).mul(v)));
            let w = ld(&c.speed_factor).mul(v);
            let m_net = force.mul(ld(&c.inv_speed_factor));
            let m_demand = m_net.mul(V::select(m_net.gt(zero), ld(&c.inv_drive_eff), ld(&c.drive_eff)));
            // zone_torque.
            let inv_w = one.div(w.max(eps));
            let e = ld(&c.max_torque_nm)
                .min(ld(&c.power_w).mul(inv_w))
                .min(ld(&c.power_w2).mul(inv_w).mul(inv_w));
            let over_cap = v.gt(ld(&c.v_cap_m_s));
            let miss = V::or(over_cap, m_demand.gt(e));
            let m = V::select(over_cap, zero, m_demand.max(e.neg()).min(e));
            // CycleCoeffs::loss_w.
            let loss = ld(&c.loss_cu)
                .mul(m)
                .mul(m)
                .add(ld(&c.loss_fe).mul(w))
                .add(ld(&c.loss_ed).mul(w).mul(w))
                .add(ld(&c.loss_0))
                .add(ld(&c.loss_inv).mul(m.abs()));
            let loss = V::select(w.gt(zero), loss, zero);
            let p_m = m.mul(w).add(loss).max(ld(&c.regen_max_w).neg());
            let p_b = p_m.add(ld(&c.aux_power_w));
            let en = p_b.mul(dt).mul(V::select(p_b.ge(zero), ld(&c.inv_sqrt_eta_b), ld(&c.sqrt_eta_b)));
            if KAHAN {
                kahan(&mut energy[j], &mut energy_c[j], en, every);
                kahan(&mut regen[j], &mut regen_c[j], en.neg(), en.lt(zero));
                kahan(&mut missed_s[j], &mut missed_c[j], dt, miss);
            } else {
                energy[j] = energy[j].add(en);
                regen[j] = regen[j].add(V::select(en.lt(zero), en.neg(), zero));
                missed_s[j] = missed_s[j].add(V::select(miss, dt, zero));
            }
            missed[j] = missed[j].add(V::select(miss, one, zero));
        });
    }
    let z = V::E::of_f64(0.0);
    let mut out = [[z; N]; 7];
    for j in 0..nv {
        let l = j * V::W;
        energy[j].store(&mut out[0][l..]);
        regen[j].store(&mut out[1][l..]);
        missed_s[j].store(&mut out[2][l..]);
        missed[j].store(&mut out[3][l..]);
        energy_c[j].store(&mut out[4][l..]);
        regen_c[j].store(&mut out[5][l..]);
        missed_c[j].store(&mut out[6][l..]);
    }
    let at = |k: usize, l: usize| -> f64 { out[k][l].into() };
    std::array::from_fn(|l| CycleSums {
        energy_j: at(0, l) - at(4, l),
        regen_j: at(1, l) - at(5, l),
        missed_s: at(2, l) - at(6, l),
        missed: at(3, l) as u32,
        ..CycleSums::default()
    })
}

/// Whether the lean kernels ([`block_vec`]) run this configuration over a trace without
/// grade: no wind, no discharge limit, one motor.
pub fn lean(c: &CycleCoeffs) -> bool {
    c.wind_speed_m_s == 0.0 && !c.has_battery_limit() && !c.two_motors()
}

#[inline(always)]
fn blocks_generic<V: Vf64>(c: &[CycleCoeffs], intervals: &[Interval], has_grade: bool, out: &mut Vec<CycleSums>) {
    if !has_grade && c.iter().all(lean) {
        for chunk in c.chunks(VLANES) {
            let r = block_vec::<V, VLANES, false>(&CycleLeanSoa::new(chunk), intervals);
            out.extend_from_slice(&r[..chunk.len()]);
        }
        return;
    }
    for chunk in c.chunks(LANES) {
        let soa = CycleSoa::new(chunk);
        let wind = chunk.iter().any(|c| c.wind_speed_m_s != 0.0);
        let battery = chunk.iter().any(CycleCoeffs::has_battery_limit);
        let two = chunk[0].two_motors();
        let r = by_flags!(block, (has_grade, wind, battery, two), &soa, intervals);
        out.extend_from_slice(&r[..chunk.len()]);
    }
}

/// One rayon task's blocks, as a [`Kernel`] for the one SIMD dispatch.
struct Blocks<'a> {
    c: &'a [CycleCoeffs],
    intervals: &'a [Interval],
    has_grade: bool,
    /// The f32 lean kernel (lean configurations without grade only).
    f32: bool,
    /// Set where the f32 kernel found a coefficient f32 cannot hold.
    unfit: &'a AtomicBool,
}

impl Kernel for Blocks<'_> {
    type Out = Vec<CycleSums>;
    #[inline(always)]
    fn run<S: Isa>(self) -> Vec<CycleSums> {
        let mut out = Vec::with_capacity(self.c.len());
        if self.f32 {
            for chunk in self.c.chunks(VLANES_F32) {
                let (soa, fits) = CycleLeanSoa::<f32, VLANES_F32>::new_f32(chunk);
                if !fits {
                    self.unfit.store(true, Ordering::Relaxed);
                    break;
                }
                let r = block_vec::<S::F32, VLANES_F32, true>(&soa, self.intervals);
                out.extend_from_slice(&r[..chunk.len()]);
            }
        } else {
            blocks_generic::<S::F64>(self.c, self.intervals, self.has_grade, &mut out);
        }
        out
    }
}

fn run_blocks(b: Blocks<'_>) -> Vec<CycleSums> {
    dispatch(b)
}

/// Every configuration over the intervals: the lockstep for analytic curves, the reference
/// per configuration for tables. `progress` is told configurations done.
pub fn run_cycle(
    configs: &[Config],
    coeffs: &[CycleCoeffs],
    intervals: &[Interval],
    has_grade: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<CycleSums> {
    if configs.iter().any(per_configuration) {
        return configs
            .par_iter()
            .zip(coeffs)
            .with_min_len(16)
            .map(|(cfg, c)| simulate_cycle(cfg, c, intervals, has_grade))
            .collect();
    }
    if configs.first().is_some_and(|c| c.gears() > 1) {
        return run_cycle_lockstep_gears(configs, intervals, has_grade);
    }
    run_cycle_lockstep(coeffs, intervals, has_grade, progress)
}

/// Whether the f32 lean kernel runs these configurations over a trace (the `cpu-f32`
/// backend): single-speed analytic curves without a map or circuit ([`lean`] each), no grade.
pub fn lean_f32(configs: &[Config], coeffs: &[CycleCoeffs], has_grade: bool) -> bool {
    !has_grade && !configs.iter().any(|c| per_configuration(c) || c.gears() > 1) && coeffs.iter().all(lean)
}

/// Whether the CPU backend runs `cfg` on the f64 reference, one configuration per task
/// (table curves, efficiency maps, battery circuits), rather than in the lockstep.
fn per_configuration(cfg: &Config) -> bool {
    cfg.has_table() || cfg.has_map() || cfg.energy.circuit || cfg.has_two_motor_gearbox()
}

/// The range run ([`range_to_reserve`]) of every configuration [m]: the lockstep for
/// single-speed analytic curves without a circuit, the reference per configuration for the
/// rest. `None` for every configuration without a usable energy.
pub fn run_range(
    configs: &[Config],
    coeffs: &[CycleCoeffs],
    intervals: &[Interval],
    has_grade: bool,
) -> Vec<Option<f64>> {
    if configs.iter().any(|c| per_configuration(c) || c.gears() > 1 || c.energy.usable_j.is_none()) {
        return configs
            .par_iter()
            .zip(coeffs)
            .with_min_len(4)
            .map(|(cfg, c)| range_to_reserve(cfg, c, intervals, has_grade))
            .collect();
    }
    coeffs
        .par_chunks(LANES * BLOCKS_PER_TASK)
        .flat_map_iter(|chunk| dispatch(RangeBlocks { c: chunk, intervals, has_grade }))
        .collect()
}

/// One rayon task's blocks of range runs, as a [`Kernel`] for the one SIMD dispatch.
struct RangeBlocks<'a> {
    c: &'a [CycleCoeffs],
    intervals: &'a [Interval],
    has_grade: bool,
}

impl Kernel for RangeBlocks<'_> {
    type Out = Vec<Option<f64>>;
    #[inline(always)]
    fn run<S: Isa>(self) -> Vec<Option<f64>> {
        let mut out = Vec::with_capacity(self.c.len());
        for chunk in self.c.chunks(LANES) {
            let soa = CycleSoa::new(chunk);
            let wind = chunk.iter().any(|c| c.wind_speed_m_s != 0.0);
            let battery = chunk.iter().any(CycleCoeffs::has_battery_limit);
            let two = chunk[0].two_motors();
            let r = by_flags!(block_range, (self.has_grade, wind, battery, two), &soa, self.intervals);
            out.extend_from_slice(&r[..chunk.len()]);
        }
        out
    }
}

/// The charge of one interval in every lane of a block (the lockstep's interval, as
/// [`block`] computes it).
#[inline(always)]
fn lane_charges<const GRADE: bool, const WIND: bool, const BATTERY: bool, const TWO: bool>(
    c: &CycleSoa,
    iv: &Interval,
) -> [f64; LANES] {
    let g = if GRADE { Some(iv.sin_grade) } else { None };
    // A loop, not `array::from_fn`: its closure is not inlined for the two-motor interval
    // (measured: the range run then took 48 % of a two-motor scan, one call per lane).
    let mut out = [0.0f64; LANES];
    for (l, o) in out.iter_mut().enumerate() {
        *o = interval_zones::<WIND, BATTERY, TWO>(&c.lane(l), iv, g).energy_j;
    }
    out
}

/// A block's range run: [`range_two_pass`] lane by lane (bit for bit), the second pass
/// stopping once every lane has crossed.
#[inline(always)]
fn block_range<const GRADE: bool, const WIND: bool, const BATTERY: bool, const TWO: bool>(
    c: &CycleSoa,
    intervals: &[Interval],
) -> [Option<f64>; LANES] {
    let mut q = [0.0f64; LANES];
    let mut peak = [f64::NEG_INFINITY; LANES];
    let mut dist = 0.0f64;
    for iv in intervals {
        let dq = lane_charges::<GRADE, WIND, BATTERY, TWO>(c, iv);
        for l in 0..LANES {
            q[l] += dq[l];
            peak[l] = fmax(peak[l], q[l]);
        }
        dist += iv.v_mean_m_s * iv.dt_s;
    }
    let limit: [f64; LANES] = std::array::from_fn(|l| c.lane(l).range_charge_c);
    let first: [Option<f64>; LANES] = std::array::from_fn(|l| first_repetition(q[l], peak[l], limit[l]));
    let mut at = [0.0f64; LANES];
    let mut found = [false; LANES];
    // Lanes still looking (none where no repetition reaches the reserve).
    let mut looking: [bool; LANES] = std::array::from_fn(|l| first[l].is_some());
    for attempt in [0.0, 1.0] {
        let k: [f64; LANES] = std::array::from_fn(|l| first[l].unwrap_or(0.0) + attempt);
        let cap = max_repetitions(dist);
        for l in 0..LANES {
            looking[l] &= k[l] < cap;
        }
        let mut q_k: [f64; LANES] = std::array::from_fn(|l| k[l] * q[l]);
        let mut d: [f64; LANES] = std::array::from_fn(|l| k[l] * dist);
        for iv in intervals {
            if !looking.iter().any(|&x| x) {
                break;
            }
            let dd = iv.v_mean_m_s * iv.dt_s;
            let dq = lane_charges::<GRADE, WIND, BATTERY, TWO>(c, iv);
            // Branch-free across the lanes (as walk_to, lane by lane).
            for l in 0..LANES {
                let q1 = q_k[l] + dq[l];
                let hit = looking[l] & (q1 >= limit[l]);
                let x = d[l] + dd * (limit[l] - q_k[l]) / dq[l];
                at[l] = if hit { x } else { at[l] };
                found[l] |= hit;
                looking[l] &= !hit;
                q_k[l] = q1;
                d[l] += dd;
            }
        }
    }
    std::array::from_fn(|l| found[l].then_some(at[l]))
}

/// The lockstep over analytic-curve configurations.
pub fn run_cycle_lockstep(
    coeffs: &[CycleCoeffs],
    intervals: &[Interval],
    has_grade: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<CycleSums> {
    run_cycle_lockstep_with(coeffs, intervals, has_grade, progress, false, &AtomicBool::new(false))
}

/// [`run_cycle_lockstep`] in f32 with compensated sums (the `cpu-f32` backend), for lean
/// configurations ([`lean`]) over a trace without grade. `None` where a coefficient the
/// kernel reads does not fit f32 (the caller names it).
pub fn run_cycle_lockstep_f32(
    coeffs: &[CycleCoeffs],
    intervals: &[Interval],
    progress: &(dyn Fn(u64) + Sync),
) -> Option<Vec<CycleSums>> {
    debug_assert!(coeffs.iter().all(lean));
    let unfit = AtomicBool::new(false);
    let out = run_cycle_lockstep_with(coeffs, intervals, false, progress, true, &unfit);
    (!unfit.load(Ordering::Relaxed)).then_some(out)
}

fn run_cycle_lockstep_with(
    coeffs: &[CycleCoeffs],
    intervals: &[Interval],
    has_grade: bool,
    progress: &(dyn Fn(u64) + Sync),
    f32: bool,
    unfit: &AtomicBool,
) -> Vec<CycleSums> {
    coeffs
        .par_chunks(LANES * BLOCKS_PER_TASK)
        .flat_map_iter(|chunk| {
            let r = run_blocks(Blocks { c: chunk, intervals, has_grade, f32, unfit });
            progress(chunk.len() as u64);
            r
        })
        .collect()
}
