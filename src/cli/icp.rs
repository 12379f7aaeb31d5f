//! `ulag icp`: register two PLY clouds with the project's point-to-point ICP.

use std::path::PathBuf;

use anyhow::{bail, Result};

#[derive(clap::Args)]
pub struct IcpCmd {
    /// Source cloud (PLY: ASCII or binary little-endian, float x y z; LF or CRLF line ends).
    source: PathBuf,
    /// Target cloud.
    target: PathBuf,
    /// Maximum correspondence distance (m).
    #[arg(long, default_value_t = 0.03)]
    max_dist: f64,
    /// Iteration cap (1..=30).
    #[arg(long, default_value_t = 30)]
    max_iter: u32,
}

impl IcpCmd {
    pub fn run(self) -> Result<()> {
        let max_dist = self.max_dist;
        if !(max_dist.is_finite() && max_dist > 0.0) {
            bail!("--max-dist {max_dist}: expected a positive distance in metres");
        }
        if !(1..=30).contains(&self.max_iter) {
            bail!("--max-iter {}: expected 1 ..= 30", self.max_iter);
        }
        let src = ulag::io::ply::read_points(&self.source)?;
        let tgt = ulag::io::ply::read_points(&self.target)?;
        // Open3D's convergence tolerance, as the grid's default `icp.tolerance`.
        let params = ulag::perception::icp::IcpParams {
            max_dist,
            max_iters: self.max_iter,
            ..ulag::perception::icp::IcpParams::from_config(&ulag::Config::default().icp)
        };
        let r = ulag::perception::icp::register(&ulag::backend::CpuBackend, src, tgt, params)?;
        println!("{}", serde_json::to_string_pretty(&r)?);
        Ok(())
    }
}
