//! Files in and out: PLY clouds, traces and frame dumps.

pub mod dumps;
pub mod ply;
