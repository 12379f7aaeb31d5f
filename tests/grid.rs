//! The grid: determinism across thread counts, paired seeds, kill-and-resume, shards and
//! merge, `ulag report` idempotence, and refusing to overwrite a run.
// Without the `cli` feature the tests that run the binary, and their helpers, are left out.
#![cfg_attr(not(feature = "cli"), allow(unused))]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[cfg(feature = "cli")]
#[path = "common/cli.rs"]
mod cli_run;
#[cfg(feature = "cli")]
use cli_run::{arg, fails_with, ok, ok_small_grid, one_cell, small_grid, stderr, ulag};

/// The CSV with the one measured (non-deterministic) column removed.
fn deterministic(dir: &Path) -> Vec<Vec<String>> {
    let mut rdr = csv::Reader::from_path(dir.join("episodes.csv")).unwrap();
    let h = rdr.headers().unwrap().clone();
    let skip = h.iter().position(|c| c == "retarget_compute_ms").unwrap();
    let mut out = vec![h
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != skip)
        .map(|(_, v)| v.to_string())
        .collect()];
    for r in rdr.records() {
        let r = r.unwrap();
        out.push(
            r.iter()
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, v)| v.to_string())
                .collect(),
        );
    }
    out
}

#[cfg(feature = "cli")]
#[test]
fn thread_count_and_batch_size_do_not_change_a_byte_and_seeds_are_paired() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    ok_small_grid(&a, &["--threads", "1", "--batch-size", "1000"]);
    ok_small_grid(&b, &["--threads", "2", "--batch-size", "5"]);
    let (da, db) = (deterministic(&a), deterministic(&b));
    assert_eq!(da.len(), 1 + 2 * 2 * 2 * 3);
    assert_eq!(da, db);
    // Paired design: seed k of a cell has the same initial cube and shift direction in every mode.
    let h = &da[0];
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (m, s, l, k) = (col("mode"), col("shift_cm"), col("lag_ms"), col("seed"));
    let draws = [col("cube_x0_m"), col("cube_y0_m"), col("shift_dir_rad")];
    for r in &da[1..] {
        let twin = da[1..]
            .iter()
            .find(|o| o[m] != r[m] && o[s] == r[s] && o[l] == r[l] && o[k] == r[k])
            .expect("the other mode's episode");
        for d in draws {
            assert_eq!(
                r[d], twin[d],
                "column {} differs between modes for {r:?}",
                h[d]
            );
        }
    }
}

