//! Running the Shift×Lag grid into a run directory: its episodes in batches, every row
//! appended to `episodes.csv` as it finishes, an interrupted run resumed ([`resume`]), shards
//! of one grid merged into one run ([`merge()`]).
//!
//! What the grid runs is [`spec`] ([`GridSpec`], checked, and its plan); the files of a run
//! directory are [`crate::experiment::run_dir`]'s. Rows are appended and flushed at the end of
//! every tick in which episodes finished, and batches are small enough ([`DEFAULT_BATCH_SIZE`])
//! that episodes finish throughout the run, so a killed run, or one that its [`Progress`]
//! stops, leaves a valid CSV of most of what it did; a complete run rewrites it in canonical
//! order, so a resumed run ends with exactly the rows of a clean one. One process at a time
//! writes a run directory ([`RunLock`]).

pub mod merge;
pub mod resume;
pub mod spec;

use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::experiment::run_dir::lock::RunLock;
use crate::experiment::run_dir::place::{place, Placement};
use crate::experiment::run_dir::rows::{write_rows, CsvRow, RowAppender};
use crate::experiment::run_dir::{
    utc_timestamp, write_info, RunInfo, RunStatus, Version, EPISODES_CSV,
};
use crate::pipeline::{run_batch_streaming, EpisodeRecord, EpisodeSpec, Model, RunOptions};

pub use crate::error::GridField;
pub use merge::merge;
pub use spec::{GridSpec, Shard, CONVEYOR_PRESET_TRAVEL_M, MAX_EPISODES};

/// Episodes per batch unless told otherwise. Results do not depend on it; it bounds memory
/// and how much a kill loses: rows reach disk as episodes finish, but most episodes of a
/// batch finish near its end, so about one batch is lost at most.
pub const DEFAULT_BATCH_SIZE: usize = 1024;

/// How to run a grid.
#[derive(Debug, Clone)]
pub struct GridOptions {
    /// The run directory; with `unique_out`, the stem of a new one (see
    /// [`crate::experiment::run_dir::create_unique_dir`]).
    pub out: PathBuf,
    /// Create a new directory named after `out` (`out`, else `out-2`, `out-3`, …).
    pub unique_out: bool,
    /// Complete the run that `out` holds (of the same config, grid and shard) instead of
    /// refusing the directory.
    pub resume: bool,
    /// Delete the results of another run in `out` first: its `episodes.csv`, `run.json`,
    /// summaries and the figure files ulag writes; nothing else.
    pub force: bool,
    /// Run only this shard of the grid.
    pub shard: Option<Shard>,
    /// Episodes per batch (bounds memory; results do not depend on it).
    pub batch_size: usize,
    /// The backend and adapter `run.json` records.
    pub backend_name: String,
    pub adapter: String,
}

impl GridOptions {
    /// A new run into the directory `out` (created if needed; refused if it holds another
    /// run's results) on `backend`, in batches of [`DEFAULT_BATCH_SIZE`]; set `resume`,
    /// `force`, `shard` or `unique_out` on the result as needed.
    pub fn new(out: impl Into<PathBuf>, backend: &dyn Backend) -> Self {
        Self {
            out: out.into(),
            unique_out: false,
            resume: false,
            force: false,
            shard: None,
            batch_size: DEFAULT_BATCH_SIZE,
            backend_name: backend.info().to_string(),
            adapter: backend.info().to_string(),
        }
    }
}

/// What a grid run tells as it goes (e.g. to draw a progress bar).
pub trait Progress {
    /// `done` of the `total` episodes this invocation runs have finished, their rows on disk:
    /// told with `done = 0` before the first episode runs, then after every tick in which
    /// episodes finished.
    fn episodes(&mut self, done: u64, total: u64);

    /// Every episode of the invocation ran (not told when the run fails).
    fn finished(&mut self) {}

    /// Whether the run is to stop now (e.g. its user pressed Ctrl-C): asked at the end of
    /// every simulated tick, once the rows of the episodes that finished in it are on disk.
    /// `true` ends the run with [`Error::Interrupted`]; the run stays resumable
    /// ([`GridOptions::resume`]). Never, unless overridden.
    fn stop_requested(&mut self) -> bool {
        false
    }
}

/// A [`Progress`] that tells no one.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn episodes(&mut self, _done: u64, _total: u64) {}
}

/// What a grid invocation did.
#[derive(Debug)]
pub struct GridOutcome {
    /// The run directory (with [`GridOptions::unique_out`], the one created).
    pub dir: PathBuf,
    pub info: RunInfo,
    /// Every episode of the run, in canonical order.
    pub rows: Vec<EpisodeRecord>,
    /// Episodes this invocation ran (0 when it resumed a complete run).
    pub ran_now: usize,
    /// The run was complete already: its rows and `run.json` were kept as they were.
    pub was_complete: bool,
    /// Rows found twice with identical results when resuming, and dropped.
    pub duplicates_dropped: usize,
    /// The run directory's lock, still held: keep it while writing the summaries and figures
    /// (`outputs::write_report`), so that no other process reads or replaces a half-written
    /// report; dropping it releases the directory.
    pub lock: RunLock,
}

