//! Library errors as Python exceptions, in the words of the Python API: its functions' and
//! classes' arguments (`shifts_cm=`, `resume=True`), never a command-line flag or a Rust item.

use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

use ulag::error::GridField;
use ulag::Error as E;

use crate::retargeter::RaisedSlot;

pyo3::create_exception!(
    _ulag,
    UlagError,
    pyo3::exceptions::PyRuntimeError,
    "An error of the ulag library: a grid, config or run directory it refuses, a retargeter \
     that failed (its Python exception is the __cause__), an I/O error."
);

/// A library error as a Python `UlagError` in the words of `call` (the Python function or
/// class whose arguments it is about: `run_grid`, `GridSpec`), chained to the exception a
/// retargeter raised, if one did. A retargeter's `KeyboardInterrupt` or `SystemExit` (an
/// exception that is no `Exception`) is returned as itself, as Python would raise it.
pub fn to_py(py: Python<'_>, e: ulag::Error, raised: &RaisedSlot, call: &str) -> PyErr {
    match raised.lock().unwrap_or_else(|p| p.into_inner()).take() {
        Some(exit) if !exit.is_instance_of::<PyException>(py) => exit,
        cause => {
            let err = UlagError::new_err(in_python_words(&e, call));
            err.set_cause(py, cause);
            err
        }
    }
}

/// A library error about an argument (`threads`, `backend`, a mode's name) as a Python
/// `ValueError`, in the words of `call`.
pub fn value_error(e: ulag::Error, call: &str) -> PyErr {
    PyValueError::new_err(in_python_words(&e, call))
}

/// The message of `e` as a caller of `call` reads it; the errors that the library words for a
/// Rust caller (a field of `GridSpec`, an option of `GridOptions`, `Model::with_retargeter`)
/// name the Python arguments instead, and the rest say what the library says.
pub fn in_python_words(e: &ulag::Error, call: &str) -> String {
    grid_words(e, call)
        .or_else(|| run_words(e))
        .unwrap_or_else(|| e.to_string())
}

/// The errors about the grid's modes, shifts, lags and seeds.
fn grid_words(e: &ulag::Error, call: &str) -> Option<String> {
    Some(match e {
        E::EmptyGrid => format!("{call}: the grid is empty: give at least one mode (modes=), shift (shifts_cm=) and lag (lags_ms=), a value of each camera axis given (period_ms=, latencies=, updates=, drop_prob=, hold_prob=), and seeds=1 or more"),
        E::RepeatedGridValue { field, value } => format!(
            "{call}({field}=…): {value} is given twice; give each {} once",
            field.noun()
        ),
        E::GridValueNotWhole { field, value } => format!(
            "{call}({field}=…): {} is not a whole number of {}; {}",
            ulag::error::number(*value),
            field.unit(),
            if *field == GridField::PeriodMs {
                "give periods to at most 3 decimals of a ms (33.3, not 33.33333)"
            } else {
                "give shifts to at most 4 decimals of a cm and lags to at most 3 decimals of a ms"
            }
        ),
        E::SameGridCell { field, first, value, key } => format!(
            "{call}({field}=…): {first} and {value} are one {}: cells are told apart in whole {} ({key} here); give each {} once",
            field.noun(),
            field.unit(),
            field.noun()
        ),
        E::TooManyEpisodes { size, episodes, max } => format!(
            "{call}(seeds={}): {size} = {episodes} episodes; a grid may hold at most {max} (lower seeds= or split the grid into several runs)",
            size.seeds
        ),
        E::BadGridCell { field, value, cause } => {
            format!("run_grid({field}=…) holds {value}: {cause}")
        }
        E::NoRetargeter(name) | E::UnknownMode(name) => format!(
            "run_grid(modes=…): mode `{name}` is neither a built-in mode ({}) nor a key of retargeters=; give its retargeter as retargeters={{\"{name}\": …}}",
            builtin_names()
        ),
        _ => return camera_words(e, call),
    })
}

