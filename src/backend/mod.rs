//! The heavy, data-parallel stages behind one small trait, so that a GPU implementation can
//! replace the CPU path without reshaping the pipeline.
//!
//! [`ReferenceBackend`] is each stage's plain sequential definition; [`CpuBackend`] (rayon,
//! k-d trees) and, with the `gpu` feature, `GpuBackend` (wgpu) are held to it by one parity
//! suite run per backend. Each stage takes one slice of jobs, each job holding its own inputs
//! ([`RayJob`], [`SenseJob`], [`NnJob`], [`PfTask`], [`PfCvTask`]), and returns one typed result per job in
//! job order; parity between backends is a comparison of those results. [`Backend::info`]
//! says which backend it is and whether it promises the reference's results bit for bit.

mod cpu;
#[cfg(feature = "gpu")]
mod gpu;
pub(crate) mod info;
mod open;
mod reference;

pub use crate::sim::sensor::Sensor;
pub use cpu::CpuBackend;
#[cfg(feature = "gpu")]
pub use gpu::GpuBackend;
pub use info::{Adapter, AdapterDescription, BackendInfo, BackendKind, DeviceType, GpuApi};
pub use open::{
    adapters, cores, open_backend, thread_pool, BackendChoice, OpenBackend, MAX_THREADS,
};
pub use reference::ReferenceBackend;

use crate::error::Result;
use crate::perception::kdtree::NnHints;
use crate::perception::pf::{PfBatch, PfJob, PfParams, PfStepReport};
use crate::perception::pf_cv::PfCvParams;
use crate::sim::camera::Roi;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::scene::Scene;
use crate::sim::sensor::{CaptureKey, SensedFrame};

/// One depth image to render: a scene and the pixels of it to raycast.
#[derive(Debug, Clone, Copy)]
pub struct RayJob<'a> {
    /// The scene (world frame, m).
    pub scene: &'a Scene,
    /// Pixels to raycast (a region that provably contains the cube, or the full image).
    pub roi: Roi,
}

/// One rendered frame to pass through the sensor model.
#[derive(Debug, Clone, Copy)]
pub struct SenseJob<'a> {
    /// The noise-free frame (z-depth in m, labels) over its region of interest.
    pub frame: &'a DepthFrame,
    /// Key of the sensor model's random draws.
    pub key: CaptureKey,
}

/// One nearest-neighbour search: for every query point its nearest reference point within
/// squared distance `max_d2` (m²; world frame).
#[derive(Debug)]
pub struct NnJob<'a> {
    pub query: &'a [[f32; 3]],
    pub reference: &'a [[f32; 3]],
    pub max_d2: f32,
    /// The search state these queries carry between searches of this reference (ICP: one
    /// per registration, kept across its iterations), or `None`. A backend may read and
    /// renew it to skip work; the answer never depends on it.
    pub hints: Option<&'a mut NnHints>,
}

/// One environment's particle-filter step: its request and its particles, borrowed from the
/// batch they live in.
#[derive(Debug)]
pub struct PfTask<'a> {
    pub job: PfJob,
    /// Particle positions (x, y, z, 0; world frame, m).
    pub pos: &'a mut [[f32; 4]],
    /// Particle weights, one per position.
    pub weight: &'a mut [f32],
}

impl<'a> PfTask<'a> {
    /// The task of each of `jobs` over its particles in `batch` (the `batch.n` from its
    /// `offset`), in job order.
    ///
    /// # Panics
    /// If two jobs name the same environment's particles, or an offset is not a multiple of
    /// `batch.n` within the batch.
    pub fn of(batch: &'a mut PfBatch, jobs: &[PfJob]) -> Vec<Self> {
        particles_of(batch, jobs)
            .into_iter()
            .zip(jobs)
            .map(|((pos, _, weight), job)| PfTask {
                job: *job,
                pos,
                weight,
            })
            .collect()
    }
}

/// One environment's constant-velocity particle-filter step: its request and its particles,
/// borrowed from the batch they live in.
#[derive(Debug)]
pub struct PfCvTask<'a> {
    pub job: PfJob,
    /// Particle positions (x, y, z, 0; world frame, m).
    pub pos: &'a mut [[f32; 4]],
    /// Particle velocities (vx, vy, 0, 0; world frame, m/s), one per position.
    pub vel: &'a mut [[f32; 4]],
    /// Particle weights, one per position.
    pub weight: &'a mut [f32],
}

/// The particles of each of `jobs` in `batch` (the `batch.n` from its `offset`), in job
/// order: positions, velocities, weights.
///
/// # Panics
/// If two jobs name the same environment's particles, or an offset is not a multiple of
/// `batch.n` within the batch.
#[allow(clippy::type_complexity)]
fn particles_of<'a>(
    batch: &'a mut PfBatch,
    jobs: &[PfJob],
) -> Vec<(&'a mut [[f32; 4]], &'a mut [[f32; 4]], &'a mut [f32])> {
    let n = batch.n;
    let mut slots: Vec<_> = batch
        .pos
        .chunks_mut(n)
        .zip(batch.vel.chunks_mut(n))
        .zip(batch.weight.chunks_mut(n))
        .map(|((p, v), w)| Some((p, v, w)))
        .collect();
    jobs.iter()
        .map(|job| {
            assert_eq!(
                job.offset as usize % n,
                0,
                "a PF job's offset is a multiple of N"
            );
            slots[job.offset as usize / n]
                .take()
                .expect("each environment's particles in one PF job at most")
        })
        .collect()
}

