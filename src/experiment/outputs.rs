//! The report files of a run directory: writing every summary ([`crate::experiment::report`])
//! and figure ([`crate::experiment::figures`]) of its rows, and removing exactly those files.

use std::path::Path;

use crate::error::{Error, Result};
use crate::experiment::figures;
use crate::experiment::report::{
    summarize, summary_markdown, write_paired_csv, write_summary_csv, Summary,
};
use crate::pipeline::EpisodeRecord;

/// The summary files [`write_report`] writes into a run directory.
pub const SUMMARY_FILES: [&str; 3] = ["summary.csv", "summary.md", "paired.csv"];
/// The folder of the figures, and the files [`figures::write_all`] writes into it.
pub const FIGURES_DIR: &str = "figures";
pub const FIGURE_FILES: [&str; 8] = [
    "fig2_success_heatmap.png",
    "fig2_success_heatmap.svg",
    "fig3_latency.png",
    "fig3_latency.svg",
    "success_vs_shift.png",
    "success_vs_shift.svg",
    "failure_breakdown.png",
    "failure_breakdown.svg",
];

/// Remove a previous report's files from `dir`: the summaries and the figure files ulag
/// writes, and `figures/` itself only if that leaves it empty. A user's other files stay.
pub fn remove_outputs(dir: &Path) -> Result<()> {
    let figs = dir.join(FIGURES_DIR);
    let files = SUMMARY_FILES
        .iter()
        .map(|f| dir.join(f))
        .chain(FIGURE_FILES.iter().map(|f| figs.join(f)));
    for p in files {
        if p.is_file() {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    let empty = std::fs::read_dir(&figs).is_ok_and(|mut d| d.next().is_none());
    if empty {
        std::fs::remove_dir(&figs).map_err(|e| Error::io(&figs, e))?;
    }
    Ok(())
}

/// Write every summary and figure of `rows` into `dir`.
pub fn write_report(dir: &Path, rows: &[EpisodeRecord]) -> Result<Summary> {
    let s = summarize(rows);
    write_summary_csv(&dir.join("summary.csv"), &s)?;
    write_paired_csv(&dir.join("paired.csv"), &s)?;
    let md = dir.join("summary.md");
    std::fs::write(&md, summary_markdown(&s)).map_err(|e| Error::io(&md, e))?;
    let figs = dir.join(FIGURES_DIR);
    std::fs::create_dir_all(&figs).map_err(|e| Error::io(&figs, e))?;
    figures::write_all(&figs, rows, &s)?;
    Ok(s)
}
