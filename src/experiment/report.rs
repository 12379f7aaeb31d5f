//! Summaries of a run's `episodes.csv`: per-cell and per-mode success with Wilson 95 %
//! intervals, latency, EE travel and outcome counts (`summary.csv`, `summary.md`), the paired
//! exact McNemar comparison of `uar-pf` against every other mode (`paired.csv`), and the
//! table a finished run prints. Everything here is a function of the CSV alone, so a run's
//! report can be written again from its `episodes.csv` at any time.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::stats::{mcnemar_exact, mean_std, wilson, Z95};
use crate::io::{commit_csv, csv_error, AtomicFile};
use crate::pipeline::outcome::Outcome;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;

/// What a summary or paired row covers: one (shift, lag) cell, one mode overall (summaries),
/// or every cell at once (paired rows). Written as `cell`, `mode`, `overall`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    Cell,
    Mode,
    Overall,
}

impl std::fmt::Display for Scope {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Scope::Cell => "cell",
            Scope::Mode => "mode",
            Scope::Overall => "overall",
        })
    }
}

/// The largest magnitude a number of an `episodes.csv` row may have: far past any time (ms),
/// length (m) or count an episode gives (1e12 ms is 31 years), and small enough that the sums
/// and squares a summary takes over the rows of the largest grid
/// ([`crate::experiment::grid::MAX_EPISODES`]) stay finite and its tables readable.
pub const MAX_MAGNITUDE: f64 = 1e12;

/// The columns that hold a time, a length, a distance or a count, none of which is below 0.
const NON_NEGATIVE: [&str; 7] = [
    "retarget_latency_ms",
    "retarget_compute_ms",
    "ee_travel_m",
    "final_error_m",
    "icp_rmse_m",
    "pf_ess",
    "push_total_m",
];

/// The range a finite number of column `column` must lie in, as text, if `x` lies outside it.
fn outside_range(column: &str, x: f64) -> Option<String> {
    if x.abs() > MAX_MAGNITUDE {
        Some(format!("a magnitude of at most {MAX_MAGNITUDE:e}"))
    } else if NON_NEGATIVE.contains(&column) && x < 0.0 {
        Some("a time, length or count of at least 0".into())
    } else if column == "icp_fitness" && !(0.0..=1.0).contains(&x) {
        Some("a share of points, 0 ..= 1".into())
    } else {
        None
    }
}

/// Refuse a row (`at`: `FILE row N`) with a finite number that no episode can have and that
/// would bend or overflow the summaries ([`Error::ImpossibleValue`]): a time, length or count
/// below 0, an ICP fitness outside 0 ..= 1, a magnitude past [`MAX_MAGNITUDE`]. NaN and
/// infinities are the caller's to refuse.
pub fn check_summable(at: &str, rec: &EpisodeRecord) -> Result<()> {
    for (column, x) in rec.floats() {
        let Some(x) = x.filter(|x| x.is_finite()) else {
            continue;
        };
        if let Some(expected) = outside_range(column, x) {
            return Err(Error::ImpossibleValue {
                at: at.to_string(),
                episode: crate::experiment::key::describe(rec),
                column: column.to_string(),
                value: x,
                expected,
            });
        }
    }
    Ok(())
}

/// One summary row: a cell (mode × shift × lag) or a mode overall (shift, lag empty).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SummaryRow {
    pub scope: Scope,
    pub mode: Mode,
    pub shift_cm: Option<f64>,
    pub lag_ms: Option<f64>,
    pub n: u64,
    pub successes: u64,
    pub success_rate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    /// End-to-end retarget latency: the simulated hold N·Δt plus the measured compute (ms).
    pub latency_mean_ms: f64,
    pub latency_std_ms: f64,
    /// Measured retarget compute alone (ms).
    pub compute_mean_ms: f64,
    pub ee_travel_mean_m: f64,
    /// Episodes per outcome.
    #[serde(skip)]
    pub outcomes: OutcomeCounts,
}

