"""The cost of a Python retargeter: the whole `nearest` mode of the paper grid (1,500
episodes) with the built-in `nearest` and with the same map in numpy, alternating, best and
median of REPS runs each (default 5). Usage: python3 python/benches/nearest.py [REPS [THREADS]]"""

import statistics
import sys
import time

import ulag
from ulag.reference import Nearest as PyNearest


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
