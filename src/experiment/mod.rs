//! Experiments over many episodes: the Shift×Lag grid and its run directory, summaries with
//! Wilson intervals, figures, run comparison and the speed benchmarks.
//!
//! Imports go one way: `grid` → `run_dir`, `outputs`; `outputs` → `report`, `figures`;
//! `figures` → `report`; `compare` → `run_dir`. The episode record itself is
//! [`crate::pipeline::EpisodeRecord`].

pub mod bench;
pub mod calibrate;
pub mod compare;
pub mod figures;
pub mod grid;
pub mod outputs;
pub mod report;
pub mod run_dir;
pub mod stats;
