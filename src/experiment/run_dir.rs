//! A run directory: what it holds (`run.json` with the grid and provenance, `episodes.csv`
//! with one [`EpisodeRecord`] per episode), reading and writing both, checking rows against
//! the grid, and the exclusive lock one `ulag` process holds while it writes there.
//!
//! Everything here is about files; running episodes is [`crate::experiment::grid`]'s.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::pipeline::output::shift_cm_of;
use crate::pipeline::{EpisodeRecord, EpisodeSpec, Model};
use crate::retarget::Mode;
use crate::Outcome;

/// File names inside a run directory.
pub const EPISODES_CSV: &str = "episodes.csv";
pub const RUN_JSON: &str = "run.json";
/// The lock file a writing process holds (see [`RunLock`]); it stays in the directory.
pub const LOCK_FILE: &str = ".ulag.lock";

/// The most episodes one grid may plan (before a shard is taken): 10 million, about 1,300
/// paper grids, ~10 GB of rows in memory. Checked before any episode is allocated.
pub const MAX_EPISODES: u64 = 10_000_000;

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

/// The first value of `v` that appears twice.
fn first_repeat<T: PartialEq>(v: &[T]) -> Option<&T> {
    v.iter()
        .enumerate()
        .find(|(i, x)| v[..*i].contains(x))
        .map(|(_, x)| x)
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

    /// Episodes in the whole grid (saturating; no allocation).
    pub fn episode_count(&self) -> u64 {
        [
            self.modes.len() as u64,
            self.shifts_cm.len() as u64,
            self.lags_ms.len() as u64,
            self.seeds as u64,
        ]
        .into_iter()
        .fold(1u64, u64::saturating_mul)
    }

    /// Refuse an empty grid, a value given twice in one list (naming its option) and a grid
    /// of more than [`MAX_EPISODES`] episodes.
    pub fn check(&self) -> Result<()> {
        let err = |context: &str, message: String| Error::Run {
            context: context.into(),
            message,
        };
        if self.modes.is_empty()
            || self.shifts_cm.is_empty()
            || self.lags_ms.is_empty()
            || self.seeds == 0
        {
            return Err(err(
                "grid",
                "the grid is empty: give at least one mode, shift, lag and seed".into(),
            ));
        }
        if let Some(m) = first_repeat(&self.modes) {
            return Err(err(
                "--modes",
                format!("{} is given twice; give each mode once", m.name()),
            ));
        }
        if let Some(s) = first_repeat(&self.shifts_cm) {
            return Err(err(
                "--shifts-cm",
                format!("{s} is given twice; give each shift once"),
            ));
        }
        if let Some(l) = first_repeat(&self.lags_ms) {
            return Err(err(
                "--lags-ms",
                format!("{l} is given twice; give each lag once"),
            ));
        }
        let n = self.episode_count();
        if n > MAX_EPISODES {
            return Err(err("--seeds", format!(
                "{} modes × {} shifts × {} lags × {} seeds = {n} episodes; a grid may hold at most {MAX_EPISODES} (lower --seeds or shard the grid into several runs)",
                self.modes.len(), self.shifts_cm.len(), self.lags_ms.len(), self.seeds
            )));
        }
        Ok(())
    }

    /// Every episode in canonical order: mode, shift, lag, seed. Call [`GridSpec::check`]
    /// first (or use [`GridSpec::plan`]): this allocates the whole grid.
    pub fn episodes(&self) -> Vec<EpisodeSpec> {
        let mut v = Vec::with_capacity(self.episode_count().min(MAX_EPISODES) as usize);
        for mode in &self.modes {
            for &s in &self.shifts_cm {
                for &l in &self.lags_ms {
                    for seed in 0..self.seeds {
                        v.push(EpisodeSpec::new(mode.clone(), s, l, self.seed_base, seed));
                    }
                }
            }
        }
        v
    }

    /// Refuse a shard that would hold no episode of this grid.
    pub fn check_shard(&self, shard: Option<Shard>) -> Result<()> {
        let n = self.episode_count();
        match shard {
            Some(sh) if n <= sh.index as u64 => Err(Error::Run {
                context: format!("--shard {sh}"),
                message: format!(
                    "the grid has {n} episodes, so shard {} of {} would hold none; use at most {n} shards",
                    sh.index, sh.count
                ),
            }),
            _ => Ok(()),
        }
    }

    /// Check every shift and lag against `model` (a reachable shift, a lag shorter than half
    /// an episode: [`Model::validate_spec`]), naming the option. Episodes of one cell differ
    /// only in mode and seed, which the check does not depend on.
    pub fn check_cells(&self, model: &Model) -> Result<()> {
        let cell = |shift_cm: f64, lag_ms: f64| {
            EpisodeSpec::new(Mode::None, shift_cm, lag_ms, self.seed_base, 0)
        };
        let named = |option: String, e: Error| Error::Run {
            context: option,
            message: e.to_string(),
        };
        for &s in &self.shifts_cm {
            model
                .validate_spec(&cell(s, 0.0))
                .map_err(|e| named(format!("--shifts-cm {s}"), e))?;
        }
        for &l in &self.lags_ms {
            model
                .validate_spec(&cell(0.0, l))
                .map_err(|e| named(format!("--lags-ms {l}"), e))?;
        }
        Ok(())
    }

    /// Refuse a mode that `model` has no retargeter for ([`Error::NoRetargeter`]): a custom
    /// mode must be added to the model ([`Model::with_retargeter`]) before its grid runs.
    pub fn check_modes(&self, model: &Model) -> Result<()> {
        for m in &self.modes {
            model.retargeter(m)?;
        }
        Ok(())
    }

    /// The custom modes of this grid, in its order.
    pub fn custom_modes(&self) -> Vec<&Mode> {
        self.modes.iter().filter(|m| !m.is_builtin()).collect()
    }

    /// The checked episodes of `shard` (all of them without one), in canonical order.
    pub fn plan(&self, shard: Option<Shard>) -> Result<Vec<EpisodeSpec>> {
        self.check()?;
        self.check_shard(shard)?;
        let all = self.episodes();
        Ok(match shard {
            None => all,
            Some(sh) => all
                .into_iter()
                .enumerate()
                .filter(|(i, _)| *i as u64 % sh.count as u64 == sh.index as u64)
                .map(|(_, s)| s)
                .collect(),
        })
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

/// Whether a run has written its last episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Episodes are still being run (or the run was interrupted): `episodes.csv` may lack
    /// some and is in finishing order.
    Running,
    /// Every planned episode is in `episodes.csv`, in canonical order.
    Complete,
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunStatus::Running => "running",
            RunStatus::Complete => "complete",
        })
    }
}

