//! The figures of a run with stream rows, drawn from the per-episode frame statistics of
//! `episodes.csv` (it holds each episode's mean and largest drawn latency and its mean frame
//! age, not the frames' own values):
//!
//! - `fig_stream_age` — success rate against the episode's mean frame age (ms; the episodes
//!   binned in up to [`AGE_BINS`] bins of equal counts, each drawn at its mean age), per mode,
//!   with Wilson 95 % bands; a panel per update policy;
//! - `fig_stream_latency` — per latency spec, histograms (as densities, 1/ms) of the episodes'
//!   mean drawn latency and mean frame age, beside the density the spec asks for (an
//!   `empirical:` spec's file, where it can still be read: a histogram of its samples).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{both, e, mode_color, rate_curve, rate_legend, value_chart, Axis, DrawResult};
use super::{RatePoint, TickLabels, SANS};
use crate::error::Result;
use crate::experiment::report::Summary;
use crate::experiment::stats::{wilson, Z95};
use crate::pipeline::EpisodeRecord;
use crate::sim::stream::{LatencySpec, UpdatePolicy};

/// The figures [`write_all`] writes (each as `.png` and `.svg`).
pub const FILES: [&str; 2] = ["fig_stream_age", "fig_stream_latency"];

/// The most bins of the frame-age axis of `fig_stream_age` (fewer where ages tie).
pub const AGE_BINS: usize = 10;

/// Bins of about equal counts over per-episode values (here the episodes' mean ages, ms), so
/// that every point of `fig_stream_age` rests on about as many episodes as the others, none
/// narrower than 1/(2·[`AGE_BINS`]) of the values' range (a cluster of near-equal ages, as a
/// fixed latency gives, stays in one bin instead of many side by side).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct AgeBins {
    /// The lower edge of every bin but the first, ascending.
    edges: Vec<f64>,
    /// The mean age of each bin's episodes: where its points are drawn.
    centres: Vec<f64>,
}

impl AgeBins {
    /// At most `most` bins over `ages` (not empty).
    pub(super) fn over(ages: &[f64], most: usize) -> Self {
        let mut sorted = ages.to_vec();
        sorted.sort_by(f64::total_cmp);
        let (lo, hi) = (sorted[0], sorted[sorted.len() - 1]);
        let narrowest = (hi - lo) / (2 * most) as f64;
        let mut edges: Vec<f64> = Vec::new();
        for k in 1..most {
            let e = sorted[k * sorted.len() / most];
            let last = edges.last().copied().unwrap_or(lo);
            if e > last && e - last >= narrowest && hi - e >= narrowest {
                edges.push(e);
            }
        }
        let mut bins = Self {
            edges,
            centres: Vec::new(),
        };
        let mut sums = vec![(0.0, 0u64); bins.len()];
        for &a in &sorted {
            let s = &mut sums[bins.of(a)];
            *s = (s.0 + a, s.1 + 1);
        }
        bins.centres = sums.iter().map(|(t, n)| t / *n as f64).collect();
        bins
    }

    pub(super) fn len(&self) -> usize {
        self.edges.len() + 1
    }

    /// The bin of `age` (ms).
    pub(super) fn of(&self, age: f64) -> usize {
        self.edges.partition_point(|&e| e <= age)
    }
}

/// The bins of each histogram of `fig_stream_latency`.
const LATENCY_BINS: usize = 30;

/// Equal bins over `lo ..= hi` (ms); one bin where the range is empty.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bins {
    lo: f64,
    width: f64,
    n: usize,
}

impl Bins {
    fn over(lo: f64, hi: f64, n: usize) -> Self {
        if hi - lo > 1e-9 {
            Self {
                lo,
                width: (hi - lo) / n as f64,
                n,
            }
        } else {
            Self {
                lo: lo - 0.5,
                width: 1.0,
                n: 1,
            }
        }
    }

    /// The bin of `x` (the last bin holds `hi`; values outside are clamped).
    fn of(&self, x: f64) -> usize {
        (((x - self.lo) / self.width).floor().max(0.0) as usize).min(self.n - 1)
    }

    fn centre(&self, i: usize) -> f64 {
        self.lo + (i as f64 + 0.5) * self.width
    }

