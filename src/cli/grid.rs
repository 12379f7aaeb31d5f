//! `ulag grid`: run the Shift×Lag grid into a run directory (new, resumed or one shard).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use ulag::backend::OpenBackend;
use ulag::experiment::grid::{
    self, GridOptions, GridOutcome, GridSpec, Progress, Shard, DEFAULT_BATCH_SIZE,
};
use ulag::experiment::{outputs, run_dir};
use ulag::{Config, Model};

use super::args::{
    backend_choice, camera_grid, list_number, open_backend, thread_pool, BackendChoice, CameraArgs,
    ConfigArgs, Preset,
};
use super::errors::{CliWords, Doing};
use super::report::print_report;

/// Which cells and seeds a grid runs.
#[derive(clap::Args, Clone)]
pub struct GridArgs {
    /// Output directory (default: a new runs/<UTC timestamp>, with -2, -3, … appended if
    /// another run started in the same second).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Modes, comma-separated (default: the paper's none,nearest,icp,uar,uar-pf; uar-pf-cv
    /// runs when named); the built-in modes only (a retargeter of your own runs through the
    /// library).
    #[arg(long, value_delimiter = ',')]
    modes: Option<Vec<String>>,
    /// Shifts in cm, comma-separated (default: 0,2,4,6,8,10).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true, value_parser = list_number::<f64>)]
    shifts_cm: Option<Vec<f64>>,
    /// Lags in ms, comma-separated: the paper's hold on an on-demand camera (default:
    /// 0,100,200,300,400; 0 alone with a camera stream).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true, value_parser = list_number::<f64>)]
    lags_ms: Option<Vec<f64>>,
    #[command(flatten)]
    camera: CameraArgs,
    /// Conveyor speeds in cm/s, comma-separated, each in 0 ..= 50: 0 = a still cube (the
    /// paper's), else the cube slides on the table at that speed along a direction drawn per
    /// seed, from the episode's start, for at most motion.travel_m or until the hand or a pad
    /// first touches it. Default: the config's motion.speed_m_s (0).
    #[arg(long, value_name = "CM_S", value_delimiter = ',', allow_negative_numbers = true, value_parser = list_number::<f64>)]
    speeds_cm_s: Option<Vec<f64>>,
    /// A preset grid, whose values the flags beside it override (e.g. --preset stream
    /// --seeds 5 --modes nearest).
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Seeds per cell (default: 50).
    #[arg(long)]
    seeds: Option<u32>,
    /// Seed base (default: 0).
    #[arg(long)]
    seed_base: Option<u32>,
    /// Run only shard K of N (K/N, 0-based): the episodes whose canonical index i has i mod N = K.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    #[command(flatten)]
    cfg: ConfigArgs,
}

#[derive(clap::Args)]
pub struct GridCmd {
    #[command(flatten)]
    grid: GridArgs,
    /// Complete the interrupted run in DIR (grid, config and shard come from its run.json).
    /// Rows repeated with identical results are dropped with a note; repeated rows that
    /// differ are refused. One process at a time may write DIR.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "force"])]
    resume: Option<PathBuf>,
    /// Delete the results of another run in the output directory first (its episodes.csv,
    /// run.json, summaries and the figure files ulag writes; nothing else).
    #[arg(long)]
    force: bool,
    /// Rayon threads, 1 to 1024, capped at the cores this process may use (default: all of them; results do not depend on the count).
    #[arg(long)]
    threads: Option<usize>,
    /// Backend for the batched stages: auto (a GPU when one is built and present, else the
    /// CPU), cpu, gpu.
    #[arg(long, value_parser = backend_choice(), default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Episodes per batch (bounds memory and sets how often rows reach disk; results do not
    /// depend on it).
    #[arg(long, default_value_t = DEFAULT_BATCH_SIZE)]
    batch_size: usize,
}

