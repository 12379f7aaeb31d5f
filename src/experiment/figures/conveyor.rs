//! The figures of a run whose cube rides a conveyor (some row with `speed_cm_s` above 0),
//! drawn from `episodes.csv`:
//!
//! - `fig_conveyor_success` — success rate over belt speed (cm/s) × mean frame age (ms), one
//!   heat-map panel per mode on one shared colour scale, the rate and the episodes (shifts,
//!   seeds and the other camera axes pooled) written in each cell. The columns are the run's
//!   latency specs (or, on demand, its lags), ordered and labelled by the mean frame age of
//!   their episodes: a spec is one level of the grid, with the same episodes in every mode,
//!   while the per-episode mean ages of two specs can overlap (a log-normal's long tail
//!   reaches past a uniform's range), so bins of those ages would mix specs and leave unequal
//!   counts per cell;
//! - `fig_conveyor_lag` — the cube's offset from the grasp frame's centre at the first pad
//!   contact (`contact_offset_mm`) against v · age, the distance the belt moves the cube
//!   during the episode's mean frame age (mm), one panel per mode on one shared y range: the
//!   episodes as points (coloured by speed), the mean and median offset in bins of about equal
//!   counts, and the line offset = v · age (a grasp aimed where the frame saw the cube). An
//!   episode no pad touched has no offset and is not drawn; each panel counts them, and the
//!   rows without a frame age (on demand) as well.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::stream::{note, AgeBins};
use super::{both, colour_bar, e, mesh_chart, rate_color, seg_label, Axis, DrawResult};
use super::{TickLabels, SANS};
use crate::error::Result;
use crate::experiment::report::{sorted_unique, Delay, Summary};
use crate::experiment::stats::median;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;

/// The figures [`write_all`] writes (each as `.png` and `.svg`).
pub const FILES: [&str; 2] = ["fig_conveyor_success", "fig_conveyor_lag"];

/// The most bins of the v · age axis of `fig_conveyor_lag` (fewer where values tie).
pub const LAG_BINS: usize = 16;

/// The narrowest either figure is drawn (pixels): room for its title with few panels.
const MIN_WIDTH: u32 = 1000;

/// The most panels in a row of either figure.
const PANELS_PER_ROW: usize = 3;

/// A column of `fig_conveyor_success`: one of the run's delays and the mean frame age of its
/// episodes (ms; `None` where none has one, as on demand).
struct AgeColumn<'a> {
    delay: &'a Delay,
    age_ms: Option<f64>,
}

impl AgeColumn<'_> {
    /// Its tick label: the mean age (`146 ms`), or the lag where there is no age (`L = 0 ms`).
    fn label(&self) -> String {
        match self.age_ms {
            Some(a) => format!("{a:.0} ms"),
            None => format!("L = {} ms", self.delay.lag_ms),
        }
    }
}

/// The columns of `fig_conveyor_success`: the delays without a frame age first (by lag), then
/// those with one by their mean age.
fn age_columns<'a>(rows: &[EpisodeRecord], s: &'a Summary) -> Vec<AgeColumn<'a>> {
    let mut cols: Vec<AgeColumn> = s
        .delays
        .iter()
        .map(|d| {
            let ages: Vec<f64> = rows
                .iter()
                .filter(|r| d.holds(r))
                .filter_map(|r| r.frame_age_ms_mean)
                .collect();
            let age_ms = (!ages.is_empty()).then(|| ages.iter().sum::<f64>() / ages.len() as f64);
            AgeColumn { delay: d, age_ms }
        })
        .collect();
    cols.sort_by(|a, b| {
        let key = |c: &AgeColumn| (c.age_ms.is_some(), c.age_ms.unwrap_or(c.delay.lag_ms));
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
    });
    cols
}

/// The belt speeds of the rows (cm/s), ascending, each once.
fn speeds(rows: &[EpisodeRecord]) -> Vec<f64> {
    sorted_unique(rows.iter().map(|r| r.speed_cm_s).collect())
}

