//! Merging shard runs of one grid into one run directory.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::grid::GridOutcome;
use crate::experiment::run_dir::lock::RunLock;
use crate::experiment::run_dir::place::{place, Placement};
use crate::experiment::run_dir::rows::{read_checked_csv, write_rows, CsvRow};
use crate::experiment::run_dir::{
    read_info, write_info, RunInfo, RunStatus, EPISODES_CSV, RUN_JSON,
};

/// Merge shard directories into `out`: all shards of one grid and config, written by one
/// ulag (whose version the merged `run.json` keeps, and each shard's in `merged_from`), each
/// complete, every episode exactly once. `out` is locked while it is written, and refused if it holds
/// a run's results ([`Error::MergeTargetExists`]).
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<GridOutcome> {
    let infos = shard_infos(dirs)?;
    let mut rows = Vec::new();
    for d in dirs {
        rows.extend(shard_rows(d)?);
    }
    let plan = infos[0].grid.plan(None)?;
    let rows = place(rows, &plan, Placement::COMPLETE)?.rows;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let lock = RunLock::acquire(out)?;
    if out.join(EPISODES_CSV).exists() || out.join(RUN_JSON).exists() {
        return Err(Error::MergeTargetExists {
            out: out.to_path_buf(),
        });
    }
    write_rows(&out.join(EPISODES_CSV), &rows)?;
    let info = merged_info(dirs, &infos, rows.len());
    write_info(out, &info)?;
    Ok(GridOutcome {
        dir: out.to_path_buf(),
        ran_now: 0,
        was_complete: false,
        info,
        rows,
        duplicates_dropped: 0,
        lock,
    })
}

/// The `run.json` of every shard directory, refusing none ([`Error::NoShards`]), a shard
/// written by another ulag than the first ([`Error::ShardVersionMismatch`]), of another
/// config or grid ([`Error::ShardMismatch`]), and a shard that is not complete
/// ([`Error::ShardIncomplete`]).
fn shard_infos(dirs: &[PathBuf]) -> Result<Vec<RunInfo>> {
    let Some(first_dir) = dirs.first() else {
        return Err(Error::NoShards);
    };
    let infos: Vec<RunInfo> = dirs.iter().map(|d| read_info(d)).collect::<Result<_>>()?;
    let first = &infos[0];
    for (d, i) in dirs.iter().zip(&infos) {
        if i.version() != first.version() {
            return Err(Error::ShardVersionMismatch {
                dir: d.clone(),
                version: i.version().to_string(),
                first: first_dir.clone(),
                first_version: first.version().to_string(),
            });
        }
        if i.config_toml != first.config_toml || i.grid != first.grid {
            return Err(Error::ShardMismatch {
                dir: d.clone(),
                first: first_dir.clone(),
            });
        }
        if i.status != RunStatus::Complete {
            return Err(Error::ShardIncomplete {
                dir: d.clone(),
                status: i.status.to_string(),
            });
        }
    }
    Ok(infos)
}

/// The checked rows of shard directory `dir`, whose file must be whole
/// ([`Error::PartialRow`]).
fn shard_rows(dir: &Path) -> Result<Vec<CsvRow>> {
    let path = dir.join(EPISODES_CSV);
    let read = read_checked_csv(&path)?;
    if read.cut {
        return Err(Error::PartialRow { path });
    }
    Ok(read.rows)
}

/// The provenance of a merge: every shard's backend, adapter and threads (joined where they
/// differ), the earliest start, the latest finish and the longest shard wall time.
fn merged_info(dirs: &[PathBuf], infos: &[RunInfo], episodes: usize) -> RunInfo {
    let distinct = |f: fn(&RunInfo) -> &str| {
        let mut v: Vec<&str> = Vec::new();
        for i in infos {
            if !v.contains(&f(i)) {
                v.push(f(i));
            }
        }
        v.join(" + ")
    };
    let mut info = infos[0].clone();
    info.shard = None;
    info.backend = distinct(|i| &i.backend);
    info.adapter = distinct(|i| &i.adapter);
    info.threads = infos.iter().map(|i| i.threads).max().unwrap_or(0);
    info.episodes_planned = episodes;
    info.episodes_resumed = 0;
    info.started_utc = infos
        .iter()
        .map(|i| i.started_utc.clone())
        .min()
        .unwrap_or_default();
    info.finished_utc = infos.iter().filter_map(|i| i.finished_utc.clone()).max();
    info.wall_s = Some(infos.iter().filter_map(|i| i.wall_s).fold(0.0, f64::max));
    info.episodes_run = Some(episodes);
    info.episodes_per_s = info
        .wall_s
        .map(|w| if w > 0.0 { episodes as f64 / w } else { 0.0 });
    info.merged_from = dirs.iter().zip(infos).map(|(d, i)| i.as_shard(d)).collect();
    info
}
