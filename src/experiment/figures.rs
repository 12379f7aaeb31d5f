//! The figures of a run, as PNG and SVG (plotters, no system libraries; the font is embedded):
//!
//! - `fig2_success_heatmap` — the paper's Fig. 2: success rate over shift × lag (a stream's
//!   latency specs on the lag axis), one panel per mode, a row of panels per camera where the
//!   run has several, one shared colour scale, the rate written in each cell;
//! - `fig3_latency` — the paper's Fig. 3: retarget latency (simulated hold plus measured
//!   compute) against the injected lag (a stream: the requested mean latency), mean with ±1
//!   std error bars, per mode (and camera, dashed after the first);
//! - `success_vs_shift` — success rate against shift, one panel per lag or latency spec (a
//!   row per camera), with Wilson 95 % bands;
//! - `failure_breakdown` — outcome shares per mode (and camera), stacked;
//! - with stream rows, the figures of the `stream` submodule: success against frame age, and the
//!   realised latencies against the requested distributions;
//! - with a moving cube (a conveyor speed above 0 in some row), the figures of the `conveyor`
//!   submodule: `fig_conveyor_success` (success over belt speed × mean frame age, a heat map
//!   per mode on the shared colour scale) and `fig_conveyor_lag` (the cube's offset at the
//!   first pad contact against v · age, a panel per mode).
//!
//! The drawing helpers here (the embedded font, a titled area, the PNG and SVG pair) are shared
//! with the calibration figures.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{Error, Result};
use crate::experiment::report::{Camera, Delay, Summary};
use crate::experiment::stats::mean_std;
use crate::pipeline::outcome::Outcome;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;
use crate::sim::stream::LatencySpec;

/// [`both`] with one drawing expression for the PNG and the SVG backend: `figure!(dir, name,
/// size, |r| draw(r))`.
macro_rules! figure {
    ($dir:expr, $name:expr, $size:expr, |$r:ident| $draw:expr) => {
        both($dir, $name, $size, |$r| $draw, |$r| $draw)
    };
}

mod conveyor;
mod stream;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
pub(crate) const SANS: &str = "sans-serif";

pub(crate) fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font; registration cannot fail on it.
        let _ = plotters::style::register_font(SANS, FontStyle::Normal, FONT);
    });
}

/// Colour `i` of a cyclic palette of 0xRRGGBB values.
fn palette(colors: &[u32], i: usize) -> RGBColor {
    let [_, r, g, b] = colors[i % colors.len()].to_be_bytes();
    RGBColor(r, g, b)
}

/// Colour of each mode (paper order).
fn mode_color(i: usize) -> RGBColor {
    const C: [u32; 6] = [0x787878, 0x1f77b4, 0xff7f0e, 0x2ca02c, 0xd62728, 0x9467bd];
    palette(&C, i)
}

/// Colour of each outcome.
fn outcome_color(i: usize) -> RGBColor {
    const C: [u32; 11] = [
        0x2ca02c, 0xd62728, 0x8c564b, 0xffbb78, 0x9467bd, 0x7f7f7f, 0xe377c2, 0x1f77b4, 0xbcbd22,
        0x17becf, 0x000000,
    ];
    palette(&C, i)
}

/// The shared success-rate colour scale: red (0) through yellow (0.5) to green (1).
fn rate_color(r: f64) -> RGBColor {
    let r = if r.is_finite() {
        r.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let lerp = |a: u8, b: u8, t: f64| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    let (lo, mid, hi) = (
        (215u8, 48u8, 39u8),
        (254u8, 224u8, 139u8),
        (26u8, 152u8, 80u8),
    );
    if r < 0.5 {
        let t = r / 0.5;
        RGBColor(
            lerp(lo.0, mid.0, t),
            lerp(lo.1, mid.1, t),
            lerp(lo.2, mid.2, t),
        )
    } else {
        let t = (r - 0.5) / 0.5;
        RGBColor(
            lerp(mid.0, hi.0, t),
            lerp(mid.1, hi.1, t),
            lerp(mid.2, hi.2, t),
        )
    }
}

/// What a drawing function returns: its error as text (see [`e`]).
pub(crate) type DrawResult = std::result::Result<(), String>;

/// The label of a segmented axis value: the `i`-th name at the centre of segment `i`.
fn seg_label<T: std::fmt::Display>(v: &SegmentValue<i32>, names: &[T]) -> String {
    match v {
        SegmentValue::CenterOf(i) => names
            .get(*i as usize)
            .map_or(String::new(), |n| n.to_string()),
        _ => String::new(),
    }
}

/// A plotters error as the text of a [`DrawResult`].
pub(crate) fn e<T: std::fmt::Display>(x: T) -> String {
    x.to_string()
}

/// How an axis writes its tick labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TickLabels {
    /// Whole numbers, for counts and milliseconds: `50`, never `50.0`. A tick that falls
    /// between whole numbers gets no label ([`Axis::whole`] keeps plotters from placing one).
    Whole,
    /// Shares and rates (dimensionless, 0 to 1), one decimal: `0.2`.
    Share,
    /// The shortest decimal of the tick, for lengths such as shifts (cm): `2`, `2.5`.
    Plain,
}

