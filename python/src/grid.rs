//! `run_grid`: a grid run on a thread of its own while the calling thread, without the GIL,
//! runs Python's signal handlers; Ctrl-C (its `KeyboardInterrupt`) stops the run at the end
//! of the tick it is in, with the rows of every finished episode on disk.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pyo3::prelude::*;

use ulag::backend::OpenBackend;
use ulag::experiment::grid::spec::parse_latency;
use ulag::experiment::grid::{run_grid_with, GridOptions, GridSpec, Progress};
use ulag::experiment::{outputs, report};
use ulag::{Mode, Model};

use crate::errors::{to_py, UlagError};
use crate::retargeter::RaisedSlot;
use crate::{backend, model, pool};

/// How often the calling thread runs Python's signal handlers while a grid runs.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// A grid as `ulag.GridSpec` holds it (its modes given: the built-in ones and those of the
/// retargeters where the spec left them out); a dict of these keys.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct GridArgs {
    modes: Vec<String>,
    /// Shifts r (cm) and lags L (ms).
    shifts_cm: Vec<f64>,
    lags_ms: Vec<f64>,
    /// The camera axes: frame periods (ms), latency specs, update policies, drop and hold
    /// probabilities; `None` where the spec leaves one to the config's `[stream]` key.
    period_ms: Option<Vec<f64>>,
    latencies: Option<Vec<String>>,
    updates: Option<Vec<String>>,
    drop_prob: Option<Vec<f64>>,
    hold_prob: Option<Vec<f64>>,
    /// Conveyor speeds (cm/s); `None` where the spec leaves them to the config's
    /// `motion.speed_m_s`.
    speeds_cm_s: Option<Vec<f64>>,
    seeds: u32,
    seed_base: u32,
}

impl GridArgs {
    /// The library's grid; `modes` by name, built-in or custom (of `model`, where one is
    /// given: a mode it holds no retargeter for is refused); a camera axis the spec leaves
    /// out is the one value of `model`'s config (on demand without a model), and so are the
    /// speeds (a still cube without a model); the conveyor's travel is the config's.
    pub fn spec(self, model: Option<&Model>) -> ulag::Result<GridSpec> {
        let mode = |name: &String| match model {
            Some(m) => m.mode(name),
            None => name.parse().or_else(|_| Mode::custom(name)),
        };
        let camera = model.map(|m| m.cfg.stream.params()).unwrap_or_default();
        let motion = model.map(|m| m.cfg.motion.params()).unwrap_or_default();
        let base = GridSpec {
            modes: self.modes.iter().map(mode).collect::<ulag::Result<_>>()?,
            shifts_cm: self.shifts_cm,
            lags_ms: self.lags_ms,
            seeds: self.seeds,
            seed_base: self.seed_base,
            ..GridSpec::paper()
        }
        .with_camera(&camera)
        .with_motion(&motion);
        Ok(GridSpec {
            latencies: match self.latencies {
                Some(v) => v
                    .iter()
                    .map(|l| parse_latency(l))
                    .collect::<ulag::Result<_>>()?,
                None => base.latencies,
            },
            updates: match self.updates {
                Some(v) => v.iter().map(|u| u.parse()).collect::<ulag::Result<_>>()?,
                None => base.updates,
            },
            period_ms: self.period_ms.unwrap_or(base.period_ms),
            drop_prob: self.drop_prob.unwrap_or(base.drop_prob),
            hold_prob: self.hold_prob.unwrap_or(base.hold_prob),
            speeds_cm_s: self.speeds_cm_s.unwrap_or(base.speeds_cm_s),
            ..base
        })
    }
}

/// The options of a run as `ulag.RunOptions` holds them, checked there (`out` given: a
/// temporary directory where the user gave none); a dict of these keys.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RunArgs {
    out: PathBuf,
    /// Write every summary and figure (else `summary.csv` alone).
    report: bool,
    threads: Option<usize>,
    backend: String,
    batch_size: usize,
    resume: bool,
    /// `section.key=value` config overrides, as `--set` takes them.
    overrides: Vec<String>,
    /// Custom mode name -> Python retargeter.
    retargeters: Vec<(String, Py<PyAny>)>,
}

