"""A reward built from named, weighted terms, with a per-term breakdown and the accumulated hold reward I_h."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from wbc.rewards.terms import HOLD_TERMS, TERMS, StepContext


class RewardFn:
    """Sum of enabled terms; keeps I_h (the weighted hold reward accumulated since the EE entered the tolerance), a
    float for one sim or an [n] array for a batch (`reset(n)`). `weights` are checked where they are configured
    (`wbc.envs.config.RewardCfg`: known terms, finite numbers); None and 0 drop a term."""

    def __init__(self, weights: Mapping[str, float | None]) -> None:
        self.weights = {k: float(v) for k, v in weights.items() if v is not None and v != 0}
        self.accumulated_hold: float | np.ndarray = 0.0

    def reset(self, n: int | None = None) -> None:
        self.accumulated_hold = 0.0 if n is None else np.zeros(n)

    def __call__(self, ctx: StepContext) -> tuple[float, dict[str, float]]:
        """Reward of one step and its breakdown {term: weighted value} (sums exactly to the reward); arrays in,
        arrays out."""
        terms = {k: w * TERMS[k](ctx) for k, w in self.weights.items()}
        hold = sum(terms.get(k, 0.0) for k in HOLD_TERMS)
        self.accumulated_hold = np.where(ctx.left_tolerance, 0.0, self.accumulated_hold + hold)
        reward = sum(terms.values())
        if np.ndim(reward) == 0:
            self.accumulated_hold = float(self.accumulated_hold)
            return float(reward), {k: float(v) for k, v in terms.items()}
        return reward, terms
