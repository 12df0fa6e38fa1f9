"""Reward scaling by the running standard deviation of the discounted return (`agent.reward_norm=running`).

Stable-Baselines3's `VecNormalize(norm_reward=True)` semantics: every sim keeps its discounted return
R_t = gamma R_{t-1} + r_t (reset to 0 after an episode ends); the running variance of all R_t seen so far scales
the rewards the learner sees, r_t / sqrt(var + eps), clipped at +-clip. Applied by the trainer to each collected
batch before GAE, so the env, the logged episode returns and the evaluation see the unscaled rewards.
"""

from __future__ import annotations

import torch

from wbc.agent.running import merge_moments


class RewardScaler:
    def __init__(self, gamma: float, clip: float = 10.0, eps: float = 1e-8) -> None:
        self.gamma, self.clip, self.eps = float(gamma), float(clip), float(eps)
        self.mean = torch.zeros((), dtype=torch.float64)
        self.var = torch.ones((), dtype=torch.float64)
        self.count = torch.tensor(1e-4, dtype=torch.float64)
        self._ret: torch.Tensor | None = None  # per-sim discounted return, carried across batches

    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """reward, done: [..., T, 1] in the collector's time order (last dim before the 1 is time); returns the
        scaled rewards, same shape, after updating the statistics with this batch's discounted returns."""
        r = reward.reshape(-1, reward.shape[-2]).to(torch.float64)
        d = done.reshape(-1, done.shape[-2])
        if self._ret is None or self._ret.shape[0] != r.shape[0]:
            self._ret = torch.zeros(r.shape[0], dtype=torch.float64)
        rets = torch.empty_like(r)
        ret = self._ret
        for t in range(r.shape[1]):
            ret = ret * self.gamma + r[:, t]
            rets[:, t] = ret
            ret = torch.where(d[:, t], torch.zeros_like(ret), ret)
        self._ret = ret
        self.mean, self.var, self.count = merge_moments(self.mean, self.var, self.count, rets.flatten())
        scaled = (r / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)
        return scaled.to(reward.dtype).reshape(reward.shape)

    def state_dict(self) -> dict:
        # the per-sim discounted returns too: a resume that continues the sims' episodes continues them
        return {"mean": self.mean, "var": self.var, "count": self.count, "ret": self._ret}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.var, self.count = (torch.as_tensor(state[k], dtype=torch.float64)
                                           for k in ("mean", "var", "count"))
        self._ret = state.get("ret")
