//! The conveyor's figures on the command line: a grid whose cube moves gets
//! `fig_conveyor_success` and `fig_conveyor_lag` (PNG and SVG) beside the others, with its
//! cells' rates and counts and each mode's episodes without pad contact written in them; a
//! still run gets neither; `ulag report` redraws them from `episodes.csv`, and removes them
//! where no cube moves.
#![cfg(all(feature = "cli", feature = "figures"))]

use std::path::Path;

#[path = "common/cli.rs"]
mod cli_run;
use cli_run::{arg, ok, ok_grid, rows};
use ulag::experiment::outputs::{CONVEYOR_FIGURE_FILES, FIGURES_DIR, STREAM_FIGURE_FILES};

/// A small stream grid: `nearest` and `uar-pf-cv` at shift 0 on a 30 Hz camera with two
/// latencies and every-frame updates, 2 seeds, on a 6 cm belt; the speeds are added per test.
const CAMERA: [&str; 20] = [
    "--modes",
    "nearest,uar-pf-cv",
    "--shifts-cm",
    "0",
    "--set",
    "motion.travel_m=0.06",
    "--latencies",
    "fixed:66,uniform:100:250",
    "--period-ms",
    "33.3",
    "--drop-prob",
    "0",
    "--updates",
    "every-frame",
    "--seeds",
    "2",
    "--backend",
    "cpu",
    "--threads",
    "2",
];

/// `ulag grid` of [`CAMERA`] at belt speeds `speeds` (cm/s, comma-separated) into `dir`.
fn grid(dir: &Path, speeds: &str) {
    ok_grid(dir, &[&CAMERA[..], &["--speeds-cm-s", speeds]].concat());
}

/// Which of the conveyor's figure files `dir` holds.
fn conveyor_figures(dir: &Path) -> Vec<&'static str> {
    let figs = dir.join(FIGURES_DIR);
    CONVEYOR_FIGURE_FILES
        .into_iter()
        .filter(|f| figs.join(f).is_file())
        .collect()
}

fn svg(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(FIGURES_DIR).join(format!("{name}.svg"))).unwrap()
}

#[test]
fn a_moving_run_gets_the_conveyor_figures_with_its_counts_in_them() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("run");
    grid(&d, "0,5");
    assert_eq!(conveyor_figures(&d), CONVEYOR_FIGURE_FILES);
    let r = rows(&d);
    assert_eq!(r.len(), 16);
    let success = svg(&d, "fig_conveyor_success");
    // A cell per (speed, latency): 2 seeds each, its rate written in it.
    let cells = success.lines().filter(|l| *l == "n = 2").count();
    assert_eq!(cells, 2 * 2 * 2, "{success}");
    for m in [
        "nearest",
        "uar-pf-cv",
        "belt speed (cm/s)",
        "fixed:66",
        "uniform:100:250",
    ] {
        assert!(success.contains(m), "{m}");
    }
    let lag = svg(&d, "fig_conveyor_lag");
    for m in ["nearest", "uar-pf-cv"] {
        let of = r.iter().filter(|x| x["mode"] == m);
        let skipped = of
            .clone()
            .filter(|x| x["contact_offset_mm"].is_empty())
            .count();
        let caption = format!("{m}: {skipped} of {} without pad contact", of.count());
        assert!(lag.contains(&caption), "{caption}: {lag}");
    }
    assert!(lag.contains("v · mean frame age (mm)") && lag.contains("5 cm/s"));
}

#[test]
fn a_still_run_gets_none_and_a_report_redraws_or_removes_them() {
    let t = tempfile::tempdir().unwrap();
    let (moving, still) = (t.path().join("moving"), t.path().join("still"));
    grid(&moving, "0,5");
    grid(&still, "0");
    assert!(conveyor_figures(&still).is_empty());
    for f in STREAM_FIGURE_FILES {
        assert!(still.join(FIGURES_DIR).join(f).is_file(), "{f}");
    }
    // `report` draws them again from episodes.csv.
    let figs = moving.join(FIGURES_DIR);
    for f in CONVEYOR_FIGURE_FILES {
        std::fs::remove_file(figs.join(f)).unwrap();
    }
    ok(&["report", arg(&moving)]);
    assert_eq!(conveyor_figures(&moving), CONVEYOR_FIGURE_FILES);
    // A report of a still run removes those an earlier report of moving rows left.
    for f in CONVEYOR_FIGURE_FILES {
        std::fs::copy(figs.join(f), still.join(FIGURES_DIR).join(f)).unwrap();
    }
    ok(&["report", arg(&still)]);
    assert!(conveyor_figures(&still).is_empty());
}
