//! The three uncertainty- and registration-based retargeters: ICP accuracy and its rigid
//! solve, the particle filter's resampling, convergence and teleport recovery, UAR margins,
//! and whole episodes in every mode.

use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use ulag::backend::Backend;
use ulag::backend::{CpuBackend, PfTask};
use ulag::perception::icp::{register, rigid_solve, IcpParams};
use ulag::perception::pf::{ess, systematic_indices, PfBatch, PfJob, PfParams};
use ulag::pipeline::{Model, SkipReason};
use ulag::retarget::{uar_margins, Needs};
use ulag::sim::rng::Stream;
use ulag::{run_episode, Config, EpisodeSpec, Mode, RunOptions};

/// 600 points (as many as a capture at the default camera holds) drawn uniformly on a 4 cm cube's five upper faces (the bottom rests on the
/// table), centred at `c` (world, m). Random rather than gridded: regular grids give
/// point-to-point ICP lattice-aligned local minima that real captures do not have.
fn cube_cloud(c: Vector3<f64>) -> Vec<Vector3<f64>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(77);
    let h = 0.02;
    (0..600)
        .map(|_| {
            let (u, v) = (rng.random_range(-h..h), rng.random_range(-h..h));
            let p = match rng.random_range(0..5) {
                0 => Vector3::new(u, v, h),
                1 => Vector3::new(h, u, v),
                2 => Vector3::new(-h, u, v),
                3 => Vector3::new(u, h, v),
                _ => Vector3::new(u, -h, v),
            };
            p + c
        })
        .collect()
}

fn f32s(v: &[Vector3<f64>]) -> Vec<[f32; 3]> {
    v.iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect()
}

#[test]
fn icp_recovers_in_plane_shifts_and_yaws() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let params = IcpParams {
        max_dist: 0.05,
        max_iters: 30,
        tolerance: 1e-6,
    };
    for noisy in [false, true] {
        for trial in 0..16 {
            let centre = Vector3::new(0.0, 0.0, 0.02);
            let src = cube_cloud(centre);
            let ang = rng.random_range(0.0..std::f64::consts::TAU);
            let shift = rng.random_range(0.0..0.03);
            let yaw = rng.random_range(-20f64..20.0).to_radians();
            let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
            let t = centre + Vector3::new(shift * ang.cos(), shift * ang.sin(), 0.0) - rot * centre;
            // Depth-camera noise: σ = 1 mm along the ray from the default camera.
            let cam = Vector3::from(Config::default().camera.position_m);
            let mut noise = |p: Vector3<f64>| {
                if noisy {
                    let (u1, u2): (f64, f64) =
                        (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
                    let n = 0.001 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    p + (p - cam).normalize() * n
                } else {
                    p
                }
            };
            let dst: Vec<_> = src.iter().map(|p| noise(rot * p + t)).collect();
            // The target (the fresh capture) carries the sensor noise.
            let r = register(&CpuBackend, f32s(&src), f32s(&dst), params).unwrap();
            let m = r.matrix();
            let te = (m.fixed_view::<3, 1>(0, 3).into_owned() - t).norm();
            let d = m.fixed_view::<3, 3>(0, 0) * rot.transpose();
            let re = ((d.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
            assert!(r.fallback.is_none());
            assert!(
                te < 1e-3,
                "noisy={noisy} trial {trial}: translation error {te} m ({shift} m, {yaw} rad)"
            );
            assert!(
                re < 0.5f64.to_radians(),
                "noisy={noisy} trial {trial}: rotation error {re} rad"
            );
            assert!(r.fitness > 0.95 && r.inlier_rmse < if noisy { 0.003 } else { 1e-4 });
        }
    }
}

#[test]
fn icp_degenerate_clouds_are_reported_fallbacks() {
    let p = IcpParams::from_config(&Config::default().icp);
    let r = register(&CpuBackend, vec![[0.0; 3]; 2], vec![[0.0; 3]; 10], p).unwrap();
    assert!(r.fallback.is_some() && r.iterations == 0 && r.matrix() == Matrix4::identity());
    let line: Vec<[f32; 3]> = (0..20).map(|i| [i as f32 * 0.001, 0.0, 0.0]).collect();
    let r = register(&CpuBackend, line.clone(), line, p).unwrap();
    assert!(
        r.fallback.as_deref().unwrap().contains("degenerate"),
        "{r:?}"
    );
    assert!(r.transform.iter().flatten().all(|v| v.is_finite()));
    // Clouds 20 cm apart: no correspondence within 3 cm.
    let a = f32s(&cube_cloud(Vector3::zeros()));
    let b = f32s(&cube_cloud(Vector3::new(0.2, 0.0, 0.0)));
    let r = register(&CpuBackend, a, b, p).unwrap();
    assert_eq!(r.fitness, 0.0);
    assert!(r.fallback.unwrap().contains("correspondences"));
}

fn arb_rotation() -> impl Strategy<Value = Matrix3<f64>> {
    (-3.1f64..3.1, -3.1f64..3.1, -3.1f64..3.1)
        .prop_map(|(a, b, c)| Rotation3::from_euler_angles(a, b, c).into_inner())
}

proptest! {
    #[test]
    fn rigid_solve_is_a_proper_rotation(pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 3..40),
                                        dst in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 40)) {
        let src: Vec<Vector3<f64>> = pts.iter().map(|&(x, y, z)| Vector3::new(x, y, z)).collect();
        let dst: Vec<Vector3<f64>> = dst[..src.len()].iter().map(|&(x, y, z)| Vector3::new(x, y, z)).collect();
        if let Some(m) = rigid_solve(&src, &dst) {
            let r = m.fixed_view::<3, 3>(0, 0).into_owned();
            prop_assert!((r.determinant() - 1.0).abs() < 1e-9);
            prop_assert!((r * r.transpose() - Matrix3::identity()).abs().max() < 1e-9);
        }
    }

    #[test]
    fn rigid_solve_is_exact_without_noise(pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 4..40),
                                          rot in arb_rotation(), t in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)) {
        let src: Vec<Vector3<f64>> = pts.iter().map(|&(x, y, z)| Vector3::new(x, y, z)).collect();
        let t = Vector3::new(t.0, t.1, t.2);
        let dst: Vec<Vector3<f64>> = src.iter().map(|p| rot * p + t).collect();
        // Skip (nearly) degenerate draws: the solve rightly refuses them.
        if let Some(m) = rigid_solve(&src, &dst) {
            let c = src.iter().sum::<Vector3<f64>>() / src.len() as f64;
            let spread: f64 = src.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / src.len() as f64;
            prop_assume!(spread > 1e-3);
            prop_assert!((m.fixed_view::<3, 3>(0, 0) - rot).abs().max() < 1e-6);
            prop_assert!((m.fixed_view::<3, 1>(0, 3) - t).abs().max() < 1e-6);
        }
    }
}

