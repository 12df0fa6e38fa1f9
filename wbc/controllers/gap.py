"""Gap-env plan: straighten the arm along the tunnel axis while moving the base in front of the mouth, then drive
the base straight towards the tunnel until the end effector is on the goal, then hold."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from wbc.controllers.servo import _HALF_LEN, ServoGains, ScriptedController, Waypoint

class GapController(ScriptedController):
    """Base to the tunnel mouth with the arm nearly straight along the tunnel, then insert the arm.

    At reset it searches the final configuration: for a grid of (q1, q4) near the straight arm, the base pose that
    puts the EE on the goal (or as deep as the base's front edge at the mouth allows), kept if the probe finds it
    collision-free; the one with the largest clearance among those within 40 % of the tolerance wins.
    """

    def __init__(self, env: gym.Env, standoff_m: float = 0.015, stage_back_m: float = 0.35,
                 gains: ServoGains | None = None) -> None:
        super().__init__(env, gains)
        self.standoff_m = standoff_m
        self.stage_back_m = stage_back_m

    def make_plan(self) -> list[Waypoint]:
        env, rp = self.env, self.robot.p
        scene = env.scene
        mouth = max(b.hi[1] for b in scene.boxes if b.kind == "block")
        gx, gy = scene.goal[:2]
        yaw = -math.pi / 2
        y_min = mouth + self.standoff_m + _HALF_LEN  # base centre with its front edge just off the mouth
        q4_hi = rp.joint_upper_rad[1] - rp.clamp_eps_rad - 0.005
        best, best_key = None, None
        for q4 in q4_hi - np.array([0.0, 0.04, 0.08, 0.12, 0.16, 0.2, 0.25]):
            for q1 in np.arange(-0.3, 0.301, 0.02):
                q = np.array([q1, q4])
                off = self.base_offset_of_ee(q, yaw)
                base = np.array([gx - off[0], max(gy - off[1], y_min), yaw])
                ee = base[:2] + off
                d = math.hypot(ee[0] - gx, ee[1] - gy)
                ok = d <= 0.4 * env.tolerance_m
                if best_key is not None and best_key[0] and not ok:
                    continue
                clear = self.probe.clearance(base, q)
                key = (ok, clear if ok else -d) if clear > 0 else (False, -10 - d)
                if best_key is None or key > best_key:
                    best, best_key = (base, q), key
        base, q = best
        # stage with the EE outside the mouth, then drive straight in
        ee_y = base[1] + self.base_offset_of_ee(q, yaw)[1]
        stage = base[:2] + np.array([0.0, max(self.stage_back_m, mouth + 0.1 - ee_y)])
        return [Waypoint(stage, yaw, q), Waypoint(base[:2], yaw, q, v_max=0.05)]
