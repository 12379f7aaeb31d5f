//! The simplified, quasi-static, deterministic contact model (DESIGN §2).
//!
//! Bodies: the cube (a box of edge a on the table, yaw ψ about world z), two fingers
//! (vertical cylinders of radius r, from the tips `finger_tip_below_ee_m` below the EE up
//! to the hand) and the hand (a box on the finger tops). Contact assumes the nominal
//! top-down orientation (fingers close along world y), which the IK holds to 1e-5 rad.
//! Each tick, given the hand's previous and new pose and opening:
//!
//! 1. **Landing** — a finger whose tip moves from above the cube's top to below it while
//!    its footprint overlaps the cube's by more than `edge_slip_m` stops on the top: the
//!    EE may not descend below `top + finger_tip_below_ee_m` (a jam / under-reach). With
//!    less overlap the finger slides off the edge and pushes (step 3).
//! 2. **Closing** — while the opening shrinks around a cube that lies between the finger
//!    axes (|dy| < w/2 + r, |dx| < e_x + r, z ranges overlapping), the pads push it towards
//!    the centre; once the gap reaches the cube's width the grasp is decided: captured if
//!    the finger axes lie at least `capture_min_overlap_x_m` inside the cube's face and the
//!    fingers overlap it by `capture_min_overlap_z_m` in z; an *under-reach* if the z
//!    overlap is too small (the pads slip over the top; the cube stays); otherwise an
//!    *edge pinch* that squeezes the cube out along x, clear of the fingers.
//! 3. **Pushes** — any finger or the hand overlapping the cube otherwise moves the cube by
//!    the minimal separating translation in the table plane (pushes translate; they never
//!    rotate the cube or lift it off the table).
//!
//! A captured cube follows the EE rigidly (no slip); a released one drops straight onto
//! the table.

use nalgebra::{Vector2, Vector3};

use crate::config::Config;
use crate::sim::scene::CubePose;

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
}

/// Horizontal half extents of the cube's footprint along world x and y (m).
fn footprint_extents(cube: &CubePose, half: f64) -> (f64, f64) {
    let (s, c) = cube.yaw.sin_cos();
    let e = half * (c.abs() + s.abs());
    (e, e)
}

/// Minimal translation that moves the cube's footprint off a disc (centre `p`, radius r):
/// `None` if they do not overlap. Returned as the cube's displacement (world xy, m).
pub fn push_off_disc(cube: &CubePose, half: f64, p: Vector2<f64>, r: f64) -> Option<Vector2<f64>> {
    let (s, c) = cube.yaw.sin_cos();
    let d = p - cube.center.xy();
    // Disc centre in the cube frame.
    let l = Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
    let q = Vector2::new(l.x.clamp(-half, half), l.y.clamp(-half, half));
    let off = l - q;
    let dist = off.norm();
    let local_push = if dist > 1e-12 {
        if dist >= r {
            return None;
        }
        // Cube moves away from the disc.
        -off / dist * (r - dist)
    } else {
        // Centre inside the square: leave through the nearest face.
        let ex = half - l.x.abs() + r;
        let ey = half - l.y.abs() + r;
        if ex <= ey {
            Vector2::new(-l.x.signum() * ex, 0.0)
        } else {
            Vector2::new(0.0, -l.y.signum() * ey)
        }
    };
    Some(Vector2::new(
        c * local_push.x - s * local_push.y,
        s * local_push.x + c * local_push.y,
    ))
}

/// Minimal translation of the cube's (axis-aligned) footprint off an axis-aligned rectangle
/// (centre `p`, half extents `h`); `None` if they do not overlap.
fn push_off_rect(
    cube: &CubePose,
    e: (f64, f64),
    p: Vector2<f64>,
    h: [f64; 2],
) -> Option<Vector2<f64>> {
    let d = cube.center.xy() - p;
    let ox = e.0 + h[0] - d.x.abs();
    let oy = e.1 + h[1] - d.y.abs();
    if ox <= 0.0 || oy <= 0.0 {
        return None;
    }
    Some(if ox <= oy {
        Vector2::new(if d.x >= 0.0 { ox } else { -ox }, 0.0)
    } else {
        Vector2::new(0.0, if d.y >= 0.0 { oy } else { -oy })
    })
}

/// Overlap of two closed intervals (m, negative if apart).
fn overlap(a: (f64, f64), b: (f64, f64)) -> f64 {
    a.1.min(b.1) - a.0.max(b.0)
}

