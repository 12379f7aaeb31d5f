//! The CPU's exact nearest-neighbour search, block against block: the reference cloud is cut
//! by k-d splits into leaves of [`LANES`] points (eight leaves to a group), the queries into
//! k-d blocks of [`QLANES`] (two halves of eight lanes), and a leaf is scanned for a half of
//! a block — every query of the half against every point, one query per SIMD lane — unless
//! a lower bound of all its distances to each query exceeds what that query already has.
//! The candidate leaves of a block (those within its bound of its box) can be kept from one
//! search to the next ([`Kept`]). Points are world frame (m), distances squared (m²).
//! Reference clouds have fewer than 2³¹ − 1 points (indices are signed lanes here;
//! [`super::nearest_neighbours_kd`] sends larger ones to the definition).
//!
//! Exactness: a scanned pair's distance is [`super::dist2`]'s f32 arithmetic, the tie rule
//! is the definition's (lowest index), and a leaf is left out only when a box-to-box or
//! point-to-box bound, computed in the same f32 operations in the same order, exceeds the
//! bound it is tested against: rounding is monotone, so the computed bound never exceeds a
//! computed distance.

// Lane loops index several arrays by the same lane: written as index loops so that they
// vectorise.
#![allow(clippy::needless_range_loop)]

use super::NO_MATCH;

/// Points per leaf.
pub(super) const LANES: usize = 8;
/// Queries per block (the SIMD lanes of the scan: two vectors of eight).
const QLANES: usize = HALF * HALVES;
/// Halves per query block (two: [`Blocks::scan_block`] names a half by one bit).
const HALVES: usize = 2;

/// A leaf: its points by axis, with their indices; unused slots hold NaN, which never
/// matches.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
struct Leaf {
    c: [[f32; LANES]; 3],
    /// Indices ([`NONE`] in unused slots).
    j: [i32; LANES],
}

/// No point: above every index (indices are below 2³¹ − 1; signed, for SIMD compares).
const NONE: i32 = i32::MAX;

/// Eight boxes by axis (least and greatest coordinate); unused slots are empty (least +∞,
/// greatest −∞: never within reach).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
struct Box8 {
    lo: [[f32; 8]; 3],
    hi: [[f32; 8]; 3],
}

impl Box8 {
    const EMPTY: Self = Self {
        lo: [[f32::INFINITY; 8]; 3],
        hi: [[f32::NEG_INFINITY; 8]; 3],
    };

    /// For each box, a lower bound of the squared distance between any point of it and any
    /// point of the box (`qlo`, `qhi`), in the scan's arithmetic.
    #[inline(always)]
    fn lbs(&self, qlo: &[f32; 3], qhi: &[f32; 3]) -> [f32; 8] {
        let mut s = [[0.0f32; 8]; 3];
        for k in 0..3 {
            for i in 0..8 {
                s[k][i] = gap2(self.lo[k][i], self.hi[k][i], qlo[k], qhi[k]);
            }
        }
        std::array::from_fn(|i| s[0][i] + s[1][i] + s[2][i])
    }
}

/// Boxes, eight to a [`Box8`]: box r is slot r % 8 of `0[r / 8]`.
#[derive(Debug)]
struct Boxes(Vec<Box8>);

impl Boxes {
    fn new(n: usize) -> Self {
        Self(vec![Box8::EMPTY; n.div_ceil(8)])
    }

    fn grow(&mut self, r: usize, lo: [f32; 3], hi: [f32; 3]) {
        let b = &mut self.0[r / 8];
        for k in 0..3 {
            b.lo[k][r % 8] = b.lo[k][r % 8].min(lo[k]);
            b.hi[k][r % 8] = b.hi[k][r % 8].max(hi[k]);
        }
    }

    #[inline(always)]
    fn get(&self, r: usize) -> ([f32; 3], [f32; 3]) {
        let (b, i) = (&self.0[r / 8], r % 8);
        (
            [b.lo[0][i], b.lo[1][i], b.lo[2][i]],
            [b.hi[0][i], b.hi[1][i], b.hi[2][i]],
        )
    }
}

/// The larger of two values (the second where they are unordered): a plain compare that
/// vectorises.
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of two values (the second where they are unordered): a plain compare that
/// vectorises.
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// The arguments of one [`Blocks::search`].
struct Job<'a> {
    query: &'a [[f32; 3]],
    max_d2: f32,
    hint: &'a [u32],
    order: &'a QueryOrder,
    kept: &'a mut [Kept],
}

/// The reference cloud in leaves, with the boxes of its leaves and of groups of leaves.
#[derive(Debug)]
pub(super) struct Blocks {
    /// The points as given (indexed by the hints).
    pub(super) pts: Vec<[f32; 3]>,
    leaves: Vec<Leaf>,
    /// The leaves' boxes: chunk g of them is the group g of eight leaves.
    leaf_boxes: Boxes,
    /// The groups' boxes (each the union of its leaves').
    group_boxes: Boxes,
}

