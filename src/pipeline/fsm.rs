//! The gripper FSM, the one place where a task advances: its phases, waypoint steps, the
//! plan and retarget queues, which capture a task is due, the transitions the other stages
//! call (plan made, retarget update, instantaneous gripper commands, an episode ending), and
//! stage 5 itself (arrival, the trigger, gripper waits, outcomes, jams and timeouts).

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use crate::pipeline::model::*;
use crate::pipeline::outcome::{Events, Outcome};
use crate::pipeline::state::*;
use crate::retarget::{Goals, Needs};
use crate::sim::contact::GraspEvent;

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

/// The phase a trace row shows: the task's phase, or `lag` while the injected lag runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TracePhase {
    Task(Phase),
    /// After the trigger, while the stale goals run (see `TaskState::in_lag`).
    Lag,
}

impl TracePhase {
    /// The name written to traces: the phase's name, or "lag".
    pub fn name(&self) -> &'static str {
        match self {
            TracePhase::Task(p) => p.name(),
            TracePhase::Lag => "lag",
        }
    }
}

impl std::fmt::Display for TracePhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for TracePhase {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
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
    /// Wait until the gripper reaches its commanded opening or grasps: holding still, or, with
    /// `servo_to`, regulating to that waypoint (world, m) — the grasp while closing, as the
    /// calibration harness's grasp does.
    WaitGripper {
        phase: Phase,
        servo_to: Option<[f64; 3]>,
    },
    /// The task is complete: judge the outcome.
    Finish,
}

/// Task (FSM) state of one environment. Ticks are control ticks.
#[derive(Debug, Clone)]
pub struct TaskState {
    /// The waypoint queue in force and the index of the current step.
    pub steps: Vec<Step>,
    pub at: usize,
    /// The goals the queue was built from (world, m); `None` until the plan.
    pub goals: Option<Goals>,
    pub phase: Phase,
    /// The tick of the capture the plan came from.
    pub plan_tick: Option<u32>,
    /// The first arrival at the pre-grasp, which fired the Shift×Lag stressor.
    pub trigger_tick: Option<u32>,
    /// The goals in force when the trigger fired (world, m): the stale goals.
    pub stale_goals: Option<Goals>,
    /// On demand: the tick whose start holds the fresh capture and the one retarget update.
    pub retarget_tick: Option<u32>,
    /// The lag is over: on demand and under `once`, the update has been made (whatever it
    /// decided); under `every-frame`, an update's goals took (or no update can come).
    pub retargeted: bool,
    /// A fresh capture or frame waits for the retarget stage of this tick.
    pub update_due: bool,
    /// Calls to the retargeter so far, and the updates whose goals took.
    pub retarget_calls: u32,
    pub updates_applied: u32,
    /// The tick of the first update whose goals took.
    pub first_update_tick: Option<u32>,
    /// The up waypoint (world, m) of the UP→XY→DOWN sequence an update is executing.
    pub two_stage_up: Option<[f64; 3]>,
    /// No update can come any more: on demand and under `once`, the one update was made;
    /// under `every-frame`, the cube was held at an update or the mode never retargets.
    pub updates_over: bool,
    pub done: bool,
}

impl TaskState {
    /// The task before its plan: no queue, waiting for the first valid capture.
    pub fn new() -> Self {
        Self {
            steps: Vec::new(),
            at: 0,
            goals: None,
            phase: Phase::Plan,
            plan_tick: None,
            trigger_tick: None,
            stale_goals: None,
            retarget_tick: None,
            retargeted: false,
            update_due: false,
            retarget_calls: 0,
            updates_applied: 0,
            first_update_tick: None,
            two_stage_up: None,
            updates_over: false,
            done: false,
        }
    }

    /// True during the lag: after the trigger, while the stale goals run and an update may
    /// still replace them (see [`TaskState::retargeted`]).
    pub fn in_lag(&self, tick: u32) -> bool {
        self.trigger_tick.is_some_and(|t| tick > t) && !self.retargeted
    }

    /// True once the pads close on goals that came from an update: `every-frame` updates
    /// stop there.
    pub fn closed_on_update(&self) -> bool {
        self.updates_applied > 0
            && matches!(
                self.phase,
                Phase::Close | Phase::Lift | Phase::Place | Phase::Release | Phase::Done
            )
    }

    /// The phase a trace row of `tick` shows.
    pub fn trace_phase(&self, tick: u32) -> TracePhase {
        if self.done {
            TracePhase::Task(Phase::Done)
        } else if self.in_lag(tick) {
            TracePhase::Lag
        } else {
            TracePhase::Task(self.phase)
        }
    }

    /// End the episode with outcome `o`.
    pub fn finish(&mut self, outcome: &mut Option<Outcome>, o: Outcome) {
        *outcome = Some(o);
        self.done = true;
        self.phase = Phase::Done;
    }

