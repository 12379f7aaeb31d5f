//! The camera stream: when each frame is captured, how late it arrives, and which frames never
//! do.
//!
//! Frame j of an episode is captured at t_j = φ + j·P (s since the episode's start; the phase
//! φ is drawn per episode in [0, P)) and, unless it is dropped, becomes available at
//! a_j = max(t_j + d_j, a_k), a_k the arrival of the last delivered frame before it: frames
//! are delivered in capture order, so a late frame holds back the ones behind it and a frame's
//! age when used can exceed its drawn latency d_j. With probability `hold_prob` a frame keeps
//! the previous frame's latency instead of drawing its own. Every draw is keyed by the run's
//! seed base, the episode's seed and the frame index (never by mode or tick), so an episode's
//! stream is the same in every mode.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::sim::rng::{CounterRng, Stream};

/// The largest latency a spec may ask for (ms): longer than any episode.
pub const MAX_LATENCY_MS: f64 = 10_000.0;

/// How each frame's latency is drawn (ms): a distribution or a user's own measurements.
#[derive(Debug, Clone, PartialEq)]
pub enum LatencySpec {
    /// Always `ms`.
    Fixed { ms: f64 },
    /// Uniform on [min, max].
    Uniform { min: f64, max: f64 },
    /// Normal with mean and standard deviation `sd`, negative draws clamped to 0.
    Normal { mean: f64, sd: f64 },
    /// Log-normal: `median`·e^(σ·z) with z standard normal, σ = `sigma` the standard deviation
    /// of the log; its mean is median·e^(σ²/2).
    LogNormal { median: f64, sigma: f64 },
    /// Drawn with replacement from the latencies (ms) in a one-column CSV file.
    Empirical { path: PathBuf, samples: Arc<[f64]> },
}

/// A latency spec that cannot be used: `spec` as given and what was expected.
fn bad(spec: &str, expected: impl Into<String>) -> Error {
    Error::LatencySpec {
        spec: spec.to_string(),
        expected: expected.into(),
    }
}

impl LatencySpec {
    /// Parse `fixed:MS`, `uniform:MIN:MAX`, `normal:MEAN:SD`, `lognormal:MEDIAN:SIGMA` or
    /// `empirical:FILE.csv` (ms; the file is read now, relative paths from the working
    /// directory), each value finite and within its range.
    pub fn parse(spec: &str) -> Result<Self> {
        let (kind, rest) = spec.split_once(':').unwrap_or((spec, ""));
        if kind == "empirical" {
            if rest.is_empty() {
                return Err(bad(
                    spec,
                    "`empirical:FILE.csv`, a CSV file of latencies in ms",
                ));
            }
            let path = PathBuf::from(rest);
            let samples = read_samples(&path)?.into();
            return Ok(Self::Empirical { path, samples });
        }
        let values = numbers(spec, kind, rest)?;
        let ms = |i: usize, what: &str| -> Result<f64> {
            let v = values[i];
            if !(0.0..=MAX_LATENCY_MS).contains(&v) {
                return Err(bad(
                    spec,
                    format!("{what} in 0 ..= {MAX_LATENCY_MS} ms, not {v}"),
                ));
            }
            Ok(v)
        };
        let parsed = match kind {
            "fixed" => Self::Fixed { ms: ms(0, "MS")? },
            "uniform" => Self::Uniform {
                min: ms(0, "MIN")?,
                max: ms(1, "MAX")?,
            },
            "normal" => Self::Normal {
                mean: ms(0, "MEAN")?,
                sd: ms(1, "SD")?,
            },
            "lognormal" => Self::LogNormal {
                median: ms(0, "MEDIAN")?,
                sigma: values[1],
            },
            _ => unreachable!("numbers() accepts the kinds above only"),
        };
        match parsed {
            Self::Uniform { min, max } if min > max => {
                Err(bad(spec, format!("MIN ≤ MAX, not {min} > {max}")))
            }
            Self::LogNormal { median, .. } if median <= 0.0 => {
                Err(bad(spec, "a MEDIAN above 0 ms"))
            }
            Self::LogNormal { sigma, .. } if !(sigma > 0.0 && sigma <= 5.0) => Err(bad(
                spec,
                format!("SIGMA, the standard deviation of the log, in (0, 5], not {sigma}"),
            )),
            p => Ok(p),
        }
    }

