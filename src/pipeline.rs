//! The per-tick stage pipeline over a whole batch.
//!
//! One control tick is, in order:
//!
//! 1. **capture** — environments due a capture (the plan capture until one is valid, one
//!    every `camera.period_ticks` during the approach, the fresh capture after the lag)
//!    build their scene, raycast the region of interest and run the sensor model on the
//!    [`Backend`], then compute the pose proxy;
//! 2. **retarget** — environments whose lag has elapsed run the guard, their retargeter
//!    and the two-stage decision, exactly once;
//! 3. **servo + IK + FK** — the Cartesian servo steps the EE target towards the active
//!    waypoint by at most Δmax, the DLS IK tracks it, FK gives the EE actually reached;
//! 4. **contact** — landing, closing and pushes against the cube; a captured cube follows;
//! 5. **fsm** — waypoint arrival, the trigger (teleport by r), gripper waits, outcomes;
//! 6. **log** — trace rows.
//!
//! Captures happen at the start of a tick, so the stale goals run for exactly N = ⌊L/Δt⌋
//! ticks after the trigger and the new goals act from the tick of the fresh capture.
//! Every stage is a function of the batch state alone; the order in which rayon visits
//! environments cannot change a result.

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::backend::{Backend, CaptureJob};
use crate::batch::*;
use crate::contact::{self, GraspEvent, HandState};
use crate::error::Result;
use crate::icp::{register_batch, IcpParams, IcpProblem, IcpResult};
use crate::kinematics;
use crate::outcome::Outcome;
use crate::pf::PfJob;
use crate::proxy::pose_proxy;
use crate::retarget::{
    goals_at, guard, two_stage_decision, GuardVerdict, Margins, Mode, Observation, PfReport,
    RetargetDetail, RetargetInput,
};
use crate::rng::Stream;
use crate::scene::build_scene;
use crate::sensor::CaptureKey;

/// What to record besides the per-episode results.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Keep one [`TraceRow`] per tick per episode.
    pub trace: bool,
    /// Also render every capture at full resolution for `--dump-frames`.
    pub dump_frames: bool,
}

/// Wall time spent in each stage, summed over ticks.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageTimings {
    pub capture: Duration,
    pub retarget: Duration,
    pub servo_ik_fk: Duration,
    pub contact: Duration,
    pub fsm: Duration,
    pub log: Duration,
    pub ticks: u32,
}

/// Run every episode of `specs` as one batch to completion; outputs in `specs` order.
pub fn run_batch(
    model: &Model,
    backend: &dyn Backend,
    specs: &[EpisodeSpec],
    opts: &RunOptions,
) -> Result<(Vec<EpisodeOutput>, StageTimings)> {
    let mut out: Vec<Option<EpisodeOutput>> = (0..specs.len()).map(|_| None).collect();
    let timings = run_batch_streaming(model, backend, specs, opts, &mut |done| {
        for (i, o) in done {
            out[i] = Some(o);
        }
        Ok(())
    })?;
    Ok((
        out.into_iter()
            .map(|o| o.expect("every episode finishes"))
            .collect(),
        timings,
    ))
}

