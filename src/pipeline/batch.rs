//! The struct-of-arrays [`BatchState`]: column `i` of every field is environment `i`. Stage
//! functions are verbs over the whole batch; finished rows are moved out as [`EpisodeOutput`]s.

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::backend::{Backend, PfCvTask, PfTask};
use crate::error::Result;
use crate::perception::pf::{PfBatch, PfJob, PfStepReport};
use crate::perception::proxy::Proxy;
use crate::pipeline::frames::StreamState;
use crate::pipeline::fsm::{EnvRow, TaskState};
use crate::pipeline::model::*;
use crate::pipeline::outcome::{Events, Outcome};
use crate::pipeline::output::*;
use crate::pipeline::state::*;
use crate::retarget::{EpisodeState, Needs, RetargetDetail};
use crate::sim::rng::Stream;
use crate::sim::robot as kinematics;

/// The struct-of-arrays state of a batch: column `i` of every field is environment `i`.
pub struct BatchState {
    pub tick: u32,
    pub spec: Vec<EpisodeSpec>,
    /// What each environment's retargeter needs ([`crate::retarget::Retargeter::needs`], asked once, when
    /// the batch is built).
    pub needs: Vec<Needs>,
    /// Each environment's retargeter state ([`crate::retarget::BatchRetargeter::new_state`],
    /// made when the batch is built, handed to its retargeter at each update, freed when the
    /// episode's output is taken).
    pub retarget_state: Vec<EpisodeState>,
    pub shift_dir: Vec<f64>,
    pub robot: Vec<RobotState>,
    pub cube: Vec<CubeState>,
    pub task: Vec<TaskState>,
    pub perception: Vec<PerceptionState>,
    /// Particle-filter states of the environments whose mode needs a PF belief;
    /// `pf_offset[i]` is environment i's first particle (None for the other modes),
    /// `pf_last_tick[i]` its last update and `pf_last_capture_s[i]` that update's capture
    /// time (s since the episode's start; the constant-velocity filter predicts from it).
    pub pf: PfBatch,
    pub pf_offset: Vec<Option<u32>>,
    pub pf_last_tick: Vec<u32>,
    pub pf_last_capture_s: Vec<f64>,
    pub events: Vec<Events>,
    pub outcome: Vec<Option<Outcome>>,
    pub report: Vec<Option<RetargetReport>>,
    /// What the contact stage saw this tick (for traces).
    pub contact_flag: Vec<ContactFlag>,
    pub trace: Vec<Vec<TraceRow>>,
    pub frames: Vec<Vec<FrameRecord>>,
    /// Each environment's camera stream (`None` on demand).
    pub stream: Vec<Option<StreamState>>,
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
        let (needs, retarget_state) = retargeter_columns(model, specs)?;
        let n_particles = cfg.pf.particles as usize;
        let (pf_offset, pf_envs) = pf_offsets(&needs, n_particles);
        Ok(Self {
            tick: 0,
            spec: specs.to_vec(),
            needs,
            retarget_state,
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
                .zip(specs)
                .map(|(pose, s)| CubeState {
                    pose,
                    held: false,
                    offset: [0.0; 3],
                    ignore_until_open: false,
                    close_event: None,
                    blocked_ticks: 0,
                    push_v: [0.0; 2],
                    conveyor: s.motion.is_moving().then(|| s.conveyor()),
                    pad_contact_m: None,
                })
                .collect(),
            task: vec![TaskState::new(); n],
            perception: (0..n).map(|_| PerceptionState::default()).collect(),
            pf: PfBatch::new(pf_envs, n_particles),
            pf_offset,
            pf_last_tick: vec![0; n],
            pf_last_capture_s: vec![0.0; n],
            events: vec![Events::default(); n],
            outcome: vec![None; n],
            report: vec![None; n],
            contact_flag: vec![ContactFlag::None; n],
            trace: vec![Vec::new(); n],
            frames: (0..n).map(|_| Vec::new()).collect(),
            stream: specs
                .iter()
                .map(|s| {
                    let fs = s.stream.frame_stream(s.seed_base, s.seed)?;
                    Some(StreamState::new(&fs, cfg.dt()))
                })
                .collect(),
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.spec.len()
    }
}

/// Each environment's first particle in the batch's filter (`None` where its mode keeps no
/// PF belief), for `n_particles` per environment; and how many environments keep one.
fn pf_offsets(needs: &[Needs], n_particles: usize) -> (Vec<Option<u32>>, usize) {
    let mut pf_envs = 0usize;
    let offsets = needs
        .iter()
        .map(|nd| {
            nd.pf_belief.then(|| {
                pf_envs += 1;
                ((pf_envs - 1) * n_particles) as u32
            })
        })
        .collect();
    (offsets, pf_envs)
}

/// What each episode's retargeter needs, and the state it starts the episode with (asked
/// once per episode, when the batch is built).
fn retargeter_columns(
    model: &Model,
    specs: &[EpisodeSpec],
) -> Result<(Vec<Needs>, Vec<EpisodeState>)> {
    let mut needs = Vec::with_capacity(specs.len());
    let mut states = Vec::with_capacity(specs.len());
    for s in specs {
        let r = model.retargeter(&s.mode)?;
        needs.push(r.needs());
        states.push(r.new_state(s));
    }
    Ok((needs, states))
}

impl BatchState {
    /// Every environment's [`EnvRow`], in parallel (row `i` is environment `i`), and the
    /// traces beside them: the disjoint borrows both views are made of.
    fn rows_and_trace_vecs(
        &mut self,
    ) -> (
        impl IndexedParallelIterator<Item = EnvRow<'_>>,
        &mut [Vec<TraceRow>],
    ) {
        let rows = rows_of(
            &self.spec,
            &self.shift_dir,
            &mut self.task,
            &mut self.robot,
            &mut self.cube,
            &mut self.events,
            &mut self.outcome,
            &mut self.contact_flag,
        );
        (rows, &mut self.trace)
    }

