"""The PPO learner: network, TorchRL's `ClipPPOLoss` and GAE, Adam, reward scaling and precision, and one update.

`PPOLearner.update(batch, lr)` is one PPO iteration's learning on a collected batch: scale the rewards (the learner's
copy only), GAE once (or every epoch), `epochs x minibatches` clipped-PPO steps on the keys the loss reads, then the
running observation statistics from the batch (after the epochs: the batch is learned from with the statistics it
was collected with, so the stored log-probs stay exact). The trainer (`wbc.train`) owns the loop around it.
"""

from __future__ import annotations

import contextlib
import copy
import math
from dataclasses import dataclass
from functools import partial

import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement

from wbc.agent.models import ActorCritic, actor_critic_for
from wbc.agent.ppo import (PROXIMAL_WEIGHT, decoupled_minibatch, learning_rate, make_loss, make_optimizer,
                           pick_precision, proximal_log_probs, uses_proximal_policy)
from wbc.agent.reward_scaling import RewardScaler

# the KL-adaptive lr (`agent.desired_kl`): the step of its scale after an update, and the scale's range
KL_LR_STEP = 1.5
KL_LR_SCALE_RANGE = (0.01, 1.0)

LOSS_STATS = ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx", "clip_fraction",
              "explained_variance")


@dataclass(frozen=True)
class Sizes:
    """The batch arithmetic of a run, in one place."""

    epochs: int
    minibatches: int
    num_sims: int
    frames_per_batch: int
    total_frames: int

    @property
    def minibatch_size(self) -> int:
        return self.frames_per_batch // self.minibatches

    @classmethod
    def of(cls, cfg: dict) -> "Sizes":
        agent, budget = cfg["agent"], cfg["budget"]
        num_sims = budget["num_workers"] * budget["sims_per_worker"]
        return cls(budget["epochs"] or agent["epochs"], budget["minibatches"] or agent["minibatches"], num_sims,
                   num_sims * budget["steps_per_sim"], budget["frames"])