    /// The latency (ms) of draw `rng` (counter 0: a uniform and a normal from one draw).
    pub fn draw(&self, rng: &CounterRng) -> f64 {
        let u = rng.uniform(0) as f64;
        match self {
            Self::Fixed { ms } => *ms,
            Self::Uniform { min, max } => min + (max - min) * u,
            Self::Normal { mean, sd } => (mean + sd * rng.normal(0) as f64).max(0.0),
            Self::LogNormal { median, sigma } => median * (sigma * rng.normal(0) as f64).exp(),
            Self::Empirical { samples, .. } => {
                samples[((u * samples.len() as f64) as usize).min(samples.len() - 1)]
            }
        }
    }

    /// The distribution's mean (ms); normal: before the clamp at 0.
    pub fn mean_ms(&self) -> f64 {
        match self {
            Self::Fixed { ms } => *ms,
            Self::Uniform { min, max } => (min + max) / 2.0,
            Self::Normal { mean, .. } => *mean,
            Self::LogNormal { median, sigma } => median * (sigma * sigma / 2.0).exp(),
            Self::Empirical { samples, .. } => samples.iter().sum::<f64>() / samples.len() as f64,
        }
    }
}

impl std::fmt::Display for LatencySpec {
    /// The canonical spelling: the kind and its values in Rust's shortest round-trip form.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Fixed { ms } => write!(f, "fixed:{ms}"),
            Self::Uniform { min, max } => write!(f, "uniform:{min}:{max}"),
            Self::Normal { mean, sd } => write!(f, "normal:{mean}:{sd}"),
            Self::LogNormal { median, sigma } => write!(f, "lognormal:{median}:{sigma}"),
            Self::Empirical { path, .. } => write!(f, "empirical:{}", path.display()),
        }
    }
}

/// The numbers after `kind:` in `spec`, as many as `kind` takes.
fn numbers(spec: &str, kind: &str, rest: &str) -> Result<Vec<f64>> {
    let (want, form) = match kind {
        "fixed" => (1, "fixed:MS"),
        "uniform" => (2, "uniform:MIN:MAX"),
        "normal" => (2, "normal:MEAN:SD"),
        "lognormal" => (2, "lognormal:MEDIAN:SIGMA"),
        _ => {
            return Err(bad(
                spec,
                "fixed:MS, uniform:MIN:MAX, normal:MEAN:SD, lognormal:MEDIAN:SIGMA or empirical:FILE.csv (ms)",
            ))
        }
    };
    let parts: Vec<&str> = if rest.is_empty() {
        Vec::new()
    } else {
        rest.split(':').collect()
    };
    if parts.len() != want {
        return Err(bad(
            spec,
            format!("`{form}`: {want} value(s) after `{kind}:`"),
        ));
    }
    parts
        .iter()
        .map(|p| match p.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(bad(
                spec,
                format!("`{form}` with finite numbers, not `{p}`"),
            )),
        })
        .collect()
}

/// The latencies (ms) of a one-column CSV file: an optional header line, then one finite,
/// non-negative value per line (blank lines skipped); at least one.
fn read_samples(path: &Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let row_err = |row: usize, message: String| Error::LatencyFile {
        path: path.to_path_buf(),
        row,
        message,
    };
    let mut samples = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let cell = line.trim();
        if cell.is_empty() {
            continue;
        }
        if cell.contains(',') {
            return Err(row_err(i + 1, format!("`{cell}`: expected one column")));
        }
        match cell.parse::<f64>() {
            Ok(v) if v.is_finite() && (0.0..=MAX_LATENCY_MS).contains(&v) => samples.push(v),
            Ok(v) => {
                return Err(row_err(
                    i + 1,
                    format!("{v}: expected a latency in 0 ..= {MAX_LATENCY_MS} ms"),
                ))
            }
            Err(_) if samples.is_empty() && i == 0 => {} // a header
            Err(_) => return Err(row_err(i + 1, format!("`{cell}` is not a number"))),
        }
    }
    if samples.is_empty() {
        return Err(Error::LatencyFile {
            path: path.to_path_buf(),
            row: 0,
            message: "holds no latency; expected one value (ms) per line".into(),
        });
    }
    Ok(samples)
}

