//! One parity suite, written once and run per backend (burn's pattern): each test draws
//! random inputs, runs them through [`ReferenceBackend`] (every stage's plain sequential
//! definition) and through the backend under test, and compares with the tolerance the issue
//! names — and bit for bit where the backend promises it (`Backend::info().bit_exact`: the CPU
//! backend, and the GPU backend on Mesa's lavapipe, whose kernels avoid every contraction and
//! reassociation). The `gpu` instances (built with the `gpu` feature) skip with a printed
//! reason where no adapter exists, and fail where ULAG_REQUIRE_GPU=1 says one must (CI, on
//! Mesa's lavapipe; a GL fallback does not count there).

mod common;

use common::random_scene;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use ulag::backend::{Backend, CpuBackend, NnJob, PfCvTask, PfTask, RayJob, ReferenceBackend};
use ulag::backend::{SenseJob, Sensor};
use ulag::experiment::key::describe;
use ulag::perception::kdtree::NnHints;
use ulag::sim::camera::Camera;
use ulag::sim::conveyor::MotionParams;
use ulag::sim::raycast::CameraPod;
use ulag::sim::scene::{CubePose, Scene};
use ulag::sim::sensor::CaptureKey;
use ulag::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
use ulag::Config;

/// The GPU backend, or None (printing why) where no adapter exists and none is required.
#[cfg(feature = "gpu")]
fn gpu() -> Option<&'static ulag::backend::GpuBackend> {
    use ulag::backend::{GpuApi, GpuBackend};
    static GPU: std::sync::OnceLock<Option<GpuBackend>> = std::sync::OnceLock::new();
    let required = std::env::var("ULAG_REQUIRE_GPU").is_ok_and(|v| v == "1");
    let g = GPU.get_or_init(|| GpuBackend::new().expect("opening the GPU backend"));
    match g {
        Some(b) => {
            if required
                && std::env::var("WGPU_BACKEND").is_ok_and(|v| v.eq_ignore_ascii_case("vulkan"))
            {
                assert_eq!(
                    b.adapter().api,
                    GpuApi::Vulkan,
                    "ULAG_REQUIRE_GPU=1 with WGPU_BACKEND=vulkan, but the adapter is {}",
                    b.adapter()
                );
            }
            eprintln!(
                "gpu tests on {} (bit-exact: {})",
                b.adapter(),
                b.info().bit_exact
            );
            Some(b)
        }
        None => {
            assert!(
                !required,
                "ULAG_REQUIRE_GPU=1 but no wgpu adapter was found"
            );
            eprintln!("skipping: no wgpu adapter on this machine (set ULAG_REQUIRE_GPU=1 to make this a failure)");
            None
        }
    }
}

/// Whether `b` promises results bit-identical to the reference.
fn exact(b: &dyn Backend) -> bool {
    b.info().bit_exact
}

/// The suite, instantiated once per backend: `name => expression giving
/// Option<&'static dyn Backend>` (None: skip), each with the attributes before it.
macro_rules! backend_suite {
    ($($(#[$attr:meta])* $name:ident => $backend:expr),* $(,)?) => {$(
        $(#[$attr])*
        mod $name {
            use super::suite;
            fn backend() -> Option<&'static dyn ulag::backend::Backend> {
                $backend
            }
            #[test]
            fn raycast_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::raycast(b)
                }
            }
            #[test]
            fn sensor_model_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::sensor_model(b)
                }
            }
            #[test]
            fn correspondences_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::correspondences(b)
                }
            }
            #[test]
            fn whole_icp_registrations_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::whole_icp(b)
                }
            }
            #[test]
            fn pf_updates_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::pf_updates(b)
                }
            }
            #[test]
            fn pf_cv_updates_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::pf_cv_updates(b)
                }
            }
            #[test]
            fn a_150_episode_grid_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::grid_150(b)
                }
            }
            #[test]
            fn a_stream_grid_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::stream_grid(b)
                }
            }
            #[test]
            fn a_moving_cube_grid_should_match_reference_backend() {
                if let Some(b) = backend() {
                    suite::moving_grid(b)
                }
            }
        }
    )*};
}

