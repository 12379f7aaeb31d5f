//! The `ulag` command line.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use ulag::batch::Model;
use ulag::{Config, EpisodeSpec, Mode, RunOptions};

#[derive(Parser)]
#[command(
    name = "ulag",
    version,
    about = "U-LAG Shift×Lag goal-retargeting benchmark (batched, CPU/GPU)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Options that build the configuration.
#[derive(clap::Args, Clone)]
struct ConfigArgs {
    /// TOML file with config overrides (every key optional).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override one key, e.g. --set servo.max_step_m=0.003 (repeatable; after --config).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Sensor profile: `default` (noise, invalid pixels, segmentation errors, dropouts) or
    /// `clean` (a perfect sensor). Applied before --set.
    #[arg(long, value_enum, default_value_t = Profile::Default)]
    profile: Profile,
}

/// Which cells and seeds a grid runs.
#[derive(clap::Args, Clone)]
struct GridArgs {
    /// Output directory (default: runs/<UTC timestamp>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Modes, comma-separated (default: none,nearest,icp,uar,uar-pf).
    #[arg(long, value_delimiter = ',')]
    modes: Option<Vec<String>>,
    /// Shifts in cm, comma-separated (default: 0,2,4,6,8,10).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    shifts_cm: Option<Vec<f64>>,
    /// Lags in ms, comma-separated (default: 0,100,200,300,400).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    lags_ms: Option<Vec<f64>>,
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

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum BenchWhat {
    Episodes,
    Grid,
    Kernels,
}

/// Which backends a benchmark measures.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum BenchBackends {
    /// The CPU backend, then the GPU backend where wgpu finds an adapter (software ones too).
    All,
    Cpu,
    Gpu,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum BackendChoice {
    Auto,
    Cpu,
    Gpu,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum Profile {
    Default,
    Clean,
}

impl ConfigArgs {
    fn build(&self) -> Result<Config> {
        let mut cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        if self.profile == Profile::Clean {
            cfg.sensor = ulag::config::SensorConfig::clean();
        }
        for s in &self.set {
            cfg.set(s).with_context(|| format!("--set {s}"))?;
        }
        Ok(cfg)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Print the full resolved configuration as TOML (the defaults without options).
    Config {
        #[command(flatten)]
        cfg: ConfigArgs,
    },
    /// Run one Shift×Lag episode and print its outcome.
    Episode {
        /// Retargeting mode: none, nearest, icp, uar, uar-pf.
        #[arg(long, default_value = "nearest")]
        mode: String,
        /// Teleport distance r at the trigger (cm).
        #[arg(long, default_value_t = 6.0, allow_negative_numbers = true)]
        shift_cm: f64,
        /// Injected perception lag L (ms); the stale goals run for ⌊L/Δt⌋ ticks.
        #[arg(long, default_value_t = 200.0, allow_negative_numbers = true)]
        lag_ms: f64,
        /// Episode seed index (with --seed-base 0 this is the grid's seed k).
        #[arg(long, default_value_t = 0)]
        seed: u32,
        /// Run seed base.
        #[arg(long, default_value_t = 0)]
        seed_base: u32,
        /// Fix the shift direction (degrees from world +x towards +y) instead of drawing it.
        #[arg(long, allow_negative_numbers = true)]
        direction_deg: Option<f64>,
        /// Write one CSV row per control tick to FILE.
        #[arg(long, value_name = "FILE")]
        trace: Option<PathBuf>,
        /// Write every capture (depth .npy/.png, segmentation, cloud .ply, metadata .json)
        /// and retarget.json into DIR.
        #[arg(long, value_name = "DIR")]
        dump_frames: Option<PathBuf>,
        /// Print the full record as JSON instead of a summary.
        #[arg(long)]
        json: bool,
        /// Backend for the batched stages: auto, cpu, gpu (as for `ulag grid`).
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        #[command(flatten)]
        cfg: ConfigArgs,
    },
    /// Run the Shift×Lag grid (default: the paper's full grid, all five modes, 7,500
    /// episodes) and write episodes.csv, summaries and figures into a run directory.
    Grid {
        #[command(flatten)]
        grid: GridArgs,
        /// Complete the interrupted run in DIR (grid, config and shard come from its run.json).
        #[arg(long, value_name = "DIR", conflicts_with = "out")]
        resume: Option<PathBuf>,
        /// Overwrite the results of another run in the output directory.
        #[arg(long)]
        force: bool,
        /// Rayon threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Backend for the batched stages: auto (a GPU when one is built and present, else the
        /// CPU), cpu, gpu.
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        /// Episodes per batch (bounds memory; results do not depend on it).
        #[arg(long, default_value_t = 8192)]
        batch_size: usize,
        /// Do not show a progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Compare two runs' episodes column by column (e.g. --backend gpu against cpu); exits
    /// non-zero if any column disagrees past the tolerance.
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Largest relative difference allowed in float columns (others must be equal).
        #[arg(long, default_value_t = 1e-6)]
        rel_tol: f64,
    },
    /// Regenerate summary.csv, summary.md, paired.csv and figures/ from DIR/episodes.csv.
    Report { dir: PathBuf },
    /// Merge the shard runs DIR... into --out DIR (one grid and config, every episode once).
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Measure speed (release build), per backend: `ulag bench` times single episodes and
    /// batches per mode; `ulag bench grid` runs the paper's cells with enough seeds for each
    /// of --sizes episodes as one batch of that many environments (in memory) and reports
    /// episodes/s; `ulag bench kernels` measures rays, particle updates and ICP
    /// correspondences per second at --sizes environments.
    Bench {
        /// What to measure: episodes, grid or kernels.
        #[arg(value_enum, default_value_t = BenchWhat::Episodes)]
        what: BenchWhat,
        /// Backends to measure.
        #[arg(long, value_enum, default_value_t = BenchBackends::All)]
        backend: BenchBackends,
        /// Batch sizes (environments) for `grid` and `kernels`.
        #[arg(long, value_delimiter = ',', default_values_t = [1_000usize, 10_000, 100_000])]
        sizes: Vec<usize>,
        /// Episodes (seeds) per mode.
        #[arg(long, default_value_t = 50)]
        seeds: u32,
        /// Repetitions; the median (single) and best (batch) are reported (default: 5 for
        /// episodes, 3 for kernels, 1 for grid).
        #[arg(long)]
        reps: Option<usize>,
        /// Shift (cm) and lag (ms) of the benchmarked cell.
        #[arg(long, default_value_t = 6.0)]
        shift_cm: f64,
        #[arg(long, default_value_t = 200.0)]
        lag_ms: f64,
        /// Rayon threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        #[command(flatten)]
        cfg: ConfigArgs,
    },
    /// Register SOURCE onto TARGET with the project's point-to-point ICP (Open3D semantics)
    /// and print one JSON object: transform (4x4 row-major), fitness, inlier_rmse,
    /// iterations, converged.
    Icp {
        /// Source cloud (PLY: ASCII or binary little-endian, float x y z).
        source: PathBuf,
        /// Target cloud.
        target: PathBuf,
        /// Maximum correspondence distance (m).
        #[arg(long, default_value_t = 0.03)]
        max_dist: f64,
        /// Iteration cap (1..=30).
        #[arg(long, default_value_t = 30)]
        max_iter: u32,
    },
    /// List the wgpu adapters this machine offers (honours WGPU_BACKEND).
    Adapters,
}

/// Open the backend `choice` asks for: (backend, its name, the adapter it runs on).
/// `auto` takes a hardware GPU adapter when wgpu finds one, else the CPU backend; software
/// adapters (e.g. Mesa's lavapipe) are used only when `gpu` is asked for.
fn open_backend(
    choice: BackendChoice,
) -> Result<(Box<dyn ulag::backend::Backend>, String, String)> {
    let cpu = || -> (Box<dyn ulag::backend::Backend>, String, String) {
        (
            Box::new(ulag::backend::CpuBackend),
            "cpu".into(),
            "cpu (rayon)".into(),
        )
    };
    match choice {
        BackendChoice::Cpu => Ok(cpu()),
        BackendChoice::Gpu => match ulag::backend::GpuBackend::new()? {
            Some(g) => {
                let a = g.adapter().to_string();
                Ok((Box::new(g), "gpu".into(), a))
            }
            None => bail!("--backend gpu: no wgpu adapter found (WGPU_BACKEND and WGPU_ADAPTER_NAME are honoured); install a GPU driver or Mesa's lavapipe (mesa-vulkan-drivers), or use --backend cpu"),
        },
        BackendChoice::Auto => match ulag::backend::GpuBackend::new()? {
            Some(g) if g.adapter().device_type != "Cpu" => {
                let a = g.adapter().to_string();
                Ok((Box::new(g), "gpu".into(), a))
            }
            Some(g) => {
                eprintln!("auto: only the software adapter {} was found; using the CPU backend (--backend gpu uses it)", g.adapter());
                Ok(cpu())
            }
            None => Ok(cpu()),
        },
    }
}

/// The backends a benchmark measures.
type Backends = Vec<Box<dyn ulag::backend::Backend>>;

/// The backends `which` names (the GPU's where wgpu finds an adapter).
fn bench_backends(which: BenchBackends) -> Result<Backends> {
    Ok(match which {
        BenchBackends::Cpu => vec![Box::new(ulag::backend::CpuBackend)],
        BenchBackends::Gpu => vec![open_backend(BackendChoice::Gpu)?.0],
        BenchBackends::All => {
            let mut v: Vec<Box<dyn ulag::backend::Backend>> =
                vec![Box::new(ulag::backend::CpuBackend)];
            match ulag::backend::GpuBackend::new()? {
                Some(g) => v.push(Box::new(g)),
                None => eprintln!("no wgpu adapter: measuring the CPU backend only"),
            }
            v
        }
    })
}

/// What a sized benchmark (grid, kernels) runs on, after checking `sizes` and `reps`: the
/// model, a rayon pool and the backends.
fn bench_setup(
    cfg: &ConfigArgs,
    threads: Option<usize>,
    backend: BenchBackends,
    sizes: &[usize],
    reps: usize,
) -> Result<(Model, rayon::ThreadPool, Backends)> {
    if reps == 0 {
        bail!("--reps must be at least 1");
    }
    if sizes.is_empty() || sizes.iter().any(|&s| s == 0 || s > 1_000_000) {
        bail!("--sizes {sizes:?}: expected a comma-separated list of batch sizes in 1 ..= 1000000");
    }
    let (model, pool) = model_and_pool(cfg, threads)?;
    Ok((model, pool, bench_backends(backend)?))
}

/// The model of the configuration options and a rayon pool of `threads` (default: all cores).
fn model_and_pool(cfg: &ConfigArgs, threads: Option<usize>) -> Result<(Model, rayon::ThreadPool)> {
    let model = Model::new(cfg.build()?)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?;
    Ok((model, pool))
}

/// Print the per-mode overall table.
fn print_overall(s: &ulag::report::Summary) {
    println!(
        "{:<9} {:>6} {:>9} {:>8} {:>17} {:>16} {:>10}",
        "mode", "n", "successes", "rate", "95% CI", "latency (ms)", "travel (m)"
    );
    for r in &s.overall {
        println!(
            "{:<9} {:>6} {:>9} {:>8.3} {:>17} {:>16} {:>10.3}",
            r.mode,
            r.n,
            r.successes,
            r.success_rate,
            format!("[{:.3}, {:.3}]", r.ci_low, r.ci_high),
            format!("{:.1} ± {:.1}", r.latency_mean_ms, r.latency_std_ms),
            r.ee_travel_mean_m
        );
    }
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    match Cli::parse().command {
        Command::Config { cfg } => {
            print!("{}", cfg.build()?.to_toml());
        }
        Command::Episode {
            mode,
            shift_cm,
            lag_ms,
            seed,
            seed_base,
            direction_deg,
            trace,
            dump_frames,
            json,
            backend,
            cfg,
        } => {
            let model = Model::new(cfg.build()?)?;
            let mode: Mode = mode.parse()?;
            if let Some(d) = direction_deg {
                if !d.is_finite() {
                    bail!("--direction-deg {d}: expected a finite angle in degrees");
                }
            }
            let spec = EpisodeSpec {
                mode,
                shift_m: shift_cm / 100.0,
                lag_ms,
                seed_base,
                seed,
                direction_rad: direction_deg.map(f64::to_radians),
            };
            model.validate_spec(&spec).context("invalid episode")?;
            if let Some(dir) = &dump_frames {
                if dir.exists()
                    && std::fs::read_dir(dir)
                        .map(|mut d| d.next().is_some())
                        .unwrap_or(true)
                {
                    bail!(
                        "--dump-frames {}: directory exists and is not empty",
                        dir.display()
                    );
                }
            }
            let opts = RunOptions {
                trace: trace.is_some(),
                dump_frames: dump_frames.is_some(),
            };
            let (be, backend_name, adapter) = open_backend(backend)?;
            eprintln!("backend: {backend_name} on {adapter}");
            let start = Instant::now();
            let out = ulag::run_batch(&model, be.as_ref(), &[spec], &opts)?
                .0
                .remove(0);
            let wall = start.elapsed();
            if let Some(path) = &trace {
                if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                    std::fs::create_dir_all(parent)
                        .with_context(|| format!("--trace {}", path.display()))?;
                }
                ulag::io::write_trace_csv(path, &out.trace)?;
            }
            if let Some(dir) = &dump_frames {
                ulag::io::dump_frames(&model, dir, &out)?;
            }
            let r = &out.record;
            if json {
                println!("{}", serde_json::to_string_pretty(r)?);
            } else {
                println!("mode              {}", r.mode);
                println!(
                    "shift, lag        {} cm, {} ms (seed {})",
                    r.shift_cm, r.lag_ms, r.seed
                );
                println!("success           {}", r.success);
                println!("outcome           {}", r.outcome);
                match r.retarget_latency_ms {
                    Some(l) => println!(
                        "retarget latency  {l:.1} ms (+ {:.3} ms compute)",
                        r.retarget_compute_ms
                    ),
                    None => println!("retarget latency  - (episode ended before the update)"),
                }
                println!("two-stage         {}", r.two_stage);
                println!("guard rejected    {}", r.guard_rejected);
                println!("EE travel         {:.4} m", r.ee_travel_m);
                println!("final cube error  {:.4} m", r.final_error_m);
                println!(
                    "ticks             {} ({:.2} s simulated)",
                    r.ticks,
                    r.ticks as f64 * model.cfg.dt()
                );
                println!("cube points       {:?} per capture", r.points_per_capture);
                println!("wall time         {:.2} ms", wall.as_secs_f64() * 1e3);
            }
        }
        Command::Grid {
            grid,
            resume,
            force,
            threads,
            backend,
            batch_size,
            quiet,
        } => {
            if batch_size == 0 {
                bail!("--batch-size must be at least 1");
            }
            let (cfg, spec, shard, out) = match &resume {
                Some(dir) => {
                    let given = grid.modes.is_some()
                        || grid.shifts_cm.is_some()
                        || grid.lags_ms.is_some()
                        || grid.seeds.is_some()
                        || grid.seed_base.is_some()
                        || grid.shard.is_some()
                        || grid.cfg.config.is_some()
                        || !grid.cfg.set.is_empty()
                        || grid.cfg.profile != Profile::Default;
                    if given {
                        bail!("--resume {}: the grid, config and shard come from its run.json; drop the other grid options", dir.display());
                    }
                    let text = std::fs::read_to_string(dir.join("run.json"))
                        .with_context(|| format!("--resume {}: no run.json", dir.display()))?;
                    let info: ulag::grid::RunInfo =
                        serde_json::from_str(&text).with_context(|| {
                            format!("--resume {}: run.json is not valid", dir.display())
                        })?;
                    let cfg = Config::from_toml_str(&info.config_toml, &dir.join("run.json"))?;
                    (cfg, info.grid, info.shard, dir.clone())
                }
                None => {
                    let cfg = grid.cfg.build()?;
                    let mut spec = ulag::grid::GridSpec::paper();
                    if let Some(m) = &grid.modes {
                        spec.modes = m
                            .iter()
                            .map(|s| s.trim().parse())
                            .collect::<Result<_, _>>()?;
                    }
                    if let Some(v) = &grid.shifts_cm {
                        spec.shifts_cm = v.clone();
                    }
                    if let Some(v) = &grid.lags_ms {
                        spec.lags_ms = v.clone();
                    }
                    if let Some(v) = grid.seeds {
                        spec.seeds = v;
                    }
                    if let Some(v) = grid.seed_base {
                        spec.seed_base = v;
                    }
                    if spec.modes.is_empty()
                        || spec.shifts_cm.is_empty()
                        || spec.lags_ms.is_empty()
                        || spec.seeds == 0
                    {
                        bail!("the grid is empty: give at least one mode, shift, lag and seed");
                    }
                    let shard = grid.shard.as_deref().map(str::parse).transpose()?;
                    let out = grid.out.clone().unwrap_or_else(|| {
                        PathBuf::from("runs").join(
                            ulag::grid::utc_timestamp(std::time::SystemTime::now())
                                .replace(':', "-"),
                        )
                    });
                    (cfg, spec, shard, out)
                }
            };
            let model = Model::new(cfg)?;
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .build()?;
            let (be, backend_name, adapter) = open_backend(backend)?;
            eprintln!(
                "backend: {backend_name} on {adapter}; {} threads",
                pool.current_num_threads()
            );
            let opts = ulag::grid::GridOptions {
                out: out.clone(),
                resume: resume.is_some(),
                force,
                shard,
                progress: !quiet,
                batch_size,
                backend_name,
                adapter,
            };
            let res = pool.install(|| ulag::grid::run_grid(&model, be.as_ref(), &spec, &opts))?;
            let summary = ulag::report::write_report(&out, &res.rows)?;
            let i = &res.info;
            eprintln!(
                "{} episodes ({} run now, {} resumed) in {:.2} s, {:.0} episodes/s -> {}",
                i.episodes_planned,
                i.episodes_run.unwrap_or(0),
                i.episodes_resumed,
                i.wall_s.unwrap_or(0.0),
                i.episodes_per_s.unwrap_or(0.0),
                out.display()
            );
            print_overall(&summary);
        }
        Command::Compare { a, b, rel_tol } => {
            if !(rel_tol.is_finite() && rel_tol >= 0.0) {
                bail!("--rel-tol {rel_tol}: expected a non-negative number");
            }
            let cols = ulag::compare::compare(&a, &b, rel_tol)?;
            println!(
                "{:<22} {:>9} {:>11} {:>13}",
                "column", "compared", "mismatches", "max rel diff"
            );
            let mut bad = 0;
            for c in &cols {
                println!(
                    "{:<22} {:>9} {:>11} {:>13.3e}",
                    c.column, c.compared, c.mismatches, c.max_rel_diff
                );
                bad += c.mismatches;
            }
            println!("({} is measured and not compared)", ulag::compare::MEASURED);
            if bad > 0 {
                bail!("{bad} values disagree past --rel-tol {rel_tol}");
            }
            println!("the runs agree");
        }
        Command::Report { dir } => {
            let (rows, cut) = ulag::grid::read_rows(&dir.join("episodes.csv"))?;
            if cut {
                eprintln!(
                    "warning: {} ends with a partial row (an interrupted run); it is left out",
                    dir.join("episodes.csv").display()
                );
            }
            let summary = ulag::report::write_report(&dir, &rows)?;
            eprintln!("{} episodes -> {}", rows.len(), dir.display());
            print_overall(&summary);
        }
        Command::Merge { dirs, out } => {
            let res = ulag::grid::merge(&dirs, &out)?;
            let summary = ulag::report::write_report(&out, &res.rows)?;
            eprintln!(
                "merged {} episodes from {} shards -> {}",
                res.rows.len(),
                dirs.len(),
                out.display()
            );
            print_overall(&summary);
        }
        Command::Bench {
            what: BenchWhat::Kernels,
            backend,
            sizes,
            reps,
            threads,
            cfg,
            ..
        } => {
            let reps = reps.unwrap_or(3);
            let (model, pool, backends) = bench_setup(&cfg, threads, backend, &sizes, reps)?;
            println!("{} threads, best of {reps}", pool.current_num_threads());
            println!(
                "{:>8} {:>14} {:>16} {:>14}  backend",
                "envs", "rays/s", "particles/s", "corresp./s"
            );
            for b in &backends {
                for &envs in &sizes {
                    let r = pool
                        .install(|| ulag::bench::bench_kernels(&model, b.as_ref(), envs, reps))?;
                    println!(
                        "{:>8} {:>14.3e} {:>16.3e} {:>14.3e}  {}",
                        r.envs, r.rays_per_s, r.particles_per_s, r.correspondences_per_s, r.backend
                    );
                }
            }
        }
        Command::Bench {
            what: BenchWhat::Grid,
            backend,
            sizes,
            reps,
            threads,
            cfg,
            ..
        } => {
            let reps = reps.unwrap_or(1);
            let (model, pool, backends) = bench_setup(&cfg, threads, backend, &sizes, reps)?;
            println!(
                "the paper's cells (5 modes x 6 shifts x 5 lags) with ceil(size/150) seeds, one batch, {} threads, best of {reps}",
                pool.current_num_threads()
            );
            println!(
                "{:>6} {:>9} {:>10} {:>12}  {:<26} backend",
                "seeds",
                "episodes",
                "wall (s)",
                "episodes/s",
                "stage share (capture retarget servo+ik+fk contact fsm log)"
            );
            for b in &backends {
                for &size in &sizes {
                    let r =
                        pool.install(|| ulag::bench::bench_grid(&model, b.as_ref(), size, reps))?;
                    println!(
                        "{:>6} {:>9} {:>10.2} {:>12.0}  {:<26} {}",
                        r.seeds,
                        r.episodes,
                        r.wall_s,
                        r.episodes_per_s,
                        ulag::bench::shares_text(&r.stage_share),
                        b.name()
                    );
                }
            }
        }
        Command::Bench {
            what: BenchWhat::Episodes,
            backend,
            seeds,
            reps,
            shift_cm,
            lag_ms,
            threads,
            cfg,
            ..
        } => {
            let reps = reps.unwrap_or(5);
            if seeds == 0 || reps == 0 {
                bail!("--seeds and --reps must be at least 1");
            }
            let (model, pool) = model_and_pool(&cfg, threads)?;
            for b in bench_backends(backend)? {
                println!(
                    "threads {}, backend {}, {seeds} episodes x {reps} reps",
                    pool.current_num_threads(),
                    b.name()
                );
                println!("{:<9} {:>18} {:>14} {:>12}  stage share (capture retarget servo+ik+fk contact fsm log)", "mode", "1 episode (ms)", "batch ep/s", "cube pts");
                for mode in Mode::ALL {
                    let spec = EpisodeSpec {
                        mode,
                        shift_m: shift_cm / 100.0,
                        lag_ms,
                        seed_base: 0,
                        seed: 0,
                        direction_rad: None,
                    };
                    model.validate_spec(&spec)?;
                    let row = pool.install(|| {
                        ulag::bench::bench_episodes(
                            &model,
                            b.as_ref(),
                            mode,
                            shift_cm,
                            lag_ms,
                            seeds,
                            reps,
                        )
                    })?;
                    println!(
                        "{:<9} {:>18.3} {:>14.0} {:>12.0}  {}",
                        mode,
                        row.single_episode_ms_median,
                        row.batch_episodes_per_s,
                        row.mean_cube_points,
                        ulag::bench::shares_text(&row.stage_share)
                    );
                }
            }
        }
        Command::Icp {
            source,
            target,
            max_dist,
            max_iter,
        } => {
            if !(max_dist.is_finite() && max_dist > 0.0) {
                bail!("--max-dist {max_dist}: expected a positive distance in metres");
            }
            if !(1..=30).contains(&max_iter) {
                bail!("--max-iter {max_iter}: expected 1 ..= 30");
            }
            let src = ulag::ply::read_points(&source)?;
            let tgt = ulag::ply::read_points(&target)?;
            let params = ulag::icp::IcpParams {
                max_dist,
                max_iters: max_iter,
                tolerance: 1e-6,
            };
            let r = ulag::icp::register(&ulag::backend::CpuBackend, src, tgt, params)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Command::Adapters => {
            let instance = wgpu::Instance::new(
                wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
            );
            let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
            if adapters.is_empty() {
                println!("no wgpu adapter found");
            }
            for a in adapters {
                let i = a.get_info();
                println!(
                    "{} | backend {:?} | type {:?} | driver {} {}",
                    i.name, i.backend, i.device_type, i.driver, i.driver_info
                );
            }
        }
    }
    Ok(())
}
