//! The fixed pinhole depth camera: intrinsics, extrinsics, rays and the region of interest.
//!
//! Conventions (OpenCV): camera frame x right, y down, z forward (the optical axis). Pixel
//! (row r, column c) is the ray through image point u = c, v = r, i.e. pixel centres sit at
//! integer coordinates and the principal point is the image centre cx = (W − 1)/2,
//! cy = (H − 1)/2. Depth is z-depth: the camera-frame z of the surface point (m).

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::config::CameraConfig;
use crate::sim::robot::Pose;

/// Intrinsics and extrinsics of the camera.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    /// Image width and height (px).
    pub width: u32,
    pub height: u32,
    /// Focal lengths (px).
    pub fx: f64,
    pub fy: f64,
    /// Principal point (px).
    pub cx: f64,
    pub cy: f64,
    /// Camera-to-world transform; its rotation's columns are the camera x, y, z axes in
    /// the world.
    pub world_from_camera: Pose,
    /// Valid depth range (m).
    pub near: f64,
    pub far: f64,
}

/// A rectangle of pixels: rows `r0..r1`, columns `c0..c1` (half-open).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Roi {
    pub r0: u32,
    pub c0: u32,
    pub r1: u32,
    pub c1: u32,
}

impl Roi {
    /// Width of the region (px).
    pub fn width(&self) -> u32 {
        self.c1 - self.c0
    }
    /// Height of the region (px).
    pub fn height(&self) -> u32 {
        self.r1 - self.r0
    }
    /// Pixels in the region.
    pub fn len(&self) -> usize {
        self.width() as usize * self.height() as usize
    }
    /// True if the region holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Full-image (row, column) of the region's pixel `i` (row-major within the region).
    #[inline]
    pub fn pixel(&self, i: usize) -> (u32, u32) {
        let w = self.width() as usize;
        (self.r0 + (i / w) as u32, self.c0 + (i % w) as u32)
    }
    /// True if pixel (r, c) lies in the region.
    pub fn contains(&self, r: u32, c: u32) -> bool {
        (self.r0..self.r1).contains(&r) && (self.c0..self.c1).contains(&c)
    }
}

impl Camera {
    /// Build the camera from its config: 60° vertical FOV → fy = (H/2)/tan(fov/2), square
    /// pixels, look-at extrinsics with world z as the up hint.
    pub fn new(cfg: &CameraConfig) -> Self {
        let fy = (cfg.height_px as f64 / 2.0) / (cfg.fov_y_deg.to_radians() / 2.0).tan();
        let pos = Vector3::from(cfg.position_m);
        let z = (Vector3::from(cfg.look_at_m) - pos).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        Self {
            width: cfg.width_px,
            height: cfg.height_px,
            fx: fy,
            fy,
            cx: (cfg.width_px as f64 - 1.0) / 2.0,
            cy: (cfg.height_px as f64 - 1.0) / 2.0,
            world_from_camera: Pose {
                rot: Matrix3::from_columns(&[x, y, z]),
                pos,
            },
            near: cfg.near_m,
            far: cfg.far_m,
        }
    }

    /// The whole image as a region.
    pub fn full(&self) -> Roi {
        Roi {
            r0: 0,
            c0: 0,
            r1: self.height,
            c1: self.width,
        }
    }

    /// The world-frame ray direction of pixel (r, c), scaled so that its camera-frame z
    /// component is 1: a point at ray parameter t has z-depth t.
    pub fn ray_dir(&self, r: u32, c: u32) -> Vector3<f64> {
        let d = Vector3::new(
            (c as f64 - self.cx) / self.fx,
            (r as f64 - self.cy) / self.fy,
            1.0,
        );
        self.world_from_camera.rot * d
    }

