//! The particle filter of UAR-PF, as batch stages over many environments at once.
//!
//! Each environment has N particles over the object centre (world frame, m) and weights.
//! One update with a pose-proxy measurement z and covariance R = diag(σ_xy², σ_xy², σ_z²)
//! (floored) is, in order:
//!
//! 1. **predict** — add Gaussian process noise whose σ grows with the time since the last
//!    update: σ_k = √(base_k² + q_k²·Δt) (a random walk; lag-adaptive);
//! 2. **gate** — if z's x, y lie beyond `gate_sigma` standard deviations of the whole belief
//!    (diagonal Mahalanobis distance against belief covariance + R), the measurement is
//!    inconsistent with every particle (a teleport): re-seed the particles' x, y around z
//!    with covariance R and uniform weights instead of letting the weights collapse. The
//!    stressor moves the object in the table plane, so a z that lies beyond the gate is a
//!    measurement outlier (typically an occluded top face), not motion: the particles keep
//!    their z and the likelihood drops its z term for this update;
//! 3. **weight** — multiply by the Gaussian likelihood N(z; x_i, R), in log space with the
//!    maximum subtracted;
//! 4. **normalise** and **ESS** — w_i / Σw and ESS = 1/Σw², sums taken as a fixed pairwise
//!    tree over a power-of-two padding, so that a GPU reduction can reproduce them exactly;
//! 5. **resample** — low-variance (systematic) resampling when ESS < threshold·N.
//!
//! The functions here define one environment's update; [`crate::backend::ReferenceBackend`]
//! runs them one environment after another, [`crate::backend::Backend::pf_update`] runs the
//! whole update for a batch on any backend (rayon on the CPU, one fused kernel on the GPU).
//! All randomness is counter-based: (seed, episode, tick, stream), counter = particle index.

// Per-axis index loops mirror the WGSL kernels these functions are the reference for.
#![allow(clippy::needless_range_loop)]

use bytemuck::{Pod, Zeroable};
use serde::Serialize;

use crate::sim::rng::{CounterRng, Stream};

/// PF parameters (see [`crate::config::PfConfig`] for the documented defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfParams {
    pub particles: usize,
    /// Process-noise floor per axis (m).
    pub base_sigma: [f32; 3],
    /// Random-walk growth per axis (m/√s).
    pub q: [f32; 3],
    /// Observation σ floors (xy, z; m).
    pub obs_floor: [f32; 2],
    /// Re-seed when the measurement is farther than this many σ from the belief.
    pub gate_sigma: f32,
    /// A weighting that leaves ESS below this × N is a collapse: re-seed instead.
    pub collapse_frac: f32,
    /// Resample when ESS < this × N.
    pub resample_frac: f32,
}

impl PfParams {
    /// The parameters of a validated config.
    pub fn from_config(c: &crate::config::PfConfig) -> Self {
        Self {
            particles: c.particles as usize,
            base_sigma: [
                c.process_base_xy_m as f32,
                c.process_base_xy_m as f32,
                c.process_base_z_m as f32,
            ],
            q: [
                c.q_xy_m_per_sqrt_s as f32,
                c.q_xy_m_per_sqrt_s as f32,
                c.q_z_m_per_sqrt_s as f32,
            ],
            obs_floor: [c.obs_floor_xy_m as f32, c.obs_floor_z_m as f32],
            gate_sigma: c.gate_sigma as f32,
            collapse_frac: c.collapse_frac as f32,
            resample_frac: c.resample_frac as f32,
        }
    }

    /// The likelihood's σ per axis for a proxy with dispersion σ_xy, σ_z (m): the paper's
    /// diag(σ_xy², σ_xy², σ_z²), scaled by `scale`, floored.
    pub fn obs_sigma(&self, scale: f64, sigma_xy: f64, sigma_z: f64) -> [f32; 3] {
        let xy = ((sigma_xy * scale) as f32).max(self.obs_floor[0]);
        let z = ((sigma_z * scale) as f32).max(self.obs_floor[1]);
        [xy, xy, z]
    }
}

