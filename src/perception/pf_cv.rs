//! The constant-velocity particle filter of `uar-pf-cv`, as batch stages over many
//! environments at once.
//!
//! Each particle carries a position (x, y, z; world frame, m) and a planar velocity (vx, vy;
//! world frame, m/s). One update with a pose-proxy measurement captured Δt after the last
//! one is, in order:
//!
//! 1. **predict** — first the stop: with probability min(r·Δt, 1) (`[pf_cv]`'s
//!    `stop_rate_per_s` r) a particle's planar velocity is set to zero, so that a belief
//!    holds the hypothesis that the object has come to rest (a belt's end, a hand's touch);
//!    then constant velocity with white-noise acceleration in x and y: per axis,
//!    with n₁, n₂ standard normals, x ← x + v·Δt + σ_p·(√3/2·n₁ + ½·n₂) + b·n₃ and
//!    v ← v + σ_v·n₁, σ_v = √(q·Δt), σ_p = √(q·Δt³/3) — the exact discretisation of a white
//!    acceleration of spectral density q (position variance q·Δt³/3, velocity variance q·Δt,
//!    covariance q·Δt²/2, correlation √3/2) — plus `[pf]`'s position floor b per update; z
//!    follows `[pf]`'s random walk, as in [`crate::perception::pf::predict`];
//! 2. – 5. the gate, the weighting, the normalisation and the resampling of
//!    [`crate::perception::pf::weigh_predicted`], the velocities resampled with the
//!    positions and kept by a teleport's re-seed (a teleport moves the cube, not the belt).
//!    There is no collapse rule: a weighting that leaves few particles is the filter
//!    learning the velocity, and resampling keeps what it learnt where a re-seed would not.
//!
//! The batch's particles are measured at their frames' *capture* times, so the belief is
//! the object's state at the last capture; [`predict_ahead`] carries its mean and
//! covariance to a later time analytically. [`crate::backend::ReferenceBackend`] runs
//! [`update_one`] one environment after another, [`crate::backend::Backend::pf_cv_update`]
//! the whole update for a batch on any backend. All randomness is counter-based: (seed,
//! episode, tick, stream), counter = particle index.

// Per-axis index loops mirror the WGSL kernels these functions are the reference for.
#![allow(clippy::needless_range_loop)]

use serde::Serialize;

use super::pf::{seed_particles, weigh_predicted, Belief, PfBatch, PfJob, PfParams, PfStepReport};
use crate::sim::rng::{CounterRng, Stream};

/// √3/2: the correlation of the position and velocity noise of a white acceleration.
pub const WNA_CORRELATION: f32 = 0.866_025_4;

/// Draws per particle per prediction: normals, two per planar axis for the white
/// acceleration, one per planar axis for the position floor, one for z; then one uniform,
/// the stop (`stop_rate`).
pub const PREDICT_DRAWS: u32 = 8;

/// The constant-velocity filter's parameters: `[pf]`'s as it weighs with them, and its own
/// (see [`crate::config::PfCvConfig`] for the documented defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfCvParams {
    /// `[pf]`'s parameters without the collapse rule (`collapse_frac` 0; see the module
    /// docs): particles, process-noise floors, z's random walk, likelihood, gate,
    /// resampling.
    pub pf: PfParams,
    /// Spectral density q of the white-noise acceleration in x and y (m²/s³).
    pub accel_q: f32,
    /// σ of each velocity component at initialisation (m/s).
    pub init_velocity_sigma: f32,
    /// The longest lead the belief is predicted ahead of its last capture (s).
    pub max_lead_s: f64,
    /// The rate at which a particle's velocity is set to zero (1/s; a stop with probability
    /// min(rate·Δt, 1) per prediction).
    pub stop_rate: f32,
}

