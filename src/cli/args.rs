//! Options shared by several commands: the configuration, the backend and the thread pool.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::ValueEnum;

pub use ulag::backend::BackendChoice;
use ulag::backend::OpenBackend;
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

/// The parser of `--backend`: one of [`BackendChoice::ALL`] by its name, `auto` with its help.
pub fn backend_choice() -> impl clap::builder::TypedValueParser<Value = BackendChoice> {
    use clap::builder::TypedValueParser as _;
    let values = BackendChoice::ALL.map(|c| {
        let v = clap::builder::PossibleValue::new(c.name());
        match c {
            BackendChoice::Auto => v.help(
                "A hardware GPU when wgpu finds one, else the CPU (a software adapter such as \
                 Mesa's lavapipe only when `gpu` is asked for)",
            ),
            BackendChoice::Cpu | BackendChoice::Gpu => v,
        }
    });
    clap::builder::PossibleValuesParser::new(values).map(|s| {
        s.parse::<BackendChoice>()
            .expect("one of the possible values")
    })
}

/// Open the backend `--backend` asks for, saying on stderr why `auto` passed over a
/// software adapter.
pub fn open_backend(choice: BackendChoice) -> Result<OpenBackend> {
    let opened = ulag::backend::open_backend(choice)?;
    if let Some(note) = &opened.note {
        note!("{note}");
    }
    Ok(opened)
}

/// The rayon pool `--threads` asks for (default: all cores).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    ulag::backend::thread_pool(threads).map_err(|e| match e {
        ulag::Error::Threads { threads: n, max } => anyhow::anyhow!(
            "--threads {n}: expected 1 ..= {max} (leave --threads out to use all cores)"
        ),
        e => e.into(),
    })
}

/// The model of the configuration options and a rayon pool of `threads`.
pub fn model_and_pool(
    cfg: &ConfigArgs,
    threads: Option<usize>,
) -> Result<(Model, rayon::ThreadPool)> {
    let model = Model::new(cfg.build()?)?;
    Ok((model, thread_pool(threads)?))
}

/// One number of a comma-separated list (`--shifts-cm`, `--lags-ms`, `bench --sizes`), spaces
/// around it allowed (`"0, 100"`), as `--modes` allows them around its names.
pub fn list_number<T: std::str::FromStr>(text: &str) -> std::result::Result<T, String>
where
    T::Err: std::fmt::Display,
{
    let text = text.trim();
    text.parse()
        .map_err(|e| format!("`{text}` is not a number ({e})"))
}
