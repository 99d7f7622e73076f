//! The one place a backend is chosen (`--backend auto|gpu|cpu`, `--adapter SUBSTRING` on
//! the command line), for a scan and for `bench` alike, and the uniform way to run a batch
//! of configurations on it.
//!
//! `cpu-f32` runs the f32 lockstep (the GPU kernel's arithmetic and compensated sums, on the
//! CPU's vectors) where its lean kernels cover the run, and the f64 lockstep elsewhere.
//!
//! `auto` takes a hardware GPU adapter when one exists. A software adapter (Mesa's
//! lavapipe, a CPU rasteriser) is not taken by `auto`: it competes for the same cores as the
//! CPU lockstep, which is faster on this kind of machine and integrates in f64 (see
//! BENCHMARKS.md); `--backend gpu` (or `--adapter llvmpipe`) runs the shader on it. On a
//! Linux machine without a GPU device node `auto` does not look for adapters at all
//! ([`super::gpu::hardware_gpu_possible`]): every one it could find would be a software one.

use super::soa::fits_f32;
use std::sync::Arc;

use rayon::prelude::*;

use super::cpu;
use super::gearbox::Gearbox;
use super::gpu::{AdapterSummary, GpuBatch, GpuContext};
use super::params::GpuCycleParams;
use super::params::{GpuGearParams, GpuParams};
use super::{Outcome, SimSettings, StopRule};
use crate::error::{Error, Result};
use crate::model::dynamics::all_simple;
use crate::model::energy::{CycleCoeffs, CycleSums};
use crate::model::lossmap::LossMap;
use crate::model::trace::Interval;
use crate::model::{Coeffs, Config, Curve, TorqueTable};

/// What the user asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU if there is one, else the CPU lockstep.
    Auto,
    /// A wgpu adapter (hardware or software); an error if there is none.
    Gpu,
    /// The CPU lockstep (f64).
    Cpu,
    /// The CPU lockstep in f32 with compensated sums where its kernels reach, f64 elsewhere.
    CpuF32,
}

/// What the backends are chosen for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// One backend to run a scan on: `auto` skips software adapters.
    Scan,
    /// Every backend the choice allows, to measure each: `auto` takes any adapter (a
    /// software one too) and the CPU lockstep.
    Bench,
}

/// A backend ready to run. The GPU context is shared (`Arc`), so one device serves every
/// run that holds it.
#[derive(Clone)]
pub enum Backend {
    Gpu(Arc<GpuContext>),
    Cpu,
    /// f32 on the CPU where the lean kernels cover a run (Euler, one motor and one speed,
    /// no wind, limits or launch ramp; drive cycles without grade, map or circuit), the f64
    /// lockstep elsewhere.
    CpuF32,
}