/// One environment's update request.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct PfJob {
    /// First particle of this environment in the batch arrays.
    pub offset: u32,
    pub seed: u32,
    pub episode: u32,
    pub tick: u32,
    /// Measurement (world, m) and its σ per axis (after floors).
    pub z: [f32; 3],
    /// Time since the last update (s).
    pub dt: f32,
    pub sigma: [f32; 3],
    /// 1 if the z component enters the likelihood, 0 if this measurement's z was judged
    /// an outlier by the gate (set by [`update_one`] and the kernels).
    pub use_z: f32,
}

/// Per-environment outputs of an update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PfStepReport {
    /// Particles were re-seeded around the measurement (teleport recovery).
    pub reseeded: bool,
    /// The measurement's z was an outlier and left out of the likelihood.
    pub z_outlier: bool,
    /// ESS after weighting, before resampling.
    pub ess_before: f32,
    /// ESS after the update (N after resampling or re-seeding).
    pub ess_after: f32,
    pub resampled: bool,
}

/// Particle states and weights of a batch: environment e owns particles
/// `offset_e .. offset_e + N`. Positions are (x, y, z, 0) so the layout matches a WGSL vec4.
/// Velocities (vx, vy, 0, 0; world frame, m/s) are the constant-velocity filter's
/// ([`crate::perception::pf_cv`]); the random-walk filter leaves them zero.
#[derive(Debug, Clone, PartialEq)]
pub struct PfBatch {
    pub n: usize,
    pub pos: Vec<[f32; 4]>,
    pub vel: Vec<[f32; 4]>,
    pub weight: Vec<f32>,
}

/// The belief summary of one environment (world frame, m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Belief {
    pub mean: [f64; 3],
    /// Weighted covariance (m²), row-major.
    pub cov: [[f64; 3]; 3],
    pub ess: f64,
}

/// Sum with a fixed pairwise tree over the next power of two (zeros padded).
pub fn tree_sum(v: &[f32]) -> f32 {
    let n = v.len().next_power_of_two().max(1);
    let mut buf = vec![0.0f32; n];
    buf[..v.len()].copy_from_slice(v);
    let mut half = n / 2;
    while half > 0 {
        for i in 0..half {
            buf[i] += buf[i + half];
        }
        half /= 2;
    }
    buf[0]
}

/// ESS = 1 / Σ w² of normalised weights.
pub fn ess(w: &[f32]) -> f32 {
    let sq: Vec<f32> = w.iter().map(|x| x * x).collect();
    1.0 / tree_sum(&sq)
}

impl PfBatch {
    /// `envs` environments of `n` particles each, all at the origin with uniform weights.
    pub fn new(envs: usize, n: usize) -> Self {
        Self {
            n,
            pos: vec![[0.0; 4]; envs * n],
            vel: vec![[0.0; 4]; envs * n],
            weight: vec![1.0 / n as f32; envs * n],
        }
    }

    /// The belief of the environment starting at `offset`.
    pub fn belief(&self, offset: usize) -> Belief {
        let (p, w) = (
            &self.pos[offset..offset + self.n],
            &self.weight[offset..offset + self.n],
        );
        let mut mean = [0.0f64; 3];
        for (x, wi) in p.iter().zip(w) {
            for k in 0..3 {
                mean[k] += *wi as f64 * x[k] as f64;
            }
        }
        let mut cov = [[0.0f64; 3]; 3];
        for (x, wi) in p.iter().zip(w) {
            for a in 0..3 {
                for b in 0..3 {
                    cov[a][b] += *wi as f64 * (x[a] as f64 - mean[a]) * (x[b] as f64 - mean[b]);
                }
            }
        }
        Belief {
            mean,
            cov,
            ess: ess(w) as f64,
        }
    }
}

