//! `ulag calibrate`: ulag's contact model against the PyBullet calibration tables.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};

use ulag::experiment::calibrate::{
    add_oracle_agreement, agreement, compare_cases, compare_oracle_episodes, oracle_cells_markdown,
    Report,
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

/// The agreement table as Markdown.
fn markdown(report: &Report) -> String {
    let mut md = String::from(
        "| family | split | cases | outcome agreement | push error median / worst (mm) |\n|---|---|---|---|---|\n",
    );
    for ((family, split), a) in report {
        let push = a.push_median_worst_m().map_or("-".to_string(), |(m, w)| {
            format!("{:.1} / {:.1}", m * 1e3, w * 1e3)
        });
        let _ = writeln!(
            md,
            "| {family} | {split} | {} | {:.1} % ({}/{}) | {push} |",
            a.cases,
            100.0 * a.rate(),
            a.agree,
            a.cases
        );
    }
    md
}

impl CalibrateCmd {
    pub fn run(self) -> Result<()> {
        let cfg = self.cfg.build()?;
        cfg.validate()?;
        let cases = compare_cases(&cfg, &self.tables)
            .with_context(|| format!("--tables {}", self.tables.display()))?;
        let episodes = compare_oracle_episodes(&cfg, &self.tables)
            .with_context(|| format!("--tables {}", self.tables.display()))?;
        let mut report = agreement(&cases);
        add_oracle_agreement(&mut report, &episodes);
        let md = markdown(&report);
        print!("{md}");
        let cells = if episodes.is_empty() {
            String::new()
        } else {
            format!(
                "\nShift×Lag episodes under oracle perception (family e), cell by cell:\n\n{}",
                oracle_cells_markdown(&episodes)
            )
        };
        print!("{cells}");
        if let Some(path) = &self.cases {
            let mut w = csv::Writer::from_path(path)
                .with_context(|| format!("--cases {}", path.display()))?;
            for c in &cases {
                w.serialize(c)?;
            }
            w.flush()?;
        }
        if let Some(dir) = &self.out {
            std::fs::create_dir_all(dir).with_context(|| format!("--out {}", dir.display()))?;
            let text = format!(
                "# ulag's contact model against PyBullet (panda-gym's scene)\n\nTables: `{}`. Families a (grasp at an offset; `grasp_depth`: its other grasp depths), b (open descent), c (sweeps at 0.3 m/s), d (closing on a stale grasp, then the re-aimed grasp) and e (the Shift×Lag episode of `none` and `nearest` under oracle perception); `fit` cases are yaw 0° of a and b, `held_out` the rest.\n\n{md}{cells}",
                self.tables.display()
            );
            let p = dir.join("calibration.md");
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
            ulag::experiment::figures::write_calibration(dir, &cases)?;
        }
        Ok(())
    }
}
