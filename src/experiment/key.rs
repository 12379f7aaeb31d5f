//! The identity of an episode within a run: its mode, its shift and lag as whole numbers of
//! micrometres and microseconds, its camera (frame period in whole microseconds, latency
//! spec, update policy, drop and hold probabilities), its conveyor speed in whole µm/s and its
//! seed. Planned episodes and the rows read back from
//! `episodes.csv` are matched by it (resume, merge, report, compare).

use crate::pipeline::output::shift_cm_of;
use crate::pipeline::{EpisodeRecord, EpisodeSpec};
use crate::retarget::Mode;
use crate::sim::stream::{StreamParams, UpdatePolicy};

/// Micrometres per centimetre: shifts are keyed in µm.
const UM_PER_CM: f64 = 1e4;
/// Microseconds per millisecond: lags are keyed in µs.
const US_PER_MS: f64 = 1e3;
/// Micrometres per second per cm/s: speeds are keyed in µm/s.
const UM_S_PER_CM_S: f64 = 1e4;
/// The largest count of units an `f64` holds exactly (2^53).
const MAX_EXACT: f64 = 9_007_199_254_740_992.0;

/// The identity of an episode within a run.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct EpisodeKey {
    pub mode: Mode,
    /// Shift r (µm).
    pub shift_um: i64,
    /// Lag L (µs).
    pub lag_us: i64,
    /// The camera's axes.
    pub camera: CameraKey,
    /// Conveyor speed v (µm/s; 0 = a still cube).
    pub speed_um_s: i64,
    /// Seed index k.
    pub seed: u32,
}

/// The camera axes of an episode's key: all zero and empty on demand.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct CameraKey {
    /// Frame period P (µs; 0 = on demand).
    pub period_us: i64,
    /// The latency spec's canonical spelling (empty on demand).
    pub latency: String,
    pub updates: UpdatePolicy,
    /// The drop and hold probabilities, as the bits of their `f64`.
    pub drop_bits: u64,
    pub hold_bits: u64,
}

impl CameraKey {
    /// The key of a row's camera columns, `None` if its period is not a whole number of µs.
    fn of_row(r: &EpisodeRecord) -> Option<Self> {
        Some(Self {
            period_us: lag_us(r.period_ms)?,
            latency: r.latency.clone().unwrap_or_default(),
            updates: r.updates,
            drop_bits: (r.drop_prob + 0.0).to_bits(),
            hold_bits: (r.hold_prob + 0.0).to_bits(),
        })
    }

    /// The key of a planned episode's camera: that of the row it writes.
    fn of_spec(s: &StreamParams) -> Option<Self> {
        Some(Self {
            period_us: lag_us(s.period_ms)?,
            latency: s.latency_cell().unwrap_or_default(),
            updates: s.updates,
            drop_bits: (s.drop_prob + 0.0).to_bits(),
            hold_bits: (s.hold_prob + 0.0).to_bits(),
        })
    }

    /// The key of text cells, each `None` where the run has no such column (a run written
    /// before the camera axes: on demand).
    fn of_cells(cells: [Option<&str>; 5]) -> Option<Self> {
        let [period, latency, updates, drop, hold] = cells;
        let number = |c: Option<&str>| -> Option<f64> {
            match c.map(str::trim) {
                None | Some("") => Some(0.0),
                Some(t) => t.parse().ok(),
            }
        };
        Some(Self {
            period_us: lag_us(number(period)?)?,
            latency: latency.unwrap_or("").to_string(),
            updates: match updates.map(str::trim) {
                None | Some("") => UpdatePolicy::Once,
                Some(t) => t.parse().ok()?,
            },
            drop_bits: (number(drop)? + 0.0).to_bits(),
            hold_bits: (number(hold)? + 0.0).to_bits(),
        })
    }

    /// ` period_ms=33.3 latency=fixed:66 updates=once drop_prob=0 hold_prob=0`, or nothing on
    /// demand.
    fn suffix(&self) -> String {
        if self.period_us == 0 && *self == Self::default() {
            return String::new();
        }
        format!(
            " period_ms={} latency={} updates={} drop_prob={} hold_prob={}",
            self.period_us as f64 / US_PER_MS,
            self.latency,
            self.updates,
            f64::from_bits(self.drop_bits),
            f64::from_bits(self.hold_bits)
        )
    }
}

