//! The wgpu backend: WGSL compute kernels for the batched stages, held to parity with
//! [`super::ReferenceBackend`] by the per-backend suite in `tests/backend_parity.rs`.
//!
//! On the GPU today: the depth raycast (`shaders/raycast.wgsl`), the sensor model and
//! back-projection (`shaders/sense.wgsl`, with the reproducible random numbers and
//! transcendentals of `shaders/fastmath.wgsl`) and the ICP correspondence search
//! (`shaders/nn.wgsl`), and the particle filter's seeding and its whole update — predict,
//! gate, re-seed or weight, normalise/ESS, low-variance resampling — fused into one kernel
//! (`shaders/pf.wgsl`): every batched stage.
//!
//! One [`GpuBackend`] holds the device, queue, pipelines and explicit bind-group layouts, built
//! once; storage and staging buffers are reused and only grow. Each stage makes one
//! submission and at most one readback, which waits with a timeout and turns a lost device
//! or a timeout into an error.

use std::sync::Mutex;
use std::time::Duration;

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use super::{Backend, CaptureJob, NnJob};
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::perception::pf::{PfBatch, PfJob, PfParams, PfStepReport};
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::scene::Scene;
use crate::sim::sensor::SensedFrame;

/// How long a readback may wait for the GPU.
const READBACK_TIMEOUT: Duration = Duration::from_secs(60);
/// Workgroups per dimension the kernels may use (WebGPU's guaranteed limit).
const MAX_GROUPS: u32 = 65_535;
/// Jobs per dispatch: under MAX_GROUPS, and a multiple of 64 so that every chunk's offset into
/// the job and flag buffers keeps the 256-byte storage-offset alignment.
const JOB_CHUNK: usize = 65_280;

/// The raycast kernel's per-job record (layout matches `Job` in raycast.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RayJobPod {
    pub r0: u32,
    pub c0: u32,
    pub w: u32,
    pub h: u32,
    pub scene: u32,
    pub offset: u32,
    pub _pad: [u32; 2],
}

/// The correspondence kernel's per-job record (layout matches `NnJob` in nn.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct NnJobPod {
    pub query_offset: u32,
    pub query_len: u32,
    pub ref_offset: u32,
    pub ref_len: u32,
    pub out_offset: u32,
    pub max_d2: f32,
    /// Always 0 (blocks multiply-add contraction in the kernel).
    pub zero: u32,
    /// First k-d node record of the job's reference (one per reference point).
    pub node_offset: u32,
}

/// The sensor kernel's per-job record (layout matches `SenseJob` in sense.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SenseJobPod {
    pub r0: u32,
    pub c0: u32,
    pub w: u32,
    pub h: u32,
    pub offset: u32,
    pub seed: u32,
    pub episode: u32,
    pub tick: u32,
}

/// The sensor kernel's parameters (layout matches `SenseParams` in sense.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SenseParamsPod {
    pub base: f32,
    pub quad: f32,
    pub p_invalid: f32,
    pub p_drop: f32,
    pub p_spurious: f32,
    pub p_dropout: f32,
    /// Always 0: the kernels XOR products with it to block multiply-add contraction.
    pub zero: u32,
    pub _pad: u32,
}

/// The PF kernels' parameters (layout matches `PfParams` in pf.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct PfParamsPod {
    pub base: [f32; 4],
    pub q: [f32; 4],
    pub gate_sigma: f32,
    pub collapse_frac: f32,
    pub resample_frac: f32,
    pub n: u32,
    pub stream: u32,
    pub axes: u32,
    /// Always 0 (blocks multiply-add contraction in the kernels).
    pub zero: u32,
    pub _pad: u32,
}

/// A binding of `size` bytes at `offset` of `buffer`.
fn bind(buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer,
        offset,
        size: wgpu::BufferSize::new(size),
    })
}

/// `buf` cut into consecutive slices of the given lengths.
fn split_lens<T>(mut buf: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for n in lens {
        let (part, rest) = buf.split_at_mut(n);
        out.push(part);
        buf = rest;
    }
    out
}