impl TickLabels {
    fn label(self, v: f64) -> String {
        match self {
            TickLabels::Whole => {
                let r = v.round();
                if (v - r).abs() <= 1e-9 * r.abs().max(1.0) {
                    format!("{}", r as i64)
                } else {
                    String::new()
                }
            }
            TickLabels::Share => format!("{v:.1}"),
            // Rounding to 1e-6 drops the float noise of tick arithmetic; + 0.0 turns -0 into 0.
            TickLabels::Plain => format!("{}", (v * 1e6).round() / 1e6 + 0.0),
        }
    }
}

/// A value axis: its range (in the axis's unit), how its ticks are labelled, and the most
/// labels plotters may place (it picks steps of 1, 2 or 5 × 10^k within that many).
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    range: std::ops::Range<f64>,
    ticks: TickLabels,
    max_labels: usize,
}

impl Axis {
    /// An axis of a whole-number quantity (counts, ms) over `lo..hi`: at most one label per
    /// whole number in the range (and at most 11), so plotters' step is never below 1.
    fn whole(lo: f64, hi: f64) -> Axis {
        let wholes = ((hi - lo).floor().max(0.0) as usize).saturating_add(1);
        Axis {
            range: lo..hi,
            ticks: TickLabels::Whole,
            max_labels: wholes.clamp(2, 11),
        }
    }

    /// The share axis of the failure breakdown: stacked shares end at exactly 1.
    fn share() -> Axis {
        Axis {
            range: 0.0..1.0,
            ticks: TickLabels::Share,
            max_labels: 6,
        }
    }
}

/// The x (injected lag, ms) and y (retarget latency, ms) axes of Fig. 3, for lags `lags` and
/// the largest mean + std `ymax` (ms); 30 ms of room either side of the outer lags.
fn latency_axes(lags: &[f64], ymax: f64) -> (Axis, Axis) {
    let (lo, hi) = (
        lags.first().copied().unwrap_or(0.0),
        lags.last().copied().unwrap_or(400.0),
    );
    (
        Axis::whole(lo - 30.0, hi + 30.0),
        Axis::whole(0.0, ymax.max(10.0) * 1.1),
    )
}

/// The x (shift, cm) and y (success rate) axes of one `success_vs_shift` panel.
fn shift_axes(shifts: &[f64]) -> (Axis, Axis) {
    let (lo, hi) = (
        shifts.first().copied().unwrap_or(0.0),
        shifts.last().copied().unwrap_or(10.0),
    );
    let x = Axis {
        range: lo - 0.5..hi + 0.5,
        ticks: TickLabels::Plain,
        max_labels: 11,
    };
    let y = Axis {
        range: 0.0..1.05,
        ticks: TickLabels::Share,
        max_labels: 11,
    };
    (x, y)
}

/// A chart over two value axes.
type ValueChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart over two value axes, its mesh drawn with their labels.
fn value_chart<'a, DB: DrawingBackend>(
    builder: &mut ChartBuilder<'a, '_, DB>,
    axes: (&Axis, &Axis),
    descs: (&str, &str),
    label_size: u32,
) -> std::result::Result<ValueChart<'a, DB>, String> {
    mesh_chart(builder, axes, descs, label_size, true)
}

