//! The heavy, data-parallel stages behind one small trait, so that a GPU implementation can
//! replace the CPU path without reshaping the pipeline.
//!
//! [`ReferenceBackend`] is each stage's plain sequential definition; [`CpuBackend`] (rayon,
//! k-d trees) and [`GpuBackend`] (wgpu) are held to it by one parity suite run per backend.
//! All take and return the same plain records ([`Scene`], [`CameraPod`],
//! [`DepthFrame`], [`SensedFrame`]); parity between backends is a comparison of those.

mod cpu;
mod gpu;
mod open;
mod reference;

pub use cpu::CpuBackend;
pub use gpu::{
    compute_instance, AdapterDescription, GpuBackend, NnJobPod, PfParamsPod, RayJobPod,
    SenseJobPod, SenseParamsPod, SHADERS,
};
pub use open::{open_backend, thread_pool, BackendChoice, OpenBackend, MAX_THREADS};
pub use reference::ReferenceBackend;

use crate::config::SensorConfig;
use crate::error::Result;
use crate::perception::kdtree::NnHints;
use crate::perception::pf::{PfBatch, PfJob, PfParams, PfStepReport};
use crate::sim::camera::Roi;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::scene::Scene;
use crate::sim::sensor::{CaptureKey, SensedFrame};

/// One capture to make: which environment's scene, which pixels, which random key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureJob {
    /// Index into the scene slice passed alongside.
    pub env: usize,
    /// Pixels to raycast (a region that provably contains the cube, or the full image).
    pub roi: Roi,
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

/// A backend for the batched stages.
pub trait Backend: Send + Sync {
    /// A human-readable name ("cpu", or the GPU adapter).
    fn name(&self) -> String;

    /// Raycast noise-free z-depth and labels for each job (camera frame depth, m).
    fn raycast(
        &self,
        cam: &CameraPod,
        scenes: &[Scene],
        jobs: &[CaptureJob],
    ) -> Result<Vec<DepthFrame>>;

    /// Apply the sensor model to each rendered frame and back-project its cube pixels to a
    /// world-frame cloud. `frames[i]` belongs to `jobs[i]`.
    fn sense(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>>;

    /// [`Backend::sense`] for the clouds alone: each frame's `roi`, `dropped` and world-frame
    /// `cloud` (m) exactly as `sense` gives them, `depth` and `label` left empty. The default
    /// runs `sense` and drops the per-pixel frames; a backend may skip the pixels that cannot
    /// become cube points ([`crate::sim::sensor::sense_cloud`]).
    fn sense_clouds(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>> {
        let mut sensed = self.sense(cam, cfg, jobs, frames)?;
        for s in &mut sensed {
            s.depth = Vec::new();
            s.label = Vec::new();
        }
        Ok(sensed)
    }

    /// ICP correspondence search: for each job, (index, squared distance) of the nearest
    /// reference point of every query point within the job's radius, ties to the lowest
    /// index, [`crate::perception::kdtree::NO_MATCH`] where none — exactly [`crate::perception::kdtree::nearest_neighbours_ref`].
    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>>;

    /// Seed the first `axes` coordinates of each job's particles around its measurement
    /// (3 at initialisation, 2 when re-seeding after a teleport); uniform weights — exactly
    /// [`crate::perception::pf::seed_particles`] per job.
    fn pf_seed(&self, pf: &mut PfBatch, jobs: &[PfJob], stream: Stream, axes: usize) -> Result<()>;

    /// One whole particle-filter update (predict, gate, re-seed or weight, normalise/ESS,
    /// resample) of each job's particles, in place; the per-job reports in job order —
    /// exactly [`crate::perception::pf::update_one`] per job.
    fn pf_update(
        &self,
        params: &PfParams,
        pf: &mut PfBatch,
        jobs: &[PfJob],
    ) -> Result<Vec<PfStepReport>>;
}
