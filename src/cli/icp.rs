//! `ulag icp`: register two PLY clouds with the project's point-to-point ICP.

use std::path::PathBuf;

use anyhow::{bail, Result};
use ulag::perception::icp::IcpParams;

#[derive(clap::Args)]
pub struct IcpCmd {
    /// Source cloud (PLY: ASCII or binary little-endian, float x y z; LF or CRLF line ends).
    source: PathBuf,
    /// Target cloud.
    target: PathBuf,
    #[command(flatten)]
    icp: IcpOptions,
}

/// The registration options of `ulag icp` and `ulag bench icp`.
#[derive(clap::Args)]
pub struct IcpOptions {
    /// Maximum correspondence distance (m).
    #[arg(long, default_value_t = 0.03)]
    max_dist: f64,
    /// Iteration cap (1..=30).
    #[arg(long, default_value_t = 30)]
    max_iter: u32,
}

impl IcpOptions {
    /// The checked options as ICP parameters, with Open3D's convergence tolerance (the
    /// grid's default `icp.tolerance`).
    pub fn params(&self) -> Result<IcpParams> {
        let max_dist = self.max_dist;
        if !(max_dist.is_finite() && max_dist > 0.0) {
            bail!("--max-dist {max_dist}: expected a positive distance in metres");
        }
        if !(1..=30).contains(&self.max_iter) {
            bail!("--max-iter {}: expected 1 ..= 30", self.max_iter);
        }
        Ok(IcpParams {
            max_dist,
            max_iters: self.max_iter,
            ..IcpParams::from_config(&ulag::Config::default().icp)
        })
    }
}

impl IcpCmd {
    pub fn run(self) -> Result<()> {
        let params = self.icp.params()?;
        let src = ulag::io::ply::read_points(&self.source)?;
        let tgt = ulag::io::ply::read_points(&self.target)?;
        let r = ulag::perception::icp::register(&ulag::backend::CpuBackend, src, tgt, params)?;
        println!("{}", serde_json::to_string_pretty(&r)?);
        Ok(())
    }
}
