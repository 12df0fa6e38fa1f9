"""Running moments merged batch by batch (Chan et al.'s parallel formula, as Stable-Baselines3's RunningMeanStd)."""

from __future__ import annotations

import torch


def merge_moments(mean: torch.Tensor, var: torch.Tensor, count: torch.Tensor, x: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(mean, var, count) of everything seen so far, updated with the rows of `x` ([n, ...] or [n]); float64."""
    x = x.to(torch.float64)
    n = x.shape[0]
    b_mean, b_var = x.mean(0), x.var(0, unbiased=False)
    total = count + n
    delta = b_mean - mean
    new_var = (var * count + b_var * n + delta.square() * count * n / total) / total
    return mean + delta * n / total, new_var, total
