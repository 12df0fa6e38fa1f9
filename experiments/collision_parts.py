"""Which part of the robot ends Corridor-env episodes in a collision, and on what, for a uniform random policy, the
scripted controller or a run's policy: base or arm link, and the kind of scene box it touched (wall, obstacle,
bookcase), per episode (the first contact of the colliding step).

    python experiments/collision_parts.py [--policy random|scripted] [--spawn-range 8.0] [--episodes 40]
    python experiments/collision_parts.py --run <run_dir> [--checkpoint <file.pt>] [--spawn-range 1.0]

Prints one JSON line: endings, the colliding part and box-kind counts, the median length and the median base-goal
distance at the collision.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from omegaconf import OmegaConf

import wbc  # noqa: F401  (registers the ids)
from wbc.evaluation import _load_policy, eval_env_cfg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", choices=("random", "scripted", "sampled", "greedy"), default="random")
    ap.add_argument("--run", type=Path, help="a training run (its env and reward; implies --policy sampled)")
    ap.add_argument("--checkpoint", type=Path, help="default: <run>/checkpoints/latest.pt")
    ap.add_argument("--spawn-range", type=float, default=8.0, help="scene.spawn_range_x_m (the paper's 8 m)")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000)
    args = ap.parse_args()
    logits = None
    if args.run is not None:
        cfg = OmegaConf.to_container(OmegaConf.load(args.run / ".hydra" / "config.yaml"), resolve=True)
        env_cfg = eval_env_cfg(cfg["env"], cfg["reward"]).with_param("scene.spawn_range_x_m", args.spawn_range)
        env = gym.make(cfg["env"]["id"], cfg=env_cfg)
        ck = args.checkpoint or args.run / "checkpoints" / "latest.pt"
        logits = _load_policy(str(ck), env.unwrapped).logits
        args.policy = "greedy" if args.policy == "greedy" else "sampled"
        torch.manual_seed(args.seed)
    else:
        env = gym.make("wbc/Corridor-v0", prob_proceed=0.0, scene_params={"spawn_range_x_m": args.spawn_range})
    u = env.unwrapped
    env.action_space.seed(args.seed)  # the random policy's draws repeat
    endings, parts, kinds, lengths, dists = (collections.Counter(), collections.Counter(), collections.Counter(),
                                             [], [])
    for k in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + k)
        ctrl = None
        if args.policy == "scripted":
            from wbc.controllers.scripted import make_controller

            ctrl = make_controller(env)
            ctrl.reset()
        for t in range(u.max_steps):
            if logits is not None:
                with torch.no_grad():
                    lg = logits(torch.from_numpy(np.asarray(obs, dtype=np.float32))[None])[0]
                a = (lg.argmax(-1) if args.policy == "greedy" else torch.distributions.Categorical(logits=lg).sample())
                a = a.numpy()
            else:
                a = ctrl.act(obs) if ctrl is not None else env.action_space.sample()
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        endings[info["termination"]] += 1
        lengths.append(t + 1)
        if info["termination"] == "collision":
            contacts = u.robot.collisions()
            if contacts:
                body, link, other, other_link = contacts[0]
                parts["base" if body == u.robot.base_body else f"arm link {link}"] += 1
                k = u.world.scene_box_index(other, other_link)
                kinds[u.scene.boxes[k].kind if k is not None else "other"] += 1
                x, y, _ = u.robot.pose
                dists.append(float(np.hypot(u.scene.goal[0] - x, u.scene.goal[1] - y)))
        if ctrl is not None:
            ctrl.close()
    env.close()
    print(json.dumps({"policy": args.policy, "spawn_range_m": args.spawn_range, "episodes": args.episodes,
                      "endings": dict(endings), "collision_parts": dict(parts), "collision_boxes": dict(kinds),
                      "median_collision_base_goal_m": float(np.median(dists)) if dists else None,
                      "median_length_steps": float(np.median(lengths))}))


if __name__ == "__main__":
    main()
