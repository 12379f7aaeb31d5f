//! The pose proxy and cloud-quality metrics of paper §II-B.
//!
//! From a segmented world-frame cloud: clip each axis to its [low, high] percentiles (1st
//! and 99th by default; linear interpolation between order statistics, as numpy does) and
//! keep the points inside all three intervals; the proxy is the centre of their
//! axis-aligned box in x and y and `top − a/2` in z. Quality: n (points kept),
//! σ_xy = √λ_max(cov_xy) (sample covariance, n − 1) and σ_z = std(z) (population).

use nalgebra::Vector3;
use serde::Serialize;

use crate::config::PerceptionConfig;

/// The pose proxy of one cloud (world frame, m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Proxy {
    /// Enough points survived the clipping.
    pub valid: bool,
    /// Object-centre estimate ô = (ĉx, ĉy, top − a/2) (m, world).
    pub center: [f64; 3],
    /// Top of the clipped box, h_z (m, world).
    pub top_z: f64,
    /// Points in the clipped cloud, n_t.
    pub n: u32,
    /// Lateral dispersion σ_xy (m).
    pub sigma_xy: f64,
    /// Depth dispersion σ_z (m).
    pub sigma_z: f64,
}

impl Proxy {
    /// An invalid proxy from a cloud of `n` points.
    pub fn invalid(n: u32) -> Self {
        Self {
            valid: false,
            center: [f64::NAN; 3],
            top_z: f64::NAN,
            n,
            sigma_xy: f64::NAN,
            sigma_z: f64::NAN,
        }
    }

    /// The centre as a vector.
    pub fn center_v(&self) -> Vector3<f64> {
        Vector3::from(self.center)
    }
}

/// Where percentile `p` (0..=100) of `n ≥ 2` sorted values lies: between order statistics
/// `i` and `i + 1`, at fraction `f` from the first (linear interpolation).
fn percentile_at(n: usize, p: f64) -> (usize, f64) {
    let x = p / 100.0 * (n - 1) as f64;
    let i = (x.floor() as usize).min(n - 2);
    (i, x - i as f64)
}

/// Percentile `p` (0..=100) of sorted values, linear interpolation.
pub fn percentile_sorted(sorted: &[f64], p: f64) -> f64 {
    if sorted.len() == 1 {
        return sorted[0];
    }
    let (i, f) = percentile_at(sorted.len(), p);
    sorted[i] + (sorted[i + 1] - sorted[i]) * f
}

/// [`percentile_sorted`] of `values` (as f64) as if sorted (by `total_cmp`), found by selection
/// instead of a sort: the same two order statistics, so the same result; `values` is
/// reordered.
fn percentile_select(values: &mut [f32], p: f64) -> f64 {
    if values.len() == 1 {
        return values[0] as f64;
    }
    // f32 → f64 is exact and keeps the order, so the f32 order statistics are the f64 ones.
    let (i, f) = percentile_at(values.len(), p);
    let (a, b) = order_pair(values, i);
    let (a, b) = (a as f64, b as f64);
    a + (b - a) * f
}

/// How near an end of the values (in order statistics) [`order_pair`] finds its pair by one
/// pass with a small sorted buffer rather than by a selection (the proxy's 1st and 99th
/// percentiles lie there for any cloud the camera sees).
const NEAR_END: usize = 16;

/// Order statistics `i` and `i + 1` (`i + 1 < values.len()`) of `values` by `f32::total_cmp`,
/// under which equal values have equal bits, so however found they are the same two values;
/// `values` may be reordered.
fn order_pair(values: &mut [f32], i: usize) -> (f32, f32) {
    let n = values.len();
    if i + 2 <= NEAR_END {
        let b = first_in_order(values, i + 2, |x, y| x.total_cmp(&y).is_lt());
        (b[i], b[i + 1])
    } else if n - i <= NEAR_END {
        // The n − i largest, largest first: statistic i is the last of them.
        let m = n - i;
        let b = first_in_order(values, m, |x, y| x.total_cmp(&y).is_gt());
        (b[m - 1], b[m - 2])
    } else {
        let (_, a, above) = values.select_nth_unstable_by(i, f32::total_cmp);
        let a = *a;
        (a, above.iter().copied().min_by(f32::total_cmp).unwrap_or(a))
    }
}

/// The first `k` (1..=[`NEAR_END`], at most `values.len()`) of `values` in the strict order
/// `before`, in that order, at the front of the returned buffer.
fn first_in_order(values: &[f32], k: usize, before: impl Fn(f32, f32) -> bool) -> [f32; NEAR_END] {
    let mut buf = [0.0f32; NEAR_END];
    let mut len = 0;
    for &x in values {
        if len == k && !before(x, buf[k - 1]) {
            continue;
        }
        // Insert x after the kept values not after it, dropping the last when full.
        let mut j = len.min(k - 1);
        while j > 0 && before(x, buf[j - 1]) {
            buf[j] = buf[j - 1];
            j -= 1;
        }
        buf[j] = x;
        len = (len + 1).min(k);
    }
    buf
}

