//! The batch: a static [`Model`] and a struct-of-arrays [`BatchState`] with one row per
//! environment. Stage functions in [`crate::pipeline`] are verbs over the whole batch.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::camera::{Camera, Roi};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::kinematics::{self, JointVec};
use crate::outcome::{Events, Outcome};
use crate::pf::{PfBatch, PfParams};
use crate::proxy::Proxy;
use crate::raycast::CameraPod;
use crate::retarget::{
    Goals, GuardVerdict, Margins, Mode, Observation, RetargetDetail, TwoStageReason,
};
use crate::rng::{CounterRng, Stream};
use crate::scene::CubePose;

/// Read-only data shared by every environment.
#[derive(Debug, Clone)]
pub struct Model {
    pub cfg: Config,
    pub camera: Camera,
    pub cam: CameraPod,
    /// Robot base (world, m).
    pub base: Vector3<f64>,
    /// The EE orientation held throughout (top-down).
    pub ee_rot: Matrix3<f64>,
    /// Particle-filter parameters.
    pub pf: PfParams,
}

impl Model {
    /// Build the model of a validated config.
    pub fn new(cfg: Config) -> Result<Self> {
        cfg.validate()?;
        let camera = Camera::new(&cfg.camera);
        Ok(Self {
            cam: CameraPod::new(&camera),
            camera,
            base: Vector3::from(cfg.scene.robot_base_m),
            ee_rot: kinematics::top_down(),
            pf: PfParams::from_config(&cfg.pf),
            cfg,
        })
    }

    /// Lag in control ticks, N = ⌊L/Δt⌋.
    pub fn lag_ticks(&self, lag_ms: f64) -> u32 {
        let dt_ms = 1000.0 / self.cfg.servo.rate_hz;
        (lag_ms / dt_ms + 1e-9).floor() as u32
    }

    /// The largest shift the reachable workspace allows (m).
    pub fn max_shift_m(&self) -> f64 {
        let s = &self.cfg.scene;
        s.reach_radius_m - s.init_half_size_m * std::f64::consts::SQRT_2
    }

    /// Check an episode against this model: non-negative finite shift and lag, a shift that
    /// keeps the cube in the reachable workspace, a lag shorter than the episode.
    pub fn validate_spec(&self, spec: &EpisodeSpec) -> Result<()> {
        if !(spec.shift_m.is_finite() && spec.shift_m >= 0.0) {
            return Err(Error::range(
                "shift",
                format!("{} cm", spec.shift_m * 100.0),
                "a non-negative shift in cm",
            ));
        }
        let max = self.max_shift_m();
        if spec.shift_m > max + 1e-12 {
            return Err(Error::range(
                "shift",
                format!("{} cm", spec.shift_m * 100.0),
                format!(
                    "at most {:.2} cm: a larger shift can leave the reachable workspace (scene.reach_radius_m = {} m around the workspace centre, initial square ± {} m)",
                    max * 100.0,
                    self.cfg.scene.reach_radius_m,
                    self.cfg.scene.init_half_size_m
                ),
            ));
        }
        if !(spec.lag_ms.is_finite() && spec.lag_ms >= 0.0) {
            return Err(Error::range(
                "lag",
                format!("{} ms", spec.lag_ms),
                "a non-negative lag in ms",
            ));
        }
        if self.lag_ticks(spec.lag_ms) >= self.cfg.episode.max_ticks / 2 {
            return Err(Error::range(
                "lag",
                format!("{} ms", spec.lag_ms),
                format!(
                    "less than half the episode ({} ticks)",
                    self.cfg.episode.max_ticks
                ),
            ));
        }
        Ok(())
    }
}

/// One episode to run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeSpec {
    pub mode: Mode,
    /// Teleport distance r (m).
    pub shift_m: f64,
    /// Injected perception lag L (ms).
    pub lag_ms: f64,
    /// Run seed (the grid's `--seed-base`).
    pub seed_base: u32,
    /// Episode seed index k: with the same `seed_base`, seed k draws the same initial cube
    /// pose, shift direction and sensor noise in every mode and cell (paired design).
    pub seed: u32,
    /// Shift direction (rad, world frame, from +x towards +y); `None` draws it.
    pub direction_rad: Option<f64>,
}

