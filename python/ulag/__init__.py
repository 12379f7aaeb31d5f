"""ulag: the U-LAG Shift×Lag goal-retargeting benchmark, batched in Rust, from Python.

Run the paper's grid, or one episode, with the built-in modes (``none``, ``nearest``,
``icp``, ``uar``, ``uar-pf``) and retargeters of your own written in Python::

    import numpy as np, ulag

    class Nearest:
        def retarget(self, batch):
            hover, approach, lift = batch.offsets
            top = batch.proxy[:, 2] + batch.cube_edge_m / 2
            goals = np.repeat(batch.proxy[:, None, :], 3, axis=1)
            goals[:, 0, 2], goals[:, 1, 2], goals[:, 2, 2] = top + hover, top - approach, top + lift
            return goals

    run = ulag.run_grid(modes=["py-nearest", "uar-pf"], retargeters={"py-nearest": Nearest()})

A retargeter is any object with ``retarget(self, batch)`` returning an (n, 3, 3) float array
of pre, grasp, post goals (world frame, m) for the n environments of :class:`Batch`; an
optional class attribute ``needs = ("icp",)`` or ``("pf",)`` adds the ICP registration or
the particle filter's belief to the batch. It is called once per control tick per mode, with
every environment of that mode updating in the tick, and runs inside the same vision guard
and two-stage decision as the built-in modes.
"""

import csv
import json
import os
import tempfile

import numpy as np

from . import _ulag
from ._batch import Batch

UlagError = _ulag.UlagError

__all__ = ["run_grid", "run_episode", "Run", "Batch", "UlagError", "BUILTIN_MODES"]

#: The built-in modes, in the paper's order.
BUILTIN_MODES = tuple(_ulag.builtin_modes())


def _toml(value, key):
    """``value`` in TOML syntax, as ``ulag --set KEY=VALUE`` takes it."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(v, key) for v in value) + "]"
    raise TypeError(
        f"config[{key!r}] = {value!r}: expected a bool, a number, a string or a list of them"
    )


def _overrides(config):
    """The ``section.key=value`` overrides of a ``config`` dict of dotted keys."""
    if config is None:
        return []
    if not isinstance(config, dict):
        raise TypeError('config must be a dict of dotted keys, e.g. {"servo.max_step_m": 0.003}')
    return [f"{k}={_toml(v, k)}" for k, v in config.items()]


# Integer columns of episodes.csv and summary.csv (the other numeric ones are floats).
_INT_COLUMNS = {"seed", "n", "successes", "fresh_points", "ticks", "icp_iterations", "tick"}


def _column(name, values):
    """A CSV column as a numpy array: bool for true/false, int for the count columns, float
    for the other numbers (an empty cell is NaN), else str."""
    if values and all(v in ("true", "false") for v in values):
        return np.array([v == "true" for v in values], dtype=bool)
    if any(v in ("true", "false") for v in values) and all(
        v in ("true", "false", "") for v in values
    ):
        # A flag only some modes have (pf_reseeded): 1.0 / 0.0, NaN where empty.
        return np.array([{"true": 1.0, "false": 0.0}.get(v, np.nan) for v in values])
    if (name in _INT_COLUMNS or name.startswith("n_")) and all(v != "" for v in values):
        return np.array([int(v) for v in values], dtype=np.int64)
    try:
        return np.array([float(v) if v != "" else np.nan for v in values], dtype=np.float64)
    except ValueError:
        return np.array(values, dtype=str)


def _read_columns(path):
    """A CSV file as a dict from each column to a numpy array."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [r for r in reader if r]
    return {name: _column(name, [r[j] for r in rows]) for j, name in enumerate(header)}


