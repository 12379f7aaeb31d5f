//! A small PLY reader for point clouds: ASCII or binary little-endian, with float (or double)
//! `x`, `y`, `z` vertex properties; other vertex properties and elements are skipped.

use std::path::Path;

use crate::error::{Error, Result};

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::Ply {
        path: path.to_path_buf(),
        message: msg.into(),
    }
}

/// A header element: name, count, properties (name, type).
type Element = (String, usize, Vec<(String, String)>);

fn type_size(t: &str) -> Option<usize> {
    Some(match t {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "int32" | "uint32" | "float" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// Read the vertices of a PLY file as world-frame points (m).
pub fn read_points(path: &Path) -> Result<Vec<[f32; 3]>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or_else(|| bad(path, "not a PLY file: no `end_header` line"))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad(path, "header is not text"))?;
    let body = &bytes[end + 11..];
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad(path, "not a PLY file: the first line is not `ply`"));
    }
    let mut format = None;
    // Elements in order: (name, count, properties (name, type)).
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, _] => format = Some(f.to_string()),
            ["element", name, count] => {
                let n = count
                    .parse()
                    .map_err(|_| bad(path, format!("bad element count `{count}`")))?;
                elements.push((name.to_string(), n, Vec::new()));
            }
            ["property", "list", ..] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad(path, "property before any element"))?;
                if e.0 == "vertex" {
                    return Err(bad(path, "list properties on vertices are not supported"));
                }
                e.2.push(("list".into(), "list".into()));
            }
            ["property", t, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad(path, "property before any element"))?;
                if type_size(t).is_none() {
                    return Err(bad(path, format!("unknown property type `{t}`")));
                }
                e.2.push((name.to_string(), t.to_string()));
            }
            _ => {}
        }
    }
    let format = format.ok_or_else(|| bad(path, "no `format` line"))?;
    let vi = elements
        .iter()
        .position(|e| e.0 == "vertex")
        .ok_or_else(|| bad(path, "no `element vertex`"))?;
    if elements[..vi].iter().any(|e| e.1 > 0) {
        return Err(bad(path, "elements before `vertex` are not supported"));
    }
    let (_, count, props) = &elements[vi];
    let col = |n: &str| {
        props
            .iter()
            .position(|p| p.0 == n)
            .ok_or_else(|| bad(path, format!("vertex has no `{n}` property")))
    };
    let (ix, iy, iz) = (col("x")?, col("y")?, col("z")?);
    for &i in &[ix, iy, iz] {
        if !matches!(
            props[i].1.as_str(),
            "float" | "float32" | "double" | "float64"
        ) {
            return Err(bad(
                path,
                format!(
                    "vertex `{}` is of type `{}`; expected float",
                    props[i].0, props[i].1
                ),
            ));
        }
    }
    let mut out = Vec::with_capacity(*count);
    match format.as_str() {
        "ascii" => {
            let text =
                std::str::from_utf8(body).map_err(|_| bad(path, "ASCII body is not text"))?;
            let mut rows = text.lines().filter(|l| !l.trim().is_empty());
            for k in 0..*count {
                let row = rows
                    .next()
                    .ok_or_else(|| bad(path, format!("expected {count} vertices, found {k}")))?;
                let v: Vec<&str> = row.split_whitespace().collect();
                if v.len() < props.len() {
                    return Err(bad(
                        path,
                        format!("vertex {k}: {} values, expected {}", v.len(), props.len()),
                    ));
                }
                let get = |i: usize| {
                    v[i].parse::<f32>()
                        .map_err(|_| bad(path, format!("vertex {k}: `{}` is not a number", v[i])))
                };
                out.push([get(ix)?, get(iy)?, get(iz)?]);
            }
        }
        "binary_little_endian" => {
            let sizes: Vec<usize> = props
                .iter()
                .map(|p| type_size(&p.1).expect("checked"))
                .collect();
            let stride: usize = sizes.iter().sum();
            let offs: Vec<usize> = sizes
                .iter()
                .scan(0, |a, s| {
                    let o = *a;
                    *a += s;
                    Some(o)
                })
                .collect();
            if body.len() < stride * count {
                return Err(bad(
                    path,
                    format!(
                        "binary body holds {} bytes, {count} vertices need {}",
                        body.len(),
                        stride * count
                    ),
                ));
            }
            for k in 0..*count {
                let row = &body[k * stride..(k + 1) * stride];
                let get = |i: usize| -> f32 {
                    let b = &row[offs[i]..offs[i] + sizes[i]];
                    if sizes[i] == 8 {
                        f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32
                    } else {
                        f32::from_le_bytes(b.try_into().expect("4 bytes"))
                    }
                };
                out.push([get(ix), get(iy), get(iz)]);
            }
        }
        f => {
            return Err(bad(
                path,
                format!("format `{f}` is not supported (ascii or binary_little_endian)"),
            ))
        }
    }
    if let Some(k) = out.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(bad(path, format!("vertex {k} is not finite")));
    }
    Ok(out)
}
