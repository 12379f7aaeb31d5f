//! `ulag replay` and its library: every row of a run of every mode (a custom one included)
//! replays bit for bit; a custom mode's run is refused without its retargeter; a tampered
//! row is a mismatch naming its column; the rows of a conveyor run on a camera stream are
//! selected by belt speed and camera and replay bit for bit, an episode's key naming its
//! speed where the run has several; bad input (no run, another version, a key or filters
//! the run lacks, an output that exists or cannot be written) is refused, leaving nothing
//! behind; `--rerun` without the `rerun` feature is refused.
#![cfg_attr(not(feature = "cli"), allow(unused))]

use std::path::Path;

use ulag::backend::CpuBackend;
use ulag::experiment::grid::{run_grid, GridOptions, GridSpec};
use ulag::experiment::replay::{entry_name, ReplayOutputs, RunToReplay, Selection};
use ulag::{Error, Mode, Model, Outcome};

#[allow(dead_code)]
#[path = "../examples/custom_retargeter.rs"]
mod example;

#[cfg(feature = "cli")]
#[path = "common/cli.rs"]
mod cli_run;

/// A run by `model` of `modes` × `shifts_cm` × `lags_ms` × `seeds` seeds into `dir`.
fn run(
    dir: &Path,
    model: &Model,
    modes: Vec<Mode>,
    shifts_cm: &[f64],
    lags_ms: &[f64],
    seeds: u32,
) {
    let grid = GridSpec {
        modes,
        shifts_cm: shifts_cm.to_vec(),
        lags_ms: lags_ms.to_vec(),
        seeds,
        ..GridSpec::paper()
    };
    run_grid(
        model,
        &CpuBackend,
        &grid,
        &GridOptions::new(dir, &CpuBackend),
    )
    .unwrap();
}

/// A run of every built-in mode into `dir`: shifts 0 and 10 cm, lags 0 and 100 ms, seeds
/// 0..4 (uar-pf/10/100/3 ends in guard_fallback).
fn small_run(dir: &Path) {
    let model = Model::new(ulag::Config::default()).unwrap();
    run(
        dir,
        &model,
        Mode::ALL.to_vec(),
        &[0.0, 10.0],
        &[0.0, 100.0],
        4,
    );
}

/// A fresh temporary directory and the run that `make` writes into its `run/`.
fn run_in(make: fn(&Path)) -> (tempfile::TempDir, std::path::PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    make(&dir);
    (t, dir)
}

/// Every replayed row is its stored row bit for bit, the measured compute time left out.
fn assert_bit_for_bit(done: &[ulag::experiment::replay::Replayed]) {
    for d in done {
        assert_eq!(d.agreement, ulag::experiment::replay::Agreement::BitForBit);
        let (mut a, mut b) = (d.stored.clone(), d.replayed.clone());
        a.retarget_compute_ms = 0.0;
        b.retarget_compute_ms = 0.0;
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{}", d.name);
    }
}

fn all() -> Selection {
    Selection {
        limit: None,
        ..Selection::default()
    }
}

#[test]
fn every_row_of_every_mode_replays_bit_for_bit() {
    let (_t, dir) = run_in(small_run);
    let run = RunToReplay::open(&dir).unwrap();
    assert!(run.exact());
    let rows = run.select(&all()).unwrap();
    // Every built-in mode, 2 shifts x 2 lags x 4 seeds.
    let n = Mode::ALL.len() * 16;
    assert_eq!(rows.len(), n);
    let done = run
        .replay(&run.model().unwrap(), &rows, &ReplayOutputs::default())
        .unwrap();
    assert_eq!(done.len(), n);
    assert_bit_for_bit(&done);
    let modes: std::collections::BTreeSet<String> =
        done.iter().map(|d| d.stored.mode.to_string()).collect();
    assert_eq!(modes.len(), Mode::ALL.len());
    // The guard_fallback episode the README shows, selected by its key.
    let one = run
        .select(&Selection::episode("uar-pf/10/100/3").unwrap())
        .unwrap();
    assert_eq!(one[0].outcome, Outcome::GuardFallback);
    assert_eq!(entry_name(&one[0]), "uar-pf_10cm_100ms_seed3");
}