/// Draw the first `axes` coordinates (3 = x, y, z; 2 = x, y) of one environment's particles
/// around `z` with σ `sigma` (world, m); uniform weights.
pub fn seed_particles(
    pos: &mut [[f32; 4]],
    weight: &mut [f32],
    job: &PfJob,
    stream: Stream,
    axes: usize,
) {
    let rng = CounterRng::new(job.seed, job.episode, job.tick, stream);
    let n = pos.len();
    for (i, (p, w)) in pos.iter_mut().zip(weight.iter_mut()).enumerate() {
        for k in 0..axes {
            p[k] = job.z[k] + job.sigma[k] * rng.normal((i * 3 + k) as u32);
        }
        p[3] = 0.0;
        *w = 1.0 / n as f32;
    }
}

/// The gate's verdict for one environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Gate {
    /// x, y inconsistent with the whole belief: a teleport.
    pub teleport: bool,
    /// z inconsistent with the whole belief: a measurement outlier.
    pub z_outlier: bool,
}

/// Step 1 for one environment: random-walk process noise σ_k = √(base² + q²·Δt).
pub fn predict(params: &PfParams, pos: &mut [[f32; 4]], job: &PfJob) {
    let rng = CounterRng::new(job.seed, job.episode, job.tick, Stream::PfPredict);
    let s: [f32; 3] = std::array::from_fn(|k| {
        (params.base_sigma[k] * params.base_sigma[k] + params.q[k] * params.q[k] * job.dt).sqrt()
    });
    // Draw i·3 + k moves particle i along axis k.
    rng.normals_each(pos.len() * 3, |j, z| pos[j / 3][j % 3] += s[j % 3] * z);
}

/// Step 2 for one environment: compare z with the belief, per axis group.
pub fn gate(params: &PfParams, pos: &[[f32; 4]], weight: &[f32], job: &PfJob) -> Gate {
    let mut d2 = [0.0f32; 3];
    for (k, d) in d2.iter_mut().enumerate() {
        let m = tree_sum(
            &pos.iter()
                .zip(weight)
                .map(|(p, w)| p[k] * w)
                .collect::<Vec<_>>(),
        );
        let var = tree_sum(
            &pos.iter()
                .zip(weight)
                .map(|(p, w)| (p[k] - m) * (p[k] - m) * w)
                .collect::<Vec<_>>(),
        );
        let s2 = var + job.sigma[k] * job.sigma[k];
        *d = (job.z[k] - m) * (job.z[k] - m) / s2;
    }
    let g2 = params.gate_sigma * params.gate_sigma;
    Gate {
        teleport: d2[0] + d2[1] > g2,
        z_outlier: d2[2] > g2,
    }
}

/// Step 3 for one environment: multiply the weights by N(z; x_i, R) (log space, max removed;
/// the reproducible `ln`/`exp` of [`crate::sim::fastmath`], shared with the WGSL kernel).
pub fn weight(pos: &[[f32; 4]], weight: &mut [f32], job: &PfJob) {
    let ll: Vec<f32> = pos
        .iter()
        .zip(weight.iter())
        .map(|(p, w)| {
            let mut l = 0.0f32;
            for k in 0..3 {
                let d = (p[k] - job.z[k]) / job.sigma[k];
                l -= 0.5 * d * d * if k == 2 { job.use_z } else { 1.0 };
            }
            l + crate::sim::fastmath::ln(w.max(f32::MIN_POSITIVE))
        })
        .collect();
    let m = ll.iter().copied().fold(f32::MIN, f32::max);
    for (w, l) in weight.iter_mut().zip(ll) {
        *w = crate::sim::fastmath::exp(l - m);
    }
}

/// Step 4 for one environment: normalise; returns the ESS.
pub fn normalise(weight: &mut [f32]) -> f32 {
    let s = tree_sum(weight);
    for w in weight.iter_mut() {
        *w /= s;
    }
    ess(weight)
}

