//! The depth raycaster's CPU definition: the camera as the kernels see it ([`CameraPod`]),
//! ray hits on boxes, capsules and cylinders, per-pixel z-depth and segmentation label, and
//! the rendered region ([`DepthFrame`]).
//!
//! Everything here is single precision and uses only + − × ÷, `sqrt`, `min` and `max`, in
//! the same order as `shaders/raycast.wgsl`, so that the two backends agree to
//! rounding. The ray of pixel (r, c) starts at the camera centre with direction
//! `R_wc · ((c − cx)/fx, (r − cy)/fy, 1)`, so the ray parameter of a hit is its z-depth.

use bytemuck::{Pod, Zeroable};

use crate::sim::camera::{Camera, Roi};
use crate::sim::scene::{kind, Label, Prim, Scene};

mod lanes;
pub use lanes::{trace_row, LANES};

/// The camera as the kernels see it (f32; world frame). Layout matches the WGSL.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct CameraPod {
    /// Camera x, y, z axes in the world (w unused).
    pub axis_x: [f32; 4],
    pub axis_y: [f32; 4],
    pub axis_z: [f32; 4],
    /// Camera centre in the world (w unused).
    pub pos: [f32; 4],
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
    /// Valid depth range (m).
    pub near: f32,
    pub far: f32,
}

impl CameraPod {
    /// The f32 image of a [`Camera`].
    pub fn new(cam: &Camera) -> Self {
        let r = &cam.world_from_camera.rot;
        let col = |i: usize| [r[(0, i)] as f32, r[(1, i)] as f32, r[(2, i)] as f32, 0.0];
        let p = &cam.world_from_camera.pos;
        Self {
            axis_x: col(0),
            axis_y: col(1),
            axis_z: col(2),
            pos: [p.x as f32, p.y as f32, p.z as f32, 0.0],
            fx: cam.fx as f32,
            fy: cam.fy as f32,
            cx: cam.cx as f32,
            cy: cam.cy as f32,
            width: cam.width,
            height: cam.height,
            near: cam.near as f32,
            far: cam.far as f32,
        }
    }

    /// World-frame ray direction of pixel (r, c), camera-z component 1.
    #[inline]
    pub fn ray_dir(&self, r: u32, c: u32) -> [f32; 3] {
        let u = (c as f32 - self.cx) / self.fx;
        let v = (r as f32 - self.cy) / self.fy;
        [
            self.axis_x[0] * u + self.axis_y[0] * v + self.axis_z[0],
            self.axis_x[1] * u + self.axis_y[1] * v + self.axis_z[1],
            self.axis_x[2] * u + self.axis_y[2] * v + self.axis_z[2],
        ]
    }

    /// The camera centre (world, m).
    #[inline]
    pub fn origin(&self) -> [f32; 3] {
        [self.pos[0], self.pos[1], self.pos[2]]
    }
}

#[inline]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn add_scaled(a: [f32; 3], b: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}