/// Run (or, with `resume`, complete) a grid into `run.out` and write its report: every
/// summary and figure as `ulag grid` writes them, or `summary.csv` alone. Returns the
/// directory. A signal handler that raises (Ctrl-C) stops the run within a tick, and its
/// exception is raised, noting where the rows are.
#[pyfunction]
pub fn run_grid(py: Python<'_>, grid: GridArgs, run: RunArgs) -> PyResult<String> {
    let raised: RaisedSlot = Arc::new(Mutex::new(None));
    let fail = |py, e| to_py(py, e, &raised, "run_grid");
    let model = model(py, &run.overrides, run.retargeters, &raised)?;
    let spec = grid.spec(Some(&model)).map_err(|e| fail(py, e))?;
    let pool = pool(run.threads)?;
    let OpenBackend { backend: be, .. } = backend(&run.backend)?;
    let info = be.info();
    let opts = GridOptions {
        batch_size: run.batch_size,
        resume: run.resume,
        backend_name: info.kind.to_string(),
        adapter: info.adapter.to_string(),
        ..GridOptions::new(&run.out, be.as_ref())
    };
    let stop = AtomicBool::new(false);
    let (done, signal) = watching_signals(py, &stop, || {
        pool.install(|| {
            let res = run_grid_with(&model, be.as_ref(), &spec, &opts, &mut StopFlag(&stop))?;
            write_report(&res.dir, &res.rows, run.report)?;
            Ok::<_, ulag::Error>(res.dir)
        })
    });
    if let Some(signal) = signal {
        return Err(noting_the_rows(py, signal, &done));
    }
    let dir = done.map_err(|e| fail(py, e))?;
    Ok(dir.display().to_string())
}

/// A [`Progress`] that asks the run to stop once its flag is up.
struct StopFlag<'a>(&'a AtomicBool);

impl Progress for StopFlag<'_> {
    fn episodes(&mut self, _done: u64, _total: u64) {}

    fn stop_requested(&mut self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Run `work` on a thread of its own while this thread, without the GIL, runs Python's
/// signal handlers every [`SIGNAL_POLL`] (they run only on the main thread: elsewhere this
/// waits). The first handler to raise (SIGINT's `KeyboardInterrupt`) raises `stop`, which
/// `work` polls; its exception is returned beside `work`'s result once `work` has ended.
fn watching_signals<T: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    work: impl FnOnce() -> T + Send,
) -> (T, Option<PyErr>) {
    py.detach(|| {
        std::thread::scope(|s| {
            let (ended, wait) = mpsc::channel::<()>();
            let worker = s.spawn(move || {
                let out = work();
                drop(ended);
                out
            });
            let mut raised = None;
            while let Err(RecvTimeoutError::Timeout) = wait.recv_timeout(SIGNAL_POLL) {
                if raised.is_none() {
                    raised = Python::attach(|py| py.check_signals().err());
                    if raised.is_some() {
                        stop.store(true, Ordering::Relaxed);
                    }
                }
            }
            let out = worker
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (out, raised)
        })
    })
}

/// The exception a signal handler raised, with a note (Python 3.11 and later show it) of
/// how far the run it stopped got and how to complete it.
fn noting_the_rows(py: Python<'_>, signal: PyErr, done: &ulag::Result<PathBuf>) -> PyErr {
    if let Err(ulag::Error::Interrupted { csv, done, total }) = done {
        let note = format!(
            "ulag: the run stopped after {done} of the {total} episodes it was to run; their rows are in {}, and run_grid with RunOptions(out=…, resume=True) runs the rest",
            csv.display()
        );
        let value = signal.value(py);
        if value.hasattr("add_note").unwrap_or(false) {
            // A note that cannot be added leaves the exception as the handler raised it.
            let _ = value.call_method1("add_note", (note,));
        }
    }
    signal
}

/// Every summary and figure of `rows` into `dir` (`full`), or `summary.csv` alone.
fn write_report(dir: &Path, rows: &[ulag::EpisodeRecord], full: bool) -> ulag::Result<()> {
    if full {
        outputs::write_report(dir, rows)?;
    } else {
        let summary = dir.join(outputs::SUMMARY_FILES[0]);
        report::write_summary_csv(&summary, &report::summarize(rows))?;
    }
    Ok(())
}

/// Check a grid as `GridSpec` does on construction: its modes' names, its lists and its size,
/// and where it gives its periods the combinations of its camera axes (a camera axis it
/// leaves out comes from the run's config; the cells are checked against the config when
/// it runs). `call` names the caller (`GridSpec`, `run_grid`) in the error. Returns the
/// canonical spelling of its latency specs, if it gives them.
#[pyfunction]
pub fn check_grid(grid: GridArgs, call: &str) -> PyResult<Option<Vec<String>>> {
    let periods_given = grid.period_ms.is_some();
    let latencies_given = grid.latencies.is_some();
    let words = |e: ulag::Error| match e {
        ulag::Error::BadModeName { .. }
        | ulag::Error::LatencySpec { .. }
        | ulag::Error::LatencyFile { .. }
        | ulag::Error::UpdatePolicy(_) => crate::errors::value_error(e, call),
        e => UlagError::new_err(crate::errors::in_python_words(&e, call)),
    };
    let spec = grid.spec(None).map_err(words)?;
    let checked = if periods_given {
        spec.check()
    } else {
        spec.check_lists()
    };
    checked.map_err(words)?;
    Ok(latencies_given.then(|| spec.latencies.iter().map(|l| l.to_string()).collect()))
}
