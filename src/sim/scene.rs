//! Scene primitives for rendering and contact: the table, the cube, the hand, the fingers
//! and the arm links, as plain `#[repr(C)]` Pod records that both backends consume.
//!
//! All primitives are in the world frame (metres), single precision: the raycaster runs in
//! f32 on both backends so that their depth images can be compared bit for bit.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Matrix3, Vector3};

use crate::config::Config;
use crate::sim::robot::{Fk, Pose};

/// The most primitives one environment's scene holds.
pub const MAX_PRIMS: usize = 16;

/// Segmentation labels of a depth pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Label {
    /// No surface within range.
    Background = 0,
    Table = 1,
    Cube = 2,
    Hand = 3,
    Finger = 4,
    Arm = 5,
}

/// Kinds of primitive.
pub mod kind {
    /// An oriented box: `half` are the half extents along `axis_x/y/z`.
    pub const BOX: u32 = 0;
    /// A capsule around the segment centre ± `half[2]`·`axis_z`, radius `radius`.
    pub const CAPSULE: u32 = 1;
    /// A flat-capped cylinder around centre ± `half[2]`·`axis_z`, radius `radius`.
    pub const CYLINDER: u32 = 2;
}

/// One primitive (world frame, m). 80 bytes; layout matches `struct Prim` in the WGSL.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct Prim {
    pub center: [f32; 3],
    /// One of [`kind`].
    pub kind: u32,
    pub axis_x: [f32; 3],
    /// A [`Label`] as u32.
    pub label: u32,
    pub axis_y: [f32; 3],
    /// Radius of a capsule or cylinder (m).
    pub radius: f32,
    pub axis_z: [f32; 3],
    pub _pad0: f32,
    /// Half extents along the axes (m).
    pub half: [f32; 3],
    pub _pad1: f32,
}

/// One environment's scene: up to [`MAX_PRIMS`] primitives.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Scene {
    pub prims: [Prim; MAX_PRIMS],
    pub count: u32,
    pub _pad: [u32; 3],
}

impl Default for Scene {
    fn default() -> Self {
        Self::zeroed()
    }
}

fn v32(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl Prim {
    /// An oriented box with rotation `rot` (columns = box axes in the world).
    pub fn oriented_box(
        center: Vector3<f64>,
        rot: &Matrix3<f64>,
        half: [f64; 3],
        label: Label,
    ) -> Self {
        Self {
            center: v32(&center),
            kind: kind::BOX,
            axis_x: v32(&rot.column(0).into_owned()),
            label: label as u32,
            axis_y: v32(&rot.column(1).into_owned()),
            radius: 0.0,
            axis_z: v32(&rot.column(2).into_owned()),
            _pad0: 0.0,
            half: [half[0] as f32, half[1] as f32, half[2] as f32],
            _pad1: 0.0,
        }
    }

    /// A capsule or cylinder between points `a` and `b` with radius `radius`.
    pub fn segment(
        kind_: u32,
        a: Vector3<f64>,
        b: Vector3<f64>,
        radius: f64,
        label: Label,
    ) -> Self {
        let d = b - a;
        let len = d.norm();
        let z = if len > 1e-12 { d / len } else { Vector3::z() };
        Self {
            center: v32(&((a + b) * 0.5)),
            kind: kind_,
            axis_x: [0.0; 3],
            label: label as u32,
            axis_y: [0.0; 3],
            radius: radius as f32,
            axis_z: v32(&z),
            _pad0: 0.0,
            half: [0.0, 0.0, (len * 0.5) as f32],
            _pad1: 0.0,
        }
    }

    /// The eight corners (world frame, m) of an oriented box that holds the primitive with
    /// room to spare (its extents grown by 0.1 %): a box's own, or for a capsule or cylinder
    /// the box around its axis ± radius (a capsule's caps add the radius along the axis too).
    pub fn bounding_corners(&self) -> [Vector3<f64>; 8] {
        let p = self;
        let c = Vector3::new(p.center[0] as f64, p.center[1] as f64, p.center[2] as f64);
        let (ax, ay, az, h) = if p.kind == kind::BOX {
            (p.axis_x, p.axis_y, p.axis_z, p.half.map(|v| v as f64))
        } else {
            let z = Vector3::new(p.axis_z[0] as f64, p.axis_z[1] as f64, p.axis_z[2] as f64);
            let x = if z.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let x = (x - z * z.dot(&x)).normalize();
            let y = z.cross(&x);
            let r = p.radius as f64 * 1.001 + 1e-6;
            let f = |v: Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
            (f(x), f(y), p.axis_z, [r, r, p.half[2] as f64 + r])
        };
        let axes = [ax, ay, az].map(|a| Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64));
        std::array::from_fn(|i| {
            let s = |b: usize| if i & b == 0 { -1.0 } else { 1.0 };
            c + axes[0] * (s(1) * h[0] * 1.001)
                + axes[1] * (s(2) * h[1] * 1.001)
                + axes[2] * (s(4) * h[2] * 1.001)
        })
    }
}

