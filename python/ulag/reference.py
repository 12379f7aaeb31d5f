"""Python re-implementations of built-in modes, as plain retargeters: a reference for users'
own and the object of the parity test (``python/tests/test_ulag.py``); and a retargeter that
keeps state per episode, keyed by ``batch.episode_keys`` (``python/tests/test_episode_state.py``)."""

import numpy as np


class Nearest:
    """Built-in ``nearest`` in numpy: paper eqs. (2)-(4) from the fresh pose proxy and Table
    I's offsets, world frame, metres: top = z + a/2; pre = top + hover, grasp = top - approach,
    post = top + lift, all at the proxy's x, y."""

    def retarget(self, batch):
        hover, approach, lift = batch.offsets
        p = batch.proxy
        top = p[:, 2] + batch.cube_edge_m / 2.0
        goals = np.empty((len(p), 3, 3))
        goals[:, :, 0] = p[:, None, 0]
        goals[:, :, 1] = p[:, None, 1]
        goals[:, 0, 2] = top + hover
        goals[:, 1, 2] = top - approach
        goals[:, 2, 2] = top + lift
        return goals


class MeanOfFresh:
    """Goals from the running mean of each episode's fresh proxies (eqs. (2)-(4) at Table I's
    offsets, world frame, metres): a retargeter with per-episode state. ``seen`` maps each
    episode's :class:`ulag.EpisodeKey` to (updates seen, sum of their fresh proxies); with one
    update per episode (on demand, or ``stream.updates = "once"``) the mean is the proxy and
    the goals are ``nearest``'s.

    ``seen`` keeps one entry per episode the retargeter was asked for after the run ends;
    clear it (or make a new object) before running another grid, since a second run of the
    same grid has the same keys."""

    def __init__(self):
        self.seen = {}

    def retarget(self, batch):
        mean = np.empty_like(batch.proxy)
        for i, key in enumerate(batch.episode_keys):
            n, total = self.seen.get(key, (0, 0.0))
            self.seen[key] = n + 1, total + batch.proxy[i]
            mean[i] = self.seen[key][1] / (n + 1)
        (hover, approach, lift), (x, y, z) = batch.offsets, mean.T
        top = z + batch.cube_edge_m / 2
        return np.stack([np.stack([x, y, top + d], 1) for d in (hover, -approach, lift)], 1)
