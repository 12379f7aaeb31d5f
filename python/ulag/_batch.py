"""The batch a Python retargeter receives, and the one call per tick that asks it for goals."""

from collections import namedtuple

import numpy as np

EpisodeKey = namedtuple(
    "EpisodeKey",
    "mode shift_cm lag_ms seed period_ms latency updates drop_prob hold_prob speed_cm_s seed_base",
)
EpisodeKey.__doc__ = """An episode's identity, as ``Batch.episode_keys`` gives it per row: the cells of its
``episodes.csv`` key columns (``mode`` str, ``shift_cm``, ``lag_ms`` float, ``seed`` int;
the camera's ``period_ms`` float, ``latency`` str (the spec's canonical spelling, ``""`` on
demand), ``updates`` str (``"once"`` or ``"every-frame"``), ``drop_prob``, ``hold_prob``
float; the conveyor's ``speed_cm_s`` float, 0 for a still cube) and the run's ``seed_base``
int. Hashable: the key of a retargeter's per-episode state."""

# Array fields: name -> (dtype, shape after the leading n).
_FIELDS = {
    "update_index": (np.int64, ()),
    "now_s": (np.float64, ()),
    "fresh_capture_s": (np.float64, ()),
    "fresh_arrival_s": (np.float64, ()),
    "stale_capture_s": (np.float64, ()),
    "stale_arrival_s": (np.float64, ()),
    "proxy": (np.float64, (3,)),
    "sigma_xy": (np.float64, ()),
    "sigma_z": (np.float64, ()),
    "n_points": (np.int64, ()),
    "trusted": (np.float64, (3,)),
    "stale_proxy": (np.float64, (3,)),
    "ee": (np.float64, (3,)),
    "goals": (np.float64, (3, 3)),
    "icp_transform": (np.float64, (4, 4)),
    "icp_fitness": (np.float64, ()),
    "icp_rmse_m": (np.float64, ()),
    "icp_iterations": (np.int64, ()),
    "icp_converged": (np.bool_, ()),
    "pf_mean": (np.float64, (3,)),
    "pf_cov": (np.float64, (3, 3)),
    "pf_ess": (np.float64, ()),
    "pf_reseeded": (np.bool_, ()),
}


