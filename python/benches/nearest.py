"""The cost of a Python retargeter: the whole `nearest` mode of the paper grid (1,500
episodes) with the built-in `nearest` and with the same map in numpy, alternating, best and
median of REPS runs each (default 5). Usage: python3 python/benches/nearest.py [REPS [THREADS]]"""

import statistics
import sys
import time

import numpy as np

import ulag


class PyNearest:
    """Paper eqs. (2)-(4): top = z + a/2; pre = top + hover, grasp = top - approach,
    post = top + lift, at the fresh proxy's x, y."""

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


def main():
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    threads = int(sys.argv[2]) if len(sys.argv) > 2 else None
    times = {"nearest": [], "py-nearest": []}
    for rep in range(reps):
        order = ["nearest", "py-nearest"] if rep % 2 == 0 else ["py-nearest", "nearest"]
        for mode in order:
            custom = {"py-nearest": PyNearest()} if mode == "py-nearest" else None
            t = time.perf_counter()
            run = ulag.run_grid(modes=[mode], retargeters=custom, threads=threads)
            times[mode].append(time.perf_counter() - t)
            assert len(run) == 1500
    for mode, v in times.items():
        print(f"{mode:>10}: " + " ".join(f"{x:.3f}" for x in v)
              + f"  best {min(v):.3f} s, median {statistics.median(v):.3f} s")
    b, p = times["nearest"], times["py-nearest"]
    print(f"py-nearest / nearest: best {min(p) / min(b):.3f}, "
          f"median {statistics.median(p) / statistics.median(b):.3f}")


if __name__ == "__main__":
    main()
