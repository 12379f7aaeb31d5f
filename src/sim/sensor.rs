//! The depth-sensor model (README "What the simulator models") and back-projection to a
//! world-frame cloud.
//!
//! Applied to a noise-free [`DepthFrame`], in this order: whole-frame dropout; per pixel,
//! invalid depth (→ 0) and depth noise N(0, σ(d)²) with σ(d) = base + quad·d²; then
//! segmentation errors at the cube's silhouette judged on the true labels (a cube pixel
//! with a non-cube 4-neighbour is dropped with `seg_drop_prob`; a non-cube pixel with a
//! cube 4-neighbour is labelled cube with `seg_spurious_prob`). Every draw is keyed by
//! (seed, episode, tick, stream) and the pixel's index r·W + c in the full image, so a
//! region of interest sees exactly the values the full frame would.

use crate::config::SensorConfig;
use crate::sim::camera::Roi;
use crate::sim::raycast::{CameraPod, DepthFrame};
use crate::sim::rng::{CounterRng, Stream, LANES};
use crate::sim::scene::Label;

/// The key of one capture's random draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaptureKey {
    pub seed: u32,
    pub episode: u32,
    pub tick: u32,
}

/// One sensed frame: what the perception pipeline receives.
#[derive(Debug, Clone, PartialEq)]
pub struct SensedFrame {
    pub roi: Roi,
    /// The whole frame was dropped (nothing arrived).
    pub dropped: bool,
    /// Sensed z-depth (m), 0 = invalid; row-major over `roi`.
    pub depth: Vec<f32>,
    /// Sensed segmentation label per pixel.
    pub label: Vec<u8>,
    /// The segmented cube cloud (world frame, m), in row-major pixel order.
    pub cloud: Vec<[f32; 3]>,
}

/// The random streams and probabilities of one capture's per-pixel sensor model.
struct PixelModel {
    noise: CounterRng,
    invalid: CounterRng,
    seg: CounterRng,
    /// σ(d) = base + quad·d² (m).
    base: f32,
    quad: f32,
    p_inv: f32,
    p_drop: f32,
    p_spur: f32,
}

impl PixelModel {
    fn new(cfg: &SensorConfig, key: CaptureKey) -> Self {
        let rng = |s| CounterRng::new(key.seed, key.episode, key.tick, s);
        PixelModel {
            noise: rng(Stream::DepthNoise),
            invalid: rng(Stream::InvalidPixel),
            seg: rng(Stream::Segmentation),
            base: cfg.depth_noise_base_m as f32,
            quad: cfg.depth_noise_quad_per_m as f32,
            p_inv: cfg.invalid_pixel_prob as f32,
            p_drop: cfg.seg_drop_prob as f32,
            p_spur: cfg.seg_spurious_prob as f32,
        }
    }

    /// Sensed z-depth (m; 0 = invalid) of a pixel with true depth `d` and draw index `counter`.
    fn depth(&self, cam: &CameraPod, d: f32, counter: u32) -> f32 {
        self.depth_with(cam, d, counter, || self.noise.normal(counter))
    }

    /// [`PixelModel::depth`] with the pixel's standard normal noise draw given by `normal`
    /// (called only when the noise is added): the value `self.noise.normal(counter)` or the
    /// same draw taken beforehand, in a batch.
    #[inline]
    fn depth_with(
        &self,
        cam: &CameraPod,
        d: f32,
        counter: u32,
        normal: impl FnOnce() -> f32,
    ) -> f32 {
        let mut d = d;
        if d > 0.0 {
            if self.p_inv > 0.0 && self.invalid.uniform(counter) < self.p_inv {
                d = 0.0;
            } else if self.base > 0.0 || self.quad > 0.0 {
                d += (self.base + self.quad * d * d) * normal();
                if d < cam.near || d > cam.far {
                    d = 0.0;
                }
            }
        }
        d
    }

    /// Sensed label of ROI pixel `i` (true label `frame.label[i]`, draw index `counter`):
    /// segmentation errors on the cube's silhouette, judged on the true labels.
    fn label(&self, frame: &DepthFrame, i: usize, counter: u32) -> u8 {
        let roi = frame.roi;
        let w = roi.width() as usize;
        let (h, w_i) = (roi.height() as i32, w as i32);
        let (r0, c0) = ((i / w) as i32, (i % w) as i32);
        let cube = Label::Cube as u8;
        let true_label = |dr: i32, dc: i32| -> u8 {
            let (r, c) = (r0 + dr, c0 + dc);
            if r < 0 || c < 0 || r >= h || c >= w_i {
                Label::Background as u8
            } else {
                frame.label[r as usize * w + c as usize]
            }
        };
        let on_silhouette = |want_other: bool| {
            [(-1, 0), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|&(dr, dc)| (true_label(dr, dc) == cube) != want_other)
        };
        let l = frame.label[i];
        if l == cube {
            if self.p_drop > 0.0 && on_silhouette(true) && self.seg.uniform(counter) < self.p_drop {
                Label::Background as u8
            } else {
                cube
            }
        } else if self.p_spur > 0.0
            && on_silhouette(false)
            && self.seg.uniform(counter) < self.p_spur
        {
            cube
        } else {
            l
        }
    }
}