    /// The share of `values` in each bin, divided by the bin width: a density (1/ms).
    fn density(&self, values: &[f64]) -> Vec<f64> {
        let mut counts = vec![0.0; self.n];
        for &v in values {
            counts[self.of(v)] += 1.0;
        }
        let total = values.len().max(1) as f64;
        counts.iter().map(|c| c / (total * self.width)).collect()
    }
}

/// The stream rows of a run that have a mean frame age.
fn aged(rows: &[EpisodeRecord]) -> Vec<&EpisodeRecord> {
    rows.iter()
        .filter(|r| r.period_ms > 0.0 && r.frame_age_ms_mean.is_some())
        .collect()
}

/// Per mode of `s` (by index), the success rate and its Wilson band in each age bin with
/// episodes, for the rows of `policy`.
fn age_curves(
    rows: &[&EpisodeRecord],
    s: &Summary,
    bins: &AgeBins,
    policy: UpdatePolicy,
) -> Vec<Vec<RatePoint>> {
    s.modes
        .iter()
        .map(|m| {
            let mut tally = vec![(0u64, 0u64); bins.len()];
            for r in rows.iter().filter(|r| r.mode == *m && r.updates == policy) {
                let t = &mut tally[bins.of(r.frame_age_ms_mean.unwrap_or_default())];
                t.0 += r.success as u64;
                t.1 += 1;
            }
            let points = tally.iter().enumerate().filter(|(_, t)| t.1 > 0);
            points
                .map(|(i, &(k, n))| {
                    let (lo, hi) = wilson(k, n, Z95);
                    (bins.centres[i], k as f64 / n as f64, lo, hi)
                })
                .collect()
        })
        .collect()
}

/// The update policies of the stream rows, in their order.
fn policies(rows: &[EpisodeRecord]) -> Vec<UpdatePolicy> {
    UpdatePolicy::ALL
        .into_iter()
        .filter(|p| rows.iter().any(|r| r.period_ms > 0.0 && r.updates == *p))
        .collect()
}

/// Write a note in the middle of `area` (a panel with nothing to plot).
pub(super) fn note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str) -> DrawResult {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((SANS, 14).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(text, (w as i32 / 2, h as i32 / 2), style))
        .map_err(e)
}

fn age_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[EpisodeRecord],
    s: &Summary,
) -> DrawResult {
    let title = "Success rate vs mean frame age (episodes in bins of about equal counts by their mean frame age; Wilson 95 % bands)";
    let body = super::titled(root, title)?;
    let with_age = aged(rows);
    if with_age.is_empty() {
        return note(
            &body,
            "no stream episode has a frame age (frame_age_ms_mean is empty)",
        );
    }
    let ages: Vec<f64> = with_age
        .iter()
        .filter_map(|r| r.frame_age_ms_mean)
        .collect();
    let bins = AgeBins::over(&ages, AGE_BINS);
    let pols = policies(rows);
    let areas = body.split_evenly((1, pols.len().max(1)));
    for (pi, (area, p)) in areas.iter().zip(&pols).enumerate() {
        let curves = age_curves(&with_age, s, &bins, *p);
        age_panel(area, s, &bins, (*p, &curves), pi == 0)?;
    }
    Ok(())
}

