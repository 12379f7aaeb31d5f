//! `ulag config`: print the resolved configuration.

use anyhow::Result;

use super::args::ConfigArgs;

#[derive(clap::Args)]
pub struct ConfigCmd {
    #[command(flatten)]
    cfg: ConfigArgs,
}

impl ConfigCmd {
    pub fn run(self) -> Result<()> {
        print!("{}", self.cfg.build()?.to_toml());
        Ok(())
    }
}
