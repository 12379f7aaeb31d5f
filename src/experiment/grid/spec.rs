//! The grid's definition: its modes, shifts, lags, camera axes, conveyor speeds and seeds
//! ([`GridSpec`]), its
//! shards, the checks of its values, and its plan (every episode in canonical order).

use serde::{Deserialize, Serialize};

use crate::error::{number, Error, GridField, GridSize, Result};
use crate::experiment::key::{lag_us, planned_shift_um, speed_um_s};
use crate::pipeline::{EpisodeSpec, Model};
use crate::retarget::Mode;
use crate::sim::conveyor::{MotionParams, DEFAULT_TRAVEL_M, MAX_SPEED_M_S};
use crate::sim::stream::{
    LatencySpec, StreamParams, UpdatePolicy, MAX_PERIOD_MS, PROBABILITIES, PROBABILITY_EXPECTED,
};

/// A grid value's whole-unit key (µm of a shift, µs of a lag or period), `None` if it has none.
type WholeKey = fn(&f64) -> Option<i64>;

/// The most episodes one grid may plan (before a shard is taken): 10 million, about 1,300
/// paper grids, ~10 GB of rows in memory. Checked before any episode is allocated.
pub const MAX_EPISODES: u64 = 10_000_000;

/// The conveyor preset's travel (m): the most, in whole centimetres, that a 4 cm shift
/// leaves inside the default reach disc (0.16 − √2 × 0.04 − 0.04 = 0.063 m).
pub const CONVEYOR_PRESET_TRAVEL_M: f64 = 0.06;

/// The cells and seeds of a run. The camera axes (`period_ms` … `hold_prob`) hold one
/// on-demand value each by default (the paper's camera; a run.json written before them
/// reads so): their every combination is one camera of the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    pub modes: Vec<Mode>,
    /// Shifts r (cm), each a whole number of micrometres.
    pub shifts_cm: Vec<f64>,
    /// Lags L (ms), each a whole number of microseconds: the paper's hold, on an on-demand
    /// camera only (`[0]` with a stream).
    pub lags_ms: Vec<f64>,
    /// Frame periods P (ms), each 0 (on demand, the paper's camera) or a stream's period of
    /// at most [`MAX_PERIOD_MS`], a whole number of microseconds.
    #[serde(default = "on_demand_periods")]
    pub period_ms: Vec<f64>,
    /// How a stream's frame latencies are drawn (ms); on demand only the default
    /// (`fixed:0`, unused).
    #[serde(default = "on_demand_latencies")]
    pub latencies: Vec<LatencySpec>,
    /// When the retargeter runs on a stream's frames; on demand only `once`.
    #[serde(default = "on_demand_updates")]
    pub updates: Vec<UpdatePolicy>,
    /// Probabilities that a frame never arrives, each in [0, 1); on demand only 0.
    #[serde(default = "no_probability")]
    pub drop_prob: Vec<f64>,
    /// Probabilities that a frame keeps the previous frame's latency, each in [0, 1); on
    /// demand only 0.
    #[serde(default = "no_probability")]
    pub hold_prob: Vec<f64>,
    /// Conveyor speeds v (cm/s), each in 0 ..= 50 and a whole number of µm/s: 0 = a still
    /// cube (the paper's; a run.json written before the conveyor reads so).
    #[serde(default = "still")]
    pub speeds_cm_s: Vec<f64>,
    /// The conveyor's travel (m) at every speed above 0 (`motion.travel_m`).
    #[serde(default = "default_travel")]
    pub travel_m: f64,
    /// Seeds per cell: k = 0 .. seeds.
    pub seeds: u32,
    pub seed_base: u32,
}

fn on_demand_periods() -> Vec<f64> {
    vec![StreamParams::default().period_ms]
}

fn on_demand_latencies() -> Vec<LatencySpec> {
    vec![StreamParams::default().latency]
}

fn on_demand_updates() -> Vec<UpdatePolicy> {
    vec![StreamParams::default().updates]
}

fn no_probability() -> Vec<f64> {
    vec![0.0]
}

fn still() -> Vec<f64> {
    vec![MotionParams::default().speed_cm_s()]
}

fn default_travel() -> f64 {
    DEFAULT_TRAVEL_M
}

/// A grid's shift (cm) in whole micrometres: that of the rows its episodes write.
fn shift_key(shift_cm: &f64) -> Option<i64> {
    planned_shift_um(&EpisodeSpec::new(Mode::None, *shift_cm, 0.0, 0, 0))
}

/// A probability's key: the bits of the value its rows hold (0 and -0 alike).
fn probability_key(p: &f64) -> u64 {
    (p + 0.0).to_bits()
}

/// The first value of `v` whose key (by `key`) appears before it, with the value that has
/// that key first and the key.
fn first_repeat<T, K: PartialEq>(v: &[T], key: impl Fn(&T) -> K) -> Option<(&T, &T, K)> {
    let mut keys: Vec<K> = v.iter().map(key).collect();
    let i = (0..v.len()).find(|&i| keys[..i].contains(&keys[i]))?;
    let first = keys[..i].iter().position(|k| *k == keys[i])?;
    Some((&v[first], &v[i], keys.swap_remove(i)))
}

