//! The reference backend: every batched stage as the plain, sequential definition it is
//! specified by — one environment after another, one pixel after another, brute-force
//! correspondences. Slow on purpose; the parity tests hold every other backend (the rayon CPU
//! backend with its k-d trees and row splitting, the wgpu kernels) to it.

use super::{
    Adapter, Backend, BackendInfo, BackendKind, NnJob, PfCvTask, PfTask, RayJob, SenseJob, Sensor,
};
use crate::error::Result;
use crate::perception::kdtree::nearest_neighbours_ref;
use crate::perception::pf::{self, PfParams, PfStepReport};
use crate::perception::pf_cv::{self, PfCvParams};
use crate::sim::raycast::{render, CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::sensor::SensedFrame;

/// The definitional implementation of every batched stage (single thread).
#[derive(Debug, Clone, Copy, Default)]
pub struct ReferenceBackend;

impl Backend for ReferenceBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            kind: BackendKind::Reference,
            adapter: Adapter::CallingThread,
            bit_exact: true,
        }
    }

    fn raycast(&self, cam: &CameraPod, jobs: &[RayJob<'_>]) -> Result<Vec<DepthFrame>> {
        Ok(jobs.iter().map(|j| render(cam, j.scene, j.roi)).collect())
    }

    fn sense(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        Ok(jobs.iter().map(|j| sensor.sense(j.key, j.frame)).collect())
    }

    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        Ok(jobs
            .iter()
            .map(|j| nearest_neighbours_ref(j.query, j.reference, j.max_d2))
            .collect())
    }

    fn pf_seed(&self, jobs: &mut [PfTask<'_>], stream: Stream, axes: usize) -> Result<()> {
        for t in jobs {
            pf::seed_particles(t.pos, t.weight, &t.job, stream, axes);
        }
        Ok(())
    }

    fn pf_update(&self, params: &PfParams, jobs: &mut [PfTask<'_>]) -> Result<Vec<PfStepReport>> {
        Ok(jobs
            .iter_mut()
            .map(|t| pf::update_one(params, t.pos, t.weight, &t.job))
            .collect())
    }

    fn pf_cv_seed(&self, params: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<()> {
        for t in jobs {
            pf_cv::seed_one(params, t.pos, t.vel, t.weight, &t.job);
        }
        Ok(())
    }

    fn pf_cv_update(&self, p: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<Vec<PfStepReport>> {
        Ok(jobs
            .iter_mut()
            .map(|t| pf_cv::update_one(p, t.pos, t.vel, t.weight, &t.job))
            .collect())
    }
}
