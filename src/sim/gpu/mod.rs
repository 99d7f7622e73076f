//! The WGSL lockstep kernel on a wgpu adapter (headless, no window system).
//!
//! [`adapters`] lists what wgpu finds; [`GpuContext::open`] picks one and opens a device on
//! it, or [`GpuContext::on_device`] takes a device and queue the caller already has (as
//! wgpu's examples hand theirs in); either builds the pipeline and bind-group layout once; [`GpuContext::run`] integrates a batch of
//! configurations in chunks that respect the adapter's limits, and in segments of steps with
//! the state kept on the device between dispatches — so progress can be reported, cells that
//! reached every event stop early, and no single dispatch runs long enough to trip a driver
//! watchdog (segments are sized from the measured time of the previous one). Errors
//! (validation, out of memory, device lost) are caught and returned, never panics.

use std::borrow::Cow;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use wgpu::util::DeviceExt;

use super::params::{
    GpuCycleParams, GpuCycleSettings, GpuCycleState, GpuGearParams, GpuParams, GpuSettings, GpuState, RawRun,
};
use super::{SimSettings, StopRule};
use crate::error::{Error, Result};

pub mod shader;

/// Most interval evaluations (cells × intervals) per drive-cycle dispatch: well under a
/// second on any adapter, so no driver watchdog trips on a long trace.
const CYCLE_SEGMENT_EVALS: u64 = 1 << 27;
const WORKGROUP: u32 = 64;
/// Most configurations per invocation (two sets of vec4 lanes in the kernel; see `Spec`).
const PER_INVOCATION: usize = 8;
/// Most configurations per workgroup; chunks and padding are multiples of it.
const GROUP_CELLS: usize = WORKGROUP as usize * PER_INVOCATION;
/// Target wall time of one dispatch segment on a hardware adapter: well under any driver
/// watchdog's seconds, long enough that the fixed cost of a dispatch stays small.
const SEGMENT_TARGET_S: f64 = 0.4;
/// The same on a software adapter (lavapipe runs on the CPU: no watchdog), where each
/// dispatch costs tens of ms of state traffic.
const SEGMENT_TARGET_SOFTWARE_S: f64 = 1.5;
/// Most configurations per chunk (bounds device memory: 116 B state + 64 B params each).
const MAX_CHUNK: usize = 1 << 20;

/// wgpu's messages span lines; errors here are one line.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// What `drivespace devices` prints of an adapter.
#[derive(Debug, Clone, PartialEq)]
pub struct AdapterSummary {
    pub name: String,
    pub device_type: String,
    pub backend: String,
    pub driver: String,
    /// A rasteriser running on the CPU (lavapipe, SwiftShader).
    pub is_software: bool,
}

fn summary(i: &wgpu::AdapterInfo) -> AdapterSummary {
    AdapterSummary {
        name: i.name.clone(),
        device_type: format!("{:?}", i.device_type),
        backend: format!("{:?}", i.backend),
        driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
        is_software: i.device_type == wgpu::DeviceType::Cpu,
    }
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::PRIMARY;
    wgpu::Instance::new(desc.with_env())
}

fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// Every adapter wgpu finds, hardware first.
pub fn adapters() -> Vec<AdapterSummary> {
    let mut a = pollster::block_on(instance().enumerate_adapters(wgpu::Backends::PRIMARY));
    a.sort_by_key(|x| rank(x.get_info().device_type));
    a.iter().map(|x| summary(&x.get_info())).collect()
}

/// The best adapter whose name contains `filter` (case-insensitive), hardware GPUs before
/// software ones; `None` where no adapter exists or matches.
pub fn find_adapter(filter: Option<&str>) -> Option<wgpu::Adapter> {
    let mut list = pollster::block_on(instance().enumerate_adapters(wgpu::Backends::PRIMARY));
    list.sort_by_key(|x| rank(x.get_info().device_type));
    let want = filter.map(str::to_lowercase);
    list.into_iter().find(|a| want.as_ref().is_none_or(|w| a.get_info().name.to_lowercase().contains(w)))
}

