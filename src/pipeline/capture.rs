//! Stage 1, capture: raycast, sensor model and pose proxy for every environment due a capture.

use crate::pipeline::RunOptions;
use rayon::prelude::*;

use crate::backend::{Backend, CaptureJob};
use crate::error::Result;
use crate::perception::pf::PfJob;
use crate::perception::proxy::pose_proxy;
use crate::pipeline::fsm::*;
use crate::pipeline::model::*;
use crate::pipeline::outcome::Outcome;
use crate::pipeline::output::*;
use crate::pipeline::state::*;
use crate::retarget::{goals_at, Margins, Mode, Observation};
use crate::sim::rng::Stream;
use crate::sim::robot::{self as kinematics};
use crate::sim::scene::build_scene;
use crate::sim::sensor::CaptureKey;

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
pub(crate) fn pf_job(
    model: &Model,
    spec: &EpisodeSpec,
    offset: u32,
    tick: u32,
    dt: f32,
    proxy: &crate::perception::proxy::Proxy,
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
