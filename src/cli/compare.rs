//! `ulag compare`: column-by-column agreement of two runs.

use std::path::PathBuf;

use anyhow::{bail, Result};

use super::errors::{CliWords, Doing};

#[derive(clap::Args)]
pub struct CompareCmd {
    a: PathBuf,
    b: PathBuf,
    /// Largest relative difference allowed in float columns (others must be equal).
    #[arg(long, default_value_t = ulag::experiment::compare::DEFAULT_REL_TOL)]
    rel_tol: f64,
}

impl CompareCmd {
    pub fn run(self) -> Result<()> {
        let rel_tol = self.rel_tol;
        if !(rel_tol.is_finite() && rel_tol >= 0.0) {
            bail!("--rel-tol {rel_tol}: expected a non-negative number");
        }
        let cmp =
            ulag::experiment::compare::compare(&self.a, &self.b, rel_tol).cli(Doing::Compare)?;
        println!(
            "{:<22} {:>9} {:>11} {:>13}",
            "column", "compared", "mismatches", "max rel diff"
        );
        for c in &cmp.columns {
            println!(
                "{:<22} {:>9} {:>11} {:>13.3e}",
                c.column, c.compared, c.mismatches, c.max_rel_diff
            );
        }
        for (dir, only) in [(&self.a, &cmp.only_in_a), (&self.b, &cmp.only_in_b)] {
            if !only.is_empty() {
                println!(
                    "only in {} (not compared): {}",
                    dir.display(),
                    only.join(", ")
                );
            }
        }
        let bad = cmp.mismatches();
        println!(
            "({} is measured and not compared)",
            ulag::experiment::compare::MEASURED
        );
        if bad > 0 {
            bail!("{bad} values disagree past --rel-tol {rel_tol}");
        }
        if cmp.only_in_a.is_empty() && cmp.only_in_b.is_empty() {
            println!("the runs agree");
        } else {
            println!("the runs agree on every column both have");
        }
        Ok(())
    }
}