impl Blocks {
    pub(super) fn new(pts: &[[f32; 3]]) -> Self {
        let (idx, runs) = kd_runs(pts, LANES);
        let leaves: Vec<Leaf> = runs
            .iter()
            .map(|r| {
                let mut leaf = Leaf {
                    c: [[f32::NAN; LANES]; 3],
                    j: [NONE; LANES],
                };
                for (s, &j) in idx[r.clone()].iter().enumerate() {
                    for k in 0..3 {
                        leaf.c[k][s] = pts[j as usize][k];
                    }
                    leaf.j[s] = j as i32;
                }
                leaf
            })
            .collect();
        let mut leaf_boxes = Boxes::new(leaves.len());
        let mut group_boxes = Boxes::new(leaves.len().div_ceil(8));
        for (r, leaf) in leaves.iter().enumerate() {
            for s in (0..LANES).filter(|&s| leaf.j[s] != NONE) {
                let p = [leaf.c[0][s], leaf.c[1][s], leaf.c[2][s]];
                leaf_boxes.grow(r, p, p);
            }
            let (lo, hi) = leaf_boxes.get(r);
            group_boxes.grow(r / 8, lo, hi);
        }
        Self {
            pts: pts.to_vec(),
            leaves,
            leaf_boxes,
            group_boxes,
        }
    }

    /// The nearest reference point of every query within `max_d2` (the definition's answer).
    /// `hint` is empty or holds, per query, a reference index to start from (any index out
    /// of range: none); it only tightens the first bound. `order` is the [`QueryOrder`] of
    /// these queries (made from them or from their earlier positions); it only changes which
    /// queries share a block. `kept` is empty or holds, per block of `order`, the candidate
    /// leaves an earlier search kept for it ([`Kept`]); they are used where they still
    /// cover the block, and renewed where not.
    pub(super) fn search(
        &self,
        query: &[[f32; 3]],
        max_d2: f32,
        hint: &[u32],
        order: &QueryOrder,
        kept: &mut [Kept],
    ) -> Vec<(u32, f32)> {
        let mut job = Job {
            query,
            max_d2,
            hint,
            order,
            kept,
        };
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.search_avx2(&mut job) };
        }
        self.search_any::<false>(&mut job)
    }

    /// [`Self::search_any`] compiled for AVX2 (eight f32 lanes per vector), its blocks
    /// gathered with AVX2's gathers.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn search_avx2(&self, job: &mut Job<'_>) -> Vec<(u32, f32)> {
        self.search_any::<true>(job)
    }

    /// The search; with `AVX2` (only where the CPU has it) the blocks are gathered by
    /// [`QueryBlock::gather_avx2`].
    #[inline(always)]
    fn search_any<const AVX2: bool>(&self, job: &mut Job<'_>) -> Vec<(u32, f32)> {
        let (query, max_d2, hint, order) = (job.query, job.max_d2, job.hint, job.order);
        let mut out = vec![NO_MATCH; query.len()];
        debug_assert!(order.fits(query.len()), "a query order of other queries");
        // Candidates of searches without kept lists (room for every leaf and eight more).
        let mut cands = Vec::new();
        let mut work = vec![0u32; 2 * self.leaves.len()];
        for (b, (ids, &used)) in order.blocks.iter().zip(&order.used).enumerate() {
            let mut block = QueryBlock::gather::<AVX2>(job, ids, used as usize, &self.pts);
            let bound = block.bound();
            let cands: &[u32] = match job.kept.get_mut(b) {
                Some(k) if k.covers(&block, bound) => &k.leaves,
                Some(k) => {
                    k.renew(self, &block, bound);
                    &k.leaves
                }
                None => {
                    cands.resize(self.leaves.len() + 8, 0);
                    let n = self.within_reach(&block.lo, &block.hi, bound, &mut cands).0;
                    &cands[..n]
                }
            };
            // Without hints every lane starts at the radius: the nearest leaf first.
            self.scan_block(&mut block, cands, hint.is_empty(), &mut work);
            block.answer(query, ids, &self.pts, max_d2, &mut out);
        }
        out
    }

    /// Into `out` (room for every leaf and eight more), the leaves of the groups within
    /// reach of the box (`lo`, `hi`) whose box-to-box bound is within `bound` (m²): their
    /// count, and the least bound of a leaf left out (+∞ if none; a leaf of a group left
    /// out is bounded by its group's).
    #[inline(always)]
    fn within_reach(
        &self,
        lo: &[f32; 3],
        hi: &[f32; 3],
        bound: f32,
        out: &mut [u32],
    ) -> (usize, f32) {
        let (groups, leaves) = (self.leaf_boxes.0.len(), self.leaves.len());
        let mut n = 0usize;
        let mut beyond = [f32::INFINITY; 8];
        for (c, gb) in self.group_boxes.0.iter().enumerate() {
            let glb = gb.lbs(lo, hi);
            let valid = slots(c * 8, groups);
            let mut gm = within(&glb, bound) & valid;
            least_left_out(&mut beyond, &glb, valid & !gm);
            while gm != 0 {
                let g = c * 8 + gm.trailing_zeros() as usize;
                gm &= gm - 1;
                let llb = self.leaf_boxes.0[g].lbs(lo, hi);
                let valid = slots(g * 8, leaves);
                let lm = within(&llb, bound) & valid;
                least_left_out(&mut beyond, &llb, valid & !lm);
                // Every slot written, the count advanced by the leaves within reach (no
                // branch per leaf).
                for li in 0..8 {
                    out[n] = (g * 8 + li) as u32;
                    n += ((lm >> li) & 1) as usize;
                }
            }
        }
        (
            n,
            beyond
                .iter()
                .fold(f32::INFINITY, |a, &b| if b < a { b } else { a }),
        )
    }

    /// Scan into `block` every leaf of `cands` for the halves of the block with a query
    /// whose own bound reaches it: the candidates must include every leaf whose
    /// box-to-box bound from the block is within the block's bound. With `nearest_first`
    /// (lanes without hints), the candidate nearest the block's box is scanned before the
    /// others are tested. `work` has room for two lists of every leaf.
    #[inline(always)]
    fn scan_block(
        &self,
        block: &mut QueryBlock,
        cands: &[u32],
        nearest_first: bool,
        work: &mut [u32],
    ) {
        // The nearest candidate usually leaves tight bounds for the others.
        let mut first = usize::MAX;
        if nearest_first && !cands.is_empty() {
            let mut best = f32::INFINITY;
            for (i, &r) in cands.iter().enumerate() {
                let (lo, hi) = self.leaf_boxes.get(r as usize);
                let lb = box_lb(&lo, &hi, &block.lo, &block.hi);
                if lb < best || i == 0 {
                    (best, first) = (lb, i);
                }
            }
            let r = cands[first] as usize;
            let halves = block.reaches(&self.leaf_boxes.get(r));
            for h in (0..HALVES).filter(|h| halves & (1 << h) != 0) {
                block.scan_list(h, &self.leaves, &[r as u32]);
            }
        }
        // Which halves each candidate is for, decided first (without a branch per
        // candidate) into a list per half; then each half's scans.
        let (w0, w1) = work.split_at_mut(work.len() / 2);
        let (mut n0, mut n1) = (0usize, 0usize);
        for (i, &r) in cands.iter().enumerate() {
            if i == first {
                continue;
            }
            let halves = block.reaches(&self.leaf_boxes.get(r as usize));
            w0[n0] = r;
            n0 += (halves & 1) as usize;
            w1[n1] = r;
            n1 += (halves >> 1) as usize;
        }
        block.scan_list(0, &self.leaves, &w0[..n0]);
        block.scan_list(1, &self.leaves, &w1[..n1]);
    }
}