/// Episodes per [`Outcome`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OutcomeCounts {
    /// In [`Outcome::ALL`] order.
    counts: [u64; Outcome::ALL.len()],
}

impl OutcomeCounts {
    /// The outcomes of `rows`, counted.
    pub fn of(rows: &[&EpisodeRecord]) -> Self {
        let mut c = Self::default();
        for r in rows {
            c.counts[Self::index(r.outcome)] += 1;
        }
        c
    }

    /// Episodes that ended in `outcome`.
    pub fn get(&self, outcome: Outcome) -> u64 {
        self.counts[Self::index(outcome)]
    }

    /// Every outcome with its count, success first ([`Outcome::ALL`] order).
    pub fn iter(&self) -> impl Iterator<Item = (Outcome, u64)> + '_ {
        Outcome::ALL.into_iter().zip(self.counts)
    }

    fn index(outcome: Outcome) -> usize {
        Outcome::ALL
            .iter()
            .position(|o| *o == outcome)
            .expect("Outcome::ALL holds every outcome")
    }
}

/// The paired comparison of `uar-pf` with another mode over the same episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedRow {
    pub scope: Scope,
    pub other: Mode,
    pub shift_cm: Option<f64>,
    pub lag_ms: Option<f64>,
    pub pairs: u64,
    /// Pairs where only `uar-pf` succeeded (b) and only the other mode did (c).
    pub pf_only: u64,
    pub other_only: u64,
    pub both: u64,
    pub neither: u64,
    /// Exact two-sided McNemar p-value.
    pub p_value: f64,
}

/// Everything [`crate::experiment::outputs::write_report`] writes.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub cells: Vec<SummaryRow>,
    pub overall: Vec<SummaryRow>,
    pub paired: Vec<PairedRow>,
    /// The modes of the rows: the built-in ones present in the paper's order, then the
    /// custom ones in the order they first appear.
    pub modes: Vec<Mode>,
    pub shifts: Vec<f64>,
    pub lags: Vec<f64>,
}

fn sorted_unique(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

fn summarise(
    scope: Scope,
    mode: &Mode,
    shift: Option<f64>,
    lag: Option<f64>,
    rows: &[&EpisodeRecord],
) -> SummaryRow {
    let n = rows.len() as u64;
    let k = rows.iter().filter(|r| r.success).count() as u64;
    let (lo, hi) = wilson(k, n, Z95);
    let lat: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.retarget_latency_ms.map(|l| l + r.retarget_compute_ms))
        .collect();
    let (lm, ls) = mean_std(&lat);
    let comp: Vec<f64> = rows
        .iter()
        .filter(|r| r.retarget_latency_ms.is_some())
        .map(|r| r.retarget_compute_ms)
        .collect();
    let travel: Vec<f64> = rows.iter().map(|r| r.ee_travel_m).collect();
    SummaryRow {
        scope,
        mode: mode.clone(),
        shift_cm: shift,
        lag_ms: lag,
        n,
        successes: k,
        success_rate: if n > 0 { k as f64 / n as f64 } else { f64::NAN },
        ci_low: lo,
        ci_high: hi,
        latency_mean_ms: lm,
        latency_std_ms: ls,
        compute_mean_ms: mean_std(&comp).0,
        ee_travel_mean_m: mean_std(&travel).0,
        outcomes: OutcomeCounts::of(rows),
    }
}

/// The modes of `rows`: the built-in modes present, in the paper's order, then the custom
/// modes in the order they first appear (a run's rows are in its grid's mode order).
fn modes_present(rows: &[EpisodeRecord]) -> Vec<Mode> {
    let mut present: Vec<Mode> = Mode::ALL
        .iter()
        .filter(|m| rows.iter().any(|r| r.mode == **m))
        .cloned()
        .collect();
    for r in rows.iter().filter(|r| !r.mode.is_builtin()) {
        if !present.contains(&r.mode) {
            present.push(r.mode.clone());
        }
    }
    present
}

