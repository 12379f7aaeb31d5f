//! Experiments over many episodes: the Shift×Lag grid and its run directory, summaries with
//! Wilson intervals, figures, run comparison and the speed benchmarks.

pub mod bench;
pub mod compare;
pub mod figures;
pub mod grid;
pub mod report;
pub mod stats;
