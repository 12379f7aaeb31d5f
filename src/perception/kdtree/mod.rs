//! Exact nearest-neighbour correspondences for ICP: the brute-force definition
//! ([`nearest_neighbours_ref`]); the CPU backend's search that reproduces it
//! ([`nearest_neighbours_kd`]: block against block over k-d leaves, in `blocks.rs`), with
//! the state a registration carries between its searches ([`NnHints`]); and a static k-d
//! tree laid out for the GPU correspondence kernel ([`kd_gpu_layout`], read by
//! `shaders/nn.wgsl`). Points are world frame (m), distances squared (m²). Search
//! structures of searches without state are cached per reference cloud. Imports nothing from
//! the backends, which call into it.

mod blocks;

use blocks::Blocks;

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

/// The bounding box (least, greatest coordinates) of the points `idx` of `pts`, and its
/// widest axis: where a k-d split cuts.
fn bounds(pts: &[[f32; 3]], idx: &[u32]) -> ([[f32; 3]; 2], usize) {
    let mut mn = [f32::MAX; 3];
    let mut mx = [f32::MIN; 3];
    for &j in idx {
        let p = pts[j as usize];
        for k in 0..3 {
            mn[k] = mn[k].min(p[k]);
            mx[k] = mx[k].max(p[k]);
        }
    }
    let a = (0..3)
        .max_by(|&x, &y| (mx[x] - mn[x]).total_cmp(&(mx[y] - mn[y])))
        .unwrap_or(0);
    ([mn, mx], a)
}

/// A static k-d tree over reference points: an implicit balanced tree on a permutation of
/// the indices; node [lo, hi) has its pivot at mid = (lo + hi)/2, split on the axis of the
/// widest extent, children [lo, mid) and [mid + 1, hi); ranges of at most [`KD_GPU_LEAF`]
/// points are leaves.
struct KdTree {
    pts: Vec<[f32; 3]>,
    idx: Vec<u32>,
    axis: Vec<u8>,
    /// Bounding box (min, max) of each inner node's points, stored at its mid.
    bbox: Vec<[[f32; 3]; 2]>,
}

impl KdTree {
    fn new(pts: &[[f32; 3]]) -> Self {
        let mut t = Self {
            pts: pts.to_vec(),
            idx: (0..pts.len() as u32).collect(),
            axis: vec![0; pts.len()],
            bbox: vec![[[0.0; 3]; 2]; pts.len()],
        };
        t.build(0, pts.len());
        t
    }

    fn build(&mut self, lo: usize, hi: usize) {
        if hi - lo <= KD_GPU_LEAF {
            return;
        }
        let ([mn, mx], a) = bounds(&self.pts, &self.idx[lo..hi]);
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
}

/// A search structure built over one reference cloud, which keeps the points it was built on.
trait OverPoints: Send + Sync + 'static {
    fn points(&self) -> &[[f32; 3]];
}

