//! What an episode produces: its record (one `episodes.csv` row, the one record type that
//! the pipeline writes and the experiment reads back), the retarget report and why an update
//! was skipped, trace rows and frame records.

use serde::{Deserialize, Serialize};

use crate::perception::proxy::Proxy;
use crate::pipeline::fsm::TracePhase;
use crate::pipeline::model::*;
use crate::pipeline::outcome::{Events, Outcome};
use crate::pipeline::state::*;
use crate::retarget::{Goals, GuardVerdict, Margins, Mode, RetargetDetail, TwoStageReason};
use crate::sim::camera::Roi;
use crate::sim::robot::JointVec;
use crate::sim::scene::CubePose;
use crate::sim::stream::UpdatePolicy;

/// What a retarget update decided (for `retarget.json` and the CSV): the episode's one update
/// on demand and under `once`; under `every-frame`, its first update whose goals took (else its
/// first), with the compute time of all its updates.
#[derive(Debug, Clone, Serialize)]
pub struct RetargetReport {
    pub mode: Mode,
    pub tick: u32,
    pub guard: GuardVerdict,
    /// Why the update made no new goals (`None`: it did).
    pub skipped: Option<SkipReason>,
    pub stale_proxy: Option<Proxy>,
    pub fresh_proxy: Option<Proxy>,
    pub goals_before: Option<Goals>,
    pub goals_after: Option<Goals>,
    pub estimate: Option<[f64; 3]>,
    pub margins: Option<Margins>,
    pub two_stage: Option<TwoStageReason>,
    /// The ICP registration or the PF belief, for the modes that compute one.
    pub detail: Option<RetargetDetail>,
    /// Wall time of the retarget update (ms; measured, not deterministic): guard, this
    /// environment's share of the batched ICP / PF stages, retargeter, two-stage decision.
    pub compute_ms: f64,
}

/// Why a retarget update made no new goals. Written to `retarget.json` as its sentence
/// (the [`std::fmt::Display`] text).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SkipReason {
    /// The cube was already between the closed fingers when the lag ended.
    GraspedDuringLag,
    /// The mode never retargets (`none`): the stale goals run on.
    KeepsStaleGoals(Mode),
    /// The vision guard discarded the fresh capture; the stale goals stay.
    GuardDiscarded,
    /// The retargeter proposed no goals.
    NoProposal,
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::GraspedDuringLag => f.write_str("the cube was grasped during the lag"),
            Self::KeepsStaleGoals(mode) => write!(f, "mode {mode} keeps the stale goals"),
            Self::GuardDiscarded => {
                f.write_str("the guard discarded the fresh capture; the stale goals stay")
            }
            Self::NoProposal => f.write_str("the retargeter proposed no goals"),
        }
    }
}

