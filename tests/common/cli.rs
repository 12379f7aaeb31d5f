//! Running the `ulag` binary from the integration tests: a run, a run that must succeed or
//! fail, and the small grid most of them run. A test file includes it with
//! `#[cfg(feature = "cli")] #[path = "common/cli.rs"] mod cli_run;` (the binary exists only
//! with the `cli` feature).
// Each test file uses only some of these.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// `ulag args`, run in `cwd` (the test's own working directory when `None`).
pub fn ulag_in(cwd: Option<&Path>, args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ulag"));
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    c.args(args).output().expect("run ulag")
}

/// `ulag args` in the test's working directory.
pub fn ulag(args: &[&str]) -> Output {
    ulag_in(None, args)
}

/// The run's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `ulag args`, which must succeed (else the test fails with its stderr).
pub fn ok(args: &[&str]) -> Output {
    let o = ulag(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    o
}

/// The run must have failed with every one of `needles` in its stderr; returns the stderr.
pub fn fails_with(o: &Output, needles: &[&str]) -> String {
    let e = stderr(o);
    assert!(!o.status.success(), "it succeeded: {e}");
    for n in needles {
        assert!(e.contains(n), "stderr lacks {n:?}: {e}");
    }
    e
}

/// The path as a command-line argument.
pub fn arg(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The grid arguments for `modes` (comma-separated) × shifts 2, 8 cm × lags 0, 300 ms ×
/// `seeds` seeds, quiet: four episodes per mode and seed.
pub const fn grid_args<'a>(modes: &'a str, seeds: &'a str) -> [&'a str; 9] {
    [
        "--modes",
        modes,
        "--shifts-cm",
        "2,8",
        "--lags-ms",
        "0,300",
        "--seeds",
        seeds,
        "--quiet",
    ]
}

/// The grid arguments for one cell (mode none, no shift, no lag) × `seeds` seeds: one episode
/// per seed.
pub const fn one_cell(seeds: &str) -> [&str; 8] {
    [
        "--modes",
        "none",
        "--shifts-cm",
        "0",
        "--lags-ms",
        "0",
        "--seeds",
        seeds,
    ]
}

/// The small grid: modes none and uar-pf, three seeds (24 episodes).
pub const SMALL: [&str; 9] = grid_args("none,uar-pf", "3");

/// `ulag grid --out out` on the SMALL grid with `extra` arguments.
pub fn small_grid(out: &Path, extra: &[&str]) -> Output {
    ulag(&[&["grid", "--out", arg(out)], &SMALL[..], extra].concat())
}

/// `small_grid`, which must succeed.
pub fn ok_small_grid(out: &Path, extra: &[&str]) -> Output {
    let o = small_grid(out, extra);
    assert!(o.status.success(), "grid {extra:?}: {}", stderr(&o));
    o
}

/// `ulag grid --resume dir --quiet`.
pub fn resume(dir: &Path) -> Output {
    ulag(&["grid", "--resume", arg(dir), "--quiet"])
}

/// `ulag grid --out out --quiet` with `args`, which must succeed.
pub fn ok_grid(out: &Path, args: &[&str]) {
    ok(&[&["grid", "--out", arg(out), "--quiet"], args].concat());
}

/// The rows of the CSV file `csv` as maps from column to cell, the columns whose names hold
/// `measured` removed.
pub fn csv_rows(csv: &Path, measured: &[&str]) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut rdr = csv::Reader::from_path(csv).unwrap();
    let header = rdr.headers().unwrap().clone();
    rdr.records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .zip(r.iter())
                .filter(|(h, _)| !measured.iter().any(|m| h.contains(m)))
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

/// The rows of `dir/episodes.csv` as maps from column to cell, the measured column removed.
pub fn rows(dir: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    csv_rows(&dir.join("episodes.csv"), &["retarget_compute_ms"])
}

/// `ulag compare a b` must say the runs agree.
pub fn agree(a: &Path, b: &Path) {
    let o = ok(&["compare", arg(a), arg(b)]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("the runs agree"), "{out}");
}

/// `ulag grid` with `args` must fail before running, naming `needle`, and write nothing.
pub fn refused_grid(dir: &Path, args: &[&str], needle: &str) {
    let o = ulag(&[&["grid", "--out", arg(dir), "--quiet"], args].concat());
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains(needle), "{args:?}: {e}");
    assert!(!e.contains("panicked"), "{args:?}: {e}");
    assert!(!dir.exists(), "{args:?} created the run directory");
}

/// The grid of `args` run whole into `t/whole`; run again with a third of its rows lost and
/// resumed; and run in `shards` shards (`t/s0` …) merged: both give the rows of the whole
/// run, and `ulag compare` says they agree. Returns the shards' directories.
pub fn resumes_and_merges_to_the_whole(
    t: &Path,
    args: &[&str],
    shards: usize,
) -> Vec<std::path::PathBuf> {
    let whole = t.join("whole");
    ok_grid(&whole, args);
    let cut = t.join("cut");
    ok_grid(&cut, args);
    let csv = cut.join("episodes.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let kept: Vec<&str> = text
        .lines()
        .enumerate()
        .filter(|(i, _)| i % 3 != 1)
        .map(|(_, l)| l)
        .collect();
    std::fs::write(&csv, kept.join("\n") + "\n").unwrap();
    ok(&["grid", "--resume", arg(&cut), "--quiet"]);
    assert_eq!(rows(&cut), rows(&whole));
    agree(&whole, &cut);
    let dirs: Vec<_> = (0..shards).map(|k| t.join(format!("s{k}"))).collect();
    for (k, d) in dirs.iter().enumerate() {
        ok_grid(d, &[args, &["--shard", &format!("{k}/{shards}")]].concat());
    }
    let merged = t.join("merged");
    let names: Vec<&str> = dirs.iter().map(|d| arg(d)).collect();
    ok(&[&["merge"], &names[..], &["--out", arg(&merged), "--quiet"]].concat());
    assert_eq!(rows(&merged), rows(&whole));
    agree(&whole, &merged);
    dirs
}
