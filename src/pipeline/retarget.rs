//! Stage 2, retarget: an update from a fresh capture (on demand, the one after the lag; for
//! a stream, the frame the update policy takes), wrapped in the guard and the two-stage
//! decision; ICP and PF run batched over every environment retargeting this tick.

use std::time::Instant;

use crate::backend::Backend;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::perception::icp::{register_batch, IcpParams, IcpProblem, IcpResult};
use crate::perception::pf::PfJob;
use crate::perception::pf_cv::velocity_belief;
use crate::pipeline::batch::BatchState;
use crate::pipeline::fsm::Phase;
use crate::pipeline::model::*;
use crate::pipeline::output::*;
use crate::pipeline::state::PerceptionState;
use crate::retarget::{
    guard, two_stage_decision, Goals, GuardVerdict, Margins, Mode, Observation, PfReport, Reaim,
    RetargetInput, RetargetOutput,
};
use crate::sim::stream::UpdatePolicy;

/// What the batched parts of the stage produced for the environments retargeting this tick
/// (indexed like `due`), and their wall time per environment (ms).
struct Batched {
    verdict: Vec<GuardVerdict>,
    /// The guard accepted, the cube is not held, the mode retargets and has goals to replace.
    apply: Vec<bool>,
    icp: Vec<Option<IcpResult>>,
    pf: Vec<Option<PfReport>>,
    guard_ms: f64,
    icp_ms: f64,
    pf_ms: f64,
}

/// Stage 2: the retarget updates due this tick, wrapped in the guard and the two-stage
/// decision. The heavy parts run batched over every environment retargeting this tick: ICP
/// registrations share one nearest-neighbour call per iteration, PF updates share the PF
/// stages.
pub fn stage_retarget(model: &Model, backend: &dyn Backend, st: &mut BatchState) -> Result<()> {
    let due: Vec<usize> = (0..st.len())
        .filter(|&i| st.task[i].retarget_due())
        .collect();
    if due.is_empty() {
        return Ok(());
    }
    for &i in &due {
        st.task[i].update_due = false;
    }
    let t = Instant::now();
    let (verdict, apply) = guard_verdicts(model, st, &due);
    let guard_ms = t.elapsed().as_secs_f64() * 1e3 / due.len() as f64;
    let (icp, icp_ms) = batched_icp(model, backend, st, &due, &apply)?;
    let (pf, pf_ms) = batched_pf(model, backend, st, &due, &apply)?;
    let batched = Batched {
        verdict,
        apply,
        icp,
        pf,
        guard_ms,
        icp_ms,
        pf_ms,
    };
    let mut proposals = propose(model, st, &due, &batched)?;
    for (k, &i) in due.iter().enumerate() {
        apply_goals(model, st, i, k, &batched, proposals[k].take())?;
        let per = &mut st.perception[i];
        if st.task[i].updates_over {
            // No update can come: nothing reads the clouds again.
            per.release_clouds();
        } else if let Some(fresh) = &mut per.fresh {
            // The next frame's update registers the stale cloud onto that frame.
            fresh.cloud = Vec::new();
        }
    }
    Ok(())
}

/// A retargeter's answer for one due environment, and its share of the call's wall time (ms).
struct Proposal {
    output: Option<RetargetOutput>,
    ms: f64,
}

