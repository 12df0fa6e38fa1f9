"""The batched sims' step, this checkout against another commit, side by side: sim-steps/s and a hash of the
trajectories, per env and action repeat, alternating the two code versions round by round on one core.

    python experiments/bench/ab_sims.py --base <rev> [--rounds 5] [--steps 150] [--out path.json]

The base commit is checked out into a temporary git worktree (removed afterwards); each measurement is its own
process (16 sims of one env, seeded random actions, resets included), pinned to the last core. Prints a table of
medians and the new/base ratio, and whether both versions produced the same observations, rewards and endings
(a speed change must not change a trajectory); writes JSON (default: next to this script).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CASES = (("wbc/Gap-v0", 1), ("wbc/Corridor-v0", 1), ("wbc/Corridor-v0", 4))

# run in a child process with the tree under test first on sys.path: prints "<sim-steps/s> <trajectory sha256>"
CHILD = r"""
import hashlib, sys, time
import numpy as np, gymnasium as gym
import wbc
from wbc.envs.config import as_env_cfg
from wbc.envs.sims import SimBatch
env_id, repeat, steps, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), 16
cfg = as_env_cfg(env_id, {"action_repeat": repeat})
envs = [gym.make(env_id, cfg=cfg, disable_env_checker=True).unwrapped for _ in range(n)]
for i, e in enumerate(envs):
    e.reset(seed=i)
batch, rng, h = SimBatch(envs), np.random.default_rng(0), hashlib.sha256()
def run(k):
    for _ in range(k):
        obs, r, te, tr, info = batch.act(rng.integers(0, 5, size=(n, 5)), check=False)
        for x in (obs, r, te, tr, info["terms"], info["termination"]):
            h.update(np.ascontiguousarray(x).tobytes())
        for i in np.flatnonzero(te | tr):
            h.update(envs[i].reset()[0].tobytes())
run(20)
t = time.perf_counter()
run(steps)
print(steps * n * repeat / (time.perf_counter() - t), h.hexdigest())
"""


def short_rev(rev: str) -> str:
    return subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.strip()


def this_version() -> str:
    """HEAD's short hash, with "+changes" if `wbc/` has uncommitted changes."""
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--", "wbc"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip())
    return short_rev("HEAD") + ("+changes" if dirty else "")


@contextlib.contextmanager
def base_worktree(rev: str) -> Iterator[Path]:
    """Commit `rev` checked out into a temporary git worktree, removed afterwards."""
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), rev], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            yield base
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, capture_output=True)


def measure(tree: Path, env_id: str, repeat: int, steps: int, core: int) -> tuple[float, str]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-c", CHILD, env_id, str(repeat), str(steps)]
    if hasattr(os, "sched_setaffinity"):
        cmd = ["taskset", "-c", str(core), *cmd]
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True).stdout.split()
    return float(out[-2]), out[-1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare against (e.g. HEAD, main~3)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=150, help="actions per measurement (x 16 sims x repeat sim-steps)")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("ab_sims.json"))
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from wbc.runlog import machine_record

    rev = short_rev(args.base)
    core = sorted(os.sched_getaffinity(0))[-1] if hasattr(os, "sched_getaffinity") else 0
    rows = []
    with base_worktree(rev) as base:
        for env_id, repeat in CASES:
            fps = {"base": [], "new": []}
            hashes = {"base": set(), "new": set()}
            for _ in range(args.rounds):
                for name, tree in (("base", base), ("new", ROOT)):
                    f, h = measure(tree, env_id, repeat, args.steps, core)
                    fps[name].append(f)
                    hashes[name].add(h)
            med = {k: statistics.median(v) for k, v in fps.items()}
            row = {"env": env_id, "action_repeat": repeat, "base_sim_steps_per_s": med["base"],
                   "new_sim_steps_per_s": med["new"], "ratio_new_over_base": med["new"] / med["base"],
                   "rounds": fps, "same_trajectories": hashes["base"] == hashes["new"] and len(hashes["new"]) == 1}
            rows.append(row)
            print(f"{env_id:16s} repeat {repeat}: base {med['base']:7.0f}  new {med['new']:7.0f} sim-steps/s  "
                  f"new/base {row['ratio_new_over_base']:.2f}  same trajectories: {row['same_trajectories']}",
                  flush=True)
    payload = {"machine": machine_record(), "base": rev, "new": this_version(), "core": core, "steps": args.steps,
               "sims": 16, "rows": rows}
    args.out.write_text(json.dumps(payload, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