/// The device the kernel needs on `adapter`: no features, the adapter's own limits (the
/// chunk size follows them).
pub fn device_descriptor(adapter: &wgpu::Adapter) -> wgpu::DeviceDescriptor<'static> {
    wgpu::DeviceDescriptor {
        label: Some("drivespace"),
        required_features: wgpu::Features::empty(),
        required_limits: adapter.limits(),
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    }
}

/// A bind-group layout of a uniform at binding 0 and storage buffers at 1.. (`read_only`
/// per buffer), and its pipeline layout.
fn compute_layout(
    dev: &wgpu::Device,
    label: &str,
    read_only: &[bool],
) -> (wgpu::BindGroupLayout, wgpu::PipelineLayout) {
    let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    };
    let mut entries = vec![entry(0, wgpu::BufferBindingType::Uniform)];
    for (j, &ro) in read_only.iter().enumerate() {
        entries.push(entry(j as u32 + 1, wgpu::BufferBindingType::Storage { read_only: ro }));
    }
    let layout =
        dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries });
    let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    (layout, pl)
}

/// The override constants of one pipeline specialisation (see `shaders/scan.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Spec {
    rk4: bool,
    table: bool,
    n_speed: u32,
    n_dist: u32,
    stop_early: bool,
    /// No wind and no tyre limit in any configuration of the run.
    simple: bool,
    /// Multi-speed gearboxes (binding 5).
    gears: bool,
}

impl Spec {
    /// Sets of four configurations per invocation: two, except for table curves, which
    /// lavapipe (Mesa 22.3, LLVM 15) miscompiles with two (wrong speeds; tests/gpu.rs).
    fn sets(self) -> u32 {
        if self.table { 1 } else { 2 }
    }
}

fn make_pipeline(
    dev: &wgpu::Device,
    pl: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    s: Spec,
) -> wgpu::ComputePipeline {
    let constants = [
        ("INTEGRATOR", s.rk4 as u32 as f64),
        ("CURVE", s.table as u32 as f64),
        ("N_SPEED", s.n_speed as f64),
        ("N_DIST", s.n_dist as f64),
        ("STOP_EARLY", s.stop_early as u32 as f64),
        ("SETS", s.sets() as f64),
        ("SIMPLE", s.simple as u32 as f64),
        ("GEARS", s.gears as u32 as f64),
    ];
    dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("scan"),
        layout: Some(pl),
        module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
        cache: None,
    })
}

/// What [`GpuContext::run`] integrates: one `params` per configuration, their gearboxes
/// (one per configuration, or empty for single-speed drives), the points of a table curve
/// shared by all (empty for analytic curves), and whether no configuration has wind or a
/// tyre limit ([`crate::model::dynamics::all_simple`]).
#[derive(Clone, Copy)]
pub struct GpuBatch<'a> {
    pub params: &'a [GpuParams],
    pub gears: &'a [GpuGearParams],
    pub table: &'a [[f32; 2]],
    pub simple: bool,
}

/// A device with the kernel's pipelines, built once and reused for every chunk.
pub struct GpuContext {
    pub info: AdapterSummary,
    /// Whether the adapter is a software rasteriser on the CPU (lavapipe, SwiftShader).
    pub is_software: bool,
    device: wgpu::Device,
    queue: wgpu::Queue,
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: Mutex<HashMap<Spec, wgpu::ComputePipeline>>,
    layout: wgpu::BindGroupLayout,
    max_chunk: usize,
    errors: Arc<Mutex<Vec<String>>>,
    /// Measured configuration-steps per second of the last segment, to size the first
    /// segment of the next run.
    rate: Mutex<Option<f64>>,
    /// `DRIVESPACE_GPU_TRACE` set when the context was built: print per-chunk and
    /// per-segment timings on stderr.
    trace: bool,
    /// Test seam: destroy the device after the first segment of a run (only
    /// [`GpuContext::losing_device_after_first_segment`] sets it; no normal run can).
    lose_device: bool,
    /// The drive-cycle kernel, built on first use: bind-group layout and one pipeline per
    /// curve kind.
    cycle: Mutex<Option<CycleKernel>>,
}

