"""The batched sims under a trained policy, with and without `RackClearance` (the arm-rack distance bound of the
contact broad phase), alternating in one process: wall time of the same evaluation episodes, the share of sim-steps
on which PyBullet was asked for contacts, and whether both gave the same episodes (they must).

    python experiments/bench/rack_clearance.py --run experiments/results/table1_floor/clamp-s2 [--tolerance 0.158]
        [--episodes 16] [--rounds 3] [--out path.json]

Random actions (`ab_sims.py`) seldom fold the arm onto its rack; a policy trained with the clamp does so on most
steps, so this benchmark steps the sims the way a training's collector does: `wbc.evaluation.run_job` (16 sims as
one `SimBatch`, the checkpoint's sampled policy, one process, this core). Copy the checkpoint first if a training
is still writing it. Writes JSON (default: next to this script).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from omegaconf import OmegaConf

from wbc.evaluation import EvalJob, eval_env_cfg, run_job
from wbc.runlog import machine_record
from wbc.sim import robot as robot_mod


def measure(job: EvalJob, clearance: bool) -> tuple[float, float, list]:
    """Seconds, the share of sim-steps that queried PyBullet, and the episodes' (seed, termination, steps, return)."""
    factory, may_touch = robot_mod.rack_clearance, robot_mod.Kinematics.may_touch
    counts = [0, 0]

    def counted(self, pose, q, boxes, margin_m):
        near = may_touch(self, pose, q, boxes, margin_m)
        counts[0] += len(near)
        counts[1] += int(near.sum())
        return near

    robot_mod.Kinematics.may_touch = counted
    if not clearance:
        robot_mod.rack_clearance = lambda params: None
    try:
        t = time.perf_counter()
        res = run_job(job)
        dt = time.perf_counter() - t
    finally:
        robot_mod.rack_clearance, robot_mod.Kinematics.may_touch = factory, may_touch
    return dt, counts[1] / max(counts[0], 1), [(r.seed, r.termination, r.steps, round(r.ret, 6)) for r in res]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--tolerance", type=float, default=0.158)
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".json"))
    args = ap.parse_args()
    cfg = OmegaConf.to_container(OmegaConf.load(args.run / ".hydra" / "config.yaml"), resolve=True)
    job = EvalJob(env_id=cfg["env"]["id"], env_cfg=eval_env_cfg(cfg["env"], cfg["reward"]),
                  tolerance_m=args.tolerance, seeds=list(range(500, 500 + args.episodes)), policy="sampled",
                  checkpoint=str(args.run / "checkpoints" / "latest.pt"), parallel_envs=16)
    rows = {"without": [], "with": []}
    episodes = {}
    for _ in range(args.rounds):
        for name in rows:
            dt, queried, eps = measure(job, clearance=name == "with")
            rows[name].append({"seconds": dt, "queried": queried})
            episodes.setdefault(name, eps)
            if eps != episodes[name]:
                raise SystemExit(f"error: {name}: the episodes changed between rounds (is a training writing "
                                 f"{job.checkpoint}? copy it first)")
    med = {k: statistics.median(r["seconds"] for r in v) for k, v in rows.items()}
    q = {k: statistics.median(r["queried"] for r in v) for k, v in rows.items()}
    same = episodes["with"] == episodes["without"]
    print(f"{'':10} {'seconds':>8} {'queried':>8}")
    for k in rows:
        print(f"{k:10} {med[k]:8.2f} {q[k]:8.1%}")
    print(f"speed-up {med['without'] / med['with']:.2f}x (median of {args.rounds} paired rounds); same episodes: {same}")
    args.out.write_text(json.dumps({"machine": machine_record(), "run": str(args.run), "tolerance": args.tolerance,
                                    "episodes": args.episodes, "rounds": rows, "median_seconds": med,
                                    "median_queried": q, "speedup": med["without"] / med["with"],
                                    "same_episodes": same}, indent=1) + "\n")
    print(f"wrote {args.out}")
    if not same:
        raise SystemExit("error: the episodes differ with and without the bound")


if __name__ == "__main__":
    main()