/// Summarise rows (any subset of a grid).
pub fn summarize(rows: &[EpisodeRecord]) -> Summary {
    let present = modes_present(rows);
    let shifts = sorted_unique(rows.iter().map(|r| r.shift_cm).collect());
    let lags = sorted_unique(rows.iter().map(|r| r.lag_ms).collect());
    let (cells, overall) = mode_summaries(rows, &present, &shifts, &lags);
    let paired = paired_rows(rows, &present, &shifts, &lags);
    Summary {
        cells,
        overall,
        paired,
        modes: present,
        shifts,
        lags,
    }
}

/// Per mode in `modes`: one summary per (shift, lag) cell that has rows, and one overall.
fn mode_summaries(
    rows: &[EpisodeRecord],
    modes: &[Mode],
    shifts: &[f64],
    lags: &[f64],
) -> (Vec<SummaryRow>, Vec<SummaryRow>) {
    let mut cells = Vec::new();
    let mut overall = Vec::new();
    for m in modes {
        let of_mode: Vec<&EpisodeRecord> = rows.iter().filter(|r| r.mode == *m).collect();
        for &s in shifts {
            for &l in lags {
                let sel: Vec<&EpisodeRecord> = of_mode
                    .iter()
                    .copied()
                    .filter(|r| r.shift_cm == s && r.lag_ms == l)
                    .collect();
                if !sel.is_empty() {
                    cells.push(summarise(Scope::Cell, m, Some(s), Some(l), &sel));
                }
            }
        }
        overall.push(summarise(Scope::Mode, m, None, None, &of_mode));
    }
    (cells, overall)
}

/// The episodes' (shift, lag, seed) key, on which `uar-pf` and another mode are paired.
type PairKey = (String, String, u32);

fn pair_key(r: &EpisodeRecord) -> PairKey {
    (r.shift_cm.to_string(), r.lag_ms.to_string(), r.seed)
}

/// Paired rows of `uar-pf` against each other mode: overall, then per cell with pairs.
fn paired_rows(
    rows: &[EpisodeRecord],
    modes: &[Mode],
    shifts: &[f64],
    lags: &[f64],
) -> Vec<PairedRow> {
    let pf: BTreeMap<PairKey, bool> = rows
        .iter()
        .filter(|r| r.mode == Mode::UarPf)
        .map(|r| (pair_key(r), r.success))
        .collect();
    let mut paired = Vec::new();
    if pf.is_empty() {
        return paired;
    }
    for other in modes.iter().filter(|m| **m != Mode::UarPf) {
        paired.push(tally(rows, &pf, other, None, None));
        for &s in shifts {
            for &l in lags {
                let row = tally(rows, &pf, other, Some(s), Some(l));
                if row.pairs > 0 {
                    paired.push(row);
                }
            }
        }
    }
    paired
}

