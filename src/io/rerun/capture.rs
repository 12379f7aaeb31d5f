//! The parts of a recording that come from the episode's captures, its retarget update, its
//! particle filter and its events (see the parent module for the entities).

use nalgebra::{Matrix4, Vector4};

use super::{f32s, quaternion, Log, ParticleStep, Particles};
use crate::error::Result;
use crate::perception::proxy::percentile_sorted;
use crate::pipeline::{CapturePurpose, EpisodeOutput, FrameRecord, Model};
use crate::retarget::{Goals, RetargetDetail};

/// The segmentation classes (the labels of [`crate::sim::scene::Label`]) and their colours.
const CLASSES: [(u16, &str, [u8; 3]); 6] = [
    (0, "background", [0, 0, 0]),
    (1, "table", [150, 120, 90]),
    (2, "cube", [220, 60, 60]),
    (3, "hand", [90, 90, 110]),
    (4, "finger", [60, 60, 70]),
    (5, "arm", [200, 200, 210]),
];

impl Log<'_> {
    /// The camera: its pose in the world and its pinhole (intrinsics, px), and the
    /// segmentation classes.
    pub(super) fn camera(&self, model: &Model) -> Result<()> {
        let c = &model.camera;
        let pose = &c.world_from_camera;
        self.log_static(
            "world/camera",
            &rerun::Transform3D::from_translation_rotation(
                f32s(pose.pos.into()),
                quaternion(&pose.rot),
            ),
        )?;
        self.log_static(
            "world/camera",
            &rerun::Pinhole::new([
                [c.fx as f32, 0.0, 0.0],
                [0.0, c.fy as f32, 0.0],
                [c.cx as f32, c.cy as f32, 1.0],
            ])
            .with_resolution([c.width as f32, c.height as f32])
            .with_image_plane_distance(0.2),
        )?;
        let classes =
            CLASSES.map(|(id, name, [r, g, b])| (id, name, rerun::Rgba32::from_rgb(r, g, b)));
        self.log_static("world/camera", &rerun::AnnotationContext::new(classes))
    }

    /// Every capture at its tick and index: depth, segmentation, cloud, proxy and its box.
    pub(super) fn captures(&self, model: &Model, out: &EpisodeOutput) -> Result<()> {
        let dt = model.cfg.dt();
        for fr in &out.frames {
            self.at_tick(fr.tick, dt);
            self.rec.set_time_sequence("capture", fr.index as i64);
            self.frame(model, fr)?;
        }
        self.rec.disable_timeline("capture");
        Ok(())
    }

    fn frame(&self, model: &Model, fr: &FrameRecord) -> Result<()> {
        let c = &model.camera;
        let depth: Vec<u8> = fr.full.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
        self.log(
            "world/camera/depth",
            &rerun::DepthImage::from_data_type_and_bytes(
                depth,
                [c.width, c.height],
                rerun::ChannelDatatype::F32,
            )
            .with_meter(1.0),
        )?;
        self.log(
            "world/camera/segmentation",
            &rerun::SegmentationImage::new(
                fr.full.label.clone(),
                rerun::ImageFormat::segmentation([c.width, c.height], rerun::ChannelDatatype::U8),
            ),
        )?;
        self.log(
            "world/captures/cloud",
            &rerun::Points3D::new(fr.cloud.iter().copied())
                .with_radii([0.0015])
                .with_colors([rerun::Rgba32::from_rgb(0, 200, 255)]),
        )?;
        let p = &fr.proxy;
        self.log(
            "world/captures/proxy",
            &rerun::Points3D::new([f32s(p.center)])
                .with_radii([0.005])
                .with_labels([format!(
                    "proxy ({} points{})",
                    p.n,
                    if p.valid { "" } else { ", invalid" }
                )]),
        )?;
        if let Some((lo, hi)) = clipped_box(model, &fr.cloud) {
            let centre = [0, 1, 2].map(|i| (lo[i] + hi[i]) / 2.0);
            let half = [0, 1, 2].map(|i| (hi[i] - lo[i]) / 2.0);
            self.log(
                "world/captures/proxy_box",
                &rerun::Boxes3D::from_centers_and_half_sizes([centre], [half]),
            )?;
        }
        let text = format!(
            "capture {} ({}) at {:.3} s: {} cube points{}",
            fr.index,
            fr.purpose.name(),
            fr.tick as f64 * model.cfg.dt(),
            fr.cloud.len(),
            if fr.full.dropped {
                ", frame dropped"
            } else {
                ""
            }
        );
        self.event(&text, rerun::TextLogLevel::DEBUG)
    }

    /// The update: goals before and after, the stale cloud and, for `icp`, that cloud carried
    /// through the registration's transform.
    pub(super) fn retarget(&self, model: &Model, out: &EpisodeOutput) -> Result<()> {
        let Some(r) = &out.retarget else {
            return Ok(());
        };
        self.at_tick(0, model.cfg.dt());
        if let Some(g) = &r.goals_before {
            self.log("world/goals/in_force", &goal_points(g, [255, 150, 0]))?;
        }
        self.at_tick(r.tick, model.cfg.dt());
        for (entity, goals, rgb) in [
            ("world/goals/before", &r.goals_before, [255, 150, 0]),
            ("world/goals/after", &r.goals_after, [0, 220, 120]),
        ] {
            if let Some(g) = goals {
                self.log(entity, &goal_points(g, rgb))?;
            }
        }
        if r.skipped.is_none() {
            if let Some(g) = &r.goals_after {
                self.log("world/goals/in_force", &goal_points(g, [0, 220, 120]))?;
            }
        }
        let Some(stale) = stale_frame(out) else {
            return Ok(());
        };
        self.log(
            "world/retarget/stale_cloud",
            &cloud(&stale.cloud, [255, 150, 0]),
        )?;
        if let Some(RetargetDetail::Icp(icp)) = &r.detail {
            let t = icp.matrix();
            let moved: Vec<[f32; 3]> = stale.cloud.iter().map(|p| transformed(&t, p)).collect();
            self.log(
                "world/retarget/stale_cloud_icp",
                &cloud(&moved, [255, 0, 200]),
            )?;
        }
        Ok(())
    }

    /// The particles before and after each seeding or update, coloured by weight, and the
    /// belief mean after it.
    pub(super) fn particles(&self, model: &Model, steps: &[ParticleStep]) -> Result<()> {
        for s in steps {
            self.at_tick(s.tick, model.cfg.dt());
            if let Some(b) = &s.before {
                self.log("world/pf/particles/before", &particle_points(b))?;
            }
            self.log("world/pf/particles/after", &particle_points(&s.after))?;
            self.log(
                "world/pf/belief_mean",
                &rerun::Points3D::new([weighted_mean(&s.after)])
                    .with_radii([0.005])
                    .with_colors([rerun::Rgba32::from_rgb(255, 255, 255)]),
            )?;
            let what = if s.seeded { "seeded" } else { "updated" };
            let text = format!("particle filter {what}: {} particles", s.after.pos.len());
            self.event(&text, rerun::TextLogLevel::DEBUG)?;
        }
        Ok(())
    }
}

