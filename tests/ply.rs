//! `io::ply::read_points`: each header fault is named for what it is; a declared vertex count
//! larger than the file can hold is a clean error (before anything is allocated for it), CRLF
//! line ends are read like LF ones, and a truncated binary body is refused; `ulag icp` reports
//! the same errors.
// Without the `cli` feature the tests that run the binary, and their helpers, are left out.
#![cfg_attr(not(feature = "cli"), allow(unused))]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::process::Command;

use ulag::io::ply::read_points;

/// The system allocator, recording the largest single request made on each thread, so a test can
/// show that a huge declared count allocated nothing of its size.
struct Tracking;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = LARGEST.try_with(|c| c.set(c.get().max(layout.size())));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = LARGEST.try_with(|c| c.set(c.get().max(new_size)));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Tracking = Tracking;

/// The error `read_points` gives for `path`, and the largest allocation (bytes) it made.
fn error_and_largest_alloc(path: &Path) -> (String, usize) {
    LARGEST.with(|c| c.set(0));
    let e = error(path);
    (e, LARGEST.with(Cell::get))
}

const PTS: [[f32; 3]; 3] = [[0.0, 0.5, 1.0], [-0.25, 0.125, 2.5], [1e-3, -7.0, 0.75]];

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn header(format: &str, count: &str, eol: &str) -> String {
    [
        "ply",
        &format!("format {format} 1.0"),
        "comment test cloud",
        &format!("element vertex {count}"),
        "property float x",
        "property float y",
        "property double z",
        "property uchar red",
        "end_header",
        "",
    ]
    .join(eol)
}

fn ascii(count: &str, eol: &str) -> Vec<u8> {
    let mut s = header("ascii", count, eol);
    for p in PTS {
        s.push_str(&format!("{} {} {} 200{eol}", p[0], p[1], p[2]));
    }
    s.into_bytes()
}

fn binary(count: &str, eol: &str) -> Vec<u8> {
    let mut b = header("binary_little_endian", count, eol).into_bytes();
    for p in PTS {
        b.extend_from_slice(&p[0].to_le_bytes());
        b.extend_from_slice(&p[1].to_le_bytes());
        b.extend_from_slice(&f64::from(p[2]).to_le_bytes());
        b.push(200);
    }
    b
}

fn error(path: &Path) -> String {
    read_points(path)
        .expect_err("the file must be refused")
        .to_string()
}

#[test]
fn lf_files_read_the_points() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in [("a.ply", ascii("3", "\n")), ("b.ply", binary("3", "\n"))] {
        let p = write(dir.path(), name, &bytes);
        assert_eq!(read_points(&p).unwrap(), PTS.to_vec(), "{name}");
    }
}

#[test]
fn crlf_ascii_and_crlf_header_binary_equal_the_lf_versions() {
    let dir = tempfile::tempdir().unwrap();
    let lf = read_points(&write(dir.path(), "lf.ply", &ascii("3", "\n"))).unwrap();
    let crlf = read_points(&write(dir.path(), "crlf.ply", &ascii("3", "\r\n"))).unwrap();
    assert_eq!(crlf, lf);
    let lf = read_points(&write(dir.path(), "lfb.ply", &binary("3", "\n"))).unwrap();
    let crlf = read_points(&write(dir.path(), "crlfb.ply", &binary("3", "\r\n"))).unwrap();
    assert_eq!(crlf, lf);
    assert_eq!(lf, PTS.to_vec());
}

#[test]
fn a_count_larger_than_the_file_is_refused_naming_file_and_count() {
    let dir = tempfile::tempdir().unwrap();
    // 4e9 vertices would need 4e9 × 12 bytes of points: refused from the file size alone.
    for (name, bytes) in [
        ("huge_ascii.ply", ascii("4000000000", "\n")),
        ("huge_bin.ply", binary("4000000000", "\n")),
    ] {
        let p = write(dir.path(), name, &bytes);
        let (e, largest) = error_and_largest_alloc(&p);
        assert!(
            e.contains(name) && e.contains("element vertex 4000000000"),
            "{e}"
        );
        assert!(
            largest < 1 << 20,
            "{name}: allocated {largest} bytes at once"
        );
    }
    // u64::MAX × 17 bytes overflows: still a clean error, not a capacity-overflow panic.
    for (name, bytes) in [
        ("max_ascii.ply", ascii("18446744073709551615", "\n")),
        ("max_bin.ply", binary("18446744073709551615", "\n")),
    ] {
        let p = write(dir.path(), name, &bytes);
        let e = error(&p);
        assert!(
            e.contains(name) && e.contains("18446744073709551615"),
            "{e}"
        );
    }
    let p = write(dir.path(), "over.ply", &ascii("18446744073709551616", "\n"));
    let e = error(&p);
    assert!(e.contains("over.ply") && e.contains("bad count"), "{e}");
}