    /// A world point (m) in the camera frame (m).
    pub fn to_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_camera.rot.transpose() * (p - self.world_from_camera.pos)
    }

    /// The image point (u, v) (px) of camera-frame point `pc` (m, z > 0).
    fn pixel_of(&self, pc: &Vector3<f64>) -> (f64, f64) {
        (
            self.fx * pc.x / pc.z + self.cx,
            self.fy * pc.y / pc.z + self.cy,
        )
    }

    /// The region of interest for a convex object with the given world-frame corners (m):
    /// every pixel that can show the object, i.e. whose ray meets it at a z-depth in the valid
    /// range (≥ `near`), grown by `margin` pixels. It is the bounding rectangle of the
    /// projection of the object's part in front of the near plane, clipped to the image; empty
    /// when no part of the object is in front of it or the part projects outside the image.
    pub fn roi_of(&self, corners: &[Vector3<f64>], margin: u32) -> Roi {
        self.clipped_roi(corners, margin, self.near.max(1e-9))
    }

    /// The pixels whose ray can meet a convex object with the given world-frame corners (m)
    /// at any depth in front of the camera, nearer than `near` included (such a hit blanks
    /// its pixel), grown by `margin` pixels: [`Camera::roi_of`] with the clipping plane at the
    /// camera centre instead of the near plane.
    pub fn footprint_of(&self, corners: &[Vector3<f64>], margin: u32) -> Roi {
        self.clipped_roi(corners, margin, 0.0)
    }

    /// The bounding rectangle (grown by `margin` px, clipped to the image) of the projection
    /// of the convex hull of `corners` (world, m) cut to camera-frame z ≥ `z_min` (m, ≥ 0).
    ///
    /// The cut hull is the hull of the corners in front of the plane and of the points where
    /// the segments from those corners to the ones behind it cross the plane; its projection
    /// is the hull of theirs, and every pixel whose ray meets the cut hull lies in it. On the
    /// plane z = 0 a point projects to infinity along its (x, y): the rectangle then reaches
    /// the image border on that side.
    fn clipped_roi(&self, corners: &[Vector3<f64>], margin: u32, z_min: f64) -> Roi {
        let cam: Vec<Vector3<f64>> = corners.iter().map(|p| self.to_camera(p)).collect();
        let mut b = ImageBounds::EMPTY;
        for a in cam.iter().filter(|a| a.z > z_min) {
            b.add(self.pixel_of(a));
            for q in cam.iter().filter(|q| q.z <= z_min) {
                let x = a + (q - a) * ((a.z - z_min) / (a.z - q.z));
                if z_min > 0.0 {
                    // On the plane z = z_min exactly.
                    b.add(self.pixel_of(&Vector3::new(x.x, x.y, z_min)));
                } else if x.x == 0.0 && x.y == 0.0 {
                    return self.full();
                } else {
                    b.add_direction(x.x, x.y);
                }
            }
        }
        b.roi(margin, self.width, self.height)
    }

    /// The 4×4 row-major camera-to-world transform.
    pub fn world_from_camera_rows(&self) -> [[f64; 4]; 4] {
        let r = &self.world_from_camera.rot;
        let t = &self.world_from_camera.pos;
        [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }
}

/// A bounding rectangle in image coordinates (px), grown point by point; a side may be
/// infinite (a point at infinity in the image plane).
struct ImageBounds {
    umin: f64,
    umax: f64,
    vmin: f64,
    vmax: f64,
}

impl ImageBounds {
    const EMPTY: ImageBounds = ImageBounds {
        umin: f64::MAX,
        umax: f64::MIN,
        vmin: f64::MAX,
        vmax: f64::MIN,
    };

    /// Grow to hold image point (u, v) (px).
    fn add(&mut self, (u, v): (f64, f64)) {
        self.umin = self.umin.min(u);
        self.umax = self.umax.max(u);
        self.vmin = self.vmin.min(v);
        self.vmax = self.vmax.max(v);
    }

    /// Grow to hold the point at infinity along camera-frame direction (x, y): each side
    /// that direction leaves by goes to infinity.
    fn add_direction(&mut self, x: f64, y: f64) {
        let side = |t: f64| {
            if t > 0.0 {
                (f64::MAX, f64::INFINITY)
            } else if t < 0.0 {
                (f64::NEG_INFINITY, f64::MIN)
            } else {
                (f64::MAX, f64::MIN)
            }
        };
        let ((ulo, uhi), (vlo, vhi)) = (side(x), side(y));
        self.umin = self.umin.min(ulo);
        self.umax = self.umax.max(uhi);
        self.vmin = self.vmin.min(vlo);
        self.vmax = self.vmax.max(vhi);
    }

    /// The pixels of a `width` × `height` image within `margin` px of the rectangle; empty
    /// when it holds no point or misses the image.
    fn roi(&self, margin: u32, width: u32, height: u32) -> Roi {
        if self.umin > self.umax || self.vmin > self.vmax {
            return Roi::default();
        }
        let m = margin as f64;
        let clamp = |x: f64, hi: u32| x.clamp(0.0, hi as f64) as u32;
        let roi = Roi {
            r0: clamp((self.vmin - m).floor(), height),
            c0: clamp((self.umin - m).floor(), width),
            r1: clamp((self.vmax + m).ceil() + 1.0, height),
            c1: clamp((self.umax + m).ceil() + 1.0, width),
        };
        if roi.r0 >= roi.r1 || roi.c0 >= roi.c1 {
            Roi::default()
        } else {
            roi
        }
    }
}