/// The finger axis positions (world xy) for an EE at `ee` with opening `w`.
pub fn finger_xy(cfg: &Config, ee: &Vector3<f64>, w: f64) -> [Vector2<f64>; 2] {
    let off = w / 2.0 + cfg.gripper.finger_radius_m;
    [
        Vector2::new(ee.x, ee.y + off),
        Vector2::new(ee.x, ee.y - off),
    ]
}

/// z range of the fingers (tip, top) for an EE at height `z` (m).
pub fn finger_z(cfg: &Config, z: f64) -> (f64, f64) {
    let tip = z - cfg.gripper.finger_tip_below_ee_m;
    (tip, tip + cfg.gripper.finger_length_m)
}

/// One contact step for a free (not captured) cube. Mutates `cube`; returns what happened.
/// The caller applies `ee_z_floor` to the EE (re-solving IK) and resolves again if needed.
pub fn step(cfg: &Config, prev: &HandState, new: &HandState, cube: &mut CubePose) -> ContactStep {
    let half = cfg.scene.cube_edge_m / 2.0;
    let r = cfg.gripper.finger_radius_m;
    let top = cube.center.z + half;
    let cube_z = (cube.center.z - half, top);
    let mut out = ContactStep::default();

    // 1. Landing on the top.
    let (tip_prev, _) = finger_z(cfg, prev.ee.z);
    let fz = finger_z(cfg, new.ee.z);
    if tip_prev >= top - 1e-9 && fz.0 < top {
        for p in finger_xy(cfg, &new.ee, new.width) {
            if let Some(push) = push_off_disc(cube, half, p, r) {
                if push.norm() > cfg.contact.edge_slip_m {
                    out.ee_z_floor = Some(top + cfg.gripper.finger_tip_below_ee_m);
                }
            }
        }
    }
    let ee_z = out.ee_z_floor.map_or(new.ee.z, |f| new.ee.z.max(f));
    let fz = finger_z(cfg, ee_z);
    let z_ov = overlap(fz, cube_z);

    // 2. Closing around a cube between the fingers.
    let (ex, ey) = footprint_extents(cube, half);
    let dx = cube.center.x - new.ee.x;
    let dy = cube.center.y - new.ee.y;
    let closing = new.width < prev.width;
    let between = z_ov > 1e-9 && dx.abs() < ex + r && dy.abs() < new.width / 2.0 + r;
    if closing && between {
        if 2.0 * ey >= new.width {
            let ov_x = ex - dx.abs();
            out.grasp = Some(if z_ov < cfg.contact.capture_min_overlap_z_m {
                GraspEvent::UnderReach
            } else if ov_x >= cfg.contact.capture_min_overlap_x_m {
                cube.center.y = new.ee.y;
                GraspEvent::Captured
            } else {
                // Squeezed out along x, clear of the finger cylinders.
                let clear = ex + r + 1e-3;
                cube.center.x = new.ee.x + if dx >= 0.0 { clear } else { -clear };
                GraspEvent::EdgePinch
            });
        } else {
            let lim = new.width / 2.0 - ey;
            let ny = dy.clamp(-lim, lim);
            out.centering_m = (ny - dy).abs();
            cube.center.y = new.ee.y + ny;
        }
        return out;
    }

    // 3. Lateral pushes by the fingers and the hand (two passes settle chained contacts).
    if z_ov > 1e-9 {
        for _ in 0..2 {
            for p in finger_xy(cfg, &new.ee, new.width) {
                if let Some(d) = push_off_disc(cube, half, p, r) {
                    cube.center.x += d.x;
                    cube.center.y += d.y;
                    out.push_m += d.norm();
                }
            }
        }
    }
    let hh = cfg.gripper.hand_half_extents_m;
    let hand_bottom = fz.1;
    if overlap((hand_bottom, hand_bottom + 2.0 * hh[2]), cube_z) > 0.0 {
        let e = footprint_extents(cube, half);
        if let Some(d) = push_off_rect(cube, e, new.ee.xy(), [hh[0], hh[1]]) {
            cube.center.x += d.x;
            cube.center.y += d.y;
            out.push_m += d.norm();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_at(x: f64, y: f64) -> CubePose {
        CubePose {
            center: Vector3::new(x, y, 0.02),
            yaw: 0.0,
        }
    }

    #[test]
    fn disc_push_separates_exactly() {
        let c = cube_at(0.0, 0.0);
        // Disc of radius 0.0075 whose centre is 5 mm inside the +y face's outer band.
        let d = push_off_disc(&c, 0.02, Vector2::new(0.0, 0.025), 0.0075).unwrap();
        assert!((d.y + 0.0025).abs() < 1e-12 && d.x.abs() < 1e-12, "{d:?}");
        assert!(push_off_disc(&c, 0.02, Vector2::new(0.0, 0.03), 0.0075).is_none());
    }
}
