//! The one chunk / segment / readback loop of both kernels ([`Device::run_plan`]), over
//! buffers each kernel keeps between calls ([`Buffers`]).
//!
//! A batch runs in chunks that respect the adapter's limits; each chunk in segments of steps
//! (or intervals) with the state kept on the device between dispatches — so progress can be
//! reported, cells that reached every event stop early, and no single dispatch runs long
//! enough to trip a driver watchdog (segments are sized from the measured time of the last).

use std::time::Instant;

use super::device::Device;
use crate::error::Result;

pub(super) const WORKGROUP: u32 = 64;
/// Most configurations per invocation (two sets of vec4 lanes in the acceleration kernel).
pub(super) const PER_INVOCATION: usize = 8;
/// Most configurations per workgroup; chunks are multiples of it.
pub(super) const GROUP_CELLS: usize = WORKGROUP as usize * PER_INVOCATION;
/// Target wall time of one dispatch segment on a hardware adapter: well under any driver
/// watchdog's seconds, long enough that the fixed cost of a dispatch stays small.
const SEGMENT_TARGET_S: f64 = 0.4;
/// The same on a software adapter (lavapipe runs on the CPU: no watchdog), where each
/// dispatch costs tens of ms of state traffic.
const SEGMENT_TARGET_SOFTWARE_S: f64 = 1.5;

/// Most loop iterations one invocation may run in a dispatch on a software adapter: Mesa's
/// llvmpipe (lavapipe) ends every loop of an invocation once 65 535 iterations of them all
/// have run (its guard against endless loops), silently; a dispatch stays under it with
/// room for the loops outside the steps.
const SOFTWARE_LOOP_BUDGET: u32 = 60_000;

/// The number of binary-search halvings over `n` points, plus the loop's last test.
pub(super) fn search_loops(n: usize) -> u32 {
    usize::BITS - n.max(1).leading_zeros() + 1
}

/// A bind-group layout of a uniform at binding 0 and storage buffers at 1.. (`read_only`
/// per buffer), and its pipeline layout.
pub(super) fn compute_layout(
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

/// One buffer, grown (never shrunk) as calls need.
struct Slot {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buf: Option<wgpu::Buffer>,
    size: u64,
}

impl Slot {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Slot {
        Slot { label, usage, buf: None, size: 0 }
    }

    /// At least `size` bytes; whether a new buffer was made.
    fn ensure(&mut self, ctx: &Device, size: u64) -> bool {
        let dev = &ctx.device;
        let size = size.max(16).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        if self.buf.is_some() && self.size >= size {
            return false;
        }
        self.buf = Some(dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.label),
            size,
            usage: self.usage,
            mapped_at_creation: false,
        }));
        self.size = size;
        ctx.buffers_made.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        true
    }

    fn get(&self) -> &wgpu::Buffer {
        self.buf.as_ref().expect("ensured before use")
    }
}

/// A kernel's buffers by binding (binding 0 is always the settings uniform) and the two
/// readback buffers,
/// made on first use and reused across segments, chunks and calls; the bind group is made
/// again only when a buffer is.
pub(super) struct Buffers {
    label: &'static str,
    layout: wgpu::BindGroupLayout,
    slots: Vec<Slot>,
    /// Readback of the state buffer.
    staging: Slot,
    /// Readback of the unfinished counter (kernels that stop early).
    counter_read: Slot,
    bind: Option<wgpu::BindGroup>,
}

impl Buffers {
    /// `bindings[j]`: the label and usage of binding `j`.
    pub(super) fn new(
        label: &'static str,
        layout: wgpu::BindGroupLayout,
        bindings: &[(&'static str, wgpu::BufferUsages)],
    ) -> Buffers {
        use wgpu::BufferUsages as U;
        Buffers {
            label,
            layout,
            slots: bindings.iter().map(|(l, u)| Slot::new(l, *u)).collect(),
            staging: Slot::new("staging", U::MAP_READ | U::COPY_DST),
            counter_read: Slot::new("counter-read", U::MAP_READ | U::COPY_DST),
            bind: None,
        }
    }

    /// Make binding `j` at least `size` bytes.
    pub(super) fn ensure(&mut self, ctx: &Device, j: usize, size: u64) {
        if self.slots[j].ensure(ctx, size) {
            self.bind = None;
        }
    }

    /// Write `bytes` at the start of binding `j` (grown to hold them).
    pub(super) fn write(&mut self, ctx: &Device, j: usize, bytes: &[u8]) {
        self.ensure(ctx, j, bytes.len() as u64);
        if !bytes.is_empty() {
            ctx.queue.write_buffer(self.slots[j].get(), 0, bytes);
        }
    }

    fn buffer(&self, j: usize) -> &wgpu::Buffer {
        self.slots[j].get()
    }

    fn bind_group(&mut self, ctx: &Device) -> &wgpu::BindGroup {
        if self.bind.is_none() {
            let entries: Vec<wgpu::BindGroupEntry> = self
                .slots
                .iter()
                .enumerate()
                .map(|(j, s)| wgpu::BindGroupEntry { binding: j as u32, resource: s.get().as_entire_binding() })
                .collect();
            self.bind = Some(ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(self.label),
                layout: &self.layout,
                entries: &entries,
            }));
        }
        self.bind.as_ref().expect("made above")
    }
}

