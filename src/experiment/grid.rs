//! The Shift×Lag grid: which episodes a run holds, running them as batches with every result
//! appended as it finishes, resuming an interrupted run, shards and merging them.
//!
//! A run directory holds `run.json` (provenance), `episodes.csv` (one row per episode) and,
//! once complete, the summaries and figures of [`crate::experiment::report`]. Rows are appended and
//! flushed at the end of every tick in which episodes finished, so a killed run leaves a
//! valid CSV of what finished; a complete run rewrites it in canonical order, so a resumed
//! run ends with exactly the rows of a clean one.

use std::collections::{HashMap, HashSet};
use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::pipeline::{run_batch_streaming, RunOptions};
use crate::pipeline::{EpisodeRecord, EpisodeSpec, Model};
use crate::retarget::Mode;

/// The cells and seeds of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    pub modes: Vec<Mode>,
    /// Shifts r (cm).
    pub shifts_cm: Vec<f64>,
    /// Lags L (ms).
    pub lags_ms: Vec<f64>,
    /// Seeds per cell: k = 0 .. seeds.
    pub seeds: u32,
    pub seed_base: u32,
}

impl GridSpec {
    /// The paper's grid (§III-A) for all five modes: 6 shifts × 5 lags × 50 seeds × 5 modes.
    pub fn paper() -> Self {
        Self {
            modes: Mode::ALL.to_vec(),
            shifts_cm: vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0],
            lags_ms: vec![0.0, 100.0, 200.0, 300.0, 400.0],
            seeds: 50,
            seed_base: 0,
        }
    }

    /// Every episode in canonical order: mode, shift, lag, seed.
    pub fn episodes(&self) -> Vec<EpisodeSpec> {
        let mut v = Vec::new();
        for &mode in &self.modes {
            for &s in &self.shifts_cm {
                for &l in &self.lags_ms {
                    for seed in 0..self.seeds {
                        v.push(EpisodeSpec {
                            mode,
                            shift_m: s / 100.0,
                            lag_ms: l,
                            seed_base: self.seed_base,
                            seed,
                            direction_rad: None,
                        });
                    }
                }
            }
        }
        v
    }
}

/// Shard K of N: the episodes whose canonical index i has i mod N = K.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || Error::range("--shard", s, "K/N with 0 ≤ K < N, e.g. 0/4");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// One row of `episodes.csv`. Every column but `retarget_compute_ms` is deterministic.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeRow {
    pub mode: String,
    pub shift_cm: f64,
    pub lag_ms: f64,
    pub seed: u32,
    pub success: bool,
    pub outcome: String,
    pub retarget_latency_ms: Option<f64>,
    pub retarget_compute_ms: f64,
    pub ee_travel_m: f64,
    pub final_error_m: f64,
    pub two_stage: bool,
    pub guard_rejected: bool,
    pub icp_fitness: Option<f64>,
    pub icp_rmse_m: Option<f64>,
    pub icp_iterations: Option<u32>,
    pub pf_ess: Option<f64>,
    pub pf_reseeded: Option<bool>,
    pub fresh_points: u32,
    pub ticks: u32,
    pub side_contact: bool,
    pub premature_closure: bool,
    pub landed_on_top: bool,
    pub push_total_m: f64,
    pub cube_x0_m: f64,
    pub cube_y0_m: f64,
    pub shift_dir_rad: f64,
}

/// The identity of an episode within a run: mode, shift, lag (as written), seed.
pub type EpisodeKey = (String, String, String, u32);

impl EpisodeRow {
    /// The row of a finished episode.
    pub fn from_record(r: &EpisodeRecord) -> Self {
        Self {
            mode: r.mode.name().to_string(),
            shift_cm: r.shift_cm,
            lag_ms: r.lag_ms,
            seed: r.seed,
            success: r.success,
            outcome: r.outcome.name().to_string(),
            retarget_latency_ms: r.retarget_latency_ms,
            retarget_compute_ms: r.retarget_compute_ms,
            ee_travel_m: r.ee_travel_m,
            final_error_m: r.final_error_m,
            two_stage: r.two_stage,
            guard_rejected: r.guard_rejected,
            icp_fitness: r.icp_fitness,
            icp_rmse_m: r.icp_rmse_m,
            icp_iterations: r.icp_iterations,
            pf_ess: r.pf_ess,
            pf_reseeded: r.pf_reseeded,
            fresh_points: r.fresh_points,
            ticks: r.ticks,
            side_contact: r.events.side_contact_tick.is_some(),
            premature_closure: r.events.premature_closure_tick.is_some(),
            landed_on_top: r.events.landed_on_top_tick.is_some(),
            push_total_m: r.events.push_total_m,
            cube_x0_m: r.initial_cube_xy_m[0],
            cube_y0_m: r.initial_cube_xy_m[1],
            shift_dir_rad: r.shift_dir_rad,
        }
    }