/// Successes and episodes of `mode` per (speed, column): `[speed][column]`.
fn success_tally(
    rows: &[EpisodeRecord],
    mode: &Mode,
    speeds: &[f64],
    cols: &[AgeColumn],
) -> Vec<Vec<(u64, u64)>> {
    let mut t = vec![vec![(0u64, 0u64); cols.len()]; speeds.len()];
    for r in rows.iter().filter(|r| r.mode == *mode) {
        let si = speeds.iter().position(|&v| v == r.speed_cm_s);
        let ci = cols.iter().position(|c| c.delay.holds(r));
        if let (Some(si), Some(ci)) = (si, ci) {
            t[si][ci].0 += r.success as u64;
            t[si][ci].1 += 1;
        }
    }
    t
}

/// The panel grid of `n` panels: (rows, columns).
fn panel_grid(n: usize) -> (usize, usize) {
    let cols = n.clamp(1, PANELS_PER_ROW);
    (n.max(1).div_ceil(cols), cols)
}

/// The size (pixels) of one panel of `fig_conveyor_success` for `cols` columns and `speeds`
/// rows of cells.
fn success_panel_size(cols: usize, speeds: usize) -> (u32, u32) {
    (
        (90 + 95 * cols as u32).max(300),
        (90 + 60 * speeds as u32).max(300),
    )
}

/// The second title line of `fig_conveyor_success`: which delay each column is.
fn columns_line(cols: &[AgeColumn]) -> String {
    let parts: Vec<String> = cols
        .iter()
        .filter(|c| c.age_ms.is_some())
        .map(|c| format!("{} = {}", c.label(), c.delay.label()))
        .collect();
    if parts.is_empty() {
        "Columns: the lags L (on demand: no frame age)".to_string()
    } else {
        format!(
            "Columns: each latency spec at its episodes' mean frame age ({})",
            parts.join(", ")
        )
    }
}

fn success_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[EpisodeRecord],
    s: &Summary,
) -> DrawResult {
    let cols = age_columns(rows, s);
    let line2 = columns_line(&cols);
    let lines = [
        ("Success rate over belt speed × mean frame age (one colour scale; shifts and seeds pooled)", 20),
        (line2.as_str(), 13),
    ];
    let body = super::titled_lines(root, 64, &lines)?;
    let (panels, bar) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(90));
    let speeds = speeds(rows);
    let areas = panels.split_evenly(panel_grid(s.modes.len()));
    for (area, m) in areas.iter().zip(&s.modes) {
        let tally = success_tally(rows, m, &speeds, &cols);
        success_panel(area, m, (&speeds, &cols), &tally)?;
    }
    colour_bar(&bar)
}

/// One mode's panel of `fig_conveyor_success`: mean frame age across, belt speed up, each cell
/// coloured by its success rate and labelled with it and its episodes.
fn success_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mode: &Mode,
    (speeds, cols): (&[f64], &[AgeColumn]),
    tally: &[Vec<(u64, u64)>],
) -> DrawResult {
    let names: Vec<String> = cols.iter().map(AgeColumn::label).collect();
    let speed_names: Vec<String> = speeds.iter().map(|v| TickLabels::Plain.label(*v)).collect();
    let (nc, ns) = (cols.len() as i32, speeds.len() as i32);
    let mut chart = ChartBuilder::on(area)
        .caption(mode.name(), (SANS, 18))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d((0..nc - 1).into_segmented(), (0..ns - 1).into_segmented())
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("mean frame age")
        .y_desc("belt speed (cm/s)")
        .x_label_formatter(&|v| seg_label(v, &names))
        .y_label_formatter(&|v| seg_label(v, &speed_names))
        .label_style((SANS, 13))
        .draw()
        .map_err(e)?;
    for (j, row) in tally.iter().enumerate() {
        for (i, &(k, n)) in row.iter().enumerate().filter(|(_, t)| t.1 > 0) {
            let rate = k as f64 / n as f64;
            let (x, y) = (i as i32, j as i32);
            let corners = [
                (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
            ];
            let fill = Rectangle::new(corners, rate_color(rate).filled());
            chart.draw_series(std::iter::once(fill)).map_err(e)?;
            let centre = Pos::new(HPos::Center, VPos::Center);
            let big = TextStyle::from((SANS, 14).into_font()).pos(centre);
            let small = TextStyle::from((SANS, 11).into_font()).pos(centre);
            let at = (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y));
            let cell = EmptyElement::at(at)
                + Text::new(format!("{rate:.2}"), (0, -7), big)
                + Text::new(format!("n = {n}"), (0, 9), small);
            chart.draw_series(std::iter::once(cell)).map_err(e)?;
        }
    }
    Ok(())
}

