//! What an episode produces: its record (one `episodes.csv` row), the retarget report,
//! trace rows and frame records, and the stage that moves them out of a finished batch row.

use nalgebra::Vector3;
use serde::Serialize;

use crate::perception::proxy::Proxy;
use crate::pipeline::contact::ContactFlag;
use crate::pipeline::fsm::{CapturePurpose, TracePhase};
use crate::pipeline::model::*;
use crate::pipeline::outcome::{Events, Outcome};
use crate::pipeline::state::*;
use crate::retarget::{Goals, GuardVerdict, Margins, Mode, RetargetDetail, TwoStageReason};
use crate::sim::camera::Roi;
use crate::sim::robot::JointVec;
use crate::sim::scene::CubePose;

/// What the one retarget update decided (for `retarget.json` and the CSV).
#[derive(Debug, Clone, Serialize)]
pub struct RetargetReport {
    pub mode: Mode,
    pub tick: u32,
    pub guard: GuardVerdict,
    /// Why no update was made although the guard accepted (e.g. grasped during the lag).
    pub skipped: Option<String>,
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

/// The per-episode result (one CSV row).
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRecord {
    pub mode: Mode,
    pub shift_cm: f64,
    pub lag_ms: f64,
    pub seed: u32,
    pub success: bool,
    pub outcome: Outcome,
    /// Simulated time from the trigger to the new goals taking effect, N·Δt (ms); `None`
    /// if the episode ended before the retarget update.
    pub retarget_latency_ms: Option<f64>,
    /// Measured wall time of the retarget update (ms; the only non-deterministic field).
    pub retarget_compute_ms: f64,
    /// Path length of the EE (m).
    pub ee_travel_m: f64,
    /// Distance of the final cube centre from the place target (m).
    pub final_error_m: f64,
    pub two_stage: bool,
    pub guard_rejected: bool,
    /// Control ticks simulated.
    pub ticks: u32,
    /// Cube points in the fresh capture (0 if dropped or never taken).
    pub fresh_points: u32,
    /// ICP fitness, inlier RMSE (m) and iterations (mode `icp`).
    pub icp_fitness: Option<f64>,
    pub icp_rmse_m: Option<f64>,
    pub icp_iterations: Option<u32>,
    /// PF ESS after weighting the fresh capture, and whether it re-seeded (mode `uar-pf`).
    pub pf_ess: Option<f64>,
    pub pf_reseeded: Option<bool>,
    /// Cube points of every capture, in order.
    pub points_per_capture: Vec<u32>,
    /// The paired draws: initial cube centre (world x, y; m) and shift direction (rad).
    pub initial_cube_xy_m: [f64; 2],
    pub shift_dir_rad: f64,
    pub events: Events,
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
    pub record: EpisodeRecord,
    pub retarget: Option<RetargetReport>,
    pub trace: Vec<TraceRow>,
    pub frames: Vec<FrameRecord>,
}

/// Build the output of finished environment `i` (which ended before tick `end_tick`),
/// moving its trace, frames and clouds out of the batch.
pub(crate) fn take_output(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    end_tick: u32,
) -> EpisodeOutput {
    let cfg = &model.cfg;
    let dt_ms = 1000.0 / cfg.servo.rate_hz;
    let spec = st.spec[i];
    let per = std::mem::take(&mut st.perception[i]);
    let report = st.report[i].take();
    let (robot, cube, events) = (&st.robot[i], &st.cube[i], st.events[i]);
    let outcome = st.outcome[i].unwrap_or(Outcome::Timeout);
    let p = &cfg.scene.place_xy_m;
    let target = Vector3::new(p[0], p[1], cfg.scene.cube_edge_m / 2.0);
    let detail = report.as_ref().and_then(|r| r.detail.as_ref());
    let icp_detail = match detail {
        Some(RetargetDetail::Icp(d)) => Some(d),
        _ => None,
    };
    let pf_detail = match detail {
        Some(RetargetDetail::Pf(d)) => Some(d),
        _ => None,
    };
    let record = EpisodeRecord {
        mode: spec.mode,
        shift_cm: (spec.shift_m * 100.0 * 1e9).round() / 1e9,
        lag_ms: spec.lag_ms,
        seed: spec.seed,
        success: outcome == Outcome::Success,
        outcome,
        retarget_latency_ms: report
            .as_ref()
            .map(|_| model.lag_ticks(spec.lag_ms) as f64 * dt_ms),
        retarget_compute_ms: report.as_ref().map_or(0.0, |r| r.compute_ms),
        ee_travel_m: robot.travel,
        final_error_m: (cube.pose.center - target).norm(),
        two_stage: report
            .as_ref()
            .and_then(|r| r.two_stage)
            .is_some_and(|r| r.fires()),
        guard_rejected: events.guard_rejected,
        ticks: end_tick,
        fresh_points: per.fresh.as_ref().map_or(0, |o| o.cloud.len() as u32),
        icp_fitness: icp_detail.map(|d| d.fitness),
        icp_rmse_m: icp_detail.map(|d| d.inlier_rmse),
        icp_iterations: icp_detail.map(|d| d.iterations),
        pf_ess: pf_detail.map(|d| d.step.ess_before as f64),
        pf_reseeded: pf_detail.map(|d| d.step.reseeded),
        points_per_capture: per.points_per_capture,
        initial_cube_xy_m: {
            let c = spec.draws(cfg).0.center;
            [c.x, c.y]
        },
        shift_dir_rad: st.shift_dir[i],
        events,
    };
    EpisodeOutput {
        spec,
        record,
        retarget: report,
        trace: std::mem::take(&mut st.trace[i]),
        frames: std::mem::take(&mut st.frames[i]),
    }
}
