//! `ulag calibrate` against the committed PyBullet tables (`assets/calibration/`): every case
//! of the matching protocol is compared, per family and split, and the files are written;
//! the held-out agreement is held to the targets where the model reaches them and to
//! today's measured level where it does not (README "Fidelity"). The tests that run the
//! binary need the `cli` feature.

use std::path::Path;
#[cfg(feature = "cli")]
use std::process::Command;

#[cfg(feature = "cli")]
#[path = "common/cli.rs"]
mod cli_run;
#[cfg(feature = "cli")]
use cli_run::{arg, fails_with, ulag, ulag_in};

#[cfg(feature = "cli")]
/// Rows of `table` whose columns `filters` hold the given values, per split.
fn rows_per_split(table: &Path, filters: &[(&str, &str)]) -> (usize, usize) {
    let mut rdr = csv::Reader::from_path(table).unwrap();
    let h = rdr.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let split = col("split");
    let filters: Vec<(usize, &str)> = filters.iter().map(|(k, v)| (col(k), *v)).collect();
    let (mut fit, mut held) = (0, 0);
    for r in rdr.records() {
        let r = r.unwrap();
        if filters.iter().all(|&(c, v)| &r[c] == v) {
            match &r[split] {
                "fit" => fit += 1,
                "held_out" => held += 1,
                s => panic!("unknown split {s}"),
            }
        }
    }
    (fit, held)
}

