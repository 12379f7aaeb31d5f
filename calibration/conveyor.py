"""Family f: the conveyor episode in panda-gym's scene, driven by the goals ulag produced (issue 22, item 5).

No retargeter is ported to Python: each episode replays, tick by tick, the trace that
`ulag replay RUN --trace RUN/traces` wrote for it. Each 10 ms tick commands ulag's servo
setpoint of that tick (the trace's EE: ulag's servo steps it towards the tick's active goal by
at most Δmax, and its IK reaches it) through panda-gym's `set_action`; commanding the goal
stepped from PyBullet's own EE instead (family e's servo) leaves panda-gym's position-controlled
arm at about a third of ulag's speed, too slow for a replay locked to ulag's ticks. The arm
starts at the trace's first pose and opening (teleported, settled 0.2 s with the cube still).
The gripper is commanded closed in the phases `close`, `lift` and `place` and open in every
other, ramped at ulag's gripper speed (scene.py's "ramp" rule).

The cube rides the belt as ulag's conveyor carries it (src/sim/conveyor.rs): from ulag's own
draws (initial cube position, conveyor direction `conveyor_dir_rad`, shift direction) it is at
start + dir · min(v·t, travel), plus the shift r along the shift direction from the tick after
the trigger; the harness puts it there with the belt's velocity before every 1/500 s physics
substep, and stops doing so for good at the first substep in which any link of the robot
(hand or finger) touches it: from then on PyBullet's contact alone moves it (the hand-over).
The trigger's tick is read from the trace (where its cube first jumps by the shift); the path
is checked against the trace's cube until ulag's own first contact.

Outcome, as family e judges it: after the trace's last tick the fingers open and the cube
settles for 0.3 s; `success` when it rests within the place tolerance of the place target,
`miss` when the fingers closed to under 5 mm at the end of the `close` phase, `not_placed`
otherwise.
"""
from __future__ import annotations

import csv
import json
import math
import os
import re
import tomllib
from decimal import Decimal
from typing import Dict, List

import numpy as np

import episodes
from scene import CUBE_Z, Scene, rounded

GRIP_CLOSED = ("close", "lift", "place")   # the phases in which ulag commands the gripper closed
PATH_TOL = 1e-6                            # trace cube vs the analytic belt path (m)


class Belt:
    """ulag's conveyor path of one episode (world frame, m, s)."""

    def __init__(self, row: Dict, travel_m: float, trigger_tick, dt: float):
        self.x0 = np.array([float(row["cube_x0_m"]), float(row["cube_y0_m"])])
        self.v = float(row["speed_cm_s"]) / 100.0
        self.travel = travel_m
        a = float(row["conveyor_dir_rad"] or 0.0)
        self.dir = np.array([math.cos(a), math.sin(a)])
        s, b = float(row["shift_cm"]) / 100.0, float(row["shift_dir_rad"])
        self.shift = s * np.array([math.cos(b), math.sin(b)])
        self.trigger, self.dt = trigger_tick, dt
        self.on = True

    def at(self, t_s: float) -> np.ndarray:
        """The cube centre's xy at t_s (s since the episode's start)."""
        d = min(self.v * max(t_s, 0.0), self.travel)
        shifted = self.trigger is not None and t_s >= (self.trigger + 1 - 1e-6) * self.dt
        return self.x0 + self.dir * d + (self.shift if shifted else 0.0)

    def velocity(self, t_s: float) -> np.ndarray:
        return self.dir * self.v if self.v * t_s < self.travel else np.zeros(2)


def trigger_tick(trace: List[Dict], shift_m: float):
    """The trigger's tick: a trace row holds the state after its tick, so the row of tick k
    shows the cube of t = (k + 1)·Δt, which the shift moves from the tick after the trigger's on:
    the first row whose cube jumps by about the shift (before any contact) is the trigger's."""
    if shift_m <= 0.0:
        return None
    for a, b in zip(trace, trace[1:]):
        if a["contact"] != "none":
            break
        if math.hypot(float(b["cube_x"]) - float(a["cube_x"]), float(b["cube_y"]) - float(a["cube_y"])) > shift_m / 2:
            return int(b["tick"])
    return None


