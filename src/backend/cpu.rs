//! The CPU reference backend (rayon).

use rayon::prelude::*;

use super::{Backend, CaptureJob};
use crate::camera::Roi;
use crate::config::SensorConfig;
use crate::error::Result;
use crate::raycast::{render, trace_pixel, CameraPod, DepthFrame};
use crate::scene::Scene;
use crate::sensor::{sense, SensedFrame};

/// The reference implementation of every batched stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuBackend;

/// Regions larger than this are split by rows across threads.
const PAR_PIXELS: usize = 16 * 1024;

fn render_parallel(cam: &CameraPod, scene: &Scene, roi: Roi) -> DepthFrame {
    if roi.len() < PAR_PIXELS {
        return render(cam, scene, roi);
    }
    let w = roi.width() as usize;
    let mut depth = vec![0.0f32; roi.len()];
    let mut label = vec![0u8; roi.len()];
    depth
        .par_chunks_mut(w)
        .zip(label.par_chunks_mut(w))
        .enumerate()
        .for_each(|(i, (drow, lrow))| {
            let r = roi.r0 + i as u32;
            for (j, c) in (roi.c0..roi.c1).enumerate() {
                let (d, l) = trace_pixel(cam, scene, r, c);
                drow[j] = d;
                lrow[j] = l;
            }
        });
    DepthFrame { roi, depth, label }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        "cpu".into()
    }

    fn raycast(
        &self,
        cam: &CameraPod,
        scenes: &[Scene],
        jobs: &[CaptureJob],
    ) -> Result<Vec<DepthFrame>> {
        Ok(jobs
            .par_iter()
            .map(|j| render_parallel(cam, &scenes[j.env], j.roi))
            .collect())
    }

    fn sense(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>> {
        Ok(jobs
            .par_iter()
            .zip(frames.par_iter())
            .map(|(j, f)| sense(cam, cfg, j.key, f))
            .collect())
    }
}
