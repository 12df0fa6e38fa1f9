"""Which part of the robot ends Corridor-env episodes in a collision, for a uniform random policy or the scripted
controller: base or arm link, per episode (the first contact of the colliding step).

    python experiments/collision_parts.py [--policy random|scripted] [--spawn-range 8.0] [--episodes 40]

Prints one JSON line: endings and the colliding part counts.
"""

from __future__ import annotations

import argparse
import collections
import json

import gymnasium as gym
import numpy as np

import wbc  # noqa: F401  (registers the ids)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", choices=("random", "scripted"), default="random")
    ap.add_argument("--spawn-range", type=float, default=8.0, help="scene.spawn_range_x_m (the paper's 8 m)")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000)
    args = ap.parse_args()
    env = gym.make("wbc/Corridor-v0", prob_proceed=0.0, scene_params={"spawn_range_x_m": args.spawn_range})
    u = env.unwrapped
    env.action_space.seed(args.seed)  # the random policy's draws repeat
    endings, parts, lengths = collections.Counter(), collections.Counter(), []
    for k in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + k)
        ctrl = None
        if args.policy == "scripted":
            from wbc.controllers.scripted import make_controller

            ctrl = make_controller(env)
            ctrl.reset()
        for t in range(u.max_steps):
            a = ctrl.act(obs) if ctrl is not None else env.action_space.sample()
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        endings[info["termination"]] += 1
        lengths.append(t + 1)
        if info["termination"] == "collision":
            contacts = u.robot.collisions()
            if contacts:
                body, link = contacts[0][0], contacts[0][1]
                parts["base" if body == u.robot.base_body else f"arm link {link}"] += 1
        if ctrl is not None:
            ctrl.close()
    env.close()
    print(json.dumps({"policy": args.policy, "spawn_range_m": args.spawn_range, "episodes": args.episodes,
                      "endings": dict(endings), "collision_parts": dict(parts),
                      "median_length_steps": float(np.median(lengths))}))


if __name__ == "__main__":
    main()