/// Ask each mode's retargeter once for all its applied updates of this tick (modes in the
/// order of their first due environment), with the states of the episodes it is asked for;
/// the answers indexed like `due`.
fn propose(
    model: &Model,
    st: &mut BatchState,
    due: &[usize],
    b: &Batched,
) -> Result<Vec<Option<Proposal>>> {
    let cfg = &model.cfg;
    let mut proposals: Vec<Option<Proposal>> = (0..due.len()).map(|_| None).collect();
    let mut modes: Vec<&Mode> = Vec::new();
    for k in (0..due.len()).filter(|&k| b.apply[k]) {
        if !modes.contains(&&st.spec[due[k]].mode) {
            modes.push(&st.spec[due[k]].mode);
        }
    }
    for mode in modes {
        let ks: Vec<usize> = (0..due.len())
            .filter(|&k| b.apply[k] && st.spec[due[k]].mode == *mode)
            .collect();
        // The states move out of the batch for the call (the inputs borrow the rest of it).
        let mut states: Vec<crate::retarget::EpisodeState> = ks
            .iter()
            .map(|&k| std::mem::replace(&mut st.retarget_state[due[k]], Box::new(())))
            .collect();
        let inputs: Vec<RetargetInput<'_>> =
            ks.iter().map(|&k| input(cfg, st, due[k], k, b)).collect();
        let t = Instant::now();
        let answer = model.retargeter(mode)?.retarget_batch(
            cfg,
            &inputs,
            &mut states.iter_mut().collect::<Vec<_>>(),
        );
        let ms = t.elapsed().as_secs_f64() * 1e3 / ks.len() as f64;
        for (&k, state) in ks.iter().zip(states) {
            st.retarget_state[due[k]] = state;
        }
        let specs = || ks.iter().map(|&k| &st.spec[due[k]]);
        let outputs = answer.map_err(|message| retargeter_failed(mode, specs(), message))?;
        if outputs.len() != ks.len() {
            let message = format!(
                "it answered {} environments of the {} it was asked for",
                outputs.len(),
                ks.len()
            );
            return Err(retargeter_failed(mode, specs(), message));
        }
        for (&k, output) in ks.iter().zip(outputs) {
            proposals[k] = Some(Proposal { output, ms });
        }
    }
    Ok(proposals)
}

/// What the retargeter of due environment `i` (the `k`-th due, an applied update) gets.
fn input<'a>(
    cfg: &Config,
    st: &'a BatchState,
    i: usize,
    k: usize,
    b: &'a Batched,
) -> RetargetInput<'a> {
    let per = &st.perception[i];
    RetargetInput {
        episode: &st.spec[i],
        update_index: st.task[i].retarget_calls,
        now_s: st.tick as f64 * cfg.dt(),
        stale: per
            .stale
            .as_ref()
            .expect("applied updates have a stale capture"),
        fresh: per
            .fresh
            .as_ref()
            .expect("the guard accepted a fresh capture"),
        trusted: per
            .trusted
            .as_ref()
            .expect("the guard had a trusted reference"),
        current: st.task[i]
            .goals
            .as_ref()
            .expect("applied updates have goals"),
        stale_goals: st.task[i]
            .stale_goals
            .as_ref()
            .expect("updates come after the trigger"),
        nominal: Margins::nominal(cfg),
        ee: st.robot[i].ee,
        icp: b.icp[k].as_ref(),
        belief: b.pf[k].as_ref(),
    }
}

/// The guard's verdict on each due environment's fresh capture, and whether its update goes
/// ahead.
fn guard_verdicts(
    model: &Model,
    st: &mut BatchState,
    due: &[usize],
) -> (Vec<GuardVerdict>, Vec<bool>) {
    let mut verdict = vec![GuardVerdict::NoValidProxy; due.len()];
    let mut apply = vec![false; due.len()];
    for (k, &i) in due.iter().enumerate() {
        let per = &st.perception[i];
        if let (Some(fresh), Some(trusted)) = (&per.fresh, &per.trusted) {
            verdict[k] = guard(&model.cfg, &fresh.proxy, trusted);
        }
        apply[k] = verdict[k] == GuardVerdict::Accepted
            && !st.cube[i].held
            && st.needs[i].retargets
            && per.stale.is_some()
            && st.task[i].goals.is_some();
    }
    (verdict, apply)
}

/// Batched ICP of the stale cloud onto the fresh one, for the applied updates whose mode needs
/// the registration; results indexed like `due`, and the wall time per registration (ms).
fn batched_icp(
    model: &Model,
    backend: &dyn Backend,
    st: &BatchState,
    due: &[usize],
    apply: &[bool],
) -> Result<(Vec<Option<IcpResult>>, f64)> {
    let t = Instant::now();
    let cfg = &model.cfg;
    let icp_k: Vec<usize> = (0..due.len())
        .filter(|&k| apply[k] && st.needs[due[k]].icp_registration)
        .collect();
    let params = IcpParams::from_config(&cfg.icp);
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
    Ok((
        icp,
        t.elapsed().as_secs_f64() * 1e3 / icp_k.len().max(1) as f64,
    ))
}