    /// The capture this task is due at the start of `tick`, for a mode with `needs`: the
    /// plan capture until one is valid, one every `camera.period_ticks` during the approach
    /// (if the mode needs them), the fresh capture at the retarget tick. A task still without
    /// a plan at `episode.initial_capture_ticks` ends as `no_detection` instead.
    pub fn due_capture(
        &mut self,
        model: &Model,
        needs: &Needs,
        tick: u32,
        outcome: &mut Option<Outcome>,
    ) -> Option<CapturePurpose> {
        if self.done {
            return None;
        }
        let purpose = match (self.plan_tick, self.trigger_tick) {
            (None, _) => CapturePurpose::Plan,
            (Some(p), None)
                if needs.approach_captures && (tick - p) % model.cfg.camera.period_ticks == 0 =>
            {
                CapturePurpose::Approach
            }
            _ if self.retarget_tick == Some(tick) => CapturePurpose::Fresh,
            _ => return None,
        };
        if purpose == CapturePurpose::Plan && tick >= model.cfg.episode.initial_capture_ticks {
            self.finish(outcome, Outcome::NoDetection);
            return None;
        }
        Some(purpose)
    }

    /// The plan from the first valid capture (taken at `tick`): execute [`plan_steps`].
    pub fn start_plan(&mut self, model: &Model, goals: Goals, tick: u32) {
        self.steps = plan_steps(model, &goals);
        self.at = 0;
        self.goals = Some(goals);
        self.plan_tick = Some(tick);
    }

    /// True if a retarget update is due in this tick (a fresh capture or frame is stored).
    pub fn retarget_due(&self) -> bool {
        !self.done && self.update_due
    }

    /// New goals from the retarget update, reached from the EE at `ee` (world, m) by
    /// [`retarget_steps`].
    pub fn replan(&mut self, model: &Model, ee: &[f64; 3], goals: Goals, two_stage: bool) {
        self.steps = retarget_steps(model, ee, &goals, two_stage);
        self.at = 0;
        self.goals = Some(goals);
        self.two_stage_up = two_stage.then(|| match self.steps[1] {
            Step::Move { goal, .. } => goal,
            _ => unreachable!("a two-stage queue goes up first"),
        });
    }

    /// True while the queue executes an update's UP→XY→DOWN sequence (before the closing).
    pub fn in_two_stage(&self) -> bool {
        self.two_stage_up.is_some() && matches!(self.phase, Phase::Up | Phase::Xy | Phase::Down)
    }

    /// A later update's goals during an UP→XY→DOWN sequence: the sequence's remaining
    /// waypoints move to `goals`, the up waypoint and the step reached stay.
    pub fn move_two_stage(&mut self, model: &Model, goals: Goals) {
        let up = self.two_stage_up.expect("an update's two-stage sequence");
        self.steps = two_stage_steps(model, up, &goals);
        self.goals = Some(goals);
    }

    /// A later update's goals on a direct descent with the pads open: straight on to the new
    /// grasp, without the opening and the wait of a first update.
    pub fn move_descent(&mut self, model: &Model, goals: Goals) {
        self.steps = descent_steps(model, &goals);
        self.at = 0;
        self.goals = Some(goals);
    }

    /// The goal of the current step if it is a move (world, m).
    pub fn current_goal(&self) -> Option<[f64; 3]> {
        match self.steps.get(self.at) {
            Some(Step::Move { goal, .. }) => Some(*goal),
            _ => None,
        }
    }
}

impl Default for TaskState {
    fn default() -> Self {
        Self::new()
    }
}

impl Step {
    /// Servo to `goal` (world, m) until within `tol` = (ε_xy, ε_z), not the trigger.
    fn to(goal: [f64; 3], tol: [f64; 2], phase: Phase) -> Self {
        Step::Move {
            goal,
            tol,
            phase,
            trigger: false,
        }
    }

    /// Wait for the gripper holding still.
    fn wait(phase: Phase) -> Self {
        Step::WaitGripper {
            phase,
            servo_to: None,
        }
    }

    /// Command the gripper fully open (`cfg.gripper.max_width_m`).
    fn open(model: &Model, phase: Phase) -> Self {
        Step::Gripper {
            width: model.cfg.gripper.max_width_m,
            phase,
        }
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
        Step::open(model, Phase::Approach),
        Step::wait(Phase::Approach),
        Step::to(g.grasp, direct, Phase::Descend),
    ];
    s.extend(grasp_and_place(model, g, arrival));
    s
}

