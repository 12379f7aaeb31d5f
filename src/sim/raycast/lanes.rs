//! [`trace_pixel`](super::trace_pixel) for [`LANES`] neighbouring pixels of a row at once:
//! the same single-precision operations in the same order per pixel, the box slab test
//! written as straight-line loops over the lanes with selects instead of early returns, so
//! that the compiler runs the lanes in SIMD registers (compiled for AVX2 where the processor
//! has it). Every lane's result is bit for bit the scalar one: nothing is fused or reordered.
//! The parity suite holds the CPU backend, which renders through here, to the reference
//! backend's plain [`render`](super::render).

use super::{hit, kind, CameraPod, FrameTerms, Label, Prim, Scene};
/// Pixels traced at once: as many as the noise draws taken at once.
pub use crate::sim::rng::LANES;

/// Per lane, the ray parameter of the first hit of the ray `o + t·d[k]` (t > 0) with box `p`,
/// or −1: [`super::hit_box_from`] of each lane, given the origin's slab terms `slabs`. Where
/// the scalar test returns −1 early (a ray parallel to a slab, outside it) the lane's far
/// bound is set to −1 instead, which no later slab raises and the final test turns into −1.
#[inline(always)]
fn hit_box_lanes(slabs: &[[f32; 3]; 3], d: &[[f32; LANES]; 3], p: &Prim) -> [f32; LANES] {
    let axes = [p.axis_x, p.axis_y, p.axis_z];
    let mut t0 = [f32::MIN; LANES];
    let mut t1 = [f32::MAX; LANES];
    for ((axis, &h), &[oo, lo, hi]) in axes.iter().zip(&p.half).zip(slabs) {
        let parallel_far = if oo < -h || oo > h { -1.0 } else { f32::MAX };
        for k in 0..LANES {
            let dd = d[0][k] * axis[0] + d[1][k] * axis[1] + d[2][k] * axis[2];
            let a = lo / dd;
            let b = hi / dd;
            // Two selects on one comparison, as the scalar test's pair (a packed min and max).
            let near = if a < b { a } else { b };
            let far = if a < b { b } else { a };
            let n0 = if t0[k] > near { t0[k] } else { near };
            let n1 = if t1[k] < far { t1[k] } else { far };
            let p1 = if t1[k] < parallel_far {
                t1[k]
            } else {
                parallel_far
            };
            let zero = dd == 0.0;
            t0[k] = if zero { t0[k] } else { n0 };
            t1[k] = if zero { p1 } else { n1 };
        }
    }
    let mut t = [0.0f32; LANES];
    for k in 0..LANES {
        let hit = !(t0[k] > t1[k] || t1[k] <= 0.0) && t0[k] > 0.0;
        t[k] = if hit { t0[k] } else { -1.0 };
    }
    t
}

/// [`hit_box_lanes`] in AVX registers, operation for operation: the same IEEE products,
/// sums and quotients (never fused) and, for each select, a comparison with the scalar
/// code's predicate (ordered, so false on NaN as Rust's `<` is) and a blend.
///
/// # Safety
/// The processor must have AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn hit_box_avx(slabs: &[[f32; 3]; 3], d: &[[f32; LANES]; 3], p: &Prim) -> [f32; LANES] {
    use std::arch::x86_64::*;
    let load = |a: &[f32; LANES]| _mm256_loadu_ps(a.as_ptr());
    let (d0, d1, d2) = (load(&d[0]), load(&d[1]), load(&d[2]));
    // blend(x, y, m): y where m, else x.
    let blend = |x, y, m| _mm256_blendv_ps(x, y, m);
    let mut t0 = _mm256_set1_ps(f32::MIN);
    let mut t1 = _mm256_set1_ps(f32::MAX);
    let axes = [p.axis_x, p.axis_y, p.axis_z];
    for ((axis, &h), &[oo, lo, hi]) in axes.iter().zip(&p.half).zip(slabs) {
        let parallel_far = _mm256_set1_ps(if oo < -h || oo > h { -1.0 } else { f32::MAX });
        let dd = _mm256_add_ps(
            _mm256_add_ps(
                _mm256_mul_ps(d0, _mm256_set1_ps(axis[0])),
                _mm256_mul_ps(d1, _mm256_set1_ps(axis[1])),
            ),
            _mm256_mul_ps(d2, _mm256_set1_ps(axis[2])),
        );
        let a = _mm256_div_ps(_mm256_set1_ps(lo), dd);
        let b = _mm256_div_ps(_mm256_set1_ps(hi), dd);
        let a_lt_b = _mm256_cmp_ps::<_CMP_LT_OQ>(a, b);
        let near = blend(b, a, a_lt_b);
        let far = blend(a, b, a_lt_b);
        let n0 = blend(near, t0, _mm256_cmp_ps::<_CMP_GT_OQ>(t0, near));
        let n1 = blend(far, t1, _mm256_cmp_ps::<_CMP_LT_OQ>(t1, far));
        let p1 = blend(
            parallel_far,
            t1,
            _mm256_cmp_ps::<_CMP_LT_OQ>(t1, parallel_far),
        );
        let zero = _mm256_cmp_ps::<_CMP_EQ_OQ>(dd, _mm256_setzero_ps());
        t0 = blend(n0, t0, zero);
        t1 = blend(n1, p1, zero);
    }
    let empty = _mm256_or_ps(
        _mm256_cmp_ps::<_CMP_GT_OQ>(t0, t1),
        _mm256_cmp_ps::<_CMP_LE_OQ>(t1, _mm256_setzero_ps()),
    );
    let hit = _mm256_andnot_ps(empty, _mm256_cmp_ps::<_CMP_GT_OQ>(t0, _mm256_setzero_ps()));
    let mut t = [0.0f32; LANES];
    _mm256_storeu_ps(t.as_mut_ptr(), blend(_mm256_set1_ps(-1.0), t0, hit));
    t
}

