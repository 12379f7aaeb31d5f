//! The sensor-model kernel, `shaders/sense.wgsl` (with `shaders/fastmath.wgsl` and
//! `shaders/camera.wgsl` prepended): its pipeline, bindings and buffers, and its host side —
//! pack each frame's true depth and labels, dispatch one invocation per pixel, unpack the
//! sensed depth, labels, dropout flag and world-frame cloud.

use bytemuck::{Pod, Zeroable};

use super::device::Context;
use super::plumbing::{bind_jobs, storage, uniform, uniform_buffer, x_groups};
use super::plumbing::{Grow, Program};
use crate::backend::{SenseJob, Sensor};
use crate::config::SensorConfig;
use crate::error::Result;
use crate::sim::raycast::CameraPod;
use crate::sim::sensor::SensedFrame;

/// The kernel's source: the random numbers and transcendentals, the camera, then the sensor.
const SOURCE: &str = concat!(
    include_str!("../../../shaders/fastmath.wgsl"),
    include_str!("../../../shaders/camera.wgsl"),
    include_str!("../../../shaders/sense.wgsl")
);

/// Bindings: camera, params, jobs, true depth, true labels, out depth, out labels, out points,
/// out dropped flags.
const LAYOUT: [wgpu::BindGroupLayoutEntry; 9] = [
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

/// The kernel's per-job record (layout matches `SenseJob` in sense.wgsl): region of interest
/// (px), first pixel in the packed buffers, and the capture's random key.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
struct SenseJobPod {
    /// First row and first column of the region (px).
    r0: u32,
    c0: u32,
    /// Width and height of the region (px).
    w: u32,
    h: u32,
    /// The region's first pixel in the packed depth, label and point buffers.
    offset: u32,
    /// The capture's random key: seed base, episode (seed index) and control tick.
    seed: u32,
    episode: u32,
    tick: u32,
}

/// The kernel's parameters (layout matches `SenseParams` in sense.wgsl): depth noise
/// σ(d) = base + quad·d² (m, 1/m) and the per-pixel / per-frame probabilities.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
struct SenseParamsPod {
    base: f32,
    quad: f32,
    p_invalid: f32,
    p_drop: f32,
    p_spurious: f32,
    p_dropout: f32,
    /// Always 0: the kernels XOR products with it to block multiply-add contraction.
    zero: u32,
    _pad: u32,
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

/// The sensor kernel: its pipeline and the buffers it reuses (they only grow).
pub(super) struct Sense {
    program: Program,
    camera: wgpu::Buffer,
    params: wgpu::Buffer,
    jobs: Grow,
    in_depth: Grow,
    in_label: Grow,
    depth: Grow,
    label: Grow,
    point: Grow,
    dropped: Grow,
    staging: Grow,
}

/// The jobs' records and their frames' true depth (m) and labels, packed job after job.
struct Packed {
    pods: Vec<SenseJobPod>,
    depth: Vec<f32>,
    label: Vec<u32>,
}

fn pack(jobs: &[SenseJob<'_>]) -> Packed {
    let mut pods = Vec::with_capacity(jobs.len());
    let mut depth: Vec<f32> = Vec::new();
    let mut label: Vec<u32> = Vec::new();
    for j in jobs {
        let f = j.frame;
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

/// Each job's sensed frame from the read-back depth, labels, points (w = 1: valid) and
/// dropout flags.
fn unpack(pods: &[SenseJobPod], jobs: &[SenseJob<'_>], data: &[Vec<u8>]) -> Vec<SensedFrame> {
    let d: &[f32] = bytemuck::cast_slice(&data[0]);
    let l: &[u32] = bytemuck::cast_slice(&data[1]);
    let pts: &[[f32; 4]] = bytemuck::cast_slice(&data[2]);
    let dropped: &[u32] = bytemuck::cast_slice(&data[3]);
    pods.iter()
        .zip(jobs)
        .enumerate()
        .map(|(k, (p, j))| {
            let roi = j.frame.roi;
            let (a, b) = (p.offset as usize, p.offset as usize + roi.len());
            SensedFrame {
                roi,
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

impl Sense {
    pub fn new(device: &wgpu::Device) -> Self {
        Self {
            program: Program::main(device, "sense.wgsl", SOURCE, &LAYOUT),
            camera: uniform_buffer::<CameraPod>(device, "sense camera"),
            params: uniform_buffer::<SenseParamsPod>(device, "sense params"),
            jobs: Grow::input("sense jobs"),
            in_depth: Grow::input("sense true depth"),
            in_label: Grow::input("sense true labels"),
            depth: Grow::output("sense depth"),
            label: Grow::output("sense labels"),
            point: Grow::output("sense points"),
            dropped: Grow::output("sense dropped"),
            staging: Grow::staging("sense staging"),
        }
    }

    /// Sense every job, in groups whose pixels fit one binding; the frames in job order.
    pub fn run(
        &mut self,
        ctx: &Context,
        sensor: Sensor<'_>,
        jobs: &[SenseJob<'_>],
    ) -> Result<Vec<SensedFrame>> {
        let params = SenseParamsPod::of(sensor.cfg);
        let mut out = Vec::with_capacity(jobs.len());
        for r in ctx.pixel_groups(jobs.iter().map(|j| j.frame.roi.len())) {
            let jobs = &jobs[r];
            let packed = pack(jobs);
            let data = self.dispatch(ctx, sensor.cam, &params, &packed)?;
            out.extend(unpack(&packed.pods, jobs, &data));
        }
        Ok(out)
    }

    /// Upload, run the kernel over every packed job, read back depth, labels, points and
    /// dropout flags.
    fn dispatch(
        &mut self,
        ctx: &Context,
        cam: &CameraPod,
        params: &SenseParamsPod,
        packed: &Packed,
    ) -> Result<Vec<Vec<u8>>> {
        let pods = &packed.pods;
        let total = packed.depth.len() as u64;
        ctx.queue
            .write_buffer(&self.camera, 0, bytemuck::bytes_of(cam));
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(params));
        let dbuf = ctx.upload(&mut self.in_depth, bytemuck::cast_slice(&packed.depth));
        let lbuf = ctx.upload(&mut self.in_label, bytemuck::cast_slice(&packed.label));
        let jbuf = ctx.upload(&mut self.jobs, bytemuck::cast_slice(pods));
        let od = self.depth.get(&ctx.device, total * 4).clone();
        let ol = self.label.get(&ctx.device, total * 4).clone();
        let op = self.point.get(&ctx.device, total * 16).clone();
        let flags_bytes = pods.len() as u64 * 4;
        let odr = self.dropped.get(&ctx.device, flags_bytes).clone();
        let mut enc = ctx.encoder("sense");
        let (camera, params) = (&self.camera, &self.params);
        ctx.record_jobs(&mut enc, (&self.program, 0), pods.len(), |r| {
            let groups_x = x_groups(pods[r.clone()].iter().map(|p| p.w * p.h).max().unwrap_or(0))?;
            Ok((
                vec![
                    camera.as_entire_binding(),
                    params.as_entire_binding(),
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
        ctx.submit_and_read(&mut self.staging, enc, &parts)
    }
}

#[cfg(test)]
mod tests {
    use super::super::wgsl::{const_u32, layout_agrees, module};
    use super::*;
    use crate::sim::scene::Label;

    #[test]
    fn the_shader_validates_and_shares_the_hosts_constants() {
        let m = module("sense.wgsl", SOURCE);
        assert_eq!(
            const_u32(&m, "CUBE"),
            Label::Cube as u32,
            "sense.wgsl: CUBE"
        );
        assert_eq!(
            const_u32(&m, "BACKGROUND"),
            Label::Background as u32,
            "sense.wgsl: BACKGROUND"
        );
    }

    #[test]
    fn host_and_wgsl_struct_layouts_agree() {
        let m = module("sense.wgsl", SOURCE);
        layout_agrees!(
            &m,
            "SenseJob",
            SenseJobPod {
                r0,
                c0,
                w,
                h,
                offset,
                seed,
                episode,
                tick
            }
        );
        layout_agrees!(
            &m,
            "SenseParams",
            SenseParamsPod {
                base,
                quad,
                p_invalid,
                p_drop,
                p_spurious,
                p_dropout,
                zero
            }
        );
    }
}
