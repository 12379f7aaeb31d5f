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

    /// Project a world point to (u, v, z-depth); `None` behind the near plane.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let pc = self.world_from_camera.rot.transpose() * (p - self.world_from_camera.pos);
        if pc.z <= self.near.max(1e-9) {
            return None;
        }
        Some((
            self.fx * pc.x / pc.z + self.cx,
            self.fy * pc.y / pc.z + self.cy,
            pc.z,
        ))
    }

    /// The region of interest for a convex object with the given world-frame corners: the
    /// bounding rectangle of their projections grown by `margin` pixels. Because the object
    /// is convex and every corner lies in front of the camera, every pixel whose ray hits
    /// it lies inside the projected corners' convex hull and hence inside this rectangle.
    /// If any corner is behind the near plane the whole image is returned.
    pub fn roi_of(&self, corners: &[Vector3<f64>], margin: u32) -> Roi {
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in corners {
            let Some((u, v, _)) = self.project(p) else {
                return self.full();
            };
            umin = umin.min(u);
            umax = umax.max(u);
            vmin = vmin.min(v);
            vmax = vmax.max(v);
        }
        let m = margin as f64;
        let clamp = |x: f64, hi: u32| x.clamp(0.0, hi as f64) as u32;
        let roi = Roi {
            r0: clamp((vmin - m).floor(), self.height),
            c0: clamp((umin - m).floor(), self.width),
            r1: clamp((vmax + m).ceil() + 1.0, self.height),
            c1: clamp((umax + m).ceil() + 1.0, self.width),
        };
        if roi.r0 >= roi.r1 || roi.c0 >= roi.c1 {
            Roi::default()
        } else {
            roi
        }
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
