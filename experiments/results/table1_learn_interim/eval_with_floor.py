"""table1_learn/clamp-s0's latest checkpoint in its own env and reward with `self_collision_floor` switched on at
evaluation only: 60 episodes at 0.5 m on the standard evaluation layouts (seeds 100000+), sampled and greedy, with
the same per-worker torch seed as `wbc.evaluate workers=1`, so the pair with clamp-s0-6.67M-eval-corridor.json
differs only by the floor.

    python experiments/results/table1_learn_interim/eval_with_floor.py
"""
import json, collections, torch, dataclasses
from wbc.evaluation import rollouts, eval_env_cfg, summarise
ck = "experiments/results/table1_learn/clamp-s0/checkpoints/latest.pt"
state = torch.load(ck, map_location="cpu", weights_only=True)
rew = dict(state["config"]["reward"]); rew["self_collision_floor"] = True
cfg = eval_env_cfg(state["config"]["env"], rew)
assert cfg.robot.self_collision_floor
out = {}
for mode in ("sampled", "greedy"):
    eps = rollouts(state["config"]["env"]["id"], cfg, 0.5, list(range(100000, 100060)), mode, ck, workers=1)
    s = summarise(eps)
    out[mode] = s
    print(mode, s["success_rate"], s["terminations"], s["collisions_by_part"], s["collisions_by_obstacle"], flush=True)
json.dump({"checkpoint": ck, "frames": int(state["frames"]), "tolerance_m": 0.5, "episodes": 60, "seed": 100000,
           "note": "the run's env and reward with reward.self_collision_floor=true added at evaluation only",
           "results": out}, open("experiments/results/table1_learn_interim/clamp-s0-6.67M-eval-corridor-floor.json", "w"), indent=1)