impl EpisodeSpec {
    /// The initial cube pose and the shift direction of this episode (world frame).
    pub fn draws(&self, cfg: &Config) -> (CubePose, f64) {
        let s = &cfg.scene;
        let rng = CounterRng::new(self.seed_base, self.seed, 0, Stream::CubeInit);
        let [u, v] = rng.uniform2(0);
        let yaw = (2.0 * rng.uniform(1) as f64 - 1.0) * s.cube_yaw_max_rad;
        let cube = CubePose {
            center: Vector3::new(
                s.workspace_center_m[0] + (2.0 * u as f64 - 1.0) * s.init_half_size_m,
                s.workspace_center_m[1] + (2.0 * v as f64 - 1.0) * s.init_half_size_m,
                s.cube_edge_m / 2.0,
            ),
            yaw,
        };
        let dir = self.direction_rad.unwrap_or_else(|| {
            std::f64::consts::TAU
                * CounterRng::new(self.seed_base, self.seed, 0, Stream::ShiftDirection).uniform(0)
                    as f64
        });
        (cube, dir)
    }
}

/// Phases as written to traces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Plan,
    Approach,
    Descend,
    Close,
    Lift,
    Place,
    Release,
    Up,
    Xy,
    Down,
    Done,
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::Plan => "plan",
            Phase::Approach => "approach",
            Phase::Descend => "descend",
            Phase::Close => "close",
            Phase::Lift => "lift",
            Phase::Place => "place",
            Phase::Release => "release",
            Phase::Up => "up",
            Phase::Xy => "xy",
            Phase::Down => "down",
            Phase::Done => "done",
        }
    }
}

/// One step of the gripper FSM's waypoint queue.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Servo to `goal` (world, m) until within `tol` = (ε_xy, ε_z). `trigger` marks the
    /// first arrival at the pre-grasp, which fires the Shift×Lag stressor.
    Move {
        goal: [f64; 3],
        tol: [f64; 2],
        phase: Phase,
        trigger: bool,
    },
    /// Command the gripper opening (m); completes at once.
    Gripper { width: f64, phase: Phase },
    /// Hold still until the gripper reaches its commanded opening or grasps.
    WaitGripper { phase: Phase },
    /// The task is complete: judge the outcome.
    Finish,
}

/// Robot state of one environment.
#[derive(Debug, Clone, Copy)]
pub struct RobotState {
    /// Joint angles (rad).
    pub q: JointVec,
    /// EE position from FK (world, m), now and one tick ago.
    pub ee: [f64; 3],
    pub ee_prev: [f64; 3],
    /// Pad opening (m), now and one tick ago, and its commanded value.
    pub width: f64,
    pub width_prev: f64,
    pub width_target: f64,
    /// The servo's commanded EE position this tick (world, m).
    pub cmd: [f64; 3],
    /// Path length of the EE so far (m).
    pub travel: f64,
}

/// Cube state of one environment.
#[derive(Debug, Clone, Copy)]
pub struct CubeState {
    pub pose: CubePose,
    /// Captured by the gripper; it then sits at EE + `offset`.
    pub held: bool,
    pub offset: [f64; 3],
    /// Contact ignores the cube until the gripper opens again (after an under-reach).
    pub ignore_until_open: bool,
    /// The last closing reached the cube with this event.
    pub close_event: Option<crate::contact::GraspEvent>,
    /// Consecutive ticks the descent was blocked on the cube's top.
    pub blocked_ticks: u32,
}

/// Task (FSM) state of one environment.
#[derive(Debug, Clone)]
pub struct TaskState {
    pub steps: Vec<Step>,
    pub at: usize,
    pub goals: Option<Goals>,
    pub phase: Phase,
    pub plan_tick: Option<u32>,
    pub trigger_tick: Option<u32>,
    /// The tick whose start holds the fresh capture and the one retarget update.
    pub retarget_tick: Option<u32>,
    pub retargeted: bool,
    pub done: bool,
}

impl TaskState {
    /// True during the injected lag: after the trigger, before the retarget update.
    pub fn in_lag(&self, tick: u32) -> bool {
        matches!((self.trigger_tick, self.retarget_tick), (Some(t), Some(r)) if tick > t && tick < r)
            && !self.retargeted
    }
}