/// The McNemar tally of `other`'s episodes against `uar-pf`'s (`pf`: success by pair key),
/// over one cell (`shift`, `lag`) or, with both `None`, over all of them.
fn tally(
    rows: &[EpisodeRecord],
    pf: &BTreeMap<PairKey, bool>,
    other: &Mode,
    shift: Option<f64>,
    lag: Option<f64>,
) -> PairedRow {
    let (mut b, mut c, mut both, mut neither) = (0, 0, 0, 0);
    for r in rows.iter().filter(|r| {
        r.mode == *other
            && shift.is_none_or(|s| r.shift_cm == s)
            && lag.is_none_or(|l| r.lag_ms == l)
    }) {
        if let Some(&p) = pf.get(&pair_key(r)) {
            match (p, r.success) {
                (true, false) => b += 1,
                (false, true) => c += 1,
                (true, true) => both += 1,
                (false, false) => neither += 1,
            }
        }
    }
    PairedRow {
        scope: if shift.is_some() {
            Scope::Cell
        } else {
            Scope::Overall
        },
        other: other.clone(),
        shift_cm: shift,
        lag_ms: lag,
        pairs: b + c + both + neither,
        pf_only: b,
        other_only: c,
        both,
        neither,
        p_value: mcnemar_exact(b, c),
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The columns of `summary.csv`: what a row covers, its counts and statistics, then one
/// `n_<outcome>` count per outcome.
pub fn summary_columns() -> Vec<String> {
    let mut header: Vec<String> = [
        "scope",
        "mode",
        "shift_cm",
        "lag_ms",
        "n",
        "successes",
        "success_rate",
        "ci_low",
        "ci_high",
        "latency_mean_ms",
        "latency_std_ms",
        "compute_mean_ms",
        "ee_travel_mean_m",
    ]
    .iter()
    .map(|h| h.to_string())
    .collect();
    header.extend(Outcome::ALL.iter().map(|o| format!("n_{}", o.name())));
    header
}

/// The first line of `summary.md`.
pub const SUMMARY_MD_TITLE: &str = "# Shift×Lag summary";

/// A statistic as a CSV cell: empty where it has no value (NaN: a mean of no values), as
/// `episodes.csv` leaves an optional column empty.
fn csv_cell(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        x.to_string()
    }
}

/// What `summary.md` and the printed table show where there is no value: a cell without
/// episodes, or a statistic of no values (the latency of episodes that all ended before the
/// retarget).
pub const NO_VALUE: &str = "—";

/// `x` to `decimals` decimals, or [`NO_VALUE`] where it has no value (NaN).
fn fixed(x: f64, decimals: usize) -> String {
    if x.is_nan() {
        NO_VALUE.to_string()
    } else {
        format!("{x:.decimals$}")
    }
}

/// A mean and its standard deviation to `decimals` decimals, `mean ± std`, or [`NO_VALUE`]
/// where there is no mean.
fn mean_pm_std(mean: f64, std: f64, decimals: usize) -> String {
    if mean.is_nan() {
        NO_VALUE.to_string()
    } else {
        format!("{mean:.decimals$} ± {std:.decimals$}")
    }
}

/// Write `summary.csv` (atomically, see [`AtomicFile`]). A mean or spread of no values (the
/// latency of a cell whose episodes all ended before the retarget) is an empty cell.
pub fn write_summary_csv(path: &Path, s: &Summary) -> Result<()> {
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    let header = summary_columns();
    w.write_record(&header).map_err(|e| csv_error(path, e))?;
    for r in s.cells.iter().chain(&s.overall) {
        let mut rec = vec![
            r.scope.to_string(),
            r.mode.name().to_string(),
            opt(r.shift_cm),
            opt(r.lag_ms),
            r.n.to_string(),
            r.successes.to_string(),
            csv_cell(r.success_rate),
            csv_cell(r.ci_low),
            csv_cell(r.ci_high),
            csv_cell(r.latency_mean_ms),
            csv_cell(r.latency_std_ms),
            csv_cell(r.compute_mean_ms),
            csv_cell(r.ee_travel_mean_m),
        ];
        rec.extend(r.outcomes.iter().map(|(_, c)| c.to_string()));
        w.write_record(&rec).map_err(|e| csv_error(path, e))?;
    }
    commit_csv(path, w)
}

/// The columns of `paired.csv`, in [`PairedRow`]'s field order.
pub const PAIRED_COLUMNS: [&str; 10] = [
    "scope",
    "other",
    "shift_cm",
    "lag_ms",
    "pairs",
    "pf_only",
    "other_only",
    "both",
    "neither",
    "p_value",
];

/// Write `paired.csv` (atomically, see [`AtomicFile`]): its header, then one row per
/// [`PairedRow`] (none where the rows hold no `uar-pf` episode to pair with).
pub fn write_paired_csv(path: &Path, s: &Summary) -> Result<()> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(AtomicFile::create(path)?);
    w.write_record(PAIRED_COLUMNS)
        .map_err(|e| csv_error(path, e))?;
    for r in &s.paired {
        w.serialize(r).map_err(|e| csv_error(path, e))?;
    }
    commit_csv(path, w)
}