/// A box test of [`LANES`] rays: [`hit_box_lanes`] or its AVX twin [`hit_box_avx`], chosen
/// once per row (a generic, so that it inlines).
trait BoxLanes: Fn(&[[f32; 3]; 3], &[[f32; LANES]; 3], &Prim) -> [f32; LANES] {}
impl<F: Fn(&[[f32; 3]; 3], &[[f32; LANES]; 3], &Prim) -> [f32; LANES]> BoxLanes for F {}

/// Depth (m; 0 = no valid surface) and label of pixels (r, c + k) for k < [`LANES`]: per
/// lane the nearest of the scene's hits within [near, far], each primitive tested only where
/// its rectangle in `terms` holds the pixel. Columns past the region are traced like any
/// other (their rays are well defined) and left to the caller to drop.
#[inline(always)]
fn trace_lanes(
    hit_box: &impl BoxLanes,
    cam: &CameraPod,
    scene: &Scene,
    terms: &FrameTerms,
    r: u32,
    c: u32,
) -> ([f32; LANES], [u8; LANES]) {
    let v = (r as f32 - cam.cy) / cam.fy;
    let mut d = [[0.0f32; LANES]; 3];
    for k in 0..LANES {
        let u = ((c + k as u32) as f32 - cam.cx) / cam.fx;
        for (j, dj) in d.iter_mut().enumerate() {
            dj[k] = cam.axis_x[j] * u + cam.axis_y[j] * v + cam.axis_z[j];
        }
    }
    let o = cam.origin();
    let mut best = [f32::MAX; LANES];
    let mut label = [Label::Background as u32; LANES];
    for (i, p) in scene.prims().iter().enumerate() {
        let rect = terms.rects[i];
        if r < rect.r0 || r >= rect.r1 || c + LANES as u32 <= rect.c0 || c >= rect.c1 {
            continue;
        }
        let inside: [bool; LANES] =
            std::array::from_fn(|k| (rect.c0..rect.c1).contains(&(c + k as u32)));
        let t = if p.kind == kind::BOX {
            hit_box(&terms.slabs[i], &d, p)
        } else {
            // Capsules and cylinders one lane at a time, where their rectangle holds it.
            std::array::from_fn(|k| {
                if inside[k] {
                    hit(o, [d[0][k], d[1][k], d[2][k]], p)
                } else {
                    -1.0
                }
            })
        };
        for k in 0..LANES {
            let nearer = inside[k] && t[k] > 0.0 && t[k] < best[k];
            best[k] = if nearer { t[k] } else { best[k] };
            label[k] = if nearer { p.label } else { label[k] };
        }
    }
    let mut depth = [0.0f32; LANES];
    let mut out = [Label::Background as u8; LANES];
    for k in 0..LANES {
        if best[k] >= cam.near && best[k] <= cam.far {
            depth[k] = best[k];
            out[k] = label[k] as u8;
        }
    }
    (depth, out)
}