/// [`value_chart`], with the light mesh lines between the labelled ones where `light` (a
/// dense scatter reads better, and its PNG is half the size, without them).
fn mesh_chart<'a, DB: DrawingBackend>(
    builder: &mut ChartBuilder<'a, '_, DB>,
    (x, y): (&Axis, &Axis),
    (x_desc, y_desc): (&str, &str),
    label_size: u32,
    light: bool,
) -> std::result::Result<ValueChart<'a, DB>, String> {
    let mut chart = builder
        .build_cartesian_2d(x.range.clone(), y.range.clone())
        .map_err(e)?;
    let (fx, fy) = (x.ticks, y.ticks);
    let (x_label, y_label) = (|v: &f64| fx.label(*v), |v: &f64| fy.label(*v));
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(x.max_labels)
        .y_labels(y.max_labels)
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((SANS, label_size));
    if !light {
        mesh.light_line_style(TRANSPARENT);
    }
    mesh.draw().map_err(e)?;
    Ok(chart)
}

/// Fill `root` white, write `title` in a 40-pixel strip at its top; the area below it.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> std::result::Result<DrawingArea<DB, Shift>, String> {
    root.fill(&WHITE).map_err(e)?;
    let (strip, body) = root.split_vertically(40);
    strip
        .draw(&Text::new(title, (10, 10), (SANS, 20).into_font()))
        .map_err(e)?;
    Ok(body)
}

/// Fill `root` white, write `lines` (text, font size), 26 pixels apart, in a strip of
/// `height` pixels at its top; the area below it.
fn titled_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    height: u32,
    lines: &[(&str, u32)],
) -> std::result::Result<DrawingArea<DB, Shift>, String> {
    root.fill(&WHITE).map_err(e)?;
    let (strip, body) = root.split_vertically(height);
    for (i, (text, size)) in lines.iter().enumerate() {
        let at = (10, 8 + 26 * i as i32);
        strip
            .draw(&Text::new(*text, at, (SANS, *size).into_font()))
            .map_err(e)?;
    }
    Ok(body)
}

/// The episodes per cell, for the heatmap's title: `50` or, where cells differ, `40–50`.
fn seeds_per_cell(s: &Summary) -> String {
    let lo = s.cells.iter().map(|c| c.n).min().unwrap_or(0);
    let hi = s.cells.iter().map(|c| c.n).max().unwrap_or(0);
    if lo == hi {
        lo.to_string()
    } else {
        format!("{lo}–{hi}")
    }
}

/// What the lag axis of the run's tables holds: lags (on demand), latency specs (a stream),
/// or both.
fn delay_axis_name(s: &Summary) -> &'static str {
    match (
        s.cameras.iter().any(|c| !c.is_stream()),
        s.cameras.iter().any(Camera::is_stream),
    ) {
        (true, true) => "lag or latency",
        (false, true) => "latency",
        _ => "lag",
    }
}

/// A panel's caption: `what`, and the camera's values of the varying axes where there are.
fn panel_caption(s: &Summary, what: &str, camera: &Camera) -> String {
    let label = camera.label(&s.axes);
    if label.is_empty() {
        what.to_string()
    } else {
        format!("{what} · {label}")
    }
}

/// The most delays (lag or latency columns) any camera of the run has.
fn most_delays(s: &Summary) -> usize {
    s.cameras
        .iter()
        .map(|c| s.delays_of(c).len())
        .max()
        .unwrap_or(0)
}

/// The size (pixels) of one panel of Fig. 2: 300 × 360, wider where a stream's latency
/// specs (long labels) need the room.
fn heatmap_panel_size(s: &Summary) -> (u32, u32) {
    let w = if s.axes.stream {
        (70 + 110 * most_delays(s) as u32).max(300)
    } else {
        300
    };
    (w, 360)
}

fn heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let title = if s.axes.stream {
        format!(
            "Success rate over shift × {} ({} seeds/cell; shared colour scale)",
            delay_axis_name(s),
            seeds_per_cell(s)
        )
    } else {
        format!(
            "Success rate over Shift×Lag ({} seeds/cell; shared colour scale)",
            seeds_per_cell(s)
        )
    };
    let body = titled(root, &title)?;
    let (panels, bar) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(90));
    let nm = s.modes.len().max(1);
    let areas = panels.split_evenly((s.cameras.len().max(1), nm));
    for (ci, camera) in s.cameras.iter().enumerate() {
        for (mi, m) in s.modes.iter().enumerate() {
            heatmap_panel(&areas[ci * nm + mi], s, m, camera)?;
        }
    }
    colour_bar(&bar)
}