impl Scene {
    /// Append a primitive (ignored past [`MAX_PRIMS`], which the builder never reaches).
    pub fn push(&mut self, p: Prim) {
        let i = self.count as usize;
        debug_assert!(i < MAX_PRIMS);
        if i < MAX_PRIMS {
            self.prims[i] = p;
            self.count += 1;
        }
    }

    /// The primitives in use.
    pub fn prims(&self) -> &[Prim] {
        &self.prims[..self.count as usize]
    }

    /// The scene without the primitives that cannot appear in `roi`: each primitive lies
    /// inside its oriented bounding box ([`Prim::bounding_corners`]), and a ray meets that box
    /// in front of the camera only inside the box's
    /// [`footprint`](crate::sim::camera::Camera::footprint_of) (nearer than the near plane
    /// included: such a hit blanks its pixel); a primitive whose footprint misses the region
    /// cannot be hit by any of its rays. Raycasting the result over `roi` gives exactly the
    /// same depths and labels (same order, same arithmetic).
    pub fn culled_to(
        &self,
        cam: &crate::sim::camera::Camera,
        roi: &crate::sim::camera::Roi,
    ) -> Scene {
        let mut out = Scene::default();
        for p in self.prims() {
            let rect = cam.footprint_of(&p.bounding_corners(), 1);
            let overlaps =
                rect.c0 < roi.c1 && roi.c0 < rect.c1 && rect.r0 < roi.r1 && roi.r0 < rect.r1;
            if overlaps {
                out.push(*p);
            }
        }
        out
    }
}

/// The cube's pose: centre (world, m) and yaw about world z (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubePose {
    pub center: Vector3<f64>,
    pub yaw: f64,
}