/// The binding of jobs `r` in a buffer holding `bytes` per job.
fn bind_jobs<'a>(
    buffer: &'a wgpu::Buffer,
    r: &std::ops::Range<usize>,
    bytes: usize,
) -> wgpu::BindingResource<'a> {
    bind(buffer, (r.start * bytes) as u64, (r.len() * bytes) as u64)
}

/// Workgroups of 64 invocations along x for `items` per job, within one dispatch.
fn x_groups(items: u32) -> Result<u32> {
    let groups = items.div_ceil(64).max(1);
    if groups > MAX_GROUPS {
        return Err(gpu_err(format!(
            "{items} items per job exceed one dispatch ({} at most)",
            MAX_GROUPS * 64
        )));
    }
    Ok(groups)
}

/// The PF kernel entry points, in `pf.wgsl`.
#[derive(Debug, Clone, Copy)]
enum PfEntry {
    Seed = 0,
    Update = 1,
}

const PF_ENTRIES: [&str; 2] = ["seed", "update"];

/// What adapter a backend runs on.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct AdapterDescription {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
}

impl std::fmt::Display for AdapterDescription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}, {}, {})",
            self.name, self.backend, self.device_type, self.driver
        )
    }
}

/// A buffer that is reused and grows when a stage needs more.
struct Grow {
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
    fn get(&mut self, device: &wgpu::Device, size: u64) -> &wgpu::Buffer {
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

struct Buffers {
    camera: wgpu::Buffer,
    scenes: Grow,
    ray_jobs: Grow,
    depth: Grow,
    label: Grow,
    points: Grow,
    nn_jobs: Grow,
    nn_index: Grow,
    nn_d2: Grow,
    nn_nodes: Grow,
    sense_params: wgpu::Buffer,
    sense_jobs: Grow,
    sense_in_depth: Grow,
    sense_in_label: Grow,
    sense_depth: Grow,
    sense_label: Grow,
    sense_point: Grow,
    sense_dropped: Grow,
    pf_params: wgpu::Buffer,
    pf_jobs: Grow,
    pf_pos: Grow,
    pf_weight: Grow,
    pf_out: Grow,
    staging: Grow,
}

/// The wgpu backend.
pub struct GpuBackend {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: AdapterDescription,
    raycast_layout: wgpu::BindGroupLayout,
    raycast: wgpu::ComputePipeline,
    nn_layout: wgpu::BindGroupLayout,
    nn: wgpu::ComputePipeline,
    sense_layout: wgpu::BindGroupLayout,
    sense: wgpu::ComputePipeline,
    pf_bind_layout: wgpu::BindGroupLayout,
    pf: Vec<wgpu::ComputePipeline>,
    buffers: Mutex<Buffers>,
    /// The adapter's storage-binding limit (bytes).
    max_binding: usize,
}

fn gpu_err(message: impl std::fmt::Display) -> Error {
    Error::Backend {
        backend: "gpu".into(),
        message: message.to_string(),
    }
}

fn storage(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The WGSL sources, by kernel (validated by a test with naga): each kernel file with the
/// shared `camera.wgsl` and `fastmath.wgsl` prepended where it uses them.
pub const SHADERS: [(&str, &str); 4] = [
    (
        "raycast.wgsl",
        concat!(
            include_str!("../../shaders/camera.wgsl"),
            include_str!("../../shaders/raycast.wgsl")
        ),
    ),
    ("nn.wgsl", include_str!("../../shaders/nn.wgsl")),
    (
        "sense.wgsl",
        concat!(
            include_str!("../../shaders/fastmath.wgsl"),
            include_str!("../../shaders/camera.wgsl"),
            include_str!("../../shaders/sense.wgsl")
        ),
    ),
    (
        "pf.wgsl",
        concat!(
            include_str!("../../shaders/fastmath.wgsl"),
            include_str!("../../shaders/pf.wgsl")
        ),
    ),
];

impl GpuBackend {
    /// Open the first adapter wgpu offers (honouring `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`,
    /// `WGPU_POWER_PREF`); `Ok(None)` if there is none.
    pub fn new() -> Result<Option<Self>> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = match pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        )) {
            Ok(a) => a,
            Err(_) => return Ok(None),
        };
        Self::with_adapter(adapter).map(Some)
    }

