//! `drivespace bench`: the reference workload on every backend the choice allows.
//!
//! Mini coupling rules (w_max 1200 rad/s, zone ratio 3, m_base 1450 kg, f0 0.01), Euler at
//! 0.01 s, grid i ∈ [4, 16] × M_max ∈ [150, 700] Nm, 512 × 512 cells, 2000 steps per cell,
//! every cell running all steps (no early exit). Throughput is configuration-steps per
//! second of the integration alone (the per-cell setup is timed apart).

use std::time::Instant;

use crate::error::Result;
use crate::model::params::ParamPath;
use crate::model::{Coeffs, Config, Curve, Design};
use crate::scan::Scan;
use crate::sim::select::Backend;
use crate::sim::{SimSettings, StopRule, cpu};

/// One backend's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchFigure {
    pub backend: String,
    pub detail: String,
    pub configs: usize,
    pub steps: u32,
    pub wall_s: f64,
    pub config_steps_per_s: f64,
    /// On a GPU backend: the median of the runs' time in dispatch segments (submit to
    /// completion, without the host's packing, uploads and readbacks), and the throughput
    /// over it — the kernel's own rate, which the wall time hides where the device is fast.
    pub kernel_s: Option<f64>,
    pub kernel_config_steps_per_s: Option<f64>,
}

/// Host memory a benchmark cell needs: its configuration, coefficients, outcome, and the
/// GPU backend's packed parameters and crossing record.
pub fn bytes_per_cell() -> usize {
    std::mem::size_of::<Config>()
        + std::mem::size_of::<Coeffs>()
        + std::mem::size_of::<crate::sim::Outcome>()
        + std::mem::size_of::<crate::sim::params::GpuParams>()
        + std::mem::size_of::<crate::sim::events::RawRun>()
        + 2 * std::mem::size_of::<crate::sim::params::GpuState>()
}