impl CubePose {
    /// Rotation of the cube frame in the world.
    pub fn rot(&self) -> Matrix3<f64> {
        let (s, c) = self.yaw.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    /// The cube of edge `edge` (m) at this pose as a scene primitive (world frame), labelled
    /// cube.
    pub fn prim(&self, edge: f64) -> Prim {
        let h = edge / 2.0;
        Prim::oriented_box(self.center, &self.rot(), [h, h, h], Label::Cube)
    }

    /// The eight corners (world, m) of a cube of edge `edge`.
    pub fn corners(&self, edge: f64) -> [Vector3<f64>; 8] {
        let h = edge / 2.0;
        let r = self.rot();
        let mut out = [Vector3::zeros(); 8];
        for (i, o) in out.iter_mut().enumerate() {
            let l = Vector3::new(
                if i & 1 == 0 { -h } else { h },
                if i & 2 == 0 { -h } else { h },
                if i & 4 == 0 { -h } else { h },
            );
            *o = self.center + r * l;
        }
        out
    }
}

/// Arm-link capsule radii (m), link by link from the base to the flange.
const LINK_RADII: [f64; 8] = [0.07, 0.065, 0.06, 0.055, 0.055, 0.05, 0.045, 0.04];

/// Where the gripper's parts are, given the EE pose and opening (world frame, m).
#[derive(Debug, Clone, Copy)]
pub struct GripperGeometry {
    /// Finger pad box centres: [+y_ee side, −y_ee side] at mid-length.
    pub finger_centers: [Vector3<f64>; 2],
    /// Centre of the hand box.
    pub hand_center: Vector3<f64>,
    /// Rotation of the hand box (the EE rotation).
    pub rot: Matrix3<f64>,
}

/// Distance (m) from the EE along the closing axis (hand y) to the centre of each finger pad
/// box for a pad opening `width` (m): the inner faces at ±width/2, the pads outside them.
pub fn pad_center_offset(g: &crate::config::GripperConfig, width: f64) -> f64 {
    width / 2.0 + g.pad_thickness_m / 2.0
}

/// The gripper's geometry for EE pose `ee` and pad opening `width` (m).
pub fn gripper_geometry(cfg: &Config, ee: &Pose, width: f64) -> GripperGeometry {
    let g = &cfg.gripper;
    let y = ee.rot.column(1).into_owned();
    let z = ee.rot.column(2).into_owned();
    let mid = g.finger_tip_below_ee_m - g.finger_length_m / 2.0;
    let off = pad_center_offset(g, width);
    let hand_z = g.finger_tip_below_ee_m - g.finger_length_m - g.hand_half_extents_m[2];
    GripperGeometry {
        finger_centers: [ee.pos + y * off + z * mid, ee.pos - y * off + z * mid],
        hand_center: ee.pos + z * hand_z,
        rot: ee.rot,
    }
}

/// Build the scene of one environment: table, cube, hand, fingers and arm links.
pub fn build_scene(cfg: &Config, fk: &Fk, gripper_width: f64, cube: &CubePose) -> Scene {
    let mut s = table_and_cube(cfg, cube);
    push_robot(cfg, &mut s, fk, gripper_width);
    s
}

/// The table and the cube alone (world frame): what an oracle camera sees, with nothing
/// between it and the cube.
pub fn table_and_cube(cfg: &Config, cube: &CubePose) -> Scene {
    let mut s = Scene::default();
    let t = cfg.scene.table_half_extent_m;
    s.push(Prim::oriented_box(
        Vector3::new(0.0, 0.0, -0.01),
        &Matrix3::identity(),
        [t, t, 0.01],
        Label::Table,
    ));
    s.push(cube.prim(cfg.scene.cube_edge_m));
    s
}

/// Add the hand, the two fingers (opening `gripper_width`, m) and the arm links of the robot
/// at `fk` to `s` (world frame).
fn push_robot(cfg: &Config, s: &mut Scene, fk: &Fk, gripper_width: f64) {
    let gg = gripper_geometry(cfg, &fk.ee, gripper_width);
    s.push(Prim::oriented_box(
        gg.hand_center,
        &gg.rot,
        cfg.gripper.hand_half_extents_m,
        Label::Hand,
    ));
    let g = &cfg.gripper;
    let pad = [
        g.pad_half_width_m,
        g.pad_thickness_m / 2.0,
        g.finger_length_m / 2.0,
    ];
    for c in gg.finger_centers {
        s.push(Prim::oriented_box(c, &gg.rot, pad, Label::Finger));
    }
    // Arm links: capsules through the distinct joint origins, base to flange.
    let base = Vector3::from(cfg.scene.robot_base_m);
    let mut pts = vec![base];
    for j in fk
        .joints
        .iter()
        .map(|p| p.pos)
        .chain(std::iter::once(fk.flange.pos))
    {
        if (j - pts[pts.len() - 1]).norm() > 1e-6 {
            pts.push(j);
        }
    }
    for (i, w) in pts.windows(2).enumerate() {
        s.push(Prim::segment(
            kind::CAPSULE,
            w[0],
            w[1],
            LINK_RADII[i.min(7)],
            Label::Arm,
        ));
    }
}