class Batch:
    """The environments of one mode whose update is due in this tick (n of them).

    World frame (z up, table top at z = 0), metres, throughout; every array is read-only.

    - ``proxy`` (n, 3): the fresh capture's pose-proxy centre, already accepted by the
      vision guard; ``sigma_xy``, ``sigma_z`` (n,): its lateral and depth dispersion;
      ``n_points`` (n,): the points in its clipped cloud.
    - ``trusted`` (n, 3): the guard's trusted estimate (the goals in force were built from it).
    - ``goals`` (n, 3, 3): the goals in force, pre, grasp, post.
    - ``stale_proxy`` (n, 3): the stale capture's proxy centre; ``ee`` (n, 3): the EE now.
    - ``cube_edge_m``: the cube's edge a; ``offsets``: Table I's (hover_m, approach_m, lift_m).
    - ``fresh_cloud(i)``, ``stale_cloud(i)``: environment i's segmented clouds, (m, 3) float32.
    - With ``needs = ("icp",)``: ``icp_transform`` (n, 4, 4, stale onto fresh, row-major),
      ``icp_fitness``, ``icp_rmse_m``, ``icp_iterations``, ``icp_converged`` (n,).
    - With ``needs = ("pf",)``: ``pf_mean`` (n, 3), ``pf_cov`` (n, 3, 3, m²), ``pf_ess``,
      ``pf_reseeded`` (n,): the particle filter's belief after the fresh update.

    Fields a retargeter did not ask for are ``None``.

    Time and identity, for retargeters that keep state or weigh a frame's age:

    - ``episode_keys``: a tuple of n :class:`EpisodeKey` namedtuples, row i's episode (mode,
      shift_cm, lag_ms, seed, the camera's period_ms, latency, updates, drop_prob,
      hold_prob, the conveyor's speed_cm_s, and seed_base). Keep per-episode state in a dict of your own keyed by them:
      an episode's key is the same at each of its updates and no two episodes of a run share
      one.
    - ``update_index`` (n,) int64: which update of its episode row i is, 0 for the first the
      guard let through, then 1, 2, ... (only ``stream.updates = "every-frame"`` makes more
      than one).
    - ``now_s`` (n,): the time now, s since the episode's start (the start of the tick).
    - ``fresh_capture_s``, ``fresh_arrival_s``, ``stale_capture_s``, ``stale_arrival_s``
      (n,): when each observation was captured and when it arrived (s since the episode's
      start); on demand both are the start of the capture's tick, so a fresh capture's age
      ``now_s - fresh_capture_s`` is 0; on a stream it is the frame's latency and queueing.

    ``ulag.reference.MeanOfFresh`` is a complete example: goals from the running mean of
    each episode's fresh proxies, its state a dict ``{EpisodeKey: (updates seen, sum)}``
    updated row by row (``for i, key in enumerate(batch.episode_keys)``). Such a dict keeps
    its entries after the run; clear it before running another grid with the same object (a
    second run of the same grid has the same keys).
    """

    def __init__(self, n, fields, fresh, stale, cube_edge_m, offsets, keys):
        self.n = n
        for name, (dtype, shape) in _FIELDS.items():
            raw = fields.get(name)
            if raw is None:
                setattr(self, name, None)
                continue
            a = np.frombuffer(raw, dtype=np.float64).reshape((n,) + shape)
            if dtype is not np.float64:
                a = a.astype(dtype)
                a.flags.writeable = False
            setattr(self, name, a)
        self._fresh = fresh
        self._stale = stale
        self.cube_edge_m = float(cube_edge_m)
        self.offsets = tuple(float(x) for x in offsets)
        self.episode_keys = tuple(map(EpisodeKey._make, keys))

    def __len__(self):
        return self.n

    def fresh_cloud(self, i):
        """Environment i's fresh segmented cloud, (m, 3) float32, world frame, m."""
        return np.frombuffer(self._fresh[i], dtype=np.float32).reshape(-1, 3)

    def stale_cloud(self, i):
        """Environment i's stale segmented cloud (the last valid capture before the
        trigger, refreshed during the approach for ``needs`` "icp"/"pf"), (m, 3) float32."""
        return np.frombuffer(self._stale[i], dtype=np.float32).reshape(-1, 3)

    def __repr__(self):
        return f"<ulag.Batch of {self.n} environments>"


def _call(retargeter, n, fields, fresh, stale, cube_edge_m, offsets, keys):
    """Ask ``retargeter`` for the goals of one batch; check their shape and return them as
    the bytes of an (n, 3, 3) float64 array."""
    batch = Batch(n, fields, fresh, stale, cube_edge_m, offsets, keys)
    goals = retargeter.retarget(batch)
    try:
        a = np.asarray(goals)
    except (TypeError, ValueError) as e:
        raise TypeError(
            f"retarget() returned {type(goals).__name__}, which is not a float array "
            f"of shape ({n}, 3, 3): {e}"
        ) from None
    if a.dtype.kind not in "fiu":
        # Complex goals would lose their imaginary part and strings would be parsed: refuse.
        raise TypeError(
            f"retarget() returned {type(goals).__name__} of dtype {a.dtype}, which is not a "
            f"float array of shape ({n}, 3, 3): goals are real numbers (m)"
        )
    a = a.astype(np.float64, copy=False)
    if a.shape != (n, 3, 3):
        raise ValueError(
            f"retarget() returned an array of shape {a.shape}; expected ({n}, 3, 3): "
            "pre, grasp, post (x, y, z in metres, world frame) for each of the "
            f"{n} environments of the batch"
        )
    return np.ascontiguousarray(a).tobytes()