#[cfg(feature = "cli")]
#[test]
fn calibrate_compares_every_case_of_the_committed_tables() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tables = root.join("assets/calibration");
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases.csv");
    let o = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .current_dir(root)
        .args(["calibrate", "--out", dir.path().to_str().unwrap()])
        .args(["--cases", cases.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();

    let grasp = rows_per_split(
        &tables.join("grasp.csv"),
        &[
            ("fingers", "independent"),
            ("grip", "ramp"),
            ("approach_m", "0.002"),
        ],
    );
    let all_grasps = rows_per_split(
        &tables.join("grasp.csv"),
        &[("fingers", "independent"), ("grip", "ramp")],
    );
    let stale = rows_per_split(
        &tables.join("stale_grasp.csv"),
        &[("fingers", "independent")],
    );
    let descent = rows_per_split(&tables.join("descent.csv"), &[]);
    let sweep = rows_per_split(&tables.join("sweep.csv"), &[("speed_m_s", "0.3")]);
    assert!(sweep.0 == 0 && sweep.1 > 100, "{sweep:?}");
    let line = text
        .lines()
        .find(|l| l.starts_with("| sweep | held_out | "))
        .unwrap_or_else(|| panic!("no sweep row in\n{text}"));
    assert!(line.contains(&format!("| {} |", sweep.1)), "{line}");
    assert!(grasp.0 > 100 && descent.0 > 100, "{grasp:?} {descent:?}");
    for (family, (fit, held)) in [("grasp", grasp), ("descent", descent)] {
        for (split, n) in [("fit", fit), ("held_out", held)] {
            let line = text
                .lines()
                .find(|l| l.starts_with(&format!("| {family} | {split} | ")))
                .unwrap_or_else(|| panic!("no {family}/{split} row in\n{text}"));
            assert!(
                line.contains(&format!("| {n} |")),
                "{line}: expected {n} cases"
            );
            assert!(line.contains(&format!("/{n})")), "{line}");
        }
    }
    // Family e: every oracle episode of the table, and its cell-by-cell table.
    let episodes = rows_per_split(&tables.join("shift_lag_oracle.csv"), &[]);
    assert!(episodes.0 == 0 && episodes.1 >= 600, "{episodes:?}");
    let line = text
        .lines()
        .find(|l| l.starts_with("| shift_lag_oracle | held_out | "))
        .unwrap_or_else(|| panic!("no shift_lag_oracle row in\n{text}"));
    assert!(line.contains(&format!("/{})", episodes.1)), "{line}");
    assert!(text.contains("| nearest | 10 | 400 | 20 |"), "{text}");
    // Family f: every conveyor episode, its agreement the table's own, and its cells.
    let lines = conveyor_lines();
    let rows = &lines[1..];
    let agree = rows
        .iter()
        .filter(|l| cell(&lines[0], l, "success") == cell(&lines[0], l, "ulag_success"))
        .count();
    let expected = format!(
        "| conveyor | held_out | {n} | {:.1} % ({agree}/{n}) | - |",
        100.0 * agree as f64 / rows.len() as f64,
        n = rows.len()
    );
    assert!(
        text.lines().any(|l| l == expected),
        "no `{expected}` in\n{text}"
    );
    assert!(text.contains("(family f), cell by cell:"), "{text}");
    assert!(!text.contains("end otherwise in this ulag"), "{text}");
    let md = std::fs::read_to_string(dir.path().join("calibration.md")).unwrap();
    assert!(md.contains("| none | 4 | 200 | 20 |"), "{md}");
    assert!(md.contains("| grasp | held_out |"));
    // calibration.md holds family f's agreement and cells as the printout does.
    assert!(
        md.lines().any(|l| l == expected),
        "no `{expected}` in\n{md}"
    );
    assert!(md.contains("(family f), cell by cell:"), "{md}");
    check_figures(dir.path(), &o.stderr);
    let compared = csv::Reader::from_path(&cases).unwrap().records().count();
    assert!(stale.1 > 100, "{stale:?}");
    assert_eq!(
        compared,
        all_grasps.0 + all_grasps.1 + descent.0 + descent.1 + sweep.1 + stale.1
    );
}

/// With the `figures` feature the six calibration figures are in `dir`; without it none is,
/// and `calibrate` said so on `stderr`.
#[cfg(feature = "cli")]
fn check_figures(dir: &Path, stderr: &[u8]) {
    let drawn = cfg!(feature = "figures");
    for name in ["grasp_maps", "descent_maps", "sweep_pushes"] {
        for ext in ["png", "svg"] {
            let f = format!("calibration_{name}.{ext}");
            let len = std::fs::metadata(dir.join(&f)).map_or(0, |m| m.len());
            assert_eq!(len > 1000, drawn, "{f}: {len} bytes");
        }
    }
    let said = String::from_utf8_lossy(stderr).contains("calibration figures not drawn");
    assert_eq!(said, !drawn, "{}", String::from_utf8_lossy(stderr));
}

#[test]
fn held_out_agreement_meets_the_targets_it_reaches() {
    use ulag::experiment::calibrate::{agreement, compare_cases, Family, Split};
    let tables = committed();
    let report = agreement(&compare_cases(&ulag::Config::default(), &tables).unwrap());
    let held = |family: Family| &report[&(family, Split::HeldOut)];
    let push_median_mm = |family| held(family).push_median_worst_m().unwrap().0 * 1e3;
    // The targets: ≥ 95 % outcome agreement on held-out grasps (yaw 15–45°), at the
    // nominal depth and at the others, and on the premature closures' second tries.
    for family in [Family::Grasp, Family::GraspDepth, Family::StaleGrasp] {
        assert!(
            held(family).rate() >= 0.95,
            "{family:?}: {:?}",
            held(family)
        );
    }
    // Push distances within 3 mm median: descents and the premature closures.
    for family in [Family::Descent, Family::StaleGrasp] {
        let m = push_median_mm(family);
        assert!(m <= 3.0, "{family:?}: median push error {m} mm");
    }
    // Not reached (README "Fidelity"): held-out descents agree 93.6 % (target 95 %), sweeps
    // err 5.7 mm median (target 3 mm). Held at today's level so that they cannot regress.
    assert!(
        held(Family::Descent).rate() >= 0.935,
        "{:?}",
        held(Family::Descent).rate()
    );
    let m = push_median_mm(Family::Sweep);
    assert!(m <= 6.0, "sweep: median push error {m} mm");
}

#[test]
fn oracle_episodes_agree_with_pybullet_episode_by_episode() {
    use ulag::experiment::calibrate::compare_oracle_episodes;
    let tables = committed();
    let eps = compare_oracle_episodes(&ulag::Config::default(), &tables).unwrap();
    assert!(eps.len() >= 600);
    let agree = eps
        .iter()
        .filter(|e| e.pybullet_success == e.ulag_success)
        .count();
    // 1,198 of 1,200 today (two PyBullet cubes bounced 2.3 cm from the place target).
    assert!(
        agree as f64 >= 0.98 * eps.len() as f64,
        "{agree}/{}",
        eps.len()
    );
    for mode in [ulag::Mode::None, ulag::Mode::Nearest] {
        assert!(eps.iter().any(|e| e.mode == mode), "{mode}");
    }
}

#[test]
fn an_oracle_table_from_other_draws_is_refused_naming_the_row() {
    let root = committed();
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root.join("shift_lag_oracle.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().take(3).map(String::from).collect();
    let h: Vec<&str> = lines[0].split(',').collect();
    let col = h.iter().position(|c| *c == "cube_x0_m").unwrap();
    let mut f: Vec<String> = lines[2].split(',').map(String::from).collect();
    f[col] = "0.5".into();
    lines[2] = f.join(",");
    std::fs::write(
        dir.path().join("shift_lag_oracle.csv"),
        lines.join("\n") + "\n",
    )
    .unwrap();
    let e =
        ulag::experiment::calibrate::compare_oracle_episodes(&ulag::Config::default(), dir.path())
            .unwrap_err();
    assert!(matches!(e, ulag::Error::TableRow { row: 3, .. }), "{e:?}");
    let e = e.to_string();
    assert!(e.contains("row 3") && e.contains("draw"), "{e}");
}

#[cfg(feature = "cli")]
#[test]
fn calibrate_without_tables_names_the_directory() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args(["calibrate", "--tables", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--tables") && err.contains("grasp.csv"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// The committed tables' directory.
fn committed() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/calibration")
}

/// A copy of the committed tables in a fresh directory, with `table` replaced by what `edit`
/// makes of its text (`None`: the table removed).
#[cfg(feature = "cli")]
fn corrupted(table: &str, edit: impl Fn(&str) -> Option<String>) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(committed()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
    }
    let path = dir.path().join(table);
    match edit(&std::fs::read_to_string(&path).unwrap()) {
        Some(text) => std::fs::write(&path, text).unwrap(),
        None => std::fs::remove_file(&path).unwrap(),
    }
    dir
}

/// `text` with the cell of `column` in row `row` (the header is row 1) set to `value`.
fn with_cell(text: &str, row: usize, column: &str, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let col = lines[0].split(',').position(|c| c == column).unwrap();
    let mut cells: Vec<String> = lines[row - 1].split(',').map(String::from).collect();
    cells[col] = value.to_string();
    lines[row - 1] = cells.join(",");
    lines.join("\n") + "\n"
}

/// How to corrupt a committed table: its text to the corrupted text (`None`: remove it).
#[cfg(feature = "cli")]
type Edit = Box<dyn Fn(&str) -> Option<String>>;

/// Corruptions of the committed tables: which table, how, and what the refusal must say.
/// Before, each of them ran to the end and printed an agreement table in which a family had
/// vanished, doubled or been computed from an impossible value.
#[cfg(feature = "cli")]
fn corruptions() -> Vec<(&'static str, Edit, Vec<&'static str>)> {
    vec![
        (
            "sweep.csv",
            Box::new(|_| Some(String::new())),
            vec!["the file is empty"],
        ),
        (
            "sweep.csv",
            Box::new(|t| Some(t.lines().next().unwrap().to_string() + "\n")),
            vec!["a header and no row"],
        ),
        (
            "descent.csv",
            Box::new(|t| Some(t.to_string() + t.split_once('\n').unwrap().1)),
            vec!["row 1974: the case of row 2 again (dx_m -0.04, dy_m -0.07, yaw_deg 0)"],
        ),
        (
            "grasp.csv",
            Box::new(|t| Some(t.repeat(2))),
            vec!["row 2766: the header again"],
        ),
        (
            "shift_lag_oracle.csv",
            Box::new(|_| None),
            vec![
                "shift_lag_oracle.csv: no such table",
                "--families e --episodes-from",
            ],
        ),
        (
            "descent.csv",
            Box::new(|t| Some(with_cell(t, 2, "dx_m", "NaN"))),
            vec!["row 2: column dx_m: `NaN` is not a finite number"],
        ),
        (
            "grasp.csv",
            Box::new(|t| Some(with_cell(t, 5, "approach_m", "inf"))),
            vec!["row 5: column approach_m: `inf` is not a finite number"],
        ),
        (
            "sweep.csv",
            Box::new(|t| Some(with_cell(t, 3, "push_m", "-0.01"))),
            vec!["row 3: column push_m: `-0.01` is not a finite number ≥ 0"],
        ),
        (
            "stale_grasp.csv",
            Box::new(|t| Some(with_cell(t, 4, "second_captured", "0.5"))),
            vec!["row 4: column second_captured: `0.5` is not a 0/1 flag"],
        ),
        (
            "shift_lag_oracle.csv",
            Box::new(|t| Some(with_cell(t, 2, "success", "0"))),
            vec!["row 2: column success: 0 where outcome is `success`"],
        ),
        (
            "shift_lag_oracle.csv",
            Box::new(|t| Some(with_cell(t, 3, "mode", "uar"))),
            vec!["row 3: column mode: `uar` is not a mode the harness scripts"],
        ),
        (
            "shift_lag_oracle.csv",
            // Row 2 again at the end: the same episode, the same draws.
            Box::new(|t| Some(t.to_string() + t.lines().nth(1).unwrap() + "\n")),
            vec!["row 1202: the case of row 2 again (mode none, shift_cm 0, lag_ms 0, seed 0)"],
        ),
        (
            "sweep.csv",
            Box::new(|t| Some(t.replace(",0.3,", ",0.25,"))),
            vec!["none of its 276 rows is of the protocol ulag compares (at 0.3 m/s)"],
        ),
    ]
}

#[cfg(feature = "cli")]
#[test]
fn calibrate_refuses_corrupted_tables_naming_file_row_and_column() {
    for (table, edit, needles) in corruptions() {
        let dir = corrupted(table, edit);
        let o = ulag(&["calibrate", "--tables", arg(dir.path())]);
        let e = fails_with(&o, &needles);
        assert!(e.contains(table) && !e.contains("panicked"), "{e}");
        assert!(o.stdout.is_empty(), "{table}: printed a result");
    }
}

#[cfg(feature = "cli")]
#[test]
fn calibrate_finds_the_committed_tables_from_any_directory() {
    let elsewhere = tempfile::tempdir().unwrap();
    let away = ulag_in(Some(elsewhere.path()), &["calibrate"]);
    assert!(
        away.status.success(),
        "{}",
        String::from_utf8_lossy(&away.stderr)
    );
    let root = ulag_in(Some(Path::new(env!("CARGO_MANIFEST_DIR"))), &["calibrate"]);
    assert_eq!(away.stdout, root.stdout);
    let help = ulag(&["calibrate", "--help"]);
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains(&format!(
            "[default: the tables committed with ulag's source, {}",
            committed().display()
        )),
        "{help}"
    );
}

/// A bad --out or --cases is refused before any case runs: nothing is printed, nothing is
/// written.
#[cfg(feature = "cli")]
#[test]
fn calibrate_refuses_a_bad_out_or_cases_before_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "mine").unwrap();
    let grasp = committed().join("grasp.csv");
    let cases: [(&str, std::path::PathBuf, &str); 5] = [
        (
            "--out",
            file.clone(),
            "it is not a directory: --out names a directory",
        ),
        ("--out", file.join("under"), "a-file is not a directory"),
        (
            "--cases",
            dir.path().to_path_buf(),
            "is a directory: --cases names the CSV file",
        ),
        (
            "--cases",
            dir.path().join("no/such/c.csv"),
            "no/such is not a directory",
        ),
        ("--cases", grasp, "a table this comparison reads"),
    ];
    for (flag, path, needle) in cases {
        let o = ulag(&["calibrate", flag, arg(&path)]);
        fails_with(&o, &[flag, needle]);
        assert!(
            o.stdout.is_empty(),
            "{flag} {}: ran before refusing",
            path.display()
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["a-file"]);
}

