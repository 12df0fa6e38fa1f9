"""What the trainer takes from the scripted controller's episodes: the reverse curriculum's start library
(`start=reverse`, `record_library`) and imitation pretraining (`pretrain=scripted`; beyond the paper).

Both roll the controller out through `wbc.evaluation` (this module sits above it; the curriculum and the env below
only read the recorded files).

Pretraining:

The scripted controller (`wbc.controllers`) solves ~70-76 % of Corridor-env episodes from the paper's spawn, while
PPO from a random policy stays near chance there at this project's budgets (docs/training.md). `pretrain=scripted`
starts PPO from a policy that imitates the controller: before the first PPO iteration the trainer

1. rolls the controller out on `episodes` fresh episodes of the training env (reset seeds `seed ..`, no continuous
   mode, the training tolerance) through `wbc.evaluation`, recording the observation each action was chosen on,
   the action and its reward (`run_dir/demos.npz`, recorded once per run);
2. sets the running observation statistics from the demonstrations' observations (what `obs_norm=running` would
   have gathered), and the reward scaler's from their rewards;
3. fits the actor to the solved episodes' actions by maximum likelihood (the sum over action dimensions of each
   categorical's log-probability), and the critic to every episode's discounted return of the scaled rewards
   (failures included, so that it does not learn that every state leads to success).

PPO then fine-tunes actor and critic on its own rollouts as usual. The policy sees only what the paper's agent
sees (LIDAR, goal in the EE frame, joints, velocities); the controller reads the simulator's privileged state.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from wbc.envs.start_library import StartLibrary
from wbc.evaluation import rollouts

log = logging.getLogger("wbc.demos")


@dataclass
class Demos:
    obs: np.ndarray  # [N, obs_dim] float32
    actions: np.ndarray  # [N, dims] int64
    rewards: np.ndarray  # [N] float64
    episode: np.ndarray  # [N] int64: index of the step's episode (steps of one episode are contiguous, in order)
    success: np.ndarray  # [E] bool per episode
    imitate: np.ndarray | None = None  # [N] bool: the actor fits this step's action (default: solved episodes')

    def __post_init__(self) -> None:
        if self.imitate is None:
            self.imitate = self.success[self.episode]

    def __add__(self, other: "Demos") -> "Demos":
        return Demos(np.concatenate([self.obs, other.obs]), np.concatenate([self.actions, other.actions]),
                     np.concatenate([self.rewards, other.rewards]),
                     np.concatenate([self.episode, other.episode + self.episodes]),
                     np.concatenate([self.success, other.success]), np.concatenate([self.imitate, other.imitate]))

    @property
    def episodes(self) -> int:
        return len(self.success)

    def save(self, path: Path) -> None:
        tmp = Path(path).with_name(Path(path).name + ".tmp.npz")
        np.savez_compressed(tmp, obs=self.obs, actions=self.actions, rewards=self.rewards, episode=self.episode,
                            success=self.success, imitate=self.imitate)
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> "Demos":
        with np.load(path) as d:
            return cls(d["obs"], d["actions"], d["rewards"], d["episode"], d["success"],
                       d["imitate"] if "imitate" in d else None)


def record_library(env_id: str, env_kwargs: dict, episodes: int, seed: int, tolerance_m: float,
                   workers: int) -> StartLibrary:
    """Roll out the scripted controller (through wbc.evaluation) and keep the solved episodes."""
    results = rollouts(env_id, env_kwargs, tolerance_m, list(range(seed, seed + episodes)), "scripted", None,
                       workers, record_states=True)
    solved = [r for r in results if r.success]
    if not solved:
        raise RuntimeError(f"start curriculum: the scripted controller solved none of {episodes} episodes of {env_id}")
    return StartLibrary([r.scene for r in solved], [r.states for r in solved])


def _demos(results) -> Demos:
    obs, acts, rews = (np.concatenate([r.transitions[k] for r in results]) for k in range(3))
    episode = np.concatenate([np.full(len(r.transitions[2]), i, dtype=np.int64) for i, r in enumerate(results)])
    success = np.array([r.success for r in results], dtype=bool)
    return Demos(obs.astype(np.float32), acts.astype(np.int64), rews.astype(np.float64), episode, success)


def record_demos(env_id: str, env_cfg, episodes: int, seed: int, tolerance_m: float, workers: int) -> Demos:
    """The scripted controller's episodes at reset seeds seed .. seed + episodes - 1 (all of them, in seed order)."""
    demos = _demos(rollouts(env_id, env_cfg, tolerance_m, list(range(seed, seed + episodes)), "scripted", None,
                            workers, record_transitions=True))
    if not demos.success.any():
        raise RuntimeError(f"pretrain: the scripted controller solved none of {episodes} episodes of {env_id}")
    return demos