/// How a chunk's steps are cut into dispatches.
#[derive(Clone, Copy)]
pub(super) enum Segments {
    /// Sized to take about the target time, from the rate measured on the last segment
    /// (remembered across calls).
    Timed,
    /// A fixed number of steps per configuration count: `evals / n` steps per dispatch.
    Evals(u64),
}

/// What progress counts.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Progress {
    /// Configuration-steps, after every segment.
    ConfigSteps,
    /// Configurations, after every chunk.
    Configs,
}

/// A chunk's inputs, `per` entries per configuration, padded to `n_pad` configurations with
/// copies of its last one; borrowed where no padding is needed (a copy of every chunk's
/// inputs cost a software adapter's run a few per cent).
pub(super) fn padded<T: Clone>(part: &[T], n_pad: usize, per: usize) -> std::borrow::Cow<'_, [T]> {
    let n = part.len() / per;
    if n_pad <= n || part.is_empty() {
        return std::borrow::Cow::Borrowed(part);
    }
    let mut v = Vec::with_capacity(n_pad * per);
    v.extend_from_slice(part);
    let last = &part[part.len() - per..];
    (n..n_pad).for_each(|_| v.extend_from_slice(last));
    std::borrow::Cow::Owned(v)
}

/// One kernel run, as [`Device::run_plan`] takes it.
pub(super) struct Plan<'a, T> {
    pub kernel: &'static str,
    pub pipeline: &'a wgpu::ComputePipeline,
    /// Configurations in all, and per chunk at most (a multiple of `pad`).
    pub n: usize,
    pub chunk: usize,
    /// Configurations per invocation: a chunk is padded to a multiple of it.
    pub pad: usize,
    /// Configurations per workgroup.
    pub per_group: usize,
    /// Steps (or intervals) per configuration.
    pub steps: u32,
    /// An upper bound of the loop iterations one invocation runs per step (the step loop's
    /// own included): on a software adapter a dispatch runs at most
    /// `SOFTWARE_LOOP_BUDGET / loops_per_step` steps.
    pub loops_per_step: u32,
    pub segments: Segments,
    /// Binding of the unfinished-configurations counter, read after every segment.
    pub counter: Option<usize>,
    /// Stop a chunk once the counter reads 0.
    pub stop_when_done: bool,
    /// Binding of the state buffer (cleared before each chunk: standstill is all zeros).
    pub state_binding: usize,
    pub state_size: u64,
    /// Upload one chunk's inputs: `(buffers, first configuration, configurations, padded)`.
    pub upload: &'a dyn Fn(&mut Buffers, usize, usize, usize),
    /// The settings uniform of one segment: `(padded configurations, first step, steps)`.
    pub settings: &'a dyn Fn(usize, u32, u32) -> Vec<u8>,
    /// The chunk's states, read back, as results.
    pub decode: &'a dyn Fn(&[u8]) -> Vec<T>,
    pub progress: Progress,
}

