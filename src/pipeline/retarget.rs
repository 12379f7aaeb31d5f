//! Stage 2, retarget: the one update after the lag, wrapped in the guard and the two-stage
//! decision; ICP and PF run batched over every environment retargeting this tick.

use crate::pipeline::capture::pf_job;
use std::time::Instant;

use crate::backend::Backend;
use crate::error::Result;
use crate::perception::icp::{register_batch, IcpParams, IcpProblem, IcpResult};
use crate::perception::pf::PfJob;
use crate::pipeline::fsm::*;
use crate::pipeline::model::*;
use crate::pipeline::output::*;
use crate::pipeline::state::*;
use crate::retarget::{
    guard, two_stage_decision, GuardVerdict, Mode, Observation, PfReport, RetargetInput,
};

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
