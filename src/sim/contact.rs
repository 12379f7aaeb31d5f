//! The simplified, quasi-static, deterministic contact model, its geometry and
//! thresholds calibrated against PyBullet on panda-gym's scene (`ulag calibrate`, README
//! "Fidelity").
//!
//! Bodies: the cube (a box of edge a on the table, yaw ψ about world z), two finger pads
//! (boxes `2·pad_half_width_m` along world x, `pad_thickness_m` along world y outwards from
//! their inner faces at ±opening/2, from the tips `finger_tip_below_ee_m` below the EE up to
//! the hand — the Panda finger collision mesh at its tip) and the hand (a box on the finger
//! tops). Contact assumes the nominal top-down orientation (fingers close along world y),
//! which the IK holds to 1e-5 rad. Each tick, given the hand's previous and new pose and
//! opening:
//!
//! 1. **Landing** — a pad whose tip moves from above the cube's top to below it while its
//!    footprint overlaps the cube's (the minimal separating translation) by more than
//!    `edge_slip_m` stops on the top: the EE may not descend below
//!    `top + finger_tip_below_ee_m` (a jam / under-reach). With less overlap the pad slides
//!    off the edge and pushes (step 3).
//! 2. **Closing** — while the opening shrinks around a cube whose centre lies between the
//!    pads and whose outline crosses their x band (z ranges overlapping), the pads push it
//!    towards the centre; once the gap reaches the width of the cube's outline inside the
//!    band, the grasp is decided. Each pad's *contact patch* is the part of that outline
//!    within `pad_penetration_m` of its extreme towards the pad; the cube is captured if
//!    both patches are at least `capture_min_patch_m` long along x and the pads overlap the
//!    cube by `capture_min_overlap_z_m` in z; an *under-reach* if the z overlap is too small
//!    (the pads slip over the top; the cube stays); otherwise an *edge pinch* that squeezes
//!    the cube out along x, clear of the pads.
//! 3. **Pushes** — any pad or the hand overlapping the cube otherwise moves the cube by the
//!    minimal separating translation in the table plane (pushes translate; they never rotate
//!    the cube or lift it off the table).
//!
//! A captured cube follows the EE rigidly (no slip); a released one drops straight onto
//! the table.

use nalgebra::{Vector2, Vector3};

use crate::config::Config;
use crate::sim::scene::{pad_center_offset, CubePose};

/// The gripper as contact sees it: EE position (world, m) and pad opening (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandState {
    pub ee: Vector3<f64>,
    pub width: f64,
}

/// How a closing ended on the cube.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspEvent {
    Captured,
    EdgePinch,
    UnderReach,
}

/// What one contact step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactStep {
    /// The EE may not be lower than this (m): a finger rests on the cube's top.
    pub ee_z_floor: Option<f64>,
    /// Lateral distance the cube was pushed this tick (m), closing pushes excluded.
    pub push_m: f64,
    /// The closing reached the cube this tick.
    pub grasp: Option<GraspEvent>,
    /// The pads pushed the cube towards the centre while closing (m).
    pub centering_m: f64,
    /// A finger pad touched the cube this tick: it landed on its top or slid off its edge,
    /// closed on it, centred it or pushed it.
    pub pad_touch: bool,
    /// The hand (the box on the finger tops) pushed the cube this tick.
    pub hand_touch: bool,
}

/// An axis-aligned rectangle in the table plane: centre and half extents (world xy, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub center: Vector2<f64>,
    pub half: Vector2<f64>,
}

/// The cube's footprint corners (world xy, m), counter-clockwise: the centre ± the two yawed
/// half-edge vectors (the bottom face of [`CubePose::corners`], without its third axis).
fn corners(cube: &CubePose, half: f64) -> [Vector2<f64>; 4] {
    let (s, c) = cube.yaw.sin_cos();
    let u = Vector2::new(c, s) * half;
    let v = Vector2::new(-s, c) * half;
    let o = cube.center.xy();
    [o + u + v, o - u + v, o - u - v, o + u - v]
}

