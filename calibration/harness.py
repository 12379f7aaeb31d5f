#!/usr/bin/env python3
"""PyBullet calibration harness for ulag's contact model (issue 10, item 1).

Builds panda-gym 3.0.7's PickAndPlace scene with panda-gym's own classes (PyBullet wrapper,
Panda robot, PickAndPlace task), drives the Panda top-down through panda-gym's own
`Panda.set_action` (IK on `ee_link` 11 = panda_grasptarget, orientation (1, 0, 0, 0),
position control with panda-gym's joint forces, fingers by panda-gym's width rule) and
`PyBullet.step` (20 substeps of 1/500 s), and runs four scripted, deterministic primitive
families. Every case is simulated in a fresh PyBullet client, so results do not depend on
case order or on how cases are split across processes.

Usage: python calibration/harness.py --out assets/calibration [--jobs 2] [--families a,b,c,d]
See calibration/README.md for what each primitive does and the table schemas.
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import multiprocessing as mp
import os
import platform
import sys
import time
from typing import Dict

import numpy as np

from scene import (CUBE_EDGE, CUBE_Z, MAX_WIDTH, SPEED, Z_TOP, Scene,  # the panda-gym scene
                   rounded)
import episodes  # family e, the Shift×Lag episodes
import conveyor  # family f, the conveyor episodes replayed from ulag's goals

# ---------------------------------------------------------------------------------------------
# Constants of the primitives (the scene's, and panda-gym's, are in scene.py).
# ---------------------------------------------------------------------------------------------
# ulag / paper Table I values used to script the primitives.
HOVER = 0.030                         # delta_hover: pre-grasp 30 mm above the top face
APPROACH = 0.002                      # delta_approach: grasp depth 2 mm below the top face
LIFT = 0.080                          # lift 8 cm
Z_HOVER = Z_TOP + HOVER               # EE (grasp-target) height at the hover: 0.070 m
Z_GRASP = Z_TOP - APPROACH            # EE height at the grasp depth: 0.038 m

# Durations (s) and tolerances.
CLOSE_TIME = 0.6                      # closing: 0.4 s ramp 0.08 -> 0 plus 0.2 s squeeze
OPEN_TIME = 0.6                       # opening: 0.4 s ramp plus 0.2 s
HOLD_TIME = 0.5                       # hold after the lift
STALL_TOL = 0.001                     # descent "stopped": EE ends > 1 mm above its goal while
                                      # a robot link touches the cube
PUSH_TOL = 0.002                      # cube moved less than 2 mm in xy = not pushed
FINGER_TIP_BELOW_EE = None            # measured from the collision mesh at start-up


def measure_tip_below_ee() -> float:
    """Finger tip (lowest collision-mesh vertex) below the grasp-target link, top-down."""
    import pybullet_data
    path = os.path.join(pybullet_data.getDataPath(), "franka_panda/meshes/collision/finger.obj")
    v = np.array([[float(x) for x in l.split()[1:4]] for l in open(path) if l.startswith("v ")])
    # finger joint origin at hand z 0.0584, mesh z grows toward the tip, grasp target at hand z 0.105
    return float(0.0584 + v[:, 2].max() - 0.105)


# ---------------------------------------------------------------------------------------------
# Primitives. Each returns one dict (one CSV row). Cube rests at (0, 0) unless stated.
# ---------------------------------------------------------------------------------------------
def grasp_attempt(s: Scene, aim_xy, record_prefix="", approach=APPROACH) -> Dict:
    """From the hover over aim_xy: descend, close, lift 8 cm, hold. Returns measurements."""
    aim = np.array([aim_xy[0], aim_xy[1]])
    hover = np.array([aim[0], aim[1], Z_HOVER])
    grasp = np.array([aim[0], aim[1], Z_TOP - approach])
    s.move(s.ee(), hover, grip=1.0)
    cd0, _, _ = s.cube()
    err_grasp = s.move(hover, grasp, grip=1.0)
    ee_at_close = s.ee()
    c0, yaw0, _ = s.cube()
    s.hold(CLOSE_TIME, grip=-1.0, goal=grasp)
    c1, yaw1, tilt1 = s.cube()
    w_closed = s.width()
    q1, q2 = s.finger_q()
    touch = s.contacts()
    lift_goal = grasp + np.array([0.0, 0.0, LIFT])
    s.move(grasp, lift_goal, grip=-1.0)
    c2, _, _ = s.cube()
    s.hold(HOLD_TIME, grip=-1.0, goal=lift_goal)
    c3, yaw3, tilt3 = s.cube()
    ee3 = s.ee()
    held = bool(c3[2] > CUBE_Z + LIFT / 2 and np.linalg.norm(c3[:2] - ee3[:2]) < CUBE_EDGE)
    lifted = bool(c2[2] > CUBE_Z + 0.01)
    outcome = "captured" if held else ("dropped" if lifted else "not_lifted")
    off = c3 - ee3
    pf = record_prefix
    return {
        f"{pf}captured": int(held),
        f"{pf}outcome": outcome,
        f"{pf}ee_z_at_close_m": rounded(ee_at_close[2]),
        f"{pf}ee_err_at_close_m": rounded(err_grasp),
        f"{pf}descent_dx_m": rounded(c0[0] - cd0[0]),
        f"{pf}descent_dy_m": rounded(c0[1] - cd0[1]),
        f"{pf}close_dx_m": rounded(c1[0] - c0[0]),
        f"{pf}close_dy_m": rounded(c1[1] - c0[1]),
        f"{pf}close_dyaw_deg": rounded(math.degrees(_wrap(yaw1 - yaw0)), 3),
        f"{pf}tilt_after_close_deg": rounded(math.degrees(tilt1), 3),
        f"{pf}width_after_close_m": rounded(w_closed),
        f"{pf}finger1_q_after_close_m": rounded(q1),
        f"{pf}finger2_q_after_close_m": rounded(q2),
        f"{pf}fingers_touching_after_close": len([l for l in touch if l in (9, 10)]),
        f"{pf}cube_z_after_lift_m": rounded(c2[2]),
        f"{pf}cube_z_after_hold_m": rounded(c3[2]),
        f"{pf}hand_off_x_m": rounded(off[0]) if held else "",
        f"{pf}hand_off_y_m": rounded(off[1]) if held else "",
        f"{pf}hand_off_z_m": rounded(off[2]) if held else "",
        f"{pf}hand_dyaw_deg": rounded(math.degrees(_wrap(yaw3 - yaw0)), 3) if held else "",
        f"{pf}tilt_after_hold_deg": rounded(math.degrees(tilt3), 3),
    }


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def case_grasp(dx, dy, yaw_deg, fingers="independent", approach=APPROACH, grip_mode="ramp"):
    s = Scene(cube_yaw_deg=yaw_deg, fingers=fingers, grip_mode=grip_mode)
    try:
        s.teleport([dx, dy, Z_HOVER], MAX_WIDTH)
        row = {"family": "grasp", "split": "fit" if yaw_deg == 0 else "held_out", "fingers": fingers,
               "grip": grip_mode,
               "approach_m": approach, "ee_goal_z_m": rounded(Z_TOP - approach),
               "dx_m": rounded(dx), "dy_m": rounded(dy), "yaw_deg": yaw_deg}
        row.update(grasp_attempt(s, (dx, dy), approach=approach))
        return row
    finally:
        s.close()


def case_descent(dx, dy, yaw_deg):
    s = Scene(cube_yaw_deg=yaw_deg)
    try:
        start = np.array([dx, dy, Z_HOVER])
        goal = np.array([dx, dy, Z_GRASP])
        s.teleport(start, MAX_WIDTH)
        c0, yaw0, _ = s.cube()
        s.move(start, goal, grip=1.0)
        s.hold(0.2, grip=1.0, goal=goal)
        ee1 = s.ee()
        c1, yaw1, tilt1 = s.cube()
        touch = s.contacts()
        push = c1[:2] - c0[:2]
        pm = float(np.linalg.norm(push))
        stopped = bool(ee1[2] > Z_GRASP + STALL_TOL and len(touch) > 0)
        if stopped:
            outcome = "lands_on_top"
        elif pm > PUSH_TOL:
            outcome = "slides_off"
        else:
            outcome = "clear"
        return {"family": "descent", "split": "fit" if yaw_deg == 0 else "held_out",
                "dx_m": rounded(dx), "dy_m": rounded(dy), "yaw_deg": yaw_deg, "outcome": outcome,
                "ee_z_end_m": rounded(ee1[2]), "stop_above_goal_m": rounded(ee1[2] - Z_GRASP),
                "finger_tip_z_end_m": rounded(ee1[2] - FINGER_TIP_BELOW_EE),
                "push_x_m": rounded(push[0]), "push_y_m": rounded(push[1]), "push_m": rounded(pm),
                "push_dir_deg": rounded(math.degrees(math.atan2(push[1], push[0])), 2) if pm > PUSH_TOL else "",
                "cube_dz_m": rounded(c1[2] - c0[2]), "cube_dyaw_deg": rounded(math.degrees(_wrap(yaw1 - yaw0)), 3),
                "cube_tilt_deg": rounded(math.degrees(tilt1), 3),
                "links_touching": " ".join(str(l) for l in touch)}
    finally:
        s.close()


SWEEP_LEN = 0.10


def case_sweep(axis, lateral, tip_h, speed=SPEED):
    """Open gripper, finger tips at tip_h above the table, moving +axis from SWEEP_LEN before
    the cube centre to the cube centre, at `lateral` offset on the other axis."""
    s = Scene()
    try:
        ee_z = tip_h + FINGER_TIP_BELOW_EE
        if axis == "x":
            start, goal = np.array([-SWEEP_LEN, lateral, ee_z]), np.array([0.0, lateral, ee_z])
        else:
            start, goal = np.array([lateral, -SWEEP_LEN, ee_z]), np.array([lateral, 0.0, ee_z])
        s.teleport(start, MAX_WIDTH)
        c0, yaw0, _ = s.cube()
        err = s.move(start, goal, grip=1.0, speed=speed)
        s.hold(0.3, grip=1.0, goal=goal)
        c1, yaw1, tilt1 = s.cube()
        ee1 = s.ee()
        push = c1[:2] - c0[:2]
        pm = float(np.linalg.norm(push))
        return {"family": "sweep", "split": "held_out", "axis": axis, "lateral_m": rounded(lateral),
                "tip_h_m": rounded(tip_h), "ee_z_m": rounded(ee_z), "speed_m_s": speed,
                "start_x_m": rounded(start[0]), "start_y_m": rounded(start[1]),
                "end_x_m": rounded(goal[0]), "end_y_m": rounded(goal[1]),
                "ee_err_end_m": rounded(np.linalg.norm(ee1 - goal)),
                "pushed": int(pm > PUSH_TOL),
                "push_x_m": rounded(push[0]), "push_y_m": rounded(push[1]), "push_m": rounded(pm),
                "push_dir_deg": rounded(math.degrees(math.atan2(push[1], push[0])), 2) if pm > PUSH_TOL else "",
                "cube_dz_m": rounded(c1[2] - c0[2]), "cube_dyaw_deg": rounded(math.degrees(_wrap(yaw1 - yaw0)), 3),
                "cube_tilt_deg": rounded(math.degrees(tilt1), 3)}
    finally:
        s.close()


def case_stale(dx, dy, yaw_deg=0.0, fingers="independent"):
    """Premature closure at the stale goal (cube centre + (dx, dy)), re-open, rise to the hover,
    re-aim over the cube's true (simulated) centre, grasp again."""
    s = Scene(cube_yaw_deg=yaw_deg, fingers=fingers)
    try:
        stale = np.array([dx, dy])
        s.teleport([dx, dy, Z_HOVER], MAX_WIDTH)
        c0, yaw0, _ = s.cube()
        first = grasp_attempt_close_only(s, stale)
        c1, yaw1, tilt1 = s.cube()
        # re-open at the stale goal, rise to the hover height, re-aim
        s.hold(OPEN_TIME, grip=1.0, goal=np.array([dx, dy, Z_GRASP]))
        c1b, _, _ = s.cube()
        s.move(s.ee(), np.array([dx, dy, Z_HOVER]), grip=1.0)
        c2, yaw2, _ = s.cube()
        row = {"family": "stale_grasp", "split": "held_out", "fingers": fingers, "grip": s.grip_mode,
               "dx_m": rounded(dx), "dy_m": rounded(dy), "yaw_deg": yaw_deg}
        row.update(first)
        row.update({"first_disp_x_m": rounded(c1[0] - c0[0]), "first_disp_y_m": rounded(c1[1] - c0[1]),
                    "first_disp_m": rounded(np.linalg.norm(c1[:2] - c0[:2])),
                    "first_dyaw_deg": rounded(math.degrees(_wrap(yaw1 - yaw0)), 3),
                    "first_tilt_deg": rounded(math.degrees(tilt1), 3),
                    "reopen_disp_x_m": rounded(c2[0] - c0[0]), "reopen_disp_y_m": rounded(c2[1] - c0[1]),
                    "reopen_disp_m": rounded(np.linalg.norm(c2[:2] - c0[:2])),
                    "cube_z_before_reaim_m": rounded(c2[2]),
                    "reaim_x_m": rounded(c2[0]), "reaim_y_m": rounded(c2[1])})
        row.update(grasp_attempt(s, (c2[0], c2[1]), record_prefix="second_"))
        return row
    finally:
        s.close()


