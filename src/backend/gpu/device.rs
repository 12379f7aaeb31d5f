//! Setup, done once per backend: the wgpu instance (probed quietly), the choice of adapter and
//! its typed description, and the adapter's device and queue with the limit the work is cut
//! to. Knows no kernel: each kernel builds its own pipelines and buffers on the device opened
//! here.

use std::sync::Mutex;

use super::gpu_err;
use crate::backend::info::{AdapterDescription, DeviceType, GpuApi};
use crate::error::Result;

/// The env variable that turns off Mesa's implicit Vulkan device-selection layer
/// (`VK_LAYER_MESA_device_select`; it is the layer manifest's `disable_environment`).
const NO_DEVICE_SELECT: &str = "NODEVICE_SELECT";
/// The env variables that ask that layer for a device: when either is set, the layer stays.
const DEVICE_SELECT_REQUESTS: [&str; 2] = ["MESA_VK_DEVICE_SELECT", "DRI_PRIME"];

/// Serialises the probes, so that the env variable set for one is never seen by another.
static PROBE: Mutex<()> = Mutex::new(());

/// A wgpu instance for compute only (no display handle), configured from the environment
/// like `wgpu::InstanceDescriptor::new_without_display_handle_from_env` (`WGPU_BACKEND`, …).
///
/// wgpu enables every window-system instance extension the Vulkan driver offers
/// (`VK_KHR_wayland_surface`, `…_xcb_surface`, …) and has no option to leave them out. Mesa's
/// implicit device-selection layer, seeing `VK_KHR_wayland_surface` enabled, connects to the
/// Wayland display to find its GPU, and libwayland prints `error: XDG_RUNTIME_DIR is invalid
/// or not set in the environment.` on every headless run, although nothing failed. A compute
/// run needs neither the display nor the layer's choice (wgpu picks the adapter itself), so
/// the layer is turned off for the instance's creation only (the Vulkan loader reads its
/// layers' env variables when an instance is created): `NODEVICE_SELECT=1` is set while the
/// instance is made and removed afterwards, and only when the user has not set
/// `NODEVICE_SELECT` and asks the layer for no device (`MESA_VK_DEVICE_SELECT`, `DRI_PRIME`).
/// Nothing else is silenced: adapter and device errors are reported as before. The variable
/// is process-wide while it is set: probes are serialised by a lock, so probe before starting
/// threads that read the environment outside Rust's `std::env`. A `WGPU_BACKEND` that names
/// no backend, which wgpu would pass over with a log line, is an error ([`check_backends_env`]).
pub(super) fn compute_instance() -> Result<wgpu::Instance> {
    check_backends_env()?;
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    // A poisoned lock only means another probe panicked; the guard protects no data.
    let _probe = PROBE.lock().unwrap_or_else(|e| e.into_inner());
    let quiet = std::env::var_os(NO_DEVICE_SELECT).is_none()
        && DEVICE_SELECT_REQUESTS
            .iter()
            .all(|v| std::env::var_os(v).is_none());
    if !quiet {
        return Ok(wgpu::Instance::new(desc));
    }
    /// Removes the variable again when dropped, on return or on a panic inside wgpu.
    struct Unset;
    impl Drop for Unset {
        fn drop(&mut self) {
            std::env::remove_var(NO_DEVICE_SELECT);
        }
    }
    std::env::set_var(NO_DEVICE_SELECT, "1");
    let _unset = Unset;
    Ok(wgpu::Instance::new(desc))
}

/// The env variable that restricts the wgpu backends tried (a comma-separated list).
const BACKENDS: &str = "WGPU_BACKEND";

/// Refuse a `WGPU_BACKEND` with an item that is no backend (as wgpu's own parser,
/// `Backends::from_comma_list`, reads each item), or with none at all: wgpu would drop such items with a log line nobody sees and then find no adapter (or, for `auto`,
/// quietly fall back to the CPU).
fn check_backends_env() -> Result<()> {
    let value = match std::env::var(BACKENDS) {
        Ok(v) => v,
        Err(std::env::VarError::NotPresent) => return Ok(()),
        Err(e) => return Err(gpu_err(format!("{BACKENDS}: {e}"))),
    };
    let items: Vec<String> = value
        .split(',')
        .map(|b| b.trim().to_lowercase())
        .filter(|b| !b.is_empty())
        .collect();
    let unknown: Vec<&String> = items
        .iter()
        .filter(|b| wgpu::Backends::from_comma_list(b).is_empty())
        .collect();
    if items.is_empty() || !unknown.is_empty() {
        let what = if items.is_empty() {
            "names no backend".to_string()
        } else {
            format!("{unknown:?} is no wgpu backend")
        };
        return Err(gpu_err(format!(
            "{BACKENDS}={value:?}: {what}; expected a comma-separated list of wgpu backends \
             (vulkan, metal, dx12, gl, …; or leave {BACKENDS} unset to try every backend)"
        )));
    }
    Ok(())
}