#[test]
fn low_variance_resampling_counts_and_bounds() {
    let w = [0.5f32, 0.25, 0.125, 0.0625, 0.0625, 0.0, 0.0, 0.0];
    for r in [0.0f32, 0.03, 0.0624, 0.124] {
        let idx = systematic_indices(&w, r);
        for (i, wi) in w.iter().enumerate() {
            let count = idx.iter().filter(|&&j| j as usize == i).count() as f32;
            assert!(
                (count - 8.0 * wi).abs() <= 1.0,
                "r {r}: index {i} drawn {count} times for weight {wi}"
            );
        }
    }
    // Weights whose float sum falls short of 1: the index must not run past the end.
    let n = 128;
    let short = vec![0.999f32 / n as f32; n];
    let idx = systematic_indices(&short, 0.999 / n as f32);
    assert_eq!(idx.len(), n);
    assert!(idx.iter().all(|&i| (i as usize) < n));
    assert_eq!(*idx.last().unwrap() as usize, n - 1);
    assert!((ess(&vec![1.0 / n as f32; n]) - n as f32).abs() < 1e-3);
    let mut one_hot = vec![0.0f32; n];
    one_hot[17] = 1.0;
    assert_eq!(ess(&one_hot), 1.0);
}

fn params() -> (PfParams, Config) {
    let cfg = Config::default();
    (PfParams::from_config(&cfg.pf), cfg)
}

/// A PF job for a measurement of `truth` with 1 mm noise; σ as the pipeline computes it for
/// a clean 4 cm cube cloud (σ_xy ≈ 11.5 mm, σ_z ≈ 11 mm).
fn job(cfg: &Config, p: &PfParams, truth: Vector3<f64>, tick: u32, rng: &mut impl Rng) -> PfJob {
    let z: [f32; 3] =
        std::array::from_fn(|k| (truth[k] + rng.random_range(-0.0017..0.0017)) as f32);
    PfJob {
        offset: 0,
        seed: 1,
        episode: 2,
        tick,
        z,
        dt: 0.1,
        sigma: p.obs_sigma(cfg.pf.obs_sigma_scale, 0.0115, 0.011),
        use_z: 1.0,
    }
}

