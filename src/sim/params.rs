//! Data shared with the WGSL kernel (`shaders/scan.wgsl`): `#[repr(C)]` bytemuck twins of
//! its structs (checked against naga's layout in `tests/gpu.rs`), the packing of
//! [`Coeffs`] into them (generated from the one coefficient list), and [`RawRun`]: a crossing record (step index and the values either
//! side) that both the CPU lockstep and the GPU produce and [`RawRun::finish`] turns into
//! event times in f64, with the same [`event_time`] the reference uses.

use bytemuck::{Pod, Zeroable};

use super::reference::event_time;
use super::{EventMode, Integrator, MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, Outcome, SimSettings};
use crate::model::Coeffs;
use crate::model::dynamics::for_each_coeff;
use crate::model::energy::{CycleCoeffs, CycleSums, for_each_cycle_coeff};

/// "Not reached" in a crossing record.
pub const NONE: u32 = u32::MAX;
/// Event slots: speed targets `0..MAX_SPEED_TARGETS`, distances after them.
pub const EVENT_SLOTS: usize = MAX_SPEED_TARGETS + MAX_DISTANCE_TARGETS;

/// WGSL `Settings` (uniform).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuSettings {
    pub dt_s: f32,
    pub step_begin: u32,
    pub step_count: u32,
    pub n_cells: u32,
    pub integrator: u32,
    pub stop_early: u32,
    pub n_table: u32,
    pub n_speed: u32,
    pub n_dist: u32,
    /// Always 1.0; see the shader (keeps compensated sums intact).
    pub one: f32,
    pub _pad: [u32; 2],
    pub speed_targets_m_s: [f32; 4],
    pub dist_targets_m: [f32; 4],
}

impl GpuSettings {
    pub fn new(s: &SimSettings, n_cells: u32, n_table: u32, stop_early: bool) -> Self {
        let mut st = [0.0f32; 4];
        let mut dt = [0.0f32; 4];
        for (o, v) in st.iter_mut().zip(&s.speed_targets_m_s) {
            *o = *v as f32;
        }
        for (o, v) in dt.iter_mut().zip(&s.distance_targets_m) {
            *o = *v as f32;
        }
        GpuSettings {
            dt_s: s.dt_s as f32,
            step_begin: 0,
            step_count: 0,
            n_cells,
            integrator: match s.integrator {
                Integrator::Euler => 0,
                Integrator::Rk4 => 1,
            },
            stop_early: stop_early as u32,
            n_table,
            n_speed: s.speed_targets_m_s.len().min(MAX_SPEED_TARGETS) as u32,
            n_dist: s.distance_targets_m.len().min(MAX_DISTANCE_TARGETS) as u32,
            one: 1.0,
            _pad: [0; 2],
            speed_targets_m_s: st,
            dist_targets_m: dt,
        }
    }
}

