//! The acceleration kernel (`shaders/scan.wgsl`): its bindings, its pipeline
//! specialisations and [`super::GpuContext::run`].

use std::borrow::Cow;
use std::collections::HashMap;

use super::device::{ChunkShape, Device};
use super::dispatch::{
    Buffers, GROUP_CELLS, PER_INVOCATION, Plan, Progress, Segments, WORKGROUP, compute_layout, padded, search_loops,
};
use crate::error::{Error, Result};
use crate::sim::params::{GpuGearParams, GpuParams, GpuSettings, GpuState};
use crate::sim::{Outcome, SimSettings, StopRule};

// Bindings (shaders/scan.wgsl; 0 is the settings uniform).
const PARAMS: usize = 1;
const STATES: usize = 2;
const TABLE: usize = 3;
const UNFINISHED: usize = 4;
const GEARS: usize = 5;

/// The override constants of one pipeline specialisation (see `shaders/scan.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Spec {
    rk4: bool,
    table: bool,
    /// Motor 1's curve is a table (two motors).
    table_b: bool,
    n_speed: u32,
    n_dist: u32,
    stop_early: bool,
    /// No wind and no tyre limit in any configuration of the run.
    simple: bool,
    /// Multi-speed gearboxes (binding 5).
    gears: bool,
    /// Two motors (one per axle).
    two: bool,
}

impl Spec {
    /// The specialisation compiled when the context is built (a broken kernel fails there).
    const COMMON: Spec = Spec {
        rk4: false,
        table: false,
        table_b: false,
        n_speed: 1,
        n_dist: 1,
        stop_early: true,
        simple: true,
        gears: false,
        two: false,
    };

    /// Sets of four configurations per invocation: two, except for table curves, which
    /// lavapipe (Mesa 22.3, LLVM 15) miscompiles with two (wrong speeds; tests/gpu.rs).
    fn sets(self) -> u32 {
        if self.table || self.table_b { 1 } else { 2 }
    }

    fn constants(self) -> [(&'static str, f64); 10] {
        [
            ("INTEGRATOR", self.rk4 as u32 as f64),
            ("CURVE", self.table as u32 as f64),
            ("CURVE_B", self.table_b as u32 as f64),
            ("N_SPEED", self.n_speed as f64),
            ("N_DIST", self.n_dist as f64),
            ("STOP_EARLY", self.stop_early as u32 as f64),
            ("SETS", self.sets() as f64),
            ("SIMPLE", self.simple as u32 as f64),
            ("GEARS", self.gears as u32 as f64),
            ("TWO", self.two as u32 as f64),
        ]
    }
}

/// The kernel's module, layouts, pipelines (one per specialisation, built on first use) and
/// buffers, kept in the context.
pub(super) struct ScanKernel {
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: HashMap<Spec, wgpu::ComputePipeline>,
    buffers: Buffers,
}

impl ScanKernel {
    pub(super) fn new(device: &wgpu::Device, adapter: &str) -> Result<ScanKernel> {
        use wgpu::BufferUsages as U;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scan kernel"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(super::shader::scan_source())),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "{adapter}: the kernel does not compile: {}",
                super::device::one_line(&e.to_string())
            )));
        }
        // Settings, params, states, table, unfinished count, gearboxes.
        let (layout, pipeline_layout) = compute_layout(device, "scan", &[true, false, true, false, true]);
        let common = Device::pipeline(device, adapter, "scan", &pipeline_layout, &module, &Spec::COMMON.constants())?;
        let buffers = Buffers::new(
            "scan",
            layout,
            &[
                ("settings", U::UNIFORM | U::COPY_DST),
                ("params", U::STORAGE | U::COPY_DST),
                ("states", U::STORAGE | U::COPY_DST | U::COPY_SRC),
                ("table", U::STORAGE | U::COPY_DST),
                ("unfinished", U::STORAGE | U::COPY_DST | U::COPY_SRC),
                ("gears", U::STORAGE | U::COPY_DST),
            ],
        );
        Ok(ScanKernel { module, pipeline_layout, pipelines: HashMap::from([(Spec::COMMON, common)]), buffers })
    }
}

/// What [`super::GpuContext::run`] integrates: one `params` per configuration, their gearboxes
/// (one per configuration, or empty for single-speed drives), the points of a table curve
/// shared by all (empty for analytic curves), and whether no configuration has wind or a
/// tyre limit ([`crate::model::dynamics::all_simple`]).
#[derive(Clone, Copy)]
pub struct GpuBatch<'a> {
    pub params: &'a [GpuParams],
    pub gears: &'a [GpuGearParams],
    pub table: &'a [[f32; 2]],
    /// Two motors: motor 1's table (empty for an analytic curve), held after `table`.
    pub table_b: &'a [[f32; 2]],
    pub simple: bool,
    /// Two motors in every configuration.
    pub two: bool,
}

