//! # ulag
//!
//! A batched reproduction of the Shift×Lag benchmark of "U-LAG: Uncertainty-Aware,
//! Lag-Adaptive Goal Retargeting for Robotic Manipulation": a fixed Franka Panda picks a
//! 4 cm cube top-down with an unchanged 100 Hz Cartesian servo, seen by a fixed pinhole
//! depth camera; at the approach trigger the cube jumps by r, the robot executes stale
//! goals for L ms, and one retargeter re-aims the pre-grasp, grasp and post-lift goals.
//!
//! Frames and units everywhere: world frame z up, table top at z = 0, metres, radians;
//! camera frame x right, y down, z forward (OpenCV). Episodes run as a batch through the
//! stage pipeline of [`pipeline`]; the heavy stages sit behind [`backend::Backend`].

pub mod backend;
pub mod config;
pub mod error;
pub mod experiment;
pub mod io;
pub mod perception;
pub mod pipeline;
pub mod retarget;
pub mod sim;

pub use config::Config;
pub use error::{Error, Result};
pub use pipeline::outcome::Outcome;
pub use pipeline::{
    run_batch, run_batch_streaming, EpisodeOutput, EpisodeRecord, EpisodeSpec, Model, RunOptions,
};
pub use retarget::Mode;

/// Run one episode on the CPU backend ([`backend::CpuBackend`]: rayon and k-d trees, held
/// to [`backend::ReferenceBackend`], the stages' definition, by the parity suite).
pub fn run_episode(model: &Model, spec: EpisodeSpec, opts: &RunOptions) -> Result<EpisodeOutput> {
    let (mut out, _) = run_batch(model, &backend::CpuBackend, &[spec], opts)?;
    Ok(out.remove(0))
}