class PPOLearner:
    def __init__(self, agent: dict, sim, sizes: Sizes, device: torch.device) -> None:
        """`sim`: one `WBCEnv` of the run (its spaces size the network); builds the network with torch's current
        random state."""
        self.agent, self.sizes, self.device = agent, sizes, device
        self.base_agent = agent  # `agent` less the settings a stage trigger put in force (`set_agent_values`)
        self.ac: ActorCritic = actor_critic_for(sim, agent)
        self.module = self.ac.module.to(device)
        self.loss_fn, self.gae = make_loss(self.ac, agent)
        self.optimizer = make_optimizer(self.loss_fn.parameters(), agent)
        self.reward_scaler = (RewardScaler(agent["gamma"], agent["reward_clip"]) if agent["reward_norm"] == "running"
                              else None)
        self.autocast_dtype = pick_precision(agent["precision"], device)
        self.precision = (partial(torch.autocast, device.type, dtype=self.autocast_dtype)
                          if self.autocast_dtype is not None else contextlib.nullcontext)
        # the actor as plain tensor calls (ActorCritic.collector_policy: same outputs and random draws), on the CPU
        self.policy = (self.ac.collector_policy if device.type == "cpu"
                       else copy.deepcopy(self.ac.collector_policy).cpu())
        # minibatches: TorchRL's SamplerWithoutReplacement draws the permutations (over a storage of the batch's
        # row numbers, reset where a ReplayBuffer holding the batch was emptied, so the draws are that buffer's and
        # seeded runs are unchanged), and the loss's keys are gathered from the batch with index_select: the
        # buffer's TensorDict storage took 3.1 ms per 512-sample minibatch against 0.2 ms for the sampler alone,
        # and advanced indexing of the observations 1.2 ms against 0.3 ms (both beside a training)
        self.rows = LazyTensorStorage(sizes.frames_per_batch, device=device)
        rows = torch.arange(sizes.frames_per_batch, device=device)
        self.rows.set(rows, rows)
        # what ClipPPOLoss reads from a minibatch: only these are gathered (a missing one fails the loss loudly);
        # carrying the whole batch ("next", episode statistics) made sampling 2.5x slower (1.2 vs 0.46 ms of 512)
        tk = self.loss_fn.tensor_keys
        self.loss_keys = [*self.ac.actor.in_keys, tk.action, tk.sample_log_prob, tk.advantage, tk.value_target,
                          tk.value]
        if not all(isinstance(k, str) for k in self.loss_keys):
            raise ValueError(f"PPOLearner: the minibatch gathers top-level keys only, got {self.loss_keys}")
        self.lr_scale = 1.0  # the KL-adaptive lr's factor on the schedule's lr (1 while `desired_kl` is off)
        # `agent.proximal_policy=update_start`: clip against the policy as each update begins (ppo.proximal_log_probs)
        self.decoupled = uses_proximal_policy(agent)

    def set_agent_values(self, values: dict[str, float]) -> None:
        """Put learner settings in force over the config's (a fired stage trigger's `lr`, `entropy_coef`,
        `desired_kl`); the lr schedule, if any, then applies to the new `lr`. `{}` restores the config's."""
        self.agent = {**self.base_agent, **values}
        self.loss_fn.entropy_coeff.fill_(self.agent["entropy_coef"])

    @property
    def precision_name(self) -> str:
        return "fp32" if self.autocast_dtype is None else "bf16"

    def lr_at(self, frames_before: int) -> float:
        """The next update's lr: the schedule's at this point of training, times the KL-adaptive scale if it is on."""
        scale = self.lr_scale if self.agent.get("desired_kl") else 1.0
        return learning_rate(min(1.0, frames_before / self.sizes.total_frames), self.agent) * scale

    def adapt_lr(self, kl: float) -> None:
        """The KL-adaptive lr (`agent.desired_kl`, beyond the paper; the rule of rsl_rl's `adaptive` schedule, applied
        once per update to `kl`, the mean KL of the policy after the update from the policy before it over the
        batch's observations): above 2 x the target the next lr is 1.5x smaller, below half of it 1.5x larger, never
        outside `KL_LR_SCALE_RANGE` times the schedule's lr. Off (None), it changes nothing."""
        target = self.agent.get("desired_kl")
        if not target:
            return
        low, high = KL_LR_SCALE_RANGE
        if kl > 2.0 * target:
            self.lr_scale = max(low, self.lr_scale / KL_LR_STEP)
        elif kl < 0.5 * target:
            self.lr_scale = min(high, self.lr_scale * KL_LR_STEP)

    def update(self, batch: TensorDict, lr: float) -> dict[str, float]:
        """One iteration's PPO epochs on `batch` (rewards scaled in place); returns the mean loss statistics."""
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        if self.reward_scaler is not None:  # the learner's rewards only; episode statistics stay unscaled
            batch["next", "reward"] = self.reward_scaler(batch["next", "reward"], batch["next", "done"])
        sums: dict[str, float] = {}
        n_updates = 0
        # the KL-adaptive lr measures the update exactly: the action distributions before and after it, on the
        # batch's observations (TorchRL's kl_approx, the mean log-ratio of the sampled actions, is the one-sample
        # estimate, and often negative after the epochs have raised the sampled actions' probabilities)
        obs = batch["observation"].reshape(-1, batch["observation"].shape[-1]) if self.agent.get("desired_kl") else None
        if obs is not None:
            with torch.no_grad():
                before = torch.log_softmax(self.ac.logits(obs).float(), -1)
        proximal = None  # the policy as the update begins: its log-probs and weights (`agent.proximal_policy`)
        if self.decoupled:
            with self.precision():
                proximal = proximal_log_probs(self.loss_fn, batch.reshape(-1), self.agent.get("max_proximal_weight"))
        for epoch in range(self.sizes.epochs):
            if epoch == 0 or self.agent["recompute_gae_each_epoch"]:
                with torch.no_grad():
                    self.gae(batch)
                data = batch.reshape(-1).select(*self.loss_keys)
                if proximal is not None:
                    data[self.loss_fn.tensor_keys.sample_log_prob], data[PROXIMAL_WEIGHT] = proximal
                columns = dict(data.items())
                sampler = SamplerWithoutReplacement()
            for _ in range(self.sizes.minibatches):
                mb = self._minibatch(columns, sampler)
                if proximal is not None:
                    mb = decoupled_minibatch(self.loss_fn, mb, self.agent["normalize_advantage"])
                with self.precision():
                    out = self.loss_fn(mb)
                loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(self.loss_fn.parameters(), self.agent["max_grad_norm"])
                self.optimizer.step()
                n_updates += 1
                for k in LOSS_STATS:
                    sums[k] = sums.get(k, 0.0) + float(out[k].detach().mean())
                sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad_norm)
        kl_update = math.nan  # (an empty metrics.csv cell) while the KL-adaptive lr is off
        if obs is not None:
            with torch.no_grad():
                after = torch.log_softmax(self.ac.logits(obs).float(), -1)
            kl_update = float((before.exp() * (before - after)).sum((-2, -1)).mean())
            self.adapt_lr(kl_update)
        # the batch was learned from with the statistics it was collected with; the next one sees it too
        self.ac.obs_norm.update(batch["observation"])
        if self.policy is not self.ac.collector_policy:
            TensorDict.from_module(self.ac.collector_policy).data.to("cpu").to_module(self.policy)
        stats = {**{f"loss/{k}" if k.startswith("loss") else f"train/{k}": v / n_updates for k, v in sums.items()},
                 "train/kl_update": kl_update}
        if proximal is not None:  # pi_proximal / pi_behaviour over the batch: 1 where the batch is the policy's own
            stats["train/proximal_weight_mean"] = float(proximal[1].mean())
            stats["train/proximal_weight_max"] = float(proximal[1].max())
        return stats

    def _minibatch(self, columns: dict[str, torch.Tensor], sampler: SamplerWithoutReplacement) -> TensorDict:
        """The sampler's next rows of the batch's `columns` (flat tensors with the batch's rows first)."""
        index, _ = sampler.sample(self.rows, self.sizes.minibatch_size)
        return TensorDict._new_unsafe({k: v.index_select(0, index) for k, v in columns.items()},
                                      batch_size=torch.Size([len(index)]), device=self.device)

    def state_dict(self) -> dict:
        return {"model": self.module.state_dict(), "optimizer": self.optimizer.state_dict(),
                "reward_scaler": self.reward_scaler.state_dict() if self.reward_scaler is not None else None,
                "lr_scale": self.lr_scale}

    def load_state_dict(self, state: dict) -> None:
        self.module.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        if self.reward_scaler is not None and state.get("reward_scaler") is not None:
            self.reward_scaler.load_state_dict(state["reward_scaler"])
        self.lr_scale = float(state.get("lr_scale", 1.0))  # checkpoints from before the KL-adaptive lr: 1