impl PfCvParams {
    /// The parameters of a validated config (`[pf]` and `[pf_cv]`).
    pub fn from_config(cfg: &crate::config::Config) -> Self {
        let c = &cfg.pf_cv;
        Self {
            pf: PfParams {
                collapse_frac: 0.0,
                ..PfParams::from_config(&cfg.pf)
            },
            accel_q: c.accel_q_m2_per_s3 as f32,
            init_velocity_sigma: c.init_velocity_sigma_m_s as f32,
            max_lead_s: c.max_lead_s,
            stop_rate: c.stop_rate_per_s as f32,
        }
    }
}

/// Initialise one environment's particles at the measurement of `job`: positions as
/// [`seed_particles`] draws them at the plan ([`Stream::PfInit`], x, y, z), velocities
/// around zero (a still cube) with σ `init_velocity_sigma` per axis
/// ([`Stream::PfCvVelocity`]); uniform weights.
pub fn seed_one(
    cv: &PfCvParams,
    pos: &mut [[f32; 4]],
    vel: &mut [[f32; 4]],
    weight: &mut [f32],
    job: &PfJob,
) {
    seed_particles(pos, weight, job, Stream::PfInit, 3);
    let rng = CounterRng::new(job.seed, job.episode, job.tick, Stream::PfCvVelocity);
    for (i, v) in vel.iter_mut().enumerate() {
        let c = i as u32 * 2;
        *v = [
            cv.init_velocity_sigma * rng.normal(c),
            cv.init_velocity_sigma * rng.normal(c + 1),
            0.0,
            0.0,
        ];
    }
}

/// The process noise's σ over `dt` (s): (σ_p, σ_v, b) in x, y — position noise of the white
/// acceleration (m), velocity noise (m/s), position floor (m) — and z's random walk (m).
pub fn process_sigma(cv: &PfCvParams, dt: f32) -> [f32; 4] {
    let (pf, q) = (&cv.pf, cv.accel_q);
    let z = (pf.base_sigma[2] * pf.base_sigma[2] + pf.q[2] * pf.q[2] * dt).sqrt();
    [
        (q * dt * dt * dt / 3.0).sqrt(),
        (q * dt).sqrt(),
        pf.base_sigma[0],
        z,
    ]
}

/// The probability that a particle stops in a prediction over `dt` (s): min(rate·Δt, 1).
pub fn stop_probability(cv: &PfCvParams, dt: f32) -> f32 {
    (cv.stop_rate * dt).min(1.0)
}

/// Step 1 for one environment: constant-velocity prediction over `job.dt` with white-noise
/// acceleration (see the module docs), draws from [`Stream::PfCvPredict`], counter
/// `i·PREDICT_DRAWS + k`.
pub fn predict(cv: &PfCvParams, pos: &mut [[f32; 4]], vel: &mut [[f32; 4]], job: &PfJob) {
    let rng = CounterRng::new(job.seed, job.episode, job.tick, Stream::PfCvPredict);
    let [sp, sv, b, sz] = process_sigma(cv, job.dt);
    let stop_p = stop_probability(cv, job.dt);
    for (i, (p, v)) in pos.iter_mut().zip(vel.iter_mut()).enumerate() {
        let c = i as u32 * PREDICT_DRAWS;
        if rng.uniform(c + 7) < stop_p {
            v[0] = 0.0;
            v[1] = 0.0;
        }
        for k in 0..2 {
            let n1 = rng.normal(c + 2 * k as u32);
            let n2 = rng.normal(c + 2 * k as u32 + 1);
            let floor = rng.normal(c + 4 + k as u32);
            let drift = p[k] + v[k] * job.dt;
            p[k] = drift + sp * (WNA_CORRELATION * n1 + 0.5 * n2) + b * floor;
            v[k] += sv * n1;
        }
        p[2] += sz * rng.normal(c + 6);
    }
}

/// The whole update for one environment: [`predict`], then
/// [`crate::perception::pf::weigh_predicted`] with `cv.pf` — the reference every backend's
/// [`crate::backend::Backend::pf_cv_update`] reproduces.
pub fn update_one(
    cv: &PfCvParams,
    pos: &mut [[f32; 4]],
    vel: &mut [[f32; 4]],
    weight: &mut [f32],
    job: &PfJob,
) -> PfStepReport {
    predict(cv, pos, vel, job);
    weigh_predicted(&cv.pf, pos, Some(vel), weight, job)
}

