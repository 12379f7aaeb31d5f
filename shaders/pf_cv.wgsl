// The constant-velocity particle filter for many environments at once (the WGSL twin of
// src/perception/pf_cv.rs): `cv_seed` (positions and velocities at the plan) and
// `cv_update`, the whole update of pf_cv::update_one — the constant-velocity prediction with
// white-noise acceleration, then pf.wgsl's gate, weighting, normalisation and resampling,
// the velocities carried with the positions — fused into one kernel with pf.wgsl's layout
// of slots and reductions, so weights, ESS and every decision match the CPU exactly.
// Requires fastmath.wgsl and pf.wgsl (prepended, in that order): the bindings 0–4, the
// helpers and the workgroup memory are pf.wgsl's. Host side: src/backend/gpu/pf_cv.rs.

struct CvParams {
    // Spectral density q of the white-noise acceleration in x, y (m²/s³).
    accel_q: f32,
    // σ of each velocity component at initialisation (m/s).
    init_velocity_sigma: f32,
    // The rate at which a particle's velocity is set to zero (1/s).
    stop_rate: f32,
    pad0: u32,
}

@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(6) var<uniform> cv: CvParams;

var<workgroup> old_vel: array<vec4<f32>, PMAX>;

// rng::Stream::PfCvVelocity and PfCvPredict.
const PF_CV_VELOCITY: u32 = 20u;
const PF_CV_PREDICT: u32 = 21u;
// pf_cv::WNA_CORRELATION (√3/2) and pf_cv::PREDICT_DRAWS.
const WNA_CORRELATION: f32 = 0.8660254;
const PREDICT_DRAWS: u32 = 8u;

// a + b, guarded against reassociation with its neighbours.
fn addz(a: f32, b: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(a + b) ^ ZERO);
}

struct Particle {
    p: vec4<f32>,
    v: vec4<f32>,
}

// The process noise's σ over dt (pf_cv::process_sigma): white-acceleration position noise,
// velocity noise, the position floor (x, y), z's random walk.
fn cv_sigma(dt: f32) -> vec4<f32> {
    let q = cv.accel_q;
    return vec4<f32>(
        sqrt(mulz(mulz(mulz(q, dt), dt), dt) / 3.0),
        sqrt(mulz(q, dt)),
        params.base.x,
        walk_sigma(params.base.z, params.q.z, dt),
    );
}

// One planar axis: (position, velocity) after dt, from the draws n1, n2 (white
// acceleration) and nf (floor).
fn cv_axis(x: f32, vx: f32, dt: f32, s: vec4<f32>, n1: f32, n2: f32, nf: f32) -> vec2<f32> {
    let drift = addz(x, mulz(vx, dt));
    let wna = mulz(s.x, addz(mulz(WNA_CORRELATION, n1), mulz(0.5, n2)));
    return vec2<f32>(addz(addz(drift, wna), mulz(s.z, nf)), addz(vx, mulz(s.y, n1)));
}

// Step 1 for particle i: the stop with probability `stop` (the uniform of draw 7), then the
// constant-velocity prediction over dt.
fn cv_predicted(key: vec4<u32>, s: vec4<f32>, stop: f32, dt: f32, i: u32, q: Particle) -> Particle {
    let c = i * PREDICT_DRAWS;
    var v = q.v.xy;
    if (rng_uniform(key, c + 7u) < stop) {
        v = vec2<f32>(0.0);
    }
    let ax = cv_axis(q.p.x, v.x, dt, s, rng_normal(key, c), rng_normal(key, c + 1u), rng_normal(key, c + 4u));
    let ay = cv_axis(q.p.y, v.y, dt, s, rng_normal(key, c + 2u), rng_normal(key, c + 3u), rng_normal(key, c + 5u));
    let z = addz(q.p.z, mulz(s.w, rng_normal(key, c + 6u)));
    return Particle(vec4<f32>(ax.x, ay.x, z, q.p.w), vec4<f32>(ax.y, ay.y, q.v.z, q.v.w));
}