/// The world-frame point (m) at sensed z-depth `d` (m) along the ray of full-image pixel (r, c).
#[inline]
fn back_project(cam: &CameraPod, r: u32, c: u32, d: f32) -> [f32; 3] {
    let o = cam.origin();
    let dir = cam.ray_dir(r, c);
    [o[0] + dir[0] * d, o[1] + dir[1] * d, o[2] + dir[2] * d]
}

/// Whether the whole frame of capture `key` is dropped.
fn frame_dropped(cfg: &SensorConfig, key: CaptureKey) -> bool {
    cfg.frame_dropout_prob > 0.0
        && CounterRng::new(key.seed, key.episode, key.tick, Stream::FrameDropout).uniform(0)
            < cfg.frame_dropout_prob as f32
}

/// Each pixel of `roi` in row-major order: its index in the region, its row and column (px)
/// and the counter its random draws are keyed by.
fn pixels(cam: &CameraPod, roi: Roi) -> impl Iterator<Item = (usize, u32, u32, u32)> {
    let width = cam.width;
    (0..roi.len()).map(move |i| {
        let (r, c) = roi.pixel(i);
        (i, r, c, r * width + c)
    })
}

/// A depth sensor: the camera its frames are rendered with (pinhole model and pose, world
/// frame) and its noise model.
#[derive(Debug, Clone, Copy)]
pub struct Sensor<'a> {
    pub cam: &'a CameraPod,
    pub cfg: &'a SensorConfig,
}

impl Sensor<'_> {
    /// Apply the sensor model to `frame` and back-project the cube pixels.
    pub fn sense(&self, key: CaptureKey, frame: &DepthFrame) -> SensedFrame {
        let Sensor { cam, cfg } = *self;
        let roi = frame.roi;
        let dropped = frame_dropped(cfg, key);
        if dropped {
            return SensedFrame {
                roi,
                dropped,
                depth: vec![0.0; roi.len()],
                label: vec![Label::Background as u8; roi.len()],
                cloud: Vec::new(),
            };
        }
        let model = PixelModel::new(cfg, key);
        let mut depth = Vec::with_capacity(roi.len());
        let mut label = Vec::with_capacity(roi.len());
        let mut cloud = Vec::new();
        for (i, r, c, counter) in pixels(cam, roi) {
            let d = model.depth(cam, frame.depth[i], counter);
            let sensed = model.label(frame, i, counter);
            if sensed == Label::Cube as u8 && d > 0.0 {
                cloud.push(back_project(cam, r, c, d));
            }
            depth.push(d);
            label.push(sensed);
        }
        SensedFrame {
            roi,
            dropped,
            depth,
            label,
            cloud,
        }
    }

    /// [`Sensor::sense`] without the per-pixel frames: the same `roi`, `dropped` and `cloud`
    /// (world frame, m, row-major pixel order; bit-identical to [`Sensor::sense`]'s), with
    /// `depth` and `label` left empty. The depth model runs only on pixels whose sensed label
    /// is cube — the draws are keyed per pixel, so skipping the others changes no value.
    pub fn sense_cloud(&self, key: CaptureKey, frame: &DepthFrame) -> SensedFrame {
        let Sensor { cam, cfg } = *self;
        let dropped = frame_dropped(cfg, key);
        let mut cloud = Vec::new();
        if !dropped {
            let model = PixelModel::new(cfg, key);
            // The sensed cube pixels with a surface, then their noise draws LANES at a time.
            let cube: Vec<(u32, u32, u32, f32)> = pixels(cam, frame.roi)
                .filter(|&(i, _, _, counter)| {
                    frame.depth[i] > 0.0 && model.label(frame, i, counter) == Label::Cube as u8
                })
                .map(|(i, r, c, counter)| (r, c, counter, frame.depth[i]))
                .collect();
            for chunk in cube.chunks(LANES) {
                let mut counters = [0u32; LANES];
                for (k, p) in chunk.iter().enumerate() {
                    counters[k] = p.2;
                }
                let z = model.noise.normals(&counters);
                for (&(r, c, counter, d), &z) in chunk.iter().zip(&z) {
                    let d = model.depth_with(cam, d, counter, || z);
                    if d > 0.0 {
                        cloud.push(back_project(cam, r, c, d));
                    }
                }
            }
        }
        SensedFrame {
            roi: frame.roi,
            dropped,
            depth: Vec::new(),
            label: Vec::new(),
            cloud,
        }
    }
}