/// A conveyor run into `dir` on the CPU backend: `nearest` and `uar-pf-cv`, shift 0, lag 0,
/// belts of 0 and 5 cm/s (travel 6 cm), the stream preset's camera at latencies fixed:66 and
/// uniform:100:250 with every-frame updates, seeds 0 and 1: 16 episodes.
fn conveyor_run(dir: &Path) {
    use ulag::sim::stream::LatencySpec;
    let preset = GridSpec::conveyor_preset();
    let grid = GridSpec {
        modes: vec![Mode::Nearest, Mode::UarPfCv],
        shifts_cm: vec![0.0],
        speeds_cm_s: vec![0.0, 5.0],
        latencies: vec![
            LatencySpec::Fixed { ms: 66.0 },
            LatencySpec::Uniform {
                min: 100.0,
                max: 250.0,
            },
        ],
        seeds: 2,
        ..preset
    };
    let model = Model::new(ulag::Config::default()).unwrap();
    let opts = GridOptions::new(dir, &CpuBackend);
    run_grid(&model, &CpuBackend, &grid, &opts).unwrap();
}

#[test]
fn a_conveyor_runs_rows_are_selected_by_speed_and_camera_and_replay_bit_for_bit() {
    let (t, dir) = run_in(conveyor_run);
    let run = RunToReplay::open(&dir).unwrap();
    assert_eq!(run.rows().count(), 16);
    let mut sel = all();
    sel.speed_cm_s = Some(5.0);
    sel.camera.latency = Some("uniform:100:250".into());
    let rows = run.select(&sel).unwrap();
    assert_eq!(rows.len(), 4, "2 modes x 2 seeds");
    for r in &rows {
        assert_eq!(
            (r.speed_cm_s, r.latency.as_deref()),
            (5.0, Some("uniform:100:250"))
        );
    }
    let outputs = ReplayOutputs {
        trace: Some(t.path().join("traces")),
        ..ReplayOutputs::default()
    };
    let done = run.replay(&run.model().unwrap(), &rows, &outputs).unwrap();
    assert_bit_for_bit(&done);
    for d in &done {
        assert!(d.name.contains("_belt5cm-s_"), "{}", d.name);
        assert!(t
            .path()
            .join("traces")
            .join(format!("{}.csv", d.name))
            .is_file());
    }
    // Still cubes: speed 0 selects the other half.
    sel.speed_cm_s = Some(0.0);
    assert!(run
        .select(&sel)
        .unwrap()
        .iter()
        .all(|r| r.speed_cm_s == 0.0));
}

#[test]
fn an_episode_of_a_run_of_several_speeds_names_its_speed() {
    let (_t, dir) = run_in(conveyor_run);
    let run = RunToReplay::open(&dir).unwrap();
    let mut one = Selection::episode("uar-pf-cv/0/0/1").unwrap();
    one.camera.latency = Some("fixed:66".into());
    let e = run.select(&one).unwrap_err();
    assert!(
        matches!(e, Error::AmbiguousEpisode { count: 2, .. }),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("2 episodes match uar-pf-cv/0/0/1 latency=fixed:66, one per belt speed of the run; name it too (speed_cm_s: 0, 5)"),
        "{text}"
    );
    one.speed_cm_s = Some(5.0);
    let rows = run.select(&one).unwrap();
    assert_eq!((rows.len(), rows[0].speed_cm_s, rows[0].seed), (1, 5.0, 1));
    // Neither speed nor camera named: both tell the rows apart.
    let e = run
        .select(&Selection::episode("uar-pf-cv/0/0/1").unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("4 episodes match uar-pf-cv/0/0/1, one per belt speed and camera of the run; name it too (speed_cm_s: 0, 5; period_ms, latency, updates, drop_prob, hold_prob)"),
        "{e}"
    );
    // A speed the run does not have: nothing matches, and the run's speeds are listed.
    one.speed_cm_s = Some(7.0);
    let e = run.select(&one).unwrap_err();
    assert!(matches!(e, Error::NoSuchEpisode { .. }), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("no episode uar-pf-cv/0/0/1 speed_cm_s=7 latency=fixed:66")
            && e.contains("; speeds_cm_s 0, 5"),
        "{e}"
    );
    let mut sel = all();
    sel.speed_cm_s = Some(2.0);
    let e = run.select(&sel).unwrap_err().to_string();
    assert!(
        e.contains("no episode matches speed_cm_s=2 (") && e.contains("; speeds_cm_s 0, 5)"),
        "{e}"
    );
}

