//! The CPU backend: every batched stage with rayon over environments (and over rows of large
//! regions), k-d tree correspondences (the searches of one call that carry no state and share
//! a reference cloud share its tree; nothing is kept between calls). It is held to
//! [`super::ReferenceBackend`] (the plain sequential definition) by the parity suite.

use std::collections::HashMap;

use rayon::prelude::*;

use super::{distinct_references, Adapter, Backend, BackendInfo, BackendKind, CloudKey};
use super::{NnJob, PfCvTask, PfTask, RayJob, SenseJob, Sensor};
use crate::error::Result;
use crate::perception::kdtree::{nearest_neighbours_kd, SearchTree};
use crate::perception::pf::{self, PfParams, PfStepReport};
use crate::perception::pf_cv::{self, PfCvParams};
use crate::sim::camera::Roi;
use crate::sim::raycast::{frame_terms, render_framed, trace_row, CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::scene::Scene;
use crate::sim::sensor::SensedFrame;

/// The parallel CPU implementation of every batched stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuBackend;

/// Regions larger than this are split by rows across threads.
const PAR_PIXELS: usize = 16 * 1024;

fn render_parallel(cam: &CameraPod, scene: &Scene, roi: Roi) -> DepthFrame {
    if roi.len() < PAR_PIXELS {
        return render_framed(cam, scene, roi);
    }
    let w = roi.width() as usize;
    let mut depth = vec![0.0f32; roi.len()];
    let mut label = vec![0u8; roi.len()];
    let terms = frame_terms(cam, scene, roi);
    depth
        .par_chunks_mut(w)
        .zip(label.par_chunks_mut(w))
        .enumerate()
        .for_each(|(i, (drow, lrow))| {
            trace_row(cam, scene, &terms, (roi.r0 + i as u32, roi.c0), drow, lrow);
        });
    DepthFrame { roi, depth, label }
}

/// A search tree for every reference cloud that `jobs` without carried state search, built
/// once per cloud (in parallel).
fn shared_trees(jobs: &[NnJob<'_>]) -> HashMap<CloudKey, SearchTree> {
    let stateless: Vec<&[[f32; 3]]> = jobs
        .iter()
        .filter(|j| j.hints.is_none())
        .map(|j| j.reference)
        .collect();
    distinct_references(&stateless)
        .into_par_iter()
        .map(|(key, r)| (key, SearchTree::new(r)))
        .collect()
}

impl Backend for CpuBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            kind: BackendKind::Cpu,
            adapter: Adapter::Rayon,
            bit_exact: true,
        }
    }

    fn raycast(&self, cam: &CameraPod, jobs: &[RayJob<'_>]) -> Result<Vec<DepthFrame>> {
        Ok(jobs
            .par_iter()
            .map(|j| render_parallel(cam, j.scene, j.roi))
            .collect())
    }

    fn sense(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        Ok(jobs
            .par_iter()
            .map(|j| sensor.sense(j.key, j.frame))
            .collect())
    }

    fn sense_clouds(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        Ok(jobs
            .par_iter()
            .map(|j| sensor.sense_cloud(j.key, j.frame))
            .collect())
    }

    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        let trees = shared_trees(jobs);
        Ok(jobs
            .par_iter_mut()
            .map(|j| match j.hints.as_deref_mut() {
                Some(h) => nearest_neighbours_kd(j.query, j.reference, j.max_d2, Some(h)),
                None => trees[&CloudKey::of(j.reference)].nearest(j.query, j.max_d2),
            })
            .collect())
    }

    fn pf_seed(&self, jobs: &mut [PfTask<'_>], stream: Stream, axes: usize) -> Result<()> {
        jobs.par_iter_mut()
            .for_each(|t| pf::seed_particles(t.pos, t.weight, &t.job, stream, axes));
        Ok(())
    }

    fn pf_update(&self, params: &PfParams, jobs: &mut [PfTask<'_>]) -> Result<Vec<PfStepReport>> {
        Ok(jobs
            .par_iter_mut()
            .map(|t| pf::update_one(params, t.pos, t.weight, &t.job))
            .collect())
    }

    fn pf_cv_seed(&self, params: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<()> {
        jobs.par_iter_mut()
            .for_each(|t| pf_cv::seed_one(params, t.pos, t.vel, t.weight, &t.job));
        Ok(())
    }

    fn pf_cv_update(&self, p: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<Vec<PfStepReport>> {
        Ok(jobs
            .par_iter_mut()
            .map(|t| pf_cv::update_one(p, t.pos, t.vel, t.weight, &t.job))
            .collect())
    }
}
