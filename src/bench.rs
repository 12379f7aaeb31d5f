//! `ulag bench`: wall-time measurements of the pipeline (speed is measured here, never
//! asserted in a test).

use std::time::Instant;

use serde::Serialize;

use crate::backend::Backend;
use crate::batch::{EpisodeSpec, Model};
use crate::error::Result;
use crate::pipeline::{run_batch, RunOptions, StageTimings};
use crate::retarget::Mode;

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
    /// Share of the batch's wall time spent per stage, in pipeline order
    /// (capture, retarget, servo+IK+FK, contact, fsm, log).
    pub stage_share: [f64; 6],
    /// Mean cube points per capture.
    pub mean_cube_points: f64,
}

fn shares(t: &StageTimings) -> [f64; 6] {
    let v = [
        t.capture,
        t.retarget,
        t.servo_ik_fk,
        t.contact,
        t.fsm,
        t.log,
    ]
    .map(|d| d.as_secs_f64());
    let sum: f64 = v.iter().sum::<f64>().max(1e-12);
    v.map(|x| x / sum)
}

/// Time `seeds` episodes of `mode` at (shift, lag), `reps` times, alone and as one batch.
pub fn bench_episodes(
    model: &Model,
    backend: &dyn Backend,
    mode: Mode,
    shift_cm: f64,
    lag_ms: f64,
    seeds: u32,
    reps: usize,
) -> Result<BenchRow> {
    let specs: Vec<EpisodeSpec> = (0..seeds)
        .map(|seed| EpisodeSpec {
            mode,
            shift_m: shift_cm / 100.0,
            lag_ms,
            seed_base: 0,
            seed,
            direction_rad: None,
        })
        .collect();
    let opts = RunOptions::default();
    let mut single = Vec::new();
    let mut points = (0u64, 0u64);
    for _ in 0..reps {
        for s in &specs {
            let t = Instant::now();
            let (out, _) = run_batch(model, backend, std::slice::from_ref(s), &opts)?;
            single.push(t.elapsed().as_secs_f64() * 1e3);
            for p in &out[0].record.points_per_capture {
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
        mode,
        episodes: specs.len(),
        single_episode_ms_median: single[single.len() / 2],
        batch_episodes_per_s: specs.len() as f64 / best,
        stage_share: shares(&best_t),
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
}

/// Run `grid` in memory (no files) in batches of `batch_size`; the best of `reps` wall times.
pub fn bench_grid(
    model: &Model,
    backend: &dyn Backend,
    grid: &crate::grid::GridSpec,
    batch_size: usize,
    reps: usize,
) -> Result<GridBenchRow> {
    let specs = grid.episodes();
    let mut best = f64::MAX;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let mut n = 0usize;
        for chunk in specs.chunks(batch_size.max(1)) {
            crate::pipeline::run_batch_streaming(
                model,
                backend,
                chunk,
                &RunOptions::default(),
                &mut |done| {
                    n += done.len();
                    Ok(())
                },
            )?;
        }
        debug_assert_eq!(n, specs.len());
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(GridBenchRow {
        seeds: grid.seeds,
        episodes: specs.len(),
        wall_s: best,
        episodes_per_s: specs.len() as f64 / best,
    })
}