    /// This row's episode identity.
    pub fn key(&self) -> EpisodeKey {
        (
            self.mode.clone(),
            self.shift_cm.to_string(),
            self.lag_ms.to_string(),
            self.seed,
        )
    }
}

/// The identity of a planned episode (matches [`EpisodeRow::key`] of its row).
pub fn spec_key(s: &EpisodeSpec) -> EpisodeKey {
    let shift_cm = (s.shift_m * 100.0 * 1e9).round() / 1e9;
    (
        s.mode.name().to_string(),
        shift_cm.to_string(),
        s.lag_ms.to_string(),
        s.seed,
    )
}

/// Provenance of a run (`run.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunInfo {
    pub crate_version: String,
    pub git_revision: String,
    /// The full resolved configuration, as TOML.
    pub config_toml: String,
    pub grid: GridSpec,
    pub shard: Option<Shard>,
    pub backend: String,
    pub adapter: String,
    pub threads: usize,
    pub episodes_planned: usize,
    /// "running" until the last episode is written, then "complete".
    pub status: String,
    pub started_utc: String,
    pub finished_utc: Option<String>,
    /// Wall time of this invocation (s) and its episodes per second.
    pub wall_s: Option<f64>,
    pub episodes_run: Option<usize>,
    pub episodes_per_s: Option<f64>,
    /// Episodes found already finished when the run was resumed.
    pub episodes_resumed: usize,
}

/// Seconds since the Unix epoch as an ISO 8601 UTC timestamp.
pub fn utc_timestamp(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// How to run a grid.
#[derive(Debug, Clone)]
pub struct GridOptions {
    pub out: PathBuf,
    pub resume: bool,
    pub force: bool,
    pub shard: Option<Shard>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Episodes per batch (bounds memory; results do not depend on it).
    pub batch_size: usize,
    pub backend_name: String,
    pub adapter: String,
}

/// File names inside a run directory.
pub const EPISODES_CSV: &str = "episodes.csv";
pub const RUN_JSON: &str = "run.json";

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Encode {
        path: path.to_path_buf(),
        message: format!("not a valid run.json: {e}"),
    })
}

fn write_json_atomic<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(v).expect("serialisable");
    std::fs::write(&tmp, text + "\n").map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Read the rows of an `episodes.csv`. A last line cut short by an interrupted write is
/// dropped (and reported through the returned flag); any other malformed row is an error.
pub fn read_rows(path: &Path) -> Result<(Vec<EpisodeRow>, bool)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let cut = !bytes.is_empty() && !bytes.ends_with(b"\n");
    let end = if cut {
        bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1)
    } else {
        bytes.len()
    };
    let mut rdr = csv::Reader::from_reader(&bytes[..end]);
    let mut rows = Vec::new();
    for (i, r) in rdr.deserialize::<EpisodeRow>().enumerate() {
        rows.push(r.map_err(|e| Error::Encode {
            path: path.to_path_buf(),
            message: format!("row {}: {e}", i + 2),
        })?);
    }
    Ok((rows, cut))
}

