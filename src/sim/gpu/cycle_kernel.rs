//! The drive-cycle kernel (`shaders/cycle.wgsl`): its bindings, its pipeline
//! specialisations and [`super::GpuContext::run_cycle`].

use std::borrow::Cow;
use std::collections::HashMap;

use super::device::{ChunkShape, Device};
use super::dispatch::{Buffers, Plan, Progress, Segments, WORKGROUP, compute_layout, padded, search_loops};
use crate::error::Result;
use crate::model::energy::CycleSums;
use crate::model::trace::Interval;
use crate::sim::params::{GpuCycleParams, GpuCycleSettings, GpuCycleState};

// Bindings (shaders/cycle.wgsl; 0 is the settings uniform).
const PARAMS: usize = 1;
const TRACE: usize = 2;
const TABLE: usize = 3;
const STATES: usize = 4;
const MAP: usize = 5;
const OCV: usize = 6;
const COUNTER: usize = 7;

/// Configurations per invocation (`LANES` in `shaders/cycle.wgsl`): 4 side by side gave
/// 4.0–4.5e8 config-intervals/s on lavapipe against 2.9e8 for one (BENCHMARKS.md).
const LANES: usize = 4;

/// The lanes of a pipeline: one where an interval runs a search loop (a torque table, an
/// efficiency map, the OCV table), since several copies of such a loop in one invocation
/// gave wrong sums on lavapipe (Mesa 22.3, LLVM 15): with a map or the OCV table, and with
/// tables on both motors, every lane was wrong even where all held the same configuration, so
/// the compiler, not the kernel (tests/lossmap.rs, tests/circuit.rs and
/// tests/two_motor_parts.rs catch it). One motor's table passed, but is kept to one lane too:
/// the fault is not understood well enough to trust the cases that happen to pass.
fn lanes(tables: bool, map_mode: u32, map_b_mode: u32, circuit: u32) -> usize {
    if tables || map_mode != 0 || map_b_mode != 0 || circuit == 2 { 1 } else { LANES }
}

/// Most interval evaluations (cells × intervals) per dispatch: well under a second on any
/// adapter, so no driver watchdog trips on a long trace.
const SEGMENT_EVALS: u64 = 1 << 27;

/// The kernel's module, layouts, pipelines by (table curve, gears per configuration) and
/// buffers, kept in the context.
pub(super) struct CycleKernel {
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: HashMap<PipelineKey, wgpu::ComputePipeline>,
    buffers: Buffers,
}

impl CycleKernel {
    pub(super) fn new(device: &wgpu::Device) -> CycleKernel {
        use wgpu::BufferUsages as U;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("cycle kernel"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(super::shader::cycle_source())),
        });
        // Settings, params, trace, table, states, efficiency map, OCV table, counter.
        let (layout, pipeline_layout) = compute_layout(device, "cycle", &[true, true, true, false, true, true, false]);
        let buffers = Buffers::new(
            "cycle",
            layout,
            &[
                ("cycle-settings", U::UNIFORM | U::COPY_DST),
                ("cycle-params", U::STORAGE | U::COPY_DST),
                ("cycle-trace", U::STORAGE | U::COPY_DST),
                ("cycle-table", U::STORAGE | U::COPY_DST),
                ("cycle-states", U::STORAGE | U::COPY_DST | U::COPY_SRC),
                ("cycle-map", U::STORAGE | U::COPY_DST),
                ("cycle-ocv", U::STORAGE | U::COPY_DST),
                ("cycle-unfinished", U::STORAGE | U::COPY_DST | U::COPY_SRC),
            ],
        );
        CycleKernel { module, pipeline_layout, pipelines: HashMap::new(), buffers }
    }
}

/// A cycle pipeline's specialisation: table curve, gears, battery limit, map mode, circuit,
/// range run, two motors, motor 1's table curve and map mode (the override constants of
/// `shaders/cycle.wgsl`).
type PipelineKey = (bool, u32, bool, u32, u32, bool, bool, bool, u32);

/// What a cycle run computes besides the configurations and the trace.
pub struct CycleRun<'a> {
    /// Entries per configuration in `params` (each gear's coefficients, first gear first;
    /// one for a single-speed drive).
    pub gears: usize,
    /// A table curve's points (empty for analytic curves).
    pub table: &'a [[f32; 2]],
    /// Two motors: motor 1's table curve (empty for an analytic curve).
    pub table_b: &'a [[f32; 2]],
    /// An efficiency map's grid (`None`: the loss model).
    pub map: Option<&'a GpuMap>,
    /// Two motors: motor 1's map (held after motor 0's in the map binding).
    pub map_b: Option<&'a GpuMap>,
    /// The battery's circuit: 0 none, 1 constant voltage, 2 the OCV table `ocv` (its states
    /// of charge, then its voltages).
    pub circuit: u32,
    pub ocv: &'a [f32],
    pub has_grade: bool,
}