fn rows_in(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[cfg(feature = "cli")]
#[test]
fn a_killed_grid_resumes_to_exactly_the_clean_rows() {
    let t = tempfile::tempdir().unwrap();
    let (killed, clean) = (t.path().join("killed"), t.path().join("clean"));
    let grid = [
        "--modes",
        "none,nearest,uar",
        "--shifts-cm",
        "0,4,8",
        "--lags-ms",
        "0,200,400",
        "--seeds",
        "40",
        "--threads",
        "1",
        "--batch-size",
        "16",
        "--quiet",
    ];
    let mut child = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args([&["grid", "--out", killed.to_str().unwrap()], &grid[..]].concat())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let csv = killed.join("episodes.csv");
    let start = Instant::now();
    while rows_in(&csv) < 40 && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = rows_in(&csv);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(killed.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        info["status"], "running",
        "the run was interrupted ({partial} rows written)"
    );
    assert!(
        (40..1080).contains(&partial),
        "{partial} rows before the kill"
    );
    // What was written is a valid CSV (a last line cut mid-write is tolerated).
    let (rows, _) = ulag::experiment::run_dir::read_rows(&csv).unwrap();
    assert!(rows.len() + 1 >= partial);
    // A second run into it without --resume is refused.
    let o = ulag(&[&["grid", "--out", arg(&killed)], &grid[..]].concat());
    fails_with(&o, &["--resume"]);
    ok(&["grid", "--resume", arg(&killed), "--quiet"]);
    ok(&[&["grid", "--out", arg(&clean)], &grid[..]].concat());
    let (dk, dc) = (deterministic(&killed), deterministic(&clean));
    assert_eq!(
        dk.len(),
        1 + 3 * 3 * 3 * 40,
        "none missing, none duplicated"
    );
    assert_eq!(dk, dc);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(killed.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["status"], "complete");
    assert!(info["episodes_resumed"].as_u64().unwrap() >= 39);
}

#[cfg(feature = "cli")]
#[test]
fn shards_merge_to_the_unsharded_run_and_a_missing_shard_fails() {
    let t = tempfile::tempdir().unwrap();
    let whole = t.path().join("whole");
    ok_small_grid(&whole, &["--batch-size", "64"]);
    let shards: Vec<_> = (0..3).map(|k| t.path().join(format!("s{k}"))).collect();
    for (k, d) in shards.iter().enumerate() {
        let sh = format!("{k}/3");
        ok_small_grid(d, &["--shard", &sh, "--batch-size", "64"]);
        assert!(
            rows_in(&d.join("episodes.csv")) == 8,
            "shard {k} holds a third of the 24 episodes"
        );
    }
    let merged = t.path().join("merged");
    let dirs: Vec<&str> = shards.iter().map(|d| arg(d)).collect();
    let merge = |ins: &[&str], out: &str| {
        let out = t.path().join(out);
        ulag(&[&["merge"], ins, &["--out", arg(&out)]].concat())
    };
    let o = merge(&dirs, "merged");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(deterministic(&merged), deterministic(&whole));
    fails_with(&merge(&[dirs[0], dirs[2]], "bad"), &["missing"]);
    let twice = [dirs[0], dirs[0], dirs[1], dirs[2]];
    fails_with(&merge(&twice, "dup"), &["twice"]);
    // A shard of another config does not merge.
    let other = t.path().join("other");
    let set = ["--set", "servo.max_step_m=0.004"];
    ok_small_grid(
        &other,
        &[&["--shard", "2/3", "--batch-size", "64"][..], &set].concat(),
    );
    let mix = [dirs[0], dirs[1], arg(&other)];
    fails_with(&merge(&mix, "mix"), &["different config"]);
}

/// `ulag grid --out out --backend cpu` on one cell of 2 seeds (2 episodes), with `extra`
/// arguments; it must succeed. Returns its stderr (not `--quiet`: the notes are read).
#[cfg(feature = "cli")]
fn ok_two_episodes(out: &Path, extra: &[&str]) -> String {
    let grid = ["grid", "--out", arg(out), "--backend", "cpu"];
    stderr(&ok(&[&grid[..], &one_cell("2")[..], extra].concat()))
}

#[cfg(feature = "cli")]
#[test]
fn more_shards_than_episodes_leave_empty_complete_runs_that_merge() {
    let t = tempfile::tempdir().unwrap();
    let whole = t.path().join("whole");
    ok_two_episodes(&whole, &[]);
    let shards: Vec<_> = (0..5).map(|k| t.path().join(format!("s{k}"))).collect();
    for (k, d) in shards.iter().enumerate() {
        let e = ok_two_episodes(d, &["--shard", &format!("{k}/5")]);
        assert_eq!(rows_in(&d.join("episodes.csv")), usize::from(k < 2), "{k}");
        if k >= 2 {
            assert!(e.contains("holds none of the grid's 2 episodes"), "{e}");
            let csv = std::fs::read_to_string(d.join("episodes.csv")).unwrap();
            assert!(csv.starts_with("mode,shift_cm,") && csv.lines().count() == 1);
            let run = std::fs::read_to_string(d.join("run.json")).unwrap();
            let run: serde_json::Value = serde_json::from_str(&run).unwrap();
            assert_eq!(
                (&run["status"], &run["episodes_planned"]),
                (&"complete".into(), &0.into())
            );
            let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
            assert!(md.contains("0 episodes"), "{md}");
        }
    }
    // An empty shard reports and resumes as the complete run it is.
    ok(&["report", arg(&shards[4])]);
    let e = stderr(&ok(&[
        "grid",
        "--resume",
        arg(&shards[4]),
        "--backend",
        "cpu",
    ]));
    assert!(e.contains("holds none"), "{e}");
    let merged = t.path().join("merged");
    let dirs: Vec<&str> = shards.iter().map(|d| arg(d)).collect();
    ok(&[&["merge"], &dirs[..], &["--out", arg(&merged)]].concat());
    assert_eq!(deterministic(&merged), deterministic(&whole));
    let o = ok(&["compare", arg(&whole), arg(&merged)]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("the runs agree"));
}

#[cfg(feature = "cli")]
#[test]
fn report_rewrites_the_same_summary_and_the_run_holds_every_output() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("r");
    ok_small_grid(&d, &["--batch-size", "64"]);
    let files = [
        "summary.csv",
        "summary.md",
        "paired.csv",
        "run.json",
        "episodes.csv",
    ];
    for f in files {
        assert!(d.join(f).exists(), "{f}");
    }
    for f in [
        "fig2_success_heatmap",
        "fig3_latency",
        "success_vs_shift",
        "failure_breakdown",
    ] {
        for ext in ["png", "svg"] {
            let p = d.join("figures").join(format!("{f}.{ext}"));
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 1000)
                    .unwrap_or(false),
                "{}",
                p.display()
            );
        }
    }
    let before: Vec<Vec<u8>> = ["summary.csv", "summary.md", "paired.csv"]
        .iter()
        .map(|f| std::fs::read(d.join(f)).unwrap())
        .collect();
    ok(&["report", arg(&d)]);
    let after: Vec<Vec<u8>> = ["summary.csv", "summary.md", "paired.csv"]
        .iter()
        .map(|f| std::fs::read(d.join(f)).unwrap())
        .collect();
    assert_eq!(before, after);
    let md = String::from_utf8(before[1].clone()).unwrap();
    assert!(md.contains("## Overall by mode") && md.contains("exact McNemar"));
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run.json")).unwrap()).unwrap();
    for k in [
        "config_toml",
        "crate_version",
        "git_revision",
        "backend",
        "adapter",
        "threads",
        "started_utc",
        "finished_utc",
        "wall_s",
        "episodes_per_s",
    ] {
        assert!(!run[k].is_null(), "run.json lacks {k}");
    }
    let cfg =
        ulag::Config::from_toml_str(run["config_toml"].as_str().unwrap(), Path::new("run.json"))
            .unwrap();
    assert_eq!(cfg, ulag::Config::default());
}

