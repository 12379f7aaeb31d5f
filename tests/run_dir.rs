//! The run directory: `ulag report` refuses corrupted rows and leaves the summaries alone,
//! one process at a time writes a directory, `--resume` drops identical repeated rows and
//! keeps a complete run's provenance, `--force` deletes only ulag's files, the default
//! `--out` is unique, merges record every shard, and read errors say "read".
// Without the `cli` feature the tests that run the binary, and their helpers, are left out.
#![cfg_attr(not(feature = "cli"), allow(unused))]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[cfg(feature = "cli")]
#[path = "common/cli.rs"]
mod cli_run;
#[cfg(feature = "cli")]
use cli_run::{
    arg, fails_with, grid_args, ok, ok_small_grid, one_cell, resume, small_grid, stderr, ulag,
    ulag_in,
};

/// The small grid (24 episodes) on one thread into `dir`.
#[cfg(feature = "cli")]
fn grid_into(dir: &Path) {
    ok_small_grid(dir, &["--threads", "1"]);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &p);
        } else {
            std::fs::copy(e.path(), p).unwrap();
        }
    }
}

/// The CSV as header + records of fields.
fn read_table(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(dir.join("episodes.csv")).unwrap();
    let h = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(str::to_string).collect())
        .collect();
    (h, rows)
}

fn write_table(dir: &Path, h: &[String], rows: &[Vec<String>]) {
    let mut w = csv::Writer::from_path(dir.join("episodes.csv")).unwrap();
    w.write_record(h).unwrap();
    for r in rows {
        w.write_record(r).unwrap();
    }
    w.flush().unwrap();
}

fn col(h: &[String], name: &str) -> usize {
    h.iter().position(|c| c == name).unwrap()
}

fn deterministic(dir: &Path) -> Vec<Vec<String>> {
    let (h, rows) = read_table(dir);
    let skip = col(&h, "retarget_compute_ms");
    rows.into_iter()
        .map(|r| {
            r.into_iter()
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, v)| v)
                .collect()
        })
        .collect()
}

fn report_outputs(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<(PathBuf, Vec<u8>)> = ["summary.csv", "summary.md", "paired.csv"]
        .iter()
        .map(|f| (dir.join(f), std::fs::read(dir.join(f)).unwrap()))
        .collect();
    for e in std::fs::read_dir(dir.join("figures")).unwrap() {
        let p = e.unwrap().path();
        let b = std::fs::read(&p).unwrap();
        v.push((p, b));
    }
    v.sort();
    v
}

