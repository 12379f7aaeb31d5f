"""``replay``: simulate episodes of a finished run again and check them against its rows."""

import json

from . import _ulag
from ._args import U32_MAX, integer, path, real
from ._options import retargeters_of

_REALS = ("shift_cm", "lag_ms", "speed_cm_s", "period_ms", "drop_prob", "hold_prob")
_TEXTS = ("mode", "outcome", "latency", "updates")


def replay(
    run_dir,
    episode=None,
    *,
    limit=10,
    trace=None,
    dump_frames=None,
    rerun=None,
    retargeters=None,
    **filters,
):
    """Simulate episodes of the finished run in ``run_dir`` (a ``ulag grid`` / ``run_grid``
    run directory) again on the CPU backend, from its own ``run.json`` (config, seed base,
    grid), and check each replayed row against its row in ``episodes.csv``: bit for bit where
    the run's backend was exact (the CPU backend, lavapipe), within ``ulag compare``'s
    tolerance otherwise; ``retarget_compute_ms`` (measured) is left out. A row that differs
    raises ``UlagError`` naming the columns.

    Which episodes: ``episode="MODE/SHIFT_CM/LAG_MS/SEED"`` (e.g. ``"uar-pf/8/100/3"``; on a
    run of several belt speeds, name its speed with ``speed_cm_s=``; on a run of several
    cameras, its camera with the camera filters), or the filters ``mode=``, ``outcome=``
    (e.g. ``"guard_fallback"``), ``shift_cm=``, ``lag_ms=``, ``seed=``, ``speed_cm_s=`` (the
    conveyor's speed, cm/s; 0 = a still cube), ``period_ms=``, ``latency=``, ``updates=``,
    ``drop_prob=``, ``hold_prob=``, at most ``limit`` of them (``None``: all) in the file's
    order.

    Outputs, each a new directory with one entry per episode named by its key (the ``name``
    of each returned item): ``trace=DIR`` (``NAME.csv``, the per-tick trace),
    ``dump_frames=DIR`` (``NAME/``, the frame dumps), ``rerun=DIR`` (``NAME.rrd``, a Rerun
    recording; needs a package built with ``MATURIN_PEP517_ARGS="--features rerun"``). A run
    of custom modes needs their retargeters: ``retargeters={"mine": Mine()}``.

    Returns a list of dicts, one per episode: ``name``, ``agreement`` (how it agreed) and
    ``record`` (the replayed row, column -> value).
    """
    unknown = sorted(set(filters) - set(_REALS) - set(_TEXTS) - {"seed"})
    if unknown:
        raise TypeError(f"replay() got unexpected keyword arguments: {', '.join(unknown)}")
    if episode is not None and not isinstance(episode, str):
        raise TypeError(f"episode must be a str MODE/SHIFT_CM/LAG_MS/SEED, not {episode!r}")
    if episode is not None and set(filters) & {"mode", "outcome", "shift_cm", "lag_ms", "seed"}:
        raise TypeError("replay(): give episode= or the filters mode=, outcome=, shift_cm=, lag_ms=, seed=, not both")
    sel = {k: None for k in _REALS + _TEXTS + ("seed", "episode", "limit")}
    sel["episode"] = episode
    sel["limit"] = None if limit is None or episode is not None else integer(limit, "limit", 1, 2**63 - 1)
    for k, v in filters.items():
        if v is None:
            continue
        if k in _REALS:
            sel[k] = real(v, k)
        elif k == "seed":
            sel[k] = integer(v, k, 0, U32_MAX)
        elif not isinstance(v, str):
            raise TypeError(f"{k} must be a str, not {type(v).__name__} {v!r}")
        else:
            sel[k] = v
    outs = [None if p is None else path(p, n) for p, n in ((trace, "trace"), (dump_frames, "dump_frames"), (rerun, "rerun"))]
    custom = list(retargeters_of(retargeters).items())
    done = _ulag.replay(path(run_dir, "run_dir"), sel, *outs, custom)
    return [
        {"name": d["name"], "agreement": d["agreement"], "record": d["row"]}
        for d in json.loads(done)
    ]
