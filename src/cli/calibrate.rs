//! `ulag calibrate`: ulag's contact model against the PyBullet calibration tables.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use ulag::experiment::calibrate::{
    add_conveyor_agreement, add_oracle_agreement, agreement, compare_cases,
    compare_conveyor_episodes, compare_oracle_episodes, summary_markdown, write_cases,
    write_document, CaseComparison, ConveyorComparison, EpisodeComparison, Report, CONVEYOR_CSV,
    DESCENT_CSV, GRASP_CSV, ORACLE_EPISODES_CSV, STALE_CSV, SWEEP_CSV,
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
    /// _sweep_pushes; PNG and SVG) into DIR (created if absent).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write every compared case of families a–d (PyBullet's and ulag's outcome, push) to
    /// FILE.csv (its folder must exist).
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
        if let Some(path) = &self.cases {
            check_cases_file(path, &tables.dir)?;
        }
        if let Some(dir) = &self.out {
            check_out_dir(dir)?;
        }
        let cases = compare_cases(&cfg, &tables.dir).with_context(|| tables.flag())?;
        let episodes = compare_oracle_episodes(&cfg, &tables.dir).with_context(|| tables.flag())?;
        let mut report = agreement(&cases);
        add_oracle_agreement(&mut report, &episodes);
        let conveyed =
            compare_conveyor_episodes(&cfg, &tables.dir).with_context(|| tables.flag())?;
        add_conveyor_agreement(&mut report, &conveyed);
        print!("{}", summary_markdown(&report, &episodes, &conveyed));
        if let Some(path) = &self.cases {
            write_cases(path, &cases).with_context(|| format!("--cases {}", path.display()))?;
        }
        if let Some(dir) = &self.out {
            let families = Families {
                cases: &cases,
                episodes: &episodes,
                conveyed: &conveyed,
            };
            write_out(dir, &tables.name, &report, &families)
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
fn write_out(dir: &Path, tables: &Path, report: &Report, f: &Families<'_>) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_document(dir, tables, report, f.episodes, f.conveyed)?;
    draw_figures(dir, f.cases)
}

/// What each family's comparison gave: families a–d case by case, e's and f's episodes.
struct Families<'a> {
    cases: &'a [CaseComparison],
    episodes: &'a [EpisodeComparison],
    conveyed: &'a [ConveyorComparison],
}

/// Refuse, before any case runs, an --out that cannot be the directory the files go in: a
/// file, a path under a file, or a directory that cannot be written into. Nothing is created
/// until the files are written.
fn check_out_dir(dir: &Path) -> Result<()> {
    let existing = dir
        .ancestors()
        .map(|a| {
            if a.as_os_str().is_empty() {
                Path::new(".")
            } else {
                a
            }
        })
        .find(|a| a.symlink_metadata().is_ok())
        .unwrap_or(Path::new("."));
    if !existing.is_dir() {
        let what = if existing == dir {
            "it is not a directory".to_string()
        } else {
            format!("{} is not a directory", existing.display())
        };
        bail!(
            "--out {}: {what}: --out names a directory (created if absent) for calibration.md and the figures",
            dir.display()
        );
    }
    probe_writable(existing).with_context(|| format!("--out {}", dir.display()))
}

/// Refuse, before any case runs, a --cases that cannot be written: a directory, a file in a
/// folder that does not exist or cannot be written into, or one of the tables being read.
fn check_cases_file(path: &Path, tables: &Path) -> Result<()> {
    let flag = || format!("--cases {}", path.display());
    if path.is_dir() {
        bail!(
            "{}: is a directory: --cases names the CSV file to write",
            flag()
        );
    }
    let folder = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !folder.is_dir() {
        bail!(
            "{}: {} is not a directory (--cases writes a file into an existing folder)",
            flag(),
            folder.display()
        );
    }
    let same = |a: &Path, b: &Path| {
        a.canonicalize()
            .ok()
            .is_some_and(|a| b.canonicalize().ok() == Some(a))
    };
    let read = [
        GRASP_CSV,
        DESCENT_CSV,
        SWEEP_CSV,
        STALE_CSV,
        ORACLE_EPISODES_CSV,
        CONVEYOR_CSV,
    ];
    if let Some(t) = read.iter().map(|t| tables.join(t)).find(|t| same(path, t)) {
        bail!(
            "{}: is {}, a table this comparison reads: name another file",
            flag(),
            t.display()
        );
    }
    probe_writable(folder).with_context(flag)
}

/// Whether a file can be created in `dir`: one is, and removed at once.
fn probe_writable(dir: &Path) -> Result<()> {
    let probe = dir.join(format!(".ulag-calibrate-{}.probe", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .with_context(|| format!("cannot write into {}", dir.display()))?;
    std::fs::remove_file(&probe).with_context(|| format!("removing {}", probe.display()))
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