impl Backend {
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Gpu(_) => "gpu",
            Backend::Cpu => "cpu",
            Backend::CpuF32 => "cpu-f32",
        }
    }

    pub fn adapter(&self) -> Option<&AdapterSummary> {
        match self {
            Backend::Gpu(g) => Some(&g.info),
            Backend::Cpu | Backend::CpuF32 => None,
        }
    }

    /// One line describing it, for humans.
    /// The precision a backend computes in, as a part records it: `f32` (the GPU kernels,
    /// and `cpu-f32` wherever its kernels cover a run) or `f64`.
    pub fn precision(&self) -> &'static str {
        match self {
            Backend::Gpu(_) | Backend::CpuF32 => "f32",
            Backend::Cpu => "f64",
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Backend::Gpu(g) => format!("gpu: {} ({}, {}), f32", g.info.name, g.info.backend, g.info.device_type),
            Backend::Cpu => format!("cpu: {}", self.kernel()),
            Backend::CpuF32 => format!("cpu-f32: {}; f64 for the runs it does not cover", self.kernel()),
        }
    }

    /// What runs the integration, as `bench` reports it.
    pub fn kernel(&self) -> String {
        match self {
            Backend::Gpu(g) => format!("WGSL f32 on {} ({}, {})", g.info.name, g.info.backend, g.info.device_type),
            Backend::Cpu => format!(
                "lockstep f64, explicit {}-lane vectors, {}, {} threads",
                cpu::vector_lanes()[0],
                cpu::simd_level(),
                rayon::current_num_threads()
            ),
            Backend::CpuF32 => format!(
                "lockstep f32 with compensated sums, explicit {}-lane vectors, {}, {} threads",
                cpu::vector_lanes()[1],
                cpu::simd_level(),
                rayon::current_num_threads()
            ),
        }
    }

    /// Integrate `configs` (with their precomputed `coeffs`). A table curve must be the
    /// same table for every configuration (only its scale may vary), as in a scan.
    pub fn run(
        &self,
        configs: &[Config],
        coeffs: &[Coeffs],
        s: &SimSettings,
        stop: StopRule,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<Outcome>> {
        let [table, table_b] = tables_of(configs);
        // Multi-speed gearboxes: each configuration's coefficients in every gear (gear 0's are
        // `coeffs`); none for single-speed drives.
        let two_gears = configs.first().is_some_and(Config::has_two_motor_gearbox);
        let gearboxes: Vec<Gearbox> = if !two_gears && configs.first().is_some_and(|c| c.gears() > 1) {
            configs.par_iter().map(|c| Gearbox::new(c, s.dt_s)).collect()
        } else {
            Vec::new()
        };
        match self {
            Backend::CpuF32
                if table.is_none()
                    && table_b.is_none()
                    && gearboxes.is_empty()
                    && !two_gears
                    && cpu::lean_f32_settings(coeffs, s) =>
            {
                match cpu::run_lockstep_f32(coeffs, s, stop, progress) {
                    cpu::F32Run::Ran(out) => Ok(out),
                    cpu::F32Run::NotLean => Backend::Cpu.run(configs, coeffs, s, stop, progress),
                    cpu::F32Run::Unfit => Err(unfit_coeff(coeffs, cpu::LEAN_COEFFS, |k| k.named_values())),
                }
            }
            Backend::CpuF32 => Backend::Cpu.run(configs, coeffs, s, stop, progress),
            // A table on either motor: the reference, configuration by configuration (its
            // interpolation search does not vectorise).
            // Likewise two motors with a gearbox (each motor's own shift state).
            Backend::Cpu => Ok(if configs.first().is_some_and(|c| c.has_table() || c.has_two_motor_gearbox()) {
                cpu::run_scalar(configs, s, stop, progress)
            } else if gearboxes.is_empty() {
                cpu::run_lockstep(coeffs, s, stop, progress)
            } else {
                cpu::run_lockstep_gears(&gearboxes, s, stop, progress)
            }),
            Backend::Gpu(g) => {
                let first_unfit = |c: usize| match gearboxes.get(c) {
                    Some(gb) => first_unfit_of(gb.gear[..gb.n].iter().flat_map(|k| k.named_values())),
                    None => first_unfit_of(coeffs[c].named_values()),
                };
                // One pass packs each cell and checks it (f32's range; lean), while its
                // coefficients are in cache: three passes over the grid's coefficients were a
                // tenth of a short run on lavapipe. The first cell that does not fit is named
                // by the full check, run only then.
                let (params, flags): (Vec<GpuParams>, Vec<u8>) = configs
                    .par_iter()
                    .zip(coeffs)
                    .enumerate()
                    .map(|(c, (cfg, k))| {
                        let unfit = unfit_cell(c, cfg, &first_unfit).is_some();
                        (GpuParams::new(k, table_scales(cfg)), unfit as u8 | (!k.is_simple() as u8) << 1)
                    })
                    .unzip();
                if flags.par_iter().any(|f| f & 1 != 0) {
                    check_f32(configs, first_unfit, [None, None])?;
                }
                check_tables_f32([table.as_deref(), table_b.as_deref()])?;
                let gears: Vec<GpuGearParams> = if two_gears {
                    configs.par_iter().map(|c| GpuGearParams::new_two(c, s.dt_s)).collect()
                } else {
                    gearboxes.iter().map(GpuGearParams::new).collect()
                };
                // Two motors with gearboxes take the general body (as the reference does).
                let simple = if two_gears {
                    false
                } else if gearboxes.is_empty() {
                    flags.par_iter().all(|f| f & 2 == 0)
                } else {
                    gearboxes.iter().all(|g| all_simple(&g.gear[..g.n]))
                };
                let points = table_points(table.as_deref());
                let points_b = table_points(table_b.as_deref());
                let two = coeffs.first().is_some_and(Coeffs::two_motors);
                let batch =
                    GpuBatch { params: &params, gears: &gears, table: &points, table_b: &points_b, simple, two };
                g.run(batch, s, stop, progress)
            }
        }
    }
}

