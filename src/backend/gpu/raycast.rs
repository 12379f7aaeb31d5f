//! The depth raycast kernel, `shaders/raycast.wgsl` (with `shaders/camera.wgsl` prepended):
//! its pipeline, bindings and buffers, and its host side — pack each job's region of interest
//! and scene, dispatch one invocation per pixel, unpack noise-free depth and labels.

use std::collections::HashMap;

use bytemuck::{Pod, Zeroable};

use super::device::Context;
use super::plumbing::{bind_jobs, storage, uniform, uniform_buffer, x_groups};
use super::plumbing::{Grow, Program};
use crate::backend::RayJob;
use crate::error::Result;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::scene::Scene;

/// The kernel's source: the camera, then the raycast.
const SOURCE: &str = concat!(
    include_str!("../../../shaders/camera.wgsl"),
    include_str!("../../../shaders/raycast.wgsl")
);

/// Bindings: camera, scenes, jobs, out depth, out labels.
const LAYOUT: [wgpu::BindGroupLayoutEntry; 5] = [
    uniform(0),
    storage(1, true),
    storage(2, true),
    storage(3, false),
    storage(4, false),
];

/// The kernel's per-job record (layout matches `Job` in raycast.wgsl): region of interest
/// (first row, first column, width, height; px), scene index, first output pixel.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
struct RayJobPod {
    /// First row and first column of the region (px).
    r0: u32,
    c0: u32,
    /// Width and height of the region (px).
    w: u32,
    h: u32,
    /// Index of the job's scene among the uploaded scenes.
    scene: u32,
    /// The region's first pixel in the packed depth and label outputs.
    offset: u32,
    _pad: [u32; 2],
}

/// The raycast kernel: its pipeline and the buffers it reuses (they only grow).
pub(super) struct Raycast {
    program: Program,
    camera: wgpu::Buffer,
    scenes: Grow,
    jobs: Grow,
    depth: Grow,
    label: Grow,
    staging: Grow,
}

