"""A reward built from named, weighted terms, with a per-term breakdown and the accumulated hold reward I_h."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from wbc.confio import deep_update, load_option
from wbc.rewards.terms import HOLD_TERMS, TERMS, StepContext

PRESET_KEYS = ("name", "joint_limit_mode", "clamp_mode", "clamp_eps_rad", "hold_time_s", "hold_distance_shape",
               "safety_threshold_m", "path_progress", "weights")


def load_preset(reward: str | Mapping[str, Any]) -> dict:
    """The reward variant `conf/reward/<name>.yaml` (or an already composed mapping), validated."""
    if isinstance(reward, str):
        preset = load_option("reward", reward)
    else:
        preset = deep_update({}, dict(reward))
    unknown = set(preset) - set(PRESET_KEYS)
    if unknown:
        raise ValueError(f"reward: unknown key(s) {sorted(unknown)}")
    validate_weights(preset.get("weights", {}))
    return preset


def validate_weights(weights: Mapping[str, Any]) -> None:
    for k, v in weights.items():
        if k not in TERMS:
            raise ValueError(f"reward.weights: unknown term {k!r} (known: {', '.join(TERMS)})")
        if v is not None and not isinstance(v, (int, float)):
            raise ValueError(f"reward.weights.{k}: {v!r} is not a number or null")


class RewardFn:
    """Sum of enabled terms; keeps I_h (the weighted hold reward accumulated since the EE entered the tolerance), a
    float for one sim or an [n] array for a batch (`reset(n)`)."""

    def __init__(self, weights: Mapping[str, float | None]) -> None:
        validate_weights(weights)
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