def check_path(trace: List[Dict], belt: Belt, name: str):
    """The trace's cube against the analytic path until ulag's first contact."""
    for r in trace:
        if r["contact"] != "none":
            return
        c = belt.at((int(r["tick"]) + 1) * belt.dt)
        if math.hypot(float(r["cube_x"]) - c[0], float(r["cube_y"]) - c[1]) > PATH_TOL:
            raise SystemExit(f"{name}: tick {r['tick']}: the trace's cube is not on the belt path "
                             f"({r['cube_x']}, {r['cube_y']}) vs ({c[0]:.6f}, {c[1]:.6f})")


class ConveyorEpisode:
    """One replayed episode over a panda-gym scene."""

    def __init__(self, trace: List[Dict], belt: Belt):
        self.trace, self.belt = trace, belt
        self.s = Scene(cube_xy=tuple(belt.at(0.0)), n_substeps=episodes.N_SUBSTEPS)
        first = trace[0]
        self.s.teleport([float(first["ee_x"]), float(first["ee_y"]), float(first["ee_z"])],
                        float(first["gripper_width_m"]))
        self.contact_tick = None
        self.closed_w = None

    def place_cube(self, t_s: float):
        xy, v = self.belt.at(t_s), self.belt.velocity(t_s)
        self.s.pc.resetBasePositionAndOrientation(self.s.cid, [xy[0], xy[1], CUBE_Z], [0, 0, 0, 1])
        self.s.pc.resetBaseVelocity(self.s.cid, [v[0], v[1], 0.0], [0, 0, 0])

    def substep(self, tick: int, k: int):
        """Before physics substep k of `tick`: the belt, until the first robot contact."""
        if not self.belt.on:
            return
        if self.s.pc.getContactPoints(self.s.rid, self.s.cid):
            self.belt.on, self.contact_tick = False, tick
            return
        self.place_cube((tick + k / episodes.N_SUBSTEPS) * self.belt.dt)

    def tick(self, r: Dict):
        tick = int(r["tick"])
        setpoint = np.array([float(r["ee_x"]), float(r["ee_y"]), float(r["ee_z"])])
        grip = -1.0 if r["phase"] in GRIP_CLOSED else 1.0
        self.s.step(setpoint, grip=grip, before_substep=lambda k: self.substep(tick, k))

    def run(self) -> Dict:
        try:
            prev = None
            for r in self.trace:
                if prev == "close" and r["phase"] != "close":
                    self.closed_w = self.s.width()
                self.tick(r)
                prev = r["phase"]
            self.s.hold(episodes.RELEASE_SETTLE, grip=1.0)
            c, _, _ = self.s.cube()
            err = math.hypot(c[0] - episodes.PLACE[0], c[1] - episodes.PLACE[1])
            if err <= episodes.PLACE_TOL and c[2] < CUBE_Z + 0.005:
                outcome = "success"
            elif self.closed_w is not None and self.closed_w < episodes.HELD_MIN_W:
                outcome = "miss"
            else:
                outcome = "not_placed"
            return {"success": int(outcome == "success"), "outcome": outcome,
                    "pybullet_contact_tick": "" if self.contact_tick is None else self.contact_tick,
                    "final_x_m": rounded(c[0]), "final_y_m": rounded(c[1])}
        finally:
            self.s.close()


