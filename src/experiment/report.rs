//! Summaries of a run's `episodes.csv`: per-cell and per-mode success with Wilson 95 %
//! intervals, latency, EE travel and outcome counts (`summary.csv`, `summary.md`), the paired
//! exact McNemar comparison of `uar-pf` against every other mode with Holm-adjusted p-values
//! (`paired.csv`), and the table a finished run prints. Rows are grouped on every axis of a
//! grid: mode, shift, lag, and the camera's latency, period, update policy, drop and hold
//! probabilities ([`axes`]). Everything here is a function of the CSV alone, so a run's
//! report can be written again from its `episodes.csv` at any time.

pub mod axes;
mod markdown;

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::stats::{holm, mcnemar_exact, mean_std, wilson, Z95};
use crate::io::{commit_csv, csv_error, AtomicFile};
use crate::pipeline::outcome::Outcome;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;

pub use axes::{Camera, CameraAxes, Delay};
pub use markdown::{overall_table, summary_markdown, NO_VALUE, SUMMARY_MD_TITLE};

/// What a summary or paired row covers: one (shift, lag or latency) cell, one mode overall
/// on one camera (summaries), or every cell of a camera at once (paired rows). Written as `cell`, `mode`, `overall`.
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

/// One summary row: a cell (mode × camera × shift × lag or latency) or a mode overall on one
/// camera (shift, lag and latency empty).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SummaryRow {
    pub scope: Scope,
    pub mode: Mode,
    /// The camera of the row's episodes (on demand in the paper's grid).
    pub camera: Camera,
    pub shift_cm: Option<f64>,
    pub lag_ms: Option<f64>,
    /// The cell's latency spec (`None` on demand and for a mode overall).
    pub latency: Option<String>,
    pub n: u64,
    pub successes: u64,
    pub success_rate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    /// End-to-end retarget latency (ms): the time from the trigger to the new goals taking
    /// effect (on demand the simulated hold N·Δt) plus the measured compute.
    pub latency_mean_ms: f64,
    pub latency_std_ms: f64,
    /// Measured retarget compute alone (ms).
    pub compute_mean_ms: f64,
    pub ee_travel_mean_m: f64,
    /// The mean over the episodes of their mean frame age at delivery (ms; NaN where no
    /// episode has one: on demand).
    pub frame_age_mean_ms: f64,
    /// The mean count of updates the goals took per episode.
    pub updates_applied_mean: f64,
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

/// The paired comparison of `uar-pf` with another mode over the same episodes (same camera,
/// shift, lag, latency and seed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedRow {
    pub scope: Scope,
    pub other: Mode,
    /// The camera of the paired episodes.
    pub camera: Camera,
    pub shift_cm: Option<f64>,
    pub lag_ms: Option<f64>,
    /// The cell's latency spec (`None` on demand and overall).
    pub latency: Option<String>,
    pub pairs: u64,
    /// Pairs where only `uar-pf` succeeded (b) and only the other mode did (c).
    pub pf_only: u64,
    pub other_only: u64,
    pub both: u64,
    pub neither: u64,
    /// Exact two-sided McNemar p-value.
    pub p_value: f64,
    /// `p_value` Holm-adjusted over the run's comparisons of the same scope (every overall
    /// row of `paired.csv` is one family, every cell row another).
    pub p_holm: f64,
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
    /// The cameras of the rows (one, on demand, in the paper's grid).
    pub cameras: Vec<Camera>,
    pub shifts: Vec<f64>,
    /// The columns of the Shift×Lag tables: the holds L present, then the latency specs.
    pub delays: Vec<Delay>,
    /// Which camera axes vary among the rows, and whether any row is a stream.
    pub axes: CameraAxes,
}

impl Summary {
    /// The delays with episodes on `camera` (the columns of its tables).
    pub fn delays_of(&self, camera: &Camera) -> Vec<&Delay> {
        self.delays
            .iter()
            .filter(|d| {
                self.cells.iter().any(|c| {
                    c.camera == *camera && c.lag_ms == Some(d.lag_ms) && c.latency == d.latency
                })
            })
            .collect()
    }