#[cfg(feature = "cli")]
#[test]
fn bad_grid_options_are_clear_errors() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("x");
    for (args, needle) in [
        (vec!["--modes", "none,magic"], "unknown mode `magic`"),
        (
            vec!["--shard", "3/3"],
            "--shard 3/3 is out of range: expected K < N",
        ),
        (vec!["--shard", "1"], "--shard 1: expected the form K/N"),
        (
            vec!["--shard", "1 of 2"],
            "--shard 1 of 2: expected the form K/N",
        ),
        (vec!["--shifts-cm", "0,30"], "reachable workspace"),
        (vec!["--lags-ms", "-10"], "non-negative"),
        (vec!["--seeds", "0"], "empty"),
        (
            vec!["--modes", "icp,none,icp"],
            "--modes: icp is given twice",
        ),
        (
            vec!["--shifts-cm", "0,2,2.0"],
            "--shifts-cm: 2 is given twice",
        ),
        (
            vec!["--lags-ms", "100,0,100"],
            "--lags-ms: 100 is given twice",
        ),
        (vec!["--threads", "0"], "--threads 0: expected 1 ..= 1024"),
        (vec!["--seeds", "4294967295"], "at most 10000000"),
        (one_cell("4294967295").to_vec(), "--seeds"),
        (vec!["--batch-size", "0"], "--batch-size"),
        (vec!["--shifts-cm", "-2"], "--shifts-cm -2"),
        (vec!["--lags-ms", "9000"], "--lags-ms 9000"),
        (
            vec!["--lags-ms", "0,33.3333"],
            "--lags-ms 33.3333: not a whole number of microseconds",
        ),
        (
            vec!["--shifts-cm", "2.00001"],
            "--shifts-cm 2.00001: not a whole number of micrometres",
        ),
        (
            vec!["--shard", "1/0"],
            "--shard 1/0 is out of range: expected N ≥ 1",
        ),
    ] {
        let o = ulag(&[&["grid", "--out", arg(&d), "--quiet"], &args[..]].concat());
        let e = stderr(&o);
        assert!(!o.status.success() && e.contains(needle), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
        assert!(!d.exists(), "{args:?} created the run directory");
    }
}

#[cfg(feature = "cli")]
#[test]
fn numeric_lists_take_spaces_around_their_items_as_modes_do() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("spaced");
    let lists = [
        "--modes",
        "none, nearest",
        "--shifts-cm",
        " 0 ,2",
        "--lags-ms",
        "0, 100",
    ];
    let grid = ["grid", "--out", arg(&d), "--backend", "cpu", "--quiet"];
    ok(&[&grid[..], &lists[..], &["--seeds", "1"]].concat());
    let run = std::fs::read_to_string(d.join("run.json")).unwrap();
    let run: serde_json::Value = serde_json::from_str(&run).unwrap();
    let g = &run["grid"];
    assert_eq!(g["modes"], serde_json::json!(["none", "nearest"]));
    assert_eq!(g["shifts_cm"], serde_json::json!([0.0, 2.0]));
    assert_eq!(g["lags_ms"], serde_json::json!([0.0, 100.0]));
    let bad = ulag(&[&grid[..], &["--lags-ms", "0, a"]].concat());
    fails_with(&bad, &["--lags-ms", "`a` is not a number"]);
}