def read_trace(path: str) -> List[Dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def case_conveyor(row: Dict, trace_path: str, cfg: Dict):
    episodes.configure(cfg)
    trace = read_trace(trace_path)
    travel = cfg["motion"]["travel_m"]
    belt = Belt(row, travel, trigger_tick(trace, float(row["shift_cm"]) / 100.0), episodes.DT)
    check_path(trace, belt, trace_path)
    out = {"family": "conveyor", "split": "held_out", "mode": row["mode"], "shift_cm": float(row["shift_cm"]),
           "speed_cm_s": float(row["speed_cm_s"]), "travel_m": travel, "seed": int(row["seed"]),
           "period_ms": float(row["period_ms"]), "latency": row["latency"], "updates": row["updates"],
           "drop_prob": float(row["drop_prob"]), "hold_prob": float(row["hold_prob"]),
           "cube_x0_m": float(row["cube_x0_m"]), "cube_y0_m": float(row["cube_y0_m"]),
           "shift_dir_rad": float(row["shift_dir_rad"]), "conveyor_dir_rad": float(row["conveyor_dir_rad"] or 0.0),
           "ulag_success": int(row["success"] == "true"), "ulag_outcome": row["outcome"],
           "ulag_contact": int(any(r["contact"] != "none" for r in trace))}
    out.update(ConveyorEpisode(trace, belt).run())
    return out


def _number(v) -> str:
    """A number as ulag writes it in names (Rust's `f64` display): 5.0 -> "5", 33.3 -> "33.3",
    1e-07 -> "0.0000001"."""
    v = float(v)
    if v == int(v) and abs(v) < 1e15:
        return str(int(v))
    text = repr(v)
    return format(Decimal(text), "f") if "e" in text else text


def entry_name(row: Dict) -> str:
    """The name `ulag replay` gives an episode's entries (src/experiment/replay/mod.rs,
    `entry_name`): `MODE_SHIFTcm_LAGms_seedK`, `_beltVcm-s` on a moving belt, then the camera
    of a stream, every character but letters, digits and `._+-` written as `-`."""
    name = (f"{row['mode']}_{_number(row['shift_cm'])}cm_{_number(row['lag_ms'])}ms"
            f"_seed{row['seed']}")
    if float(row["speed_cm_s"] or 0.0) != 0.0:
        name += f"_belt{_number(row['speed_cm_s'])}cm-s"
    if row["latency"]:
        name += (f"_{_number(row['period_ms'])}ms-period_{row['latency']}ms_{row['updates']}"
                 f"_drop{_number(row['drop_prob'])}_hold{_number(row['hold_prob'])}")
    return re.sub(r"[^A-Za-z0-9._+-]", "-", name)


def _travel_m(run: str, info: Dict, cfg: Dict) -> float:
    """The belt's travel of a run (m): its grid's (`--preset conveyor` sets 0.06 m, whatever
    the config says), else its config's `motion.travel_m`."""
    travel = info.get("grid", {}).get("travel_m")
    if travel is None:
        travel = cfg["motion"]["travel_m"]
    return float(travel)


def cases_from(run_dirs: str, modes=("nearest", "uar-pf-cv")):
    """The (row, trace, config) of every episode of `modes` in each ulag run directory
    (comma-separated; of any speeds and cameras, with the traces of its episodes in
    RUN/traces, as `ulag replay RUN --limit N --trace RUN/traces` names them)."""
    out = []
    for run in run_dirs.split(","):
        with open(os.path.join(run, "run.json")) as f:
            info = json.load(f)
        cfg = tomllib.loads(info["config_toml"])
        if not cfg["perception"]["oracle"]:
            raise SystemExit(f"{run}: not an oracle run (run it with `ulag grid --profile oracle`)")
        cfg["motion"]["travel_m"] = _travel_m(run, info, cfg)
        tdir = os.path.join(run, "traces")
        if not os.path.isdir(tdir):
            raise SystemExit(f"{run}: no traces/ (write them with `ulag replay {run} --limit N --trace {tdir}`)")
        with open(os.path.join(run, "episodes.csv")) as f:
            rows = [r for r in csv.DictReader(f) if r["mode"] in modes]
        for r in rows:
            trace = os.path.join(tdir, entry_name(r) + ".csv")
            if not os.path.isfile(trace):
                raise SystemExit(f"{run}: no trace {trace} (replay all its episodes: --limit N)")
            out.append(("conveyor", (r, trace, cfg)))
    return out


def provenance(run_dirs: str) -> List[Dict]:
    """What the harness read of each ulag run (comma-separated directories): its directory,
    the ulag that ran it (crate version and git revision), its backend and its grid."""
    out = []
    for run in filter(None, run_dirs.split(",")):
        with open(os.path.join(run, "run.json")) as f:
            info = json.load(f)
        out.append({"run": run, "ulag": f"{info['crate_version']} ({info['git_revision']})",
                    "backend": info["backend"], "grid": info["grid"]})
    return out
