//! The context: a device ([`Device`]) with the kernels' pipelines and buffers, built once
//! and reused for every chunk and every call. The kernels ([`super::scan_kernel`],
//! [`super::cycle_kernel`]) run on the device; the context only holds them.

use std::sync::Mutex;

use super::cycle_kernel::{CycleKernel, CycleRun};
use super::device::{ChunkShape, Device, device_descriptor, find_adapter};
use super::scan_kernel::{GpuBatch, ScanKernel};
use crate::error::{Error, Result};
use crate::model::energy::CycleSums;
use crate::model::trace::Interval;
use crate::sim::params::{GpuCycleParams, GpuParams, GpuState};
use crate::sim::{Outcome, SimSettings, StopRule};

/// The chunk shape of a one-gear acceleration run: its state or parameters, whichever is
/// larger, and whole workgroups of the scan kernel.
fn one_gear_shape() -> ChunkShape {
    let group = super::dispatch::GROUP_CELLS;
    let bytes_per_config = std::mem::size_of::<GpuState>().max(std::mem::size_of::<GpuParams>()) as u64;
    ChunkShape { bytes_per_config, per_group: group, multiple: group }
}

/// A device with the kernels' pipelines and buffers, built once and reused for every chunk
/// and every call. It reads as its [`Device`] (`ctx.info`, `ctx.buffers_made()`).
pub struct GpuContext {
    device: Device,
    /// The acceleration kernel (built when the context is, so a broken kernel fails at open).
    scan: Mutex<ScanKernel>,
    /// The drive-cycle kernel, built on first use.
    cycle: Mutex<Option<CycleKernel>>,
}

impl std::ops::Deref for GpuContext {
    type Target = Device;
    fn deref(&self) -> &Device {
        &self.device
    }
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
    /// by `info` (for instance with [`super::device_descriptor`]), as wgpu's compute examples hand
    /// theirs in. The context installs the device's uncaptured-error and device-lost
    /// handlers, so that failures come back as errors of the runs; give it a device of its
    /// own, or one whose handlers the caller does not need.
    pub fn on_device(info: &wgpu::AdapterInfo, device: wgpu::Device, queue: wgpu::Queue) -> Result<GpuContext> {
        let device = Device::new(info, device, queue);
        let scan = ScanKernel::new(&device.device, &device.info.name)?;
        // A device whose bindings cannot hold one workgroup fails at open, not at its first run.
        device
            .chunk_cells(one_gear_shape())
            .map_err(|_| Error::Gpu(format!("{}: storage buffers too small for one workgroup", device.info.name)))?;
        Ok(GpuContext { device, scan: Mutex::new(scan), cycle: Mutex::new(None) })
    }

    /// Test seam: the same context, which destroys its device for real after the first
    /// segment of a run, to exercise the device-lost path end to end (tests/gpu.rs).
    #[doc(hidden)]
    pub fn losing_device_after_first_segment(mut self) -> Self {
        self.device.lose_device = true;
        self
    }

    /// Configurations per chunk of a one-gear acceleration run on this device.
    pub fn max_chunk(&self) -> usize {
        self.device.chunk_cells(one_gear_shape()).unwrap_or(0)
    }

    /// Integrate a batch ([`GpuBatch`]) and return each configuration's outcome (finished from
    /// its crossing record in f64). `progress(n)` is told configuration-steps done.
    pub fn run(
        &self,
        batch: GpuBatch<'_>,
        s: &SimSettings,
        stop: StopRule,
        progress: &dyn Fn(u64),
    ) -> Result<Vec<Outcome>> {
        self.scan.lock().expect("scan kernel").run(&self.device, batch, s, stop, progress)
    }

    /// Every configuration over the shared `intervals` (see [`CycleRun`]): the sums.
    /// `progress(n)` is told configurations done.
    pub fn run_cycle(
        &self,
        params: &[GpuCycleParams],
        run: &CycleRun<'_>,
        intervals: &[Interval],
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<CycleSums>> {
        self.with_cycle(|k, d| k.run_cycle(d, params, run, intervals, progress))
    }

    /// The range run of every configuration (`crate::sim::cycle::range_to_reserve`): the
    /// distance to the reserve [m], `None` where there is none.
    pub fn run_range(
        &self,
        params: &[GpuCycleParams],
        run: &CycleRun<'_>,
        intervals: &[Interval],
    ) -> Result<Vec<Option<f64>>> {
        self.with_cycle(|k, d| k.run_range(d, params, run, intervals))
    }

    /// The drive-cycle kernel (built on first use) on this context's device.
    fn with_cycle<T>(&self, f: impl FnOnce(&mut CycleKernel, &Device) -> Result<T>) -> Result<T> {
        let mut guard = self.cycle.lock().expect("cycle kernel");
        let k = guard.get_or_insert_with(|| CycleKernel::new(&self.device.device));
        f(k, &self.device)
    }
}
