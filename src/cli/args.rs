//! Options shared by several commands: the configuration, the backend and the thread pool.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;

use ulag::backend::{Backend, CpuBackend, GpuBackend};
use ulag::{Config, Model};

/// Options that build the configuration.
#[derive(clap::Args, Clone)]
pub struct ConfigArgs {
    /// TOML file with config overrides (every key optional).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one key, e.g. --set servo.max_step_m=0.003 (repeatable; after --config).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Perception profile: `default` (noise, invalid pixels, segmentation errors, dropouts),
    /// `clean` (a perfect sensor) or `oracle` (a clean sensor, nothing occluding the cube, and
    /// every proxy the true cube pose: perception taken out, control and contact left).
    /// Applied after --config, before --set.
    #[arg(long, value_enum, default_value_t = Profile::Default)]
    pub profile: Profile,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Profile {
    Default,
    Clean,
    Oracle,
}

impl ConfigArgs {
    /// The configuration these options give: the defaults, then `--config`, the profile and
    /// every `--set` in order.
    pub fn build(&self) -> Result<Config> {
        let cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        let mut cfg = match self.profile {
            Profile::Default => cfg,
            Profile::Clean => cfg.with_clean_sensor(),
            Profile::Oracle => cfg.with_oracle_perception(),
        };
        for s in &self.set {
            cfg.set(s).with_context(|| format!("--set {s}"))?;
        }
        Ok(cfg)
    }

    /// True if any option differs from its default.
    pub fn given(&self) -> bool {
        self.config.is_some() || !self.set.is_empty() || self.profile != Profile::Default
    }
}

/// Which backend runs the batched stages.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU when wgpu finds one, else the CPU.
    Auto,
    Cpu,
    Gpu,
}

/// An opened backend, its name and the adapter it runs on.
pub struct OpenBackend {
    pub backend: Box<dyn Backend>,
    pub name: String,
    pub adapter: String,
}

impl OpenBackend {
    fn cpu() -> Self {
        Self {
            backend: Box::new(CpuBackend),
            name: "cpu".into(),
            adapter: "cpu (rayon)".into(),
        }
    }

    fn gpu(g: GpuBackend) -> Self {
        let adapter = g.adapter().to_string();
        Self {
            backend: Box::new(g),
            name: "gpu".into(),
            adapter,
        }
    }
}

/// Open the backend `choice` asks for. `auto` takes a hardware GPU adapter when wgpu finds
/// one, else the CPU backend; software adapters (e.g. Mesa's lavapipe) are used only when
/// `gpu` is asked for.
pub fn open_backend(choice: BackendChoice) -> Result<OpenBackend> {
    match choice {
        BackendChoice::Cpu => Ok(OpenBackend::cpu()),
        BackendChoice::Gpu => match GpuBackend::new()? {
            Some(g) => Ok(OpenBackend::gpu(g)),
            None => bail!("--backend gpu: no wgpu adapter found (WGPU_BACKEND and WGPU_ADAPTER_NAME are honoured); install a GPU driver or Mesa's lavapipe (mesa-vulkan-drivers), or use --backend cpu"),
        },
        BackendChoice::Auto => match GpuBackend::new()? {
            Some(g) if g.adapter().device_type != "Cpu" => Ok(OpenBackend::gpu(g)),
            Some(g) => {
                eprintln!("auto: only the software adapter {} was found; using the CPU backend (--backend gpu uses it)", g.adapter());
                Ok(OpenBackend::cpu())
            }
            None => Ok(OpenBackend::cpu()),
        },
    }
}

/// The most rayon threads `--threads` accepts.
pub const MAX_THREADS: usize = 1024;

/// A rayon pool of `threads` (default: all cores); `--threads` must lie in 1 ..= 1024.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if let Some(n) = threads.filter(|n| !(1..=MAX_THREADS).contains(n)) {
        bail!("--threads {n}: expected 1 ..= {MAX_THREADS} (leave --threads out to use all cores)");
    }
    Ok(rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?)
}

/// The model of the configuration options and a rayon pool of `threads`.
pub fn model_and_pool(
    cfg: &ConfigArgs,
    threads: Option<usize>,
) -> Result<(Model, rayon::ThreadPool)> {
    let model = Model::new(cfg.build()?)?;
    Ok((model, thread_pool(threads)?))
}
