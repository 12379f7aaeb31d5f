"""The batch a Python retargeter receives, and the one call per tick that asks it for goals."""

import numpy as np

# Array fields: name -> (dtype, shape after the leading n).
_FIELDS = {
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
    """

    def __init__(self, n, fields, fresh, stale, cube_edge_m, offsets):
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


def _call(retargeter, n, fields, fresh, stale, cube_edge_m, offsets):
    """Ask ``retargeter`` for the goals of one batch; check their shape and return them as
    the bytes of an (n, 3, 3) float64 array."""
    batch = Batch(n, fields, fresh, stale, cube_edge_m, offsets)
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
