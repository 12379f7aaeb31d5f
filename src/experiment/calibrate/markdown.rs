//! The calibration as Markdown: the agreement table (per family and split), family e cell by
//! cell, and the document `calibration.md` that holds both.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::agreement::Report;
use super::conveyor::ConveyorComparison;
use super::oracle::EpisodeComparison;
use crate::error::{number, Result};

/// The file name of the calibration document.
pub const DOCUMENT: &str = "calibration.md";

/// The agreement table: per family and split the cases, the outcome agreement and the median
/// and worst push error (mm).
pub fn agreement_markdown(report: &Report) -> String {
    let mut md = String::from(
        "| family | split | cases | outcome agreement | push error median / worst (mm) |\n|---|---|---|---|---|\n",
    );
    for ((family, split), a) in report {
        let push = a.push_median_worst_m().map_or("-".to_string(), |(m, w)| {
            format!("{:.1} / {:.1}", m * 1e3, w * 1e3)
        });
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} % ({}/{}) | {push} |",
            family.name(),
            split.name(),
            a.cases,
            100.0 * a.rate(),
            a.agree,
            a.cases
        );
    }
    md
}

/// The episodes of one cell of family e or f, and their successes.
#[derive(Debug, Clone, Copy, Default)]
struct CellCounts {
    episodes: usize,
    pybullet: usize,
    ulag: usize,
    agree: usize,
}

impl CellCounts {
    /// Count one episode that succeeded in PyBullet or not, and in ulag or not.
    fn add(&mut self, pybullet: bool, ulag: bool) {
        self.episodes += 1;
        self.pybullet += pybullet as usize;
        self.ulag += ulag as usize;
        self.agree += (pybullet == ulag) as usize;
    }

    /// The cell's last four columns: episodes, PyBullet's and ulag's successes, agreements.
    fn columns(&self) -> String {
        format!(
            "{} | {} | {} | {}",
            self.episodes, self.pybullet, self.ulag, self.agree
        )
    }
}

/// Family e cell by cell: per mode, shift and lag the successes of PyBullet and of ulag and
/// the episodes where they agree. Cells are listed by mode name, then shift, then lag.
pub fn oracle_cells_markdown(eps: &[EpisodeComparison]) -> String {
    // Shifts keyed in mm and lags in ms, rounded, so that equal cells meet.
    let mut cells: BTreeMap<(&str, i64, i64), CellCounts> = BTreeMap::new();
    for e in eps {
        let key = (
            e.mode.name(),
            (e.shift_cm * 10.0).round() as i64,
            e.lag_ms.round() as i64,
        );
        cells
            .entry(key)
            .or_default()
            .add(e.pybullet_success, e.ulag_success);
    }
    let mut md = String::from(
        "| mode | shift (cm) | lag (ms) | episodes | PyBullet successes | ulag successes | agree |\n|---|---|---|---|---|---|---|\n",
    );
    for ((mode, shift_mm, lag), c) in &cells {
        let _ = writeln!(
            md,
            "| {mode} | {} | {lag} | {} |",
            *shift_mm as f64 / 10.0,
            c.columns()
        );
    }
    md
}

/// Family f cell by cell: per mode, belt speed, shift and camera latency the successes of
/// PyBullet and of ulag and the episodes where they agree, listed by mode name, then speed,
/// then shift, then latency spec.
pub fn conveyor_cells_markdown(eps: &[ConveyorComparison]) -> String {
    // Speeds keyed in mm/s and shifts in mm, rounded, so that equal cells meet.
    let mut cells: BTreeMap<(&str, i64, i64, &str), CellCounts> = BTreeMap::new();
    for e in eps {
        let key = (
            e.mode.name(),
            (e.speed_cm_s * 10.0).round() as i64,
            (e.shift_cm * 10.0).round() as i64,
            e.latency.as_str(),
        );
        cells
            .entry(key)
            .or_default()
            .add(e.pybullet_success, e.ulag_success);
    }
    let mut md = String::from(
        "| mode | speed (cm/s) | shift (cm) | latency | episodes | PyBullet successes | ulag successes | agree |\n|---|---|---|---|---|---|---|---|\n",
    );
    for ((mode, speed, shift, latency), c) in &cells {
        let _ = writeln!(
            md,
            "| {mode} | {} | {} | {latency} | {} |",
            *speed as f64 / 10.0,
            *shift as f64 / 10.0,
            c.columns()
        );
    }
    md.push_str(&not_as_replayed_note(eps));
    md
}

/// Where ulag ends some episodes otherwise than the episodes whose goals the harness replayed
/// (a table made by another ulag or config), a line saying how many and what to do; else
/// nothing.
fn not_as_replayed_note(eps: &[ConveyorComparison]) -> String {
    let off: Vec<&ConveyorComparison> = eps.iter().filter(|e| !e.as_replayed()).collect();
    let Some(first) = off.first() else {
        return String::new();
    };
    format!(
        "\n{} of {} episodes end otherwise in this ulag than the episodes whose goals the harness replayed (its ulag_outcome column; the first: {} at shift {} cm, {} cm/s, seed {}, `{}` here, `{}` there): the table was made by another ulag or config, so their agreement compares different episodes; write the table again (README, \"Fidelity\").\n",
        off.len(),
        eps.len(),
        first.mode,
        number(first.shift_cm),
        number(first.speed_cm_s),
        first.seed,
        first.ulag_outcome.name(),
        first.replayed_outcome.name()
    )
}

/// The agreement table, then, where family e ran, its cells, and where family f ran, its
/// cells.
pub fn summary_markdown(
    report: &Report,
    eps: &[EpisodeComparison],
    conveyed: &[ConveyorComparison],
) -> String {
    let mut md = agreement_markdown(report);
    if !eps.is_empty() {
        md.push_str("\nShift×Lag episodes under oracle perception (family e), cell by cell:\n\n");
        md.push_str(&oracle_cells_markdown(eps));
    }
    if !conveyed.is_empty() {
        md.push_str("\nConveyor episodes replayed from ulag's goals (family f), cell by cell:\n\n");
        md.push_str(&conveyor_cells_markdown(conveyed));
    }
    md
}

/// The calibration document: a title, which tables were compared (`tables`, as given) and
/// how, then [`summary_markdown`].
pub fn document_markdown(
    tables: &Path,
    report: &Report,
    eps: &[EpisodeComparison],
    conveyed: &[ConveyorComparison],
) -> String {
    format!(
        "# ulag's contact model against PyBullet (panda-gym's scene)\n\nTables: `{}`. Families a (grasp at an offset; `grasp_depth`: its other grasp depths), b (open descent), c (sweeps at 0.3 m/s), d (closing on a stale grasp, then the re-aimed grasp) and e (the Shift×Lag episode of `none` and `nearest` under oracle perception) and f (conveyor episodes of `nearest` and `uar-pf-cv`, PyBullet replaying ulag's servo setpoints); `fit` cases are yaw 0° of a and b, `held_out` the rest.\n\n{}",
        tables.display(),
        summary_markdown(report, eps, conveyed)
    )
}

/// Write [`document_markdown`] as [`DOCUMENT`] into the directory `dir`, whole or not at
/// all (a temporary file beside it, then renamed); returns its path.
pub fn write_document(
    dir: &Path,
    tables: &Path,
    report: &Report,
    eps: &[EpisodeComparison],
    conveyed: &[ConveyorComparison],
) -> Result<PathBuf> {
    let path = dir.join(DOCUMENT);
    let md = document_markdown(tables, report, eps, conveyed);
    crate::io::write_atomic(&path, md.as_bytes())?;
    Ok(path)
}
