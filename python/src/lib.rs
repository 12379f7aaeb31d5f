//! `ulag._ulag`: the native half of the `ulag` Python package. It runs grids and episodes
//! through the ulag library with the interpreter released, Python retargeters plugged in as
//! batch retargeters, and checks the arguments of `ulag.GridSpec` and `ulag.RunOptions` as
//! the library will; `ulag/__init__.py` holds the public API and reads the files back.

mod errors;
mod grid;
mod replay;
mod retargeter;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use pyo3::prelude::*;

use ulag::backend::{open_backend, thread_pool, BackendChoice, OpenBackend};
use ulag::experiment::grid::GridSpec;
use ulag::experiment::run_dir;
use ulag::{Config, EpisodeSpec, Model, RunOptions};

use errors::{to_py, value_error, UlagError};
use retargeter::{PyRetargeter, RaisedSlot};

/// The config of `overrides` (`section.key=value`, as `--set`), from the defaults.
fn config(overrides: &[String]) -> ulag::Result<Config> {
    let mut cfg = Config::default();
    for o in overrides {
        cfg.set(o)?;
    }
    Ok(cfg)
}

/// A model of `overrides` holding the Python retargeters by name.
fn model(
    py: Python<'_>,
    overrides: &[String],
    retargeters: Vec<(String, Py<PyAny>)>,
    raised: &RaisedSlot,
) -> PyResult<Model> {
    let mut model = config(overrides)
        .and_then(Model::new)
        .map_err(|e| to_py(py, e, raised, "run_grid"))?;
    for (name, obj) in retargeters {
        let r = PyRetargeter::new(obj.bind(py), raised.clone())?;
        model = model
            .with_batch_retargeter(&name, Arc::new(r))
            .map_err(|e| to_py(py, e, raised, "run_grid"))?;
    }
    Ok(model)
}

/// The backend `choice` names, opened as `ulag grid --backend` opens it.
fn backend(choice: &str) -> PyResult<OpenBackend> {
    let choice: BackendChoice = choice.parse().map_err(|e| value_error(e, "run_grid"))?;
    open_backend(choice).map_err(|e| UlagError::new_err(errors::in_python_words(&e, "run_grid")))
}

/// A rayon pool of `threads` (all cores when `None`), as `--threads` makes it.
fn pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    thread_pool(threads).map_err(|e| match e {
        ulag::Error::Threads { .. } => value_error(e, "run_grid"),
        e => UlagError::new_err(errors::in_python_words(&e, "run_grid")),
    })
}

/// Run one episode; write its `episodes.csv` row to `record_csv` and its per-tick trace to
/// `trace_csv`, and return its retarget report as JSON (`null` if it made no update).
#[pyfunction]
#[pyo3(signature = (mode, shift_cm, lag_ms, seed, seed_base, overrides, retargeter, record_csv, trace_csv))]
#[allow(clippy::too_many_arguments)]
fn run_episode(
    py: Python<'_>,
    mode: String,
    shift_cm: f64,
    lag_ms: f64,
    seed: u32,
    seed_base: u32,
    overrides: Vec<String>,
    retargeter: Option<Py<PyAny>>,
    record_csv: PathBuf,
    trace_csv: PathBuf,
) -> PyResult<String> {
    let raised: RaisedSlot = Arc::new(Mutex::new(None));
    let fail = |py, e| to_py(py, e, &raised, "run_episode");
    let custom: Vec<(String, Py<PyAny>)> =
        retargeter.map(|r| (mode.clone(), r)).into_iter().collect();
    let model = model(py, &overrides, custom, &raised)?;
    let spec = model
        .mode(&mode)
        .map(|mode| {
            // The camera is the config's `[stream]` (on demand unless `stream.period_ms` > 0),
            // the conveyor its `[motion]` (a still cube unless `motion.speed_m_s` > 0).
            EpisodeSpec::new(mode, shift_cm, lag_ms, seed_base, seed)
                .with_stream(model.cfg.stream.params())
                .with_motion(model.cfg.motion.params())
        })
        .map_err(|e| fail(py, e))?;
    let opts = RunOptions {
        trace: true,
        dump_frames: false,
    };
    let done = py.detach(|| {
        let out = ulag::run_episode(&model, spec, &opts)?;
        run_dir::write_rows(&record_csv, std::slice::from_ref(&out.record))?;
        ulag::io::trace::write_trace_csv(&trace_csv, &out.trace)?;
        Ok::<_, ulag::Error>(serde_json::to_string(&out.retarget).expect("the report serialises"))
    });
    done.map_err(|e| fail(py, e))
}

