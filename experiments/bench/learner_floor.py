"""How much of a PPO update is TorchRL's: `PPOLearner.update` against the same update written as plain PyTorch.

`wbc`: what training runs (TorchRL's replay buffer, `ClipPPOLoss` on `ActorCritic.loss_policy` and `value_head`).
`plain`: the same epochs, minibatches, network modules, loss terms, gradient clipping and fused Adam, written as
eager tensor calls on the batch's tensors (index the minibatch, one forward of the policy and value MLPs, the clipped
surrogate, the MSE value loss, the entropy bonus, backward, step), without the loss's logging terms (KL estimate, ESS,
ratio statistics, explained variance) or any TensorDict. Both start from the same weights and learn from the same
collected batch after the same GAE; before timing, the script checks that on one minibatch the plain loss equals
`ClipPPOLoss`'s (objective, critic and entropy terms within 1e-5) and so do the gradients. Then
`--rounds` updates of each, alternating, in one process on one thread; prints the medians and their ratio, and
writes JSON. The ratio bounds what any rewrite of the loss path around the same eager network calls could gain.

    python experiments/bench/learner_floor.py [--preset mlp|paper] [--rounds 7] [--out ...]

`mlp`: `agent=ppo_fast` on Gap-env (10 epochs x 4 minibatches of 512); `paper`: Table I's learning protocol on
Corridor-env (the scan-block network, 4 epochs x 4 minibatches).
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
# the presets, and the run config / learner / env constructors, as learner_update.py uses them
from learner_update import (PRESETS, PPOLearner, Sizes, compose, env_cfg, machine_record,  # noqa: E402
                            make_batched_env, make_optimizer)


class PlainPPO:
    """The learner's PPO epochs as plain tensor calls on `learner`'s modules (its own copy of them)."""

    def __init__(self, learner: PPOLearner, agent: dict) -> None:
        self.ac = copy.deepcopy(learner.ac)
        self.agent, self.sizes = agent, learner.sizes
        self.params = list(self.ac.module.parameters())
        self.optimizer = make_optimizer(self.params, agent)

    def losses(self, obs, action, old_log_prob, advantage, target):
        """(objective, critic, entropy) losses of one minibatch, as ClipPPOLoss computes them for this agent."""
        a = self.agent
        hidden = self.ac.common_net(obs)
        logits = self.ac.policy_net(hidden)
        value = self.ac.value_head.module(hidden).squeeze(-1)
        log_p = torch.log_softmax(logits, -1)  # one categorical per action dimension
        log_prob = log_p.gather(-1, action.unsqueeze(-1)).squeeze(-1).sum(-1)
        entropy = -(log_p.exp() * log_p).sum(-1).sum(-1)
        if a["normalize_advantage"]:
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(torch.finfo(torch.float).resolution)
        log_weight = log_prob - old_log_prob
        eps = a["clip_epsilon"]
        gain = torch.minimum(log_weight.exp() * advantage,
                             log_weight.clamp(torch.log1p(torch.tensor(-eps)), torch.log1p(torch.tensor(eps))).exp()
                             * advantage)
        objective = -gain.mean()
        critic = a["critic_coef"] * (target - value).pow(2).mean()
        return objective, critic, -a["entropy_coef"] * entropy.mean()

    def update(self, flat: dict[str, torch.Tensor], lr: float, generator: torch.Generator) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        n, size = flat["obs"].shape[0], self.sizes.minibatch_size
        for _ in range(self.sizes.epochs):
            perm = torch.randperm(n, generator=generator)
            for m in range(self.sizes.minibatches):
                idx = perm[m * size:(m + 1) * size]
                loss = sum(self.losses(*(flat[k][idx] for k in ("obs", "action", "log_prob", "advantage", "target"))))
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.params, self.agent["max_grad_norm"])
                self.optimizer.step()


def flat_batch(learner: PPOLearner, batch) -> dict[str, torch.Tensor]:
    """The loss inputs of a batch that has been through GAE, flattened: what the plain update indexes."""
    tk = learner.loss_fn.tensor_keys
    flat = batch.reshape(-1)
    return {"obs": flat["observation"], "action": flat[tk.action], "log_prob": flat[tk.sample_log_prob],
            "advantage": flat[tk.advantage].squeeze(-1), "target": flat[tk.value_target].squeeze(-1)}


def check_same_loss(learner: PPOLearner, plain: PlainPPO, flat: dict[str, torch.Tensor], batch) -> dict:
    """ClipPPOLoss's and the plain terms and gradients on the batch's first minibatch, from the same weights."""
    idx = torch.arange(learner.sizes.minibatch_size)
    td = batch.reshape(-1)[idx].select(*learner.loss_keys)
    out = learner.loss_fn(td)
    ref = [out["loss_objective"], out["loss_critic"], out["loss_entropy"]]
    mine = plain.losses(*(flat[k][idx] for k in ("obs", "action", "log_prob", "advantage", "target")))
    grads = []
    for terms, params in ((ref, list(learner.loss_fn.parameters())), (mine, plain.params)):
        g = torch.autograd.grad(sum(terms), params, allow_unused=True)
        grads.append(torch.cat([x.reshape(-1) for x in g if x is not None]))
    # absolute differences of the terms (the objective is ~0 here: the ratio is 1 before any step and the
    # normalised advantage has mean 0), relative difference of the gradient
    diff = {name: abs(float(a.detach()) - float(b.detach()))
            for name, a, b in zip(("objective", "critic", "entropy"), ref, mine)}
    diff["gradient_relative"] = float((grads[0] - grads[1]).norm() / grads[0].norm())
    if max(diff.values()) > 1e-5:
        raise SystemExit(f"error: the plain loss is not ClipPPOLoss's on the first minibatch: differences {diff}")
    return diff


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=sorted(PRESETS), default="mlp")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--out", type=Path, default=None, help="default: experiments/bench/learner_floor_<preset>.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = compose(PRESETS[args.preset])
    agent, sizes = cfg["agent"], Sizes.of(cfg)
    env = make_batched_env(cfg["env"]["id"], sizes.num_sims, env_cfg(cfg), seed=0)
    torch.manual_seed(0)
    learner = PPOLearner(agent, env.sims[0], sizes, torch.device("cpu"))
    torch.manual_seed(1)
    with torch.no_grad():
        batch = env.rollout(sizes.frames_per_batch // sizes.num_sims, learner.policy, break_when_any_done=False)
    env.close()
    if learner.reward_scaler is not None:  # the learner's rewards, scaled once, for both
        batch["next", "reward"] = learner.reward_scaler(batch["next", "reward"], batch["next", "done"])
        learner.reward_scaler = None
    plain = PlainPPO(learner, agent)
    gae_batch = batch.clone()
    with torch.no_grad():
        learner.gae(gae_batch)
    flat = flat_batch(learner, gae_batch)
    diff = check_same_loss(learner, plain, flat, gae_batch)
    gen = torch.Generator().manual_seed(3)
    # wbc's update includes its GAE pass (once per update); the plain update starts from GAE's outputs, so GAE is
    # timed on its own as well
    times: dict[str, list[float]] = {"wbc": [], "plain": [], "gae": []}
    for _ in range(args.rounds + 1):  # the first round warms all up and is not counted
        for name, fn in (("wbc", lambda: learner.update(batch.clone(), agent["lr"])),
                         ("plain", lambda: plain.update(flat, agent["lr"], gen)),
                         ("gae", lambda: flat_gae(learner, batch.clone()))):
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    times = {k: v[1:] for k, v in times.items()}
    med = {k: statistics.median(v) for k, v in times.items()}
    steps = sizes.epochs * sizes.minibatches
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "host": machine_record(),
           "how": f"python experiments/bench/learner_floor.py --preset {args.preset} --rounds {args.rounds}",
           "preset": PRESETS[args.preset], "frames_per_batch": sizes.frames_per_batch, "epochs": sizes.epochs,
           "minibatches": sizes.minibatches, "update_s": med, "rounds_s": times,
           "ms_per_minibatch_step": {k: 1e3 * v / steps for k, v in med.items()},
           "wbc_over_plain": med["wbc"] / med["plain"],
           "wbc_less_gae_over_plain": (med["wbc"] - med["gae"]) / med["plain"],
           "paired_ratio_median": statistics.median(a / b for a, b in zip(times["wbc"], times["plain"])),
           "first_minibatch_relative_difference": diff}
    for name, v in med.items():
        print(f"{name:6s} {v * 1e3:8.1f} ms per update, {1e3 * v / steps:6.2f} ms per minibatch step "
              f"(median of {args.rounds})")
    print(f"wbc / plain: {out['wbc_over_plain']:.2f}x (median of the paired rounds' ratios "
          f"{out['paired_ratio_median']:.2f}x; less wbc's GAE pass {out['wbc_less_gae_over_plain']:.2f}x); "
          f"first minibatch: {diff}")
    path = args.out or Path(__file__).resolve().parent / f"learner_floor_{args.preset}.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


def flat_gae(learner: PPOLearner, batch):
    """The batch with GAE's advantage and value target written (for the loss check's TensorDict)."""
    with torch.no_grad():
        learner.gae(batch)
    return batch


if __name__ == "__main__":
    main()
