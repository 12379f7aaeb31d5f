//! Statistics for the grid's summaries: Wilson score intervals, the exact McNemar test and
//! Holm's step-down adjustment of a family of p-values.

/// z for a two-sided 95 % interval.
pub const Z95: f64 = 1.959964;

/// Wilson score interval for `k` successes in `n` trials at normal quantile `z`:
/// centre (p̂ + z²/2n)/(1 + z²/n), half-width z/(1 + z²/n)·√(p̂(1−p̂)/n + z²/4n²), clamped to
/// [0, 1]. `n = 0` gives [0, 1].
pub fn wilson(k: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Exact two-sided McNemar test on discordant pairs: `b` pairs where only the first method
/// succeeded, `c` where only the second did. p = min(1, 2·P[X ≤ min(b, c)]) for
/// X ~ Binomial(b + c, 1/2); 1 when there is no discordant pair.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // Σ_{i ≤ k} C(n, i) / 2^n in log space for large n.
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let mut ln_c = 0.0f64; // ln C(n, 0)
    let mut sum = 0.0f64;
    for i in 0..=k {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        sum += (ln_c + ln_half_n).exp();
    }
    (2.0 * sum).min(1.0)
}

/// Holm's step-down adjustment of the p-values `p` of one family of tests (in any order;
/// the adjusted values come back in the same order). With p sorted ascending as
/// p₍₁₎ ≤ … ≤ p₍ₘ₎, p̃₍ᵢ₎ = max over j ≤ i of min(1, (m − j + 1)·p₍ⱼ₎): rejecting where
/// p̃ ≤ α keeps the family-wise error rate at α under any dependence between the tests.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// The median of `v` (the mean of the middle two for an even count), `None` for no values;
/// `v` is left sorted (ascending, [`f64::total_cmp`]).
pub fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let mid = v.len() / 2;
    match v.len() {
        0 => None,
        n if n % 2 == 1 => Some(v[mid]),
        _ => Some((v[mid - 1] + v[mid]) / 2.0),
    }
}

/// Mean and sample standard deviation (n − 1); (NaN, NaN) for no values, std 0 for one.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() == 1 {
        return (m, 0.0);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_is_the_middle_value_or_the_mean_of_the_middle_two() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0]), Some(3.0));
        let mut v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(median(&mut v), Some(2.5));
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0]);
        assert_eq!(median(&mut [5.0, -1.0, 2.0]), Some(2.0));
    }

    #[test]
    fn wilson_matches_known_values() {
        let r = |(a, b): (f64, f64)| ((a * 1e4).round() / 1e4, (b * 1e4).round() / 1e4);
        assert_eq!(r(wilson(43, 50, Z95)), (0.7381, 0.9305));
        assert_eq!(r(wilson(42, 50, Z95)), (0.7149, 0.9166));
        assert_eq!(r(wilson(0, 50, Z95)), (0.0, 0.0713));
        assert_eq!(r(wilson(50, 50, Z95)), (0.9287, 1.0));
    }

    #[test]
    fn mcnemar_matches_hand_computed_cases() {
        // b = 7, c = 1: P[X ≤ 1] = (1 + 8)/256, p = 18/256 = 0.0703125.
        assert!((mcnemar_exact(7, 1) - 0.0703125).abs() < 1e-12);
        assert!((mcnemar_exact(1, 7) - 0.0703125).abs() < 1e-12);
        // b = 10, c = 0: p = 2/1024.
        assert!((mcnemar_exact(10, 0) - 2.0 / 1024.0).abs() < 1e-12);
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // Large n stays finite and symmetric.
        let p = mcnemar_exact(400, 300);
        assert!(p > 0.0 && p < 0.001 && (p - mcnemar_exact(300, 400)).abs() < 1e-15);
    }

    #[test]
    fn holm_matches_a_hand_computed_family() {
        // m = 4, sorted 0.01, 0.02, 0.03, 0.04: 4·0.01 = 0.04, 3·0.02 = 0.06, 2·0.03 = 0.06,
        // 1·0.04 = 0.04 → running max 0.06; given out of order, returned in the given order.
        let got = holm(&[0.03, 0.01, 0.04, 0.02]);
        let want = [0.06, 0.04, 0.06, 0.06];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-15, "{got:?}");
        }
        // Capped at 1, monotone in the sorted order, and a lone test is left as it is.
        assert_eq!(holm(&[0.5, 0.6, 0.001]), [1.0, 1.0, 0.003]);
        assert_eq!(holm(&[0.2]), [0.2]);
        assert!(holm(&[]).is_empty());
    }

    #[test]
    fn mean_std_is_the_sample_statistic() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, 2.5);
        assert!((s - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