/// Run `specs` as one batch; at the end of every tick, hand the episodes that finished in
/// it (with their index in `specs`) to `sink`, and free their state. An error from `sink`
/// stops the run.
pub fn run_batch_streaming(
    model: &Model,
    backend: &dyn Backend,
    specs: &[EpisodeSpec],
    opts: &RunOptions,
    sink: &mut dyn FnMut(Vec<(usize, EpisodeOutput)>) -> Result<()>,
) -> Result<StageTimings> {
    let mut st = BatchState::new(model, specs)?;
    let mut emitted = vec![false; st.len()];
    let mut timings = StageTimings::default();
    while emitted.iter().any(|e| !e) {
        let t0 = Instant::now();
        stage_capture(model, backend, &mut st, opts)?;
        let t1 = Instant::now();
        stage_retarget(model, backend, &mut st)?;
        let t2 = Instant::now();
        stage_servo_ik_fk(model, &mut st);
        let t3 = Instant::now();
        stage_contact(model, &mut st);
        let t4 = Instant::now();
        stage_fsm(model, &mut st);
        let t5 = Instant::now();
        if opts.trace {
            stage_log(model, &mut st);
        }
        let finished: Vec<usize> = (0..st.len())
            .filter(|&i| st.task[i].done && !emitted[i])
            .collect();
        let end = st.tick + 1;
        let done: Vec<(usize, EpisodeOutput)> = finished
            .into_iter()
            .map(|i| {
                emitted[i] = true;
                (i, take_output(model, &mut st, i, end))
            })
            .collect();
        if !done.is_empty() {
            sink(done)?;
        }
        timings.capture += t1 - t0;
        timings.retarget += t2 - t1;
        timings.servo_ik_fk += t3 - t2;
        timings.contact += t4 - t3;
        timings.fsm += t5 - t4;
        timings.log += t5.elapsed();
        st.tick += 1;
        timings.ticks = st.tick;
    }
    Ok(timings)
}

fn capture_purpose(model: &Model, task: &TaskState, mode: Mode, tick: u32) -> Option<&'static str> {
    let sees_approach = mode.retargeter().uses_approach_captures();
    if task.done {
        return None;
    }
    match (task.plan_tick, task.trigger_tick) {
        (None, _) => Some("plan"),
        (Some(p), None) if sees_approach && (tick - p) % model.cfg.camera.period_ticks == 0 => {
            Some("approach")
        }
        _ if task.retarget_tick == Some(tick) => Some("fresh"),
        _ => None,
    }
}