/// Where and how one shard of a merged run ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRun {
    pub dir: PathBuf,
    pub shard: Option<Shard>,
    pub backend: String,
    pub adapter: String,
    pub threads: usize,
    pub started_utc: String,
    pub finished_utc: Option<String>,
    /// Wall time of its last invocation (s).
    pub wall_s: Option<f64>,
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
    /// Backend, adapter and rayon threads; for a merged run the distinct values of its
    /// shards joined by " + " and the most threads any shard used (each in `merged_from`).
    pub backend: String,
    pub adapter: String,
    pub threads: usize,
    pub episodes_planned: usize,
    pub status: RunStatus,
    pub started_utc: String,
    pub finished_utc: Option<String>,
    /// Wall time of the invocation that completed the run (s) and its episodes per second.
    pub wall_s: Option<f64>,
    pub episodes_run: Option<usize>,
    pub episodes_per_s: Option<f64>,
    /// Episodes found already finished when the run was resumed.
    pub episodes_resumed: usize,
    /// The shard runs a merged run was made of (empty otherwise).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<ShardRun>,
}

impl RunInfo {
    /// This run as one shard of a merge.
    pub fn as_shard(&self, dir: &Path) -> ShardRun {
        ShardRun {
            dir: dir.to_path_buf(),
            shard: self.shard,
            backend: self.backend.clone(),
            adapter: self.adapter.clone(),
            threads: self.threads,
            started_utc: self.started_utc.clone(),
            finished_utc: self.finished_utc.clone(),
            wall_s: self.wall_s,
        }
    }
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

/// Read `dir/run.json`.
pub fn read_info(dir: &Path) -> Result<RunInfo> {
    let path = dir.join(RUN_JSON);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::decode(&path, format!("not a valid run.json: {e}")))
}

/// Write `dir/run.json` atomically (a temporary file, then rename).
pub fn write_info(dir: &Path, info: &RunInfo) -> Result<()> {
    let path = dir.join(RUN_JSON);
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(info).map_err(|e| Error::encode(&tmp, e))?;
    std::fs::write(&tmp, text + "\n").map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e))
}

