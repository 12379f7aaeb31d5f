//! `ulag report` and `ulag merge`: summaries and figures of a run directory, and the merge of
//! shard runs into one.

use std::path::PathBuf;

use anyhow::Result;

use ulag::experiment::{grid, report};

#[derive(clap::Args)]
pub struct ReportCmd {
    dir: PathBuf,
}

impl ReportCmd {
    pub fn run(self) -> Result<()> {
        let dir = self.dir;
        let (rows, cut) = grid::read_rows(&dir.join("episodes.csv"))?;
        if cut {
            eprintln!(
                "warning: {} ends with a partial row (an interrupted run); it is left out",
                dir.join("episodes.csv").display()
            );
        }
        let summary = report::write_report(&dir, &rows)?;
        eprintln!("{} episodes -> {}", rows.len(), dir.display());
        print_overall(&summary);
        Ok(())
    }
}

#[derive(clap::Args)]
pub struct MergeCmd {
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

impl MergeCmd {
    pub fn run(self) -> Result<()> {
        let res = grid::merge(&self.dirs, &self.out)?;
        let summary = report::write_report(&self.out, &res.rows)?;
        eprintln!(
            "merged {} episodes from {} shards -> {}",
            res.rows.len(),
            self.dirs.len(),
            self.out.display()
        );
        print_overall(&summary);
        Ok(())
    }
}

/// Print the per-mode overall table.
pub fn print_overall(s: &report::Summary) {
    println!(
        "{:<9} {:>6} {:>9} {:>8} {:>17} {:>16} {:>10}",
        "mode", "n", "successes", "rate", "95% CI", "latency (ms)", "travel (m)"
    );
    for r in &s.overall {
        println!(
            "{:<9} {:>6} {:>9} {:>8.3} {:>17} {:>16} {:>10.3}",
            r.mode,
            r.n,
            r.successes,
            r.success_rate,
            format!("[{:.3}, {:.3}]", r.ci_low, r.ci_high),
            format!("{:.1} ± {:.1}", r.latency_mean_ms, r.latency_std_ms),
            r.ee_travel_mean_m
        );
    }
}
