"""The panda-gym PickAndPlace scene that the calibration harness scripts (issue 10, item 1).

`Scene` is one fresh panda-gym 3.0.7 PickAndPlace scene (panda-gym's own PyBullet wrapper, Panda
robot and PickAndPlace task) in its own PyBullet DIRECT client, driven top-down through
panda-gym's `Panda.set_action` and `PyBullet.step`. The constants are the scene's and the
scripted control's, shared by the primitives (harness.py) and the Shift×Lag episodes
(episodes.py); README.md says where each panda-gym value comes from.
"""
from __future__ import annotations

import math
from typing import List, Tuple

import numpy as np

# panda-gym imports pybullet and prints its build banner; keep stdout for our own log.
import pybullet as p
from panda_gym.pybullet import PyBullet
from panda_gym.envs.robots.panda import Panda
from panda_gym.envs.tasks.pick_and_place import PickAndPlace

# ---------------------------------------------------------------------------------------------
# Constants. Values marked "panda-gym" are what panda-gym 3.0.7 sets; see README for file:line.
# ---------------------------------------------------------------------------------------------
CUBE_EDGE = 0.04                      # panda-gym PickAndPlace.object_size
CUBE_Z = CUBE_EDGE / 2                # cube centre height at rest (table top z = 0)
Z_TOP = CUBE_EDGE                     # top face of the resting cube
BASE_POS = np.array([-0.6, 0.0, 0.0])  # panda-gym PandaPickAndPlaceEnv robot base
DT_CTRL = 20 * (1.0 / 500.0)          # panda-gym: n_substeps 20 x timestep 1/500 = 0.04 s
EE_STEP_MAX = 0.05                    # panda-gym: EE displacement per step = action * 0.05
FINGER_CTRL = 0.2                     # panda-gym: finger width change = action * 0.2
MAX_WIDTH = 0.08                      # 2 x finger joint upper limit 0.04 (panda.urdf)

# The scripted control (ulag / paper Table I values; durations in s).
SPEED = 0.3                           # ulag servo: 3 mm per 10 ms tick = 0.3 m/s
SETTLE_START = 0.2                    # after teleporting to the start pose
GRIP_SPEED = 0.2                      # finger-gap command ramp (m/s): ulag gripper.speed_m_s;
                                      # also panda.urdf's finger joint velocity limit (0.2)
GRIP_MODE = "ramp"                    # "ramp" (default) or "full" (panda-gym action +-1 at once)
MOVE_SETTLE_MAX = 1.0                 # max extra time after the commanded point arrives
ARRIVE_TOL = 0.001                    # arrival: actual EE within 1 mm of the goal


def _quat_yaw(q) -> float:
    return p.getEulerFromQuaternion(q)[2]


