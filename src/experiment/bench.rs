//! `ulag bench`: wall-time measurements of the pipeline (speed is measured here, never
//! asserted in a test).

use std::time::Instant;

use serde::Serialize;

use crate::backend::{Backend, NnJob, PfTask, RayJob};
use crate::error::Result;
use crate::experiment::grid::GridSpec;
use crate::perception::icp::{register, IcpParams};
use crate::perception::pf::{PfBatch, PfJob};
use crate::pipeline::{run_batch, RunOptions, StageShares, StageTimings};
use crate::pipeline::{EpisodeSpec, Model};
use crate::retarget::Mode;
use crate::sim::camera::Roi;
use crate::sim::rng::Stream;
use crate::sim::scene::{build_scene, CubePose, Scene};

/// One benchmark row.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub what: String,
    pub mode: Mode,
    pub episodes: usize,
    /// Median over repetitions of the wall time of one episode run alone (ms).
    pub single_episode_ms_median: f64,
    /// Episodes per second when all episodes run as one batch (best repetition).
    pub batch_episodes_per_s: f64,
    /// Share of the batch's stage time spent per stage.
    pub stage_share: StageShares,
    /// Mean cube points per capture.
    pub mean_cube_points: f64,
}

/// What [`bench_episodes`] times: `seeds` episodes of one mode at one cell, `reps` times.
#[derive(Debug, Clone)]
pub struct EpisodeBench {
    pub mode: Mode,
    /// Shift r (cm).
    pub shift_cm: f64,
    /// Lag L (ms).
    pub lag_ms: f64,
    /// Seeds 0 .. seeds.
    pub seeds: u32,
    /// Repetitions of each measurement.
    pub reps: usize,
}

/// Time the episodes of `cell`, `cell.reps` times, each alone and all as one batch.
pub fn bench_episodes(
    model: &Model,
    backend: &dyn Backend,
    cell: &EpisodeBench,
) -> Result<BenchRow> {
    let EpisodeBench {
        ref mode,
        shift_cm,
        lag_ms,
        seeds,
        reps,
    } = *cell;
    let specs: Vec<EpisodeSpec> = (0..seeds)
        .map(|seed| EpisodeSpec::new(mode.clone(), shift_cm, lag_ms, 0, seed))
        .collect();
    let opts = RunOptions::default();
    let mut single = Vec::new();
    let mut points = (0u64, 0u64);
    for _ in 0..reps {
        for s in &specs {
            let t = Instant::now();
            let (out, _) = run_batch(model, backend, std::slice::from_ref(s), &opts)?;
            single.push(t.elapsed().as_secs_f64() * 1e3);
            for p in &out[0].points_per_capture {
                points.0 += *p as u64;
                points.1 += 1;
            }
        }
    }
    single.sort_by(f64::total_cmp);
    let mut best = f64::MAX;
    let mut best_t = StageTimings::default();
    for _ in 0..reps {
        let t = Instant::now();
        let (_, timings) = run_batch(model, backend, &specs, &opts)?;
        let e = t.elapsed().as_secs_f64();
        if e < best {
            best = e;
            best_t = timings;
        }
    }
    Ok(BenchRow {
        what: format!("episode r={shift_cm}cm L={lag_ms}ms"),
        mode: mode.clone(),
        episodes: specs.len(),
        single_episode_ms_median: single[single.len() / 2],
        batch_episodes_per_s: specs.len() as f64 / best,
        stage_share: best_t.shares(),
        mean_cube_points: points.0 as f64 / points.1.max(1) as f64,
    })
}

/// One grid-throughput measurement.
#[derive(Debug, Clone, Serialize)]
pub struct GridBenchRow {
    pub seeds: u32,
    pub episodes: usize,
    pub wall_s: f64,
    pub episodes_per_s: f64,
    /// Share of the best repetition's stage time per stage.
    pub stage_share: StageShares,
}

/// The paper's 150 cells with enough seeds for at least `envs` episodes (ceil(envs/150)).
pub fn grid_for(envs: usize) -> GridSpec {
    cells_for(&GridSpec::paper(), envs)
}

/// The cells of `cells` (its seeds aside) with enough seeds for at least `envs` episodes:
/// ceil(envs / cells), at least one.
pub fn cells_for(cells: &GridSpec, envs: usize) -> GridSpec {
    let per_seed = GridSpec {
        seeds: 1,
        ..cells.clone()
    }
    .episode_count()
    .max(1);
    GridSpec {
        seeds: (envs as u64).div_ceil(per_seed).clamp(1, u32::MAX as u64) as u32,
        ..cells.clone()
    }
}

/// Run [`grid_for`]`(envs)` in memory (no files) as one batch of all its episodes; the best
/// of `reps` wall times.
pub fn bench_grid(
    model: &Model,
    backend: &dyn Backend,
    envs: usize,
    reps: usize,
) -> Result<GridBenchRow> {
    bench_cells(model, backend, &GridSpec::paper(), envs, reps)
}