/// One mode's panel of Fig. 2 on one camera: lag (ms) or latency spec across, shift (cm) up,
/// each cell coloured by its success rate and labelled with it.
fn heatmap_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Summary,
    mode: &Mode,
    camera: &Camera,
) -> DrawResult {
    let delays = s.delays_of(camera);
    let names: Vec<String> = delays
        .iter()
        .map(|d| match camera.is_stream() {
            true => d.label(),
            false => d.lag_ms.to_string(),
        })
        .collect();
    let (nl, ns) = (delays.len() as i32, s.shifts.len() as i32);
    let mut chart = ChartBuilder::on(area)
        .caption(panel_caption(s, mode.name(), camera), (SANS, 18))
        .margin(6)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((0..nl - 1).into_segmented(), (0..ns - 1).into_segmented())
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(if camera.is_stream() {
            "latency"
        } else {
            "lag (ms)"
        })
        .y_desc("shift (cm)")
        .x_label_formatter(&|v| seg_label(v, &names))
        .y_label_formatter(&|v| seg_label(v, &s.shifts))
        .label_style((SANS, 13))
        .draw()
        .map_err(e)?;
    for (i, d) in delays.iter().enumerate() {
        for (j, sh) in s.shifts.iter().enumerate() {
            let Some(c) = s.cell(mode, camera, *sh, d) else {
                continue;
            };
            let (x, y) = (i as i32, j as i32);
            let corners = [
                (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
            ];
            let fill = Rectangle::new(corners, rate_color(c.success_rate).filled());
            chart.draw_series(std::iter::once(fill)).map_err(e)?;
            let style =
                TextStyle::from((SANS, 14).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
            let at = (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y));
            let text = Text::new(format!("{:.2}", c.success_rate), at, style);
            chart.draw_series(std::iter::once(text)).map_err(e)?;
        }
    }
    Ok(())
}

/// The shared colour scale of Fig. 2 (success rate 0 to 1).
fn colour_bar<DB: DrawingBackend>(bar: &DrawingArea<DB, Shift>) -> DrawResult {
    let mut cb = ChartBuilder::on(bar)
        .margin_top(40)
        .margin_bottom(46)
        .margin_right(10)
        .y_label_area_size(40)
        .build_cartesian_2d(0f64..1.0, 0f64..1.0)
        .map_err(e)?;
    let share = TickLabels::Share;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_formatter(&|v| share.label(*v))
        .label_style((SANS, 12))
        .draw()
        .map_err(e)?;
    cb.draw_series((0..100).map(|k| {
        let y = k as f64 / 100.0;
        Rectangle::new(
            [(0.0, y), (1.0, y + 0.0101)],
            rate_color(y + 0.005).filled(),
        )
    }))
    .map_err(e)?;
    Ok(())
}

/// One series of Fig. 3: a mode (its index in the run's modes) on a camera (its index in the
/// run's cameras), its legend label, and (x, mean, std) of the retarget latency (ms) per
/// delay (x: [`delay_x`]).
struct LatencySeries {
    mode: usize,
    camera: usize,
    label: String,
    pts: Vec<(f64, f64, f64)>,
}

/// Where a delay sits on Fig. 3's x axis (ms): the lag L on demand; on a stream the requested
/// latency's mean (plus any lag), `None` where its spec cannot be read (an `empirical:` file
/// that is gone).
fn delay_x(d: &Delay) -> Option<f64> {
    match &d.latency {
        None => Some(d.lag_ms),
        Some(spec) => LatencySpec::parse(spec)
            .ok()
            .map(|l| l.mean_ms() + d.lag_ms),
    }
}

/// The points of `mode` on `camera`: (x, mean, std) of the retarget latency (ms) per delay
/// with values.
fn latency_points(
    rows: &[EpisodeRecord],
    s: &Summary,
    mode: &Mode,
    camera: &Camera,
) -> Vec<(f64, f64, f64)> {
    s.delays_of(camera)
        .into_iter()
        .filter_map(|d| {
            let x = delay_x(d)?;
            let v: Vec<f64> = rows
                .iter()
                .filter(|r| r.mode == *mode && camera.holds(r) && d.holds(r))
                .filter_map(|r| r.retarget_latency_ms.map(|x| x + r.retarget_compute_ms))
                .collect();
            let (mean, std) = mean_std(&v);
            (!v.is_empty()).then_some((x, mean, std))
        })
        .collect()
}

/// The latency series of every mode on every camera it ran on, and the largest mean + std
/// among them (ms).
fn latency_series(rows: &[EpisodeRecord], s: &Summary) -> (Vec<LatencySeries>, f64) {
    let mut series = Vec::new();
    for (mi, m) in s.modes.iter().enumerate() {
        for (ci, camera) in s.cameras.iter().enumerate() {
            if !s
                .overall
                .iter()
                .any(|r| r.mode == *m && r.camera == *camera)
            {
                continue;
            }
            series.push(LatencySeries {
                mode: mi,
                camera: ci,
                label: panel_caption(s, m.name(), camera),
                pts: latency_points(rows, s, m, camera),
            });
        }
    }
    let ymax = series
        .iter()
        .flat_map(|x| &x.pts)
        .fold(0.0f64, |a, p| a.max(p.1 + p.2));
    (series, ymax)
}

/// Fig. 3's caption and x-axis description for the run's delays.
fn latency_words(s: &Summary) -> (&'static str, &'static str) {
    match delay_axis_name(s) {
        "lag" => (
            "Retarget latency vs injected lag (mean ± std)",
            "injected lag L (ms)",
        ),
        "latency" => (
            "Retarget latency vs requested latency (mean ± std)",
            "requested mean latency (ms)",
        ),
        _ => (
            "Retarget latency vs injected lag or requested latency (mean ± std)",
            "lag L or requested mean latency (ms)",
        ),
    }
}

/// Draw one series of Fig. 3 in colour `c`, shifted by `dx` (ms): its line (solid for the
/// first camera, dashed for the others) labelled for the legend, and its ±1 std bars.
fn latency_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut ValueChart<'a, DB>,
    x: &LatencySeries,
    c: RGBColor,
    dx: f64,
) -> DrawResult {
    let pts = x.pts.iter().map(|p| (p.0 + dx, p.1));
    let style = c.stroke_width(2);
    let anno = if x.camera == 0 {
        chart.draw_series(LineSeries::new(pts, style)).map_err(e)?
    } else {
        let dash = 10 / x.camera as u32 + 2;
        chart
            .draw_series(DashedLineSeries::new(pts, dash, 4, style))
            .map_err(e)?
    };
    anno.label(x.label.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    chart
        .draw_series(
            x.pts.iter().map(|p| {
                ErrorBar::new_vertical(p.0 + dx, p.1 - p.2, p.1, p.1 + p.2, c.filled(), 6)
            }),
        )
        .map_err(e)?;
    Ok(())
}

fn latency<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[EpisodeRecord],
    s: &Summary,
) -> DrawResult {
    root.fill(&WHITE).map_err(e)?;
    let (series, ymax) = latency_series(rows, s);
    let mut xs: Vec<f64> = s.delays.iter().filter_map(delay_x).collect();
    xs.sort_by(f64::total_cmp);
    let (x, y) = latency_axes(&xs, ymax);
    let (caption, x_desc) = latency_words(s);
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(caption, (SANS, 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60);
    let labels = (x_desc, "retarget latency (ms)");
    let mut chart = value_chart(&mut builder, (&x, &y), labels, 13)?;
    let nm = series.len().max(1) as f64;
    // Series side by side around each x so their error bars do not overlap: 4 ms apart on
    // demand (the paper's figure), a hundredth of the x span with a stream (whose requested
    // means may lie closer together than the lags).
    let step = match (s.axes.stream, xs.first(), xs.last()) {
        (true, Some(lo), Some(hi)) if hi > lo => (hi - lo) / 100.0,
        (true, _, _) => 0.5,
        (false, _, _) => 4.0,
    };
    for (k, x) in series.iter().enumerate() {
        let dx = (k as f64 - (nm - 1.0) / 2.0) * step;
        latency_line(&mut chart, x, mode_color(x.mode), dx)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((SANS, 14))
        .draw()
        .map_err(e)?;
    Ok(())
}

/// The panels of `success_vs_shift`: per camera, its delays (a row of panels each).
fn shift_panels(s: &Summary) -> Vec<(&Camera, Vec<&Delay>)> {
    s.cameras.iter().map(|c| (c, s.delays_of(c))).collect()
}

fn success_vs_shift<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let title = format!(
        "Success rate vs shift, per {} (Wilson 95 % bands)",
        delay_axis_name(s)
    );
    let body = titled(root, &title)?;
    let panels = shift_panels(s);
    let cols = most_delays(s).max(1);
    let areas = body.split_evenly((panels.len().max(1), cols));
    for (ci, (camera, delays)) in panels.iter().enumerate() {
        for (di, d) in delays.iter().enumerate() {
            shift_panel(&areas[ci * cols + di], s, camera, d, ci == 0 && di == 0)?;
        }
    }
    Ok(())
}

/// A point of a success-rate curve: (x, success rate, Wilson 95 % low, high).
type RatePoint = (f64, f64, f64, f64);

/// Draw a success-rate curve in colour `c`: its Wilson band, then its line, labelled
/// `label` in the legend where given.
fn rate_curve<'a, DB: DrawingBackend + 'a>(
    chart: &mut ValueChart<'a, DB>,
    pts: &[RatePoint],
    c: RGBColor,
    label: Option<&str>,
) -> DrawResult {
    let mut band: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.3)).collect();
    band.extend(pts.iter().rev().map(|p| (p.0, p.2)));
    chart
        .draw_series(std::iter::once(Polygon::new(band, c.mix(0.12).filled())))
        .map_err(e)?;
    let points = pts.iter().map(|p| (p.0, p.1));
    let line = chart
        .draw_series(LineSeries::new(points, c.stroke_width(2)))
        .map_err(e)?;
    if let Some(l) = label {
        line.label(l)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    Ok(())
}