/// The squared gap along one axis between the intervals [`lo`, `hi`] and [`qlo`, `qhi`]
/// (zero where they overlap), in the scan's arithmetic: every bound of the search sums
/// three of these, a point being an interval of one value ([`QueryBlock::reaches`] computes
/// the same value for a point by clamping it into [`lo`, `hi`]).
#[inline(always)]
fn gap2(lo: f32, hi: f32, qlo: f32, qhi: f32) -> f32 {
    let d = max(max(lo - qhi, qlo - hi), 0.0);
    d * d
}

/// [`Box8::lbs`] for one box (`lo`, `hi`) against the box (`qlo`, `qhi`).
#[inline(always)]
fn box_lb(lo: &[f32; 3], hi: &[f32; 3], qlo: &[f32; 3], qhi: &[f32; 3]) -> f32 {
    let s: [f32; 3] = std::array::from_fn(|k| gap2(lo[k], hi[k], qlo[k], qhi[k]));
    s[0] + s[1] + s[2]
}

/// The lanes of `lbs` at most `bound`, as bits.
#[inline(always)]
fn within(lbs: &[f32; 8], bound: f32) -> u32 {
    let mut m = 0u32;
    for (i, &lb) in lbs.iter().enumerate() {
        m |= ((lb <= bound) as u32) << i;
    }
    m
}

/// The slots of a [`Box8`] whose first box is number `at` that hold one of `count` boxes,
/// as bits.
#[inline(always)]
fn slots(at: usize, count: usize) -> u32 {
    let k = count.saturating_sub(at).min(8);
    ((1u32 << k) - 1) & 0xff
}

/// The queries in compact blocks of at most [`QLANES`] (k-d cells): each block's query
/// indices, padded with its first.
#[derive(Debug, Clone, Default)]
pub(super) struct QueryOrder {
    blocks: Vec<[u32; QLANES]>,
    /// Queries in each block.
    used: Vec<u8>,
    /// Queries in all.
    n: usize,
}

impl QueryOrder {
    pub(super) fn new(query: &[[f32; 3]]) -> Self {
        let (idx, runs) = kd_runs(query, QLANES);
        let blocks = runs
            .iter()
            .map(|r| {
                let ids = &idx[r.clone()];
                std::array::from_fn(|l| *ids.get(l).unwrap_or(&ids[0]))
            })
            .collect();
        let used = runs.iter().map(|r| r.len() as u8).collect();
        Self {
            blocks,
            used,
            n: query.len(),
        }
    }

    /// Whether this order is one of `n` queries.
    pub(super) fn fits(&self, n: usize) -> bool {
        self.n == n
    }

    /// Its blocks.
    pub(super) fn len(&self) -> usize {
        self.blocks.len()
    }
}

/// The indices of `pts` in k-d order and its runs of at most `unit` (the cells of
/// [`split`]).
fn kd_runs(pts: &[[f32; 3]], unit: usize) -> (Vec<u32>, Vec<std::ops::Range<usize>>) {
    let mut idx: Vec<u32> = (0..pts.len() as u32).collect();
    let mut runs = Vec::with_capacity(pts.len().div_ceil(unit));
    split(pts, &mut idx, unit, 0, &mut runs);
    (idx, runs)
}

