//! Frame dumps of an episode's captures: depth as `.npy` (m) and 16-bit PNG (mm), labels as
//! indexed PNG, the segmented cloud as PLY (world frame, m), metadata as JSON. Each file is
//! written atomically ([`AtomicFile`]): whole, or (on an error) not at all.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;

use super::AtomicFile;
use crate::error::{Error, Result};
use crate::pipeline::{EpisodeOutput, FrameRecord, Model};

/// Write a little-endian float32 `.npy` array of shape (h, w), row-major.
pub fn write_npy_f32(path: &Path, h: usize, w: usize, data: &[f32]) -> Result<()> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    // Magic (6) + version (2) + header length (2) + header + '\n' is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = AtomicFile::create(path)?;
    let io = |e| Error::io(path, e);
    f.write_all(b"\x93NUMPY\x01\x00").map_err(io)?;
    f.write_all(&(header.len() as u16).to_le_bytes())
        .map_err(io)?;
    f.write_all(header.as_bytes()).map_err(io)?;
    for v in data {
        f.write_all(&v.to_le_bytes()).map_err(io)?;
    }
    f.commit()
}

/// Write a 16-bit greyscale PNG.
pub fn write_png16(path: &Path, w: u32, h: u32, data: &[u16]) -> Result<()> {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    write_png(path, (w, h), &bytes, |enc| {
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
    })
}

/// Write a PNG of `w` × `h` pixels holding `data`, its format set by `setup`, atomically.
fn write_png(
    path: &Path,
    (w, h): (u32, u32),
    data: &[u8],
    setup: impl FnOnce(&mut png::Encoder<'_, &mut AtomicFile>),
) -> Result<()> {
    let mut file = AtomicFile::create(path)?;
    let mut enc = png::Encoder::new(&mut file, w, h);
    setup(&mut enc);
    let mut wr = enc.write_header().map_err(|e| png_error(path, e))?;
    wr.write_image_data(data).map_err(|e| png_error(path, e))?;
    wr.finish().map_err(|e| png_error(path, e))?;
    file.commit()
}

/// A PNG encoder's error on `path`: an I/O error (a full disk) as [`Error::Io`].
fn png_error(path: &Path, e: png::EncodingError) -> Error {
    match e {
        png::EncodingError::IoError(cause) => Error::io(path, cause),
        e => Error::encode(path, e),
    }
}

/// Colours of the segmentation palette, indexed by [`Label`].
const PALETTE: [[u8; 3]; 6] = [
    [0, 0, 0],
    [120, 120, 120],
    [230, 60, 40],
    [60, 120, 230],
    [60, 200, 90],
    [230, 200, 60],
];

/// Write labels as an 8-bit indexed PNG: pixel value = label id, palette for viewing.
pub fn write_png_labels(path: &Path, w: u32, h: u32, labels: &[u8]) -> Result<()> {
    write_png(path, (w, h), labels, |enc| {
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(PALETTE.iter().flatten().copied().collect::<Vec<u8>>());
    })
}

/// Write points as an ASCII PLY with float x, y, z.
pub fn write_ply(path: &Path, points: &[[f32; 3]]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    let io = |e| Error::io(path, e);
    write!(f, "ply\nformat ascii 1.0\ncomment ulag segmented cube cloud, world frame, metres\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n", points.len()).map_err(io)?;
    for p in points {
        writeln!(f, "{} {} {}", p[0], p[1], p[2]).map_err(io)?;
    }
    f.commit()
}

/// Write a JSON value, pretty-printed.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| Error::encode(path, e))?;
    text.push('\n');
    super::write_atomic(path, text.as_bytes())
}

fn frame_files(model: &Model, dir: &Path, fr: &FrameRecord) -> Result<()> {
    let cam = &model.camera;
    let (w, h) = (cam.width, cam.height);
    let k = fr.index;
    let p = |s: &str| -> PathBuf { dir.join(format!("frame_{k}{s}")) };
    write_npy_f32(&p("_depth.npy"), h as usize, w as usize, &fr.full.depth)?;
    let mm: Vec<u16> = fr
        .full
        .depth
        .iter()
        .map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16)
        .collect();
    write_png16(&p("_depth.png"), w, h, &mm)?;
    write_png_labels(&p("_seg.png"), w, h, &fr.full.label)?;
    write_ply(&p("_cloud.ply"), &fr.cloud)?;
    let meta = json!({
        "index": k,
        "tick": fr.tick,
        "t_s": fr.tick as f64 * model.cfg.dt(),
        "purpose": fr.purpose,
        "dropped": fr.full.dropped,
        "width": w, "height": h,
        "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
        "pixel_convention": "pixel (row r, column c) is the ray through u = c, v = r; depth is camera-frame z (m), 0 = invalid",
        "world_from_camera": cam.world_from_camera_rows(),
        "camera_convention": "OpenCV: x right, y down, z forward",
        "cube": {"position": [fr.cube.center.x, fr.cube.center.y, fr.cube.center.z], "yaw": fr.cube.yaw, "edge": model.cfg.scene.cube_edge_m},
        "q": fr.q,
        "gripper_width_m": fr.gripper_width_m,
        "roi": fr.roi,
        "cloud_points": fr.cloud.len(),
        "proxy": fr.proxy,
        "quality": {"n": fr.proxy.n, "sigma_xy": fr.proxy.sigma_xy, "sigma_z": fr.proxy.sigma_z},
        "labels": {"0": "background", "1": "table", "2": "cube", "3": "hand", "4": "finger", "5": "arm"},
    });
    write_json(&p(".json"), &meta)
}

/// Write every capture of an episode into `dir` (created if missing), plus `retarget.json`
/// with the retarget decision when one was made.
pub fn dump_frames(model: &Model, dir: &Path, out: &EpisodeOutput) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for fr in &out.frames {
        frame_files(model, dir, fr)?;
    }
    if let Some(r) = &out.retarget {
        let stale = out
            .frames
            .iter()
            .rfind(|f| f.purpose != crate::pipeline::CapturePurpose::Fresh && f.proxy.valid);
        let fresh = out
            .frames
            .iter()
            .find(|f| f.purpose == crate::pipeline::CapturePurpose::Fresh);
        let name = |f: Option<&FrameRecord>| f.map(|f| format!("frame_{}_cloud.ply", f.index));
        let mut v =
            serde_json::to_value(r).map_err(|e| Error::encode(dir.join("retarget.json"), e))?;
        v["stale_cloud"] = json!(name(stale));
        v["fresh_cloud"] = json!(name(fresh));
        write_json(&dir.join("retarget.json"), &v)?;
    }
    Ok(())
}