/// Draw the legend of a rate chart at `at`.
fn rate_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ValueChart<'a, DB>,
    at: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((SANS, 12))
        .draw()
        .map_err(e)
}

/// One panel of `success_vs_shift` (a lag or latency spec on a camera): per mode, the success
/// rate against shift (cm) and its Wilson 95 % band; the first panel (`legend`) carries the
/// legend.
fn shift_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Summary,
    camera: &Camera,
    delay: &Delay,
    legend: bool,
) -> DrawResult {
    let (x, y) = shift_axes(&s.shifts);
    let what = match &delay.latency {
        None => format!("L = {} ms", delay.lag_ms),
        Some(_) => delay.label(),
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(panel_caption(s, &what, camera), (SANS, 16))
        .margin(6)
        .x_label_area_size(36)
        .y_label_area_size(44);
    let mut chart = value_chart(&mut builder, (&x, &y), ("shift (cm)", "success rate"), 12)?;
    for (k, m) in s.modes.iter().enumerate() {
        let pts: Vec<RatePoint> = s
            .shifts
            .iter()
            .filter_map(|&sh| {
                s.cell(m, camera, sh, delay)
                    .map(|x| (sh, x.success_rate, x.ci_low, x.ci_high))
            })
            .collect();
        rate_curve(&mut chart, &pts, mode_color(k), legend.then_some(m.name()))?;
    }
    if legend {
        rate_legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
    }
    Ok(())
}

/// Width of the failure breakdown's legend column (pixels), right of the plot.
const LEGEND_W: u32 = 170;

/// Whether the run's cameras differ in an axis a table shows (so bars and series name theirs).
fn cameras_vary(s: &Summary) -> bool {
    s.cameras.len() > 1
}

/// The width (pixels) of the failure breakdown: 900, wider where one bar per mode and camera
/// needs the room for its label.
fn failures_width(s: &Summary) -> u32 {
    if cameras_vary(s) {
        (LEGEND_W + 70 + 130 * s.overall.len() as u32).max(900)
    } else {
        900
    }
}

fn failures<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let title = if cameras_vary(s) {
        "Outcomes by mode and camera (share of episodes; bars end at 1)"
    } else {
        "Outcomes by mode (share of episodes; bars end at 1)"
    };
    let body = titled(root, title)?;
    let (plot, legend) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(LEGEND_W));
    let nm = s.overall.len().max(1) as i32;
    let modes: Vec<String> = s
        .overall
        .iter()
        .map(|r| {
            let values: Vec<String> = r
                .camera
                .varying(&s.axes)
                .into_iter()
                .map(|(_, v)| v)
                .collect();
            std::iter::once(r.mode.name().to_string())
                .chain(values)
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    let y = Axis::share();
    let mut chart = ChartBuilder::on(&plot)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((0..nm - 1).into_segmented(), y.range.clone())
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&|v| seg_label(v, &modes))
        .y_labels(y.max_labels)
        .y_label_formatter(&|v| y.ticks.label(*v))
        .y_desc("share of episodes")
        .label_style((SANS, 13))
        .draw()
        .map_err(e)?;
    for oi in 0..Outcome::ALL.len() {
        chart.draw_series(outcome_bars(s, oi)).map_err(e)?;
    }
    outcome_legend(&legend, s)
}

