//! `ulag calibrate`: ulag's contact model against the PyBullet calibration tables.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use ulag::experiment::calibrate::{
    add_oracle_agreement, agreement, compare_cases, compare_oracle_episodes, summary_markdown,
    write_cases, write_document, CaseComparison, EpisodeComparison, Report,
};

use super::args::ConfigArgs;

#[derive(clap::Args)]
pub struct CalibrateCmd {
    /// The harness's tables (calibration/harness.py writes them).
    #[arg(long, value_name = "DIR", default_value = "assets/calibration")]
    tables: PathBuf,
    /// Also write calibration.md and the figures (calibration_grasp_maps, _descent_maps,
    /// _sweep_pushes; PNG and SVG) into DIR.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write every compared case of families a–d (PyBullet's and ulag's outcome, push) to
    /// FILE.csv.
    #[arg(long, value_name = "FILE")]
    cases: Option<PathBuf>,
    #[command(flatten)]
    cfg: ConfigArgs,
}

impl CalibrateCmd {
    pub fn run(self) -> Result<()> {
        let cfg = self.cfg.build()?;
        cfg.validate()?;
        let tables = || format!("--tables {}", self.tables.display());
        let cases = compare_cases(&cfg, &self.tables).with_context(tables)?;
        let episodes = compare_oracle_episodes(&cfg, &self.tables).with_context(tables)?;
        let mut report = agreement(&cases);
        add_oracle_agreement(&mut report, &episodes);
        print!("{}", summary_markdown(&report, &episodes));
        if let Some(path) = &self.cases {
            write_cases(path, &cases).with_context(|| format!("--cases {}", path.display()))?;
        }
        if let Some(dir) = &self.out {
            self.write_out(dir, &cases, &report, &episodes)
                .with_context(|| format!("--out {}", dir.display()))?;
        }
        Ok(())
    }

    /// calibration.md and the figures into `dir`.
    fn write_out(
        &self,
        dir: &Path,
        cases: &[CaseComparison],
        report: &Report,
        episodes: &[EpisodeComparison],
    ) -> Result<()> {
        std::fs::create_dir_all(dir)?;
        write_document(dir, &self.tables, report, episodes)?;
        draw_figures(dir, cases)
    }
}

#[cfg(feature = "figures")]
fn draw_figures(dir: &Path, cases: &[CaseComparison]) -> Result<()> {
    Ok(ulag::experiment::calibrate::write_figures(dir, cases)?)
}

#[cfg(not(feature = "figures"))]
fn draw_figures(dir: &Path, _cases: &[CaseComparison]) -> Result<()> {
    note!(
        "{}: calibration figures not drawn (this ulag was built without the `figures` feature)",
        dir.display()
    );
    Ok(())
}