/// The columns of `episodes.csv` that hold an episode's key, in the order
/// [`EpisodeKey::of_cells`] reads them; a run without the camera columns (written before
/// them) is on demand, one without `speed_cm_s` (written before the conveyor) still.
pub const KEY_COLUMNS: [&str; 10] = [
    "mode",
    "shift_cm",
    "lag_ms",
    "seed",
    "period_ms",
    "latency",
    "updates",
    "drop_prob",
    "hold_prob",
    "speed_cm_s",
];

/// How many of [`KEY_COLUMNS`] every run has (the others came with the camera axes and the
/// conveyor).
pub const REQUIRED_KEY_COLUMNS: usize = 4;

impl EpisodeKey {
    /// The key of a row read from an `episodes.csv`; `None` if its shift or lag is not a whole
    /// number of µm or µs (no grid holds such an episode: [`GridSpec::check`] refuses it).
    ///
    /// [`GridSpec::check`]: crate::experiment::grid::GridSpec::check
    pub fn of_row(r: &EpisodeRecord) -> Option<Self> {
        Some(Self {
            mode: r.mode.clone(),
            shift_um: shift_um(r.shift_cm)?,
            lag_us: lag_us(r.lag_ms)?,
            camera: CameraKey::of_row(r)?,
            speed_um_s: speed_um_s(r.speed_cm_s)?,
            seed: r.seed,
        })
    }

    /// The key of a row given as text cells (a run of any ulag version), in the order of
    /// [`KEY_COLUMNS`]: its mode (a built-in name or a custom one), shift (cm), lag (ms) and
    /// seed as written, then its camera cells and its speed (`None` where the run has no such
    /// column: on demand, still); `None` if one of them is not that.
    pub fn of_cells(cells: &[Option<&str>; 10]) -> Option<Self> {
        let [mode, shift_cm, lag_ms, seed, period, latency, updates, drop, hold, speed] = *cells;
        let (mode, shift_cm, lag_ms, seed) = (mode?, shift_cm?, lag_ms?, seed?);
        Some(Self {
            mode: mode.parse().ok().or_else(|| Mode::custom(mode).ok())?,
            shift_um: shift_um(shift_cm.parse().ok()?)?,
            lag_us: lag_us(lag_ms.parse().ok()?)?,
            camera: CameraKey::of_cells([period, latency, updates, drop, hold])?,
            speed_um_s: match speed.map(str::trim) {
                None | Some("") => 0,
                Some(t) => speed_um_s(t.parse().ok()?)?,
            },
            seed: seed.parse().ok()?,
        })
    }

    /// The key of a planned episode: that of the row it writes ([`EpisodeKey::of_row`]).
    pub fn of_spec(s: &EpisodeSpec) -> Option<Self> {
        Some(Self {
            mode: s.mode.clone(),
            shift_um: planned_shift_um(s)?,
            lag_us: lag_us(s.lag_ms)?,
            camera: CameraKey::of_spec(&s.stream)?,
            speed_um_s: speed_um_s(s.motion.speed_cm_s())?,
            seed: s.seed,
        })
    }
}

/// `mode=icp shift_cm=2 lag_ms=100 seed=3`.
impl std::fmt::Display for EpisodeKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let shift_cm = self.shift_um as f64 / UM_PER_CM;
        let lag_ms = self.lag_us as f64 / US_PER_MS;
        let id = identity(&self.mode, shift_cm, lag_ms, self.seed);
        let speed = speed_suffix(self.speed_um_s as f64 / UM_S_PER_CM_S);
        write!(f, "{id}{}{speed}", self.camera.suffix())
    }
}

/// A row's episode as text, as its key prints it (for any row, keyed or not):
/// `mode=icp shift_cm=2 lag_ms=100 seed=3`, and the camera axes of a stream.
pub fn describe(r: &EpisodeRecord) -> String {
    let id = identity(&r.mode, r.shift_cm, r.lag_ms, r.seed);
    let speed = speed_suffix(r.speed_cm_s);
    match CameraKey::of_row(r) {
        Some(c) => format!("{id}{}{speed}", c.suffix()),
        None => format!("{id} period_ms={}{speed}", r.period_ms),
    }
}