/// A Markdown table with one row per shift and one column per lag; `cell` gives the text of
/// each cell ([`NO_VALUE`] where it gives none).
fn shift_lag_table(md: &mut String, s: &Summary, cell: impl Fn(f64, f64) -> Option<String>) {
    let mut head = "| shift \\ lag |".to_string();
    let mut rule = "|---|".to_string();
    for l in &s.lags {
        let _ = write!(head, " {l} ms |");
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    for sh in &s.shifts {
        let mut line = format!("| {sh} cm |");
        for l in &s.lags {
            let _ = write!(
                line,
                " {} |",
                cell(*sh, *l).unwrap_or_else(|| NO_VALUE.into())
            );
        }
        let _ = writeln!(md, "{line}");
    }
}

/// The Markdown report.
pub fn summary_markdown(s: &Summary) -> String {
    let mut md = String::new();
    let total: u64 = s.overall.iter().map(|r| r.n).sum();
    let _ = writeln!(md, "{SUMMARY_MD_TITLE}\n\n{total} episodes; success rates with Wilson 95 % intervals (z = 1.959964). Latency is the simulated hold N·Δt plus the measured retarget compute.\n");
    md_overall(&mut md, s);
    md_paired_overall(&mut md, s);
    for m in &s.modes {
        let _ = writeln!(
            md,
            "\n## {m}: success rate by cell (rows: shift, columns: lag)\n"
        );
        shift_lag_table(&mut md, s, |sh, l| {
            s.cells
                .iter()
                .find(|c| c.mode == *m && c.shift_cm == Some(sh) && c.lag_ms == Some(l))
                .map(|c| format!("{:.2} [{:.2}, {:.2}]", c.success_rate, c.ci_low, c.ci_high))
        });
    }
    md_paired_cells(&mut md, s);
    md_outcomes(&mut md, s);
    md
}

/// The three most frequent failures of a mode, most frequent first: `miss 12, jam 3`.
fn main_failures(r: &SummaryRow) -> String {
    let mut fails: Vec<(u64, &str)> = r
        .outcomes
        .iter()
        .filter(|&(o, c)| o != Outcome::Success && c > 0)
        .map(|(o, c)| (c, o.name()))
        .collect();
    fails.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(b.1)));
    let f: Vec<String> = fails
        .iter()
        .take(3)
        .map(|(c, o)| format!("{o} {c}"))
        .collect();
    f.join(", ")
}

/// The "Overall by mode" table.
fn md_overall(md: &mut String, s: &Summary) {
    let _ = writeln!(md, "## Overall by mode\n\n| mode | n | successes | success rate | 95 % CI | latency (ms) | compute (ms) | EE travel (m) | main failures |\n|---|---|---|---|---|---|---|---|---|");
    for r in &s.overall {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.3} | [{:.3}, {:.3}] | {} | {} | {:.3} | {} |",
            r.mode.name(),
            r.n,
            r.successes,
            r.success_rate,
            r.ci_low,
            r.ci_high,
            mean_pm_std(r.latency_mean_ms, r.latency_std_ms, 1),
            fixed(r.compute_mean_ms, 3),
            r.ee_travel_mean_m,
            main_failures(r)
        );
    }
}

/// The overall paired comparison of `uar-pf` with each mode (nothing without `uar-pf`).
fn md_paired_overall(md: &mut String, s: &Summary) {
    let overall_pairs: Vec<&PairedRow> = s
        .paired
        .iter()
        .filter(|p| p.scope == Scope::Overall)
        .collect();
    if overall_pairs.is_empty() {
        return;
    }
    let _ = writeln!(md, "\n## Paired comparison: uar-pf against each mode (exact McNemar)\n\n| other mode | pairs | only uar-pf succeeded | only other succeeded | both | neither | p |\n|---|---|---|---|---|---|---|");
    for p in overall_pairs {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {:.3e} |",
            p.other.name(),
            p.pairs,
            p.pf_only,
            p.other_only,
            p.both,
            p.neither,
            p.p_value
        );
    }
}

