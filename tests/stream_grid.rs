//! The camera axes on the command line: `ulag grid`'s `--period-ms`, `--latencies`,
//! `--updates`, `--drop-prob`, `--hold-prob` and `--preset stream` reach every row of
//! `episodes.csv`, the config's `[stream]` keys give their defaults, bad values and refused
//! combinations are errors naming the flag before anything runs, a stream grid resumes and
//! merges from shards to the rows of a clean run, and `ulag episode` and `ulag bench grid`
//! take the same camera.
#![cfg(feature = "cli")]

use std::path::Path;

#[path = "common/cli.rs"]
mod cli_run;
use cli_run::{
    arg, fails_with, ok, ok_grid, refused_grid as refused, resumes_and_merges_to_the_whole, rows,
    ulag,
};

/// A small stream grid: `nearest` at shift 0 on a 30 Hz camera, 2 latencies × 2 update
/// policies × 2 seeds (8 episodes).
const STREAM: [&str; 18] = [
    "--modes",
    "nearest",
    "--shifts-cm",
    "0",
    "--period-ms",
    "33.3",
    "--latencies",
    "fixed:66,uniform:100:250",
    "--updates",
    "once, every-frame",
    "--drop-prob",
    "0.02",
    "--hold-prob",
    "0.1",
    "--seeds",
    "2",
    "--backend",
    "cpu",
];

/// The cells of `columns` of every row of `dir`, joined by spaces.
fn cells(dir: &Path, columns: &[&str]) -> Vec<String> {
    rows(dir)
        .iter()
        .map(|r| {
            let v: Vec<&str> = columns.iter().map(|c| r[*c].as_str()).collect();
            v.join(" ")
        })
        .collect()
}

#[test]
fn the_camera_axes_reach_every_row_in_canonical_order() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("stream");
    ok_grid(&d, &STREAM);
    let columns = [
        "lag_ms",
        "period_ms",
        "latency",
        "updates",
        "drop_prob",
        "hold_prob",
        "seed",
    ];
    let mut expected = Vec::new();
    for latency in ["fixed:66", "uniform:100:250"] {
        for updates in ["once", "every-frame"] {
            for seed in 0..2 {
                expected.push(format!("0.0 33.3 {latency} {updates} 0.02 0.1 {seed}"));
            }
        }
    }
    assert_eq!(cells(&d, &columns), expected);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run.json")).unwrap()).unwrap();
    let g = &run["grid"];
    assert_eq!(
        g["lags_ms"],
        serde_json::json!([0.0]),
        "lag 0 with a stream"
    );
    assert_eq!(
        g["latencies"],
        serde_json::json!(["fixed:66", "uniform:100:250"])
    );
    assert_eq!(g["updates"], serde_json::json!(["once", "every-frame"]));
    // A run on demand holds the paper's camera in the same columns.
    let p = t.path().join("paper");
    ok_grid(&p, &cli_run::one_cell("1")[..]);
    assert_eq!(
        cells(&p, &columns[1..6]),
        ["0.0  once 0.0 0.0"],
        "period_ms 0, an empty latency"
    );
}

#[test]
fn the_configs_stream_keys_are_the_default_camera_and_flags_override_them() {
    let t = tempfile::tempdir().unwrap();
    let set = [
        "--set",
        "stream.period_ms=50",
        "--set",
        "stream.latency=normal:80:10",
        "--set",
        "stream.drop_prob=0.05",
    ];
    let grid = ["--modes", "none", "--shifts-cm", "0", "--seeds", "1"];
    let a = t.path().join("a");
    ok_grid(&a, &[&grid[..], &set].concat());
    let columns = ["lag_ms", "period_ms", "latency", "drop_prob"];
    assert_eq!(cells(&a, &columns), ["0.0 50.0 normal:80:10 0.05"]);
    let b = t.path().join("b");
    let flags = ["--latencies", "fixed:30", "--drop-prob", "0,0.1"];
    ok_grid(&b, &[&grid[..], &set, &flags].concat());
    assert_eq!(
        cells(&b, &columns),
        ["0.0 50.0 fixed:30 0.0", "0.0 50.0 fixed:30 0.1"]
    );
}

