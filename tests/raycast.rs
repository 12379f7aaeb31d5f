//! The raycaster against analytic cases, the region of interest against the full frame, and
//! the pose proxy of an unoccluded cube.

mod common;

use common::random_scene;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use ulag::perception::proxy::pose_proxy;
use ulag::sim::camera::{Camera, Roi};
use ulag::sim::raycast::{render, CameraPod, DepthFrame};
use ulag::sim::robot::Pose;
use ulag::sim::scene::{kind, table_and_cube, CubePose, Label, Prim, Scene};
use ulag::sim::sensor::{CaptureKey, Sensor};
use ulag::Config;

/// A 320×240 camera at height `h` looking straight down (image x = world x, image y = −world y).
fn down_camera(h: f64) -> Camera {
    let mut cfg = Config::default().camera;
    cfg.width_px = 320;
    cfg.height_px = 240;
    let mut cam = Camera::new(&cfg);
    cam.world_from_camera = Pose {
        rot: Matrix3::from_columns(&[Vector3::x(), -Vector3::y(), -Vector3::z()]),
        pos: Vector3::new(0.0, 0.0, h),
    };
    cam
}

fn table_scene() -> Scene {
    let mut s = Scene::default();
    s.push(Prim::oriented_box(
        Vector3::new(0.0, 0.0, -0.01),
        &Matrix3::identity(),
        [2.0, 2.0, 0.01],
        Label::Table,
    ));
    s
}

/// The table with `prim` on it, rendered over `roi`.
fn render_on_table(pod: &CameraPod, prim: Prim, roi: Roi) -> DepthFrame {
    let mut s = table_scene();
    s.push(prim);
    render(pod, &s, roi)
}

/// Columns `c0..c1` of image row `r`.
fn row(r: u32, c0: u32, c1: u32) -> Roi {
    Roi {
        r0: r,
        c0,
        r1: r + 1,
        c1,
    }
}

#[test]
fn plane_at_known_depth() {
    let cam = down_camera(1.0);
    let pod = CameraPod::new(&cam);
    let f = render(&pod, &table_scene(), cam.full());
    for (d, l) in f.depth.iter().zip(&f.label) {
        assert!(
            (d - 1.0).abs() < 1e-6,
            "z-depth of a fronto-parallel plane is constant: {d}"
        );
        assert_eq!(*l, Label::Table as u8);
    }
}

#[test]
fn box_face_on() {
    let cam = down_camera(1.0);
    let pod = CameraPod::new(&cam);
    let cube = Prim::oriented_box(
        Vector3::new(0.0, 0.0, 0.5),
        &Matrix3::identity(),
        [0.1, 0.1, 0.1],
        Label::Cube,
    );
    let f = render_on_table(&pod, cube, cam.full());
    let w = cam.width as usize;
    let mut inside = 0;
    for (i, (d, l)) in f.depth.iter().zip(&f.label).enumerate() {
        let (r, c) = ((i / w) as f64, (i % w) as f64);
        // The face at z = 0.6 is 0.4 m from the camera; its image is |u−cx|, |v−cy| ≤ 0.1/0.4·f.
        let (du, dv) = (
            (c - cam.cx).abs() * 0.4 / cam.fx,
            (r - cam.cy).abs() * 0.4 / cam.fy,
        );
        if du < 0.1 - 1e-4 && dv < 0.1 - 1e-4 {
            assert_eq!(*l, Label::Cube as u8);
            assert!((d - 0.4).abs() < 1e-6, "face depth {d}");
            inside += 1;
        } else if du > 0.1 + 1e-4 || dv > 0.1 + 1e-4 {
            // Outside the face's image, the ray either misses the box or hits a side wall
            // below the top (only where it passes within the box's outline seen from 0.5 m).
            let (su, sv) = (
                (c - cam.cx).abs() * 0.5 / cam.fx,
                (r - cam.cy).abs() * 0.5 / cam.fy,
            );
            if su > 0.1 + 1e-4 || sv > 0.1 + 1e-4 {
                assert_eq!(*l, Label::Table as u8);
                assert!((d - 1.0).abs() < 1e-6);
            } else {
                assert_eq!(*l, Label::Cube as u8, "side wall");
                assert!(*d > 0.4 && *d <= 0.5 + 1e-6);
            }
        }
    }
    assert!(inside > 1000);
}