/// One row of an `episodes.csv` as read, with where it came from (for messages).
#[derive(Debug, Clone)]
pub struct CsvRow {
    /// "FILE row N" (N counts lines from 1, the header being row 1).
    pub at: String,
    pub record: EpisodeRecord,
}

/// The rows of an `episodes.csv`.
#[derive(Debug, Clone)]
pub struct ReadRows {
    pub rows: Vec<CsvRow>,
    /// The last line was cut short by an interrupted write and was left out.
    pub cut: bool,
    /// The file has no bytes at all (not even a header).
    pub empty: bool,
}

/// Read the rows of an `episodes.csv`. A last line cut short by an interrupted write is
/// dropped (and reported in [`ReadRows::cut`]); a header other than
/// [`EpisodeRecord::COLUMNS`], an unknown mode or outcome or any other malformed row is an
/// error naming the row.
pub fn read_csv(path: &Path) -> Result<ReadRows> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let cut = !bytes.is_empty() && !bytes.ends_with(b"\n");
    let end = if cut {
        bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1)
    } else {
        bytes.len()
    };
    let mut rdr = csv::Reader::from_reader(&bytes[..end]);
    let headers = rdr
        .headers()
        .map_err(|e| Error::decode(path, format!("row 1: {e}")))?
        .clone();
    if end > 0 && !headers.iter().eq(EpisodeRecord::COLUMNS) {
        return Err(Error::decode(
            path,
            format!(
                "row 1: not the episodes.csv header; expected {}",
                EpisodeRecord::COLUMNS.join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| Error::decode(path, e.to_string()))?;
        let line = rec.position().map_or(0, |p| p.line());
        let record: EpisodeRecord = rec
            .deserialize(Some(&headers))
            .map_err(|e| Error::decode(path, format!("row {line}: {}", deser_message(&e, &rec))))?;
        rows.push(CsvRow {
            at: format!("{} row {line}", path.display()),
            record,
        });
    }
    Ok(ReadRows {
        rows,
        cut,
        empty: bytes.is_empty(),
    })
}

/// A csv deserialisation error without its position (the caller names the row), naming
/// the column: csv reports it for most fields, not for an unknown enum name.
fn deser_message(e: &csv::Error, rec: &csv::StringRecord) -> String {
    let csv::ErrorKind::Deserialize { err, .. } = e.kind() else {
        return e.to_string();
    };
    let column = err
        .field()
        .and_then(|i| EpisodeRecord::COLUMNS.get(i as usize).copied())
        .or_else(|| bad_name_column(rec));
    match column {
        Some(c) => format!("column {c}: {}", err.kind()),
        None => err.kind().to_string(),
    }
}

/// The `mode` or `outcome` column if its text is not a known name.
fn bad_name_column(rec: &csv::StringRecord) -> Option<&'static str> {
    let text = |c: &str| {
        let i = EpisodeRecord::COLUMNS.iter().position(|x| *x == c)?;
        Some(serde_json::Value::String(rec.get(i)?.to_string()))
    };
    if text("mode").is_some_and(|v| serde_json::from_value::<Mode>(v).is_err()) {
        Some("mode")
    } else if text("outcome").is_some_and(|v| serde_json::from_value::<Outcome>(v).is_err()) {
        Some("outcome")
    } else {
        None
    }
}

/// The records of an `episodes.csv` and whether its last line was cut (see [`read_csv`]).
pub fn read_rows(path: &Path) -> Result<(Vec<EpisodeRecord>, bool)> {
    let r = read_csv(path)?;
    Ok((r.rows.into_iter().map(|r| r.record).collect(), r.cut))
}