/// Generate `$gpu`, the f32 `#[repr(C)]` twin of a coefficient struct `$c` for a WGSL
/// struct: every coefficient in list order, then the table scale and the curve selector.
macro_rules! define_gpu_params {
    ($(#[$sdoc:meta])* $gpu:ident, $c:ident ; $($(#[$doc:meta])* $name:ident),* $(,)?) => {
        $(#[$sdoc])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
        pub struct $gpu {
            $($(#[$doc])* pub $name: f32,)*
            /// Scale of the shared torque table (1 for analytic curves).
            pub table_scale: f32,
            /// 0: analytic zones, 1: table.
            pub curve_kind: u32,
        }

        impl $gpu {
            /// Pack; `table_scale` is `Some` for a table curve.
            pub fn new(c: &$c, table_scale: Option<f64>) -> Self {
                let $c { $($name),* } = *c;
                $gpu {
                    $($name: $name as f32,)*
                    table_scale: table_scale.unwrap_or(1.0) as f32,
                    curve_kind: table_scale.is_some() as u32,
                }
            }

            /// `(field, byte offset)` of every field, in order (the layout test compares it
            /// with naga's reading of the WGSL struct).
            pub fn layout() -> Vec<(&'static str, usize)> {
                vec![
                    $((stringify!($name), std::mem::offset_of!($gpu, $name)),)*
                    ("table_scale", std::mem::offset_of!($gpu, table_scale)),
                    ("curve_kind", std::mem::offset_of!($gpu, curve_kind)),
                ]
            }
        }
    };
}
for_each_coeff!(define_gpu_params, GpuParams, Coeffs);
for_each_cycle_coeff!(define_gpu_params, GpuCycleParams, CycleCoeffs);

/// WGSL `CycleSettings` (uniform) of the drive-cycle kernel (`shaders/cycle.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuCycleSettings {
    pub n_cells: u32,
    pub n_table: u32,
    pub interval_begin: u32,
    pub interval_count: u32,
    pub has_grade: u32,
    /// Always 1.0 (keeps the compensated sums intact; see the shader).
    pub one: f32,
    pub _pad: [u32; 2],
}

/// WGSL `CycleState`: one configuration's compensated sums, kept on the device between
/// segments of intervals.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuCycleState {
    pub energy_j: f32,
    pub energy_comp: f32,
    pub regen_j: f32,
    pub regen_comp: f32,
    pub missed_s: f32,
    pub missed_comp: f32,
    pub missed: u32,
    pub _pad: u32,
    /// Distance driven in each gear (multi-speed gearboxes).
    pub gear_m: [f32; 4],
}

impl GpuCycleState {
    pub fn sums(&self) -> CycleSums {
        CycleSums {
            energy_j: self.energy_j as f64 - self.energy_comp as f64,
            regen_j: self.regen_j as f64 - self.regen_comp as f64,
            missed_s: self.missed_s as f64 - self.missed_comp as f64,
            missed: self.missed,
            gear_m: self.gear_m.map(|d| d as f64),
        }
    }
}

/// WGSL `State`: one configuration's integration state and crossing record.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuState {
    pub v_m_s: f32,
    pub s_m: f32,
    pub s_comp_m: f32,
    pub v_peak_m_s: f32,
    pub steps: u32,
    pub pending: u32,
    pub v_comp_m_s: f32,
    /// Step + 1 of each crossing; 0: not reached.
    pub ev_k: [u32; EVENT_SLOTS],
    pub ev_x0: [f32; EVENT_SLOTS],
    pub ev_x1: [f32; EVENT_SLOTS],
    pub dv0: [f32; MAX_DISTANCE_TARGETS],
    pub dv1: [f32; MAX_DISTANCE_TARGETS],
    /// Gear engaged or being engaged (0 = first).
    pub gear: u32,
    /// Steps of the shift still to go.
    pub shift_left: u32,
    /// Step + 1 of the first upshift; 0: none.
    pub shift_k: u32,
    /// Speed at the first upshift.
    pub shift_v_m_s: f32,
}

/// WGSL `GearParams`: a multi-speed configuration's gear-dependent coefficients (the rest
/// are its `Params`, those of first gear), in f32.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuGearParams {
    pub n: u32,
    pub shift_steps: u32,
    pub inv_mass_neutral: f32,
    pub _pad: u32,
    pub speed_factor: [f32; 4],
    pub friction_force_n: [f32; 4],
    pub inv_mass_1_kg: [f32; 4],
    pub v_cap_m_s: [f32; 4],
    pub traction_a_n: [f32; 4],
    pub traction_b: [f32; 4],
}

impl GpuGearParams {
    pub fn new(g: &super::reference::Gearbox) -> Self {
        let f = |x: fn(&crate::model::Coeffs) -> f64| std::array::from_fn(|k| x(&g.gear[k.min(g.n - 1)]) as f32);
        GpuGearParams {
            n: g.n as u32,
            shift_steps: g.shift_steps,
            inv_mass_neutral: g.neutral[0].inv_mass_1_kg as f32,
            _pad: 0,
            speed_factor: f(|c| c.speed_factor),
            friction_force_n: f(|c| c.friction_force_n),
            inv_mass_1_kg: f(|c| c.inv_mass_1_kg),
            v_cap_m_s: f(|c| c.v_cap_m_s),
            traction_a_n: f(|c| c.traction_a_n),
            traction_b: f(|c| c.traction_b),
        }
    }
}