    /// Every environment's [`EnvRow`], in parallel (row `i` is environment `i`).
    pub fn rows(&mut self) -> impl IndexedParallelIterator<Item = EnvRow<'_>> {
        self.rows_and_trace_vecs().0
    }

    /// [`BatchState::rows`] with each environment's trace beside its row (for the log stage).
    pub fn rows_and_traces(
        &mut self,
    ) -> impl IndexedParallelIterator<Item = (EnvRow<'_>, &mut Vec<TraceRow>)> {
        let (rows, traces) = self.rows_and_trace_vecs();
        rows.zip(traces.par_iter_mut())
    }

    /// The PF update request of environment `i` for a proxy measurement captured in `tick`
    /// at `capture_s` (s since the episode's start; on demand the start of this tick, for a
    /// stream the frame's capture instant), if its mode keeps a PF belief; marks its filter
    /// updated then (the next request predicts over the time since: whole ticks for the
    /// random walk, the capture times' difference for the constant-velocity filter).
    pub fn pf_measurement(
        &mut self,
        model: &Model,
        i: usize,
        proxy: &Proxy,
        (tick, capture_s): (u32, f64),
    ) -> Option<PfJob> {
        let offset = self.pf_offset[i]?;
        let spec = &self.spec[i];
        let dt = if self.needs[i].pf_velocity {
            (capture_s - self.pf_last_capture_s[i]).max(0.0) as f32
        } else {
            (tick - self.pf_last_tick[i]) as f32 * model.cfg.dt() as f32
        };
        self.pf_last_tick[i] = tick;
        self.pf_last_capture_s[i] = capture_s;
        Some(PfJob {
            offset,
            seed: spec.seed_base,
            episode: spec.seed,
            tick,
            z: proxy.center.map(|v| v as f32),
            dt,
            sigma: model
                .pf
                .obs_sigma(model.cfg.pf.obs_sigma_scale, proxy.sigma_xy, proxy.sigma_z),
            use_z: 1.0,
        })
    }
}

impl BatchState {
    /// The requests of `jobs` (environment, request) split by filter: the random walk's and
    /// the constant-velocity filter's ([`Needs::pf_velocity`]), each with the positions in
    /// `jobs` it came from.
    fn pf_split(&self, jobs: &[(usize, PfJob)]) -> [(Vec<usize>, Vec<PfJob>); 2] {
        let mut split: [(Vec<usize>, Vec<PfJob>); 2] = Default::default();
        for (k, (i, job)) in jobs.iter().enumerate() {
            let s = &mut split[self.needs[*i].pf_velocity as usize];
            s.0.push(k);
            s.1.push(*job);
        }
        split
    }

