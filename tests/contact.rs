//! The contact model's behaviours: landing on the top, sliding off an edge, pushing sideways
//! and coasting, capturing a centred cube, not capturing an off-centre one, yawed cubes.

use nalgebra::{Vector2, Vector3};
use ulag::sim::contact::{step, ContactStep, GraspEvent, HandState};
use ulag::sim::scene::CubePose;
use ulag::Config;

fn cube() -> CubePose {
    CubePose {
        center: Vector3::new(0.0, 0.0, 0.02),
        yaw: 0.0,
    }
}

/// One step from rest (no push velocity carried in).
fn step1(cfg: &Config, prev: &HandState, new: &HandState, c: &mut CubePose) -> ContactStep {
    step(cfg, prev, new, c, &mut Vector2::zeros())
}

/// The EE y at which the −y pad's footprint overlaps the cube's +y edge by `ov` (m).
fn ee_y_for_overlap(cfg: &Config, ov: f64) -> f64 {
    cfg.gripper.max_width_m / 2.0 + cfg.gripper.pad_thickness_m + 0.02 - ov
}

/// Lower the open hand at `ee_y` from just above to just below the top landing height.
fn descend(cfg: &Config, ee_y: f64, c: &mut CubePose) -> ContactStep {
    let w = cfg.gripper.max_width_m;
    let tip = cfg.gripper.finger_tip_below_ee_m;
    let prev = HandState {
        ee: Vector3::new(0.0, ee_y, 0.04 + tip + 0.001),
        width: w,
    };
    let new = HandState {
        ee: Vector3::new(0.0, ee_y, 0.04 + tip - 0.002),
        width: w,
    };
    step1(cfg, &prev, &new, c)
}

#[test]
fn finger_lowered_onto_the_top_stops_on_it() {
    let cfg = Config::default();
    let tip = cfg.gripper.finger_tip_below_ee_m;
    // The −y pad fully over the top face.
    let mut c = cube();
    let s = descend(&cfg, ee_y_for_overlap(&cfg, 0.014), &mut c);
    let floor = s.ee_z_floor.expect("the finger lands on the top");
    assert!(
        (floor - (0.04 + tip)).abs() < 1e-12,
        "the tip rests on the top plane: {floor}"
    );
    assert_eq!(c, cube(), "landing does not move the cube");
    assert_eq!(s.push_m, 0.0);
}

#[test]
fn a_pad_over_the_edge_slides_off_and_kicks_the_cube() {
    let cfg = Config::default();
    // 3 mm of pad over the edge (≤ edge_slip_m): the pad slides down beside the cube and
    // pushes it away by the overlap plus the measured kick.
    let mut c = cube();
    let s = descend(&cfg, ee_y_for_overlap(&cfg, 0.003), &mut c);
    assert!(s.ee_z_floor.is_none());
    let want = 0.003 + cfg.contact.slide_kick_m;
    assert!((s.push_m - want).abs() < 1e-12, "{} vs {want}", s.push_m);
    assert!(
        (c.center.y + want).abs() < 1e-12,
        "pushed along −y: {:?}",
        c.center
    );
}