/// Perception state of one environment.
#[derive(Default)]
pub struct PerceptionState {
    /// The capture the plan came from.
    pub plan: Option<Observation>,
    /// The last valid capture before the trigger: C_stale.
    pub stale: Option<Observation>,
    /// The capture after the lag: C_fresh.
    pub fresh: Option<Observation>,
    /// The trusted reference of the guard (the estimate the goals in force came from).
    pub trusted: Option<Proxy>,
    /// Cube points of every capture, in order.
    pub points_per_capture: Vec<u32>,
}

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
    pub tick: u32,
    pub t_s: f64,
    pub phase: &'static str,
    pub q: JointVec,
    pub ee: [f64; 3],
    pub goal: [f64; 3],
    pub gripper_width_m: f64,
    pub cube: [f64; 3],
    pub cube_yaw: f64,
    pub contact: &'static str,
}

/// A full-resolution capture kept for `--dump-frames`.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    pub index: usize,
    pub tick: u32,
    /// Why it was taken: "plan", "approach" or "fresh".
    pub purpose: &'static str,
    pub full: crate::sensor::SensedFrame,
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

/// The struct-of-arrays state of a batch: column `i` of every field is environment `i`.
pub struct BatchState {
    pub tick: u32,
    pub spec: Vec<EpisodeSpec>,
    pub shift_dir: Vec<f64>,
    pub robot: Vec<RobotState>,
    pub cube: Vec<CubeState>,
    pub task: Vec<TaskState>,
    pub perception: Vec<PerceptionState>,
    /// Particle-filter states of the `uar-pf` environments; `pf_offset[i]` is environment
    /// i's first particle (None for other modes), `pf_last_tick[i]` its last update.
    pub pf: PfBatch,
    pub pf_offset: Vec<Option<u32>>,
    pub pf_last_tick: Vec<u32>,
    pub events: Vec<Events>,
    pub outcome: Vec<Option<Outcome>>,
    pub report: Vec<Option<RetargetReport>>,
    pub contact_flag: Vec<&'static str>,
    pub trace: Vec<Vec<TraceRow>>,
    pub frames: Vec<Vec<FrameRecord>>,
}

