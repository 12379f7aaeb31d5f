//! The figures of a run, as PNG and SVG (plotters, no system libraries; the font is embedded):
//!
//! - `fig2_success_heatmap` — the paper's Fig. 2: success rate over shift × lag, one panel per
//!   mode, one shared colour scale, the rate written in each cell;
//! - `fig3_latency` — the paper's Fig. 3: retarget latency (simulated hold plus measured
//!   compute) against the injected lag, mean with ±1 std error bars, per mode;
//! - `success_vs_shift` — success rate against shift, one panel per lag, with Wilson 95 % bands;
//! - `failure_breakdown` — outcome shares per mode, stacked.
//!
//! The drawing helpers here (the embedded font, a titled area, the PNG and SVG pair) are shared
//! with the calibration figures.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{Error, Result};
use crate::experiment::report::{Summary, SummaryRow};
use crate::experiment::stats::mean_std;
use crate::pipeline::outcome::Outcome;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;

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

/// A chart over two value axes, its mesh drawn with their labels.
fn value_chart<'a, DB: DrawingBackend>(
    builder: &mut ChartBuilder<'a, '_, DB>,
    (x, y): (&Axis, &Axis),
    (x_desc, y_desc): (&str, &str),
    label_size: u32,
) -> std::result::Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String>
{
    let mut chart = builder
        .build_cartesian_2d(x.range.clone(), y.range.clone())
        .map_err(e)?;
    let (fx, fy) = (x.ticks, y.ticks);
    chart
        .configure_mesh()
        .x_labels(x.max_labels)
        .y_labels(y.max_labels)
        .x_label_formatter(&|v| fx.label(*v))
        .y_label_formatter(&|v| fy.label(*v))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((SANS, label_size))
        .draw()
        .map_err(e)?;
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

fn heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let title = format!(
        "Success rate over Shift×Lag ({} seeds/cell; shared colour scale)",
        seeds_per_cell(s)
    );
    let body = titled(root, &title)?;
    let (panels, bar) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(90));
    let areas = panels.split_evenly((1, s.modes.len().max(1)));
    for (area, m) in areas.iter().zip(&s.modes) {
        heatmap_panel(area, s, m)?;
    }
    colour_bar(&bar)
}