/// The bar segments of outcome `oi` ([`Outcome::ALL`] order), one per mode, stacked on the
/// outcomes before it: shares of the mode's episodes, 0 to 1.
fn outcome_bars(s: &Summary, oi: usize) -> Vec<Rectangle<(SegmentValue<i32>, f64)>> {
    let (c, outcome) = (outcome_color(oi), Outcome::ALL[oi]);
    s.overall
        .iter()
        .enumerate()
        .filter(|(_, r)| r.n > 0 && r.outcomes.get(outcome) > 0)
        .map(|(k, r)| {
            let below: u64 = r.outcomes.iter().take(oi).map(|(_, n)| n).sum();
            let y0 = below as f64 / r.n as f64;
            let y1 = (below + r.outcomes.get(outcome)) as f64 / r.n as f64;
            let k = k as i32;
            let corners = [
                (SegmentValue::Exact(k), y0),
                (SegmentValue::Exact(k + 1), y1),
            ];
            let mut bar = Rectangle::new(corners, c.filled());
            bar.set_margin(0, 0, 12, 12);
            bar
        })
        .collect()
}

/// The failure breakdown's legend, in its own column: the outcomes that occur, top to bottom
/// in the order they are stacked from the top.
fn outcome_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let present = (0..Outcome::ALL.len()).rev().filter(|&oi| {
        s.overall
            .iter()
            .any(|r| r.outcomes.get(Outcome::ALL[oi]) > 0)
    });
    for (row, oi) in present.enumerate() {
        let y = 20 + 22 * row as i32;
        let swatch = Rectangle::new([(6, y - 6), (20, y + 6)], outcome_color(oi).filled());
        area.draw(&swatch).map_err(e)?;
        let style = TextStyle::from((SANS, 13).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&Text::new(Outcome::ALL[oi].name(), (28, y), style))
            .map_err(e)?;
    }
    Ok(())
}