impl Serialize for SkipReason {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Declares [`EpisodeRecord`] once: the struct (its serde names are the CSV's column
/// names), [`EpisodeRecord::COLUMNS`] and [`EpisodeRecord::floats`] from the same field list.
macro_rules! episode_record {
    (
        $(#[$meta:meta])*
        pub struct $name:ident { $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty, )* }
    ) => {
        $(#[$meta])*
        pub struct $name { $( $(#[$fmeta])* pub $field: $ty, )* }

        impl $name {
            /// The column names of `episodes.csv`, in order (the serde names of the fields).
            pub const COLUMNS: [&'static str; [$(stringify!($field)),*].len()] =
                [$(stringify!($field)),*];

            /// Every float field with its column name, in column order (`None`: an empty
            /// optional column).
            pub fn floats(&self) -> Vec<(&'static str, Option<f64>)> {
                let mut out = Vec::new();
                $(
                    if let Some(x) = Column::float(&self.$field) {
                        out.push((stringify!($field), x));
                    }
                )*
                out
            }
        }
    };
}

/// A field type of [`EpisodeRecord`]: whether it is a float column (`Some(value)`, the value
/// `None` where an optional column is empty) or not (`None`).
trait Column {
    fn float(&self) -> Option<Option<f64>> {
        None
    }
}

impl Column for f64 {
    fn float(&self) -> Option<Option<f64>> {
        Some(Some(*self))
    }
}

impl Column for Option<f64> {
    fn float(&self) -> Option<Option<f64>> {
        Some(*self)
    }
}

impl Column for Mode {}
impl Column for Outcome {}
impl Column for bool {}
impl Column for u32 {}
impl Column for Option<bool> {}
impl Column for Option<u32> {}
impl Column for Option<String> {}
impl Column for UpdatePolicy {}

episode_record! {
    /// The per-episode result: one row of `episodes.csv`, its fields in the CSV's column order
    /// (serde names are the column names). Every field but `retarget_compute_ms` is a
    /// deterministic function of the configuration and the episode's spec.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct EpisodeRecord {
        pub mode: Mode,
        /// Shift r (cm), rounded to 1e-9 cm so that it reads back as written.
        pub shift_cm: f64,
        /// Lag L (ms): the paper's hold (0 for a stream).
        pub lag_ms: f64,
        /// The stream's latency spec in its canonical spelling (empty on demand).
        #[serde(default)]
        pub latency: Option<String>,
        /// Frame period P (ms; 0 = on demand, the paper's protocol).
        #[serde(default)]
        pub period_ms: f64,
        /// When the retargeter ran: `once` or `every-frame`.
        #[serde(default)]
        pub updates: UpdatePolicy,
        /// Probability that a frame never arrives.
        #[serde(default)]
        pub drop_prob: f64,
        /// Probability that a frame keeps the previous frame's latency.
        #[serde(default)]
        pub hold_prob: f64,
        /// The conveyor's speed v (cm/s; 0 = a still cube, the paper's protocol).
        #[serde(default)]
        pub speed_cm_s: f64,
        pub seed: u32,
        pub success: bool,
        pub outcome: Outcome,
        /// Simulated time from the trigger to the new goals taking effect (ms): on demand N·Δt,
        /// `None` if the episode ended before the retarget update; for a stream, the time
        /// from the trigger to the first update the goals took, `None` if none did.
        pub retarget_latency_ms: Option<f64>,
        /// Measured wall time of the retarget update (ms; the only non-deterministic field).
        pub retarget_compute_ms: f64,
        /// Path length of the EE (m).
        pub ee_travel_m: f64,
        /// Distance of the final cube centre from the place target (m).
        pub final_error_m: f64,
        pub two_stage: bool,
        pub guard_rejected: bool,
        /// ICP fitness, inlier RMSE (m) and iterations (mode `icp`).
        pub icp_fitness: Option<f64>,
        pub icp_rmse_m: Option<f64>,
        pub icp_iterations: Option<u32>,
        /// PF ESS after weighting the fresh capture, and whether it re-seeded (mode `uar-pf`).
        pub pf_ess: Option<f64>,
        pub pf_reseeded: Option<bool>,
        /// Cube points in the fresh capture (0 if dropped or never taken; under `every-frame`,
        /// the newest fresh frame's).
        pub fresh_points: u32,
        /// Control ticks simulated.
        pub ticks: u32,
        /// Whether the cube was pushed sideways, a closure on stale goals failed, a finger
        /// landed on the cube's top (the ticks are in [`EpisodeOutput::events`]).
        pub side_contact: bool,
        pub premature_closure: bool,
        pub landed_on_top: bool,
        /// Total lateral push of the cube by the gripper (m).
        pub push_total_m: f64,
        /// The paired draws: initial cube centre (world x, y; m) and shift direction (rad).
        pub cube_x0_m: f64,
        pub cube_y0_m: f64,
        pub shift_dir_rad: f64,
        /// Over the stream's frames captured from the trigger to the episode's end (empty on
        /// demand): frames that arrived and frames dropped, their drawn latencies (ms, before
        /// queueing; mean and max over the arrived frames) and their mean age when delivered
        /// (ms, after queueing: the tick they reach the pipeline minus their capture time).
        #[serde(default)]
        pub frames_delivered: Option<u32>,
        #[serde(default)]
        pub frames_dropped: Option<u32>,
        #[serde(default)]
        pub frame_latency_ms_mean: Option<f64>,
        #[serde(default)]
        pub frame_latency_ms_max: Option<f64>,
        #[serde(default)]
        pub frame_age_ms_mean: Option<f64>,
        /// Updates the guard accepted and the goals took.
        #[serde(default)]
        pub updates_applied: u32,
        /// The conveyor's direction (rad, world frame, from +x towards +y; empty for a still
        /// cube).
        #[serde(default)]
        pub conveyor_dir_rad: Option<f64>,
        /// The cube's centre in the grasp frame when a finger pad first touched it (mm): along
        /// the pads' width (the EE's x, world x top-down), along the closing (the EE's y,
        /// world −y top-down) and their norm; empty where no pad touched the cube.
        #[serde(default)]
        pub contact_dx_mm: Option<f64>,
        #[serde(default)]
        pub contact_dy_mm: Option<f64>,
        #[serde(default)]
        pub contact_offset_mm: Option<f64>,
    }
}

/// A shift in metres as the `shift_cm` of its record: centimetres rounded to 1e-9 cm, so
/// that `0.07 m` is written `7.0`, not `7.000000000000001`.
pub fn shift_cm_of(shift_m: f64) -> f64 {
    (shift_m * 100.0 * 1e9).round() / 1e9
}

/// A state snapshot written per tick to a trace.
#[derive(Debug, Clone, Serialize)]
pub struct TraceRow {
    /// Control tick and its time (s).
    pub tick: u32,
    pub t_s: f64,
    pub phase: TracePhase,
    /// Joint angles (rad).
    pub q: JointVec,
    /// EE position reached (world, m).
    pub ee: [f64; 3],
    /// The active waypoint (world, m), or the servo command when none is active.
    pub goal: [f64; 3],
    /// Pad opening (m).
    pub gripper_width_m: f64,
    /// Cube centre (world, m) and yaw about world z (rad).
    pub cube: [f64; 3],
    pub cube_yaw: f64,
    pub contact: ContactFlag,
    /// For a camera stream, the newest frame delivered in this tick: its index and its age
    /// when delivered (ms).
    pub frame: Option<(u32, f64)>,
}

/// A full-resolution capture kept for `--dump-frames`.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    pub index: usize,
    pub tick: u32,
    /// Why it was taken.
    pub purpose: CapturePurpose,
    pub full: crate::sim::sensor::SensedFrame,
    /// The region the pipeline raycast and the cloud it produced.
    pub roi: Roi,
    pub cloud: Vec<[f32; 3]>,
    pub proxy: Proxy,
    pub cube: CubePose,
    pub q: JointVec,
    pub gripper_width_m: f64,
}

/// Everything one episode produced.
pub struct EpisodeOutput {
    pub spec: EpisodeSpec,
    /// The `episodes.csv` row.
    pub record: EpisodeRecord,
    /// What happened during the episode, with the control ticks of each event.
    pub events: Events,
    /// Cube points of every capture, in order.
    pub points_per_capture: Vec<u32>,
    pub retarget: Option<RetargetReport>,
    pub trace: Vec<TraceRow>,
    pub frames: Vec<FrameRecord>,
}