    /// The summary of `mode`'s cell (`shift`, `delay`) on `camera`, if it has episodes.
    pub fn cell(
        &self,
        mode: &Mode,
        camera: &Camera,
        shift: f64,
        delay: &Delay,
    ) -> Option<&SummaryRow> {
        self.cells.iter().find(|c| {
            c.mode == *mode
                && c.camera == *camera
                && c.shift_cm == Some(shift)
                && c.lag_ms == Some(delay.lag_ms)
                && c.latency == delay.latency
        })
    }
}

/// The values of `v`, ascending ([`f64::total_cmp`]), each once.
pub(crate) fn sorted_unique(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// The rows a summary or paired row covers: one mode's (or, paired, the other mode's)
/// episodes on one camera, in one (shift, delay) cell or, with `cell` `None`, in all.
#[derive(Debug, Clone, Copy)]
struct Cover<'a> {
    mode: &'a Mode,
    camera: &'a Camera,
    cell: Option<(f64, &'a Delay)>,
}

impl Cover<'_> {
    fn holds(&self, r: &EpisodeRecord) -> bool {
        r.mode == *self.mode
            && self.camera.holds(r)
            && self.cell.is_none_or(|(s, d)| r.shift_cm == s && d.holds(r))
    }

    fn scope(&self, of_cell: Scope) -> Scope {
        if self.cell.is_some() {
            Scope::Cell
        } else {
            of_cell
        }
    }

    fn shift_cm(&self) -> Option<f64> {
        self.cell.map(|(s, _)| s)
    }

    fn lag_ms(&self) -> Option<f64> {
        self.cell.map(|(_, d)| d.lag_ms)
    }

    fn latency(&self) -> Option<String> {
        self.cell.and_then(|(_, d)| d.latency.clone())
    }
}

/// The mean of `values`, NaN for none.
fn mean_of(values: impl Iterator<Item = f64>) -> f64 {
    mean_std(&values.collect::<Vec<f64>>()).0
}

fn summarise(cover: Cover, rows: &[&EpisodeRecord]) -> SummaryRow {
    let n = rows.len() as u64;
    let k = rows.iter().filter(|r| r.success).count() as u64;
    let (lo, hi) = wilson(k, n, Z95);
    let lat: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.retarget_latency_ms.map(|l| l + r.retarget_compute_ms))
        .collect();
    let (lm, ls) = mean_std(&lat);
    let updated = rows.iter().filter(|r| r.retarget_latency_ms.is_some());
    SummaryRow {
        scope: cover.scope(Scope::Mode),
        mode: cover.mode.clone(),
        camera: cover.camera.clone(),
        shift_cm: cover.shift_cm(),
        lag_ms: cover.lag_ms(),
        latency: cover.latency(),
        n,
        successes: k,
        success_rate: if n > 0 { k as f64 / n as f64 } else { f64::NAN },
        ci_low: lo,
        ci_high: hi,
        latency_mean_ms: lm,
        latency_std_ms: ls,
        compute_mean_ms: mean_of(updated.map(|r| r.retarget_compute_ms)),
        ee_travel_mean_m: mean_of(rows.iter().map(|r| r.ee_travel_m)),
        frame_age_mean_ms: mean_of(rows.iter().filter_map(|r| r.frame_age_ms_mean)),
        updates_applied_mean: mean_of(rows.iter().map(|r| r.updates_applied as f64)),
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

/// Summarise rows (any subset of a grid): every mode on every camera, per (shift, lag or
/// latency) cell and overall, and the paired comparisons on every axis.
pub fn summarize(rows: &[EpisodeRecord]) -> Summary {
    let cameras = axes::cameras_present(rows);
    let delays = axes::delays_present(rows);
    let mut s = Summary {
        cells: Vec::new(),
        overall: Vec::new(),
        paired: Vec::new(),
        modes: modes_present(rows),
        axes: CameraAxes::of(&cameras, &delays),
        cameras,
        shifts: sorted_unique(rows.iter().map(|r| r.shift_cm).collect()),
        delays,
    };
    (s.cells, s.overall) = mode_summaries(rows, &s);
    s.paired = paired_rows(rows, &s);
    s
}

/// Every cover of `mode` on `camera`: all its cells (shift, delay) in order, or, with
/// `overall`, the camera as a whole first.
fn covers<'a>(s: &'a Summary, mode: &'a Mode, camera: &'a Camera) -> Vec<Cover<'a>> {
    let whole = Cover {
        mode,
        camera,
        cell: None,
    };
    let cells = s.shifts.iter().flat_map(move |&sh| {
        s.delays.iter().map(move |d| Cover {
            cell: Some((sh, d)),
            ..whole
        })
    });
    std::iter::once(whole).chain(cells).collect()
}