#[cfg(feature = "cli")]
#[test]
fn report_refuses_corrupted_rows_and_leaves_the_summaries_untouched() {
    let t = tempfile::tempdir().unwrap();
    let good = t.path().join("good");
    grid_into(&good);
    let (h, rows) = read_table(&good);
    let (succ, outc, seed, travel) = (
        col(&h, "success"),
        col(&h, "outcome"),
        col(&h, "seed"),
        col(&h, "ee_travel_m"),
    );
    let won = rows.iter().position(|r| r[outc] == "success").unwrap();
    let lost = rows.iter().position(|r| r[outc] != "success").unwrap();
    type Edit = Box<dyn Fn(&mut Vec<Vec<String>>)>;
    // (what, edit, words the message must hold). Data row i is CSV row i + 2.
    let cases: Vec<(&str, Edit, Vec<String>)> = vec![
        (
            "duplicate",
            Box::new(|r: &mut Vec<Vec<String>>| {
                let x = r[4].clone();
                r.push(x)
            }),
            vec![
                "row 26".into(),
                "appears twice".into(),
                "first at".into(),
                "row 6".into(),
            ],
        ),
        (
            "outside the grid",
            Box::new(move |r: &mut Vec<Vec<String>>| r[2][seed] = "99".into()),
            vec![
                "row 4".into(),
                "seed=99".into(),
                "not an episode of this run's grid".into(),
            ],
        ),
        (
            "missing",
            Box::new(|r: &mut Vec<Vec<String>>| {
                r.remove(7);
            }),
            vec!["1 of 24 episodes".into(), "missing".into()],
        ),
        (
            "malformed mode",
            Box::new(|r: &mut Vec<Vec<String>>| r[1][0] = "ma;gic".into()),
            vec![
                "could not read".into(),
                "row 3".into(),
                "column mode".into(),
                "ma;gic".into(),
            ],
        ),
        (
            "a mode outside the run",
            Box::new(|r: &mut Vec<Vec<String>>| r[1][0] = "magic".into()),
            vec![
                "row 3".into(),
                "mode=magic".into(),
                "mode `magic` is not one of this run's modes".into(),
            ],
        ),
        (
            "unknown outcome",
            Box::new(move |r: &mut Vec<Vec<String>>| r[5][outc] = "winning".into()),
            vec!["row 7".into(), "column outcome".into(), "winning".into()],
        ),
        (
            "success=false with outcome=success",
            Box::new(move |r: &mut Vec<Vec<String>>| r[won][succ] = "false".into()),
            vec![
                format!("row {}", won + 2),
                "success = false but outcome = success".into(),
            ],
        ),
        (
            "success=true with a failure",
            Box::new(move |r: &mut Vec<Vec<String>>| r[lost][succ] = "true".into()),
            vec![
                format!("row {}", lost + 2),
                "success = true but outcome =".into(),
            ],
        ),
        (
            "NaN",
            Box::new(move |r: &mut Vec<Vec<String>>| r[3][travel] = "NaN".into()),
            vec!["row 5".into(), "ee_travel_m = NaN".into(), "finite".into()],
        ),
        (
            "inf",
            Box::new(move |r: &mut Vec<Vec<String>>| r[0][travel] = "-inf".into()),
            vec!["row 2".into(), "ee_travel_m = -inf".into()],
        ),
        (
            "negative travel",
            Box::new(move |r: &mut Vec<Vec<String>>| r[6][travel] = "-0.25".into()),
            vec![
                "row 8".into(),
                "ee_travel_m = -0.25".into(),
                "at least 0".into(),
            ],
        ),
        (
            "a finite value the summary would overflow",
            Box::new(move |r: &mut Vec<Vec<String>>| r[2][travel] = "1e300".into()),
            vec![
                "row 4".into(),
                "ee_travel_m = 1e300".into(),
                "magnitude of at most 1e12".into(),
            ],
        ),
        (
            "header only",
            Box::new(|r: &mut Vec<Vec<String>>| r.clear()),
            vec!["holds no episodes".into()],
        ),
    ];
    for (what, edit, needles) in cases {
        let d = t.path().join(what.replace(' ', "_"));
        copy_dir(&good, &d);
        let mut r = rows.clone();
        edit(&mut r);
        write_table(&d, &h, &r);
        let before = report_outputs(&d);
        let o = ulag(&["report", arg(&d)]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{what}: report accepted it: {e}");
        for n in &needles {
            assert!(e.contains(n.as_str()), "{what}: stderr lacks {n:?}: {e}");
        }
        assert!(
            !e.contains("panicked") && !e.contains("could not write"),
            "{what}: {e}"
        );
        assert_eq!(report_outputs(&d), before, "{what}: the summaries changed");
    }
    let d = t.path().join("empty");
    copy_dir(&good, &d);
    std::fs::write(d.join("episodes.csv"), "").unwrap();
    fails_with(&ulag(&["report", arg(&d)]), &["the file is empty"]);
    // The good run still reports, to the same bytes.
    let before = report_outputs(&good);
    ok(&["report", arg(&good)]);
    assert_eq!(report_outputs(&good), before);
}

#[cfg(feature = "cli")]
#[test]
fn a_locked_run_directory_is_refused_at_once() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    grid_into(&d);
    let before = std::fs::read(d.join("episodes.csv")).unwrap();
    let lock = ulag::experiment::run_dir::RunLock::acquire(&d).unwrap();
    let start = Instant::now();
    fails_with(&resume(&d), &["another ulag process holds", arg(&d)]);
    assert!(
        start.elapsed() < Duration::from_secs(20),
        "not refused at once"
    );
    let held = ["another ulag process holds"];
    fails_with(&small_grid(&d, &["--force", "--threads", "1"]), &held);
    let m = t.path().join("merged");
    std::fs::create_dir_all(&m).unwrap();
    let mlock = ulag::experiment::run_dir::RunLock::acquire(&m).unwrap();
    fails_with(&ulag(&["merge", arg(&d), "--out", arg(&m)]), &held);
    assert!(!m.join("episodes.csv").exists());
    assert_eq!(std::fs::read(d.join("episodes.csv")).unwrap(), before);
    drop((lock, mlock));
    ok(&["grid", "--resume", arg(&d), "--quiet"]);
}

