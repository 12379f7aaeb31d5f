//! Stage 1, capture: raycast, sensor model and pose proxy for every environment due a capture.

use rayon::prelude::*;

use crate::backend::{Backend, RayJob, SenseJob, Sensor};
use crate::error::Result;
use crate::perception::pf::PfJob;
use crate::perception::proxy::{pose_proxy, Proxy};
use crate::pipeline::batch::BatchState;
use crate::pipeline::frames::View;
use crate::pipeline::model::*;
use crate::pipeline::outcome::Outcome;
use crate::pipeline::output::*;
use crate::pipeline::state::*;
use crate::pipeline::RunOptions;
use crate::retarget::{goals_at, Margins, Observation};
use crate::sim::camera::Roi;
use crate::sim::raycast::DepthFrame;
use crate::sim::robot::{self as kinematics};
use crate::sim::scene::{build_scene, table_and_cube, CubePose, Scene};
use crate::sim::sensor::{CaptureKey, SensedFrame};
use crate::sim::stream::{StreamFrame, UpdatePolicy};

/// Environments captured per backend call: bounds the scenes, frames and sensed images held
/// at once (each environment's capture depends on nothing else, so the result is the same).
const CAPTURE_CHUNK: usize = 1024;

/// One capture to render this tick: the environment, why, what it shows, and for a stream
/// its frame.
#[derive(Debug, Clone, Copy)]
struct Due {
    i: usize,
    use_as: UseAs,
    view: View,
    frame: Option<StreamFrame>,
}

/// How a rendered capture is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum UseAs {
    /// As taken for this purpose.
    Purpose(CapturePurpose),
    /// A stream frame that arrived before the plan: the plan's if none is made when it is
    /// used, else an approach capture (for the modes that take them).
    PlanOrApproach,
    /// A fresh frame that arrived together with a newer one: the filter weighs it, the
    /// update takes the newer.
    WeighOnly,
}

/// The PF requests of a tick: initialisations, and updates in the order they are weighed
/// (an environment may have several: frames that arrive together are weighed in turn).
#[derive(Default)]
struct PfRequests {
    init: Vec<(usize, PfJob)>,
    update: Vec<(usize, PfJob)>,
}

impl PfRequests {
    /// Seed the initialisations, then weigh the updates in rounds: round r holds the r-th
    /// update of each environment, so an environment's updates keep their order.
    fn run(self, model: &Model, backend: &dyn Backend, st: &mut BatchState) -> Result<()> {
        st.pf_seed(model, backend, &self.init)?;
        let mut rounds: Vec<Vec<(usize, PfJob)>> = vec![Vec::new()];
        let mut seen: std::collections::HashMap<usize, usize> = Default::default();
        for (i, job) in self.update {
            let r = seen.entry(i).or_insert(0);
            if rounds.len() <= *r {
                rounds.push(Vec::new());
            }
            rounds[*r].push((i, job));
            *r += 1;
        }
        for jobs in rounds {
            st.pf_update(model, backend, &jobs)?;
        }
        Ok(())
    }
}

/// Stage 1: captures. On demand, the captures the FSM asks for are taken now; a stream keeps
/// the view of each frame it captures this tick, and renders the frames that arrive now and
/// that something consumes ([`stream_due`]). Captures are rendered in chunks and used in
/// order.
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

/// Render, sense and use the captures `due` of this tick, in order.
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
                oracle_proxy(&d.view.cube, cfg.scene.cube_edge_m, &p)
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
        let at_s = d.view.tick as f64 * cfg.dt();
        let obs = Observation {
            tick: d.view.tick,
            capture_s: d.frame.map_or(at_s, |f| f.capture_s),
            arrival_s: d.frame.and_then(|f| f.arrival_s).unwrap_or(at_s),
            cloud,
            proxy,
            dropped: s.dropped,
        };
        let Some(purpose) = resolve(st, d) else {
            continue;
        };
        if let Some(full) = &full {
            record_frame(st, d, purpose, &full[j], captures[j].roi, &obs);
        }
        if d.use_as == UseAs::WeighOnly {
            weigh_only(model, st, d.i, &obs, &mut pf);
        } else {
            take_capture(model, st, d.i, purpose, obs, &mut pf);
        }
    }
    // The particle filter sees every valid capture: initialise at the plan, update after.
    pf.run(model, backend, st)
}

/// The purpose rendered capture `d` serves now, `None` if nothing uses it (a frame that
/// arrived before the plan, after a frame that made the plan, for a mode without approach
/// captures).
fn resolve(st: &BatchState, d: &Due) -> Option<CapturePurpose> {
    match d.use_as {
        UseAs::Purpose(p) => Some(p),
        UseAs::WeighOnly => Some(CapturePurpose::Fresh),
        UseAs::PlanOrApproach if st.task[d.i].plan_tick.is_none() => Some(CapturePurpose::Plan),
        UseAs::PlanOrApproach => st.needs[d.i]
            .approach_captures
            .then_some(CapturePurpose::Approach),
    }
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
        Some(job) if purpose == CapturePurpose::Plan => pf.init.push((i, job)),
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

/// A fresh frame that arrived together with a newer one: the particle filter weighs it (if
/// its proxy is valid); the update takes the newer.
fn weigh_only(
    model: &Model,
    st: &mut BatchState,
    i: usize,
    obs: &Observation,
    pf: &mut PfRequests,
) {
    st.perception[i]
        .points_per_capture
        .push(obs.cloud.len() as u32);
    if obs.proxy.valid {
        if let Some(job) = st.pf_measurement(model, i, &obs.proxy, (obs.tick, obs.capture_s)) {
            pf.update.push((i, job));
        }
    }
}

/// The captures to render this tick, environment by environment (a task that never found
/// the cube ends here as `no_detection`).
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
                use_as: UseAs::Purpose(purpose),
                view: view_now(st, i),
                frame: None,
            });
        }
    }
    due
}