/// Draw one figure of `size` (pixels) twice, with `draw` as `dir/name.png` and with
/// `draw_svg` as `dir/name.svg`. Each is drawn in memory and written atomically
/// ([`crate::io::write_atomic`]): a full disk leaves no partial figure and no temporary file.
pub(crate) fn both(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> DrawResult,
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> DrawResult,
) -> Result<()> {
    let png = dir.join(format!("{name}.png"));
    let mut pixels = vec![0u8; 3 * size.0 as usize * size.1 as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        draw(&root).map_err(|m| Error::encode(&png, m))?;
        root.present().map_err(|x| Error::encode(&png, e(x)))?;
    }
    crate::io::write_atomic(&png, &encode_png(&png, &pixels, size)?)?;
    let svg = dir.join(format!("{name}.svg"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw_svg(&root).map_err(|m| Error::encode(&svg, m))?;
        root.present().map_err(|x| Error::encode(&svg, e(x)))?;
    }
    crate::io::write_atomic(&svg, text.as_bytes())
}

/// RGB `pixels` of `size` as the PNG file plotters writes of them (the same encoder and
/// settings, so the bytes are those of a figure plotters saves itself).
fn encode_png(path: &Path, pixels: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>> {
    use image::ImageEncoder as _;
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(pixels, w, h, image::ColorType::Rgb8)
        .map_err(|x| Error::encode(path, x))?;
    Ok(bytes)
}

/// Write the four figures of every run, PNG and SVG, into `dir`; where the run has stream
/// rows, the stream's figures (`fig_stream_age`, `fig_stream_latency`); where a cube moves in
/// some row, the conveyor's (`fig_conveyor_success`, `fig_conveyor_lag`).
pub fn write_all(dir: &Path, rows: &[EpisodeRecord], s: &Summary) -> Result<()> {
    ensure_font();
    let (pw, ph) = heatmap_panel_size(s);
    let w = pw * s.modes.len().max(1) as u32 + 90;
    let h = 40 + ph * s.cameras.len().max(1) as u32;
    figure!(dir, "fig2_success_heatmap", (w, h), |r| heatmap(r, s))?;
    figure!(dir, "fig3_latency", (900, 560), |r| latency(r, rows, s))?;
    let w = 300 * most_delays(s).max(1) as u32;
    let h = 40 + 380 * s.cameras.len().max(1) as u32;
    figure!(dir, "success_vs_shift", (w, h), |r| success_vs_shift(r, s))?;
    let w = failures_width(s);
    figure!(dir, "failure_breakdown", (w, 560), |r| failures(r, s))?;
    if s.axes.stream {
        stream::write_all(dir, rows, s)?;
    }
    if s.axes.moving {
        conveyor::write_all(dir, rows, s)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::coord::ranged1d::Ranged;

    /// The labels plotters writes on `axis`: its tick positions for `max_labels`, formatted.
    fn tick_labels(axis: &Axis) -> Vec<String> {
        RangedCoordf64::from(axis.range.clone())
            .key_points(axis.max_labels)
            .into_iter()
            .map(|v| axis.ticks.label(v))
            .collect()
    }

    #[test]
    fn failure_breakdown_share_axis_ends_at_one() {
        let y = Axis::share();
        assert_eq!(y.range, 0.0..1.0);
        assert_eq!(tick_labels(&y), ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
    }

    #[test]
    fn millisecond_axes_have_whole_number_labels() {
        let lags = [0.0, 100.0, 200.0, 300.0, 400.0];
        let (x, y) = latency_axes(&lags, 401.5);
        assert_eq!(
            (x.range.clone(), x.ticks),
            (-30.0..430.0, TickLabels::Whole)
        );
        assert_eq!(y.ticks, TickLabels::Whole);
        assert!((y.range.end - 441.65).abs() < 1e-9, "{:?}", y.range);
        let xl = tick_labels(&x);
        assert_eq!(
            xl,
            ["0", "50", "100", "150", "200", "250", "300", "350", "400"]
        );
        let yl = tick_labels(&y);
        assert!(yl.contains(&"100".to_string()), "{yl:?}");
        for l in yl {
            assert!(!l.is_empty() && l.parse::<u64>().is_ok(), "label {l:?}");
        }
    }

    #[test]
    fn a_short_whole_number_axis_never_steps_below_one() {
        // 0..3.3 ms: plotters would step by 0.5 for 11 labels; `whole` caps the labels at 4.
        for (lo, hi) in [(0.0, 3.3), (0.0, 1.0), (-2.0, 7.9), (0.0, 0.4)] {
            let a = Axis::whole(lo, hi);
            for (v, l) in RangedCoordf64::from(a.range.clone())
                .key_points(a.max_labels)
                .into_iter()
                .map(|v| (v, a.ticks.label(v)))
            {
                assert!(
                    l.is_empty() || l.parse::<i64>().is_ok(),
                    "{lo}..{hi}: {v} -> {l:?}"
                );
                assert!(
                    l.is_empty() == (v.fract() != 0.0),
                    "{lo}..{hi}: {v} -> {l:?}"
                );
            }
        }
        assert_eq!(TickLabels::Whole.label(50.0), "50");
        assert_eq!(TickLabels::Whole.label(2.5), "");
        assert_eq!(TickLabels::Whole.label(-0.0), "0");
    }

    #[test]
    fn shift_labels_drop_needless_decimals_but_keep_real_ones() {
        assert_eq!(TickLabels::Plain.label(2.0), "2");
        assert_eq!(TickLabels::Plain.label(2.5), "2.5");
        assert_eq!(TickLabels::Plain.label(0.1 + 0.2), "0.3");
        assert_eq!(TickLabels::Plain.label(-0.0), "0");
        let (x, y) = shift_axes(&[0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(
            tick_labels(&x),
            (0..=10).map(|k| k.to_string()).collect::<Vec<_>>()
        );
        assert_eq!(y.range, 0.0..1.05);
    }
}
