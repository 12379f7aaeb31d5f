"""Python re-implementations of built-in modes, as plain retargeters: a reference for users'
own and the object of the parity test (``python/tests/test_ulag.py``)."""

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