// Particle i of the job at `base`, predicted; zero beyond n.
fn cv_load(key: vec4<u32>, s: vec4<f32>, stop: f32, dt: f32, base: u32, i: u32, live: bool) -> Particle {
    if (live) {
        return cv_predicted(key, s, stop, dt, i, Particle(pos[base + i], vel[base + i]));
    }
    return Particle(vec4<f32>(0.0), vec4<f32>(0.0));
}

// Particle i's new state after the decision: positions re-seeded (velocities kept), both
// resampled, or kept with the normalised weight.
fn cv_finish(job: PfJob, base: u32, i: u32, live: bool, q: Particle, wn: f32, d: Decision) {
    if (!live) {
        return;
    }
    let nf = f32(params.n);
    var r = q;
    var w = wn;
    if (d.reseed) {
        r.p = seeded(seed_key(job), job, i, q.p, 2u);
        w = 1.0 / nf;
    } else if (d.resample) {
        let j = resampled_index(job, i);
        r = Particle(old_pos[j], old_vel[j]);
        w = 1.0 / nf;
    }
    pos[base + i] = r.p;
    vel[base + i] = r.v;
    weight[base + i] = w;
}

// ---- Seeding: one invocation per particle ----

@compute @workgroup_size(PMAX)
fn cv_seed(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let i = l.x;
    if (i < params.n) {
        // Positions in x, y, z (params.axes = 3), then the velocities.
        let g = seed_slot(wg.x, i);
        let job = jobs[wg.x];
        let key = rng_key(job.seed, job.episode, job.tick, PF_CV_VELOCITY);
        let s = cv.init_velocity_sigma;
        vel[g] = vec4<f32>(mulz(s, rng_normal(key, i * 2u)), mulz(s, rng_normal(key, i * 2u + 1u)), 0.0, 0.0);
    }
}

// ---- The update ----

@compute @workgroup_size(32)
fn cv_update(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) l: vec3<u32>) {
    ZERO = params.zero;
    let s = slots(wg.x, l.x);
    // 1. Predict.
    let key = rng_key(s.job.seed, s.job.episode, s.job.tick, PF_CV_PREDICT);
    let dt = s.job.dt;
    let sg = cv_sigma(dt);
    // pf_cv::stop_probability.
    let stop = min(mulz(cv.stop_rate, dt), 1.0);
    let q0 = cv_load(key, sg, stop, dt, s.base, s.i.x, s.live.x);
    let q1 = cv_load(key, sg, stop, dt, s.base, s.i.y, s.live.y);
    let q2 = cv_load(key, sg, stop, dt, s.base, s.i.z, s.live.z);
    let q3 = cv_load(key, sg, stop, dt, s.base, s.i.w, s.live.w);
    // 2.–4. Gate, weight, normalise (pf.wgsl's).
    let r = weigh(s.t, s.job, q0.p, q1.p, q2.p, q3.p, load_weights(s), s.live);
    // 5. Resample (positions with their velocities) or re-seed.
    stage_slots(s.i, q0.p, q1.p, q2.p, q3.p, r.wn);
    old_vel[s.i.x] = q0.v;
    old_vel[s.i.y] = q1.v;
    old_vel[s.i.z] = q2.v;
    old_vel[s.i.w] = q3.v;
    cumulate(s.t, r.d);
    cv_finish(s.job, s.base, s.i.x, s.live.x, q0, r.wn.x, r.d);
    cv_finish(s.job, s.base, s.i.y, s.live.y, q1, r.wn.y, r.d);
    cv_finish(s.job, s.base, s.i.z, s.live.z, q2, r.wn.z, r.d);
    cv_finish(s.job, s.base, s.i.w, s.live.w, q3, r.wn.w, r.d);
    if (s.t == 0u) {
        out[wg.x] = report(r.gate, r.d, r.ess, f32(params.n));
    }
}