def grasp_attempt_close_only(s: Scene, aim_xy) -> Dict:
    hover = np.array([aim_xy[0], aim_xy[1], Z_HOVER])
    grasp = np.array([aim_xy[0], aim_xy[1], Z_GRASP])
    s.move(hover, grasp, grip=1.0)
    ee0 = s.ee()
    s.hold(CLOSE_TIME, grip=-1.0, goal=grasp)
    q1, q2 = s.finger_q()
    return {"first_ee_z_at_close_m": rounded(ee0[2]), "first_width_after_close_m": rounded(s.width()),
            "first_finger1_q_m": rounded(q1), "first_finger2_q_m": rounded(q2),
            "first_fingers_touching": len([l for l in s.contacts() if l in (9, 10)])}


# ---------------------------------------------------------------------------------------------
def mm_range(lo, hi, step):
    return [k / 1000.0 for k in range(lo, hi + 1, step)]


def depth_cases():
    """Family a's grasp-depth variant: yaw 0, grasp depths from 8 mm above the top face to 1 mm
    below it (2 mm is the main variant), at a few offsets: how little pad height holds the cube."""
    return [("grasp", (dx, dy, 0, "independent", k / 1000.0, "ramp"))
            for k in range(-8, 2) for dy in (0.0, 0.01) for dx in (0.0, 0.01, 0.02)]


