"""The scripted controller's machinery: a private probe world, waypoints, and the servo that turns desired
velocities into the env's discrete accelerations (each step, per action dimension, the bin whose velocity increment
brings the commanded velocity closest to the desired one). The plans live in `gap.py` and `corridor.py`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from wbc.sim.robot import CHASSIS_SIZE_M, Robot
from wbc.sim.world import World

_HALF_LEN = CHASSIS_SIZE_M[0] / 2
_HALF_WID = CHASSIS_SIZE_M[1] / 2
FOLD_RACK_CLEARANCE_M = 0.05


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _approach_speed(err: float, v_max: float, acc: float, gain: float) -> float:
    """Velocity towards a set point: proportional near it, bounded by v_max and by a braking profile."""
    brake = math.sqrt(2.0 * acc * abs(err))
    return math.copysign(min(v_max, gain * abs(err), brake), err)


@dataclass
class ServoGains:
    base_gain: float = 1.5
    yaw_gain: float = 1.5
    joint_gain: float = 2.0
    acc_fraction: float = 0.6  # of the acceleration limit, for the braking profile


class Probe:
    """A private copy of the robot in its own PyBullet world: the controller's model for checking a configuration
    before commanding it (the env's own world is never touched)."""

    def __init__(self, robot_params) -> None:
        self.world = World()
        self.robot = Robot(self.world, robot_params)
        self._boxes = None

    def set_scene(self, boxes) -> None:
        if boxes != self._boxes:
            self.world.set_boxes(boxes)
            self._boxes = boxes

    def clearance(self, pose: np.ndarray, q: np.ndarray, max_dist_m: float = 0.1) -> float:
        self.robot.reset(pose[0], pose[1], pose[2], q[0], q[1])
        if self.robot.collisions():
            return -1.0
        return self.world.clearance((self.robot.base_body, self.robot.arm_body), max_dist_m)

    def close(self) -> None:
        self.world.close()


@dataclass
class Waypoint:
    """A set point for the servo: base position (None = stay), heading, joints; reached within `tol`."""

    base_xy: np.ndarray | None
    yaw: float
    q: np.ndarray
    tol: float = 0.004
    v_max: float | None = None


class ScriptedController:
    """Executes a list of waypoints planned at reset; turns desired velocities into action bins."""

    def __init__(self, env: gym.Env, gains: ServoGains | None = None) -> None:
        self.env = env.unwrapped
        self.robot = self.env.robot
        self.probe = Probe(self.robot.p)
        self.g = gains or ServoGains()
        rp = self.robot.p
        self.lim_v, self.lim_w, self.lim_qd = rp.base_speed_max_mps, rp.base_yaw_rate_max_radps, rp.joint_speed_max_radps
        self.acc = np.array(list(rp.base_acc_max) + [rp.joint_acc_max_radps2] * 2)
        self.bins = np.linspace(-1.0, 1.0, rp.n_bins)
        self.dt = rp.dt_s
        self.plan: list[Waypoint] = []
        self.k = 0

    def reset(self) -> None:
        self.probe.set_scene(self.env.scene.boxes)
        self.plan = self.make_plan()
        self.k = 0

    def make_plan(self) -> list[Waypoint]:  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        self.probe.close()

    # ------------------------------------------------------------------ primitives
    def _bins_for(self, v_base_world: np.ndarray, w: float, qd: np.ndarray) -> np.ndarray:
        yaw = self.robot.pose[2]
        c, s = math.cos(yaw), math.sin(yaw)
        vb = np.array([c * v_base_world[0] + s * v_base_world[1], -s * v_base_world[0] + c * v_base_world[1], w])
        speed = math.hypot(vb[0], vb[1])
        if speed > self.lim_v:
            vb[:2] *= self.lim_v / speed
        desired = np.concatenate([vb, qd])
        current = np.concatenate([self.robot.base_vel, self.robot.q_vel_cmd])
        step = self.acc * self.dt
        # per dimension, the bin whose increment brings the commanded velocity closest to the desired one
        k = np.argmin(np.abs((desired - current)[:, None] - self.bins[None, :] * step[:, None]), axis=1)
        return k.astype(np.int64)

    def servo(self, wp: Waypoint) -> np.ndarray:
        g, a = self.g, self.acc * self.g.acc_fraction
        v = np.zeros(2)
        if wp.base_xy is not None:
            e = wp.base_xy - self.robot.pose[:2]
            dist = float(np.linalg.norm(e))
            if dist > 1e-9:
                v = e / dist * _approach_speed(dist, wp.v_max or self.lim_v, a[0], g.base_gain)
        w = _approach_speed(_wrap(wp.yaw - self.robot.pose[2]), self.lim_w, a[2], g.yaw_gain)
        # both joints arrive together, so the arm follows the straight joint-space segment the probe checked
        e = wp.q - self.robot.q
        big = float(np.max(np.abs(e)))
        qd = e / big * _approach_speed(big, self.lim_qd, a[3], g.joint_gain) if big > 1e-9 else np.zeros(2)
        return self._bins_for(v, w, qd)

    def reached(self, wp: Waypoint) -> bool:
        r = self.robot
        ok = abs(_wrap(r.pose[2] - wp.yaw)) < wp.tol and float(np.max(np.abs(r.q - wp.q))) < wp.tol
        return ok and (wp.base_xy is None or float(np.linalg.norm(r.pose[:2] - wp.base_xy)) < wp.tol)

    def act(self, obs: np.ndarray) -> np.ndarray:
        while self.k < len(self.plan) - 1 and self.reached(self.plan[self.k]):
            self.k += 1
        return self.servo(self.plan[self.k])

    def base_offset_of_ee(self, q: np.ndarray, yaw: float) -> np.ndarray:
        """EE position relative to the base centre for joints q and base heading yaw."""
        return self.robot.ee_pose(q=q, pose=np.array([0.0, 0.0, yaw]))[:2]

    def segment_clear(self, pose_a: np.ndarray, q_a: np.ndarray, pose_b: np.ndarray, q_b: np.ndarray,
                      n: int = 12, margin: float = 0.0) -> bool:
        """Whether the straight joint/pose interpolation from a to b is collision-free in the probe (at least
        `n` checks, and one per 0.02 rad of the largest joint or heading change)."""
        span = max(float(np.max(np.abs(q_b - q_a))), abs(_wrap(pose_b[2] - pose_a[2])))
        for t in np.linspace(0.0, 1.0, max(n, int(span / 0.02) + 2)):
            pose = pose_a + t * np.array([pose_b[0] - pose_a[0], pose_b[1] - pose_a[1], _wrap(pose_b[2] - pose_a[2])])
            if self.probe.clearance(pose, q_a + t * (q_b - q_a), max_dist_m=max(margin, 1e-3)) <= margin:
                return False
        return True
