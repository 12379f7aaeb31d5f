// Counter-based random numbers (pcg4d) and reproducible ln / exp / cos(2πu): the WGSL twins of
// src/sim/rng.rs and src/sim/fastmath.rs, operation for operation. Constants are given as bit
// patterns so that both sides use the same f32 values; products go through mulz, which hides
// them from multiply-add contraction (ZERO is set to 0 from a uniform by each entry point).
// Prepended to sense.wgsl and pf.wgsl by their host sides, src/backend/gpu/sense.rs and pf.rs.

const INV11: f32 = 0x1.745d18p-4f;
const INV9: f32 = 0x1.c71c72p-4f;
const INV7: f32 = 0x1.24924ap-3f;
const INV5: f32 = 0x1.99999ap-3f;
const INV3: f32 = 0x1.555556p-2f;
const LN2_HI: f32 = 0x1.62e400p-1f;
const LN2_LO: f32 = 0x1.7f7d1cp-20f;
const LOG2_E: f32 = 0x1.715476p0f;
const SQRT_2: f32 = 0x1.6a09e6p0f;
const INV5040: f32 = 0x1.a01a02p-13f;
const INV720: f32 = 0x1.6c16c2p-10f;
const INV120: f32 = 0x1.111112p-7f;
const INV24: f32 = 0x1.555556p-5f;
const INV6: f32 = 0x1.555556p-3f;
const INV12F: f32 = 0x1.1eed8ep-29f;
const INV10F: f32 = 0x1.27e4fcp-22f;
const INV8F: f32 = 0x1.a01a02p-16f;
const INV13F: f32 = 0x1.612462p-33f;
const INV11F: f32 = 0x1.ae6456p-26f;
const INV9F: f32 = 0x1.71de3ap-19f;
const TAU: f32 = 0x1.921fb6p2f;
const INV2P24: f32 = 0x1.000000p-24f;

var<private> ZERO: u32;

fn mulz(a: f32, b: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(a * b) ^ ZERO);
}

fn pcg4d(v_in: vec4<u32>) -> vec4<u32> {
    var v = v_in * 1664525u + vec4<u32>(1013904223u);
    v.x = v.x + v.y * v.w;
    v.y = v.y + v.z * v.x;
    v.z = v.z + v.x * v.y;
    v.w = v.w + v.y * v.z;
    v = v ^ (v >> vec4<u32>(16u));
    v.x = v.x + v.y * v.w;
    v.y = v.y + v.z * v.x;
    v.z = v.z + v.x * v.y;
    v.w = v.w + v.y * v.z;
    return v;
}

fn rng_key(seed: u32, episode: u32, tick: u32, stream: u32) -> vec4<u32> {
    return pcg4d(vec4<u32>(seed, episode, tick, stream));
}

fn rng_bits(key: vec4<u32>, counter: u32) -> vec4<u32> {
    return pcg4d(vec4<u32>(key.x ^ counter, key.y, key.z, key.w));
}

fn unit_f32(b: u32) -> f32 {
    return f32(b >> 8u) * INV2P24;
}

fn rng_uniform(key: vec4<u32>, counter: u32) -> f32 {
    return unit_f32(rng_bits(key, counter).x);
}

fn fm_ln(x: f32) -> f32 {
    let bits = bitcast<u32>(x);
    var e = i32((bits >> 23u) & 0xffu) - 127;
    var m = bitcast<f32>((bits & 0x007fffffu) | 0x3f800000u);
    if (m > SQRT_2) {
        m = mulz(m, 0.5);
        e = e + 1;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = mulz(s, s);
    var p = INV11;
    p = mulz(p, s2) + INV9;
    p = mulz(p, s2) + INV7;
    p = mulz(p, s2) + INV5;
    p = mulz(p, s2) + INV3;
    p = mulz(p, s2) + 1.0;
    let ef = f32(e);
    return mulz(ef, LN2_HI) + (mulz(ef, LN2_LO) + mulz(mulz(2.0, s), p));
}

fn fm_exp(x: f32) -> f32 {
    if (x < -87.0) {
        return 0.0;
    }
    var h = -0.5;
    if (x >= 0.0) {
        h = 0.5;
    }
    let k = i32(mulz(x, LOG2_E) + h);
    let kf = f32(k);
    let r = (x - mulz(kf, LN2_HI)) - mulz(kf, LN2_LO);
    var p = INV5040;
    p = mulz(p, r) + INV720;
    p = mulz(p, r) + INV120;
    p = mulz(p, r) + INV24;
    p = mulz(p, r) + INV6;
    p = mulz(p, r) + 0.5;
    p = mulz(p, r) + 1.0;
    p = mulz(p, r) + 1.0;
    return mulz(p, bitcast<f32>(u32(k + 127) << 23u));
}

fn fm_cos_turns(u: f32) -> f32 {
    let q = i32(mulz(u, 4.0));
    let x = mulz(u - mulz(f32(q), 0.25), TAU);
    let x2 = mulz(x, x);
    var c = INV12F;
    c = mulz(c, x2) - INV10F;
    c = mulz(c, x2) + INV8F;
    c = mulz(c, x2) - INV720;
    c = mulz(c, x2) + INV24;
    c = mulz(c, x2) - 0.5;
    c = mulz(c, x2) + 1.0;
    var s = INV13F;
    s = mulz(s, x2) - INV11F;
    s = mulz(s, x2) + INV9F;
    s = mulz(s, x2) - INV5040;
    s = mulz(s, x2) + INV120;
    s = mulz(s, x2) - INV6;
    s = mulz(s, x2) + 1.0;
    s = mulz(s, x);
    if (q == 0) {
        return c;
    } else if (q == 1) {
        return -s;
    } else if (q == 2) {
        return -c;
    }
    return s;
}

fn rng_normal(key: vec4<u32>, counter: u32) -> f32 {
    let b = rng_bits(key, counter);
    let u1 = 1.0 - unit_f32(b.z);
    let u2 = unit_f32(b.w);
    return mulz(sqrt(mulz(-2.0, fm_ln(u1))), fm_cos_turns(u2));
}
