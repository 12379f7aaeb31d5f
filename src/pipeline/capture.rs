//! Stage 1, capture: raycast, sensor model and pose proxy for every environment due a capture.

use rayon::prelude::*;

use crate::backend::{Backend, PfTask, RayJob, SenseJob, Sensor};
use crate::error::Result;
use crate::perception::pf::PfJob;
use crate::perception::proxy::{pose_proxy, Proxy};
use crate::pipeline::batch::BatchState;
use crate::pipeline::frames::InFlight;
use crate::pipeline::outcome::Outcome;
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
use crate::sim::stream::UpdatePolicy;

/// Environments captured per backend call: bounds the scenes, frames and sensed images held
/// at once (each environment's capture depends on nothing else, so the result is the same).
const CAPTURE_CHUNK: usize = 1024;

/// One capture to render this tick: the environment, why, and for a stream the frame's
/// position in its queue.
#[derive(Debug, Clone, Copy)]
struct Due {
    i: usize,
    purpose: CapturePurpose,
    slot: Option<usize>,
}

/// The PF requests of a tick: initialisations, and updates in the order they are weighed
/// (an environment may have several: frames that arrive together are weighed in turn).
#[derive(Default)]
struct PfRequests {
    init: Vec<PfJob>,
    update: Vec<(usize, PfJob)>,
}

impl PfRequests {
    /// Seed the initialisations, then weigh the updates in rounds: round r holds the r-th
    /// update of each environment, so an environment's updates keep their order.
    fn run(self, model: &Model, backend: &dyn Backend, st: &mut BatchState) -> Result<()> {
        backend.pf_seed(&mut PfTask::of(&mut st.pf, &self.init), Stream::PfInit, 3)?;
        let mut rounds: Vec<Vec<PfJob>> = Vec::new();
        let mut seen: std::collections::HashMap<usize, usize> = Default::default();
        for (i, job) in self.update {
            let r = seen.entry(i).or_insert(0);
            if rounds.len() <= *r {
                rounds.push(Vec::new());
            }
            rounds[*r].push(job);
            *r += 1;
        }
        if rounds.is_empty() {
            rounds.push(Vec::new());
        }
        for jobs in rounds {
            backend.pf_update(&model.pf, &mut PfTask::of(&mut st.pf, &jobs))?;
        }
        Ok(())
    }
}

/// Stage 1: captures. On demand, the captures the FSM asks for are taken and used at once;
/// a stream captures its frames of this tick (rendering those something will consume) and
/// delivers those whose arrival has come.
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
    deliver_frames(model, backend, st)
}

/// Capture, sense and keep the captures `due` of this tick: on demand they are used at once,
/// a stream's frames join their queue.
fn capture_chunk(
    model: &Model,
    backend: &dyn Backend,
    st: &mut BatchState,
    opts: &RunOptions,
    due: &[Due],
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
        .map(|(s, d)| {
            let p = pose_proxy(&s.cloud, cfg.scene.cube_edge_m, &cfg.perception);
            if cfg.perception.oracle {
                oracle_proxy(&st.cube[d.i].pose, cfg.scene.cube_edge_m, &p)
            } else {
                p
            }
        })
        .collect();
    let mut pf = PfRequests::default();
    for (j, ((d, s), proxy)) in due.iter().zip(sensed).zip(proxies).enumerate() {
        // Kept until the retarget update: without the slack of its growth.
        let mut cloud = s.cloud;
        cloud.shrink_to_fit();
        let now_s = st.tick as f64 * cfg.dt();
        let mut obs = Observation {
            tick: st.tick,
            capture_s: now_s,
            arrival_s: now_s,
            cloud,
            proxy,
            dropped: s.dropped,
        };
        if let Some(full) = &full {
            record_frame(st, d.i, d.purpose, &full[j], captures[j].roi, &obs);
        }
        match (d.slot, st.stream[d.i].as_mut()) {
            (Some(slot), Some(stream)) => {
                let frame = stream.frame_at(slot);
                obs.capture_s = frame.capture_s;
                obs.arrival_s = frame.arrival_s.expect("a kept frame arrives");
                stream.attach(slot, obs);
            }
            _ => take_capture(model, st, d.i, d.purpose, obs, &mut pf),
        }
    }
    // The particle filter sees every valid capture: initialise at the plan, update after.
    pf.run(model, backend, st)
}

/// Use capture `obs` of environment `i`, taken for `purpose`: count its points, queue its PF
/// request, make the plan from a valid plan capture, keep it, and mark a fresh one due.
fn take_capture(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    purpose: CapturePurpose,
    obs: Observation,
    pf: &mut PfRequests,
) {
    st.perception[i]
        .points_per_capture
        .push(obs.cloud.len() as u32);
    match pf_request(model, st, i, purpose, &obs) {
        Some(job) if purpose == CapturePurpose::Plan => pf.init.push(job),
        Some(job) => pf.update.push((i, job)),
        None => {}
    }
    if purpose == CapturePurpose::Plan && obs.proxy.valid {
        let cfg = &model.cfg;
        let g = goals_at(cfg, &obs.proxy.center_v(), &Margins::nominal(cfg));
        st.task[i].start_plan(model, g, st.tick);
    }
    if purpose == CapturePurpose::Fresh {
        st.task[i].update_due = true;
    }
    st.perception[i].store(purpose, obs);
}

