// The particle filter for many environments at once (the WGSL twin of src/pf.rs): `seed`
// (initialisation) and `update`, the whole update of pf::update_one — predict, gate, re-seed
// or weight, normalise/ESS, resample — fused into one kernel: one load and one store per
// particle. One workgroup of 128 invocations per job (environment), one invocation per
// particle, reductions in workgroup memory. The jobs' particles are packed job-major (job j owns particles j*n .. j*n + n). Sums are the
// same fixed pairwise tree over 128 slots as pf::tree_sum (zeros beyond n change nothing), and
// resampling walks the cumulative weights in the CPU's order, so weights, ESS and every
// decision match the CPU exactly. Every barrier is reached by the whole workgroup; the
// decisions only select results. Requires fastmath.wgsl (prepended).

struct PfParams {
    base: vec4<f32>,
    q: vec4<f32>,
    gate_sigma: f32,
    collapse_frac: f32,
    resample_frac: f32,
    n: u32,
    // The seeding stream: rng::Stream::PfInit for `seed`, PfReseed for the update.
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
// Per job: (flags: 1 re-seeded | 2 z outlier | 4 resampled, ESS before, ESS after, 0).
@group(0) @binding(4) var<storage, read_write> out: array<vec4<f32>>;

// Particle slots per job (the most particles a job may have).
const PMAX: u32 = 128u;
const BIG: f32 = 3.4028235e38;

var<workgroup> buf: array<vec4<f32>, 128>;
var<workgroup> cum: array<f32, 128>;
var<workgroup> old_pos: array<vec4<f32>, 128>;

fn comp(v: vec4<f32>, k: u32) -> f32 {
    if (k == 0u) {
        return v.x;
    } else if (k == 1u) {
        return v.y;
    }
    return v.z;
}

// ---- Per-particle steps ----

// The key of the job's seeding draws.
fn seed_key(job: PfJob) -> vec4<u32> {
    return rng_key(job.seed, job.episode, job.tick, params.stream);
}

// The `axes` first coordinates of particle i drawn around the job's measurement.
fn seeded(key: vec4<u32>, job: PfJob, i: u32, p: vec4<f32>, axes: u32) -> vec4<f32> {
    var v = array<f32, 3>(p.x, p.y, p.z);
    for (var k = 0u; k < axes; k++) {
        v[k] = comp(vec4<f32>(job.z, 0.0), k) + mulz(comp(vec4<f32>(job.sigma, 0.0), k), rng_normal(key, i * 3u + k));
    }
    return vec4<f32>(v[0], v[1], v[2], 0.0);
}

// The key of the job's process-noise draws.
fn predict_key(job: PfJob) -> vec4<u32> {
    return rng_key(job.seed, job.episode, job.tick, 7u);
}

// The process noise's σ per axis: √(base² + q²·Δt) (a random walk; lag-adaptive).
fn process_sigma(job: PfJob) -> vec4<f32> {
    var s = vec4<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        let b = comp(params.base, k);
        let q = comp(params.q, k);
        s[k] = sqrt(mulz(b, b) + mulz(mulz(q, q), job.dt));
    }
    return s;
}

// Step 1 for particle i: add the process noise.
fn predicted(key: vec4<u32>, s: vec4<f32>, i: u32, p: vec4<f32>) -> vec4<f32> {
    var v = array<f32, 3>(p.x, p.y, p.z);
    for (var k = 0u; k < 3u; k++) {
        v[k] = v[k] + mulz(comp(s, k), rng_normal(key, i * 3u + k));
    }
    return vec4<f32>(v[0], v[1], v[2], p.w);
}

// Mean-term and variance-term contributions of one particle.
fn weighted(p: vec4<f32>, w: f32) -> vec4<f32> {
    return vec4<f32>(mulz(p.x, w), mulz(p.y, w), mulz(p.z, w), 0.0);
}

fn spread(p: vec4<f32>, m: vec4<f32>, w: f32) -> vec4<f32> {
    let d = p - m;
    return vec4<f32>(mulz(mulz(d.x, d.x), w), mulz(mulz(d.y, d.y), w), mulz(mulz(d.z, d.z), w), 0.0);
}

// Step 2 from the belief's mean and variance: (teleport, z outlier) as 0/1.
fn gate_of(job: PfJob, m: vec4<f32>, var4: vec4<f32>) -> vec2<u32> {
    var d2 = array<f32, 3>(0.0, 0.0, 0.0);
    for (var k = 0u; k < 3u; k++) {
        let sk = comp(vec4<f32>(job.sigma, 0.0), k);
        let s2 = comp(var4, k) + mulz(sk, sk);
        let dz = comp(vec4<f32>(job.z, 0.0), k) - comp(m, k);
        d2[k] = mulz(dz, dz) / s2;
    }
    let g2 = mulz(params.gate_sigma, params.gate_sigma);
    return vec2<u32>(select(0u, 1u, d2[0] + d2[1] > g2), select(0u, 1u, d2[2] > g2));
}

// Step 3 for one particle: log prior weight plus log likelihood (z term scaled by use_z).
fn log_weight(job: PfJob, p: vec4<f32>, w: f32, use_z: f32) -> f32 {
    var acc = 0.0;
    for (var k = 0u; k < 3u; k++) {
        let d = (comp(p, k) - comp(vec4<f32>(job.z, 0.0), k)) / comp(vec4<f32>(job.sigma, 0.0), k);
        var f = 1.0;
        if (k == 2u) {
            f = use_z;
        }
        // Guard the running sum too, so that it is not reassociated across the loop.
        acc = bitcast<f32>(bitcast<u32>(acc - mulz(mulz(mulz(0.5, d), d), f)) ^ ZERO);
    }
    return acc + fm_ln(max(w, 1.1754944e-38));
}

