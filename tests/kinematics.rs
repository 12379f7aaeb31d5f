//! Panda FK against the checked neutral pose, and FK∘IK round trips over the whole workspace
//! the grid can reach.

use nalgebra::Vector3;
use ulag::pipeline::Model;
use ulag::sim::robot::{
    forward, jacobian, rotation_error, solve_ik, top_down, IkParams, JOINT_LIMITS,
};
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
                let ik = IkParams {
                    max_iters: 500,
                    ..model.ik
                };
                let sol = solve_ik(
                    &ik,
                    &model.base,
                    &cfg.robot.neutral_q_rad,
                    &target,
                    &top_down(),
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
        let sol = solve_ik(&model.ik, &model.base, &q, &x, &top_down());
        q = sol.q;
        assert!(
            sol.pos_err < 1e-5,
            "tracking error {} at {x:?}",
            sol.pos_err
        );
    }
    assert!((forward(&q, &model.base).ee.pos - goal).norm() < 1e-5);
}

#[test]
fn model_ik_params_are_the_robot_section() {
    let mut cfg = Config::default();
    cfg.robot.ik_damping = 0.03;
    cfg.robot.ik_max_iters = 17;
    cfg.robot.ik_tolerance_m = 2e-6;
    cfg.robot.ik_orientation_tolerance_rad = 3e-5;
    cfg.robot.ik_nullspace_gain = 0.07;
    cfg.robot.neutral_q_rad[0] = 0.1;
    let ik = Model::new(cfg.clone()).unwrap().ik;
    assert_eq!(
        ik,
        IkParams {
            damping: 0.03,
            max_iters: 17,
            tolerance_m: 2e-6,
            orientation_tolerance_rad: 3e-5,
            nullspace_gain: 0.07,
            neutral_q_rad: cfg.robot.neutral_q_rad,
        }
    );
}

#[test]
fn neutral_pose_is_top_down() {
    let cfg = Config::default();
    let fk = forward(&cfg.robot.neutral_q_rad, &Vector3::zeros());
    let err = rotation_error(&top_down(), &fk.ee.rot).norm();
    assert!(
        err < 0.01,
        "neutral EE orientation is {err} rad from top-down"
    );
}

#[test]
fn rotation_error_is_the_rotation_vector() {
    let target = top_down();
    for angle in [0.0, 1e-12, 1e-6, 0.3, 3.0, std::f64::consts::PI] {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        let r = nalgebra::Rotation3::from_scaled_axis(axis * angle).into_inner();
        let e = rotation_error(&target, &(r.transpose() * target));
        assert!(e.iter().all(|x| x.is_finite()));
        assert!((e.norm() - angle).abs() < 1e-9, "{angle}: {}", e.norm());
        if angle > 1e-3 {
            assert!((e.normalize().dot(&axis).abs() - 1.0).abs() < 1e-9);
        }
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let q = Config::default().robot.neutral_q_rad;
    let j = jacobian(&forward(&q, &Vector3::zeros()));
    let h = 1e-6;
    for i in 0..7 {
        let mut qp = q;
        qp[i] += h;
        let d =
            (forward(&qp, &Vector3::zeros()).ee.pos - forward(&q, &Vector3::zeros()).ee.pos) / h;
        for r in 0..3 {
            assert!((d[r] - j[(r, i)]).abs() < 1e-5, "J[{r},{i}]");
        }
    }
}