/// Refuse (`ValueError`, the library's reason) a name a retargeter cannot run under.
#[pyfunction]
fn check_mode_name(name: &str) -> PyResult<()> {
    ulag::retarget::CustomName::new(name)
        .map(|_| ())
        .map_err(|e| value_error(e, "retargeters"))
}

/// Refuse config overrides (`section.key=value`) the library refuses (`UlagError`).
#[pyfunction]
fn check_config(overrides: Vec<String>) -> PyResult<()> {
    config(&overrides)
        .and_then(|cfg| cfg.validate())
        .map_err(|e| UlagError::new_err(errors::in_python_words(&e, "RunOptions")))
}

/// Refuse (`ValueError`) a backend name that is none of `cpu`, `gpu`, `auto`.
#[pyfunction]
fn check_backend(name: &str) -> PyResult<()> {
    name.parse::<BackendChoice>()
        .map(|_| ())
        .map_err(|e| value_error(e, "RunOptions"))
}

/// Refuse what a retargeter must have to run (`retarget`, a `needs` of "icp" and "pf"), as
/// the run would.
#[pyfunction]
fn check_retargeter(obj: &Bound<'_, PyAny>) -> PyResult<()> {
    PyRetargeter::new(obj, Arc::new(Mutex::new(None))).map(|_| ())
}

/// The names of the built-in modes: the paper's five in its order, then `uar-pf-cv`.
#[pyfunction]
fn builtin_modes() -> Vec<&'static str> {
    ulag::Mode::ALL.iter().map(|m| m.name()).collect()
}

/// The names of the paper's five modes, in its order: a grid's default modes.
#[pyfunction]
fn paper_modes() -> Vec<&'static str> {
    ulag::Mode::PAPER.iter().map(|m| m.name()).collect()
}

/// The paper's grid: (shifts in cm, lags in ms, seeds per cell).
#[pyfunction]
fn paper_grid() -> (Vec<f64>, Vec<f64>, u32) {
    let g = GridSpec::paper();
    (g.shifts_cm, g.lags_ms, g.seeds)
}

/// The default batch size of `ulag grid --batch-size`.
#[pyfunction]
fn default_batch_size() -> usize {
    ulag::experiment::grid::DEFAULT_BATCH_SIZE
}

#[pymodule]
fn _ulag(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("UlagError", m.py().get_type::<UlagError>())?;
    m.add_function(wrap_pyfunction!(grid::run_grid, m)?)?;
    m.add_function(wrap_pyfunction!(grid::check_grid, m)?)?;
    m.add_function(wrap_pyfunction!(run_episode, m)?)?;
    m.add_function(wrap_pyfunction!(replay::replay, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_modes, m)?)?;
    m.add_function(wrap_pyfunction!(paper_modes, m)?)?;
    m.add_function(wrap_pyfunction!(check_mode_name, m)?)?;
    m.add_function(wrap_pyfunction!(check_config, m)?)?;
    m.add_function(wrap_pyfunction!(check_backend, m)?)?;
    m.add_function(wrap_pyfunction!(check_retargeter, m)?)?;
    m.add_function(wrap_pyfunction!(paper_grid, m)?)?;
    m.add_function(wrap_pyfunction!(default_batch_size, m)?)?;
    Ok(())
}
