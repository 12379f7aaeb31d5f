//! The conveyor on the command line: `ulag grid --speeds-cm-s` reaches every row of
//! `episodes.csv`, summaries and pairs are kept apart by speed, a moving grid resumes and
//! merges from shards to the rows of a clean run, the config's `[motion]` keys give the
//! defaults, and bad speeds, travels and reaches are refused naming the flag or key before
//! anything runs.
#![cfg(feature = "cli")]

use std::path::Path;

#[path = "common/cli.rs"]
mod cli_run;
use cli_run::{
    arg, csv_rows, ok, ok_grid, refused_grid as refused, resumes_and_merges_to_the_whole, rows,
};

/// A small moving grid: `nearest` and `uar-pf` at shifts 0 and 2 cm, lag 0, still and at
/// 5 cm/s on a 6 cm belt, 3 seeds (24 episodes).
const MOVING: [&str; 16] = [
    "--modes",
    "nearest,uar-pf",
    "--shifts-cm",
    "0,2",
    "--lags-ms",
    "0",
    "--speeds-cm-s",
    "0, 5",
    "--set",
    "motion.travel_m=0.06",
    "--seeds",
    "3",
    "--backend",
    "cpu",
    "--threads",
    "2",
];

/// The rows of a summary CSV, its measured columns removed.
fn rows_of(csv: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    csv_rows(csv, &["compute", "latency_"])
}

#[test]
fn the_speeds_reach_every_row_and_every_summary() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    ok_grid(&d, &MOVING);
    let r = rows(&d);
    assert_eq!(r.len(), 24);
    // Canonical order: mode, shift, lag, camera, speed, seed.
    let speeds: Vec<&str> = r[..6].iter().map(|r| r["speed_cm_s"].as_str()).collect();
    assert_eq!(speeds, ["0.0", "0.0", "0.0", "5.0", "5.0", "5.0"]);
    for row in &r {
        let moving = row["speed_cm_s"] != "0.0";
        assert_eq!(row["conveyor_dir_rad"].is_empty(), !moving, "{row:?}");
    }
    // Seed k's belt runs the same way in every mode and cell.
    let dir = |mode: &str, shift: &str, seed: &str| {
        r.iter()
            .find(|x| {
                x["mode"] == mode
                    && x["shift_cm"] == shift
                    && x["seed"] == seed
                    && x["speed_cm_s"] == "5.0"
            })
            .unwrap()["conveyor_dir_rad"]
            .clone()
    };
    assert_eq!(dir("nearest", "0.0", "1"), dir("uar-pf", "2.0", "1"));
    // summary.csv: a cell per (mode, shift, speed) and an overall row per (mode, speed).
    let summary = rows_of(&d.join("summary.csv"));
    let of = |scope: &str| summary.iter().filter(|x| x["scope"] == scope).count();
    assert_eq!((of("cell"), of("mode")), (8, 4));
    assert!(summary.iter().all(|x| x["n"] == "3" || x["n"] == "6"));
    // paired.csv: nearest against uar-pf, per speed: 6 pairs overall each, 3 per cell.
    let paired = rows_of(&d.join("paired.csv"));
    let overall: Vec<(&str, &str)> = paired
        .iter()
        .filter(|x| x["scope"] == "overall")
        .map(|x| (x["speed_cm_s"].as_str(), x["pairs"].as_str()))
        .collect();
    assert_eq!(overall, [("0.0", "6"), ("5.0", "6")]);
    let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(md.contains("speed_cm_s"), "{md}");
    // The report of the rows again: the same summaries.
    let again = t.path().join("again");
    std::fs::create_dir(&again).unwrap();
    for f in ["episodes.csv", "run.json"] {
        std::fs::copy(d.join(f), again.join(f)).unwrap();
    }
    ok(&["report", arg(&again)]);
    assert_eq!(rows_of(&again.join("summary.csv")), summary);
    assert_eq!(rows_of(&again.join("paired.csv")), paired);
}

#[test]
fn a_moving_grid_resumes_and_merges_from_shards_to_the_rows_of_a_clean_run() {
    let t = tempfile::tempdir().unwrap();
    resumes_and_merges_to_the_whole(t.path(), &MOVING, 2);
}