#[test]
fn capsule_and_cylinder_against_analytic_depths() {
    let cam = down_camera(1.0);
    let pod = CameraPod::new(&cam);
    let (r0, c0) = (cam.cy.round() as u32, cam.cx.round() as u32);
    // A zero-length capsule is a sphere of radius 0.05 centred at z = 0.3: depth 0.65 on axis.
    let sphere = Vector3::new(0.0, 0.0, 0.3);
    let capsule = Prim::segment(kind::CAPSULE, sphere, sphere, 0.05, Label::Arm);
    let f = render_on_table(&pod, capsule, row(r0, c0, c0 + 1));
    let ray = cam.ray_dir(r0, c0);
    let expect = {
        // Solve |o + t·d − c|² = r² for the near root.
        let o = cam.world_from_camera.pos - Vector3::new(0.0, 0.0, 0.3);
        let (a, b, c) = (ray.dot(&ray), o.dot(&ray), o.dot(&o) - 0.05f64.powi(2));
        (-b - (b * b - a * c).sqrt()) / a
    };
    assert!(
        (f.depth[0] as f64 - expect).abs() < 1e-5,
        "{} vs {expect}",
        f.depth[0]
    );
    assert_eq!(f.label[0], Label::Arm as u8);
    // A horizontal capsule along x at z = 0.2, radius 0.02: its top is at depth 0.78.
    let (a, b) = (Vector3::new(-0.3, 0.0, 0.2), Vector3::new(0.3, 0.0, 0.2));
    let capsule = Prim::segment(kind::CAPSULE, a, b, 0.02, Label::Arm);
    let f = render_on_table(&pod, capsule, row(r0, 0, cam.width));
    let mid = f.depth[c0 as usize];
    assert!((mid - 0.78).abs() < 2e-4, "capsule top depth {mid}");
    // A vertical cylinder (flat cap at z = 0.25) seen from above: the cap at depth 0.75.
    let (a, b) = (Vector3::new(0.0, 0.0, 0.05), Vector3::new(0.0, 0.0, 0.25));
    let cylinder = Prim::segment(kind::CYLINDER, a, b, 0.03, Label::Finger);
    let f = render_on_table(&pod, cylinder, cam.full());
    let w = cam.width as usize;
    for (i, (d, l)) in f.depth.iter().zip(&f.label).enumerate() {
        let (r, c) = ((i / w) as f64, (i % w) as f64);
        let rho = (((c - cam.cx) / cam.fx).powi(2) + ((r - cam.cy) / cam.fy).powi(2)).sqrt() * 0.75;
        if rho < 0.03 - 1e-4 {
            assert_eq!(*l, Label::Finger as u8);
            assert!((d - 0.75).abs() < 1e-6);
        } else if rho > 0.03 * 1.0 / 0.75 * 0.95 + 1e-3 {
            assert_eq!(*l, Label::Table as u8);
        }
    }
}