def record_dagger(env_id: str, env_cfg, checkpoint: str, episodes: int, seed: int, tolerance_m: float,
                  workers: int, expert_prob: float) -> Demos:
    """DAgger (Ross et al. 2011): episodes driven by the checkpoint's sampled policy (the controller's action instead
    with probability `expert_prob`), every step labelled with the scripted controller's action in that state. The
    controller is a servo towards the waypoints it planned at reset, so it labels the states the learner drifts to
    with the correction back; the actor fits every labelled step, solved episode or not."""
    demos = _demos(rollouts(env_id, env_cfg, tolerance_m, list(range(seed, seed + episodes)), "dagger", checkpoint,
                            workers, record_transitions=True, expert_prob=expert_prob))
    demos.imitate = np.ones(len(demos.obs), dtype=bool)
    return demos


def discounted_returns(rewards: np.ndarray, episode: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma G_{t+1} within each episode (the last step of an episode has G = r)."""
    out = np.empty_like(rewards, dtype=np.float64)
    g = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        if t == len(rewards) - 1 or episode[t + 1] != episode[t]:
            g = 0.0
        g = rewards[t] + gamma * g
        out[t] = g
    return out


def fit_statistics(ac, demos: Demos, reward_scaler) -> None:
    """The running observation statistics and the reward scaler's, as if PPO had collected these steps (call once
    per new set of steps)."""
    ac.obs_norm.update(torch.from_numpy(demos.obs))
    if reward_scaler is not None:
        ends = np.r_[demos.episode[1:] != demos.episode[:-1], True]
        reward_scaler(torch.from_numpy(demos.rewards).view(1, -1, 1), torch.from_numpy(ends).view(1, -1, 1))


def pretrain(ac, demos: Demos, *, gamma: float, reward_scaler, epochs: int, minibatch: int, lr: float,
             seed: int) -> dict:
    """Fit `ac` (wbc.agent.models.ActorCritic) to the demonstrations in place (its statistics as they stand:
    `fit_statistics`); returns the fit's statistics."""
    t0 = time.perf_counter()
    gen = torch.Generator().manual_seed(seed)
    obs = torch.from_numpy(demos.obs)
    rewards = torch.from_numpy(demos.rewards)
    if reward_scaler is not None:  # what the learner will see: rewards over the return's running std, clipped
        rewards = (rewards / torch.sqrt(reward_scaler.var + reward_scaler.eps)).clamp(-reward_scaler.clip,
                                                                                    reward_scaler.clip)
    returns = torch.from_numpy(discounted_returns(rewards.view(-1).double().numpy(), demos.episode, gamma)).float()
    actions = torch.from_numpy(demos.actions)
    solved = torch.from_numpy(demos.imitate)
    params = list(ac.module.parameters())
    opt = torch.optim.Adam(params, lr=lr, eps=1e-5)
    n = len(obs)
    history = []
    for epoch in range(epochs):
        perm = torch.randperm(n, generator=gen)
        sums = {"nll": 0.0, "value_mse": 0.0, "accuracy": 0.0}
        batches = 0
        for k in range(0, n, minibatch):
            idx = perm[k:k + minibatch]
            hidden = ac.common_net(obs[idx])
            logits = ac.policy_net(hidden)
            logp = torch.log_softmax(logits, -1).gather(-1, actions[idx].unsqueeze(-1)).squeeze(-1).sum(-1)
            w = solved[idx].float()
            nll = -(logp * w).sum() / w.sum().clamp(min=1.0)
            value = ac.value_head.module(hidden).squeeze(-1)
            value_mse = (value - returns[idx]).pow(2).mean()
            opt.zero_grad(set_to_none=True)
            (nll + 0.5 * value_mse).backward()
            torch.nn.utils.clip_grad_norm_(params, 0.5)
            opt.step()
            with torch.no_grad():
                hit = (logits.argmax(-1) == actions[idx]).all(-1).float()
                sums["accuracy"] += float((hit * w).sum() / w.sum().clamp(min=1.0))
            sums["nll"] += float(nll.detach())
            sums["value_mse"] += float(value_mse.detach())
            batches += 1
        history.append({k: v / batches for k, v in sums.items()})
        log.info("pretrain epoch %d: nll %.3f, value mse %.4f, all-dims accuracy %.3f", epoch + 1,
                 history[-1]["nll"], history[-1]["value_mse"], history[-1]["accuracy"])
    return {"steps": n, "episodes": demos.episodes, "solved": int(demos.success.sum()), "epochs": epochs,
            "seconds": time.perf_counter() - t0, "first": history[0], "last": history[-1],
            "return_std": float(returns.std()), "nats_uniform": float(demos.actions.shape[1] * math.log(5))}
