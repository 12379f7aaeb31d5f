//! The Rerun recordings (feature `rerun`), read back with Rerun's own reader: the rerun-sdk
//! Python package of the pinned version (`tests/common/rrd_summary.py`, run by
//! `ULAG_RERUN_PYTHON`, else `python3`). A recording of each mode's replayed episode holds
//! the expected entities, one depth image and one segmentation per capture, each capture's
//! cloud with the point count of its frame dump, the configured particle count at every
//! particle-filter step, and the outcome among its events. Without rerun-sdk the test says so
//! and passes, unless `ULAG_REQUIRE_RERUN=1` (CI), where it fails.
#![cfg(feature = "rerun")]

use std::path::Path;
use std::process::Command;

use ulag::backend::CpuBackend;
use ulag::experiment::grid::{run_grid, GridOptions, GridSpec};
use ulag::experiment::replay::{ReplayOutputs, RunToReplay, Selection};
use ulag::{Mode, Model};

/// The rerun-sdk version that reads the crate's recordings (the `rerun` crate's).
const RERUN_SDK: &str = "0.36.3";

/// The Python that has rerun-sdk, or why there is none (the test is then skipped, or fails
/// with `ULAG_REQUIRE_RERUN=1`).
fn python() -> Option<String> {
    let py = std::env::var("ULAG_RERUN_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = Command::new(&py)
        .args(["-c", "import rerun; print(rerun.__version__)"])
        .output();
    let why = match probe {
        Ok(o) if o.status.success() => {
            let v = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if v == RERUN_SDK {
                return Some(py);
            }
            format!("{py} has rerun-sdk {v}, not {RERUN_SDK}")
        }
        Ok(_) => format!("{py} has no rerun-sdk (pip install rerun-sdk=={RERUN_SDK})"),
        Err(e) => format!("no {py}: {e}"),
    };
    if std::env::var("ULAG_REQUIRE_RERUN").as_deref() == Ok("1") {
        panic!("ULAG_REQUIRE_RERUN=1 but {why}");
    }
    eprintln!("skipped: {why}; set ULAG_RERUN_PYTHON to a Python with rerun-sdk=={RERUN_SDK}");
    None
}

/// The summary `rrd_summary.py` prints of the recording at `rrd`.
fn summary(py: &str, rrd: &Path) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/common/rrd_summary.py");
    let o = Command::new(py).arg(script).arg(rrd).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The point count of each frame dump's cloud in `dir`, by capture index.
fn dumped_clouds(dir: &Path) -> Vec<(usize, usize)> {
    let mut v = Vec::new();
    for k in 0.. {
        let ply = dir.join(format!("frame_{k}_cloud.ply"));
        if !ply.exists() {
            break;
        }
        v.push((k, ulag::io::ply::read_points(&ply).unwrap().len()));
    }
    v
}

#[test]
fn recordings_read_back_with_rerun_hold_every_capture_particle_and_the_outcome() {
    let Some(py) = python() else { return };
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    let grid = GridSpec {
        modes: Mode::ALL.to_vec(),
        shifts_cm: vec![10.0],
        lags_ms: vec![100.0],
        seeds: 4,
        ..GridSpec::paper()
    };
    let model = Model::new(ulag::Config::default()).unwrap();
    run_grid(
        &model,
        &CpuBackend,
        &grid,
        &GridOptions::new(&dir, &CpuBackend),
    )
    .unwrap();
    let run = RunToReplay::open(&dir).unwrap();
    let rows: Vec<_> = Mode::ALL
        .iter()
        .map(|m| {
            let sel = Selection::episode(&format!("{m}/10/100/3")).unwrap();
            run.select(&sel).unwrap().remove(0)
        })
        .collect();
    let outputs = ReplayOutputs {
        trace: None,
        dump_frames: Some(t.path().join("dumps")),
        rerun: Some(t.path().join("rrd")),
    };
    let done = run.replay(&run.model().unwrap(), &rows, &outputs).unwrap();
    for d in &done {
        let s = summary(&py, &t.path().join("rrd").join(format!("{}.rrd", d.name)));
        check(
            &s,
            &t.path().join("dumps").join(&d.name),
            &d.replayed,
            &model,
        );
    }
}

/// One recording's summary against its episode's frame dumps and row.
fn check(s: &serde_json::Value, dumps: &Path, row: &ulag::EpisodeRecord, model: &Model) {
    let name = &row.mode;
    let entities = s["entities"].as_object().unwrap();
    for e in [
        "/world/table",
        "/world/camera",
        "/world/camera/depth",
        "/world/camera/segmentation",
        "/world/captures/cloud",
        "/world/captures/proxy",
        "/world/scene/cube",
        "/world/scene/arm",
        "/world/ee_path",
        "/scalars/ee_to_goal_m",
        "/events",
    ] {
        assert!(entities.contains_key(e), "{name}: no {e} in {entities:?}");
    }
    let clouds = dumped_clouds(dumps);
    let captures: Vec<u64> = (0..clouds.len() as u64).collect();
    let as_u64 = |v: &serde_json::Value| -> Vec<u64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap())
            .collect()
    };
    assert!(!clouds.is_empty(), "{name}");
    assert_eq!(
        as_u64(&s["depth_captures"]),
        captures,
        "{name}: one depth image per capture"
    );
    assert_eq!(as_u64(&s["segmentation_captures"]), captures, "{name}");
    for (k, n) in clouds {
        assert_eq!(
            s["cloud_points"][k.to_string()],
            n,
            "{name}: capture {k}'s cloud"
        );
    }
    let n = model.cfg.pf.particles as u64;
    let after = as_u64(&s["particles_after"]);
    if matches!(name, Mode::UarPf | Mode::UarPfCv) {
        assert!(
            !after.is_empty() && after.iter().all(|c| *c == n),
            "{name}: {after:?}"
        );
        assert!(entities.contains_key("/world/pf/belief_mean"), "{name}");
    } else {
        assert!(after.is_empty(), "{name}: particles without a filter");
    }
    if row.icp_fitness.is_some() {
        assert!(
            entities.contains_key("/world/retarget/stale_cloud_icp"),
            "{name}"
        );
    }
    let outcome = format!("outcome: {}", row.outcome.name());
    let events: Vec<&str> = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|e| e.as_str())
        .collect();
    assert!(
        events.iter().any(|e| e.starts_with(&outcome)),
        "{name}: {events:?}"
    );
}
