"""Corridor-env plan: turn the base along the corridor and fold the arm, follow an HPF path for the base (planned on
a grid inflated by the footprint) to a stand-off pose beside the goal's bookcase, then reach with planar IK, hold."""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np

from wbc.controllers.servo import (_HALF_LEN, _HALF_WID, FOLD_RACK_CLEARANCE_M, ServoGains, ScriptedController,
                                   Waypoint, _wrap)
from wbc.planning.hpf import HPFPlanner
from wbc.sim.robot import ARM_MOUNT_M
from wbc.sim.scenes import KALLAX_DEPTH_M

class CorridorController(ScriptedController):
    """Fold the arm, turn along the corridor, follow an HPF path for the base (planned on a grid inflated by the
    footprint) to a stand-off beside the goal's bookcase, swing the folded arm round, then unfold it onto the goal
    with planar IK. Every arm motion and the final pose are checked in the probe first."""

    def __init__(self, env: gym.Env, clearance_m: float = 0.04, standoff_m: float = 0.12,
                 gains: ServoGains | None = None) -> None:
        super().__init__(env, gains)
        self.clearance_m = clearance_m
        self.standoff_m = standoff_m
        self.planner = HPFPlanner(cells_per_m=16.0, crop=False)
        self.q_fold = self._fold_pose()

    def _fold_pose(self) -> np.ndarray:
        """Folded arm that stays within the chassis width, sticks out least ahead and keeps off the camera rack
        (searched once in the probe with no scene). Sets `arm_ahead_m`, the overhang past the chassis front."""
        best, best_x = None, math.inf
        pr = self.probe.robot
        for q4 in np.arange(pr.lower[1] + 0.05, pr.lower[1] + 0.6, 0.05):
            for q1 in np.arange(-1.6, 1.6, 0.05):
                pr.reset(0.0, 0.0, 0.0, q1, q4)
                if pr.collisions() or pr.rack_clearance(0.1) < FOLD_RACK_CLEARANCE_M:
                    continue
                x0, x1, y0, y1 = pr.arm_extent()
                if max(-y0, y1) < _HALF_WID - 0.03 and x1 < best_x:
                    best, best_x = np.array([q1, q4]), x1
        self.arm_ahead_m = max(0.0, best_x - _HALF_LEN)
        return best

    def _reach(self, base: np.ndarray) -> np.ndarray | None:
        """Planar IK: joints that put the EE on the goal from base pose (x, y, yaw), the straighter solution."""
        r = self.robot
        gx, gy = self.env.scene.goal[:2]
        c, s = math.cos(base[2]), math.sin(base[2])
        j1 = base[:2] + np.array([c * ARM_MOUNT_M[0], s * ARM_MOUNT_M[0]])
        d = np.array([gx, gy]) - j1
        l1, l2 = float(np.linalg.norm(r.u1)), float(np.linalg.norm(r.u2))
        dist = float(np.linalg.norm(d))
        if not abs(l1 - l2) < dist < l1 + l2:
            return None
        inner = math.acos(np.clip((l1 ** 2 + l2 ** 2 - dist ** 2) / (2 * l1 * l2), -1.0, 1.0))
        alpha = math.acos(np.clip((l1 ** 2 + dist ** 2 - l2 ** 2) / (2 * l1 * dist), -1.0, 1.0))
        a1, a2 = math.atan2(r.u1[1], r.u1[0]), math.atan2(r.u2[1], r.u2[0])
        best = None
        for sign in (1.0, -1.0):
            t1 = math.atan2(d[1], d[0]) - sign * alpha  # direction of the upper-arm vector
            q = np.array([_wrap(t1 - a1 - base[2]), _wrap((sign * (math.pi - inner) + a1 - a2) / r.q4_sign)])
            if (r.lower[0] < q[0] < r.upper[0] and r.lower[1] + 0.02 < q[1] < r.upper[1] - 0.02
                    and (best is None or q[1] > best[1])):
                best = q
        return best

    def make_plan(self) -> list[Waypoint]:
        env, r = self.env, self.robot
        scene = env.scene
        gx, gy = scene.goal[:2]
        start = r.pose.copy()
        y_stand = KALLAX_DEPTH_M + _HALF_WID + self.standoff_m
        # 1. final pose: heading along the corridor, base x near the goal, IK reach clear in the probe
        best, best_key = None, None
        for yaw, dx, dy in itertools.product((0.0, math.pi), np.arange(-0.6, 0.61, 0.05), (0.0, 0.08, -0.04)):
                base = np.array([gx - math.cos(yaw) * ARM_MOUNT_M[0] + dx, y_stand + dy, yaw])
                q = self._reach(base)
                if q is None:
                    continue
                swing = np.array([q[0], self.q_fold[1]])
                clear = self.probe.clearance(base, q, 0.1)
                if clear <= 0.01 or not (self.segment_clear(base, self.q_fold, base, swing)
                                         and self.segment_clear(base, swing, base, q)):
                    continue
                key = (round(clear, 2), -abs(dx))
                if best_key is None or key > best_key:
                    best, best_key = (base, q, swing), key
        if best is None:  # nothing verified: aim at the bookcase anyway
            base = np.array([gx - ARM_MOUNT_M[0], y_stand, 0.0])
            best = (base, self._reach(base) if self._reach(base) is not None else self.q_fold, self.q_fold)
        base, q_reach, q_swing = best
        yaw = float(base[2])
        plan = self._fold_and_turn(start, yaw)
        # 2. base path on the footprint-inflated grid (yaw fixed along the corridor)
        x0, x1, y0, y1 = scene.grid_bounds
        # a box blocks the base centre within half a footprint of it, plus the folded arm's overhang on the side
        # the base faces
        ahead = _HALF_LEN + self.arm_ahead_m + self.clearance_m
        behind, hy = _HALF_LEN + self.clearance_m, _HALF_WID + self.clearance_m
        hx_lo, hx_hi = (ahead, behind) if math.cos(yaw) > 0 else (behind, ahead)
        boxes = [(b.lo[0] - hx_lo, b.lo[1] - hy, b.hi[0] + hx_hi, b.hi[1] + hy) for b in scene.boxes]
        walls = [(x0 - 1, y0 - 1, x1 + 1, y0 + hy), (x0 - 1, y1 - hy, x1 + 1, y1 + 1)]
        path = self.planner.plan((x0, x1, y0, y1), boxes + walls, tuple(start[:2]), tuple(base[:2]))
        for v in path.vertices[1:-1]:
            plan.append(Waypoint(np.array(v), yaw, self.q_fold, tol=0.12))
        plan.append(Waypoint(base[:2], yaw, self.q_fold, tol=0.01))
        # 3. swing the folded arm round, then unfold onto the goal
        plan.append(Waypoint(base[:2], yaw, q_swing, tol=0.02))
        plan.append(Waypoint(base[:2], yaw, q_reach))
        return plan

    def _fold_and_turn(self, start: np.ndarray, yaw: float) -> list[Waypoint]:
        """Fold the arm from its random start along a probe-checked joint path, then turn the base to `yaw`
        in whichever direction the probe finds clear."""
        q0 = self.robot.q.copy()
        qf = self.q_fold
        options = [[qf], [np.array([q0[0], qf[1]]), qf], [np.array([qf[0], q0[1]]), qf],
                   [np.array([q0[0], -1.0]), np.array([qf[0], -1.0]), qf]]
        chosen = options[0]
        for via in options:
            pts = [q0] + via
            if all(self.segment_clear(start, a, start, b) for a, b in zip(pts[:-1], pts[1:])):
                chosen = via
                break
        plan = [Waypoint(None, float(start[2]), q, tol=0.02) for q in chosen]
        turn = _wrap(yaw - start[2])
        for direction in (turn, turn - math.copysign(2 * math.pi, turn) if turn else 0.0):
            steps = max(1, int(abs(direction) / (math.pi / 4)) + 1)
            yaws = [start[2] + direction * (k + 1) / steps for k in range(steps)]
            poses = [np.array([start[0], start[1], y]) for y in [start[2]] + yaws]
            if all(self.segment_clear(a, qf, b, qf, n=6) for a, b in zip(poses[:-1], poses[1:])):
                plan += [Waypoint(None, float(_wrap(y)), qf, tol=0.05) for y in yaws]
                return plan
        plan.append(Waypoint(None, yaw, qf, tol=0.05))
        return plan
