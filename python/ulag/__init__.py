"""ulag: the U-LAG Shift×Lag goal-retargeting benchmark, batched in Rust, from Python.

Run the paper's grid, or one episode, with the built-in modes (the paper's ``none``,
``nearest``, ``icp``, ``uar``, ``uar-pf``, and ``uar-pf-cv``, which leads the lag) and
retargeters of your own written in Python::

    import numpy as np, ulag

    class Nearest:
        def retarget(self, batch):
            hover, approach, lift = batch.offsets
            top = batch.proxy[:, 2] + batch.cube_edge_m / 2
            goals = np.repeat(batch.proxy[:, None, :], 3, axis=1)
            goals[:, 0, 2], goals[:, 1, 2], goals[:, 2, 2] = top + hover, top - approach, top + lift
            return goals

    run = ulag.run_grid(modes=["py-nearest", "uar-pf"], retargeters={"py-nearest": Nearest()})

or, with the grid and the options as objects (checked when they are made)::

    spec = ulag.GridSpec(modes=["py-nearest", "uar-pf"], seeds=20)
    options = ulag.RunOptions(out="runs/mine", retargeters={"py-nearest": Nearest()})
    run = ulag.run_grid(spec, options)

A retargeter is any object with ``retarget(self, batch)`` returning an (n, 3, 3) float array
of pre, grasp, post goals (world frame, m) for the n environments of :class:`Batch`; an
optional class attribute ``needs = ("icp",)`` or ``("pf",)`` adds the ICP registration or
the particle filter's belief to the batch. It is called once per control tick per mode, with
every environment of that mode updating in the tick, and runs inside the same vision guard
and two-stage decision as the built-in modes. State it keeps per episode goes in a dict of
its own keyed by ``batch.episode_keys`` (:class:`EpisodeKey`); ``batch.update_index``,
``batch.now_s`` and each observation's capture and arrival times let it weigh how old a
frame is.

Ctrl-C stops a run at the end of the tick it is in and raises ``KeyboardInterrupt``; the rows
of every episode finished by then are in ``episodes.csv``, and the same call with
``RunOptions(out=…, resume=True)`` (in this process or another, with the same grid, config
and retargeters) runs the rest, ending with the rows of a run never interrupted.
"""

import json
import os
import shutil
import tempfile

from . import _columns, _ulag
from ._args import U32_MAX, integer, real
from ._batch import Batch, EpisodeKey
from ._options import (
    AXES,
    BUILTIN_MODES,
    CAMERA_AXES,
    PAPER_MODES,
    GridSpec,
    RunOptions,
    overrides,
    retargeters_of,
)
from ._replay import replay

UlagError = _ulag.UlagError

__all__ = [
    "run_grid",
    "run_episode",
    "replay",
    "GridSpec",
    "RunOptions",
    "Run",
    "Batch",
    "EpisodeKey",
    "UlagError",
    "BUILTIN_MODES",
    "PAPER_MODES",
]


class Run:
    """The result of :func:`run_grid`.

    - ``episodes``: each ``episodes.csv`` column as a numpy array (one entry per episode,
      canonical order: mode, shift, lag, period, latency, updates, drop, hold, seed): names
      (``mode``, ``outcome``, ``updates``) as ``str``, flags as ``bool``, counts as
      ``int64``, the other numbers as ``float64`` with NaN where a cell is empty; the
      columns only some episodes fill as ``numpy.ma.MaskedArray``, masked where the cell is
      empty: ``icp_iterations`` and ``pf_reseeded`` (``int64``, ``bool``; the modes ``icp``
      and ``uar-pf``), ``latency`` (``str``, a stream's latency spec) and
      ``frames_delivered`` and ``frames_dropped`` (``int64``; a stream's);
    - ``summary``: each ``summary.csv`` column (one row per cell and per mode), typed alike;
    - ``dir``: the run directory (``None`` when no ``out`` was given);
    - ``info``: ``run.json`` (provenance) as a dict.
    """

    def __init__(self, episodes, summary, info, dir=None):
        self.episodes = episodes
        self.summary = summary
        self.info = info
        self.dir = dir

    def __len__(self):
        return len(next(iter(self.episodes.values()), []))

    def to_pandas(self):
        """The episodes as a pandas DataFrame (needs pandas); the masked columns as pandas'
        nullable ``Int64``, ``boolean`` and ``string``, ``<NA>`` where empty."""
        return _data_frame(self.episodes, "to_pandas")

    def summary_pandas(self):
        """The summary as a pandas DataFrame (needs pandas)."""
        return _data_frame(self.summary, "summary_pandas")

    def success_rate(self, mode):
        """The overall success rate of ``mode`` (its ``scope = mode`` row of the summary)."""
        s = self.summary
        rows = (s["scope"] == "mode") & (s["mode"] == mode)
        if rows.sum() != 1:
            raise KeyError(f"mode {mode!r} is not in this run")
        return float(s["success_rate"][rows][0])

    def replay(self, episode=None, **keywords):
        """Replay episodes of this run (:func:`replay` of its ``dir``; a run given an
        ``out=``): the same arguments but ``run_dir``."""
        if self.dir is None:
            raise ValueError("Run.replay(): this run has no directory; run it with RunOptions(out=…)")
        return replay(self.dir, episode, **keywords)

    def __repr__(self):
        modes = [str(m) for m in dict.fromkeys(self.episodes.get("mode", []))]
        return f"<ulag.Run of {len(self)} episodes, modes {modes}, dir {self.dir!r}>"