/// Write rows as a complete `episodes.csv` (atomically: a temporary file, then rename).
pub fn write_rows(path: &Path, rows: &[EpisodeRow]) -> Result<()> {
    let tmp = path.with_extension("csv.tmp");
    {
        let mut w = csv::Writer::from_path(&tmp).map_err(|e| Error::Encode {
            path: tmp.clone(),
            message: e.to_string(),
        })?;
        for r in rows {
            w.serialize(r).map_err(|e| Error::Encode {
                path: tmp.clone(),
                message: e.to_string(),
            })?;
        }
        w.flush().map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Sort rows into the canonical order of `plan`, refusing duplicates, rows outside the plan
/// and (if `complete`) missing episodes.
pub fn canonical(
    rows: Vec<EpisodeRow>,
    plan: &[EpisodeSpec],
    complete: bool,
    origin: &str,
) -> Result<Vec<EpisodeRow>> {
    let order: HashMap<EpisodeKey, usize> = plan
        .iter()
        .enumerate()
        .map(|(i, s)| (spec_key(s), i))
        .collect();
    let mut slots: Vec<Option<EpisodeRow>> = vec![None; plan.len()];
    for r in rows {
        let k = r.key();
        let i = *order.get(&k).ok_or_else(|| Error::Run {
            context: origin.into(),
            message: format!("row {k:?} is not an episode of this run's grid"),
        })?;
        if slots[i].is_some() {
            return Err(Error::Run {
                context: origin.into(),
                message: format!("episode {k:?} appears twice"),
            });
        }
        slots[i] = Some(r);
    }
    let missing: Vec<usize> = (0..plan.len()).filter(|&i| slots[i].is_none()).collect();
    if complete && !missing.is_empty() {
        return Err(Error::Run {
            context: origin.into(),
            message: format!(
                "{} of {} episodes are missing, e.g. {:?}",
                missing.len(),
                plan.len(),
                spec_key(&plan[missing[0]])
            ),
        });
    }
    Ok(slots.into_iter().flatten().collect())
}

/// What a grid invocation did.
#[derive(Debug, Clone)]
pub struct GridOutcome {
    pub info: RunInfo,
    pub rows: Vec<EpisodeRow>,
}

/// Run (or resume) a grid into `opts.out`. Returns the complete, canonical rows.
pub fn run_grid(
    model: &Model,
    backend: &dyn Backend,
    grid: &GridSpec,
    opts: &GridOptions,
) -> Result<GridOutcome> {
    let dir = &opts.out;
    let csv_path = dir.join(EPISODES_CSV);
    let json_path = dir.join(RUN_JSON);
    let mut plan = grid.episodes();
    if let Some(sh) = opts.shard {
        plan = plan
            .into_iter()
            .enumerate()
            .filter(|(i, _)| *i as u32 % sh.count == sh.index)
            .map(|(_, s)| s)
            .collect();
    }
    for s in &plan {
        model.validate_spec(s)?;
    }
    let config_toml = model.cfg.to_toml();
    let has_results = csv_path.exists() || json_path.exists();
    if has_results && !opts.resume && !opts.force {
        return Err(Error::Run { context: "grid".into(),
            message: format!("{} holds another run's results; pass --resume to complete it or --force to overwrite it", dir.display()),
        });
    }
    let mut done_rows = Vec::new();
    if has_results && opts.resume {
        let prev: RunInfo = read_json(&json_path)?;
        if prev.config_toml != config_toml || prev.grid != *grid || prev.shard != opts.shard {
            return Err(Error::Run { context: "grid".into(),
                message: format!("--resume {}: the run there has a different config, grid or shard; resume it with the same options", dir.display()),
            });
        }
        if csv_path.exists() {
            let (rows, cut) = read_rows(&csv_path)?;
            if cut {
                // Drop the partial last line so that appends start on a fresh line.
                write_rows(&csv_path, &rows)?;
            }
            done_rows = canonical(rows, &plan, false, &csv_path.display().to_string())?;
        }
    } else if has_results {
        for f in [EPISODES_CSV, RUN_JSON] {
            let p = dir.join(f);
            if p.exists() {
                std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
        crate::experiment::report::remove_outputs(dir)?;
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let done: HashSet<EpisodeKey> = done_rows.iter().map(EpisodeRow::key).collect();
    let todo: Vec<EpisodeSpec> = plan
        .iter()
        .filter(|s| !done.contains(&spec_key(s)))
        .copied()
        .collect();
    let started = SystemTime::now();
    let mut info = RunInfo {
        crate_version: env!("CARGO_PKG_VERSION").into(),
        git_revision: option_env!("ULAG_GIT_REVISION").unwrap_or("unknown").into(),
        config_toml,
        grid: grid.clone(),
        shard: opts.shard,
        backend: opts.backend_name.clone(),
        adapter: opts.adapter.clone(),
        threads: rayon::current_num_threads(),
        episodes_planned: plan.len(),
        status: "running".into(),
        started_utc: utc_timestamp(started),
        finished_utc: None,
        wall_s: None,
        episodes_run: None,
        episodes_per_s: None,
        episodes_resumed: done_rows.len(),
    };
    write_json_atomic(&json_path, &info)?;

    let fresh_file = !csv_path.exists()
        || std::fs::metadata(&csv_path)
            .map(|m| m.len() == 0)
            .unwrap_or(true);
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&csv_path)
        .map_err(|e| Error::io(&csv_path, e))?;
    let mut w = csv::WriterBuilder::new()
        .has_headers(fresh_file)
        .from_writer(file);
    if fresh_file && todo.is_empty() {
        // An empty run still gets a header.
        w.write_record(csv_header()).map_err(|e| Error::Encode {
            path: csv_path.clone(),
            message: e.to_string(),
        })?;
    }
    let bar = progress_bar(opts.progress, todo.len() as u64);
    let t0 = Instant::now();
    let mut new_rows = Vec::with_capacity(todo.len());
    for chunk in todo.chunks(opts.batch_size.max(1)) {
        run_batch_streaming(
            model,
            backend,
            chunk,
            &RunOptions::default(),
            &mut |finished| {
                for (_, out) in &finished {
                    let row = EpisodeRow::from_record(&out.record);
                    w.serialize(&row).map_err(|e| Error::Encode {
                        path: csv_path.clone(),
                        message: e.to_string(),
                    })?;
                    new_rows.push(row);
                }
                w.flush().map_err(|e| Error::io(&csv_path, e))?;
                if let Some(b) = &bar {
                    b.inc(finished.len() as u64);
                }
                Ok(())
            },
        )?;
    }
    drop(w);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = t0.elapsed().as_secs_f64();
    let mut all = done_rows;
    all.extend(new_rows);
    let rows = canonical(all, &plan, true, &csv_path.display().to_string())?;
    write_rows(&csv_path, &rows)?;
    info.status = "complete".into();
    info.finished_utc = Some(utc_timestamp(SystemTime::now()));
    info.wall_s = Some(wall);
    info.episodes_run = Some(todo.len());
    info.episodes_per_s = Some(if wall > 0.0 {
        todo.len() as f64 / wall
    } else {
        0.0
    });
    write_json_atomic(&json_path, &info)?;
    Ok(GridOutcome { info, rows })
}

/// The CSV header: the field names of [`EpisodeRow`], as serde writes them.
pub fn csv_header() -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(EpisodeRow::default())
        .expect("a row serialises");
    let bytes = w.into_inner().expect("in-memory writer");
    let text = String::from_utf8(bytes).expect("utf-8 header");
    text.lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_string)
        .collect()
}

fn progress_bar(enabled: bool, total: u64) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !enabled || !std::io::stderr().is_terminal() {
        return None;
    }
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} episodes  {per_sec}  ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(b)
}

