//! The library's errors in the command line's words: an error that names a `GridSpec` field
//! or a `GridOptions` option names the flag instead, and an error about a run's rows,
//! shards or episodes says which command met it.

use std::fmt;
use std::path::Path;

use ulag::error::{number, GridField};
use ulag::experiment::run_dir::RUN_JSON;
use ulag::Error;

/// What the command was doing when the library refused.
#[derive(Debug, Clone, Copy)]
pub enum Doing<'a> {
    /// Running a new grid (`ulag grid`).
    Grid,
    /// Resuming the run in a directory (`ulag grid --resume DIR`).
    Resume(&'a Path),
    Report,
    Merge,
    Compare,
}

/// How messages start: `grid`, `--resume DIR`, `report`, `merge`, `compare`.
impl fmt::Display for Doing<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Doing::Grid => f.write_str("grid"),
            Doing::Resume(dir) => write!(f, "--resume {}", dir.display()),
            Doing::Report => f.write_str("report"),
            Doing::Merge => f.write_str("merge"),
            Doing::Compare => f.write_str("compare"),
        }
    }
}

/// The flag that gives a grid's list.
fn flag(field: GridField) -> &'static str {
    match field {
        GridField::Modes => "--modes",
        GridField::ShiftsCm => "--shifts-cm",
        GridField::LagsMs => "--lags-ms",
        GridField::PeriodMs => "--period-ms",
        GridField::Latencies => "--latencies",
        GridField::Updates => "--updates",
        GridField::DropProb => "--drop-prob",
        GridField::HoldProb => "--hold-prob",
        GridField::SpeedsCmS => "--speeds-cm-s",
    }
}

/// How values of `field` are given so that each is a whole number of its unit.
fn whole_hint(field: GridField) -> &'static str {
    match field {
        GridField::PeriodMs => "give periods to at most 3 decimals of a ms (33.3, not 33.33333)",
        GridField::SpeedsCmS => "give speeds to at most 4 decimals of a cm/s (2.5, not 2.500001)",
        _ => "give shifts to at most 4 decimals of a cm and lags to at most 3 decimals of a ms",
    }
}

/// `e`, met while `doing`, in the command line's words.
pub fn in_cli_words(e: Error, doing: Doing) -> anyhow::Error {
    match grid_words(&e, doing).or_else(|| run_words(&e, doing)) {
        Some(text) => anyhow::Error::msg(text),
        None => e.into(),
    }
}

/// An error about the grid's definition, naming the flag of the list or value it is about
/// (or, on `--resume`, the run.json that gave it).
fn grid_words(e: &Error, doing: Doing) -> Option<String> {
    Some(match e {
        Error::EmptyGrid => {
            "grid: the grid is empty: give at least one mode, shift, lag and seed".into()
        }
        Error::RepeatedGridValue { field, value } => format!(
            "{}: {value} is given twice; give each {} once",
            flag(*field),
            field.noun()
        ),
        Error::SameGridCell { field, first, value, key } => format!(
            "{}: {first} and {value} are one {}: cells are told apart in whole {} ({key} here); give each {} once",
            flag(*field),
            field.noun(),
            field.unit(),
            field.noun()
        ),
        Error::GridValueNotWhole { field, value } => format!(
            "{} {}: not a whole number of {}; {}",
            flag(*field),
            number(*value),
            field.unit(),
            whole_hint(*field)
        ),
        Error::GridValueOutOfRange { field, value, expected } => {
            format!("{} {}: expected {expected}", flag(*field), number(*value))
        }
        Error::GridLagWithStream { lag, with, value } => format!(
            "--lags-ms {} with {} {value}: a lag is the paper's hold on an on-demand camera, and a camera stream's frame latencies replace it; leave --lags-ms out (a stream's grid has lag 0) or give --lags-ms 0{}",
            number(*lag),
            flag(*with),
            if *with == GridField::Latencies { ", and give --period-ms above 0 (latencies are a stream's)" } else { "" }
        ),
        Error::GridStreamOnly { field, value, .. } => format!(
            "{} {value} needs a camera stream, and --period-ms holds 0 (on demand, the default: no frames for it to act on); give --period-ms above 0 only (e.g. 33.3, a 30 Hz camera), or leave {} out",
            flag(*field),
            flag(*field)
        ),
        Error::TooManyEpisodes { size, episodes, max } => format!(
            "--seeds: {size} = {episodes} episodes; a grid may hold at most {max} (lower --seeds or split the grid into several runs)"
        ),
        Error::BadGridCamera { .. } => format!("{doing}: {e}"),
        Error::BadGridCell { field, value, cause } => match doing {
            Doing::Resume(dir) => format!("{doing}: {}: {e}", dir.join(RUN_JSON).display()),
            _ => match &**cause {
                // A camera key's range: the flag stands for the key.
                Error::OutOfRange { key, expected, .. } if key.starts_with("stream.") => {
                    format!("{} {}: expected {expected}", flag(*field), number(*value))
                }
                _ => format!("{} {}: {cause}", flag(*field), number(*value)),
            },
        },
        _ => return None,
    })
}

