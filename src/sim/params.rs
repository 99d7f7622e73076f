//! Data shared with the WGSL kernel (`shaders/scan.wgsl`): `#[repr(C)]` bytemuck twins of
//! its structs (checked against naga's layout in `tests/gpu.rs`), the packing of
//! [`Coeffs`] into them (generated from the one coefficient list), and [`RawRun`] (in [`super::events`]): a crossing record (step index and the values either
//! side) that both the CPU lockstep and the GPU produce and [`RawRun::finish`] turns into
//! event times in f64, with the same [`event_time`] the reference uses.

use bytemuck::{Pod, Zeroable};

use super::events::{EVENT_SLOTS, NONE, RawRun};
use super::{MAX_DISTANCE_TARGETS, SimSettings};
use crate::model::Coeffs;
use crate::model::dynamics::for_each_coeff;
use crate::model::energy::{CycleCoeffs, CycleSums, for_each_cycle_coeff};

/// Declare a `#[repr(C)]` bytemuck struct shared with the WGSL kernels, each field with its
/// WGSL type: the Rust struct, and the WGSL declaration composed into the kernels'
/// source ([`super::gpu::shader`]), come from this one list. `layout()` gives
/// `(field, byte offset)` for the test that compares it with naga's reading of the WGSL.
macro_rules! gpu_struct {
    ($(#[$sdoc:meta])* $name:ident as $wgsl:literal {
        $($(#[$doc:meta])* $f:ident : $t:ty => $wt:expr),* $(,)?
    }) => {
        $(#[$sdoc])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
        pub struct $name {
            $($(#[$doc])* pub $f: $t,)*
        }

        impl $name {
            /// The WGSL struct's name.
            pub const WGSL_NAME: &'static str = $wgsl;

            /// `(field, WGSL type)` in order.
            pub fn wgsl_fields() -> Vec<(&'static str, String)> {
                vec![$((stringify!($f), ($wt).to_string())),*]
            }

            /// `(field, byte offset)` in order.
            pub fn layout() -> Vec<(&'static str, usize)> {
                vec![$((stringify!($f), std::mem::offset_of!($name, $f))),*]
            }
        }
    };
}

gpu_struct! {
    /// WGSL `Settings` (uniform) of the acceleration kernel.
    GpuSettings as "Settings" {
        dt_s: f32 => "f32",
        step_begin: u32 => "u32",
        step_count: u32 => "u32",
        n_cells: u32 => "u32",
        /// Points in the torque table (0: analytic curves only).
        n_table: u32 => "u32",
        /// Always 1.0, opaque to the compiler: keeps the compensated sums from being
        /// simplified away (`(s + y) - s -> y` is legal for inexact floats).
        one: f32 => "f32",
        /// Two motors: motor 1's table, at `table_b_start` in the table binding (after motor
        /// 0's), of `n_table_b` points (0: analytic).
        table_b_start: u32 => "u32",
        n_table_b: u32 => "u32",
        speed_targets_m_s: [f32; 4] => "vec4<f32>",
        dist_targets_m: [f32; 4] => "vec4<f32>",
        /// Speed targets 4 and 5 (the rest 0).
        speed_targets_hi_m_s: [f32; 4] => "vec4<f32>",
    }
}

impl GpuSettings {
    /// `n_table`, `n_table_b`: points of motor 0's and motor 1's tables (held one after the
    /// other in the table binding).
    pub fn new(s: &SimSettings, n_cells: u32, n_table: u32, n_table_b: u32) -> Self {
        let mut st = [0.0f32; 4];
        let mut hi = [0.0f32; 4];
        let mut dt = [0.0f32; 4];
        for (o, v) in st.iter_mut().chain(hi.iter_mut()).zip(&s.speed_targets_m_s) {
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
            n_table,
            one: 1.0,
            table_b_start: n_table,
            n_table_b,
            speed_targets_m_s: st,
            dist_targets_m: dt,
            speed_targets_hi_m_s: hi,
        }
    }
}

/// Generate `$gpu`, the f32 `#[repr(C)]` twin of a coefficient struct `$c` for a WGSL
/// struct named `$wgsl`: every coefficient in list order, then the table scale. The WGSL
/// struct is generated from the same list ([`super::gpu::shader`]).
macro_rules! define_gpu_params {
    ($(#[$sdoc:meta])* $gpu:ident, $c:ident, $wgsl:literal ; $($(#[$doc:meta])* $name:ident),* $(,)?) => {
        $(#[$sdoc])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
        pub struct $gpu {
            $($(#[$doc])* pub $name: f32,)*
            /// Scale of the shared torque table (1 for analytic curves).
            pub table_scale: f32,
            /// Scale of motor 1's table (two motors; 1 for an analytic curve).
            pub b_table_scale: f32,
        }

        impl $gpu {
            /// The WGSL struct's name.
            pub const WGSL_NAME: &'static str = $wgsl;

            /// Pack; each table scale (motor 0's, motor 1's) is `Some` for a table curve.
            pub fn new(c: &$c, [table_scale, b_table_scale]: [Option<f64>; 2]) -> Self {
                let $c { $($name),* } = *c;
                $gpu {
                    $($name: $name as f32,)*
                    table_scale: table_scale.unwrap_or(1.0) as f32,
                    b_table_scale: b_table_scale.unwrap_or(1.0) as f32,
                }
            }

            /// `(field, WGSL type)` in order: all `f32`.
            pub fn wgsl_fields() -> Vec<(&'static str, String)> {
                vec![
                    $((stringify!($name), "f32".to_string()),)*
                    ("table_scale", "f32".to_string()),
                    ("b_table_scale", "f32".to_string()),
                ]
            }

            /// `(field, byte offset)` of every field, in order (the layout test compares it
            /// with naga's reading of the WGSL struct).
            pub fn layout() -> Vec<(&'static str, usize)> {
                vec![
                    $((stringify!($name), std::mem::offset_of!($gpu, $name)),)*
                    ("table_scale", std::mem::offset_of!($gpu, table_scale)),
                    ("b_table_scale", std::mem::offset_of!($gpu, b_table_scale)),
                ]
            }
        }
    };
}
for_each_coeff!(define_gpu_params, GpuParams, Coeffs, "Params");
for_each_cycle_coeff!(define_gpu_params, GpuCycleParams, CycleCoeffs, "CycleParams");

gpu_struct! {
    /// WGSL `CycleSettings` (uniform) of the drive-cycle kernel (`shaders/cycle.wgsl`).
    GpuCycleSettings as "CycleSettings" {
        n_cells: u32 => "u32",
        /// Points in the torque table (0: analytic curves).
        n_table: u32 => "u32",
        interval_begin: u32 => "u32",
        interval_count: u32 => "u32",
        /// 1: the trace's grade, 0: each configuration's own.
        has_grade: u32 => "u32",
        /// Always 1.0 (keeps the compensated sums intact; see [`GpuSettings::one`]).
        one: f32 => "f32",
        /// An efficiency map's grid (binding 5), speeds × torques (0: none).
        n_map_speeds: u32 => "u32",
        n_map_torques: u32 => "u32",
        /// Points of the open-circuit voltage table (binding 6; 0: none).
        n_ocv: u32 => "u32",
        /// Intervals of one cycle (the range run's step k reads interval k mod n_intervals).
        n_intervals: u32 => "u32",
        /// Two motors: motor 1's table, after motor 0's in the table binding (see
        /// [`GpuSettings::table_b_start`]).
        table_b_start: u32 => "u32",
        n_table_b: u32 => "u32",
        /// Two motors: motor 1's map, at `map_b_start` in the map binding (after motor 0's),
        /// speeds × torques (0: none).
        map_b_start: u32 => "u32",
        n_map_b_speeds: u32 => "u32",
        n_map_b_torques: u32 => "u32",
    }
}

gpu_struct! {
    /// WGSL `CycleState`: one configuration's compensated sums (value, compensation), kept on
    /// the device between segments of intervals.
    GpuCycleState as "CycleState" {
        energy_j: f32 => "f32",
        energy_comp: f32 => "f32",
        regen_j: f32 => "f32",
        regen_comp: f32 => "f32",
        missed_s: f32 => "f32",
        missed_comp: f32 => "f32",
        missed: u32 => "u32",
        _pad: u32 => "u32",
        /// Distance driven in each gear (multi-speed gearboxes).
        gear_m: [f32; 4] => "vec4<f32>",
        /// Charge drawn [C] (the energy [J] without a circuit), compensated.
        charge_c: f32 => "f32",
        charge_comp: f32 => "f32",
        /// With a circuit: the highest discharge current [A], the lowest terminal voltage [V]
        /// (0: none seen).
        peak_current_a: f32 => "f32",
        min_voltage_v: f32 => "f32",
        /// The range run: distance driven [m] (compensated), the charge drawn at the start of
        /// the current repetition, the distance at the reserve [m] and whether the run is
        /// over (0 going on, 1 reserve reached, 2 no range).
        dist_m: f32 => "f32",
        dist_comp: f32 => "f32",
        charge_start_c: f32 => "f32",
        range_m: f32 => "f32",
        done: u32 => "u32",
        /// Two motors: traction energy at the wheels [J], in total and on the front axle.
        traction_j: f32 => "f32",
        front_traction_j: f32 => "f32",
        /// The gear state of the last interval (a change of gear spins the rotors).
        prev_gear: u32 => "u32",
    }
}

impl GpuCycleState {
    pub fn sums(&self) -> CycleSums {
        CycleSums {
            energy_j: self.energy_j as f64 - self.energy_comp as f64,
            regen_j: self.regen_j as f64 - self.regen_comp as f64,
            missed_s: self.missed_s as f64 - self.missed_comp as f64,
            missed: self.missed,
            gear_m: self.gear_m.map(|d| d as f64),
            peak_current_a: self.peak_current_a as f64,
            min_voltage_v: self.min_voltage_v as f64,
            traction_j: self.traction_j as f64,
            front_traction_j: self.front_traction_j as f64,
        }
    }

    /// The range run's distance to the reserve [m] (`None`: no range, see
    /// [`crate::sim::cycle::range_to_reserve`]).
    pub fn range(&self) -> Option<f64> {
        (self.done == 1).then_some(self.range_m as f64)
    }
}

gpu_struct! {
    /// WGSL `State`: one configuration's integration state and crossing record.
    GpuState as "State" {
        v_m_s: f32 => "f32",
        s_m: f32 => "f32",
        /// Kahan compensation of `s_m`.
        s_comp_m: f32 => "f32",
        v_peak_m_s: f32 => "f32",
        steps: u32 => "u32",
        pending: u32 => "u32",
        /// Kahan compensation of `v_m_s`.
        v_comp_m_s: f32 => "f32",
        /// Step + 1 of each crossing (0: not reached): speed targets, then distances.
        ev_k: [u32; EVENT_SLOTS] => format!("array<u32, {EVENT_SLOTS}>"),
        /// Value before the crossing (v or s).
        ev_x0: [f32; EVENT_SLOTS] => format!("array<f32, {EVENT_SLOTS}>"),
        /// Value after.
        ev_x1: [f32; EVENT_SLOTS] => format!("array<f32, {EVENT_SLOTS}>"),
        /// Speed before and after each distance crossing.
        dv0: [f32; MAX_DISTANCE_TARGETS] => format!("array<f32, {MAX_DISTANCE_TARGETS}>"),
        dv1: [f32; MAX_DISTANCE_TARGETS] => format!("array<f32, {MAX_DISTANCE_TARGETS}>"),
        /// Gear engaged or being engaged (0 = first).
        gear: u32 => "u32",
        /// Steps of the shift still to go.
        shift_left: u32 => "u32",
        /// Two motors with gearboxes: motor 1's gear and shift (`gear`, `shift_left` are
        /// motor 0's).
        gear_b: u32 => "u32",
        shift_left_b: u32 => "u32",
        /// Step + 1 of the first upshift; 0: none.
        shift_k: u32 => "u32",
        /// Speed at the first upshift.
        shift_v_m_s: f32 => "f32",
    }
}

/// `GpuGearParams` from the list of gear-dependent coefficients (fields of [`Coeffs`] that
/// differ between the gears of one configuration): the Rust struct, its packing from a
/// [`super::gearbox::Gearbox`], the WGSL struct and the shader's `in_gear`
/// ([`super::gpu::shader`]) all follow the list.
macro_rules! gear_params {
    ($($name:ident),* $(,)?) => {
        gpu_struct! {
            /// WGSL `GearParams`: a multi-speed configuration's gear-dependent coefficients,
            /// gear g in component g (the rest are its `Params`, those of first gear), in f32.
            GpuGearParams as "GearParams" {
                n: u32 => "u32",
                shift_steps: u32 => "u32",
                /// `1 / (m2 + m3)`: the rotor decoupled while shifting.
                inv_mass_neutral: f32 => "f32",
                _pad: u32 => "u32",
                $($name: [f32; 4] => "vec4<f32>",)*
                /// Two motors with gearboxes (`in_gears2`; `n`, `shift_steps` and the list's
                /// `speed_factor`, `friction_force_n` are motor 0's): motor 1's gears and
                /// shift steps, the mass without rotors `m2 + m3` [kg], `s beta` of the slip
                /// masses ([`crate::model::dynamics::slip_beta`]), the speed limiter [m/s]
                /// (1e30 for none), and per gear each motor's rotor mass `J k²` [kg] and own
                /// speed cap `w_max / k` [m/s], and motor 1's `k_b` and friction force.
                n_b: u32 => "u32",
                shift_steps_b: u32 => "u32",
                m_rest_kg: f32 => "f32",
                s_beta_kg: f32 => "f32",
                v_limit_m_s: f32 => "f32",
                _pad1: u32 => "u32",
                _pad2: u32 => "u32",
                _pad3: u32 => "u32",
                m1_a_kg: [f32; 4] => "vec4<f32>",
                cap_a_m_s: [f32; 4] => "vec4<f32>",
                b_speed_factor_g: [f32; 4] => "vec4<f32>",
                b_friction_force_g_n: [f32; 4] => "vec4<f32>",
                m1_b_kg: [f32; 4] => "vec4<f32>",
                cap_b_m_s: [f32; 4] => "vec4<f32>",
            }
        }

        impl GpuGearParams {
            /// The gear-dependent coefficients, in order.
            pub const GEAR_COEFFS: &'static [&'static str] = &[$(stringify!($name)),*];

            pub fn new(g: &super::gearbox::Gearbox) -> Self {
                GpuGearParams {
                    n: g.n as u32,
                    shift_steps: g.shift_steps,
                    inv_mass_neutral: g.neutral[0].inv_mass_1_kg as f32,
                    _pad: 0,
                    $($name: std::array::from_fn(|k| g.gear[k.min(g.n - 1)].$name as f32),)*
                    ..Zeroable::zeroed()
                }
            }

            /// A two-motor configuration's gearboxes (either may have one gear).
            pub fn new_two(cfg: &crate::model::Config, dt: f64) -> Self {
                let b = cfg.second().expect("two motors");
                let [na, nb] = cfg.motor_gears();
                let a_in = |g: usize| cfg.in_gears(g.min(na - 1), 0);
                let b_in = |g: usize| cfg.in_gears(0, g.min(nb - 1));
                let gear: Vec<crate::model::Coeffs> = (0..4).map(|g| a_in(g).coeffs()).collect();
                let steps = |t: f64| (t / dt).round() as u32;
                let a_cap = |c: &crate::model::Config| c.curve.max_speed_rad_s() / c.speed_factor();
                let b_of = |c: &crate::model::Config| c.second().cloned().expect("two motors");
                GpuGearParams {
                    n: na as u32,
                    shift_steps: steps(cfg.shift_time_s),
                    inv_mass_neutral: 0.0,
                    _pad: 0,
                    $($name: std::array::from_fn(|k| gear[k].$name as f32),)*
                    n_b: nb as u32,
                    shift_steps_b: steps(b.shift_time_s),
                    m_rest_kg: (cfg.m2_kg + cfg.m3_kg) as f32,
                    s_beta_kg: crate::model::dynamics::slip_beta(cfg) as f32,
                    v_limit_m_s: cfg.speed_limit_m_s.unwrap_or(1e30) as f32,
                    _pad1: 0,
                    _pad2: 0,
                    _pad3: 0,
                    m1_a_kg: std::array::from_fn(|g| {
                        let c = a_in(g);
                        (c.rotor_inertia_kg_m2 * c.speed_factor() * c.speed_factor()) as f32
                    }),
                    cap_a_m_s: std::array::from_fn(|g| a_cap(&a_in(g)) as f32),
                    b_speed_factor_g: std::array::from_fn(|g| b_of(&b_in(g)).speed_factor(cfg.wheel_diameter_m) as f32),
                    b_friction_force_g_n: std::array::from_fn(|g| {
                        let m = b_of(&b_in(g));
                        (m.friction_torque_nm * m.speed_factor(cfg.wheel_diameter_m)) as f32
                    }),
                    m1_b_kg: std::array::from_fn(|g| b_of(&b_in(g)).m1_kg as f32),
                    cap_b_m_s: std::array::from_fn(|g| {
                        let m = b_of(&b_in(g));
                        (m.curve.max_speed_rad_s() / m.speed_factor(cfg.wheel_diameter_m)) as f32
                    }),
                }
            }
        }
    };
}
gear_params!(speed_factor, friction_force_n, inv_mass_1_kg, v_cap_m_s, traction_a_n, traction_b);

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