/// Refuse a workload of `cells` that would not fit in memory (80 % of what is available),
/// before anything is allocated.
pub fn check_memory(cells: usize) -> Result<()> {
    let need = cells as u64 * bytes_per_cell() as u64;
    if let Some(avail) = crate::scan::evaluate::available_memory_bytes()
        && need > avail / 10 * 8
    {
        return Err(crate::Error::TooLarge(format!(
            "bench: {cells} cells need about {:.1} GiB of memory, more than the {:.1} GiB available; use fewer --points",
            need as f64 / (1u64 << 30) as f64,
            avail as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}

/// The reference workload's configurations.
pub fn reference_configs(nominal: &Design, n_i: usize, n_m: usize) -> Vec<Config> {
    let mut out = Vec::with_capacity(n_i * n_m);
    for a in 0..n_m {
        let m = 150.0 + (700.0 - 150.0) * a as f64 / (n_m - 1) as f64;
        for b in 0..n_i {
            let i = 4.0 + (16.0 - 4.0) * b as f64 / (n_i - 1) as f64;
            let mut d = nominal.clone();
            d.set(ParamPath::GearRatio, i);
            d.set(ParamPath::MaxTorque, m);
            out.push(d.resolve().expect("reference grid resolves"));
        }
    }
    out
}

/// The reference settings: Euler 0.01 s, 2000 steps, t100 and the quarter mile.
pub fn reference_settings(steps: u32) -> SimSettings {
    SimSettings::paper(steps as f64 * 0.01)
}

fn figure(backend: &str, detail: String, configs: usize, steps: u32, wall_s: f64) -> BenchFigure {
    BenchFigure {
        backend: backend.into(),
        detail,
        configs,
        steps,
        wall_s,
        config_steps_per_s: configs as f64 * steps as f64 / wall_s,
        kernel_s: None,
        kernel_config_steps_per_s: None,
    }
}

impl BenchFigure {
    /// The figure with the kernel's share: `dispatch_s` per run (their median is kept).
    fn with_dispatch(mut self, mut dispatch_s: Vec<f64>) -> BenchFigure {
        if dispatch_s.is_empty() {
            return self;
        }
        dispatch_s.sort_by(f64::total_cmp);
        let k = dispatch_s[dispatch_s.len() / 2];
        self.kernel_s = Some(k);
        self.kernel_config_steps_per_s = (k > 0.0).then(|| self.configs as f64 * self.steps as f64 / k);
        self
    }
}

/// The median wall time of `reps` runs of `run` on `backend`, and on a GPU backend each
/// run's time in dispatch segments (empty on the CPU); the first error stops the runs.
fn timed_runs<T>(backend: &Backend, reps: usize, mut run: impl FnMut() -> Result<T>) -> Result<(f64, Vec<f64>)> {
    let gpu = match backend {
        Backend::Gpu(g) => Some(g),
        _ => None,
    };
    let (mut err, mut dispatch) = (None, Vec::new());
    let wall = median_time(reps, || {
        if err.is_some() {
            return;
        }
        let d0 = gpu.map(|g| g.dispatch_seconds());
        match run() {
            Ok(r) => {
                std::hint::black_box(r);
            }
            Err(e) => err = Some(e),
        }
        if let (Some(g), Some(d0)) = (gpu, d0) {
            dispatch.push(g.dispatch_seconds() - d0);
        }
    });
    match err {
        Some(e) => Err(e),
        None => Ok((wall, dispatch)),
    }
}

/// Median wall time of `reps` runs of `f`.
pub fn median_time(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The figure of one backend on the reference workload built from `scan`'s nominal, run
/// through [`Backend::run`] as a scan runs it (a GPU backend gets one warm-up run first:
/// pipeline caches, first touch of buffers).
pub fn bench_backend(backend: &Backend, scan: &Scan, n: usize, steps: u32, reps: usize) -> Result<BenchFigure> {
    let configs = reference_configs(&scan.nominal, n, n);
    debug_assert!(configs.iter().all(|c| matches!(c.curve, Curve::Zones(_))));
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let st = reference_settings(steps);
    let none = |_: u64| {};
    if matches!(backend, Backend::Gpu(_)) {
        backend.run(&configs, &coeffs, &st, StopRule::RunToEnd, &none)?;
    }
    let (wall, dispatch) =
        timed_runs(backend, reps, || backend.run(&configs, &coeffs, &st, StopRule::RunToEnd, &none))?;
    Ok(figure(backend.name(), backend.kernel(), configs.len(), steps, wall).with_dispatch(dispatch))
}

/// The scalar baseline: the per-configuration reference loop over the first `cells`
/// configurations of the reference workload.
pub fn bench_scalar(scan: &Scan, n: usize, steps: u32, reps: usize, cells: usize) -> BenchFigure {
    let configs = reference_configs(&scan.nominal, n, n);
    let sub = &configs[..cells.min(configs.len())];
    let st = reference_settings(steps);
    let wall = median_time(reps, || {
        std::hint::black_box(cpu::run_scalar(sub, &st, StopRule::RunToEnd, &|_| {}));
    });
    let threads = rayon::current_num_threads();
    figure("scalar", format!("per-configuration loop f64, {threads} threads"), sub.len(), steps, wall)
}

/// The cycle workload: the reference grid's configurations over WLTC class 3b (1800
/// intervals) through [`Backend::run_cycle`]. Throughput is configuration-intervals per
/// second.
pub fn bench_cycle(backend: &Backend, scan: &Scan, n: usize, reps: usize) -> Result<BenchFigure> {
    let configs = reference_configs(&scan.nominal, n, n);
    let cc: Vec<crate::model::energy::CycleCoeffs> =
        configs.iter().map(crate::model::energy::CycleCoeffs::new).collect();
    let trace = crate::model::trace::Trace::built_in("wltc3b").expect("built in");
    let iv = trace.intervals();
    let none = |_: u64| {};
    if matches!(backend, Backend::Gpu(_)) {
        backend.run_cycle(&configs, &cc, &iv, false, &none)?;
    }
    let (wall, dispatch) = timed_runs(backend, reps, || backend.run_cycle(&configs, &cc, &iv, false, &none))?;
    let fig = figure(&format!("{}-cycle", backend.name()), backend.kernel(), configs.len(), iv.len() as u32, wall);
    Ok(fig.with_dispatch(dispatch))
}

/// The scan file of the reference workload (the Mini grid).
const REFERENCE_SCAN: &str = include_str!("../scans/mini-cooper-se.toml");

/// Check `bench`'s workload: at least 2 points and 1 step and 1 repetition, a grid no larger
/// than a scan's, and memory for it.
pub fn check_workload(points: usize, steps: u32, reps: usize) -> Result<()> {
    use crate::error::Error;
    if points < 2 || steps == 0 {
        return Err(Error::Argument {
            arg: "--points/--steps".into(),
            message: "need at least 2 points and 1 step".into(),
        });
    }
    if reps == 0 {
        return Err(Error::Argument { arg: "--reps 0".into(), message: "need at least 1 repetition".into() });
    }
    let cells = points.checked_mul(points).filter(|&c| c <= crate::scan::validate::grid::MAX_CELLS);
    let Some(cells) = cells else {
        return Err(Error::TooLarge(format!(
            "--points {points}: {points} x {points} cells is more than the {} a grid may have",
            crate::scan::validate::grid::MAX_CELLS
        )));
    };
    check_memory(cells)
}

/// The reference workloads on each backend: acceleration, the scalar loop beside the f64
/// lockstep, and the WLTC 3b cycle.
pub fn run_reference(backends: &[Backend], points: usize, steps: u32, reps: usize) -> Result<Vec<BenchFigure>> {
    let scan = Scan::from_text(std::path::Path::new("scans/mini-cooper-se.toml (embedded)"), REFERENCE_SCAN, &[])?;
    let mut figs = Vec::new();
    for backend in backends {
        figs.push(bench_backend(backend, &scan, points, steps, reps)?);
        if matches!(backend, Backend::Cpu) {
            figs.push(bench_scalar(&scan, points, steps, reps, 32768));
        }
        figs.push(bench_cycle(backend, &scan, points, reps)?);
    }
    Ok(figs)
}

/// `bench --json`: each figure under its backend's name.
pub fn figures_json(figs: &[BenchFigure]) -> serde_json::Value {
    let o: serde_json::Map<String, serde_json::Value> = figs
        .iter()
        .map(|f| {
            let mut v = serde_json::json!({
                "config_steps_per_s": f.config_steps_per_s,
                "wall_s": f.wall_s,
                "configs": f.configs,
                "steps": f.steps,
                "detail": f.detail,
            });
            if let (Some(k), Some(r)) = (f.kernel_s, f.kernel_config_steps_per_s) {
                v["kernel_s"] = k.into();
                v["kernel_config_steps_per_s"] = r.into();
            }
            (f.backend.clone(), v)
        })
        .collect();
    serde_json::Value::Object(o)
}

/// `bench`'s table: one line per figure (and the kernel's own rate where measured).
pub fn figures_text(figs: &[BenchFigure], points: usize, steps: u32, reps: usize) -> String {
    use std::fmt::Write as _;
    let mut t = format!(
        "reference workload: {points} x {points} cells, {steps} Euler steps each, no early exit (median of {reps}); cycle workload: the same cells over WLTC 3b (1800 intervals)\n"
    );
    for f in figs {
        let unit = if f.backend.ends_with("-cycle") { "config-intervals/s" } else { "config-steps/s" };
        let _ = writeln!(
            t,
            "  {:<10} {:>10.3e} {unit:<18}  {:>8.3} s for {} configs  [{}]",
            f.backend, f.config_steps_per_s, f.wall_s, f.configs, f.detail
        );
        if let (Some(k), Some(r)) = (f.kernel_s, f.kernel_config_steps_per_s) {
            let _ =
                writeln!(t, "  {:<10} {r:>10.3e} {unit:<18}  {k:>8.3} s in dispatches alone (the kernel's rate)", "");
        }
    }
    t
}
