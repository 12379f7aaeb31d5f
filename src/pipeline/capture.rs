//! Stage 1, capture: raycast, sensor model and pose proxy for every environment due a capture.

use rayon::prelude::*;

use crate::backend::{Backend, PfTask, RayJob, SenseJob, Sensor};
use crate::error::Result;
use crate::perception::pf::PfJob;
use crate::perception::proxy::{pose_proxy, Proxy};
use crate::pipeline::batch::BatchState;
use crate::pipeline::model::*;
use crate::pipeline::output::*;
use crate::pipeline::state::*;
use crate::pipeline::RunOptions;
use crate::retarget::{goals_at, Margins, Observation};
use crate::sim::camera::Roi;
use crate::sim::raycast::DepthFrame;
use crate::sim::rng::Stream;
use crate::sim::robot::{self as kinematics};
use crate::sim::scene::{build_scene, table_and_cube, CubePose, Scene};
use crate::sim::sensor::{CaptureKey, SensedFrame};

/// Environments captured per backend call: bounds the scenes, frames and sensed images held
/// at once (each environment's capture depends on nothing else, so the result is the same).
const CAPTURE_CHUNK: usize = 1024;

/// Stage 1: captures.
pub fn stage_capture(
    model: &Model,
    backend: &dyn Backend,
    st: &mut BatchState,
    opts: &RunOptions,
) -> Result<()> {
    let due = due_captures(model, st);
    for chunk in due.chunks(CAPTURE_CHUNK) {
        capture_chunk(model, backend, st, opts, chunk)?;
    }
    Ok(())
}

/// Capture, sense and store the captures `due` (environment, purpose) of this tick.
fn capture_chunk(
    model: &Model,
    backend: &dyn Backend,
    st: &mut BatchState,
    opts: &RunOptions,
    due: &[(usize, CapturePurpose)],
) -> Result<()> {
    let (scenes, captures) = capture_jobs(model, st, due);
    let sensed = sense_clouds(model, backend, &scenes, &captures)?;
    let full = if opts.dump_frames {
        Some(full_frames(model, backend, &scenes, &captures)?)
    } else {
        None
    };
    let cfg = &model.cfg;
    let proxies: Vec<_> = sensed
        .par_iter()
        .zip(due)
        .map(|(s, &(i, _))| {
            let p = pose_proxy(&s.cloud, cfg.scene.cube_edge_m, &cfg.perception);
            if cfg.perception.oracle {
                oracle_proxy(&st.cube[i].pose, cfg.scene.cube_edge_m, &p)
            } else {
                p
            }
        })
        .collect();
    let (mut pf_init, mut pf_update) = (Vec::new(), Vec::new());
    for (j, ((&(i, purpose), s), proxy)) in due.iter().zip(sensed).zip(proxies).enumerate() {
        // Kept until the retarget update: without the slack of its growth.
        let mut cloud = s.cloud;
        cloud.shrink_to_fit();
        let obs = Observation {
            tick: st.tick,
            capture_s: st.tick as f64 * cfg.dt(),
            arrival_s: st.tick as f64 * cfg.dt(),
            cloud,
            proxy,
            dropped: s.dropped,
        };
        st.perception[i]
            .points_per_capture
            .push(obs.cloud.len() as u32);
        if let Some(full) = &full {
            record_frame(st, i, purpose, &full[j], captures[j].roi, &obs);
        }
        match pf_request(model, st, i, purpose, &proxy) {
            Some(job) if purpose == CapturePurpose::Plan => pf_init.push(job),
            Some(job) => pf_update.push(job),
            None => {}
        }
        if purpose == CapturePurpose::Plan && proxy.valid {
            let g = goals_at(cfg, &proxy.center_v(), &Margins::nominal(cfg));
            st.task[i].start_plan(model, g, st.tick);
        }
        st.perception[i].store(purpose, obs);
    }
    // The particle filter sees every valid capture: initialise at the plan, update after.
    backend.pf_seed(&mut PfTask::of(&mut st.pf, &pf_init), Stream::PfInit, 3)?;
    backend.pf_update(&model.pf, &mut PfTask::of(&mut st.pf, &pf_update))?;
    Ok(())
}

/// The oracle's proxy: valid and centred on the true cube pose `cube` (world, m; edge `edge`),
/// with the dispersions and point count of the cloud's own proxy `measured` (σ = 0 where the
/// cloud gave none).
fn oracle_proxy(cube: &CubePose, edge: f64, measured: &Proxy) -> Proxy {
    let c = cube.center;
    let or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
    Proxy {
        valid: true,
        center: [c.x, c.y, c.z],
        top_z: c.z + edge / 2.0,
        n: measured.n,
        sigma_xy: or_zero(measured.sigma_xy),
        sigma_z: or_zero(measured.sigma_z),
    }
}