/// One update policy's panel of `fig_stream_age`: per mode its curve; the first panel
/// (`legend`) carries the legend.
fn age_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &Summary,
    bins: &AgeBins,
    (policy, curves): (UpdatePolicy, &[Vec<RatePoint>]),
    legend: bool,
) -> DrawResult {
    let (lo, hi) = (bins.centres[0], bins.centres[bins.len() - 1]);
    let pad = ((hi - lo) * 0.05).max(5.0);
    let x = Axis::whole((lo - pad).max(0.0), hi + pad);
    let y = Axis {
        range: 0.0..1.05,
        ticks: TickLabels::Share,
        max_labels: 11,
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(format!("updates = {policy}"), (SANS, 16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(48);
    let labels = ("mean frame age of the episode (ms)", "success rate");
    let mut chart = value_chart(&mut builder, (&x, &y), labels, 12)?;
    for (k, (m, pts)) in s.modes.iter().zip(curves).enumerate() {
        rate_curve(&mut chart, pts, mode_color(k), legend.then_some(m.name()))?;
    }
    if legend {
        rate_legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
    }
    Ok(())
}

/// The requested density of a latency spec at `x` (1/ms), where it has one: a normal's
/// density above 0 (its clamped mass at 0 is not drawn), a log-normal's, a uniform's;
/// `None` for a fixed latency (a single value) and an empirical spec (drawn as a histogram).
fn density_at(spec: &LatencySpec, x: f64) -> Option<f64> {
    use std::f64::consts::PI;
    match spec {
        LatencySpec::Uniform { min, max } if max > min => Some(if (*min..=*max).contains(&x) {
            1.0 / (max - min)
        } else {
            0.0
        }),
        LatencySpec::Normal { mean, sd } if *sd > 0.0 => {
            let z = (x - mean) / sd;
            Some((-0.5 * z * z).exp() / (sd * (2.0 * PI).sqrt()))
        }
        LatencySpec::LogNormal { median, sigma } => Some(if x > 0.0 {
            let z = (x.ln() - median.ln()) / sigma;
            (-0.5 * z * z).exp() / (x * sigma * (2.0 * PI).sqrt())
        } else {
            0.0
        }),
        _ => None,
    }
}

/// The largest latency (ms) a panel must show of `spec`: its upper end, or far in its tail.
fn spec_reach(spec: &LatencySpec) -> f64 {
    match spec {
        LatencySpec::Fixed { ms } => *ms,
        LatencySpec::Uniform { max, .. } => *max,
        LatencySpec::Normal { mean, sd } => mean + 4.0 * sd,
        LatencySpec::LogNormal { median, sigma } => median * (3.0 * sigma).exp(),
        LatencySpec::Empirical { samples, .. } => samples.iter().fold(0.0, |a, &b| a.max(b)),
    }
}

/// What one panel of `fig_stream_latency` shows: a spec, the episodes' mean drawn latencies
/// and mean ages (ms), and the spec as parsed (or why it could not be).
struct LatencyPanel<'a> {
    spec: &'a str,
    latencies: Vec<f64>,
    ages: Vec<f64>,
    requested: std::result::Result<LatencySpec, String>,
}

impl<'a> LatencyPanel<'a> {
    fn of(rows: &[EpisodeRecord], spec: &'a str) -> Self {
        let of_spec = || {
            rows.iter()
                .filter(move |r| r.period_ms > 0.0 && r.latency.as_deref() == Some(spec))
        };
        Self {
            spec,
            latencies: of_spec().filter_map(|r| r.frame_latency_ms_mean).collect(),
            ages: of_spec().filter_map(|r| r.frame_age_ms_mean).collect(),
            requested: LatencySpec::parse(spec).map_err(|x| x.to_string()),
        }
    }

    /// The bins of its histograms: from 0 to past the data and the spec's reach.
    fn bins(&self) -> Bins {
        let data = self
            .latencies
            .iter()
            .chain(&self.ages)
            .fold(0.0f64, |a, &b| a.max(b));
        let reach = self.requested.as_ref().map_or(0.0, spec_reach);
        Bins::over(0.0, data.max(reach).max(1.0) * 1.05, LATENCY_BINS)
    }

    /// The requested density at the bins' centres (1/ms), or the histogram of an empirical
    /// spec's samples; `None` for a fixed spec or one that cannot be read.
    fn requested_density(&self, bins: &Bins) -> Option<Vec<(f64, f64)>> {
        let spec = self.requested.as_ref().ok()?;
        if let LatencySpec::Empirical { samples, .. } = spec {
            let d = bins.density(samples);
            return Some((0..bins.n).map(|i| (bins.centre(i), d[i])).collect());
        }
        let steps = 200;
        let hi = bins.lo + bins.width * bins.n as f64;
        (0..=steps)
            .map(|i| {
                let x = hi * i as f64 / steps as f64;
                density_at(spec, x).map(|d| (x, d))
            })
            .collect()
    }
}

/// The top of a panel's density axis (1/ms): half as much again as the largest density of
/// its histograms and its requested density (room for the legend above them), the latter
/// counted up to 3× the former (a narrow spec's peak is clipped, not the data).
fn density_top(hists: &[&[f64]], requested: &Option<Vec<(f64, f64)>>) -> f64 {
    let data = hists
        .iter()
        .flat_map(|h| h.iter())
        .fold(0.0f64, |a, &b| a.max(b));
    let spec = requested
        .iter()
        .flatten()
        .fold(0.0f64, |a, &(_, d)| a.max(d));
    let spec = if data > 0.0 {
        spec.min(3.0 * data)
    } else {
        spec
    };
    data.max(spec).max(1e-6) * 1.5
}

/// The colours of the two histograms (mean drawn latency, mean age) and the requested density.
const LATENCY_COLOUR: RGBColor = RGBColor(31, 119, 180);
const AGE_COLOUR: RGBColor = RGBColor(255, 127, 14);

/// The bars of histogram `h` (densities per bin) in colour `c`.
fn hist_bars(bins: &Bins, h: &[f64], c: RGBColor) -> Vec<Rectangle<(f64, f64)>> {
    h.iter()
        .enumerate()
        .filter(|(_, d)| **d > 0.0)
        .map(|(i, d)| {
            let x0 = bins.lo + i as f64 * bins.width;
            Rectangle::new([(x0, 0.0), (x0 + bins.width, *d)], c.mix(0.45).filled())
        })
        .collect()
}

fn latency_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &LatencyPanel,
    legend: bool,
) -> DrawResult {
    let bins = p.bins();
    let (lat, age) = (bins.density(&p.latencies), bins.density(&p.ages));
    let requested = p.requested_density(&bins);
    let top = density_top(&[&lat, &age], &requested);
    let hi = bins.lo + bins.width * bins.n as f64;
    let x = Axis::whole(0.0, hi);
    let y = Axis {
        range: 0.0..top,
        ticks: TickLabels::Plain,
        max_labels: 6,
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(p.spec, (SANS, 16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(60);
    let labels = ("per-episode mean (ms)", "density (1/ms)");
    let mut chart = value_chart(&mut builder, (&x, &y), labels, 12)?;
    let series = [
        (
            &lat,
            LATENCY_COLOUR,
            "mean drawn latency",
            p.latencies.len(),
        ),
        (&age, AGE_COLOUR, "mean frame age", p.ages.len()),
    ];
    for (h, c, name, n) in series {
        let anno = chart.draw_series(hist_bars(&bins, h, c)).map_err(e)?;
        anno.label(format!("{name} (n = {n})"))
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.mix(0.45).filled())
            });
    }
    requested_line(&mut chart, p, requested, top)?;
    if legend {
        rate_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// The requested distribution of a panel: its density curve, a vertical line at a fixed
/// latency, or a note where the spec cannot be read (an empirical file that is gone).
fn requested_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut super::ValueChart<'a, DB>,
    p: &LatencyPanel,
    requested: Option<Vec<(f64, f64)>>,
    top: f64,
) -> DrawResult {
    let line = match (&p.requested, requested) {
        (_, Some(curve)) => curve,
        (Ok(LatencySpec::Fixed { ms }), None) => vec![(*ms, 0.0), (*ms, top)],
        (Err(why), None) => {
            let words = format!("requested density not drawn: {why}");
            let style = TextStyle::from((SANS, 11).into_font());
            let at = (chart.x_range().start, top * 0.97);
            chart
                .draw_series(std::iter::once(Text::new(words, at, style)))
                .map_err(e)?;
            return Ok(());
        }
        (Ok(_), None) => return Ok(()),
    };
    chart
        .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
        .map_err(e)?
        .label("requested (per frame)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    Ok(())
}

/// The two-line title of `fig_stream_latency`.
fn latency_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
) -> std::result::Result<DrawingArea<DB, Shift>, String> {
    let lines = [
        ("Realised latency and frame age per latency spec, beside the requested distribution", 20),
        ("Histograms of per-episode means (episodes.csv holds no per-frame values): a mean over an episode's frames spreads less than the per-frame density.", 13),
    ];
    super::titled_lines(root, 60, &lines)
}

fn latency_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[LatencyPanel],
) -> DrawResult {
    let body = latency_title(root)?;
    if panels.is_empty() {
        return note(&body, "no stream episode has a latency spec");
    }
    let areas = body.split_evenly((1, panels.len()));
    for (i, (area, p)) in areas.iter().zip(panels).enumerate() {
        latency_panel(area, p, i == 0)?;
    }
    Ok(())
}

/// Write the stream figures ([`FILES`]), PNG and SVG, into `dir`.
pub fn write_all(dir: &Path, rows: &[EpisodeRecord], s: &Summary) -> Result<()> {
    let pols = policies(rows).len().max(1) as u32;
    both(
        dir,
        FILES[0],
        (520 * pols, 480),
        |r| age_figure(r, rows, s),
        |r| age_figure(r, rows, s),
    )?;
    let panels: Vec<LatencyPanel> = s
        .delays
        .iter()
        .filter_map(|d| d.latency.as_deref())
        .map(|spec| LatencyPanel::of(rows, spec))
        .collect();
    let w = (460 * panels.len().max(1) as u32).max(1000);
    both(
        dir,
        FILES[1],
        (w, 500),
        |r| latency_figure(r, &panels),
        |r| latency_figure(r, &panels),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ f over 0 ..= hi (ms) by the midpoint rule on `n` steps.
    fn integral(f: impl Fn(f64) -> f64, hi: f64, n: usize) -> f64 {
        let h = hi / n as f64;
        (0..n).map(|i| f((i as f64 + 0.5) * h) * h).sum()
    }

    #[test]
    fn requested_densities_integrate_to_one() {
        for (spec, hi) in [
            ("uniform:100:250", 400.0),
            ("normal:80:10", 400.0),
            ("lognormal:100:0.5", 5000.0),
        ] {
            let l = LatencySpec::parse(spec).unwrap();
            let mass = integral(|x| density_at(&l, x).unwrap(), hi, 200_000);
            assert!((mass - 1.0).abs() < 1e-3, "{spec}: {mass}");
        }
        // A log-normal's density peaks at its mode, median·e^(−σ²).
        let l = LatencySpec::parse("lognormal:100:0.5").unwrap();
        let mode = 100.0 * (-0.25f64).exp();
        let at = |x: f64| density_at(&l, x).unwrap();
        assert!(at(mode) > at(mode - 1.0) && at(mode) > at(mode + 1.0));
        assert_eq!(density_at(&LatencySpec::Fixed { ms: 66.0 }, 66.0), None);
    }

    #[test]
    fn age_bins_hold_equal_counts_and_keep_ties_together() {
        let ages: Vec<f64> = (0..100).map(|i| i as f64).collect();
        let b = AgeBins::over(&ages, 10);
        assert_eq!(b.len(), 10);
        let mut counts = vec![0; b.len()];
        for &a in &ages {
            counts[b.of(a)] += 1;
        }
        assert_eq!(counts, [10; 10]);
        assert_eq!((b.centres[0], b.centres[9]), (4.5, 94.5));
        // Half the episodes at one age (a fixed latency): they share one bin.
        let mut tied = vec![70.0; 50];
        tied.extend((0..50).map(|i| 100.0 + i as f64));
        let b = AgeBins::over(&tied, 10);
        assert_eq!(b.of(70.0), 0);
        assert_eq!(b.centres[0], 70.0);
        assert!(b.len() < 10 && b.len() >= 5, "{b:?}");
        // Half of them within 2 ms of 70 (a fixed latency, ticks apart): one bin, not five.
        let mut near: Vec<f64> = (0..50).map(|i| 70.0 + 0.04 * i as f64).collect();
        near.extend((0..50).map(|i| 100.0 + i as f64));
        let b = AgeBins::over(&near, 10);
        assert_eq!((b.of(70.0), b.of(71.96)), (0, 0), "{b:?}");
        assert!(b.of(100.0) > 0);
        // One age: one bin.
        assert_eq!(AgeBins::over(&[66.0, 66.0], 10).len(), 1);
    }

    #[test]
    fn histograms_are_densities_over_their_bins() {
        let b = Bins::over(0.0, 100.0, 10);
        assert_eq!(
            (b.of(0.0), b.of(9.99), b.of(10.0), b.of(100.0)),
            (0, 0, 1, 9)
        );
        assert_eq!(
            (b.of(-5.0), b.of(250.0)),
            (0, 9),
            "clamped into the end bins"
        );
        let d = b.density(&[5.0, 15.0, 15.0, 95.0]);
        assert_eq!(d[1], 0.05, "2 of 4 values in a 10 ms bin");
        assert!((d.iter().sum::<f64>() * b.width - 1.0).abs() < 1e-12);
        // One value: a single bin around it.
        let one = Bins::over(66.0, 66.0, 10);
        assert_eq!((one.n, one.of(66.0), one.centre(0)), (1, 0, 66.0));
    }
}