/// One mode's panel of Fig. 2: lag (ms) across, shift (cm) up, each cell coloured by its
/// success rate and labelled with it.
fn heatmap_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Summary,
    mode: &Mode,
) -> DrawResult {
    let (nl, ns) = (s.lags.len() as i32, s.shifts.len() as i32);
    let mut chart = ChartBuilder::on(area)
        .caption(mode.name(), (SANS, 18))
        .margin(6)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((0..nl - 1).into_segmented(), (0..ns - 1).into_segmented())
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("lag (ms)")
        .y_desc("shift (cm)")
        .x_label_formatter(&|v| seg_label(v, &s.lags))
        .y_label_formatter(&|v| seg_label(v, &s.shifts))
        .label_style((SANS, 13))
        .draw()
        .map_err(e)?;
    for (i, l) in s.lags.iter().enumerate() {
        for (j, sh) in s.shifts.iter().enumerate() {
            let cell = s
                .cells
                .iter()
                .find(|c| c.mode == *mode && c.shift_cm == Some(*sh) && c.lag_ms == Some(*l));
            let Some(c) = cell else { continue };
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

/// One mode's points of Fig. 3: (lag, mean, std) of the retarget latency (ms) per lag.
type LatencySeries = (Mode, Vec<(f64, f64, f64)>);

/// The latency series of every mode and the largest mean + std among them (ms).
fn latency_series(rows: &[EpisodeRecord], s: &Summary) -> (Vec<LatencySeries>, f64) {
    let mut ymax: f64 = 0.0;
    let series = s
        .modes
        .iter()
        .map(|m| {
            let pts: Vec<(f64, f64, f64)> = s
                .lags
                .iter()
                .filter_map(|&l| {
                    let v: Vec<f64> = rows
                        .iter()
                        .filter(|r| r.mode == *m && r.lag_ms == l)
                        .filter_map(|r| r.retarget_latency_ms.map(|x| x + r.retarget_compute_ms))
                        .collect();
                    let (mean, std) = mean_std(&v);
                    (!v.is_empty()).then_some((l, mean, std))
                })
                .collect();
            ymax = pts.iter().fold(ymax, |a, p| a.max(p.1 + p.2));
            (m.clone(), pts)
        })
        .collect();
    (series, ymax)
}

fn latency<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[EpisodeRecord],
    s: &Summary,
) -> DrawResult {
    root.fill(&WHITE).map_err(e)?;
    let (series, ymax) = latency_series(rows, s);
    let (x, y) = latency_axes(&s.lags, ymax);
    let mut builder = ChartBuilder::on(root);
    builder
        .caption("Retarget latency vs injected lag (mean ± std)", (SANS, 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60);
    let labels = ("injected lag L (ms)", "retarget latency (ms)");
    let mut chart = value_chart(&mut builder, (&x, &y), labels, 13)?;
    let nm = series.len().max(1) as f64;
    for (k, (m, pts)) in series.iter().enumerate() {
        let c = mode_color(k);
        // Modes side by side around each lag (4 ms apart) so their error bars do not overlap.
        let dx = (k as f64 - (nm - 1.0) / 2.0) * 4.0;
        let line = LineSeries::new(pts.iter().map(|p| (p.0 + dx, p.1)), c.stroke_width(2));
        chart
            .draw_series(line)
            .map_err(e)?
            .label(m.name())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|p| {
                ErrorBar::new_vertical(p.0 + dx, p.1 - p.2, p.1, p.1 + p.2, c.filled(), 6)
            }))
            .map_err(e)?;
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

fn success_vs_shift<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let body = titled(root, "Success rate vs shift, per lag (Wilson 95 % bands)")?;
    let areas = body.split_evenly((1, s.lags.len().max(1)));
    for (pi, (area, l)) in areas.iter().zip(&s.lags).enumerate() {
        shift_panel(area, s, *l, pi == 0)?;
    }
    Ok(())
}

/// One lag's panel of `success_vs_shift`: per mode, the success rate against shift (cm) and
/// its Wilson 95 % band; the first panel (`legend`) carries the legend.
fn shift_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Summary,
    lag: f64,
    legend: bool,
) -> DrawResult {
    let (x, y) = shift_axes(&s.shifts);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(format!("L = {lag} ms"), (SANS, 16))
        .margin(6)
        .x_label_area_size(36)
        .y_label_area_size(44);
    let mut chart = value_chart(&mut builder, (&x, &y), ("shift (cm)", "success rate"), 12)?;
    for (k, m) in s.modes.iter().enumerate() {
        let c = mode_color(k);
        let cells: Vec<(f64, &SummaryRow)> = s
            .shifts
            .iter()
            .filter_map(|&sh| {
                s.cells
                    .iter()
                    .find(|x| x.mode == *m && x.lag_ms == Some(lag) && x.shift_cm == Some(sh))
                    .map(|x| (sh, x))
            })
            .collect();
        let mut band: Vec<(f64, f64)> = cells.iter().map(|(sh, x)| (*sh, x.ci_high)).collect();
        band.extend(cells.iter().rev().map(|(sh, x)| (*sh, x.ci_low)));
        chart
            .draw_series(std::iter::once(Polygon::new(band, c.mix(0.12).filled())))
            .map_err(e)?;
        let points = cells.iter().map(|(sh, x)| (*sh, x.success_rate));
        let line = chart
            .draw_series(LineSeries::new(points, c.stroke_width(2)))
            .map_err(e)?;
        if legend {
            line.label(m.name()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            });
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((SANS, 12))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// Width of the failure breakdown's legend column (pixels), right of the plot.
const LEGEND_W: u32 = 170;

fn failures<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    let body = titled(root, "Outcomes by mode (share of episodes; bars end at 1)")?;
    let (plot, legend) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(LEGEND_W));
    let nm = s.overall.len().max(1) as i32;
    let modes: Vec<&str> = s.overall.iter().map(|r| r.mode.name()).collect();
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

/// [`both`] with one drawing expression for the PNG and the SVG backend: `figure!(dir, name,
/// size, |r| draw(r))`.
macro_rules! figure {
    ($dir:expr, $name:expr, $size:expr, |$r:ident| $draw:expr) => {
        both($dir, $name, $size, |$r| $draw, |$r| $draw)
    };
}

/// Write all four figures, PNG and SVG, into `dir`.
pub fn write_all(dir: &Path, rows: &[EpisodeRecord], s: &Summary) -> Result<()> {
    ensure_font();
    let w = 300 * s.modes.len().max(1) as u32 + 90;
    figure!(dir, "fig2_success_heatmap", (w, 400), |r| heatmap(r, s))?;
    figure!(dir, "fig3_latency", (900, 560), |r| latency(r, rows, s))?;
    let w = 300 * s.lags.len().max(1) as u32;
    figure!(dir, "success_vs_shift", (w, 420), |r| success_vs_shift(
        r, s
    ))?;
    figure!(dir, "failure_breakdown", (900, 560), |r| failures(r, s))?;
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
