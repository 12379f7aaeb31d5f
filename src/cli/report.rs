//! `ulag report` and `ulag merge`: summaries and figures of a run directory, and the merge of
//! shard runs into one.

use std::path::PathBuf;

use anyhow::Result;

use ulag::experiment::outputs::{self, Figures};
use ulag::experiment::{grid, report, run_dir};

use super::errors::{CliWords, Doing};

#[derive(clap::Args)]
pub struct ReportCmd {
    dir: PathBuf,
    /// Overwrite files at the outputs' paths that ulag did not write (a summary.md of your
    /// own); without it the report refuses them and writes nothing.
    #[arg(long)]
    force: bool,
}

impl ReportCmd {
    /// Check `DIR/episodes.csv` against `DIR/run.json` (refusing, with the summaries left as
    /// they were, on any bad row) and that every output there is ulag's (unless `--force`),
    /// then rewrite the summaries and figures.
    pub fn run(self) -> Result<()> {
        let dir = self.dir;
        // Hold the run's lock: a grid still writing DIR (or a --force replacing it) refuses
        // this report instead of racing it.
        let _lock = if dir.is_dir() {
            Some(run_dir::RunLock::acquire(&dir)?)
        } else {
            None
        };
        if !self.force {
            outputs::check_outputs_are_ulags(&dir).cli(Doing::Report)?;
        }
        let run = run_dir::read_checked(&dir).cli(Doing::Report)?;
        if run.cut {
            note!(
                "warning: {} ends with a partial row (an interrupted run); it is left out",
                dir.join(run_dir::EPISODES_CSV).display()
            );
        }
        let rows = &run.placed.rows;
        if run.info.status != run_dir::RunStatus::Complete {
            note!(
                "warning: the run in {} is {} ({} of {} episodes); the report covers those",
                dir.display(),
                run.info.status,
                rows.len(),
                run.info.episodes_planned
            );
        }
        let report = outputs::write_report(&dir, rows)?;
        note!("{} episodes -> {}", rows.len(), dir.display());
        print_report(&report);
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
        outputs::check_outputs_are_ulags(&self.out).cli(Doing::Merge)?;
        let res = grid::merge(&self.dirs, &self.out).cli(Doing::Merge)?;
        let report = outputs::write_report(&self.out, &res.rows)?;
        note!(
            "merged {} episodes from {} shards -> {}",
            res.rows.len(),
            self.dirs.len(),
            self.out.display()
        );
        print_report(&report);
        Ok(())
    }
}

/// Say (on stderr) if the figures were not drawn, and print the per-mode overall table.
pub fn print_report(r: &outputs::Report) {
    if r.figures == Figures::NotBuilt {
        note!("note: no figures drawn: this ulag was built without its `figures` feature");
    }
    print!("{}", report::overall_table(&r.summary));
}