/// Stage 1: captures.
pub fn stage_capture(
    model: &Model,
    backend: &dyn Backend,
    st: &mut BatchState,
    opts: &RunOptions,
) -> Result<()> {
    let cfg = &model.cfg;
    let tick = st.tick;
    let mut due: Vec<(usize, &'static str)> = Vec::new();
    for i in 0..st.len() {
        if let Some(p) = capture_purpose(model, &st.task[i], st.spec[i].mode, tick) {
            if p == "plan" && tick >= cfg.episode.initial_capture_ticks {
                st.outcome[i] = Some(Outcome::NoDetection);
                st.task[i].done = true;
                st.task[i].phase = Phase::Done;
                continue;
            }
            due.push((i, p));
        }
    }
    if due.is_empty() {
        return Ok(());
    }
    let scenes: Vec<_> = due
        .par_iter()
        .map(|&(i, _)| {
            let fk = kinematics::forward(&st.robot[i].q, &model.base);
            build_scene(cfg, &fk, st.robot[i].width, &st.cube[i].pose)
        })
        .collect();
    let jobs: Vec<CaptureJob> = due
        .iter()
        .enumerate()
        .map(|(j, &(i, _))| CaptureJob {
            env: j,
            roi: model.camera.roi_of(
                &st.cube[i].pose.corners(cfg.scene.cube_edge_m),
                cfg.camera.roi_margin_px,
            ),
            key: CaptureKey {
                seed: st.spec[i].seed_base,
                episode: st.spec[i].seed,
                tick,
            },
        })
        .collect();
    let culled: Vec<_> = scenes
        .iter()
        .zip(&jobs)
        .map(|(s, j)| s.culled_to(&model.camera, &j.roi))
        .collect();
    let frames = backend.raycast(&model.cam, &culled, &jobs)?;
    let sensed = backend.sense(&model.cam, &cfg.sensor, &jobs, &frames)?;
    let full = if opts.dump_frames {
        let full_jobs: Vec<CaptureJob> = jobs
            .iter()
            .map(|j| CaptureJob {
                roi: model.camera.full(),
                ..*j
            })
            .collect();
        let f = backend.raycast(&model.cam, &scenes, &full_jobs)?;
        Some(backend.sense(&model.cam, &cfg.sensor, &full_jobs, &f)?)
    } else {
        None
    };
    let (mut pf_init, mut pf_update) = (Vec::new(), Vec::new());
    let proxies: Vec<_> = sensed
        .par_iter()
        .map(|s| pose_proxy(&s.cloud, cfg.scene.cube_edge_m, &cfg.perception))
        .collect();
    for (j, ((&(i, purpose), s), proxy)) in due.iter().zip(sensed).zip(proxies).enumerate() {
        let obs = Observation {
            tick,
            cloud: s.cloud,
            proxy,
            dropped: s.dropped,
        };
        let per = &mut st.perception[i];
        per.points_per_capture.push(obs.cloud.len() as u32);
        if let Some(full) = &full {
            let r = &st.robot[i];
            let index = st.frames[i].len();
            st.frames[i].push(FrameRecord {
                index,
                tick,
                purpose,
                full: full[j].clone(),
                roi: jobs[j].roi,
                cloud: obs.cloud.clone(),
                proxy,
                cube: st.cube[i].pose,
                q: r.q,
                gripper_width_m: r.width,
            });
        }
        let task = &mut st.task[i];
        let pf_job = st.pf_offset[i]
            .filter(|_| proxy.valid && purpose != "fresh")
            .map(|offset| {
                let dt = (tick - st.pf_last_tick[i]) as f32 * cfg.dt() as f32;
                st.pf_last_tick[i] = tick;
                (
                    purpose == "plan",
                    pf_job(model, &st.spec[i], offset, tick, dt, &proxy),
                )
            });
        match pf_job {
            Some((true, job)) => pf_init.push(job),
            Some((false, job)) => pf_update.push(job),
            None => {}
        }
        match purpose {
            "plan" => {
                if proxy.valid {
                    let g = goals_at(cfg, &proxy.center_v(), &Margins::nominal(cfg));
                    task.steps = plan_steps(model, &g);
                    task.at = 0;
                    task.goals = Some(g);
                    task.plan_tick = Some(tick);
                    per.trusted = Some(proxy);
                    per.plan = Some(obs.clone());
                    per.stale = Some(obs);
                }
            }
            "approach" => {
                if proxy.valid {
                    per.stale = Some(obs);
                }
            }
            _ => per.fresh = Some(obs),
        }
    }
    // The particle filter sees every valid capture: initialise at the plan, update after.
    backend.pf_seed(&mut st.pf, &pf_init, Stream::PfInit, 3)?;
    backend.pf_update(&model.pf, &mut st.pf, &pf_update)?;
    Ok(())
}

/// The PF update request of one environment for a proxy measurement.
fn pf_job(
    model: &Model,
    spec: &EpisodeSpec,
    offset: u32,
    tick: u32,
    dt: f32,
    proxy: &crate::proxy::Proxy,
) -> PfJob {
    PfJob {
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
    }
}

/// Stage 2: the one retarget update, wrapped in the guard and the two-stage decision. The
/// heavy parts run batched over every environment retargeting this tick: ICP registrations
/// share one nearest-neighbour call per iteration, PF updates share the PF stages.
pub fn stage_retarget(model: &Model, backend: &dyn Backend, st: &mut BatchState) -> Result<()> {
    let cfg = &model.cfg;
    let tick = st.tick;
    let due: Vec<usize> = (0..st.len())
        .filter(|&i| !st.task[i].done && st.task[i].retarget_tick == Some(tick))
        .collect();
    if due.is_empty() {
        return Ok(());
    }
    let t = Instant::now();
    let mut verdict = vec![GuardVerdict::NoValidProxy; due.len()];
    let mut apply = vec![false; due.len()];
    for (k, &i) in due.iter().enumerate() {
        st.task[i].retargeted = true;
        let per = &st.perception[i];
        if let (Some(fresh), Some(trusted)) = (&per.fresh, &per.trusted) {
            verdict[k] = guard(cfg, &fresh.proxy, trusted);
        }
        apply[k] = verdict[k] == GuardVerdict::Accepted
            && !st.cube[i].held
            && st.spec[i].mode != Mode::None
            && per.stale.is_some()
            && st.task[i].goals.is_some();
    }
    let guard_ms = t.elapsed().as_secs_f64() * 1e3 / due.len() as f64;

    // Batched ICP: the stale cloud onto the fresh one.
    let t = Instant::now();
    let icp_k: Vec<usize> = (0..due.len())
        .filter(|&k| apply[k] && st.spec[due[k]].mode == Mode::Icp)
        .collect();
    let params = IcpParams {
        max_dist: cfg.icp.max_dist_m,
        max_iters: cfg.icp.max_iters,
        tolerance: cfg.icp.tolerance,
    };
    let mut problems: Vec<IcpProblem> = icp_k
        .iter()
        .map(|&k| {
            let per = &st.perception[due[k]];
            let cloud =
                |o: &Option<Observation>| o.as_ref().map(|o| o.cloud.clone()).unwrap_or_default();
            IcpProblem::new(cloud(&per.stale), cloud(&per.fresh), params)
        })
        .collect();
    register_batch(backend, &mut problems)?;
    let mut icp: Vec<Option<IcpResult>> = vec![None; due.len()];
    for (p, &k) in problems.iter().zip(&icp_k) {
        icp[k] = Some(p.result());
    }
    let icp_ms = t.elapsed().as_secs_f64() * 1e3 / icp_k.len().max(1) as f64;

    // Batched PF update with the fresh capture.
    let t = Instant::now();
    let pf_k: Vec<usize> = (0..due.len())
        .filter(|&k| apply[k] && st.pf_offset[due[k]].is_some())
        .collect();
    let jobs: Vec<PfJob> = pf_k
        .iter()
        .map(|&k| {
            let i = due[k];
            let dt = (tick - st.pf_last_tick[i]) as f32 * cfg.dt() as f32;
            st.pf_last_tick[i] = tick;
            let fresh = st.perception[i]
                .fresh
                .as_ref()
                .expect("guard accepted a fresh capture");
            pf_job(
                model,
                &st.spec[i],
                st.pf_offset[i].expect("filtered"),
                tick,
                dt,
                &fresh.proxy,
            )
        })
        .collect();
    let steps = backend.pf_update(&model.pf, &mut st.pf, &jobs)?;
    let mut pf: Vec<Option<PfReport>> = vec![None; due.len()];
    for ((&k, job), step) in pf_k.iter().zip(&jobs).zip(steps) {
        pf[k] = Some(PfReport {
            belief: st.pf.belief(job.offset as usize),
            step,
            particles: st.pf.n as u32,
        });
    }
    let pf_ms = t.elapsed().as_secs_f64() * 1e3 / pf_k.len().max(1) as f64;

    for (k, &i) in due.iter().enumerate() {
        let t = Instant::now();
        let (task, per, robot, spec) = (
            &mut st.task[i],
            &st.perception[i],
            &st.robot[i],
            &st.spec[i],
        );
        let mut r = RetargetReport {
            mode: spec.mode,
            tick,
            guard: verdict[k],
            skipped: None,
            stale_proxy: per.stale.as_ref().map(|o| o.proxy),
            fresh_proxy: per.fresh.as_ref().map(|o| o.proxy),
            goals_before: task.goals,
            goals_after: None,
            estimate: None,
            margins: None,
            two_stage: None,
            detail: None,
            compute_ms: 0.0,
        };
        let mut shared = guard_ms;
        if st.cube[i].held {
            r.skipped = Some("the cube was grasped during the lag".into());
        } else if spec.mode == Mode::None {
            r.skipped = Some("mode none keeps the stale goals".into());
        } else if !apply[k] {
            st.events[i].guard_rejected = true;
            r.skipped = Some("the guard discarded the fresh capture; the stale goals stay".into());
        } else {
            let (stale, fresh, current) = (
                per.stale.as_ref().unwrap(),
                per.fresh.as_ref().unwrap(),
                task.goals.unwrap(),
            );
            shared += if icp[k].is_some() { icp_ms } else { 0.0 }
                + if pf[k].is_some() { pf_ms } else { 0.0 };
            let input = RetargetInput {
                stale,
                fresh,
                current: &current,
                ee: robot.ee,
                icp: icp[k].as_ref(),
                belief: pf[k].as_ref(),
            };
            match spec.mode.retargeter().retarget(cfg, &input) {
                Some(out) => {
                    let reason = two_stage_decision(
                        cfg,
                        &robot.ee,
                        robot.width,
                        &current,
                        &out.goals,
                        &out.estimate,
                    );
                    task.steps = retarget_steps(model, &robot.ee, &out.goals, reason.fires());
                    task.at = 0;
                    task.goals = Some(out.goals);
                    r.goals_after = Some(out.goals);
                    r.estimate = Some(out.estimate);
                    r.margins = Some(out.margins);
                    r.two_stage = Some(reason);
                    r.detail = Some(out.detail);
                }
                None => r.skipped = Some("the retargeter proposed no goals".into()),
            }
        }
        r.compute_ms = t.elapsed().as_secs_f64() * 1e3 + shared;
        st.report[i] = Some(r);
    }
    Ok(())
}

/// Advance instantaneous gripper commands; returns the active waypoint, if any.
fn active_target(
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
        Some(Step::WaitGripper { phase }) => {
            task.phase = *phase;
            None
        }
        _ => None,
    }
}