    /// Build the backend on a given adapter.
    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<Self> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        if limits.max_storage_buffers_per_shader_stage < 8 {
            return Err(gpu_err(format!(
                "{}: the kernels need 8 storage buffers per stage, the adapter offers {}",
                info.name, limits.max_storage_buffers_per_shader_stage
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ulag"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| gpu_err(format!("cannot open a device on {}: {e}", info.name)))?;
        let make = |name: &str, src: &str, entries: &[wgpu::BindGroupLayoutEntry]| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(name),
                entries,
            });
            let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(name),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(name),
                layout: Some(&pl),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
            (layout, pipeline)
        };
        let uniform = wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let (raycast_layout, raycast) = make(
            "raycast.wgsl",
            SHADERS[0].1,
            &[
                uniform,
                storage(1, true),
                storage(2, true),
                storage(3, false),
                storage(4, false),
            ],
        );
        let (nn_layout, nn) = make(
            "nn.wgsl",
            SHADERS[1].1,
            &[
                storage(0, true),
                storage(1, true),
                storage(2, false),
                storage(3, false),
                storage(4, true),
            ],
        );
        let uniform1 = wgpu::BindGroupLayoutEntry {
            binding: 1,
            ..uniform
        };
        let (sense_layout, sense) = make(
            "sense.wgsl",
            SHADERS[2].1,
            &[
                uniform,
                uniform1,
                storage(2, true),
                storage(3, true),
                storage(4, true),
                storage(5, false),
                storage(6, false),
                storage(7, false),
                storage(8, false),
            ],
        );
        // The PF kernels: six entry points of one module, one layout.
        let pf_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("pf.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADERS[3].1.into()),
        });
        let pf_layout_bg = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pf.wgsl"),
            entries: &[
                uniform,
                storage(1, true),
                storage(2, false),
                storage(3, false),
                storage(4, false),
            ],
        });
        let pf_pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pf.wgsl"),
            bind_group_layouts: &[Some(&pf_layout_bg)],
            immediate_size: 0,
        });
        let pf: Vec<wgpu::ComputePipeline> = PF_ENTRIES
            .iter()
            .map(|e| {
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(e),
                    layout: Some(&pf_pl),
                    module: &pf_module,
                    entry_point: Some(e),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &[],
                        // Every workgroup variable is written before it is read.
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: None,
                })
            })
            .collect();
        use wgpu::BufferUsages as U;
        let st = U::STORAGE | U::COPY_DST;
        let out = U::STORAGE | U::COPY_SRC;
        let buffers = Buffers {
            camera: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("camera"),
                size: std::mem::size_of::<CameraPod>() as u64,
                usage: U::UNIFORM | U::COPY_DST,
                mapped_at_creation: false,
            }),
            scenes: Grow::new("scenes", st),
            ray_jobs: Grow::new("ray jobs", st),
            depth: Grow::new("depth", out),
            label: Grow::new("labels", out),
            points: Grow::new("points", st),
            nn_jobs: Grow::new("nn jobs", st),
            nn_index: Grow::new("nn index", out),
            nn_d2: Grow::new("nn d2", out),
            nn_nodes: Grow::new("nn k-d nodes", st),
            sense_params: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sense params"),
                size: std::mem::size_of::<SenseParamsPod>() as u64,
                usage: U::UNIFORM | U::COPY_DST,
                mapped_at_creation: false,
            }),
            sense_jobs: Grow::new("sense jobs", st),
            sense_in_depth: Grow::new("sense true depth", st),
            sense_in_label: Grow::new("sense true labels", st),
            sense_depth: Grow::new("sense depth", out),
            sense_label: Grow::new("sense labels", out),
            sense_point: Grow::new("sense points", out),
            sense_dropped: Grow::new("sense dropped", out),
            pf_params: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("pf params"),
                size: std::mem::size_of::<PfParamsPod>() as u64,
                usage: U::UNIFORM | U::COPY_DST,
                mapped_at_creation: false,
            }),
            pf_jobs: Grow::new("pf jobs", st),
            pf_pos: Grow::new("pf positions", st | U::COPY_SRC),
            pf_weight: Grow::new("pf weights", st | U::COPY_SRC),
            pf_out: Grow::new("pf per-job results", out),
            staging: Grow::new("staging", U::MAP_READ | U::COPY_DST),
        };
        Ok(Self {
            adapter: AdapterDescription {
                name: info.name.clone(),
                backend: format!("{:?}", info.backend),
                device_type: format!("{:?}", info.device_type),
                driver: format!("{} {}", info.driver, info.driver_info)
                    .trim()
                    .to_string(),
            },
            device,
            queue,
            raycast_layout,
            raycast,
            nn_layout,
            nn,
            sense_layout,
            sense,
            pf_bind_layout: pf_layout_bg,
            pf,
            buffers: Mutex::new(buffers),
            max_binding: limits.max_storage_buffer_binding_size as usize,
        })
    }

    /// The adapter this backend runs on.
    pub fn adapter(&self) -> &AdapterDescription {
        &self.adapter
    }

    /// Most pixels one dispatch may cover (16-byte points under the binding limit).
    fn max_pixels(&self) -> usize {
        (self.max_binding / 16).min(1 << 24)
    }

    /// Split consecutive jobs into groups whose pixels (or points) fit one binding of the
    /// largest per-item buffer (16-byte points) under the adapter's storage-binding limit.
    fn pixel_groups(&self, pixels: impl Iterator<Item = usize>) -> Vec<std::ops::Range<usize>> {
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

    fn raycast_chunk(
        &self,
        cam: &CameraPod,
        scenes: &[Scene],
        jobs: &[CaptureJob],
    ) -> Result<Vec<DepthFrame>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        // Upload only the scenes these jobs use, renumbered in order of first use.
        let mut local = vec![u32::MAX; scenes.len()];
        let mut used: Vec<Scene> = Vec::new();
        let mut pods = Vec::with_capacity(jobs.len());
        let mut total = 0u32;
        for j in jobs {
            if local[j.env] == u32::MAX {
                local[j.env] = used.len() as u32;
                used.push(scenes[j.env]);
            }
            pods.push(RayJobPod {
                r0: j.roi.r0,
                c0: j.roi.c0,
                w: j.roi.width(),
                h: j.roi.height(),
                scene: local[j.env],
                offset: total,
                _pad: [0; 2],
            });
            total += j.roi.len() as u32;
        }
        let mut bufs = self
            .buffers
            .lock()
            .map_err(|_| gpu_err("buffer lock poisoned"))?;
        let bufs = &mut *bufs;
        self.queue
            .write_buffer(&bufs.camera, 0, bytemuck::bytes_of(cam));
        let scene_buf = self.upload(&mut bufs.scenes, bytemuck::cast_slice(&used));
        let out_bytes = total as u64 * 4;
        let depth = bufs.depth.get(&self.device, out_bytes).clone();
        let label = bufs.label.get(&self.device, out_bytes).clone();
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("raycast"),
            });
        let job_buf = self.upload(&mut bufs.ray_jobs, bytemuck::cast_slice(&pods));
        self.record_jobs(
            &mut enc,
            &self.raycast,
            &self.raycast_layout,
            pods.len(),
            |r| {
                let groups_x =
                    x_groups(pods[r.clone()].iter().map(|p| p.w * p.h).max().unwrap_or(0))?;
                Ok((
                    vec![
                        bufs.camera.as_entire_binding(),
                        scene_buf.as_entire_binding(),
                        bind_jobs(&job_buf, &r, std::mem::size_of::<RayJobPod>()),
                        depth.as_entire_binding(),
                        label.as_entire_binding(),
                    ],
                    (groups_x, r.len() as u32, 1),
                ))
            },
        )?;
        let data = self.submit_and_read(bufs, enc, &[(&depth, out_bytes), (&label, out_bytes)])?;
        let d: &[f32] = bytemuck::cast_slice(&data[0]);
        let l: &[u32] = bytemuck::cast_slice(&data[1]);
        Ok(jobs
            .iter()
            .zip(&pods)
            .map(|(j, p)| {
                let (a, b) = (p.offset as usize, p.offset as usize + j.roi.len());
                DepthFrame {
                    roi: j.roi,
                    depth: d[a..b].to_vec(),
                    label: l[a..b].iter().map(|&x| x as u8).collect(),
                }
            })
            .collect())
    }

    fn sense_chunk(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let mut pods = Vec::with_capacity(jobs.len());
        let mut depth_in: Vec<f32> = Vec::new();
        let mut label_in: Vec<u32> = Vec::new();
        for (j, f) in jobs.iter().zip(frames) {
            pods.push(SenseJobPod {
                r0: f.roi.r0,
                c0: f.roi.c0,
                w: f.roi.width(),
                h: f.roi.height(),
                offset: depth_in.len() as u32,
                seed: j.key.seed,
                episode: j.key.episode,
                tick: j.key.tick,
            });
            depth_in.extend_from_slice(&f.depth);
            label_in.extend(f.label.iter().map(|&l| l as u32));
        }
        let total = depth_in.len() as u64;
        let params = SenseParamsPod {
            base: cfg.depth_noise_base_m as f32,
            quad: cfg.depth_noise_quad_per_m as f32,
            p_invalid: cfg.invalid_pixel_prob as f32,
            p_drop: cfg.seg_drop_prob as f32,
            p_spurious: cfg.seg_spurious_prob as f32,
            p_dropout: cfg.frame_dropout_prob as f32,
            zero: 0,
            _pad: 0,
        };
        let mut bufs = self
            .buffers
            .lock()
            .map_err(|_| gpu_err("buffer lock poisoned"))?;
        let bufs = &mut *bufs;
        self.queue
            .write_buffer(&bufs.camera, 0, bytemuck::bytes_of(cam));
        self.queue
            .write_buffer(&bufs.sense_params, 0, bytemuck::bytes_of(&params));
        let dbuf = self.upload(&mut bufs.sense_in_depth, bytemuck::cast_slice(&depth_in));
        let lbuf = self.upload(&mut bufs.sense_in_label, bytemuck::cast_slice(&label_in));
        let jbuf = self.upload(&mut bufs.sense_jobs, bytemuck::cast_slice(&pods));
        let od = bufs.sense_depth.get(&self.device, total * 4).clone();
        let ol = bufs.sense_label.get(&self.device, total * 4).clone();
        let op = bufs.sense_point.get(&self.device, total * 16).clone();
        let odr = bufs
            .sense_dropped
            .get(&self.device, pods.len() as u64 * 4)
            .clone();
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sense"),
            });
        self.record_jobs(&mut enc, &self.sense, &self.sense_layout, pods.len(), |r| {
            let groups_x = x_groups(pods[r.clone()].iter().map(|p| p.w * p.h).max().unwrap_or(0))?;
            Ok((
                vec![
                    bufs.camera.as_entire_binding(),
                    bufs.sense_params.as_entire_binding(),
                    bind_jobs(&jbuf, &r, std::mem::size_of::<SenseJobPod>()),
                    dbuf.as_entire_binding(),
                    lbuf.as_entire_binding(),
                    od.as_entire_binding(),
                    ol.as_entire_binding(),
                    op.as_entire_binding(),
                    bind_jobs(&odr, &r, 4),
                ],
                (groups_x, r.len() as u32, 1),
            ))
        })?;
        let data = self.submit_and_read(
            bufs,
            enc,
            &[
                (&od, total * 4),
                (&ol, total * 4),
                (&op, total * 16),
                (&odr, pods.len() as u64 * 4),
            ],
        )?;
        let d: &[f32] = bytemuck::cast_slice(&data[0]);
        let l: &[u32] = bytemuck::cast_slice(&data[1]);
        let pts: &[[f32; 4]] = bytemuck::cast_slice(&data[2]);
        let dropped: &[u32] = bytemuck::cast_slice(&data[3]);
        Ok(pods
            .iter()
            .zip(frames)
            .enumerate()
            .map(|(k, (p, f))| {
                let (a, b) = (p.offset as usize, p.offset as usize + f.roi.len());
                SensedFrame {
                    roi: f.roi,
                    dropped: dropped[k] != 0,
                    depth: d[a..b].to_vec(),
                    label: l[a..b].iter().map(|&x| x as u8).collect(),
                    cloud: pts[a..b]
                        .iter()
                        .filter(|q| q[3] == 1.0)
                        .map(|q| [q[0], q[1], q[2]])
                        .collect(),
                }
            })
            .collect())
    }

    /// Run one PF kernel over `jobs`: pack their particles job-major, upload, dispatch one
    /// workgroup per job, read back the particles and the per-job results and write the
    /// particles back into `pf`; returns the per-job results.
    fn pf_run(
        &self,
        entry: PfEntry,
        pod: PfParamsPod,
        pf: &mut PfBatch,
        jobs: &[PfJob],
    ) -> Result<Vec<[f32; 4]>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let n = pf.n;
        if n > *crate::config::PF_PARTICLES.end() as usize {
            return Err(gpu_err(format!(
                "{n} particles per environment; the PF kernels take at most {}",
                crate::config::PF_PARTICLES.end()
            )));
        }
        let mut pos: Vec<[f32; 4]> = Vec::with_capacity(jobs.len() * n);
        let mut w: Vec<f32> = Vec::with_capacity(jobs.len() * n);
        for j in jobs {
            let o = j.offset as usize;
            pos.extend_from_slice(&pf.pos[o..o + n]);
            w.extend_from_slice(&pf.weight[o..o + n]);
        }
        let mut bufs = self
            .buffers
            .lock()
            .map_err(|_| gpu_err("buffer lock poisoned"))?;
        let bufs = &mut *bufs;
        self.queue
            .write_buffer(&bufs.pf_params, 0, bytemuck::bytes_of(&pod));
        let jb = self.upload(&mut bufs.pf_jobs, bytemuck::cast_slice(jobs));
        let (pb_len, wb_len, ob_len) = (
            (pos.len() * 16) as u64,
            (w.len() * 4) as u64,
            (jobs.len() * 16) as u64,
        );
        let pb = self.upload(&mut bufs.pf_pos, bytemuck::cast_slice(&pos));
        let wb = self.upload(&mut bufs.pf_weight, bytemuck::cast_slice(&w));
        let ob = bufs.pf_out.get(&self.device, ob_len).clone();
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some(PF_ENTRIES[entry as usize]),
            });
        // One workgroup per job.
        self.record_jobs(
            &mut enc,
            &self.pf[entry as usize],
            &self.pf_bind_layout,
            jobs.len(),
            |r| {
                Ok((
                    vec![
                        bufs.pf_params.as_entire_binding(),
                        bind_jobs(&jb, &r, std::mem::size_of::<PfJob>()),
                        bind_jobs(&pb, &r, n * 16),
                        bind_jobs(&wb, &r, n * 4),
                        bind_jobs(&ob, &r, 16),
                    ],
                    (r.len() as u32, 1, 1),
                ))
            },
        )?;
        let data =
            self.submit_and_read(bufs, enc, &[(&pb, pb_len), (&wb, wb_len), (&ob, ob_len)])?;
        let (rp, rw): (&[[f32; 4]], &[f32]) = (
            bytemuck::cast_slice(&data[0]),
            bytemuck::cast_slice(&data[1]),
        );
        for (k, j) in jobs.iter().enumerate() {
            let o = j.offset as usize;
            pf.pos[o..o + n].copy_from_slice(&rp[k * n..(k + 1) * n]);
            pf.weight[o..o + n].copy_from_slice(&rw[k * n..(k + 1) * n]);
        }
        Ok(bytemuck::cast_slice(&data[2]).to_vec())
    }

    fn nn_chunk(&self, jobs: &[NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        // Layout: each job's queries, then its reference in k-d tree order, each reference
        // point tagged with its index (as bits); node records per reference point.
        let trees: Vec<Option<std::sync::Arc<crate::perception::icp::KdGpuLayout>>> = jobs
            .par_iter()
            .map(|j| {
                (!j.reference.is_empty())
                    .then(|| crate::perception::icp::kd_gpu_layout(j.reference))
            })
            .collect();
        let mut pods = Vec::with_capacity(jobs.len());
        let (mut total, mut out_total, mut node_total) = (0u32, 0u32, 0u32);
        for j in jobs {
            let (q, r) = (j.query.len() as u32, j.reference.len() as u32);
            pods.push(NnJobPod {
                query_offset: total,
                query_len: q,
                ref_offset: total + q,
                ref_len: r,
                out_offset: out_total,
                max_d2: j.max_d2,
                zero: 0,
                node_offset: node_total,
            });
            total += q + r;
            out_total += q;
            node_total += r;
        }
        // Points and node records, filled per job in parallel.
        let mut points = vec![[0.0f32; 4]; total as usize];
        let mut nodes = vec![[[0.0f32; 4]; 2]; node_total as usize];
        split_lens(
            &mut points,
            jobs.iter().map(|j| j.query.len() + j.reference.len()),
        )
        .into_par_iter()
        .zip(split_lens(
            &mut nodes,
            jobs.iter().map(|j| j.reference.len()),
        ))
        .zip(jobs)
        .zip(&trees)
        .for_each(|(((pts, nds), j), t)| {
            let (q, r) = pts.split_at_mut(j.query.len());
            for (o, p) in q.iter_mut().zip(j.query) {
                *o = [p[0], p[1], p[2], 0.0];
            }
            if let Some(t) = t {
                r.copy_from_slice(&t.points);
                nds.copy_from_slice(&t.nodes);
            }
        });
        if out_total == 0 {
            return Ok(jobs.iter().map(|_| Vec::new()).collect());
        }
        let mut bufs = self
            .buffers
            .lock()
            .map_err(|_| gpu_err("buffer lock poisoned"))?;
        let bufs = &mut *bufs;
        let pbuf = self.upload(&mut bufs.points, bytemuck::cast_slice(&points));
        let jbuf = self.upload(&mut bufs.nn_jobs, bytemuck::cast_slice(&pods));
        let nbuf = self.upload(&mut bufs.nn_nodes, bytemuck::cast_slice(&nodes));
        let out_bytes = out_total as u64 * 4;
        let ibuf = bufs.nn_index.get(&self.device, out_bytes).clone();
        let dbuf = bufs.nn_d2.get(&self.device, out_bytes).clone();
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("nn") });
        self.record_jobs(&mut enc, &self.nn, &self.nn_layout, pods.len(), |r| {
            let groups_x = x_groups(
                pods[r.clone()]
                    .iter()
                    .map(|p| p.query_len)
                    .max()
                    .unwrap_or(0),
            )?;
            Ok((
                vec![
                    pbuf.as_entire_binding(),
                    bind_jobs(&jbuf, &r, std::mem::size_of::<NnJobPod>()),
                    ibuf.as_entire_binding(),
                    dbuf.as_entire_binding(),
                    nbuf.as_entire_binding(),
                ],
                (groups_x, r.len() as u32, 1),
            ))
        })?;
        let data = self.submit_and_read(bufs, enc, &[(&ibuf, out_bytes), (&dbuf, out_bytes)])?;
        let idx: &[u32] = bytemuck::cast_slice(&data[0]);
        let d2: &[f32] = bytemuck::cast_slice(&data[1]);
        Ok(pods
            .iter()
            .map(|p| {
                (p.out_offset as usize..(p.out_offset + p.query_len) as usize)
                    .map(|i| {
                        if idx[i] == u32::MAX {
                            crate::perception::icp::NO_MATCH
                        } else {
                            (idx[i], d2[i])
                        }
                    })
                    .collect()
            })
            .collect())
    }

    /// Write `data` into `grow` (grown to fit) and return the buffer.
    fn upload(&self, grow: &mut Grow, data: &[u8]) -> wgpu::Buffer {
        let b = grow.get(&self.device, data.len() as u64).clone();
        self.queue.write_buffer(&b, 0, data);
        b
    }

    /// Record `pipeline` over `n_jobs` jobs in dispatches of at most [`JOB_CHUNK`] jobs (under
    /// the workgroups-per-dimension limit): `chunk(jobs)` gives one dispatch's bindings (binding
    /// i of `layout` is entry i) and workgroup counts.
    fn record_jobs<'b>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        layout: &wgpu::BindGroupLayout,
        n_jobs: usize,
        mut chunk: impl FnMut(
            std::ops::Range<usize>,
        ) -> Result<(Vec<wgpu::BindingResource<'b>>, (u32, u32, u32))>,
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
    fn submit_and_read(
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
            .map_err(|e| gpu_err(format!("readback failed: {e}")))?;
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
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {} (every batched stage on the GPU)", self.adapter)
    }

    fn raycast(
        &self,
        cam: &CameraPod,
        scenes: &[Scene],
        jobs: &[CaptureJob],
    ) -> Result<Vec<DepthFrame>> {
        // Each job counts at least a scene's share of the budget, so that a group's scenes
        // also fit one binding.
        let per_scene =
            self.max_pixels() / (self.max_binding / std::mem::size_of::<Scene>()).max(1);
        let mut out = Vec::with_capacity(jobs.len());
        for r in self.pixel_groups(jobs.iter().map(|j| j.roi.len().max(per_scene))) {
            out.extend(self.raycast_chunk(cam, scenes, &jobs[r])?);
        }
        Ok(out)
    }

    fn sense(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>> {
        let mut out = Vec::with_capacity(jobs.len());
        for r in self.pixel_groups(jobs.iter().map(|j| j.roi.len())) {
            out.extend(self.sense_chunk(cam, cfg, &jobs[r.clone()], &frames[r])?);
        }
        Ok(out)
    }

    fn nearest_neighbours(&self, jobs: &[NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        let mut out = Vec::with_capacity(jobs.len());
        // Points take 16 bytes per query and reference point, node records 32 per reference
        // point: both bindings stay under the limit.
        let items = |j: &NnJob<'_>| (j.query.len() + j.reference.len()).max(2 * j.reference.len());
        for r in self.pixel_groups(jobs.iter().map(items)) {
            out.extend(self.nn_chunk(&jobs[r])?);
        }
        Ok(out)
    }

    fn pf_seed(&self, pf: &mut PfBatch, jobs: &[PfJob], stream: Stream, axes: usize) -> Result<()> {
        // Seeding reads no filter parameters beyond N.
        let pod = PfParamsPod {
            n: pf.n as u32,
            stream: stream as u32,
            axes: axes as u32,
            ..PfParamsPod::zeroed()
        };
        self.pf_run(PfEntry::Seed, pod, pf, jobs).map(|_| ())
    }

    fn pf_update(
        &self,
        params: &PfParams,
        pf: &mut PfBatch,
        jobs: &[PfJob],
    ) -> Result<Vec<PfStepReport>> {
        let pod = PfParamsPod {
            base: [
                params.base_sigma[0],
                params.base_sigma[1],
                params.base_sigma[2],
                0.0,
            ],
            q: [params.q[0], params.q[1], params.q[2], 0.0],
            gate_sigma: params.gate_sigma,
            collapse_frac: params.collapse_frac,
            resample_frac: params.resample_frac,
            n: pf.n as u32,
            // Re-seeding after a teleport or a collapse: x, y.
            stream: Stream::PfReseed as u32,
            axes: 2,
            zero: 0,
            _pad: 0,
        };
        let out = self.pf_run(PfEntry::Update, pod, pf, jobs)?;
        Ok(out
            .iter()
            .map(|o| {
                let flags = o[0] as u32;
                PfStepReport {
                    reseeded: flags & 1 != 0,
                    z_outlier: flags & 2 != 0,
                    resampled: flags & 4 != 0,
                    ess_before: o[1],
                    ess_after: o[2],
                }
            })
            .collect())
    }
}
