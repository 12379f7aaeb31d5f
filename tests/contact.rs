//! The contact model's four behaviours: landing on the top, pushing sideways, capturing a
//! centred cube, and not capturing an off-centre one.

use nalgebra::Vector3;
use ulag::sim::contact::{step, GraspEvent, HandState};
use ulag::sim::scene::CubePose;
use ulag::Config;

fn cube() -> CubePose {
    CubePose {
        center: Vector3::new(0.0, 0.0, 0.02),
        yaw: 0.0,
    }
}

#[test]
fn finger_lowered_onto_the_top_stops_on_it() {
    let cfg = Config::default();
    let w = cfg.gripper.max_width_m;
    // EE offset along y so that one finger (at y = ee_y − w/2 − r) sits over the cube's middle.
    let ee_y = w / 2.0 + cfg.gripper.finger_radius_m;
    let mut c = cube();
    let tip = cfg.gripper.finger_tip_below_ee_m;
    let prev = HandState {
        ee: Vector3::new(0.0, ee_y, 0.04 + tip + 0.001),
        width: w,
    };
    let new = HandState {
        ee: Vector3::new(0.0, ee_y, 0.04 + tip - 0.002),
        width: w,
    };
    let s = step(&cfg, &prev, &new, &mut c);
    let floor = s.ee_z_floor.expect("the finger lands on the top");
    assert!(
        (floor - (0.04 + tip)).abs() < 1e-12,
        "the tip rests on the top plane: {floor}"
    );
    assert_eq!(c, cube(), "landing does not move the cube");
    assert_eq!(s.push_m, 0.0);
}

#[test]
fn finger_swept_sideways_into_the_cube_pushes_it() {
    let cfg = Config::default();
    let w = cfg.gripper.max_width_m;
    let r = cfg.gripper.finger_radius_m;
    let off = w / 2.0 + r;
    // Low sweep along world y (the finger axis): the −y finger drives into the cube's +y face.
    let z = 0.02 + cfg.gripper.finger_tip_below_ee_m;
    let mut c = cube();
    let y0 = off + 0.02 + r + 0.001;
    let prev = HandState {
        ee: Vector3::new(0.0, y0, z),
        width: w,
    };
    let new = HandState {
        ee: Vector3::new(0.0, y0 - 0.004, z),
        width: w,
    };
    let s = step(&cfg, &prev, &new, &mut c);
    assert!(s.ee_z_floor.is_none());
    assert!(
        s.push_m > 0.0025 && s.push_m < 0.0035,
        "pushed {} m",
        s.push_m
    );
    assert!(
        c.center.y < -0.0025,
        "the cube moves along −y: {:?}",
        c.center
    );
    assert_eq!(c.center.z, 0.02, "pushes never lift or sink the cube");
    // After the push the finger just touches the face: a second identical step does nothing.
    let mut again = c;
    let s2 = step(&cfg, &new, &new, &mut again);
    assert!(s2.push_m < 1e-9);
    // A sweep along x straddles the cube: the fingers pass on either side.
    let mut c = cube();
    let prev = HandState {
        ee: Vector3::new(0.05, 0.0, z),
        width: w,
    };
    let new = HandState {
        ee: Vector3::new(0.0, 0.0, z),
        width: w,
    };
    let s = step(&cfg, &prev, &new, &mut c);
    assert_eq!(s.push_m, 0.0);
    assert_eq!(c, cube());
}

/// Close the gripper around the cube from fully open at EE `ee`; return the first grasp event.
fn close_at(cfg: &Config, ee: Vector3<f64>, c: &mut CubePose) -> Option<GraspEvent> {
    let mut w = cfg.gripper.max_width_m;
    while w > 0.0 {
        let nw = (w - 0.002).max(0.0);
        let s = step(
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
fn closing_captures_a_centred_cube_but_not_one_3cm_off_along_x() {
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
    let mut c = cube();
    let e = close_at(&cfg, Vector3::new(0.03, 0.0, z), &mut c);
    assert_ne!(
        e,
        Some(GraspEvent::Captured),
        "3 cm off along x is not a grasp"
    );
    // 1.5 cm off: the finger axes lie 5 mm inside the face, less than the 6 mm required.
    let mut c = cube();
    assert_eq!(
        close_at(&cfg, Vector3::new(0.015, 0.0, z), &mut c),
        Some(GraspEvent::EdgePinch)
    );
    // Too high: the pads overlap the cube by 5 mm only.
    let mut c = cube();
    let high = 0.04 - 0.005 + cfg.gripper.finger_tip_below_ee_m;
    assert_eq!(
        close_at(&cfg, Vector3::new(0.0, 0.0, high), &mut c),
        Some(GraspEvent::UnderReach)
    );
}
