// ICP correspondence search: for every query point, its nearest reference point within
// max_d2 (index, squared distance), ties to the lowest index — the WGSL twin of
// icp::nearest_neighbours_ref. Brute force; dispatch (ceil(max_queries/64), jobs). Products
// are XORed with the job's zero padding so that the compiler cannot contract them into
// multiply-adds: each is rounded on its own, as in Rust, and the squared distances match.

struct NnJob {
    query_offset: u32,
    query_len: u32,
    ref_offset: u32,
    ref_len: u32,
    out_offset: u32,
    max_d2: f32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> jobs: array<NnJob>;
@group(0) @binding(2) var<storage, read_write> out_index: array<u32>;
@group(0) @binding(3) var<storage, read_write> out_d2: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wg: vec3<u32>) {
    let job = jobs[wg.y];
    let i = gid.x;
    if (i >= job.query_len) {
        return;
    }
    let q = points[job.query_offset + i];
    var best_j = 0xffffffffu;
    var best_d = 3.4028235e38;
    var found = false;
    for (var j = 0u; j < job.ref_len; j++) {
        let p = points[job.ref_offset + j];
        let dx = p.x - q.x;
        let dy = p.y - q.y;
        let dz = p.z - q.z;
        let d2 = bitcast<f32>(bitcast<u32>(dx * dx) ^ job.pad0) + bitcast<f32>(bitcast<u32>(dy * dy) ^ job.pad0) + bitcast<f32>(bitcast<u32>(dz * dz) ^ job.pad0);
        if (d2 <= job.max_d2 && (!found || d2 < best_d)) {
            best_j = j;
            best_d = d2;
            found = true;
        }
    }
    out_index[job.out_offset + i] = best_j;
    out_d2[job.out_offset + i] = select(3.4028235e38, best_d, found);
}