/// Cut `idx` (indices into `pts`, starting at position `at` of the whole) into runs of at
/// most `unit`: split on the widest axis at a multiple of `unit`, ties by index.
fn split(
    pts: &[[f32; 3]],
    idx: &mut [u32],
    unit: usize,
    at: usize,
    runs: &mut Vec<std::ops::Range<usize>>,
) {
    if idx.len() <= unit {
        if !idx.is_empty() {
            runs.push(at..at + idx.len());
        }
        return;
    }
    let (_, a) = super::bounds(pts, idx);
    let left = idx.len().div_ceil(2 * unit) * unit;
    // (coordinate by `f32::total_cmp`, index) as one integer, for a fast selection.
    let mut keys: Vec<u64> = idx
        .iter()
        .map(|&j| {
            let bits = pts[j as usize][a].to_bits() as i32;
            let ordered = (bits ^ ((((bits >> 31) as u32) >> 1) as i32)) as u32 ^ 0x8000_0000;
            (ordered as u64) << 32 | j as u64
        })
        .collect();
    keys.select_nth_unstable(left);
    for (i, k) in idx.iter_mut().zip(&keys) {
        *i = *k as u32;
    }
    let (l, r) = idx.split_at_mut(left);
    split(pts, l, unit, at, runs);
    split(pts, r, unit, at + left, runs);
}

/// Lower `least` lane by lane to the bounds `lbs` of the slots `left_out` (bits).
#[inline(always)]
fn least_left_out(least: &mut [f32; 8], lbs: &[f32; 8], left_out: u32) {
    for i in 0..8 {
        let out = (left_out >> i) & 1 != 0;
        least[i] = if out && lbs[i] < least[i] {
            lbs[i]
        } else {
            least[i]
        };
    }
}

/// The candidate leaves of one query block, kept from one search to the next: every leaf
/// whose box-to-box bound from the box (`lo`, `hi`) — the block's box then, widened — is
/// within the block's bound then, and the least such bound of a leaf left out. While the
/// block's box stays inside that box and its bound below that least bound, every leaf
/// left out stays out of its reach (the bound only grows as the box shrinks, in the f32
/// arithmetic too), so the list still holds all it needs.
#[derive(Debug, Clone)]
pub(super) struct Kept {
    lo: [f32; 3],
    hi: [f32; 3],
    beyond: f32,
    leaves: Vec<u32>,
}

/// How far a [`Kept`] box reaches beyond its block's, as a fraction of the block's
/// greatest extent: wider boxes are kept for more searches but hold more leaves (0.05, 0.1
/// and 0.25 measured on the ICP dumps; 0.1 was fastest).
const WIDEN: f32 = 0.1;

impl Default for Kept {
    /// Covers nothing.
    fn default() -> Self {
        Self {
            lo: [f32::INFINITY; 3],
            hi: [f32::NEG_INFINITY; 3],
            beyond: f32::NEG_INFINITY,
            leaves: Vec::new(),
        }
    }
}

impl Kept {
    /// Whether these leaves hold every leaf within `bound` of `block`'s box.
    #[inline(always)]
    fn covers(&self, block: &QueryBlock, bound: f32) -> bool {
        bound < self.beyond
            && (0..3).all(|k| block.lo[k] >= self.lo[k] && block.hi[k] <= self.hi[k])
    }

    /// Keep the leaves for `block` anew, from its box widened by [`WIDEN`] of its greatest
    /// extent on every side.
    #[inline(always)]
    fn renew(&mut self, blocks: &Blocks, block: &QueryBlock, bound: f32) {
        let ext = (0..3).fold(0.0f32, |a, k| max(a, block.hi[k] - block.lo[k]));
        let pad = if ext.is_finite() { WIDEN * ext } else { 0.0 };
        self.lo = block.lo.map(|v| v - pad);
        self.hi = block.hi.map(|v| v + pad);
        self.leaves.resize(blocks.leaves.len() + 8, 0);
        let (n, beyond) = blocks.within_reach(&self.lo, &self.hi, bound, &mut self.leaves);
        self.leaves.truncate(n);
        self.beyond = beyond;
    }
}

/// Lanes per half of a query block (one AVX2 vector).
const HALF: usize = 8;

/// Up to [`QLANES`] queries by half and axis, their box and their best match so far.
/// Lanes beyond the block's queries, and lanes of queries that are not finite (whose
/// distances are never below +∞, so they match nothing), are unused.
struct QueryBlock {
    c: [[[f32; HALF]; 3]; HALVES],
    /// The box of the used lanes' queries.
    lo: [f32; 3],
    hi: [f32; 3],
    /// Whether a lane is used, as a mask.
    used: [[i32; HALF]; HALVES],
    /// Per lane, the squared distance a point must come below to be taken: the best so far
    /// (or, before one, just above the search radius or the hint's distance). Unused lanes
    /// hold −1: below every distance and bound, so they take nothing and ask for no leaf.
    bd: [[f32; HALF]; HALVES],
    /// The point taken ([`NONE`]: none yet).
    bj: [[i32; HALF]; HALVES],
    /// Whether a point came at exactly `bd` (a mask): a possible tie, which the
    /// lowest-index rule settles by the definition's scan.
    tie: [[i32; HALF]; HALVES],
}

impl QueryBlock {
    /// The queries `ids`, of which the first `n` are the block's.
    #[inline(always)]
    fn new(query: &[[f32; 3]], ids: &[u32; QLANES], n: usize) -> Self {
        let mut c = [[[0.0f32; HALF]; 3]; HALVES];
        for l in 0..QLANES {
            let q = query[ids[l] as usize];
            for k in 0..3 {
                c[l / HALF][k][l % HALF] = q[k];
            }
        }
        let mut used = [[0i32; HALF]; HALVES];
        let mut lo = [[f32::INFINITY; HALF]; 3];
        let mut hi = [[f32::NEG_INFINITY; HALF]; 3];
        for h in 0..HALVES {
            for m in 0..HALF {
                let finite = (0..3).all(|k| c[h][k][m].abs() < f32::INFINITY);
                let ok = h * HALF + m < n && finite;
                used[h][m] = -(ok as i32);
                for k in 0..3 {
                    let x = c[h][k][m];
                    lo[k][m] = if ok && x < lo[k][m] { x } else { lo[k][m] };
                    hi[k][m] = if ok && x > hi[k][m] { x } else { hi[k][m] };
                }
            }
        }
        Self::of_lanes(c, used, lo, hi)
    }