def family_cases(fam: str, quick: bool = False):
    if fam == "a":
        offs = mm_range(-30, 30, 5)
        return [("grasp", (dx, dy, yaw, fingers, appr, grip))
                for fingers, appr, grip in (("independent", APPROACH, "ramp"), ("independent", 0.012, "ramp"),
                                            ("coupled", APPROACH, "ramp"), ("independent", APPROACH, "full"))
                for yaw in (0, 15, 30, 45) for dy in offs for dx in offs] + depth_cases()
    if fam == "b":
        return [("descent", (dx, dy, yaw)) for yaw in (0, 15, 30, 45)
                for dy in mm_range(-70, 70, 5) for dx in mm_range(-40, 40, 5)]
    if fam == "c":
        out = []
        for speed in (SPEED, 0.1):
            for h in (0.005, 0.020, 0.035):
                out += [("sweep", ("x", lat, h, speed)) for lat in mm_range(-70, 70, 5)]
                out += [("sweep", ("y", lat, h, speed)) for lat in mm_range(-40, 40, 5)]
        return out
    if fam == "e":
        if not EPISODES_FROM:
            raise SystemExit("family e needs --episodes-from EPISODES.csv (from ulag grid --profile oracle)")
        return episodes.cases_from(EPISODES_FROM)
    if fam == "f":
        if not CONVEYOR_FROM:
            raise SystemExit("family f needs --conveyor-from RUN[,RUN…] (ulag grid --profile oracle runs with traces)")
        return conveyor.cases_from(CONVEYOR_FROM)
    if fam == "d":
        offs = mm_range(-60, 60, 10)
        return [("stale", (dx, dy, 0.0, fingers)) for fingers in ("independent", "coupled")
                for dy in offs for dx in offs]
    raise ValueError(fam)