/// The env variable that names the adapter to take (a case-insensitive part of its name).
const ADAPTER_NAME: &str = "WGPU_ADAPTER_NAME";

/// The adapter `WGPU_ADAPTER_NAME` names — the first whose name contains it, ignoring case,
/// as in `wgpu::util::initialize_adapter_from_env`, which panics where none does: here that
/// is an error listing the adapters there are — or, without the variable, wgpu's default
/// adapter (honouring `WGPU_POWER_PREF`); `Ok(None)` if there is none.
pub(super) fn choose_adapter(instance: &wgpu::Instance) -> Result<Option<wgpu::Adapter>> {
    let wanted = match std::env::var(ADAPTER_NAME) {
        Ok(name) => name,
        Err(std::env::VarError::NotPresent) => {
            let options = wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::from_env().unwrap_or_default(),
                ..Default::default()
            };
            return Ok(pollster::block_on(instance.request_adapter(&options)).ok());
        }
        Err(e) => return Err(gpu_err(format!("{ADAPTER_NAME}: {e}"))),
    };
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let infos: Vec<wgpu::AdapterInfo> = adapters.iter().map(|a| a.get_info()).collect();
    let found = infos
        .iter()
        .position(|i| i.name.to_lowercase().contains(&wanted.to_lowercase()));
    let names: Vec<String> = infos
        .iter()
        .map(|i| format!("{} [{:?}]", i.name, i.backend))
        .collect();
    match found {
        Some(i) => Ok(adapters.into_iter().nth(i)),
        None => Err(gpu_err(format!(
            "{ADAPTER_NAME}={wanted:?} matches no adapter; expected part of one of: {} \
             (`ulag adapters` lists them)",
            if names.is_empty() {
                "(none found)".to_string()
            } else {
                names.join(", ")
            }
        ))),
    }
}

/// The adapters wgpu offers (honouring `WGPU_BACKEND`), described, in wgpu's order.
pub(in crate::backend) fn adapters() -> Result<Vec<AdapterDescription>> {
    let instance = compute_instance()?;
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    Ok(adapters.iter().map(|a| describe(&a.get_info())).collect())
}

/// The typed description of a wgpu adapter.
pub(super) fn describe(info: &wgpu::AdapterInfo) -> AdapterDescription {
    AdapterDescription {
        name: info.name.clone(),
        api: match info.backend {
            wgpu::Backend::Noop => GpuApi::Noop,
            wgpu::Backend::Vulkan => GpuApi::Vulkan,
            wgpu::Backend::Metal => GpuApi::Metal,
            wgpu::Backend::Dx12 => GpuApi::Dx12,
            wgpu::Backend::Gl => GpuApi::Gl,
            wgpu::Backend::BrowserWebGpu => GpuApi::BrowserWebGpu,
        },
        device_type: match info.device_type {
            wgpu::DeviceType::Other => DeviceType::Other,
            wgpu::DeviceType::IntegratedGpu => DeviceType::IntegratedGpu,
            wgpu::DeviceType::DiscreteGpu => DeviceType::DiscreteGpu,
            wgpu::DeviceType::VirtualGpu => DeviceType::VirtualGpu,
            wgpu::DeviceType::Cpu => DeviceType::Cpu,
        },
        vendor: info.vendor,
        driver: info.driver.clone(),
        driver_info: info.driver_info.clone(),
    }
}

/// The device and queue the work runs on, and the adapter limit the work is cut to.
pub(super) struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// The adapter's storage-binding limit (bytes).
    pub max_binding: usize,
}

impl Context {
    /// Open a device on `adapter` with all of the adapter's limits.
    pub fn open(adapter: &wgpu::Adapter) -> Result<(Self, AdapterDescription)> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        if limits.max_storage_buffers_per_shader_stage < 8 {
            return Err(gpu_err(format!(
                "{}: the kernels need 8 storage buffers per stage, the adapter offers {}",
                info.name, limits.max_storage_buffers_per_shader_stage
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ulag"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| gpu_err(format!("cannot open a device on {}: {e}", info.name)))?;
        let ctx = Self {
            device,
            queue,
            max_binding: limits.max_storage_buffer_binding_size as usize,
        };
        Ok((ctx, describe(&info)))
    }
}
