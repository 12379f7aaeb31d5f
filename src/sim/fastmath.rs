//! Reproducible transcendental functions: `ln`, `exp` and `cos(2πu)` built from + − × and
//! integer bit operations only, in a fixed order, so that the WGSL twins in the shaders compute
//! the same bits as this CPU code (the platform `ln`/`cos`/`exp` differ between CPU libm and GPU
//! drivers by a few ulps). Accuracy: a few 1e-8 relative over the ranges the simulator uses.

/// ln 2 split into a high part exact in f32 multiplications by small integers and a low part.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;

/// Natural logarithm of a positive, normal `x`.
#[inline]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
    if m > std::f32::consts::SQRT_2 {
        m *= 0.5;
        e += 1;
    }
    // ln m = 2·atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.1716.
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let p = 1.0 / 11.0;
    let p = p * s2 + 1.0 / 9.0;
    let p = p * s2 + 1.0 / 7.0;
    let p = p * s2 + 1.0 / 5.0;
    let p = p * s2 + 1.0 / 3.0;
    let p = p * s2 + 1.0;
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
    let p = 1.0 / 5040.0;
    let p = p * r + 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    p * f32::from_bits(((k + 127) as u32) << 23)
}

/// cos(2π·u) for u ∈ [0, 1).
#[inline]
pub fn cos_turns(u: f32) -> f32 {
    let q = (u * 4.0) as i32; // quadrant 0..3
    let x = (u - q as f32 * 0.25) * std::f32::consts::TAU; // [0, π/2)
    let x2 = x * x;
    // cos x and sin x by Taylor series to x¹² and x¹³.
    let c = 1.0 / 479_001_600.0;
    let c = c * x2 - 1.0 / 3_628_800.0;
    let c = c * x2 + 1.0 / 40_320.0;
    let c = c * x2 - 1.0 / 720.0;
    let c = c * x2 + 1.0 / 24.0;
    let c = c * x2 - 0.5;
    let c = c * x2 + 1.0;
    let s = 1.0 / 6_227_020_800.0;
    let s = s * x2 - 1.0 / 39_916_800.0;
    let s = s * x2 + 1.0 / 362_880.0;
    let s = s * x2 - 1.0 / 5040.0;
    let s = s * x2 + 1.0 / 120.0;
    let s = s * x2 - 1.0 / 6.0;
    let s = s * x2 + 1.0;
    let s = s * x;
    match q {
        0 => c,
        1 => -s,
        2 => -c,
        _ => s,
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
