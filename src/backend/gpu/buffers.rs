//! The work's plumbing, shared by the kernels' host sides: the reused, growable storage and
//! staging buffers, upload, job-chunked dispatch and the one readback per stage.

use std::ops::Range;
use std::time::Duration;

use super::device::Context;
use super::gpu_err;
use crate::error::Result;
use crate::sim::raycast::CameraPod;

/// How long a readback may wait for the GPU.
const READBACK_TIMEOUT: Duration = Duration::from_secs(60);
/// Workgroups per dimension the kernels may use (WebGPU's guaranteed limit).
const MAX_GROUPS: u32 = 65_535;
/// Jobs per dispatch: under MAX_GROUPS, and a multiple of 64 so that every chunk's offset into
/// the job and flag buffers keeps the 256-byte storage-offset alignment.
const JOB_CHUNK: usize = 65_280;

/// A buffer that is reused and grows when a stage needs more.
pub(super) struct Grow {
    buf: Option<wgpu::Buffer>,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl Grow {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Self {
            buf: None,
            usage,
            label,
        }
    }

    /// The buffer, grown (reallocated, contents dropped) to hold at least `size` bytes.
    pub fn get(&mut self, device: &wgpu::Device, size: u64) -> &wgpu::Buffer {
        let size = size.max(16).next_multiple_of(16);
        if self.buf.as_ref().is_none_or(|b| b.size() < size) {
            // Grow in 1 MiB steps (not powers of two: bindings must stay under the limit).
            let cap = size.next_multiple_of(1 << 20);
            self.buf = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: cap,
                usage: self.usage,
                mapped_at_creation: false,
            }));
        }
        self.buf.as_ref().expect("just created")
    }
}

/// Every stage's buffers, by kernel; uniforms have a fixed size.
pub(super) struct Buffers {
    pub camera: wgpu::Buffer,
    pub scenes: Grow,
    pub ray_jobs: Grow,
    pub depth: Grow,
    pub label: Grow,
    pub points: Grow,
    pub nn_jobs: Grow,
    pub nn_index: Grow,
    pub nn_d2: Grow,
    pub nn_nodes: Grow,
    pub sense_params: wgpu::Buffer,
    pub sense_jobs: Grow,
    pub sense_in_depth: Grow,
    pub sense_in_label: Grow,
    pub sense_depth: Grow,
    pub sense_label: Grow,
    pub sense_point: Grow,
    pub sense_dropped: Grow,
    pub pf_params: wgpu::Buffer,
    pub pf_jobs: Grow,
    pub pf_pos: Grow,
    pub pf_weight: Grow,
    pub pf_out: Grow,
    pub staging: Grow,
}

/// A uniform buffer of `size` bytes.
fn uniform_buffer(device: &wgpu::Device, label: &str, size: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl Buffers {
    /// The uniforms, and every growable buffer still unallocated. The kernels' parameter
    /// blocks are `sense_params` and `pf_params` bytes long (their Pod types live with the
    /// kernels, which use this module, not the other way round).
    pub fn new(device: &wgpu::Device, sense_params: usize, pf_params: usize) -> Self {
        use wgpu::BufferUsages as U;
        let st = U::STORAGE | U::COPY_DST;
        let out = U::STORAGE | U::COPY_SRC;
        Self {
            camera: uniform_buffer(device, "camera", std::mem::size_of::<CameraPod>()),
            scenes: Grow::new("scenes", st),
            ray_jobs: Grow::new("ray jobs", st),
            depth: Grow::new("depth", out),
            label: Grow::new("labels", out),
            points: Grow::new("points", st),
            nn_jobs: Grow::new("nn jobs", st),
            nn_index: Grow::new("nn index", out),
            nn_d2: Grow::new("nn d2", out),
            nn_nodes: Grow::new("nn k-d nodes", st),
            sense_params: uniform_buffer(device, "sense params", sense_params),
            sense_jobs: Grow::new("sense jobs", st),
            sense_in_depth: Grow::new("sense true depth", st),
            sense_in_label: Grow::new("sense true labels", st),
            sense_depth: Grow::new("sense depth", out),
            sense_label: Grow::new("sense labels", out),
            sense_point: Grow::new("sense points", out),
            sense_dropped: Grow::new("sense dropped", out),
            pf_params: uniform_buffer(device, "pf params", pf_params),
            pf_jobs: Grow::new("pf jobs", st),
            pf_pos: Grow::new("pf positions", st | U::COPY_SRC),
            pf_weight: Grow::new("pf weights", st | U::COPY_SRC),
            pf_out: Grow::new("pf per-job results", out),
            staging: Grow::new("staging", U::MAP_READ | U::COPY_DST),
        }
    }
}

/// A binding of `size` bytes at `offset` of `buffer`.
fn bind(buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer,
        offset,
        size: wgpu::BufferSize::new(size),
    })
}

/// The binding of jobs `r` in a buffer holding `bytes` per job.
pub(super) fn bind_jobs<'a>(
    buffer: &'a wgpu::Buffer,
    r: &Range<usize>,
    bytes: usize,
) -> wgpu::BindingResource<'a> {
    bind(buffer, (r.start * bytes) as u64, (r.len() * bytes) as u64)
}