/// The committed conveyor table (family f): its header and rows as lines.
fn conveyor_lines() -> Vec<String> {
    let text = std::fs::read_to_string(committed().join("conveyor.csv")).unwrap();
    text.lines().map(String::from).collect()
}

/// The cell of `column` in a line of the conveyor table whose header is `header`.
fn cell<'a>(header: &str, line: &'a str, column: &str) -> &'a str {
    let col = header.split(',').position(|c| c == column).unwrap();
    line.split(',').nth(col).unwrap()
}

/// A small family f table from the committed rows: shift 0, latency fixed:66, seeds 0..4,
/// `nearest` at 5 cm/s (rows 2–6: PyBullet misses seeds 0 and 4, ulag succeeds in all five),
/// then `uar-pf-cv` at 10 cm/s (rows 7–11), each by seed.
fn small_conveyor_table() -> String {
    let lines = conveyor_lines();
    let h = &lines[0];
    let mut rows: Vec<&str> = lines[1..]
        .iter()
        .filter(|l| {
            let seed: u32 = cell(h, l, "seed").parse().unwrap();
            let cell_of = (cell(h, l, "mode"), cell(h, l, "speed_cm_s"));
            seed < 5
                && cell(h, l, "shift_cm") == "0.0"
                && cell(h, l, "latency") == "fixed:66"
                && matches!(cell_of, ("nearest", "5.0") | ("uar-pf-cv", "10.0"))
        })
        .map(String::as_str)
        .collect();
    rows.sort_by_key(|l| {
        (
            cell(h, l, "mode"),
            cell(h, l, "seed").parse::<u32>().unwrap(),
        )
    });
    assert_eq!(rows.len(), 10);
    format!("{h}\n{}\n", rows.join("\n"))
}