/// A latency spec is written as its canonical spelling ([`std::fmt::Display`]).
impl serde::Serialize for LatencySpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// A latency spec is read by [`LatencySpec::parse`] (an empirical file is read again).
impl<'de> serde::Deserialize<'de> for LatencySpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Self::parse(&text).map_err(serde::de::Error::custom)
    }
}

/// When the retargeter runs on a stream's frames.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Default,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum UpdatePolicy {
    /// One update, from the first frame captured after the trigger that arrives (the
    /// paper's protocol, and the only policy of an on-demand camera).
    #[default]
    Once,
    /// Every frame that arrives, captured after the trigger, runs the guard and the
    /// retargeter, until the pads close on goals that came from an update.
    EveryFrame,
}

impl UpdatePolicy {
    /// Both policies, in their order.
    pub const ALL: [UpdatePolicy; 2] = [UpdatePolicy::Once, UpdatePolicy::EveryFrame];

    /// The name written to `episodes.csv` and given on the command line: `once` or
    /// `every-frame`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Once => "once",
            Self::EveryFrame => "every-frame",
        }
    }
}

impl std::fmt::Display for UpdatePolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `once` or `every-frame`; other text is [`Error::UpdatePolicy`].
impl std::str::FromStr for UpdatePolicy {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| Error::UpdatePolicy(s.to_string()))
    }
}

/// The camera of one episode: on demand (the paper's protocol, `period_ms = 0`) or a stream
/// of frames with drawn latencies (`period_ms > 0`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StreamParams {
    /// Frame period P (ms); 0 = on demand: a capture of age zero after the hold L.
    pub period_ms: f64,
    /// How each frame's latency is drawn (ms); unused on demand.
    pub latency: LatencySpec,
    /// Probability that a frame never arrives, in [0, 1).
    pub drop_prob: f64,
    /// Probability that a frame keeps the previous frame's latency, in [0, 1).
    pub hold_prob: f64,
    /// When the retargeter runs.
    pub updates: UpdatePolicy,
}

impl Default for StreamParams {
    /// The paper's on-demand camera.
    fn default() -> Self {
        Self {
            period_ms: 0.0,
            latency: LatencySpec::Fixed { ms: 0.0 },
            drop_prob: 0.0,
            hold_prob: 0.0,
            updates: UpdatePolicy::Once,
        }
    }
}

impl StreamParams {
    /// True for a stream (`period_ms > 0`), false for the paper's on-demand camera.
    pub fn is_stream(&self) -> bool {
        self.period_ms > 0.0
    }

    /// The `latency` cell of `episodes.csv`: the spec's canonical spelling for a stream,
    /// `None` (an empty cell) on demand.
    pub fn latency_cell(&self) -> Option<String> {
        self.is_stream().then(|| self.latency.to_string())
    }

    /// The stream of episode `seed` of run `seed_base` (`None` on demand).
    pub fn frame_stream(&self, seed_base: u32, seed: u32) -> Option<FrameStream> {
        self.is_stream().then(|| FrameStream {
            period_s: self.period_ms / 1000.0,
            latency: self.latency.clone(),
            drop_prob: self.drop_prob,
            hold_prob: self.hold_prob,
            seed_base,
            seed,
        })
    }