/// A planned episode as text, as its key prints it: [`describe`] of the row it writes.
pub fn describe_spec(s: &EpisodeSpec) -> String {
    let id = identity(&s.mode, shift_cm_of(s.shift_m), s.lag_ms, s.seed);
    let speed = speed_suffix(s.motion.speed_cm_s());
    match CameraKey::of_spec(&s.stream) {
        Some(c) => format!("{id}{}{speed}", c.suffix()),
        None => format!("{id} period_ms={}{speed}", s.stream.period_ms),
    }
}

fn identity(
    mode: &(impl std::fmt::Display + ?Sized),
    shift_cm: f64,
    lag_ms: f64,
    seed: u32,
) -> String {
    format!("mode={mode} shift_cm={shift_cm} lag_ms={lag_ms} seed={seed}")
}

/// ` speed_cm_s=5` for a moving cube, nothing for a still one.
fn speed_suffix(speed_cm_s: f64) -> String {
    if speed_cm_s == 0.0 {
        String::new()
    } else {
        format!(" speed_cm_s={speed_cm_s}")
    }
}

/// A conveyor speed as written in a row (cm/s) in whole micrometres per second.
pub fn speed_um_s(speed_cm_s: f64) -> Option<i64> {
    whole(speed_cm_s, UM_S_PER_CM_S)
}

/// A shift as written in a row (cm) in whole micrometres.
pub fn shift_um(shift_cm: f64) -> Option<i64> {
    whole(shift_cm, UM_PER_CM)
}

/// A lag (ms) in whole microseconds.
pub fn lag_us(lag_ms: f64) -> Option<i64> {
    whole(lag_ms, US_PER_MS)
}

/// The shift of a planned episode in whole micrometres: of the `shift_cm` its row holds
/// ([`shift_cm_of`] its shift in metres).
pub fn planned_shift_um(s: &EpisodeSpec) -> Option<i64> {
    shift_um(shift_cm_of(s.shift_m))
}

/// `value` as a whole number n of units, `per` units to its own unit: `Some(n)` exactly when
/// `value` is the `f64` nearest n / `per` (the value a decimal of n / `per` parses to), so that
/// each n stands for one `f64` and back; `None` for any other value (finer than a unit, NaN,
/// infinite, or past 2^53 units).
fn whole(value: f64, per: f64) -> Option<i64> {
    let n = (value * per).round();
    (n.abs() <= MAX_EXACT && n / per == value).then_some(n as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_of_the_unit_are_whole_and_finer_values_are_not() {
        assert_eq!(shift_um(2.0), Some(20_000));
        assert_eq!(shift_um(0.3), Some(3_000));
        assert_eq!(shift_um(2.0001), Some(20_001));
        assert_eq!(shift_um(2.00001), None);
        assert_eq!(shift_um(0.1 + 0.2), None, "not the f64 of 0.3");
        assert_eq!(lag_us(33.333), Some(33_333));
        assert_eq!(lag_us(33.3333), None);
        assert_eq!((lag_us(-0.0), lag_us(0.0)), (Some(0), Some(0)));
        for v in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300] {
            assert_eq!((shift_um(v), lag_us(v)), (None, None), "{v}");
        }
    }

    #[test]
    fn a_planned_episode_has_the_key_of_its_row() {
        // shift_cm_of rounds the planned shift: a value computed in floating point (0.1 + 0.2)
        // plans the row of 0.3 cm, and so the key of 0.3 cm.
        for shift_cm in [0.0, 0.3, 0.1 + 0.2, 2.0, 7.0, 9.9999, 10.0] {
            let spec = EpisodeSpec::new(Mode::Icp, shift_cm, 100.0, 0, 3);
            let key = EpisodeKey::of_spec(&spec).unwrap();
            assert_eq!(key.shift_um, (shift_cm * 1e4_f64).round() as i64);
            assert_eq!(
                key.to_string(),
                identity(&Mode::Icp, shift_cm_of(spec.shift_m), 100.0, 3)
            );
        }
        let spec = EpisodeSpec::new(Mode::UarPf, 2.0, 100.0, 0, 3);
        assert_eq!(
            EpisodeKey::of_spec(&spec).unwrap().to_string(),
            "mode=uar-pf shift_cm=2 lag_ms=100 seed=3"
        );
    }
}