impl Backend {
    /// Every configuration over a drive cycle's intervals (shared by all): the battery
    /// energy, regeneration and missed time per configuration.
    pub fn run_cycle(
        &self,
        configs: &[Config],
        coeffs: &[CycleCoeffs],
        intervals: &[Interval],
        has_grade: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<CycleSums>> {
        match self {
            Backend::Cpu => Ok(super::cycle::run_cycle(configs, coeffs, intervals, has_grade, progress)),
            Backend::CpuF32 if super::cycle::lean_f32(configs, coeffs, has_grade) => {
                match super::cycle::run_cycle_lockstep_f32(coeffs, intervals, progress) {
                    Some(out) => Ok(out),
                    None => Err(unfit_coeff(coeffs, super::cycle::LEAN_COEFFS, |k| k.named_values())),
                }
            }
            Backend::CpuF32 => Backend::Cpu.run_cycle(configs, coeffs, intervals, has_grade, progress),
            Backend::Gpu(g) => {
                let k = GpuCycleInputs::new(configs, coeffs)?;
                g.run_cycle(&k.params, &k.run(has_grade), intervals, progress)
            }
        }
    }

    /// The range run of every configuration over a cycle (see
    /// [`super::cycle::range_to_reserve`]): the distance to the reserve [m], `None` where
    /// there is none (every configuration, where none has a usable energy).
    pub fn run_range(
        &self,
        configs: &[Config],
        coeffs: &[CycleCoeffs],
        intervals: &[Interval],
        has_grade: bool,
    ) -> Result<Vec<Option<f64>>> {
        if configs.iter().all(|c| c.energy.usable_j.is_none()) {
            return Ok(vec![None; configs.len()]);
        }
        match self {
            // The range run stays f64 on both CPU backends.
            Backend::Cpu | Backend::CpuF32 => Ok(super::cycle::run_range(configs, coeffs, intervals, has_grade)),
            Backend::Gpu(g) => {
                let k = GpuCycleInputs::new(configs, coeffs)?;
                let mut r = g.run_range(&k.params, &k.run(has_grade), intervals)?;
                // A configuration without a usable energy has no range (the kernel's charge
                // limit is 0 there).
                for (x, c) in r.iter_mut().zip(configs) {
                    if c.energy.usable_j.is_none() {
                        *x = None;
                    }
                }
                Ok(r)
            }
        }
    }
}

/// A batch's inputs to the cycle kernel, checked for f32.
struct GpuCycleInputs {
    params: Vec<GpuCycleParams>,
    gears: usize,
    table: Vec<[f32; 2]>,
    table_b: Vec<[f32; 2]>,
    map: Option<super::gpu::GpuMap>,
    map_b: Option<super::gpu::GpuMap>,
    circuit: u32,
    ocv: Vec<f32>,
}

impl GpuCycleInputs {
    fn new(configs: &[Config], coeffs: &[CycleCoeffs]) -> Result<GpuCycleInputs> {
        let [table, table_b] = tables_of(configs);
        // One entry per gear and configuration (multi-speed: every gear's coefficients).
        let n = configs.first().map_or(1, |c| c.gear_states());
        let per_gear: Vec<CycleCoeffs> =
            if n > 1 { configs.par_iter().flat_map_iter(super::cycle::gear_coeffs).collect() } else { coeffs.to_vec() };
        if per_gear.len() != n * configs.len() {
            return Err(Error::Gpu("multi-speed configurations of one run must have the same number of gears".into()));
        }
        check_f32(
            configs,
            |c| first_unfit_of(per_gear[c * n..(c + 1) * n].iter().flat_map(|k| k.named_values())),
            [table.as_deref(), table_b.as_deref()],
        )?;
        let params: Vec<GpuCycleParams> = per_gear
            .par_iter()
            .enumerate()
            .map(|(j, k)| GpuCycleParams::new(k, table_scales(&configs[j / n])))
            .collect();
        // Each motor's map, shared by every configuration of the run.
        let shared_map = |of: &dyn Fn(&Config) -> Option<&Arc<LossMap>>| match configs.first().and_then(of) {
            Some(m) => {
                if !configs.iter().all(|c| of(c).is_some_and(|x| Arc::ptr_eq(x, m))) {
                    return Err(Error::Gpu("the configurations of one run must share one efficiency map".into()));
                }
                Ok(Some(super::gpu::GpuMap::new(m)))
            }
            None => Ok(None),
        };
        let map = shared_map(&|c| c.loss_map.as_ref())?;
        let map_b = shared_map(&|c| c.second().and_then(|b| b.loss_map.as_ref()))?;
        let first = configs.first();
        let (circuit, ocv) = match first.and_then(|c| c.ocv.clone()) {
            Some(t) => {
                if !configs.iter().all(|c| c.ocv.as_ref().is_some_and(|x| Arc::ptr_eq(x, &t))) {
                    return Err(Error::Gpu("the configurations of one run must share one OCV table".into()));
                }
                (2, t.soc.iter().chain(&t.voltage_v).map(|&x| x as f32).collect())
            }
            None if first.is_some_and(|c| c.energy.circuit) => (1, Vec::new()),
            None => (0, Vec::new()),
        };
        if configs.iter().any(|c| c.energy.circuit != (circuit != 0)) {
            return Err(Error::Gpu("the configurations of one run must all have a battery circuit, or none".into()));
        }
        Ok(GpuCycleInputs {
            params,
            gears: n,
            table: table_points(table.as_deref()),
            table_b: table_points(table_b.as_deref()),
            map,
            map_b,
            circuit,
            ocv,
        })
    }

