//! The wgpu backend: WGSL compute kernels for the batched stages, held to parity with
//! [`super::ReferenceBackend`] by the per-backend suite in `tests/backend_parity.rs`.
//!
//! On the GPU today: the depth raycast (`shaders/raycast.wgsl`, host side [`raycast`]), the
//! sensor model and back-projection (`shaders/sense.wgsl`, [`sense`], with the reproducible
//! random numbers and transcendentals of `shaders/fastmath.wgsl`), the ICP correspondence
//! search (`shaders/nn.wgsl`, [`nn`]), and the particle filter's seeding and its whole update
//! — predict, gate, re-seed or weight, normalise/ESS, low-variance resampling — fused into one
//! kernel (`shaders/pf.wgsl`, [`pf`]): every batched stage.
//!
//! Setup is apart from the work, as in wgpu's `hello_compute`: [`device`] opens the instance
//! (quietly: see [`compute_instance`]), adapter and device and builds the pipelines and
//! explicit bind-group layouts once; [`buffers`] holds the reused storage and staging buffers
//! (they only grow) and the upload / chunked dispatch / readback helpers. Each stage makes one
//! submission and at most one readback, which waits with a timeout and turns a lost device
//! or a timeout into an error.

mod buffers;
mod device;
mod nn;
mod pf;
mod raycast;
mod sense;

use std::sync::Mutex;

use bytemuck::Zeroable;

use super::{Backend, CaptureJob, NnJob};
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::perception::pf::{PfBatch, PfJob, PfParams, PfStepReport};
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::scene::Scene;
use crate::sim::sensor::SensedFrame;

use buffers::Buffers;
use device::{Context, Kernels};
use pf::{step_report, PfEntry};

pub use device::{compute_instance, AdapterDescription};
pub use nn::NnJobPod;
pub use pf::PfParamsPod;
pub use raycast::RayJobPod;
pub use sense::{SenseJobPod, SenseParamsPod};

/// The WGSL sources, by kernel (validated by a test with naga): each kernel file with the
/// shared `camera.wgsl` and `fastmath.wgsl` prepended where it uses them.
pub const SHADERS: [(&str, &str); 4] = [
    ("raycast.wgsl", raycast::SOURCE),
    ("nn.wgsl", nn::SOURCE),
    ("sense.wgsl", sense::SOURCE),
    ("pf.wgsl", pf::SOURCE),
];

/// The wgpu backend.
pub struct GpuBackend {
    ctx: Context,
    adapter: AdapterDescription,
    kernels: Kernels,
    buffers: Mutex<Buffers>,
}

fn gpu_err(message: impl std::fmt::Display) -> Error {
    Error::Backend {
        backend: "gpu".into(),
        message: message.to_string(),
    }
}

impl GpuBackend {
    /// Open the first adapter wgpu offers (honouring `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`,
    /// `WGPU_POWER_PREF`); `Ok(None)` if there is none, an error if `WGPU_ADAPTER_NAME`
    /// matches none.
    pub fn new() -> Result<Option<Self>> {
        match device::choose_adapter(&compute_instance())? {
            Some(adapter) => Self::with_adapter(adapter).map(Some),
            None => Ok(None),
        }
    }

    /// Build the backend on a given adapter: open a device, build the kernels, set up the
    /// (still empty) buffers.
    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<Self> {
        let (ctx, adapter) = Context::open(&adapter)?;
        let kernels = Kernels::new(&ctx.device);
        let buffers = Buffers::new(
            &ctx.device,
            std::mem::size_of::<SenseParamsPod>(),
            std::mem::size_of::<PfParamsPod>(),
        );
        Ok(Self {
            ctx,
            adapter,
            kernels,
            buffers: Mutex::new(buffers),
        })
    }

    /// The adapter this backend runs on.
    pub fn adapter(&self) -> &AdapterDescription {
        &self.adapter
    }

    /// The reused buffers, locked for one stage.
    fn lock_buffers(&self) -> Result<std::sync::MutexGuard<'_, Buffers>> {
        self.buffers
            .lock()
            .map_err(|_| gpu_err("buffer lock poisoned"))
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {} (every batched stage on the GPU)", self.adapter)
    }

    fn raycast(
        &self,
        cam: &CameraPod,
        scenes: &[Scene],
        jobs: &[CaptureJob],
    ) -> Result<Vec<DepthFrame>> {
        // Each job counts at least a scene's share of the budget, so that a group's scenes
        // also fit one binding.
        let per_scene =
            self.ctx.max_pixels() / (self.ctx.max_binding / std::mem::size_of::<Scene>()).max(1);
        let mut out = Vec::with_capacity(jobs.len());
        for r in self
            .ctx
            .pixel_groups(jobs.iter().map(|j| j.roi.len().max(per_scene)))
        {
            out.extend(self.raycast_chunk(cam, scenes, &jobs[r])?);
        }
        Ok(out)
    }

    fn sense(
        &self,
        cam: &CameraPod,
        cfg: &SensorConfig,
        jobs: &[CaptureJob],
        frames: &[DepthFrame],
    ) -> Result<Vec<SensedFrame>> {
        let mut out = Vec::with_capacity(jobs.len());
        for r in self.ctx.pixel_groups(jobs.iter().map(|j| j.roi.len())) {
            out.extend(self.sense_chunk(cam, cfg, &jobs[r.clone()], &frames[r])?);
        }
        Ok(out)
    }

    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        let mut out = Vec::with_capacity(jobs.len());
        // Points take 16 bytes per query and reference point, node records 32 per reference
        // point: both bindings stay under the limit.
        let items = |j: &NnJob<'_>| (j.query.len() + j.reference.len()).max(2 * j.reference.len());
        for r in self.ctx.pixel_groups(jobs.iter().map(items)) {
            out.extend(self.nn_chunk(&jobs[r])?);
        }
        Ok(out)
    }

    fn pf_seed(&self, pf: &mut PfBatch, jobs: &[PfJob], stream: Stream, axes: usize) -> Result<()> {
        // Seeding reads no filter parameters beyond N.
        let pod = PfParamsPod {
            n: pf.n as u32,
            stream: stream as u32,
            axes: axes as u32,
            ..PfParamsPod::zeroed()
        };
        self.pf_run(PfEntry::Seed, pod, pf, jobs).map(|_| ())
    }

    fn pf_update(
        &self,
        params: &PfParams,
        pf: &mut PfBatch,
        jobs: &[PfJob],
    ) -> Result<Vec<PfStepReport>> {
        let pod = PfParamsPod::update(params, pf.n);
        let out = self.pf_run(PfEntry::Update, pod, pf, jobs)?;
        Ok(out.iter().map(step_report).collect())
    }
}