/// One episode of `fig_conveyor_lag`: v · age (mm), the contact offset (mm), the belt speed
/// (cm/s).
type LagPoint = (f64, f64, f64);

/// What one mode's panel of `fig_conveyor_lag` shows: its points, and its episodes left out
/// because no pad touched the cube, or because they have no frame age.
struct LagPanel<'a> {
    mode: &'a Mode,
    points: Vec<LagPoint>,
    no_contact: usize,
    no_age: usize,
}

impl<'a> LagPanel<'a> {
    fn of(rows: &[EpisodeRecord], mode: &'a Mode) -> Self {
        let mut p = Self {
            mode,
            points: Vec::new(),
            no_contact: 0,
            no_age: 0,
        };
        for r in rows.iter().filter(|r| r.mode == *mode) {
            match (r.frame_age_ms_mean, r.contact_offset_mm) {
                (None, _) => p.no_age += 1,
                (Some(_), None) => p.no_contact += 1,
                // cm/s × ms = 10⁻² mm.
                (Some(age), Some(off)) => {
                    p.points
                        .push((r.speed_cm_s * age / 100.0, off, r.speed_cm_s))
                }
            }
        }
        p
    }

    /// Its caption: the mode, and the episodes it leaves out.
    fn caption(&self) -> String {
        let total = self.points.len() + self.no_contact + self.no_age;
        let mut c = format!(
            "{}: {} of {total} without pad contact",
            self.mode.name(),
            self.no_contact
        );
        if self.no_age > 0 {
            c.push_str(&format!(", {} without frame age", self.no_age));
        }
        c
    }

    /// Per bin of `bins` with points: (mean v · age, mean offset, median offset), mm.
    fn binned(&self, bins: &AgeBins) -> Vec<(f64, f64, f64)> {
        let mut per: Vec<Vec<(f64, f64)>> = vec![Vec::new(); bins.len()];
        for &(x, y, _) in &self.points {
            per[bins.of(x)].push((x, y));
        }
        per.into_iter()
            .filter(|b| !b.is_empty())
            .map(|b| {
                let n = b.len() as f64;
                let mut ys: Vec<f64> = b.iter().map(|p| p.1).collect();
                // Sorted by the median, so the mean sums them in ascending order.
                let median = median(&mut ys).unwrap_or(f64::NAN);
                let mean_x = b.iter().map(|p| p.0).sum::<f64>() / n;
                (mean_x, ys.iter().sum::<f64>() / n, median)
            })
            .collect()
    }
}

/// The colour of belt speed `k` (its index among the run's speeds; the still belt grey).
fn speed_color(k: usize) -> RGBColor {
    const C: [u32; 5] = [0x8c8c8c, 0x1f77b4, 0xff7f0e, 0xd62728, 0x9467bd];
    super::palette(&C, k)
}

/// The shared axes of `fig_conveyor_lag`: v · age (mm) across, offset (mm) up, from 0 to a
/// twentieth past the largest value of any panel (v · age from a little below 0, so that the
/// still belt's points, all at 0, stand clear of the axis).
fn lag_axes(panels: &[LagPanel]) -> (Axis, Axis) {
    let most = |f: fn(&LagPoint) -> f64| {
        panels
            .iter()
            .flat_map(|p| &p.points)
            .map(f)
            .fold(0.0f64, f64::max)
            .max(1.0)
            * 1.05
    };
    let axis = |lo: f64, hi: f64| Axis {
        range: lo..hi,
        ticks: TickLabels::Plain,
        max_labels: 8,
    };
    let x = most(|p| p.0);
    (axis(-0.02 * x, x), axis(0.0, most(|p| p.1)))
}

/// The three lines of a `fig_conveyor_lag` panel, black or dark grey over the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LagLine {
    /// The mean offset per bin of v · age.
    Mean,
    /// The median offset per bin.
    Median,
    /// Offset = v · age: where a grasp aimed at the cube as its frame saw it meets it.
    Aimed,
}