    fn run(&self, has_grade: bool) -> super::gpu::CycleRun<'_> {
        super::gpu::CycleRun {
            gears: self.gears,
            table: &self.table,
            table_b: &self.table_b,
            map: self.map.as_ref(),
            map_b: self.map_b.as_ref(),
            circuit: self.circuit,
            ocv: &self.ocv,
            has_grade,
        }
    }
}

/// The tables of a batch's motors (motor 0's, motor 1's), shared by every configuration
/// (only their scales vary, as in a scan); `None` for an analytic curve.
fn tables_of(configs: &[Config]) -> [Option<Arc<TorqueTable>>; 2] {
    let table = |c: Option<&Curve>| match c {
        Some(Curve::Table { table, .. }) => Some(table.clone()),
        _ => None,
    };
    let first = configs.first();
    [table(first.map(|c| &c.curve)), table(first.and_then(|c| c.second()).map(|b| &b.curve))]
}

/// The table scales of a configuration's motors (`None`: an analytic curve, or no motor 1).
fn table_scales(c: &Config) -> [Option<f64>; 2] {
    let scale = |c: Option<&Curve>| match c {
        Some(Curve::Table { scale, .. }) => Some(*scale),
        _ => None,
    };
    [scale(Some(&c.curve)), scale(c.second().map(|b| &b.curve))]
}