/// A repeat of `first` in the list `field`, whose key (µm or µs) is `key`: the same value
/// given twice ([`Error::RepeatedGridValue`]), or two values that one cell's rows would hold
/// ([`Error::SameGridCell`]).
fn repeated(field: GridField, first: f64, value: f64, key: i64) -> Error {
    if first.to_bits() == value.to_bits() {
        return Error::RepeatedGridValue {
            field,
            value: number(value),
        };
    }
    Error::SameGridCell {
        field,
        first: number(first),
        value: number(value),
        key,
    }
}

/// A value given twice in the list `field`, as its error names it.
fn twice(field: GridField, value: impl std::fmt::Display) -> Error {
    Error::RepeatedGridValue {
        field,
        value: value.to_string(),
    }
}

/// A latency spec of a grid's list: [`LatencySpec::parse`], with an empirical file that
/// cannot be read also refused as [`Error::LatencySpec`] (naming the spec and its file),
/// so that every refusal of a spec is one of the spec.
pub fn parse_latency(text: &str) -> Result<LatencySpec> {
    let text = text.trim();
    LatencySpec::parse(text).map_err(|e| match e {
        Error::Io { path, cause } => Error::LatencySpec {
            spec: text.to_string(),
            expected: format!(
                "a readable CSV file of latencies in ms, one per line ({}: {cause})",
                path.display()
            ),
        },
        e => e,
    })
}

/// A camera's values as an error names them: `period_ms = 33.3, latency = fixed:66, …`.
fn camera_text(c: &StreamParams) -> String {
    format!(
        "period_ms = {}, latency = {}, updates = {}, drop_prob = {}, hold_prob = {}",
        number(c.period_ms),
        c.latency,
        c.updates,
        number(c.drop_prob),
        number(c.hold_prob)
    )
}

