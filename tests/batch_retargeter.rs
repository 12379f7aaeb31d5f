//! Batch retargeters (`BatchRetargeter`, the hook the Python package plugs into): asked once
//! per tick per mode with every environment of that mode updating in the tick, wrapped in the
//! same guard and two-stage decision as per-environment retargeters; a failure or an answer
//! of the wrong length ends the run with an error naming the mode and the episodes, and the
//! rows already written stay.

use std::sync::Mutex;

use ulag::backend::CpuBackend;
use ulag::experiment::grid::{run_grid, GridOptions, GridSpec};
use ulag::experiment::run_dir::read_rows;
use ulag::retarget::{
    BatchRetargeter, EpisodeState, Mode, Nearest, Needs, RetargetInput, RetargetOutput, Retargeter,
};
use ulag::{run_batch, Config, EpisodeRecord, Error, Model, RunOptions};

/// `nearest`, asked in batches; keeps the size of every call and fails on call `fail_at`.
struct BatchedNearest {
    calls: Mutex<Vec<usize>>,
    fail_at: Option<usize>,
    short: bool,
}

impl BatchedNearest {
    fn new() -> Self {
        Self {
            calls: Mutex::new(Vec::new()),
            fail_at: None,
            short: false,
        }
    }
}

impl BatchRetargeter for BatchedNearest {
    fn needs(&self) -> Needs {
        Retargeter::needs(&Nearest)
    }
    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
        _states: &mut [&mut EpisodeState],
    ) -> Result<Vec<Option<RetargetOutput>>, String> {
        let mut calls = self.calls.lock().unwrap();
        calls.push(inputs.len());
        if self.fail_at == Some(calls.len()) {
            return Err("Traceback: ValueError: boom".into());
        }
        let mut out: Vec<_> = inputs.iter().map(|i| Nearest.retarget(cfg, i)).collect();
        if self.short {
            out.pop();
        }
        Ok(out)
    }
}

fn grid(modes: Vec<Mode>) -> GridSpec {
    GridSpec {
        modes,
        shifts_cm: vec![0.0, 4.0, 8.0],
        lags_ms: vec![0.0, 100.0, 300.0],
        seeds: 6,
        seed_base: 0,
        ..GridSpec::paper()
    }
}

fn model_with(r: std::sync::Arc<BatchedNearest>) -> Model {
    Model::new(Config::default())
        .unwrap()
        .with_batch_retargeter("batched-nearest", r)
        .unwrap()
}

fn without_timing(r: &EpisodeRecord) -> EpisodeRecord {
    let mut r = r.clone();
    r.retarget_compute_ms = 0.0;
    r.mode = Mode::Nearest;
    r
}

#[test]
fn a_batch_retargeter_is_asked_once_per_tick_and_reproduces_its_per_environment_form() {
    let probe = std::sync::Arc::new(BatchedNearest::new());
    let model = model_with(probe.clone());
    let custom = model.mode("batched-nearest").unwrap();
    let g = grid(vec![Mode::Nearest, custom.clone(), Mode::Uar]);
    let specs = g.plan(None).unwrap();
    let (out, _) = run_batch(&model, &CpuBackend, &specs, &RunOptions::default()).unwrap();
    let rows: Vec<EpisodeRecord> = out.into_iter().map(|o| o.record).collect();
    let n = rows.len() / 3;
    for (b, c) in rows[..n].iter().zip(&rows[n..2 * n]) {
        assert_eq!(c.mode, custom);
        assert_eq!(without_timing(c), without_timing(b));
    }
    // Every update of the custom mode went through one call per tick holding all of them.
    let calls = probe.calls.lock().unwrap();
    let updates: usize = calls.iter().sum();
    let applied = rows[n..2 * n]
        .iter()
        .filter(|r| r.retarget_latency_ms.is_some() && !r.guard_rejected)
        .count();
    assert!(calls.iter().all(|&c| c > 0));
    assert!(
        updates > 0 && updates <= applied,
        "{updates} updates, {applied} applied"
    );
    assert!(
        calls.len() < updates,
        "{} calls for {updates} updates: not batched",
        calls.len()
    );
}

#[test]
fn a_failing_batch_retargeter_ends_the_run_naming_the_mode_and_episodes_and_keeps_finished_rows() {
    let dir = tempfile::tempdir().unwrap();
    let probe = std::sync::Arc::new(BatchedNearest {
        fail_at: Some(3),
        ..BatchedNearest::new()
    });
    let model = model_with(probe.clone());
    let custom = model.mode("batched-nearest").unwrap();
    let g = grid(vec![Mode::None, custom]);
    let opts = GridOptions {
        batch_size: 16,
        ..GridOptions::new(dir.path(), &CpuBackend)
    };
    let Err(e) = run_grid(&model, &CpuBackend, &g, &opts) else {
        panic!("the run did not fail");
    };
    assert!(matches!(e, Error::RetargeterFailed { .. }), "{e}");
    let msg = e.to_string();
    for needle in [
        "mode `batched-nearest`",
        "shift_cm=",
        "seed=",
        "ValueError: boom",
    ] {
        assert!(msg.contains(needle), "lacks {needle:?}: {msg}");
    }
    let (rows, _) = read_rows(&dir.path().join("episodes.csv")).unwrap();
    assert!(!rows.is_empty(), "the finished episodes' rows were lost");
    assert!(rows.len() < g.plan(None).unwrap().len());
}

#[test]
fn an_answer_of_the_wrong_length_is_an_error_that_says_so() {
    let probe = std::sync::Arc::new(BatchedNearest {
        short: true,
        ..BatchedNearest::new()
    });
    let model = model_with(probe);
    let g = grid(vec![model.mode("batched-nearest").unwrap()]);
    let e = run_batch(
        &model,
        &CpuBackend,
        &g.plan(None).unwrap(),
        &RunOptions::default(),
    )
    .err()
    .expect("the run failed");
    let msg = e.to_string();
    assert!(msg.contains("mode `batched-nearest`"), "{msg}");
    assert!(msg.contains("it answered"), "{msg}");
}
