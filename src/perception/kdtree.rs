//! Exact nearest-neighbour correspondences for ICP: the brute-force definition
//! ([`nearest_neighbours_ref`]), a static k-d tree and a uniform grid that reproduce it
//! ([`nearest_neighbours_kd`], the CPU backend's search: the grid where a hint, such as the
//! previous ICP iteration's match, bounds the distance to a few cells, the tree otherwise) and the tree's layout for the GPU correspondence kernel
//! ([`kd_gpu_layout`], read by `shaders/nn.wgsl`). Points are world frame (m),
//! distances squared (m²). Trees are cached per reference cloud, since ICP searches the same
//! target every iteration. Imports nothing from the backends, which call into it.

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

    /// The points in tree order, each with its index, for the search.
    fn ordered(&self) -> Vec<([f32; 3], u32)> {
        self.idx
            .iter()
            .map(|&j| (self.pts[j as usize], j))
            .collect()
    }
}

/// A [`KdTree`] packed for the CPU search (points in tree order beside their indices, so a
/// leaf is one contiguous run), and a [`Grid`] over the same points for hinted queries.
struct CpuTree {
    tree: KdTree,
    ord: Vec<([f32; 3], u32)>,
    grid: Grid,
}

/// A uniform grid over the reference points (world frame, m): the points sorted by cell,
/// x fastest, so that a row of cells along x is one contiguous run. A query whose hint bounds
/// its nearest distance scans only the rows of cells that a ball of that radius can reach.
struct Grid {
    /// Corner of cell (0, 0, 0) (m).
    origin: [f32; 3],
    /// Cells per metre (1 / edge).
    inv: f32,
    dims: [usize; 3],
    /// Per cell (and one past the last) the first point of it in `pts`.
    start: Vec<u32>,
    pts: Vec<([f32; 3], u32)>,
}

/// Most cells a [`Grid`] has; the edge grows until the bounding box fits.
const GRID_MAX_CELLS: usize = 1 << 15;
/// Most cells a hinted query scans on the grid; larger balls go to the tree.
const GRID_MAX_SCAN: usize = 343;
/// Cell edge in units of (largest extent / √n): about one to two points per cell on a surface.
const GRID_EDGE: f32 = 2.0;

impl Grid {
    fn new(pts: &[[f32; 3]]) -> Self {
        let mut mn = [f32::MAX; 3];
        let mut mx = [f32::MIN; 3];
        for p in pts {
            for k in 0..3 {
                mn[k] = mn[k].min(p[k]);
                mx[k] = mx[k].max(p[k]);
            }
        }
        let ext = (0..3).map(|k| mx[k] - mn[k]).fold(0.0f32, f32::max);
        let mut edge = (GRID_EDGE * ext / (pts.len().max(1) as f32).sqrt()).max(1e-6);
        let dims = loop {
            let d = [0, 1, 2].map(|k| (((mx[k] - mn[k]) / edge) as usize).saturating_add(1));
            if d.iter()
                .try_fold(1usize, |a, &x| a.checked_mul(x))
                .is_some_and(|c| c <= GRID_MAX_CELLS)
            {
                break d;
            }
            edge *= 1.5;
        };
        let mut g = Self {
            origin: mn,
            inv: 1.0 / edge,
            dims,
            start: vec![0; dims[0] * dims[1] * dims[2] + 1],
            pts: Vec::new(),
        };
        let cells: Vec<usize> = pts.iter().map(|p| g.cell_of(p)).collect();
        for &c in &cells {
            g.start[c + 1] += 1;
        }
        for c in 0..g.start.len() - 1 {
            g.start[c + 1] += g.start[c];
        }
        let mut fill = g.start.clone();
        g.pts = vec![([0.0; 3], 0); pts.len()];
        for (j, (p, &c)) in pts.iter().zip(&cells).enumerate() {
            g.pts[fill[c] as usize] = (*p, j as u32);
            fill[c] += 1;
        }
        g
    }

    /// Cell coordinate along axis `k` of coordinate `x` (m), clamped to the grid; monotone
    /// in `x` (truncation is the floor here, as negative values clamp to 0).
    #[inline(always)]
    fn coord(&self, x: f32, k: usize) -> usize {
        let v = (x - self.origin[k]) * self.inv;
        if v > 0.0 {
            (v as usize).min(self.dims[k] - 1)
        } else {
            0
        }
    }

    fn cell_of(&self, p: &[f32; 3]) -> usize {
        let (x, y, z) = (
            self.coord(p[0], 0),
            self.coord(p[1], 1),
            self.coord(p[2], 2),
        );
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// Scan every point that can lie within squared distance `best.1` of `q` (the cells a
    /// ball of that radius, widened past any rounding, reaches) into `best`; `false`, with
    /// nothing scanned, if that is more than [`GRID_MAX_SCAN`] cells.
    #[inline]
    fn search(&self, q: &[f32; 3], max_d2: f32, best: &mut (u32, f32)) -> bool {
        // Any point whose f32 squared distance is at most best.1 differs from q by at most
        // √best.1 (1 + 2⁻²³) per axis; 1e-5 relative and 10 µm absolute cover the rounding
        // of the subtractions below for coordinates up to kilometres.
        let r = best.1.sqrt() * (1.0 + 1e-5) + 1e-5;
        let lo = [
            self.coord(q[0] - r, 0),
            self.coord(q[1] - r, 1),
            self.coord(q[2] - r, 2),
        ];
        let hi = [
            self.coord(q[0] + r, 0),
            self.coord(q[1] + r, 1),
            self.coord(q[2] + r, 2),
        ];
        if (hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1) > GRID_MAX_SCAN {
            return false;
        }
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                let row = (z * self.dims[1] + y) * self.dims[0];
                let (a, b) = (self.start[row + lo[0]], self.start[row + hi[0] + 1]);
                for &(p, j) in &self.pts[a as usize..b as usize] {
                    consider(&p, j, q, max_d2, best);
                }
            }
        }
        true
    }
}