/// Per mode in `s.modes` and camera in `s.cameras`: one summary per (shift, delay) cell that
/// has rows, and one overall.
fn mode_summaries(rows: &[EpisodeRecord], s: &Summary) -> (Vec<SummaryRow>, Vec<SummaryRow>) {
    let mut cells = Vec::new();
    let mut overall = Vec::new();
    for m in &s.modes {
        for cam in &s.cameras {
            let cs = covers(s, m, cam);
            let of_camera: Vec<&EpisodeRecord> = rows.iter().filter(|r| cs[0].holds(r)).collect();
            if of_camera.is_empty() {
                continue;
            }
            for c in &cs[1..] {
                let sel: Vec<&EpisodeRecord> =
                    of_camera.iter().copied().filter(|r| c.holds(r)).collect();
                if !sel.is_empty() {
                    cells.push(summarise(*c, &sel));
                }
            }
            overall.push(summarise(cs[0], &of_camera));
        }
    }
    (cells, overall)
}

/// The episodes' key on which `uar-pf` and another mode are paired: every axis but the
/// mode (shift, lag, latency, camera and speed, as text), and the seed.
type PairKey = (String, u32);

fn pair_key(r: &EpisodeRecord) -> PairKey {
    let axes = format!(
        "{} {} {} {} {} {} {} {}",
        r.shift_cm,
        r.lag_ms,
        r.latency.as_deref().unwrap_or(""),
        r.period_ms,
        r.updates,
        r.drop_prob,
        r.hold_prob,
        r.speed_cm_s
    );
    (axes, r.seed)
}

/// Paired rows of `uar-pf` against each other mode, per camera: overall, then per cell
/// with pairs; p-values Holm-adjusted per scope.
fn paired_rows(rows: &[EpisodeRecord], s: &Summary) -> Vec<PairedRow> {
    let pf: BTreeMap<PairKey, bool> = rows
        .iter()
        .filter(|r| r.mode == Mode::UarPf)
        .map(|r| (pair_key(r), r.success))
        .collect();
    let mut paired = Vec::new();
    if pf.is_empty() {
        return paired;
    }
    for other in s.modes.iter().filter(|m| **m != Mode::UarPf) {
        for cam in &s.cameras {
            let cs = covers(s, other, cam);
            let of_camera: Vec<&EpisodeRecord> = rows.iter().filter(|r| cs[0].holds(r)).collect();
            let whole = tally(&of_camera, &pf, cs[0]);
            if whole.pairs == 0 {
                continue;
            }
            paired.push(whole);
            for c in &cs[1..] {
                let row = tally(&of_camera, &pf, *c);
                if row.pairs > 0 {
                    paired.push(row);
                }
            }
        }
    }
    adjust_holm(&mut paired);
    paired
}

/// Set each row's `p_holm`: its p-value Holm-adjusted over the rows of its scope.
fn adjust_holm(paired: &mut [PairedRow]) {
    for scope in [Scope::Overall, Scope::Cell] {
        let family: Vec<usize> = (0..paired.len())
            .filter(|&i| paired[i].scope == scope)
            .collect();
        let p: Vec<f64> = family.iter().map(|&i| paired[i].p_value).collect();
        for (&i, adjusted) in family.iter().zip(holm(&p)) {
            paired[i].p_holm = adjusted;
        }
    }
}

