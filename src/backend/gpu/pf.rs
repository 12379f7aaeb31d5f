//! The particle-filter kernels, `shaders/pf.wgsl` (with `shaders/fastmath.wgsl` prepended):
//! the pipelines of its two entry points, `seed` and the fused `update`, their shared
//! bindings and buffers, and their host side — the jobs' particles packed job-major, one
//! workgroup per job. The constant-velocity filter's kernels, `shaders/pf_cv.wgsl` (after
//! both), `cv_seed` and `cv_update`, share them and bind the velocities and their own
//! parameters besides.

use bytemuck::{Pod, Zeroable};

use super::device::Context;
use super::gpu_err;
use super::plumbing::{bind_jobs, storage, uniform, uniform_buffer, Grow, Program, ProgramDesc};
use crate::backend::{PfCvTask, PfTask};
use crate::config::PF_PARTICLES;
use crate::error::Result;
use crate::perception::pf::{PfJob, PfParams, PfStepReport};
use crate::perception::pf_cv::PfCvParams;
use crate::sim::rng::Stream;

/// The kernels' source: the random numbers and transcendentals, then the filter.
const SOURCE: &str = concat!(
    include_str!("../../../shaders/fastmath.wgsl"),
    include_str!("../../../shaders/pf.wgsl")
);

/// The constant-velocity kernels' source: `pf.wgsl`'s, then the constant-velocity filter.
const CV_SOURCE: &str = concat!(
    include_str!("../../../shaders/fastmath.wgsl"),
    include_str!("../../../shaders/pf.wgsl"),
    include_str!("../../../shaders/pf_cv.wgsl")
);

/// Bindings: params, jobs, positions, weights, per-job results.
const LAYOUT: [wgpu::BindGroupLayoutEntry; 5] = [
    uniform(0),
    storage(1, true),
    storage(2, false),
    storage(3, false),
    storage(4, false),
];

/// The constant-velocity kernels' bindings: [`LAYOUT`]'s, then velocities and their own
/// parameters.
const CV_LAYOUT: [wgpu::BindGroupLayoutEntry; 7] = [
    LAYOUT[0],
    LAYOUT[1],
    LAYOUT[2],
    LAYOUT[3],
    LAYOUT[4],
    storage(5, false),
    uniform(6),
];

/// The PF kernel entry points, in `pf.wgsl`.
#[derive(Debug, Clone, Copy)]
enum PfEntry {
    Seed = 0,
    Update = 1,
}

/// The entry points' names, by [`PfEntry`].
const PF_ENTRIES: [&str; 2] = ["seed", "update"];

/// The constant-velocity entry points' names, by [`PfEntry`].
const CV_ENTRIES: [&str; 2] = ["cv_seed", "cv_update"];

/// The constant-velocity kernels' own parameters (layout matches `CvParams` in pf_cv.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
struct CvParamsPod {
    /// Spectral density q of the white-noise acceleration in x, y (m²/s³).
    accel_q: f32,
    /// σ of each velocity component at initialisation (m/s).
    init_velocity_sigma: f32,
    /// The rate at which a particle's velocity is set to zero (1/s).
    stop_rate: f32,
    _pad: u32,
}

impl CvParamsPod {
    fn of(cv: &PfCvParams) -> Self {
        Self {
            accel_q: cv.accel_q,
            init_velocity_sigma: cv.init_velocity_sigma,
            stop_rate: cv.stop_rate,
            _pad: 0,
        }
    }
}

/// The PF kernels' parameters (layout matches `PfParams` in pf.wgsl): base σ and process
/// noise per axis (m, world frame), gate (σ), collapse and resampling fractions, particles
/// per job, the seeding stream and how many axes it seeds.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
struct PfParamsPod {
    /// Process-noise floor per axis (m, world frame; w unused).
    base: [f32; 4],
    /// Random-walk growth per axis (m/√s, world frame; w unused).
    q: [f32; 4],
    /// Gate on the measurement's distance from the belief (σ).
    gate_sigma: f32,
    /// A weighting that leaves ESS below this × N is a collapse: re-seed instead.
    collapse_frac: f32,
    /// Resample when ESS < this × N.
    resample_frac: f32,
    /// Particles per job.
    n: u32,
    /// The random stream seeding draws from, and how many axes it seeds (x, y[, z]).
    stream: u32,
    axes: u32,
    /// Always 0 (blocks multiply-add contraction in the kernels).
    zero: u32,
    _pad: u32,
}

