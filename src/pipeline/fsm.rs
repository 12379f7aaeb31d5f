//! The gripper FSM: phases, waypoint steps, the plan and retarget queues, and stage 5
//! (arrival, the trigger, gripper waits, outcomes, jams and timeouts).

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use crate::pipeline::model::*;
use crate::pipeline::outcome::Outcome;
use crate::pipeline::state::*;
use crate::retarget::Goals;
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

fn arrived(ee: &[f64; 3], goal: &[f64; 3], tol: &[f64; 2]) -> bool {
    let dxy = ((ee[0] - goal[0]).powi(2) + (ee[1] - goal[1]).powi(2)).sqrt();
    dxy <= tol[0] && (ee[2] - goal[2]).abs() <= tol[1]
}

fn finish(task: &mut TaskState, outcome: &mut Option<Outcome>, o: Outcome) {
    *outcome = Some(o);
    task.done = true;
    task.phase = Phase::Done;
}

/// Stage 5: the FSM — arrival, the trigger, gripper waits, outcomes, jams and timeouts.
pub fn stage_fsm(model: &Model, st: &mut BatchState) {
    let cfg = &model.cfg;
    let tick = st.tick;
    (
        st.task.par_iter_mut(),
        st.robot.par_iter_mut(),
        st.cube.par_iter_mut(),
        st.events.par_iter_mut(),
        st.outcome.par_iter_mut(),
        st.spec.par_iter(),
        st.shift_dir.par_iter(),
    )
        .into_par_iter()
        .for_each(|(task, robot, cube, events, outcome, spec, dir)| {
            if task.done {
                return;
            }
            robot.travel += (Vector3::from(robot.ee) - Vector3::from(robot.ee_prev)).norm();
            match task.steps.get(task.at).copied() {
                Some(Step::Move {
                    goal, tol, trigger, ..
                }) if arrived(&robot.ee, &goal, &tol) => {
                    task.at += 1;
                    if trigger && task.trigger_tick.is_none() {
                        task.trigger_tick = Some(tick);
                        task.retarget_tick = Some(tick + model.lag_ticks(spec.lag_ms) + 1);
                        if !cube.held {
                            cube.pose.center.x += spec.shift_m * dir.cos();
                            cube.pose.center.y += spec.shift_m * dir.sin();
                        }
                    }
                }
                Some(Step::WaitGripper { .. }) => {
                    let closing = robot.width_target < robot.width_prev
                        || (robot.width_target == 0.0 && robot.width <= 0.0);
                    if cube.held && robot.width_target <= robot.width {
                        task.at += 1;
                    } else if closing && robot.width <= 0.0 {
                        let kind = match cube.close_event {
                            Some(GraspEvent::EdgePinch) => Outcome::EdgePinch,
                            Some(GraspEvent::UnderReach) => Outcome::UnderReach,
                            _ => Outcome::Miss,
                        };
                        if task.trigger_tick.is_some() && !task.retargeted {
                            events.premature_closure_tick.get_or_insert(tick);
                            task.at += 1;
                        } else {
                            finish(task, outcome, Outcome::label_failure(events, kind));
                            return;
                        }
                    } else if !closing && robot.width >= robot.width_target {
                        task.at += 1;
                    }
                }
                Some(Step::Finish) => {
                    let p = &cfg.scene.place_xy_m;
                    let c = &cube.pose.center;
                    let err = ((c.x - p[0]).powi(2) + (c.y - p[1]).powi(2)).sqrt();
                    let o = if !cube.held && err <= cfg.episode.place_tolerance_m {
                        Outcome::Success
                    } else {
                        Outcome::label_failure(events, Outcome::Miss)
                    };
                    finish(task, outcome, o);
                    return;
                }
                _ => {}
            }
            if cube.blocked_ticks >= cfg.contact.jam_abort_ticks && !task.in_lag(tick) {
                let o = if events.guard_rejected {
                    Outcome::GuardFallback
                } else {
                    Outcome::Jam
                };
                finish(task, outcome, o);
            } else if tick + 1 >= cfg.episode.max_ticks {
                finish(task, outcome, Outcome::Timeout);
            }
        });
}