fn mean_err(pf: &PfBatch, truth: Vector3<f64>) -> f64 {
    let b = pf.belief(0);
    assert!(b.mean.iter().all(|v| v.is_finite()) && b.cov.iter().flatten().all(|v| v.is_finite()));
    (Vector3::from(b.mean) - truth).norm()
}

#[test]
fn pf_converges_on_a_static_cube_and_recovers_from_a_teleport() {
    let (p, cfg) = params();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let truth = Vector3::new(0.03, -0.02, 0.02);
    let mut pf = PfBatch::new(1, p.particles);
    // A prior 2 cm off, 1 cm wide in x, y.
    let prior = PfJob {
        z: [(truth.x + 0.02) as f32, truth.y as f32, truth.z as f32],
        sigma: [0.01, 0.01, 0.002],
        ..job(&cfg, &p, truth, 0, &mut rng)
    };
    CpuBackend_seed(&mut pf, &prior);
    assert!(mean_err(&pf, truth) > 0.015);
    for tick in 1..=4 {
        let j = job(&cfg, &p, truth, tick * 10, &mut rng);
        CpuBackend
            .pf_update(&p, &mut PfTask::of(&mut pf, &[j]))
            .unwrap();
    }
    let e = mean_err(&pf, truth);
    assert!(e < 0.002, "after 4 captures the belief is {e} m off");
    let moved = truth + Vector3::new(-0.06, 0.08, 0.0);
    let mut reseeded = false;
    for tick in 5..=7 {
        let j = job(&cfg, &p, moved, tick * 10, &mut rng);
        reseeded |= CpuBackend
            .pf_update(&p, &mut PfTask::of(&mut pf, &[j]))
            .unwrap()[0]
            .reseeded;
    }
    assert!(reseeded, "a 10 cm teleport is recognised");
    let e = mean_err(&pf, moved);
    assert!(
        e < 0.002,
        "3 captures after a 10 cm teleport the belief is {e} m off"
    );
}

#[allow(non_snake_case)]
fn CpuBackend_seed(pf: &mut PfBatch, j: &PfJob) {
    CpuBackend
        .pf_seed(
            &mut PfTask::of(pf, std::slice::from_ref(j)),
            Stream::PfInit,
            3,
        )
        .unwrap();
}

#[test]
fn pf_ignores_an_outlying_z_and_keeps_the_table_height() {
    let (p, cfg) = params();
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let truth = Vector3::new(0.0, 0.0, 0.02);
    let mut pf = PfBatch::new(1, p.particles);
    CpuBackend_seed(&mut pf, &job(&cfg, &p, truth, 0, &mut rng));
    for tick in 1..=3 {
        CpuBackend
            .pf_update(
                &p,
                &mut PfTask::of(&mut pf, &[job(&cfg, &p, truth, tick * 10, &mut rng)]),
            )
            .unwrap();
    }
    // The top face is occluded: the proxy's z comes out 2.5 cm low, x, y jump by 8 cm.
    let mut j = job(
        &cfg,
        &p,
        truth + Vector3::new(0.08, 0.0, -0.025),
        40,
        &mut rng,
    );
    j.dt = 0.41;
    let rep = CpuBackend
        .pf_update(&p, &mut PfTask::of(&mut pf, &[j]))
        .unwrap()[0];
    assert!(rep.reseeded && rep.z_outlier);
    let b = pf.belief(0);
    assert!((b.mean[2] - 0.02).abs() < 0.002, "z belief {}", b.mean[2]);
    assert!((b.mean[0] - 0.08).abs() < 0.003, "x belief {}", b.mean[0]);
}

