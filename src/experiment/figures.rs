//! The figures of a run, as PNG and SVG (plotters, no system libraries; the font is embedded):
//!
//! - `fig2_success_heatmap` — the paper's Fig. 2: success rate over shift × lag, one panel per
//!   mode, one shared colour scale, the rate written in each cell;
//! - `fig3_latency` — the paper's Fig. 3: retarget latency (simulated hold plus measured
//!   compute) against the injected lag, mean with ±1 std error bars, per mode;
//! - `success_vs_shift` — success rate against shift, one panel per lag, with Wilson 95 % bands;
//! - `failure_breakdown` — outcome shares per mode, stacked.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{Error, Result};
use crate::experiment::report::Summary;
use crate::experiment::stats::mean_std;
use crate::pipeline::outcome::Outcome;
use crate::pipeline::EpisodeRecord;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const SANS: &str = "sans-serif";

fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font; registration cannot fail on it.
        let _ = plotters::style::register_font(SANS, FontStyle::Normal, FONT);
    });
}

/// Colour of each mode (paper order).
fn mode_color(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(120, 120, 120),
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
    ];
    C[i % C.len()]
}

/// Colour of each outcome.
fn outcome_color(i: usize) -> RGBColor {
    const C: [RGBColor; 11] = [
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(140, 86, 75),
        RGBColor(255, 187, 120),
        RGBColor(148, 103, 189),
        RGBColor(127, 127, 127),
        RGBColor(227, 119, 194),
        RGBColor(31, 119, 180),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
        RGBColor(0, 0, 0),
    ];
    C[i % C.len()]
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

type DrawResult = std::result::Result<(), String>;

/// The label of a segmented axis value: the `i`-th name at the centre of segment `i`.
fn seg_label<T: std::fmt::Display>(v: &SegmentValue<i32>, names: &[T]) -> String {
    match v {
        SegmentValue::CenterOf(i) => names
            .get(*i as usize)
            .map_or(String::new(), |n| n.to_string()),
        _ => String::new(),
    }
}

fn e<T: std::fmt::Debug>(x: T) -> String {
    format!("{x:?}")
}

fn heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    root.fill(&WHITE).map_err(e)?;
    let (title, body) = root.split_vertically(40);
    title
        .draw(&Text::new(
            "Success rate over Shift×Lag (50 seeds/cell; shared colour scale)",
            (10, 10),
            (SANS, 20).into_font(),
        ))
        .map_err(e)?;
    let nm = s.modes.len().max(1);
    let (panels, bar) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(90));
    let areas = panels.split_evenly((1, nm));
    let (nl, ns) = (s.lags.len(), s.shifts.len());
    for (area, m) in areas.iter().zip(&s.modes) {
        let mut chart = ChartBuilder::on(area)
            .caption(m, (SANS, 18))
            .margin(6)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(
                (0..nl as i32 - 1).into_segmented(),
                (0..ns as i32 - 1).into_segmented(),
            )
            .map_err(e)?;
        let lags = s.lags.clone();
        let shifts = s.shifts.clone();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("lag (ms)")
            .y_desc("shift (cm)")
            .x_label_formatter(&|v| seg_label(v, &lags))
            .y_label_formatter(&|v| seg_label(v, &shifts))
            .label_style((SANS, 13))
            .draw()
            .map_err(e)?;
        for (i, l) in s.lags.iter().enumerate() {
            for (j, sh) in s.shifts.iter().enumerate() {
                if let Some(c) = s
                    .cells
                    .iter()
                    .find(|c| &c.mode == m && c.shift_cm == Some(*sh) && c.lag_ms == Some(*l))
                {
                    let (x, y) = (i as i32, j as i32);
                    let corners = [
                        (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                        (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                    ];
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            corners,
                            rate_color(c.success_rate).filled(),
                        )))
                        .map_err(e)?;
                    let style = TextStyle::from((SANS, 14).into_font())
                        .pos(Pos::new(HPos::Center, VPos::Center));
                    let at = (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y));
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("{:.2}", c.success_rate),
                            at,
                            style,
                        )))
                        .map_err(e)?;
                }
            }
        }
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(46)
        .margin_right(10)
        .y_label_area_size(40)
        .build_cartesian_2d(0f64..1.0, 0f64..1.0)
        .map_err(e)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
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