    /// Check the values for a control tick of `dt_ms` (ms): a period of 0 (on demand) or of
    /// at least one tick and at most [`MAX_PERIOD_MS`], probabilities in [0, 1), and on
    /// demand only the defaults of the stream's other keys (an on-demand camera has no
    /// latency distribution, drops, holds or per-frame updates). Errors name the key as
    /// `stream.KEY`, with the value and what was expected.
    pub fn check(&self, dt_ms: f64) -> Result<()> {
        let p = self.period_ms;
        if !(p == 0.0 || (p.is_finite() && p >= dt_ms - 1e-9 && p <= MAX_PERIOD_MS)) {
            return Err(Error::range(
                "stream.period_ms",
                p,
                format!("0 (on demand) or a frame period of {dt_ms} ..= {MAX_PERIOD_MS} ms (at least one control tick)"),
            ));
        }
        for (key, v) in [
            ("stream.drop_prob", self.drop_prob),
            ("stream.hold_prob", self.hold_prob),
        ] {
            if !PROBABILITIES.contains(&v) {
                return Err(Error::range(key, v, PROBABILITY_EXPECTED));
            }
        }
        if !self.is_stream() {
            let paper = Self::default();
            let stream_only = [
                (
                    "stream.latency",
                    self.latency != paper.latency,
                    self.latency.to_string(),
                ),
                (
                    "stream.drop_prob",
                    self.drop_prob != 0.0,
                    self.drop_prob.to_string(),
                ),
                (
                    "stream.hold_prob",
                    self.hold_prob != 0.0,
                    self.hold_prob.to_string(),
                ),
                (
                    "stream.updates",
                    self.updates != paper.updates,
                    self.updates.to_string(),
                ),
            ];
            if let Some((key, _, value)) = stream_only.into_iter().find(|(_, set, _)| *set) {
                return Err(Error::StreamOnly { key, value });
            }
        }
        Ok(())
    }
}

/// The values a drop or hold probability may take, [0, 1) (1 would drop, or hold, every frame).
pub const PROBABILITIES: std::ops::Range<f64> = 0.0..1.0;

/// What a refused drop or hold probability was expected to be.
pub const PROBABILITY_EXPECTED: &str = "a probability in [0, 1)";

/// The longest frame period a stream may have (ms): one frame a second.
pub const MAX_PERIOD_MS: f64 = 1000.0;

/// The stream of one episode's camera.
#[derive(Debug, Clone)]
pub struct FrameStream {
    /// Frame period P (s), > 0.
    pub period_s: f64,
    pub latency: LatencySpec,
    /// Probability that a frame never arrives, in [0, 1).
    pub drop_prob: f64,
    /// Probability that a frame keeps the previous frame's latency, in [0, 1).
    pub hold_prob: f64,
    /// The run's seed base and the episode's seed: the key of every draw.
    pub seed_base: u32,
    pub seed: u32,
}

/// One frame of a stream, in capture order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamFrame {
    /// Frame index j (0 = the episode's first).
    pub index: u32,
    /// Capture time t_j (s since the episode's start).
    pub capture_s: f64,
    /// Drawn latency d_j (s), before queueing.
    pub latency_s: f64,
    /// Arrival a_j (s since the episode's start); `None` for a dropped frame.
    pub arrival_s: Option<f64>,
}

impl FrameStream {
    fn rng(&self, frame: u32, stream: Stream) -> CounterRng {
        CounterRng::new(self.seed_base, self.seed, frame, stream)
    }

    /// The phase φ (s) in [0, P): the first frame's capture time.
    pub fn phase_s(&self) -> f64 {
        self.period_s * self.rng(0, Stream::FramePhase).uniform(0) as f64
    }

    /// The frames in capture order, without end.
    pub fn frames(&self) -> Frames {
        Frames {
            stream: self.clone(),
            phase_s: self.phase_s(),
            next: 0,
            latency_s: 0.0,
            last_arrival_s: f64::NEG_INFINITY,
        }
    }
}

/// The frames of a [`FrameStream`], in capture order: each frame's latency and arrival
/// depend on the frames before it (holds, in-order delivery).
#[derive(Debug, Clone)]
pub struct Frames {
    stream: FrameStream,
    phase_s: f64,
    next: u32,
    /// The previous frame's latency (s).
    latency_s: f64,
    /// The arrival of the last delivered frame (s).
    last_arrival_s: f64,
}