#[test]
fn uar_margins_grow_with_dispersion_within_clamps() {
    let cfg = Config::default();
    let mut last = uar_margins(&cfg, 0.0);
    assert_eq!(
        (last.hover, last.approach, last.lift),
        (
            cfg.offsets.hover_m,
            cfg.offsets.approach_m,
            cfg.offsets.lift_m
        )
    );
    for i in 1..200 {
        let m = uar_margins(&cfg, i as f64 * 0.0005);
        assert!(m.hover >= last.hover && m.approach >= last.approach && m.lift >= last.lift);
        assert!(
            m.hover <= cfg.uar.hover_max_m
                && m.approach <= cfg.uar.approach_max_m
                && m.lift <= cfg.uar.lift_max_m
        );
        last = m;
    }
    assert_eq!(last.hover, cfg.uar.hover_max_m);
    let m = uar_margins(&cfg, 0.0115);
    assert!((m.hover - (cfg.offsets.hover_m + cfg.uar.lambda * 0.0115)).abs() < 1e-12);
    assert!((m.lift - (cfg.offsets.lift_m + 0.5 * cfg.uar.lambda * 0.0115)).abs() < 1e-12);
    assert_eq!(uar_margins(&cfg, f64::NAN), uar_margins(&cfg, 0.0));
}

fn spec(mode: Mode, shift_cm: f64, lag_ms: f64, seed: u32) -> EpisodeSpec {
    EpisodeSpec::new(mode, shift_cm, lag_ms, 0, seed)
}

#[test]
fn every_mode_runs_whole_episodes_with_a_logged_outcome() {
    let m = Model::new(Config::default()).unwrap();
    for mode in Mode::ALL {
        let mut ok = 0;
        for seed in 0..20 {
            let r = run_episode(
                &m,
                spec(mode.clone(), 4.0, 200.0, seed),
                &RunOptions::default(),
            )
            .unwrap()
            .record;
            assert!(
                r.ticks > 0 && r.ee_travel_m.is_finite() && r.final_error_m.is_finite(),
                "{mode} seed {seed}: {r:?}"
            );
            assert_eq!(
                r.retarget_latency_ms,
                Some(200.0),
                "{mode} seed {seed}: the update happens after the lag"
            );
            match mode {
                Mode::Icp => assert!(r.icp_fitness.is_some() || r.guard_rejected),
                Mode::UarPf => assert!(r.pf_ess.is_some() || r.guard_rejected),
                _ => {}
            }
            ok += r.success as u32;
        }
        println!("{mode}: {ok}/20 at (4 cm, 200 ms)");
    }
}

#[test]
fn each_mode_declares_what_it_needs() {
    let needs = |retargets, approach_captures, icp_registration, pf_belief| Needs {
        retargets,
        approach_captures,
        icp_registration,
        pf_belief,
        pf_velocity: false,
    };
    let expected = [
        (Mode::None, needs(false, false, false, false)),
        (Mode::Nearest, needs(true, false, false, false)),
        (Mode::Icp, needs(true, true, true, false)),
        (Mode::Uar, needs(true, false, false, false)),
        (Mode::UarPf, needs(true, true, false, true)),
        (
            Mode::UarPfCv,
            Needs {
                pf_velocity: true,
                ..needs(true, true, false, true)
            },
        ),
    ];
    assert_eq!(expected.len(), Mode::ALL.len());
    let model = Model::new(Config::default()).unwrap();
    for (mode, want) in expected {
        assert_eq!(model.retargeter(&mode).unwrap().needs(), want, "{mode}");
    }
}

#[test]
fn the_pipeline_computes_what_each_mode_needs_and_nothing_else() {
    let m = Model::new(Config::clean()).unwrap();
    for mode in Mode::ALL {
        let needs = m.retargeter(&mode).unwrap().needs();
        for seed in 0..6 {
            let out = run_episode(
                &m,
                spec(mode.clone(), 4.0, 200.0, seed),
                &RunOptions::default(),
            )
            .unwrap();
            let (r, report) = (&out.record, out.retarget.as_ref().expect("the update ran"));
            // Clean sensor: the plan comes from the first capture, then approach captures
            // (if needed) and the one fresh capture.
            let captures = out.points_per_capture.len();
            assert_eq!(
                captures > 2,
                needs.approach_captures,
                "{mode} seed {seed}: {captures} captures"
            );
            assert!(
                r.icp_fitness.is_none() || needs.icp_registration,
                "{mode} seed {seed}"
            );
            assert!(r.pf_ess.is_none() || needs.pf_belief, "{mode} seed {seed}");
            if report.skipped.is_none() {
                assert!(needs.retargets, "{mode} seed {seed}: {report:?}");
                assert_eq!(
                    r.icp_fitness.is_some(),
                    needs.icp_registration,
                    "{mode} seed {seed}"
                );
                assert_eq!(r.pf_ess.is_some(), needs.pf_belief, "{mode} seed {seed}");
            }
            if !needs.retargets {
                assert!(
                    report.goals_after.is_none(),
                    "{mode} seed {seed}: {report:?}"
                );
                assert!(
                    matches!(
                        &report.skipped,
                        Some(SkipReason::KeepsStaleGoals(m)) if *m == mode
                    ) || report.skipped == Some(SkipReason::GraspedDuringLag),
                    "{mode} seed {seed}: {:?}",
                    report.skipped
                );
            }
        }
    }
}