/// `text` as the conveyor table of a fresh directory, compared.
fn compare_conveyor(
    text: &str,
) -> ulag::Result<Vec<ulag::experiment::calibrate::ConveyorComparison>> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("conveyor.csv"), text).unwrap();
    ulag::experiment::calibrate::compare_conveyor_episodes(&ulag::Config::default(), dir.path())
}

#[test]
fn a_small_conveyor_table_is_compared_episode_by_episode() {
    use ulag::experiment::calibrate::{add_conveyor_agreement, conveyor_cells_markdown};
    use ulag::experiment::calibrate::{Family, Report, Split};
    let eps = compare_conveyor(&small_conveyor_table()).unwrap();
    let count = |mode: ulag::Mode| {
        let of: Vec<_> = eps.iter().filter(|e| e.mode == mode).collect();
        let agree = of.iter().filter(|e| e.pybullet_success == e.ulag_success);
        (
            of.len(),
            agree.count(),
            of.iter().filter(|e| e.ulag_success).count(),
        )
    };
    assert_eq!(count(ulag::Mode::Nearest), (5, 3, 5));
    assert!(eps.iter().all(|e| e.as_replayed()), "{eps:?}");
    // uar-pf-cv's episodes change with the retargeter: its counts are the table's own.
    let table = small_conveyor_table();
    let h = table.lines().next().unwrap();
    let pf_cv: Vec<&str> = table.lines().skip(6).collect();
    let tabled = |column: &str| pf_cv.iter().filter(|l| cell(h, l, column) == "1").count();
    let pf_agree = pf_cv
        .iter()
        .filter(|l| cell(h, l, "success") == cell(h, l, "ulag_success"))
        .count();
    let (n, agree, ulag_successes) = count(ulag::Mode::UarPfCv);
    assert_eq!(
        (n, agree, ulag_successes),
        (5, pf_agree, tabled("ulag_success"))
    );
    let mut report = Report::new();
    add_conveyor_agreement(&mut report, &eps);
    let a = &report[&(Family::Conveyor, Split::HeldOut)];
    assert_eq!((a.cases, a.agree, report.len()), (10, 3 + pf_agree, 1));
    let md = conveyor_cells_markdown(&eps);
    assert!(
        md.contains("| nearest | 5 | 0 | fixed:66 | 5 | 3 | 5 | 3 |"),
        "{md}"
    );
    let pf_line = format!(
        "| uar-pf-cv | 10 | 0 | fixed:66 | 5 | {} | {} | {pf_agree} |",
        tabled("success"),
        tabled("ulag_success")
    );
    assert!(md.contains(&pf_line), "{pf_line}\n{md}");
    assert!(!md.contains("end otherwise"), "{md}");
    // Cells of other latencies are listed apart, in the canonical spelling of their spec.
    let other = with_cell(
        &small_conveyor_table(),
        3,
        "latency",
        "lognormal:100.0:0.50",
    );
    let md = conveyor_cells_markdown(&compare_conveyor(&other).unwrap());
    assert!(md.contains("| nearest | 5 | 0 | fixed:66 | 4 |"), "{md}");
    assert!(
        md.contains("| nearest | 5 | 0 | lognormal:100:0.5 | 1 |"),
        "{md}"
    );
}