/// What every pixel of a row shares: the camera, the scene and its [`FrameTerms`], the row
/// `r` and first column `c0` (px).
#[derive(Clone, Copy)]
struct Row<'a> {
    cam: &'a CameraPod,
    scene: &'a Scene,
    terms: &'a FrameTerms,
    r: u32,
    c0: u32,
}

/// Trace row `r` (px), columns `c0..c0 + depth.len()`, into `depth` (m) and `label` (of equal
/// length): [`trace_pixel`](super::trace_pixel) of each pixel, bit for bit.
pub fn trace_row(
    cam: &CameraPod,
    scene: &Scene,
    terms: &FrameTerms,
    (r, c0): (u32, u32),
    depth: &mut [f32],
    label: &mut [u8],
) {
    let row = Row {
        cam,
        scene,
        terms,
        r,
        c0,
    };
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked just above.
        unsafe { trace_row_avx2(row, depth, label) };
        return;
    }
    trace_row_any(row, depth, label, hit_box_lanes);
}

/// [`trace_row_any`] compiled for AVX2, its box tests in AVX registers.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn trace_row_avx2(row: Row<'_>, depth: &mut [f32], label: &mut [u8]) {
    // SAFETY (of the closure): this function runs only where the processor has AVX2.
    trace_row_any(row, depth, label, |s, d, p| unsafe { hit_box_avx(s, d, p) });
}