impl GridSpec {
    /// The paper's grid (§III-A) for all five modes: 6 shifts × 5 lags × 50 seeds × 5 modes,
    /// on demand.
    pub fn paper() -> Self {
        Self {
            modes: Mode::PAPER.to_vec(),
            shifts_cm: vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0],
            lags_ms: vec![0.0, 100.0, 200.0, 300.0, 400.0],
            period_ms: on_demand_periods(),
            latencies: on_demand_latencies(),
            updates: on_demand_updates(),
            drop_prob: no_probability(),
            hold_prob: no_probability(),
            speeds_cm_s: still(),
            travel_m: default_travel(),
            seeds: 50,
            seed_base: 0,
        }
    }

    /// The preset `stream`: a 30 Hz camera (P = 33.3 ms) whose frames arrive after
    /// `fixed:66`, `lognormal:100:0.5` or `uniform:100:250` ms, 2 % of them dropped, none
    /// held, under both update policies; the paper's shifts and five modes, lag 0, 50 seeds
    /// (9,000 episodes).
    pub fn stream_preset() -> Self {
        Self {
            lags_ms: vec![0.0],
            period_ms: vec![33.3],
            latencies: vec![
                LatencySpec::Fixed { ms: 66.0 },
                LatencySpec::LogNormal {
                    median: 100.0,
                    sigma: 0.5,
                },
                LatencySpec::Uniform {
                    min: 100.0,
                    max: 250.0,
                },
            ],
            updates: UpdatePolicy::ALL.to_vec(),
            drop_prob: vec![0.02],
            hold_prob: vec![0.0],
            ..Self::paper()
        }
    }

    /// The conveyor preset: the stream preset's camera with every-frame updates, belts of
    /// 0, 2, 5 and 10 cm/s, shifts 0 and 4 cm, all six modes, 50 seeds (7,200 episodes).
    /// Its travel is [`CONVEYOR_PRESET_TRAVEL_M`]: the default 0.15 m with a 4 cm shift would
    /// leave the default reach disc (0.16 m around the workspace centre, of which √2 × 0.04 m
    /// go to the initial square), which the grid refuses.
    pub fn conveyor_preset() -> Self {
        Self {
            modes: Mode::ALL.to_vec(),
            shifts_cm: vec![0.0, 4.0],
            updates: vec![UpdatePolicy::EveryFrame],
            speeds_cm_s: vec![0.0, 2.0, 5.0, 10.0],
            travel_m: CONVEYOR_PRESET_TRAVEL_M,
            ..Self::stream_preset()
        }
    }

    /// This grid with camera `c` as the one value of each camera axis (e.g. a config's
    /// `[stream]` keys, [`crate::config::StreamConfig::params`]).
    pub fn with_camera(self, c: &StreamParams) -> Self {
        Self {
            period_ms: vec![c.period_ms],
            latencies: vec![c.latency.clone()],
            updates: vec![c.updates],
            drop_prob: vec![c.drop_prob],
            hold_prob: vec![c.hold_prob],
            ..self
        }
    }

    /// This grid with conveyor `m` (e.g. a config's `[motion]` keys,
    /// [`crate::config::MotionConfig::params`]): its speed the one value of `speeds_cm_s`, its
    /// travel the grid's.
    pub fn with_motion(self, m: &MotionParams) -> Self {
        Self {
            speeds_cm_s: vec![m.speed_cm_s()],
            travel_m: m.travel_m,
            ..self
        }
    }

    /// The conveyor of speed `speed_cm_s` (cm/s) and this grid's travel.
    pub fn motion(&self, speed_cm_s: f64) -> MotionParams {
        MotionParams::new(speed_cm_s, self.travel_m)
    }

    /// Whether a camera axis asks for a stream: a period above 0 or a latency other than
    /// the default (which a stream alone has).
    pub fn asks_for_stream(&self) -> bool {
        let on_demand = StreamParams::default();
        self.period_ms.iter().any(|&p| p != 0.0)
            || self.latencies.iter().any(|l| *l != on_demand.latency)
    }

    /// How many values each list holds.
    pub fn size(&self) -> GridSize {
        GridSize {
            modes: self.modes.len(),
            shifts: self.shifts_cm.len(),
            lags: self.lags_ms.len(),
            periods: self.period_ms.len(),
            latencies: self.latencies.len(),
            updates: self.updates.len(),
            drops: self.drop_prob.len(),
            holds: self.hold_prob.len(),
            speeds: self.speeds_cm_s.len(),
            seeds: self.seeds,
        }
    }

    /// Episodes in the whole grid (saturating; no allocation).
    pub fn episode_count(&self) -> u64 {
        self.size().episodes()
    }

    /// Every camera of the grid, in canonical order: period, latency, updates, drop, hold.
    pub fn cameras(&self) -> Vec<StreamParams> {
        let mut v = Vec::new();
        for &period_ms in &self.period_ms {
            for latency in &self.latencies {
                for &updates in &self.updates {
                    for &drop_prob in &self.drop_prob {
                        for &hold_prob in &self.hold_prob {
                            v.push(StreamParams {
                                period_ms,
                                latency: latency.clone(),
                                drop_prob,
                                hold_prob,
                                updates,
                            });
                        }
                    }
                }
            }
        }
        v
    }

    /// The episode of cell (`shift_cm`, `lag_ms`) with mode `none`, seed 0 and an on-demand
    /// camera: what the checks of a cell look at (episodes of one cell differ only in mode
    /// and seed).
    fn cell(&self, shift_cm: f64, lag_ms: f64) -> EpisodeSpec {
        EpisodeSpec::new(Mode::None, shift_cm, lag_ms, self.seed_base, 0)
    }

    /// Refuse what [`GridSpec::check_lists`] refuses, then the camera's combinations: a lag
    /// other than 0 with a stream ([`Error::GridLagWithStream`]: a period above 0 or a
    /// latency in the grid), and beside a period of 0 (on demand) a latency, an update
    /// policy, a drop or a hold probability that only a stream has
    /// ([`Error::GridStreamOnly`]).
    pub fn check(&self) -> Result<()> {
        self.check_lists()?;
        self.check_camera()
    }

    /// Refuse an empty list ([`Error::EmptyGrid`]), a period outside 0 ..= [`MAX_PERIOD_MS`]
    /// ms or a probability outside [0, 1) ([`Error::GridValueOutOfRange`]), a shift, lag or
    /// period that is not a whole number of micrometres or microseconds
    /// ([`Error::GridValueNotWhole`]: cells are told apart in those units), a value given
    /// twice in one list ([`Error::RepeatedGridValue`]; latencies by their canonical
    /// spelling), two values of one list in the same whole µm or µs, whose rows would be one
    /// cell's ([`Error::SameGridCell`], e.g. shifts 1 and 1.0000000001 cm, both written 1)
    /// and a grid of more than [`MAX_EPISODES`] episodes ([`Error::TooManyEpisodes`]): each
    /// list on its own, not the camera's combinations ([`GridSpec::check`]).
    pub fn check_lists(&self) -> Result<()> {
        if self.episode_count() == 0 {
            return Err(Error::EmptyGrid);
        }
        self.check_ranges()?;
        let lists: [(GridField, &[f64], WholeKey); 4] = [
            (GridField::ShiftsCm, &self.shifts_cm, shift_key),
            (GridField::LagsMs, &self.lags_ms, |l| lag_us(*l)),
            (GridField::PeriodMs, &self.period_ms, |p| lag_us(*p)),
            (GridField::SpeedsCmS, &self.speeds_cm_s, |v| speed_um_s(*v)),
        ];
        for (field, values, key) in lists {
            if let Some(&value) = values.iter().find(|v| key(v).is_none()) {
                return Err(Error::GridValueNotWhole { field, value });
            }
        }
        if let Some((_, m, _)) = first_repeat(&self.modes, Mode::clone) {
            return Err(twice(GridField::Modes, m.name()));
        }
        for (field, values, key) in lists {
            if let Some((&first, &v, Some(k))) = first_repeat(values, key) {
                return Err(repeated(field, first, v, k));
            }
        }
        self.check_camera_repeats()?;
        self.check_size()
    }

    /// Refuse a period outside 0 ..= [`MAX_PERIOD_MS`] ms, a drop or hold probability
    /// outside [0, 1) and a speed outside 0 ..= 50 cm/s (NaN among them).
    fn check_ranges(&self) -> Result<()> {
        let out = |field, value: f64, expected: &str| Error::GridValueOutOfRange {
            field,
            value,
            expected: expected.to_string(),
        };
        if let Some(&p) = self
            .period_ms
            .iter()
            .find(|&&p| !(p == 0.0 || (p > 0.0 && p <= MAX_PERIOD_MS)))
        {
            let expected =
                format!("0 (on demand) or a frame period above 0 and at most {MAX_PERIOD_MS} ms");
            return Err(out(GridField::PeriodMs, p, &expected));
        }
        for (field, values) in [
            (GridField::DropProb, &self.drop_prob),
            (GridField::HoldProb, &self.hold_prob),
        ] {
            if let Some(&v) = values.iter().find(|v| !PROBABILITIES.contains(*v)) {
                return Err(out(field, v, PROBABILITY_EXPECTED));
            }
        }
        let max_cm_s = MAX_SPEED_M_S * 100.0;
        if let Some(&v) = self
            .speeds_cm_s
            .iter()
            .find(|&&v| !(v >= 0.0 && v <= max_cm_s))
        {
            let expected = format!("a conveyor speed in 0 ..= {max_cm_s} cm/s (0 = a still cube)");
            return Err(out(GridField::SpeedsCmS, v, &expected));
        }
        Ok(())
    }

    /// Refuse a latency (by its canonical spelling), an update policy or a probability given
    /// twice.
    fn check_camera_repeats(&self) -> Result<()> {
        if let Some((_, l, _)) = first_repeat(&self.latencies, LatencySpec::to_string) {
            return Err(twice(GridField::Latencies, l));
        }
        if let Some((_, u, _)) = first_repeat(&self.updates, |u| *u) {
            return Err(twice(GridField::Updates, u));
        }
        for (field, values) in [
            (GridField::DropProb, &self.drop_prob),
            (GridField::HoldProb, &self.hold_prob),
        ] {
            if let Some((_, &v, _)) = first_repeat(values, probability_key) {
                return Err(twice(field, number(v)));
            }
        }
        Ok(())
    }

    /// Refuse a lag other than 0 with a stream, and beside a period of 0 a value only a
    /// stream has (see [`GridSpec::check`]).
    fn check_camera(&self) -> Result<()> {
        let on_demand = StreamParams::default();
        let period = self.period_ms.iter().find(|&&p| p != 0.0);
        let latency = self.latencies.iter().find(|l| **l != on_demand.latency);
        if let Some(&lag) = self.lags_ms.iter().find(|&&l| l != 0.0) {
            let with = match (period, latency) {
                (Some(&p), _) => Some((GridField::PeriodMs, number(p))),
                (None, Some(l)) => Some((GridField::Latencies, l.to_string())),
                (None, None) => None,
            };
            if let Some((with, value)) = with {
                return Err(Error::GridLagWithStream { lag, with, value });
            }
        }
        if !self.period_ms.contains(&0.0) {
            return Ok(());
        }
        let stream_only = [
            (
                GridField::Latencies,
                latency.map(LatencySpec::to_string),
                on_demand.latency.to_string(),
            ),
            (
                GridField::Updates,
                self.updates
                    .iter()
                    .find(|&&u| u != on_demand.updates)
                    .map(|u| u.to_string()),
                on_demand.updates.to_string(),
            ),
            (
                GridField::DropProb,
                self.drop_prob
                    .iter()
                    .find(|&&d| d != 0.0)
                    .map(|&d| number(d)),
                "0".to_string(),
            ),
            (
                GridField::HoldProb,
                self.hold_prob
                    .iter()
                    .find(|&&h| h != 0.0)
                    .map(|&h| number(h)),
                "0".to_string(),
            ),
        ];
        match stream_only
            .into_iter()
            .find(|(_, value, _)| value.is_some())
        {
            Some((field, Some(value), default)) => Err(Error::GridStreamOnly {
                field,
                value,
                default,
            }),
            _ => Ok(()),
        }
    }

    /// Refuse a grid of more than [`MAX_EPISODES`] episodes.
    fn check_size(&self) -> Result<()> {
        let episodes = self.episode_count();
        if episodes > MAX_EPISODES {
            return Err(Error::TooManyEpisodes {
                size: self.size(),
                episodes,
                max: MAX_EPISODES,
            });
        }
        Ok(())
    }

    /// Every episode in canonical order: mode, shift, lag, camera (period, latency, updates,
    /// drop, hold: [`GridSpec::cameras`]), speed, seed. Call [`GridSpec::check`] first (or use
    /// [`GridSpec::plan`]): this allocates the whole grid.
    pub fn episodes(&self) -> Vec<EpisodeSpec> {
        let cameras = self.cameras();
        let mut v = Vec::with_capacity(self.episode_count().min(MAX_EPISODES) as usize);
        for mode in &self.modes {
            for &s in &self.shifts_cm {
                for &l in &self.lags_ms {
                    for camera in &cameras {
                        for &speed in &self.speeds_cm_s {
                            for seed in 0..self.seeds {
                                let spec =
                                    EpisodeSpec::new(mode.clone(), s, l, self.seed_base, seed);
                                v.push(
                                    spec.with_stream(camera.clone())
                                        .with_motion(self.motion(speed)),
                                );
                            }
                        }
                    }
                }
            }
        }
        v
    }

    /// Check every shift, lag and period against `model` (a reachable shift, a lag shorter
    /// than half an episode, a period of at least one control tick:
    /// [`Model::validate_spec`]); a refusal is [`Error::BadGridCell`], naming the list and
    /// the value. Then every conveyor speed with the largest shift (naming `speeds_cm_s`), and
    /// every camera ([`GridSpec::cameras`], its
    /// [`StreamParams::check`]); a refusal is [`Error::BadGridCamera`]. Episodes of one cell
    /// differ only in mode and seed, which the checks do not depend on.
    pub fn check_cells(&self, model: &Model) -> Result<()> {
        let bad = |field, value, cause| Error::BadGridCell {
            field,
            value,
            cause: Box::new(cause),
        };
        for &s in &self.shifts_cm {
            model
                .validate_spec(&self.cell(s, 0.0))
                .map_err(|e| bad(GridField::ShiftsCm, s, e))?;
        }
        for &l in &self.lags_ms {
            model
                .validate_spec(&self.cell(0.0, l))
                .map_err(|e| bad(GridField::LagsMs, l, e))?;
        }
        for &p in &self.period_ms {
            let camera = StreamParams {
                period_ms: p,
                ..StreamParams::default()
            };
            model
                .validate_spec(&self.cell(0.0, 0.0).with_stream(camera))
                .map_err(|e| bad(GridField::PeriodMs, p, e))?;
        }
        self.check_speeds(model)?;
        for camera in self.cameras() {
            let text = camera_text(&camera);
            model
                .validate_spec(&self.cell(0.0, 0.0).with_stream(camera))
                .map_err(|e| Error::BadGridCamera {
                    camera: text,
                    cause: Box::new(e),
                })?;
        }
        Ok(())
    }
    /// Check every speed with the grid's largest shift against `model` (a belt that, with that
    /// shift, could carry the cube out of reach: [`Model::validate_spec`]); a refusal is
    /// [`Error::BadGridCell`] naming `speeds_cm_s` and the speed.
    fn check_speeds(&self, model: &Model) -> Result<()> {
        let largest = self.shifts_cm.iter().copied().fold(0.0, f64::max);
        for &v in &self.speeds_cm_s {
            let spec = self.cell(largest, 0.0).with_motion(self.motion(v));
            model.validate_spec(&spec).map_err(|e| Error::BadGridCell {
                field: GridField::SpeedsCmS,
                value: v,
                cause: Box::new(e),
            })?;
        }
        Ok(())
    }

    /// Refuse a mode that `model` has no retargeter for ([`Error::NoRetargeter`]): a custom
    /// mode must be added to the model ([`Model::with_retargeter`]) before its grid runs.
    pub fn check_modes(&self, model: &Model) -> Result<()> {
        for m in &self.modes {
            model.retargeter(m)?;
        }
        Ok(())
    }

    /// The custom modes of this grid, in its order.
    pub fn custom_modes(&self) -> Vec<&Mode> {
        self.modes.iter().filter(|m| !m.is_builtin()).collect()
    }

    /// The checked episodes of `shard` (all of them without one), in canonical order. A
    /// shard past the grid's last episode (more shards than episodes) holds none: its run is
    /// empty and complete, and merges with the others.
    pub fn plan(&self, shard: Option<Shard>) -> Result<Vec<EpisodeSpec>> {
        self.check()?;
        shard.map(Shard::check).transpose()?;
        let all = self.episodes();
        Ok(match shard {
            None => all,
            Some(sh) => all
                .into_iter()
                .enumerate()
                .filter(|(i, _)| *i as u64 % sh.count as u64 == sh.index as u64)
                .map(|(_, s)| s)
                .collect(),
        })
    }
}