backend_suite! {
    cpu => Some(&super::CpuBackend),
    #[cfg(feature = "gpu")]
    gpu => super::gpu().map(|g| g as &dyn ulag::backend::Backend),
}

/// The tests' bodies, each against any backend.
mod suite {
    use super::*;

    /// `n` random scenes (joints within ±0.4 rad of neutral), from `seed`.
    pub fn random_scenes(cfg: &Config, n: usize, seed: u64) -> Vec<Scene> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n).map(|_| random_scene(cfg, &mut rng, 0.4).0).collect()
    }

    pub fn raycast(b: &dyn Backend) {
        let cfg = Config::default();
        let cam = Camera::new(&cfg.camera);
        let pod = CameraPod::new(&cam);
        let scenes = random_scenes(&cfg, 6, 1);
        // Full frames and random regions, in one call.
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let jobs: Vec<RayJob> = (0..scenes.len() * 2)
            .map(|k| {
                let roi = if k < scenes.len() {
                    cam.full()
                } else {
                    let (r0, c0) = (rng.random_range(0..400), rng.random_range(0..560));
                    ulag::sim::camera::Roi {
                        r0,
                        c0,
                        r1: r0 + rng.random_range(1..80),
                        c1: c0 + rng.random_range(1..80),
                    }
                };
                RayJob {
                    scene: &scenes[k % scenes.len()],
                    roi,
                }
            })
            .collect();
        let a = ReferenceBackend.raycast(&pod, &jobs).unwrap();
        let c = b.raycast(&pod, &jobs).unwrap();
        let (mut valid, mut worst) = (0usize, 0f32);
        let mut bad = std::collections::BTreeMap::new();
        for (x, y) in a.iter().zip(&c) {
            for ((dx, dy), l) in x.depth.iter().zip(&y.depth).zip(&x.label) {
                if *dx > 0.0 && (dx - dy).abs() > 1e-5 {
                    *bad.entry(*l).or_insert(0) += 1;
                }
            }
            assert_eq!(x.roi, y.roi);
            assert_eq!(x.label, y.label, "segmentation differs");
            for (dx, dy) in x.depth.iter().zip(&y.depth) {
                assert_eq!(*dx > 0.0, *dy > 0.0, "validity differs");
                if *dx > 0.0 {
                    worst = worst.max((dx - dy).abs());
                    valid += 1;
                }
            }
        }
        assert!(
            worst <= 1e-5,
            "depth differs by {worst} m; pixels over 1e-5 by label: {bad:?}"
        );
        assert!(valid > 1_000_000);
        if exact(b) {
            assert_eq!(a, c, "bit-identical depth expected on {}", b.info());
        }
        eprintln!("{valid} valid pixels, worst depth difference {worst:e} m");
    }

    pub fn correspondences(b: &dyn Backend) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        type Pair = (Vec<[f32; 3]>, Vec<[f32; 3]>);
        // Random sizes, then the edge cases: no reference points, a deep tree, and one
        // point repeated (every distance a tie).
        let mut clouds: Vec<Pair> = (0..15)
            .map(|k| {
                let n = rng.random_range(0..700);
                let m = match k {
                    12 => 0,
                    13 => 6000,
                    _ => rng.random_range(1..700),
                };
                let s = if k % 3 == 0 { 0.01 } else { 0.05 };
                // Quantised coordinates make ties likely.
                let mut p = || -> [f32; 3] {
                    std::array::from_fn(|_| (rng.random_range(-s..s) * 500.0f32).round() / 500.0)
                };
                ((0..n).map(|_| p()).collect(), (0..m).map(|_| p()).collect())
            })
            .collect();
        clouds[14].1 = vec![[0.001, -0.002, 0.003]; 40];
        // Search state (which never changes an answer): none for every third job, else
        // carried from one round to the next while the queries move (as in ICP).
        let mut states: Vec<NnHints> = clouds.iter().map(|_| NnHints::default()).collect();
        for round in 0..3 {
            let mut jobs: Vec<NnJob> = clouds
                .iter()
                .zip(states.iter_mut())
                .enumerate()
                .map(|(k, ((q, r), h))| NnJob {
                    query: q,
                    reference: r,
                    max_d2: if k % 2 == 0 { 9e-4 } else { 1e-5 },
                    hints: (k % 3 != 0).then_some(h),
                })
                .collect();
            let a = ReferenceBackend.nearest_neighbours(&mut jobs).unwrap();
            let c = b.nearest_neighbours(&mut jobs).unwrap();
            assert_eq!(a.len(), c.len());
            for (k, (x, y)) in a.iter().zip(&c).enumerate() {
                assert_eq!(x.len(), y.len());
                for (i, (p, q)) in x.iter().zip(y).enumerate() {
                    assert_eq!(p.0, q.0, "round {round} job {k} query {i}: index");
                    if exact(b) {
                        assert_eq!(
                            p.1.to_bits(),
                            q.1.to_bits(),
                            "round {round} job {k} query {i}"
                        );
                    }
                    if p.0 != u32::MAX {
                        assert!(
                            (p.1 - q.1).abs() <= 1e-6,
                            "round {round} job {k} query {i}: {} vs {}",
                            p.1,
                            q.1
                        );
                    }
                }
            }
            drop(jobs);
            let step = [2e-3f32, 4e-4][round.min(1)];
            for (q, _) in clouds.iter_mut() {
                for p in q.iter_mut() {
                    for v in p.iter_mut() {
                        *v += rng.random_range(-step..=step);
                    }
                }
            }
        }
    }

    pub fn whole_icp(b: &dyn Backend) {
        let m = ulag::pipeline::Model::new(Config::default()).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for trial in 0..4 {
            let cube = |c: Vector3<f64>, rng: &mut rand::rngs::StdRng| -> Vec<[f32; 3]> {
                (0..400)
                    .map(|_| {
                        let (u, v) = (rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02));
                        let p = match rng.random_range(0..3) {
                            0 => Vector3::new(u, v, 0.02),
                            1 => Vector3::new(0.02, u, v),
                            _ => Vector3::new(u, 0.02, v),
                        } + c;
                        [p.x as f32, p.y as f32, p.z as f32]
                    })
                    .collect()
            };
            let a = cube(Vector3::new(0.0, 0.0, 0.02), &mut rng);
            let c = cube(Vector3::new(0.01 * trial as f64, -0.005, 0.02), &mut rng);
            let p = ulag::perception::icp::IcpParams::from_config(&m.cfg.icp);
            let x = ulag::perception::icp::register(&ReferenceBackend, a.clone(), c.clone(), p)
                .unwrap();
            let y = ulag::perception::icp::register(b, a, c, p).unwrap();
            assert_eq!(x.iterations, y.iterations, "trial {trial}");
            for r in 0..3 {
                assert!(
                    (x.transform[r][3] - y.transform[r][3]).abs() < 1e-5,
                    "trial {trial}: translation"
                );
                for c in 0..3 {
                    assert!(
                        (x.transform[r][c] - y.transform[r][c]).abs() < 1e-4,
                        "trial {trial}: rotation"
                    );
                }
            }
        }
    }

    pub fn grid_150(b: &dyn Backend) {
        let model = ulag::pipeline::Model::new(Config::default()).unwrap();
        let grid = ulag::experiment::grid::GridSpec {
            modes: ulag::Mode::PAPER.to_vec(),
            shifts_cm: vec![2.0, 6.0, 10.0],
            lags_ms: vec![0.0, 300.0],
            seeds: 5,
            seed_base: 0,
            ..ulag::experiment::grid::GridSpec::paper()
        };
        let specs = grid.episodes();
        assert_eq!(specs.len(), 150);
        same_rows(&model, b, &specs);
    }

    /// Every built-in mode on a 30 Hz stream with log-normal latencies and drops, under both
    /// update policies: 6 modes × 2 shifts × 2 policies × 4 seeds.
    pub fn stream_grid(b: &dyn Backend) {
        let model = ulag::pipeline::Model::new(Config::default()).unwrap();
        let mut specs = Vec::new();
        for updates in UpdatePolicy::ALL {
            let stream = StreamParams {
                period_ms: 33.3,
                latency: LatencySpec::parse("lognormal:100:0.5").unwrap(),
                drop_prob: 0.05,
                hold_prob: 0.2,
                updates,
            };
            for mode in ulag::Mode::ALL {
                for shift in [4.0, 10.0] {
                    for seed in 0..4 {
                        let s = ulag::EpisodeSpec::new(mode.clone(), shift, 0.0, 0, seed);
                        specs.push(s.with_stream(stream.clone()));
                    }
                }
            }
        }
        let out = same_rows(&model, b, &specs);
        assert!(
            out.iter().any(|r| r.updates_applied > 1),
            "every-frame updates ran"
        );
    }

    /// Every mode on a conveyor (2 and 10 cm/s, a 6 cm belt), on demand and on a 30 Hz
    /// stream: 5 modes × 2 speeds × 2 shifts × 2 cameras × 3 seeds. Each capture renders the
    /// moving cube where its view holds it, on every backend.
    pub fn moving_grid(b: &dyn Backend) {
        let model = ulag::pipeline::Model::new(Config::default()).unwrap();
        let stream = StreamParams {
            period_ms: 33.3,
            latency: LatencySpec::parse("fixed:66").unwrap(),
            updates: UpdatePolicy::EveryFrame,
            ..StreamParams::default()
        };
        let mut specs = Vec::new();
        for camera in [StreamParams::default(), stream] {
            for mode in ulag::Mode::ALL {
                for speed_cm_s in [2.0, 10.0] {
                    for shift in [0.0, 4.0] {
                        for seed in 0..3 {
                            let lag = if camera.is_stream() { 0.0 } else { 100.0 };
                            let s = ulag::EpisodeSpec::new(mode.clone(), shift, lag, 0, seed);
                            let motion = MotionParams::new(speed_cm_s, 0.06);
                            specs.push(s.with_stream(camera.clone()).with_motion(motion));
                        }
                    }
                }
            }
        }
        let out = same_rows(&model, b, &specs);
        assert!(out
            .iter()
            .any(|r| r.contact_offset_mm.is_some_and(|o| o > 20.0)));
    }

    /// `specs` run on the reference and on `b`: the same outcomes, EE travel and final
    /// errors within 1e-6, and on a bit-exact backend every deterministic column the same;
    /// the reference's rows.
    fn same_rows(
        model: &ulag::pipeline::Model,
        b: &dyn Backend,
        specs: &[ulag::EpisodeSpec],
    ) -> Vec<ulag::EpisodeRecord> {
        let rows = |be: &dyn Backend| -> Vec<ulag::EpisodeRecord> {
            let (out, _) = ulag::run_batch(model, be, specs, &ulag::RunOptions::default()).unwrap();
            out.iter()
                .map(|o| {
                    let mut r = o.record.clone();
                    r.retarget_compute_ms = 0.0;
                    r
                })
                .collect()
        };
        let (a, c) = (rows(&ReferenceBackend), rows(b));
        assert_eq!(a.len(), c.len());
        for (x, y) in a.iter().zip(&c) {
            assert_eq!(x.outcome, y.outcome, "{}", describe(x));
            assert_eq!(x.success, y.success);
            let rel = |p: f64, q: f64| {
                if p == q {
                    0.0
                } else {
                    (p - q).abs() / p.abs().max(q.abs())
                }
            };
            assert!(
                rel(x.ee_travel_m, y.ee_travel_m) <= 1e-6
                    && rel(x.final_error_m, y.final_error_m) <= 1e-6,
                "{}",
                describe(x)
            );
        }
        if exact(b) {
            assert_eq!(
                a,
                c,
                "every deterministic column bit-identical expected on {}",
                b.info()
            );
        }
        a
    }

    pub fn sensor_model(b: &dyn Backend) {
        let cfg = Config::default();
        let cam = Camera::new(&cfg.camera);
        let pod = CameraPod::new(&cam);
        let scenes = random_scenes(&cfg, 8, 4);
        // (scene, region, key) of every capture.
        let mut captures = Vec::new();
        for (k, s) in scenes.iter().enumerate() {
            // The cube's region (as the pipeline renders it) and a full frame, many ticks.
            let cube = s.prims()[1];
            let c = Vector3::new(
                cube.center[0] as f64,
                cube.center[1] as f64,
                cube.center[2] as f64,
            );
            let pose = CubePose {
                center: c,
                yaw: 0.0,
            };
            let roi = cam.roi_of(&pose.corners(0.06), 3);
            let key = |seed, tick| CaptureKey {
                seed,
                episode: k as u32,
                tick,
            };
            for tick in 0..6 {
                captures.push((s, roi, key(1, tick)));
            }
            captures.push((s, cam.full(), key(2, 9)));
        }
        let rays: Vec<RayJob> = captures
            .iter()
            .map(|&(scene, roi, _)| RayJob { scene, roi })
            .collect();
        let frames = ReferenceBackend.raycast(&pod, &rays).unwrap();
        let jobs: Vec<SenseJob> = frames
            .iter()
            .zip(&captures)
            .map(|(frame, &(_, _, key))| SenseJob { frame, key })
            .collect();
        for sensor in [
            cfg.sensor.clone(),
            ulag::config::SensorConfig::clean(),
            ulag::config::SensorConfig {
                frame_dropout_prob: 0.5,
                seg_spurious_prob: 0.5,
                ..cfg.sensor.clone()
            },
        ] {
            let sensor = Sensor {
                cam: &pod,
                cfg: &sensor,
            };
            let a = ReferenceBackend.sense(sensor, &jobs).unwrap();
            let c = b.sense(sensor, &jobs).unwrap();
            let clouds = b.sense_clouds(sensor, &jobs).unwrap();
            assert_eq!(clouds.len(), a.len());
            for (k, (x, y)) in a.iter().zip(&clouds).enumerate() {
                assert_eq!(
                    (x.roi, x.dropped),
                    (y.roi, y.dropped),
                    "job {k}: clouds only"
                );
                assert!(
                    y.depth.is_empty() && y.label.is_empty(),
                    "job {k}: clouds only"
                );
                assert_eq!(x.cloud.len(), y.cloud.len(), "job {k}: clouds-only size");
                for (p, q) in x.cloud.iter().zip(&y.cloud) {
                    for i in 0..3 {
                        assert!((p[i] - q[i]).abs() <= 1e-5, "job {k}: clouds-only point");
                    }
                }
                if exact(b) {
                    assert_eq!(x.cloud, y.cloud, "job {k}: clouds only, bit-identical");
                }
            }
            let mut points = 0;
            assert_eq!(a.len(), c.len());
            for (k, (x, y)) in a.iter().zip(&c).enumerate() {
                assert_eq!(x.dropped, y.dropped, "job {k}: dropout");
                assert_eq!(x.label, y.label, "job {k}: segmentation");
                assert_eq!(x.cloud.len(), y.cloud.len(), "job {k}: cloud size");
                for (p, q) in x.depth.iter().zip(&y.depth) {
                    assert!((p - q).abs() <= 1e-5, "job {k}: depth {p} vs {q}");
                }
                for (p, q) in x.cloud.iter().zip(&y.cloud) {
                    for i in 0..3 {
                        assert!((p[i] - q[i]).abs() <= 1e-5, "job {k}: point");
                    }
                }
                if exact(b) {
                    assert_eq!(x, y, "job {k}: bit-identical expected on {}", b.info());
                }
                points += x.cloud.len();
            }
            assert!(points > 1000);
        }
    }

    /// A PF measurement of environment `e` (of `n` particles) at `tick`: `z` with ±2 mm of
    /// noise in x, y, Δt cycling through 0.1–0.5 s.
    fn pf_job(
        n: usize,
        e: usize,
        tick: u32,
        z: [f32; 3],
        rng: &mut rand::rngs::StdRng,
    ) -> ulag::perception::pf::PfJob {
        ulag::perception::pf::PfJob {
            offset: (e * n) as u32,
            seed: 3,
            episode: e as u32,
            tick,
            z: [
                z[0] + rng.random_range(-0.002..0.002),
                z[1] + rng.random_range(-0.002..0.002),
                z[2],
            ],
            dt: 0.1 * (1 + tick % 5) as f32,
            sigma: [0.0023, 0.0023, 0.0022],
            use_z: 1.0,
        }
    }

    /// The measurements of update `step`: environment e's truth at `truth(e, step)`; some
    /// environments teleport, some see an outlying z, some are left out.
    fn pf_step_jobs(
        n: usize,
        envs: usize,
        step: u32,
        truth: impl Fn(usize, u32) -> [f32; 3],
        rng: &mut rand::rngs::StdRng,
    ) -> Vec<ulag::perception::pf::PfJob> {
        (0..envs)
            .filter(|e| (e + step as usize) % 7 != 0)
            .map(|e| {
                let mut z = truth(e, step);
                if e % 5 == 1 && step >= 3 {
                    z[0] += 0.08;
                }
                if e % 6 == 2 && step == 2 {
                    z[2] -= 0.03;
                }
                pf_job(n, e, step * 10, z, rng)
            })
            .collect()
    }

    /// The reference's particles and reports `a`, `ra` against the backend's `c`, `rb` (of
    /// backend `b`): the same decisions, ESS, positions, velocities and weights within 1e-5
    /// (relative), bit for bit where `b` promises it.
    fn same_particles(
        b: &dyn Backend,
        (a, ra): (
            &ulag::perception::pf::PfBatch,
            &[ulag::perception::pf::PfStepReport],
        ),
        (c, rb): (
            &ulag::perception::pf::PfBatch,
            &[ulag::perception::pf::PfStepReport],
        ),
        what: &str,
    ) {
        assert_eq!(ra.len(), rb.len());
        for (x, y) in ra.iter().zip(rb) {
            assert_eq!(
                (x.reseeded, x.resampled, x.z_outlier),
                (y.reseeded, y.resampled, y.z_outlier),
                "{what}: decisions"
            );
            assert!(
                (x.ess_before - y.ess_before).abs() <= 1e-5 * x.ess_before.abs(),
                "{what}: ESS"
            );
        }
        for (p, q) in a.pos.iter().zip(&c.pos).chain(a.vel.iter().zip(&c.vel)) {
            for k in 0..3 {
                assert!(
                    (p[k] - q[k]).abs() <= 1e-5 * p[k].abs().max(1e-3),
                    "{what}: particle"
                );
            }
        }
        for (p, q) in a.weight.iter().zip(&c.weight) {
            assert!((p - q).abs() <= 1e-5 * p.abs().max(1e-12), "{what}: weight");
        }
        if exact(b) {
            assert_eq!(a, c, "{what}: bit-identical expected");
            assert_eq!(ra, rb);
        }
    }

    /// `envs` random cube centres on the table (world, m).
    fn pf_truths(envs: usize, rng: &mut rand::rngs::StdRng) -> Vec<[f32; 3]> {
        (0..envs)
            .map(|_| {
                [
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    0.02,
                ]
            })
            .collect()
    }

    pub fn pf_updates(b: &dyn Backend) {
        use ulag::perception::pf::{PfBatch, PfJob, PfParams};
        let cfg = Config::default();
        let mut rng = rand::rngs::StdRng::seed_from_u64(31);
        for n in [128usize, 64, 100] {
            let params = PfParams {
                particles: n,
                ..PfParams::from_config(&cfg.pf)
            };
            let envs = 40;
            let mut a = PfBatch::new(envs, n);
            let truths = pf_truths(envs, &mut rng);
            let init: Vec<PfJob> = (0..envs)
                .map(|e| pf_job(n, e, 0, truths[e], &mut rng))
                .collect();
            let seed = ulag::sim::rng::Stream::PfInit;
            ReferenceBackend
                .pf_seed(&mut PfTask::of(&mut a, &init), seed, 3)
                .unwrap();
            let mut c = PfBatch::new(envs, n);
            b.pf_seed(&mut PfTask::of(&mut c, &init), seed, 3).unwrap();
            assert_eq!(a, c, "n {n}: seeding");
            for step in 1..=5u32 {
                let jobs = pf_step_jobs(n, envs, step, |e, _| truths[e], &mut rng);
                let ra = ReferenceBackend
                    .pf_update(&params, &mut PfTask::of(&mut a, &jobs))
                    .unwrap();
                let rb = b
                    .pf_update(&params, &mut PfTask::of(&mut c, &jobs))
                    .unwrap();
                same_particles(b, (&a, &ra), (&c, &rb), &format!("n {n} step {step}"));
            }
        }
    }

    /// The constant-velocity filter: cubes moving at up to 0.3 m/s in x, y (some still),
    /// teleports, outlying z and environments left out, as for the random walk.
    pub fn pf_cv_updates(b: &dyn Backend) {
        use ulag::perception::pf::{PfBatch, PfJob, PfParams};
        use ulag::perception::pf_cv::PfCvParams;
        let cfg = Config::default();
        let mut rng = rand::rngs::StdRng::seed_from_u64(37);
        for n in [128usize, 64, 100] {
            let base = PfCvParams::from_config(&cfg);
            // n = 64 stops three particles in ten per 0.1 s update (the default: one in ten).
            let cv = PfCvParams {
                pf: PfParams {
                    particles: n,
                    ..base.pf
                },
                stop_rate: if n == 64 { 3.0 } else { base.stop_rate },
                ..base
            };
            let envs = 40;
            let truths = pf_truths(envs, &mut rng);
            let speeds: Vec<[f32; 2]> = (0..envs)
                .map(|e| match e % 4 {
                    0 => [0.0, 0.0],
                    _ => [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)],
                })
                .collect();
            // Truth at update `step`: Δt of update s is 0.1·(1 + 10·s mod 5) = 0.1 s.
            let truth = |e: usize, step: u32| {
                let t = 0.1 * step as f32;
                let [x, y, z] = truths[e];
                [x + speeds[e][0] * t, y + speeds[e][1] * t, z]
            };
            let init: Vec<PfJob> = (0..envs)
                .map(|e| pf_job(n, e, 0, truth(e, 0), &mut rng))
                .collect();
            let (mut a, mut c) = (PfBatch::new(envs, n), PfBatch::new(envs, n));
            ReferenceBackend
                .pf_cv_seed(&cv, &mut PfCvTask::of(&mut a, &init))
                .unwrap();
            b.pf_cv_seed(&cv, &mut PfCvTask::of(&mut c, &init)).unwrap();
            same_particles(b, (&a, &[]), (&c, &[]), &format!("n {n}: seeding"));
            assert!(a.vel.iter().any(|v| v[0] != 0.0), "velocities are seeded");
            for step in 1..=6u32 {
                let jobs = pf_step_jobs(n, envs, step, truth, &mut rng);
                let ra = ReferenceBackend
                    .pf_cv_update(&cv, &mut PfCvTask::of(&mut a, &jobs))
                    .unwrap();
                let rb = b
                    .pf_cv_update(&cv, &mut PfCvTask::of(&mut c, &jobs))
                    .unwrap();
                same_particles(b, (&a, &ra), (&c, &rb), &format!("cv n {n} step {step}"));
            }
        }
    }
}