#[test]
fn every_retargeter_beats_none_at_large_shifts_with_a_clean_sensor() {
    let m = Model::new(Config::clean()).unwrap();
    for shift in [6.0, 8.0, 10.0] {
        let count = |mode: &Mode| {
            (0..16)
                .filter(|&s| {
                    run_episode(
                        &m,
                        spec(mode.clone(), shift, 200.0, s),
                        &RunOptions::default(),
                    )
                    .unwrap()
                    .record
                    .success
                })
                .count()
        };
        let none = count(&Mode::None);
        for mode in [Mode::Nearest, Mode::Icp, Mode::Uar, Mode::UarPf] {
            let k = count(&mode);
            assert!(k > none, "{mode} {k}/16 vs none {none}/16 at {shift} cm");
        }
    }
}

#[test]
fn kd_tree_nearest_neighbours_equal_brute_force() {
    use ulag::perception::kdtree::{nearest_neighbours_kd, nearest_neighbours_ref, NnHints};
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    for trial in 0..40 {
        let n = rng.random_range(1..400);
        let m = rng.random_range(1..400);
        let scale = rng.random_range(0.005..0.2f32);
        // Quantised coordinates make exact ties likely, to exercise the tie rule.
        let quantum = if trial % 2 == 0 { 200.0 } else { 1e5 };
        let pt = |rng: &mut rand::rngs::StdRng| -> [f32; 3] {
            std::array::from_fn(|_| {
                (rng.random_range(-1.0..1.0f32) * scale * quantum).round() / quantum
            })
        };
        let mut q: Vec<[f32; 3]> = (0..n).map(|_| pt(&mut rng)).collect();
        let mut r: Vec<[f32; 3]> = (0..m).map(|_| pt(&mut rng)).collect();
        if trial == 3 {
            // Duplicated reference points: every query ties.
            r = r.iter().flat_map(|p| [*p, *p]).collect();
        }
        if trial == 5 {
            // A query that is not a point matches nothing.
            q[0] = [f32::NAN, 0.0, 0.0];
        }
        for max_d in [0.0f32, 0.003, 0.03, 1.0, f32::INFINITY] {
            let max_d2 = max_d * max_d;
            let a = nearest_neighbours_ref(&q, &r, max_d2);
            let b = nearest_neighbours_kd(&q, &r, max_d2, None);
            assert_eq!(a, b, "trial {trial}, radius {max_d}");
            // The state carried between searches never changes an answer: move the queries
            // by small and large steps (as ICP does) and search again with it.
            let mut hints = NnHints::default();
            for step in 0..6 {
                let a = nearest_neighbours_ref(&q, &r, max_d2);
                let c = nearest_neighbours_kd(&q, &r, max_d2, Some(&mut hints));
                assert_eq!(
                    a, c,
                    "trial {trial}, radius {max_d}, step {step} with state"
                );
                let jump = [1e-4f32, 3e-3, 0.0, 0.05, 1e-6, 0.0][step];
                let shift: [f32; 3] = std::array::from_fn(|_| rng.random_range(-jump..=jump));
                for p in q.iter_mut() {
                    for k in 0..3 {
                        p[k] += shift[k] + rng.random_range(-jump..=jump) * 0.1;
                    }
                }
            }
            // State made on another reference cloud is not trusted.
            let other: Vec<[f32; 3]> = (0..m).map(|_| pt(&mut rng)).collect();
            let a = nearest_neighbours_ref(&q, &other, max_d2);
            let c = nearest_neighbours_kd(&q, &other, max_d2, Some(&mut hints));
            assert_eq!(
                a, c,
                "trial {trial}, radius {max_d}, state of another cloud"
            );
        }
    }
}
