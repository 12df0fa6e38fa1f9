"""How far a run's running observation normaliser puts the observations of two evaluation envs from what it was
trained on: the share of normalised values beyond 3 and at the clip, per observation part (front scan, rear scan,
the 10 proprioceptive values), over the last steps of each episode (near the goal) or all of them.

    python experiments/obs_norm_shift.py --run <run_dir> [--envs gap gap_test] [--episodes 30] [--last 150]

A policy trained on one layout whose normaliser learned near-constant beams would see a new layout's differences
in them multiplied by a tiny std; this measures whether it does. Prints one JSON object and writes it to --out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from wbc.confio import load_option
from wbc.evaluation import eval_env_cfg, rollouts

# the observation's layout (WBCEnv): goal (3), link0 velocity (3), q (2), q velocity (2), front scan, rear scan
PARTS = {"proprio": slice(0, 10), "front_scan": slice(10, 211), "rear_scan": slice(211, 412)}


def running_stats(state: dict) -> tuple[np.ndarray, np.ndarray, float]:
    """(mean, std, clip) of the checkpoint's running observation normaliser; a clear error for a box-normalised run."""
    agent = state["config"]["agent"]
    if agent.get("obs_norm", "box") != "running":
        raise SystemExit(f"error: agent.obs_norm={agent.get('obs_norm', 'box')!r}: this run has no running normaliser")
    key = next(k for k in state["model"] if k.endswith(".mean") and state["model"][k].ndim == 1)
    mean = state["model"][key].numpy()
    std = np.sqrt(state["model"][key[:-len("mean")] + "var"].numpy() + 1e-8)
    return mean, std, float(agent.get("obs_clip", 10.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--envs", nargs="+", default=["gap", "gap_test"])
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--last", type=int, default=150, help="steps at each episode's end (0: all)")
    ap.add_argument("--tolerance", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=500000, help="episode k resets with seed + k")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    ck = args.run / "checkpoints" / "latest.pt"
    if not ck.is_file():
        raise SystemExit(f"error: --run: {ck} does not exist")
    state = torch.load(ck, map_location="cpu", weights_only=True)
    mean, std, clip = running_stats(state)
    out = {"run": str(args.run), "frames": int(state["frames"]), "episodes": args.episodes, "last_steps": args.last,
           "std_quantiles": dict(zip(("0", "5", "25", "50", "75", "100"),
                                     np.quantile(std, [0, .05, .25, .5, .75, 1]).round(4).tolist())), "envs": {}}
    for name in args.envs:
        env = load_option("env", name)
        res = rollouts(env["id"], eval_env_cfg(env, state["config"]["reward"]), args.tolerance,
                       list(range(args.seed, args.seed + args.episodes)), "sampled", str(ck), 1,
                       record_transitions=True)
        obs = np.concatenate([r.transitions[0][-args.last:] if args.last else r.transitions[0] for r in res])
        z = np.abs((obs - mean) / std)
        out["envs"][name] = {"success": float(np.mean([r.success for r in res])), "steps": len(obs), **{
            part: {"beyond_3": round(float(np.mean(z[:, sl] > 3)), 4),
                   "at_clip": round(float(np.mean(z[:, sl] >= clip)), 4),
                   "mean_max_per_step": round(float(z[:, sl].max(1).mean()), 2)} for part, sl in PARTS.items()}}
    print(json.dumps(out, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