/// Write records as a complete `episodes.csv` (atomically: a temporary file, then rename).
pub fn write_rows(path: &Path, rows: &[EpisodeRecord]) -> Result<()> {
    let tmp = path.with_extension("csv.tmp");
    {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_path(&tmp)
            .map_err(|e| Error::encode(&tmp, e))?;
        w.write_record(EpisodeRecord::COLUMNS)
            .map_err(|e| Error::encode(&tmp, e))?;
        for r in rows {
            w.serialize(r).map_err(|e| Error::encode(&tmp, e))?;
        }
        w.flush().map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// An `episodes.csv` open for appending rows as episodes finish (a header first if the file
/// is new or empty); every [`RowAppender::append`] is flushed, so a killed run leaves a
/// valid CSV of what finished.
pub struct RowAppender {
    path: PathBuf,
    w: csv::Writer<File>,
}

impl RowAppender {
    /// Open (or create) `path` for appending.
    pub fn open(path: &Path) -> Result<Self> {
        let fresh = std::fs::metadata(path).map_or(true, |m| m.len() == 0);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(file);
        if fresh {
            w.write_record(EpisodeRecord::COLUMNS)
                .map_err(|e| Error::encode(path, e))?;
            w.flush().map_err(|e| Error::io(path, e))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            w,
        })
    }

    /// Append `rows` and flush them to the file.
    pub fn append<'a>(&mut self, rows: impl IntoIterator<Item = &'a EpisodeRecord>) -> Result<()> {
        for r in rows {
            self.w
                .serialize(r)
                .map_err(|e| Error::encode(&self.path, e))?;
        }
        self.w.flush().map_err(|e| Error::io(&self.path, e))
    }
}

/// The identity of an episode within a run: mode, shift (cm) and lag (ms) as written, seed.
pub type EpisodeKey = (Mode, String, String, u32);

/// The identity of a row's episode.
pub fn row_key(r: &EpisodeRecord) -> EpisodeKey {
    (
        r.mode.clone(),
        r.shift_cm.to_string(),
        r.lag_ms.to_string(),
        r.seed,
    )
}

/// The identity of a planned episode (equal to [`row_key`] of its row).
pub fn spec_key(s: &EpisodeSpec) -> EpisodeKey {
    (
        s.mode.clone(),
        shift_cm_of(s.shift_m).to_string(),
        s.lag_ms.to_string(),
        s.seed,
    )
}

/// An episode key as text: `mode=icp shift_cm=2 lag_ms=100 seed=3`.
pub fn key_text(k: &EpisodeKey) -> String {
    format!(
        "mode={} shift_cm={} lag_ms={} seed={}",
        k.0.name(),
        k.1,
        k.2,
        k.3
    )
}

/// Refuse a row with a NaN or infinite number, or whose `success` disagrees with its
/// `outcome`.
pub fn check_row(r: &CsvRow) -> std::result::Result<(), String> {
    let rec = &r.record;
    let where_ = || format!("{} ({})", r.at, key_text(&row_key(rec)));
    if let Some((col, v)) = rec
        .floats()
        .into_iter()
        .find_map(|(c, v)| v.filter(|x| !x.is_finite()).map(|x| (c, x)))
    {
        return Err(format!(
            "{}: {col} = {v}; expected a finite number",
            where_()
        ));
    }
    if rec.success != (rec.outcome == Outcome::Success) {
        return Err(format!(
            "{}: success = {} but outcome = {}; success is true exactly when the outcome is success",
            where_(),
            rec.success,
            rec.outcome
        ));
    }
    Ok(())
}

/// What to do with a second row of the same episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Duplicates {
    /// Refuse it.
    Refuse,
    /// Drop it if it equals the first in every deterministic column (everything but
    /// `retarget_compute_ms`), refuse it otherwise.
    DropIdentical,
}

/// Rows placed into the canonical order of a plan.
#[derive(Debug, Clone)]
pub struct Placed {
    /// The rows, in plan order (episodes without a row left out).
    pub rows: Vec<EpisodeRecord>,
    /// Planned episodes without a row.
    pub missing: usize,
    /// Identical duplicates dropped under [`Duplicates::DropIdentical`].
    pub dropped: usize,
}

fn same_episode_result(a: &EpisodeRecord, b: &EpisodeRecord) -> bool {
    let mut b = b.clone();
    b.retarget_compute_ms = a.retarget_compute_ms;
    *a == b
}

/// Why the row at `at` with key `k` is not an episode of `plan`: a mode the run does not
/// have (naming the modes it has), or else a cell, seed or shard outside it.
fn outside_plan(at: &str, k: &EpisodeKey, plan: &[EpisodeSpec]) -> String {
    let mut modes: Vec<&str> = Vec::new();
    for s in plan {
        if !modes.contains(&s.mode.name()) {
            modes.push(s.mode.name());
        }
    }
    if modes.contains(&k.0.name()) {
        format!(
            "{at} ({}): not an episode of this run's grid and shard",
            key_text(k)
        )
    } else {
        format!(
            "{at} ({}): mode `{}` is not one of this run's modes ({})",
            key_text(k),
            k.0,
            modes.join(", ")
        )
    }
}

