//! Which rows of a run a replay takes: one episode named by its key
//! (`MODE/SHIFT_CM/LAG_MS/SEED`, its belt speed and camera named by the speed and camera
//! filters where the run has several), or the rows that pass filters on the mode, outcome,
//! shift, lag, seed, belt speed and camera axes, at most a limit of them in the file's order.

use crate::error::{number, Error, Result};
use crate::experiment::key::{lag_us, shift_um, speed_um_s};
use crate::pipeline::EpisodeRecord;
use crate::sim::stream::UpdatePolicy;
use crate::Outcome;

/// How many rows a replay takes unless told otherwise.
pub const DEFAULT_LIMIT: usize = 10;

/// Filters on the camera axes of a run's rows; `None` passes every value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraFilter {
    /// Frame period P (ms; 0 = on demand).
    pub period_ms: Option<f64>,
    /// A latency spec, in any spelling [`crate::sim::stream::LatencySpec::parse`] reads.
    pub latency: Option<String>,
    pub updates: Option<UpdatePolicy>,
    /// Drop and hold probabilities.
    pub drop_prob: Option<f64>,
    pub hold_prob: Option<f64>,
}

/// The rows of a run to replay: those that pass every filter given (`None` passes all), in
/// the order of `episodes.csv`, at most `limit` of them (all with `None`). Made by
/// [`Selection::episode`], it names one episode and must match exactly one row.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// A mode's name (built-in or custom).
    pub mode: Option<String>,
    pub outcome: Option<Outcome>,
    /// Shift r (cm) and lag L (ms), matched to the whole µm and µs of the run's keys.
    pub shift_cm: Option<f64>,
    pub lag_ms: Option<f64>,
    /// Seed index k.
    pub seed: Option<u32>,
    /// Conveyor speed v (cm/s; 0 = a still cube), matched to the whole µm/s of the run's keys.
    pub speed_cm_s: Option<f64>,
    pub camera: CameraFilter,
    pub limit: Option<usize>,
    /// Named as one episode ([`Selection::episode`]): exactly one row must match.
    pub one_episode: bool,
}

impl Default for Selection {
    /// Every row, at most [`DEFAULT_LIMIT`].
    fn default() -> Self {
        Self {
            mode: None,
            outcome: None,
            shift_cm: None,
            lag_ms: None,
            seed: None,
            speed_cm_s: None,
            camera: CameraFilter::default(),
            limit: Some(DEFAULT_LIMIT),
            one_episode: false,
        }
    }
}

impl Selection {
    /// The one episode `MODE/SHIFT_CM/LAG_MS/SEED` names (`uar-pf/8/100/3`); on a run of
    /// several belt speeds or cameras, set [`Selection::speed_cm_s`] or [`Selection::camera`]
    /// to name its own.
    pub fn episode(text: &str) -> Result<Self> {
        let bad = |why: &str| Error::EpisodeForm {
            text: text.to_string(),
            why: why.to_string(),
        };
        let parts: Vec<&str> = text.trim().split('/').map(str::trim).collect();
        let [mode, shift, lag, seed] = parts[..] else {
            return Err(bad(&format!("{} parts separated by /", parts.len())));
        };
        if mode.is_empty() {
            return Err(bad("no mode"));
        }
        let shift_cm: f64 = shift
            .parse()
            .map_err(|_| bad(&format!("shift `{shift}` is not a number of cm")))?;
        let lag_ms: f64 = lag
            .parse()
            .map_err(|_| bad(&format!("lag `{lag}` is not a number of ms")))?;
        let seed: u32 = seed
            .parse()
            .map_err(|_| bad(&format!("seed `{seed}` is not a whole number ≥ 0")))?;
        Ok(Self {
            mode: Some(mode.to_string()),
            shift_cm: Some(shift_cm),
            lag_ms: Some(lag_ms),
            seed: Some(seed),
            limit: None,
            one_episode: true,
            ..Self::default()
        })
    }

    /// Whether the row `r` passes every filter; `latency` is the canonical spelling of the
    /// latency filter (see [`Selection::check`]).
    pub(crate) fn matches(&self, r: &EpisodeRecord, latency: Option<&str>) -> bool {
        let whole = |f: fn(f64) -> Option<i64>, want: Option<f64>, v: f64| {
            want.is_none_or(|w| f(w).is_some() && f(w) == f(v))
        };
        let bits = |want: Option<f64>, v: f64| want.is_none_or(|w| (w + 0.0) == (v + 0.0));
        let c = &self.camera;
        self.mode.as_ref().is_none_or(|m| *m == r.mode.to_string())
            && self.outcome.is_none_or(|o| o == r.outcome)
            && whole(shift_um, self.shift_cm, r.shift_cm)
            && whole(lag_us, self.lag_ms, r.lag_ms)
            && self.seed.is_none_or(|s| s == r.seed)
            && whole(speed_um_s, self.speed_cm_s, r.speed_cm_s)
            && whole(lag_us, c.period_ms, r.period_ms)
            && latency.is_none_or(|l| r.latency.as_deref() == Some(l))
            && c.updates.is_none_or(|u| u == r.updates)
            && bits(c.drop_prob, r.drop_prob)
            && bits(c.hold_prob, r.hold_prob)
    }