FUNCS = {"grasp": case_grasp, "descent": case_descent, "sweep": case_sweep, "stale": case_stale}
FILES = {"a": "grasp.csv", "b": "descent.csv", "c": "sweep.csv", "d": "stale_grasp.csv",
         "e": "shift_lag_oracle.csv", "f": "conveyor.csv"}
EPISODES_FROM = None                  # family e: a ulag episodes.csv (--episodes-from)
CONVEYOR_FROM = None                  # family f: ulag run directories with traces (--conveyor-from)


def _init_worker():
    global FINGER_TIP_BELOW_EE
    FINGER_TIP_BELOW_EE = measure_tip_below_ee()


def _run(job):
    name, args = job
    if name == "episode":
        return episodes.case_episode(*args)
    if name == "conveyor":
        return conveyor.case_conveyor(*args)
    return FUNCS[name](*args)


def main():
    global FINGER_TIP_BELOW_EE
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="assets/calibration")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--families", default="a,b,c,d")
    ap.add_argument("--limit", type=int, default=0, help="run only the first N cases of each family (testing)")
    ap.add_argument("--episodes-from", default=None,
                    help="family e: the episodes.csv of `ulag grid --profile oracle` whose episodes to replay")
    ap.add_argument("--conveyor-from", default=None,
                    help="family f: comma-separated `ulag grid --profile oracle` run directories (of any "
                         "speeds and cameras) whose traces `ulag replay RUN --limit N --trace RUN/traces` wrote")
    args = ap.parse_args()
    global EPISODES_FROM, CONVEYOR_FROM
    EPISODES_FROM = args.episodes_from
    CONVEYOR_FROM = args.conveyor_from
    FINGER_TIP_BELOW_EE = measure_tip_below_ee()
    os.makedirs(args.out, exist_ok=True)
    prov_path = os.path.join(args.out, "provenance.json")
    prov = json.load(open(prov_path)) if os.path.exists(prov_path) else {}
    import pybullet_data  # noqa: F401
    import importlib.metadata as md
    prov.update({
        "python": platform.python_version(),
        "pybullet": md.version("pybullet"),
        "panda_gym": md.version("panda-gym"),
        "numpy": np.__version__,
        "gymnasium": md.version("gymnasium"),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "jobs": args.jobs,
        "finger_tip_below_ee_m": FINGER_TIP_BELOW_EE,
    })
    prov.setdefault("families", {})
    if "f" in args.families.split(","):
        prov["conveyor_from"] = conveyor.provenance(CONVEYOR_FROM or "")
    with mp.Pool(args.jobs, initializer=_init_worker) as pool:
        for fam in args.families.split(","):
            cases = family_cases(fam)
            if args.limit:
                cases = cases[: args.limit]
            t0 = time.time()
            rows = pool.map(_run, cases, chunksize=1)
            wall = time.time() - t0
            path = os.path.join(args.out, FILES[fam])
            keys = list(rows[0].keys())
            with open(path, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=keys, lineterminator="\n")
                w.writeheader()
                w.writerows(rows)
            prov["families"][FILES[fam]] = {
                "cases": len(rows), "wall_time_s": round(wall, 1),
                "command": "python " + " ".join(sys.argv),
                "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
            print(f"family {fam}: {len(rows)} cases in {wall:.1f} s -> {path}", flush=True)
            prov["date_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            with open(prov_path, "w") as f:
                json.dump(prov, f, indent=2, sort_keys=True)
                f.write("\n")


if __name__ == "__main__":
    main()
