//! The WGSL kernels on a wgpu adapter (headless, no window system), laid out as wgpu's
//! compute examples are: the device handed in or opened once ([`context`]); per kernel a
//! module, layouts, pipelines and buffers made once and reused across segments, chunks and
//! calls ([`scan_kernel`], [`cycle_kernel`]); one chunk / segment / readback loop for both
//! ([`dispatch`]); the source composed from generated structs and shared WGSL ([`shader`]).
//!
//! [`adapters`] lists what wgpu finds; [`GpuContext::open`] picks one and opens a device on
//! it, or [`GpuContext::on_device`] takes a device and queue the caller already has.
//! [`GpuContext::run`] integrates a batch of configurations, [`GpuContext::run_cycle`] drives
//! them over a cycle. Errors (validation, out of memory, device lost) are caught and
//! returned, never panics.

mod context;
mod cycle_kernel;
mod device;
mod dispatch;
mod scan_kernel;
pub mod shader;

pub use context::GpuContext;
pub use cycle_kernel::{CycleRun, GpuMap};
pub use device::{AdapterSummary, Device, adapters, device_descriptor, find_adapter, hardware_gpu_possible};
pub use scan_kernel::GpuBatch;