/// What a grid invocation runs: the configuration, the grid, the shard and the directory.
struct Plan {
    cfg: Config,
    spec: GridSpec,
    shard: Option<Shard>,
    out: PathBuf,
    /// `out` is the stem of a new directory (the default `--out`).
    unique_out: bool,
}

impl GridArgs {
    /// True if any grid, config or shard option was given.
    fn given(&self) -> bool {
        self.modes.is_some()
            || self.shifts_cm.is_some()
            || self.lags_ms.is_some()
            || self.camera.given()
            || self.speeds_cm_s.is_some()
            || self.preset.is_some()
            || self.seeds.is_some()
            || self.seed_base.is_some()
            || self.shard.is_some()
            || self.cfg.given()
    }

    /// The grid these options select: the preset's, else the paper's with the camera of
    /// `cfg`'s `[stream]` keys, where they are silent.
    fn spec(&self, cfg: &Config) -> Result<GridSpec> {
        let travel_given = self.cfg.gives("motion.travel_m")?;
        let lags_given = self.lags_ms.is_some();
        let mut spec = camera_grid(cfg, self.preset, &self.camera, lags_given, travel_given);
        if let Some(m) = &self.modes {
            spec.modes = m
                .iter()
                .map(|s| s.trim().parse())
                .collect::<Result<_, _>>()?;
        }
        if let Some(v) = &self.shifts_cm {
            spec.shifts_cm = v.clone();
        }
        if let Some(v) = &self.lags_ms {
            spec.lags_ms = v.clone();
        }
        if let Some(v) = &self.speeds_cm_s {
            spec.speeds_cm_s = v.clone();
        }
        if let Some(v) = self.seeds {
            spec.seeds = v;
        }
        if let Some(v) = self.seed_base {
            spec.seed_base = v;
        }
        spec.check().cli(Doing::Grid)?;
        Ok(spec)
    }

    /// A new run from these options.
    fn plan(&self) -> Result<Plan> {
        let out = self.out.clone().unwrap_or_else(|| {
            PathBuf::from("runs")
                .join(run_dir::utc_timestamp(std::time::SystemTime::now()).replace(':', "-"))
        });
        let cfg = self.cfg.build()?;
        Ok(Plan {
            spec: self.spec(&cfg)?,
            cfg,
            shard: self.shard.as_deref().map(parse_shard).transpose()?,
            out,
            unique_out: self.out.is_none(),
        })
    }
}

/// `--shard K/N`.
fn parse_shard(text: &str) -> Result<Shard> {
    text.parse().map_err(|e| match e {
        ulag::Error::OutOfRange { expected, .. } => {
            anyhow::anyhow!("--shard {text} is out of range: expected {expected}")
        }
        ulag::Error::ShardForm(_) => anyhow::anyhow!(
            "--shard {text}: expected the form K/N, shard K of N shards with 0 ≤ K < N, e.g. 0/4"
        ),
        e => e.into(),
    })
}

/// The run to resume in `dir`, from its run.json.
fn resumed_plan(dir: &std::path::Path) -> Result<Plan> {
    let info = run_dir::read_info(dir).with_context(|| format!("--resume {}", dir.display()))?;
    let custom: Vec<&str> = info.grid.custom_modes().iter().map(|m| m.name()).collect();
    if !custom.is_empty() {
        bail!(
            "--resume {}: the run has custom modes ({}) whose retargeters live in the program that started it, and the ulag command line cannot rebuild them; resume it from that program through the library (experiment::grid::run_grid with GridOptions {{ resume: true, .. }} and a Model holding the same retargeters; from Python, run_grid with RunOptions(out=…, resume=True, retargeters=…)). ulag report, compare and merge read such runs as they are",
            dir.display(),
            custom.join(", ")
        );
    }
    let cfg = Config::from_toml_str(&info.config_toml, &dir.join(run_dir::RUN_JSON))
        .with_context(|| format!("--resume {}", dir.display()))?;
    Ok(Plan {
        cfg,
        spec: info.grid,
        shard: info.shard,
        out: dir.to_path_buf(),
        unique_out: false,
    })
}