/// Horizontal half extent of the cube's footprint along world x (and y) (m).
fn footprint_extent(cube: &CubePose, half: f64) -> f64 {
    let (s, c) = cube.yaw.sin_cos();
    half * (c.abs() + s.abs())
}

/// Overlaps up to this are contact without penetration (m).
const CONTACT_EPS_M: f64 = 1e-9;

/// Minimal translation that moves the cube's footprint (a square of half edge `half`, yawed)
/// off the rectangle `r`, by separating axes (world x, y, then the cube's own axes; the first
/// smallest wins): `None` if they do not overlap. Returned as the cube's displacement (world
/// xy, m), away from the rectangle's centre.
pub fn push_off_rect(cube: &CubePose, half: f64, r: &Rect) -> Option<Vector2<f64>> {
    let (s, c) = cube.yaw.sin_cos();
    let (u, v) = (Vector2::new(c, s), Vector2::new(-s, c));
    let d = cube.center.xy() - r.center;
    let mut best: Option<(f64, Vector2<f64>)> = None;
    for n in [Vector2::x(), Vector2::y(), u, v] {
        let cube_e = half * (u.dot(&n).abs() + v.dot(&n).abs());
        let rect_e = r.half.x * n.x.abs() + r.half.y * n.y.abs();
        let dn = d.dot(&n);
        let ov = cube_e + rect_e - dn.abs();
        // Touching is not overlapping: a face left exactly on a pad by the last push
        // reads back as a rounding residue (≈ 1e-17 m), not as a new push.
        if ov <= CONTACT_EPS_M {
            return None;
        }
        if best.is_none_or(|(b, _)| ov < b) {
            best = Some((ov, n * if dn >= 0.0 { ov } else { -ov }));
        }
    }
    best.map(|(_, p)| p)
}

/// A convex polygon of at most 8 vertices (world xy, m): the cube's footprint clipped.
#[derive(Clone, Copy)]
struct Poly {
    pts: [Vector2<f64>; 8],
    n: usize,
}

impl Poly {
    fn new(c: [Vector2<f64>; 4]) -> Self {
        let mut pts = [Vector2::zeros(); 8];
        pts[..4].copy_from_slice(&c);
        Self { pts, n: 4 }
    }

    fn verts(&self) -> &[Vector2<f64>] {
        &self.pts[..self.n]
    }

    /// The part where `n · p ≤ k` (Sutherland–Hodgman against one half-plane).
    fn clip(&self, n: Vector2<f64>, k: f64) -> Self {
        let mut out = Self {
            pts: [Vector2::zeros(); 8],
            n: 0,
        };
        let v = self.verts();
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let (da, db) = (n.dot(&a) - k, n.dot(&b) - k);
            if da <= 0.0 {
                out.push(a);
            }
            if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
                out.push(a + (b - a) * (da / (da - db)));
            }
        }
        out
    }

    fn push(&mut self, p: Vector2<f64>) {
        if self.n < self.pts.len() {
            self.pts[self.n] = p;
            self.n += 1;
        }
    }

    /// (min, max) of the vertices along axis `n`; `None` if empty.
    fn range(&self, n: Vector2<f64>) -> Option<(f64, f64)> {
        self.verts().iter().map(|p| n.dot(p)).fold(None, |acc, t| {
            Some(acc.map_or((t, t), |(lo, hi): (f64, f64)| (lo.min(t), hi.max(t))))
        })
    }
}

/// The finger pads' footprints for an EE at `ee` with opening `w` (m): [+y side, −y side].
pub fn finger_pads(cfg: &Config, ee: &Vector3<f64>, w: f64) -> [Rect; 2] {
    let g = &cfg.gripper;
    let half = Vector2::new(g.pad_half_width_m, g.pad_thickness_m / 2.0);
    let off = pad_center_offset(g, w);
    [
        Rect {
            center: Vector2::new(ee.x, ee.y + off),
            half,
        },
        Rect {
            center: Vector2::new(ee.x, ee.y - off),
            half,
        },
    ]
}

/// Overlap of two closed intervals (m, negative if apart).
fn overlap(a: (f64, f64), b: (f64, f64)) -> f64 {
    a.1.min(b.1) - a.0.max(b.0)
}