/// Ray parameter of the first hit of ray `o + t·d` (t > 0) with an oriented box, or −1: the
/// slab test written out whole, the definition that [`box_slabs`] + `hit_box_from` (the CPU
/// backend's per-frame split) and the WGSL kernel reproduce.
#[inline]
pub fn hit_box(o: [f32; 3], d: [f32; 3], p: &Prim) -> f32 {
    let oc = sub(o, p.center);
    let axes = [p.axis_x, p.axis_y, p.axis_z];
    let mut t0 = f32::MIN;
    let mut t1 = f32::MAX;
    for (axis, &h) in axes.iter().zip(&p.half) {
        let oo = dot(oc, *axis);
        let dd = dot(d, *axis);
        if dd == 0.0 {
            if oo < -h || oo > h {
                return -1.0;
            }
        } else {
            let a = (-h - oo) / dd;
            let b = (h - oo) / dd;
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    slab_hit(t0, t1)
}

/// The first hit (t > 0) of a ray inside the slab interval [t0, t1] (m), or −1 when the
/// interval is empty or behind the origin.
#[inline]
fn slab_hit(t0: f32, t1: f32) -> f32 {
    if t0 > t1 || t1 <= 0.0 {
        return -1.0;
    }
    if t0 > 0.0 {
        t0
    } else {
        -1.0
    }
}

/// The part of [`hit_box`] that depends on the ray origin `o` (world, m) alone, the same for
/// every pixel of a frame: per box axis k, `[oo, −h − oo, h − oo]` with `oo` the origin's
/// coordinate along the axis and `h` the half extent (m).
#[inline]
pub fn box_slabs(o: [f32; 3], p: &Prim) -> [[f32; 3]; 3] {
    let oc = sub(o, p.center);
    let axes = [p.axis_x, p.axis_y, p.axis_z];
    [0, 1, 2].map(|k| {
        let oo = dot(oc, axes[k]);
        let h = p.half[k];
        [oo, -h - oo, h - oo]
    })
}

/// [`hit_box`] of ray direction `d` given the origin's [`box_slabs`] `slabs`. The slab bounds
/// are never NaN (`dd` ≠ 0 and all inputs finite), so the plain comparisons below give what
/// `f32::min`/`max` give, up to which of ±0 they pick — and a zero is never returned (t0 > 0
/// is).
#[inline]
fn hit_box_from(slabs: &[[f32; 3]; 3], d: [f32; 3], p: &Prim) -> f32 {
    let axes = [p.axis_x, p.axis_y, p.axis_z];
    let mut t0 = f32::MIN;
    let mut t1 = f32::MAX;
    for ((axis, &h), &[oo, lo, hi]) in axes.iter().zip(&p.half).zip(slabs) {
        let dd = dot(d, *axis);
        if dd == 0.0 {
            if oo < -h || oo > h {
                return -1.0;
            }
        } else {
            let a = lo / dd;
            let b = hi / dd;
            let (near, far) = if a < b { (a, b) } else { (b, a) };
            t0 = if t0 > near { t0 } else { near };
            t1 = if t1 < far { t1 } else { far };
        }
    }
    slab_hit(t0, t1)
}

/// First hit (t > 0) of the ray with the infinite cylinder of radius `r` around the axis
/// through the origin of `op`/`dp` (the ray's components perpendicular to the axis), or −1.
/// Solved through the point of closest approach rather than the discriminant b² − ac, so that
/// grazing rays lose no precision to cancellation (and both backends agree there).
#[inline]
fn side_hit(op: [f32; 3], dp: [f32; 3], r: f32) -> f32 {
    let qa = dot(dp, dp);
    if qa <= 0.0 {
        return -1.0;
    }
    let tc = -dot(op, dp) / qa;
    let pc = add_scaled(op, dp, tc);
    let h2 = r * r - dot(pc, pc);
    if h2 < 0.0 {
        return -1.0;
    }
    tc - (h2 / qa).sqrt()
}

/// First hit (t > 0) with the sphere of radius `r` at `c`, or −1 (closest-approach form).
#[inline]
fn sphere_hit(o: [f32; 3], d: [f32; 3], c: [f32; 3], r: f32) -> f32 {
    let oc = sub(o, c);
    let dd = dot(d, d);
    let tc = -dot(oc, d) / dd;
    let pc = add_scaled(oc, d, tc);
    let h2 = r * r - dot(pc, pc);
    if h2 < 0.0 {
        return -1.0;
    }
    let t = tc - (h2 / dd).sqrt();
    if t > 0.0 {
        t
    } else {
        -1.0
    }
}

/// Ray parameter of the first hit with a capsule (segment centre ± `half[2]`·`axis_z`), or −1.
#[inline]
pub fn hit_capsule(o: [f32; 3], d: [f32; 3], p: &Prim) -> f32 {
    let ax = p.axis_z;
    let oc = sub(o, p.center);
    let h = p.half[2];
    let ao = dot(oc, ax);
    let ad = dot(d, ax);
    let t = side_hit(add_scaled(oc, ax, -ao), add_scaled(d, ax, -ad), p.radius);
    if t > 0.0 {
        let y = ao + t * ad;
        if y > -h && y < h {
            return t;
        }
    }
    // Caps: the spheres at both ends.
    let mut best = -1.0f32;
    for e in [-h, h] {
        let t = sphere_hit(o, d, add_scaled(p.center, ax, e), p.radius);
        if t > 0.0 && (best < 0.0 || t < best) {
            best = t;
        }
    }
    best
}

/// Ray parameter of the first hit with a flat-capped cylinder, or −1.
#[inline]
pub fn hit_cylinder(o: [f32; 3], d: [f32; 3], p: &Prim) -> f32 {
    let ax = p.axis_z;
    let oc = sub(o, p.center);
    let h = p.half[2];
    let r = p.radius;
    let ao = dot(oc, ax);
    let ad = dot(d, ax);
    let op = add_scaled(oc, ax, -ao);
    let dp = add_scaled(d, ax, -ad);
    let mut best = -1.0f32;
    let t = side_hit(op, dp, r);
    if t > 0.0 {
        let y = ao + t * ad;
        if y >= -h && y <= h {
            best = t;
        }
    }
    if ad != 0.0 {
        for cap in [-h, h] {
            let t = (cap - ao) / ad;
            if t > 0.0 && (best < 0.0 || t < best) {
                let q = add_scaled(op, dp, t);
                if dot(q, q) <= r * r {
                    best = t;
                }
            }
        }
    }
    best
}

/// Ray parameter of the first hit with any primitive kind, or −1.
#[inline]
pub fn hit(o: [f32; 3], d: [f32; 3], p: &Prim) -> f32 {
    match p.kind {
        kind::BOX => hit_box(o, d, p),
        kind::CAPSULE => hit_capsule(o, d, p),
        kind::CYLINDER => hit_cylinder(o, d, p),
        _ => -1.0,
    }
}

/// What the CPU backend computes once per frame for [`trace_pixel`]: per primitive of the
/// scene, the origin-only terms of a box ([`box_slabs`]; unused for the other kinds) and the
/// pixels of the rendered region its rays can meet ([`prim_rect`]).
#[derive(Debug, Clone)]
pub struct FrameTerms {
    slabs: Vec<[[f32; 3]; 3]>,
    rects: Vec<Roi>,
}

/// The [`FrameTerms`] of `scene` for rendering `roi` (px) with `cam`.
pub fn frame_terms(cam: &CameraPod, scene: &Scene, roi: Roi) -> FrameTerms {
    let o = cam.origin();
    let prims = scene.prims();
    FrameTerms {
        slabs: prims
            .iter()
            .map(|p| {
                if p.kind == kind::BOX {
                    box_slabs(o, p)
                } else {
                    [[0.0; 3]; 3]
                }
            })
            .collect(),
        rects: prims.iter().map(|p| prim_rect(cam, p, roi)).collect(),
    }
}

/// How far (px) [`prim_rect`] grows a primitive's projected bounds, far beyond the f32
/// rounding of a ray (about 1e-6 of its length) and of the grazing hits it decides.
const RECT_MARGIN_PX: f64 = 2.0;

/// The pixels of `roi` whose rays can meet primitive `p`. Pixel (r, c)'s ray passes through
/// the image point (c, r) (px), and a ray meets the primitive only inside the projection of
/// its [bounding box](Prim::bounding_corners); when every corner of that box lies in front of
/// the camera (z > 1 mm) the projection is the hull of the corners' projections, inside their
/// bounding rectangle, returned grown by 2 px (`RECT_MARGIN_PX`) and cut to `roi` (possibly empty);
/// otherwise all of `roi`.
pub fn prim_rect(cam: &CameraPod, p: &Prim, roi: Roi) -> Roi {
    let f = |a: [f32; 4]| [a[0] as f64, a[1] as f64, a[2] as f64];
    let (ax, ay, az, o) = (f(cam.axis_x), f(cam.axis_y), f(cam.axis_z), f(cam.pos));
    let dot = |a: [f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for q in p.bounding_corners() {
        let d = [q.x - o[0], q.y - o[1], q.z - o[2]];
        let z = dot(d, &az);
        if z.is_nan() || z <= 1e-3 {
            return roi;
        }
        let u = cam.fx as f64 * dot(d, &ax) / z + cam.cx as f64;
        let v = cam.fy as f64 * dot(d, &ay) / z + cam.cy as f64;
        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
    }
    // The first and one past the last pixel index of [lo, hi] grown by the margin, within
    // [first, end).
    let span = |lo: f64, hi: f64, first: u32, end: u32| {
        let a = (lo - RECT_MARGIN_PX)
            .floor()
            .clamp(first as f64, end as f64) as u32;
        let b = ((hi + RECT_MARGIN_PX).ceil() + 1.0).clamp(first as f64, end as f64) as u32;
        (a, b.max(a))
    };
    let (c0, c1) = span(u0, u1, roi.c0, roi.c1);
    let (r0, r1) = span(v0, v1, roi.r0, roi.r1);
    Roi { r0, c0, r1, c1 }
}

/// Depth (m; 0 = no valid surface) and label of pixel (r, c): the nearest of the hits
/// `hit_of(i, prim, ray direction)` of the scene's primitives within [near, far].
#[inline]
fn nearest_hit(
    cam: &CameraPod,
    scene: &Scene,
    r: u32,
    c: u32,
    hit_of: impl Fn(usize, &Prim, [f32; 3]) -> f32,
) -> (f32, u8) {
    let d = cam.ray_dir(r, c);
    let mut best = f32::MAX;
    let mut label = Label::Background as u8;
    for (i, p) in scene.prims().iter().enumerate() {
        let t = hit_of(i, p, d);
        if t > 0.0 && t < best {
            best = t;
            label = p.label as u8;
        }
    }
    if best >= cam.near && best <= cam.far {
        (best, label)
    } else {
        (0.0, Label::Background as u8)
    }
}

/// `nearest_hit` with the per-frame terms `terms` of the scene ([`frame_terms`]): the same
/// arithmetic as [`hit`], the boxes' origin-only part done once per frame, and no test of a
/// primitive at a pixel outside its rectangle (where it returns no hit, as [`hit`] would).
#[inline]
pub fn trace_pixel(
    cam: &CameraPod,
    scene: &Scene,
    terms: &FrameTerms,
    r: u32,
    c: u32,
) -> (f32, u8) {
    let o = cam.origin();
    nearest_hit(cam, scene, r, c, |i, p, d| {
        if !terms.rects[i].contains(r, c) {
            -1.0
        } else if p.kind == kind::BOX {
            hit_box_from(&terms.slabs[i], d, p)
        } else {
            hit(o, d, p)
        }
    })
}

/// A rendered (noise-free) depth frame over a region of interest.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    /// The pixels rendered; `depth` and `label` are row-major over it.
    pub roi: Roi,
    /// z-depth (m), 0 where no surface lies within [near, far].
    pub depth: Vec<f32>,
    /// [`Label`] per pixel.
    pub label: Vec<u8>,
}

/// Render `roi` of `scene`, one thread, by the plain definition: every primitive's [`hit`]
/// for every pixel (the reference backend's raycast).
pub fn render(cam: &CameraPod, scene: &Scene, roi: Roi) -> DepthFrame {
    let o = cam.origin();
    render_with(roi, |r, c| {
        nearest_hit(cam, scene, r, c, |_, p, d| hit(o, d, p))
    })
}

/// [`render`] with the per-frame terms of [`trace_pixel`], [`LANES`] pixels of a row at a
/// time ([`trace_row`]): the CPU backend's, bit for bit the same frame.
pub fn render_framed(cam: &CameraPod, scene: &Scene, roi: Roi) -> DepthFrame {
    let terms = frame_terms(cam, scene, roi);
    let w = roi.width() as usize;
    let mut depth = vec![0.0f32; roi.len()];
    let mut label = vec![0u8; roi.len()];
    if w > 0 {
        for (i, (drow, lrow)) in depth.chunks_mut(w).zip(label.chunks_mut(w)).enumerate() {
            trace_row(cam, scene, &terms, (roi.r0 + i as u32, roi.c0), drow, lrow);
        }
    }
    DepthFrame { roi, depth, label }
}

/// The frame of `roi` whose pixel (r, c) is `pixel(r, c)` (depth, label).
fn render_with(roi: Roi, pixel: impl Fn(u32, u32) -> (f32, u8)) -> DepthFrame {
    let n = roi.len();
    let mut depth = Vec::with_capacity(n);
    let mut label = Vec::with_capacity(n);
    for r in roi.r0..roi.r1 {
        for c in roi.c0..roi.c1 {
            let (d, l) = pixel(r, c);
            depth.push(d);
            label.push(l);
        }
    }
    DepthFrame { roi, depth, label }
}
