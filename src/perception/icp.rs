//! Point-to-point ICP with Open3D's semantics, and the Kabsch/Umeyama rigid solve.
//!
//! `register` aligns a source cloud onto a target cloud (both world frame, m). Each iteration
//! finds, for every transformed source point, its nearest target point; pairs farther than
//! `max_dist` are rejected as outliers (Open3D's `max_correspondence_distance`); the rigid
//! transform minimising the squared distances of the kept pairs (Kabsch with the reflection
//! fix, no scale) updates the estimate. As in Open3D's `registration_icp`: fitness =
//! correspondences / source points, inlier RMSE = √(mean squared distance of the
//! correspondences), and the loop stops early when both |Δfitness| and |Δinlier_rmse| fall
//! below 1e-6 (then `converged`), or after `max_iters`. Fewer than three correspondences or a
//! degenerate (collinear) set ends registration as a reported fallback, never a NaN.
//!
//! The nearest-neighbour search is the heavy step; it is a batch stage of the backend
//! ([`crate::backend::Backend::nearest_neighbours`]) so that many registrations share one call.

use nalgebra::{Matrix3, Matrix4, Vector3};
use serde::Serialize;

use crate::backend::{Backend, NnJob};
use crate::error::Result;

/// ICP parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    /// Maximum correspondence distance (m).
    pub max_dist: f64,
    /// Iteration cap (Open3D's default and the paper's: 30).
    pub max_iters: u32,
    /// Early-stop threshold on |Δfitness| and |Δinlier_rmse|.
    pub tolerance: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            max_dist: 0.03,
            max_iters: 30,
            tolerance: 1e-6,
        }
    }
}

/// The result of one registration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IcpResult {
    /// Source-to-target rigid transform, 4×4 row-major (world frame, m).
    pub transform: [[f64; 4]; 4],
    /// Correspondences / source points at the final estimate.
    pub fitness: f64,
    /// RMS distance of the correspondences at the final estimate (m).
    pub inlier_rmse: f64,
    /// Rigid updates applied.
    pub iterations: u32,
    /// Stopped on the |Δfitness|, |Δrmse| criterion before the cap.
    pub converged: bool,
    /// Why registration fell back to the identity / last estimate, if it did.
    pub fallback: Option<String>,
}

impl IcpResult {
    /// The transform as a matrix.
    pub fn matrix(&self) -> Matrix4<f64> {
        Matrix4::from_fn(|r, c| self.transform[r][c])
    }