/// Deliver every stream's frames that arrive at the start of this tick, in capture order,
/// and use those something consumes ([`delivered_purpose`]); of the fresh frames arriving
/// together, the particle filter weighs each and the update takes the newest.
fn deliver_frames(model: &Model, backend: &dyn Backend, st: &mut BatchState) -> Result<()> {
    let tick = st.tick;
    let mut pf = PfRequests::default();
    for i in 0..st.len() {
        let Some(stream) = st.stream[i].as_mut() else {
            continue;
        };
        let arrived = stream.deliver(tick);
        let mut used: Vec<(CapturePurpose, Observation)> = Vec::new();
        for f in arrived {
            let Some(purpose) = delivered_purpose(st, i, &f) else {
                continue;
            };
            used.push((purpose, f.obs.expect("a frame something consumes was rendered")));
            if purpose == CapturePurpose::Plan {
                let (purpose, obs) = used.pop().expect("just pushed");
                take_capture(model, st, i, purpose, obs, &mut pf);
            }
        }
        let newest_fresh = used
            .iter()
            .rposition(|(p, _)| *p == CapturePurpose::Fresh);
        for (k, (purpose, obs)) in used.into_iter().enumerate() {
            if purpose == CapturePurpose::Fresh && Some(k) != newest_fresh {
                weigh_only(model, st, i, &obs, &mut pf);
            } else {
                take_capture(model, st, i, purpose, obs, &mut pf);
            }
        }
    }
    pf.run(model, backend, st)
}

/// A fresh frame that arrived together with a newer one: the particle filter weighs it (if
/// its proxy is valid); the update takes the newer.
fn weigh_only(model: &Model, st: &mut BatchState, i: usize, obs: &Observation, pf: &mut PfRequests) {
    st.perception[i]
        .points_per_capture
        .push(obs.cloud.len() as u32);
    if obs.proxy.valid {
        if let Some(job) = st.pf_measurement(model, i, &obs.proxy, obs.tick) {
            pf.update.push((i, job));
        }
    }
}

/// What delivered frame `f` of environment `i` is used as, `None` if nothing consumes it:
/// the plan capture until a plan is made, an approach capture if it was captured before the trigger (for modes that take them), a
/// fresh frame if captured after it — under `once` the first kept one, under `every-frame`
/// each, until the updates are over.
fn delivered_purpose(st: &BatchState, i: usize, f: &InFlight) -> Option<CapturePurpose> {
    let task = &st.task[i];
    if task.done || f.obs.is_none() {
        return None;
    }
    if task.plan_tick.is_none() {
        return Some(CapturePurpose::Plan);
    }
    if !f.after_trigger {
        return st.needs[i].approach_captures.then_some(CapturePurpose::Approach);
    }
    let open = !task.updates_over && !task.closed_on_update();
    let takes = match st.spec[i].stream.updates {
        UpdatePolicy::Once => f.first_after_trigger,
        UpdatePolicy::EveryFrame => true,
    };
    (open && takes).then_some(CapturePurpose::Fresh)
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
fn due_captures(model: &Model, st: &mut BatchState) -> Vec<Due> {
    let tick = st.tick;
    let mut due = Vec::new();
    for i in 0..st.len() {
        if st.stream[i].is_some() {
            due.extend(stream_due(model, st, i));
        } else if let Some(purpose) =
            st.task[i].due_capture(model, &st.needs[i], tick, &mut st.outcome[i])
        {
            due.push(Due {
                i,
                purpose,
                slot: None,
            });
        }
    }
    due
}

/// The frames of environment `i`'s stream captured this tick that something will consume,
/// to render now. Before the plan every frame may be the plan's; before the trigger, a mode
/// that takes approach captures consumes each; after it, the first kept frame is the update
/// of `once` (and gives every mode its fresh points), and under `every-frame` a retargeting
/// mode consumes each until its updates are over. A task still without a plan
/// `episode.initial_capture_ticks` after its first frame arrived ends as `no_detection`.
fn stream_due(model: &Model, st: &mut BatchState, i: usize) -> Vec<Due> {
    let tick = st.tick;
    let task = &mut st.task[i];
    if task.done {
        return Vec::new();
    }
    let stream = st.stream[i].as_mut().expect("a stream environment");
    if let (None, Some(first)) = (task.plan_tick, stream.first_arrival_tick) {
        if tick >= first + model.cfg.episode.initial_capture_ticks {
            task.finish(&mut st.outcome[i], Outcome::NoDetection);
            return Vec::new();
        }
    }
    let (needs, policy) = (&st.needs[i], st.spec[i].stream.updates);
    let open = !task.updates_over && !task.closed_on_update();
    let planned = task.plan_tick.is_some();
    let slots = stream.capture(tick, task.trigger_tick, |after, first| {
        if !planned {
            Some(CapturePurpose::Plan)
        } else if !after {
            needs.approach_captures.then_some(CapturePurpose::Approach)
        } else {
            let each = policy == UpdatePolicy::EveryFrame && needs.retargets && open;
            (first || each).then_some(CapturePurpose::Fresh)
        }
    });
    slots
        .into_iter()
        .map(|slot| Due {
            i,
            purpose: stream.purpose_at(slot),
            slot: Some(slot),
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
fn capture_jobs(model: &Model, st: &BatchState, due: &[Due]) -> (Vec<Scene>, Vec<Capture>) {
    let cfg = &model.cfg;
    let scenes: Vec<_> = due
        .par_iter()
        .map(|&Due { i, .. }| {
            if cfg.perception.oracle {
                return table_and_cube(cfg, &st.cube[i].pose);
            }
            let fk = kinematics::forward(&st.robot[i].q, &model.base);
            build_scene(cfg, &fk, st.robot[i].width, &st.cube[i].pose)
        })
        .collect();
    let captures = due
        .iter()
        .map(|&Due { i, .. }| Capture {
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
    obs: &Observation,
) -> Option<PfJob> {
    if !obs.proxy.valid || purpose == CapturePurpose::Fresh {
        return None;
    }
    st.pf_measurement(model, i, &obs.proxy, obs.tick)
}