#[cfg(feature = "cli")]
#[test]
fn the_command_selects_a_conveyor_runs_rows_by_speed_and_camera() {
    use cli_run::{fails_with, ok, ulag};
    let (_t, dir) = run_in(conveyor_run);
    let d = dir.to_str().unwrap();
    let o = ok(&[
        "replay",
        d,
        "--speed-cm-s",
        "5",
        "--latency",
        "fixed:66",
        "--mode",
        "nearest",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("nearest ")).collect();
    assert_eq!(rows.len(), 2, "{out}");
    assert!(out.lines().next().unwrap().contains("speed_cm_s"), "{out}");
    for r in rows {
        let cells: Vec<&str> = r.split_whitespace().collect();
        assert_eq!(&cells[1..6], ["0", "0", cells[3], "5", "33.3"], "{r}");
        assert!(r.contains("fixed:66"), "{r}");
    }
    assert!(out.contains("bit for bit"), "{out}");
    let o = ok(&[
        "replay",
        d,
        "--episode",
        "nearest/0/0/0",
        "--speed-cm-s",
        "0",
        "--latency",
        "fixed:66",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        out.lines().filter(|l| l.starts_with("nearest ")).count(),
        1,
        "{out}"
    );
    let o = ulag(&[
        "replay",
        d,
        "--episode",
        "nearest/0/0/0",
        "--latency",
        "fixed:66",
    ]);
    fails_with(&o, &["one per belt speed of the run", "speed_cm_s: 0, 5"]);
    let o = ulag(&["replay", d, "--speed-cm-s", "7"]);
    fails_with(&o, &["no episode matches speed_cm_s=7", "speeds_cm_s 0, 5"]);
    let o = ulag(&["replay", d, "--speed-cm-s", "fast"]);
    fails_with(&o, &["--speed-cm-s"]);
}

#[test]
fn a_custom_mode_replays_with_its_retargeter_and_is_refused_without() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    let model = example::model().unwrap();
    let custom = vec![Mode::custom("nearest-hover").unwrap()];
    run(&dir, &model, custom, &[4.0], &[200.0], 2);
    let run = RunToReplay::open(&dir).unwrap();
    let rows = run.select(&all()).unwrap();
    let e = run
        .replay(&run.model().unwrap(), &rows, &ReplayOutputs::default())
        .unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, Error::UnregisteredRetargeter { .. }), "{e}");
    assert!(
        text.contains("`nearest-hover`") && text.contains("not registered"),
        "{text}"
    );
    let with = run
        .model()
        .unwrap()
        .with_retargeter(
            "nearest-hover",
            example::HigherHover {
                extra_hover_m: 0.01,
            },
        )
        .unwrap();
    let done = run.replay(&with, &rows, &ReplayOutputs::default()).unwrap();
    assert_eq!(done.len(), 2);
}

#[test]
fn a_row_that_replays_differently_is_a_mismatch_naming_its_columns() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    let model = Model::new(ulag::Config::default()).unwrap();
    run(&dir, &model, vec![Mode::Nearest], &[4.0], &[200.0], 1);
    let csv = dir.join("episodes.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let ticks = header.iter().position(|c| *c == "ticks").unwrap();
    let compute = header
        .iter()
        .position(|c| *c == "retarget_compute_ms")
        .unwrap();
    let mut row: Vec<String> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    let stored_ticks = row[ticks].clone();
    row[ticks] = "1".into();
    row[compute] = "123.0".into();
    std::fs::write(&csv, format!("{}\n{}\n", header.join(","), row.join(","))).unwrap();
    let run = RunToReplay::open(&dir).unwrap();
    let rows = run.select(&all()).unwrap();
    let out = t.path().join("traces");
    let outputs = ReplayOutputs {
        trace: Some(out.clone()),
        ..ReplayOutputs::default()
    };
    let e = run
        .replay(&run.model().unwrap(), &rows, &outputs)
        .unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, Error::ReplayMismatch { .. }), "{e}");
    assert!(
        text.contains(&format!("ticks: stored 1, replayed {stored_ticks}")),
        "{text}"
    );
    assert!(
        !text.contains("retarget_compute_ms"),
        "the measured column is left out: {text}"
    );
    assert!(!out.exists(), "nothing written");
    assert_eq!(
        std::fs::read_dir(t.path()).unwrap().count(),
        1,
        "no temporary left"
    );
}

#[test]
fn outputs_hold_one_entry_per_episode_named_by_its_key() {
    let (t, dir) = run_in(small_run);
    let run = RunToReplay::open(&dir).unwrap();
    let sel = Selection {
        mode: Some("icp".into()),
        shift_cm: Some(10.0),
        limit: Some(3),
        ..Selection::default()
    };
    let rows = run.select(&sel).unwrap();
    assert_eq!(rows.len(), 3);
    let outputs = ReplayOutputs {
        trace: Some(t.path().join("traces")),
        dump_frames: Some(t.path().join("dumps")),
        rerun: None,
    };
    let done = run.replay(&run.model().unwrap(), &rows, &outputs).unwrap();
    for d in &done {
        let trace = t.path().join("traces").join(format!("{}.csv", d.name));
        let ticks = std::fs::read_to_string(trace).unwrap().lines().count() - 1;
        assert_eq!(ticks as u32, d.replayed.ticks);
        assert!(t
            .path()
            .join("dumps")
            .join(&d.name)
            .join("retarget.json")
            .is_file());
    }
    // An output that exists is refused before anything runs, and nothing is left.
    let e = run
        .replay(&run.model().unwrap(), &rows, &outputs)
        .unwrap_err();
    assert!(matches!(e, Error::OutputExists { .. }), "{e}");
    let names: Vec<_> = std::fs::read_dir(t.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 3, "{names:?}");
}

