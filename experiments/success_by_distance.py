"""Corridor-env success against the spawn distance: a run's policy (or the scripted controller) evaluated with the
spawn drawn within `scene.spawn_range_x_m` of the goal for several ranges (the paper's spawn: 8 m), fresh episodes,
fixed seeds, one tolerance. Shows where along the corridor a policy fails.

    python experiments/success_by_distance.py --run <run_dir> [--checkpoint latest] [--ranges 1 2 4 8]
    python experiments/success_by_distance.py --policy scripted

Prints one JSON line per range (success, endings, mean start distance) and, with --out, writes them all as JSON.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

from omegaconf import OmegaConf

from wbc.confio import load_option
from wbc.evaluation import eval_env_cfg, rollouts
from wbc.runlog import checkpoint_file


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="training run directory (for a learned policy)")
    ap.add_argument("--checkpoint", default="latest", help="latest | a file in <run>/checkpoints | a .pt path")
    ap.add_argument("--policy", default="sampled", choices=("sampled", "greedy", "scripted", "random"))
    ap.add_argument("--reward", default="clamp", help="reward option for scripted/random (learned: the run's)")
    ap.add_argument("--ranges", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0])
    ap.add_argument("--tolerance", type=float, default=0.5)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=200000)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    checkpoint = None
    if args.policy in ("sampled", "greedy"):
        if args.run is None:
            ap.error(f"--run is required for --policy {args.policy}")
        cfg = OmegaConf.to_container(OmegaConf.load(args.run / ".hydra" / "config.yaml"), resolve=True)
        env, reward = cfg["env"], cfg["reward"]
        checkpoint = str(checkpoint_file(args.run, args.checkpoint))
    else:
        env, reward = load_option("env", "corridor"), load_option("reward", args.reward)
    base = eval_env_cfg(env, reward)
    rows = []
    for r in args.ranges:
        env_cfg = base.with_param("scene.spawn_range_x_m", r)
        seeds = list(range(args.seed, args.seed + args.episodes))
        res = rollouts(env["id"], env_cfg, args.tolerance, seeds, args.policy, checkpoint, args.workers)
        ends = collections.Counter(e.termination for e in res)
        row = {"spawn_range_m": r, "episodes": len(res), "success": sum(e.success for e in res) / len(res),
               "endings": dict(ends), "mean_steps": sum(e.steps for e in res) / len(res)}
        print(json.dumps(row), flush=True)
        rows.append(row)
    if args.out:
        args.out.write_text(json.dumps({"policy": args.policy, "run": str(args.run), "checkpoint": checkpoint,
                                        "tolerance_m": args.tolerance, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