/// Change `d/run.json` with `edit`, as a user's hand would.
fn edit_run_json(d: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = d.join("run.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Mark a complete run as interrupted, as a kill would have left it.
fn mark_running(d: &Path) {
    edit_run_json(d, |v| v["status"] = "running".into());
}

/// `ulag grid --out d --backend cpu --quiet` of one cell, two seeds (2 episodes).
#[cfg(feature = "cli")]
fn two_episodes_into(d: &Path) {
    let grid = ["grid", "--out", arg(d), "--backend", "cpu", "--quiet"];
    ok(&[&grid[..], &one_cell("2")[..]].concat());
}

/// A change to a run.json.
type Edit = fn(&mut serde_json::Value);

#[cfg(feature = "cli")]
#[test]
fn a_bad_value_in_a_run_json_is_named_with_its_file() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    two_episodes_into(&d);
    let json = d.join("run.json");
    let original = std::fs::read(&json).unwrap();
    let file = format!("{}: ", json.display());
    let cases: [(Edit, &str); 4] = [
        (
            |v| {
                v["config_toml"] = v["config_toml"]
                    .as_str()
                    .unwrap()
                    .replace("max_step_m = 0.003", "max_step_m = 9.0")
                    .into()
            },
            "`servo.max_step_m` = 9 is out of range",
        ),
        (
            |v| v["grid"]["shifts_cm"] = serde_json::json!([30.0]),
            "shifts_cm holds 30",
        ),
        (
            |v| v["grid"]["lags_ms"] = serde_json::json!([0.0001]),
            "lags_ms: 0.0001 is not a whole number",
        ),
        (
            |v| v["shard"] = serde_json::json!({"index": 0, "count": 0}),
            "`shard` = 0/0 is out of range",
        ),
    ];
    for (i, (edit, needle)) in cases.into_iter().enumerate() {
        std::fs::write(&json, &original).unwrap();
        edit_run_json(&d, |v| {
            edit(v);
            v["status"] = "running".into();
        });
        let e = fails_with(&resume(&d), &[&file, needle]);
        assert!(
            !e.contains("--shifts-cm") && !e.contains("--lags-ms"),
            "{e}"
        );
        if i >= 2 {
            // report and merge read the grid and the shard, not the config.
            fails_with(
                &ulag(&["report", arg(&d)]),
                &[&format!("report: {file}"), needle],
            );
            let m = t.path().join(format!("m{i}"));
            let merge = ulag(&["merge", arg(&d), "--out", arg(&m)]);
            fails_with(&merge, &[&format!("merge: {file}"), needle]);
        }
    }
}

#[cfg(feature = "cli")]
#[test]
fn resume_drops_identical_repeated_rows_and_refuses_conflicting_ones() {
    let t = tempfile::tempdir().unwrap();
    let clean = t.path().join("clean");
    grid_into(&clean);
    let (h, rows) = read_table(&clean);
    let (compute, travel) = (col(&h, "retarget_compute_ms"), col(&h, "ee_travel_m"));
    // Two processes ran rows 3 and 9; one of them never finished rows 10.. .
    let mut twice: Vec<Vec<String>> = rows[..10].to_vec();
    for i in [3, 9] {
        let mut x = rows[i].clone();
        x[compute] = "123.0".into(); // measured: may differ between the two
        twice.push(x);
    }
    let d = t.path().join("twice");
    copy_dir(&clean, &d);
    mark_running(&d);
    write_table(&d, &h, &twice);
    let o = ok(&["grid", "--resume", arg(&d)]);
    assert!(
        stderr(&o).contains("dropped 2 repeated rows"),
        "{}",
        stderr(&o)
    );
    assert_eq!(deterministic(&d), deterministic(&clean));
    // A repeated row whose results differ is refused, and the file is left as it was.
    let mut conflict = rows[..10].to_vec();
    let mut x = rows[4].clone();
    x[travel] = "0.5".into();
    conflict.push(x);
    let d = t.path().join("conflict");
    copy_dir(&clean, &d);
    mark_running(&d);
    write_table(&d, &h, &conflict);
    let before = std::fs::read(d.join("episodes.csv")).unwrap();
    fails_with(&resume(&d), &["row 12", "different results", "row 6"]);
    assert_eq!(std::fs::read(d.join("episodes.csv")).unwrap(), before);
    // A corrupted row is a read error.
    let mut bad = rows[..10].to_vec();
    bad[2][0] = "magic!".into();
    write_table(&d, &h, &bad);
    for o in [resume(&d), ulag(&["compare", arg(&clean), arg(&d)])] {
        let e = stderr(&o);
        assert!(
            e.contains("could not read") && e.contains("row 4") && !e.contains("could not write"),
            "{e}"
        );
    }
}

#[cfg(feature = "cli")]
#[test]
fn resuming_a_complete_run_keeps_its_provenance() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    grid_into(&d);
    let json = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("run.json")).unwrap()).unwrap()
    };
    let before = json();
    std::thread::sleep(Duration::from_millis(1100));
    let o = ok(&["grid", "--resume", arg(&d)]);
    assert!(
        stderr(&o).contains("all complete already"),
        "{}",
        stderr(&o)
    );
    let after = json();
    for k in [
        "started_utc",
        "finished_utc",
        "wall_s",
        "episodes_run",
        "episodes_per_s",
        "status",
    ] {
        assert_eq!(after[k], before[k], "{k}");
    }
}

