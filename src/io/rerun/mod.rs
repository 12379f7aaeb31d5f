//! A Rerun recording (`.rrd`) of one episode (feature `rerun`): world frame, metres, on the
//! timelines `tick` (control ticks) and `sim_time` (simulated seconds), and `capture` (the
//! capture's index) for the captures.
//!
//! Entities: `world/table`; per tick the scene as it moves (`world/scene/cube`, `…/hand`,
//! `…/fingers` as boxes, `…/arm` as capsules), the EE (`world/ee`), its path as a growing
//! line strip (`world/ee_path`), the active waypoint (`world/goal`); the goals in force and
//! each update's before/after goals (`world/goals/{in_force,before,after}`, pre, grasp,
//! post); per capture the camera's depth image and segmentation (`world/camera/depth`,
//! `world/camera/segmentation`, under the pinhole `world/camera`), the segmented cloud
//! (`world/captures/cloud`), the pose proxy and its clipped box (`world/captures/proxy`,
//! `world/captures/proxy_box`); at the update the stale cloud (`world/retarget/stale_cloud`)
//! and, for `icp`, that cloud carried through the found transform
//! (`world/retarget/stale_cloud_icp`); for a filter mode the particles before and after each
//! seeding or update, coloured by weight (`world/pf/particles/{before,after}`), and the
//! belief mean (`world/pf/belief_mean`); scalars (`scalars/ee_to_goal_m`,
//! `scalars/gripper_width_m`, `scalars/cube_displacement_m`, `scalars/contact`); and the
//! events (trigger, teleport, lag window, phases, captures and deliveries, the update, the
//! outcome) as text log entries of `events` at their ticks.

mod capture;
mod events;
pub mod tap;

use std::path::Path;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rerun::RecordingStream;

use crate::error::{Error, Result};
use crate::pipeline::{EpisodeOutput, Model, TraceRow};
use crate::sim::scene::{build_scene, kind, CubePose, Label, Prim};

pub use tap::{ParticleStep, ParticleTap, Particles};

/// The application id recordings carry.
const APP_ID: &str = "ulag";
/// The EE path is logged every this many ticks (and at the last).
const PATH_EVERY: usize = 10;

/// A Rerun error on the recording at `path`.
fn rerun_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::encode(path, format!("Rerun recording: {e}"))
}

/// Write the recording of the episode `out` (run with `model`; `particles`, the steps a
/// [`ParticleTap`] kept of it) to `path`, atomically: whole, or (on an error) not at all.
/// `out` needs its trace and frames ([`crate::pipeline::RunOptions`] `trace` and
/// `dump_frames`).
pub fn write_recording(
    model: &Model,
    path: &Path,
    out: &EpisodeOutput,
    particles: &[ParticleStep],
) -> Result<()> {
    let tmp = super::temporary_path(path);
    let rec = rerun::RecordingStreamBuilder::new(APP_ID)
        .save(&tmp)
        .map_err(|e| rerun_error(path, e))?;
    let logged = Log { rec: &rec, path }.episode(model, out, particles);
    let flushed = rec.flush_blocking().map_err(|e| rerun_error(path, e));
    drop(rec);
    if let Err(e) = logged.and(flushed) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// A recording being written, and its file (for messages).
struct Log<'a> {
    rec: &'a RecordingStream,
    path: &'a Path,
}

