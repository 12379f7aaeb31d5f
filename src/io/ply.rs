//! A small PLY 1.0 reader for point clouds: ASCII or binary little-endian, with float (or double)
//! `x`, `y`, `z` vertex properties; other vertex properties and elements are skipped. Lines may
//! end in `\n` or `\r\n`. The declared vertex count is checked against the file's size before
//! anything is allocated for it.

use std::path::Path;

use crate::error::{Error, Result};

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::Ply {
        path: path.to_path_buf(),
        message: msg.into(),
    }
}

/// The body encodings this reader supports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLittleEndian,
}

/// A scalar property of an element: its name and its PLY type (`float`, `uchar`, …), or a
/// `list` property (allowed on elements other than `vertex`, which are never read).
#[derive(Debug, Clone)]
struct Property {
    name: String,
    ty: String,
}

/// A header element: its name, declared count and properties, in file order.
#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

/// What the body reader needs from the header: the format, the vertex count and properties,
/// and the columns of `x`, `y`, `z` among them.
#[derive(Debug)]
struct VertexLayout {
    format: Format,
    count: u64,
    props: Vec<Property>,
    xyz: [usize; 3],
}

/// Size in bytes of a scalar PLY type; `None` for an unknown type.
fn type_size(t: &str) -> Option<usize> {
    Some(match t {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "int32" | "uint32" | "float" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// Split a file into its header text (the lines before `end_header`, `\r` removed) and its body
/// (the bytes after the `end_header` line's terminator, `\n` or `\r\n`). A file that does not
/// begin with a `ply` line is not a PLY file, whatever follows.
fn split_header<'a>(path: &Path, bytes: &'a [u8]) -> Result<(Vec<&'a str>, &'a [u8])> {
    let first = bytes.iter().position(|&b| b == b'\n');
    if first.is_none_or(|n| bytes[..n].trim_ascii() != b"ply") {
        return Err(bad(
            path,
            match bytes.is_empty() {
                true => "not a PLY file: the file is empty",
                false => "not a PLY file: the first line is not `ply`",
            },
        ));
    }
    let mut lines = Vec::new();
    let mut start = first.map_or(0, |n| n + 1);
    while let Some(len) = bytes[start..].iter().position(|&b| b == b'\n') {
        let raw = &bytes[start..start + len];
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let line = std::str::from_utf8(raw).map_err(|_| {
            bad(
                path,
                format!("header line {} is not text (UTF-8)", lines.len() + 2),
            )
        })?;
        start += len + 1;
        if line.trim_end() == "end_header" {
            return Ok((lines, &bytes[start..]));
        }
        lines.push(line);
    }
    Err(bad(path, "the header ends without an `end_header` line"))
}

/// Parse the header lines after `ply` (from `split_header`): the format and the elements in
/// order. Each line is a `format`, `element`, `property`, `comment` or `obj_info` line of the
/// PLY 1.0 grammar; anything else is refused naming its line (line 1 is `ply`).
fn parse_header(path: &Path, lines: &[&str]) -> Result<(Format, Vec<Element>)> {
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let at = |msg: String| bad(path, format!("header line {} `{line}`: {msg}", i + 2));
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            [] | ["comment" | "obj_info", ..] => {}
            ["format", ..] if format.is_some() => return Err(at("a second format line".into())),
            ["format", f, "1.0"] => format = Some(parse_format(path, f)?),
            ["format", _, v] => return Err(at(format!("PLY version `{v}`; expected 1.0"))),
            ["format", ..] => {
                return Err(at("expected `format ascii 1.0` or `format binary_little_endian 1.0`".into()))
            }
            ["element", name, count] => elements.push(parse_element(path, &elements, name, count)?),
            ["element", ..] => return Err(at("expected `element NAME COUNT`".into())),
            ["property", rest @ ..] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| at("a property before any `element` line".into()))?;
                let p = parse_property(path, e, rest)?;
                if p.ty != "list" && e.props.iter().any(|q| q.name == p.name) {
                    return Err(at(format!("element `{}` already has a property `{}`", e.name, p.name)));
                }
                e.props.push(p);
            }
            [word, ..] => {
                return Err(at(format!(
                    "unknown keyword `{word}`; expected format, element, property, comment, obj_info or end_header"
                )))
            }
        }
    }
    let format = format.ok_or_else(|| bad(path, "the header has no `format` line"))?;
    Ok((format, elements))
}

/// The element of an `element NAME COUNT` line, after the `elements` already declared.
fn parse_element(path: &Path, elements: &[Element], name: &str, count: &str) -> Result<Element> {
    if elements.iter().any(|e| e.name == name) {
        return Err(bad(path, format!("a second `element {name}`")));
    }
    let count = count.parse().map_err(|_| {
        bad(
            path,
            format!(
                "element `{name}`: bad count `{count}` (expected 0 ..= {})",
                u64::MAX
            ),
        )
    })?;
    Ok(Element {
        name: name.to_string(),
        count,
        props: Vec::new(),
    })
}

fn parse_format(path: &Path, f: &str) -> Result<Format> {
    match f {
        "ascii" => Ok(Format::Ascii),
        "binary_little_endian" => Ok(Format::BinaryLittleEndian),
        f => Err(bad(
            path,
            format!("format `{f}` is not supported (ascii or binary_little_endian)"),
        )),
    }
}