/// The velocity part of a constant-velocity belief (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VelocityBelief {
    /// Weighted mean velocity (vx, vy; m/s).
    pub mean: [f64; 2],
    /// Weighted covariance of the velocity (m²/s²), row-major.
    pub cov: [[f64; 2]; 2],
    /// Weighted cross-covariance of the position and the velocity: `cross[a][b]` =
    /// Cov(position a, velocity b) (m²/s), a, b ∈ {x, y}.
    pub cross: [[f64; 2]; 2],
}

/// The velocity belief of the environment starting at `offset`, about the position mean
/// `pos_mean` (world, m; [`PfBatch::belief`]'s).
pub fn velocity_belief(batch: &PfBatch, offset: usize, pos_mean: &[f64; 3]) -> VelocityBelief {
    let r = offset..offset + batch.n;
    let (p, v, w) = (
        &batch.pos[r.clone()],
        &batch.vel[r.clone()],
        &batch.weight[r],
    );
    let mut mean = [0.0f64; 2];
    for (x, wi) in v.iter().zip(w) {
        for k in 0..2 {
            mean[k] += *wi as f64 * x[k] as f64;
        }
    }
    let (mut cov, mut cross) = ([[0.0f64; 2]; 2], [[0.0f64; 2]; 2]);
    for ((x, vi), wi) in p.iter().zip(v).zip(w) {
        let wi = *wi as f64;
        for a in 0..2 {
            for b in 0..2 {
                let dv = vi[b] as f64 - mean[b];
                cov[a][b] += wi * (vi[a] as f64 - mean[a]) * dv;
                cross[a][b] += wi * (x[a] as f64 - pos_mean[a]) * dv;
            }
        }
    }
    VelocityBelief { mean, cov, cross }
}

/// The belief `pos` (at its last capture), `vel` carried `lead_s` seconds ahead under the
/// constant-velocity model with white-acceleration density `accel_q` (m²/s³): the mean
/// position (world, m; z unchanged) and the planar covariance (m²)
/// Σ_pp + τ·(C + Cᵀ) + τ²·Σ_vv + q·τ³/3·I, C the position–velocity cross-covariance.
pub fn predict_ahead(
    pos: &Belief,
    vel: &VelocityBelief,
    accel_q: f64,
    lead_s: f64,
) -> ([f64; 3], [[f64; 2]; 2]) {
    let t = lead_s;
    let m = pos.mean;
    let mean = [m[0] + vel.mean[0] * t, m[1] + vel.mean[1] * t, m[2]];
    let mut cov = [[0.0f64; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            let noise = if a == b {
                accel_q * t * t * t / 3.0
            } else {
                0.0
            };
            cov[a][b] = pos.cov[a][b]
                + t * (vel.cross[a][b] + vel.cross[b][a])
                + t * t * vel.cov[a][b]
                + noise;
        }
    }
    (mean, cov)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_process_noise_is_the_white_accelerations() {
        let cfg = crate::config::Config::default();
        let cv = PfCvParams {
            accel_q: 0.003,
            ..PfCvParams::from_config(&cfg)
        };
        let [sp, sv, b, _] = process_sigma(&cv, 0.1);
        assert!((sv as f64 - (0.003f64 * 0.1).sqrt()).abs() < 1e-7);
        assert!((sp as f64 - (0.003f64 * 1e-3 / 3.0).sqrt()).abs() < 1e-7);
        assert_eq!(b, cfg.pf.process_base_xy_m as f32);
        // Nothing moves a particle over no time but the floor.
        assert_eq!(process_sigma(&cv, 0.0)[..2], [0.0, 0.0]);
        // The filter weighs as `[pf]` says, without the collapse rule.
        assert_eq!(cv.pf.collapse_frac, 0.0);
        assert_eq!(cv.pf.resample_frac, cfg.pf.resample_frac as f32);
    }
}
