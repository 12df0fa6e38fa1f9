"""A scripted (non-learned) whole-body controller: the proof that the tasks are solvable and a reference row in
every results table.

It reads the privileged state (base pose, joints, goal, scene) from `env.unwrapped`, plans with the same HPF
planner and planar kinematics the env uses, and outputs the env's discrete accelerations: each step it picks, per
action dimension, the bin whose velocity increment brings the commanded velocity closest to a desired velocity.

Gap-env: straighten the arm along the tunnel axis while moving the base in front of the mouth, then drive the base
straight towards the tunnel until the end effector is on the goal, then hold.
Corridor-env: turn the base along the corridor and fold the arm, follow an HPF path for the base (planned on a grid
inflated by the footprint) to a stand-off pose beside the goal's bookcase, then reach with planar IK and hold.

The plans are in `gap.py` and `corridor.py`, the servo and probe in `servo.py`. Episodes run through
`wbc.evaluation` (one rollout loop for learned, scripted and random policies), whose command line is

    python -m wbc.evaluate policy=scripted eval_env=gap tolerances=[0.05] episodes=100 [reward=baseline]
"""

from __future__ import annotations

import gymnasium as gym

from wbc.controllers.corridor import CorridorController
from wbc.controllers.gap import GapController
from wbc.controllers.servo import ScriptedController


def make_controller(env: gym.Env) -> ScriptedController:
    kind = env.unwrapped.scene_kind
    return CorridorController(env) if kind == "corridor" else GapController(env)