/// The stale capture of the update, as the frame dumps' `retarget.json` names it: the last
/// valid capture before the fresh one.
fn stale_frame(out: &EpisodeOutput) -> Option<&FrameRecord> {
    out.frames
        .iter()
        .rfind(|f| f.purpose != CapturePurpose::Fresh && f.proxy.valid)
}

/// The box the pose proxy clips the cloud to: each axis between the config's low and high
/// percentiles (world frame, m); `None` for fewer than two points.
fn clipped_box(model: &Model, cloud: &[[f32; 3]]) -> Option<([f32; 3], [f32; 3])> {
    if cloud.len() < 2 {
        return None;
    }
    let p = &model.cfg.perception;
    let axis = |i: usize| {
        let mut v: Vec<f64> = cloud.iter().map(|q| q[i] as f64).collect();
        v.sort_by(f64::total_cmp);
        (
            percentile_sorted(&v, p.clip_low_pct) as f32,
            percentile_sorted(&v, p.clip_high_pct) as f32,
        )
    };
    let [x, y, z] = [axis(0), axis(1), axis(2)];
    Some(([x.0, y.0, z.0], [x.1, y.1, z.1]))
}

/// `p` carried through the 4×4 transform `t`.
fn transformed(t: &Matrix4<f64>, p: &[f32; 3]) -> [f32; 3] {
    let q = t * Vector4::new(p[0] as f64, p[1] as f64, p[2] as f64, 1.0);
    [q.x as f32, q.y as f32, q.z as f32]
}

fn cloud(points: &[[f32; 3]], [r, g, b]: [u8; 3]) -> rerun::Points3D {
    rerun::Points3D::new(points.iter().copied())
        .with_radii([0.0015])
        .with_colors([rerun::Rgba32::from_rgb(r, g, b)])
}

/// The three goals, labelled.
fn goal_points(g: &Goals, [r, gr, b]: [u8; 3]) -> rerun::Points3D {
    rerun::Points3D::new([f32s(g.pre), f32s(g.grasp), f32s(g.post)])
        .with_radii([0.005])
        .with_colors([rerun::Rgba32::from_rgb(r, gr, b)])
        .with_labels(["pre", "grasp", "post"])
}

/// Particles coloured by weight, from blue (the lightest) to red (the heaviest).
fn particle_points(p: &Particles) -> rerun::Points3D {
    let max = p.weight.iter().copied().fold(0.0f32, f32::max);
    let colour = |w: f32| {
        let t = if max > 0.0 {
            (w / max).clamp(0.0, 1.0)
        } else {
            0.0
        };
        rerun::Rgba32::from_rgb((255.0 * t) as u8, 60, (255.0 * (1.0 - t)) as u8)
    };
    rerun::Points3D::new(p.pos.iter().copied())
        .with_radii([0.001])
        .with_colors(p.weight.iter().map(|w| colour(*w)))
}

/// The weighted mean of the particles (world, m); their plain mean if the weights sum to 0.
fn weighted_mean(p: &Particles) -> [f32; 3] {
    let total: f64 = p.weight.iter().map(|w| *w as f64).sum();
    let n = p.pos.len().max(1) as f64;
    let mut m = [0.0f64; 3];
    for (q, w) in p.pos.iter().zip(&p.weight) {
        let w = if total > 0.0 {
            *w as f64 / total
        } else {
            1.0 / n
        };
        for i in 0..3 {
            m[i] += w * q[i] as f64;
        }
    }
    [m[0] as f32, m[1] as f32, m[2] as f32]
}