#[test]
fn the_committed_conveyor_table_replays_as_tabled_and_agrees_as_printed() {
    use ulag::experiment::calibrate::{add_conveyor_agreement, Family, Report, Split};
    let lines = conveyor_lines();
    let h = &lines[0];
    let rows = &lines[1..];
    let eps = compare_conveyor(&lines.join("\n")).unwrap();
    assert_eq!(eps.len(), rows.len());
    // Every episode ends in ulag as the one whose goals the harness replayed: the table is
    // this ulag's. A change to a retargeter or the pipeline that changes them needs the
    // table written again (README, "Fidelity").
    let off: Vec<_> = eps.iter().filter(|e| !e.as_replayed()).collect();
    assert!(off.is_empty(), "{} stale rows: {off:?}", off.len());
    // The agreement is the table's own: PyBullet's success against ulag's, row by row.
    let tabled = rows
        .iter()
        .filter(|l| cell(h, l, "success") == cell(h, l, "ulag_success"))
        .count();
    let mut report = Report::new();
    add_conveyor_agreement(&mut report, &eps);
    let a = &report[&(Family::Conveyor, Split::HeldOut)];
    assert_eq!((a.cases, a.agree), (rows.len(), tabled));
    // 151 of 160 today (94.4 %): nine PyBullet cubes not placed where ulag's were.
    assert!(a.rate() >= 0.94, "{a:?}");
}

