"""``GridSpec`` (what a grid runs) and ``RunOptions`` (how and where it runs), each checked
when it is made, as the library will check it."""

import dataclasses
import json
from typing import Optional

import numpy as np

from . import _args, _ulag

#: The built-in modes, in the paper's order.
BUILTIN_MODES = tuple(_ulag.builtin_modes())

# The largest thread count or batch size the library can hold (a 64-bit usize's).
_USIZE_MAX = 2**63 - 1


@dataclasses.dataclass(frozen=True, init=False)
class GridSpec:
    """The cells and seeds of a Shift×Lag grid; ``GridSpec()`` is the paper's grid.

    - ``modes``: mode names, built-in (:data:`BUILTIN_MODES`) or keys of
      ``RunOptions.retargeters``; ``None`` (the default): the five built-in modes, then the
      mode of every retargeter the run is given.
    - ``shifts_cm``: the shifts r (cm), each a whole number of micrometres; default 0, 2,
      …, 10.
    - ``lags_ms``: the lags L (ms), each a whole number of microseconds; default 0, 100, …,
      400.
    - ``seeds``: seeds per cell, k = ``seed_base`` + 0 … ``seeds`` − 1 (seed k draws the same
      episode in every mode: a paired design); default 50. ``seed_base``: default 0.

    Checked on construction: a value of the wrong type is a ``TypeError`` (``seeds=2.7``,
    ``seeds=True``, ``shifts_cm=["4"]``), one out of range a ``ValueError`` (a seed count
    beyond 32 bits, a custom mode's name that breaks the rules of names), and a grid the
    library refuses (empty, a value given twice, a shift finer than a micrometre, more than
    10 million episodes) a :class:`UlagError` naming the argument. Whether a shift or lag
    suits the config is checked when the grid runs.
    """

    modes: Optional[tuple]
    shifts_cm: tuple
    lags_ms: tuple
    seeds: int
    seed_base: int

    def __init__(self, modes=None, shifts_cm=None, lags_ms=None, seeds=None, seed_base=0):
        self._check("GridSpec", modes, shifts_cm, lags_ms, seeds, seed_base)

    @classmethod
    def _from_keywords(
        cls, caller, modes=None, shifts_cm=None, lags_ms=None, seeds=None, seed_base=0
    ):
        """A spec whose errors name ``caller`` (``run_grid``'s keyword form)."""
        spec = cls.__new__(cls)
        spec._check(caller, modes, shifts_cm, lags_ms, seeds, seed_base)
        return spec

    def _check(self, caller, modes, shifts_cm, lags_ms, seeds, seed_base):
        paper_shifts, paper_lags, paper_seeds = _ulag.paper_grid()
        values = dict(
            modes=None if modes is None else _args.names(modes, "modes"),
            shifts_cm=_args.reals(paper_shifts if shifts_cm is None else shifts_cm, "shifts_cm"),
            lags_ms=_args.reals(paper_lags if lags_ms is None else lags_ms, "lags_ms"),
            seeds=_args.integer(paper_seeds if seeds is None else seeds, "seeds", 0, _args.U32_MAX),
            seed_base=_args.integer(seed_base, "seed_base", 0, _args.U32_MAX),
        )
        _ulag.check_grid(
            dict(values, modes=list(BUILTIN_MODES if modes is None else values["modes"])), caller
        )
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def _modes_for(self, retargeters):
        """The modes this grid runs given ``retargeters`` (a dict of custom modes): its
        ``modes``, or the built-in ones then the retargeters' where it has none."""
        if self.modes is None:
            return BUILTIN_MODES + tuple(retargeters)
        return self.modes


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


def overrides(config):
    """The ``section.key=value`` overrides of a ``config`` dict of dotted keys."""
    if config is None:
        return []
    if not isinstance(config, dict):
        raise TypeError('config must be a dict of dotted keys, e.g. {"servo.max_step_m": 0.003}')
    for k in config:
        if not isinstance(k, str) or "=" in k or not k.strip():
            raise TypeError(
                f"config key {k!r}: a key is a dotted str, section.key, e.g. \"servo.max_step_m\""
            )
    return [f"{k}={_toml(v, k)}" for k, v in config.items()]


def retargeters_of(retargeters, name="retargeters"):
    """``retargeters`` as a dict from mode name to retargeter, each checked as the run will
    check it (the name's rules, a ``retarget`` method, its ``needs``)."""
    if retargeters is None:
        return {}
    if not isinstance(retargeters, dict):
        raise TypeError(
            f"{name} must be a dict from mode name to retargeter, "
            f"not {type(retargeters).__name__}"
        )
    for mode, r in retargeters.items():
        if not isinstance(mode, str):
            raise TypeError(f"{name}: a mode name is a str, not {type(mode).__name__} {mode!r}")
        _ulag.check_mode_name(mode)
        _ulag.check_retargeter(r)
    return dict(retargeters)


@dataclasses.dataclass(frozen=True, init=False)
class RunOptions:
    """How and where a grid runs; keyword arguments only, each checked on construction.

    - ``out``: the run directory, written exactly as ``ulag grid --out`` writes one
      (``episodes.csv``, ``run.json``, the summaries and ``figures/``); ``None`` (the
      default): a temporary directory, removed once the run is read back; when the run is
      interrupted (Ctrl-C, a ``KeyboardInterrupt``) it is kept, and the exception's note
      (Python 3.11 and later) names it so that the run can be resumed.
    - ``threads``: rayon threads (``None``: one per core); ``backend``: ``"cpu"`` (the
      default), ``"gpu"`` or ``"auto"``; ``batch_size``: episodes per batch (results do not
      depend on it; ``None``: the library's default).
    - ``resume``: complete the run that ``out`` holds, started with the same grid, config
      and retargeters (in this process or another), instead of refusing a directory that
      holds a run; a complete run is read back as it is.
    - ``config``: a dict of dotted config keys, e.g. ``{"servo.max_step_m": 0.003}``.
    - ``retargeters``: mode name -> Python retargeter (see :class:`Batch`).
    """

    out: Optional[str]
    threads: Optional[int]
    backend: str
    batch_size: int
    resume: bool
    config: dict
    retargeters: dict

    def __init__(
        self,
        *,
        out=None,
        threads=None,
        backend="cpu",
        batch_size=None,
        resume=False,
        config=None,
        retargeters=None,
    ):
        if not isinstance(backend, str):
            raise TypeError(f"backend must be \"cpu\", \"gpu\" or \"auto\", not {backend!r}")
        _ulag.check_backend(backend)
        config = {} if config is None else config
        _ulag.check_config(overrides(config))
        values = dict(
            out=None if out is None else _args.path(out, "out"),
            threads=None if threads is None else _args.integer(threads, "threads", 1, _USIZE_MAX),
            backend=backend,
            batch_size=_args.integer(
                _ulag.default_batch_size() if batch_size is None else batch_size,
                "batch_size", 1, _USIZE_MAX,
            ),
            resume=_args.flag(resume, "resume"),
            config=dict(config),
            retargeters=retargeters_of(retargeters),
        )
        if values["resume"] and values["out"] is None:
            raise ValueError("resume=True needs out=, the directory of the run to complete")
        for name, value in values.items():
            object.__setattr__(self, name, value)