#[test]
fn roi_contains_every_cube_pixel_and_matches_the_full_frame() {
    let cfg = Config::default();
    let cam = Camera::new(&cfg.camera);
    let pod = CameraPod::new(&cam);
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for trial in 0..12 {
        let (scene, cube) = random_scene(&cfg, &mut rng, 0.3);
        let full = render(&pod, &scene, cam.full());
        let roi = cam.roi_of(
            &cube.corners(cfg.scene.cube_edge_m),
            cfg.camera.roi_margin_px,
        );
        let w = cam.width;
        for (i, l) in full.label.iter().enumerate() {
            if *l == Label::Cube as u8 {
                let (r, c) = (i as u32 / w, i as u32 % w);
                assert!(
                    roi.contains(r, c),
                    "trial {trial}: cube pixel ({r},{c}) outside {roi:?}"
                );
            }
        }
        let part = render(&pod, &scene, roi);
        let key = CaptureKey {
            seed: 1,
            episode: trial,
            tick: 7,
        };
        let sensed_full = Sensor {
            cam: &pod,
            cfg: &cfg.sensor,
        }
        .sense(key, &full);
        let sensed_roi = Sensor {
            cam: &pod,
            cfg: &cfg.sensor,
        }
        .sense(key, &part);
        for r in roi.r0..roi.r1 {
            for c in roi.c0..roi.c1 {
                let fi = (r * w + c) as usize;
                let pi = ((r - roi.r0) * roi.width() + (c - roi.c0)) as usize;
                assert_eq!(part.depth[pi].to_bits(), full.depth[fi].to_bits());
                assert_eq!(part.label[pi], full.label[fi]);
                assert_eq!(
                    sensed_roi.depth[pi].to_bits(),
                    sensed_full.depth[fi].to_bits()
                );
                assert_eq!(sensed_roi.label[pi], sensed_full.label[fi]);
            }
        }
        assert_eq!(
            sensed_roi.cloud, sensed_full.cloud,
            "the pipeline's cloud is the full frame's"
        );
    }
}

/// A 160×120 camera at `pos` (world, m) looking along `dir` (world frame).
fn camera_at(pos: Vector3<f64>, dir: Vector3<f64>) -> Camera {
    let mut cfg = Config::default().camera;
    cfg.width_px = 160;
    cfg.height_px = 120;
    cfg.position_m = pos.into();
    cfg.look_at_m = (pos + dir).into();
    Camera::new(&cfg)
}

#[test]
fn a_camera_facing_away_from_the_cube_raycasts_no_pixel() {
    let cfg = Config::default();
    let cube = CubePose {
        center: Vector3::new(0.0, 0.0, 0.02),
        yaw: 0.3,
    };
    let pos = Vector3::from(cfg.camera.position_m);
    let cam = camera_at(pos, pos - cube.center);
    let roi = cam.roi_of(&cube.corners(cfg.scene.cube_edge_m), 3);
    assert!(roi.is_empty(), "{roi:?}: the cube is behind the camera");
    // Beside the image (in front of the camera, outside the field of view): empty too.
    let aside = camera_at(pos, Vector3::new(1.0, 0.0, 0.0));
    let roi = aside.roi_of(&cube.corners(cfg.scene.cube_edge_m), 3);
    assert!(
        roi.is_empty(),
        "{roi:?}: the cube is outside the field of view"
    );
}

#[test]
fn regions_hold_every_cube_pixel_for_cameras_at_and_inside_the_near_plane() {
    let cfg = Config::default();
    let mut rng = rand::rngs::StdRng::seed_from_u64(23);
    let unit = |rng: &mut rand::rngs::StdRng| {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        v.normalize()
    };
    let (mut straddling, mut seen) = (0, 0);
    for trial in 0..60 {
        let (scene, cube) = random_scene(&cfg, &mut rng, 0.3);
        let corners = cube.corners(cfg.scene.cube_edge_m);
        // 4–25 cm from the cube's centre, looking roughly at it: parts of the cube are
        // nearer than the 10 cm near plane or behind the camera.
        let pos = cube.center + unit(&mut rng) * rng.random_range(0.04..0.25);
        let dir = (cube.center - pos).normalize() + unit(&mut rng) * 0.8;
        let cam = camera_at(pos, dir);
        let pod = CameraPod::new(&cam);
        straddling += corners.iter().any(|p| cam.to_camera(p).z < cam.near) as u32;
        let full = render(&pod, &scene, cam.full());
        let roi = cam.roi_of(&corners, 1);
        for (i, l) in full.label.iter().enumerate() {
            if *l == Label::Cube as u8 {
                seen += 1;
                let (r, c) = (i as u32 / cam.width, i as u32 % cam.width);
                assert!(
                    roi.contains(r, c),
                    "trial {trial}: cube pixel ({r},{c}) outside {roi:?}"
                );
            }
        }
        // Culling to the region keeps every primitive a ray of it meets, nearer than the
        // near plane included.
        let part = render(&pod, &scene.culled_to(&cam, &roi), roi);
        for i in 0..roi.len() {
            let (r, c) = roi.pixel(i);
            let fi = (r * cam.width + c) as usize;
            assert_eq!(
                part.depth[i].to_bits(),
                full.depth[fi].to_bits(),
                "trial {trial}"
            );
            assert_eq!(part.label[i], full.label[fi], "trial {trial}");
        }
    }
    assert!(
        straddling > 20,
        "only {straddling} of 60 cameras cut the cube with the near plane"
    );
    assert!(seen > 1000, "only {seen} cube pixels seen in all");
}