#[test]
fn a_conveyor_table_that_cannot_be_is_refused_naming_row_and_column() {
    let table = small_conveyor_table();
    let h = table.lines().next().unwrap().to_string();
    let without = |column: &str| {
        let col = h.split(',').position(|c| c == column).unwrap();
        let lines = table.lines().map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(col);
            cells.join(",")
        });
        lines.collect::<Vec<_>>().join("\n") + "\n"
    };
    let second = table.lines().nth(1).unwrap();
    let again = format!("{table}{second}\n");
    let cases: Vec<(String, &str)> = vec![
        (
            without("conveyor_dir_rad"),
            "row 1: the header has no column `conveyor_dir_rad`",
        ),
        (
            without("ulag_outcome"),
            "row 1: the header has no column `ulag_outcome`",
        ),
        (
            with_cell(&table, 3, "speed_cm_s", "fast"),
            "row 3: column speed_cm_s: `fast` is not a finite number ≥ 0",
        ),
        (
            with_cell(&table, 2, "cube_x0_m", ""),
            "row 2: column cube_x0_m: the cell is empty",
        ),
        (
            with_cell(&table, 4, "mode", "icp"),
            "row 4: column mode: `icp` is not a mode family f replays",
        ),
        (
            with_cell(&table, 2, "split", "train"),
            "row 2: column split: unknown variant `train`",
        ),
        (
            with_cell(&table, 2, "split", "fit"),
            "row 2: column split: `fit` where the harness's split is `held_out`",
        ),
        (
            with_cell(&table, 5, "latency", "fixed:soon"),
            "row 5: column latency:",
        ),
        (
            with_cell(&table, 5, "updates", "sometimes"),
            "row 5: column updates:",
        ),
        (
            with_cell(&table, 6, "outcome", "flew_away"),
            "row 6: column outcome: unknown variant `flew_away`",
        ),
        (
            with_cell(&table, 6, "ulag_outcome", "flew_away"),
            "row 6: column ulag_outcome: unknown variant `flew_away`",
        ),
        (
            with_cell(&table, 4, "ulag_success", "0"),
            "row 4: column ulag_success: 0 where ulag_outcome is `success`",
        ),
        (
            with_cell(&table, 7, "ulag_contact", "yes"),
            "row 7: column ulag_contact: `yes` is not a 0/1 flag",
        ),
        (
            with_cell(&table, 2, "success", "1"),
            "row 2: column success: 1 where outcome is `not_placed`",
        ),
        (
            with_cell(&table, 3, "family", "sweep"),
            "row 3: column family: `sweep` where this table holds `conveyor`",
        ),
        (
            again,
            "row 12: the case of row 2 again (mode nearest, shift_cm 0, speed_cm_s 5, seed 0",
        ),
        (
            with_cell(&table, 4, "conveyor_dir_rad", "0.5"),
            "row 4: its initial cube, shift or conveyor direction is not ulag's draw for seed 2",
        ),
        (
            with_cell(&table, 8, "speed_cm_s", "60"),
            "row 8: `motion.speed_m_s` = 0.6 is out of range",
        ),
        (
            with_cell(&table, 8, "travel_m", "0.5"),
            "row 8: `motion.travel_m` = 0.5 is out of range",
        ),
        (
            with_cell(&table, 9, "drop_prob", "1.5"),
            "row 9: `stream.drop_prob` = 1.5 is out of range",
        ),
    ];
    for (text, needle) in cases {
        let e = compare_conveyor(&text).unwrap_err();
        assert!(matches!(e, ulag::Error::TableRow { .. }), "{e:?}");
        let e = e.to_string();
        assert!(
            e.contains("conveyor.csv") && e.contains(needle),
            "{needle}\n{e}"
        );
    }
}

#[test]
fn a_conveyor_row_from_another_ulag_is_compared_and_said_to_be_stale() {
    use ulag::experiment::calibrate::conveyor_cells_markdown;
    let table = small_conveyor_table();
    let table = with_cell(
        &with_cell(&table, 3, "ulag_outcome", "miss"),
        3,
        "ulag_success",
        "0",
    );
    let eps = compare_conveyor(&table).unwrap();
    let off: Vec<_> = eps.iter().filter(|e| !e.as_replayed()).collect();
    assert_eq!(off.len(), 1);
    assert_eq!(
        (off[0].seed, off[0].ulag_outcome),
        (1, ulag::Outcome::Success)
    );
    let md = conveyor_cells_markdown(&eps);
    assert!(
        md.contains("1 of 10 episodes end otherwise in this ulag than the episodes whose goals the harness replayed")
            && md.contains("nearest at shift 0 cm, 5 cm/s, seed 1, `success` here, `miss` there"),
        "{md}"
    );
}