impl GridCmd {
    pub fn run(self) -> Result<()> {
        if self.batch_size == 0 {
            bail!("--batch-size must be at least 1");
        }
        let plan = match &self.resume {
            Some(dir) if self.grid.given() => bail!("--resume {}: the grid, config and shard come from its run.json; drop the other grid options", dir.display()),
            Some(dir) => resumed_plan(dir)?,
            None => self.grid.plan()?,
        };
        let doing = self.resume.as_deref().map_or(Doing::Grid, Doing::Resume);
        let model = Model::new(plan.cfg)?;
        plan.spec.check_cells(&model).cli(doing)?;
        let pool = thread_pool(self.threads)?;
        let be = open_backend(self.backend)?;
        note!(
            "backend: {} on {}; {} threads",
            be.backend.info().kind,
            be.backend.info().adapter,
            pool.current_num_threads()
        );
        let opts = self.options(&plan.out, plan.unique_out, plan.shard, &be);
        let mut bar = Bar::new(!super::quiet());
        let spec = &plan.spec;
        let res = pool
            .install(|| grid::run_grid_with(&model, be.backend.as_ref(), spec, &opts, &mut bar))
            .cli(doing)?;
        report_run(&res)
    }

    /// The options of a run into `out` on `be`.
    fn options(
        &self,
        out: &Path,
        unique_out: bool,
        shard: Option<Shard>,
        be: &OpenBackend,
    ) -> GridOptions {
        GridOptions {
            out: out.to_path_buf(),
            unique_out,
            resume: self.resume.is_some(),
            force: self.force,
            shard,
            batch_size: self.batch_size,
            backend_name: be.backend.info().kind.to_string(),
            adapter: be.backend.info().adapter.to_string(),
        }
    }
}

/// Write the report of a finished run and say what it did.
fn report_run(res: &GridOutcome) -> Result<()> {
    if res.duplicates_dropped > 0 {
        note!(
            "note: dropped {} repeated rows of {} (identical in every deterministic column, e.g. written twice by an interrupted rewrite or by two processes before the lock)",
            res.duplicates_dropped,
            res.dir.join(run_dir::EPISODES_CSV).display()
        );
    }
    let report = outputs::write_report(&res.dir, &res.rows)?;
    let i = &res.info;
    if let Some(shard) = i.shard.filter(|_| i.episodes_planned == 0) {
        note!(
            "shard {shard} holds none of the grid's {} episodes (more shards than episodes): an empty, complete run that ulag merge takes with the others -> {}",
            i.grid.episode_count(),
            res.dir.display()
        );
    } else if res.was_complete {
        note!(
            "{} episodes, all complete already (run.json kept as it was) -> {}",
            i.episodes_planned,
            res.dir.display()
        );
    } else {
        note!(
            "{} episodes ({} run now, {} resumed) in {:.2} s, {:.0} episodes/s -> {}",
            i.episodes_planned,
            res.ran_now,
            i.episodes_planned - res.ran_now,
            i.wall_s.unwrap_or(0.0),
            i.episodes_per_s.unwrap_or(0.0),
            res.dir.display()
        );
    }
    print_report(&report);
    Ok(())
}

/// The progress bar of a grid run on a terminal's stderr (none elsewhere, or with `--quiet`).
struct Bar {
    shown: bool,
    bar: Option<indicatif::ProgressBar>,
}

impl Bar {
    fn new(wanted: bool) -> Self {
        Self {
            shown: wanted && std::io::stderr().is_terminal(),
            bar: None,
        }
    }
}

impl Progress for Bar {
    fn episodes(&mut self, done: u64, total: u64) {
        if !self.shown {
            return;
        }
        let bar = self.bar.get_or_insert_with(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} episodes  {per_sec}  ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        bar.set_position(done);
    }

    fn finished(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