    /// A block of the queries `c` (by half and axis), its lanes `used`, and, per axis and
    /// lane, the least and greatest coordinate of the used queries of that lane in either
    /// half (+∞ and −∞ where none); no lane started (see [`Self::start`]).
    #[inline(always)]
    fn of_lanes(
        c: [[[f32; HALF]; 3]; HALVES],
        used: [[i32; HALF]; HALVES],
        lo: [[f32; HALF]; 3],
        hi: [[f32; HALF]; 3],
    ) -> Self {
        let (lo, hi) = Self::fold_box(&lo, &hi);
        Self {
            c,
            lo,
            hi,
            used,
            ..Self::BLANK
        }
    }

    /// No queries, no lane used or started.
    const BLANK: Self = Self {
        c: [[[0.0; HALF]; 3]; HALVES],
        lo: [f32::INFINITY; 3],
        hi: [f32::NEG_INFINITY; 3],
        used: [[0; HALF]; HALVES],
        bd: [[-1.0; HALF]; HALVES],
        bj: [[NONE; HALF]; HALVES],
        tie: [[0; HALF]; HALVES],
    };

    /// The box (least, greatest coordinate per axis) from its lanes' (see
    /// [`Self::of_lanes`]).
    #[inline(always)]
    fn fold_box(lo: &[[f32; HALF]; 3], hi: &[[f32; HALF]; 3]) -> ([f32; 3], [f32; 3]) {
        (
            lo.map(|v| v.iter().fold(f32::INFINITY, |a, &x| min(x, a))),
            hi.map(|v| v.iter().fold(f32::NEG_INFINITY, |a, &x| max(x, a))),
        )
    }

    /// The block of the queries `ids` of `job` (the first `n` its own) against the
    /// reference points `pts`: [`Self::new`], then [`Self::start`]; with `AVX2` (only where
    /// the CPU has it) by [`Self::gather_avx2`], which gives the same block.
    #[inline(always)]
    fn gather<const AVX2: bool>(
        job: &Job<'_>,
        ids: &[u32; QLANES],
        n: usize,
        pts: &[[f32; 3]],
    ) -> Self {
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: `AVX2` is set only where the CPU has AVX2 (by the search compiled for
            // it, which runs only there).
            if let Some(b) = unsafe { Self::gather_avx2(job, ids, n, pts) } {
                return b;
            }
        }
        let mut block = Self::new(job.query, ids, n);
        block.start(pts, job.hint, ids, job.max_d2);
        block
    }