/// z range of the fingers (tip, top) for an EE at height `z` (m).
pub fn finger_z(cfg: &Config, z: f64) -> (f64, f64) {
    let tip = z - cfg.gripper.finger_tip_below_ee_m;
    (tip, tip + cfg.gripper.finger_length_m)
}

/// The cube's outline between the pads as the closing sees it (world, m).
struct Squeeze {
    /// The extremes of the outline inside the pads' x band along world y (m).
    y: (f64, f64),
    /// Contact patch lengths along world x on the +y and the −y pad (m).
    patch: (f64, f64),
}

/// The cube's footprint inside the pads' x band `|x − ee_x| ≤ a`, its y extremes and the
/// contact patches `depth` deep on each side; `None` if the footprint misses the band.
fn squeeze(cube: &CubePose, half: f64, ee_x: f64, a: f64, depth: f64) -> Option<Squeeze> {
    let (ex, ey) = (Vector2::x(), Vector2::y());
    let band = Poly::new(corners(cube, half))
        .clip(ex, ee_x + a)
        .clip(-ex, -(ee_x - a));
    let (lo, hi) = band.range(ey)?;
    let len = |p: Poly| p.range(ex).map_or(0.0, |(l, h)| h - l);
    let top = len(band.clip(-ey, -(hi - depth)));
    let bottom = len(band.clip(ey, lo + depth));
    Some(Squeeze {
        y: (lo, hi),
        patch: (top, bottom),
    })
}

/// Step 2: the closing pads on a cube between them. `None` if the cube is not between the
/// pads (centre outside the gap, outline outside the x band, or no z overlap).
fn close_on(
    cfg: &Config,
    new: &HandState,
    cube: &mut CubePose,
    z_ov: f64,
    out: &mut ContactStep,
) -> Option<()> {
    let half = cfg.scene.cube_edge_m / 2.0;
    let a = cfg.gripper.pad_half_width_m;
    let k = &cfg.contact;
    let dy = cube.center.y - new.ee.y;
    if z_ov <= 1e-9 || dy.abs() >= new.width / 2.0 {
        return None;
    }
    let sq = squeeze(cube, half, new.ee.x, a, k.pad_penetration_m)?;
    // The outline's reach below (l) and above (u) the cube centre along y.
    let (l, u) = (cube.center.y - sq.y.0, sq.y.1 - cube.center.y);
    if l + u >= new.width {
        out.pad_touch = true;
        out.grasp = Some(if z_ov < k.capture_min_overlap_z_m {
            GraspEvent::UnderReach
        } else if sq.patch.0 >= k.capture_min_patch_m && sq.patch.1 >= k.capture_min_patch_m {
            cube.center.y = new.ee.y + (l - u) / 2.0;
            GraspEvent::Captured
        } else {
            // Squeezed out along x, clear of the pads.
            let dx = cube.center.x - new.ee.x;
            let clear = footprint_extent(cube, half) + a + 1e-3;
            cube.center.x = new.ee.x + if dx >= 0.0 { clear } else { -clear };
            GraspEvent::EdgePinch
        });
    } else {
        let w2 = new.width / 2.0;
        let ny = dy.clamp(l - w2, w2 - u);
        out.centering_m = (ny - dy).abs();
        out.pad_touch |= out.centering_m > 0.0;
        cube.center.y = new.ee.y + ny;
    }
    Some(())
}