    /// The canonical spelling of the latency filter (`None` without one); refuses a spec
    /// that does not parse.
    pub(crate) fn latency_cell(&self) -> Result<Option<String>> {
        self.camera
            .latency
            .as_deref()
            .map(|t| crate::experiment::grid::spec::parse_latency(t).map(|l| l.to_string()))
            .transpose()
    }

    /// The episode a selection made by [`Selection::episode`] names, as messages write it:
    /// `uar-pf/8/100/3`, then the belt speed and camera filters given (`uar-pf/8/100/3
    /// speed_cm_s=5`).
    pub(crate) fn episode_text(&self) -> String {
        let n = |v: Option<f64>| v.map_or("*".into(), number);
        let key = format!(
            "{}/{}/{}/{}",
            self.mode.as_deref().unwrap_or("*"),
            n(self.shift_cm),
            n(self.lag_ms),
            self.seed.map_or("*".into(), |s| s.to_string())
        );
        std::iter::once(key)
            .chain(self.axis_filters())
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The filters given, as messages write them: `mode=uar-pf outcome=guard_fallback
    /// shift_cm=8`; `every episode` without one.
    pub fn filters_text(&self) -> String {
        let parts: Vec<String> = [
            filter("mode", self.mode.clone()),
            filter("outcome", self.outcome.map(|o| o.name().to_string())),
            filter("shift_cm", self.shift_cm.map(number)),
            filter("lag_ms", self.lag_ms.map(number)),
            filter("seed", self.seed.map(|s| s.to_string())),
        ]
        .into_iter()
        .flatten()
        .chain(self.axis_filters())
        .collect();
        if parts.is_empty() {
            "every episode".into()
        } else {
            parts.join(" ")
        }
    }

    /// The belt speed and camera filters given, as messages write them: `speed_cm_s=5`,
    /// `latency=fixed:66`, ….
    fn axis_filters(&self) -> Vec<String> {
        let c = &self.camera;
        [
            filter("speed_cm_s", self.speed_cm_s.map(number)),
            filter("period_ms", c.period_ms.map(number)),
            filter("latency", c.latency.clone()),
            filter("updates", c.updates.map(|u| u.to_string())),
            filter("drop_prob", c.drop_prob.map(number)),
            filter("hold_prob", c.hold_prob.map(number)),
        ]
        .into_iter()
        .flatten()
        .collect()
    }
}

/// A filter as messages write it: `key=value`; `None` where it is not given.
fn filter(key: &str, value: Option<String>) -> Option<String> {
    value.map(|v| format!("{key}={v}"))
}

/// Which of the axes a key does not name — the belt speed, the camera — tell `hits` (rows
/// of one key) apart, as messages name them: the words (`belt speed`, `camera`, `belt speed
/// and camera`) and the filters that name them, with the speeds the rows have
/// (`speed_cm_s: 0, 5; period_ms, latency, updates, drop_prob, hold_prob`).
pub(crate) fn ambiguous_axes(hits: &[EpisodeRecord]) -> (String, String) {
    let mut speeds: Vec<f64> = hits.iter().map(|r| r.speed_cm_s).collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    let camera = |r: &EpisodeRecord| {
        let c = (r.period_ms, &r.latency, r.updates, r.drop_prob, r.hold_prob);
        format!("{c:?}")
    };
    let cameras = hits
        .iter()
        .map(camera)
        .collect::<std::collections::BTreeSet<_>>();
    let mut words = Vec::new();
    let mut names = Vec::new();
    if speeds.len() > 1 {
        words.push("belt speed");
        let list: Vec<String> = speeds.into_iter().map(number).collect();
        names.push(format!("speed_cm_s: {}", list.join(", ")));
    }
    if cameras.len() > 1 || words.is_empty() {
        words.push("camera");
        names.push("period_ms, latency, updates, drop_prob, hold_prob".to_string());
    }
    (words.join(" and "), names.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_is_mode_shift_lag_seed() {
        let s = Selection::episode("uar-pf/8/100/3").unwrap();
        assert_eq!(
            (s.mode.as_deref(), s.shift_cm, s.lag_ms, s.seed, s.limit),
            (Some("uar-pf"), Some(8.0), Some(100.0), Some(3), None)
        );
        assert_eq!(s.episode_text(), "uar-pf/8/100/3");
        for (text, why) in [
            ("uar-pf/8/100", "3 parts"),
            ("/8/100/3", "no mode"),
            ("icp/x/100/3", "shift `x`"),
            ("icp/8/1e/3", "lag `1e`"),
            ("icp/8/100/-1", "seed `-1`"),
        ] {
            let e = Selection::episode(text).unwrap_err().to_string();
            assert!(
                e.contains(why) && e.contains("MODE/SHIFT_CM/LAG_MS/SEED"),
                "{e}"
            );
        }
    }

    #[test]
    fn filters_read_as_given() {
        let s = Selection {
            mode: Some("icp".into()),
            outcome: Some(Outcome::GuardFallback),
            shift_cm: Some(8.0),
            ..Selection::default()
        };
        assert_eq!(
            s.filters_text(),
            "mode=icp outcome=guard_fallback shift_cm=8"
        );
        assert_eq!(Selection::default().filters_text(), "every episode");
    }
}