impl PfParamsPod {
    /// The update's parameters for `n` particles per job.
    fn update(params: &PfParams, n: usize) -> Self {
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
fn step_report(o: &[f32; 4]) -> PfStepReport {
    let flags = o[0] as u32;
    PfStepReport {
        reseeded: flags & 1 != 0,
        z_outlier: flags & 2 != 0,
        resampled: flags & 4 != 0,
        ess_before: o[1],
        ess_after: o[2],
    }
}

/// The jobs' requests and particles (positions, weights and, for the constant-velocity
/// kernels, velocities), packed job-major.
struct Packed {
    jobs: Vec<PfJob>,
    pos: Vec<[f32; 4]>,
    weight: Vec<f32>,
    vel: Option<Vec<[f32; 4]>>,
}

/// One job's particles as the kernels take them: positions, weights, velocities if any.
type Slots<'s> = (
    &'s mut [[f32; 4]],
    &'s mut [f32],
    Option<&'s mut [[f32; 4]]>,
);

fn slots_of<'s>(t: &'s mut PfTask<'_>) -> (PfJob, Slots<'s>) {
    (t.job, (&mut *t.pos, &mut *t.weight, None))
}

fn cv_slots_of<'s>(t: &'s mut PfCvTask<'_>) -> (PfJob, Slots<'s>) {
    (t.job, (&mut *t.pos, &mut *t.weight, Some(&mut *t.vel)))
}

