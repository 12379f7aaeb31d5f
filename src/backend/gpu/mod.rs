//! The wgpu backend (the `gpu` feature): WGSL compute kernels for every batched stage, held to
//! parity with [`super::ReferenceBackend`] by the per-backend suite in
//! `tests/backend_parity.rs`.
//!
//! Each kernel is one file that owns its resources, as in wgpu's `repeated_compute` example:
//! the depth raycast ([`raycast`], `shaders/raycast.wgsl`), the sensor model and
//! back-projection ([`sense`], `shaders/sense.wgsl`, with the reproducible random numbers and
//! transcendentals of `shaders/fastmath.wgsl`), the ICP correspondence search ([`nn`],
//! `shaders/nn.wgsl`, with the k-d layouts it keeps between calls) and the particle filter's
//! seeding and its whole fused update, random walk and constant velocity ([`pf`],
//! `shaders/pf.wgsl`, `shaders/pf_cv.wgsl`). Each builds its
//! pipelines, bind-group layout and growable buffers in one `new`, next to its shader source,
//! and has unit tests that validate the shader with naga and compare host and WGSL layouts.
//! Setup is apart from the work, as in wgpu's `hello_compute`: [`device`] opens the instance
//! (quietly), adapter, device and queue and knows no kernel; [`plumbing`] holds what every
//! kernel uses (growable buffers, pipeline building, upload, chunked dispatch, readback).
//! Each stage makes one submission per group of jobs that fits a binding and one readback,
//! which waits with a timeout and turns a lost device or a timeout into an error.

mod device;
mod nn;
mod pf;
mod plumbing;
mod raycast;
mod sense;
#[cfg(test)]
mod wgsl;

use std::sync::{Mutex, MutexGuard};

use super::{
    Adapter, Backend, BackendInfo, BackendKind, NnJob, PfCvTask, PfTask, RayJob, SenseJob, Sensor,
};
use crate::backend::info::{AdapterDescription, DeviceType, GpuApi};
use crate::error::{Error, Result};
use crate::perception::pf::{PfParams, PfStepReport};
use crate::perception::pf_cv::PfCvParams;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::Stream;
use crate::sim::sensor::SensedFrame;

use device::Context;
use nn::Nn;
use pf::Pf;
use raycast::Raycast;
use sense::Sense;

pub(super) use device::adapters;

/// The wgpu backend: a device, and each kernel with its own buffers (one stage at a time
/// per kernel).
pub struct GpuBackend {
    ctx: Context,
    adapter: AdapterDescription,
    raycast: Mutex<Raycast>,
    sense: Mutex<Sense>,
    nn: Mutex<Nn>,
    pf: Mutex<Pf>,
}

fn gpu_err(message: impl std::fmt::Display) -> Error {
    Error::Backend {
        backend: BackendKind::Gpu,
        message: message.to_string(),
    }
}

/// A kernel, locked for one stage.
fn lock<T>(kernel: &Mutex<T>) -> Result<MutexGuard<'_, T>> {
    kernel.lock().map_err(|_| gpu_err("kernel lock poisoned"))
}

/// Vulkan's vendor id of Mesa's drivers (`VK_VENDOR_ID_MESA`).
const MESA_VENDOR: u32 = 0x10005;

/// Whether the kernels on `adapter` give the reference backend's results bit for bit: on
/// Mesa's lavapipe — Mesa's Vulkan driver on the CPU (vendor [`MESA_VENDOR`], device type
/// `Cpu`, on Vulkan), which compiles the kernels with LLVM to IEEE f32 code that neither
/// contracts nor reassociates (the kernels also block multiply-add contraction themselves,
/// with their `zero` parameters) and shares the host's correctly rounded operations. The
/// parity suite checks the promise bit for bit. Hardware GPUs (fused multiply-adds,
/// approximate transcendentals) and other drivers are held to tolerances instead — Mesa's
/// llvmpipe on GL too: it passed the suite bit for bit, but on GL the typed fields do not
/// tell it from Mesa's other software driver (softpipe), which has not been checked.
fn bit_exact(adapter: &AdapterDescription) -> bool {
    adapter.api == GpuApi::Vulkan
        && adapter.vendor == MESA_VENDOR
        && adapter.device_type == DeviceType::Cpu
}

