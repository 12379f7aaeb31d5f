//! A run directory: the files a run writes there and how a new one is named. `run.json`
//! holds the grid and the provenance ([`RunInfo`]); `episodes.csv` one row per episode
//! ([`rows`]), placed into the grid's canonical order and checked against it
//! ([`place`](mod@place)); one process at a time writes the directory ([`lock`]).
//!
//! Everything here is about files; running episodes is [`crate::experiment::grid`]'s.

pub mod lock;
pub mod place;
pub mod rows;

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::experiment::grid::spec::{GridSpec, Shard};

pub use lock::{RunLock, LOCK_FILE, LOCK_GRACE};
pub use place::{place, read_checked, CheckedRun, Duplicates, Missing, Placed, Placement};
pub use rows::{check_row, read_csv, read_rows, write_rows, CsvRow, ReadRows, RowAppender};

/// File names inside a run directory.
pub const EPISODES_CSV: &str = "episodes.csv";
pub const RUN_JSON: &str = "run.json";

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

/// The ulag that writes a run: its crate version and the git revision it was built from
/// (`unknown` when built outside a git checkout; `-dirty` when the checkout had changes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Version {
    pub crate_version: String,
    pub git_revision: String,
}

impl Version {
    /// This ulag's version.
    pub fn this() -> Self {
        Self {
            crate_version: env!("CARGO_PKG_VERSION").into(),
            git_revision: option_env!("ULAG_GIT_REVISION").unwrap_or("unknown").into(),
        }
    }
}

/// `0.1.0 (git 679db5c412c9)`.
impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (git {})", self.crate_version, self.git_revision)
    }
}

/// Where and how one shard of a merged run ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRun {
    pub dir: PathBuf,
    pub shard: Option<Shard>,
    /// The ulag that wrote the shard (absent from merges written before ulag recorded it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crate_version: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub git_revision: Option<String>,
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
    /// The ulag that wrote the run ([`Version`]): one ulag writes every row of a run (a resume
    /// by another is refused, and so is a merge of shards from two).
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
    /// UTC start and finish, ISO 8601 to the second ([`utc_timestamp`]).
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
    /// The ulag that wrote the run.
    pub fn version(&self) -> Version {
        Version {
            crate_version: self.crate_version.clone(),
            git_revision: self.git_revision.clone(),
        }
    }

    /// This run as one shard of a merge.
    pub fn as_shard(&self, dir: &Path) -> ShardRun {
        ShardRun {
            dir: dir.to_path_buf(),
            shard: self.shard,
            crate_version: Some(self.crate_version.clone()),
            git_revision: Some(self.git_revision.clone()),
            backend: self.backend.clone(),
            adapter: self.adapter.clone(),
            threads: self.threads,
            started_utc: self.started_utc.clone(),
            finished_utc: self.finished_utc.clone(),
            wall_s: self.wall_s,
        }
    }

    /// Mark the run complete now, its last invocation having run `episodes_run` episodes in
    /// `wall_s` seconds.
    pub fn finish(&mut self, episodes_run: usize, wall_s: f64) {
        self.status = RunStatus::Complete;
        self.finished_utc = Some(utc_timestamp(SystemTime::now()));
        self.wall_s = Some(wall_s);
        self.episodes_run = Some(episodes_run);
        self.episodes_per_s = Some(if wall_s > 0.0 {
            episodes_run as f64 / wall_s
        } else {
            0.0
        });
    }
}

/// `t` as an ISO 8601 UTC timestamp to the whole second: `2026-01-01T12:00:00Z`. A time
/// before the Unix epoch (a clock set wrong) is written as the epoch.
pub fn utc_timestamp(t: SystemTime) -> String {
    let t = jiff::Timestamp::try_from(t)
        .unwrap_or(jiff::Timestamp::UNIX_EPOCH)
        .max(jiff::Timestamp::UNIX_EPOCH);
    t.strftime("%Y-%m-%dT%H:%M:%SZ").to_string()
}

/// Read `dir/run.json`, its grid and shard checked ([`GridSpec::check`], [`Shard::check`]:
/// a refusal is [`Error::InFile`], naming the file).
pub fn read_info(dir: &Path) -> Result<RunInfo> {
    let path = dir.join(RUN_JSON);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let info: RunInfo = serde_json::from_str(&text)
        .map_err(|e| Error::decode(&path, format!("not a valid run.json: {e}")))?;
    let checked = info.grid.check().and_then(|()| match info.shard {
        Some(sh) => sh.check(),
        None => Ok(()),
    });
    checked.map_err(|cause| Error::InFile {
        path,
        cause: Box::new(cause),
    })?;
    Ok(info)
}

/// Write `dir/run.json` atomically ([`crate::io::write_atomic`]).
pub fn write_info(dir: &Path, info: &RunInfo) -> Result<()> {
    let path = dir.join(RUN_JSON);
    let text = serde_json::to_string_pretty(info).map_err(|e| Error::encode(&path, e))?;
    crate::io::write_atomic(&path, (text + "\n").as_bytes())
}

/// Create a new directory at `stem`, or at `stem-2`, `stem-3`, … if that exists: the
/// creation is atomic, so two runs started in the same second get different directories.
/// The parent is created as needed; [`Error::NoUniqueDir`] if `stem-10000` exists too.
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
    Err(Error::NoUniqueDir {
        stem: stem.to_path_buf(),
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
    use std::time::{Duration, UNIX_EPOCH};

    #[test]
    fn timestamps_are_iso_8601_utc_to_the_second() {
        let at = |s: u64| utc_timestamp(UNIX_EPOCH + Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01T00:00:00Z");
        assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(at(1_767_225_599), "2025-12-31T23:59:59Z");
        assert_eq!(
            utc_timestamp(UNIX_EPOCH + Duration::from_millis(1_767_225_599_999)),
            "2025-12-31T23:59:59Z"
        );
        assert_eq!(
            utc_timestamp(UNIX_EPOCH - Duration::from_secs(10)),
            "1970-01-01T00:00:00Z"
        );
    }

    #[test]
    fn unique_dirs_get_a_suffix() {
        let t = tempfile::tempdir().unwrap();
        let stem = t.path().join("runs").join("2026-01-01T00-00-00Z");
        let a = create_unique_dir(&stem).unwrap();
        let b = create_unique_dir(&stem).unwrap();
        assert_eq!(a, stem);
        assert_eq!(b.file_name().unwrap(), "2026-01-01T00-00-00Z-2");
    }
}