/// Batched PF update with the fresh capture, for the applied updates whose mode keeps a PF
/// belief; the beliefs indexed like `due`, and the wall time per update (ms).
fn batched_pf(
    model: &Model,
    backend: &dyn Backend,
    st: &mut BatchState,
    due: &[usize],
    apply: &[bool],
) -> Result<(Vec<Option<PfReport>>, f64)> {
    let t = Instant::now();
    let pf_k: Vec<usize> = (0..due.len())
        .filter(|&k| apply[k] && st.pf_offset[due[k]].is_some())
        .collect();
    let jobs: Vec<(usize, PfJob)> = pf_k
        .iter()
        .map(|&k| {
            let i = due[k];
            let fresh = st.perception[i]
                .fresh
                .as_ref()
                .expect("guard accepted a fresh capture");
            let (proxy, at) = (fresh.proxy, (fresh.tick, fresh.capture_s));
            (
                i,
                st.pf_measurement(model, i, &proxy, at).expect("filtered"),
            )
        })
        .collect();
    let steps = st.pf_update(model, backend, &jobs)?;
    let mut pf: Vec<Option<PfReport>> = vec![None; due.len()];
    for ((&k, (i, job)), step) in pf_k.iter().zip(&jobs).zip(steps) {
        let belief = st.pf.belief(job.offset as usize);
        pf[k] = Some(PfReport {
            belief,
            step,
            particles: st.pf.n as u32,
            velocity: st.needs[*i]
                .pf_velocity
                .then(|| velocity_belief(&st.pf, job.offset as usize, &belief.mean)),
            lead_s: None,
        });
    }
    Ok((
        pf,
        t.elapsed().as_secs_f64() * 1e3 / pf_k.len().max(1) as f64,
    ))
}

/// Environment `i` (the `k`-th due): take its retargeter's proposal if the update went ahead,
/// replan ([`replan`]), keep the report (the first update's, replaced by the first whose
/// goals took; the compute time summed over the episode's updates) and end the lag as the
/// update policy says. Goals with a NaN or an infinity are an error naming the mode and the
/// episode.
fn apply_goals(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    k: usize,
    b: &Batched,
    proposal: Option<Proposal>,
) -> Result<()> {
    let t = Instant::now();
    let (task, per, spec) = (&st.task[i], &st.perception[i], &st.spec[i]);
    let mut r = report_before(spec, st.tick, b.verdict[k], per, task.goals);
    let first_goals = task.updates_applied == 0;
    let mut shared = b.guard_ms;
    if st.cube[i].held {
        r.skipped = Some(SkipReason::GraspedDuringLag);
    } else if !st.needs[i].retargets {
        r.skipped = Some(SkipReason::KeepsStaleGoals(spec.mode.clone()));
    } else if !b.apply[k] {
        if first_goals {
            st.events[i].guard_rejected = true;
        }
        r.skipped = Some(SkipReason::GuardDiscarded);
    } else {
        let proposal = proposal.expect("every applied update has a proposal");
        shared += proposal.ms
            + if b.icp[k].is_some() { b.icp_ms } else { 0.0 }
            + if b.pf[k].is_some() { b.pf_ms } else { 0.0 };
        st.task[i].retarget_calls += 1;
        match proposal.output {
            Some(out) => {
                out.check()
                    .map_err(|message| unusable_goals(spec, message))?;
                replan(model, st, i, &out, &mut r);
            }
            None => r.skipped = Some(SkipReason::NoProposal),
        }
    }
    r.compute_ms = t.elapsed().as_secs_f64() * 1e3 + shared;
    end_update(st, i, r, first_goals);
    Ok(())
}