#[test]
fn clean_proxy_of_an_unoccluded_cube_is_within_2mm() {
    let cfg = Config::clean();
    let cam = Camera::new(&cfg.camera);
    let pod = CameraPod::new(&cam);
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let lim = cfg.scene.reach_radius_m / std::f64::consts::SQRT_2;
    // The library's table and cube, on this file's 2 m table (`table_scene`).
    let mut scene_cfg = cfg.clone();
    scene_cfg.scene.table_half_extent_m = 2.0;
    for _ in 0..40 {
        let cube = CubePose {
            center: Vector3::new(
                rng.random_range(-lim..lim),
                rng.random_range(-lim..lim),
                0.02,
            ),
            yaw: 0.0,
        };
        let s = table_and_cube(&scene_cfg, &cube);
        let roi = cam.roi_of(
            &cube.corners(cfg.scene.cube_edge_m),
            cfg.camera.roi_margin_px,
        );
        let sensor = Sensor {
            cam: &pod,
            cfg: &cfg.sensor,
        };
        let f = sensor.sense(
            CaptureKey {
                seed: 0,
                episode: 0,
                tick: 0,
            },
            &render(&pod, &s, roi),
        );
        let p = pose_proxy(&f.cloud, cfg.scene.cube_edge_m, &cfg.perception);
        assert!(p.valid && p.n > 300, "{} points", p.n);
        let err = (p.center_v() - cube.center).norm();
        assert!(
            err < 2e-3,
            "proxy {:?} vs true {:?}: {err} m",
            p.center,
            cube.center
        );
    }
}

#[test]
fn depth_noise_follows_the_sensor_model() {
    let clean = Config::clean();
    let noisy = Config::default();
    let cam = Camera::new(&clean.camera);
    let pod = CameraPod::new(&cam);
    let f = render(&pod, &table_scene(), cam.full());
    let key = CaptureKey {
        seed: 0,
        episode: 3,
        tick: 1,
    };
    let c = Sensor {
        cam: &pod,
        cfg: &clean.sensor,
    }
    .sense(key, &f);
    assert_eq!(c.depth, f.depth, "the clean profile leaves depth untouched");
    let n = Sensor {
        cam: &pod,
        cfg: &noisy.sensor,
    }
    .sense(key, &f);
    assert!(!n.dropped, "this key's frame is not a dropout");
    let (mut z2, mut count, mut invalid) = (0.0f64, 0usize, 0usize);
    for (d, t) in n.depth.iter().zip(&f.depth) {
        if *t <= 0.0 {
            continue;
        }
        if *d == 0.0 {
            invalid += 1;
            continue;
        }
        let sigma = noisy.sensor.depth_noise_base_m
            + noisy.sensor.depth_noise_quad_per_m * (*t as f64).powi(2);
        z2 += ((d - t) as f64 / sigma).powi(2);
        count += 1;
    }
    let normalised = (z2 / count as f64).sqrt();
    assert!(
        (normalised - 1.0).abs() < 0.02,
        "noise std / σ(d) = {normalised}"
    );
    let frac = invalid as f64 / (invalid + count) as f64;
    assert!(
        (frac - noisy.sensor.invalid_pixel_prob).abs() < 0.002,
        "invalid fraction {frac}"
    );
}