#[test]
fn a_truncated_binary_body_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = binary("3", "\n");
    b.pop();
    let p = write(dir.path(), "short.ply", &b);
    let e = error(&p);
    // 3 vertices × (4 + 4 + 8 + 1) bytes.
    assert!(
        e.contains("short.ply") && e.contains("need 51 bytes") && e.contains("holds 50"),
        "{e}"
    );
    // One vertex fewer than declared is fine for the count check but not for ASCII parsing.
    let p = write(dir.path(), "few.ply", &ascii("4", "\n"));
    let e = error(&p);
    assert!(e.contains("expected 4 vertices, found 3"), "{e}");
}

#[cfg(feature = "cli")]
#[test]
fn icp_command_refuses_a_huge_count_and_reads_crlf() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(dir.path(), "good.ply", &ascii("3", "\r\n"));
    let huge = write(
        dir.path(),
        "huge.ply",
        &binary("18446744073709551615", "\r\n"),
    );
    let o = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args(["icp", huge.to_str().unwrap(), good.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{e}");
    assert!(
        e.contains("huge.ply") && e.contains("element vertex 18446744073709551615"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    // The CRLF file is read: registering it onto itself runs and converges.
    let o = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args(["icp", good.to_str().unwrap(), good.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["fitness"].as_f64().unwrap() > 0.99, "{v}");
}

#[test]
fn each_header_fault_is_named_for_what_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let xyz = "property float x\nproperty float y\nproperty float z\n";
    let body = format!("element vertex 1\n{xyz}end_header\n0 0 0\n");
    let cases: [(&str, Vec<u8>, &str); 12] = [
        ("empty", Vec::new(), "the file is empty"),
        ("png", b"\x89PNG\r\n\x1a\n\xff\xfe".to_vec(), "the first line is not `ply`"),
        ("unversioned", format!("ply\nformat ascii\n{body}").into(), "line 2 `format ascii`: expected `format ascii 1.0`"),
        ("version", format!("ply\nformat ascii 2.0\n{body}").into(), "PLY version `2.0`; expected 1.0"),
        ("two_formats", format!("ply\nformat ascii 1.0\nformat ascii 1.0\n{body}").into(), "line 3 `format ascii 1.0`: a second format line"),
        ("no_count", format!("ply\nformat ascii 1.0\nelement vertex\n{xyz}end_header\n").into(), "line 3 `element vertex`: expected `element NAME COUNT`"),
        ("extra_word", format!("ply\nformat ascii 1.0\nelement vertex 1 2\n{xyz}end_header\n").into(), "expected `element NAME COUNT`"),
        ("typo", format!("ply\nformat ascii 1.0\nelment vertex 1\n{xyz}end_header\n").into(), "line 3 `elment vertex 1`: unknown keyword `elment`"),
        ("twice_x", format!("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n{xyz}end_header\n0 0 0 0\n").into(), "element `vertex` already has a property `x`"),
        ("two_vertex", format!("ply\nformat ascii 1.0\n{}element vertex 1\nproperty float x\nend_header\n", body.replace("end_header\n0 0 0\n", "")).into(), "a second `element vertex`"),
        ("no_end", "ply\nformat ascii 1.0\nelement vertex 1\n".into(), "the header ends without an `end_header` line"),
        ("no_format", format!("ply\n{body}").into(), "the header has no `format` line"),
    ];
    for (name, bytes, want) in cases {
        let e = error(&write(dir.path(), &format!("{name}.ply"), &bytes));
        assert!(
            e.contains(&format!("{name}.ply")) && e.contains(want),
            "{name}: {e}"
        );
    }
    // `ply` with trailing blanks and CRLF is still a PLY file.
    let p = write(
        dir.path(),
        "blank.ply",
        format!("ply \r\nformat ascii 1.0\n{body}").as_bytes(),
    );
    assert_eq!(read_points(&p).unwrap(), vec![[0.0; 3]]);
}