/// Stage 3: servo, IK and FK.
pub fn stage_servo_ik_fk(model: &Model, st: &mut BatchState) {
    let cfg = &model.cfg;
    let dt = cfg.dt();
    (
        st.task.par_iter_mut(),
        st.robot.par_iter_mut(),
        st.cube.par_iter_mut(),
        st.outcome.par_iter_mut(),
    )
        .into_par_iter()
        .for_each(|(task, robot, cube, outcome)| {
            if task.done {
                return;
            }
            robot.ee_prev = robot.ee;
            robot.width_prev = robot.width;
            let target = active_target(model, task, robot, cube).unwrap_or(robot.ee);
            let d = Vector3::from(target) - Vector3::from(robot.ee);
            let n = d.norm();
            let step = if n > cfg.servo.max_step_m {
                d * (cfg.servo.max_step_m / n)
            } else {
                d
            };
            robot.cmd = (Vector3::from(robot.ee) + step).into();
            let dw = cfg.gripper.speed_m_s * dt;
            robot.width = if robot.width_target < robot.width {
                (robot.width - dw).max(robot.width_target)
            } else {
                (robot.width + dw).min(robot.width_target)
            };
            if cube.held {
                robot.width = robot.width.max(robot.width_prev);
            }
            track(model, robot, outcome, task);
        });
}

