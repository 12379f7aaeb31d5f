//! `ulag report` and `ulag merge`: summaries and figures of a run directory, and the merge of
//! shard runs into one.

use std::path::PathBuf;

use anyhow::Result;

use ulag::experiment::{grid, outputs, report, run_dir};

#[derive(clap::Args)]
pub struct ReportCmd {
    dir: PathBuf,
}

impl ReportCmd {
    /// Check `DIR/episodes.csv` against `DIR/run.json` (refusing, with the summaries left as
    /// they were, on any bad row), then rewrite the summaries and figures.
    pub fn run(self) -> Result<()> {
        let dir = self.dir;
        // Hold the run's lock: a grid still writing DIR (or a --force replacing it) refuses
        // this report instead of racing it.
        let _lock = if dir.is_dir() {
            Some(run_dir::RunLock::acquire(&dir)?)
        } else {
            None
        };
        let (info, placed, cut) = run_dir::read_checked(&dir, "report")?;
        if cut {
            eprintln!(
                "warning: {} ends with a partial row (an interrupted run); it is left out",
                dir.join(run_dir::EPISODES_CSV).display()
            );
        }
        if info.status != run_dir::RunStatus::Complete {
            eprintln!(
                "warning: the run in {} is {} ({} of {} episodes); the report covers those",
                dir.display(),
                info.status,
                placed.rows.len(),
                info.episodes_planned
            );
        }
        let summary = outputs::write_report(&dir, &placed.rows)?;
        eprintln!("{} episodes -> {}", placed.rows.len(), dir.display());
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
        let summary = outputs::write_report(&self.out, &res.rows)?;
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
    print!("{}", report::overall_table(s));
}