#[cfg(feature = "cli")]
#[test]
fn compare_reports_agreement_and_fails_past_the_tolerance() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    ok_small_grid(&a, &["--threads", "1", "--batch-size", "64"]);
    ok_small_grid(&b, &["--threads", "2", "--batch-size", "7"]);
    let compare = |extra: &[&str]| ulag(&[&["compare", arg(&a), arg(&b)][..], extra].concat());
    let o = compare(&[]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && out.contains("the runs agree"),
        "{out}"
    );
    // Perturb one float and one outcome in b: compare must fail and name the columns.
    let csv = b.join("episodes.csv");
    let (mut rows, _) = ulag::experiment::run_dir::read_rows(&csv).unwrap();
    rows[3].ee_travel_m *= 1.0 + 1e-3;
    rows[5].outcome = ulag::Outcome::Timeout;
    ulag::experiment::run_dir::write_rows(&csv, &rows).unwrap();
    let o = compare(&[]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success(), "{out}");
    let line = |c: &str| out.lines().find(|l| l.starts_with(c)).unwrap().to_string();
    assert!(
        line("ee_travel_m").split_whitespace().nth(2) == Some("1"),
        "{out}"
    );
    assert!(
        line("outcome").split_whitespace().nth(2) == Some("1"),
        "{out}"
    );
    // A looser tolerance accepts the float change but not the outcome.
    fails_with(&compare(&["--rel-tol", "0.01"]), &["1 values disagree"]);
}

/// `csv` rewritten with column `drop` removed and a column `add` of `value` appended, rows in
/// reverse order (as a run of another ulag version might write them).
#[cfg(feature = "cli")]
fn with_other_columns(csv: &Path, drop: &str, add: &str, value: &str) {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let gone = header.iter().position(|h| *h == drop).unwrap();
    let keep = |cells: Vec<&str>, extra: &str| {
        let mut v: Vec<&str> = cells
            .into_iter()
            .enumerate()
            .filter(|(i, _)| *i != gone)
            .map(|(_, c)| c)
            .collect();
        v.push(extra);
        v.join(",") + "\n"
    };
    let mut out = keep(header.clone(), add);
    let rows: Vec<&str> = lines.collect();
    for r in rows.iter().rev() {
        out += &keep(r.split(',').collect(), value);
    }
    std::fs::write(csv, out).unwrap();
}

#[cfg(feature = "cli")]
#[test]
fn compare_takes_the_columns_both_runs_have_and_names_the_others() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    ok_small_grid(&a, &[]);
    ok_small_grid(&b, &[]);
    with_other_columns(&b.join("episodes.csv"), "shift_dir_rad", "exposure_ms", "8");
    let o = ok(&["compare", arg(&a), arg(&b)]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("the runs agree on every column both have"),
        "{out}"
    );
    assert!(
        out.contains(&format!(
            "only in {} (not compared): shift_dir_rad",
            a.display()
        )),
        "{out}"
    );
    assert!(
        out.contains(&format!(
            "only in {} (not compared): exposure_ms",
            b.display()
        )),
        "{out}"
    );
    assert!(
        !out.lines()
            .any(|l| l.starts_with("exposure_ms") || l.starts_with("shift_dir_rad")),
        "{out}"
    );
    // A shared column that differs still fails.
    let csv = b.join("episodes.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let (head, rest) = text.split_once('\n').unwrap();
    let outcome = head.split(',').position(|h| h == "outcome").unwrap();
    let mut rows: Vec<Vec<String>> = rest
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    rows[0][outcome] = "timeout".into();
    let body: String = rows.iter().map(|r| r.join(",") + "\n").collect();
    std::fs::write(&csv, format!("{head}\n{body}")).unwrap();
    fails_with(
        &ulag(&["compare", arg(&a), arg(&b)]),
        &["1 values disagree"],
    );
}

#[cfg(all(feature = "cli", feature = "gpu"))]
#[test]
fn the_gpu_backend_runs_a_grid_or_says_why_not() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("g");
    let o = small_grid(&d, &["--backend", "gpu", "--batch-size", "64"]);
    let err = stderr(&o);
    if std::env::var("ULAG_REQUIRE_GPU").is_ok_and(|v| v == "1") || o.status.success() {
        assert!(o.status.success(), "{err}");
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("run.json")).unwrap()).unwrap();
        assert_eq!(run["backend"], "gpu");
        assert!(!run["adapter"].as_str().unwrap().is_empty());
        assert_eq!(rows_in(&d.join("episodes.csv")), 24);
    } else {
        eprintln!("skipping: no wgpu adapter ({err})");
        assert!(err.contains("no wgpu adapter found"), "{err}");
    }
}