impl OverPoints for Blocks {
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
    let key = key_of(reference);
    let cache = cache.get_or_init(Default::default);
    if let Ok(c) = cache.lock() {
        if let Some(t) = c.get(&key) {
            if same_points(t.points(), reference) {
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

/// Whether two clouds are the same points, bit for bit.
fn same_points(a: &[[f32; 3]], b: &[[f32; 3]]) -> bool {
    bytemuck::cast_slice::<[f32; 3], u32>(a) == bytemuck::cast_slice::<[f32; 3], u32>(b)
}

/// The cache key of a cloud: a fast multiplicative hash (FxHash's step); a collision only
/// costs a rebuild, since hits are verified point for point.
fn key_of(reference: &[[f32; 3]]) -> u64 {
    let mut key = reference.len() as u64;
    for p in reference {
        for c in p {
            key = (key.rotate_left(5) ^ c.to_bits() as u64).wrapping_mul(0x517c_c1b7_2722_0a95);
        }
    }
    key
}

/// Drop the structure cached over exactly `reference`, if any.
fn forget_in<T: OverPoints>(cache: &Cache<T>, reference: &[[f32; 3]]) {
    if let Some(Ok(mut c)) = cache.get().map(|m| m.lock()) {
        let key = key_of(reference);
        if c.get(&key)
            .is_some_and(|t| same_points(t.points(), reference))
        {
            c.remove(&key);
        }
    }
}

/// Drop the GPU layout cached over exactly `reference`: a caller done with a cloud (ICP at
/// the end of its registrations) frees it at once. (The CPU search of a registration keeps
/// its structure in its [`NnHints`], not in the cache.)
pub fn forget(reference: &[[f32; 3]]) {
    forget_in(&LAYOUTS, reference);
}

static TREES: Cache<Blocks> = Cache::new();
static LAYOUTS: Cache<KdGpuLayout> = Cache::new();

fn clear<T>(cache: &Cache<T>) {
    if let Some(Ok(mut c)) = cache.get().map(|m| m.lock()) {
        c.clear();
    }
}

fn cached_tree(reference: &[[f32; 3]]) -> std::sync::Arc<Blocks> {
    cached(&TREES, reference, Blocks::new)
}

/// Leaf size of the GPU kernel's k-d trees: larger than the CPU's, since SIMD lanes that
/// scan leaves diverge less than lanes that walk nodes (the result does not depend on it).
pub const KD_GPU_LEAF: usize = 64;

/// A k-d tree of `reference` with leaves of [`KD_GPU_LEAF`], laid out for the GPU
/// correspondence kernel (cached): per tree position k, the point `idx[k]` as (x, y, z, index as bits), and — where k
/// is the pivot of inner node [lo, hi) — its box as (min.xyz, bits of axis | lo << 2),
/// (max.xyz, bits of hi).
pub fn kd_gpu_layout(reference: &[[f32; 3]]) -> std::sync::Arc<KdGpuLayout> {
    cached(&LAYOUTS, reference, |pts| {
        let t = KdTree::new(pts);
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

/// Search state that one set of queries carries from one search of a reference cloud to
/// the next (ICP: a registration's moving source against its fixed target, iteration after
/// iteration): the search structure of the reference, each query's last match (where the
/// next search starts), the queries' blocks and each block's kept candidate leaves. Opaque: only the CPU search writes it, and it is trusted only
/// for the exact points it was made on (compared point for point), so the answer never
/// depends on it; `NnHints::default()` knows nothing.
#[derive(Clone, Default)]
pub struct NnHints {
    tree: Option<std::sync::Arc<Blocks>>,
    matches: Vec<u32>,
    /// The queries in blocks (a permutation made from their first positions).
    order: blocks::QueryOrder,
    /// Per block of `order`, the candidate leaves of the last search.
    kept: Vec<blocks::Kept>,
}

impl std::fmt::Debug for NnHints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NnHints")
            .field("reference_points", &self.tree.as_ref().map(|t| t.pts.len()))
            .field("matches", &self.matches.len())
            .finish()
    }
}

/// The same result as [`nearest_neighbours_ref`], found block against block over the
/// reference cut into k-d leaves (exact: same squared distances in the same f32 arithmetic,
/// same tie rule; see `blocks.rs`). `hints`, if given, is the state these queries carried
/// from their last search of `reference` (see [`NnHints`]); it is read and renewed, and the
/// answer is the same with any state or none.
pub fn nearest_neighbours_kd(
    query: &[[f32; 3]],
    reference: &[[f32; 3]],
    max_d2: f32,
    hints: Option<&mut NnHints>,
) -> Vec<(u32, f32)> {
    // No squared distance is within a negative or NaN radius.
    if reference.is_empty() || max_d2.is_nan() || max_d2 < 0.0 {
        return vec![NO_MATCH; query.len()];
    }
    if reference.len() >= i32::MAX as usize {
        // Beyond the block search's signed indices.
        return nearest_neighbours_ref(query, reference, max_d2);
    }
    let Some(h) = hints else {
        let order = blocks::QueryOrder::new(query);
        return cached_tree(reference).search(query, max_d2, &[], &order, &mut []);
    };
    // The state's own structure, not the shared cache: one registration's target serves
    // no other search.
    let tree = match &h.tree {
        Some(t) if same_points(t.points(), reference) => t.clone(),
        _ => {
            h.matches.clear();
            h.order = blocks::QueryOrder::default();
            h.kept.clear();
            let t = std::sync::Arc::new(Blocks::new(reference));
            h.tree = Some(t.clone());
            t
        }
    };
    if !h.order.fits(query.len()) {
        h.order = blocks::QueryOrder::new(query);
        h.kept = vec![blocks::Kept::default(); h.order.len()];
    }
    let out = tree.search(query, max_d2, &h.matches, &h.order, &mut h.kept);
    h.matches.clear();
    h.matches.extend(out.iter().map(|m| m.0));
    out
}

/// Empty the caches of search structures (CPU trees and GPU layouts), e.g. so that a
/// benchmark times their construction.
pub fn clear_caches() {
    clear(&TREES);
    clear(&LAYOUTS);
}
