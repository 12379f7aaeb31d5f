//! `ulag bench`: speed per backend — single episodes and batches per mode, the paper's grid
//! as one batch at several sizes, and the batched kernels.

use anyhow::{bail, Context, Result};
use clap::ValueEnum;

use ulag::backend::{Backend, CpuBackend};
use ulag::experiment::bench;
use ulag::pipeline::{Stage, StageShares};
use ulag::{Mode, Model};

use ulag::experiment::grid::GridSpec;

use super::args::{
    camera_grid, model_and_pool, open_backend, BackendChoice, CameraArgs, ConfigArgs, Preset,
};
use super::errors::{CliWords, Doing};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum BenchWhat {
    Episodes,
    Grid,
    Kernels,
    /// One ICP registration of two PLY clouds (`ulag bench icp SOURCE.ply TARGET.ply`).
    Icp,
}

/// Which backends a benchmark measures.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum BenchBackends {
    /// The CPU backend, then the GPU backend where wgpu finds an adapter (software ones too).
    All,
    Cpu,
    Gpu,
}

#[derive(clap::Args)]
pub struct BenchCmd {
    /// What to measure: episodes, grid, kernels or icp.
    #[arg(value_enum, default_value_t = BenchWhat::Episodes)]
    what: BenchWhat,
    /// For `icp`: the source and target clouds (PLY, world frame, m), e.g. the stale and
    /// fresh clouds of `ulag episode --mode icp --dump-frames DIR`.
    clouds: Vec<std::path::PathBuf>,
    /// For `icp`: the registration's options.
    #[command(flatten)]
    icp: super::icp::IcpOptions,
    /// Backends to measure.
    #[arg(long, value_enum, default_value_t = BenchBackends::All)]
    backend: BenchBackends,
    /// Batch sizes (environments) for `grid` and `kernels`.
    #[arg(long, value_delimiter = ',', value_parser = super::args::list_number::<usize>, default_values_t = [1_000usize, 10_000, 100_000])]
    sizes: Vec<usize>,
    /// Episodes (seeds) per mode.
    #[arg(long, default_value_t = 50)]
    seeds: u32,
    /// Repetitions; the median (single) and best (batch) are reported (default: 5 for
    /// episodes, 3 for kernels, 1 for grid, 50 for icp).
    #[arg(long)]
    reps: Option<usize>,
    /// Shift (cm) and lag (ms) of the benchmarked cell.
    #[arg(long, default_value_t = 6.0)]
    shift_cm: f64,
    #[arg(long, default_value_t = 200.0)]
    lag_ms: f64,
    /// Rayon threads, 1 to 1024, capped at the cores this process may use (default: all of them; results do not depend on the count).
    #[arg(long)]
    threads: Option<usize>,
    /// For `grid`: the camera axes of the timed cells, as `ulag grid` takes them (with a
    /// stream: the paper's shifts and modes at lag 0).
    #[command(flatten)]
    camera: CameraArgs,
    /// For `grid`: time the cells of a preset grid (as `ulag grid --preset`), which the
    /// camera flags override.
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// For `grid`: the modes of the timed cells, comma-separated (default: the grid's, all
    /// five built-in modes), e.g. `--modes icp` to time `icp` apart from the others.
    #[arg(long, value_delimiter = ',')]
    modes: Option<Vec<String>>,
    #[command(flatten)]
    cfg: ConfigArgs,
}

/// The backends a benchmark measures.
type Backends = Vec<Box<dyn Backend>>;

/// The backends `which` names (the GPU's where wgpu finds an adapter).
fn bench_backends(which: BenchBackends) -> Result<Backends> {
    Ok(match which {
        BenchBackends::Cpu => vec![Box::new(CpuBackend)],
        BenchBackends::Gpu => vec![open_backend(BackendChoice::Gpu)?.backend],
        BenchBackends::All => {
            let mut v: Backends = vec![Box::new(CpuBackend)];
            #[cfg(feature = "gpu")]
            match ulag::backend::GpuBackend::new()? {
                Some(g) => v.push(Box::new(g)),
                None => note!("no wgpu adapter: measuring the CPU backend only"),
            }
            #[cfg(not(feature = "gpu"))]
            note!("a build without the GPU backend: measuring the CPU backend only");
            v
        }
    })
}

