//! Host side of the sensor model, `shaders/sense.wgsl` (with `shaders/fastmath.wgsl` and
//! `shaders/camera.wgsl` prepended): pack each rendered frame's true depth and labels, dispatch
//! one invocation per pixel, unpack the sensed depth, labels, dropout flag and world-frame
//! cloud.

use bytemuck::{Pod, Zeroable};

use super::buffers::{bind_jobs, x_groups};
use super::device::{storage, uniform};
use super::GpuBackend;
use crate::backend::CaptureJob;
use crate::config::SensorConfig;
use crate::error::Result;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::sensor::SensedFrame;

/// The kernel's source: the random numbers and transcendentals, the camera, then the sensor.
pub(super) const SOURCE: &str = concat!(
    include_str!("../../../shaders/fastmath.wgsl"),
    include_str!("../../../shaders/camera.wgsl"),
    include_str!("../../../shaders/sense.wgsl")
);

/// Bindings: camera, params, jobs, true depth, true labels, out depth, out labels, out points,
/// out dropped flags.
pub(super) const LAYOUT: [wgpu::BindGroupLayoutEntry; 9] = [
    uniform(0),
    uniform(1),
    storage(2, true),
    storage(3, true),
    storage(4, true),
    storage(5, false),
    storage(6, false),
    storage(7, false),
    storage(8, false),
];

/// The sensor kernel's per-job record (layout matches `SenseJob` in sense.wgsl): region of
/// interest (px), first pixel in the packed buffers, and the capture's random key.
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

/// The sensor kernel's parameters (layout matches `SenseParams` in sense.wgsl): depth noise
/// σ(d) = base + quad·d² (m, 1/m) and the per-pixel / per-frame probabilities.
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

impl SenseParamsPod {
    fn of(cfg: &SensorConfig) -> Self {
        Self {
            base: cfg.depth_noise_base_m as f32,
            quad: cfg.depth_noise_quad_per_m as f32,
            p_invalid: cfg.invalid_pixel_prob as f32,
            p_drop: cfg.seg_drop_prob as f32,
            p_spurious: cfg.seg_spurious_prob as f32,
            p_dropout: cfg.frame_dropout_prob as f32,
            zero: 0,
            _pad: 0,
        }
    }
}

/// The jobs' records and their frames' true depth (m) and labels, packed job after job.
struct Packed {
    pods: Vec<SenseJobPod>,
    depth: Vec<f32>,
    label: Vec<u32>,
}

fn pack(jobs: &[CaptureJob], frames: &[DepthFrame]) -> Packed {
    let mut pods = Vec::with_capacity(jobs.len());
    let mut depth: Vec<f32> = Vec::new();
    let mut label: Vec<u32> = Vec::new();
    for (j, f) in jobs.iter().zip(frames) {
        pods.push(SenseJobPod {
            r0: f.roi.r0,
            c0: f.roi.c0,
            w: f.roi.width(),
            h: f.roi.height(),
            offset: depth.len() as u32,
            seed: j.key.seed,
            episode: j.key.episode,
            tick: j.key.tick,
        });
        depth.extend_from_slice(&f.depth);
        label.extend(f.label.iter().map(|&l| l as u32));
    }
    Packed { pods, depth, label }
}

/// Each frame's sensed result from the read-back depth, labels, points (w = 1: valid) and
/// dropout flags.
fn unpack(pods: &[SenseJobPod], frames: &[DepthFrame], data: &[Vec<u8>]) -> Vec<SensedFrame> {
    let d: &[f32] = bytemuck::cast_slice(&data[0]);
    let l: &[u32] = bytemuck::cast_slice(&data[1]);
    let pts: &[[f32; 4]] = bytemuck::cast_slice(&data[2]);
    let dropped: &[u32] = bytemuck::cast_slice(&data[3]);
    pods.iter()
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
        .collect()
}

impl GpuBackend {
    /// Sense `frames` (whose pixels fit one binding) in one submission.
    pub(super) fn sense_chunk(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let packed = pack(jobs, frames);
        let data = self.sense_dispatch(cam, &SenseParamsPod::of(cfg), &packed)?;
        Ok(unpack(&packed.pods, frames, &data))
    }

    /// Upload, run the kernel over every packed job, read back depth, labels, points and
    /// dropout flags.
    fn sense_dispatch(
        &self,
        cam: &CameraPod,
        params: &SenseParamsPod,
        packed: &Packed,
    ) -> Result<Vec<Vec<u8>>> {
        let (ctx, pods) = (&self.ctx, &packed.pods);
        let total = packed.depth.len() as u64;
        let mut bufs = self.lock_buffers()?;
        let bufs = &mut *bufs;
        ctx.queue
            .write_buffer(&bufs.camera, 0, bytemuck::bytes_of(cam));
        ctx.queue
            .write_buffer(&bufs.sense_params, 0, bytemuck::bytes_of(params));
        let dbuf = ctx.upload(
            &mut bufs.sense_in_depth,
            bytemuck::cast_slice(&packed.depth),
        );
        let lbuf = ctx.upload(
            &mut bufs.sense_in_label,
            bytemuck::cast_slice(&packed.label),
        );
        let jbuf = ctx.upload(&mut bufs.sense_jobs, bytemuck::cast_slice(pods));
        let od = bufs.sense_depth.get(&ctx.device, total * 4).clone();
        let ol = bufs.sense_label.get(&ctx.device, total * 4).clone();
        let op = bufs.sense_point.get(&ctx.device, total * 16).clone();
        let flags_bytes = pods.len() as u64 * 4;
        let odr = bufs.sense_dropped.get(&ctx.device, flags_bytes).clone();
        let mut enc = ctx.encoder("sense");
        let k = &self.kernels.sense;
        ctx.record_jobs(&mut enc, &k.pipeline, &k.layout, pods.len(), |r| {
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
        let parts = [
            (&od, total * 4),
            (&ol, total * 4),
            (&op, total * 16),
            (&odr, flags_bytes),
        ];
        ctx.submit_and_read(bufs, enc, &parts)
    }
}