/// Deepest stack the search needs: the implicit tree over at most 2³² points is at most
/// 32 levels deep, and each level leaves at most one deferred node.
const STACK: usize = 40;

impl CpuTree {
    fn new(pts: &[[f32; 3]]) -> Self {
        let tree = KdTree::new(pts, KD_LEAF);
        let ord = tree.ordered();
        let grid = Grid::new(pts);
        Self { tree, ord, grid }
    }

    /// The nearest point to `q` within `max_d2` under the (squared distance, index) order,
    /// starting from the candidate `best` (a real point and its exact distance, or
    /// [`NO_MATCH`]). Nodes are skipped only when a lower bound of every distance in them
    /// (computed in the same f32 arithmetic, so rounding keeps it a bound) exceeds the best
    /// distance so far: ties stay visible, and the answer does not depend on `best`.
    fn search(&self, q: &[f32; 3], max_d2: f32, mut best: (u32, f32)) -> (u32, f32) {
        let t = &self.tree;
        let mut stack = [(0u32, 0u32, 0.0f32); STACK];
        stack[0] = (0, self.ord.len() as u32, 0.0);
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (lo, hi, lb) = stack[top];
            let (lo, hi) = (lo as usize, hi as usize);
            let bound = best.1.min(max_d2);
            if lb > bound {
                continue;
            }
            if hi - lo <= t.leaf {
                for &(p, j) in &self.ord[lo..hi] {
                    consider(&p, j, q, max_d2, &mut best);
                }
                continue;
            }
            let mid = (lo + hi) / 2;
            let [mn, mx] = t.bbox[mid];
            let mut box_d2 = 0.0f32;
            for k in 0..3 {
                let d = (mn[k] - q[k]).max(q[k] - mx[k]).max(0.0);
                box_d2 += d * d;
            }
            if box_d2 > bound {
                continue;
            }
            let (p, j) = self.ord[mid];
            consider(&p, j, q, max_d2, &mut best);
            let a = t.axis[mid] as usize;
            let diff = q[a] - p[a];
            let (near, far) = if diff < 0.0 {
                ((lo, mid), (mid + 1, hi))
            } else {
                ((mid + 1, hi), (lo, mid))
            };
            // The far side first on the stack, so the near side is searched first; the far
            // side's bound is its distance to the splitting plane.
            stack[top] = (far.0 as u32, far.1 as u32, diff * diff);
            stack[top + 1] = (near.0 as u32, near.1 as u32, box_d2);
            top += 2;
        }
        best
    }
}

/// Keep (j, ‖p − q‖²) in `best` if it lies within `max_d2` and comes first under the
/// (squared distance, index) order.
#[inline]
fn consider(p: &[f32; 3], j: u32, q: &[f32; 3], max_d2: f32, best: &mut (u32, f32)) {
    let d2 = dist2(p, q);
    // `d2 <= best.1` first: the test that almost always fails once a near match is known.
    if d2 <= best.1 && d2 <= max_d2 && (d2 < best.1 || j < best.0) {
        *best = (j, d2);
    }
}

/// A search structure built over one reference cloud, which keeps the points it was built on.
trait OverPoints: Send + Sync + 'static {
    fn points(&self) -> &[[f32; 3]];
}

impl OverPoints for CpuTree {
    fn points(&self) -> &[[f32; 3]] {
        &self.tree.pts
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
        if c.get(&key).is_some_and(|t| t.points() == reference) {
            c.remove(&key);
        }
    }
}

/// Drop the search structures (CPU tree, GPU layout) cached over exactly `reference`: a
/// caller done with a cloud (ICP at the end of its registrations) frees them at once.
pub fn forget(reference: &[[f32; 3]]) {
    forget_in(&TREES, reference);
    forget_in(&LAYOUTS, reference);
}

static TREES: Cache<CpuTree> = Cache::new();
static LAYOUTS: Cache<KdGpuLayout> = Cache::new();

fn clear<T>(cache: &Cache<T>) {
    if let Some(Ok(mut c)) = cache.get().map(|m| m.lock()) {
        c.clear();
    }
}

fn cached_tree(reference: &[[f32; 3]]) -> std::sync::Arc<CpuTree> {
    cached(&TREES, reference, CpuTree::new)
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
/// `hint` is empty or holds, per query, a reference index to start from (e.g. the previous
/// ICP iteration's match; [`NO_MATCH`]'s index or any index out of range for none): a near
/// hint only tightens the search, the answer is the same for every hint.
pub fn nearest_neighbours_kd(
    query: &[[f32; 3]],
    reference: &[[f32; 3]],
    max_d2: f32,
    hint: &[u32],
) -> Vec<(u32, f32)> {
    if reference.is_empty() {
        return vec![NO_MATCH; query.len()];
    }
    let tree = cached_tree(reference);
    query
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let mut best = NO_MATCH;
            if let Some(p) = hint.get(i).and_then(|&j| reference.get(j as usize)) {
                consider(p, hint[i], q, max_d2, &mut best);
                if best.0 != NO_MATCH.0 && tree.grid.search(q, max_d2, &mut best) {
                    return best;
                }
            }
            tree.search(q, max_d2, best)
        })
        .collect()
}

/// Empty the caches of search structures (CPU trees and GPU layouts), e.g. so that a
/// benchmark times their construction.
pub fn clear_caches() {
    clear(&TREES);
    clear(&LAYOUTS);
}