    /// Apply the transform to a point (world frame, m).
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let m = self.matrix();
        let v = m.fixed_view::<3, 3>(0, 0) * Vector3::from(*p) + m.fixed_view::<3, 1>(0, 3);
        v.into()
    }

    /// Rotation angle of the transform (rad).
    pub fn rotation_angle(&self) -> f64 {
        let m = self.matrix();
        ((m[(0, 0)] + m[(1, 1)] + m[(2, 2)] - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
    }
}

fn rows(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    out
}

/// The rigid transform (R, t) minimising Σ‖R·p_i + t − q_i‖² (Kabsch/Umeyama without scale),
/// with the reflection fix so that det R = +1. `None` if fewer than three pairs or the
/// points are (nearly) collinear.
pub fn rigid_solve(src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> Option<Matrix4<f64>> {
    let n = src.len();
    if n < 3 || dst.len() != n {
        return None;
    }
    let inv = 1.0 / n as f64;
    let cs = src.iter().sum::<Vector3<f64>>() * inv;
    let cd = dst.iter().sum::<Vector3<f64>>() * inv;
    let mut h = Matrix3::zeros();
    let mut spread = Matrix3::zeros();
    for (p, q) in src.iter().zip(dst) {
        let (a, b) = (p - cs, q - cd);
        h += a * b.transpose();
        spread += a * a.transpose();
    }
    // Degenerate: the source's second principal extent is (nearly) zero.
    let ev = spread.symmetric_eigen().eigenvalues;
    let mut e = [ev[0], ev[1], ev[2]];
    e.sort_by(f64::total_cmp);
    if e[1] <= 1e-12 * e[2].max(1e-30) || e[2] <= 0.0 {
        return None;
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    let t = cd - r * cs;
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    Some(m)
}

/// One registration in progress.
#[derive(Debug, Clone)]
pub struct IcpProblem {
    pub source: Vec<[f32; 3]>,
    pub target: Vec<[f32; 3]>,
    pub params: IcpParams,
    transform: Matrix4<f64>,
    moved: Vec<[f32; 3]>,
    fitness: f64,
    rmse: f64,
    iters: u32,
    state: State,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Start,
    Running,
    Done {
        converged: bool,
        fallback: Option<String>,
    },
}

impl IcpProblem {
    /// A registration of `source` onto `target` from the identity.
    pub fn new(source: Vec<[f32; 3]>, target: Vec<[f32; 3]>, params: IcpParams) -> Self {
        let moved = source.clone();
        let state = if source.len() < 3 || target.len() < 3 {
            State::Done {
                converged: false,
                fallback: Some(format!(
                    "too few points (source {}, target {}; need 3)",
                    source.len(),
                    target.len()
                )),
            }
        } else {
            State::Start
        };
        Self {
            source,
            target,
            params,
            transform: Matrix4::identity(),
            moved,
            fitness: 0.0,
            rmse: 0.0,
            iters: 0,
            state,
        }
    }

    fn done(&self) -> bool {
        matches!(self.state, State::Done { .. })
    }

    /// Take the correspondences of the current estimate: score it, stop or update.
    fn advance(&mut self, nn: &[(u32, f32)]) {
        let max2 = (self.params.max_dist * self.params.max_dist) as f32;
        let mut src = Vec::new();
        let mut dst = Vec::new();
        let mut sum2 = 0.0f64;
        for (p, &(j, d2)) in self.source.iter().zip(nn) {
            if j != NO_MATCH.0 && d2 <= max2 {
                src.push(Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                let q = self.target[j as usize];
                dst.push(Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64));
                sum2 += d2 as f64;
            }
        }
        let fitness = src.len() as f64 / self.source.len() as f64;
        let rmse = if src.is_empty() {
            0.0
        } else {
            (sum2 / src.len() as f64).sqrt()
        };
        if self.state == State::Running
            && (self.fitness - fitness).abs() < self.params.tolerance
            && (self.rmse - rmse).abs() < self.params.tolerance
        {
            self.fitness = fitness;
            self.rmse = rmse;
            self.state = State::Done {
                converged: true,
                fallback: None,
            };
            return;
        }
        self.fitness = fitness;
        self.rmse = rmse;
        if self.iters >= self.params.max_iters {
            self.state = State::Done {
                converged: false,
                fallback: None,
            };
            return;
        }
        // Solve for the full transform from the original source (equivalent to Open3D's
        // incremental update, and free of accumulated rounding).
        match rigid_solve(&src, &dst) {
            Some(m) => {
                self.transform = m;
                self.iters += 1;
                self.state = State::Running;
                let r = m.fixed_view::<3, 3>(0, 0).into_owned();
                let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
                for (o, p) in self.moved.iter_mut().zip(&self.source) {
                    let v = r * Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) + t;
                    *o = [v.x as f32, v.y as f32, v.z as f32];
                }
            }
            None => {
                let why = if src.len() < 3 {
                    format!(
                        "{} correspondences within {} m (need 3)",
                        src.len(),
                        self.params.max_dist
                    )
                } else {
                    "degenerate (collinear) correspondences".to_string()
                };
                self.state = State::Done {
                    converged: false,
                    fallback: Some(why),
                };
            }
        }
    }

    /// The result so far.
    pub fn result(&self) -> IcpResult {
        let (converged, fallback) = match &self.state {
            State::Done {
                converged,
                fallback,
            } => (*converged, fallback.clone()),
            _ => (false, None),
        };
        IcpResult {
            transform: rows(&self.transform),
            fitness: self.fitness,
            inlier_rmse: self.rmse,
            iterations: self.iters,
            converged,
            fallback,
        }
    }
}

/// Run every problem to completion, sharing one nearest-neighbour call per iteration.
pub fn register_batch(backend: &dyn Backend, problems: &mut [IcpProblem]) -> Result<()> {
    loop {
        let active: Vec<usize> = (0..problems.len())
            .filter(|&i| !problems[i].done())
            .collect();
        if active.is_empty() {
            return Ok(());
        }
        let jobs: Vec<NnJob<'_>> = active
            .iter()
            .map(|&i| NnJob {
                query: &problems[i].moved,
                reference: &problems[i].target,
                max_d2: (problems[i].params.max_dist * problems[i].params.max_dist) as f32,
            })
            .collect();
        let nn = backend.nearest_neighbours(&jobs)?;
        drop(jobs);
        for (&i, nn) in active.iter().zip(nn) {
            problems[i].advance(&nn);
        }
    }
}

/// Register one pair on `backend`.
pub fn register(
    backend: &dyn Backend,
    source: Vec<[f32; 3]>,
    target: Vec<[f32; 3]>,
    params: IcpParams,
) -> Result<IcpResult> {
    let mut p = [IcpProblem::new(source, target, params)];
    register_batch(backend, &mut p)?;
    Ok(p[0].result())
}

/// No reference point within the search radius.
pub const NO_MATCH: (u32, f32) = (u32::MAX, f32::INFINITY);

/// Brute-force nearest neighbour of every query point among the reference points within
/// squared distance `max_d2`: (index, squared distance), ties to the lowest index,
/// [`NO_MATCH`] where none lies within. The definition every backend reproduces.
pub fn nearest_neighbours_ref(
    query: &[[f32; 3]],
    reference: &[[f32; 3]],
    max_d2: f32,
) -> Vec<(u32, f32)> {
    query
        .iter()
        .map(|q| {
            let mut best = NO_MATCH;
            for (j, p) in reference.iter().enumerate() {
                let d2 = dist2(p, q);
                if d2 <= max_d2 && d2 < best.1 {
                    best = (j as u32, d2);
                }
            }
            best
        })
        .collect()
}

#[inline]
fn dist2(p: &[f32; 3], q: &[f32; 3]) -> f32 {
    let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
    dx * dx + dy * dy + dz * dz
}

/// A static k-d tree over reference points: an implicit balanced tree on a permutation of
/// the indices; node [lo, hi) has its pivot at mid = (lo + hi)/2, split on the axis of the
/// widest extent, children [lo, mid) and [mid + 1, hi); small nodes are leaves.
struct KdTree {
    /// Ranges of at most this many points are leaves.
    leaf: usize,
    pts: Vec<[f32; 3]>,
    idx: Vec<u32>,
    axis: Vec<u8>,
    /// Bounding box (min, max) of each inner node's points, stored at its mid.
    bbox: Vec<[[f32; 3]; 2]>,
}

/// Leaf size of the CPU's k-d trees.
const KD_LEAF: usize = 8;

impl KdTree {
    fn new(pts: &[[f32; 3]], leaf: usize) -> Self {
        let mut t = Self {
            leaf,
            pts: pts.to_vec(),
            idx: (0..pts.len() as u32).collect(),
            axis: vec![0; pts.len()],
            bbox: vec![[[0.0; 3]; 2]; pts.len()],
        };
        t.build(0, pts.len());
        t
    }

    fn build(&mut self, lo: usize, hi: usize) {
        if hi - lo <= self.leaf {
            return;
        }
        let mut mn = [f32::MAX; 3];
        let mut mx = [f32::MIN; 3];
        for &j in &self.idx[lo..hi] {
            let p = self.pts[j as usize];
            for k in 0..3 {
                mn[k] = mn[k].min(p[k]);
                mx[k] = mx[k].max(p[k]);
            }
        }
        let a = (0..3)
            .max_by(|&x, &y| (mx[x] - mn[x]).total_cmp(&(mx[y] - mn[y])))
            .unwrap_or(0);
        let mid = (lo + hi) / 2;
        let pts = &self.pts;
        self.idx[lo..hi].select_nth_unstable_by(mid - lo, |&x, &y| {
            pts[x as usize][a]
                .total_cmp(&pts[y as usize][a])
                .then(x.cmp(&y))
        });
        self.axis[mid] = a as u8;
        self.bbox[mid] = [mn, mx];
        self.build(lo, mid);
        self.build(mid + 1, hi);
    }

    fn consider(&self, j: u32, q: &[f32; 3], max_d2: f32, best: &mut (u32, f32)) {
        let d2 = dist2(&self.pts[j as usize], q);
        if d2 <= max_d2 && (d2 < best.1 || (d2 == best.1 && j < best.0)) {
            *best = (j, d2);
        }
    }

    fn search(&self, lo: usize, hi: usize, q: &[f32; 3], max_d2: f32, best: &mut (u32, f32)) {
        if hi - lo <= self.leaf {
            for &j in &self.idx[lo..hi] {
                self.consider(j, q, max_d2, best);
            }
            return;
        }
        let mid = (lo + hi) / 2;
        // Prune the whole node when its box lies beyond the bound (`>`: ties stay visible).
        let [mn, mx] = self.bbox[mid];
        let mut box_d2 = 0.0f32;
        for k in 0..3 {
            let d = (mn[k] - q[k]).max(q[k] - mx[k]).max(0.0);
            box_d2 += d * d;
        }
        if box_d2 > best.1.min(max_d2) {
            return;
        }
        let a = self.axis[mid] as usize;
        let j = self.idx[mid];
        self.consider(j, q, max_d2, best);
        let diff = q[a] - self.pts[j as usize][a];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(near.0, near.1, q, max_d2, best);
        // `<=` so that points at exactly the best distance are still seen (the tie rule).
        if diff * diff <= best.1.min(max_d2) {
            self.search(far.0, far.1, q, max_d2, best);
        }
    }
}

/// A search structure built over one reference cloud, which keeps the points it was built on.
trait OverPoints: Send + Sync + 'static {
    fn points(&self) -> &[[f32; 3]];
}

impl OverPoints for KdTree {
    fn points(&self) -> &[[f32; 3]] {
        &self.pts
    }
}

type Cache<T> =
    std::sync::OnceLock<std::sync::Mutex<std::collections::HashMap<u64, std::sync::Arc<T>>>>;

/// The structure `build` makes over `reference`, reused when the same cloud is searched
/// again (ICP searches the same target every iteration). Hits are verified point for point,
/// so a reused structure is always the one of exactly these points.
fn cached<T: OverPoints>(
    cache: &'static Cache<T>,
    reference: &[[f32; 3]],
    build: impl FnOnce(&[[f32; 3]]) -> T,
) -> std::sync::Arc<T> {
    // A fast multiplicative hash (FxHash's step): a collision only costs a rebuild, since
    // hits are verified point for point.
    let mut key = reference.len() as u64;
    for p in reference {
        for c in p {
            key = (key.rotate_left(5) ^ c.to_bits() as u64).wrapping_mul(0x517c_c1b7_2722_0a95);
        }
    }
    let cache = cache.get_or_init(Default::default);
    if let Ok(c) = cache.lock() {
        if let Some(t) = c.get(&key) {
            if t.points() == reference {
                return t.clone();
            }
        }
    }
    let value = std::sync::Arc::new(build(reference));
    if let Ok(mut c) = cache.lock() {
        if c.len() > 16_384 {
            c.clear();
        }
        c.insert(key, value.clone());
    }
    value
}

fn cached_tree(reference: &[[f32; 3]]) -> std::sync::Arc<KdTree> {
    static TREES: Cache<KdTree> = Cache::new();
    cached(&TREES, reference, |p| KdTree::new(p, KD_LEAF))
}

/// Leaf size of the GPU kernel's k-d trees: larger than the CPU's, since SIMD lanes that
/// scan leaves diverge less than lanes that walk nodes (the result does not depend on it).
pub const KD_GPU_LEAF: usize = 64;

/// A k-d tree of `reference` with leaves of [`KD_GPU_LEAF`], laid out for the GPU
/// correspondence kernel (cached): per tree position k, the point `idx[k]` as (x, y, z, index as bits), and — where k
/// is the pivot of inner node [lo, hi) — its box as (min.xyz, bits of axis | lo << 2),
/// (max.xyz, bits of hi).
pub fn kd_gpu_layout(reference: &[[f32; 3]]) -> std::sync::Arc<KdGpuLayout> {
    static LAYOUTS: Cache<KdGpuLayout> = Cache::new();
    cached(&LAYOUTS, reference, |pts| {
        let t = KdTree::new(pts, KD_GPU_LEAF);
        let points = t
            .idx
            .iter()
            .map(|&j| {
                let p = t.pts[j as usize];
                [p[0], p[1], p[2], f32::from_bits(j)]
            })
            .collect();
        // Each inner node's record sits at its pivot: box, split axis and its own range.
        let mut nodes = vec![[[0.0f32; 4]; 2]; pts.len()];
        let mut todo = vec![(0usize, pts.len())];
        while let Some((lo, hi)) = todo.pop() {
            if hi - lo <= KD_GPU_LEAF {
                continue;
            }
            let mid = (lo + hi) / 2;
            let b = t.bbox[mid];
            let tag = t.axis[mid] as u32 | (lo as u32) << 2;
            nodes[mid] = [
                [b[0][0], b[0][1], b[0][2], f32::from_bits(tag)],
                [b[1][0], b[1][1], b[1][2], f32::from_bits(hi as u32)],
            ];
            todo.push((lo, mid));
            todo.push((mid + 1, hi));
        }
        KdGpuLayout {
            pts: pts.to_vec(),
            points,
            nodes,
        }
    })
}

/// See [`kd_gpu_layout`].
#[derive(Debug)]
pub struct KdGpuLayout {
    pts: Vec<[f32; 3]>,
    /// Points in tree order, tagged with their index.
    pub points: Vec<[f32; 4]>,
    /// Node boxes and split axes, by tree position.
    pub nodes: Vec<[[f32; 4]; 2]>,
}

impl OverPoints for KdGpuLayout {
    fn points(&self) -> &[[f32; 3]] {
        &self.pts
    }
}

/// The same result as [`nearest_neighbours_ref`], found with a k-d tree over the reference
/// points (exact: same squared distances in the same f32 arithmetic, same tie rule).
pub fn nearest_neighbours_kd(
    query: &[[f32; 3]],
    reference: &[[f32; 3]],
    max_d2: f32,
) -> Vec<(u32, f32)> {
    if reference.is_empty() {
        return vec![NO_MATCH; query.len()];
    }
    let tree = cached_tree(reference);
    query
        .iter()
        .map(|q| {
            let mut best = NO_MATCH;
            tree.search(0, reference.len(), q, max_d2, &mut best);
            best
        })
        .collect()
}
