//! A run's events: the crossing record every simulator keeps ([`RawRun`], [`cross`], the
//! slots and their "not reached" values), the one rule that turns a crossing into an event
//! time ([`event_time`]), and the finished result ([`Outcome`]). A leaf: the simulators and
//! the GPU structs all read it.

use super::{EventMode, MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, SimSettings};

/// Events and end state of one run. An event not reached within `t_end` reads as `None`.
///
/// Stored compactly: inside, an event not reached is NaN, and the accessors give it as
/// `None` (120 bytes rather than the 192 of `Option`s; the result of a 512 × 512 grid is
/// 31 MB rather than 50 MB, under glibc's mapping threshold, so that a scan's chunks and
/// a benchmark's repetitions reuse its pages instead of faulting in fresh ones).
#[derive(Clone, Copy)]
pub struct Outcome {
    speed_event_s: [f64; MAX_SPEED_TARGETS],
    /// Time and speed at each distance target.
    distance_event: [[f64; 2]; MAX_DISTANCE_TARGETS],
    /// Speed at the last simulated step (at `t_end` unless stopped early) [m/s].
    pub v_end_m_s: f64,
    pub s_end_m: f64,
    pub v_peak_m_s: f64,
    pub steps_run: u32,
    shift_speed_m_s: f64,
}

/// `None` as NaN inside an [`Outcome`].
#[inline(always)]
fn stored(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

/// NaN inside an [`Outcome`] as `None`.
#[inline(always)]
fn read(x: f64) -> Option<f64> {
    (!x.is_nan()).then_some(x)
}

impl Outcome {
    /// A run's end state, no event reached.
    pub fn new(v_end_m_s: f64, s_end_m: f64, v_peak_m_s: f64, steps_run: u32) -> Self {
        Outcome {
            speed_event_s: [f64::NAN; MAX_SPEED_TARGETS],
            distance_event: [[f64::NAN; 2]; MAX_DISTANCE_TARGETS],
            v_end_m_s,
            s_end_m,
            v_peak_m_s,
            steps_run,
            shift_speed_m_s: f64::NAN,
        }
    }

    /// Time at speed target `j` [s].
    #[inline]
    pub fn speed_event_s(&self, j: usize) -> Option<f64> {
        read(self.speed_event_s[j])
    }

    /// Times at every speed target [s].
    pub fn speed_events_s(&self) -> [Option<f64>; MAX_SPEED_TARGETS] {
        self.speed_event_s.map(read)
    }

    /// Time [s] and speed [m/s] at distance target `j`.
    #[inline]
    pub fn distance_event(&self, j: usize) -> Option<(f64, f64)> {
        let [t, v] = self.distance_event[j];
        read(t).map(|t| (t, v))
    }

    /// Time and speed at every distance target.
    pub fn distance_events(&self) -> [Option<(f64, f64)>; MAX_DISTANCE_TARGETS] {
        std::array::from_fn(|j| self.distance_event(j))
    }

    /// Speed at the first upshift [m/s] (`None`: one gear, or no shift).
    #[inline]
    pub fn shift_speed_m_s(&self) -> Option<f64> {
        read(self.shift_speed_m_s)
    }

    pub fn set_speed_event_s(&mut self, j: usize, t_s: Option<f64>) {
        self.speed_event_s[j] = stored(t_s);
    }

    pub fn set_distance_event(&mut self, j: usize, e: Option<(f64, f64)>) {
        self.distance_event[j] = e.map_or([f64::NAN; 2], |(t, v)| [t, v]);
    }

    pub fn set_shift_speed_m_s(&mut self, v_m_s: Option<f64>) {
        self.shift_speed_m_s = stored(v_m_s);
    }
}

/// Equal as the `Option`s read (an event not reached equals one not reached).
impl PartialEq for Outcome {
    fn eq(&self, o: &Self) -> bool {
        self.speed_events_s() == o.speed_events_s()
            && self.distance_events() == o.distance_events()
            && self.v_end_m_s == o.v_end_m_s
            && self.s_end_m == o.s_end_m
            && self.v_peak_m_s == o.v_peak_m_s
            && self.steps_run == o.steps_run
            && self.shift_speed_m_s() == o.shift_speed_m_s()
    }
}

impl std::fmt::Debug for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Outcome")
            .field("speed_event_s", &self.speed_events_s())
            .field("distance_event", &self.distance_events())
            .field("v_end_m_s", &self.v_end_m_s)
            .field("s_end_m", &self.s_end_m)
            .field("v_peak_m_s", &self.v_peak_m_s)
            .field("steps_run", &self.steps_run)
            .field("shift_speed_m_s", &self.shift_speed_m_s())
            .finish()
    }
}

/// Time of an event whose crossing happened in step `k` (value `x0` at `t_k`, `x1` at
/// `t_{k+1}`), and the fraction of the step at which it happened: linear interpolation, or
/// `t_{k+1}` (fraction 1) in sample mode. Shared by every simulator, so all finish events
/// with the same f64 arithmetic.
#[inline]
pub fn event_time(sample: bool, dt: f64, k: u32, x0: f64, x1: f64, target: f64) -> (f64, f64) {
    if sample {
        ((k + 1) as f64 * dt, 1.0)
    } else {
        let f = (target - x0) / (x1 - x0);
        (k as f64 * dt + dt * f, f)
    }
}

/// "Not reached" in a crossing record.
pub const NONE: u32 = u32::MAX;

/// Event slots: speed targets `0..MAX_SPEED_TARGETS`, distances after them.
pub const EVENT_SLOTS: usize = MAX_SPEED_TARGETS + MAX_DISTANCE_TARGETS;

/// "Not reached" in the step slot of a crossing record kept in f64 (the lockstep's lanes and
/// the reference keep their records this way; [`RawRun`] holds the step as a `u32`).
pub const NOT_REACHED: f64 = -1.0;

/// The one event-crossing rule of the CPU simulators: the first step `step` whose value
/// after it, `after`, reaches `goal` records the step and the values either side (`before`,
/// `after`), once. Branch-free, so that the lockstep's lane loop vectorises; returns whether
/// this step crossed. The WGSL kernel's twin is `advance` in `shaders/scan.wgsl`.
#[inline(always)]
pub fn cross(slot: (&mut f64, &mut f64, &mut f64), step: f64, before: f64, after: f64, goal: f64) -> bool {
    let (k, x0, x1) = slot;
    let hit = *k == NOT_REACHED && after >= goal;
    *k = if hit { step } else { *k };
    *x0 = if hit { before } else { *x0 };
    *x1 = if hit { after } else { *x1 };
    hit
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
        let mut out = Outcome::new(self.v_end_m_s, self.s_end_m, self.v_peak_m_s, self.steps);
        out.set_shift_speed_m_s(self.shift_v);
        for (j, target) in s.speed_targets_m_s.iter().enumerate().take(MAX_SPEED_TARGETS) {
            if self.ev_k[j] != NONE {
                let t = event_time(sample, s.dt_s, self.ev_k[j], self.ev_x0[j], self.ev_x1[j], *target).0;
                out.set_speed_event_s(j, Some(t));
            }
        }
        for (j, d) in s.distance_targets_m.iter().enumerate().take(MAX_DISTANCE_TARGETS) {
            let e = MAX_SPEED_TARGETS + j;
            if self.ev_k[e] != NONE {
                let (t, f) = event_time(sample, s.dt_s, self.ev_k[e], self.ev_x0[e], self.ev_x1[e], *d);
                out.set_distance_event(j, Some((t, self.dv0[j] + f * (self.dv1[j] - self.dv0[j]))));
            }
        }
        out
    }
}