/// Compute the proxy of `cloud` for a cube of edge `edge` (m).
pub fn pose_proxy(cloud: &[[f32; 3]], edge: f64, cfg: &PerceptionConfig) -> Proxy {
    if cloud.len() < cfg.min_points as usize {
        return Proxy::invalid(cloud.len() as u32);
    }
    let mut bounds = [[0.0f64; 2]; 3];
    let mut col = Vec::with_capacity(cloud.len());
    for (k, b) in bounds.iter_mut().enumerate() {
        col.clear();
        col.extend(cloud.iter().map(|p| p[k]));
        *b = [
            percentile_select(&mut col, cfg.clip_low_pct),
            percentile_select(&mut col, cfg.clip_high_pct),
        ];
    }
    let kept: Vec<[f64; 3]> = cloud
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .filter(|p| (0..3).all(|k| p[k] >= bounds[k][0] && p[k] <= bounds[k][1]))
        .collect();
    let n = kept.len();
    if n < cfg.min_points as usize {
        return Proxy::invalid(n as u32);
    }
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    let mut mean = [0.0; 3];
    for p in &kept {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
            mean[k] += p[k];
        }
    }
    for m in mean.iter_mut() {
        *m /= n as f64;
    }
    let (mut sxx, mut syy, mut sxy, mut szz) = (0.0, 0.0, 0.0, 0.0);
    for p in &kept {
        let (dx, dy, dz) = (p[0] - mean[0], p[1] - mean[1], p[2] - mean[2]);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
        szz += dz * dz;
    }
    let nm1 = (n - 1) as f64;
    let (sxx, syy, sxy) = (sxx / nm1, syy / nm1, sxy / nm1);
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let lmax = tr / 2.0 + ((tr * tr / 4.0 - det).max(0.0)).sqrt();
    Proxy {
        valid: true,
        center: [
            (lo[0] + hi[0]) / 2.0,
            (lo[1] + hi[1]) / 2.0,
            hi[2] - edge / 2.0,
        ],
        top_z: hi[2],
        n: n as u32,
        sigma_xy: lmax.max(0.0).sqrt(),
        sigma_z: (szz / n as f64).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_matches_numpy_linear() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile_sorted(&v, 0.0), 1.0);
        assert_eq!(percentile_sorted(&v, 100.0), 4.0);
        assert!((percentile_sorted(&v, 50.0) - 2.5).abs() < 1e-12);
        assert!((percentile_sorted(&v, 1.0) - 1.03).abs() < 1e-12);
    }

    #[test]
    fn percentile_by_selection_equals_percentile_of_the_sort() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for n in 1..200usize {
            // Coarse values (many ties, ±0.0 among them).
            let v: Vec<f64> = (0..n)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    ((x % 41) as f64 - 20.0) * 0.25 * if x % 7 == 0 { -0.0 } else { 1.0 }
                })
                .collect();
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            for p in [0.0, 1.0, 2.5, 50.0, 97.5, 99.0, 100.0] {
                let mut w = v.clone();
                let a = percentile_select(&mut w, p);
                let mut w2 = w.clone();
                let b = percentile_select(&mut w2, 100.0 - p);
                assert_eq!(
                    a.to_bits(),
                    percentile_sorted(&sorted, p).to_bits(),
                    "n {n} p {p}"
                );
                assert_eq!(b.to_bits(), percentile_sorted(&sorted, 100.0 - p).to_bits());
            }
        }
    }

    #[test]
    fn proxy_of_a_box_cloud_and_its_quality() {
        // A 4 cm cube's top face sampled on a 1 mm grid, centred at (0.1, −0.05), top 0.04.
        let mut cloud = Vec::new();
        for i in 0..=40 {
            for j in 0..=40 {
                cloud.push([0.08 + i as f32 * 0.001, -0.07 + j as f32 * 0.001, 0.04]);
            }
        }
        let cfg = PerceptionConfig::default();
        let p = pose_proxy(&cloud, 0.04, &cfg);
        assert!(p.valid);
        assert!((p.center[0] - 0.1).abs() < 1e-3 && (p.center[1] + 0.05).abs() < 1e-3);
        assert!((p.center[2] - 0.02).abs() < 1e-6);
        // Uniform square of side 4 cm: σ ≈ 0.04/√12.
        assert!(
            (p.sigma_xy - 0.04 / 12f64.sqrt()).abs() < 1e-3,
            "{}",
            p.sigma_xy
        );
        assert!(p.sigma_z < 1e-6);
        let few = pose_proxy(&cloud[..10], 0.04, &cfg);
        assert!(!few.valid && few.n == 10);
    }
}