def _data_frame(columns, method):
    try:
        import pandas as pd
    except ImportError as e:
        raise ImportError(f"Run.{method}() needs pandas: pip install pandas") from e
    return pd.DataFrame({k: _columns.to_pandas_column(pd, v) for k, v in columns.items()})


_GRID_KEYWORDS = ("modes", "shifts_cm", "lags_ms", "seeds", "seed_base") + AXES
_OPTION_KEYWORDS = ("out", "threads", "backend", "batch_size", "resume", "config", "retargeters")


def run_grid(spec=None, options=None, **keywords):
    """Run a Shift×Lag grid and return its :class:`Run`: ``run_grid(spec, options)`` with a
    :class:`GridSpec` and :class:`RunOptions`, or ``run_grid(**keywords)`` with their
    arguments as keywords (``modes=``, ``shifts_cm=``, ``lags_ms=``, ``seeds=``,
    ``seed_base=``, ``period_ms=``, ``latencies=``, ``updates=``, ``drop_prob=``,
    ``hold_prob=``, ``speeds_cm_s=``; ``out=``, ``threads=``, ``backend=``, ``batch_size=``, ``resume=``,
    ``config=``, ``retargeters=``).

    The defaults give the paper's grid: shifts 0, 2, …, 10 cm × lags 0, 100, …, 400 ms × 50
    seeds × the five built-in modes, followed by the mode of every retargeter given.

    A retargeter that raises an ``Exception`` ends the run with :class:`UlagError` naming
    the mode and the episodes, carrying the traceback (and chained to the exception); one
    that raises ``KeyboardInterrupt`` or ``SystemExit`` ends it with that exception. Ctrl-C
    stops the run at the end of the tick it is in and raises ``KeyboardInterrupt`` (with a
    note of how far it got). Either way the rows of the episodes finished by then stay in
    ``episodes.csv``, and ``resume=True`` completes the run.
    """
    unknown = sorted(set(keywords) - set(_GRID_KEYWORDS) - set(_OPTION_KEYWORDS))
    if unknown:
        raise TypeError(f"run_grid() got an unexpected keyword argument {unknown[0]!r}")
    grid = {k: keywords[k] for k in _GRID_KEYWORDS if k in keywords}
    opts = {k: keywords[k] for k in _OPTION_KEYWORDS if k in keywords}
    spec = _given(spec, grid, GridSpec, "spec", "modes=[…], shifts_cm=[…]")
    options = _given(options, opts, RunOptions, "options", "out=…, retargeters={…}")
    if spec is None:
        spec = GridSpec._from_keywords("run_grid", **grid)
    if options is None:
        options = RunOptions(**opts)
    return _run(spec, options)


def _given(value, keywords, cls, name, example):
    """``value`` if it is a ``cls`` or ``None``; refuse another type, or both it and keywords."""
    if value is None:
        return None
    if not isinstance(value, cls):
        raise TypeError(
            f"run_grid({name}): expected a ulag.{cls.__name__}, not {type(value).__name__}; "
            f"give the keyword form's arguments by name (run_grid({example}))"
        )
    if keywords:
        raise TypeError(
            f"run_grid: give {', '.join(k + '=' for k in keywords)} in the {cls.__name__} "
            f"({name}), not beside it"
        )
    return value


