//! Reproducible transcendental functions: `ln`, `exp` and `cos(2πu)` built from + − × and
//! integer bit operations only, in a fixed order, so that the WGSL twins in the shaders compute
//! the same bits as this CPU code (the platform `ln`/`cos`/`exp` differ between CPU libm and GPU
//! drivers by a few ulps). Accuracy: a few 1e-8 relative over the ranges the simulator uses.

/// ln 2 split into a high part exact in f32 multiplications by small integers and a low part.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;

/// 1/n, evaluated at compile time (correctly rounded, as at run time).
const fn inv(n: f32) -> f32 {
    1.0 / n
}

// The series below, highest power first. A series' subtraction is the addition of its negated
// coefficient, bit for bit.
/// ln m = 2·s·P(s²): the coefficients of P, 1/(2k + 1) for k = 5…0.
const LN_SERIES: [f32; 6] = [inv(11.0), inv(9.0), inv(7.0), inv(5.0), inv(3.0), 1.0];
/// e^r's Taylor series to r⁷, 1/k! for k = 7…0.
#[rustfmt::skip]
const EXP_SERIES: [f32; 8] =
    [inv(5040.0), inv(720.0), inv(120.0), inv(24.0), inv(6.0), 0.5, 1.0, 1.0];
/// cos x's Taylor series to x¹² in x², (−1)^k/(2k)! for k = 6…0.
#[rustfmt::skip]
const COS_SERIES: [f32; 7] =
    [inv(479_001_600.0), -inv(3_628_800.0), inv(40_320.0), -inv(720.0), inv(24.0), -0.5, 1.0];
/// sin x / x's Taylor series to x¹² in x², (−1)^k/(2k + 1)! for k = 6…0.
#[rustfmt::skip]
const SIN_SERIES: [f32; 7] =
    [inv(6_227_020_800.0), -inv(39_916_800.0), inv(362_880.0), -inv(5040.0), inv(120.0),
     -inv(6.0), 1.0];

/// The polynomial with coefficients `coef` (highest power first) at `x` by Horner's rule:
/// per coefficient after the first one multiplication then one addition, in that order and
/// never fused, as the WGSL twins compute it.
#[inline(always)]
fn horner(x: f32, coef: &[f32]) -> f32 {
    let mut p = coef[0];
    for &a in &coef[1..] {
        p = p * x + a;
    }
    p
}

/// Natural logarithm of a positive, normal `x`.
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let m1 = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
                                                                 // Written as selects rather than a branch, so that a loop over lanes vectorizes.
    let big = m1 > std::f32::consts::SQRT_2;
    let m = if big { m1 * 0.5 } else { m1 };
    let e = ((bits >> 23) & 0xff) as i32 - 127 + big as i32;
    // ln m = 2·atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.1716.
    let s = (m - 1.0) / (m + 1.0);
    let p = horner(s * s, &LN_SERIES);
    let ef = e as f32;
    ef * LN2_HI + (ef * LN2_LO + 2.0 * s * p)
}

/// e^x for x ≤ 88; 0 below −87.
#[inline]
pub fn exp(x: f32) -> f32 {
    if x < -87.0 {
        return 0.0;
    }
    let k = (x * std::f32::consts::LOG2_E + if x >= 0.0 { 0.5 } else { -0.5 }) as i32;
    let kf = k as f32;
    let r = (x - kf * LN2_HI) - kf * LN2_LO; // |r| ≤ 0.35
    let p = horner(r, &EXP_SERIES);
    p * f32::from_bits(((k + 127) as u32) << 23)
}

/// cos(2π·u) for u ∈ [0, 1).
#[inline(always)]
pub fn cos_turns(u: f32) -> f32 {
    let q = (u * 4.0) as i32; // quadrant 0..3
    let x = (u - q as f32 * 0.25) * std::f32::consts::TAU; // [0, π/2)
    let x2 = x * x;
    // cos x and sin x by Taylor series to x¹² and x¹³.
    let c = horner(x2, &COS_SERIES);
    let s = horner(x2, &SIN_SERIES) * x;
    // Selects rather than a jump table, so that a loop over lanes vectorizes.
    let even = if q == 0 { c } else { -c };
    let odd = if q == 1 { -s } else { s };
    if q & 1 == 0 {
        even
    } else {
        odd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn close_to_the_platform_functions() {
        for i in 1..10_000 {
            let x = i as f32 / 10_000.0;
            assert!(
                (ln(x) - x.ln()).abs() <= 2e-7 * x.ln().abs().max(1.0),
                "ln {x}"
            );
            let y = x * 60.0 - 40.0;
            assert!(
                (exp(y) - y.exp()).abs() <= 3e-7 * y.exp(),
                "exp {y}: {} vs {}",
                exp(y),
                y.exp()
            );
            let c = (std::f32::consts::TAU * x).cos();
            // Both round 2πu to f32 first: about one ulp of 2πu apart at most.
            assert!((cos_turns(x) - c).abs() <= 1e-6, "cos {x}");
        }
        assert_eq!(cos_turns(0.0), 1.0);
        assert_eq!(exp(-100.0), 0.0);
        assert!((ln(1e-30) - 1e-30f32.ln()).abs() < 1e-4);
    }
}