/// Step 3: lateral pushes by the pads and the hand (two passes settle chained contacts); a
/// pad in `sliding` that pushes also kicks the cube `contact.slide_kick_m` further along its
/// push. Returns the cube's total displacement (world xy, m) and its path length (m), and marks
/// in `out` whether a pad or the hand touched it.
fn push_aside(
    cfg: &Config,
    new: &HandState,
    cube: &mut CubePose,
    fz: (f64, f64),
    sliding: [bool; 2],
    out: &mut ContactStep,
) -> (Vector2<f64>, f64) {
    let half = cfg.scene.cube_edge_m / 2.0;
    let cube_z = (cube.center.z - half, cube.center.z + half);
    let (mut total, mut path) = (Vector2::zeros(), 0.0);
    let mut apply = |cube: &mut CubePose, d: Vector2<f64>| {
        cube.center.x += d.x;
        cube.center.y += d.y;
        total += d;
        path += d.norm();
    };
    if overlap(fz, cube_z) > 1e-9 {
        let pads = finger_pads(cfg, &new.ee, new.width);
        let mut kick = [Vector2::zeros(); 2];
        for _ in 0..2 {
            for (i, pad) in pads.iter().enumerate() {
                if let Some(d) = push_off_rect(cube, half, pad) {
                    kick[i] += d;
                    apply(cube, d);
                    out.pad_touch = true;
                }
            }
        }
        for (i, k) in kick.iter().enumerate() {
            if sliding[i] && k.norm() > 0.0 {
                apply(cube, k.normalize() * cfg.contact.slide_kick_m);
            }
        }
    }
    let hh = cfg.gripper.hand_half_extents_m;
    if overlap((fz.1, fz.1 + 2.0 * hh[2]), cube_z) > 0.0 {
        let hand = Rect {
            center: new.ee.xy(),
            half: Vector2::new(hh[0], hh[1]),
        };
        if let Some(d) = push_off_rect(cube, half, &hand) {
            apply(cube, d);
            out.hand_touch = true;
        }
    }
    (total, path)
}

/// The coast after a push: a cube pushed last tick with velocity `v` (world xy, m/s) that no
/// longer touches the hand slides on along `v` until the table's Coulomb friction stops it,
/// `|v|² / (2 μ g)` with μ = `contact.cube_table_friction`. Returns the distance (m).
fn coast(cfg: &Config, cube: &mut CubePose, v: Vector2<f64>) -> f64 {
    let speed = v.norm();
    if speed <= 0.0 {
        return 0.0;
    }
    let d = speed * speed / (2.0 * cfg.contact.cube_table_friction * GRAVITY_M_S2);
    cube.center.x += v.x / speed * d;
    cube.center.y += v.y / speed * d;
    d
}

/// Standard gravity (m/s²).
const GRAVITY_M_S2: f64 = 9.81;