/// Everything a benchmark runs on.
struct Setup {
    model: Model,
    pool: rayon::ThreadPool,
    backends: Backends,
    reps: usize,
}

impl BenchCmd {
    pub fn run(self) -> Result<()> {
        let reps = self.reps.unwrap_or(match self.what {
            BenchWhat::Episodes => 5,
            BenchWhat::Kernels => 3,
            BenchWhat::Grid => 1,
            BenchWhat::Icp => 50,
        });
        if reps == 0 {
            bail!("--reps must be at least 1");
        }
        if (self.what == BenchWhat::Icp) == self.clouds.is_empty() {
            bail!("two clouds (SOURCE.ply TARGET.ply) go with `ulag bench icp`, and only with it");
        }
        if self.what == BenchWhat::Icp {
            return self.icp(reps);
        }
        if self.what != BenchWhat::Episodes
            && (self.sizes.is_empty() || self.sizes.iter().any(|&s| s == 0 || s > 1_000_000))
        {
            bail!(
                "--sizes {:?}: expected a comma-separated list of batch sizes in 1 ..= 1000000",
                self.sizes
            );
        }
        if self.what != BenchWhat::Grid
            && (self.camera.given() || self.preset.is_some() || self.modes.is_some())
        {
            bail!("--preset, --modes, --period-ms, --latencies, --updates, --drop-prob and --hold-prob go with `ulag bench grid` only");
        }
        if self.what == BenchWhat::Episodes && self.seeds == 0 {
            bail!("--seeds must be at least 1");
        }
        let (model, pool) = model_and_pool(&self.cfg, self.threads)?;
        let s = Setup {
            model,
            pool,
            backends: bench_backends(self.backend)?,
            reps,
        };
        match self.what {
            BenchWhat::Kernels => self.kernels(&s),
            BenchWhat::Grid => self.grid(&s),
            BenchWhat::Episodes => self.episodes(&s),
            BenchWhat::Icp => unreachable!("handled above"),
        }
    }

    /// `ulag bench icp`: one JSON object (see [`bench::IcpBenchRow`]), on the CPU backend and
    /// the calling thread's pool (`--threads`, default all cores).
    fn icp(&self, reps: usize) -> Result<()> {
        let [src, tgt] = self.clouds.as_slice() else {
            bail!(
                "ulag bench icp SOURCE.ply TARGET.ply: expected two clouds, got {}",
                self.clouds.len()
            );
        };
        let params = self.icp.params()?;
        let source = ulag::io::ply::read_points(src)?;
        let target = ulag::io::ply::read_points(tgt)?;
        let pool = super::args::thread_pool(self.threads)?;
        let row = pool.install(|| bench::bench_icp(&CpuBackend, &source, &target, params, reps))?;
        println!("{}", serde_json::to_string(&row)?);
        Ok(())
    }

    fn kernels(&self, s: &Setup) -> Result<()> {
        println!(
            "{} threads, best of {}",
            s.pool.current_num_threads(),
            s.reps
        );
        println!(
            "{:>8} {:>14} {:>16} {:>14}  backend",
            "envs", "rays/s", "particles/s", "corresp./s"
        );
        for b in &s.backends {
            for &envs in &self.sizes {
                let r = s
                    .pool
                    .install(|| bench::bench_kernels(&s.model, b.as_ref(), envs, s.reps))?;
                println!(
                    "{:>8} {:>14.3e} {:>16.3e} {:>14.3e}  {}",
                    r.envs, r.rays_per_s, r.particles_per_s, r.correspondences_per_s, r.backend
                );
            }
        }
        Ok(())
    }