/// The environments due a capture this tick and why (the FSM decides; a task that never
/// found the cube ends here as `no_detection`).
fn due_captures(model: &Model, st: &mut BatchState) -> Vec<(usize, CapturePurpose)> {
    let tick = st.tick;
    (0..st.len())
        .filter_map(|i| {
            st.task[i]
                .due_capture(model, &st.needs[i], tick, &mut st.outcome[i])
                .map(|p| (i, p))
        })
        .collect()
}

/// One environment's capture: the pixels to render and the key of the sensor's random draws.
#[derive(Debug, Clone, Copy)]
struct Capture {
    /// A region that provably contains the cube.
    roi: Roi,
    key: CaptureKey,
}

/// The scene of every due environment (robot and gripper as they stand, the cube where it
/// is) and its capture: the cube's region of interest and the random key of the tick.
fn capture_jobs(
    model: &Model,
    st: &BatchState,
    due: &[(usize, CapturePurpose)],
) -> (Vec<Scene>, Vec<Capture>) {
    let cfg = &model.cfg;
    let scenes: Vec<_> = due
        .par_iter()
        .map(|&(i, _)| {
            if cfg.perception.oracle {
                return table_and_cube(cfg, &st.cube[i].pose);
            }
            let fk = kinematics::forward(&st.robot[i].q, &model.base);
            build_scene(cfg, &fk, st.robot[i].width, &st.cube[i].pose)
        })
        .collect();
    let captures = due
        .iter()
        .map(|&(i, _)| Capture {
            roi: model.camera.roi_of(
                &st.cube[i].pose.corners(cfg.scene.cube_edge_m),
                cfg.camera.roi_margin_px,
            ),
            key: CaptureKey {
                seed: st.spec[i].seed_base,
                episode: st.spec[i].seed,
                tick: st.tick,
            },
        })
        .collect();
    (scenes, captures)
}

/// The captures' clouds: each scene culled to its region, rendered there and sensed.
fn sense_clouds(
    model: &Model,
    backend: &dyn Backend,
    scenes: &[Scene],
    captures: &[Capture],
) -> Result<Vec<SensedFrame>> {
    let culled: Vec<Scene> = scenes
        .iter()
        .zip(captures)
        .map(|(s, c)| s.culled_to(&model.camera, &c.roi))
        .collect();
    let rays: Vec<RayJob<'_>> = culled
        .iter()
        .zip(captures)
        .map(|(scene, c)| RayJob { scene, roi: c.roi })
        .collect();
    let frames = backend.raycast(&model.cam, &rays)?;
    backend.sense_clouds(sensor(model), &sense_jobs(&frames, captures))
}

/// The same captures rendered and sensed over the full image, for `--dump-frames`.
fn full_frames(
    model: &Model,
    backend: &dyn Backend,
    scenes: &[Scene],
    captures: &[Capture],
) -> Result<Vec<SensedFrame>> {
    let roi = model.camera.full();
    let rays: Vec<RayJob<'_>> = scenes.iter().map(|scene| RayJob { scene, roi }).collect();
    let frames = backend.raycast(&model.cam, &rays)?;
    backend.sense(sensor(model), &sense_jobs(&frames, captures))
}

/// The model's camera and sensor.
fn sensor(model: &Model) -> Sensor<'_> {
    Sensor {
        cam: &model.cam,
        cfg: &model.cfg.sensor,
    }
}

/// Each rendered frame with the key of its capture.
fn sense_jobs<'a>(frames: &'a [DepthFrame], captures: &[Capture]) -> Vec<SenseJob<'a>> {
    frames
        .iter()
        .zip(captures)
        .map(|(frame, c)| SenseJob { frame, key: c.key })
        .collect()
}

/// Keep the full-resolution frame of environment `i`'s capture for `--dump-frames`.
fn record_frame(
    st: &mut BatchState,
    i: usize,
    purpose: CapturePurpose,
    full: &SensedFrame,
    roi: Roi,
    obs: &Observation,
) {
    let r = &st.robot[i];
    let index = st.frames[i].len();
    st.frames[i].push(FrameRecord {
        index,
        tick: obs.tick,
        purpose,
        full: full.clone(),
        roi,
        cloud: obs.cloud.clone(),
        proxy: obs.proxy,
        cube: st.cube[i].pose,
        q: r.q,
        gripper_width_m: r.width,
    });
}

/// The PF request of environment `i` for a valid plan or approach capture, if its mode keeps
/// a PF belief (the fresh capture is the retarget stage's).
fn pf_request(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    purpose: CapturePurpose,
    proxy: &Proxy,
) -> Option<PfJob> {
    if !proxy.valid || purpose == CapturePurpose::Fresh {
        return None;
    }
    st.pf_measurement(model, i, proxy)
}
