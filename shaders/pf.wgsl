// The particle filter's steps for many environments at once (the WGSL twins of src/pf.rs).
// One workgroup of 128 invocations per job (environment), one invocation per particle; the
// jobs' particles are packed job-major (job j owns particles j*n .. j*n + n). Sums are the
// same fixed pairwise tree as pf::tree_sum (zeros beyond n change nothing), so weights, ESS
// and resampling decisions match the CPU exactly. Requires fastmath.wgsl (prepended).

struct PfParams {
    base: vec4<f32>,
    q: vec4<f32>,
    gate_sigma: f32,
    collapse_frac: f32,
    resample_frac: f32,
    n: u32,
    stream: u32,
    axes: u32,
    zero: u32,
    pad0: u32,
}

struct PfJob {
    offset: u32,
    seed: u32,
    episode: u32,
    tick: u32,
    z: vec3<f32>,
    dt: f32,
    sigma: vec3<f32>,
    use_z: f32,
}

@group(0) @binding(0) var<uniform> params: PfParams;
@group(0) @binding(1) var<storage, read> jobs: array<PfJob>;
@group(0) @binding(2) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> weight: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> scratch: array<vec4<f32>>;

const WG: u32 = 128u;
var<workgroup> buf: array<f32, 128>;
var<workgroup> idx: array<u32, 128>;

// Pairwise tree sum of each invocation's `v` (0 beyond n); every invocation gets the total.
fn tree_sum(lid: u32, v: f32) -> f32 {
    buf[lid] = v;
    workgroupBarrier();
    var half = WG / 2u;
    loop {
        if (half == 0u) {
            break;
        }
        if (lid < half) {
            buf[lid] = buf[lid] + buf[lid + half];
        }
        workgroupBarrier();
        half = half / 2u;
    }
    let s = buf[0];
    workgroupBarrier();
    return s;
}

fn tree_max(lid: u32, v: f32) -> f32 {
    buf[lid] = v;
    workgroupBarrier();
    var half = WG / 2u;
    loop {
        if (half == 0u) {
            break;
        }
        if (lid < half) {
            buf[lid] = max(buf[lid], buf[lid + half]);
        }
        workgroupBarrier();
        half = half / 2u;
    }
    let s = buf[0];
    workgroupBarrier();
    return s;
}

fn comp(v: vec4<f32>, k: u32) -> f32 {
    if (k == 0u) {
        return v.x;
    } else if (k == 1u) {
        return v.y;
    }
    return v.z;
}

@compute @workgroup_size(128)
fn predict(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    if (i >= params.n) {
        return;
    }
    let key = rng_key(job.seed, job.episode, job.tick, 7u);
    let g = wg.x * params.n + i;
    var p = pos[g];
    var out_p = array<f32, 3>(p.x, p.y, p.z);
    for (var k = 0u; k < 3u; k++) {
        let b = comp(params.base, k);
        let q = comp(params.q, k);
        let s = sqrt(mulz(b, b) + mulz(mulz(q, q), job.dt));
        out_p[k] = out_p[k] + mulz(s, rng_normal(key, i * 3u + k));
    }
    pos[g] = vec4<f32>(out_p[0], out_p[1], out_p[2], p.w);
}

@compute @workgroup_size(128)
fn seed(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    if (i >= params.n) {
        return;
    }
    let key = rng_key(job.seed, job.episode, job.tick, params.stream);
    let g = wg.x * params.n + i;
    let p = pos[g];
    var v = array<f32, 3>(p.x, p.y, p.z);
    for (var k = 0u; k < params.axes; k++) {
        v[k] = comp(vec4<f32>(job.z, 0.0), k) + mulz(comp(vec4<f32>(job.sigma, 0.0), k), rng_normal(key, i * 3u + k));
    }
    pos[g] = vec4<f32>(v[0], v[1], v[2], 0.0);
    weight[g] = 1.0 / f32(params.n);
}