impl Device {
    /// The one chunk / segment / readback loop of both kernels.
    pub(super) fn run_plan<T>(&self, b: &mut Buffers, plan: &Plan<'_, T>, progress: &dyn Fn(u64)) -> Result<Vec<T>> {
        let dev = &self.device;
        let target_s = if self.is_software { SEGMENT_TARGET_SOFTWARE_S } else { SEGMENT_TARGET_S };
        let t_run = Instant::now();
        let mut out: Vec<T> = Vec::with_capacity(plan.n);
        let mut start = 0;
        while start < plan.n {
            let n = plan.chunk.min(plan.n - start);
            let n_pad = n.div_ceil(plan.pad) * plan.pad;
            (plan.upload)(b, start, n, n_pad);
            b.ensure(self, plan.state_binding, n_pad as u64 * plan.state_size);
            b.staging.ensure(self, n as u64 * plan.state_size);
            if let Some(c) = plan.counter {
                b.ensure(self, c, 4);
                b.counter_read.ensure(self, 4);
            }
            b.ensure(self, 0, (plan.settings)(n_pad, 0, 0).len() as u64);
            // Standstill (and empty sums) is the all-zero state: the device clears it.
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("init") });
            enc.clear_buffer(b.buffer(plan.state_binding), 0, Some(n_pad as u64 * plan.state_size));
            self.queue.submit([enc.finish()]);
            let groups = (n_pad as u32).div_ceil(plan.per_group as u32);
            if self.trace {
                eprintln!("gpu {} chunk: {n} cells, set-up {:.4} s", plan.kernel, t_run.elapsed().as_secs_f64());
            }
            let mut seg: u32 = match plan.segments {
                Segments::Timed => match *self.rate.lock().expect("rate") {
                    Some(r) => ((target_s * r / n_pad as f64) as u32).clamp(16, 1 << 16),
                    None => 64,
                },
                Segments::Evals(e) => (e / n as u64).max(1).min(u32::MAX as u64) as u32,
            };
            let cap =
                if self.is_software { (SOFTWARE_LOOP_BUDGET / plan.loops_per_step.max(1)).max(1) } else { u32::MAX };
            let mut k = 0u32;
            while k < plan.steps {
                let count = seg.min(plan.steps - k).min(cap);
                b.write(self, 0, &(plan.settings)(n_pad, k, count));
                if let Some(c) = plan.counter {
                    b.write(self, c, &[0u8; 4]);
                }
                let bind = b.bind_group(self).clone();
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("segment") });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(plan.kernel),
                        timestamp_writes: None,
                    });
                    pass.set_pipeline(plan.pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(groups, 1, 1);
                }
                if let Some(c) = plan.counter {
                    enc.copy_buffer_to_buffer(b.buffer(c), 0, b.counter_read.get(), 0, 4);
                }
                let t0 = Instant::now();
                self.queue.submit([enc.finish()]);
                let active = match plan.counter {
                    Some(_) => {
                        Some(self.read_with(b.counter_read.get(), 4, |d| u32::from_le_bytes([d[0], d[1], d[2], d[3]]))?)
                    }
                    None => {
                        self.wait()?;
                        None
                    }
                };
                let took_time = t0.elapsed();
                self.dispatch_ns.fetch_add(took_time.as_nanos() as u64, std::sync::atomic::Ordering::Relaxed);
                let took = took_time.as_secs_f64();
                if self.lose_device {
                    self.device.destroy();
                }
                if self.trace {
                    eprintln!(
                        "gpu {} segment: {n} cells x {count} steps in {took:.4} s ({} unfinished)",
                        plan.kernel,
                        active.map_or("-".into(), |a| a.to_string())
                    );
                }
                if plan.progress == Progress::ConfigSteps {
                    progress(n as u64 * count as u64);
                }
                k += count;
                if let Segments::Timed = plan.segments {
                    // Size the next segment to take about the target time.
                    if took > 1e-3 {
                        *self.rate.lock().expect("rate") = Some(n_pad as f64 * count as f64 / took);
                    }
                    let scale = (target_s / took.max(1e-4)).clamp(0.25, 4.0);
                    seg = ((seg as f64 * scale) as u32).clamp(16, 1 << 16);
                }
                if plan.stop_when_done && active == Some(0) {
                    if plan.progress == Progress::ConfigSteps {
                        progress(n as u64 * (plan.steps - k) as u64);
                    }
                    break;
                }
            }
            let t_read = Instant::now();
            let bytes = n as u64 * plan.state_size;
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
            enc.copy_buffer_to_buffer(b.buffer(plan.state_binding), 0, b.staging.get(), 0, bytes);
            self.queue.submit([enc.finish()]);
            let results = self.read_with(b.staging.get(), bytes, plan.decode)?;
            if out.is_empty() {
                out = results;
            } else {
                out.extend(results);
            }
            if plan.progress == Progress::Configs {
                progress(n as u64);
            }
            if self.trace {
                eprintln!("gpu {} chunk: readback {:.4} s", plan.kernel, t_read.elapsed().as_secs_f64());
            }
            start += n;
        }
        if self.trace {
            eprintln!("gpu {} run: {:.4} s", plan.kernel, t_run.elapsed().as_secs_f64());
        }
        Ok(out)
    }
}