/// A table's points in f32 for a kernel (empty for analytic curves).
fn table_points(table: Option<&TorqueTable>) -> Vec<[f32; 2]> {
    table
        .map(|t| t.speeds_rad_s.iter().zip(&t.torques_nm).map(|(w, m)| [*w as f32, *m as f32]).collect())
        .unwrap_or_default()
}

/// The error of a value an f32 kernel cannot represent (`what` names it).
fn unrepresentable(what: String) -> Error {
    Error::Unrepresentable(format!(
        "{what} is outside the range of f32 ({:e} to {:e}), in which the GPU and cpu-f32 kernels compute; run it with --backend cpu (f64)",
        f32::MIN_POSITIVE,
        f32::MAX
    ))
}

/// The error of the first cell of `coeffs` whose coefficient among `used` (the ones an f32
/// kernel reads) does not fit f32, named from `named(k)`.
fn unfit_coeff<K, I: IntoIterator<Item = (&'static str, f64)>>(
    coeffs: &[K],
    used: &[&str],
    named: impl Fn(&K) -> I,
) -> Error {
    let misfit = |k: &K| named(k).into_iter().find(|(n, x)| used.contains(n) && !fits_f32(*x));
    let what = match coeffs.iter().enumerate().find_map(|(c, k)| misfit(k).map(|m| (c, m))) {
        Some((c, (name, x))) => format!("grid cell {c}: coefficient {name} = {x:e}"),
        None => "a coefficient".into(),
    };
    unrepresentable(what)
}

