//! The camera axes of a summary: which camera a row ran with ([`Camera`]: the frame period,
//! update policy, drop and hold probabilities, and the conveyor's speed), the column of a Shift×Lag table it falls in
//! ([`Delay`]: the paper's hold L, or the stream's latency spec), and which of those axes
//! take several values in a run ([`CameraAxes`]), so that tables show exactly the columns
//! that tell their rows apart.

use serde::Serialize;

use crate::pipeline::EpisodeRecord;
use crate::sim::stream::UpdatePolicy;

/// The camera an episode ran with, its latency aside: one heat map of Fig. 2 per mode and
/// camera. On demand (the paper's protocol) the period is 0 ms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Camera {
    /// Frame period P (ms; 0 = on demand).
    pub period_ms: f64,
    pub updates: UpdatePolicy,
    /// Probability that a frame never arrives.
    pub drop_prob: f64,
    /// Probability that a frame keeps the previous frame's latency.
    pub hold_prob: f64,
    /// The conveyor's speed (cm/s; 0 = a still cube).
    pub speed_cm_s: f64,
}

impl Camera {
    /// The camera of a row.
    pub fn of(r: &EpisodeRecord) -> Self {
        Self {
            period_ms: r.period_ms,
            updates: r.updates,
            drop_prob: r.drop_prob,
            hold_prob: r.hold_prob,
            speed_cm_s: r.speed_cm_s,
        }
    }

    /// Whether it is a stream (a period above 0), not the paper's on-demand capture.
    pub fn is_stream(&self) -> bool {
        self.period_ms > 0.0
    }

    /// Whether `r` ran with this camera.
    pub fn holds(&self, r: &EpisodeRecord) -> bool {
        *self == Self::of(r)
    }

    /// The order of cameras in a summary: by period, policy, drop and hold probability, speed.
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.period_ms
            .total_cmp(&o.period_ms)
            .then(self.updates.cmp(&o.updates))
            .then(self.drop_prob.total_cmp(&o.drop_prob))
            .then(self.hold_prob.total_cmp(&o.hold_prob))
            .then(self.speed_cm_s.total_cmp(&o.speed_cm_s))
    }

    /// The values of the axes that vary in `axes`, as `key = value` pairs (`updates =
    /// every-frame`); empty where none varies.
    pub fn varying(&self, axes: &CameraAxes) -> Vec<(&'static str, String)> {
        let mut v = Vec::new();
        if axes.period_ms {
            v.push(("period_ms", self.period_ms.to_string()));
        }
        if axes.updates {
            v.push(("updates", self.updates.to_string()));
        }
        if axes.drop_prob {
            v.push(("drop_prob", self.drop_prob.to_string()));
        }
        if axes.hold_prob {
            v.push(("hold_prob", self.hold_prob.to_string()));
        }
        if axes.speed_cm_s {
            v.push(("speed_cm_s", self.speed_cm_s.to_string()));
        }
        v
    }

    /// [`Camera::varying`] as one label, `updates = every-frame, period_ms = 33.3`; empty
    /// where no axis varies.
    pub fn label(&self, axes: &CameraAxes) -> String {
        let parts: Vec<String> = self
            .varying(axes)
            .into_iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        parts.join(", ")
    }
}

/// The column of a Shift×Lag table an episode falls in: on demand the paper's hold L (ms),
/// on a stream its latency spec (canonical spelling; the lag is then 0).
#[derive(Debug, Clone, PartialEq)]
pub struct Delay {
    /// Lag L (ms).
    pub lag_ms: f64,
    /// The stream's latency spec (`None` on demand).
    pub latency: Option<String>,
}

impl Delay {
    /// The delay of a row.
    pub fn of(r: &EpisodeRecord) -> Self {
        Self {
            lag_ms: r.lag_ms,
            latency: r.latency.clone().filter(|l| !l.is_empty()),
        }
    }

    /// Whether `r` falls in this column.
    pub fn holds(&self, r: &EpisodeRecord) -> bool {
        r.lag_ms == self.lag_ms && r.latency.as_deref().unwrap_or("") == self.latency_cell()
    }

    /// The latency spec as a CSV cell: empty on demand.
    pub fn latency_cell(&self) -> &str {
        self.latency.as_deref().unwrap_or("")
    }

    /// The column's head: `100 ms` (a hold), `lognormal:100:0.5` (a stream's latency), or
    /// both where a row has both.
    pub fn label(&self) -> String {
        match &self.latency {
            None => format!("{} ms", self.lag_ms),
            Some(l) if self.lag_ms == 0.0 => l.clone(),
            Some(l) => format!("{l} + {} ms", self.lag_ms),
        }
    }
}

/// Which camera axes a run's rows hold: whether any row is a stream, whether any cube moves,
/// and which axes take more than one value (those a table needs as columns to tell its rows
/// apart).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraAxes {
    /// Some row has a period above 0.
    pub stream: bool,
    pub period_ms: bool,
    pub latency: bool,
    pub updates: bool,
    pub drop_prob: bool,
    pub hold_prob: bool,
    /// Some row's cube moves (a conveyor speed above 0).
    pub moving: bool,
    pub speed_cm_s: bool,
}

impl CameraAxes {
    /// The axes of `cameras` and `delays` (those of a run's rows).
    pub fn of(cameras: &[Camera], delays: &[Delay]) -> Self {
        let several =
            |f: &dyn Fn(&Camera) -> String| cameras.iter().any(|c| f(c) != f(&cameras[0]));
        Self {
            stream: cameras.iter().any(Camera::is_stream),
            period_ms: several(&|c| c.period_ms.to_string()),
            latency: delays.iter().any(|d| d.latency != delays[0].latency),
            updates: several(&|c| c.updates.to_string()),
            drop_prob: several(&|c| c.drop_prob.to_string()),
            hold_prob: several(&|c| c.hold_prob.to_string()),
            moving: cameras.iter().any(|c| c.speed_cm_s > 0.0),
            speed_cm_s: several(&|c| c.speed_cm_s.to_string()),
        }
    }
}

/// The cameras of `rows`, each once, by period, update policy, drop and hold probability and
/// speed.
pub fn cameras_present(rows: &[EpisodeRecord]) -> Vec<Camera> {
    let mut v: Vec<Camera> = rows.iter().map(Camera::of).collect();
    v.sort_by(Camera::cmp);
    v.dedup();
    v
}

/// The delays of `rows`: the holds (on demand) by lag, then the latency specs in the order
/// they first appear (a run's rows are in its grid's order, the order its specs were given).
pub fn delays_present(rows: &[EpisodeRecord]) -> Vec<Delay> {
    let mut holds: Vec<Delay> = Vec::new();
    let mut specs: Vec<Delay> = Vec::new();
    for r in rows {
        let d = Delay::of(r);
        let list = if d.latency.is_none() {
            &mut holds
        } else {
            &mut specs
        };
        if !list.contains(&d) {
            list.push(d);
        }
    }
    holds.sort_by(|a, b| a.lag_ms.total_cmp(&b.lag_ms));
    holds.extend(specs);
    holds
}
