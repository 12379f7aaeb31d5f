//! The text of a run's summaries: `summary.md` and the per-mode table a finished run prints.
//! Where a camera axis (period, update policy, drop or hold probability) takes several values
//! in the run, each table gains a column per such axis after the mode, and the Shift×Lag
//! tables come once per mode and camera; the axes with one value are named once, under the
//! title. A stream's tables also give the frame age, the updates applied and the
//! Holm-adjusted p-values; an on-demand run's text is the paper grid's as it always was.

use std::fmt::Write as _;

use super::{Camera, Delay, PairedRow, Scope, Summary, SummaryRow};
use crate::pipeline::outcome::Outcome;
use crate::retarget::Mode;

/// The first line of `summary.md`.
pub const SUMMARY_MD_TITLE: &str = "# Shift×Lag summary";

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

/// The names of the camera axes that vary in the run (the columns a table gains).
fn axis_names(s: &Summary) -> Vec<&'static str> {
    s.cameras.first().map_or(Vec::new(), |c| {
        c.varying(&s.axes).into_iter().map(|(k, _)| k).collect()
    })
}

/// The heads ` period_ms | updates |` and rules `---|---|` of the varying axes' columns.
fn axis_head(s: &Summary) -> (String, String) {
    let names = axis_names(s);
    let head: String = names.iter().map(|n| format!(" {n} |")).collect();
    (head, "---|".repeat(names.len()))
}

/// The cells ` 33.3 | once |` of `camera` in the varying axes' columns.
fn axis_cells(s: &Summary, camera: &Camera) -> String {
    camera
        .varying(&s.axes)
        .into_iter()
        .map(|(_, v)| format!(" {v} |"))
        .collect()
}

/// ` (updates = once)` after a heading: the camera's values of the varying axes, or nothing.
fn camera_suffix(s: &Summary, camera: &Camera) -> String {
    let label = camera.label(&s.axes);
    if label.is_empty() {
        label
    } else {
        format!(" ({label})")
    }
}

/// What the columns of a camera's Shift×Lag table are: the stream's latency, or the lag.
fn column_axis(camera: &Camera) -> &'static str {
    if camera.is_stream() {
        "latency"
    } else {
        "lag"
    }
}

