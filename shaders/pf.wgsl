// The particle filter for many environments at once (the WGSL twin of
// src/perception/pf.rs): `seed` (initialisation) and `update`, the whole update of
// pf::update_one — predict, gate, re-seed or weight, normalise/ESS, resample — fused into one
// kernel: one load and one store per particle. The jobs' particles are packed job-major (job j owns particles j*n .. j*n + n).
// `update` runs one workgroup of 32 invocations per job; invocation t holds the four particle
// slots t, t + 32, t + 64, t + 96 (in registers). Sums are the same fixed pairwise tree over
// 128 slots as pf::tree_sum (zeros beyond n change nothing): its first two levels pair slots
// of one invocation, the last five run in workgroup memory. Resampling walks the cumulative
// weights in the CPU's order. So weights, ESS and every decision match the CPU exactly.
// Every barrier is reached by the whole workgroup; the decisions only select results. (Few
// invocations per job keep barriers cheap on CPU adapters, where each one switches between
// all of a workgroup's SIMD batches; 32 is one warp on a GPU.) Requires fastmath.wgsl
// (prepended). Host side: src/backend/gpu/pf.rs.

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

// Particle slots per job (the most particles a job may have: config::PF_PARTICLES' end;
// the host file's tests check it).
const PMAX: u32 = 128u;
const BIG: f32 = 3.4028235e38;

// Invocations per update workgroup; each holds PMAX / WG = 4 particle slots.
const WG: u32 = 32u;

var<workgroup> buf: array<vec4<f32>, 32>;
var<workgroup> cum: array<f32, PMAX>;
var<workgroup> old_pos: array<vec4<f32>, PMAX>;

// ---- Per-particle steps ----
// Per-axis work is written out axis by axis: no private arrays or dynamic component
// indexing, which a CPU adapter would spill to memory.

// The key of the job's seeding draws.
fn seed_key(job: PfJob) -> vec4<u32> {
    return rng_key(job.seed, job.episode, job.tick, params.stream);
}

// The `axes` (2 or 3) first coordinates of particle i drawn around the job's measurement.
fn seeded(key: vec4<u32>, job: PfJob, i: u32, p: vec4<f32>, axes: u32) -> vec4<f32> {
    let x = job.z.x + mulz(job.sigma.x, rng_normal(key, i * 3u));
    let y = job.z.y + mulz(job.sigma.y, rng_normal(key, i * 3u + 1u));
    var z = p.z;
    if (axes == 3u) {
        z = job.z.z + mulz(job.sigma.z, rng_normal(key, i * 3u + 2u));
    }
    return vec4<f32>(x, y, z, 0.0);
}

// The key of the job's process-noise draws.
fn predict_key(job: PfJob) -> vec4<u32> {
    return rng_key(job.seed, job.episode, job.tick, 7u);
}

fn walk_sigma(b: f32, q: f32, dt: f32) -> f32 {
    return sqrt(mulz(b, b) + mulz(mulz(q, q), dt));
}

// The process noise's σ per axis: √(base² + q²·Δt) (a random walk; lag-adaptive).
fn process_sigma(job: PfJob) -> vec3<f32> {
    return vec3<f32>(
        walk_sigma(params.base.x, params.q.x, job.dt),
        walk_sigma(params.base.y, params.q.y, job.dt),
        walk_sigma(params.base.z, params.q.z, job.dt),
    );
}

// Step 1 for particle i: add the process noise.
fn predicted(key: vec4<u32>, s: vec3<f32>, i: u32, p: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        p.x + mulz(s.x, rng_normal(key, i * 3u)),
        p.y + mulz(s.y, rng_normal(key, i * 3u + 1u)),
        p.z + mulz(s.z, rng_normal(key, i * 3u + 2u)),
        p.w,
    );
}

// Mean-term and variance-term contributions of one particle.
fn weighted(p: vec4<f32>, w: f32) -> vec4<f32> {
    return vec4<f32>(mulz(p.x, w), mulz(p.y, w), mulz(p.z, w), 0.0);
}

