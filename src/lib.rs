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
pub mod batch;
pub mod bench;
pub mod camera;
pub mod compare;
pub mod config;
pub mod contact;
pub mod error;
pub mod fastmath;
pub mod figures;
pub mod grid;
pub mod icp;
pub mod io;
pub mod kinematics;
pub mod outcome;
pub mod pf;
pub mod pipeline;
pub mod ply;
pub mod proxy;
pub mod raycast;
pub mod report;
pub mod retarget;
pub mod rng;
pub mod scene;
pub mod sensor;
pub mod stats;

pub use batch::{EpisodeOutput, EpisodeRecord, EpisodeSpec, Model};
pub use config::Config;
pub use error::{Error, Result};
pub use outcome::Outcome;
pub use pipeline::{run_batch, run_batch_streaming, RunOptions};
pub use retarget::Mode;

/// Run one episode on the CPU reference backend.
pub fn run_episode(model: &Model, spec: EpisodeSpec, opts: &RunOptions) -> Result<EpisodeOutput> {
    let (mut out, _) = run_batch(model, &backend::CpuBackend, &[spec], opts)?;
    Ok(out.remove(0))
}