/// Sort rows into the canonical order of `plan`, refusing rows outside it and (by `dups`)
/// repeated episodes, and (if `complete`) missing episodes. `context` starts every message.
pub fn place(
    rows: Vec<CsvRow>,
    plan: &[EpisodeSpec],
    dups: Duplicates,
    complete: bool,
    context: &str,
) -> Result<Placed> {
    let err = |message: String| Error::Run {
        context: context.into(),
        message,
    };
    let order: HashMap<EpisodeKey, usize> = plan
        .iter()
        .enumerate()
        .map(|(i, s)| (spec_key(s), i))
        .collect();
    let mut slots: Vec<Option<CsvRow>> = vec![None; plan.len()];
    let mut dropped = 0;
    for r in rows {
        let k = row_key(&r.record);
        let Some(&i) = order.get(&k) else {
            return Err(err(outside_plan(&r.at, &k, plan)));
        };
        match &slots[i] {
            None => slots[i] = Some(r),
            Some(first)
                if dups == Duplicates::DropIdentical
                    && same_episode_result(&first.record, &r.record) =>
            {
                dropped += 1
            }
            Some(first) => {
                let how = if dups == Duplicates::DropIdentical {
                    "with different results"
                } else {
                    "twice"
                };
                return Err(err(format!(
                    "{} ({}): the episode appears {how} (first at {})",
                    r.at,
                    key_text(&k),
                    first.at
                )));
            }
        }
    }
    let missing: Vec<usize> = (0..plan.len()).filter(|&i| slots[i].is_none()).collect();
    if complete && !missing.is_empty() {
        return Err(err(format!(
            "{} of {} episodes of this complete run are missing, e.g. {}",
            missing.len(),
            plan.len(),
            key_text(&spec_key(&plan[missing[0]]))
        )));
    }
    let rows = slots.into_iter().flatten().map(|r| r.record).collect();
    Ok(Placed {
        rows,
        missing: missing.len(),
        dropped,
    })
}

/// The rows of run directory `dir`, checked against its `run.json`: every row well formed
/// and finite with `success` matching `outcome`, each episode of the grid (and shard) at
/// most once, and all of them if the run is complete; an empty file is refused. Returns
/// the run's info, its rows in canonical order and whether a cut last line was left out.
pub fn read_checked(dir: &Path, context: &str) -> Result<(RunInfo, Placed, bool)> {
    let info = read_info(dir)?;
    let path = dir.join(EPISODES_CSV);
    let read = read_csv(&path)?;
    if read.empty || read.rows.is_empty() {
        return Err(Error::Run {
            context: context.into(),
            message: format!(
                "{} holds no episodes{}",
                path.display(),
                if read.empty {
                    " (the file is empty)"
                } else {
                    ""
                }
            ),
        });
    }
    for r in &read.rows {
        check_row(r).map_err(|message| Error::Run {
            context: context.into(),
            message,
        })?;
    }
    let plan = info.grid.plan(info.shard)?;
    let complete = info.status == RunStatus::Complete;
    let placed = place(read.rows, &plan, Duplicates::Refuse, complete, context)?;
    Ok((info, placed, read.cut))
}

/// The exclusive lock of a run directory, held by the process that writes there (`grid`,
/// `grid --resume`, `merge --out`) until it is dropped. It is an OS file lock on
/// [`LOCK_FILE`], so it goes away with the process however that ends.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Take the lock of existing directory `dir`, or fail if another process holds it.
    ///
    /// A lock that is busy is tried again for up to [`LOCK_GRACE`] before the error: a
    /// process that spawns a child between our drop of a lock and our next acquire lends the
    /// child a copy of the lock's descriptor until the child's `exec`, which keeps an `flock`
    /// held for that moment. A lock held by a running `ulag` stays held, so it still fails.
    pub fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(LOCK_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        let start = std::time::Instant::now();
        loop {
            match fs4::FileExt::try_lock(&file) {
                Ok(()) => return Ok(Self { _file: file }),
                Err(fs4::TryLockError::WouldBlock) if start.elapsed() < LOCK_GRACE => {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                Err(fs4::TryLockError::WouldBlock) => {
                    return Err(Error::Run {
                        context: dir.display().to_string(),
                        message: format!(
                            "another ulag process holds {} (it is running or merging into it; its lock is {}); wait for it to finish",
                            dir.display(),
                            path.display()
                        ),
                    })
                }
                Err(fs4::TryLockError::Error(e)) => return Err(Error::io(&path, e)),
            }
        }
    }
}