/// Environment `i`'s new goals `out`: on its first update whose goals take, two-stage or
/// direct from where the hand is (the paper's update); under `every-frame`, a later update
/// during an UP→XY→DOWN sequence moves the sequence's remaining waypoints, and on a direct
/// descent turns two-stage when the correction meets the two-stage rule (else the descent
/// goes on to the new grasp). Fills `r`'s goals and decision.
fn replan(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    out: &RetargetOutput,
    r: &mut RetargetReport,
) {
    let cfg = &model.cfg;
    let (task, robot) = (&mut st.task[i], &st.robot[i]);
    let current = task.goals.expect("applied updates have goals");
    let reaim = Reaim {
        ee: &robot.ee,
        width: robot.width,
        old: &current,
        new: &out.goals,
        estimate: &out.estimate,
    };
    let later = task.updates_applied > 0;
    // `None`: a later update kept the UP→XY→DOWN sequence in force, deciding nothing.
    let reason = if later && task.in_two_stage() {
        task.move_two_stage(model, out.goals);
        None
    } else {
        let reason = two_stage_decision(cfg, &reaim);
        let open =
            robot.width_target >= cfg.gripper.max_width_m && robot.width >= robot.width_target;
        if later && !reason.fires() && open && task.phase == Phase::Descend {
            task.move_descent(model, out.goals);
        } else {
            task.replan(model, &robot.ee, out.goals, reason.fires());
        }
        Some(reason)
    };
    task.updates_applied += 1;
    task.first_update_tick.get_or_insert(st.tick);
    if st.spec[i].stream.updates == UpdatePolicy::EveryFrame {
        // The goals in force now come from this frame: the guard trusts it.
        let per = &mut st.perception[i];
        per.trusted = per.fresh.as_ref().map(|o| o.proxy);
    }
    r.goals_after = Some(out.goals);
    r.estimate = Some(out.estimate);
    r.margins = Some(out.margins);
    r.two_stage = reason;
    r.detail = Some(out.detail.clone());
}

/// Keep update report `r` of environment `i` (`first_goals`: no update's goals had taken
/// before it) and end the lag: on demand and under `once` the one update is made; under
/// `every-frame` the lag ends when goals take, and updates end when the cube is held or the
/// mode never retargets.
fn end_update(st: &mut BatchState, i: usize, r: RetargetReport, first_goals: bool) {
    let took = r.goals_after.is_some();
    let task = &mut st.task[i];
    let once = st.spec[i].stream.updates == UpdatePolicy::Once;
    let final_skip = matches!(
        r.skipped,
        Some(SkipReason::GraspedDuringLag | SkipReason::KeepsStaleGoals(_))
    );
    if once || final_skip {
        task.retargeted = true;
        task.updates_over = true;
    } else if took {
        task.retargeted = true;
    }
    let slot = &mut st.report[i];
    match slot {
        Some(old) if !(took && first_goals) => {
            old.compute_ms += r.compute_ms;
            if r.two_stage.is_some_and(|x| x.fires()) && !old.two_stage.is_some_and(|x| x.fires()) {
                old.two_stage = r.two_stage;
            }
        }
        _ => {
            let before = slot.as_ref().map_or(0.0, |o| o.compute_ms);
            *slot = Some(RetargetReport {
                compute_ms: r.compute_ms + before,
                ..r
            });
        }
    }
}

/// The report of an update before the retargeter runs: what it starts from.
fn report_before(
    spec: &EpisodeSpec,
    tick: u32,
    verdict: GuardVerdict,
    per: &PerceptionState,
    goals: Option<Goals>,
) -> RetargetReport {
    RetargetReport {
        mode: spec.mode.clone(),
        tick,
        guard: verdict,
        skipped: None,
        stale_proxy: per.stale.as_ref().map(|o| o.proxy),
        fresh_proxy: per.fresh.as_ref().map(|o| o.proxy),
        goals_before: goals,
        goals_after: None,
        estimate: None,
        margins: None,
        two_stage: None,
        detail: None,
        compute_ms: 0.0,
    }
}

/// The error for goals a retargeter proposed that cannot be executed, naming the episode.
fn unusable_goals(spec: &EpisodeSpec, message: String) -> Error {
    Error::BadGoals {
        mode: spec.mode.to_string(),
        episode: episode_text(spec),
        message,
    }
}

/// The error for a batch retargeter that failed, naming the episodes it was asked for (the
/// first four, and how many more).
fn retargeter_failed<'a>(
    mode: &Mode,
    specs: impl ExactSizeIterator<Item = &'a EpisodeSpec>,
    message: String,
) -> Error {
    let n = specs.len();
    let mut episodes: Vec<String> = specs.take(4).map(episode_text).collect();
    if n > 4 {
        episodes.push(format!("and {} more in the same call", n - 4));
    }
    Error::RetargeterFailed {
        mode: mode.to_string(),
        episodes: episodes.join("; "),
        message,
    }
}

/// An episode as error messages name it.
fn episode_text(spec: &EpisodeSpec) -> String {
    format!(
        "shift_cm={} lag_ms={} seed={} (seed base {})",
        shift_cm_of(spec.shift_m),
        spec.lag_ms,
        spec.seed,
        spec.seed_base
    )
}