/// Run [`cells_for`]`(cells, envs)` in memory (no files) as one batch of all its episodes
/// (checked first: [`GridSpec::check`], [`GridSpec::check_cells`]); the best of `reps`
/// wall times.
pub fn bench_cells(
    model: &Model,
    backend: &dyn Backend,
    cells: &GridSpec,
    envs: usize,
    reps: usize,
) -> Result<GridBenchRow> {
    let grid = cells_for(cells, envs);
    grid.check()?;
    grid.check_cells(model)?;
    let specs = grid.episodes();
    let mut best = f64::MAX;
    let mut best_t = StageTimings::default();
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let mut n = 0usize;
        let timings = crate::pipeline::run_batch_streaming(
            model,
            backend,
            &specs,
            &RunOptions::default(),
            &mut |done| {
                n += done.len();
                Ok(())
            },
        )?;
        debug_assert_eq!(n, specs.len());
        let e = t.elapsed().as_secs_f64();
        if e < best {
            best = e;
            best_t = timings;
        }
    }
    Ok(GridBenchRow {
        seeds: grid.seeds,
        episodes: specs.len(),
        wall_s: best,
        episodes_per_s: specs.len() as f64 / best,
        stage_share: best_t.shares(),
    })
}

/// One kernel-throughput measurement of a backend at one batch size.
#[derive(Debug, Clone, Serialize)]
pub struct KernelBenchRow {
    pub backend: String,
    pub envs: usize,
    /// Depth rays per second (32×32-pixel regions of interest, as the pipeline casts them).
    pub rays_per_s: f64,
    /// Particle updates per second (one full PF update, N = 128, all six steps).
    pub particles_per_s: f64,
    /// ICP correspondences (nearest reference point of one query point) per second; 600
    /// queries against 600 reference points per environment (one ICP iteration on cube
    /// clouds 2 mm apart), the search structures built within each timed call.
    pub correspondences_per_s: f64,
}

