//! The device: adapters, opening one (or taking a device the caller opened), its limits,
//! error capture, waiting and reading back. A leaf: the dispatch loop and the kernels take a
//! `&Device`; the context ([`super::context`]) holds one with the kernels.

use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};

/// wgpu's messages span lines; errors here are one line.
pub(super) fn one_line(s: &str) -> String {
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

/// Whether this machine has a device node through which a driver reaches a hardware GPU:
/// on Linux, a DRM render node (`/dev/dri/renderD*`: the Mesa and AMD drivers), NVIDIA's
/// (`/dev/nvidiactl`), WSL's (`/dev/dxg`), Arm Mali's or Qualcomm Adreno's. Without one,
/// every adapter wgpu could find runs on the CPU. Elsewhere there is no such cheap test:
/// `true`.
pub fn hardware_gpu_possible() -> bool {
    #[cfg(target_os = "linux")]
    {
        let render_node = std::fs::read_dir("/dev/dri")
            .map(|d| d.flatten().any(|e| e.file_name().to_string_lossy().starts_with("renderD")))
            .unwrap_or(false);
        render_node
            || ["/dev/nvidiactl", "/dev/nvidia0", "/dev/dxg", "/dev/mali0", "/dev/kgsl-3d0"]
                .iter()
                .any(|p| std::path::Path::new(p).exists())
    }
    #[cfg(not(target_os = "linux"))]
    true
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

/// What bounds a kernel's chunk: its largest per-configuration buffer's bytes per
/// configuration, the configurations one workgroup takes, and the multiple a chunk must be.
#[derive(Clone, Copy, Debug)]
pub(super) struct ChunkShape {
    pub bytes_per_config: u64,
    pub per_group: usize,
    pub multiple: usize,
}

/// Most configurations per chunk (bounds device memory: 116 B state + 64 B params each).
pub(super) const MAX_CHUNK: usize = 1 << 20;

/// Most configurations per chunk: every per-configuration buffer within one storage binding
/// of `max_binding_bytes`, at most `max_groups` workgroups, and at most [`MAX_CHUNK`]; a
/// multiple of `shape.multiple`. `None` where not even one multiple fits.
pub(super) fn chunk_cells(max_binding_bytes: u64, max_groups: usize, shape: ChunkShape) -> Option<usize> {
    let by_binding = (max_binding_bytes / shape.bytes_per_config.max(1)) as usize;
    let cells = by_binding.min(max_groups.saturating_mul(shape.per_group)).min(MAX_CHUNK);
    let cells = cells / shape.multiple * shape.multiple;
    (cells > 0).then_some(cells)
}

/// An open device: its queue, limits and error capture, and what the runs on it measure.
pub struct Device {
    pub info: AdapterSummary,
    /// Whether the adapter is a software rasteriser on the CPU (lavapipe, SwiftShader).
    pub is_software: bool,
    pub(super) device: wgpu::Device,
    pub(super) queue: wgpu::Queue,
    /// The largest storage binding the device allows [bytes].
    max_binding_bytes: u64,
    /// The most workgroups one dispatch may have along x.
    max_groups: usize,
    errors: Arc<Mutex<Vec<String>>>,
    /// Measured configuration-steps per second of the last segment, to size the first
    /// segment of the next run.
    pub(super) rate: Mutex<Option<f64>>,
    /// `DRIVESPACE_GPU_TRACE` set when the device was opened: print per-chunk and
    /// per-segment timings on stderr.
    pub(super) trace: bool,
    /// Test seam: destroy the device after the first segment of a run (only
    /// [`super::GpuContext::losing_device_after_first_segment`] sets it).
    pub(super) lose_device: bool,
    /// Device buffers made so far (kernels reuse theirs across calls; see [`Self::buffers_made`]).
    pub(super) buffers_made: std::sync::atomic::AtomicUsize,
    /// Nanoseconds spent in dispatch segments so far, submit to completion (see
    /// [`Self::dispatch_seconds`]).
    pub(super) dispatch_ns: std::sync::atomic::AtomicU64,
}

impl Device {
    /// Take a device and queue opened on the adapter described by `info`, installing the
    /// device's uncaptured-error and device-lost handlers, so that failures come back as
    /// errors of the runs.
    pub fn new(info: &wgpu::AdapterInfo, device: wgpu::Device, queue: wgpu::Queue) -> Device {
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
        Device {
            is_software: info.device_type == wgpu::DeviceType::Cpu,
            info: summary(&info),
            max_binding_bytes: limits.max_storage_buffer_binding_size.min(limits.max_buffer_size),
            max_groups: limits.max_compute_workgroups_per_dimension as usize,
            device,
            queue,
            errors,
            rate: Mutex::new(None),
            trace: std::env::var_os("DRIVESPACE_GPU_TRACE").is_some(),
            lose_device: false,
            buffers_made: std::sync::atomic::AtomicUsize::new(0),
            dispatch_ns: std::sync::atomic::AtomicU64::new(0),
        }
    }

    /// How many device buffers the kernels have made so far: a repeated run of the same size
    /// makes none (buffers, bind groups and pipelines are reused).
    pub fn buffers_made(&self) -> usize {
        self.buffers_made.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Seconds spent in the kernels' dispatch segments since the context was opened, each
    /// from its submit to its completion: the device's share of a run, without the host's
    /// packing, uploads and readbacks. `bench` reports throughput over it as the kernel's.
    pub fn dispatch_seconds(&self) -> f64 {
        self.dispatch_ns.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
    }

    /// Configurations per chunk of a kernel of `shape` on this device (see [`chunk_cells`]);
    /// an error where not even one workgroup's configurations fit in a binding.
    pub(super) fn chunk_cells(&self, shape: ChunkShape) -> Result<usize> {
        chunk_cells(self.max_binding_bytes, self.max_groups, shape).ok_or_else(|| {
            Error::Gpu(format!(
                "{}: a storage binding of at most {} bytes cannot hold {} configurations of {} bytes",
                self.info.name, self.max_binding_bytes, shape.multiple, shape.bytes_per_config
            ))
        })
    }

    pub(super) fn check_errors(&self) -> Result<()> {
        let mut e = self.errors.lock().expect("error list");
        if e.is_empty() {
            return Ok(());
        }
        let msg = format!("{}: {}", self.info.name, e.join("; "));
        e.clear();
        Err(Error::Gpu(msg))
    }

    pub(super) fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(format!("{}: waiting for the device failed: {e}", self.info.name)))?;
        self.check_errors()
    }

    /// Map a MAP_READ buffer and hand its first `bytes` bytes to `f` (no intermediate copy).
    pub(super) fn read_with<T>(&self, buf: &wgpu::Buffer, bytes: u64, f: impl FnOnce(&[u8]) -> T) -> Result<T> {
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

    /// A pipeline of `module`'s `main` with these override constants, its compile errors
    /// returned (one line) rather than left to the uncaptured-error handler.
    pub(super) fn pipeline(
        device: &wgpu::Device,
        adapter: &str,
        kernel: &str,
        layout: &wgpu::PipelineLayout,
        module: &wgpu::ShaderModule,
        constants: &[(&str, f64)],
    ) -> Result<wgpu::ComputePipeline> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let p = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel),
            layout: Some(layout),
            module,
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
            cache: None,
        });
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(Error::Gpu(format!(
                "{adapter}: the {kernel} kernel does not compile: {}",
                one_line(&e.to_string())
            ))),
            None => Ok(p),
        }
    }
}
