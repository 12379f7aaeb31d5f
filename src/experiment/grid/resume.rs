//! What a run directory already holds when a grid run starts: nothing (a new run), the rows
//! of the run to resume, or another run's results, which are refused or (with
//! [`GridOptions::force`]) deleted.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::grid::spec::{GridSpec, Shard};
use crate::experiment::grid::GridOptions;
use crate::experiment::outputs;
use crate::experiment::run_dir::lock::RunLock;
use crate::experiment::run_dir::place::{place, Duplicates, Missing, Placed, Placement};
use crate::experiment::run_dir::rows::{read_checked_csv, write_rows};
use crate::experiment::run_dir::{
    create_unique_dir, read_info, remove_run_files, RunInfo, RunStatus, Version, EPISODES_CSV,
    RUN_JSON,
};
use crate::pipeline::EpisodeSpec;

/// The results a run directory already held.
pub(crate) struct Prior {
    /// Its `run.json`, when the run is resumed.
    pub info: Option<RunInfo>,
    /// Its rows, in plan order.
    pub placed: Placed,
}

impl Prior {
    /// No results: a new run of `plan`.
    fn none(plan: &[EpisodeSpec]) -> Self {
        Prior {
            info: None,
            placed: Placed {
                rows: Vec::new(),
                missing: (0..plan.len()).collect(),
                dropped: 0,
            },
        }
    }
}

/// Create (or open) the run directory and take its lock.
pub(crate) fn open_out_dir(opts: &GridOptions) -> Result<(PathBuf, RunLock)> {
    let dir = if opts.unique_out {
        create_unique_dir(&opts.out)?
    } else {
        std::fs::create_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
        opts.out.clone()
    };
    let lock = RunLock::acquire(&dir)?;
    Ok((dir, lock))
}

/// The rows `dir` already holds: those of the run to resume, none for a new run (after
/// removing another run's files with `force`), or the refusal to overwrite another run
/// ([`Error::RunExists`]) or, without `force`, a file at a report output's path that ulag
/// did not write ([`Error::ForeignOutput`]).
pub(crate) fn prior_results(
    dir: &Path,
    opts: &GridOptions,
    grid: &GridSpec,
    config_toml: &str,
    plan: &[EpisodeSpec],
) -> Result<Prior> {
    if !opts.force {
        outputs::check_outputs_are_ulags(dir)?;
    }
    let has_results = dir.join(EPISODES_CSV).exists() || dir.join(RUN_JSON).exists();
    if !has_results {
        return Ok(Prior::none(plan));
    }
    if opts.resume {
        return resumed_rows(dir, grid, config_toml, opts.shard, plan);
    }
    if !opts.force {
        return Err(Error::RunExists {
            dir: dir.to_path_buf(),
            run: read_info(dir)
                .ok()
                .map(|i| format!("a {} run of {} episodes", i.status, i.episodes_planned)),
        });
    }
    remove_run_files(dir)?;
    outputs::remove_outputs(dir)?;
    Ok(Prior::none(plan))
}

/// The rows of the interrupted (or complete) run in `dir`, which must have this config,
/// grid and shard ([`Error::ResumeMismatch`]) and have been written by this ulag
/// ([`Error::ResumeVersionMismatch`]), unless it is complete with every row, so that
/// nothing is run or recorded. Rows repeated with identical results (two processes that ran
/// the same episodes) are dropped; a cut last line is dropped; either rewrites the file.
fn resumed_rows(
    dir: &Path,
    grid: &GridSpec,
    config_toml: &str,
    shard: Option<Shard>,
    plan: &[EpisodeSpec],
) -> Result<Prior> {
    let prev = read_info(dir)?;
    let same_run = prev.config_toml == config_toml && prev.grid == *grid && prev.shard == shard;
    let same_version = prev.version() == Version::this();
    let other_version = || Error::ResumeVersionMismatch {
        dir: dir.to_path_buf(),
        run: prev.version().to_string(),
        this: Version::this().to_string(),
    };
    match (same_run, same_version) {
        (false, true) => {
            return Err(Error::ResumeMismatch {
                dir: dir.to_path_buf(),
            })
        }
        (false, false) => return Err(other_version()),
        (true, _) => {}
    }
    let csv_path = dir.join(EPISODES_CSV);
    let (placed, cut) = if csv_path.exists() {
        let read = read_checked_csv(&csv_path)?;
        // A complete run whose file lost rows (deleted or cut by hand) gets them back: the
        // missing episodes are run again, as for an interrupted run.
        let how = Placement {
            duplicates: Duplicates::DropIdentical,
            missing: Missing::Allow,
        };
        (place(read.rows, plan, how)?, read.cut)
    } else {
        (Prior::none(plan).placed, false)
    };
    if !same_version && (prev.status != RunStatus::Complete || !placed.missing.is_empty()) {
        return Err(other_version());
    }
    if cut || placed.dropped > 0 {
        // Appends must start on a fresh line, and a repeated row must not stay on disk.
        write_rows(&csv_path, &placed.rows)?;
    }
    Ok(Prior {
        info: Some(prev),
        placed,
    })
}