    fn grid(&self, s: &Setup) -> Result<()> {
        let travel_given = self.cfg.gives("motion.travel_m")?;
        let mut cells = GridSpec {
            seeds: 1,
            ..camera_grid(&s.model.cfg, self.preset, &self.camera, false, travel_given)
        };
        if let Some(m) = &self.modes {
            cells.modes = m
                .iter()
                .map(|s| s.trim().parse())
                .collect::<Result<_, _>>()
                .context("--modes")?;
        }
        cells.check().cli(Doing::Grid)?;
        cells.check_cells(&s.model).cli(Doing::Grid)?;
        let n = cells.episode_count();
        println!(
            "{} with ceil(size/{n}) seeds, one batch, {} threads, best of {}; {STAGE_NOTE}",
            cells_text(&cells),
            s.pool.current_num_threads(),
            s.reps
        );
        println!("{}", grid_header());
        for b in &s.backends {
            for &size in &self.sizes {
                let r = s
                    .pool
                    .install(|| bench::bench_cells(&s.model, b.as_ref(), &cells, size, s.reps))?;
                println!("{}", grid_line(&r, &b.info().to_string()));
            }
        }
        Ok(())
    }

    fn episodes(&self, s: &Setup) -> Result<()> {
        for b in &s.backends {
            println!(
                "threads {}, backend {}, {} episodes x {} reps; {STAGE_NOTE}",
                s.pool.current_num_threads(),
                b.info(),
                self.seeds,
                s.reps
            );
            println!("{}", episodes_header());
            for mode in Mode::PAPER {
                let row = s
                    .pool
                    .install(|| {
                        let cell = bench::EpisodeBench {
                            mode: mode.clone(),
                            shift_cm: self.shift_cm,
                            lag_ms: self.lag_ms,
                            seeds: self.seeds,
                            reps: s.reps,
                        };
                        bench::bench_episodes(&s.model, b.as_ref(), &cell)
                    })
                    .with_context(|| {
                        format!("--shift-cm {} --lag-ms {}", self.shift_cm, self.lag_ms)
                    })?;
                println!("{}", episodes_line(&row));
            }
        }
        Ok(())
    }
}

/// The cells `ulag bench grid` times: the paper's (`5 modes x 6 shifts x 5 lags`), or those
/// of a camera, each list's values named.
fn cells_text(cells: &GridSpec) -> String {
    let paper = GridSpec {
        seeds: cells.seeds,
        ..GridSpec::paper()
    };
    if *cells == paper {
        return "the paper's cells (5 modes x 6 shifts x 5 lags)".into();
    }
    let list = |v: Vec<String>| v.join(",");
    let numbers = |v: &[f64]| list(v.iter().map(|x| x.to_string()).collect());
    format!(
        "{} cells (modes {}, shifts_cm {}, lags_ms {}, period_ms {}, latencies {}, updates {}, drop_prob {}, hold_prob {})",
        cells.episode_count(),
        list(cells.modes.iter().map(|m| m.to_string()).collect()),
        numbers(&cells.shifts_cm),
        numbers(&cells.lags_ms),
        numbers(&cells.period_ms),
        list(cells.latencies.iter().map(|l| l.to_string()).collect()),
        list(cells.updates.iter().map(|u| u.to_string()).collect()),
        numbers(&cells.drop_prob),
        numbers(&cells.hold_prob)
    )
}

/// What the stage columns of `ulag bench` and `ulag bench grid` hold.
const STAGE_NOTE: &str = "stage columns: share of the batch's stage time";

/// A stage column's width: its label's, and room for `100%`.
fn stage_width(stage: Stage) -> usize {
    stage.label().len().max(4)
}

/// The stage columns' header: each stage's label, right-aligned in its column.
fn stage_header() -> String {
    Stage::ALL
        .map(|st| format!("{:>w$}", st.label(), w = stage_width(st)))
        .join(" ")
}