    /// Initialise the filters of `jobs` (environment, plan measurement): the random walk's
    /// particles in x, y, z, the constant-velocity filter's with their velocities.
    pub fn pf_seed(
        &mut self,
        model: &Model,
        backend: &dyn Backend,
        jobs: &[(usize, PfJob)],
    ) -> Result<()> {
        let [(_, walk), (_, cv)] = self.pf_split(jobs);
        backend.pf_seed(&mut PfTask::of(&mut self.pf, &walk), Stream::PfInit, 3)?;
        backend.pf_cv_seed(&model.pf_cv, &mut PfCvTask::of(&mut self.pf, &cv))
    }

    /// One update of the filters of `jobs` (environment, measurement; at most one per
    /// environment), each by its own filter; the reports in job order.
    pub fn pf_update(
        &mut self,
        model: &Model,
        backend: &dyn Backend,
        jobs: &[(usize, PfJob)],
    ) -> Result<Vec<PfStepReport>> {
        let [(kw, walk), (kc, cv)] = self.pf_split(jobs);
        let walked = backend.pf_update(&model.pf, &mut PfTask::of(&mut self.pf, &walk))?;
        let moved = backend.pf_cv_update(&model.pf_cv, &mut PfCvTask::of(&mut self.pf, &cv))?;
        let mut out = vec![PfStepReport::default(); jobs.len()];
        for (k, r) in kw.into_iter().zip(walked).chain(kc.into_iter().zip(moved)) {
            out[k] = r;
        }
        Ok(out)
    }
}

/// The rows of the per-environment columns, zipped once (the trace column stays apart: only
/// the log stage needs it).
#[allow(clippy::too_many_arguments)]
fn rows_of<'a>(
    spec: &'a [EpisodeSpec],
    shift_dir: &'a [f64],
    task: &'a mut [TaskState],
    robot: &'a mut [RobotState],
    cube: &'a mut [CubeState],
    events: &'a mut [Events],
    outcome: &'a mut [Option<Outcome>],
    flag: &'a mut [ContactFlag],
) -> impl IndexedParallelIterator<Item = EnvRow<'a>> {
    (
        spec.par_iter(),
        shift_dir.par_iter(),
        task.par_iter_mut(),
        robot.par_iter_mut(),
        cube.par_iter_mut(),
        events.par_iter_mut(),
        outcome.par_iter_mut(),
        flag.par_iter_mut(),
    )
        .into_par_iter()
        .map(
            |(spec, dir, task, robot, cube, events, outcome, flag)| EnvRow {
                spec,
                shift_dir: *dir,
                task,
                robot,
                cube,
                events,
                outcome,
                flag,
            },
        )
}

/// The `retarget_latency_ms` of environment `i` (`reported`: it has a retarget report): on
/// demand the hold N·Δt once an update was made; for a stream, the time from the trigger to
/// the first update whose goals took.
fn retarget_latency_ms(model: &Model, st: &BatchState, i: usize, reported: bool) -> Option<f64> {
    let dt_ms = 1000.0 / model.cfg.servo.rate_hz;
    let task = &st.task[i];
    match (&st.stream[i], task.trigger_tick) {
        (None, _) => reported.then(|| model.lag_ticks(st.spec[i].lag_ms) as f64 * dt_ms),
        (Some(_), Some(t)) => task.first_update_tick.map(|u| (u - t - 1) as f64 * dt_ms),
        (Some(_), None) => None,
    }
}

/// Build the output of finished environment `i` (which ended before tick `end_tick`),
/// moving its trace, frames and clouds out of the batch.
pub(crate) fn take_output(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    end_tick: u32,
) -> EpisodeOutput {
    let spec = st.spec[i].clone();
    let per = std::mem::take(&mut st.perception[i]);
    st.retarget_state[i] = Box::new(());
    let report = st.report[i].take();
    let record = episode_record(model, st, i, end_tick, &spec, &per, report.as_ref());
    st.stream[i] = None;
    EpisodeOutput {
        spec,
        record,
        events: st.events[i],
        points_per_capture: per.points_per_capture,
        retarget: report,
        trace: std::mem::take(&mut st.trace[i]),
        frames: std::mem::take(&mut st.frames[i]),
    }
}