impl Iterator for Frames {
    type Item = StreamFrame;

    fn next(&mut self) -> Option<StreamFrame> {
        let (s, j) = (&self.stream, self.next);
        let held = j > 0 && (s.rng(j, Stream::FrameHold).uniform(0) as f64) < s.hold_prob;
        if !held {
            self.latency_s = s.latency.draw(&s.rng(j, Stream::FrameLatency)) / 1000.0;
        }
        let capture_s = self.phase_s + j as f64 * s.period_s;
        let dropped = (s.rng(j, Stream::FrameDrop).uniform(0) as f64) < s.drop_prob;
        let arrival_s = (!dropped).then(|| (capture_s + self.latency_s).max(self.last_arrival_s));
        if let Some(a) = arrival_s {
            self.last_arrival_s = a;
        }
        self.next = j.checked_add(1)?;
        Some(StreamFrame {
            index: j,
            capture_s,
            latency_s: self.latency_s,
            arrival_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(latency: &str, drop_prob: f64, hold_prob: f64, seed: u32) -> FrameStream {
        FrameStream {
            period_s: 1.0 / 30.0,
            latency: LatencySpec::parse(latency).unwrap(),
            drop_prob,
            hold_prob,
            seed_base: 0,
            seed,
        }
    }

    /// Mean and standard deviation (ms) of the drawn latencies of `n` frames.
    fn moments(s: &FrameStream, n: usize) -> (f64, f64) {
        let d: Vec<f64> = s.frames().take(n).map(|f| f.latency_s * 1000.0).collect();
        let mean = d.iter().sum::<f64>() / n as f64;
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        (mean, var.sqrt())
    }

    #[test]
    fn a_long_stream_has_the_requested_latency_statistics() {
        let n = 100_000;
        let cases = [
            ("fixed:66", 66.0, 0.0),
            ("uniform:100:250", 175.0, 150.0 / 12f64.sqrt()),
            ("normal:80:10", 80.0, 10.0),
            // σ_log = 0.5: mean = 100·e^0.125, sd = mean·√(e^0.25 − 1).
            (
                "lognormal:100:0.5",
                100.0 * 0.125f64.exp(),
                100.0 * 0.125f64.exp() * (0.25f64.exp() - 1.0).sqrt(),
            ),
        ];
        for (spec, mean, sd) in cases {
            let s = stream(spec, 0.0, 0.0, 3);
            let (m, v) = moments(&s, n);
            assert!(
                (m - mean).abs() < 0.01 * mean + 0.05,
                "{spec}: mean {m} vs {mean}"
            );
            assert!((v - sd).abs() < 0.02 * sd + 0.05, "{spec}: sd {v} vs {sd}");
            assert!((s.latency.mean_ms() - mean).abs() < 1e-9, "{spec}");
        }
        // Clamped at 0: a normal centred on 0 has half its draws at exactly 0.
        let zeros = stream("normal:0:10", 0.0, 0.0, 1)
            .frames()
            .take(10_000)
            .filter(|f| f.latency_s == 0.0)
            .count();
        assert!((4_500..5_500).contains(&zeros), "{zeros} zeros");
    }

    #[test]
    fn frames_arrive_in_capture_order_at_or_after_their_latency() {
        let s = stream("uniform:0:200", 0.1, 0.0, 5);
        let mut last = f64::NEG_INFINITY;
        let (mut queued, mut delivered) = (0, 0);
        for f in s.frames().take(20_000) {
            assert!((f.capture_s - (s.phase_s() + f.index as f64 * s.period_s)).abs() < 1e-9);
            if let Some(a) = f.arrival_s {
                assert!(a >= last && a >= f.capture_s + f.latency_s - 1e-12, "{f:?}");
                queued += (a > f.capture_s + f.latency_s) as u32;
                delivered += 1;
                last = a;
            }
        }
        // 200 ms of spread over 33 ms frames: a late frame often holds back the next.
        assert!(
            queued > 2_000,
            "{queued} frames held back by an earlier one"
        );
        let dropped = 20_000 - delivered;
        assert!(
            (1_800..2_200).contains(&dropped),
            "{dropped} of 20000 dropped at 10 %"
        );
    }

    #[test]
    fn holds_repeat_the_previous_latency() {
        let s = stream("uniform:0:100", 0.0, 0.3, 9);
        let f: Vec<StreamFrame> = s.frames().take(20_000).collect();
        let repeats = f
            .windows(2)
            .filter(|w| w[0].latency_s == w[1].latency_s)
            .count();
        assert!(
            (5_700..6_300).contains(&repeats),
            "{repeats} of 19999 held at 30 %"
        );
    }

    #[test]
    fn the_stream_is_a_function_of_its_key_alone() {
        let a: Vec<_> = stream("lognormal:100:0.5", 0.02, 0.1, 4)
            .frames()
            .take(500)
            .collect();
        let b: Vec<_> = stream("lognormal:100:0.5", 0.02, 0.1, 4)
            .frames()
            .take(500)
            .collect();
        assert_eq!(a, b);
        let c: Vec<_> = stream("lognormal:100:0.5", 0.02, 0.1, 5)
            .frames()
            .take(500)
            .collect();
        assert_ne!(a, c);
        let phase = stream("fixed:0", 0.0, 0.0, 4).phase_s();
        assert!((0.0..1.0 / 30.0).contains(&phase));
    }

    #[test]
    fn specs_parse_to_their_canonical_spelling_and_bad_ones_are_named() {
        for (given, canonical) in [
            ("fixed:66", "fixed:66"),
            ("fixed:66.0", "fixed:66"),
            ("uniform: 100 :250", "uniform:100:250"),
            ("normal:80:0", "normal:80:0"),
            ("lognormal:100:0.5", "lognormal:100:0.5"),
        ] {
            assert_eq!(LatencySpec::parse(given).unwrap().to_string(), canonical);
        }
        for (spec, says) in [
            ("fixed", "1 value(s)"),
            ("fixed:-1", "MS in 0 ..= 10000 ms, not -1"),
            ("fixed:nan", "finite numbers, not `nan`"),
            ("uniform:250:100", "MIN ≤ MAX"),
            ("normal:80", "2 value(s)"),
            ("lognormal:100:0", "SIGMA"),
            ("lognormal:0:0.5", "MEDIAN above 0"),
            ("gamma:1:2", "fixed:MS, uniform:MIN:MAX"),
            ("empirical:", "empirical:FILE.csv"),
        ] {
            let e = LatencySpec::parse(spec).unwrap_err().to_string();
            assert!(e.contains(spec) && e.contains(says), "{spec}: {e}");
        }
    }

    #[test]
    fn an_empirical_file_is_drawn_with_replacement_and_checked_row_by_row() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("lat.csv");
        std::fs::write(&good, "latency_ms\n60\n\n70\n80\n").unwrap();
        let spec = LatencySpec::parse(&format!("empirical:{}", good.display())).unwrap();
        assert_eq!(spec.mean_ms(), 70.0);
        let s = FrameStream {
            latency: spec,
            ..stream("fixed:0", 0.0, 0.0, 2)
        };
        let mut seen = std::collections::BTreeSet::new();
        for f in s.frames().take(3_000) {
            seen.insert((f.latency_s * 1000.0).round() as i64);
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![60, 70, 80]);
        for (body, says) in [
            ("", "holds no latency"),
            ("latency_ms\n", "holds no latency"),
            ("60\n-5\n", "row 2: -5: expected a latency"),
            ("60\ninf\n", "row 2: inf: expected"),
            ("60\nabc\n", "row 2: `abc` is not a number"),
            ("60,1\n", "row 1: `60,1`: expected one column"),
        ] {
            let p = dir.path().join("bad.csv");
            std::fs::write(&p, body).unwrap();
            let e = LatencySpec::parse(&format!("empirical:{}", p.display())).unwrap_err();
            assert!(e.to_string().contains(says), "{body:?}: {e}");
        }
        let e = LatencySpec::parse("empirical:/no/such/file.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/no/such/file.csv"), "{e}");
    }
}
