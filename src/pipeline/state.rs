//! The struct-of-arrays [`BatchState`]: one row per environment. Stage functions are verbs
//! over the whole batch.

use crate::error::Result;
use crate::perception::pf::PfBatch;
use crate::perception::proxy::Proxy;
use crate::pipeline::contact::ContactFlag;
use crate::pipeline::fsm::{CapturePurpose, TaskState};
use crate::pipeline::model::*;
use crate::pipeline::outcome::{Events, Outcome};
use crate::pipeline::output::*;
use crate::retarget::Observation;
use crate::sim::robot::{self as kinematics, JointVec};
use crate::sim::scene::CubePose;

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
    pub close_event: Option<crate::sim::contact::GraspEvent>,
    /// Consecutive ticks the descent was blocked on the cube's top.
    pub blocked_ticks: u32,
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

impl PerceptionState {
    /// Keep a capture taken for `purpose`: a valid plan capture becomes the plan, the trusted
    /// reference of the guard and C_stale; a valid approach capture refreshes C_stale; the
    /// fresh capture is kept whatever its proxy (the guard judges it). Invalid plan and
    /// approach captures are dropped.
    pub fn store(&mut self, purpose: CapturePurpose, obs: Observation) {
        match purpose {
            CapturePurpose::Plan => {
                if obs.proxy.valid {
                    self.trusted = Some(obs.proxy);
                    self.plan = Some(obs.clone());
                    self.stale = Some(obs);
                }
            }
            CapturePurpose::Approach => {
                if obs.proxy.valid {
                    self.stale = Some(obs);
                }
            }
            CapturePurpose::Fresh => self.fresh = Some(obs),
        }
    }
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
    /// Particle-filter states of the environments whose mode needs a PF belief;
    /// `pf_offset[i]` is environment i's first particle (None for the other modes),
    /// `pf_last_tick[i]` its last update.
    pub pf: PfBatch,
    pub pf_offset: Vec<Option<u32>>,
    pub pf_last_tick: Vec<u32>,
    pub events: Vec<Events>,
    pub outcome: Vec<Option<Outcome>>,
    pub report: Vec<Option<RetargetReport>>,
    /// What the contact stage saw this tick (for traces).
    pub contact_flag: Vec<ContactFlag>,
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
                s.mode.retargeter().needs().pf_belief.then(|| {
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
            task: vec![TaskState::new(); n],
            perception: (0..n).map(|_| PerceptionState::default()).collect(),
            pf: PfBatch::new(pf_envs, n_particles),
            pf_offset,
            pf_last_tick: vec![0; n],
            events: vec![Events::default(); n],
            outcome: vec![None; n],
            report: vec![None; n],
            contact_flag: vec![ContactFlag::None; n],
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
}
