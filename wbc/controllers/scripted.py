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
`wbc.evaluation` (one rollout loop for learned, scripted and random policies); this module's CLI is a front end:

    python -m wbc.controllers.scripted --env wbc/Gap-v0 --episodes 100 --tolerance 0.05 --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium as gym

from wbc.controllers.corridor import CorridorController
from wbc.controllers.gap import GapController
from wbc.controllers.servo import ScriptedController


def make_controller(env: gym.Env) -> ScriptedController:
    kind = env.unwrapped.scene_kind
    return CorridorController(env) if kind == "corridor" else GapController(env)


def run_episodes(env_id: str, episodes: int, tolerance_m: float, seed: int, reward: str = "clamp",
                 env_kwargs: dict | None = None, workers: int = 1) -> dict:
    """Roll out the scripted controller through wbc.evaluation; returns success rate, terminations and timings."""
    from wbc.evaluation import evaluate

    t0 = time.perf_counter()
    summary = evaluate(env_id, {"reward": reward, "prob_proceed": 0.0, **(env_kwargs or {})}, [tolerance_m],
                       episodes, seed, ["scripted"], checkpoint=None, workers=workers)["scripted"][f"{tolerance_m:g}"]
    return {"env": env_id, "reward": reward, "tolerance_m": tolerance_m, "seed": seed, **summary,
            "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="wbc/Gap-v0")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--tolerance", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reward", default="clamp")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes {args.episodes} must be >= 1")
    if not args.tolerance > 0:
        ap.error(f"--tolerance {args.tolerance} must be positive")
    import wbc  # noqa: F401  (registers the ids)

    try:
        result = run_episodes(args.env, args.episodes, args.tolerance, args.seed, args.reward)
    except (ValueError, gym.error.Error) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