/// Solve IK for `robot.cmd`, update q and the EE; mark the episode unreachable on failure.
fn track(
    model: &Model,
    robot: &mut RobotState,
    outcome: &mut Option<Outcome>,
    task: &mut TaskState,
) {
    let cfg = &model.cfg;
    let sol = kinematics::solve_ik(
        &cfg.robot,
        &model.base,
        &robot.q,
        &Vector3::from(robot.cmd),
        &model.ee_rot,
        cfg.robot.ik_max_iters,
    );
    robot.q = sol.q;
    robot.ee = kinematics::forward(&sol.q, &model.base).ee.pos.into();
    if sol.pos_err > cfg.robot.unreachable_tolerance_m {
        *outcome = Some(Outcome::Unreachable);
        task.done = true;
        task.phase = Phase::Done;
    }
}

/// Stage 4: contact.
pub fn stage_contact(model: &Model, st: &mut BatchState) {
    let cfg = &model.cfg;
    let tick = st.tick;
    (
        st.task.par_iter_mut(),
        st.robot.par_iter_mut(),
        st.cube.par_iter_mut(),
        st.events.par_iter_mut(),
        st.outcome.par_iter_mut(),
        st.contact_flag.par_iter_mut(),
    )
        .into_par_iter()
        .for_each(|(task, robot, cube, events, outcome, flag)| {
            if task.done {
                return;
            }
            *flag = "none";
            if cube.held {
                cube.pose.center = Vector3::from(robot.ee) + Vector3::from(cube.offset);
                cube.blocked_ticks = 0;
                *flag = "held";
                return;
            }
            let table_floor = cfg.gripper.finger_tip_below_ee_m;
            let mut blocked = false;
            if !cube.ignore_until_open {
                let prev = HandState {
                    ee: Vector3::from(robot.ee_prev),
                    width: robot.width_prev,
                };
                let new = HandState {
                    ee: Vector3::from(robot.ee),
                    width: robot.width,
                };
                let step = contact::step(cfg, &prev, &new, &mut cube.pose);
                if let Some(floor) = step.ee_z_floor {
                    blocked = true;
                    events.landed_on_top_tick.get_or_insert(tick);
                    *flag = "top";
                    if robot.ee[2] < floor {
                        robot.cmd[2] = floor;
                        track(model, robot, outcome, task);
                    }
                }
                if step.push_m > 0.0 {
                    *flag = "push";
                    events.push_total_m += step.push_m;
                    if events.push_total_m > cfg.contact.push_event_m
                        && events.side_contact_tick.is_none()
                    {
                        events.side_contact_tick = Some(tick);
                    }
                }
                if let Some(g) = step.grasp {
                    *flag = "grasp";
                    cube.close_event = Some(g);
                    match g {
                        GraspEvent::Captured => {
                            cube.held = true;
                            cube.offset = (cube.pose.center - Vector3::from(robot.ee)).into();
                            robot.width_target = robot.width;
                        }
                        GraspEvent::UnderReach => cube.ignore_until_open = true,
                        GraspEvent::EdgePinch => {}
                    }
                } else if step.centering_m > 0.0 {
                    *flag = "pads";
                }
            }
            if robot.cmd[2] < table_floor - 1e-9 && !task.done {
                // The finger tips rest on the table: a fixture jam if it persists.
                robot.cmd[2] = table_floor;
                track(model, robot, outcome, task);
                blocked = true;
                *flag = "table";
            }
            cube.blocked_ticks = if blocked { cube.blocked_ticks + 1 } else { 0 };
        });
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

/// Stage 6: trace rows.
pub fn stage_log(model: &Model, st: &mut BatchState) {
    let dt = model.cfg.dt();
    let tick = st.tick;
    (
        st.trace.par_iter_mut(),
        st.task.par_iter(),
        st.robot.par_iter(),
        st.cube.par_iter(),
        st.contact_flag.par_iter(),
        st.outcome.par_iter(),
    )
        .into_par_iter()
        .for_each(|(trace, task, robot, cube, flag, outcome)| {
            if task.done && outcome.is_some() && trace.last().is_some_and(|r| r.phase == "done") {
                return;
            }
            let goal = match task.steps.get(task.at) {
                Some(Step::Move { goal, .. }) => *goal,
                _ => robot.cmd,
            };
            let phase = if task.done {
                "done"
            } else if task.in_lag(tick) {
                "lag"
            } else {
                task.phase.name()
            };
            trace.push(TraceRow {
                tick,
                t_s: tick as f64 * dt,
                phase,
                q: robot.q,
                ee: robot.ee,
                goal,
                gripper_width_m: robot.width,
                cube: cube.pose.center.into(),
                cube_yaw: cube.pose.yaw,
                contact: flag,
            });
        });
}

/// Build the output of finished environment `i` (which ended before tick `end_tick`),
/// moving its trace, frames and clouds out of the batch.
fn take_output(model: &Model, st: &mut BatchState, i: usize, end_tick: u32) -> EpisodeOutput {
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