/// An error about a run directory, its rows or a merge of shards: the options it names as
/// flags, the rest led by what the command was doing.
fn run_words(e: &Error, doing: Doing) -> Option<String> {
    Some(match e {
        Error::RunExists { dir, run } => format!(
            "grid: {} holds another run's results{}; pass --resume {} to complete it or choose another --out (--force would delete that run's episodes.csv, run.json, summaries and figures)",
            dir.display(),
            run.as_ref().map_or(String::new(), |r| format!(" ({r})")),
            dir.display()
        ),
        Error::ResumeMismatch { dir } => format!(
            "--resume {}: the run there has a different config, grid or shard; resume it with the same options",
            dir.display()
        ),
        Error::ResumeVersionMismatch { dir, run, this } => format!(
            "--resume {}: the run there was written by ulag {run}, and this is ulag {this}; its rows and new ones would come from different code, so it is not resumed: finish it with the ulag that started it, or run it again from the start (ulag grid --out {} --force with its options)",
            dir.display(),
            dir.display()
        ),
        Error::ShardIncomplete { dir, status } => format!(
            "merge: {} is not complete (status {status}); finish it with --resume",
            dir.display()
        ),
        Error::NoUniqueDir { stem } => format!(
            "--out: {}-2 … {}-10000 all exist; pass --out DIR",
            stem.display(),
            stem.display()
        ),
        Error::ForeignOutput { path, is_file } => format!(
            "{doing}: {}: not a file ulag wrote ({}), and writing the report would overwrite it; {}",
            path.display(),
            if *is_file { "its content is not ulag's" } else { "it is not a file" },
            match doing {
                Doing::Grid | Doing::Report => "move it away, or pass --force to overwrite it",
                _ => "move it away",
            }
        ),
        Error::NonFiniteValue { .. }
        | Error::ImpossibleValue { .. }
        | Error::SuccessMismatch { .. }
        | Error::EpisodeOutsideRun { .. }
        | Error::ModeOutsideRun { .. }
        | Error::RepeatedEpisode { .. }
        | Error::ConflictingEpisode { .. }
        | Error::MissingEpisodes { .. }
        | Error::NoEpisodes { .. }
        | Error::PartialRow { .. }
        | Error::UnkeyedEpisode { .. }
        | Error::NoShards
        | Error::ShardMismatch { .. }
        | Error::ShardVersionMismatch { .. }
        | Error::MergeTargetExists { .. }
        | Error::EpisodeCountsDiffer { .. }
        | Error::EpisodeMissing { .. }
        | Error::InFile { .. } => format!("{doing}: {e}"),
        _ => return None,
    })
}

/// A library result in the command line's words ([`in_cli_words`]).
pub trait CliWords<T> {
    /// This result, its error met while `doing`.
    fn cli(self, doing: Doing) -> anyhow::Result<T>;
}

impl<T> CliWords<T> for ulag::Result<T> {
    fn cli(self, doing: Doing) -> anyhow::Result<T> {
        self.map_err(|e| in_cli_words(e, doing))
    }
}