/// Shard K of N: the episodes whose canonical index i has i mod N = K.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// Refuse a shard of no shards or past the last ([`Error::OutOfRange`] with key
    /// `shard`): shard K of N needs 0 ≤ K < N.
    pub fn check(self) -> Result<()> {
        if self.count == 0 || self.index >= self.count {
            let expected = match self.count {
                0 => "N ≥ 1 shards (K/N with 0 ≤ K < N, e.g. 0/4)".to_string(),
                n => format!("K < N: shards 0/{n} … {}/{n}", n - 1),
            };
            return Err(Error::range("shard", self, expected));
        }
        Ok(())
    }
}

/// `K/N`, e.g. `0/4`: text of another form is [`Error::ShardForm`], K ≥ N or N = 0
/// [`Error::OutOfRange`] with key `shard` ([`Shard::check`]).
impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let form = || Error::ShardForm(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(form)?;
        let shard = Self {
            index: k.trim().parse().map_err(|_| form())?,
            count: n.trim().parse().map_err(|_| form())?,
        };
        shard.check()?;
        Ok(shard)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_episode_cap_is_checked_without_allocating() {
        let g = GridSpec {
            seeds: u32::MAX,
            ..GridSpec::paper()
        };
        assert_eq!(g.episode_count(), 150 * u32::MAX as u64);
        let e = g.plan(None).unwrap_err();
        assert!(
            matches!(
                e,
                Error::TooManyEpisodes {
                    max: MAX_EPISODES,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("lower seeds"), "{e}");
    }

    #[test]
    fn a_shard_is_k_of_n_written_k_slash_n() {
        let sh: Shard = " 1 / 4".parse().unwrap();
        assert_eq!(sh, Shard { index: 1, count: 4 });
        for text in ["1", "a/4", "1/2/3", "", "1 of 2", "-1/2"] {
            let e = text.parse::<Shard>().unwrap_err();
            assert!(
                matches!(&e, Error::ShardForm(t) if t == text),
                "{text}: {e}"
            );
        }
        for (text, expected) in [("4/4", "shards 0/4 … 3/4"), ("1/0", "N ≥ 1")] {
            let e = text.parse::<Shard>().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("`shard` = {text} is out of range")),
                "{e}"
            );
            assert!(e.contains(expected), "{e}");
        }
        // A shard built in code (or read from a run.json) is checked before its plan divides
        // by its count.
        let none = Shard { index: 0, count: 0 };
        let e = GridSpec::paper().plan(Some(none)).unwrap_err();
        assert!(
            matches!(&e, Error::OutOfRange { key, .. } if key == "shard"),
            "{e}"
        );
    }

    #[test]
    fn repeated_grid_values_name_their_field() {
        let g = GridSpec {
            shifts_cm: vec![0.0, 2.0, 2.0],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err().to_string();
        assert_eq!(e, "shifts_cm: 2 is given twice; give each shift once");
        let g = GridSpec {
            modes: vec![Mode::Icp, Mode::UarPf, Mode::Icp],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err().to_string();
        assert!(e.contains("modes: icp is given twice"), "{e}");
        // 0.3 and 0.1 + 0.2 plan the same row (shift_cm = 0.3): the same cell twice.
        let g = GridSpec {
            shifts_cm: vec![0.3, 0.1 + 0.2],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err();
        assert!(
            matches!(
                e,
                Error::SameGridCell {
                    field: GridField::ShiftsCm,
                    key: 3000,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn values_that_differ_but_are_written_alike_are_refused_naming_both() {
        let with = |shifts_cm: Vec<f64>, lags_ms: Vec<f64>| {
            let g = GridSpec {
                shifts_cm,
                lags_ms,
                ..GridSpec::paper()
            };
            g.check().unwrap_err().to_string()
        };
        assert_eq!(
            with(vec![1.0, 1.0000000001], vec![0.0]),
            "shifts_cm: 1 and 1.0000000001 are one shift: cells are told apart in whole micrometres (10000 here); give each shift once"
        );
        // A subnormal shift is the row of no shift; its message keeps to a few digits.
        let e = with(vec![0.0, 1e-310], vec![0.0]);
        assert!(
            e.starts_with("shifts_cm: 0 and 1e-310 are one shift"),
            "{e}"
        );
        let e = with(vec![0.0], vec![0.0, -0.0]);
        assert!(e.starts_with("lags_ms: 0 and -0 are one lag"), "{e}");
        let e = with(vec![0.0], vec![1e-310]);
        assert_eq!(
            e,
            "lags_ms: 1e-310 is not a whole number of microseconds; cells are told apart in whole µm of shift and µs of lag"
        );
    }

    #[test]
    fn shifts_and_lags_finer_than_a_micrometre_or_a_microsecond_are_refused() {
        for (g, field, value) in [
            (
                GridSpec {
                    shifts_cm: vec![2.0, 2.00001],
                    ..GridSpec::paper()
                },
                GridField::ShiftsCm,
                2.00001,
            ),
            (
                GridSpec {
                    lags_ms: vec![0.0, 33.3333],
                    ..GridSpec::paper()
                },
                GridField::LagsMs,
                33.3333,
            ),
        ] {
            let e = g.check().unwrap_err();
            let Error::GridValueNotWhole { field: f, value: v } = e else {
                panic!("{e}");
            };
            assert_eq!((f, v), (field, value));
        }
        let g = GridSpec {
            shifts_cm: vec![0.0001, 9.9999],
            lags_ms: vec![0.001, 33.333],
            ..GridSpec::paper()
        };
        g.check().unwrap();
    }

    /// A stream grid of `nearest` at shift 0: 2 latencies × 2 policies × 2 seeds, the
    /// preset's camera with the latencies `fixed:66` and `uniform:100:250` and holds.
    fn stream_grid() -> GridSpec {
        let preset = GridSpec::stream_preset();
        GridSpec {
            modes: vec![Mode::Nearest],
            shifts_cm: vec![0.0],
            latencies: vec![preset.latencies[0].clone(), preset.latencies[2].clone()],
            hold_prob: vec![0.1],
            seeds: 2,
            ..preset
        }
    }

    #[test]
    fn a_camera_grid_plans_every_camera_in_canonical_order() {
        let g = stream_grid();
        g.check().unwrap();
        let specs = g.episodes();
        assert_eq!((specs.len() as u64, g.episode_count()), (8, 8));
        let cells: Vec<(String, UpdatePolicy, u32)> = specs
            .iter()
            .map(|s| (s.stream.latency.to_string(), s.stream.updates, s.seed))
            .collect();
        let (once, every) = (UpdatePolicy::Once, UpdatePolicy::EveryFrame);
        let fixed = || "fixed:66".to_string();
        let uniform = || "uniform:100:250".to_string();
        assert_eq!(
            cells,
            [
                (fixed(), once, 0),
                (fixed(), once, 1),
                (fixed(), every, 0),
                (fixed(), every, 1),
                (uniform(), once, 0),
                (uniform(), once, 1),
                (uniform(), every, 0),
                (uniform(), every, 1),
            ]
        );
        for s in &specs {
            let c = &s.stream;
            assert_eq!((c.period_ms, c.drop_prob, c.hold_prob), (33.3, 0.02, 0.1));
        }
        // The paper's grid plans the on-demand camera alone, in its old order.
        let paper = GridSpec::paper().episodes();
        assert_eq!(paper.len(), 7500);
        assert!(paper.iter().all(|s| s.stream == StreamParams::default()));
        assert_eq!((paper[1].seed, paper[50].lag_ms), (1, 100.0));
    }

    #[test]
    fn the_stream_preset_is_nine_thousand_episodes_of_a_30_hz_camera() {
        let g = GridSpec::stream_preset();
        g.check().unwrap();
        let model = Model::new(crate::Config::default()).unwrap();
        g.check_cells(&model).unwrap();
        assert_eq!(g.episode_count(), 9000);
        let names: Vec<String> = g.latencies.iter().map(|l| l.to_string()).collect();
        assert_eq!(names, ["fixed:66", "lognormal:100:0.5", "uniform:100:250"]);
        assert_eq!(
            (&g.period_ms[..], &g.drop_prob[..], &g.hold_prob[..]),
            (&[33.3][..], &[0.02][..], &[0.0][..])
        );
        assert_eq!((g.lags_ms.clone(), g.seeds), (vec![0.0], 50));
        assert_eq!(g.modes, Mode::PAPER.to_vec());
    }

    #[test]
    fn the_conveyor_preset_fits_the_default_reach_which_the_default_travel_does_not() {
        let g = GridSpec::conveyor_preset();
        g.check().unwrap();
        let model = Model::new(crate::Config::default()).unwrap();
        g.check_cells(&model).unwrap();
        assert_eq!(g.episode_count(), 7200);
        assert_eq!(g.modes, Mode::ALL.to_vec());
        assert_eq!(
            (&g.speeds_cm_s[..], &g.shifts_cm[..], &g.updates[..]),
            (
                &[0.0, 2.0, 5.0, 10.0][..],
                &[0.0, 4.0][..],
                &[UpdatePolicy::EveryFrame][..]
            )
        );
        assert_eq!(g.latencies, GridSpec::stream_preset().latencies);
        let too_far = GridSpec {
            travel_m: DEFAULT_TRAVEL_M,
            ..g
        };
        let e = too_far.check_cells(&model).unwrap_err().to_string();
        assert!(e.contains("motion.travel_m"), "{e}");
    }

    #[test]
    fn a_grid_without_camera_axes_reads_as_on_demand_and_camera_axes_round_trip() {
        let old =
            r#"{"modes":["none"],"shifts_cm":[0.0],"lags_ms":[100.0],"seeds":2,"seed_base":0}"#;
        let g: GridSpec = serde_json::from_str(old).unwrap();
        assert_eq!(
            g,
            GridSpec {
                modes: vec![Mode::None],
                shifts_cm: vec![0.0],
                lags_ms: vec![100.0],
                seeds: 2,
                ..GridSpec::paper()
            }
        );
        let preset = GridSpec::stream_preset();
        let text = serde_json::to_string(&preset).unwrap();
        assert!(
            text.contains(r#""latencies":["fixed:66","lognormal:100:0.5","uniform:100:250"]"#),
            "{text}"
        );
        assert_eq!(serde_json::from_str::<GridSpec>(&text).unwrap(), preset);
    }

    /// The error of `stream_grid()` changed by `f`, checked.
    fn camera_refusal(f: impl FnOnce(&mut GridSpec)) -> Error {
        let mut g = stream_grid();
        f(&mut g);
        g.check().unwrap_err()
    }

    #[test]
    fn a_lag_with_a_stream_and_a_streams_values_on_demand_are_refused() {
        let e = camera_refusal(|g| g.lags_ms = vec![0.0, 100.0]);
        assert!(
            matches!(&e, Error::GridLagWithStream { lag, with: GridField::PeriodMs, value } if *lag == 100.0 && value == "33.3"),
            "{e}"
        );
        // Latencies with lags and no period: the lag is named first.
        let e = camera_refusal(|g| {
            g.period_ms = vec![0.0];
            g.lags_ms = vec![100.0];
        });
        assert!(
            matches!(&e, Error::GridLagWithStream { with: GridField::Latencies, value, .. } if value == "fixed:66"),
            "{e}"
        );
        let on_demand = |g: &mut GridSpec| {
            *g = GridSpec {
                period_ms: vec![0.0, 33.3],
                ..g.clone().with_camera(&StreamParams::default())
            }
        };
        // Each list that only a stream has, its value shown, and how a grid is given it.
        type Give = fn(&mut GridSpec);
        let cases: [(GridField, &str, Give); 4] = [
            (GridField::Latencies, "fixed:66", |g| {
                g.latencies = vec![LatencySpec::Fixed { ms: 66.0 }]
            }),
            (GridField::Updates, "every-frame", |g| {
                g.updates = UpdatePolicy::ALL.to_vec()
            }),
            (GridField::DropProb, "0.02", |g| {
                g.drop_prob = vec![0.0, 0.02]
            }),
            (GridField::HoldProb, "0.5", |g| g.hold_prob = vec![0.5]),
        ];
        for (field, shown, set) in cases {
            let e = camera_refusal(|g| {
                on_demand(g);
                set(g);
            });
            assert!(
                matches!(&e, Error::GridStreamOnly { field: f, value, .. } if *f == field && value == shown),
                "{field}: {e}"
            );
            assert!(e.to_string().contains("period_ms holds 0"), "{e}");
        }
        // The on-demand values beside a stream's period are no refusal.
        let mut g = stream_grid();
        on_demand(&mut g);
        g.check().unwrap();
    }

    #[test]
    fn camera_values_out_of_range_or_repeated_name_their_list() {
        let out = |e: Error, field: GridField| {
            assert!(
                matches!(&e, Error::GridValueOutOfRange { field: f, .. } if *f == field),
                "{field}: {e}"
            );
        };
        for p in [-1.0, 1000.5, f64::NAN, f64::INFINITY] {
            out(
                camera_refusal(|g| g.period_ms = vec![p]),
                GridField::PeriodMs,
            );
        }
        for p in [1.0, -0.1, f64::NAN] {
            out(
                camera_refusal(|g| g.drop_prob = vec![p]),
                GridField::DropProb,
            );
            out(
                camera_refusal(|g| g.hold_prob = vec![p]),
                GridField::HoldProb,
            );
        }
        let e = camera_refusal(|g| g.period_ms = vec![33.33333]);
        assert_eq!(
            e.to_string(),
            "period_ms: 33.33333 is not a whole number of microseconds; cells are told apart in whole µs of frame period"
        );
        let e = camera_refusal(|g| g.period_ms = vec![33.3, 33.3]);
        assert_eq!(
            e.to_string(),
            "period_ms: 33.3 is given twice; give each period once"
        );
        let e = camera_refusal(|g| g.latencies.push(LatencySpec::Fixed { ms: 66.0 }));
        assert_eq!(
            e.to_string(),
            "latencies: fixed:66 is given twice; give each latency once"
        );
        let e = camera_refusal(|g| g.updates.push(UpdatePolicy::Once));
        assert!(
            e.to_string().starts_with("updates: once is given twice"),
            "{e}"
        );
        let e = camera_refusal(|g| g.drop_prob = vec![0.02, 0.02]);
        assert!(
            e.to_string().starts_with("drop_prob: 0.02 is given twice"),
            "{e}"
        );
        let e = camera_refusal(|g| g.hold_prob = vec![0.0, -0.0]);
        assert!(
            e.to_string().starts_with("hold_prob: -0 is given twice"),
            "{e}"
        );
        let e = camera_refusal(|g| g.updates.clear());
        assert!(matches!(e, Error::EmptyGrid), "{e}");
    }

    #[test]
    fn the_episode_cap_counts_the_camera_axes() {
        // 5 × 6 × 200,000 = 6 million episodes on one camera; × 3 latencies × 2 policies, 36.
        let g = GridSpec {
            seeds: 200_000,
            ..GridSpec::stream_preset()
        };
        assert_eq!(g.episode_count(), 36_000_000);
        let e = g.check().unwrap_err().to_string();
        assert_eq!(
            e,
            "5 modes × 6 shifts × 1 lags × 3 latencies × 2 update policies × 200000 seeds = 36000000 episodes; a grid may hold at most 10000000 (lower seeds or split the grid into several runs)"
        );
    }

    #[test]
    fn periods_and_cameras_are_checked_against_the_model() {
        let model = Model::new(crate::Config::default()).unwrap();
        let mut g = stream_grid();
        g.period_ms = vec![5.0];
        g.check().unwrap();
        let e = g.check_cells(&model).unwrap_err();
        assert!(
            matches!(&e, Error::BadGridCell { field: GridField::PeriodMs, value, .. } if *value == 5.0),
            "{e}"
        );
        assert!(e.to_string().contains("at least one control tick"), "{e}");
        // A camera that check() would refuse still fails check_cells on its own.
        let mut g = stream_grid();
        g.drop_prob = vec![1.5];
        let e = g.check_cells(&model).unwrap_err();
        assert!(matches!(&e, Error::BadGridCamera { .. }), "{e}");
        assert!(
            e.to_string()
                .starts_with("the camera period_ms = 33.3, latency = fixed:66"),
            "{e}"
        );
        stream_grid().check_cells(&model).unwrap();
    }

    #[test]
    fn an_unreadable_empirical_file_is_a_refused_spec_naming_the_file() {
        let e = parse_latency(" empirical:/no/such/latencies.csv").unwrap_err();
        let Error::LatencySpec { spec, expected } = &e else {
            panic!("{e}");
        };
        assert_eq!(spec, "empirical:/no/such/latencies.csv");
        assert!(expected.contains("/no/such/latencies.csv: "), "{e}");
        assert_eq!(
            parse_latency("fixed:66").unwrap(),
            LatencySpec::Fixed { ms: 66.0 }
        );
    }
}