impl ScanKernel {
    /// Integrate a batch ([`GpuBatch`]) and return each configuration's outcome (finished from
    /// its crossing record in f64). `progress(n)` is told configuration-steps done.
    pub(super) fn run(
        &mut self,
        dev: &Device,
        batch: GpuBatch<'_>,
        s: &SimSettings,
        stop: StopRule,
        progress: &dyn Fn(u64),
    ) -> Result<Vec<Outcome>> {
        let GpuBatch { params, gears, table, table_b, simple, two } = batch;
        if params.is_empty() {
            return Ok(vec![]);
        }
        let spec = Spec {
            rk4: s.integrator == crate::sim::Integrator::Rk4,
            table: !table.is_empty(),
            table_b: !table_b.is_empty(),
            n_speed: s.speed_targets_m_s.len().clamp(1, crate::sim::MAX_SPEED_TARGETS) as u32,
            n_dist: s.distance_targets_m.len().clamp(1, crate::sim::MAX_DISTANCE_TARGETS) as u32,
            stop_early: stop == StopRule::AllEvents,
            simple,
            gears: !gears.is_empty(),
            two,
        };
        let k = self;
        if !k.pipelines.contains_key(&spec) {
            let p = Device::pipeline(
                &dev.device,
                &dev.info.name,
                "scan",
                &k.pipeline_layout,
                &k.module,
                &spec.constants(),
            )?;
            k.pipelines.insert(spec, p);
        }
        let pipeline = k.pipelines[&spec].clone();
        // The table is shared by every chunk; a gearless run binds one unused gearbox entry.
        // Motor 0's table, then motor 1's.
        let points: Vec<[f32; 2]> =
            if table.is_empty() && table_b.is_empty() { vec![[0.0, 0.0]] } else { [table, table_b].concat() };
        k.buffers.write(dev, TABLE, bytemuck::cast_slice(&points));
        if gears.is_empty() {
            k.buffers.ensure(dev, GEARS, std::mem::size_of::<GpuGearParams>() as u64);
        }
        dev.check_errors()?;
        let upload = |b: &mut Buffers, start: usize, n: usize, n_pad: usize| {
            b.write(dev, PARAMS, bytemuck::cast_slice(&padded(&params[start..start + n], n_pad, 1)));
            if !gears.is_empty() {
                b.write(dev, GEARS, bytemuck::cast_slice(&padded(&gears[start..start + n], n_pad, 1)));
            }
        };
        let base = GpuSettings::new(s, 0, table.len() as u32, table_b.len() as u32);
        let settings = |n_pad: usize, begin: u32, count: u32| {
            let st = GpuSettings { n_cells: n_pad as u32, step_begin: begin, step_count: count, ..base };
            bytemuck::bytes_of(&st).to_vec()
        };
        // Each state finished (event times in f64) as it is read: no vector of crossing
        // records between the mapping and the outcomes.
        let decode = |bytes: &[u8]| {
            use rayon::prelude::*;
            let finish = |st: &GpuState| st.to_raw().finish(s);
            match bytemuck::try_cast_slice::<u8, GpuState>(bytes) {
                Ok(states) => states.par_iter().map(finish).collect::<Vec<_>>(),
                // A mapping without the struct's alignment: copy into an aligned Vec first.
                Err(_) => bytemuck::pod_collect_to_vec::<u8, GpuState>(bytes).par_iter().map(finish).collect(),
            }
        };
        // Per step: the step loop, the shift rule's (up to 3 tries), and the table's search in
        // every acceleration of every lane (2 sets of 4, RK4's 4 stages and the shift rule's 2
        // per try).
        let searches: u32 = [table, table_b].iter().map(|t| if t.is_empty() { 0 } else { search_loops(t.len()) }).sum();
        let loops_per_step = 4 + 2 * 4 * (4 + 6) * searches;
        // Every per-configuration buffer (parameters, gearbox, state) within a binding.
        let per_group = WORKGROUP as usize * 4 * spec.sets() as usize;
        let bytes_per_config = [
            std::mem::size_of::<GpuParams>(),
            std::mem::size_of::<GpuState>(),
            if gears.is_empty() { 0 } else { std::mem::size_of::<GpuGearParams>() },
        ]
        .into_iter()
        .max()
        .unwrap_or(0) as u64;
        let max_chunk = dev.chunk_cells(ChunkShape { bytes_per_config, per_group, multiple: GROUP_CELLS })?;
        let plan = Plan {
            kernel: "scan",
            loops_per_step,
            pipeline: &pipeline,
            n: params.len(),
            // A multiple of GROUP_CELLS, so the padded tail of the last chunk still fits.
            chunk: max_chunk.min(params.len().div_ceil(GROUP_CELLS) * GROUP_CELLS),
            pad: PER_INVOCATION,
            per_group,
            steps: s.n_steps(),
            segments: Segments::Timed,
            counter: Some(UNFINISHED),
            stop_when_done: stop == StopRule::AllEvents,
            state_binding: STATES,
            state_size: std::mem::size_of::<GpuState>() as u64,
            upload: &upload,
            settings: &settings,
            decode: &decode,
            progress: Progress::ConfigSteps,
        };
        dev.run_plan(&mut k.buffers, &plan, progress)
    }
}