#[test]
fn the_configs_motion_keys_are_the_default_and_the_flag_overrides_them() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("cfg");
    let args = [
        "--modes",
        "nearest",
        "--shifts-cm",
        "0",
        "--lags-ms",
        "0",
        "--seeds",
        "2",
        "--set",
        "motion.speed_m_s=0.02",
        "--set",
        "motion.travel_m=0.05",
        "--backend",
        "cpu",
    ];
    ok_grid(&d, &args);
    assert!(rows(&d).iter().all(|r| r["speed_cm_s"] == "2.0"));
    let info = std::fs::read_to_string(d.join("run.json")).unwrap();
    assert!(info.contains("\"travel_m\": 0.05"), "{info}");
    let e = t.path().join("flag");
    ok_grid(&e, &[&args[..], &["--speeds-cm-s", "10"]].concat());
    assert!(rows(&e).iter().all(|r| r["speed_cm_s"] == "10.0"));
}

#[test]
fn the_conveyor_presets_travel_gives_way_to_a_travel_the_user_gives() {
    let t = tempfile::tempdir().unwrap();
    let small = [
        "--preset",
        "conveyor",
        "--modes",
        "nearest",
        "--speeds-cm-s",
        "2",
        "--shifts-cm",
        "0",
        "--latencies",
        "fixed:66",
        "--seeds",
        "1",
        "--backend",
        "cpu",
    ];
    let travel = |d: &Path| {
        let info = std::fs::read_to_string(d.join("run.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&info).unwrap();
        v["grid"]["travel_m"].as_f64().unwrap()
    };
    // The preset's own 6 cm, unless the user names the key: by --set or in a --config file,
    // the default's value too.
    let d = t.path().join("preset");
    ok_grid(&d, &small);
    assert_eq!(travel(&d), 0.06);
    let d = t.path().join("set");
    ok_grid(
        &d,
        &[&small[..], &["--set", "motion.travel_m=0.1"]].concat(),
    );
    assert_eq!(travel(&d), 0.1);
    let file = t.path().join("motion.toml");
    std::fs::write(&file, "[motion]\ntravel_m = 0.08\n").unwrap();
    let d = t.path().join("file");
    ok_grid(
        &d,
        &[&small[..], &["--config", file.to_str().unwrap()]].concat(),
    );
    assert_eq!(travel(&d), 0.08);
    // The default's value given by name is the user's too: with the preset's 10 cm/s belt and
    // 4 cm shift it is out of reach (it used to be taken for "not given" and replaced by 6 cm).
    refused(
        &t.path().join("far"),
        &["--preset", "conveyor", "--set", "motion.travel_m=0.15"],
        "`motion.travel_m` = 0.15 m is out of range",
    );
}

#[test]
fn bad_speeds_travels_and_reaches_are_refused_naming_the_flag_or_key() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("x");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--speeds-cm-s", "-1"], "--speeds-cm-s -1: expected a conveyor speed in 0 ..= 50 cm/s"),
        (vec!["--speeds-cm-s", "nan"], "--speeds-cm-s NaN: expected a conveyor speed in 0 ..= 50 cm/s"),
        (vec!["--speeds-cm-s", "51"], "--speeds-cm-s 51: expected a conveyor speed"),
        (vec!["--speeds-cm-s", "2,2"], "--speeds-cm-s: 2 is given twice"),
        (vec!["--speeds-cm-s", "2.000001"], "--speeds-cm-s 2.000001: not a whole number of micrometres per second"),
        (vec!["--set", "motion.speed_m_s=-0.1"], "`motion.speed_m_s` = -0.1 is out of range: expected 0 ..= 0.5 m/s"),
        (vec!["--set", "motion.speed_m_s=nan"], "`motion.speed_m_s` = NaN is out of range"),
        (vec!["--set", "motion.travel_m=0.4"], "`motion.travel_m` = 0.4 is out of range: expected 0 ..= 0.3 metres"),
        (vec!["--set", "motion.speed_m_s=0.05", "--shifts-cm", "0"], "--speeds-cm-s 5: `motion.travel_m` = 0.15 m is out of range: expected at most 0.1034 m with a belt of 5 cm/s and a shift of 0 cm"),
        // The paper's shifts: 10 cm leaves 0.34 cm of room for the belt.
        (vec!["--speeds-cm-s", "0,5", "--set", "motion.travel_m=0.06"], "--speeds-cm-s 5: `motion.travel_m` = 0.06 m is out of range: expected at most 0.0034 m with a belt of 5 cm/s and a shift of 10 cm"),
    ];
    for (args, needle) in cases {
        refused(&d, &args, needle);
    }
}