#[cfg(feature = "cli")]
#[test]
fn resuming_a_complete_run_that_lost_rows_runs_them_again() {
    let t = tempfile::tempdir().unwrap();
    let clean = t.path().join("clean");
    grid_into(&clean);
    let (h, rows) = read_table(&clean);
    let d = t.path().join("lost");
    copy_dir(&clean, &d);
    let kept: Vec<Vec<String>> = rows
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 5 != 2)
        .map(|(_, r)| r.clone())
        .collect();
    assert!(kept.len() < rows.len());
    write_table(&d, &h, &kept);
    let o = ok(&["grid", "--resume", arg(&d)]);
    assert!(stderr(&o).contains("run now"), "{}", stderr(&o));
    assert_eq!(deterministic(&d), deterministic(&clean));
}

#[cfg(feature = "cli")]
#[test]
fn force_removes_only_the_files_a_run_writes() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    grid_into(&d);
    std::fs::write(d.join("figures").join("my_plot.png"), b"mine").unwrap();
    std::fs::write(d.join("notes.txt"), b"mine too").unwrap();
    let o = small_grid(&d, &["--threads", "1"]);
    fails_with(&o, &["--resume", "--force would delete"]);
    ok(&[
        &["grid", "--out", arg(&d), "--force"],
        &grid_args("none", "3")[..],
    ]
    .concat());
    assert_eq!(
        std::fs::read(d.join("figures").join("my_plot.png")).unwrap(),
        b"mine"
    );
    assert_eq!(std::fs::read(d.join("notes.txt")).unwrap(), b"mine too");
    assert_eq!(
        read_table(&d).1.len(),
        12,
        "the forced run replaced the old rows"
    );
    // What --force removes is exactly what a report writes.
    let mut figs: Vec<String> = std::fs::read_dir(d.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f != "my_plot.png")
        .collect();
    figs.sort();
    let mut known = ulag::experiment::outputs::FIGURE_FILES
        .map(str::to_string)
        .to_vec();
    known.sort();
    assert_eq!(figs, known);
}

/// A file of the user's own at an output's path (a summary.md of notes, a figure edited in
/// an image editor) is refused by `report` and a new `grid` there, which write nothing, and
/// overwritten with `--force`; a report's own outputs are rewritten as before.
#[cfg(feature = "cli")]
#[test]
fn report_and_grid_keep_a_users_own_output_files_without_force() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    grid_into(&d);
    ok(&["report", arg(&d)]);
    let notes = b"# my notes on this run\n";
    std::fs::write(d.join("summary.md"), notes).unwrap();
    let before = std::fs::read(d.join("summary.csv")).unwrap();
    let o = ulag(&["report", arg(&d)]);
    fails_with(&o, &["summary.md", "not a file ulag wrote", "--force"]);
    assert_eq!(std::fs::read(d.join("summary.md")).unwrap(), notes);
    assert_eq!(std::fs::read(d.join("summary.csv")).unwrap(), before);
    ok(&["report", arg(&d), "--force"]);
    assert!(std::fs::read_to_string(d.join("summary.md"))
        .unwrap()
        .starts_with("# Shift×Lag summary\n"));
    // A PNG with a chunk plotters never writes (an editor's pHYs) is not ulag's either.
    let fig = d.join("figures").join("fig3_latency.png");
    if fig.exists() {
        let mut png = std::fs::read(&fig).unwrap();
        let phys = [
            0, 0, 0, 9, b'p', b'H', b'Y', b's', 0, 0, 11, 19, 0, 0, 11, 19, 1, 0, 0, 0, 0,
        ];
        png.splice(33..33, phys);
        std::fs::write(&fig, &png).unwrap();
        fails_with(
            &ulag(&["report", arg(&d)]),
            &["fig3_latency.png", "not a file ulag wrote"],
        );
        assert_eq!(std::fs::read(&fig).unwrap(), png);
    }
    // A new grid into a directory holding only the user's summary.md refuses before running.
    let g = t.path().join("fresh");
    std::fs::create_dir(&g).unwrap();
    std::fs::write(g.join("summary.md"), notes).unwrap();
    let o = small_grid(&g, &["--threads", "1"]);
    fails_with(&o, &["grid:", "summary.md", "--force"]);
    assert!(!g.join("episodes.csv").exists() && !g.join("run.json").exists());
    assert_eq!(std::fs::read(g.join("summary.md")).unwrap(), notes);
}

