//! The heavy, data-parallel stages behind one small trait, so that a GPU implementation can
//! replace the CPU reference without reshaping the pipeline.
//!
//! Both implementations take and return the same plain records ([`Scene`], [`CameraPod`],
//! [`DepthFrame`], [`SensedFrame`]); parity between backends is a comparison of those.

mod cpu;
mod gpu;

pub use cpu::CpuBackend;
pub use gpu::{
    AdapterDescription, GpuBackend, NnJobPod, PfParamsPod, RayJobPod, SenseJobPod, SenseParamsPod,
    SHADERS,
};

use crate::camera::Roi;
use crate::config::SensorConfig;
use crate::error::Result;
use crate::pf::{Gate, PfBatch, PfJob, PfParams};
use crate::raycast::{CameraPod, DepthFrame};
use crate::rng::Stream;
use crate::scene::Scene;
use crate::sensor::{CaptureKey, SensedFrame};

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
#[derive(Debug, Clone, Copy)]
pub struct NnJob<'a> {
    pub query: &'a [[f32; 3]],
    pub reference: &'a [[f32; 3]],
    pub max_d2: f32,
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

    /// ICP correspondence search: for each job, (index, squared distance) of the nearest
    /// reference point of every query point within the job's radius, ties to the lowest
    /// index, `icp::NO_MATCH` where none — exactly [`crate::icp::nearest_neighbours_ref`].
    fn nearest_neighbours(&self, jobs: &[NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>>;

    /// PF step 1: lag-adaptive process noise for each job's particles.
    fn pf_predict(&self, params: &PfParams, pf: &mut PfBatch, jobs: &[PfJob]) -> Result<()>;

    /// PF step 2: is each job's measurement inconsistent with its whole belief (x, y: a
    /// teleport; z: an outlier)?
    fn pf_gate(&self, params: &PfParams, pf: &PfBatch, jobs: &[PfJob]) -> Result<Vec<Gate>>;

    /// Seed the first `axes` coordinates of each job's particles around its measurement
    /// (3 at initialisation, 2 when re-seeding after a teleport); uniform weights.
    fn pf_seed(&self, pf: &mut PfBatch, jobs: &[PfJob], stream: Stream, axes: usize) -> Result<()>;

    /// PF step 3: multiply each job's weights by the measurement likelihood.
    fn pf_weight(&self, pf: &mut PfBatch, jobs: &[PfJob]) -> Result<()>;

    /// PF step 4: normalise each job's weights; returns its ESS.
    fn pf_normalise(&self, pf: &mut PfBatch, jobs: &[PfJob]) -> Result<Vec<f32>>;

    /// PF step 5: systematic resampling where ESS < threshold; returns whether it did.
    fn pf_resample(
        &self,
        params: &PfParams,
        pf: &mut PfBatch,
        jobs: &[PfJob],
        ess: &[f32],
    ) -> Result<Vec<bool>>;
}