/// Merge shard directories into `out`: all shards of one grid and config, every episode
/// exactly once.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<GridOutcome> {
    let err = |m: String| Error::Run {
        context: "merge".into(),
        message: m,
    };
    if dirs.is_empty() {
        return Err(err("no shard directories given".into()));
    }
    let infos: Vec<RunInfo> = dirs
        .iter()
        .map(|d| read_json(&d.join(RUN_JSON)))
        .collect::<Result<_>>()?;
    let first = &infos[0];
    for (d, i) in dirs.iter().zip(&infos) {
        if i.config_toml != first.config_toml || i.grid != first.grid {
            return Err(err(format!(
                "{} has a different config or grid than {}",
                d.display(),
                dirs[0].display()
            )));
        }
        if i.status != "complete" {
            return Err(err(format!(
                "{} is not complete (status {}); finish it with --resume",
                d.display(),
                i.status
            )));
        }
    }
    let mut rows = Vec::new();
    for d in dirs {
        let (r, cut) = read_rows(&d.join(EPISODES_CSV))?;
        if cut {
            return Err(err(format!(
                "{} ends with a partial row",
                d.join(EPISODES_CSV).display()
            )));
        }
        rows.extend(r);
    }
    let plan = first.grid.episodes();
    let rows = canonical(rows, &plan, true, "merge")?;
    if out.join(EPISODES_CSV).exists() || out.join(RUN_JSON).exists() {
        return Err(err(format!(
            "{} already holds a run's results",
            out.display()
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_rows(&out.join(EPISODES_CSV), &rows)?;
    let mut info = first.clone();
    info.shard = None;
    info.episodes_planned = plan.len();
    info.episodes_resumed = 0;
    info.wall_s = Some(infos.iter().filter_map(|i| i.wall_s).fold(0.0, f64::max));
    info.episodes_run = Some(rows.len());
    info.episodes_per_s = info
        .wall_s
        .map(|w| if w > 0.0 { rows.len() as f64 / w } else { 0.0 });
    write_json_atomic(&out.join(RUN_JSON), &info)?;
    Ok(GridOutcome { info, rows })
}