class Run:
    """The result of :func:`run_grid`.

    - ``episodes``: each ``episodes.csv`` column as a numpy array (one entry per episode,
      canonical order: mode, shift, lag, seed);
    - ``summary``: each ``summary.csv`` column (one row per cell and per mode);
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
        """The episodes as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as e:
            raise ImportError("Run.to_pandas() needs pandas: pip install pandas") from e
        return pd.DataFrame(self.episodes)

    def summary_pandas(self):
        """The summary as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.summary)

    def success_rate(self, mode):
        """The overall success rate of ``mode`` (its ``scope = mode`` row of the summary)."""
        s = self.summary
        rows = np.flatnonzero((s["scope"] == "mode") & (s["mode"] == mode))
        if len(rows) != 1:
            raise KeyError(f"mode {mode!r} is not in this run")
        return float(s["success_rate"][rows[0]])

    def __repr__(self):
        modes = [str(m) for m in dict.fromkeys(self.episodes.get("mode", []))]
        return f"<ulag.Run of {len(self)} episodes, modes {modes}, dir {self.dir!r}>"


def _floats(values, name):
    try:
        return [float(v) for v in values]
    except TypeError:
        raise TypeError(f"{name} must be a list of numbers") from None


def run_grid(
    modes=None,
    shifts_cm=None,
    lags_ms=None,
    seeds=None,
    seed_base=0,
    config=None,
    retargeters=None,
    out=None,
    threads=None,
    backend="cpu",
    batch_size=None,
):
    """Run a Shift×Lag grid and return its :class:`Run`.

    The defaults give the paper's grid: shifts 0, 2, …, 10 cm × lags 0, 100, …, 400 ms × 50
    seeds × the five built-in modes, followed by the mode of every retargeter given.

    - ``modes``: mode names, built-in or keys of ``retargeters``.
    - ``shifts_cm``, ``lags_ms``: the cells; ``seeds`` per cell from ``seed_base`` (seed k
      draws the same episode in every mode: a paired design).
    - ``config``: a dict of dotted keys, as ``--set`` (``{"servo.max_step_m": 0.003}``).
    - ``retargeters``: mode name -> Python retargeter (see :class:`Batch`).
    - ``out``: a run directory, written exactly as ``ulag grid --out`` writes one
      (``episodes.csv``, ``run.json``, the summaries and ``figures/``); without it the run
      goes to a temporary directory that is removed afterwards.
    - ``threads``: rayon threads (all cores when ``None``); ``backend``: "cpu", "gpu" or
      "auto"; ``batch_size``: episodes per batch (results do not depend on it).

    A retargeter that raises ends the run with :class:`UlagError` naming the mode and the
    episodes, carrying the traceback (and chained to the exception); the rows of the
    episodes finished by then stay in ``out/episodes.csv``.
    """
    retargeters = dict(retargeters or {})
    paper_shifts, paper_lags, paper_seeds = _ulag.paper_grid()
    if modes is None:
        modes = list(BUILTIN_MODES) + list(retargeters)
    elif isinstance(modes, str):
        modes = [modes]
    args = dict(
        modes=[str(m) for m in modes],
        shifts_cm=_floats(paper_shifts if shifts_cm is None else shifts_cm, "shifts_cm"),
        lags_ms=_floats(paper_lags if lags_ms is None else lags_ms, "lags_ms"),
        seeds=int(paper_seeds if seeds is None else seeds),
        seed_base=int(seed_base),
        overrides=_overrides(config),
        retargeters=[(str(k), v) for k, v in retargeters.items()],
        threads=threads,
        backend_choice=backend,
        batch_size=_ulag.default_batch_size() if batch_size is None else int(batch_size),
    )
    if out is not None:
        d = _ulag.run_grid(out=os.fspath(out), report=True, **args)
        return _load(d, d)
    with tempfile.TemporaryDirectory(prefix="ulag-run-") as tmp:
        d = _ulag.run_grid(out=tmp, report=False, **args)
        return _load(d, None)


def _load(d, dir):
    with open(os.path.join(d, "run.json")) as f:
        info = json.load(f)
    return Run(
        _read_columns(os.path.join(d, "episodes.csv")),
        _read_columns(os.path.join(d, "summary.csv")),
        info,
        dir,
    )


def run_episode(mode, shift_cm, lag_ms, seed, seed_base=0, config=None, retargeter=None):
    """Run one episode and return a dict:

    - ``record``: its ``episodes.csv`` row, column -> value;
    - ``trace``: its per-tick trace (the columns of ``ulag episode --trace``: ``t_s``,
      ``phase``, ``q1``…``q7``, ``ee_x``…, ``goal_x``…, ``gripper_width_m``, ``cube_x``…,
      ``cube_yaw``, ``contact``, ``tick``; world frame, m, rad, s), column -> numpy array;
    - ``retarget``: the retarget update's report as ``retarget.json`` holds it (``None`` if
      the episode ended before it).

    ``mode`` is a built-in mode, or the name to run ``retargeter`` under.
    """
    if retargeter is not None:
        # The library's rules for a custom mode's name (not a built-in one, in any case).
        _ulag.check_mode_name(str(mode))
    with tempfile.TemporaryDirectory(prefix="ulag-episode-") as tmp:
        record_csv = os.path.join(tmp, "episode.csv")
        trace_csv = os.path.join(tmp, "trace.csv")
        report = _ulag.run_episode(
            str(mode),
            float(shift_cm),
            float(lag_ms),
            int(seed),
            int(seed_base),
            _overrides(config),
            retargeter,
            record_csv,
            trace_csv,
        )
        record = {k: v[0].item() for k, v in _read_columns(record_csv).items()}
        trace = _read_columns(trace_csv)
    return {"record": record, "trace": trace, "retarget": json.loads(report)}
