"""One PPO update (`PPOLearner.update`) with wbc's loss against ClipPPOLoss over the TensorDict actor, paired.

`wbc`: what training runs, `make_loss` (ClipPPOLoss on `ActorCritic.loss_policy`, the actor's distribution as plain
tensor calls, with `functional=False`). `tensordict_actor`: the same learner with its loss replaced by ClipPPOLoss
on the `ProbabilisticActor` in TorchRL's default functional mode, as before that change. Both start from the same
weights and learn from the same collected batch (16 sims x 128 steps of the learner's own policy); the script first
checks that one update gives both the same loss statistics, then times `--rounds` updates of each, alternating, in
one process on one thread. Prints the medians and their ratio and writes JSON.

    python experiments/bench/learner_update.py [--preset mlp|paper] [--rounds 7] [--out ...]

`mlp`: `agent=ppo_fast` on Gap-env (10 epochs x 4 minibatches of 512); `paper`: Table I's learning protocol on
Corridor-env (the scan-block network, 4 epochs x 4 minibatches).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch
from torchrl.objectives import ClipPPOLoss

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from runio import compose  # noqa: E402

from wbc.agent.learner import PPOLearner, Sizes  # noqa: E402
from wbc.agent.ppo import make_optimizer  # noqa: E402
from wbc.envs.batched import make_batched_env  # noqa: E402
from wbc.runlog import machine_record  # noqa: E402
from wbc.train import env_cfg  # noqa: E402

PRESETS = {"mlp": ["agent=ppo_fast", "env=gap", "reward=clamp", "budget=compare"],
           "paper": ["+experiment=table1_floor", "reward=clamp", "hydra.mode=RUN"]}


def tensordict_actor_loss(learner: PPOLearner) -> None:
    """Replace the learner's loss by ClipPPOLoss over the TensorDict actor, functional (TorchRL's default)."""
    a = learner.agent
    learner.loss_fn = ClipPPOLoss(learner.ac.actor, learner.ac.value_head, clip_epsilon=a["clip_epsilon"],
                                  entropy_coeff=a["entropy_coef"], critic_coeff=a["critic_coef"],
                                  loss_critic_type="l2", normalize_advantage=a["normalize_advantage"],
                                  clip_value=a["clip_epsilon"] if a["clip_value"] else None)
    learner.optimizer = make_optimizer(learner.loss_fn.parameters(), a)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=sorted(PRESETS), default="mlp")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--out", type=Path, default=None, help="default: experiments/bench/learner_update_<preset>.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = compose(PRESETS[args.preset])
    sizes = Sizes.of(cfg)
    env = make_batched_env(cfg["env"]["id"], sizes.num_sims, env_cfg(cfg), seed=0)
    learners = {}
    for name in ("wbc", "tensordict_actor"):
        torch.manual_seed(0)
        learners[name] = PPOLearner(cfg["agent"], env.sims[0], sizes, torch.device("cpu"))
    tensordict_actor_loss(learners["tensordict_actor"])
    torch.manual_seed(1)
    with torch.no_grad():
        batch = env.rollout(sizes.frames_per_batch // sizes.num_sims, learners["wbc"].policy,
                            break_when_any_done=False)
    env.close()
    first = {}
    for name, learner in learners.items():  # the same update from the same weights and minibatch draws
        torch.manual_seed(2)
        first[name] = learner.update(batch.clone(), cfg["agent"]["lr"])
    def measured(stats: dict) -> dict:  # NaN: a statistic that is off (train/kl_update without agent.desired_kl)
        return {k: v for k, v in stats.items() if v == v}

    if measured(first["wbc"]) != measured(first["tensordict_actor"]):
        raise SystemExit(f"error: the two losses differ on the first update: {first}")
    times: dict[str, list[float]] = {name: [] for name in learners}
    for _ in range(args.rounds):
        for name, learner in learners.items():
            t = time.perf_counter()
            learner.update(batch.clone(), cfg["agent"]["lr"])
            times[name].append(time.perf_counter() - t)
    med = {name: statistics.median(v) for name, v in times.items()}
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "host": machine_record(),
           "how": f"python experiments/bench/learner_update.py --preset {args.preset} --rounds {args.rounds}",
           "preset": PRESETS[args.preset], "frames_per_batch": sizes.frames_per_batch, "epochs": sizes.epochs,
           "minibatches": sizes.minibatches, "update_s": med, "rounds_s": times,
           "tensordict_actor_over_wbc": med["tensordict_actor"] / med["wbc"],
           "paired_ratio_median": statistics.median(b / a for a, b in zip(times["wbc"], times["tensordict_actor"])),
           "same_first_update": True}
    for name, v in med.items():
        print(f"{name:18s} {v * 1e3:8.1f} ms per update (median of {args.rounds})")
    print(f"wbc's loss: {out['tensordict_actor_over_wbc']:.2f}x faster per update (median of the paired rounds' "
          f"ratios {out['paired_ratio_median']:.2f}x); the first update's losses equal")
    path = args.out or Path(__file__).resolve().parent / f"learner_update_{args.preset}.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
