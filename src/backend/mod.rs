//! The heavy, data-parallel stages behind one small trait, so that a GPU implementation can
//! replace the CPU reference without reshaping the pipeline.
//!
//! Both implementations take and return the same plain records ([`Scene`], [`CameraPod`],
//! [`DepthFrame`], [`SensedFrame`]); parity between backends is a comparison of those.

mod cpu;

pub use cpu::CpuBackend;

use crate::camera::Roi;
use crate::config::SensorConfig;
use crate::error::Result;
use crate::raycast::{CameraPod, DepthFrame};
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
}
