//! Simulators: the scalar f64 reference ([`reference`]), the CPU lockstep over blocks of
//! configurations ([`cpu`]) and the WGSL kernel on a wgpu adapter ([`gpu`]). [`select`] is
//! the one place a backend is chosen.

pub mod cpu;
pub mod cycle;
pub mod events;
pub mod gearbox;
pub mod gpu;
pub mod params;
pub mod reference;
pub mod select;
pub mod simd;
pub mod soa;
pub mod vector;

use serde::{Deserialize, Serialize};

pub use events::Outcome;
pub use reference::{TracePoint, simulate, simulate_trace};

/// Most speed targets a simulation tracks: t100, three a scan names, and the 80 and
/// 120 km/h of the elasticity `t80_120_s`.
pub const MAX_SPEED_TARGETS: usize = 6;
/// Most drive cycles a scan evaluates.
pub const MAX_CYCLES: usize = 4;
/// Most distance targets (the quarter mile plus one a scan names).
pub const MAX_DISTANCE_TARGETS: usize = 2;

/// Time-stepping scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Explicit Euler, both states advanced with the derivatives at step k (Simulink ode1).
    Euler,
    /// Classical RK4 on the `(s, v)` system.
    Rk4,
}

/// How an event's time is taken inside the step where it happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventMode {
    /// Linear interpolation between `t_k` and `t_{k+1}` (default; continuous objectives).
    Interpolate,
    /// `t_{k+1}`, as MATLAB's `find(v >= …, 1)` gives (paper fidelity only).
    Sample,
}

/// Resolved simulation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    pub integrator: Integrator,
    pub dt_s: f64,
    pub t_end_s: f64,
    pub events: EventMode,
    /// Speed targets [m/s]; index 0 is 100 km/h (t100).
    pub speed_targets_m_s: Vec<f64>,
    /// Distance targets [m]; index 0 is the quarter mile.
    pub distance_targets_m: Vec<f64>,
}

impl SimSettings {
    /// Number of steps, `round(t_end / dt)`; `t_k = k · dt`.
    pub fn n_steps(&self) -> u32 {
        (self.t_end_s / self.dt_s).round() as u32
    }

    /// Paper defaults: Euler, 0.01 s, interpolated events, t100 and the quarter mile.
    pub fn paper(t_end_s: f64) -> Self {
        SimSettings {
            integrator: Integrator::Euler,
            dt_s: 0.01,
            t_end_s,
            events: EventMode::Interpolate,
            speed_targets_m_s: vec![crate::model::V100_M_S],
            distance_targets_m: vec![crate::model::QUARTER_MILE_M],
        }
    }
}

/// When a simulation may stop before `t_end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopRule {
    /// Always run to `t_end` (needed for `v_end`, `s_end`, `v_peak`).
    RunToEnd,
    /// Stop once every event is reached.
    AllEvents,
}
