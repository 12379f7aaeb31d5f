"""``GridSpec`` (what a grid runs) and ``RunOptions`` (how and where it runs), each checked
when it is made, as the library will check it."""

import dataclasses
import json
from typing import Optional

import numpy as np

from . import _args, _ulag

#: The built-in modes: the paper's five in its order, then ``uar-pf-cv``.
BUILTIN_MODES = tuple(_ulag.builtin_modes())
#: The paper's five modes, in its order: a grid's default modes.
PAPER_MODES = tuple(_ulag.paper_modes())

# The largest thread count or batch size the library can hold (a 64-bit usize's).
_USIZE_MAX = 2**63 - 1


#: The camera axes of a grid, in their canonical order.
CAMERA_AXES = ("period_ms", "latencies", "updates", "drop_prob", "hold_prob")

#: Every axis a grid takes besides its modes, shifts, lags and seeds: the camera's, then the
#: conveyor's speeds.
AXES = CAMERA_AXES + ("speeds_cm_s",)


@dataclasses.dataclass(frozen=True, init=False)
class GridSpec:
    """The cells and seeds of a Shift×Lag grid; ``GridSpec()`` is the paper's grid.

    - ``modes``: mode names, built-in (:data:`BUILTIN_MODES`) or keys of
      ``RunOptions.retargeters``; ``None`` (the default): the paper's five modes
      (:data:`PAPER_MODES`; ``uar-pf-cv`` runs when named), then the mode of every
      retargeter the run is given.
    - ``shifts_cm``: the shifts r (cm), each a whole number of micrometres; default 0, 2,
      …, 10.
    - ``lags_ms``: the lags L (ms), each a whole number of microseconds: the paper's hold,
      on an on-demand camera; default 0, 100, …, 400, or 0 alone where ``period_ms`` holds a
      period above 0 or ``latencies`` is given (a stream takes lag 0 only).
    - ``seeds``: seeds per cell, k = ``seed_base`` + 0 … ``seeds`` − 1 (seed k draws the same
      episode in every mode: a paired design); default 50. ``seed_base``: default 0.
    - The camera axes, each a value or a list (keywords only; ``None``, the default: the one
      value of the run's config key ``stream.<name>``, on demand unless it says otherwise):
      ``period_ms``, frame periods P (ms), 0 = on demand (the paper's), else a stream of
      one frame every P ms (33.3: a 30 Hz camera), each a whole number of microseconds;
      ``latencies``, how a stream's frame latencies are drawn (ms), each ``"fixed:MS"``,
      ``"uniform:MIN:MAX"``, ``"normal:MEAN:SD"``, ``"lognormal:MEDIAN:SIGMA"`` or
      ``"empirical:FILE.csv"`` (held in its canonical spelling); ``updates``, ``"once"`` or
      ``"every-frame"``; ``drop_prob`` and ``hold_prob``, probabilities in [0, 1) that a
      frame never arrives or keeps the previous frame's latency. Every combination of them
      is a camera of the grid.
    - ``speeds_cm_s``: conveyor speeds v (cm/s), a value or a list (keyword only; ``None``,
      the default: the run's config key ``motion.speed_m_s``, 0), each in 0 … 50 and a whole
      number of µm/s: 0 = a still cube (the paper's), else the cube slides on the table at
      v along a direction drawn per seed, from the episode's start, for at most the config's
      ``motion.travel_m`` or until the hand or a pad first touches it.

    Checked on construction: a value of the wrong type is a ``TypeError`` (``seeds=2.7``,
    ``seeds=True``, ``shifts_cm=["4"]``), one out of range a ``ValueError`` (a seed count
    beyond 32 bits, a custom mode's name that breaks the rules of names, a latency spec or
    an update policy that does not parse), and a grid the library refuses (empty, a value
    given twice, a shift finer than a micrometre, a probability outside [0, 1), a latency
    beside a period of 0, more than 10 million episodes) a :class:`UlagError` naming the
    argument. Whether a shift, lag or period suits the config is checked when the grid runs
    (and, where ``period_ms`` is left to the config, how the camera axes combine).
    """

    modes: Optional[tuple]
    shifts_cm: tuple
    lags_ms: tuple
    seeds: int
    seed_base: int
    period_ms: Optional[tuple]
    latencies: Optional[tuple]
    updates: Optional[tuple]
    drop_prob: Optional[tuple]
    hold_prob: Optional[tuple]
    speeds_cm_s: Optional[tuple]

    def __init__(
        self, modes=None, shifts_cm=None, lags_ms=None, seeds=None, seed_base=0, *,
        period_ms=None, latencies=None, updates=None, drop_prob=None, hold_prob=None,
        speeds_cm_s=None,
    ):
        camera = dict(period_ms=period_ms, latencies=latencies, updates=updates,
                      drop_prob=drop_prob, hold_prob=hold_prob, speeds_cm_s=speeds_cm_s)
        self._check("GridSpec", modes, shifts_cm, lags_ms, seeds, seed_base, camera)

    @classmethod
    def _from_keywords(
        cls, caller, modes=None, shifts_cm=None, lags_ms=None, seeds=None, seed_base=0, **camera
    ):
        """A spec whose errors name ``caller`` (``run_grid``'s keyword form)."""
        spec = cls.__new__(cls)
        spec._check(caller, modes, shifts_cm, lags_ms, seeds, seed_base, camera)
        return spec

    def _check(self, caller, modes, shifts_cm, lags_ms, seeds, seed_base, camera):
        paper_shifts, paper_lags, paper_seeds = _ulag.paper_grid()
        camera = _camera(camera)
        if lags_ms is None and _asks_for_stream(camera):
            lags_ms = [0.0]
        values = dict(
            modes=None if modes is None else _args.names(modes, "modes"),
            shifts_cm=_args.reals(paper_shifts if shifts_cm is None else shifts_cm, "shifts_cm"),
            lags_ms=_args.reals(paper_lags if lags_ms is None else lags_ms, "lags_ms"),
            seeds=_args.integer(paper_seeds if seeds is None else seeds, "seeds", 0, _args.U32_MAX),
            seed_base=_args.integer(seed_base, "seed_base", 0, _args.U32_MAX),
            **camera,
        )
        latencies = _ulag.check_grid(
            _as_lists(dict(values, modes=PAPER_MODES if modes is None else values["modes"])),
            caller,
        )
        if latencies is not None:
            values["latencies"] = tuple(latencies)
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def _modes_for(self, retargeters):
        """The modes this grid runs given ``retargeters`` (a dict of custom modes): its
        ``modes``, or the paper's then the retargeters' where it has none."""
        if self.modes is None:
            return PAPER_MODES + tuple(retargeters)
        return self.modes

    def _grid(self, retargeters):
        """The grid as the library takes it (a dict of lists; ``None`` for a camera axis left
        to the config), its modes given ``retargeters``."""
        return _as_lists(dict(
            {k: getattr(self, k) for k in ("shifts_cm", "lags_ms", "seeds", "seed_base")},
            modes=self._modes_for(retargeters),
            **{k: getattr(self, k) for k in AXES},
        ))


def _camera(camera):
    """The axes of ``camera`` (a dict of the camera's and the speeds) as tuples, each checked
    for its type, ``None`` where not given."""
    kinds = dict(
        period_ms=_args.reals_or_one,
        latencies=lambda v, n: _args.names(v, n, "latency spec", "latency specs"),
        updates=lambda v, n: _args.names(v, n, "update policy", "update policies"),
        drop_prob=_args.reals_or_one,
        hold_prob=_args.reals_or_one,
        speeds_cm_s=_args.reals_or_one,
    )
    return {k: None if camera.get(k) is None else kinds[k](camera[k], k) for k in AXES}


def _asks_for_stream(camera):
    """Whether the camera axes given ask for a stream: a period above 0, or latencies."""
    return any(p != 0 for p in camera["period_ms"] or ()) or camera["latencies"] is not None


def _as_lists(grid):
    """``grid`` with its tuples as lists, as the library takes them."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in grid.items()}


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