#[test]
fn finger_swept_sideways_into_the_cube_pushes_it_then_it_coasts() {
    let cfg = Config::default();
    let w = cfg.gripper.max_width_m;
    let off = w / 2.0;
    // Low sweep along world y (the closing axis): the −y pad's outer face drives into the
    // cube's +y face.
    let z = 0.02 + cfg.gripper.finger_tip_below_ee_m;
    let mut c = cube();
    let y0 = off + cfg.gripper.pad_thickness_m + 0.02 + 0.001;
    let prev = HandState {
        ee: Vector3::new(0.0, y0, z),
        width: w,
    };
    let new = HandState {
        ee: Vector3::new(0.0, y0 - 0.004, z),
        width: w,
    };
    let mut v = Vector2::zeros();
    let s = step(&cfg, &prev, &new, &mut c, &mut v);
    assert!(s.ee_z_floor.is_none());
    assert!((s.push_m - 0.003).abs() < 1e-12, "pushed {} m", s.push_m);
    assert!(
        (c.center.y + 0.003).abs() < 1e-12,
        "along −y: {:?}",
        c.center
    );
    assert_eq!(c.center.z, 0.02, "pushes never lift or sink the cube");
    // The hand moved 4 mm in a tick: the cube now slides at 0.4 m/s along −y.
    assert!((v.y + 0.004 / cfg.dt()).abs() < 1e-9 && v.x == 0.0, "{v:?}");
    // The hand stops: the cube coasts on v² / (2 μ g).
    let y1 = c.center.y;
    let s2 = step(&cfg, &new, &new, &mut c, &mut v);
    let coast = 0.4f64.powi(2) / (2.0 * cfg.contact.cube_table_friction * 9.81);
    assert!((s2.push_m - coast).abs() < 1e-9, "{} vs {coast}", s2.push_m);
    assert!((c.center.y - (y1 - coast)).abs() < 1e-9);
    assert_eq!(v, Vector2::zeros(), "the coast ends the slide");
    // A sweep along x straddles the cube: the pads pass on either side.
    let mut c = cube();
    let prev = HandState {
        ee: Vector3::new(0.05, 0.0, z),
        width: w,
    };
    let new = HandState {
        ee: Vector3::new(0.0, 0.0, z),
        width: w,
    };
    let s = step1(&cfg, &prev, &new, &mut c);
    assert_eq!(s.push_m, 0.0);
    assert_eq!(c, cube());
}

/// Close the gripper around the cube from fully open at EE `ee`; return the first grasp event.
fn close_at(cfg: &Config, ee: Vector3<f64>, c: &mut CubePose) -> Option<GraspEvent> {
    let mut w = cfg.gripper.max_width_m;
    while w > 0.0 {
        let nw = (w - 0.002).max(0.0);
        let s = step1(
            cfg,
            &HandState { ee, width: w },
            &HandState { ee, width: nw },
            c,
        );
        if s.grasp.is_some() {
            return s.grasp;
        }
        w = nw;
    }
    None
}

#[test]
fn closing_captures_within_the_pad_band_and_pinches_beyond_it() {
    let cfg = Config::default();
    let z = 0.04 - cfg.offsets.approach_m;
    let mut c = cube();
    c.center.y = 0.006; // off-centre along the closing axis: the pads centre it
    assert_eq!(
        close_at(&cfg, Vector3::new(0.0, 0.0, z), &mut c),
        Some(GraspEvent::Captured)
    );
    assert!(
        c.center.y.abs() < 1e-12,
        "the pads centre the cube between them"
    );
    // Half a cube off along x (2 cm): the 8.7 mm half-pad still covers 8.7 mm of the face.
    let mut c = cube();
    assert_eq!(
        close_at(&cfg, Vector3::new(0.02, 0.0, z), &mut c),
        Some(GraspEvent::Captured)
    );
    // 2.5 cm off: 3.7 mm of face under the pads, below the 6.2 mm patch: an edge pinch that
    // squeezes the cube out along +x, clear of the pads.
    let mut c = cube();
    assert_eq!(
        close_at(&cfg, Vector3::new(-0.025, 0.0, z), &mut c),
        Some(GraspEvent::EdgePinch)
    );
    assert!(c.center.x > 0.0, "{:?}", c.center);
    // Too high: the pads overlap the cube by 3 mm only.
    let mut c = cube();
    let high = 0.04 - 0.003 + cfg.gripper.finger_tip_below_ee_m;
    assert_eq!(
        close_at(&cfg, Vector3::new(0.0, 0.0, high), &mut c),
        Some(GraspEvent::UnderReach)
    );
}

#[test]
fn a_cube_at_45_degrees_is_held_by_its_corners_only_near_the_pad_centre() {
    let cfg = Config::default();
    let z = 0.04 - cfg.offsets.approach_m;
    let diamond = || CubePose {
        yaw: std::f64::consts::FRAC_PI_4,
        ..cube()
    };
    // Corner within 5 mm of the pad centre: a 9 mm patch (2 × penetration), captured.
    let mut c = diamond();
    assert_eq!(
        close_at(&cfg, Vector3::new(0.005, 0.0, z), &mut c),
        Some(GraspEvent::Captured)
    );
    // 1 cm: the corner lies outside the 8.7 mm half-pad; the pad edge meets the slanted face.
    let mut c = diamond();
    assert_eq!(
        close_at(&cfg, Vector3::new(0.01, 0.0, z), &mut c),
        Some(GraspEvent::EdgePinch)
    );
}
