//! Experiments over many episodes: the Shift×Lag grid, its run directory, summaries with
//! Wilson intervals, figures, run comparison and the speed benchmarks.
//!
//! A grid run reads as its modules in order: [`grid::spec`] (what the grid runs, checked,
//! and its plan) → [`grid`] (running it, resuming it, merging shards) → [`run_dir`] (the
//! run directory's `run.json` and `episodes.csv`, its rows placed into the plan by their
//! [`key`], its lock) → [`outputs`] (the summaries of [`report`] and, with the `figures`
//! feature, the figures). Imports go one way along that line; `run_dir` uses only
//! [`grid::spec`] of the grid, and `compare` reads a run directory's rows. The episode
//! record itself is [`crate::pipeline::EpisodeRecord`]. Beside that line: [`calibrate`] (the
//! contact model against the PyBullet tables; its figures share the drawing helpers of
//! `figures`) and [`bench`](mod@bench) (speed measurements).

pub mod bench;
pub mod calibrate;
pub mod compare;
#[cfg(feature = "figures")]
pub mod figures;
pub mod grid;
pub mod key;
pub mod outputs;
pub mod replay;
pub mod report;
pub mod run_dir;
pub mod stats;