fn spread(p: vec4<f32>, m: vec4<f32>, w: f32) -> vec4<f32> {
    let d = p - m;
    return vec4<f32>(mulz(mulz(d.x, d.x), w), mulz(mulz(d.y, d.y), w), mulz(mulz(d.z, d.z), w), 0.0);
}

// Squared distance of z from the mean m in units of the belief's variance plus σ².
fn gate_d2(z: f32, m: f32, v: f32, s: f32) -> f32 {
    let dz = z - m;
    return mulz(dz, dz) / (v + mulz(s, s));
}

// Step 2 from the belief's mean and variance: (teleport, z outlier) as 0/1.
fn gate_of(job: PfJob, m: vec4<f32>, var4: vec4<f32>) -> vec2<u32> {
    let dx = gate_d2(job.z.x, m.x, var4.x, job.sigma.x);
    let dy = gate_d2(job.z.y, m.y, var4.y, job.sigma.y);
    let dz = gate_d2(job.z.z, m.z, var4.z, job.sigma.z);
    let g2 = mulz(params.gate_sigma, params.gate_sigma);
    return vec2<u32>(select(0u, 1u, dx + dy > g2), select(0u, 1u, dz > g2));
}

// acc − ½·d²·f for d = (x − z)/σ, the running sum guarded against reassociation.
fn ll_term(acc: f32, x: f32, z: f32, s: f32, f: f32) -> f32 {
    let d = (x - z) / s;
    return bitcast<f32>(bitcast<u32>(acc - mulz(mulz(mulz(0.5, d), d), f)) ^ ZERO);
}