impl CycleKernel {
    /// Every configuration over the shared `intervals` (see [`CycleRun`]): the sums.
    /// `progress(n)` is told configurations done.
    pub(super) fn run_cycle(
        &mut self,
        dev: &Device,
        params: &[GpuCycleParams],
        run: &CycleRun<'_>,
        intervals: &[Interval],
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<CycleSums>> {
        let states = self.cycle_states(dev, params, run, intervals, false, progress)?;
        Ok(states.iter().map(GpuCycleState::sums).collect())
    }

    /// The range run of every configuration (`crate::sim::cycle::range_to_reserve`): the
    /// distance to the reserve [m], `None` where there is none.
    pub(super) fn run_range(
        &mut self,
        dev: &Device,
        params: &[GpuCycleParams],
        run: &CycleRun<'_>,
        intervals: &[Interval],
    ) -> Result<Vec<Option<f64>>> {
        let states = self.cycle_states(dev, params, run, intervals, true, &|_| {})?;
        Ok(states.iter().map(GpuCycleState::range).collect())
    }

    fn cycle_states(
        &mut self,
        dev: &Device,
        params: &[GpuCycleParams],
        run: &CycleRun<'_>,
        intervals: &[Interval],
        range: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<GpuCycleState>> {
        if params.is_empty() || intervals.is_empty() {
            return Ok(vec![]);
        }
        let (table, table_b, map, map_b) = (run.table, run.table_b, run.map, run.map_b);
        let gears = run.gears.clamp(1, crate::model::MAX_GEARS);
        let k = self;
        // The battery's discharge limit is compiled in only where some configuration has one.
        let no_limit = crate::model::curve::NO_BATTERY_LIMIT_W as f32;
        let battery = params.iter().any(|p| p.battery_q0_w != no_limit);
        let mode = |m: Option<&GpuMap>| m.map_or(0, |m| if m.mirrored { 2 } else { 1 });
        let map_mode = mode(map);
        // Two motors (every configuration of a run has one or two).
        let two = params.first().is_some_and(|p| p.b_speed_factor > 0.0);
        let key = (
            !table.is_empty(),
            gears as u32,
            battery,
            map_mode,
            run.circuit,
            range,
            two,
            !table_b.is_empty(),
            mode(map_b),
        );
        let lanes = lanes(key.0 || key.7, map_mode, key.8, run.circuit);
        if !k.pipelines.contains_key(&key) {
            let constants = [
                ("CURVE", key.0 as u32 as f64),
                ("N_GEARS", gears as f64),
                ("BATTERY", battery as u32 as f64),
                ("MAP", map_mode as f64),
                ("CIRCUIT", run.circuit as f64),
                ("RANGE", range as u32 as f64),
                ("TWO", two as u32 as f64),
                ("CURVE_B", key.7 as u32 as f64),
                ("MAP_B", key.8 as f64),
                ("LANES", lanes as f64),
            ];
            let p = Device::pipeline(
                &dev.device,
                &dev.info.name,
                "drive-cycle",
                &k.pipeline_layout,
                &k.module,
                &constants,
            )?;
            k.pipelines.insert(key, p);
        }
        let pipeline = k.pipelines[&key].clone();
        let trace: Vec<[f32; 4]> = intervals
            .iter()
            .map(|i| [i.dt_s as f32, i.v_mean_m_s as f32, i.accel_m_s2 as f32, i.sin_grade as f32])
            .collect();
        k.buffers.write(dev, TRACE, bytemuck::cast_slice(&trace));
        // Motor 0's table, then motor 1's.
        let points: Vec<[f32; 2]> =
            if table.is_empty() && table_b.is_empty() { vec![[0.0, 0.0]] } else { [table, table_b].concat() };
        k.buffers.write(dev, TABLE, bytemuck::cast_slice(&points));
        // Motor 0's map, then motor 1's.
        let (grid_a, grid_b) = (map.map_or(&[][..], |m| &m.values), map_b.map_or(&[][..], |m| &m.values));
        let grid: Vec<f32> =
            if grid_a.is_empty() && grid_b.is_empty() { vec![0.0; 4] } else { [grid_a, grid_b].concat() };
        k.buffers.write(dev, MAP, bytemuck::cast_slice(&grid));
        let ocv: &[f32] = if run.ocv.is_empty() { &[0.0; 4] } else { run.ocv };
        k.buffers.write(dev, OCV, bytemuck::cast_slice(ocv));
        k.buffers.ensure(dev, COUNTER, 4);
        let (n_map_speeds, n_map_torques) = map.map_or((0, 0), |m| (m.n_speeds, m.n_torques));
        let (n_map_b_speeds, n_map_b_torques) = map_b.map_or((0, 0), |m| (m.n_speeds, m.n_torques));
        dev.check_errors()?;
        let n_cfg = params.len() / gears;
        // A chunk's configurations, padded to a whole number of invocations with copies of
        // its last one (the copies' sums are not read back).
        let upload = |b: &mut Buffers, start: usize, n: usize, n_pad: usize| {
            let part = &params[start * gears..(start + n) * gears];
            b.write(dev, PARAMS, bytemuck::cast_slice(&padded(part, n_pad, gears)));
        };
        let n_intervals = intervals.len() as u32;
        let settings = |n: usize, begin: u32, count: u32| {
            let st = GpuCycleSettings {
                n_cells: n as u32,
                n_table: table.len() as u32,
                interval_begin: begin,
                interval_count: count,
                has_grade: run.has_grade as u32,
                one: 1.0,
                n_map_speeds,
                n_map_torques,
                n_ocv: (run.ocv.len() / 2) as u32,
                n_intervals,
                table_b_start: table.len() as u32,
                n_table_b: table_b.len() as u32,
                map_b_start: grid_a.len() as u32,
                n_map_b_speeds,
                n_map_b_torques,
            };
            bytemuck::bytes_of(&st).to_vec()
        };
        let decode = |bytes: &[u8]| bytemuck::pod_collect_to_vec::<u8, GpuCycleState>(bytes);
        // The range run: at most max_repetitions of the cycle, stopped once every
        // configuration's run is over.
        let steps = if range {
            let reps = crate::sim::cycle::max_repetitions(crate::model::trace::distance_m(intervals));
            let reps = reps.min(u32::MAX as f64) as u32;
            n_intervals.saturating_mul(reps)
        } else {
            n_intervals
        };
        // Per interval: the step loop, the other gears, and in each gear the table's and the
        // map's searches; the OCV table's walk.
        let per_gear =
            [table, table_b].iter().map(|t| if t.is_empty() { 0 } else { search_loops(t.len()) }).sum::<u32>()
                + [map, map_b]
                .iter()
                .flatten()
                .map(|m| search_loops(m.n_speeds as usize) + search_loops(m.n_torques as usize))
                .sum::<u32>()
                // Two motors with a map: the split grid's points, each reading both maps.
                * if two && (map.is_some() || map_b.is_some()) {
                    crate::model::energy::SPLIT_COARSE + crate::model::energy::SPLIT_FINE + 4
                } else {
                    1
                };
        let loops_per_step = 1 + gears as u32 * (1 + per_gear) + (run.ocv.len() / 2) as u32;
        // Every per-configuration buffer (each gear's parameters, the state) within a binding.
        let bytes_per_config =
            (gears * std::mem::size_of::<GpuCycleParams>()).max(std::mem::size_of::<GpuCycleState>()) as u64;
        let per_group = WORKGROUP as usize * lanes;
        let max_chunk = dev.chunk_cells(ChunkShape { bytes_per_config, per_group, multiple: per_group })?;
        let plan = Plan {
            kernel: if range { "range" } else { "cycle" },
            loops_per_step,
            pipeline: &pipeline,
            n: n_cfg,
            chunk: max_chunk.min(n_cfg.div_ceil(WORKGROUP as usize) * WORKGROUP as usize),
            pad: lanes,
            per_group,
            steps,
            segments: Segments::Evals(SEGMENT_EVALS),
            counter: range.then_some(COUNTER),
            stop_when_done: range,
            state_binding: STATES,
            state_size: std::mem::size_of::<GpuCycleState>() as u64,
            upload: &upload,
            settings: &settings,
            decode: &decode,
            progress: Progress::Configs,
        };
        dev.run_plan(&mut k.buffers, &plan, progress)
    }
}

/// An efficiency map for the cycle kernel: its speeds, then its torques, then its losses
/// (speed-major), in f32.
pub struct GpuMap {
    pub values: Vec<f32>,
    pub n_speeds: u32,
    pub n_torques: u32,
    pub mirrored: bool,
}

impl GpuMap {
    pub fn new(m: &crate::model::lossmap::LossMap) -> GpuMap {
        let values = m.speeds_rad_s.iter().chain(&m.torques_nm).chain(&m.loss_w).map(|&x| x as f32).collect();
        GpuMap {
            values,
            n_speeds: m.speeds_rad_s.len() as u32,
            n_torques: m.torques_nm.len() as u32,
            mirrored: m.mirrored,
        }
    }
}
