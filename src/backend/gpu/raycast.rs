//! Host side of the depth raycast, `shaders/raycast.wgsl` (with `shaders/camera.wgsl`
//! prepended): pack each capture job's region of interest, dispatch one invocation per pixel,
//! unpack noise-free depth and labels.

use bytemuck::{Pod, Zeroable};

use super::buffers::{bind_jobs, x_groups};
use super::device::{storage, uniform};
use super::GpuBackend;
use crate::backend::CaptureJob;
use crate::error::Result;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::scene::Scene;

/// The kernel's source: the camera, then the raycast.
pub(super) const SOURCE: &str = concat!(
    include_str!("../../../shaders/camera.wgsl"),
    include_str!("../../../shaders/raycast.wgsl")
);

/// Bindings: camera, scenes, jobs, out depth, out labels.
pub(super) const LAYOUT: [wgpu::BindGroupLayoutEntry; 5] = [
    uniform(0),
    storage(1, true),
    storage(2, true),
    storage(3, false),
    storage(4, false),
];

/// The raycast kernel's per-job record (layout matches `Job` in raycast.wgsl): region of
/// interest (first row, first column, width, height; px), scene index, first output pixel.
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

/// The scenes `jobs` use, renumbered in order of first use, the jobs' records pointing into
/// them, and the pixels of all jobs.
fn pack(scenes: &[Scene], jobs: &[CaptureJob]) -> (Vec<Scene>, Vec<RayJobPod>, u32) {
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
    (used, pods, total)
}

/// Each job's frame, cut from the packed depth `d` (m) and labels `l`.
fn unpack(jobs: &[CaptureJob], pods: &[RayJobPod], d: &[f32], l: &[u32]) -> Vec<DepthFrame> {
    jobs.iter()
        .zip(pods)
        .map(|(j, p)| {
            let (a, b) = (p.offset as usize, p.offset as usize + j.roi.len());
            DepthFrame {
                roi: j.roi,
                depth: d[a..b].to_vec(),
                label: l[a..b].iter().map(|&x| x as u8).collect(),
            }
        })
        .collect()
}

impl GpuBackend {
    /// Raycast `jobs` (whose pixels fit one binding) in one submission.
    pub(super) fn raycast_chunk(
        &self,
        cam: &CameraPod,
        scenes: &[Scene],
        jobs: &[CaptureJob],
    ) -> Result<Vec<DepthFrame>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        // Upload only the scenes these jobs use.
        let (used, pods, total) = pack(scenes, jobs);
        let ctx = &self.ctx;
        let mut bufs = self.lock_buffers()?;
        let bufs = &mut *bufs;
        ctx.queue
            .write_buffer(&bufs.camera, 0, bytemuck::bytes_of(cam));
        let scene_buf = ctx.upload(&mut bufs.scenes, bytemuck::cast_slice(&used));
        let out_bytes = total as u64 * 4;
        let depth = bufs.depth.get(&ctx.device, out_bytes).clone();
        let label = bufs.label.get(&ctx.device, out_bytes).clone();
        let mut enc = ctx.encoder("raycast");
        let job_buf = ctx.upload(&mut bufs.ray_jobs, bytemuck::cast_slice(&pods));
        let k = &self.kernels.raycast;
        ctx.record_jobs(&mut enc, &k.pipeline, &k.layout, pods.len(), |r| {
            let groups_x = x_groups(pods[r.clone()].iter().map(|p| p.w * p.h).max().unwrap_or(0))?;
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
        })?;
        let data = ctx.submit_and_read(bufs, enc, &[(&depth, out_bytes), (&label, out_bytes)])?;
        Ok(unpack(
            jobs,
            &pods,
            bytemuck::cast_slice(&data[0]),
            bytemuck::cast_slice(&data[1]),
        ))
    }
}