/// Close, lift to post, carry to the place target at post height (to the direct-grasp
/// tolerance), release, finish.
pub fn grasp_and_place(model: &Model, g: &Goals, arrival: [f64; 2]) -> Vec<Step> {
    let cfg = &model.cfg;
    let place = [cfg.scene.place_xy_m[0], cfg.scene.place_xy_m[1], g.post[2]];
    let direct = [cfg.servo.direct_xy_m, cfg.servo.direct_z_m];
    vec![
        Step::Gripper {
            width: 0.0,
            phase: Phase::Close,
        },
        Step::WaitGripper {
            phase: Phase::Close,
            servo_to: Some(g.grasp),
        },
        Step::to(g.post, arrival, Phase::Lift),
        Step::to(place, direct, Phase::Place),
        Step::open(model, Phase::Release),
        Step::wait(Phase::Release),
        Step::Finish,
    ]
}

/// The queue after a retarget update: open, then UP→XY→DOWN (two-stage) or straight to the
/// grasp (direct), then grasp and place.
pub fn retarget_steps(model: &Model, ee: &[f64; 3], g: &Goals, two_stage: bool) -> Vec<Step> {
    let cfg = &model.cfg;
    if two_stage {
        let z_safe = ee[2].max(g.pre[2] + cfg.offsets.clearance_m);
        return two_stage_steps(model, [ee[0], ee[1], z_safe], g);
    }
    let mut s = vec![Step::open(model, Phase::Up), Step::wait(Phase::Descend)];
    s.extend(descent_steps(model, g));
    s
}

/// Straight down to the grasp `g.grasp` (to the direct-grasp tolerance), then grasp and place.
fn descent_steps(model: &Model, g: &Goals) -> Vec<Step> {
    let cfg = &model.cfg;
    let arrival = [cfg.servo.arrival_xy_m, cfg.servo.arrival_z_m];
    let direct = [cfg.servo.direct_xy_m, cfg.servo.direct_z_m];
    let mut s = vec![Step::to(g.grasp, direct, Phase::Descend)];
    s.extend(grasp_and_place(model, g, arrival));
    s
}

/// The UP→XY→DOWN queue through the up waypoint `up` (world, m; its height is the safe
/// height): open, up, across to the pre-grasp's XY, wait for the opening, down to the grasp,
/// then grasp and place.
fn two_stage_steps(model: &Model, up: [f64; 3], g: &Goals) -> Vec<Step> {
    let cfg = &model.cfg;
    let arrival = [cfg.servo.arrival_xy_m, cfg.servo.arrival_z_m];
    let direct = [cfg.servo.direct_xy_m, cfg.servo.direct_z_m];
    let mut s = vec![
        Step::open(model, Phase::Up),
        Step::to(up, arrival, Phase::Up),
        Step::to([g.pre[0], g.pre[1], up[2]], arrival, Phase::Xy),
        Step::wait(Phase::Xy),
        Step::to(g.grasp, direct, Phase::Down),
    ];
    s.extend(grasp_and_place(model, g, arrival));
    s
}

fn arrived(ee: &[f64; 3], goal: &[f64; 3], tol: &[f64; 2]) -> bool {
    let dxy = ((ee[0] - goal[0]).powi(2) + (ee[1] - goal[1]).powi(2)).sqrt();
    dxy <= tol[0] && (ee[2] - goal[2]).abs() <= tol[1]
}

/// Execute the instantaneous gripper commands at the head of the queue (opening releases a
/// held cube onto the table and re-arms contact; closing clears the last grasp event), then
/// return the active waypoint (world, m), if the current step is a move, and set the phase.
pub(crate) fn active_target(
    model: &Model,
    task: &mut TaskState,
    robot: &mut RobotState,
    cube: &mut CubeState,
) -> Option<[f64; 3]> {
    while let Some(Step::Gripper { width, .. }) = task.steps.get(task.at).copied() {
        robot.width_target = width;
        if width > robot.width {
            cube.ignore_until_open = false;
            if cube.held {
                cube.held = false;
                cube.pose.center.z = model.cfg.scene.cube_edge_m / 2.0;
            }
        } else {
            cube.close_event = None;
        }
        task.at += 1;
    }
    match task.steps.get(task.at) {
        Some(Step::Move { goal, phase, .. }) => {
            task.phase = *phase;
            Some(*goal)
        }
        Some(Step::WaitGripper { phase, servo_to }) => {
            task.phase = *phase;
            *servo_to
        }
        _ => None,
    }
}

/// One environment's row of the batch columns that the per-environment stages (servo + IK +
/// FK, contact, fsm, log) step: the episode's spec and draws read-only, its state mutable.
pub struct EnvRow<'a> {
    pub spec: &'a EpisodeSpec,
    /// The shift direction (rad, world frame, from +x towards +y).
    pub shift_dir: f64,
    pub task: &'a mut TaskState,
    pub robot: &'a mut RobotState,
    pub cube: &'a mut CubeState,
    pub events: &'a mut Events,
    pub outcome: &'a mut Option<Outcome>,
    /// What the contact stage saw this tick.
    pub flag: &'a mut ContactFlag,
}