    /// [`Self::gather`] with AVX2's gathers: the same loads, the same arithmetic (so the
    /// same bits), without a scalar pass per lane. `None` (the caller then builds the
    /// block lane by lane) where an index is out of range or beyond the gathers' signed
    /// offsets.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn gather_avx2(
        job: &Job<'_>,
        ids: &[u32; QLANES],
        n: usize,
        pts: &[[f32; 3]],
    ) -> Option<Self> {
        use std::arch::x86_64::*;
        let (query, hint, max_d2) = (job.query, job.hint, job.max_d2);
        // Offsets are signed 32-bit floats: three per point.
        let limit = (i32::MAX / 3) as usize;
        if query.len() > limit
            || pts.len() > limit
            || !(hint.is_empty() || hint.len() >= query.len())
        {
            return None;
        }
        let len = _mm256_set1_epi32(query.len() as i32);
        let id: [__m256i; HALVES] =
            std::array::from_fn(|h| _mm256_loadu_si256(ids[h * HALF..].as_ptr().cast()));
        for v in &id {
            // 0 ≤ id < len, as signed (an id of 2^31 or more is negative).
            let inside = _mm256_andnot_si256(
                _mm256_cmpgt_epi32(_mm256_setzero_si256(), *v),
                _mm256_cmpgt_epi32(len, *v),
            );
            if _mm256_movemask_ps(_mm256_castsi256_ps(inside)) != 0xff {
                return None;
            }
        }
        let three = |v: __m256i| _mm256_add_epi32(_mm256_add_epi32(v, v), v);
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX));
        let inf = _mm256_set1_ps(f32::INFINITY);
        let nv = _mm256_set1_epi32(n.min(QLANES) as i32);
        let mut block = Self::BLANK;
        let (mut lo, mut hi) = ([inf; 3], [_mm256_set1_ps(f32::NEG_INFINITY); 3]);
        let qbase = query.as_ptr().cast::<f32>();
        let pbase = pts.as_ptr().cast::<f32>();
        let plen = _mm256_set1_epi32(pts.len() as i32);
        let radius = _mm256_set1_ps(max_d2);
        for h in 0..HALVES {
            let off = three(id[h]);
            // SAFETY: every id is below query.len() (checked above), so each offset
            // (3 · id + k, k < 3, below 2^31) reads inside `query`.
            let c: [__m256; 3] = [
                _mm256_i32gather_ps::<4>(qbase, off),
                _mm256_i32gather_ps::<4>(qbase.add(1), off),
                _mm256_i32gather_ps::<4>(qbase.add(2), off),
            ];
            let mut ok = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
                nv,
                _mm256_add_epi32(lane, _mm256_set1_epi32((h * HALF) as i32)),
            ));
            for v in &c {
                ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(*v, abs), inf));
            }
            for k in 0..3 {
                lo[k] = _mm256_min_ps(_mm256_blendv_ps(inf, c[k], ok), lo[k]);
                hi[k] = _mm256_max_ps(
                    _mm256_blendv_ps(_mm256_set1_ps(f32::NEG_INFINITY), c[k], ok),
                    hi[k],
                );
                _mm256_storeu_ps(block.c[h][k].as_mut_ptr(), c[k]);
            }
            _mm256_storeu_ps(block.used[h].as_mut_ptr().cast(), ok);
            // The hinted points (NaN where none: its distance never lowers the radius).
            let nan = _mm256_set1_ps(f32::NAN);
            let p: [__m256; 3] = if hint.is_empty() || pts.is_empty() {
                // No hint, or no point one could name (and no allocation to offset into).
                [nan; 3]
            } else {
                // SAFETY: hint.len() ≥ query.len() > every id (checked above).
                let j = _mm256_i32gather_epi32::<4>(hint.as_ptr().cast(), id[h]);
                // 0 ≤ j < pts.len() (as signed: indices of 2^31 and more are negative).
                let valid = _mm256_castsi256_ps(_mm256_andnot_si256(
                    _mm256_cmpgt_epi32(_mm256_setzero_si256(), j),
                    _mm256_cmpgt_epi32(plen, j),
                ));
                let off = three(j);
                // SAFETY: pts is not empty; only the lanes of `valid` are read:
                // 3 · j + k < 3 · pts.len().
                std::array::from_fn(|k| {
                    _mm256_mask_i32gather_ps::<4>(nan, pbase.add(k), off, valid)
                })
            };
            // `super::dist2`'s arithmetic, as `start`.
            let d: [__m256; 3] = std::array::from_fn(|k| _mm256_sub_ps(p[k], c[k]));
            let d2 = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(d[0], d[0]), _mm256_mul_ps(d[1], d[1])),
                _mm256_mul_ps(d[2], d[2]),
            );
            let d = _mm256_blendv_ps(radius, d2, _mm256_cmp_ps::<_CMP_LT_OQ>(d2, radius));
            let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(d, inf);
            let up = _mm256_castsi256_ps(_mm256_sub_epi32(
                _mm256_castps_si256(d),
                _mm256_castps_si256(finite),
            ));
            let bd = _mm256_blendv_ps(_mm256_set1_ps(-1.0), up, ok);
            _mm256_storeu_ps(block.bd[h].as_mut_ptr(), bd);
        }
        let (mut l, mut u) = ([[0.0; HALF]; 3], [[0.0; HALF]; 3]);
        for k in 0..3 {
            _mm256_storeu_ps(l[k].as_mut_ptr(), lo[k]);
            _mm256_storeu_ps(u[k].as_mut_ptr(), hi[k]);
        }
        (block.lo, block.hi) = Self::fold_box(&l, &u);
        Some(block)
    }

    /// Start each used lane just above the search radius, or just above its hint's
    /// distance where the hint names a point within it (that point is then taken when its
    /// leaf is scanned, unless a nearer one was). `max_d2` is at least zero (not NaN).
    #[inline(always)]
    fn start(&mut self, pts: &[[f32; 3]], hint: &[u32], ids: &[u32; QLANES], max_d2: f32) {
        // The hinted points by half and axis; NaN where there is none, whose distance never
        // lowers the radius.
        let mut p = [[[f32::NAN; HALF]; 3]; HALVES];
        for l in 0..QLANES {
            let j = hint.get(ids[l] as usize).copied().unwrap_or(NO_MATCH.0);
            if let Some(q) = pts.get(j as usize) {
                for k in 0..3 {
                    p[l / HALF][k][l % HALF] = q[k];
                }
            }
        }
        for h in 0..HALVES {
            for m in 0..HALF {
                let c = &self.c[h];
                // `super::dist2`'s arithmetic.
                let (dx, dy, dz) = (
                    p[h][0][m] - c[0][m],
                    p[h][1][m] - c[1][m],
                    p[h][2][m] - c[2][m],
                );
                let d2 = dx * dx + dy * dy + dz * dz;
                let d = if d2 < max_d2 { d2 } else { max_d2 };
                // Just above `d` (≥ 0; +∞ stays).
                let up = f32::from_bits(d.to_bits() + (d < f32::INFINITY) as u32);
                self.bd[h][m] = if self.used[h][m] != 0 { up } else { -1.0 };
            }
        }
    }

    /// Write the answers of the block's queries (`ids`, as in [`Self::new`]) into `out`.
    #[inline(always)]
    fn answer(
        &self,
        query: &[[f32; 3]],
        ids: &[u32; QLANES],
        pts: &[[f32; 3]],
        max_d2: f32,
        out: &mut [(u32, f32)],
    ) {
        // Each lane's answer, computed for every lane; lanes without a match (unused ones
        // too) answer NO_MATCH.
        let mut ans = [[NO_MATCH; HALF]; HALVES];
        let mut any_tie = 0;
        for h in 0..HALVES {
            for m in 0..HALF {
                let none = self.bj[h][m] == NONE;
                ans[h][m] = (
                    if none {
                        NO_MATCH.0
                    } else {
                        self.bj[h][m] as u32
                    },
                    if none { NO_MATCH.1 } else { self.bd[h][m] },
                );
                any_tie |= self.tie[h][m] & self.used[h][m];
            }
        }
        // Written last lane first: the padding lanes repeat the first lane's query, whose
        // own answer is so written last; a lane not used answers NO_MATCH, its query's
        // answer.
        for l in (0..QLANES).rev() {
            out[ids[l] as usize] = ans[l / HALF][l % HALF];
        }
        if any_tie != 0 {
            for l in 0..QLANES {
                let (h, m) = (l / HALF, l % HALF);
                if self.used[h][m] != 0 && self.tie[h][m] != 0 {
                    let i = ids[l] as usize;
                    out[i] =
                        super::nearest_neighbours_ref(std::slice::from_ref(&query[i]), pts, max_d2)
                            [0];
                }
            }
        }
    }

    /// The halves (bit 0, bit 1) with a query whose own bound reaches the box (`lo`, `hi`).
    #[inline(always)]
    fn reaches(&self, (lo, hi): &([f32; 3], [f32; 3])) -> u32 {
        let mut halves = 0;
        for h in 0..HALVES {
            let mut s = [[0.0f32; HALF]; 3];
            for k in 0..3 {
                for l in 0..HALF {
                    // `gap2(lo, hi, q, q)`: the same value, as the gap to q clamped into
                    // [lo, hi] (one operation fewer).
                    let q = self.c[h][k][l];
                    let d = q - min(max(q, lo[k]), hi[k]);
                    s[k][l] = d * d;
                }
            }
            let mut any = false;
            for l in 0..HALF {
                let lb = s[0][l] + s[1][l] + s[2][l];
                any |= lb <= self.bd[h][l];
            }
            halves |= (any as u32) << h;
        }
        halves
    }

    /// No lane can take, or tie with, a point farther than this (m²).
    #[inline]
    fn bound(&self) -> f32 {
        let mut b = [0.0f32; HALF];
        for h in 0..HALVES {
            for l in 0..HALF {
                b[l] = max(b[l], self.bd[h][l]);
            }
        }
        b.iter().fold(0.0f32, |a, &x| max(a, x))
    }

    /// Every query of half `h` against every point of the leaves `list` of `leaves`.
    #[inline(always)]
    fn scan_list(&mut self, h: usize, leaves: &[Leaf], list: &[u32]) {
        let [qx, qy, qz] = self.c[h];
        let mut bd = self.bd[h];
        let mut bj = self.bj[h];
        let mut tie = self.tie[h];
        for &r in list {
            let leaf = &leaves[r as usize];
            for s in 0..LANES {
                let (px, py, pz, j) = (leaf.c[0][s], leaf.c[1][s], leaf.c[2][s], leaf.j[s]);
                for l in 0..HALF {
                    let (dx, dy, dz) = (px - qx[l], py - qy[l], pz - qz[l]);
                    let d = dx * dx + dy * dy + dz * dz;
                    let lt = d < bd[l];
                    // `d == bd[l]`, compared as bits (an integer compare, which runs beside
                    // the float ones): the same, as `bd` is never NaN and `d` never −0.
                    tie[l] |= -((d.to_bits() == bd[l].to_bits()) as i32);
                    bd[l] = if lt { d } else { bd[l] };
                    bj[l] = if lt { j } else { bj[l] };
                }
            }
        }
        self.bd[h] = bd;
        self.bj[h] = bj;
        self.tie[h] = tie;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The portable build of the search (what a CPU without AVX2 runs; `search` takes the
    /// AVX2 build where it can) against the definition, with hints and kept candidates
    /// carried over moving queries.
    #[test]
    fn the_portable_search_gives_the_definitions_answer() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut unit = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for trial in 0..20 {
            // Coarse quanta in odd trials make ties common.
            let quantum = if trial % 2 == 1 { 300.0 } else { 1e6 };
            let mut pt = || -> [f32; 3] {
                std::array::from_fn(|_| (unit() * 0.04 * quantum).round() / quantum)
            };
            let reference: Vec<[f32; 3]> = (0..50 + 37 * trial).map(|_| pt()).collect();
            let mut query: Vec<[f32; 3]> = (0..20 + 29 * trial).map(|_| pt()).collect();
            let blocks = Blocks::new(&reference);
            let order = QueryOrder::new(&query);
            let mut kept = vec![Kept::default(); order.len()];
            let max_d2 = [1e-4f32, 9e-4, f32::INFINITY][trial % 3];
            // Exact hints first, so that the first kept lists are made for tight bounds.
            let mut hint: Vec<u32> =
                super::super::nearest_neighbours_ref(&query, &reference, max_d2)
                    .iter()
                    .map(|m| m.0)
                    .collect();
            for step in 0..5 {
                let want = super::super::nearest_neighbours_ref(&query, &reference, max_d2);
                let mut job = Job {
                    query: &query,
                    max_d2,
                    hint: &hint,
                    order: &order,
                    kept: &mut kept,
                };
                let got = blocks.search_any::<false>(&mut job);
                assert_eq!(got, want, "trial {trial}, step {step}");
                let mut none = Job {
                    query: &query,
                    max_d2,
                    hint: &[],
                    order: &order,
                    kept: &mut [],
                };
                assert_eq!(
                    blocks.search_any::<false>(&mut none),
                    want,
                    "trial {trial}, no state"
                );
                hint = got.iter().map(|m| m.0).collect();
                if step == 0 {
                    // Other queries' matches: loose starting bounds, beyond what the kept
                    // lists were made for, while the blocks stay where they were.
                    hint.rotate_left(1);
                }
                let jump = [0.0f32, 2e-3, 1e-5, 1e-4][step % 4];
                for q in query.iter_mut() {
                    for v in q.iter_mut() {
                        *v += jump * unit();
                    }
                }
            }
        }
    }

    /// The AVX2 gather of a block ([`QueryBlock::gather_avx2`], called itself, so that a
    /// fallback to the portable build cannot pass for it) makes the same block, bit for bit,
    /// as the portable one: partial blocks, queries that are not finite, hints absent, out
    /// of range or no match, an empty reference cloud, radii from zero to +∞.
    #[test]
    fn the_avx2_gather_makes_the_portable_block() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            let bits = |b: &QueryBlock| -> Vec<u32> {
                let f = b.c.iter().flatten().flatten().chain(&b.lo).chain(&b.hi);
                let f = f.chain(b.bd.iter().flatten()).map(|v| v.to_bits());
                let i = b.used.iter().chain(&b.bj).chain(&b.tie).flatten();
                f.chain(i.map(|&v| v as u32)).collect()
            };
            let pts: Vec<[f32; 3]> = (0..40)
                .map(|i| {
                    [
                        i as f32 * 0.01,
                        (i % 7) as f32 * -0.02,
                        0.5 / (1 + i) as f32,
                    ]
                })
                .collect();
            let mut query = pts.clone();
            query[3] = [f32::NAN, 0.0, 0.0];
            query[5] = [0.0, f32::INFINITY, 0.0];
            let hints: [Vec<u32>; 4] = [
                vec![],
                (0..40).map(|i| (i * 7) % 40).collect(),
                (0..40)
                    .map(|i| [u32::MAX, 39, 40, 1 << 31][i as usize % 4])
                    .collect(),
                vec![1, 2, 3],
            ];
            for n in [1usize, 7, 8, 9, 16] {
                let ids: [u32; QLANES] =
                    std::array::from_fn(|l| if l < n { (l * 2 + 1) as u32 } else { 1 });
                // The reference points, and none (hints then name nothing).
                for pts in [&pts[..], &[]] {
                    for hint in &hints {
                        for max_d2 in [0.0f32, 1e-4, 0.02, f32::INFINITY] {
                            let order = QueryOrder::default();
                            let job = Job {
                                query: &query,
                                max_d2,
                                hint,
                                order: &order,
                                kept: &mut [],
                            };
                            let what = format!("n {n}, {} points, hint {hint:?}", pts.len());
                            let a = QueryBlock::gather::<false>(&job, &ids, n, pts);
                            // SAFETY: the CPU has AVX2 (checked above).
                            match unsafe { QueryBlock::gather_avx2(&job, &ids, n, pts) } {
                                Some(b) => {
                                    assert_eq!(bits(&a), bits(&b), "{what}, radius {max_d2}")
                                }
                                // Only a hint list shorter than the queries is left to the
                                // lane-by-lane build.
                                None => assert!(hint.len() == 3, "{what}: no AVX2 block"),
                            }
                        }
                    }
                }
            }
            return;
        }
        println!("skipped: this CPU has no AVX2");
    }

    /// A block of 16 queries on a segment (x in [0, 1]: its kept box is widened by 0.1),
    /// each with a reference point 1 below it (A, its match) and 1.15 above (B); the k-d cut
    /// puts A and B in leaves of their own. A kept list made there holds A's leaves only.
    /// Moving the queries 0.09 up (inside the kept box) makes B nearest, with starting
    /// bounds beyond what the list was made for; moving them 0.2 up (outside the box) with
    /// tight starting bounds does too. Either must renew the list.
    #[test]
    fn kept_lists_are_renewed_where_they_may_miss_a_leaf() {
        let xs: Vec<f32> = (0..16).map(|i| i as f32 / 15.0).collect();
        let reference: Vec<[f32; 3]> = xs
            .iter()
            .map(|&x| [x, -1.0, 0.0])
            .chain(xs.iter().map(|&x| [x, 1.15, 0.0]))
            .collect();
        let blocks = Blocks::new(&reference);
        let at = |y: f32| -> Vec<[f32; 3]> { xs.iter().map(|&x| [x, y, 0.0]).collect() };
        let b_side: Vec<u32> = (16..32).collect();
        for (dy, hint_after) in [(0.09f32, None), (0.2, Some(&b_side))] {
            let query = at(0.0);
            let order = QueryOrder::new(&query);
            assert_eq!(order.len(), 1);
            let mut kept = vec![Kept::default(); 1];
            let a_side: Vec<u32> = (0..16).collect();
            let search = |q: &[[f32; 3]], hint: &[u32], kept: &mut [Kept]| {
                let mut job = Job {
                    query: q,
                    max_d2: f32::INFINITY,
                    hint,
                    order: &order,
                    kept,
                };
                blocks.search_any::<false>(&mut job)
            };
            let first = search(&query, &a_side, &mut kept);
            assert!(first.iter().map(|m| m.0).eq(0..16), "A is nearest at first");
            let moved = at(dy);
            let hint = hint_after.unwrap_or(&a_side);
            let got = search(&moved, hint, &mut kept);
            let want = super::super::nearest_neighbours_ref(&moved, &reference, f32::INFINITY);
            assert!(
                want.iter().map(|m| m.0).eq(16..32),
                "B is nearest after {dy}"
            );
            assert_eq!(got, want, "moved {dy}");
        }
    }
}
