// ICP correspondence search: for every query point, its nearest reference point within
// max_d2 (index, squared distance), ties to the lowest index — the WGSL twin of
// icp::nearest_neighbours_ref. Each job's reference points come sorted by x (icp::x_order;
// w = the point's original index, as bits); a query finds its place by binary search and
// sweeps outward both ways until dx² alone exceeds the best distance so far (or max_d2):
// every point it skips is provably no nearer, so the result is the exact brute-force one.
// Dispatch (ceil(max_queries/64), jobs). Products are XORed with the job's zero padding so
// that the compiler cannot contract them into multiply-adds: each is rounded on its own, as
// in Rust, and the squared distances match.

struct NnJob {
    query_offset: u32,
    query_len: u32,
    ref_offset: u32,
    ref_len: u32,
    out_offset: u32,
    max_d2: f32,
    // Always 0.
    zero: u32,
    pad1: u32,
}

@group(0) @binding(0) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> jobs: array<NnJob>;
@group(0) @binding(2) var<storage, read_write> out_index: array<u32>;
@group(0) @binding(3) var<storage, read_write> out_d2: array<f32>;

const BIG: f32 = 3.4028235e38;

fn sq(a: f32, zero: u32) -> f32 {
    return bitcast<f32>(bitcast<u32>(a * a) ^ zero);
}

struct Best {
    j: u32,
    d2: f32,
    found: bool,
}

// Consider reference point p (sorted position k) for query q; returns whether the sweep in
// this direction may go on (dx² within the bound).
fn visit(job: NnJob, q: vec4<f32>, p: vec4<f32>, best: ptr<function, Best>) -> bool {
    let dx2 = sq(p.x - q.x, job.zero);
    var bound = job.max_d2;
    if ((*best).found) {
        bound = min(bound, (*best).d2);
    }
    if (dx2 > bound) {
        return false;
    }
    let d2 = dx2 + sq(p.y - q.y, job.zero) + sq(p.z - q.z, job.zero);
    let j = bitcast<u32>(p.w);
    if (d2 <= job.max_d2 && (!(*best).found || d2 < (*best).d2 || (d2 == (*best).d2 && j < (*best).j))) {
        (*best).j = j;
        (*best).d2 = d2;
        (*best).found = true;
    }
    return true;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wg: vec3<u32>) {
    let job = jobs[wg.y];
    let i = gid.x;
    if (i >= job.query_len) {
        return;
    }
    let q = points[job.query_offset + i];
    let r0 = job.ref_offset;
    // The first sorted position whose x is not below the query's.
    var lo = 0u;
    var hi = job.ref_len;
    loop {
        if (lo >= hi) {
            break;
        }
        let mid = (lo + hi) / 2u;
        if (points[r0 + mid].x < q.x) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    var best = Best(0xffffffffu, BIG, false);
    for (var k = lo; k < job.ref_len; k++) {
        if (!visit(job, q, points[r0 + k], &best)) {
            break;
        }
    }
    for (var k = lo; k > 0u; k--) {
        if (!visit(job, q, points[r0 + k - 1u], &best)) {
            break;
        }
    }
    out_index[job.out_offset + i] = best.j;
    out_d2[job.out_offset + i] = select(BIG, best.d2, best.found);
}