/// First arrival at the pre-grasp: the trigger. The lag starts; unless the cube is already
/// held it jumps by r along the episode's shift direction (world xy).
fn fire_trigger(model: &Model, env: &mut EnvRow<'_>, tick: u32) {
    let (task, cube, spec) = (&mut *env.task, &mut *env.cube, env.spec);
    task.trigger_tick = Some(tick);
    task.stale_goals = task.goals;
    if !spec.stream.is_stream() {
        task.retarget_tick = Some(tick + model.lag_ticks(spec.lag_ms) + 1);
    }
    if !cube.held {
        cube.pose.center.x += spec.shift_m * env.shift_dir.cos();
        cube.pose.center.y += spec.shift_m * env.shift_dir.sin();
        cube.push_v = [0.0; 2];
    }
}

/// A gripper wait: advance once the gripper reached its opening or holds the cube. A closing
/// on nothing ends the episode, except during the lag, where it is recorded as a premature
/// closure and the queue goes on. Returns true if the episode ended.
fn wait_gripper(env: &mut EnvRow<'_>, tick: u32) -> bool {
    let (task, robot, cube) = (&mut *env.task, &*env.robot, &*env.cube);
    let closing =
        robot.width_target < robot.width_prev || (robot.width_target == 0.0 && robot.width <= 0.0);
    if cube.held && robot.width_target <= robot.width {
        task.at += 1;
    } else if closing && robot.width <= 0.0 {
        let kind = match cube.close_event {
            Some(GraspEvent::EdgePinch) => Outcome::EdgePinch,
            Some(GraspEvent::UnderReach) => Outcome::UnderReach,
            _ => Outcome::Miss,
        };
        if task.trigger_tick.is_some() && !task.retargeted {
            env.events.premature_closure_tick.get_or_insert(tick);
            task.at += 1;
        } else {
            task.finish(env.outcome, Outcome::label_failure(env.events, kind));
            return true;
        }
    } else if !closing && robot.width >= robot.width_target {
        task.at += 1;
    }
    false
}

/// The end of the queue: success if the released cube lies within tolerance of the place
/// target, else the labelled failure.
fn judge(model: &Model, env: &mut EnvRow<'_>) {
    let cfg = &model.cfg;
    let p = &cfg.scene.place_xy_m;
    let c = &env.cube.pose.center;
    let err = ((c.x - p[0]).powi(2) + (c.y - p[1]).powi(2)).sqrt();
    let o = if !env.cube.held && err <= cfg.episode.place_tolerance_m {
        Outcome::Success
    } else {
        Outcome::label_failure(env.events, Outcome::Miss)
    };
    env.task.finish(env.outcome, o);
}

/// A descent blocked for `contact.jam_abort_ticks` (outside the lag) ends as a jam (or a
/// guard fallback); the last tick of the episode ends it as a timeout.
fn abort_checks(model: &Model, env: &mut EnvRow<'_>, tick: u32) {
    let cfg = &model.cfg;
    if env.cube.blocked_ticks >= cfg.contact.jam_abort_ticks && !env.task.in_lag(tick) {
        let o = if env.events.guard_rejected {
            Outcome::GuardFallback
        } else {
            Outcome::Jam
        };
        env.task.finish(env.outcome, o);
    } else if tick + 1 >= cfg.episode.max_ticks {
        env.task.finish(env.outcome, Outcome::Timeout);
    }
}

/// Stage 5 for one environment.
fn step_fsm(model: &Model, env: &mut EnvRow<'_>, tick: u32) {
    if env.task.done {
        return;
    }
    let robot = &mut *env.robot;
    robot.travel += (Vector3::from(robot.ee) - Vector3::from(robot.ee_prev)).norm();
    let ended = match env.task.steps.get(env.task.at).copied() {
        Some(Step::Move {
            goal, tol, trigger, ..
        }) if arrived(&env.robot.ee, &goal, &tol) => {
            env.task.at += 1;
            if trigger && env.task.trigger_tick.is_none() {
                fire_trigger(model, env, tick);
            }
            false
        }
        Some(Step::WaitGripper { .. }) => wait_gripper(env, tick),
        Some(Step::Finish) => {
            judge(model, env);
            true
        }
        _ => false,
    };
    if !ended {
        abort_checks(model, env, tick);
    }
}

/// Stage 5: the FSM — arrival, the trigger, gripper waits, outcomes, jams and timeouts — of
/// every environment's row at control tick `tick`.
pub fn stage_fsm<'a>(model: &Model, tick: u32, rows: impl ParallelIterator<Item = EnvRow<'a>>) {
    rows.for_each(|mut env| step_fsm(model, &mut env, tick));
}
