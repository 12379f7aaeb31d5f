//! Options shared by several commands: the configuration, the backend, the thread pool and
//! one camera's flags.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::ValueEnum;

pub use ulag::backend::BackendChoice;
use ulag::backend::OpenBackend;
use ulag::experiment::grid::spec::parse_latency;
use ulag::experiment::grid::GridSpec;
use ulag::experiment::replay::CameraFilter;
use ulag::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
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

    /// Whether the user gave the config key `key` (`section.name`): by a `--set` or in the
    /// `--config` file (whatever its value, the default's too).
    pub fn gives(&self, key: &str) -> Result<bool> {
        let set = self
            .set
            .iter()
            .any(|s| s.split_once('=').is_some_and(|(k, _)| k.trim() == key));
        let Some(path) = self.config.as_ref().filter(|_| !set) else {
            return Ok(set);
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("--config {}", path.display()))?;
        let table: toml::Table = text
            .parse()
            .with_context(|| format!("--config {}", path.display()))?;
        let mut node = Some(&toml::Value::Table(table));
        for part in key.split('.') {
            node = node.and_then(|v| v.get(part));
        }
        Ok(node.is_some())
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

/// One camera's flags, a value each: `ulag episode`'s camera, each flag overriding the
/// config's `[stream]` key of its name ([`CameraFlags::params`]), and `ulag replay`'s camera
/// filters ([`CameraFlags::filter`]). Each use names its role in the heading its flags are
/// listed under ([`CameraFlags::OVERRIDES`], [`CameraFlags::FILTERS`]).
#[derive(clap::Args)]
pub struct CameraFlags {
    /// Frame period P (ms): 0 = on demand (the paper's camera), else a camera stream of one
    /// frame every P ms, at least one control tick (33.3: a 30 Hz camera).
    #[arg(long, value_name = "MS", allow_negative_numbers = true)]
    period_ms: Option<f64>,
    /// How the stream's frame latencies are drawn (ms): fixed:MS, uniform:MIN:MAX,
    /// normal:MEAN:SD, lognormal:MEDIAN:SIGMA or empirical:FILE.csv.
    #[arg(long, value_name = "SPEC", value_parser = latency_spec)]
    latency: Option<LatencySpec>,
    /// When the retargeter runs: once or every-frame (a stream's).
    #[arg(long, value_name = "POLICY", value_parser = update_policy)]
    updates: Option<UpdatePolicy>,
    /// Probability that a stream's frame never arrives, in [0, 1).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    drop_prob: Option<f64>,
    /// Probability that a stream's frame keeps the previous frame's latency, in [0, 1).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    hold_prob: Option<f64>,
}

impl CameraFlags {
    /// The heading of the flags where each overrides a config key (`ulag episode`).
    pub const OVERRIDES: &'static str = "Camera (each flag overrides the config's [stream] key of its name, e.g. --drop-prob stream.drop_prob; by default the config's: on demand, the paper's camera)";
    /// The heading of the flags where each is a filter (`ulag replay`).
    pub const FILTERS: &'static str = "Camera filters (only episodes of these values; on a run of several cameras they name an --episode's camera)";

    /// The camera of `cfg`'s `[stream]` keys with these flags' values.
    pub fn params(&self, cfg: &Config) -> StreamParams {
        let c = cfg.stream.params();
        StreamParams {
            period_ms: self.period_ms.unwrap_or(c.period_ms),
            latency: self.latency.clone().unwrap_or(c.latency),
            updates: self.updates.unwrap_or(c.updates),
            drop_prob: self.drop_prob.unwrap_or(c.drop_prob),
            hold_prob: self.hold_prob.unwrap_or(c.hold_prob),
        }
    }

    /// The camera filters of these flags (a latency in its canonical spelling).
    pub fn filter(&self) -> CameraFilter {
        CameraFilter {
            period_ms: self.period_ms,
            latency: self.latency.as_ref().map(|l| l.to_string()),
            updates: self.updates,
            drop_prob: self.drop_prob,
            hold_prob: self.hold_prob,
        }
    }
}

/// One latency spec of `--latencies` or `--latency` (`fixed:MS`, `uniform:MIN:MAX`,
/// `normal:MEAN:SD`, `lognormal:MEDIAN:SIGMA`, `empirical:FILE.csv`; an empirical file is
/// read now).
pub fn latency_spec(text: &str) -> std::result::Result<LatencySpec, String> {
    parse_latency(text).map_err(|e| e.to_string())
}

/// One update policy of `--updates`: `once` or `every-frame`.
pub fn update_policy(text: &str) -> std::result::Result<UpdatePolicy, String> {
    text.trim().parse().map_err(|e: ulag::Error| e.to_string())
}