/// Systematic resampling indices for normalised weights and offset r ∈ [0, 1/N): particle m
/// takes the first index whose cumulative weight exceeds U_m = r + m/N; the index is
/// clamped to N − 1 when the float sum of the weights falls short of 1.
pub fn systematic_indices(weight: &[f32], r: f32) -> Vec<u32> {
    let n = weight.len();
    let mut out = Vec::with_capacity(n);
    let mut c = weight[0];
    let mut i = 0usize;
    for m in 0..n {
        let u = r + m as f32 / n as f32;
        while u >= c && i + 1 < n {
            i += 1;
            c += weight[i];
        }
        out.push(i as u32);
    }
    out
}

/// Step 5 for one environment, once its ESS has fallen below `resample_frac`·N: systematic
/// resampling, leaving uniform weights. `vel`, the constant-velocity filter's particle
/// velocities, if any, are resampled with the positions.
pub fn resample(
    pos: &mut [[f32; 4]],
    vel: Option<&mut [[f32; 4]]>,
    weight: &mut [f32],
    job: &PfJob,
) {
    let n = pos.len();
    let r =
        CounterRng::new(job.seed, job.episode, job.tick, Stream::PfResample).uniform(0) / n as f32;
    let idx = systematic_indices(weight, r);
    let gather = |v: &mut [[f32; 4]]| {
        let old = v.to_vec();
        for (p, &j) in v.iter_mut().zip(&idx) {
            *p = old[j as usize];
        }
    };
    gather(pos);
    if let Some(vel) = vel {
        gather(vel);
    }
    weight.fill(1.0 / n as f32);
}

/// Step 4's re-seed around z (x, y), reported with the ESS the weights had before it
/// (`ess_before`; N on a teleport).
fn reseed(
    pos: &mut [[f32; 4]],
    weight: &mut [f32],
    job: &PfJob,
    z_outlier: bool,
    ess_before: f32,
) -> PfStepReport {
    seed_particles(pos, weight, job, Stream::PfReseed, 2);
    PfStepReport {
        reseeded: true,
        z_outlier,
        ess_before,
        ess_after: pos.len() as f32,
        resampled: false,
    }
}

/// The whole update for one environment, step by step: the reference every backend's
/// [`crate::backend::Backend::pf_update`] reproduces. ESS after a re-seed is N exactly
/// (uniform weights).
pub fn update_one(
    params: &PfParams,
    pos: &mut [[f32; 4]],
    weight: &mut [f32],
    job: &PfJob,
) -> PfStepReport {
    predict(params, pos, job);
    weigh_predicted(params, pos, None, weight, job)
}

/// Steps 2–5 for one environment whose particles `pos` are predicted to the measurement's
/// time: gate, re-seed or weight, normalise, resample. `vel`, the constant-velocity filter's
/// particle velocities, if any, are resampled with the positions and kept by a re-seed.
pub fn weigh_predicted(
    params: &PfParams,
    pos: &mut [[f32; 4]],
    vel: Option<&mut [[f32; 4]]>,
    weight: &mut [f32],
    job: &PfJob,
) -> PfStepReport {
    let n = pos.len() as f32;
    let g = gate(params, pos, weight, job);
    let job = PfJob {
        use_z: if g.z_outlier { 0.0 } else { 1.0 },
        ..*job
    };
    if g.teleport {
        return reseed(pos, weight, &job, g.z_outlier, n);
    }
    self::weight(pos, weight, &job);
    let before = normalise(weight);
    if before < params.collapse_frac * n {
        // A collapse: the weights carry no information; start afresh around z (x, y).
        return reseed(pos, weight, &job, g.z_outlier, before);
    }
    // Resample unless ESS ≥ resample_frac·N (a NaN ESS resamples).
    let kept = before >= params.resample_frac * n;
    if !kept {
        resample(pos, vel, weight, &job);
    }
    PfStepReport {
        reseeded: false,
        z_outlier: g.z_outlier,
        ess_before: before,
        ess_after: if kept { before } else { n },
        resampled: !kept,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_sum_is_exact_on_small_integers() {
        let v: Vec<f32> = (1..=100).map(|x| x as f32).collect();
        assert_eq!(tree_sum(&v), 5050.0);
        assert_eq!(tree_sum(&[]), 0.0);
    }
}