fn pack(tasks: &[(PfJob, Slots<'_>)], n: usize) -> Packed {
    let mut pos: Vec<[f32; 4]> = Vec::with_capacity(tasks.len() * n);
    let mut weight: Vec<f32> = Vec::with_capacity(tasks.len() * n);
    let mut vel: Option<Vec<[f32; 4]>> = None;
    for (_, (p, w, v)) in tasks {
        pos.extend_from_slice(p);
        weight.extend_from_slice(w);
        if let Some(v) = v {
            vel.get_or_insert_with(|| Vec::with_capacity(tasks.len() * n))
                .extend_from_slice(v);
        }
    }
    let jobs = tasks.iter().map(|t| t.0).collect();
    Packed {
        jobs,
        pos,
        weight,
        vel,
    }
}

/// Write the packed particles `rp`, `rw` (and velocities `rv`) back to the tasks' particles.
fn scatter(
    tasks: &mut [(PfJob, Slots<'_>)],
    rp: &[[f32; 4]],
    rw: &[f32],
    rv: &[[f32; 4]],
    n: usize,
) {
    for (k, (_, (p, w, v))) in tasks.iter_mut().enumerate() {
        let r = k * n..(k + 1) * n;
        p.copy_from_slice(&rp[r.clone()]);
        w.copy_from_slice(&rw[r.clone()]);
        if let Some(v) = v {
            v.copy_from_slice(&rv[r]);
        }
    }
}

/// The particles per job, which the kernels take to be the same for every job (one batch's)
/// and at most PMAX.
fn particles(tasks: &[(PfJob, Slots<'_>)]) -> Result<usize> {
    let n = tasks.first().map_or(0, |t| t.1 .0.len());
    if tasks.iter().any(|(_, (p, w, v))| {
        p.len() != n || w.len() != n || v.as_ref().is_some_and(|v| v.len() != n)
    }) {
        return Err(gpu_err(
            "the PF kernels take the same number of particles (positions and weights) in every job",
        ));
    }
    if n > *PF_PARTICLES.end() as usize {
        return Err(gpu_err(format!(
            "{n} particles per environment; the PF kernels take at most {} (PMAX in pf.wgsl)",
            PF_PARTICLES.end()
        )));
    }
    Ok(n)
}

/// The PF kernels: their pipelines (one per entry point; one layout for the random walk's,
/// one for the constant-velocity filter's) and the buffers they reuse (they only grow).
pub(super) struct Pf {
    program: Program,
    cv_program: Program,
    params: wgpu::Buffer,
    cv_params: wgpu::Buffer,
    jobs: Grow,
    pos: Grow,
    vel: Grow,
    weight: Grow,
    out: Grow,
    staging: Grow,
}

impl Pf {
    pub fn new(device: &wgpu::Device) -> Self {
        let program = |label, source, layout: &[wgpu::BindGroupLayoutEntry], entry_points| {
            let desc = ProgramDesc {
                label,
                source,
                layout,
                entry_points,
                // Every workgroup variable is written before it is read.
                zero_workgroup_memory: false,
            };
            Program::new(device, &desc)
        };
        Self {
            program: program("pf.wgsl", SOURCE, &LAYOUT, &PF_ENTRIES),
            cv_program: program("pf_cv.wgsl", CV_SOURCE, &CV_LAYOUT, &CV_ENTRIES),
            params: uniform_buffer::<PfParamsPod>(device, "pf params"),
            cv_params: uniform_buffer::<CvParamsPod>(device, "pf_cv params"),
            jobs: Grow::input("pf jobs"),
            pos: Grow::in_out("pf positions"),
            vel: Grow::in_out("pf velocities"),
            weight: Grow::in_out("pf weights"),
            out: Grow::output("pf per-job results"),
            staging: Grow::staging("pf staging"),
        }
    }

    /// Seed the first `axes` coordinates of each job's particles from `stream`.
    pub fn seed(
        &mut self,
        ctx: &Context,
        tasks: &mut [PfTask<'_>],
        stream: Stream,
        axes: usize,
    ) -> Result<()> {
        let mut slots: Vec<_> = tasks.iter_mut().map(slots_of).collect();
        let n = particles(&slots)?;
        // Seeding reads no filter parameters beyond N.
        let pod = PfParamsPod {
            n: n as u32,
            stream: stream as u32,
            axes: axes as u32,
            ..PfParamsPod::zeroed()
        };
        self.run(ctx, (PfEntry::Seed, pod), &mut slots, n)
            .map(|_| ())
    }

    /// One whole update of each job's particles; the per-job reports in job order.
    pub fn update(
        &mut self,
        ctx: &Context,
        params: &PfParams,
        tasks: &mut [PfTask<'_>],
    ) -> Result<Vec<PfStepReport>> {
        let mut slots: Vec<_> = tasks.iter_mut().map(slots_of).collect();
        let n = particles(&slots)?;
        let pod = PfParamsPod::update(params, n);
        let out = self.run(ctx, (PfEntry::Update, pod), &mut slots, n)?;
        Ok(out.iter().map(step_report).collect())
    }

    /// Initialise each job's constant-velocity particles: positions (x, y, z) and
    /// velocities.
    pub fn cv_seed(
        &mut self,
        ctx: &Context,
        cv: &PfCvParams,
        tasks: &mut [PfCvTask<'_>],
    ) -> Result<()> {
        let mut slots: Vec<_> = tasks.iter_mut().map(cv_slots_of).collect();
        let n = particles(&slots)?;
        let pod = PfParamsPod {
            n: n as u32,
            stream: Stream::PfInit as u32,
            axes: 3,
            ..PfParamsPod::zeroed()
        };
        ctx.queue
            .write_buffer(&self.cv_params, 0, bytemuck::bytes_of(&CvParamsPod::of(cv)));
        self.run(ctx, (PfEntry::Seed, pod), &mut slots, n)
            .map(|_| ())
    }

    /// One whole constant-velocity update of each job's particles; the per-job reports in
    /// job order.
    pub fn cv_update(
        &mut self,
        ctx: &Context,
        cv: &PfCvParams,
        tasks: &mut [PfCvTask<'_>],
    ) -> Result<Vec<PfStepReport>> {
        let mut slots: Vec<_> = tasks.iter_mut().map(cv_slots_of).collect();
        let n = particles(&slots)?;
        let pod = PfParamsPod::update(&cv.pf, n);
        ctx.queue
            .write_buffer(&self.cv_params, 0, bytemuck::bytes_of(&CvParamsPod::of(cv)));
        let out = self.run(ctx, (PfEntry::Update, pod), &mut slots, n)?;
        Ok(out.iter().map(step_report).collect())
    }

    /// Run one PF kernel over `tasks` of `n` particles each (the constant-velocity kernel
    /// where the tasks carry velocities): pack them job-major, upload, dispatch one
    /// workgroup per job, read back the particles and the per-job results and write the
    /// particles back into the tasks; returns the per-job results.
    fn run(
        &mut self,
        ctx: &Context,
        (entry, pod): (PfEntry, PfParamsPod),
        tasks: &mut [(PfJob, Slots<'_>)],
        n: usize,
    ) -> Result<Vec<[f32; 4]>> {
        if tasks.is_empty() {
            return Ok(Vec::new());
        }
        let packed = pack(tasks, n);
        let data = self.dispatch(ctx, (entry, &pod), &packed, n)?;
        let vel: &[[f32; 4]] = match data.get(3) {
            Some(v) => bytemuck::cast_slice(v),
            None => &[],
        };
        scatter(
            tasks,
            bytemuck::cast_slice(&data[0]),
            bytemuck::cast_slice(&data[1]),
            vel,
            n,
        );
        Ok(bytemuck::cast_slice(&data[2]).to_vec())
    }

    /// Upload, run `entry` (of the constant-velocity program if `packed` holds velocities)
    /// with one workgroup per job of `n` particles, read back positions, weights, per-job
    /// results and velocities if any.
    fn dispatch(
        &mut self,
        ctx: &Context,
        (entry, pod): (PfEntry, &PfParamsPod),
        packed: &Packed,
        n: usize,
    ) -> Result<Vec<Vec<u8>>> {
        let (jobs, pos, w) = (&packed.jobs, &packed.pos, &packed.weight);
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(pod));
        let jb = ctx.upload(&mut self.jobs, bytemuck::cast_slice(jobs));
        let (pb_len, wb_len, ob_len) = (
            (pos.len() * 16) as u64,
            (w.len() * 4) as u64,
            (jobs.len() * 16) as u64,
        );
        let pb = ctx.upload(&mut self.pos, bytemuck::cast_slice(pos));
        let wb = ctx.upload(&mut self.weight, bytemuck::cast_slice(w));
        let vb = packed
            .vel
            .as_ref()
            .map(|v| ctx.upload(&mut self.vel, bytemuck::cast_slice(v)));
        let ob = self.out.get(&ctx.device, ob_len).clone();
        let (program, names) = match vb {
            Some(_) => (&self.cv_program, &CV_ENTRIES),
            None => (&self.program, &PF_ENTRIES),
        };
        let mut enc = ctx.encoder(names[entry as usize]);
        let (params, cv_params) = (&self.params, &self.cv_params);
        ctx.record_jobs(&mut enc, (program, entry as usize), jobs.len(), |r| {
            let mut bindings = vec![
                params.as_entire_binding(),
                bind_jobs(&jb, &r, std::mem::size_of::<PfJob>()),
                bind_jobs(&pb, &r, n * 16),
                bind_jobs(&wb, &r, n * 4),
                bind_jobs(&ob, &r, 16),
            ];
            if let Some(vb) = &vb {
                bindings.push(bind_jobs(vb, &r, n * 16));
                bindings.push(cv_params.as_entire_binding());
            }
            // One workgroup per job.
            Ok((bindings, (r.len() as u32, 1, 1)))
        })?;
        let mut parts = vec![(&pb, pb_len), (&wb, wb_len), (&ob, ob_len)];
        if let Some(vb) = &vb {
            parts.push((vb, pb_len));
        }
        ctx.submit_and_read(&mut self.staging, enc, &parts)
    }
}

#[cfg(test)]
mod tests {
    use super::super::wgsl::{const_u32, layout_agrees, module};
    use super::*;

    #[test]
    fn the_shader_validates_and_holds_the_hosts_most_particles() {
        let m = module("pf.wgsl", SOURCE);
        // The kernels hold up to PMAX particles per job in workgroup memory.
        assert_eq!(const_u32(&m, "PMAX"), *PF_PARTICLES.end(), "pf.wgsl: PMAX");
        // The update workgroup holds four particle slots per invocation.
        assert_eq!(const_u32(&m, "WG"), *PF_PARTICLES.end() / 4, "pf.wgsl: WG");
        assert_eq!(
            4 * const_u32(&m, "WG"),
            const_u32(&m, "PMAX"),
            "pf.wgsl: PMAX vs 4 × WG"
        );
    }

    #[test]
    fn the_constant_velocity_shader_validates_and_agrees_with_its_host() {
        let m = module("pf_cv.wgsl", CV_SOURCE);
        layout_agrees!(
            &m,
            "CvParams",
            CvParamsPod {
                accel_q,
                init_velocity_sigma,
                stop_rate
            }
        );
        for (name, host) in [
            ("PF_CV_VELOCITY", Stream::PfCvVelocity as u32),
            ("PF_CV_PREDICT", Stream::PfCvPredict as u32),
            ("PREDICT_DRAWS", crate::perception::pf_cv::PREDICT_DRAWS),
        ] {
            assert_eq!(const_u32(&m, name), host, "pf_cv.wgsl: {name}");
        }
    }

    #[test]
    fn host_and_wgsl_struct_layouts_agree() {
        let m = module("pf.wgsl", SOURCE);
        layout_agrees!(
            &m,
            "PfJob",
            PfJob {
                offset,
                seed,
                episode,
                tick,
                z,
                dt,
                sigma,
                use_z
            }
        );
        layout_agrees!(
            &m,
            "PfParams",
            PfParamsPod {
                base,
                q,
                gate_sigma,
                collapse_frac,
                resample_frac,
                n,
                stream,
                axes,
                zero
            }
        );
    }
}