/// One `property …` line (the words after `property`) of element `e`.
fn parse_property(path: &Path, e: &Element, words: &[&str]) -> Result<Property> {
    match words {
        ["list", ..] if e.name == "vertex" => {
            Err(bad(path, "list properties on vertices are not supported"))
        }
        ["list", ..] => Ok(Property {
            name: "list".into(),
            ty: "list".into(),
        }),
        [t, name] if type_size(t).is_some() => Ok(Property {
            name: name.to_string(),
            ty: t.to_string(),
        }),
        [t, _] => Err(bad(path, format!("unknown property type `{t}`"))),
        _ => Err(bad(
            path,
            format!("bad property line `property {}`", words.join(" ")),
        )),
    }
}

/// Find the vertex element and its `x`, `y`, `z` float columns.
fn vertex_layout(path: &Path, format: Format, elements: Vec<Element>) -> Result<VertexLayout> {
    let vi = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| bad(path, "no `element vertex`"))?;
    if elements[..vi].iter().any(|e| e.count > 0) {
        return Err(bad(path, "elements before `vertex` are not supported"));
    }
    let Element { count, props, .. } = elements.into_iter().nth(vi).expect("found above");
    let col = |n: &str| -> Result<usize> {
        let i = props
            .iter()
            .position(|p| p.name == n)
            .ok_or_else(|| bad(path, format!("vertex has no `{n}` property")))?;
        if !matches!(
            props[i].ty.as_str(),
            "float" | "float32" | "double" | "float64"
        ) {
            return Err(bad(
                path,
                format!("vertex `{n}` is of type `{}`; expected float", props[i].ty),
            ));
        }
        Ok(i)
    };
    let xyz = [col("x")?, col("y")?, col("z")?];
    Ok(VertexLayout {
        format,
        count,
        props,
        xyz,
    })
}

/// The declared vertex count, once it is known to fit in `body`: a binary body needs
/// `count × stride` bytes, an ASCII body at least one byte per vertex line.
fn checked_count(path: &Path, layout: &VertexLayout, body: &[u8]) -> Result<usize> {
    let count = layout.count;
    let have = body.len() as u64;
    match layout.format {
        Format::BinaryLittleEndian => {
            let stride = layout.stride() as u64;
            let need = count.checked_mul(stride);
            if need.is_none_or(|n| n > have) {
                let need = need.map_or(format!("more than {}", u64::MAX), |n| n.to_string());
                return Err(bad(path, format!(
                    "element vertex {count}: {count} vertices of {stride} bytes need {need} bytes, the binary body holds {have}"
                )));
            }
        }
        Format::Ascii if count > have => {
            return Err(bad(path, format!(
                "element vertex {count}: the ASCII body holds {have} bytes, too few for {count} vertex lines"
            )));
        }
        Format::Ascii => {}
    }
    usize::try_from(count)
        .map_err(|_| bad(path, format!("element vertex {count}: too many vertices")))
}

impl VertexLayout {
    /// Bytes per vertex in a binary body.
    fn stride(&self) -> usize {
        self.props.iter().map(Self::size).sum()
    }

    fn size(p: &Property) -> usize {
        type_size(&p.ty).expect("vertex properties are scalar; checked in parse_property")
    }
}

/// Read `count` vertex lines of an ASCII body (blank lines skipped).
fn read_ascii(path: &Path, l: &VertexLayout, count: usize, body: &[u8]) -> Result<Vec<[f32; 3]>> {
    let text = std::str::from_utf8(body).map_err(|_| bad(path, "ASCII body is not text"))?;
    let mut rows = text.lines().filter(|r| !r.trim().is_empty());
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        let row = rows
            .next()
            .ok_or_else(|| bad(path, format!("expected {count} vertices, found {k}")))?;
        let v: Vec<&str> = row.split_whitespace().collect();
        if v.len() < l.props.len() {
            return Err(bad(
                path,
                format!("vertex {k}: {} values, expected {}", v.len(), l.props.len()),
            ));
        }
        let get = |i: usize| {
            v[i].parse::<f32>()
                .map_err(|_| bad(path, format!("vertex {k}: `{}` is not a number", v[i])))
        };
        out.push([get(l.xyz[0])?, get(l.xyz[1])?, get(l.xyz[2])?]);
    }
    Ok(out)
}

/// Read `count` vertices of a binary little-endian body that `checked_count` has sized.
fn read_binary(l: &VertexLayout, count: usize, body: &[u8]) -> Vec<[f32; 3]> {
    let stride = l.stride();
    let mut offsets = Vec::with_capacity(l.props.len());
    let mut at = 0;
    for p in &l.props {
        offsets.push(at);
        at += VertexLayout::size(p);
    }
    let get = |row: &[u8], i: usize| -> f32 {
        let b = &row[offsets[i]..offsets[i] + VertexLayout::size(&l.props[i])];
        match b.len() {
            8 => f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32,
            _ => f32::from_le_bytes(b.try_into().expect("4 bytes")),
        }
    };
    body.chunks_exact(stride)
        .take(count)
        .map(|row| l.xyz.map(|i| get(row, i)))
        .collect()
}

/// Read the vertices of a PLY file as world-frame points (m).
pub fn read_points(path: &Path) -> Result<Vec<[f32; 3]>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let (header, body) = split_header(path, &bytes)?;
    let (format, elements) = parse_header(path, &header)?;
    let layout = vertex_layout(path, format, elements)?;
    let count = checked_count(path, &layout, body)?;
    let out = match layout.format {
        Format::Ascii => read_ascii(path, &layout, count, body)?,
        Format::BinaryLittleEndian => read_binary(&layout, count, body),
    };
    if let Some(k) = out.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(bad(path, format!("vertex {k} is not finite")));
    }
    Ok(out)
}