/// How long [`RunLock::acquire`] retries a busy lock before it reports it held.
pub const LOCK_GRACE: std::time::Duration = std::time::Duration::from_millis(300);

/// Create a new directory at `stem`, or at `stem-2`, `stem-3`, … if that exists: the
/// creation is atomic, so two runs started in the same second get different directories.
/// The parent is created as needed.
pub fn create_unique_dir(stem: &Path) -> Result<PathBuf> {
    if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    for n in 1..=10_000u32 {
        let dir = if n == 1 {
            stem.to_path_buf()
        } else {
            let mut s = stem.as_os_str().to_owned();
            s.push(format!("-{n}"));
            PathBuf::from(s)
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(Error::io(&dir, e)),
        }
    }
    Err(Error::Run {
        context: "--out".into(),
        message: format!(
            "{}-2 … {}-10000 all exist; pass --out DIR",
            stem.display(),
            stem.display()
        ),
    })
}

/// Remove the files a run itself writes in `dir` (`episodes.csv`, `run.json` and their
/// temporary files); nothing else.
pub fn remove_run_files(dir: &Path) -> Result<()> {
    for f in [EPISODES_CSV, RUN_JSON, "episodes.csv.tmp", "run.json.tmp"] {
        let p = dir.join(f);
        if p.is_file() {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_is_the_serde_field_order() {
        let mut w = csv::Writer::from_writer(Vec::new());
        let r = EpisodeRecord {
            mode: Mode::UarPf,
            shift_cm: 2.0,
            lag_ms: 100.0,
            seed: 3,
            success: false,
            outcome: Outcome::EdgePinch,
            retarget_latency_ms: None,
            retarget_compute_ms: 0.5,
            ee_travel_m: 0.3,
            final_error_m: 0.1,
            two_stage: true,
            guard_rejected: false,
            icp_fitness: None,
            icp_rmse_m: None,
            icp_iterations: None,
            pf_ess: Some(40.0),
            pf_reseeded: Some(false),
            fresh_points: 10,
            ticks: 100,
            side_contact: false,
            premature_closure: true,
            landed_on_top: false,
            push_total_m: 0.0,
            cube_x0_m: 0.01,
            cube_y0_m: -0.02,
            shift_dir_rad: 1.0,
        };
        w.serialize(&r).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), EpisodeRecord::COLUMNS.join(","));
        assert_eq!(
            lines.next().unwrap(),
            "uar-pf,2.0,100.0,3,false,edge_pinch,,0.5,0.3,0.1,true,false,,,,40.0,false,10,100,false,true,false,0.0,0.01,-0.02,1.0"
        );
    }

    #[test]
    fn the_episode_cap_is_checked_without_allocating() {
        let g = GridSpec {
            seeds: u32::MAX,
            ..GridSpec::paper()
        };
        assert_eq!(g.episode_count(), 150 * u32::MAX as u64);
        let e = g.plan(None).unwrap_err().to_string();
        assert!(e.contains("--seeds") && e.contains("10000000"), "{e}");
    }

    #[test]
    fn repeated_grid_values_name_their_option() {
        let g = GridSpec {
            shifts_cm: vec![0.0, 2.0, 2.0],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err().to_string();
        assert!(
            e.contains("--shifts-cm") && e.contains("2 is given twice"),
            "{e}"
        );
        let g = GridSpec {
            modes: vec![Mode::Icp, Mode::UarPf, Mode::Icp],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err().to_string();
        assert!(
            e.contains("--modes") && e.contains("icp is given twice"),
            "{e}"
        );
    }

    #[test]
    fn unique_dirs_get_a_suffix_and_the_lock_is_exclusive() {
        let t = tempfile::tempdir().unwrap();
        let stem = t.path().join("runs").join("2026-01-01T00-00-00Z");
        let a = create_unique_dir(&stem).unwrap();
        let b = create_unique_dir(&stem).unwrap();
        assert_eq!(a, stem);
        assert_eq!(b.file_name().unwrap(), "2026-01-01T00-00-00Z-2");
        let lock = RunLock::acquire(&a).unwrap();
        let e = RunLock::acquire(&a).unwrap_err().to_string();
        assert!(e.contains("another ulag process holds"), "{e}");
        drop(lock);
        RunLock::acquire(&a).unwrap();
    }
}
