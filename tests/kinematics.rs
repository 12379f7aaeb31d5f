//! Panda FK against the checked neutral pose, and FK∘IK round trips over the whole workspace
//! the grid can reach.

use nalgebra::Vector3;
use ulag::pipeline::Model;
use ulag::sim::robot::{forward, solve_ik, top_down, JOINT_LIMITS};
use ulag::Config;

#[test]
fn neutral_pose_ee_matches_pybullet() {
    let cfg = Config::default();
    let fk = forward(&cfg.robot.neutral_q_rad, &Vector3::zeros());
    let expected = Vector3::new(0.6384, 0.0, 0.1974);
    let err = (fk.ee.pos - expected).abs().max();
    assert!(
        err <= 1e-4,
        "EE at {:?}, expected {expected:?} (base frame)",
        fk.ee.pos
    );
}

#[test]
fn ik_round_trips_over_every_reachable_goal() {
    let cfg = Config::default();
    let model = Model::new(cfg.clone()).unwrap();
    let s = &cfg.scene;
    let a = s.cube_edge_m;
    let top = a;
    // Every height a goal can take: grasp (nominal and at the table floor), hover, z_safe,
    // and the post-lift / carry height.
    let heights = [
        cfg.gripper.finger_tip_below_ee_m,
        top - cfg.offsets.approach_m,
        top + cfg.offsets.hover_m,
        top + cfg.offsets.hover_m + cfg.offsets.clearance_m,
        top + cfg.offsets.lift_m,
    ];
    let mut worst: f64 = 0.0;
    let mut n = 0;
    let rings = 9;
    for i in 0..=rings {
        let radius = s.reach_radius_m * i as f64 / rings as f64;
        let spokes = if i == 0 { 1 } else { 24 };
        for k in 0..spokes {
            let th = std::f64::consts::TAU * k as f64 / spokes as f64;
            for &z in &heights {
                let target = Vector3::new(
                    s.workspace_center_m[0] + radius * th.cos(),
                    s.workspace_center_m[1] + radius * th.sin(),
                    z,
                );
                let sol = solve_ik(
                    &cfg.robot,
                    &model.base,
                    &cfg.robot.neutral_q_rad,
                    &target,
                    &top_down(),
                    500,
                );
                for (q, (lo, hi)) in sol.q.iter().zip(JOINT_LIMITS) {
                    assert!(*q >= lo && *q <= hi, "joint limit violated at {target:?}");
                }
                let err = (forward(&sol.q, &model.base).ee.pos - target).norm();
                worst = worst.max(err);
                assert!(err < 1e-4, "FK∘IK misses {target:?} by {err} m");
                assert!(
                    sol.rot_err < 1e-3,
                    "orientation off by {} rad at {target:?}",
                    sol.rot_err
                );
                n += 1;
            }
        }
    }
    assert!(n > 1000);
    println!("{n} targets, worst FK∘IK error {worst:.3e} m");
}

#[test]
fn warm_started_ik_tracks_a_servo_path() {
    // The episode's use: 3 mm steps, warm-started, few iterations per tick.
    let cfg = Config::default();
    let model = Model::new(cfg.clone()).unwrap();
    let mut q = cfg.robot.neutral_q_rad;
    let start = forward(&q, &model.base).ee.pos;
    let goal = Vector3::new(-0.1, 0.12, 0.03);
    let mut x = start;
    for _ in 0..200 {
        let d = goal - x;
        let step = if d.norm() > 0.003 {
            d * (0.003 / d.norm())
        } else {
            d
        };
        x += step;
        let sol = solve_ik(
            &cfg.robot,
            &model.base,
            &q,
            &x,
            &top_down(),
            cfg.robot.ik_max_iters,
        );
        q = sol.q;
        assert!(
            sol.pos_err < 1e-5,
            "tracking error {} at {x:?}",
            sol.pos_err
        );
    }
    assert!((forward(&q, &model.base).ee.pos - goal).norm() < 1e-5);
}