/// Run (or resume) a grid into `opts.out`, telling no one how far it is. Returns the
/// complete, canonical rows.
pub fn run_grid(
    model: &Model,
    backend: &dyn Backend,
    grid: &GridSpec,
    opts: &GridOptions,
) -> Result<GridOutcome> {
    run_grid_with(model, backend, grid, opts, &mut Silent)
}

/// Run (or resume) a grid into `opts.out`, telling `progress` how many episodes are done.
/// Returns the complete, canonical rows.
pub fn run_grid_with(
    model: &Model,
    backend: &dyn Backend,
    grid: &GridSpec,
    opts: &GridOptions,
    progress: &mut dyn Progress,
) -> Result<GridOutcome> {
    let plan = grid.plan(opts.shard)?;
    grid.check_modes(model)?;
    grid.check_cells(model)?;
    let config_toml = model.cfg.to_toml();
    let (dir, lock) = resume::open_out_dir(opts)?;
    let prior = resume::prior_results(&dir, opts, grid, &config_toml, &plan)?;
    let (rows, dropped) = (prior.placed.rows, prior.placed.dropped);
    let todo: Vec<EpisodeSpec> = prior
        .placed
        .missing
        .iter()
        .map(|&i| plan[i].clone())
        .collect();
    if let Some(info) = prior
        .info
        .filter(|i| i.status == RunStatus::Complete && todo.is_empty())
    {
        // Nothing to run: the run and its provenance stay as they were.
        return Ok(GridOutcome {
            dir,
            info,
            rows,
            ran_now: 0,
            was_complete: true,
            duplicates_dropped: dropped,
            lock,
        });
    }
    let csv = dir.join(EPISODES_CSV);
    let mut info = new_info(grid, opts, config_toml, plan.len(), rows.len());
    write_info(&dir, &info)?;
    let t0 = Instant::now();
    let new_rows = run_episodes(model, backend, &todo, &csv, opts.batch_size, progress)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let rows = in_plan_order(rows, new_rows, &plan)?;
    write_rows(&csv, &rows)?;
    info.finish(todo.len(), wall_s);
    write_info(&dir, &info)?;
    Ok(GridOutcome {
        dir,
        info,
        rows,
        ran_now: todo.len(),
        was_complete: false,
        duplicates_dropped: dropped,
        lock,
    })
}

/// The rows a run held before and those it ran now, in the canonical order of `plan`: each
/// planned episode exactly once.
fn in_plan_order(
    before: Vec<EpisodeRecord>,
    now: Vec<EpisodeRecord>,
    plan: &[EpisodeSpec],
) -> Result<Vec<EpisodeRecord>> {
    let rows = before
        .into_iter()
        .chain(now)
        .map(|record| CsvRow {
            at: "a finished episode".into(),
            record,
        })
        .collect();
    Ok(place(rows, plan, Placement::COMPLETE)?.rows)
}

/// The provenance of a run starting now.
fn new_info(
    grid: &GridSpec,
    opts: &GridOptions,
    config_toml: String,
    planned: usize,
    resumed: usize,
) -> RunInfo {
    let version = Version::this();
    RunInfo {
        crate_version: version.crate_version,
        git_revision: version.git_revision,
        config_toml,
        grid: grid.clone(),
        shard: opts.shard,
        backend: opts.backend_name.clone(),
        adapter: opts.adapter.clone(),
        threads: rayon::current_num_threads(),
        episodes_planned: planned,
        status: RunStatus::Running,
        started_utc: utc_timestamp(SystemTime::now()),
        finished_utc: None,
        wall_s: None,
        episodes_run: None,
        episodes_per_s: None,
        episodes_resumed: resumed,
        merged_from: Vec::new(),
    }
}

/// Run `todo` in batches of `batch_size`, appending every row to `csv_path` at the end of
/// the tick its episode finished in and telling `progress`; stop after any tick in which
/// `progress` asks to ([`Error::Interrupted`]). Returns the new rows in finishing order.
fn run_episodes(
    model: &Model,
    backend: &dyn Backend,
    todo: &[EpisodeSpec],
    csv_path: &Path,
    batch_size: usize,
    progress: &mut dyn Progress,
) -> Result<Vec<EpisodeRecord>> {
    let mut w = RowAppender::open(csv_path)?;
    let total = todo.len() as u64;
    progress.episodes(0, total);
    let mut new_rows = Vec::with_capacity(todo.len());
    for chunk in todo.chunks(batch_size.max(1)) {
        run_batch_streaming(
            model,
            backend,
            chunk,
            &RunOptions::default(),
            &mut |finished| {
                if !finished.is_empty() {
                    let start = new_rows.len();
                    new_rows.extend(finished.into_iter().map(|(_, out)| out.record));
                    w.append(&new_rows[start..])?;
                    progress.episodes(new_rows.len() as u64, total);
                }
                if progress.stop_requested() {
                    return Err(Error::Interrupted {
                        csv: csv_path.to_path_buf(),
                        done: new_rows.len() as u64,
                        total,
                    });
                }
                Ok(())
            },
        )?;
    }
    progress.finished();
    Ok(new_rows)
}