/// A Markdown table of `camera`'s cells with one row per shift and one column per delay
/// (lag or latency spec); `cell` gives the text of each cell ([`NO_VALUE`] where it gives
/// none).
fn shift_lag_table(
    md: &mut String,
    s: &Summary,
    camera: &Camera,
    cell: impl Fn(f64, &Delay) -> Option<String>,
) {
    let delays = s.delays_of(camera);
    let mut head = format!("| shift \\ {} |", column_axis(camera));
    let mut rule = "|---|".to_string();
    for d in &delays {
        let _ = write!(head, " {} |", d.label());
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    for sh in &s.shifts {
        let mut line = format!("| {sh} cm |");
        for d in &delays {
            let text = cell(*sh, d).unwrap_or_else(|| NO_VALUE.into());
            let _ = write!(line, " {text} |");
        }
        let _ = writeln!(md, "{line}");
    }
}

/// The overall rows of `mode`: one per camera it ran on.
fn overall_of<'a>(s: &'a Summary, mode: &'a Mode) -> impl Iterator<Item = &'a SummaryRow> {
    s.overall.iter().filter(move |r| r.mode == *mode)
}

/// The lines under the title: what the statistics are, for a stream the camera axes with one
/// value in the run, and a belt speed that is the run's only one.
fn md_intro(md: &mut String, s: &Summary) {
    md_statistics(md, s);
    if let Some(c) = s
        .cameras
        .first()
        .filter(|_| s.axes.moving && !s.axes.speed_cm_s)
    {
        let _ = writeln!(
            md,
            "Conveyor (one speed in this run): speed_cm_s = {}.\n",
            c.speed_cm_s
        );
    }
}

/// [`md_intro`]'s statistics and, for a stream, its camera axes with one value in the run.
fn md_statistics(md: &mut String, s: &Summary) {
    let total: u64 = s.overall.iter().map(|r| r.n).sum();
    let _ = write!(
        md,
        "{}\n\n{total} episodes; success rates with Wilson 95 % intervals (z = 1.959964). ",
        super::SUMMARY_MD_TITLE
    );
    if !s.axes.stream {
        let _ = writeln!(
            md,
            "Latency is the simulated hold N·Δt plus the measured retarget compute.\n"
        );
        return;
    }
    let _ = writeln!(md, "Latency is the time from the trigger to the first update the goals took (on demand the simulated hold N·Δt) plus the measured retarget compute. Frame age is an episode's mean age of its delivered frames when used (ms, after queueing), averaged over the episodes; updates applied, the mean count of updates the goals took. Paired p-values are also Holm-adjusted: over the run's overall comparisons, and over its per-cell ones.\n");
    let mut fixed_axes: Vec<String> = Vec::new();
    if let Some(c) = s.cameras.first() {
        let all = crate::experiment::report::CameraAxes {
            stream: true,
            period_ms: !s.axes.period_ms,
            latency: false,
            updates: !s.axes.updates,
            drop_prob: !s.axes.drop_prob,
            hold_prob: !s.axes.hold_prob,
            moving: false,
            speed_cm_s: false,
        };
        fixed_axes.extend(
            c.varying(&all)
                .into_iter()
                .map(|(k, v)| format!("{k} = {v}")),
        );
    }
    if let Some(d) = s.delays.first().filter(|_| !s.axes.latency) {
        fixed_axes.push(format!(
            "latency = {}",
            d.latency.as_deref().unwrap_or(NO_VALUE)
        ));
    }
    if !fixed_axes.is_empty() {
        let _ = writeln!(
            md,
            "Camera (one value each in this run): {}.\n",
            fixed_axes.join(", ")
        );
    }
}

/// The Markdown report.
pub fn summary_markdown(s: &Summary) -> String {
    let mut md = String::new();
    md_intro(&mut md, s);
    md_overall(&mut md, s);
    md_paired_overall(&mut md, s);
    for m in &s.modes {
        for r in overall_of(s, m) {
            let cam = &r.camera;
            let _ = writeln!(
                md,
                "\n## {m}{}: success rate by cell (rows: shift, columns: {})\n",
                camera_suffix(s, cam),
                column_axis(cam)
            );
            shift_lag_table(&mut md, s, cam, |sh, d| {
                s.cell(m, cam, sh, d)
                    .map(|c| format!("{:.2} [{:.2}, {:.2}]", c.success_rate, c.ci_low, c.ci_high))
            });
        }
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

/// `text` where the run has a stream row; nothing on demand (the paper's tables as they were).
fn if_stream<'a>(s: &Summary, text: &'a str) -> &'a str {
    if s.axes.stream {
        text
    } else {
        ""
    }
}

/// The "Overall by mode" table: one row per mode and camera.
fn md_overall(md: &mut String, s: &Summary) {
    let (head, rule) = axis_head(s);
    let stream_head = if_stream(s, " frame age (ms) | updates applied |");
    let stream_rule = if_stream(s, "---|---|");
    let _ = writeln!(md, "## Overall by mode\n\n| mode |{head} n | successes | success rate | 95 % CI | latency (ms) | compute (ms) | EE travel (m) |{stream_head} main failures |\n|---|{rule}---|---|---|---|---|---|---|{stream_rule}---|");
    for r in &s.overall {
        let age = fixed(r.frame_age_mean_ms, 1);
        let applied = fixed(r.updates_applied_mean, 2);
        let stream_cells = if_stream(s, &format!(" {age} | {applied} |")).to_string();
        let _ = writeln!(
            md,
            "| {} |{} {} | {} | {:.3} | [{:.3}, {:.3}] | {} | {} | {:.3} |{stream_cells} {} |",
            r.mode.name(),
            axis_cells(s, &r.camera),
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

/// The overall paired comparison of `uar-pf` with each mode, per camera (nothing without
/// `uar-pf`).
fn md_paired_overall(md: &mut String, s: &Summary) {
    let overall_pairs: Vec<&PairedRow> = s
        .paired
        .iter()
        .filter(|p| p.scope == Scope::Overall)
        .collect();
    if overall_pairs.is_empty() {
        return;
    }
    let (head, rule) = axis_head(s);
    let (holm_head, holm_rule) = (if_stream(s, " p (Holm) |"), if_stream(s, "---|"));
    let _ = writeln!(md, "\n## Paired comparison: uar-pf against each mode (exact McNemar)\n\n| other mode |{head} pairs | only uar-pf succeeded | only other succeeded | both | neither | p |{holm_head}\n|---|{rule}---|---|---|---|---|---|{holm_rule}");
    for p in overall_pairs {
        let holm = if_stream(s, &format!(" {:.3e} |", p.p_holm)).to_string();
        let counts = [p.pairs, p.pf_only, p.other_only, p.both, p.neither].map(|n| n.to_string());
        let (name, axes) = (p.other.name(), axis_cells(s, &p.camera));
        let counts = counts.join(" | ");
        let _ = writeln!(md, "| {name} |{axes} {counts} | {:.3e} |{holm}", p.p_value);
    }
}

/// Per other mode and camera, a Shift×Lag table of the paired counts and McNemar p.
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
        for r in overall_of(s, other) {
            let cam = &r.camera;
            let _ = writeln!(md, "\n### uar-pf vs {other}{}\n", camera_suffix(s, cam));
            shift_lag_table(md, s, cam, |sh, d| {
                cell_pairs
                    .iter()
                    .find(|p| {
                        p.other == *other
                            && p.camera == *cam
                            && p.shift_cm == Some(sh)
                            && p.lag_ms == Some(d.lag_ms)
                            && p.latency == d.latency
                    })
                    .map(|p| format!("{}/{} ({:.2})", p.pf_only, p.other_only, p.p_value))
            });
        }
    }
}

/// The outcome counts of each mode (per camera), one column per outcome.
fn md_outcomes(md: &mut String, s: &Summary) {
    let _ = writeln!(md, "\n## Outcomes by mode\n");
    let (mut head, rule) = axis_head(s);
    head.insert_str(0, "| mode |");
    let mut rule = format!("|---|{rule}");
    for o in Outcome::ALL {
        let _ = write!(head, " {} |", o.name());
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    for r in &s.overall {
        let counts: Vec<String> = r.outcomes.iter().map(|(_, c)| c.to_string()).collect();
        let cells = axis_cells(s, &r.camera);
        let _ = writeln!(md, "| {} |{cells} {} |", r.mode.name(), counts.join(" | "));
    }
}

/// The varying camera axes' columns of the printed table: the text of each cell of each
/// overall row (heads first), padded to the column's width, one leading space per cell.
fn printed_axis_cells(s: &Summary) -> Vec<String> {
    let heads: Vec<String> = axis_names(s).iter().map(|n| n.to_string()).collect();
    let mut cells: Vec<Vec<String>> = vec![heads];
    cells.extend(s.overall.iter().map(|r| {
        r.camera
            .varying(&s.axes)
            .into_iter()
            .map(|(_, v)| v)
            .collect()
    }));
    let widths: Vec<usize> = (0..cells[0].len())
        .map(|i| cells.iter().map(|c| c[i].len()).max().unwrap_or(0))
        .collect();
    cells
        .iter()
        .map(|c| {
            c.iter()
                .zip(&widths)
                .map(|(t, aw)| format!(" {t:<aw$}"))
                .collect()
        })
        .collect()
}

/// The per-mode overall table `ulag grid` prints at the end of a run: one line per mode (and
/// camera, with a column per camera axis that varies) with episodes, successes, success rate
/// and its Wilson 95 % interval, retarget latency (mean ± std, ms) and mean EE travel (m).
/// The mode column is as wide as the longest name, each axis column as its longest value.
pub fn overall_table(s: &Summary) -> String {
    let w = s
        .overall
        .iter()
        .map(|r| r.mode.name().len())
        .fold(9, usize::max);
    let axes = printed_axis_cells(s);
    let mut t = format!(
        "{:<w$}{} {:>6} {:>9} {:>8} {:>17} {:>16} {:>10}\n",
        "mode", axes[0], "n", "successes", "rate", "95% CI", "latency (ms)", "travel (m)"
    );
    for (r, a) in s.overall.iter().zip(&axes[1..]) {
        let _ = writeln!(
            t,
            "{:<w$}{a} {:>6} {:>9} {:>8.3} {:>17} {:>16} {:>10.3}",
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
