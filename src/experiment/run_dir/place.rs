//! Placing the rows of an `episodes.csv` into the canonical order of a run's plan: each row
//! matched to its planned episode by [`EpisodeKey`], rows outside the plan refused, repeated
//! and missing episodes refused or allowed as the caller asks ([`Placement`]).

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Error, Result};
use crate::experiment::key::{describe, describe_spec, EpisodeKey};
use crate::experiment::run_dir::rows::{read_checked_csv, CsvRow};
use crate::experiment::run_dir::{read_info, RunInfo, RunStatus, EPISODES_CSV};
use crate::pipeline::{EpisodeRecord, EpisodeSpec};

/// What to do with a second row of the same episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Duplicates {
    /// Refuse it ([`Error::RepeatedEpisode`]).
    Refuse,
    /// Drop it if it equals the first in every deterministic column (everything but
    /// `retarget_compute_ms`), refuse it otherwise ([`Error::ConflictingEpisode`]).
    DropIdentical,
}

/// What to do with planned episodes that have no row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// Refuse them ([`Error::MissingEpisodes`]): the rows must be a complete run.
    Refuse,
    /// Leave them out (an interrupted run).
    Allow,
}

/// How [`place`] treats repeated and missing episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    pub duplicates: Duplicates,
    pub missing: Missing,
}

impl Placement {
    /// Every planned episode exactly once.
    pub const COMPLETE: Placement = Placement {
        duplicates: Duplicates::Refuse,
        missing: Missing::Refuse,
    };
}

/// Rows placed into the canonical order of a plan.
#[derive(Debug, Clone)]
pub struct Placed {
    /// The rows, in plan order (episodes without a row left out).
    pub rows: Vec<EpisodeRecord>,
    /// The plan indices of the episodes without a row, in plan order.
    pub missing: Vec<usize>,
    /// Identical duplicates dropped under [`Duplicates::DropIdentical`].
    pub dropped: usize,
}

/// Sort rows into the canonical order of `plan`, refusing rows outside it and treating
/// repeated and missing episodes as `how` says.
pub fn place(rows: Vec<CsvRow>, plan: &[EpisodeSpec], how: Placement) -> Result<Placed> {
    let order: HashMap<EpisodeKey, usize> = plan
        .iter()
        .enumerate()
        .filter_map(|(i, s)| Some((EpisodeKey::of_spec(s)?, i)))
        .collect();
    let mut slots: Vec<Option<CsvRow>> = vec![None; plan.len()];
    let mut dropped = 0;
    for r in rows {
        let slot = EpisodeKey::of_row(&r.record).and_then(|k| order.get(&k).copied());
        let Some(i) = slot else {
            return Err(outside_plan(&r, plan));
        };
        match &slots[i] {
            None => slots[i] = Some(r),
            Some(first) => {
                repeat(first, &r, how.duplicates)?;
                dropped += 1;
            }
        }
    }
    let missing: Vec<usize> = (0..plan.len()).filter(|&i| slots[i].is_none()).collect();
    if how.missing == Missing::Refuse && !missing.is_empty() {
        return Err(Error::MissingEpisodes {
            missing: missing.len(),
            planned: plan.len(),
            example: describe_spec(&plan[missing[0]]),
        });
    }
    let rows = slots.into_iter().flatten().map(|r| r.record).collect();
    Ok(Placed {
        rows,
        missing,
        dropped,
    })
}

/// A second row `r` of the episode of `first`: `Ok` where `dups` drops it.
fn repeat(first: &CsvRow, r: &CsvRow, dups: Duplicates) -> Result<()> {
    let (at, episode, first_at) = (r.at.clone(), describe(&r.record), first.at.clone());
    match dups {
        Duplicates::DropIdentical if same_episode_result(&first.record, &r.record) => Ok(()),
        Duplicates::DropIdentical => Err(Error::ConflictingEpisode {
            at,
            episode,
            first_at,
        }),
        Duplicates::Refuse => Err(Error::RepeatedEpisode {
            at,
            episode,
            first_at,
        }),
    }
}

fn same_episode_result(a: &EpisodeRecord, b: &EpisodeRecord) -> bool {
    let mut b = b.clone();
    b.retarget_compute_ms = a.retarget_compute_ms;
    *a == b
}

/// Why row `r` is not an episode of `plan`: a mode the run does not have (naming the modes
/// it has), or else a cell, seed or shard outside it.
fn outside_plan(r: &CsvRow, plan: &[EpisodeSpec]) -> Error {
    let mut modes: Vec<&str> = Vec::new();
    for s in plan {
        if !modes.contains(&s.mode.name()) {
            modes.push(s.mode.name());
        }
    }
    let (at, episode) = (r.at.clone(), describe(&r.record));
    if modes.contains(&r.record.mode.name()) {
        Error::EpisodeOutsideRun { at, episode }
    } else {
        Error::ModeOutsideRun {
            at,
            episode,
            mode: r.record.mode.name().to_string(),
            modes: modes.join(", "),
        }
    }
}

/// A run directory's rows, checked against its `run.json`.
#[derive(Debug, Clone)]
pub struct CheckedRun {
    pub info: RunInfo,
    /// The rows in canonical order.
    pub placed: Placed,
    /// The file's last line was cut short (an interrupted write) and was left out.
    pub cut: bool,
}

/// The rows of run directory `dir`, checked against its `run.json`: every row well formed
/// and finite with `success` matching `outcome` ([`read_checked_csv`]), each episode of the grid
/// (and shard) at most once, and all of them if the run is complete. A file without rows is
/// [`Error::NoEpisodes`], unless it is the header of a run that plans none (a shard past the
/// grid's last episode).
pub fn read_checked(dir: &Path) -> Result<CheckedRun> {
    let info = read_info(dir)?;
    let path = dir.join(EPISODES_CSV);
    let read = read_checked_csv(&path)?;
    let plan = info.grid.plan(info.shard)?;
    if read.empty || (read.rows.is_empty() && !plan.is_empty()) {
        return Err(Error::NoEpisodes {
            path,
            empty: read.empty,
        });
    }
    let missing = match info.status {
        RunStatus::Complete => Missing::Refuse,
        RunStatus::Running => Missing::Allow,
    };
    let how = Placement {
        duplicates: Duplicates::Refuse,
        missing,
    };
    let placed = place(read.rows, &plan, how)?;
    Ok(CheckedRun {
        info,
        placed,
        cut: read.cut,
    })
}