fn latency<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[EpisodeRecord],
    s: &Summary,
) -> DrawResult {
    root.fill(&WHITE).map_err(e)?;
    let mut series = Vec::new();
    let mut ymax: f64 = 10.0;
    for m in &s.modes {
        let pts: Vec<(f64, f64, f64)> = s
            .lags
            .iter()
            .filter_map(|&l| {
                let v: Vec<f64> = rows
                    .iter()
                    .filter(|r| r.mode.name() == m && r.lag_ms == l)
                    .filter_map(|r| r.retarget_latency_ms.map(|x| x + r.retarget_compute_ms))
                    .collect();
                let (mean, std) = mean_std(&v);
                (!v.is_empty()).then_some((l, mean, std))
            })
            .collect();
        for p in &pts {
            ymax = ymax.max(p.1 + p.2);
        }
        series.push((m.clone(), pts));
    }
    let (xmin, xmax) = (
        s.lags.first().copied().unwrap_or(0.0) - 30.0,
        s.lags.last().copied().unwrap_or(400.0) + 30.0,
    );
    let mut chart = ChartBuilder::on(root)
        .caption("Retarget latency vs injected lag (mean ± std)", (SANS, 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xmin..xmax, 0f64..ymax * 1.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("injected lag L (ms)")
        .y_desc("retarget latency (ms)")
        .label_style((SANS, 13))
        .draw()
        .map_err(e)?;
    let nm = series.len().max(1) as f64;
    for (k, (m, pts)) in series.iter().enumerate() {
        let c = mode_color(k);
        let dx = (k as f64 - (nm - 1.0) / 2.0) * 4.0;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0 + dx, p.1)),
                c.stroke_width(2),
            ))
            .map_err(e)?
            .label(m.as_str())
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
    root.fill(&WHITE).map_err(e)?;
    let (title, body) = root.split_vertically(40);
    title
        .draw(&Text::new(
            "Success rate vs shift, per lag (Wilson 95 % bands)",
            (10, 10),
            (SANS, 20).into_font(),
        ))
        .map_err(e)?;
    let areas = body.split_evenly((1, s.lags.len().max(1)));
    let (x0, x1) = (
        s.shifts.first().copied().unwrap_or(0.0) - 0.5,
        s.shifts.last().copied().unwrap_or(10.0) + 0.5,
    );
    for (pi, (area, l)) in areas.iter().zip(&s.lags).enumerate() {
        let mut chart = ChartBuilder::on(area)
            .caption(format!("L = {l} ms"), (SANS, 16))
            .margin(6)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(x0..x1, 0f64..1.05)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("shift (cm)")
            .y_desc("success rate")
            .label_style((SANS, 12))
            .draw()
            .map_err(e)?;
        for (k, m) in s.modes.iter().enumerate() {
            let c = mode_color(k);
            let cells: Vec<_> = s
                .shifts
                .iter()
                .filter_map(|sh| {
                    s.cells
                        .iter()
                        .find(|x| &x.mode == m && x.lag_ms == Some(*l) && x.shift_cm == Some(*sh))
                })
                .collect();
            let mut band: Vec<(f64, f64)> = cells
                .iter()
                .map(|x| (x.shift_cm.unwrap_or(0.0), x.ci_high))
                .collect();
            band.extend(
                cells
                    .iter()
                    .rev()
                    .map(|x| (x.shift_cm.unwrap_or(0.0), x.ci_low)),
            );
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.12).filled())))
                .map_err(e)?;
            let line = chart
                .draw_series(LineSeries::new(
                    cells
                        .iter()
                        .map(|x| (x.shift_cm.unwrap_or(0.0), x.success_rate)),
                    c.stroke_width(2),
                ))
                .map_err(e)?;
            if pi == 0 {
                line.label(m.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
        if pi == 0 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font((SANS, 12))
                .draw()
                .map_err(e)?;
        }
    }
    Ok(())
}

fn failures<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Summary) -> DrawResult {
    root.fill(&WHITE).map_err(e)?;
    let nm = s.overall.len().max(1);
    let modes: Vec<String> = s.overall.iter().map(|r| r.mode.clone()).collect();
    let mut chart = ChartBuilder::on(root)
        .caption(
            "Outcomes by mode (share of episodes; bars end at 1)",
            (SANS, 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((0..nm as i32 - 1).into_segmented(), 0f64..1.4)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&|v| seg_label(v, &modes))
        .y_desc("share of episodes")
        .label_style((SANS, 13))
        .draw()
        .map_err(e)?;
    for (oi, o) in Outcome::ALL.iter().enumerate() {
        let c = outcome_color(oi);
        let bars: Vec<Rectangle<(SegmentValue<i32>, f64)>> = s
            .overall
            .iter()
            .enumerate()
            .filter(|(_, r)| r.n > 0 && r.outcomes[oi] > 0)
            .map(|(k, r)| {
                let below: u64 = r.outcomes[..oi].iter().sum();
                let (y0, y1) = (
                    below as f64 / r.n as f64,
                    (below + r.outcomes[oi]) as f64 / r.n as f64,
                );
                let k = k as i32;
                let mut bar = Rectangle::new(
                    [
                        (SegmentValue::Exact(k), y0),
                        (SegmentValue::Exact(k + 1), y1),
                    ],
                    c.filled(),
                );
                bar.set_margin(0, 0, 12, 12);
                bar
            })
            .collect();
        if bars.is_empty() {
            continue;
        }
        chart
            .draw_series(bars)
            .map_err(e)?
            .label(o.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .margin(10)
        .legend_area_size(20)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((SANS, 13))
        .draw()
        .map_err(e)?;
    Ok(())
}

fn both(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> DrawResult,
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> DrawResult,
) -> Result<()> {
    let png = dir.join(format!("{name}.png"));
    let fail = |p: &Path, m: String| Error::Encode {
        path: p.to_path_buf(),
        message: m,
    };
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root).map_err(|m| fail(&png, m))?;
        root.present().map_err(|x| fail(&png, e(x)))?;
    }
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_svg(&root).map_err(|m| fail(&svg, m))?;
        root.present().map_err(|x| fail(&svg, e(x)))?;
    }
    Ok(())
}

/// Write all four figures, PNG and SVG, into `dir`.
pub fn write_all(dir: &Path, rows: &[EpisodeRecord], s: &Summary) -> Result<()> {
    ensure_font();
    let w = 300 * s.modes.len().max(1) as u32 + 90;
    both(
        dir,
        "fig2_success_heatmap",
        (w, 400),
        |r| heatmap(r, s),
        |r| heatmap(r, s),
    )?;
    both(
        dir,
        "fig3_latency",
        (900, 560),
        |r| latency(r, rows, s),
        |r| latency(r, rows, s),
    )?;
    let w = 300 * s.lags.len().max(1) as u32;
    both(
        dir,
        "success_vs_shift",
        (w, 420),
        |r| success_vs_shift(r, s),
        |r| success_vs_shift(r, s),
    )?;
    both(
        dir,
        "failure_breakdown",
        (900, 560),
        |r| failures(r, s),
        |r| failures(r, s),
    )?;
    Ok(())
}