def _run(spec, options):
    """Run ``spec`` with ``options`` and read the run back."""
    grid = spec._grid(options.retargeters)
    run = dict(
        threads=options.threads,
        backend=options.backend,
        batch_size=options.batch_size,
        resume=options.resume,
        overrides=overrides(options.config),
        retargeters=list(options.retargeters.items()),
    )
    if options.out is not None:
        d = _ulag.run_grid(grid, dict(run, out=options.out, report=True))
        return _load(d, d)
    tmp = tempfile.mkdtemp(prefix="ulag-run-")
    keep = False
    try:
        d = _ulag.run_grid(grid, dict(run, out=tmp, report=False))
        return _load(d, None)
    except KeyboardInterrupt as e:
        # Keep the rows where a note (Python 3.11 and later) can say where they are.
        keep = _note_kept(e, tmp)
        raise
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)


def _note_kept(e, tmp):
    """Note on ``e`` that the interrupted run's directory ``tmp`` is kept, unless the run's
    own note says where its rows are; False where notes are not shown (before Python 3.11)."""
    if not hasattr(e, "add_note"):
        return False
    if not any(n.startswith("ulag:") for n in getattr(e, "__notes__", ())):
        e.add_note(
            f"ulag: the interrupted run is kept in {tmp}; run_grid with "
            f"RunOptions(out={tmp!r}, resume=True) completes it"
        )
    return True


def _load(d, dir):
    with open(os.path.join(d, "run.json")) as f:
        info = json.load(f)
    return Run(
        _columns.read_columns(
            os.path.join(d, "episodes.csv"), _columns.EPISODE_COLUMNS.get, _columns.OPTIONAL
        ),
        _columns.read_columns(os.path.join(d, "summary.csv"), _columns.summary_type),
        info,
        dir,
    )


def run_episode(mode, shift_cm, lag_ms, seed, seed_base=0, config=None, retargeter=None):
    """Run one episode and return a dict:

    - ``record``: its ``episodes.csv`` row, column -> Python value (``None`` in
      ``icp_iterations`` or ``pf_reseeded`` where the mode has none, NaN in an empty float
      column);
    - ``trace``: its per-tick trace (the columns of ``ulag episode --trace``: ``t_s``,
      ``phase``, ``q1``…``q7``, ``ee_x``…, ``goal_x``…, ``gripper_width_m``, ``cube_x``…,
      ``cube_yaw``, ``contact``, ``tick``, ``frame_index``, ``frame_age_ms``; world frame, m,
      rad, s), column -> numpy array;
    - ``retarget``: the retarget update's report as ``retarget.json`` holds it (``None`` if
      the episode ended before it).

    ``mode`` is a built-in mode, or the name to run ``retargeter`` under. The camera is the
    config's ``stream.*`` keys: on demand (the paper's) unless ``stream.period_ms`` is above 0,
    e.g. ``config={"stream.period_ms": 33.3, "stream.latency": "lognormal:100:0.5",
    "stream.updates": "every-frame"}``; with a stream ``lag_ms`` must be 0, and the trace's
    ``frame_index`` and ``frame_age_ms`` name each tick's newest delivered frame (NaN in
    ticks without one). The conveyor is the config's ``motion.*`` keys: a still cube (the
    paper's) unless ``motion.speed_m_s`` is above 0, e.g. ``config={"motion.speed_m_s":
    0.05, "motion.travel_m": 0.06}``.
    """
    if not isinstance(mode, str):
        raise TypeError(f"mode must be a mode name (a str), not {type(mode).__name__} {mode!r}")
    if retargeter is not None:
        # The library's rules for a custom mode's name (not a built-in one, in any case).
        retargeters_of({mode: retargeter}, "retargeter")
    args = (
        mode,
        real(shift_cm, "shift_cm"),
        real(lag_ms, "lag_ms"),
        integer(seed, "seed", 0, U32_MAX),
        integer(seed_base, "seed_base", 0, U32_MAX),
        overrides(config),
        retargeter,
    )
    with tempfile.TemporaryDirectory(prefix="ulag-episode-") as tmp:
        record_csv = os.path.join(tmp, "episode.csv")
        trace_csv = os.path.join(tmp, "trace.csv")
        report = _ulag.run_episode(*args, record_csv, trace_csv)
        record = _columns.read_columns(record_csv, _columns.EPISODE_COLUMNS.get, _columns.OPTIONAL)
        trace = _columns.read_columns(trace_csv, _columns.trace_type)
    record = {k: _columns.scalar(v, 0) for k, v in record.items()}
    return {"record": record, "trace": trace, "retarget": json.loads(report)}