/// The McNemar tally of the covered episodes of `rows` against `uar-pf`'s (`pf`: success by
/// pair key).
fn tally(rows: &[&EpisodeRecord], pf: &BTreeMap<PairKey, bool>, cover: Cover) -> PairedRow {
    let (mut b, mut c, mut both, mut neither) = (0, 0, 0, 0);
    for r in rows.iter().filter(|r| cover.holds(r)) {
        if let Some(&p) = pf.get(&pair_key(r)) {
            match (p, r.success) {
                (true, false) => b += 1,
                (false, true) => c += 1,
                (true, true) => both += 1,
                (false, false) => neither += 1,
            }
        }
    }
    let p_value = mcnemar_exact(b, c);
    PairedRow {
        scope: cover.scope(Scope::Overall),
        other: cover.mode.clone(),
        camera: cover.camera.clone(),
        shift_cm: cover.shift_cm(),
        lag_ms: cover.lag_ms(),
        latency: cover.latency(),
        pairs: b + c + both + neither,
        pf_only: b,
        other_only: c,
        both,
        neither,
        p_value,
        p_holm: p_value,
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The camera columns of `summary.csv` and `paired.csv` (a run with a stream row), written
/// after `lag_ms` in the order of `episodes.csv`.
pub const CAMERA_COLUMNS: [&str; 5] = ["latency", "period_ms", "updates", "drop_prob", "hold_prob"];

/// The camera cells of a row: its latency spec (empty where none or pooled), then its
/// camera's period, policy and probabilities.
fn camera_cells(latency: &Option<String>, c: &Camera) -> [String; 5] {
    [
        latency.clone().unwrap_or_default(),
        c.period_ms.to_string(),
        c.updates.to_string(),
        c.drop_prob.to_string(),
        c.hold_prob.to_string(),
    ]
}

/// The column of `summary.csv` and `paired.csv` that holds the conveyor's speed (a run with
/// a moving cube), after the camera columns.
pub const SPEED_COLUMN: &str = "speed_cm_s";

/// The columns of `summary.csv`: what a row covers (with the [`CAMERA_COLUMNS`] where the
/// run has a stream row, `stream`, and the [`SPEED_COLUMN`] where a row's cube moves,
/// `moving`), its counts and statistics (with the stream's frame age and updates applied),
/// then one `n_<outcome>` count per outcome.
pub fn summary_columns(stream: bool, moving: bool) -> Vec<String> {
    let mut header: Vec<&str> = vec!["scope", "mode", "shift_cm", "lag_ms"];
    if stream {
        header.extend(CAMERA_COLUMNS);
    }
    if moving {
        header.push(SPEED_COLUMN);
    }
    header.extend([
        "n",
        "successes",
        "success_rate",
        "ci_low",
        "ci_high",
        "latency_mean_ms",
        "latency_std_ms",
        "compute_mean_ms",
        "ee_travel_mean_m",
    ]);
    if stream {
        header.extend(["frame_age_mean_ms", "updates_applied_mean"]);
    }
    let mut header: Vec<String> = header.iter().map(|h| h.to_string()).collect();
    header.extend(Outcome::ALL.iter().map(|o| format!("n_{}", o.name())));
    header
}

/// A statistic as a CSV cell: empty where it has no value (NaN: a mean of no values), as
/// `episodes.csv` leaves an optional column empty.
fn csv_cell(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        x.to_string()
    }
}

/// One row of `summary.csv` (with its camera and stream cells where `stream`, its speed where
/// `moving`).
fn summary_record(r: &SummaryRow, stream: bool, moving: bool) -> Vec<String> {
    let mut rec = vec![
        r.scope.to_string(),
        r.mode.name().to_string(),
        opt(r.shift_cm),
        opt(r.lag_ms),
    ];
    if stream {
        rec.extend(camera_cells(&r.latency, &r.camera));
    }
    if moving {
        rec.push(r.camera.speed_cm_s.to_string());
    }
    rec.extend([
        r.n.to_string(),
        r.successes.to_string(),
        csv_cell(r.success_rate),
        csv_cell(r.ci_low),
        csv_cell(r.ci_high),
        csv_cell(r.latency_mean_ms),
        csv_cell(r.latency_std_ms),
        csv_cell(r.compute_mean_ms),
        csv_cell(r.ee_travel_mean_m),
    ]);
    if stream {
        rec.extend([
            csv_cell(r.frame_age_mean_ms),
            csv_cell(r.updates_applied_mean),
        ]);
    }
    rec.extend(r.outcomes.iter().map(|(_, c)| c.to_string()));
    rec
}

/// Write `summary.csv` (atomically, see [`AtomicFile`]). A mean or spread of no values (the
/// latency of a cell whose episodes all ended before the retarget) is an empty cell.
pub fn write_summary_csv(path: &Path, s: &Summary) -> Result<()> {
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    let (stream, moving) = (s.axes.stream, s.axes.moving);
    w.write_record(summary_columns(stream, moving))
        .map_err(|e| csv_error(path, e))?;
    for r in s.cells.iter().chain(&s.overall) {
        w.write_record(summary_record(r, stream, moving))
            .map_err(|e| csv_error(path, e))?;
    }
    commit_csv(path, w)
}

/// The columns of an on-demand run's `paired.csv` before `p_holm` came (the header of the
/// files earlier versions wrote).
pub const PAIRED_COLUMNS_BEFORE_HOLM: [&str; 10] = [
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

/// The columns of `paired.csv`: those of [`PAIRED_COLUMNS_BEFORE_HOLM`] with the
/// [`CAMERA_COLUMNS`] after `lag_ms` where the run has a stream row (`stream`), then the
/// [`SPEED_COLUMN`] where a row's cube moves (`moving`), and `p_holm` last.
pub fn paired_columns(stream: bool, moving: bool) -> Vec<&'static str> {
    let mut header = PAIRED_COLUMNS_BEFORE_HOLM[..4].to_vec();
    if stream {
        header.extend(CAMERA_COLUMNS);
    }
    if moving {
        header.push(SPEED_COLUMN);
    }
    header.extend(&PAIRED_COLUMNS_BEFORE_HOLM[4..]);
    header.push("p_holm");
    header
}

/// A cell of `paired.csv`, written as serde writes the field it holds (a float in its
/// shortest round-trip form, `1.0`; `None` empty), as the file was written from
/// [`PairedRow`]'s fields.
#[derive(Serialize)]
#[serde(untagged)]
enum Field {
    Text(String),
    Float(Option<f64>),
    Count(u64),
}

/// One row of `paired.csv` (with its camera cells where `stream`, its speed where `moving`).
fn paired_record(p: &PairedRow, stream: bool, moving: bool) -> Vec<Field> {
    let mut rec = vec![
        Field::Text(p.scope.to_string()),
        Field::Text(p.other.name().to_string()),
        Field::Float(p.shift_cm),
        Field::Float(p.lag_ms),
    ];
    if stream {
        let c = &p.camera;
        rec.extend([
            Field::Text(p.latency.clone().unwrap_or_default()),
            Field::Float(Some(c.period_ms)),
            Field::Text(c.updates.to_string()),
            Field::Float(Some(c.drop_prob)),
            Field::Float(Some(c.hold_prob)),
        ]);
    }
    if moving {
        rec.push(Field::Float(Some(p.camera.speed_cm_s)));
    }
    rec.extend([p.pairs, p.pf_only, p.other_only, p.both, p.neither].map(Field::Count));
    rec.extend([Field::Float(Some(p.p_value)), Field::Float(Some(p.p_holm))]);
    rec
}

/// Write `paired.csv` (atomically, see [`AtomicFile`]): its header, then one row per
/// [`PairedRow`] (none where the rows hold no `uar-pf` episode to pair with).
pub fn write_paired_csv(path: &Path, s: &Summary) -> Result<()> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(AtomicFile::create(path)?);
    let (stream, moving) = (s.axes.stream, s.axes.moving);
    w.write_record(paired_columns(stream, moving))
        .map_err(|e| csv_error(path, e))?;
    for r in &s.paired {
        w.serialize(paired_record(r, stream, moving))
            .map_err(|e| csv_error(path, e))?;
    }
    commit_csv(path, w)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::sim::stream::{LatencySpec, UpdatePolicy};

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
            speed_cm_s: 0.0,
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
            conveyor_dir_rad: None,
            contact_dx_mm: None,
            contact_dy_mm: None,
            contact_offset_mm: None,
        }
    }

    /// A stream episode's row (30 Hz, 2 % drops) with the given mode, latency spec, update
    /// policy, seed and outcome, and plausible frame statistics.
    pub(crate) fn stream_row(
        mode: Mode,
        latency: &str,
        updates: UpdatePolicy,
        seed: u32,
        ok: bool,
    ) -> EpisodeRecord {
        let mean = LatencySpec::parse(latency).map_or(80.0, |l| l.mean_ms());
        EpisodeRecord {
            latency: Some(latency.to_string()),
            period_ms: 33.3,
            updates,
            drop_prob: 0.02,
            retarget_latency_ms: Some(mean + 10.0),
            frames_delivered: Some(20),
            frames_dropped: Some(1),
            frame_latency_ms_mean: Some(mean + seed as f64),
            frame_latency_ms_max: Some(mean + 30.0),
            frame_age_ms_mean: Some(mean + 5.0 + seed as f64),
            updates_applied: if updates == UpdatePolicy::Once { 1 } else { 6 },
            ..row(mode, 2.0, 0.0, seed, ok)
        }
    }

    const SPECS: [&str; 2] = ["fixed:66", "lognormal:100:0.5"];

    /// A stream grid's rows: `none` and `uar-pf` × both specs × both policies × seeds 0..6;
    /// `uar-pf` succeeds on every seed under `every-frame` and on even seeds under `once`,
    /// `none` on seeds 0 and 1 only.
    pub(crate) fn stream_rows() -> Vec<EpisodeRecord> {
        let mut rows = Vec::new();
        for mode in [Mode::None, Mode::UarPf] {
            for updates in UpdatePolicy::ALL {
                for spec in SPECS {
                    for seed in 0..6 {
                        let ok = match (&mode, updates) {
                            (Mode::None, _) => seed < 2,
                            (_, UpdatePolicy::EveryFrame) => true,
                            _ => seed % 2 == 0,
                        };
                        rows.push(stream_row(mode.clone(), spec, updates, seed, ok));
                    }
                }
            }
        }
        rows
    }

    #[test]
    fn stream_rows_are_summarised_per_camera_and_latency() {
        let s = summarize(&stream_rows());
        assert!(s.axes.stream && s.axes.updates && s.axes.latency);
        assert!(!s.axes.period_ms && !s.axes.drop_prob && !s.axes.hold_prob);
        assert_eq!(s.cameras.len(), 2);
        let specs: Vec<&str> = s.delays.iter().map(Delay::latency_cell).collect();
        assert_eq!(specs, SPECS, "in the order the rows give them");
        // 2 modes × 2 policies × 2 specs, 6 seeds each; a mode overall per policy.
        assert_eq!(s.cells.len(), 8);
        assert!(s.cells.iter().all(|c| c.n == 6 && c.latency.is_some()));
        assert_eq!(s.overall.len(), 4);
        let pf = |u: UpdatePolicy| {
            s.overall
                .iter()
                .find(|r| r.mode == Mode::UarPf && r.camera.updates == u)
                .unwrap()
        };
        assert_eq!(pf(UpdatePolicy::Once).successes, 6);
        assert_eq!(pf(UpdatePolicy::EveryFrame).successes, 12);
        assert_eq!(pf(UpdatePolicy::EveryFrame).updates_applied_mean, 6.0);
        // Ages 71 + seed (fixed:66) and about 118.3 + seed: the mean of the 12 episodes.
        let age = pf(UpdatePolicy::Once).frame_age_mean_ms;
        let want = (71.0 + 100.0 * (0.125f64).exp() + 5.0 + 5.0) / 2.0;
        assert!((age - want).abs() < 1e-9, "{age} vs {want}");
        let cell = s
            .cell(
                &Mode::UarPf,
                &pf(UpdatePolicy::Once).camera,
                2.0,
                &s.delays[1],
            )
            .unwrap();
        assert_eq!(
            (cell.successes, cell.latency.as_deref()),
            (3, Some(SPECS[1]))
        );
    }

    #[test]
    fn pairs_are_keyed_by_every_axis_and_holm_adjusted_per_scope() {
        let s = summarize(&stream_rows());
        let overall: Vec<&PairedRow> = s
            .paired
            .iter()
            .filter(|p| p.scope == Scope::Overall)
            .collect();
        assert_eq!(overall.len(), 2, "one per policy");
        // once: uar-pf wins seeds 2, 4 of each spec, none wins seed 1 of each: b = 4, c = 2.
        // every-frame: uar-pf wins seeds 2..6 of each spec: b = 8, c = 0.
        let tallies: Vec<(UpdatePolicy, u64, u64, u64, u64)> = overall
            .iter()
            .map(|p| (p.camera.updates, p.pf_only, p.other_only, p.both, p.neither))
            .collect();
        assert_eq!(
            tallies,
            [
                (UpdatePolicy::Once, 4, 2, 2, 4),
                (UpdatePolicy::EveryFrame, 8, 0, 4, 0)
            ]
        );
        // p(4, 2) = 2·(1 + 6 + 15)/64 = 0.6875, p(8, 0) = 2/256; Holm over the two:
        // 2·2/256 = 0.015625, then max(0.015625, 1·0.6875).
        assert!((overall[0].p_value - 0.6875).abs() < 1e-12);
        assert!((overall[1].p_value - 2.0 / 256.0).abs() < 1e-12);
        assert!((overall[0].p_holm - 0.6875).abs() < 1e-12);
        assert!((overall[1].p_holm - 4.0 / 256.0).abs() < 1e-12);
        // Cells: 2 policies × 2 specs, each Holm-adjusted over those 4.
        let cells: Vec<&PairedRow> = s.paired.iter().filter(|p| p.scope == Scope::Cell).collect();
        assert_eq!(cells.len(), 4);
        let p: Vec<f64> = cells.iter().map(|c| c.p_value).collect();
        for (c, want) in cells.iter().zip(holm(&p)) {
            assert_eq!(c.p_holm, want);
            assert_eq!(c.pairs, 6);
        }
    }

    #[test]
    fn stream_csvs_gain_the_camera_columns_and_on_demand_ones_do_not() {
        let on_demand = "scope,mode,shift_cm,lag_ms,n,successes,success_rate,ci_low,ci_high,latency_mean_ms,latency_std_ms,compute_mean_ms,ee_travel_mean_m,n_success";
        assert!(summary_columns(false, false)
            .join(",")
            .starts_with(on_demand));
        let t = tempfile::tempdir().unwrap();
        let (sp, pp) = (t.path().join("summary.csv"), t.path().join("paired.csv"));
        let s = summarize(&stream_rows());
        write_summary_csv(&sp, &s).unwrap();
        write_paired_csv(&pp, &s).unwrap();
        let summary = std::fs::read_to_string(&sp).unwrap();
        let mut lines = summary.lines();
        assert!(lines.next().unwrap().starts_with(
            "scope,mode,shift_cm,lag_ms,latency,period_ms,updates,drop_prob,hold_prob,n,"
        ));
        assert!(summary.contains(",frame_age_mean_ms,updates_applied_mean,n_success,"));
        let first = lines.next().unwrap();
        assert!(
            first.starts_with("cell,none,2,0,fixed:66,33.3,once,0.02,0,6,2,"),
            "{first}"
        );
        assert!(
            summary.contains("\nmode,uar-pf,,,,33.3,every-frame,0.02,0,12,12,"),
            "{summary}"
        );
        let paired = std::fs::read_to_string(&pp).unwrap();
        let want = "scope,other,shift_cm,lag_ms,latency,period_ms,updates,drop_prob,hold_prob,pairs,pf_only,other_only,both,neither,p_value,p_holm\noverall,none,,,,33.3,once,0.02,0.0,12,4,2,2,4,0.687";
        assert!(paired.starts_with(want), "{paired}");
    }

    #[test]
    fn a_runs_one_belt_speed_is_named_under_the_title_on_demand_and_on_a_stream() {
        let belt = |mut rows: Vec<EpisodeRecord>| {
            rows.iter_mut().for_each(|r| r.speed_cm_s = 5.0);
            summary_markdown(&summarize(&rows))
        };
        let on_demand: Vec<EpisodeRecord> = (0..4)
            .map(|seed| row(Mode::UarPf, 2.0, 100.0, seed, seed % 2 == 0))
            .collect();
        let want = "Conveyor (one speed in this run): speed_cm_s = 5.\n";
        for md in [belt(on_demand.clone()), belt(stream_rows())] {
            assert!(md.contains(want), "{md}");
            assert!(!md.contains("Camera (one value each in this run): period_ms = 33.3, drop_prob = 0.02, hold_prob = 0, speed"), "{md}");
        }
        // A still run names no belt.
        assert!(!summary_markdown(&summarize(&on_demand)).contains("Conveyor ("));
    }

    #[test]
    fn stream_markdown_has_a_column_per_varying_axis_and_names_the_rest() {
        let s = summarize(&stream_rows());
        let md = summary_markdown(&s);
        for want in [
            "Camera (one value each in this run): period_ms = 33.3, drop_prob = 0.02, hold_prob = 0.\n",
            "| mode | updates | n | successes | success rate | 95 % CI | latency (ms) | compute (ms) | EE travel (m) | frame age (ms) | updates applied | main failures |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            "| uar-pf | every-frame | 12 | 12 | 1.000 |",
            "| other mode | updates | pairs | only uar-pf succeeded | only other succeeded | both | neither | p | p (Holm) |\n",
            "| none | once | 12 | 4 | 2 | 2 | 4 | 6.875e-1 | 6.875e-1 |",
            "## uar-pf (updates = every-frame): success rate by cell (rows: shift, columns: latency)\n\n| shift \\ latency | fixed:66 | lognormal:100:0.5 |\n",
            "### uar-pf vs none (updates = once)\n",
            "| mode | updates | success |",
        ] {
            assert!(md.contains(want), "{want}\n---\n{md}");
        }
        let table = overall_table(&s);
        let head = table.lines().next().unwrap();
        assert!(head.starts_with("mode      updates          n "), "{table}");
        assert!(
            table.contains("\nuar-pf    every-frame     12        12    1.000"),
            "{table}"
        );
    }

    #[test]
    fn on_demand_markdown_keeps_the_papers_layout() {
        let rows: Vec<EpisodeRecord> = [Mode::None, Mode::UarPf]
            .into_iter()
            .flat_map(|m| (0..4).map(move |seed| row(m.clone(), 2.0, 100.0, seed, seed > 0)))
            .collect();
        let s = summarize(&rows);
        assert_eq!(s.axes, CameraAxes::default());
        let md = summary_markdown(&s);
        for want in [
            "# Shift×Lag summary\n\n8 episodes; success rates with Wilson 95 % intervals (z = 1.959964). Latency is the simulated hold N·Δt plus the measured retarget compute.\n\n## Overall by mode\n\n| mode | n | successes | success rate | 95 % CI | latency (ms) | compute (ms) | EE travel (m) | main failures |\n|---|---|---|---|---|---|---|---|---|\n| none | 4 |",
            "| other mode | pairs | only uar-pf succeeded | only other succeeded | both | neither | p |\n|---|---|---|---|---|---|---|\n| none | 4 | 0 | 0 | 3 | 1 | 1.000e0 |\n",
            "\n## none: success rate by cell (rows: shift, columns: lag)\n\n| shift \\ lag | 100 ms |\n|---|---|\n| 2 cm | 0.75 [",
            "\n### uar-pf vs none\n\n| shift \\ lag | 100 ms |\n|---|---|\n| 2 cm | 0/0 (1.00) |\n",
            "| mode | success |",
        ] {
            assert!(md.contains(want), "{want}\n---\n{md}");
        }
        assert!(overall_table(&s).starts_with("mode           n successes     rate"));
    }

    /// A summary with `pairs` copies of one overall paired row.
    fn with_pairs(pairs: usize) -> Summary {
        let p = PairedRow {
            scope: Scope::Overall,
            other: Mode::None,
            camera: Camera::of(&row(Mode::None, 0.0, 0.0, 0, true)),
            shift_cm: None,
            lag_ms: None,
            latency: None,
            pairs: 3,
            pf_only: 1,
            other_only: 0,
            both: 2,
            neither: 0,
            p_value: 1.0,
            p_holm: 1.0,
        };
        Summary {
            cells: vec![],
            overall: vec![],
            paired: vec![p; pairs],
            modes: vec![],
            cameras: vec![],
            shifts: vec![],
            delays: vec![],
            axes: CameraAxes::default(),
        }
    }

    #[test]
    fn paired_csv_has_its_header_with_or_without_pairs() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("paired.csv");
        let header =
            "scope,other,shift_cm,lag_ms,pairs,pf_only,other_only,both,neither,p_value,p_holm\n";
        write_paired_csv(&p, &with_pairs(0)).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), header);
        write_paired_csv(&p, &with_pairs(1)).unwrap();
        // Numbers as serde writes them (the form earlier versions wrote: `1.0`).
        let want = format!("{header}overall,none,,,3,1,0,2,0,1.0,1.0\n");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), want);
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