impl BatchState {
    /// The initial state of every episode in `specs` (validated against `model`).
    pub fn new(model: &Model, specs: &[EpisodeSpec]) -> Result<Self> {
        for s in specs {
            model.validate_spec(s)?;
        }
        let cfg = &model.cfg;
        let q = cfg.robot.neutral_q_rad;
        let ee: [f64; 3] = kinematics::forward(&q, &model.base).ee.pos.into();
        let n = specs.len();
        let (cubes, dirs): (Vec<_>, Vec<_>) = specs.iter().map(|s| s.draws(cfg)).unzip();
        let n_particles = cfg.pf.particles as usize;
        let mut pf_envs = 0usize;
        let pf_offset = specs
            .iter()
            .map(|s| {
                (s.mode == Mode::UarPf).then(|| {
                    pf_envs += 1;
                    ((pf_envs - 1) * n_particles) as u32
                })
            })
            .collect();
        Ok(Self {
            tick: 0,
            spec: specs.to_vec(),
            shift_dir: dirs,
            robot: vec![
                RobotState {
                    q,
                    ee,
                    ee_prev: ee,
                    width: cfg.gripper.max_width_m,
                    width_prev: cfg.gripper.max_width_m,
                    width_target: cfg.gripper.max_width_m,
                    cmd: ee,
                    travel: 0.0,
                };
                n
            ],
            cube: cubes
                .into_iter()
                .map(|pose| CubeState {
                    pose,
                    held: false,
                    offset: [0.0; 3],
                    ignore_until_open: false,
                    close_event: None,
                    blocked_ticks: 0,
                })
                .collect(),
            task: vec![
                TaskState {
                    steps: Vec::new(),
                    at: 0,
                    goals: None,
                    phase: Phase::Plan,
                    plan_tick: None,
                    trigger_tick: None,
                    retarget_tick: None,
                    retargeted: false,
                    done: false,
                };
                n
            ],
            perception: (0..n).map(|_| PerceptionState::default()).collect(),
            pf: PfBatch::new(pf_envs, n_particles),
            pf_offset,
            pf_last_tick: vec![0; n],
            events: vec![Events::default(); n],
            outcome: vec![None; n],
            report: vec![None; n],
            contact_flag: vec!["none"; n],
            trace: vec![Vec::new(); n],
            frames: (0..n).map(|_| Vec::new()).collect(),
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.spec.len()
    }

    /// True if the batch holds no environment.
    pub fn is_empty(&self) -> bool {
        self.spec.is_empty()
    }

    /// True once every episode has an outcome.
    pub fn all_done(&self) -> bool {
        self.task.iter().all(|t| t.done)
    }
}

/// The plan queue executed from the first capture: approach the pre-grasp (trigger), descend
/// to the grasp, close, lift to post, carry to the place target, release.
pub fn plan_steps(model: &Model, g: &Goals) -> Vec<Step> {
    let cfg = &model.cfg;
    let arrival = [cfg.servo.arrival_xy_m, cfg.servo.arrival_z_m];
    let direct = [cfg.servo.direct_xy_m, cfg.servo.direct_z_m];
    let mut s = vec![
        Step::Move {
            goal: g.pre,
            tol: arrival,
            phase: Phase::Approach,
            trigger: true,
        },
        Step::Gripper {
            width: cfg.gripper.max_width_m,
            phase: Phase::Approach,
        },
        Step::WaitGripper {
            phase: Phase::Approach,
        },
        Step::Move {
            goal: g.grasp,
            tol: direct,
            phase: Phase::Descend,
            trigger: false,
        },
    ];
    s.extend(grasp_and_place(model, g, arrival));
    s
}

/// Close, lift to post, carry to the place target at post height (to the direct-grasp
/// tolerance), release, finish.
pub fn grasp_and_place(model: &Model, g: &Goals, arrival: [f64; 2]) -> Vec<Step> {
    let cfg = &model.cfg;
    let place = [cfg.scene.place_xy_m[0], cfg.scene.place_xy_m[1], g.post[2]];
    vec![
        Step::Gripper {
            width: 0.0,
            phase: Phase::Close,
        },
        Step::WaitGripper {
            phase: Phase::Close,
        },
        Step::Move {
            goal: g.post,
            tol: arrival,
            phase: Phase::Lift,
            trigger: false,
        },
        Step::Move {
            goal: place,
            tol: [cfg.servo.direct_xy_m, cfg.servo.direct_z_m],
            phase: Phase::Place,
            trigger: false,
        },
        Step::Gripper {
            width: cfg.gripper.max_width_m,
            phase: Phase::Release,
        },
        Step::WaitGripper {
            phase: Phase::Release,
        },
        Step::Finish,
    ]
}

/// The queue after a retarget update: open, then UP→XY→DOWN (two-stage) or straight to the
/// grasp (direct), then grasp and place.
pub fn retarget_steps(model: &Model, ee: &[f64; 3], g: &Goals, two_stage: bool) -> Vec<Step> {
    let cfg = &model.cfg;
    let arrival = [cfg.servo.arrival_xy_m, cfg.servo.arrival_z_m];
    let direct = [cfg.servo.direct_xy_m, cfg.servo.direct_z_m];
    let mut s = vec![Step::Gripper {
        width: cfg.gripper.max_width_m,
        phase: Phase::Up,
    }];
    if two_stage {
        let z_safe = ee[2].max(g.pre[2] + cfg.offsets.clearance_m);
        s.push(Step::Move {
            goal: [ee[0], ee[1], z_safe],
            tol: arrival,
            phase: Phase::Up,
            trigger: false,
        });
        s.push(Step::Move {
            goal: [g.pre[0], g.pre[1], z_safe],
            tol: arrival,
            phase: Phase::Xy,
            trigger: false,
        });
        s.push(Step::WaitGripper { phase: Phase::Xy });
        s.push(Step::Move {
            goal: g.grasp,
            tol: direct,
            phase: Phase::Down,
            trigger: false,
        });
    } else {
        s.push(Step::WaitGripper {
            phase: Phase::Descend,
        });
        s.push(Step::Move {
            goal: g.grasp,
            tol: direct,
            phase: Phase::Descend,
            trigger: false,
        });
    }
    s.extend(grasp_and_place(model, g, arrival));
    s
}