/// What environment `i` shows now.
fn view_now(st: &BatchState, i: usize) -> View {
    View {
        tick: st.tick,
        q: st.robot[i].q,
        width: st.robot[i].width,
        cube: st.cube[i].pose,
    }
}

/// Environment `i`'s stream this tick: keep the view of the frames captured now, deliver the
/// frames that arrive, and return those something consumes, to render: before the plan each
/// (the plan comes from the first valid one); before the trigger, for a mode that takes
/// approach captures, each; after it, while updates can come, the first kept frame (the
/// update of `once`, and every mode's fresh points) and under `every-frame` each (of several
/// arriving together, the newest is the update's, the filter weighs the others). A task
/// still without a plan `episode.initial_capture_ticks` after its first frame arrived ends
/// as `no_detection`.
fn stream_due(model: &Model, st: &mut BatchState, i: usize) -> Vec<Due> {
    let view = view_now(st, i);
    let task = &mut st.task[i];
    if task.done {
        return Vec::new();
    }
    let stream = st.stream[i].as_mut().expect("a stream environment");
    if let (None, Some(first)) = (task.plan_tick, stream.first_arrival_tick) {
        if view.tick >= first + model.cfg.episode.initial_capture_ticks {
            task.finish(&mut st.outcome[i], Outcome::NoDetection);
            return Vec::new();
        }
    }
    stream.capture(view, task.trigger_tick);
    let open = !task.updates_over && !task.closed_on_update();
    let every = st.spec[i].stream.updates == UpdatePolicy::EveryFrame;
    let mut due: Vec<Due> = Vec::new();
    for f in stream.deliver(view.tick) {
        let use_as = if task.plan_tick.is_none() {
            UseAs::PlanOrApproach
        } else if !f.after_trigger {
            if !st.needs[i].approach_captures {
                continue;
            }
            UseAs::Purpose(CapturePurpose::Approach)
        } else if open && (every || f.first_after_trigger) {
            UseAs::Purpose(CapturePurpose::Fresh)
        } else {
            continue;
        };
        due.push(Due {
            i,
            use_as,
            view: f.view,
            frame: Some(f.frame),
        });
    }
    let fresh = UseAs::Purpose(CapturePurpose::Fresh);
    if let Some(newest) = due.iter().rposition(|d| d.use_as == fresh) {
        for d in due[..newest].iter_mut().filter(|d| d.use_as == fresh) {
            d.use_as = UseAs::WeighOnly;
        }
    }
    due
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

/// One environment's capture: the pixels to render and the key of the sensor's random draws.
#[derive(Debug, Clone, Copy)]
struct Capture {
    /// A region that provably contains the cube.
    roi: Roi,
    key: CaptureKey,
}

/// The scene of every due capture (robot and gripper as they stood, the cube where it was,
/// in its view) and its capture: the cube's region of interest and the random key of the
/// view's tick.
fn capture_jobs(model: &Model, st: &BatchState, due: &[Due]) -> (Vec<Scene>, Vec<Capture>) {
    let cfg = &model.cfg;
    let scenes: Vec<_> = due
        .par_iter()
        .map(|Due { view: v, .. }| {
            if cfg.perception.oracle {
                return table_and_cube(cfg, &v.cube);
            }
            let fk = kinematics::forward(&v.q, &model.base);
            build_scene(cfg, &fk, v.width, &v.cube)
        })
        .collect();
    let captures = due
        .iter()
        .map(|&Due { i, view: v, .. }| Capture {
            roi: model.camera.roi_of(
                &v.cube.corners(cfg.scene.cube_edge_m),
                cfg.camera.roi_margin_px,
            ),
            key: CaptureKey {
                seed: st.spec[i].seed_base,
                episode: st.spec[i].seed,
                tick: v.tick,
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
    d: &Due,
    purpose: CapturePurpose,
    full: &SensedFrame,
    roi: Roi,
    obs: &Observation,
) {
    let v = &d.view;
    let index = st.frames[d.i].len();
    st.frames[d.i].push(FrameRecord {
        index,
        tick: obs.tick,
        purpose,
        full: full.clone(),
        roi,
        cloud: obs.cloud.clone(),
        proxy: obs.proxy,
        cube: v.cube,
        q: v.q,
        gripper_width_m: v.width,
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
    st.pf_measurement(model, i, &obs.proxy, (obs.tick, obs.capture_s))
}