struct CycleKernel {
    layout: wgpu::BindGroupLayout,
    pl: wgpu::PipelineLayout,
    module: wgpu::ShaderModule,
    /// By (table curve, gears per configuration), built on first use.
    pipelines: HashMap<(bool, u32), wgpu::ComputePipeline>,
}

impl GpuContext {
    /// Open the best adapter whose name contains `filter` (case-insensitive), hardware GPUs
    /// before software ones. `None` where no adapter exists or matches.
    pub fn open(filter: Option<&str>) -> Result<Option<GpuContext>> {
        match find_adapter(filter) {
            Some(adapter) => Self::with_adapter(adapter).map(Some),
            None => Ok(None),
        }
    }

    fn with_adapter(adapter: wgpu::Adapter) -> Result<GpuContext> {
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&device_descriptor(&adapter)))
            .map_err(|e| Error::Gpu(format!("{}: cannot open a device: {e}", info.name)))?;
        Self::on_device(&info, device, queue)
    }

    /// Build the context on a device and queue the caller opened on the adapter described
    /// by `info` (for instance with [`device_descriptor`]). The context installs the
    /// device's uncaptured-error and device-lost handlers, so that failures come back as
    /// errors of [`GpuContext::run`]; give it a device of its own, or one whose handlers
    /// the caller does not need.
    pub fn on_device(info: &wgpu::AdapterInfo, device: wgpu::Device, queue: wgpu::Queue) -> Result<GpuContext> {
        let info = info.clone();
        let limits = device.limits();
        let errors = Arc::new(Mutex::new(Vec::new()));
        {
            let errs = errors.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                errs.lock().expect("error list").push(one_line(&e.to_string()));
            }));
            let errs = errors.clone();
            device.set_device_lost_callback(move |reason, msg| {
                let msg = one_line(&msg);
                let detail = if msg.is_empty() { String::new() } else { format!(": {msg}") };
                errs.lock().expect("error list").push(format!("device lost ({reason:?}){detail}"));
            });
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scan.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(shader::scan_source())),
        });
        // Settings, params, states, table, active count, gearboxes.
        let (layout, pl) = compute_layout(&device, "scan", &[true, false, true, false, true]);
        // Compile the common specialisation now, so a broken kernel fails at open.
        let pipeline = make_pipeline(
            &device,
            &pl,
            &module,
            Spec { rk4: false, table: false, n_speed: 1, n_dist: 1, stop_early: true, simple: true, gears: false },
        );
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!(
                "{}: the kernel does not compile: {}",
                info.name,
                one_line(&e.to_string())
            )));
        }
        let state_size = std::mem::size_of::<GpuState>() as u64;
        let binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let max_chunk = ((binding / state_size) as usize)
            .min(limits.max_compute_workgroups_per_dimension as usize * GROUP_CELLS)
            .min(MAX_CHUNK);
        let max_chunk = max_chunk / GROUP_CELLS * GROUP_CELLS;
        if max_chunk == 0 {
            return Err(Error::Gpu(format!("{}: storage buffers too small for one workgroup", info.name)));
        }
        Ok(GpuContext {
            is_software: info.device_type == wgpu::DeviceType::Cpu,
            info: summary(&info),
            pipelines: Mutex::new(HashMap::from([(
                Spec { rk4: false, table: false, n_speed: 1, n_dist: 1, stop_early: true, simple: true, gears: false },
                pipeline,
            )])),
            device,
            queue,
            module,
            pipeline_layout: pl,
            layout,
            max_chunk,
            errors,
            rate: Mutex::new(None),
            trace: std::env::var_os("DRIVESPACE_GPU_TRACE").is_some(),
            lose_device: false,
            cycle: Mutex::new(None),
        })
    }

    /// Test seam: the same context, which destroys its device for real after the first
    /// segment of a run, to exercise the device-lost path end to end (tests/gpu.rs).
    #[doc(hidden)]
    pub fn losing_device_after_first_segment(mut self) -> Self {
        self.lose_device = true;
        self
    }

    fn cycle_kernel(&self, table: bool, gears: u32) -> Result<(wgpu::BindGroupLayout, wgpu::ComputePipeline)> {
        let mut k = self.cycle.lock().expect("cycle kernel");
        let dev = &self.device;
        if k.is_none() {
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("cycle.wgsl"),
                source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(shader::cycle_source())),
            });
            // Settings, params, trace, table, states.
            let (layout, pl) = compute_layout(dev, "cycle", &[true, true, true, false]);
            *k = Some(CycleKernel { layout, pl, module, pipelines: HashMap::new() });
        }
        let kernel = k.as_mut().expect("built above");
        if !kernel.pipelines.contains_key(&(table, gears)) {
            let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
            let p = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("cycle"),
                layout: Some(&kernel.pl),
                module: &kernel.module,
                entry_point: Some("main"),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &[("CURVE", table as u32 as f64), ("N_GEARS", gears as f64)],
                    ..Default::default()
                },
                cache: None,
            });
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Gpu(format!(
                    "{}: the drive-cycle kernel does not compile: {}",
                    self.info.name,
                    one_line(&e.to_string())
                )));
            }
            kernel.pipelines.insert((table, gears), p);
        }
        Ok((kernel.layout.clone(), kernel.pipelines[&(table, gears)].clone()))
    }

    /// Every configuration over the shared `intervals`: `params` holds `gears` entries per
    /// configuration (each gear's coefficients, first gear first; one for a single-speed
    /// drive). `table` holds a table curve's points (empty for analytic curves).
    /// `progress(n)` is told configurations done.
    pub fn run_cycle(
        &self,
        params: &[GpuCycleParams],
        gears: usize,
        table: &[[f32; 2]],
        intervals: &[crate::model::trace::Interval],
        has_grade: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<crate::model::energy::CycleSums>> {
        if params.is_empty() {
            return Ok(vec![]);
        }
        let gears = gears.clamp(1, crate::model::MAX_GEARS);
        let (layout, pipeline) = self.cycle_kernel(!table.is_empty(), gears as u32)?;
        let pipeline = &pipeline;
        let n_cfg = params.len() / gears;
        let dev = &self.device;
        use wgpu::BufferUsages as U;
        let state_size = std::mem::size_of::<GpuCycleState>() as u64;
        let param_size = std::mem::size_of::<GpuCycleParams>() as u64;
        let chunk = self.max_chunk.min(n_cfg.div_ceil(WORKGROUP as usize) * WORKGROUP as usize);
        let mk = |label, size: u64, usage| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let settings_buf =
            mk("cycle-settings", std::mem::size_of::<GpuCycleSettings>() as u64, U::UNIFORM | U::COPY_DST);
        let params_buf = mk("cycle-params", (chunk * gears) as u64 * param_size, U::STORAGE | U::COPY_DST);
        let states_buf = mk("cycle-states", chunk as u64 * state_size, U::STORAGE | U::COPY_DST | U::COPY_SRC);
        let staging = mk("cycle-staging", chunk as u64 * state_size, U::MAP_READ | U::COPY_DST);
        let trace: Vec<[f32; 4]> = intervals
            .iter()
            .map(|i| [i.dt_s as f32, i.v_mean_m_s as f32, i.accel_m_s2 as f32, i.sin_grade as f32])
            .collect();
        let trace_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cycle-trace"),
            contents: bytemuck::cast_slice(&trace),
            usage: U::STORAGE,
        });
        let table_data: Vec<[f32; 2]> = if table.is_empty() { vec![[0.0, 0.0]] } else { table.to_vec() };
        let table_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cycle-table"),
            contents: bytemuck::cast_slice(&table_data),
            usage: U::STORAGE,
        });
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cycle"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: settings_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: params_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: trace_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: table_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: states_buf.as_entire_binding() },
            ],
        });
        self.check_errors()?;
        let n_iv = intervals.len() as u32;
        let mut out = Vec::with_capacity(n_cfg);
        for part in params.chunks(chunk * gears) {
            let n = part.len() / gears;
            self.queue.write_buffer(&params_buf, 0, bytemuck::cast_slice(part));
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cycle-init") });
            enc.clear_buffer(&states_buf, 0, Some(n as u64 * state_size));
            self.queue.submit([enc.finish()]);
            let seg = ((CYCLE_SEGMENT_EVALS / n as u64).max(1) as u32).min(n_iv);
            let mut begin = 0u32;
            while begin < n_iv {
                let count = seg.min(n_iv - begin);
                let st = GpuCycleSettings {
                    n_cells: n as u32,
                    n_table: table.len() as u32,
                    interval_begin: begin,
                    interval_count: count,
                    has_grade: has_grade as u32,
                    one: 1.0,
                    _pad0: 0,
                    _pad1: 0,
                };
                self.queue.write_buffer(&settings_buf, 0, bytemuck::bytes_of(&st));
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cycle") });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("cycle"),
                        timestamp_writes: None,
                    });
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups((n as u32).div_ceil(WORKGROUP), 1, 1);
                }
                self.queue.submit([enc.finish()]);
                self.wait()?;
                begin += count;
            }
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cycle-read") });
            enc.copy_buffer_to_buffer(&states_buf, 0, &staging, 0, n as u64 * state_size);
            self.queue.submit([enc.finish()]);
            let sums = self.read_with(&staging, n as u64 * state_size, |bytes| {
                bytemuck::pod_collect_to_vec::<u8, GpuCycleState>(bytes)
                    .iter()
                    .map(GpuCycleState::sums)
                    .collect::<Vec<_>>()
            })?;
            out.extend(sums);
            progress(n as u64);
        }
        Ok(out)
    }

    /// Configurations per chunk on this device.
    pub fn max_chunk(&self) -> usize {
        self.max_chunk
    }

    fn check_errors(&self) -> Result<()> {
        let mut e = self.errors.lock().expect("error list");
        if e.is_empty() {
            return Ok(());
        }
        let msg = format!("{}: {}", self.info.name, e.join("; "));
        e.clear();
        Err(Error::Gpu(msg))
    }

    fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(format!("{}: waiting for the device failed: {e}", self.info.name)))?;
        self.check_errors()
    }

    /// Map a MAP_READ buffer and copy out its first `bytes` bytes.
    fn read(&self, buf: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>> {
        self.read_with(buf, bytes, |d| d.to_vec())
    }

    /// Map a MAP_READ buffer and hand its first `bytes` bytes to `f` (no intermediate copy).
    fn read_with<T>(&self, buf: &wgpu::Buffer, bytes: u64, f: impl FnOnce(&[u8]) -> T) -> Result<T> {
        let slot: Arc<Mutex<Option<std::result::Result<(), wgpu::BufferAsyncError>>>> = Arc::new(Mutex::new(None));
        let s2 = slot.clone();
        buf.map_async(wgpu::MapMode::Read, 0..bytes, move |r| {
            *s2.lock().expect("map slot") = Some(r);
        });
        self.wait()?;
        match slot.lock().expect("map slot").take() {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(Error::Gpu(format!("{}: reading results failed: {e}", self.info.name))),
            None => return Err(Error::Gpu(format!("{}: the device never returned the results", self.info.name))),
        }
        let data = {
            let view = buf
                .get_mapped_range(0..bytes)
                .map_err(|e| Error::Gpu(format!("{}: reading results failed: {e}", self.info.name)))?;
            f(&view)
        };
        buf.unmap();
        Ok(data)
    }

    /// Integrate a batch ([`GpuBatch`]) and return the crossing records. `progress(n)` is
    /// told configuration-steps done.
    pub fn run(
        &self,
        batch: GpuBatch<'_>,
        s: &SimSettings,
        stop: StopRule,
        progress: &dyn Fn(u64),
    ) -> Result<Vec<RawRun>> {
        let GpuBatch { params, gears, table, simple } = batch;
        let n_steps = s.n_steps();
        // A multiple of GROUP_CELLS, so the padded tail of the last chunk still fits.
        let chunk = self.max_chunk.min(params.len().div_ceil(GROUP_CELLS) * GROUP_CELLS);
        let state_size = std::mem::size_of::<GpuState>() as u64;
        let dev = &self.device;
        let mk = |label, size: u64, usage| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        use wgpu::BufferUsages as U;
        let settings_buf = mk("settings", std::mem::size_of::<GpuSettings>() as u64, U::UNIFORM | U::COPY_DST);
        let params_buf = mk("params", chunk as u64 * std::mem::size_of::<GpuParams>() as u64, U::STORAGE | U::COPY_DST);
        let states_buf = mk("states", chunk as u64 * state_size, U::STORAGE | U::COPY_DST | U::COPY_SRC);
        let staging = mk("staging", chunk as u64 * state_size, U::MAP_READ | U::COPY_DST);
        let active_buf = mk("active", 4, U::STORAGE | U::COPY_DST | U::COPY_SRC);
        let active_read = mk("active-read", 4, U::MAP_READ | U::COPY_DST);
        let table_data: Vec<[f32; 2]> = if table.is_empty() { vec![[0.0, 0.0]] } else { table.to_vec() };
        let table_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("table"),
            contents: bytemuck::cast_slice(&table_data),
            usage: U::STORAGE,
        });
        // Gearboxes: one per configuration, or one unused entry without them.
        let gear_size = std::mem::size_of::<GpuGearParams>() as u64;
        let gears_buf =
            mk("gears", if gears.is_empty() { gear_size } else { chunk as u64 * gear_size }, U::STORAGE | U::COPY_DST);
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scan"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: settings_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: params_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: states_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: table_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: active_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: gears_buf.as_entire_binding() },
            ],
        });
        let spec = Spec {
            rk4: s.integrator == super::Integrator::Rk4,
            table: !table.is_empty(),
            n_speed: s.speed_targets_m_s.len().clamp(1, super::MAX_SPEED_TARGETS) as u32,
            n_dist: s.distance_targets_m.len().clamp(1, super::MAX_DISTANCE_TARGETS) as u32,
            stop_early: stop == StopRule::AllEvents,
            simple,
            gears: !gears.is_empty(),
        };
        let pipeline = {
            let mut cache = self.pipelines.lock().expect("pipeline cache");
            cache.entry(spec).or_insert_with(|| make_pipeline(dev, &self.pipeline_layout, &self.module, spec)).clone()
        };
        self.check_errors()?;
        let mut out = Vec::with_capacity(params.len());
        let learned = *self.rate.lock().expect("rate");
        let trace = self.trace;
        let target_s = if self.is_software { SEGMENT_TARGET_SOFTWARE_S } else { SEGMENT_TARGET_S };
        let t_run = Instant::now();
        for (ci, part) in params.chunks(chunk).enumerate() {
            let n = part.len();
            // The kernel takes configurations four at a time: pad with copies of the last.
            let n_pad = n.div_ceil(PER_INVOCATION) * PER_INVOCATION;
            let mut padded = part.to_vec();
            padded.resize(n_pad, part[n - 1]);
            if !gears.is_empty() {
                let mut g = gears[ci * chunk..ci * chunk + n].to_vec();
                g.resize(n_pad, g[n - 1]);
                self.queue.write_buffer(&gears_buf, 0, bytemuck::cast_slice(&g));
            }
            let mut gs = GpuSettings::new(s, n_pad as u32, table.len() as u32);
            self.queue.write_buffer(&params_buf, 0, bytemuck::cast_slice(&padded));
            // Standstill is the all-zero state (the kernel stores step + 1 of a crossing, 0 for
            // none), so the device clears the buffer instead of the host uploading it.
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("init") });
            enc.clear_buffer(&states_buf, 0, Some(n_pad as u64 * state_size));
            self.queue.submit([enc.finish()]);
            let groups = (n_pad as u32).div_ceil(WORKGROUP * 4 * spec.sets());
            if trace {
                eprintln!("gpu chunk: {n} cells, set-up {:.4} s", t_run.elapsed().as_secs_f64());
            }
            let mut seg_steps: u32 = match learned {
                Some(r) => ((target_s * r / n_pad as f64) as u32).clamp(16, 1 << 16),
                None => 64,
            };
            let mut k = 0u32;
            while k < n_steps {
                let count = seg_steps.min(n_steps - k);
                gs.step_begin = k;
                gs.step_count = count;
                self.queue.write_buffer(&settings_buf, 0, bytemuck::bytes_of(&gs));
                self.queue.write_buffer(&active_buf, 0, &[0u8; 4]);
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("segment") });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("steps"),
                        timestamp_writes: None,
                    });
                    pass.set_pipeline(&pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(groups, 1, 1);
                }
                enc.copy_buffer_to_buffer(&active_buf, 0, &active_read, 0, 4);
                let t0 = Instant::now();
                self.queue.submit([enc.finish()]);
                let active = u32::from_le_bytes(self.read(&active_read, 4)?.try_into().expect("4 bytes"));
                let took = t0.elapsed().as_secs_f64();
                if self.lose_device {
                    self.device.destroy();
                }
                if trace {
                    eprintln!("gpu segment: {n} cells x {count} steps in {took:.4} s ({active} unfinished)");
                }
                progress(n as u64 * count as u64);
                k += count;
                // Size the next segment to take about SEGMENT_TARGET_S.
                if took > 1e-3 {
                    *self.rate.lock().expect("rate") = Some(n_pad as f64 * count as f64 / took);
                }
                let scale = (target_s / took.max(1e-4)).clamp(0.25, 4.0);
                seg_steps = ((seg_steps as f64 * scale) as u32).clamp(16, 1 << 16);
                if stop == StopRule::AllEvents && active == 0 {
                    progress(n as u64 * (n_steps - k) as u64);
                    break;
                }
            }
            let t_read = Instant::now();
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
            enc.copy_buffer_to_buffer(&states_buf, 0, &staging, 0, n as u64 * state_size);
            self.queue.submit([enc.finish()]);
            let raws = self.read_with(&staging, n as u64 * state_size, |bytes| {
                use rayon::prelude::*;
                match bytemuck::try_cast_slice::<u8, GpuState>(bytes) {
                    Ok(states) => states.par_iter().map(GpuState::to_raw).collect::<Vec<_>>(),
                    // A mapping without the struct's alignment: copy into an aligned Vec first.
                    Err(_) => {
                        bytemuck::pod_collect_to_vec::<u8, GpuState>(bytes).par_iter().map(GpuState::to_raw).collect()
                    }
                }
            })?;
            if out.is_empty() {
                out = raws;
            } else {
                out.extend(raws);
            }
            if trace {
                eprintln!("gpu chunk: readback {:.4} s", t_read.elapsed().as_secs_f64());
            }
        }
        if trace {
            eprintln!("gpu run: {:.4} s", t_run.elapsed().as_secs_f64());
        }
        Ok(out)
    }
}