/// The best wall time (s) of `reps` (at least 1) runs of `f`.
fn best_of(reps: usize, f: &mut dyn FnMut() -> Result<()>) -> Result<f64> {
    let mut best = f64::MAX;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// Pixels of each raycast job: a 32×32 region of interest, as the pipeline casts them.
const RAY_ROI_PX: u32 = 32;
/// Points of each correspondence job's query and reference clouds.
const NN_POINTS: usize = 600;
/// Distinct clouds the correspondence jobs cycle through.
const NN_CLOUDS: usize = 64;

/// Every environment's scene with the arm at neutral and the cube spread over ±4 cm (world
/// frame), and the region each is cast over: 32×32 pixels at the image centre.
fn raycast_workload(model: &Model, envs: usize) -> (Vec<Scene>, Roi) {
    let cfg = &model.cfg;
    let fk = crate::sim::robot::forward(&cfg.robot.neutral_q_rad, &model.base);
    let scenes: Vec<Scene> = (0..envs)
        .map(|e| {
            let cube = CubePose {
                center: nalgebra::Vector3::new(
                    -0.04 + 0.08 * (e % 97) as f64 / 97.0,
                    -0.04 + 0.08 * (e % 89) as f64 / 89.0,
                    0.02,
                ),
                yaw: 0.0,
            };
            build_scene(cfg, &fk, cfg.gripper.max_width_m, &cube)
        })
        .collect();
    let half = RAY_ROI_PX / 2;
    let (cr, cc) = (
        model.camera.height / 2 - half,
        model.camera.width / 2 - half,
    );
    let roi = Roi {
        r0: cr,
        c0: cc,
        r1: cr + RAY_ROI_PX,
        c1: cc + RAY_ROI_PX,
    };
    (scenes, roi)
}

/// One PF job per environment of `n` particles, all with the same measurement (m, world
/// frame) and measurement σ (m).
fn pf_jobs(envs: usize, n: usize) -> Vec<PfJob> {
    (0..envs)
        .map(|e| PfJob {
            offset: (e * n) as u32,
            seed: 0,
            episode: e as u32,
            tick: 3,
            z: [0.01, -0.02, 0.02],
            dt: 0.1,
            sigma: [0.0023, 0.0023, 0.0022],
            use_z: 1.0,
        })
        .collect()
}

/// `m` points on the three visible faces of the 4 cm cube (world frame, m), sample `k`,
/// shifted by `off` in x, y.
fn cube_cloud(k: usize, m: usize, off: [f32; 2]) -> Vec<[f32; 3]> {
    (0..m)
        .map(|i| {
            let u = ((i * 7919 + k * 104_729) % 1000) as f32 / 1000.0 * 0.04 - 0.02;
            let v = ((i * 6007 + k * 15_485_863) % 1000) as f32 / 1000.0 * 0.04 - 0.02;
            let p = match i % 3 {
                0 => [u, v, 0.04],
                1 => [0.02, u, v + 0.02],
                _ => [u, 0.02, v + 0.02],
            };
            [p[0] + off[0], p[1] + off[1], p[2]]
        })
        .collect()
}

/// Measure the batched kernels of `backend` on `envs` environments (best of `reps`).
pub fn bench_kernels(
    model: &Model,
    backend: &dyn Backend,
    envs: usize,
    reps: usize,
) -> Result<KernelBenchRow> {
    // Raycast: every environment's scene at neutral, a 32×32 region around the cube.
    let (scenes, roi) = raycast_workload(model, envs);
    let jobs: Vec<RayJob<'_>> = scenes.iter().map(|scene| RayJob { scene, roi }).collect();
    let t_ray = best_of(reps, &mut || backend.raycast(&model.cam, &jobs).map(|_| ()))?;
    // PF: one update of every environment.
    let n = model.cfg.pf.particles as usize;
    let mut pf = PfBatch::new(envs, n);
    let pf_jobs = pf_jobs(envs, n);
    let mut tasks = PfTask::of(&mut pf, &pf_jobs);
    backend.pf_seed(&mut tasks, Stream::PfInit, 3)?;
    let t_pf = best_of(reps, &mut || {
        backend.pf_update(&model.pf, &mut tasks).map(|_| ())
    })?;
    // Correspondences: one ICP iteration near convergence — 600 points on the three visible
    // faces of the 4 cm cube matched against another 600-point sample of it, 2 mm away.
    let clouds = envs.min(NN_CLOUDS);
    let refs: Vec<Vec<[f32; 3]>> = (0..clouds)
        .map(|k| cube_cloud(k, NN_POINTS, [0.0, 0.0]))
        .collect();
    let queries: Vec<Vec<[f32; 3]>> = (0..clouds)
        .map(|k| cube_cloud(k + 1000, NN_POINTS, [0.0012, 0.0016]))
        .collect();
    let mut nn_jobs: Vec<NnJob> = (0..envs)
        .map(|e| NnJob {
            query: &queries[e % queries.len()],
            reference: &refs[e % refs.len()],
            max_d2: 9e-4,
            hints: None,
        })
        .collect();
    // Each repetition builds its search structures afresh on every backend: the CPU keeps
    // none between calls, and the GPU's kept layouts would otherwise be timed only once.
    let t_nn = best_of(reps, &mut || {
        backend.clear_caches();
        backend.nearest_neighbours(&mut nn_jobs).map(|_| ())
    })?;
    Ok(KernelBenchRow {
        backend: backend.info().to_string(),
        envs,
        rays_per_s: (envs * (RAY_ROI_PX * RAY_ROI_PX) as usize) as f64 / t_ray,
        particles_per_s: (envs * n) as f64 / t_pf,
        correspondences_per_s: (envs * NN_POINTS) as f64 / t_nn,
    })
}

/// One ICP-registration timing (see [`bench_icp`]).
#[derive(Debug, Clone, Serialize)]
pub struct IcpBenchRow {
    /// Median wall time of one registration (ms), search-structure build included.
    pub median_ms: f64,
    /// Fastest registration (ms).
    pub min_ms: f64,
    /// Registrations timed.
    pub reps: usize,
    /// Correspondences / source points at the final estimate.
    pub fitness: f64,
    /// RMS distance of the correspondences at the final estimate (m).
    pub inlier_rmse: f64,
    /// Rigid updates applied.
    pub iterations: u32,
    /// Stopped on the |Δfitness|, |Δrmse| criterion before the iteration cap.
    pub converged: bool,
    /// Why the registration fell back to the identity or its last estimate (too few points,
    /// degenerate correspondences), if it did: then the timing is that of the fallback.
    pub fallback: Option<String>,
    /// Source and target points.
    pub points: [usize; 2],
}

/// Time `reps` (at least 1) registrations of `source` onto `target` (world frame, m) on
/// `backend`, each from the identity and each building its search structure afresh (the
/// backend's kept structures are dropped before each, outside the timed span), as Open3D's `registration_icp`
/// builds its k-d tree per call. File reading is not part of it.
pub fn bench_icp(
    backend: &dyn Backend,
    source: &[[f32; 3]],
    target: &[[f32; 3]],
    params: IcpParams,
    reps: usize,
) -> Result<IcpBenchRow> {
    let mut times = Vec::with_capacity(reps.max(1));
    let mut last = None;
    for _ in 0..reps.max(1) {
        backend.clear_caches();
        let (s, t) = (source.to_vec(), target.to_vec());
        let start = Instant::now();
        let r = register(backend, s, t, params)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    let r = last.expect("at least one repetition");
    times.sort_by(f64::total_cmp);
    Ok(IcpBenchRow {
        median_ms: times[times.len() / 2],
        min_ms: times[0],
        reps: times.len(),
        fitness: r.fitness,
        inlier_rmse: r.inlier_rmse,
        iterations: r.iterations,
        converged: r.converged,
        fallback: r.fallback,
        points: [source.len(), target.len()],
    })
}