#[test]
fn the_stream_preset_is_overridden_by_the_flags_beside_it() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("preset");
    let args = [
        "--preset",
        "stream",
        "--seeds",
        "1",
        "--modes",
        "nearest",
        "--shifts-cm",
        "4",
        "--backend",
        "cpu",
    ];
    ok_grid(&d, &args);
    let got = cells(
        &d,
        &[
            "mode",
            "shift_cm",
            "period_ms",
            "latency",
            "updates",
            "drop_prob",
        ],
    );
    let mut expected = Vec::new();
    for latency in ["fixed:66", "lognormal:100:0.5", "uniform:100:250"] {
        for updates in ["once", "every-frame"] {
            expected.push(format!("nearest 4.0 33.3 {latency} {updates} 0.02"));
        }
    }
    assert_eq!(got, expected);
    // The cap counts every axis of the preset (its 180 cells).
    let o = ulag(&[
        "grid",
        "--preset",
        "stream",
        "--seeds",
        "60000",
        "--out",
        arg(&t.path().join("never")),
        "--quiet",
    ]);
    fails_with(
        &o,
        &["--seeds: 5 modes × 6 shifts × 1 lags × 3 latencies × 2 update policies × 60000 seeds = 10800000 episodes"],
    );
}

#[test]
fn a_stream_grid_resumes_and_merges_from_shards_to_the_rows_of_a_clean_run() {
    let t = tempfile::tempdir().unwrap();
    // Resume: a run that lost rows runs them again; shards merge to the whole run.
    let shards = resumes_and_merges_to_the_whole(t.path(), &STREAM, 3);
    let dirs: Vec<&str> = shards.iter().map(|d| arg(d)).collect();
    // Another camera is another grid: its run is not resumed with these flags' rows.
    let other = t.path().join("other");
    ok_grid(&other, &[&STREAM[..], &["--shard", "0/3"]].concat());
    let info = std::fs::read_to_string(other.join("run.json")).unwrap();
    std::fs::write(
        other.join("run.json"),
        info.replace("\"fixed:66\"", "\"fixed:67\""),
    )
    .unwrap();
    let mix = [dirs[0], dirs[1], arg(&other)];
    fails_with(
        &ulag(&[&["merge"], &mix[..], &["--out", arg(&t.path().join("mix"))]].concat()),
        &["different config or grid"],
    );
}

#[test]
fn bad_camera_values_are_refused_naming_the_flag_and_what_was_expected() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("x");
    let empty = t.path().join("empty.csv");
    std::fs::write(&empty, "latency_ms\n").unwrap();
    let negative = t.path().join("negative.csv");
    std::fs::write(&negative, "latency_ms\n60\n-3\n").unwrap();
    let (empty, negative) = (
        format!("empirical:{}", empty.display()),
        format!("empirical:{}", negative.display()),
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--latencies", "fixed"], "'--latencies <SPEC>': latency `fixed`: expected `fixed:MS`"),
        (vec!["--latencies", "fixed:nan"], "'--latencies <SPEC>': latency `fixed:nan`: expected `fixed:MS` with finite numbers"),
        (vec!["--latencies", "fixed:-5"], "MS in 0 ..= 10000 ms, not -5"),
        (vec!["--latencies", "uniform:250:100"], "MIN ≤ MAX, not 250 > 100"),
        (vec!["--latencies", "lognormal:100:0"], "SIGMA, the standard deviation of the log, in (0, 5], not 0"),
        (vec!["--latencies", "gamma:1:2"], "expected fixed:MS, uniform:MIN:MAX"),
        (vec!["--latencies", "empirical:/no/such.csv"], "expected a readable CSV file of latencies in ms"),
        (vec!["--latencies", &empty], "holds no latency"),
        (vec!["--latencies", &negative], "row 3: -3: expected a latency in 0 ..= 10000 ms"),
        (vec!["--updates", "sometimes"], "'--updates <POLICY>': update policy `sometimes` is unknown: expected once or every-frame"),
        (vec!["--drop-prob", "1", "--period-ms", "33.3"], "--drop-prob 1: expected a probability in [0, 1)"),
        (vec!["--hold-prob", "nan", "--period-ms", "33.3"], "--hold-prob NaN: expected a probability in [0, 1)"),
        (vec!["--drop-prob", "-0.1"], "--drop-prob -0.1: expected a probability in [0, 1)"),
        (vec!["--period-ms", "-5"], "--period-ms -5: expected 0 (on demand) or a frame period above 0"),
        (vec!["--period-ms", "nan"], "--period-ms NaN: expected 0 (on demand)"),
        (vec!["--period-ms", "5"], "--period-ms 5: expected 0 (on demand) or a frame period of 10 ..= 1000 ms"),
        (vec!["--period-ms", "33.33333"], "--period-ms 33.33333: not a whole number of microseconds"),
        (vec!["--period-ms", "33.3,33.3"], "--period-ms: 33.3 is given twice"),
        (vec!["--latencies", "fixed:66,fixed:66.0", "--period-ms", "33.3"], "--latencies: fixed:66 is given twice"),
        (vec!["--latencies", "fixed:66"], "--latencies fixed:66 needs a camera stream, and --period-ms holds 0"),
        (vec!["--latencies", "fixed:66", "--period-ms", "0,33.3"], "--latencies fixed:66 needs a camera stream"),
        (vec!["--updates", "every-frame"], "--updates every-frame needs a camera stream"),
        (vec!["--drop-prob", "0.02"], "--drop-prob 0.02 needs a camera stream"),
        (vec!["--hold-prob", "0.5"], "--hold-prob 0.5 needs a camera stream"),
        (vec!["--lags-ms", "0,100", "--period-ms", "33.3"], "--lags-ms 100 with --period-ms 33.3: a lag is the paper's hold"),
        (vec!["--lags-ms", "100", "--latencies", "fixed:66"], "--lags-ms 100 with --latencies fixed:66"),
        (vec!["--preset", "stream", "--lags-ms", "200"], "--lags-ms 200 with --period-ms 33.3"),
        (vec!["--preset", "stream", "--period-ms", "0"], "--latencies fixed:66 needs a camera stream"),
        (vec!["--set", "stream.latency=fixed:66"], "`stream.latency` = fixed:66 needs a camera stream"),
    ];
    for (args, needle) in cases {
        refused(&d, &args, needle);
    }
}