impl<'a> PfCvTask<'a> {
    /// The task of each of `jobs` over its particles in `batch` (the `batch.n` from its
    /// `offset`), in job order.
    ///
    /// # Panics
    /// As [`PfTask::of`].
    pub fn of(batch: &'a mut PfBatch, jobs: &[PfJob]) -> Vec<Self> {
        particles_of(batch, jobs)
            .into_iter()
            .zip(jobs)
            .map(|((pos, vel, weight), job)| PfCvTask {
                job: *job,
                pos,
                vel,
                weight,
            })
            .collect()
    }
}

/// A backend for the batched stages.
pub trait Backend: Send + Sync {
    /// Which backend this is, what it runs on, and whether it reproduces
    /// [`ReferenceBackend`] bit for bit (its `Display` is the name runs record).
    fn info(&self) -> BackendInfo;

    /// Raycast noise-free z-depth (camera frame, m) and labels of each job's region.
    fn raycast(&self, cam: &CameraPod, jobs: &[RayJob<'_>]) -> Result<Vec<DepthFrame>>;

    /// Apply the sensor model to each job's frame and back-project its cube pixels to a
    /// world-frame cloud (m).
    fn sense(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>>;

    /// [`Backend::sense`] for the clouds alone: each frame's `roi`, `dropped` and world-frame
    /// `cloud` (m) exactly as `sense` gives them, `depth` and `label` left empty. The default
    /// runs `sense` and drops the per-pixel frames; a backend may skip the pixels that cannot
    /// become cube points ([`Sensor::sense_cloud`]).
    fn sense_clouds(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        let mut sensed = self.sense(sensor, jobs)?;
        for s in &mut sensed {
            s.depth = Vec::new();
            s.label = Vec::new();
        }
        Ok(sensed)
    }

    /// ICP correspondence search: for each job, (index, squared distance) of the nearest
    /// reference point of every query point within the job's radius, ties to the lowest
    /// index, [`crate::perception::kdtree::NO_MATCH`] where none — exactly
    /// [`crate::perception::kdtree::nearest_neighbours_ref`].
    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>>;

    /// Seed the first `axes` coordinates of each job's particles around its measurement
    /// (3 at initialisation, 2 when re-seeding after a teleport); uniform weights — exactly
    /// [`crate::perception::pf::seed_particles`] per job.
    fn pf_seed(&self, jobs: &mut [PfTask<'_>], stream: Stream, axes: usize) -> Result<()>;

    /// One whole particle-filter update (predict, gate, re-seed or weight, normalise/ESS,
    /// resample) of each job's particles, in place; the per-job reports in job order —
    /// exactly [`crate::perception::pf::update_one`] per job.
    fn pf_update(&self, params: &PfParams, jobs: &mut [PfTask<'_>]) -> Result<Vec<PfStepReport>>;

    /// Initialise each job's constant-velocity particles at its measurement (positions in
    /// x, y, z, velocities around zero); uniform weights — exactly
    /// [`crate::perception::pf_cv::seed_one`] per job.
    fn pf_cv_seed(&self, params: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<()>;

    /// One whole constant-velocity particle-filter update (predict over the job's Δt, gate,
    /// re-seed or weight, normalise/ESS, resample) of each job's particles, in place; the
    /// per-job reports in job order — exactly [`crate::perception::pf_cv::update_one`] per
    /// job.
    fn pf_cv_update(&self, p: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<Vec<PfStepReport>>;

    /// Drop the search structures the backend keeps from one call to the next (answers never
    /// depend on them), e.g. so that a benchmark times their construction. The default keeps
    /// none.
    fn clear_caches(&self) {}
}

/// A reference cloud's identity within one call: its address and length. Jobs of one call
/// borrow their clouds at once, so two jobs with the same key search the same points; across
/// calls a key may name other points, and a structure kept under it must be verified.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct CloudKey(usize, usize);

impl CloudKey {
    fn of(cloud: &[[f32; 3]]) -> Self {
        Self(cloud.as_ptr() as usize, cloud.len())
    }
}

/// The distinct reference clouds of `jobs` (the same slice counts once), in order of first
/// use: what a search structure is built over once per call.
fn distinct_references<'a>(jobs: &[&'a [[f32; 3]]]) -> Vec<(CloudKey, &'a [[f32; 3]])> {
    let mut seen = std::collections::HashSet::new();
    jobs.iter()
        .filter(|r| seen.insert(CloudKey::of(r)))
        .map(|r| (CloudKey::of(r), *r))
        .collect()
}