/// The scenes `jobs` use (each once, in order of first use), the jobs' records pointing into
/// them, and the pixels of all jobs.
fn pack(jobs: &[RayJob<'_>]) -> (Vec<Scene>, Vec<RayJobPod>, u32) {
    let mut local: HashMap<*const Scene, u32> = HashMap::new();
    let mut used: Vec<Scene> = Vec::new();
    let mut pods = Vec::with_capacity(jobs.len());
    let mut total = 0u32;
    for j in jobs {
        let scene = *local.entry(std::ptr::from_ref(j.scene)).or_insert_with(|| {
            used.push(*j.scene);
            used.len() as u32 - 1
        });
        pods.push(RayJobPod {
            r0: j.roi.r0,
            c0: j.roi.c0,
            w: j.roi.width(),
            h: j.roi.height(),
            scene,
            offset: total,
            _pad: [0; 2],
        });
        total += j.roi.len() as u32;
    }
    (used, pods, total)
}

/// Each job's frame, cut from the packed depth `d` (m) and labels `l`.
fn unpack(jobs: &[RayJob<'_>], pods: &[RayJobPod], d: &[f32], l: &[u32]) -> Vec<DepthFrame> {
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

impl Raycast {
    pub fn new(device: &wgpu::Device) -> Self {
        Self {
            program: Program::main(device, "raycast.wgsl", SOURCE, &LAYOUT),
            camera: uniform_buffer::<CameraPod>(device, "camera"),
            scenes: Grow::input("scenes"),
            jobs: Grow::input("ray jobs"),
            depth: Grow::output("depth"),
            label: Grow::output("labels"),
            staging: Grow::staging("raycast staging"),
        }
    }

    /// Raycast every job, in groups whose pixels and scenes fit one binding; the frames in
    /// job order.
    pub fn run(
        &mut self,
        ctx: &Context,
        cam: &CameraPod,
        jobs: &[RayJob<'_>],
    ) -> Result<Vec<DepthFrame>> {
        // Each job counts at least a scene's share of the budget, so that a group's scenes
        // also fit one binding.
        let per_scene = ctx.max_pixels() / (ctx.max_binding / std::mem::size_of::<Scene>()).max(1);
        let mut out = Vec::with_capacity(jobs.len());
        for r in ctx.pixel_groups(jobs.iter().map(|j| j.roi.len().max(per_scene))) {
            out.extend(self.run_group(ctx, cam, &jobs[r])?);
        }
        Ok(out)
    }

    /// Raycast `jobs` (at least one; their pixels fit one binding) in one submission.
    fn run_group(
        &mut self,
        ctx: &Context,
        cam: &CameraPod,
        jobs: &[RayJob<'_>],
    ) -> Result<Vec<DepthFrame>> {
        // Upload only the scenes these jobs use.
        let (used, pods, total) = pack(jobs);
        ctx.queue
            .write_buffer(&self.camera, 0, bytemuck::bytes_of(cam));
        let scene_buf = ctx.upload(&mut self.scenes, bytemuck::cast_slice(&used));
        let out_bytes = total as u64 * 4;
        let depth = self.depth.get(&ctx.device, out_bytes).clone();
        let label = self.label.get(&ctx.device, out_bytes).clone();
        let mut enc = ctx.encoder("raycast");
        let job_buf = ctx.upload(&mut self.jobs, bytemuck::cast_slice(&pods));
        let camera = &self.camera;
        ctx.record_jobs(&mut enc, (&self.program, 0), pods.len(), |r| {
            let groups_x = x_groups(pods[r.clone()].iter().map(|p| p.w * p.h).max().unwrap_or(0))?;
            Ok((
                vec![
                    camera.as_entire_binding(),
                    scene_buf.as_entire_binding(),
                    bind_jobs(&job_buf, &r, std::mem::size_of::<RayJobPod>()),
                    depth.as_entire_binding(),
                    label.as_entire_binding(),
                ],
                (groups_x, r.len() as u32, 1),
            ))
        })?;
        let parts = [(&depth, out_bytes), (&label, out_bytes)];
        let data = ctx.submit_and_read(&mut self.staging, enc, &parts)?;
        Ok(unpack(
            jobs,
            &pods,
            bytemuck::cast_slice(&data[0]),
            bytemuck::cast_slice(&data[1]),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::super::wgsl::{const_u32, layout_agrees, module};
    use super::*;
    use crate::sim::scene::{kind, Label, Prim};

    #[test]
    fn the_shader_validates_and_shares_the_hosts_constants() {
        let m = module("raycast.wgsl", SOURCE);
        for (name, rust) in [
            ("KIND_BOX", kind::BOX),
            ("KIND_CAPSULE", kind::CAPSULE),
            ("KIND_CYLINDER", kind::CYLINDER),
            ("BACKGROUND", Label::Background as u32),
        ] {
            assert_eq!(
                const_u32(&m, name),
                rust,
                "raycast.wgsl: const {name} vs Rust"
            );
        }
    }

    /// The kernel names the kinds, not their numbers: no bare `p.kind == <literal>`.
    #[test]
    fn the_shader_dispatches_on_named_kinds() {
        for (i, _) in SOURCE.match_indices("p.kind ==") {
            let rest = SOURCE[i + "p.kind ==".len()..].trim_start();
            assert!(
                rest.starts_with("KIND_"),
                "raycast.wgsl compares p.kind with a literal: {}",
                &rest[..rest.len().min(20)]
            );
        }
        assert_eq!(SOURCE.matches("p.kind == KIND_").count(), 3);
    }

    #[test]
    fn host_and_wgsl_struct_layouts_agree() {
        let m = module("raycast.wgsl", SOURCE);
        layout_agrees!(
            &m,
            "Prim",
            Prim {
                center,
                kind,
                axis_x,
                label,
                axis_y,
                radius,
                axis_z,
                half
            }
        );
        layout_agrees!(&m, "Scene", Scene { prims, count });
        layout_agrees!(
            &m,
            "Camera",
            CameraPod {
                axis_x,
                axis_y,
                axis_z,
                pos,
                fx,
                fy,
                cx,
                cy,
                width,
                height,
                near,
                far
            }
        );
        layout_agrees!(
            &m,
            "Job",
            RayJobPod {
                r0,
                c0,
                w,
                h,
                scene,
                offset
            }
        );
    }
}