/// One contact step for a free (not captured) cube. Mutates `cube` and `push_v`, the cube's
/// velocity from a push this tick (the hand's velocity along the push, or the last tick's
/// push velocity less what friction removes in a tick, whichever is faster) (world xy, m/s; the caller keeps it between ticks and
/// zeroes it when the cube is captured); returns what happened. The caller applies
/// `ee_z_floor` to the EE (re-solving IK) and resolves again if needed.
pub fn step(
    cfg: &Config,
    prev: &HandState,
    new: &HandState,
    cube: &mut CubePose,
    push_v: &mut Vector2<f64>,
) -> ContactStep {
    let half = cfg.scene.cube_edge_m / 2.0;
    let top = cube.center.z + half;
    let cube_z = (cube.center.z - half, top);
    let mut out = ContactStep::default();

    // 1. Landing on the top; a pad that overlaps less slides off the edge.
    let (tip_prev, _) = finger_z(cfg, prev.ee.z);
    let fz = finger_z(cfg, new.ee.z);
    let mut sliding = [false; 2];
    if tip_prev >= top - 1e-9 && fz.0 < top {
        for (i, pad) in finger_pads(cfg, &new.ee, new.width).iter().enumerate() {
            if let Some(push) = push_off_rect(cube, half, pad) {
                out.pad_touch = true;
                if push.norm() > cfg.contact.edge_slip_m {
                    out.ee_z_floor = Some(top + cfg.gripper.finger_tip_below_ee_m);
                } else {
                    sliding[i] = true;
                }
            }
        }
    }
    let ee_z = out.ee_z_floor.map_or(new.ee.z, |f| new.ee.z.max(f));
    let fz = finger_z(cfg, ee_z);
    let z_ov = overlap(fz, cube_z);

    // 2. Closing around a cube between the pads.
    if new.width < prev.width && close_on(cfg, new, cube, z_ov, &mut out).is_some() {
        *push_v = Vector2::zeros();
        return out;
    }

    // 3. Pushes, or the coast after the last one.
    let (moved, path) = push_aside(cfg, new, cube, fz, sliding, &mut out);
    if path > 0.0 {
        out.push_m = path;
        let dir = moved.try_normalize(1e-12).unwrap_or_else(Vector2::zeros);
        // The cube moves with the hand, but a hand that slows faster than the table's
        // friction can brake the cube leaves it sliding at that slower decay.
        let hand_v = (new.ee.xy() - prev.ee.xy()) / cfg.dt();
        let braked = push_v.norm() - cfg.contact.cube_table_friction * GRAVITY_M_S2 * cfg.dt();
        *push_v = dir * hand_v.dot(&dir).max(braked).max(0.0);
    } else {
        out.push_m = coast(cfg, cube, *push_v);
        *push_v = Vector2::zeros();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_at(x: f64, y: f64, yaw: f64) -> CubePose {
        CubePose {
            center: Vector3::new(x, y, 0.02),
            yaw,
        }
    }

    #[test]
    fn rect_push_separates_exactly() {
        let c = cube_at(0.0, 0.0, 0.0);
        // A pad whose inner face lies 5 mm inside the +y face.
        let pad = Rect {
            center: Vector2::new(0.0, 0.022),
            half: Vector2::new(0.0087, 0.007),
        };
        let d = push_off_rect(&c, 0.02, &pad).unwrap();
        assert!((d.y + 0.005).abs() < 1e-12 && d.x.abs() < 1e-12, "{d:?}");
        let apart = Rect {
            center: Vector2::new(0.0, 0.0271),
            ..pad
        };
        assert!(push_off_rect(&c, 0.02, &apart).is_none());
    }

    #[test]
    fn a_yawed_cube_is_separated_along_its_own_face_normal() {
        // 45°: the corner points along +y; a pad just over the corner's tip pushes the cube
        // along −y by the corner's depth into the pad (the pad's axis is the smallest).
        let c = cube_at(0.0, 0.0, std::f64::consts::FRAC_PI_4);
        let tip = 0.02 * std::f64::consts::SQRT_2;
        let pad = Rect {
            center: Vector2::new(0.0, tip - 0.001 + 0.007),
            half: Vector2::new(0.0087, 0.007),
        };
        let d = push_off_rect(&c, 0.02, &pad).unwrap();
        assert!((d.y + 0.001).abs() < 1e-9 && d.x.abs() < 1e-9, "{d:?}");
        // Beside the corner, clear of the slanted faces: no contact.
        let beside = Rect {
            center: Vector2::new(0.02, tip - 0.001 + 0.007),
            ..pad
        };
        assert!(push_off_rect(&c, 0.02, &beside).is_none());
    }

    #[test]
    fn contact_patches_follow_the_band_and_the_yaw() {
        // Square cube centred, band at the centre: both patches span the whole band.
        let s = squeeze(&cube_at(0.0, 0.0, 0.0), 0.02, 0.0, 0.0087, 0.0045).unwrap();
        assert!((s.patch.0 - 0.0174).abs() < 1e-12 && (s.patch.1 - 0.0174).abs() < 1e-12);
        assert!((s.y.0 + 0.02).abs() < 1e-12 && (s.y.1 - 0.02).abs() < 1e-12);
        // Band 25 mm off the centre: 3.7 mm of the face left inside it.
        let s = squeeze(&cube_at(0.0, 0.0, 0.0), 0.02, 0.025, 0.0087, 0.0045).unwrap();
        assert!((s.patch.0 - 0.0037).abs() < 1e-12, "{}", s.patch.0);
        // 45°: the corner's patch is 2 × depth wide.
        let s = squeeze(
            &cube_at(0.0, 0.0, std::f64::consts::FRAC_PI_4),
            0.02,
            0.0,
            0.0087,
            0.0045,
        )
        .unwrap();
        assert!((s.patch.0 - 0.009).abs() < 1e-12, "{}", s.patch.0);
        // A band clear of the cube.
        assert!(squeeze(&cube_at(0.0, 0.0, 0.0), 0.02, 0.04, 0.0087, 0.0045).is_none());
    }
}