#[test]
fn ulag_episode_takes_the_camera_and_refuses_it_naming_the_flag() {
    let stream = [
        "episode",
        "--backend",
        "cpu",
        "--json",
        "--period-ms",
        "33.3",
        "--latency",
        "lognormal:100:0.5",
        "--updates",
        "every-frame",
        "--drop-prob",
        "0.02",
        "--hold-prob",
        "0.1",
    ];
    let o = ok(&stream);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["lag_ms"], 0.0, "lag 0 with a stream: {r}");
    assert_eq!(
        (&r["period_ms"], &r["latency"], &r["updates"]),
        (
            &33.3.into(),
            &"lognormal:100:0.5".into(),
            &"every-frame".into()
        )
    );
    assert_eq!(
        (&r["drop_prob"], &r["hold_prob"]),
        (&0.02.into(), &0.1.into())
    );
    let o = ok(&["episode", "--backend", "cpu", "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (&r["lag_ms"], &r["period_ms"]),
        (&200.0.into(), &0.0.into())
    );
    assert!(r["latency"].is_null(), "{r}");
    for (args, needle) in [
        (
            vec!["--latency", "fixed:66"],
            "--latency fixed:66 needs a camera stream: give --period-ms above 0",
        ),
        (
            vec!["--updates", "every-frame"],
            "--updates every-frame needs a camera stream",
        ),
        (
            vec!["--drop-prob", "0.5"],
            "--drop-prob 0.5 needs a camera stream",
        ),
        (
            vec!["--period-ms", "5"],
            "--period-ms 5: expected 0 (on demand) or a frame period of 10 ..= 1000 ms",
        ),
        (
            vec!["--period-ms", "33.3", "--hold-prob", "1"],
            "--hold-prob 1: expected a probability in [0, 1)",
        ),
        (
            vec!["--period-ms", "33.3", "--lag-ms", "100"],
            "--lag-ms 100 with --period-ms 33.3",
        ),
        (
            vec!["--latency", "uniform:3:1"],
            "'--latency <SPEC>': latency `uniform:3:1`: expected MIN ≤ MAX",
        ),
        (vec!["--updates", "twice"], "'--updates <POLICY>'"),
    ] {
        let o = ulag(&[&["episode", "--backend", "cpu"][..], &args].concat());
        let e = fails_with(&o, &[needle]);
        assert!(!e.contains("panicked"), "{e}");
    }
}

#[test]
fn bench_grid_times_the_cells_of_a_camera() {
    let bench = [
        "bench",
        "grid",
        "--backend",
        "cpu",
        "--sizes",
        "12",
        "--threads",
        "1",
    ];
    let camera = ["--period-ms", "33.3", "--latencies", "fixed:66"];
    let o = ok(&[&bench[..], &camera].concat());
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        out.starts_with("30 cells (modes none,nearest,icp,uar,uar-pf, shifts_cm 0,2,4,6,8,10, lags_ms 0, period_ms 33.3, latencies fixed:66, updates once,")
            && out.contains("with ceil(size/30) seeds"),
        "{out}"
    );
    let line = out
        .lines()
        .find(|l| l.trim_end().ends_with("cpu"))
        .expect(&out);
    let cols: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(&cols[..2], ["1", "30"], "one seed, 30 episodes: {line}");
    let o = ok(&bench);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        out.starts_with(
            "the paper's cells (5 modes x 6 shifts x 5 lags) with ceil(size/150) seeds"
        ),
        "{out}"
    );
    fails_with(
        &ulag(&[&bench[..], &["--updates", "every-frame"]].concat()),
        &["--updates every-frame needs a camera stream"],
    );
    fails_with(
        &ulag(&["bench", "--period-ms", "33.3"]),
        &["go with `ulag bench grid` only"],
    );
}