/// A grid preset: its cells, camera and seeds, which the grid's flags beside it override.
#[derive(Clone, Copy, clap::ValueEnum, PartialEq, Eq)]
pub enum Preset {
    /// A 30 Hz camera stream (--period-ms 33.3) with latencies fixed:66,
    /// lognormal:100:0.5 and uniform:100:250, 2 % of frames dropped, both update
    /// policies; the paper's shifts and five modes, lag 0, 50 seeds (9,000 episodes).
    Stream,
    /// The stream preset's camera with every-frame updates, conveyor belts of 0, 2, 5 and
    /// 10 cm/s over 6 cm of travel (unless the config sets motion.travel_m), shifts 0 and
    /// 4 cm, all six modes, lag 0, 50 seeds (7,200 episodes).
    Conveyor,
}

impl Preset {
    /// The preset's grid.
    pub fn spec(self) -> GridSpec {
        match self {
            Preset::Stream => GridSpec::stream_preset(),
            Preset::Conveyor => GridSpec::conveyor_preset(),
        }
    }
}

/// The camera axes of a grid: each flag a value or a comma-separated list, overriding the
/// config's `[stream]` key of that name (and a preset's value).
#[derive(clap::Args, Clone, Default)]
pub struct CameraArgs {
    /// Frame periods P in ms, comma-separated: 0 = on demand (the paper's camera: a capture
    /// of age zero after the lag), else a camera stream of one frame every P ms, at least
    /// one control tick (33.3: a 30 Hz camera). Default: the config's stream.period_ms (0).
    #[arg(long, value_name = "MS", value_delimiter = ',', allow_negative_numbers = true, value_parser = list_number::<f64>)]
    pub period_ms: Option<Vec<f64>>,
    /// Latency specs of a stream's frames (ms), comma-separated; parameters within a spec
    /// are separated by colons: fixed:MS, uniform:MIN:MAX, normal:MEAN:SD (clamped at 0),
    /// lognormal:MEDIAN:SIGMA (SIGMA the standard deviation of the log),
    /// empirical:FILE.csv (a column of latencies in ms, drawn with replacement). Needs
    /// --period-ms above 0. Default: the config's stream.latency.
    #[arg(long, value_name = "SPEC", value_delimiter = ',', value_parser = latency_spec)]
    pub latencies: Option<Vec<LatencySpec>>,
    /// Update policies, comma-separated: once (one update, from the first frame captured
    /// after the trigger that arrives: the paper's) or every-frame (every frame that
    /// arrives updates the goals until the pads close; needs --period-ms above 0).
    /// Default: the config's stream.updates (once).
    #[arg(long, value_name = "POLICY", value_delimiter = ',', value_parser = update_policy)]
    pub updates: Option<Vec<UpdatePolicy>>,
    /// Probabilities that a stream's frame never arrives, each in [0, 1), comma-separated.
    /// Default: the config's stream.drop_prob (0).
    #[arg(long, value_name = "P", value_delimiter = ',', allow_negative_numbers = true, value_parser = list_number::<f64>)]
    pub drop_prob: Option<Vec<f64>>,
    /// Probabilities that a stream's frame keeps the previous frame's latency, each in
    /// [0, 1), comma-separated. Default: the config's stream.hold_prob (0).
    #[arg(long, value_name = "P", value_delimiter = ',', allow_negative_numbers = true, value_parser = list_number::<f64>)]
    pub hold_prob: Option<Vec<f64>>,
}

impl CameraArgs {
    /// True if any camera flag was given.
    pub fn given(&self) -> bool {
        self.period_ms.is_some()
            || self.latencies.is_some()
            || self.updates.is_some()
            || self.drop_prob.is_some()
            || self.hold_prob.is_some()
    }

    /// `spec` with the axes these flags give, the others as they were.
    pub fn apply(&self, spec: GridSpec) -> GridSpec {
        GridSpec {
            period_ms: self.period_ms.clone().unwrap_or(spec.period_ms),
            latencies: self.latencies.clone().unwrap_or(spec.latencies),
            updates: self.updates.clone().unwrap_or(spec.updates),
            drop_prob: self.drop_prob.clone().unwrap_or(spec.drop_prob),
            hold_prob: self.hold_prob.clone().unwrap_or(spec.hold_prob),
            ..spec
        }
    }
}

/// The grid of `preset` (else the paper's cells with the config's camera, `cfg.stream`, and
/// conveyor speed and travel, `cfg.motion`), then `camera`'s axes; with `lags_given` false
/// and a camera that asks for a stream, lag 0 alone (a lag is the paper's hold on an
/// on-demand camera). A preset's belt travels the config's `motion.travel_m` where the user
/// gave that key (`travel_given`), else the preset's own.
pub fn camera_grid(
    cfg: &Config,
    preset: Option<Preset>,
    camera: &CameraArgs,
    lags_given: bool,
    travel_given: bool,
) -> GridSpec {
    let base = match preset {
        Some(p) => p.spec(),
        None => GridSpec::paper()
            .with_camera(&cfg.stream.params())
            .with_motion(&cfg.motion.params()),
    };
    let mut spec = camera.apply(base);
    if preset.is_some() && travel_given {
        spec.travel_m = cfg.motion.travel_m;
    }
    if !lags_given && spec.asks_for_stream() {
        spec.lags_ms = vec![0.0];
    }
    spec
}