#[cfg(feature = "cli")]
#[test]
fn default_out_is_unique_for_runs_started_together() {
    let t = tempfile::tempdir().unwrap();
    let args = [&["grid"][..], &grid_args("none", "1"), &["--threads", "1"]].concat();
    let spawn = || ulag_in(Some(t.path()), &args);
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(spawn);
        let b = s.spawn(spawn);
        (a.join().unwrap(), b.join().unwrap())
    });
    assert!(a.status.success(), "{}", stderr(&a));
    assert!(b.status.success(), "{}", stderr(&b));
    let runs: Vec<PathBuf> = std::fs::read_dir(t.path().join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 2, "{runs:?}");
    for r in &runs {
        assert_eq!(read_table(r).1.len(), 4, "{}", r.display());
    }
}

#[cfg(feature = "cli")]
#[test]
fn a_merge_records_every_shards_backend_and_threads() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    for (d, shard, threads) in [(&a, "0/2", "1"), (&b, "1/2", "2")] {
        let cpu = ["--backend", "cpu"];
        ok_small_grid(
            d,
            &[&["--shard", shard, "--threads", threads][..], &cpu].concat(),
        );
    }
    let m = t.path().join("m");
    ok(&["merge", arg(&a), arg(&b), "--out", arg(&m)]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("run.json")).unwrap()).unwrap();
    let shards = v["merged_from"].as_array().unwrap();
    assert_eq!(shards.len(), 2);
    assert_eq!(shards[0]["threads"], 1);
    assert_eq!(shards[1]["threads"], 2);
    assert_eq!(shards[0]["shard"]["index"], 0);
    assert_eq!(shards[1]["backend"], "cpu");
    assert_eq!(v["threads"], 2);
    assert_eq!(v["status"], "complete");
    assert!(v["shard"].is_null());
    for s in shards {
        assert_eq!(s["crate_version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(s["git_revision"], v["git_revision"]);
    }
}

#[cfg(feature = "cli")]
#[test]
fn runs_of_another_ulag_are_not_resumed_or_merged() {
    let t = tempfile::tempdir().unwrap();
    let this = env!("CARGO_PKG_VERSION");
    let d = t.path().join("old");
    two_episodes_into(&d);
    edit_run_json(&d, |v| v["crate_version"] = "0.0.9".into());
    // Complete with every row: nothing is run, the run and its provenance stay as they were.
    let o = ok(&["grid", "--resume", arg(&d), "--backend", "cpu"]);
    assert!(
        stderr(&o).contains("all complete already"),
        "{}",
        stderr(&o)
    );
    // Interrupted: its rows and new ones would come from two ulags.
    mark_running(&d);
    let (json, csv) = (d.join("run.json"), d.join("episodes.csv"));
    let before = (std::fs::read(&json).unwrap(), std::fs::read(&csv).unwrap());
    let e = fails_with(
        &resume(&d),
        &["written by ulag 0.0.9 (git ", "this is ulag "],
    );
    assert!(e.contains(&format!("this is ulag {this} (git ")), "{e}");
    let after = (std::fs::read(&json).unwrap(), std::fs::read(&csv).unwrap());
    assert!(before == after, "a refused resume changed the run");
    // A git revision of its own is another ulag too.
    edit_run_json(&d, |v| {
        v["crate_version"] = this.into();
        v["git_revision"] = "0123456789ab".into();
    });
    fails_with(&resume(&d), &["written by ulag", "(git 0123456789ab)"]);
    // Shards of two ulags do not merge, and nothing is written.
    let shards: Vec<PathBuf> = (0..2).map(|k| t.path().join(format!("s{k}"))).collect();
    for (k, s) in shards.iter().enumerate() {
        let grid = ["grid", "--out", arg(s), "--backend", "cpu", "--quiet"];
        let shard = format!("{k}/2");
        ok(&[&grid[..], &one_cell("2")[..], &["--shard", &shard]].concat());
    }
    edit_run_json(&shards[1], |v| v["crate_version"] = "0.0.9".into());
    let m = t.path().join("merged");
    let merge = ulag(&["merge", arg(&shards[0]), arg(&shards[1]), "--out", arg(&m)]);
    let e = fails_with(&merge, &["merge: ", "by ulag 0.0.9 (git ", "one ulag"]);
    assert!(e.contains(&format!("by ulag {this} (git ")), "{e}");
    assert!(!m.exists());
}