/// Per other mode, a shift × lag table of the paired counts and McNemar p.
fn md_paired_cells(md: &mut String, s: &Summary) {
    let cell_pairs: Vec<&PairedRow> = s.paired.iter().filter(|p| p.scope == Scope::Cell).collect();
    if cell_pairs.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "\n## Paired comparison per cell: uar-pf only / other only (McNemar p)\n"
    );
    for other in s.modes.iter().filter(|m| **m != Mode::UarPf) {
        let _ = writeln!(md, "\n### uar-pf vs {other}\n");
        shift_lag_table(md, s, |sh, l| {
            cell_pairs
                .iter()
                .find(|p| p.other == *other && p.shift_cm == Some(sh) && p.lag_ms == Some(l))
                .map(|p| format!("{}/{} ({:.2})", p.pf_only, p.other_only, p.p_value))
        });
    }
}

/// The outcome counts of each mode, one column per outcome.
fn md_outcomes(md: &mut String, s: &Summary) {
    let _ = writeln!(md, "\n## Outcomes by mode\n");
    let mut head = "| mode |".to_string();
    let mut rule = "|---|".to_string();
    for o in Outcome::ALL {
        let _ = write!(head, " {} |", o.name());
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    for r in &s.overall {
        let counts: Vec<String> = r.outcomes.iter().map(|(_, c)| c.to_string()).collect();
        let _ = writeln!(md, "| {} | {} |", r.mode.name(), counts.join(" | "));
    }
}

/// The per-mode overall table `ulag grid` prints at the end of a run: one line per mode with
/// episodes, successes, success rate and its Wilson 95 % interval, retarget latency (mean ±
/// std, ms) and mean EE travel (m). The mode column is as wide as the longest name.
pub fn overall_table(s: &Summary) -> String {
    let w = s
        .overall
        .iter()
        .map(|r| r.mode.name().len())
        .fold(9, usize::max);
    let mut t = format!(
        "{:<w$} {:>6} {:>9} {:>8} {:>17} {:>16} {:>10}\n",
        "mode", "n", "successes", "rate", "95% CI", "latency (ms)", "travel (m)"
    );
    for r in &s.overall {
        let _ = writeln!(
            t,
            "{:<w$} {:>6} {:>9} {:>8.3} {:>17} {:>16} {:>10.3}",
            r.mode.name(),
            r.n,
            r.successes,
            r.success_rate,
            format!("[{:.3}, {:.3}]", r.ci_low, r.ci_high),
            mean_pm_std(r.latency_mean_ms, r.latency_std_ms, 1),
            r.ee_travel_mean_m
        );
    }
    t
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// An episode's row with the given mode, cell, seed and outcome (other columns plausible).
    pub(crate) fn row(
        mode: Mode,
        shift_cm: f64,
        lag_ms: f64,
        seed: u32,
        ok: bool,
    ) -> EpisodeRecord {
        EpisodeRecord {
            mode,
            shift_cm,
            lag_ms,
            latency: None,
            period_ms: 0.0,
            updates: Default::default(),
            drop_prob: 0.0,
            hold_prob: 0.0,
            seed,
            success: ok,
            outcome: if ok { Outcome::Success } else { Outcome::Miss },
            retarget_latency_ms: Some(lag_ms),
            retarget_compute_ms: 0.5,
            ee_travel_m: 0.3,
            final_error_m: 0.01,
            two_stage: false,
            guard_rejected: false,
            icp_fitness: None,
            icp_rmse_m: None,
            icp_iterations: None,
            pf_ess: None,
            pf_reseeded: None,
            fresh_points: 700,
            ticks: 170,
            side_contact: false,
            premature_closure: false,
            landed_on_top: false,
            push_total_m: 0.0,
            cube_x0_m: 0.01,
            cube_y0_m: -0.02,
            shift_dir_rad: 1.0,
            frames_delivered: None,
            frames_dropped: None,
            frame_latency_ms_mean: None,
            frame_latency_ms_max: None,
            frame_age_ms_mean: None,
            updates_applied: 0,
        }
    }

    /// A summary with one paired row per scope, and one with none.
    fn with_pairs(pairs: usize) -> Summary {
        let p = PairedRow {
            scope: Scope::Overall,
            other: Mode::None,
            shift_cm: None,
            lag_ms: None,
            pairs: 3,
            pf_only: 1,
            other_only: 0,
            both: 2,
            neither: 0,
            p_value: 1.0,
        };
        Summary {
            cells: vec![],
            overall: vec![],
            paired: vec![p; pairs],
            modes: vec![],
            shifts: vec![],
            lags: vec![],
        }
    }

    #[test]
    fn paired_csv_has_its_header_with_or_without_pairs() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("paired.csv");
        let header = PAIRED_COLUMNS.join(",") + "\n";
        write_paired_csv(&p, &with_pairs(0)).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), header);
        write_paired_csv(&p, &with_pairs(1)).unwrap();
        // The header is the one serde writes of the fields.
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(&with_pairs(1).paired[0]).unwrap();
        let serde_text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), serde_text);
        assert!(serde_text.starts_with(&header));
    }

    #[test]
    fn a_latency_of_no_values_reads_as_no_value_not_nan() {
        let mut rows: Vec<EpisodeRecord> = (0..3)
            .map(|seed| row(Mode::None, 2.0, 100.0, seed, false))
            .collect();
        rows.push(row(Mode::Uar, 2.0, 100.0, 0, true));
        for r in rows.iter_mut().filter(|r| r.mode == Mode::None) {
            r.retarget_latency_ms = None;
        }
        let s = summarize(&rows);
        let md = summary_markdown(&s);
        assert!(!md.contains("NaN"), "{md}");
        assert!(
            md.contains("| none | 3 | 0 | 0.000 | [0.000, 0.561] | — | — | 0.300 |"),
            "{md}"
        );
        let table = overall_table(&s);
        assert!(!table.contains("NaN"), "{table}");
        assert!(table.lines().nth(1).unwrap().contains(" — "), "{table}");
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("summary.csv");
        write_summary_csv(&p, &s).unwrap();
        let csv = std::fs::read_to_string(&p).unwrap();
        assert!(!csv.contains("NaN"), "{csv}");
        let mode_row = csv.lines().find(|l| l.starts_with("mode,none,")).unwrap();
        let cols: Vec<&str> = mode_row.split(',').collect();
        // latency_mean_ms, latency_std_ms and compute_mean_ms are empty; travel is not.
        assert_eq!(&cols[9..13], ["", "", "", "0.3"], "{mode_row}");
    }

    /// A change to one column of a row.
    type Edit = fn(&mut EpisodeRecord);

    #[test]
    fn rows_with_values_no_episode_has_are_refused_naming_the_column() {
        let ok = row(Mode::Icp, 2.0, 100.0, 0, true);
        assert!(check_summable("f row 2", &ok).is_ok());
        let edits: [(&str, Edit); 4] = [
            ("ee_travel_m = -0.1", |r| r.ee_travel_m = -0.1),
            ("icp_fitness = 1.5", |r| r.icp_fitness = Some(1.5)),
            ("retarget_latency_ms = 2000000000000.0", |r| {
                r.retarget_latency_ms = Some(2e12)
            }),
            ("cube_x0_m = -10000000000000.0", |r| r.cube_x0_m = -1e13),
        ];
        for (want, edit) in edits {
            let mut r = ok.clone();
            edit(&mut r);
            let e = check_summable("f row 2", &r).unwrap_err().to_string();
            assert!(
                e.starts_with("f row 2 (mode=icp ") && e.contains(want),
                "{e}"
            );
        }
        // At the bound, and a negative position, are values an episode can have.
        let mut r = ok.clone();
        r.retarget_compute_ms = MAX_MAGNITUDE;
        r.cube_y0_m = -0.04;
        assert!(check_summable("f row 2", &r).is_ok());
    }
}