/// [`trace_row`] for any processor.
#[inline(always)]
fn trace_row_any(row: Row<'_>, depth: &mut [f32], label: &mut [u8], hit_box: impl BoxLanes) {
    let Row {
        cam,
        scene,
        terms,
        r,
        c0,
    } = row;
    for (j, (dc, lc)) in depth
        .chunks_mut(LANES)
        .zip(label.chunks_mut(LANES))
        .enumerate()
    {
        let (d, l) = trace_lanes(&hit_box, cam, scene, terms, r, c0 + (j * LANES) as u32);
        dc.copy_from_slice(&d[..dc.len()]);
        lc.copy_from_slice(&l[..lc.len()]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::{frame_terms, hit, prim_rect, trace_pixel};
    use super::*;
    use crate::sim::camera::Roi;

    /// A camera at (0, 0, 1) m looking straight down, whose centre column and row have rays
    /// exactly parallel to the world x and y slabs (u = 0 or v = 0 exactly).
    fn down_camera() -> CameraPod {
        CameraPod {
            axis_x: [1.0, 0.0, 0.0, 0.0],
            axis_y: [0.0, -1.0, 0.0, 0.0],
            axis_z: [0.0, 0.0, -1.0, 0.0],
            pos: [0.0, 0.0, 1.0, 0.0],
            fx: 100.0,
            fy: 100.0,
            cx: 32.0,
            cy: 32.0,
            width: 64,
            height: 64,
            near: 0.1,
            far: 3.0,
        }
    }

    fn prim(kind: u32, label: Label, center: [f32; 3], half: [f32; 3], radius: f32) -> Prim {
        let s = 0.6f32.sqrt();
        let tilted = kind != super::kind::BOX;
        Prim {
            center,
            kind,
            axis_x: [1.0, 0.0, 0.0],
            label: label as u32,
            axis_y: if tilted {
                [0.0, s, -(1.0 - 0.6f32).sqrt()]
            } else {
                [0.0, 1.0, 0.0]
            },
            radius,
            axis_z: if tilted {
                [0.0, (1.0 - 0.6f32).sqrt(), s]
            } else {
                [0.0, 0.0, 1.0]
            },
            _pad0: 0.0,
            half,
            _pad1: 0.0,
        }
    }

    /// Boxes the centre rays run along (inside and outside their slabs), one straddling the
    /// camera plane, a capsule and a cylinder, overlapping so that ties and occlusion occur.
    fn scene() -> Scene {
        // (kind, label, centre, half extents, radius), world frame, m.
        #[rustfmt::skip]
        let prims = [
            (kind::BOX, Label::Table, [0.0, 0.0, -0.02], [0.5, 0.5, 0.02], 0.0),
            (kind::BOX, Label::Cube, [0.0, 0.0, 0.02], [0.02, 0.02, 0.02], 0.0),
            (kind::BOX, Label::Hand, [0.012, 0.0, 0.1], [0.01, 0.06, 0.01], 0.0),
            (kind::BOX, Label::Arm, [0.0, 0.1, 0.9], [0.05, 0.05, 0.2], 0.0),
            (kind::CAPSULE, Label::Finger, [-0.03, 0.03, 0.2], [0.0, 0.0, 0.05], 0.01),
            (kind::CYLINDER, Label::Arm, [0.03, -0.05, 0.3], [0.0, 0.0, 0.04], 0.02),
        ];
        let mut s = Scene::default();
        for (k, l, c, h, r) in prims {
            s.push(prim(k, l, c, h, r));
        }
        s
    }

    #[test]
    fn rows_of_lanes_equal_the_pixels_bit_for_bit() {
        let cam = down_camera();
        let scene = scene();
        // The whole image, and a region whose width is no multiple of the lanes.
        for roi in [
            Roi {
                r0: 0,
                c0: 0,
                r1: 64,
                c1: 64,
            },
            Roi {
                r0: 5,
                c0: 7,
                r1: 40,
                c1: 50,
            },
        ] {
            let terms = frame_terms(&cam, &scene, roi);
            // The plain definition (every primitive tested at every pixel), so that a
            // rectangle too tight to hold a primitive's hits fails here too.
            let plain = super::super::render(&cam, &scene, roi);
            let w = roi.width() as usize;
            let (mut hits, mut parallel) = (0, 0);
            for r in roi.r0..roi.r1 {
                let mut depth = vec![0.0f32; w];
                let mut label = vec![0u8; w];
                trace_row(&cam, &scene, &terms, (r, roi.c0), &mut depth, &mut label);
                for (j, c) in (roi.c0..roi.c1).enumerate() {
                    let (d, l) = trace_pixel(&cam, &scene, &terms, r, c);
                    assert_eq!(
                        (depth[j].to_bits(), label[j]),
                        (d.to_bits(), l),
                        "pixel ({r}, {c})"
                    );
                    let k = (r - roi.r0) as usize * w + j;
                    assert_eq!(
                        (depth[j].to_bits(), label[j]),
                        (plain.depth[k].to_bits(), plain.label[k]),
                        "pixel ({r}, {c}) against the plain render"
                    );
                    hits += usize::from(d > 0.0);
                    parallel += usize::from(d > 0.0 && (r == 32 || c == 32));
                }
            }
            assert!(
                hits > roi.len() / 2 && parallel > 10,
                "{hits} hits, {parallel} parallel"
            );
        }
    }

    #[test]
    fn the_portable_box_lanes_equal_the_scalar_test() {
        // trace_row runs the AVX twin where the processor has it; this is the other one.
        let cam = down_camera();
        let scene = scene();
        let terms = frame_terms(
            &cam,
            &scene,
            Roi {
                r0: 0,
                c0: 0,
                r1: 64,
                c1: 64,
            },
        );
        for (i, p) in scene.prims().iter().enumerate() {
            if p.kind != kind::BOX {
                continue;
            }
            for r in 0..64 {
                for c in (0..64).step_by(LANES) {
                    let d: [[f32; LANES]; 3] = std::array::from_fn(|j| {
                        std::array::from_fn(|k| cam.ray_dir(r, c + k as u32)[j])
                    });
                    let t = hit_box_lanes(&terms.slabs[i], &d, p);
                    for (k, t) in t.iter().enumerate() {
                        let want = super::super::hit_box_from(
                            &terms.slabs[i],
                            cam.ray_dir(r, c + k as u32),
                            p,
                        );
                        assert_eq!(
                            t.to_bits(),
                            want.to_bits(),
                            "({r}, {}) of {p:?}",
                            c + k as u32
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_primitive_is_hit_only_inside_its_rectangle() {
        let cam = down_camera();
        let full = Roi {
            r0: 0,
            c0: 0,
            r1: 64,
            c1: 64,
        };
        for p in scene().prims() {
            let rect = prim_rect(&cam, p, full);
            let mut hits = 0;
            for r in 0..64 {
                for c in 0..64 {
                    if hit(cam.origin(), cam.ray_dir(r, c), p) > 0.0 {
                        hits += 1;
                        assert!(rect.contains(r, c), "({r}, {c}) outside {rect:?} of {p:?}");
                    }
                }
            }
            assert!(hits > 0, "{p:?} is never hit");
        }
    }
}