impl GpuBackend {
    /// Open the first adapter wgpu offers (honouring `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`,
    /// `WGPU_POWER_PREF`); `Ok(None)` if there is none, an error if `WGPU_ADAPTER_NAME`
    /// matches none or `WGPU_BACKEND` names no backend.
    pub fn new() -> Result<Option<Self>> {
        match device::choose_adapter(&device::compute_instance()?)? {
            Some(adapter) => Self::with_adapter(adapter).map(Some),
            None => Ok(None),
        }
    }

    /// Build the backend on a given adapter: open a device, build every kernel with its
    /// (still empty) buffers.
    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<Self> {
        let (ctx, adapter) = Context::open(&adapter)?;
        let d = &ctx.device;
        let (raycast, sense, nn, pf) = (Raycast::new(d), Sense::new(d), Nn::new(d), Pf::new(d));
        Ok(Self {
            ctx,
            adapter,
            raycast: Mutex::new(raycast),
            sense: Mutex::new(sense),
            nn: Mutex::new(nn),
            pf: Mutex::new(pf),
        })
    }

    /// The adapter this backend runs on.
    pub fn adapter(&self) -> &AdapterDescription {
        &self.adapter
    }
}

impl Backend for GpuBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            kind: BackendKind::Gpu,
            adapter: Adapter::Wgpu(self.adapter.clone()),
            bit_exact: bit_exact(&self.adapter),
        }
    }

    fn raycast(&self, cam: &CameraPod, jobs: &[RayJob<'_>]) -> Result<Vec<DepthFrame>> {
        lock(&self.raycast)?.run(&self.ctx, cam, jobs)
    }

    fn sense(&self, sensor: Sensor<'_>, jobs: &[SenseJob<'_>]) -> Result<Vec<SensedFrame>> {
        lock(&self.sense)?.run(&self.ctx, sensor, jobs)
    }

    fn nearest_neighbours(&self, jobs: &mut [NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        lock(&self.nn)?.run(&self.ctx, jobs)
    }

    fn pf_seed(&self, jobs: &mut [PfTask<'_>], stream: Stream, axes: usize) -> Result<()> {
        lock(&self.pf)?.seed(&self.ctx, jobs, stream, axes)
    }

    fn pf_update(&self, params: &PfParams, jobs: &mut [PfTask<'_>]) -> Result<Vec<PfStepReport>> {
        lock(&self.pf)?.update(&self.ctx, params, jobs)
    }

    fn pf_cv_seed(&self, params: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<()> {
        lock(&self.pf)?.cv_seed(&self.ctx, params, jobs)
    }

    fn pf_cv_update(&self, p: &PfCvParams, jobs: &mut [PfCvTask<'_>]) -> Result<Vec<PfStepReport>> {
        lock(&self.pf)?.cv_update(&self.ctx, p, jobs)
    }

    /// Drops the correspondence kernel's kept k-d layouts.
    fn clear_caches(&self) {
        if let Ok(mut nn) = lock(&self.nn) {
            nn.clear_layouts();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter(
        api: GpuApi,
        device_type: DeviceType,
        vendor: u32,
        driver: &str,
    ) -> AdapterDescription {
        AdapterDescription {
            name: "an adapter".into(),
            api,
            device_type,
            vendor,
            driver: driver.into(),
            driver_info: String::new(),
        }
    }

    /// Exactness is promised on lavapipe alone, read from the adapter's typed fields.
    #[test]
    fn only_lavapipe_promises_the_references_bits() {
        let lavapipe = adapter(GpuApi::Vulkan, DeviceType::Cpu, MESA_VENDOR, "llvmpipe");
        assert!(bit_exact(&lavapipe));
        for other in [
            adapter(GpuApi::Vulkan, DeviceType::DiscreteGpu, 0x10DE, "NVIDIA"),
            adapter(
                GpuApi::Vulkan,
                DeviceType::IntegratedGpu,
                MESA_VENDOR,
                "llvmpipe",
            ),
            adapter(GpuApi::Vulkan, DeviceType::Cpu, 0x1414, "llvmpipe"),
            adapter(GpuApi::Dx12, DeviceType::Cpu, MESA_VENDOR, ""),
        ] {
            assert!(!bit_exact(&other), "{other:?}");
        }
    }
}