#[test]
fn bad_input_is_refused_naming_it() {
    let t = tempfile::tempdir().unwrap();
    let nowhere = t.path().join("nowhere");
    let e = RunToReplay::open(&nowhere).unwrap_err();
    assert!(e.to_string().contains("nowhere: no such directory"), "{e}");
    std::fs::create_dir(&nowhere).unwrap();
    let e = RunToReplay::open(&nowhere).unwrap_err();
    assert!(e.to_string().contains("no run.json in it"), "{e}");

    let dir = t.path().join("run");
    small_run(&dir);
    let run = RunToReplay::open(&dir).unwrap();
    let e = run
        .select(&Selection::episode("uar-pf/7/100/3").unwrap())
        .unwrap_err();
    assert!(matches!(e, Error::NoSuchEpisode { .. }), "{e}");
    assert!(
        e.to_string().contains("no episode uar-pf/7/100/3")
            && e.to_string().contains("shifts_cm 0, 10"),
        "{e}"
    );
    let sel = Selection {
        outcome: Some(Outcome::Timeout),
        lag_ms: Some(100.0),
        ..Selection::default()
    };
    let e = run.select(&sel).unwrap_err();
    assert!(
        e.to_string()
            .contains("no episode matches outcome=timeout lag_ms=100"),
        "{e}"
    );

    // An output under a file cannot be written: refused, nothing left.
    let rows = run
        .select(&Selection::episode("icp/0/0/0").unwrap())
        .unwrap();
    let file = t.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let outputs = ReplayOutputs {
        trace: Some(file.join("traces")),
        ..ReplayOutputs::default()
    };
    let e = run
        .replay(&run.model().unwrap(), &rows, &outputs)
        .unwrap_err();
    assert!(e.to_string().contains("a-file/traces"), "{e}");

    // Another crate version wrote it.
    let json = dir.join("run.json");
    let text = std::fs::read_to_string(&json).unwrap();
    let version = format!("\"crate_version\": \"{}\"", env!("CARGO_PKG_VERSION"));
    std::fs::write(
        &json,
        text.replace(&version, "\"crate_version\": \"0.0.1\""),
    )
    .unwrap();
    let e = RunToReplay::open(&dir).unwrap_err();
    assert!(matches!(e, Error::ReplayVersion { .. }), "{e}");
    assert!(e.to_string().contains("written by ulag 0.0.1"), "{e}");
}

#[cfg(feature = "cli")]
#[test]
fn the_command_prints_the_selected_rows_and_refuses_bad_input() {
    use cli_run::{fails_with, ok, ulag};
    let (t, dir) = run_in(small_run);
    let d = dir.to_str().unwrap();
    let o = ok(&[
        "replay",
        d,
        "--mode",
        "uar-pf",
        "--outcome",
        "guard_fallback",
        "--limit",
        "2",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        out.lines().filter(|l| l.starts_with("uar-pf ")).count(),
        1,
        "{out}"
    );
    assert!(
        out.contains("guard_fallback") && out.contains("bit for bit"),
        "{out}"
    );
    let o = ulag(&["replay", d, "--episode", "uar-pf/7/100/3"]);
    fails_with(&o, &["no episode uar-pf/7/100/3"]);
    let o = ulag(&["replay", d, "--episode", "uar-pf/7/100"]);
    fails_with(&o, &["MODE/SHIFT_CM/LAG_MS/SEED"]);
    let o = ulag(&["replay", d, "--mode", "icp", "--shift-cm", "3"]);
    fails_with(&o, &["no episode matches mode=icp shift_cm=3"]);
    let o = ulag(&["replay", t.path().join("none").to_str().unwrap()]);
    fails_with(&o, &["none: no such directory"]);
}

#[cfg(all(feature = "cli", not(feature = "rerun")))]
#[test]
fn rerun_without_the_feature_is_refused_saying_how_to_enable_it() {
    use cli_run::{fails_with, ulag};
    let t = tempfile::tempdir().unwrap();
    let rrd = t.path().join("ep.rrd");
    let o = ulag(&["episode", "--rerun", rrd.to_str().unwrap()]);
    fails_with(
        &o,
        &["--rerun", "without Rerun recordings", "--features rerun"],
    );
    let o = ulag(&[
        "replay",
        t.path().to_str().unwrap(),
        "--rerun",
        rrd.to_str().unwrap(),
    ]);
    fails_with(&o, &["--rerun", "--features rerun"]);
    assert!(!rrd.exists());
}