// Step 3 for one particle: log prior weight plus log likelihood (z term scaled by use_z).
fn log_weight(job: PfJob, p: vec4<f32>, w: f32, use_z: f32) -> f32 {
    var acc = ll_term(0.0, p.x, job.z.x, job.sigma.x, 1.0);
    acc = ll_term(acc, p.y, job.z.y, job.sigma.y, 1.0);
    acc = ll_term(acc, p.z, job.z.z, job.sigma.z, use_z);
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

// Seed particle i of job j: its first `params.axes` coordinates, a uniform weight; its
// index in the batch.
fn seed_slot(j: u32, i: u32) -> u32 {
    let job = jobs[j];
    let n = params.n;
    let g = j * n + i;
    pos[g] = seeded(seed_key(job), job, i, pos[g], params.axes);
    weight[g] = 1.0 / f32(n);
    return g;
}

@compute @workgroup_size(PMAX)
fn seed(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    if (l.x < params.n) {
        _ = seed_slot(wg.x, l.x);
    }
}

// ---- The update ----

// Invocation t's view of job j: the job, its first particle in the batch, the slots t,
// t + 32, t + 64, t + 96 and which of them hold a particle.
struct Slots {
    job: PfJob,
    t: u32,
    base: u32,
    i: vec4<u32>,
    live: vec4<bool>,
}

fn slots(j: u32, t: u32) -> Slots {
    let n = params.n;
    let i = vec4<u32>(t, t + WG, t + 2u * WG, t + 3u * WG);
    return Slots(jobs[j], t, j * n, i, i < vec4<u32>(n));
}

// The prior weights of the slots (zero beyond n).
fn load_weights(s: Slots) -> vec4<f32> {
    return vec4<f32>(load_weight(s.base, s.i.x, s.live.x), load_weight(s.base, s.i.y, s.live.y), load_weight(s.base, s.i.z, s.live.z), load_weight(s.base, s.i.w, s.live.w));
}

// The pairwise tree over the invocations' values v, componentwise: their sum, or with
// `use_max` their max; every invocation gets the total.
fn tree_reduce(t: u32, v: vec4<f32>, use_max: bool) -> vec4<f32> {
    buf[t] = v;
    workgroupBarrier();
    var half = WG / 2u;
    loop {
        if (half == 0u) {
            break;
        }
        if (t < half) {
            if (use_max) {
                buf[t] = max(buf[t], buf[t + half]);
            } else {
                buf[t] = buf[t] + buf[t + half];
            }
        }
        workgroupBarrier();
        half = half / 2u;
    }
    let s = buf[0];
    workgroupBarrier();
    return s;
}

// The pairwise tree sum over the 128 slots, componentwise, of slot values a, b, c, d (slots
// t, t + 32, t + 64, t + 96), levels 64 and 32 in registers; every invocation gets the total.
fn tree_sum4(t: u32, a: vec4<f32>, b: vec4<f32>, c: vec4<f32>, d: vec4<f32>) -> vec4<f32> {
    return tree_reduce(t, (a + c) + (b + d), false);
}

// The same tree with max, over one value per slot.
fn tree_max(t: u32, v: vec4<f32>) -> f32 {
    return tree_reduce(t, vec4<f32>(max(max(v.x, v.z), max(v.y, v.w))), true).x;
}

fn splat_sum(t: u32, v: vec4<f32>) -> f32 {
    return tree_sum4(t, vec4<f32>(v.x), vec4<f32>(v.y), vec4<f32>(v.z), vec4<f32>(v.w)).x;
}

// Particle i of the job at `base`, predicted; zero beyond n.
fn load_predicted(key: vec4<u32>, s: vec3<f32>, base: u32, i: u32, live: bool) -> vec4<f32> {
    if (live) {
        return predicted(key, s, i, pos[base + i]);
    }
    return vec4<f32>(0.0);
}

fn load_weight(base: u32, i: u32, live: bool) -> f32 {
    if (live) {
        return weight[base + i];
    }
    return 0.0;
}

fn spread_live(p: vec4<f32>, m: vec4<f32>, w: f32, live: bool) -> vec4<f32> {
    return select(vec4<f32>(0.0), spread(p, m, w), live);
}

fn log_weight_live(job: PfJob, p: vec4<f32>, w: f32, use_z: f32, live: bool) -> f32 {
    if (live) {
        return log_weight(job, p, w, use_z);
    }
    return -BIG;
}

fn exp_live(ll: f32, lmax: f32, live: bool) -> f32 {
    if (live) {
        return fm_exp(ll - lmax);
    }
    return 0.0;
}

// The particle that slot i takes on resampling: the first index whose cumulative weight
// (in `cum`) exceeds r + i/N, clamped to N − 1.
fn resampled_index(job: PfJob, i: u32) -> u32 {
    let n = params.n;
    let nf = f32(n);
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
    return lo;
}

// Particle i's new state after the decision: re-seeded, resampled from the cumulative
// weights ([`resampled_index`]), or kept with its normalised weight.
fn finish(job: PfJob, base: u32, i: u32, live: bool, p: vec4<f32>, wn: f32, d: Decision) {
    if (!live) {
        return;
    }
    let nf = f32(params.n);
    var q = p;
    var w = wn;
    if (d.reseed) {
        q = seeded(seed_key(job), job, i, p, 2u);
        w = 1.0 / nf;
    } else if (d.resample) {
        q = old_pos[resampled_index(job, i)];
        w = 1.0 / nf;
    }
    pos[base + i] = q;
    weight[base + i] = w;
}

// Steps 2–4 over one job's predicted particles p0..p3 (slots t, t + 32, t + 64, t + 96)
// with prior weights w: the gate's verdict, the normalised weights, the ESS and the
// decision.
struct Weighed {
    gate: vec2<u32>,
    wn: vec4<f32>,
    ess: f32,
    d: Decision,
}

fn weigh(t: u32, job: PfJob, p0: vec4<f32>, p1: vec4<f32>, p2: vec4<f32>, p3: vec4<f32>, w: vec4<f32>, live: vec4<bool>) -> Weighed {
    let nf = f32(params.n);
    // 2. Gate (zero weights beyond n contribute nothing to the mean).
    let m = tree_sum4(t, weighted(p0, w.x), weighted(p1, w.y), weighted(p2, w.z), weighted(p3, w.w));
    let var4 = tree_sum4(t, spread_live(p0, m, w.x, live.x), spread_live(p1, m, w.y, live.y), spread_live(p2, m, w.z, live.z), spread_live(p3, m, w.w, live.w));
    let gate = gate_of(job, m, var4);
    let uz = use_z_of(gate);
    // 3. Weight (log space, maximum removed).
    let ll = vec4<f32>(log_weight_live(job, p0, w.x, uz, live.x), log_weight_live(job, p1, w.y, uz, live.y), log_weight_live(job, p2, w.z, uz, live.z), log_weight_live(job, p3, w.w, uz, live.w));
    let lmax = tree_max(t, ll);
    let wl = vec4<f32>(exp_live(ll.x, lmax, live.x), exp_live(ll.y, lmax, live.y), exp_live(ll.z, lmax, live.z), exp_live(ll.w, lmax, live.w));
    // 4. Normalise; ESS.
    let s = splat_sum(t, wl);
    let wn = select(vec4<f32>(0.0), wl / s, live);
    let ess = 1.0 / splat_sum(t, vec4<f32>(mulz(wn.x, wn.x), mulz(wn.y, wn.y), mulz(wn.z, wn.z), mulz(wn.w, wn.w)));
    return Weighed(gate, wn, ess, decide(gate.x != 0u, ess, nf));
}

// Step 5's inputs: positions and cumulative weights in order (one invocation, as on the
// CPU), after the slots' positions and weights are in `old_pos` and `cum`.
fn cumulate(t: u32, d: Decision) {
    workgroupBarrier();
    if (d.resample && t == 0u) {
        var acc = cum[0];
        for (var j = 1u; j < params.n; j++) {
            acc = acc + cum[j];
            cum[j] = acc;
        }
    }
    workgroupBarrier();
}

fn stage_slots(i: vec4<u32>, p0: vec4<f32>, p1: vec4<f32>, p2: vec4<f32>, p3: vec4<f32>, wn: vec4<f32>) {
    old_pos[i.x] = p0;
    old_pos[i.y] = p1;
    old_pos[i.z] = p2;
    old_pos[i.w] = p3;
    cum[i.x] = wn.x;
    cum[i.y] = wn.y;
    cum[i.z] = wn.z;
    cum[i.w] = wn.w;
}

@compute @workgroup_size(32)
fn update(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let s = slots(wg.x, l.x);
    // 1. Predict.
    let key = predict_key(s.job);
    let sg = process_sigma(s.job);
    let p0 = load_predicted(key, sg, s.base, s.i.x, s.live.x);
    let p1 = load_predicted(key, sg, s.base, s.i.y, s.live.y);
    let p2 = load_predicted(key, sg, s.base, s.i.z, s.live.z);
    let p3 = load_predicted(key, sg, s.base, s.i.w, s.live.w);
    // 2.–4. Gate, weight, normalise.
    let r = weigh(s.t, s.job, p0, p1, p2, p3, load_weights(s), s.live);
    // 5. Resample or re-seed.
    stage_slots(s.i, p0, p1, p2, p3, r.wn);
    cumulate(s.t, r.d);
    finish(s.job, s.base, s.i.x, s.live.x, p0, r.wn.x, r.d);
    finish(s.job, s.base, s.i.y, s.live.y, p1, r.wn.y, r.d);
    finish(s.job, s.base, s.i.z, s.live.z, p2, r.wn.z, r.d);
    finish(s.job, s.base, s.i.w, s.live.w, p3, r.wn.w, r.d);
    if (s.t == 0u) {
        out[wg.x] = report(r.gate, r.d, r.ess, f32(params.n));
    }
}