/// Workgroups of 64 invocations along x for `items` per job, within one dispatch.
pub(super) fn x_groups(items: u32) -> Result<u32> {
    let groups = items.div_ceil(64).max(1);
    if groups > MAX_GROUPS {
        return Err(gpu_err(format!(
            "{items} items per job exceed one dispatch ({} at most)",
            MAX_GROUPS * 64
        )));
    }
    Ok(groups)
}

/// One dispatch's bindings (binding i of the layout is entry i) and workgroup counts.
pub(super) type Dispatch<'b> = (Vec<wgpu::BindingResource<'b>>, (u32, u32, u32));

impl Context {
    /// Most pixels one dispatch may cover (16-byte points under the binding limit).
    pub fn max_pixels(&self) -> usize {
        (self.max_binding / 16).min(1 << 24)
    }

    /// Split consecutive jobs into groups whose pixels (or points) fit one binding of the
    /// largest per-item buffer (16-byte points) under the adapter's storage-binding limit.
    pub fn pixel_groups(&self, pixels: impl Iterator<Item = usize>) -> Vec<Range<usize>> {
        let budget = self.max_pixels().max(1);
        let mut groups = Vec::new();
        let (mut start, mut sum, mut n) = (0usize, 0usize, 0usize);
        for (i, px) in pixels.enumerate() {
            if sum + px > budget && i > start {
                groups.push(start..i);
                start = i;
                sum = 0;
            }
            sum += px;
            n = i + 1;
        }
        if n > start {
            groups.push(start..n);
        }
        groups
    }

    /// A command encoder for one stage.
    pub fn encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// Write `data` into `grow` (grown to fit) and return the buffer.
    pub fn upload(&self, grow: &mut Grow, data: &[u8]) -> wgpu::Buffer {
        let b = grow.get(&self.device, data.len() as u64).clone();
        self.queue.write_buffer(&b, 0, data);
        b
    }

    /// Record `kernel` over `n_jobs` jobs in dispatches of at most [`JOB_CHUNK`] jobs (under
    /// the workgroups-per-dimension limit): `chunk(jobs)` gives one dispatch's bindings and
    /// workgroup counts.
    pub fn record_jobs<'b>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        layout: &wgpu::BindGroupLayout,
        n_jobs: usize,
        mut chunk: impl FnMut(Range<usize>) -> Result<Dispatch<'b>>,
    ) -> Result<()> {
        for start in (0..n_jobs).step_by(JOB_CHUNK) {
            let (resources, groups) = chunk(start..(start + JOB_CHUNK).min(n_jobs))?;
            self.record(enc, pipeline, layout, &resources, groups);
        }
        Ok(())
    }

    /// Record one compute pass of `pipeline`: binding i of `layout` is `resources[i]`.
    fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        layout: &wgpu::BindGroupLayout,
        resources: &[wgpu::BindingResource<'_>],
        groups: (u32, u32, u32),
    ) {
        let entries: Vec<wgpu::BindGroupEntry<'_>> = resources
            .iter()
            .enumerate()
            .map(|(i, r)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: r.clone(),
            })
            .collect();
        let bg = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout,
            entries: &entries,
        });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: None,
            timestamp_writes: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bg, &[]);
        pass.dispatch_workgroups(groups.0, groups.1, groups.2);
    }

    /// Copy `parts` (buffer, bytes) into one staging buffer after `enc`'s work, submit, wait
    /// (with a timeout) and return each part's bytes.
    pub fn submit_and_read(
        &self,
        bufs: &mut Buffers,
        mut enc: wgpu::CommandEncoder,
        parts: &[(&wgpu::Buffer, u64)],
    ) -> Result<Vec<Vec<u8>>> {
        let total: u64 = parts.iter().map(|p| p.1.next_multiple_of(256)).sum();
        let staging = bufs.staging.get(&self.device, total).clone();
        let mut off = 0;
        for (b, n) in parts {
            if *n > 0 {
                enc.copy_buffer_to_buffer(b, 0, &staging, off, *n);
            }
            off += n.next_multiple_of(256);
        }
        let idx = self.queue.submit([enc.finish()]);
        let slice = staging.slice(..total.max(16));
        self.wait_mapped(&slice, idx)?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| gpu_err(format!("mapping the readback: {e}")))?;
            let mut out = Vec::with_capacity(parts.len());
            let mut off = 0usize;
            for (_, n) in parts {
                out.push(view[off..off + *n as usize].to_vec());
                off += n.next_multiple_of(256) as usize;
            }
            out
        };
        staging.unmap();
        Ok(out)
    }

    /// Map `slice` for reading once submission `idx` is done, waiting at most
    /// [`READBACK_TIMEOUT`] for each.
    fn wait_mapped(&self, slice: &wgpu::BufferSlice<'_>, idx: wgpu::SubmissionIndex) -> Result<()> {
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(idx),
                timeout: Some(READBACK_TIMEOUT),
            })
            .map_err(|e| gpu_err(format!("waiting for the GPU: {e}")))?;
        rx.recv_timeout(READBACK_TIMEOUT)
            .map_err(|_| gpu_err("readback timed out"))?
            .map_err(|e| gpu_err(format!("readback failed: {e}")))
    }
}