/// Refuse a batch an f32 kernel cannot represent, naming the first cell and coefficient
/// (the f64 CPU backend runs it). `values(c)` lists cell `c`'s coefficients.
/// The first named value outside f32's range.
fn first_unfit_of(values: impl IntoIterator<Item = (&'static str, f64)>) -> Option<(&'static str, f64)> {
    values.into_iter().find(|(_, x)| !fits_f32(*x))
}

/// Refuse a run an f32 kernel cannot represent, naming the first cell and value:
/// `first_unfit(c)` is cell c's first coefficient outside f32's range. The cells are checked
/// in parallel, without allocating.
fn check_f32(
    configs: &[Config],
    first_unfit: impl Fn(usize) -> Option<(&'static str, f64)> + Sync,
    tables: [Option<&TorqueTable>; 2],
) -> Result<()> {
    let found = configs.par_iter().enumerate().find_map_first(|(c, cfg)| unfit_cell(c, cfg, &first_unfit));
    if let Some(what) = found {
        return Err(unrepresentable(what));
    }
    check_tables_f32(tables)
}

/// What of cell `c` an f32 kernel cannot represent (its first coefficient outside f32's
/// range, else its table scale), named; `None` where it fits. The string is made only then.
fn unfit_cell(c: usize, cfg: &Config, first_unfit: &impl Fn(usize) -> Option<(&'static str, f64)>) -> Option<String> {
    if let Some((name, x)) = first_unfit(c) {
        return Some(format!("grid cell {c}: coefficient {name} = {x:e}"));
    }
    table_scales(cfg)
        .into_iter()
        .flatten()
        .find(|x| !fits_f32(*x))
        .map(|scale| format!("grid cell {c}: table scale = {scale:e}"))
}

/// Refuse torque tables an f32 kernel cannot represent, naming the first value.
fn check_tables_f32(tables: [Option<&TorqueTable>; 2]) -> Result<()> {
    for t in tables.into_iter().flatten() {
        if let Some(x) = t.speeds_rad_s.iter().chain(&t.torques_nm).find(|x| !fits_f32(**x)) {
            return Err(unrepresentable(format!("torque table value {x:e}")));
        }
    }
    Ok(())
}

fn no_adapter(adapter: Option<&str>) -> Error {
    Error::NoAdapter(match adapter {
        Some(a) => format!("--backend gpu: no GPU adapter matches --adapter {a:?} (see `drivespace devices`)"),
        None => "--backend gpu: no GPU adapter found (no Vulkan/Metal/DX12 device; on Linux, Mesa's lavapipe from the package mesa-vulkan-drivers provides one); use --backend cpu or auto".into(),
    })
}

const NO_ADAPTER_NOTICE: &str = "notice: no GPU adapter found; using the CPU lockstep (f64)";
const NO_GPU_DEVICE_NOTICE: &str = "notice: no GPU adapter found (no GPU device on this machine); using the CPU lockstep (f64); --backend gpu runs the shader on a software adapter (lavapipe) where one is installed";

fn gpu(g: GpuContext) -> Backend {
    Backend::Gpu(Arc::new(g))
}

/// Choose the backend of a scan. Returns it and, where the choice fell back, a one-line
/// notice.
pub fn select(choice: BackendChoice, adapter: Option<&str>) -> Result<(Backend, Option<String>)> {
    let (mut list, notice) = select_for(Purpose::Scan, choice, adapter)?;
    Ok((list.remove(0), notice))
}

/// Choose the backends for `purpose` (never empty). `--adapter` implies a GPU; a missing
/// adapter is an error under `gpu` (or with `--adapter`), a notice under `auto`.
pub fn select_for(
    purpose: Purpose,
    choice: BackendChoice,
    adapter: Option<&str>,
) -> Result<(Vec<Backend>, Option<String>)> {
    let choice = if adapter.is_some() && choice == BackendChoice::Auto && purpose == Purpose::Scan {
        BackendChoice::Gpu
    } else {
        choice
    };
    match (choice, purpose) {
        (BackendChoice::Cpu, _) => Ok((vec![Backend::Cpu], None)),
        (BackendChoice::CpuF32, _) => Ok((vec![Backend::CpuF32], None)),
        (BackendChoice::Gpu, _) => match GpuContext::open(adapter)? {
            Some(g) => Ok((vec![gpu(g)], None)),
            None => Err(no_adapter(adapter)),
        },
        (BackendChoice::Auto, Purpose::Bench) => match GpuContext::open(adapter)? {
            Some(g) => Ok((vec![gpu(g), Backend::Cpu, Backend::CpuF32], None)),
            None if adapter.is_some() => Err(no_adapter(adapter)),
            None => Ok((
                vec![Backend::Cpu, Backend::CpuF32],
                Some("notice: no GPU adapter found; benchmarking the CPU backends only".into()),
            )),
        },
        (BackendChoice::Auto, Purpose::Scan) => {
            // No GPU device on the machine: no adapter `auto` would take (a software one is
            // not), and loading the Vulkan drivers to see that costs 40-60 ms of CPU.
            if !super::gpu::hardware_gpu_possible() {
                return Ok((vec![Backend::Cpu], Some(NO_GPU_DEVICE_NOTICE.into())));
            }
            // Look before opening: a software adapter is not taken, so it need not be set up.
            match super::gpu::adapters().first() {
                None => return Ok((vec![Backend::Cpu], Some(NO_ADAPTER_NOTICE.into()))),
                Some(a) if a.is_software => {
                    return Ok((
                        vec![Backend::Cpu],
                        Some(format!(
                            "notice: only a software GPU adapter ({}) found; using the CPU lockstep, which is faster here (--backend gpu to use the adapter)",
                            a.name
                        )),
                    ));
                }
                Some(_) => {}
            }
            match GpuContext::open(None) {
                Ok(Some(g)) => Ok((vec![gpu(g)], None)),
                Ok(None) => Ok((vec![Backend::Cpu], Some(NO_ADAPTER_NOTICE.into()))),
                Err(e) => Ok((
                    vec![Backend::Cpu],
                    Some(format!("notice: the GPU adapter failed ({e}); using the CPU lockstep")),
                )),
            }
        }
    }
}