impl LagLine {
    const ALL: [LagLine; 3] = [LagLine::Mean, LagLine::Median, LagLine::Aimed];

    fn label(self) -> &'static str {
        match self {
            LagLine::Mean => "mean offset",
            LagLine::Median => "median offset",
            LagLine::Aimed => "offset = v · age",
        }
    }

    /// Its colour, stroke width and dash (segment and gap, pixels; `None` for a solid line).
    fn stroke(self) -> (RGBColor, u32, Option<(u32, u32)>) {
        match self {
            LagLine::Mean => (BLACK, 3, None),
            LagLine::Median => (RGBColor(60, 60, 60), 2, Some((8, 4))),
            LagLine::Aimed => (BLACK, 1, Some((2, 5))),
        }
    }

    /// Draw it through `pts` (v · age, offset; mm) on `chart`, the mean with its points marked.
    fn draw<'a, DB: DrawingBackend + 'a>(
        self,
        chart: &mut super::ValueChart<'a, DB>,
        pts: Vec<(f64, f64)>,
    ) -> DrawResult {
        let (c, w, dash) = self.stroke();
        let style = c.stroke_width(w);
        match dash {
            None => chart.draw_series(LineSeries::new(pts, style).point_size(3)),
            Some((d, gap)) => chart.draw_series(DashedLineSeries::new(pts, d, gap, style)),
        }
        .map_err(e)?;
        Ok(())
    }

    /// Its legend key: 20 pixels of it from (`x`, `y`) on `root`.
    fn key<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, Shift>,
        (x, y): (i32, i32),
    ) -> DrawResult {
        let (c, w, dash) = self.stroke();
        let (d, gap) = dash.map_or((20, 0), |(d, g)| (d as i32, g as i32));
        let mut at = x;
        while at < x + 20 {
            let end = (at + d).min(x + 20);
            let seg = PathElement::new(vec![(at, y), (end, y)], c.stroke_width(w));
            root.draw(&seg).map_err(e)?;
            at = end + gap;
        }
        Ok(())
    }
}

/// The legend of `fig_conveyor_lag`, in one row at height `y` (pixels) of `root`: the belt
/// speeds' colours, then the lines ([`LagLine`]).
fn lag_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    y: i32,
    speeds: &[f64],
) -> DrawResult {
    let style = TextStyle::from((SANS, 13).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let mut x = 10;
    let keys = speeds
        .iter()
        .enumerate()
        .map(|(k, v)| (Some(k), format!("{} cm/s", TickLabels::Plain.label(*v))));
    let lines = LagLine::ALL.iter().map(|l| (None, l.label().to_string()));
    for (i, (speed, label)) in keys.chain(lines).enumerate() {
        match speed {
            Some(k) => root
                .draw(&Circle::new((x + 10, y), 4, speed_color(k).filled()))
                .map_err(e)?,
            None => LagLine::ALL[i - speeds.len()].key(root, (x, y))?,
        }
        root.draw(&Text::new(label.clone(), (x + 26, y), style.clone()))
            .map_err(e)?;
        let (w, _) = root.estimate_text_size(&label, &style).map_err(e)?;
        x += 26 + w as i32 + 22;
    }
    Ok(())
}

fn lag_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[EpisodeRecord],
    s: &Summary,
) -> DrawResult {
    let lines = [
        ("Cube offset at the first pad contact vs v · age (belt speed × the episode's mean frame age)", 20),
        ("Points: the episodes a pad touched, by belt speed; lines: the mean and median offset in bins of about equal counts of v · age. One y range for all panels.", 13),
    ];
    let body = super::titled_lines(root, 84, &lines)?;
    let speeds = speeds(rows);
    lag_legend(root, 70, &speeds)?;
    let panels: Vec<LagPanel> = s.modes.iter().map(|m| LagPanel::of(rows, m)).collect();
    let xs: Vec<f64> = panels.iter().flat_map(|p| &p.points).map(|p| p.0).collect();
    if xs.is_empty() {
        return note(
            &body,
            "no episode has both a pad contact and a frame age (contact_offset_mm, frame_age_ms_mean)",
        );
    }
    let bins = AgeBins::over(&xs, LAG_BINS);
    let axes = lag_axes(&panels);
    let areas = body.split_evenly(panel_grid(panels.len()));
    for (area, p) in areas.iter().zip(&panels) {
        lag_panel(area, p, (&bins, &axes, &speeds))?;
    }
    Ok(())
}