struct Decision {
    reseed: bool,
    resample: bool,
}

// Steps 4–5: re-seed on a teleport or a collapsed weighting; otherwise resample below the
// ESS threshold.
fn decide(teleport: bool, ess: f32, nf: f32) -> Decision {
    let reseed = teleport || ess < mulz(params.collapse_frac, nf);
    return Decision(reseed, !reseed && ess < mulz(params.resample_frac, nf));
}

fn resample_offset(job: PfJob, nf: f32) -> f32 {
    return rng_uniform(rng_key(job.seed, job.episode, job.tick, 8u), 0u) / nf;
}

fn report(gate: vec2<u32>, d: Decision, ess: f32, nf: f32) -> vec4<f32> {
    var flags = 0u;
    var before = ess;
    var after = ess;
    if (d.reseed) {
        flags = 1u;
        after = nf;
        if (gate.x != 0u) {
            before = nf;
        }
    }
    if (gate.y != 0u) {
        flags = flags | 2u;
    }
    if (d.resample) {
        flags = flags | 4u;
        after = nf;
    }
    return vec4<f32>(f32(flags), before, after, 0.0);
}

fn use_z_of(gate: vec2<u32>) -> f32 {
    return select(1.0, 0.0, gate.y != 0u);
}

// ---- Seeding: one invocation per particle ----

@compute @workgroup_size(128)
fn seed(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    let n = params.n;
    if (i < n) {
        let g = wg.x * n + i;
        pos[g] = seeded(seed_key(job), job, i, pos[g], params.axes);
        weight[g] = 1.0 / f32(n);
    }
}

// ---- The update ----

// Pairwise tree sum over the 128 slots, componentwise; every invocation gets the total.
fn tree_sum4(t: u32, v: vec4<f32>) -> vec4<f32> {
    buf[t] = v;
    workgroupBarrier();
    var half = PMAX / 2u;
    loop {
        if (half == 0u) {
            break;
        }
        if (t < half) {
            buf[t] = buf[t] + buf[t + half];
        }
        workgroupBarrier();
        half = half / 2u;
    }
    let s = buf[0];
    workgroupBarrier();
    return s;
}

fn tree_max(t: u32, v: f32) -> f32 {
    buf[t] = vec4<f32>(v);
    workgroupBarrier();
    var half = PMAX / 2u;
    loop {
        if (half == 0u) {
            break;
        }
        if (t < half) {
            buf[t] = max(buf[t], buf[t + half]);
        }
        workgroupBarrier();
        half = half / 2u;
    }
    let s = buf[0].x;
    workgroupBarrier();
    return s;
}

@compute @workgroup_size(128)
fn update(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let job = jobs[wg.x];
    let i = l.x;
    let n = params.n;
    let nf = f32(n);
    let live = i < n;
    let g = wg.x * n + i;
    var p = vec4<f32>(0.0);
    var w = 0.0;
    if (live) {
        p = predicted(predict_key(job), process_sigma(job), i, pos[g]);
        w = weight[g];
    }
    let m = tree_sum4(i, select(vec4<f32>(0.0), weighted(p, w), live));
    let var4 = tree_sum4(i, select(vec4<f32>(0.0), spread(p, m, w), live));
    let gate = gate_of(job, m, var4);
    var ll = -BIG;
    if (live) {
        ll = log_weight(job, p, w, use_z_of(gate));
    }
    let lmax = tree_max(i, ll);
    var wl = 0.0;
    if (live) {
        wl = fm_exp(ll - lmax);
    }
    let s = tree_sum4(i, vec4<f32>(wl)).x;
    var wn = 0.0;
    if (live) {
        wn = wl / s;
    }
    let ess = 1.0 / tree_sum4(i, vec4<f32>(mulz(wn, wn))).x;
    let d = decide(gate.x != 0u, ess, nf);
    // Resampling: the cumulative weights in order (one invocation, as on the CPU), then
    // particle i takes the first index whose cumulative weight exceeds r + i/N, clamped.
    old_pos[i] = p;
    cum[i] = wn;
    workgroupBarrier();
    if (d.resample && i == 0u) {
        var acc = cum[0];
        for (var j = 1u; j < n; j++) {
            acc = acc + cum[j];
            cum[j] = acc;
        }
    }
    workgroupBarrier();
    if (live) {
        if (d.reseed) {
            p = seeded(seed_key(job), job, i, p, 2u);
            w = 1.0 / nf;
        } else if (d.resample) {
            let u = resample_offset(job, nf) + f32(i) / nf;
            var lo = 0u;
            var hi = n - 1u;
            loop {
                if (lo >= hi) {
                    break;
                }
                let mid = (lo + hi) / 2u;
                if (u >= cum[mid]) {
                    lo = mid + 1u;
                } else {
                    hi = mid;
                }
            }
            p = old_pos[lo];
            w = 1.0 / nf;
        } else {
            w = wn;
        }
        pos[g] = p;
        weight[g] = w;
    }
    if (i == 0u) {
        out[wg.x] = report(gate, d, ess, nf);
    }
}
