//! `ulag calibrate`: ulag's contact model against the PyBullet calibration tables.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use ulag::experiment::calibrate::{
    add_oracle_agreement, agreement, compare_cases, compare_oracle_episodes, summary_markdown,
    write_cases, write_document, CaseComparison, EpisodeComparison, Report,
};

use super::args::ConfigArgs;

/// The tables committed with ulag's source, found from the crate's directory as it was when
/// this binary was built, so that the default works from any working directory.
const COMMITTED_TABLES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/calibration");
/// The committed tables' path in the repository: how `calibration.md` names them.
const COMMITTED_NAME: &str = "assets/calibration";

const TABLES_HELP: &str = concat!(
    "The harness's tables (calibration/harness.py writes them) [default: the tables committed with ulag's source, ",
    env!("CARGO_MANIFEST_DIR"),
    "/assets/calibration, whatever the working directory; a ulag installed without that source tree needs --tables: the assets/calibration folder of a ulag checkout]"
);

#[derive(clap::Args)]
pub struct CalibrateCmd {
    #[arg(long, value_name = "DIR", help = TABLES_HELP)]
    tables: Option<PathBuf>,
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

/// The tables a comparison reads: where they are, and how the document names them.
struct Tables {
    dir: PathBuf,
    name: PathBuf,
    /// Given with --tables (else the committed tables).
    given: bool,
}

impl Tables {
    /// What an error about the tables is about.
    fn flag(&self) -> String {
        if self.given {
            format!("--tables {}", self.dir.display())
        } else {
            format!(
                "the committed tables (the default --tables) {}",
                self.dir.display()
            )
        }
    }
}

impl CalibrateCmd {
    pub fn run(self) -> Result<()> {
        let cfg = self.cfg.build()?;
        cfg.validate()?;
        let tables = self.tables()?;
        let cases = compare_cases(&cfg, &tables.dir).with_context(|| tables.flag())?;
        let episodes = compare_oracle_episodes(&cfg, &tables.dir).with_context(|| tables.flag())?;
        let mut report = agreement(&cases);
        add_oracle_agreement(&mut report, &episodes);
        print!("{}", summary_markdown(&report, &episodes));
        if let Some(path) = &self.cases {
            write_cases(path, &cases).with_context(|| format!("--cases {}", path.display()))?;
        }
        if let Some(dir) = &self.out {
            write_out(dir, &tables.name, &cases, &report, &episodes)
                .with_context(|| format!("--out {}", dir.display()))?;
        }
        Ok(())
    }

    /// The tables of --tables, or else the committed ones where this binary was built from.
    fn tables(&self) -> Result<Tables> {
        if let Some(dir) = &self.tables {
            return Ok(Tables {
                dir: dir.clone(),
                name: dir.clone(),
                given: true,
            });
        }
        let dir = PathBuf::from(COMMITTED_TABLES);
        if !dir.is_dir() {
            bail!(
                "ulag's committed calibration tables are not at {COMMITTED_TABLES}, the source tree this ulag was built from (an installed ulag whose source tree has moved or gone): pass --tables DIR, the assets/calibration folder of a ulag checkout or the folder `calibration/harness.py --out` wrote"
            );
        }
        Ok(Tables {
            dir,
            name: PathBuf::from(COMMITTED_NAME),
            given: false,
        })
    }
}

/// calibration.md (naming the tables `tables`) and the figures into `dir`.
fn write_out(
    dir: &Path,
    tables: &Path,
    cases: &[CaseComparison],
    report: &Report,
    episodes: &[EpisodeComparison],
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_document(dir, tables, report, episodes)?;
    draw_figures(dir, cases)
}

#[cfg(feature = "figures")]
fn draw_figures(dir: &Path, cases: &[CaseComparison]) -> Result<()> {
    Ok(ulag::experiment::calibrate::write_figures(dir, cases)?)
}

#[cfg(not(feature = "figures"))]
fn draw_figures(dir: &Path, _cases: &[CaseComparison]) -> Result<()> {
    eprintln!(
        "{}: calibration figures not drawn (this ulag was built without the `figures` feature)",
        dir.display()
    );
    Ok(())
}
