//! `replay`: simulate episodes of a finished run again (the library's
//! `ulag::experiment::replay`), the interpreter released, with the Python retargeters of a
//! run of custom modes plugged in by name.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use pyo3::prelude::*;

use ulag::experiment::replay::{CameraFilter, ReplayOutputs, RunToReplay, Selection};
use ulag::Outcome;

use crate::errors::to_py;
use crate::retargeter::{PyRetargeter, RaisedSlot};

/// The rows to replay, as `ulag.replay` checked its arguments; a dict of these keys.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct SelectionArgs {
    /// `MODE/SHIFT_CM/LAG_MS/SEED`, or `None` for the filters.
    episode: Option<String>,
    mode: Option<String>,
    outcome: Option<String>,
    shift_cm: Option<f64>,
    lag_ms: Option<f64>,
    seed: Option<u32>,
    speed_cm_s: Option<f64>,
    period_ms: Option<f64>,
    latency: Option<String>,
    updates: Option<String>,
    drop_prob: Option<f64>,
    hold_prob: Option<f64>,
    limit: Option<usize>,
}

impl SelectionArgs {
    fn selection(self) -> ulag::Result<Selection> {
        let camera = CameraFilter {
            period_ms: self.period_ms,
            latency: self.latency,
            updates: self.updates.map(|u| u.parse()).transpose()?,
            drop_prob: self.drop_prob,
            hold_prob: self.hold_prob,
        };
        let sel = match &self.episode {
            Some(text) => Selection::episode(text)?,
            None => Selection {
                mode: self.mode,
                outcome: self.outcome.map(|o| outcome(&o)).transpose()?,
                shift_cm: self.shift_cm,
                lag_ms: self.lag_ms,
                seed: self.seed,
                limit: self.limit,
                ..Selection::default()
            },
        };
        Ok(Selection {
            camera,
            speed_cm_s: self.speed_cm_s,
            ..sel
        })
    }
}

/// An outcome's CSV name.
fn outcome(name: &str) -> ulag::Result<Outcome> {
    Outcome::ALL
        .into_iter()
        .find(|o| o.name() == name)
        .ok_or_else(|| {
            let names: Vec<&str> = Outcome::ALL.iter().map(|o| o.name()).collect();
            ulag::Error::range("outcome", name, format!("one of {}", names.join(", ")))
        })
}

/// Replay the selected rows of the run in `run_dir` and write the outputs given; return the
/// replayed rows as JSON: a list of {"name", "agreement", "row"}.
#[pyfunction]
#[pyo3(signature = (run_dir, selection, trace, dump_frames, rerun, retargeters))]
pub fn replay(
    py: Python<'_>,
    run_dir: PathBuf,
    selection: SelectionArgs,
    trace: Option<PathBuf>,
    dump_frames: Option<PathBuf>,
    rerun: Option<PathBuf>,
    retargeters: Vec<(String, Py<PyAny>)>,
) -> PyResult<String> {
    let raised: RaisedSlot = Arc::new(Mutex::new(None));
    let fail = |py, e| to_py(py, e, &raised, "replay");
    let sel = selection.selection().map_err(|e| fail(py, e))?;
    let run = RunToReplay::open(&run_dir).map_err(|e| fail(py, e))?;
    let mut model = run.model().map_err(|e| fail(py, e))?;
    for (name, obj) in retargeters {
        let r = PyRetargeter::new(obj.bind(py), raised.clone())?;
        model = model
            .with_batch_retargeter(&name, Arc::new(r))
            .map_err(|e| fail(py, e))?;
    }
    let outputs = ReplayOutputs {
        trace,
        dump_frames,
        rerun,
    };
    let done = py.detach(|| {
        let rows = run.select(&sel)?;
        run.replay(&model, &rows, &outputs)
    });
    let done = done.map_err(|e| fail(py, e))?;
    let list: Vec<serde_json::Value> = done
        .iter()
        .map(|d| {
            serde_json::json!({
                "name": d.name,
                "agreement": d.agreement.to_string(),
                "row": d.replayed,
            })
        })
        .collect();
    Ok(serde_json::to_string(&list).expect("rows serialise"))
}