/// The errors about the grid's camera axes (frame periods, latencies, update policies, drop
/// and hold probabilities).
fn camera_words(e: &ulag::Error, call: &str) -> Option<String> {
    Some(match e {
        E::GridValueOutOfRange { field, value, expected } => format!(
            "{call}({field}=…): {} is out of range: expected {expected}",
            ulag::error::number(*value)
        ),
        E::GridLagWithStream { lag, with, value } => format!(
            "{call}(lags_ms=…): lag {} ms with {with}={value} (given, or the config's [stream] key): a lag is the paper's hold on an on-demand camera, and a camera stream's frame latencies replace it; give lags_ms=[0] (the default where the spec gives period_ms= above 0 or latencies=)",
            ulag::error::number(*lag)
        ),
        E::GridStreamOnly { field, value, .. } => format!(
            "{call}({field}=…): {value} needs a camera stream, and period_ms holds 0 (on demand, the default: no frames for it to act on); give period_ms= above 0 only (e.g. 33.3, a 30 Hz camera), or leave {field}= out"
        ),
        E::BadGridCamera { .. } => format!("run_grid: {e}"),
        E::LatencySpec { .. } | E::LatencyFile { .. } => format!("{call}(latencies=…): {e}"),
        E::UpdatePolicy(name) => format!(
            "{call}(updates=…): update policy {name:?} is unknown: expected \"once\" or \"every-frame\""
        ),
        _ => return None,
    })
}

/// The errors about the run directory, the threads and the backend.
fn run_words(e: &ulag::Error) -> Option<String> {
    Some(match e {
        E::RunExists { dir, run } => format!(
            "run_grid(out=…): {} holds another run's results{}; to complete that run give resume=True (with the grid, config and retargeters it was started with), else choose another out=",
            dir.display(),
            run.as_ref().map_or(String::new(), |r| format!(" ({r})"))
        ),
        E::ResumeMismatch { dir } => format!(
            "run_grid(out=…, resume=True): {} holds a run of another grid, config or shard; resume it with the modes, shifts_cm, lags_ms, seeds, seed_base and config it was started with (its run.json holds them), or choose another out=",
            dir.display()
        ),
        E::ResumeVersionMismatch { dir, run, this } => format!(
            "run_grid(out=…, resume=True): the run in {} was written by ulag {run}, and this is ulag {this}; its rows and new ones would come from different code, so it is not resumed: finish it with the ulag that started it, or run it again into another out=",
            dir.display()
        ),
        E::ForeignOutput { path, is_file } => format!(
            "run_grid(out=…): {}: not a file ulag wrote ({}), and the run's report would overwrite it; move it away or choose another out=",
            path.display(),
            if *is_file { "its content is not ulag's" } else { "it is not a file" }
        ),
        E::Interrupted { csv, done, total } => format!(
            "the run stopped after {done} of the {total} episodes it was to run; their rows are in {}, and resume=True runs the rest",
            csv.display()
        ),
        E::Threads { threads, max } => format!(
            "threads={threads}: expected 1 to {max}, or threads=None for one thread per core"
        ),
        E::UnknownBackend(name) => {
            format!("backend={name:?}: expected \"cpu\", \"gpu\" or \"auto\"")
        }
        E::UnregisteredRetargeter { dir, episode, mode } => format!(
            "replay: {}: episode {episode} ran the custom mode `{mode}`, whose retargeter is not given; pass it as retargeters={{\"{mode}\": …}}",
            dir.display()
        ),
        E::RerunNotBuilt { path } => format!(
            "replay(rerun={:?}): this build of the ulag package has no Rerun recordings; reinstall it with them: MATURIN_PEP517_ARGS=\"--features rerun\" pip install ./python",
            path.display().to_string()
        ),
        E::NoGpuBackend => {
            "backend=\"gpu\": this build of the ulag package has no GPU backend; use backend=\"cpu\"".into()
        }
        _ => return None,
    })
}

/// The built-in modes' names, comma-separated.
fn builtin_names() -> String {
    ulag::Mode::ALL
        .iter()
        .map(|m| m.name())
        .collect::<Vec<_>>()
        .join(", ")
}