class Scene:
    """One fresh panda-gym PickAndPlace scene in its own PyBullet DIRECT client."""

    def __init__(self, cube_xy=(0.0, 0.0), cube_yaw_deg=0.0, fingers="independent", grip_mode=None,
                 n_substeps=20):
        self.grip_mode = GRIP_MODE if grip_mode is None else grip_mode
        # One control step = n_substeps physics steps of 1/500 s (panda-gym: 20, i.e. 25 Hz;
        # the Shift×Lag episodes use 5, ulag's 100 Hz servo).
        self.dt = n_substeps * (1.0 / 500.0)
        if self.grip_mode not in ("ramp", "full"):
            raise ValueError(self.grip_mode)
        # render_mode rgb_array + renderer Tiny = p.DIRECT (panda_gym/pybullet.py)
        self.sim = PyBullet(render_mode="rgb_array", n_substeps=n_substeps, renderer="Tiny")
        self.robot = Panda(self.sim, block_gripper=False, base_position=BASE_POS, control_type="ee")
        self.task = PickAndPlace(self.sim)
        self.pc = self.sim.physics_client
        self.rid = self.sim._bodies_idx["panda"]
        self.cid = self.sim._bodies_idx["object"]
        self.robot.reset()  # neutral joints
        if fingers == "coupled":
            # Not panda-gym: the mechanical coupling of the real Franka Hand, added the way
            # PyBullet's own Panda example does it (examples/pybullet/gym/pybullet_robots/panda/
            # panda_sim_grasp.py): a gear constraint between the finger joints, ratio -1.
            c = self.pc.createConstraint(self.rid, 9, self.rid, 10, jointType=p.JOINT_GEAR,
                                         jointAxis=[1, 0, 0], parentFramePosition=[0, 0, 0],
                                         childFramePosition=[0, 0, 0])
            self.pc.changeConstraint(c, gearRatio=-1, erp=0.1, maxForce=50)
        elif fingers != "independent":
            raise ValueError(fingers)
        q = p.getQuaternionFromEuler([0.0, 0.0, math.radians(cube_yaw_deg)])
        self.sim.set_base_pose("object", np.array([cube_xy[0], cube_xy[1], CUBE_Z]), np.array(q))
        self.width_cmd = 0.0
        self.t = 0.0

    def close(self):
        self.sim.close()

    # --- state ---------------------------------------------------------------------------
    def ee(self) -> np.ndarray:
        return np.array(self.robot.get_ee_position())

    def cube(self) -> Tuple[np.ndarray, float, float]:
        """Cube centre (world, m), yaw (rad), tilt (rad: angle between its z axis and world z)."""
        pos, q = self.pc.getBasePositionAndOrientation(self.cid)
        m = np.array(self.pc.getMatrixFromQuaternion(q)).reshape(3, 3)
        tilt = math.acos(max(-1.0, min(1.0, m[2, 2])))
        return np.array(pos), _quat_yaw(q), tilt

    def finger_q(self) -> Tuple[float, float]:
        return (float(self.sim.get_joint_angle("panda", 9)), float(self.sim.get_joint_angle("panda", 10)))

    def width(self) -> float:
        return float(self.robot.get_fingers_width())

    def finger_tips(self) -> np.ndarray:
        """World positions of the two finger links' frames (left, right)."""
        return np.array([self.pc.getLinkState(self.rid, i)[0] for i in (9, 10)])

    def contacts(self) -> List[int]:
        """Robot link indices touching the cube now."""
        return sorted({c[3] for c in self.pc.getContactPoints(self.rid, self.cid)})

    # --- control -------------------------------------------------------------------------
    def teleport(self, ee_goal, width):
        """Put the arm at ee_goal (IK iterated on reset joints) with the fingers at width."""
        q = self.robot.neutral_joint_values.copy()
        q[7] = q[8] = width / 2
        self.robot.set_joint_angles(q)
        for _ in range(30):
            sol = self.robot.inverse_kinematics(link=self.robot.ee_link, position=np.asarray(ee_goal),
                                                orientation=np.array([1.0, 0.0, 0.0, 0.0]))
            q[:7] = sol[:7]
            self.robot.set_joint_angles(q)
        self.width_cmd = width
        self.hold(SETTLE_START, grip=1.0 if width > 0.04 else -1.0, goal=ee_goal)

    def step(self, ee_goal, grip: float, before_substep=None):
        """One panda-gym env step: Panda.set_action then PyBullet.step (20 substeps).

        grip +1 = open, -1 = close. panda-gym's finger rule is target width = current width +
        0.2 * action. In "full" mode the action is +-1 every step (the fingers snap at several
        m/s); in "ramp" mode a commanded width moves toward 0 / 0.08 at GRIP_SPEED and the
        action is chosen so that the target width is that command; once the command has
        arrived the action is +-1 (full force, 170 N per finger, as panda-gym saturates).
        `before_substep(k)`, if given, runs before each physics substep k (the conveyor)."""
        disp = np.clip((np.asarray(ee_goal) - self.ee()) / EE_STEP_MAX, -1.0, 1.0)
        if self.grip_mode == "full":
            a = grip
        else:
            end = MAX_WIDTH if grip > 0 else 0.0
            stepw = GRIP_SPEED * self.dt
            self.width_cmd = min(end, self.width_cmd + stepw) if grip > 0 else max(end, self.width_cmd - stepw)
            if self.width_cmd == end:
                a = grip
            else:
                a = float(np.clip((self.width_cmd - self.width()) / FINGER_CTRL, -1.0, 1.0))
        self.robot.set_action(np.concatenate([disp, [a]]))
        if before_substep is None:
            self.sim.step()
        else:
            for k in range(self.sim.n_substeps):
                before_substep(k)
                self.pc.stepSimulation()
        self.t += self.dt

    def hold(self, duration, grip, goal=None):
        goal = self.ee() if goal is None else np.asarray(goal, dtype=float)
        for _ in range(int(round(duration / self.dt))):
            self.step(goal, grip)
        return goal

    def move(self, start, goal, grip, speed=SPEED, settle_max=MOVE_SETTLE_MAX, tol=ARRIVE_TOL):
        """Move the commanded point from start to goal in a straight line at `speed`, then
        keep commanding the goal until the EE is within `tol` or `settle_max` passes."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        dist = float(np.linalg.norm(goal - start))
        n = max(1, int(math.ceil(dist / (speed * self.dt))))
        for k in range(1, n + 1):
            self.step(start + (goal - start) * (k / n), grip)
        for _ in range(int(round(settle_max / self.dt))):
            if np.linalg.norm(self.ee() - goal) <= tol:
                break
            self.step(goal, grip)
        return float(np.linalg.norm(self.ee() - goal))


def rounded(x, nd=6):
    """`x` as a float rounded to `nd` decimals: how every table value is written."""
    return round(float(x), nd)