/// The stage columns of one line: each stage's share in whole percent, under its label.
fn stage_cells(shares: &StageShares) -> String {
    Stage::ALL
        .map(|st| {
            let pct = format!("{:.0}%", shares.get(st) * 100.0);
            format!("{pct:>w$}", w = stage_width(st))
        })
        .join(" ")
}

/// The header of `ulag bench`'s table.
fn episodes_header() -> String {
    format!(
        "{:<9} {:>14} {:>10} {:>8}  {}",
        "mode",
        "1 episode (ms)",
        "batch ep/s",
        "cube pts",
        stage_header()
    )
}

/// One mode's line of `ulag bench`'s table, aligned with [`episodes_header`].
fn episodes_line(row: &bench::BenchRow) -> String {
    format!(
        "{:<9} {:>14.3} {:>10.0} {:>8.0}  {}",
        row.mode.name(),
        row.single_episode_ms_median,
        row.batch_episodes_per_s,
        row.mean_cube_points,
        stage_cells(&row.stage_share)
    )
}

/// The header of `ulag bench grid`'s table.
fn grid_header() -> String {
    format!(
        "{:>6} {:>9} {:>10} {:>12}  {}  backend",
        "seeds",
        "episodes",
        "wall (s)",
        "episodes/s",
        stage_header()
    )
}

/// One batch size's line of `ulag bench grid`'s table on `backend`, aligned with
/// [`grid_header`].
fn grid_line(r: &bench::GridBenchRow, backend: &str) -> String {
    format!(
        "{:>6} {:>9} {:>10.2} {:>12.0}  {}  {backend}",
        r.seeds,
        r.episodes,
        r.wall_s,
        r.episodes_per_s,
        stage_cells(&r.stage_share)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The character positions where the columns of `line` end (a non-space followed by a
    /// space or the end).
    fn column_ends(line: &str) -> Vec<usize> {
        let c: Vec<char> = line.chars().collect();
        (0..c.len())
            .filter(|&i| c[i] != ' ' && c.get(i + 1).is_none_or(|n| *n == ' '))
            .collect()
    }

    fn shares(v: [f64; 6]) -> StageShares {
        StageShares(std::array::from_fn(|i| (Stage::ALL[i], v[i])))
    }

    #[test]
    fn episode_table_columns_line_up_with_their_headers() {
        let header = episodes_header();
        for (mode, v, ms) in [
            (ulag::Mode::UarPf, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 12345.678),
            (
                ulag::Mode::None,
                [0.66, 0.01, 0.28, 0.02, 0.02, 0.01],
                0.761,
            ),
        ] {
            let row = bench::BenchRow {
                what: String::new(),
                mode,
                episodes: 50,
                single_episode_ms_median: ms,
                batch_episodes_per_s: 1631.0,
                stage_share: shares(v),
                mean_cube_points: 756.0,
            };
            let line = episodes_line(&row);
            assert_lined_up(&header, &line, 1);
        }
    }

    /// Every column of `line` but the first `left` (left-aligned) ends where a word of
    /// `header` ends, and the two are as long.
    fn assert_lined_up(header: &str, line: &str, left: usize) {
        let ends = column_ends(header);
        for end in &column_ends(line)[left..] {
            assert!(
                ends.contains(end),
                "column ending at {end}:\n{header}\n{line}"
            );
        }
        assert_eq!(
            line.chars().count(),
            header.chars().count(),
            "\n{header}\n{line}"
        );
    }

    #[test]
    fn grid_table_columns_line_up_with_their_headers() {
        let header = grid_header();
        let r = bench::GridBenchRow {
            seeds: 7,
            episodes: 1050,
            wall_s: 2.5,
            episodes_per_s: 420.0,
            stage_share: shares([0.52, 0.14, 0.33, 0.0, 0.0, 0.01]),
        };
        assert_lined_up(&header, &grid_line(&r, "backend"), 0);
    }
}
