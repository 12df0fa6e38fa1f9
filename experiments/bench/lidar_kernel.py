"""The LIDAR ray kernel alone: milliseconds per batched scan (16 sims x 402 beams) on scans recorded along
random-action rollouts of each env, this checkout's `cast_rays` against another checkout's (`--old-tree`), in
alternating rounds in one process (a ratio that holds on a busy machine), after checking both give the same bits.

    python experiments/bench/lidar_kernel.py [--old-tree /path/to/checkout] [--rounds 12] [--out path.json]

Writes JSON (default: next to this script): per env, the boxes per sim and the median ms of each kernel.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import wbc  # noqa: F401  (registers the ids)
from wbc.envs.sims import SimBatch
from wbc.runlog import machine_record
from wbc.sim import lidar

ENV_IDS = ("wbc/Gap-v0", "wbc/GapTest-v0", "wbc/Corridor-v0")


def recorded_scans(env_id: str, sims: int, steps: int, seed: int = 0) -> list[tuple]:
    """cast_rays' arguments (origins, directions, boxes, counts) of `steps` batched scans along a rollout."""
    envs = [gym.make(env_id, disable_env_checker=True).unwrapped for _ in range(sims)]
    for i, e in enumerate(envs):
        e.reset(seed=seed + i)
    batch = SimBatch(envs)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        _, _, te, tr, _ = batch.step(rng.integers(0, 5, (sims, 5)))
        for i in np.flatnonzero(te | tr):
            envs[i].reset()
        o, d = batch.lidar.beams_batched(*batch.kin.laser_poses(batch.robot_state.pose))
        out.append((o.copy(), d.copy(), batch._scan_boxes.array.copy(), batch._scan_boxes.counts.copy()))
    for e in envs:
        e.close()
    return out


def _old_cast_rays(tree: Path):
    spec = importlib.util.spec_from_file_location("old_lidar", tree / "wbc" / "sim" / "lidar.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod.cast_rays


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-tree", type=Path, default=None, help="a checkout whose wbc/sim/lidar.py is the baseline")
    ap.add_argument("--sims", type=int, default=16)
    ap.add_argument("--scans", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("lidar_kernel.json"))
    args = ap.parse_args()
    kernels = {"this": lidar.cast_rays}
    if args.old_tree is not None:
        kernels["old"] = _old_cast_rays(args.old_tree)
    p = lidar.LidarParams()
    rows = {}
    for env_id in ENV_IDS:
        scans = recorded_scans(env_id, args.sims, args.scans)
        ref = [kernels["this"](*a, p.range_min_m, p.range_max_m) for a in scans]
        for name, f in kernels.items():  # compiled, and the same numbers
            assert all(np.array_equal(f(*a, p.range_min_m, p.range_max_m), r) for a, r in zip(scans, ref)), name
        ms = {k: [] for k in kernels}
        order = list(kernels)
        for r in range(args.rounds):
            for name in order if r % 2 == 0 else order[::-1]:
                t = time.perf_counter()
                for a in scans:
                    kernels[name](*a, p.range_min_m, p.range_max_m)
                ms[name].append((time.perf_counter() - t) / len(scans) * 1e3)
        rows[env_id] = {"boxes_per_sim": [int(c) for c in scans[0][3]],
                        **{f"{k}_ms": round(statistics.median(v), 4) for k, v in ms.items()}}
        if "old" in ms:
            rows[env_id]["old_over_this"] = round(statistics.median(ms["old"]) / statistics.median(ms["this"]), 3)
        print(env_id, json.dumps(rows[env_id]), flush=True)
    args.out.write_text(json.dumps({"machine": machine_record(), "sims": args.sims, "scans": args.scans,
                                    "rounds": args.rounds, "old_tree": str(args.old_tree), "envs": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