/// One mode's panel of `fig_conveyor_lag`: its points, coloured by belt speed, and its lines.
fn lag_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &LagPanel,
    (bins, (x, y), speeds): (&AgeBins, &(Axis, Axis), &[f64]),
) -> DrawResult {
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(p.caption(), (SANS, 15))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(50);
    let labels = ("v · mean frame age (mm)", "contact offset (mm)");
    let mut chart = mesh_chart(&mut builder, (x, y), labels, 12, false)?;
    for (k, &v) in speeds.iter().enumerate() {
        let c = speed_color(k).mix(0.4).filled();
        let dots = p.points.iter().filter(|q| q.2 == v);
        chart
            .draw_series(dots.map(|q| Circle::new((q.0, q.1), 2, c)))
            .map_err(e)?;
    }
    let binned = p.binned(bins);
    let reach = x.range.end.min(y.range.end);
    for line in LagLine::ALL {
        let pts = match line {
            LagLine::Mean => binned.iter().map(|b| (b.0, b.1)).collect(),
            LagLine::Median => binned.iter().map(|b| (b.0, b.2)).collect(),
            LagLine::Aimed => vec![(0.0, 0.0), (reach, reach)],
        };
        line.draw(&mut chart, pts)?;
    }
    Ok(())
}

/// Write the conveyor figures ([`FILES`]), PNG and SVG, into `dir`.
pub fn write_all(dir: &Path, rows: &[EpisodeRecord], s: &Summary) -> Result<()> {
    let (gr, gc) = panel_grid(s.modes.len());
    let (pw, ph) = success_panel_size(s.delays.len(), speeds(rows).len());
    let size = ((pw * gc as u32 + 90).max(MIN_WIDTH), 64 + ph * gr as u32);
    figure!(dir, FILES[0], size, |r| success_figure(r, rows, s))?;
    let size = ((400 * gc as u32).max(MIN_WIDTH), 84 + 340 * gr as u32);
    figure!(dir, FILES[1], size, |r| lag_figure(r, rows, s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::report::summarize;
    use crate::experiment::report::tests::{row, stream_row, stream_rows};
    use crate::sim::stream::UpdatePolicy;

    /// `mode`'s stream episode of `seed` (frame age 66 + 5 + seed ms under `fixed:66`) on a
    /// belt of `speed` cm/s, a pad touching the cube `offset` mm from the grasp centre.
    fn on_belt(
        mode: Mode,
        spec: &str,
        seed: u32,
        speed: f64,
        offset: Option<f64>,
    ) -> EpisodeRecord {
        EpisodeRecord {
            speed_cm_s: speed,
            contact_offset_mm: offset,
            ..stream_row(mode, spec, UpdatePolicy::EveryFrame, seed, seed % 2 == 0)
        }
    }

    #[test]
    fn v_age_is_in_millimetres_and_the_episodes_left_out_are_counted() {
        let rows = vec![
            on_belt(Mode::UarPf, "fixed:66", 0, 10.0, Some(4.0)),
            on_belt(Mode::UarPf, "fixed:66", 1, 2.0, Some(1.5)),
            on_belt(Mode::UarPf, "fixed:66", 2, 10.0, None),
            EpisodeRecord {
                speed_cm_s: 10.0,
                contact_offset_mm: Some(2.0),
                ..row(Mode::UarPf, 2.0, 0.0, 3, true)
            },
            on_belt(Mode::Nearest, "fixed:66", 0, 10.0, Some(9.0)),
        ];
        let p = LagPanel::of(&rows, &Mode::UarPf);
        // 10 cm/s for 71 ms: 7.1 mm; 2 cm/s for 72 ms: 1.44 mm.
        let want = [(7.1, 4.0, 10.0), (1.44, 1.5, 2.0)];
        assert_eq!(p.points.len(), 2);
        for (got, want) in p.points.iter().zip(want) {
            assert!((got.0 - want.0).abs() < 1e-9 && got.1 == want.1 && got.2 == want.2);
        }
        assert_eq!((p.no_contact, p.no_age), (1, 1));
        assert_eq!(
            p.caption(),
            "uar-pf: 1 of 4 without pad contact, 1 without frame age"
        );
        let nearest = LagPanel::of(&rows, &Mode::Nearest);
        assert_eq!(nearest.caption(), "nearest: 0 of 1 without pad contact");
    }

    #[test]
    fn the_binned_line_holds_each_bins_mean_and_median() {
        let p = LagPanel {
            mode: &Mode::Nearest,
            points: vec![
                (0.0, 1.0, 0.0),
                (0.0, 2.0, 0.0),
                (0.0, 3.0, 0.0),
                (0.0, 10.0, 0.0),
                (8.0, 5.0, 5.0),
                (9.0, 7.0, 5.0),
            ],
            no_contact: 0,
            no_age: 0,
        };
        let bins = AgeBins::over(&[0.0, 0.0, 0.0, 0.0, 8.0, 9.0], LAG_BINS);
        assert_eq!(p.binned(&bins), [(0.0, 4.0, 2.5), (8.5, 6.0, 6.0)]);
    }

    #[test]
    fn the_columns_go_by_mean_frame_age_and_the_cells_by_speed() {
        let mut rows: Vec<EpisodeRecord> = (0..4)
            .map(|seed| {
                on_belt(
                    Mode::UarPf,
                    "uniform:100:250",
                    seed,
                    5.0 * (seed % 2) as f64,
                    None,
                )
            })
            .collect();
        rows.extend(
            (0..4)
                .map(|seed| on_belt(Mode::UarPf, "fixed:66", seed, 5.0 * (seed % 2) as f64, None)),
        );
        rows.push(row(Mode::UarPf, 2.0, 0.0, 0, false));
        let s = summarize(&rows);
        let cols = age_columns(&rows, &s);
        // Ages 66 + 5 + seed and 175 + 5 + seed ms, seeds 0..4; on demand, no age.
        let ages: Vec<Option<f64>> = cols.iter().map(|c| c.age_ms).collect();
        assert_eq!(ages, [None, Some(72.5), Some(181.5)]);
        assert_eq!(cols[0].label(), "L = 0 ms");
        let at = |age_ms| {
            AgeColumn {
                delay: cols[1].delay,
                age_ms: Some(age_ms),
            }
            .label()
        };
        assert_eq!(
            (at(70.96), at(146.2)),
            ("71 ms".to_string(), "146 ms".to_string())
        );
        assert_eq!(cols[1].delay.latency.as_deref(), Some("fixed:66"));
        let speeds = speeds(&rows);
        assert_eq!(speeds, [0.0, 5.0]);
        // Seeds 0 and 2 (still) succeed, 1 and 3 (moving) fail; the on-demand row fails.
        let t = success_tally(&rows, &Mode::UarPf, &speeds, &cols);
        assert_eq!(t, [[(0, 1), (2, 2), (2, 2)], [(0, 0), (0, 2), (0, 2)]]);
        assert!(success_tally(&rows, &Mode::None, &speeds, &cols)
            .iter()
            .flatten()
            .all(|c| c.1 == 0));
    }

    /// Written only where a cube moves: a still stream run gets neither figure.
    #[test]
    fn the_figures_come_with_a_moving_belt_only() {
        let t = tempfile::tempdir().unwrap();
        let exists =
            |name: &str| ["png", "svg"].map(|ext| t.path().join(format!("{name}.{ext}")).is_file());
        let mut rows = stream_rows();
        super::super::write_all(t.path(), &rows, &summarize(&rows)).unwrap();
        assert!(FILES.iter().all(|f| exists(f) == [false, false]));
        for r in rows.iter_mut().filter(|r| r.seed % 2 == 1) {
            r.speed_cm_s = 5.0;
            r.contact_offset_mm = Some(r.seed as f64);
        }
        super::super::write_all(t.path(), &rows, &summarize(&rows)).unwrap();
        assert!(FILES.iter().all(|f| exists(f) == [true, true]));
    }
}
