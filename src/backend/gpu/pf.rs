//! Host side of the particle filter, `shaders/pf.wgsl` (with `shaders/fastmath.wgsl`
//! prepended): its two entry points, `seed` and the fused `update`, over the jobs' particles
//! packed job-major, one workgroup per job.

use bytemuck::{Pod, Zeroable};

use super::buffers::bind_jobs;
use super::device::{storage, uniform};
use super::{gpu_err, GpuBackend};
use crate::config::PF_PARTICLES;
use crate::error::Result;
use crate::perception::pf::{PfBatch, PfJob, PfParams, PfStepReport};
use crate::sim::rng::Stream;

/// The kernels' source: the random numbers and transcendentals, then the filter.
pub(super) const SOURCE: &str = concat!(
    include_str!("../../../shaders/fastmath.wgsl"),
    include_str!("../../../shaders/pf.wgsl")
);

/// Bindings: params, jobs, positions, weights, per-job results.
pub(super) const LAYOUT: [wgpu::BindGroupLayoutEntry; 5] = [
    uniform(0),
    storage(1, true),
    storage(2, false),
    storage(3, false),
    storage(4, false),
];

/// The PF kernel entry points, in `pf.wgsl`.
#[derive(Debug, Clone, Copy)]
pub(super) enum PfEntry {
    Seed = 0,
    Update = 1,
}

/// The entry points' names, by [`PfEntry`].
pub(super) const PF_ENTRIES: [&str; 2] = ["seed", "update"];

/// The PF kernels' parameters (layout matches `PfParams` in pf.wgsl): base σ and process
/// noise per axis (m, world frame), gate (σ), collapse and resampling fractions, particles
/// per job, the seeding stream and how many axes it seeds.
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

impl PfParamsPod {
    /// The update's parameters for `n` particles per job.
    pub(super) fn update(params: &PfParams, n: usize) -> Self {
        Self {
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
            n: n as u32,
            // Re-seeding after a teleport or a collapse: x, y.
            stream: Stream::PfReseed as u32,
            axes: 2,
            zero: 0,
            _pad: 0,
        }
    }
}

/// One job's report from the update's per-job result (flags: 1 re-seeded | 2 z outlier |
/// 4 resampled; ESS before; ESS after).
pub(super) fn step_report(o: &[f32; 4]) -> PfStepReport {
    let flags = o[0] as u32;
    PfStepReport {
        reseeded: flags & 1 != 0,
        z_outlier: flags & 2 != 0,
        resampled: flags & 4 != 0,
        ess_before: o[1],
        ess_after: o[2],
    }
}

/// The jobs' particles (positions, weights), packed job-major.
fn gather(pf: &PfBatch, jobs: &[PfJob]) -> (Vec<[f32; 4]>, Vec<f32>) {
    let n = pf.n;
    let mut pos: Vec<[f32; 4]> = Vec::with_capacity(jobs.len() * n);
    let mut w: Vec<f32> = Vec::with_capacity(jobs.len() * n);
    for j in jobs {
        let o = j.offset as usize;
        pos.extend_from_slice(&pf.pos[o..o + n]);
        w.extend_from_slice(&pf.weight[o..o + n]);
    }
    (pos, w)
}

/// Write the packed particles `rp`, `rw` back to the jobs' places in `pf`.
fn scatter(pf: &mut PfBatch, jobs: &[PfJob], rp: &[[f32; 4]], rw: &[f32]) {
    let n = pf.n;
    for (k, j) in jobs.iter().enumerate() {
        let o = j.offset as usize;
        pf.pos[o..o + n].copy_from_slice(&rp[k * n..(k + 1) * n]);
        pf.weight[o..o + n].copy_from_slice(&rw[k * n..(k + 1) * n]);
    }
}

impl GpuBackend {
    /// Run one PF kernel over `jobs`: pack their particles job-major, upload, dispatch one
    /// workgroup per job, read back the particles and the per-job results and write the
    /// particles back into `pf`; returns the per-job results.
    pub(super) fn pf_run(
        &self,
        entry: PfEntry,
        pod: PfParamsPod,
        pf: &mut PfBatch,
        jobs: &[PfJob],
    ) -> Result<Vec<[f32; 4]>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        if pf.n > *PF_PARTICLES.end() as usize {
            return Err(gpu_err(format!(
                "{} particles per environment; the PF kernels take at most {} (PMAX in pf.wgsl)",
                pf.n,
                PF_PARTICLES.end()
            )));
        }
        let (pos, w) = gather(pf, jobs);
        let data = self.pf_dispatch(entry, &pod, jobs, &pos, &w, pf.n)?;
        scatter(
            pf,
            jobs,
            bytemuck::cast_slice(&data[0]),
            bytemuck::cast_slice(&data[1]),
        );
        Ok(bytemuck::cast_slice(&data[2]).to_vec())
    }

    /// Upload, run `entry` with one workgroup per job of `n` particles, read back positions,
    /// weights and per-job results.
    fn pf_dispatch(
        &self,
        entry: PfEntry,
        pod: &PfParamsPod,
        jobs: &[PfJob],
        pos: &[[f32; 4]],
        w: &[f32],
        n: usize,
    ) -> Result<Vec<Vec<u8>>> {
        let ctx = &self.ctx;
        let mut bufs = self.lock_buffers()?;
        let bufs = &mut *bufs;
        ctx.queue
            .write_buffer(&bufs.pf_params, 0, bytemuck::bytes_of(pod));
        let jb = ctx.upload(&mut bufs.pf_jobs, bytemuck::cast_slice(jobs));
        let (pb_len, wb_len, ob_len) = (
            (pos.len() * 16) as u64,
            (w.len() * 4) as u64,
            (jobs.len() * 16) as u64,
        );
        let pb = ctx.upload(&mut bufs.pf_pos, bytemuck::cast_slice(pos));
        let wb = ctx.upload(&mut bufs.pf_weight, bytemuck::cast_slice(w));
        let ob = bufs.pf_out.get(&ctx.device, ob_len).clone();
        let mut enc = ctx.encoder(PF_ENTRIES[entry as usize]);
        let (pipeline, layout) = (&self.kernels.pf[entry as usize], &self.kernels.pf_layout);
        ctx.record_jobs(&mut enc, pipeline, layout, jobs.len(), |r| {
            Ok((
                vec![
                    bufs.pf_params.as_entire_binding(),
                    bind_jobs(&jb, &r, std::mem::size_of::<PfJob>()),
                    bind_jobs(&pb, &r, n * 16),
                    bind_jobs(&wb, &r, n * 4),
                    bind_jobs(&ob, &r, 16),
                ],
                // One workgroup per job.
                (r.len() as u32, 1, 1),
            ))
        })?;
        ctx.submit_and_read(bufs, enc, &[(&pb, pb_len), (&wb, wb_len), (&ob, ob_len)])
    }
}
