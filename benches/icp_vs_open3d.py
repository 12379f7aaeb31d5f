#!/usr/bin/env python3
"""Time Open3D's point-to-point `registration_icp` and `ulag bench icp` on the same clouds, in
the same run, and print the ratio.

Optional (not part of the Rust build). Needs Open3D and NumPy from PyPI:

    python3 -m venv /tmp/o3dvenv && /tmp/o3dvenv/bin/pip install open3d numpy
    cargo build --release
    for s in 0 1 2 3; do target/release/ulag episode --mode icp --seed $s --dump-frames /tmp/icp$s; done
    /tmp/o3dvenv/bin/python benches/icp_vs_open3d.py /tmp/icp0 /tmp/icp1 /tmp/icp2 /tmp/icp3

Each DIR is a frame dump of an `icp` episode: its retarget.json names the stale cloud (the
source) and the fresh cloud (the target), as the pipeline registers them. Open3D runs in a
child process twice, once with OMP_NUM_THREADS=1 and once with its default threads (the
variable unset); ulag runs with --threads 1 (one registration is one job: one thread). Both
time the registration alone, k-d tree build included, after the files are read; both use the
same criteria: max correspondence distance 3 cm, at most 30 iterations, stop when |Δfitness|
and |Δinlier_rmse| are both below 1e-6. Open3D does not report its iteration count; it is
found as the smallest cap whose transform equals the uncapped one bit for bit.

On a shared machine the load changes from second to second, so each dump is timed in
--rounds rounds, the three runs (Open3D one thread, ulag, Open3D default threads) taking
turns within a round; a ratio is taken within each round, and the median of the rounds' is
reported, with the ratio of the fastest reps of all rounds.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def open3d_worker(src, tgt, max_dist, max_iter, reps):
    """Time registration_icp in this process (OMP_NUM_THREADS was set by the parent)."""
    import numpy as np
    import open3d as o3d

    reg = o3d.pipelines.registration
    s = o3d.io.read_point_cloud(src)
    t = o3d.io.read_point_cloud(tgt)
    est = reg.TransformationEstimationPointToPoint()

    def run(cap):
        crit = reg.ICPConvergenceCriteria(
            relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=cap
        )
        return reg.registration_icp(s, t, max_dist, np.eye(4), est, crit)

    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        r = run(max_iter)
        times.append((time.perf_counter() - t0) * 1e3)
    iterations = max_iter
    for cap in range(1, max_iter + 1):
        if np.array_equal(run(cap).transformation, r.transformation):
            iterations = cap
            break
    times.sort()
    return {
        "median_ms": statistics.median(times),
        "min_ms": times[0],
        "reps": reps,
        "fitness": r.fitness,
        "inlier_rmse": r.inlier_rmse,
        "iterations": iterations,
        "points": [len(s.points), len(t.points)],
    }


def open3d(args, src, tgt, threads):
    env = dict(os.environ)
    env.pop("OMP_NUM_THREADS", None)
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    cmd = [sys.executable, __file__, "--worker", src, tgt, "--max-dist", str(args.max_dist),
           "--max-iter", str(args.max_iter), "--reps", str(args.reps)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def ulag(args, src, tgt):
    cmd = [args.ulag, "bench", "icp", src, tgt, "--threads", "1", "--reps", str(args.reps),
           "--max-dist", str(args.max_dist), "--max-iter", str(args.max_iter)]
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


def pair(d):
    with open(os.path.join(d, "retarget.json")) as f:
        r = json.load(f)
    if r.get("mode") != "icp" or not r.get("stale_cloud") or not r.get("fresh_cloud"):
        sys.exit(f"{d}: retarget.json is not that of an icp episode with two clouds")
    return os.path.join(d, r["stale_cloud"]), os.path.join(d, r["fresh_cloud"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="frame dumps of icp episodes (or, with --worker, SOURCE TARGET)")
    ap.add_argument("--ulag", default="target/release/ulag")
    ap.add_argument("--reps", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds per dump, each timing Open3D (one thread), ulag and Open3D "
                         "(default threads) in turn; a ratio is taken within each round")
    ap.add_argument("--max-dist", type=float, default=0.03)
    ap.add_argument("--max-iter", type=int, default=30)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        src, tgt = args.dirs
        print(json.dumps(open3d_worker(src, tgt, args.max_dist, args.max_iter, args.reps)))
        return
    if args.rounds < 1 or args.reps < 1:
        sys.exit("--rounds and --reps must be at least 1")
    print(f"median ms per registration over {args.reps} reps, median of {args.rounds} rounds;"
          " ratio = Open3D / ulag within a round, median of the rounds")
    print(f"{'dump':<22} {'points':>10} {'iters o3d/ulag':>14} {'|dfit|':>8} {'|drmse| m':>9}"
          f" {'o3d 1 thr':>9} {'o3d all':>8} {'ulag':>7} {'ratio 1 thr':>11} {'ratio all':>9}")
    r1, ra, m1, ma = [], [], [], []
    med = statistics.median
    for d in args.dirs:
        src, tgt = pair(d)
        # The sides take turns, so that a change in the machine's load reaches both.
        rounds = []
        for _ in range(args.rounds):
            o1 = open3d(args, src, tgt, 1)
            u = ulag(args, src, tgt)
            oa = open3d(args, src, tgt, None)
            rounds.append((o1, u, oa))
        o1, u, oa = rounds[0]
        r1.append(med([a["median_ms"] / b["median_ms"] for a, b, _ in rounds]))
        ra.append(med([c["median_ms"] / b["median_ms"] for _, b, c in rounds]))
        fastest = [min(r[i]["min_ms"] for r in rounds) for i in range(3)]
        m1.append(fastest[0] / fastest[1])
        ma.append(fastest[2] / fastest[1])
        times = [med([r[i]["median_ms"] for r in rounds]) for i in range(3)]
        pts = f"{u['points'][0]}x{u['points'][1]}"
        print(f"{os.path.basename(os.path.normpath(d)):<22} {pts:>10}"
              f" {str(o1['iterations']) + '/' + str(u['iterations']):>14}"
              f" {abs(o1['fitness'] - u['fitness']):>8.1e} {abs(o1['inlier_rmse'] - u['inlier_rmse']):>9.1e}"
              f" {times[0]:>9.3f} {times[2]:>8.3f} {times[1]:>7.3f}"
              f" {r1[-1]:>10.2f}x {ra[-1]:>8.2f}x")
    print(f"geometric mean ratio: {statistics.geometric_mean(r1):.2f}x (Open3D one thread), "
          f"{statistics.geometric_mean(ra):.2f}x (Open3D default threads, {os.cpu_count()} cores)")
    # The fastest of the reps is the least disturbed by other load on a shared machine.
    print(f"geometric mean ratio of the fastest reps: {statistics.geometric_mean(m1):.2f}x (one thread), "
          f"{statistics.geometric_mean(ma):.2f}x (default threads)")


if __name__ == "__main__":
    main()
