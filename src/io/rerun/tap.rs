//! A backend that runs every batched stage on another backend and keeps, for each particle
//! filter seeding and update, the particles and weights before and after it: what a
//! recording shows of a filter mode, which an episode's output does not hold. Its results
//! are the other backend's, bit for bit.

use std::sync::Mutex;

use crate::backend::{Backend, BackendInfo, NnJob, PfCvTask, PfTask, RayJob, SenseJob};
use crate::error::Result;
use crate::perception::pf::{PfParams, PfStepReport};
use crate::perception::pf_cv::PfCvParams;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::sensor::{SensedFrame, Sensor};

/// Particles and their weights (world frame, m; weights normalised by the filter).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    pub pos: Vec<[f32; 3]>,
    pub weight: Vec<f32>,
}

impl Particles {
    fn of(task: &PfTask<'_>) -> Self {
        Self::of_parts(task.pos, task.weight)
    }

    fn of_parts(pos: &[[f32; 4]], weight: &[f32]) -> Self {
        Self {
            pos: pos.iter().map(|p| [p[0], p[1], p[2]]).collect(),
            weight: weight.to_vec(),
        }
    }
}

/// One seeding or update of one environment's particles.
#[derive(Debug, Clone)]
pub struct ParticleStep {
    /// The control tick it ran in.
    pub tick: u32,
    /// The environment: its index in the batch.
    pub env: usize,
    /// A seeding (initialisation, or re-seeding after a teleport) rather than an update.
    pub seeded: bool,
    /// The particles before (none for a seeding) and after it.
    pub before: Option<Particles>,
    pub after: Particles,
}

/// [`Backend`] of `inner`, keeping every [`ParticleStep`].
pub struct ParticleTap<'a> {
    inner: &'a dyn Backend,
    steps: Mutex<Vec<ParticleStep>>,
}

impl<'a> ParticleTap<'a> {
    pub fn new(inner: &'a dyn Backend) -> Self {
        Self {
            inner,
            steps: Mutex::new(Vec::new()),
        }
    }

    /// The steps kept so far, in the order they ran; none are kept after.
    pub fn take(&self) -> Vec<ParticleStep> {
        std::mem::take(&mut *self.steps.lock().unwrap_or_else(|e| e.into_inner()))
    }

    fn keep(&self, steps: impl IntoIterator<Item = ParticleStep>) {
        self.steps
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .extend(steps);
    }
}

/// The environment of a PF task: its offset in particles over the particles per environment.
fn env_of(task: &PfTask<'_>) -> usize {
    env_at(task.job.offset, task.pos.len())
}

/// The environment whose `n` particles start at `offset`.
fn env_at(offset: u32, n: usize) -> usize {
    offset as usize / n.max(1)
}

/// The step a constant-velocity filter's seeding or update left in `t` (positions and
/// weights; the velocities are not drawn).
fn cv_step(t: &PfCvTask<'_>, before: Option<Particles>) -> ParticleStep {
    ParticleStep {
        tick: t.job.tick,
        env: env_at(t.job.offset, t.pos.len()),
        seeded: before.is_none(),
        before,
        after: Particles::of_parts(t.pos, t.weight),
    }
}

impl Backend for ParticleTap<'_> {
    fn info(&self) -> BackendInfo {
        self.inner.info()
    }

    fn raycast(&self, cam: &CameraPod, jobs: &[RayJob<'_>]) -> Result<Vec<DepthFrame>> {
        self.inner.raycast(cam, jobs)
    }

    fn sense(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        self.inner.sense(sensor, jobs)
    }

    fn sense_clouds(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        self.inner.sense_clouds(sensor, jobs)
    }

    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        self.inner.nearest_neighbours(jobs)
    }

    fn pf_seed(&self, jobs: &mut [PfTask<'_>], stream: Stream, axes: usize) -> Result<()> {
        self.inner.pf_seed(jobs, stream, axes)?;
        self.keep(jobs.iter().map(|t| ParticleStep {
            tick: t.job.tick,
            env: env_of(t),
            seeded: true,
            before: None,
            after: Particles::of(t),
        }));
        Ok(())
    }

    fn pf_update(&self, params: &PfParams, jobs: &mut [PfTask<'_>]) -> Result<Vec<PfStepReport>> {
        let before: Vec<Particles> = jobs.iter().map(|t| Particles::of(t)).collect();
        let reports = self.inner.pf_update(params, jobs)?;
        self.keep(jobs.iter().zip(before).map(|(t, b)| ParticleStep {
            tick: t.job.tick,
            env: env_of(t),
            seeded: false,
            before: Some(b),
            after: Particles::of(t),
        }));
        Ok(reports)
    }

    fn pf_cv_seed(&self, params: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<()> {
        self.inner.pf_cv_seed(params, jobs)?;
        self.keep(jobs.iter().map(|t| cv_step(t, None)));
        Ok(())
    }

    fn pf_cv_update(&self, p: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<Vec<PfStepReport>> {
        let before: Vec<Particles> = jobs
            .iter()
            .map(|t| Particles::of_parts(t.pos, t.weight))
            .collect();
        let reports = self.inner.pf_cv_update(p, jobs)?;
        self.keep(jobs.iter().zip(before).map(|(t, b)| cv_step(t, Some(b))));
        Ok(reports)
    }

    fn clear_caches(&self) {
        self.inner.clear_caches()
    }
}