@compute @workgroup_size(128)
fn gate(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    let g = wg.x * params.n + i;
    var p = vec4<f32>(0.0);
    var w = 0.0;
    if (i < params.n) {
        p = pos[g];
        w = weight[g];
    }
    var d2 = array<f32, 3>(0.0, 0.0, 0.0);
    for (var k = 0u; k < 3u; k++) {
        let pk = comp(p, k);
        var contrib = 0.0;
        if (i < params.n) {
            contrib = mulz(pk, w);
        }
        let m = tree_sum(i, contrib);
        var vc = 0.0;
        if (i < params.n) {
            vc = mulz(mulz(pk - m, pk - m), w);
        }
        let var_k = tree_sum(i, vc);
        let sk = comp(vec4<f32>(job.sigma, 0.0), k);
        let s2 = var_k + mulz(sk, sk);
        let dz = comp(vec4<f32>(job.z, 0.0), k) - m;
        d2[k] = mulz(dz, dz) / s2;
    }
    if (i == 0u) {
        let g2 = mulz(params.gate_sigma, params.gate_sigma);
        out[wg.x] = vec4<f32>(select(0.0, 1.0, d2[0] + d2[1] > g2), select(0.0, 1.0, d2[2] > g2), 0.0, 0.0);
    }
}

@compute @workgroup_size(128)
fn weigh(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    let g = wg.x * params.n + i;
    var ll = -3.4028235e38;
    if (i < params.n) {
        let p = pos[g];
        var acc = 0.0;
        for (var k = 0u; k < 3u; k++) {
            let d = (comp(p, k) - comp(vec4<f32>(job.z, 0.0), k)) / comp(vec4<f32>(job.sigma, 0.0), k);
            var f = 1.0;
            if (k == 2u) {
                f = job.use_z;
            }
            // Guard the running sum too, so that it is not reassociated across the loop.
            acc = bitcast<f32>(bitcast<u32>(acc - mulz(mulz(mulz(0.5, d), d), f)) ^ ZERO);
        }
        ll = acc + fm_ln(max(weight[g], 1.1754944e-38));
    }
    let m = tree_max(i, ll);
    if (i < params.n) {
        weight[g] = fm_exp(ll - m);
    }
}

@compute @workgroup_size(128)
fn normalise(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let i = l.x;
    let g = wg.x * params.n + i;
    var w = 0.0;
    if (i < params.n) {
        w = weight[g];
    }
    let s = tree_sum(i, w);
    var wn = 0.0;
    if (i < params.n) {
        wn = w / s;
        weight[g] = wn;
    }
    let sq = tree_sum(i, mulz(wn, wn));
    if (i == 0u) {
        out[wg.x] = vec4<f32>(1.0 / sq, 0.0, 0.0, 0.0);
    }
}

@compute @workgroup_size(128)
fn resample(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    let n = params.n;
    let ess = out[wg.x].x;
    // The decision is the same for the whole workgroup (uniform control flow for barriers).
    let go = ess < mulz(params.resample_frac, f32(n));
    let g = wg.x * n + i;
    if (go && i < n) {
        scratch[g] = pos[g];
    }
    workgroupBarrier();
    if (go && i == 0u) {
        let r = rng_uniform(rng_key(job.seed, job.episode, job.tick, 8u), 0u) / f32(n);
        var c = weight[wg.x * n];
        var j = 0u;
        for (var m = 0u; m < n; m++) {
            let u = r + f32(m) / f32(n);
            loop {
                if (!(u >= c && j + 1u < n)) {
                    break;
                }
                j = j + 1u;
                c = c + weight[wg.x * n + j];
            }
            idx[m] = j;
        }
    }
    workgroupBarrier();
    if (go && i < n) {
        pos[g] = scratch[wg.x * n + idx[i]];
        weight[g] = 1.0 / f32(n);
    }
    if (i == 0u) {
        out[wg.x] = vec4<f32>(ess, select(0.0, 1.0, go), 0.0, 0.0);
    }
}
