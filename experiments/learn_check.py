"""`make learn-check`: the learner's regression test on the real env (issue 12).

Trains `+experiment=learn_check` (conf/experiment/learn_check.yaml: which configuration and why) in this process,
measures the chance level with uniform random actions through wbc.evaluation's rollout loop, and exits 0 only
when the last 10 % of the training episodes succeed >= 80 % and at least 30 points above the first 10 %. The last
line printed is JSON: {"first", "last", "random", "frames", "seconds", "episodes", "passed"}.

`--sabotage` breaks one piece of the glue on purpose, to show that the check catches it:
  shuffle_actions   every sim receives the action sampled for the next sim (actions reach the wrong sim)
  zero_advantages   GAE's advantages are set to zero before the PPO epochs (no policy gradient)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from runio import compose, read_rows

FIRST_LAST_FRACTION = 0.1
PASS_LAST = 0.8
PASS_GAIN = 0.3


def sabotage(kind: str) -> None:
    """Patch one piece of the pipeline in this process (the collector runs here: budget.num_workers=1)."""
    import torch

    import wbc.agent.learner
    from wbc.envs.batched import BatchedWBCEnv

    if kind == "shuffle_actions":
        step = BatchedWBCEnv._step

        def shuffled(self, tensordict):
            tensordict = tensordict.clone(False)
            tensordict.set("action", torch.roll(tensordict.get("action"), 1, dims=0))
            return step(self, tensordict)

        BatchedWBCEnv._step = shuffled
    elif kind == "zero_advantages":
        make_loss = wbc.agent.learner.make_loss

        def zeroing(ac, agent):
            loss, gae = make_loss(ac, agent)

            def gae_then_zero(batch):
                out = gae(batch)
                batch["advantage"] = torch.zeros_like(batch["advantage"])
                return out

            return loss, gae_then_zero

        wbc.agent.learner.make_loss = zeroing


def success_share(episodes_csv: Path, fraction: float) -> tuple[float, float, int]:
    ok = [int(r["success"]) for r in read_rows(episodes_csv)]
    k = max(1, int(len(ok) * fraction))
    return sum(ok[:k]) / k, sum(ok[-k:]) / k, len(ok)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sabotage", choices=("shuffle_actions", "zero_advantages"))
    ap.add_argument("--random-episodes", type=int, default=100)
    ap.add_argument("--run-dir", type=Path, help="where the run writes (default: a temporary directory)")
    ap.add_argument("overrides", nargs="*", help="extra config overrides, e.g. seed=1")
    args = ap.parse_args()
    cfg = compose(["+experiment=learn_check", *args.overrides])
    import torch.multiprocessing as mp

    from wbc.evaluation import evaluate, eval_env_cfg
    from wbc.train import train

    mp.set_start_method("spawn", force=True)
    if args.sabotage:
        sabotage(args.sabotage)
    t0 = time.perf_counter()
    tol = cfg["adr"]["tolerance_start_m"]
    rand = evaluate(cfg["env"]["id"], eval_env_cfg(cfg["env"], cfg["reward"]), [tol], args.random_episodes,
                    seed=cfg["evaluation"]["seed"], policies=["random"], checkpoint=None, workers=1)
    random_rate = rand["random"][f"{tol:g}"]["success_rate"]
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = args.run_dir or Path(tmp)
        last_row = train(cfg, run_dir)
        first, last, n = success_share(run_dir / "episodes.csv", FIRST_LAST_FRACTION)
    seconds = time.perf_counter() - t0
    passed = last >= PASS_LAST and last - first >= PASS_GAIN
    print(f"learn-check {'PASSED' if passed else 'FAILED'}: success {first:.2f} in the first and {last:.2f} in the "
          f"last 10 % of {n} episodes (need >= {PASS_LAST} and +{PASS_GAIN}); random actions {random_rate:.2f}",
          file=sys.stderr)
    print(json.dumps({"first": round(first, 4), "last": round(last, 4), "random": random_rate,
                      "frames": int(last_row.get("frames", 0)), "seconds": round(seconds, 1), "episodes": n,
                      "sabotage": args.sabotage, "passed": passed}))
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