impl GpuState {
    /// The crossing record in f64, with "step + 1, 0 for none" mapped back to step / NONE.
    pub fn to_raw(&self) -> RawRun {
        let mut r = RawRun::empty(self.v_m_s as f64, self.s_m as f64, self.v_peak_m_s as f64, self.steps);
        for e in 0..EVENT_SLOTS {
            r.ev_k[e] = if self.ev_k[e] == 0 { NONE } else { self.ev_k[e] - 1 };
            r.ev_x0[e] = self.ev_x0[e] as f64;
            r.ev_x1[e] = self.ev_x1[e] as f64;
        }
        for e in 0..MAX_DISTANCE_TARGETS {
            r.dv0[e] = self.dv0[e] as f64;
            r.dv1[e] = self.dv1[e] as f64;
        }
        if self.shift_k != 0 {
            r.shift_v = Some(self.shift_v_m_s as f64);
        }
        r
    }
}

/// A run as a crossing record, before event times are taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawRun {
    pub ev_k: [u32; EVENT_SLOTS],
    pub ev_x0: [f64; EVENT_SLOTS],
    pub ev_x1: [f64; EVENT_SLOTS],
    pub dv0: [f64; MAX_DISTANCE_TARGETS],
    pub dv1: [f64; MAX_DISTANCE_TARGETS],
    pub v_end_m_s: f64,
    pub s_end_m: f64,
    pub v_peak_m_s: f64,
    pub steps: u32,
    /// Speed at the first upshift (multi-speed gearboxes).
    pub shift_v: Option<f64>,
}

impl RawRun {
    /// A record with no crossings and the given end state.
    pub fn empty(v_end_m_s: f64, s_end_m: f64, v_peak_m_s: f64, steps: u32) -> Self {
        RawRun {
            ev_k: [NONE; EVENT_SLOTS],
            ev_x0: [0.0; EVENT_SLOTS],
            ev_x1: [0.0; EVENT_SLOTS],
            dv0: [0.0; MAX_DISTANCE_TARGETS],
            dv1: [0.0; MAX_DISTANCE_TARGETS],
            v_end_m_s,
            s_end_m,
            v_peak_m_s,
            steps,
            shift_v: None,
        }
    }

    /// Event times (f64) from the crossing record.
    pub fn finish(&self, s: &SimSettings) -> Outcome {
        let sample = s.events == EventMode::Sample;
        let mut out = Outcome {
            speed_event_s: [None; MAX_SPEED_TARGETS],
            distance_event: [None; MAX_DISTANCE_TARGETS],
            v_end_m_s: self.v_end_m_s,
            s_end_m: self.s_end_m,
            v_peak_m_s: self.v_peak_m_s,
            steps_run: self.steps,
            shift_speed_m_s: self.shift_v,
        };
        for (j, target) in s.speed_targets_m_s.iter().enumerate().take(MAX_SPEED_TARGETS) {
            if self.ev_k[j] != NONE {
                out.speed_event_s[j] =
                    Some(event_time(sample, s.dt_s, self.ev_k[j], self.ev_x0[j], self.ev_x1[j], *target).0);
            }
        }
        for (j, d) in s.distance_targets_m.iter().enumerate().take(MAX_DISTANCE_TARGETS) {
            let e = MAX_SPEED_TARGETS + j;
            if self.ev_k[e] != NONE {
                let (t, f) = event_time(sample, s.dt_s, self.ev_k[e], self.ev_x0[e], self.ev_x1[e], *d);
                out.distance_event[j] = Some((t, self.dv0[j] + f * (self.dv1[j] - self.dv0[j])));
            }
        }
        out
    }
}