/// Episode `i`'s row of `episodes.csv`, ended at `end_tick`: its key, outcome and measures
/// from the batch state, its perception and its retarget report.
fn episode_record(
    model: &Model,
    st: &BatchState,
    i: usize,
    end_tick: u32,
    spec: &EpisodeSpec,
    per: &PerceptionState,
    report: Option<&RetargetReport>,
) -> EpisodeRecord {
    let cfg = &model.cfg;
    let (robot, cube, events) = (&st.robot[i], &st.cube[i], st.events[i]);
    let outcome = st.outcome[i].unwrap_or(Outcome::Timeout);
    let p = &cfg.scene.place_xy_m;
    let target = Vector3::new(p[0], p[1], cfg.scene.cube_edge_m / 2.0);
    let detail = report.and_then(|r| r.detail.as_ref());
    let icp_detail = match detail {
        Some(RetargetDetail::Icp(d)) => Some(d),
        _ => None,
    };
    let pf_detail = match detail {
        Some(RetargetDetail::Pf(d)) => Some(d),
        _ => None,
    };
    let initial_cube = spec.draws(cfg).0.center;
    let stats = st.stream[i].as_ref().map(|s| s.stats);
    EpisodeRecord {
        mode: spec.mode.clone(),
        shift_cm: shift_cm_of(spec.shift_m),
        lag_ms: spec.lag_ms,
        latency: spec.stream.latency_cell(),
        period_ms: spec.stream.period_ms,
        updates: spec.stream.updates,
        drop_prob: spec.stream.drop_prob,
        hold_prob: spec.stream.hold_prob,
        speed_cm_s: spec.motion.speed_cm_s(),
        seed: spec.seed,
        success: outcome == Outcome::Success,
        outcome,
        retarget_latency_ms: retarget_latency_ms(model, st, i, report.is_some()),
        retarget_compute_ms: report.map_or(0.0, |r| r.compute_ms),
        ee_travel_m: robot.travel,
        final_error_m: (cube.pose.center - target).norm(),
        two_stage: report.and_then(|r| r.two_stage).is_some_and(|r| r.fires()),
        guard_rejected: events.guard_rejected,
        icp_fitness: icp_detail.map(|d| d.fitness),
        icp_rmse_m: icp_detail.map(|d| d.inlier_rmse),
        icp_iterations: icp_detail.map(|d| d.iterations),
        pf_ess: pf_detail.map(|d| d.step.ess_before as f64),
        pf_reseeded: pf_detail.map(|d| d.step.reseeded),
        fresh_points: per.fresh_points,
        ticks: end_tick,
        side_contact: events.side_contact_tick.is_some(),
        premature_closure: events.premature_closure_tick.is_some(),
        landed_on_top: events.landed_on_top_tick.is_some(),
        push_total_m: events.push_total_m,
        cube_x0_m: initial_cube.x,
        cube_y0_m: initial_cube.y,
        shift_dir_rad: st.shift_dir[i],
        frames_delivered: stats.map(|s| s.delivered),
        frames_dropped: stats.map(|s| s.dropped),
        frame_latency_ms_mean: stats.and_then(|s| s.latency_ms_mean()),
        frame_latency_ms_max: stats.and_then(|s| s.latency_ms_max()),
        frame_age_ms_mean: stats.and_then(|s| s.age_ms_mean()),
        updates_applied: st.task[i].updates_applied,
        conveyor_dir_rad: spec
            .motion
            .is_moving()
            .then(|| spec.conveyor().direction_rad()),
        contact_dx_mm: cube.pad_contact_m.map(|g| g[0] * 1000.0),
        contact_dy_mm: cube.pad_contact_m.map(|g| g[1] * 1000.0),
        contact_offset_mm: cube.pad_contact_m.map(|g| g[0].hypot(g[1]) * 1000.0),
    }
}