impl Log<'_> {
    fn log(&self, entity: &str, what: &impl rerun::AsComponents) -> Result<()> {
        self.rec
            .log(entity, what)
            .map_err(|e| rerun_error(self.path, e))
    }

    fn log_static(&self, entity: &str, what: &impl rerun::AsComponents) -> Result<()> {
        self.rec
            .log_static(entity, what)
            .map_err(|e| rerun_error(self.path, e))
    }

    /// Set the time to control tick `tick` (`dt` s each).
    fn at_tick(&self, tick: u32, dt: f64) {
        self.rec.set_time_sequence("tick", tick as i64);
        self.rec.set_duration_secs("sim_time", tick as f64 * dt);
    }

    /// A text log entry of `events` at the current time.
    fn event(&self, text: &str, level: &str) -> Result<()> {
        self.log("events", &rerun::TextLog::new(text).with_level(level))
    }

    fn episode(
        &self,
        model: &Model,
        out: &EpisodeOutput,
        particles: &[ParticleStep],
    ) -> Result<()> {
        self.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let t = model.cfg.scene.table_half_extent_m as f32;
        self.log_static(
            "world/table",
            &rerun::Boxes3D::from_centers_and_half_sizes([[0.0, 0.0, -0.01]], [[t, t, 0.01]])
                .with_colors([rerun::Rgba32::from_rgb(150, 120, 90)]),
        )?;
        self.camera(model)?;
        self.ticks(model, &out.trace)?;
        self.events(model, out)?;
        self.captures(model, out)?;
        self.retarget(model, out)?;
        self.particles(model, particles)
    }

    /// The per-tick state: scene, EE, its path, the waypoint and the scalars.
    fn ticks(&self, model: &Model, trace: &[TraceRow]) -> Result<()> {
        let dt = model.cfg.dt();
        let start = trace.first().map(|r| Vector3::from(r.cube));
        let mut path: Vec<[f32; 3]> = Vec::with_capacity(trace.len());
        for (i, r) in trace.iter().enumerate() {
            self.at_tick(r.tick, dt);
            self.scene(model, r)?;
            path.push(f32s(r.ee));
            if i % PATH_EVERY == 0 || i + 1 == trace.len() {
                self.log("world/ee_path", &rerun::LineStrips3D::new([path.clone()]))?;
            }
            self.log(
                "world/ee",
                &rerun::Points3D::new([f32s(r.ee)]).with_radii([0.004]),
            )?;
            self.log(
                "world/goal",
                &rerun::Points3D::new([f32s(r.goal)])
                    .with_radii([0.004])
                    .with_colors([rerun::Rgba32::from_rgb(255, 200, 0)]),
            )?;
            let ee_err = (Vector3::from(r.ee) - Vector3::from(r.goal)).norm();
            let moved = start.map_or(0.0, |s| (Vector3::from(r.cube) - s).norm());
            for (name, v) in [
                ("ee_to_goal_m", ee_err),
                ("gripper_width_m", r.gripper_width_m),
                ("cube_displacement_m", moved),
                ("contact", contact_level(&r.contact)),
            ] {
                self.log(&format!("scalars/{name}"), &rerun::Scalars::single(v))?;
            }
        }
        Ok(())
    }

    /// The table-top scene of one trace row: the cube, the hand and fingers (boxes) and the
    /// arm links (capsules), as the raycaster renders them.
    fn scene(&self, model: &Model, r: &TraceRow) -> Result<()> {
        let fk = crate::sim::robot::forward(&r.q, &model.base);
        let cube = CubePose {
            center: Vector3::from(r.cube),
            yaw: r.cube_yaw,
        };
        let scene = build_scene(&model.cfg, &fk, r.gripper_width_m, &cube);
        let prims = &scene.prims[..scene.count as usize];
        for (entity, label, rgb) in [
            ("world/scene/cube", Label::Cube, [220, 60, 60]),
            ("world/scene/hand", Label::Hand, [90, 90, 110]),
            ("world/scene/fingers", Label::Finger, [60, 60, 70]),
        ] {
            let boxes: Vec<&Prim> = prims
                .iter()
                .filter(|p| p.label == label as u32 && p.kind == kind::BOX)
                .collect();
            self.log(entity, &boxes_of(&boxes, rgb))?;
        }
        let arm: Vec<&Prim> = prims.iter().filter(|p| p.kind != kind::BOX).collect();
        self.log("world/scene/arm", &capsules_of(&arm))
    }
}

/// A point as Rerun takes it.
fn f32s(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// A contact state as a number: its place in [`CONTACT_NAMES`] (0 none, 1 held, 2 top,
/// 3 push, 4 grasp, 5 pads, 6 table).
fn contact_level(c: &crate::pipeline::ContactFlag) -> f64 {
    CONTACT_NAMES
        .iter()
        .position(|n| *n == c.name())
        .map_or(-1.0, |i| i as f64)
}

/// The contact states in the order [`contact_level`] numbers them.
const CONTACT_NAMES: [&str; 7] = ["none", "held", "top", "push", "grasp", "pads", "table"];

/// A rotation as Rerun's quaternion.
fn quaternion(rot: &Matrix3<f64>) -> rerun::Quaternion {
    let q = UnitQuaternion::from_matrix(rot);
    rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

/// Oriented boxes of scene primitives.
fn boxes_of(prims: &[&Prim], rgb: [u8; 3]) -> rerun::Boxes3D {
    let rot = |p: &Prim| {
        let c = |a: [f32; 3]| Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
        Matrix3::from_columns(&[c(p.axis_x), c(p.axis_y), c(p.axis_z)])
    };
    rerun::Boxes3D::from_centers_and_half_sizes(
        prims.iter().map(|p| p.center),
        prims.iter().map(|p| p.half),
    )
    .with_quaternions(prims.iter().map(|p| quaternion(&rot(p))))
    .with_colors([rerun::Rgba32::from_rgb(rgb[0], rgb[1], rgb[2])])
}

/// Capsules of scene primitives (capsules and cylinders), each from its start along
/// `axis_z`: Rerun's capsules run along their local +z from the origin.
fn capsules_of(prims: &[&Prim]) -> rerun::Capsules3D {
    let axis = |p: &Prim| Vector3::new(p.axis_z[0] as f64, p.axis_z[1] as f64, p.axis_z[2] as f64);
    let start = |p: &Prim| {
        let c = Vector3::new(p.center[0] as f64, p.center[1] as f64, p.center[2] as f64);
        let s = c - axis(p) * p.half[2] as f64;
        [s.x as f32, s.y as f32, s.z as f32]
    };
    let turn = |p: &Prim| {
        let q = UnitQuaternion::rotation_between(&Vector3::z(), &axis(p)).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
    };
    rerun::Capsules3D::from_lengths_and_radii(
        prims.iter().map(|p| 2.0 * p.half[2]),
        prims.iter().map(|p| p.radius),
    )
    .with_translations(prims.iter().map(|p| start(p)))
    .with_quaternions(prims.iter().map(|p| turn(p)))
    .with_colors([rerun::Rgba32::from_rgb(200, 200, 210)])
}
