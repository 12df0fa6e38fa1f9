"""Automatic domain randomisation of the goal tolerance (SPEC §6, the seed's rule from its reference code).

Each sim keeps a ring buffer of its last `window` episode outcomes; the success rate is the mean over sims of their
buffer means. Once per PPO update (or every `update_every` updates): at >= `shrink_at` the tolerance shrinks by one
step (and that is remembered);
at <= `grow_at`, and only if a shrink is remembered, it grows back one step and the memory is cleared. The
tolerance stays within [end, start].

`update_every`: the reference decides once per 32,768-frame batch (16 sims x 2,048 steps), by when every sim's
5-episode buffer holds fresh outcomes. With small batches (2,048 frames) a decision every batch acts on outcomes
from before the last change and shrinks several steps in a row (measured: 0.5 -> 0.43 in 4 batches, then success
0.19); `update_every=16` restores the reference's cadence in frames.
"""

from __future__ import annotations

from collections import deque
from typing import Iterable


class SuccessBuffers:
    """Per-sim ring buffers of the last `window` episode outcomes; the success signal of both curricula."""

    def __init__(self, window: int, num_sims: int) -> None:
        self.buffers = [deque(maxlen=window) for _ in range(num_sims)]

    def record(self, episodes: Iterable[tuple[int, bool]]) -> None:
        """Add finished episodes as (sim index, success)."""
        for sim, success in episodes:
            self.buffers[sim].append(1.0 if success else 0.0)

    @property
    def success_rate(self) -> float | None:
        """Mean over sims (with at least one episode) of their buffer means; None before any episode."""
        means = [sum(b) / len(b) for b in self.buffers if b]
        return sum(means) / len(means) if means else None

    def _buffers_state(self) -> list[list[float]]:
        return [list(b) for b in self.buffers]

    def _load_buffers(self, values: list[list[float]], what: str) -> None:
        if len(values) != len(self.buffers):
            raise ValueError(f"{what} state has {len(values)} sims, this run has {len(self.buffers)}")
        for b, v in zip(self.buffers, values):
            b.clear()
            b.extend(float(x) for x in v)


class ToleranceADR(SuccessBuffers):
    def __init__(self, start_m: float = 0.5, end_m: float = 0.05, steps: int = 25, shrink_at: float = 0.63,
                 grow_at: float = 0.10, window: int = 5, num_sims: int = 1, enabled: bool = True,
                 update_every: int = 1) -> None:
        if not (start_m > 0 and end_m > 0):
            raise ValueError(f"adr: tolerances must be positive (start {start_m}, end {end_m})")
        if end_m > start_m:
            raise ValueError(f"adr.tolerance_end_m {end_m} > adr.tolerance_start_m {start_m}")
        if steps < 1 or window < 1 or num_sims < 1 or update_every < 1:
            raise ValueError(f"adr: steps ({steps}), window ({window}) and num_sims ({num_sims}) must be >= 1")
        if not 0.0 <= grow_at < shrink_at <= 1.0:
            raise ValueError(f"adr: need 0 <= grow_at ({grow_at}) < shrink_at ({shrink_at}) <= 1")
        self.start, self.end, self.steps = float(start_m), float(end_m), int(steps)
        self.delta = (self.start - self.end) / self.steps
        self.shrink_at, self.grow_at, self.window = float(shrink_at), float(grow_at), int(window)
        self.enabled = bool(enabled)
        self.update_every = int(update_every)
        self.calls = 0
        self.tolerance = self.start
        self.last_adaption = False
        super().__init__(self.window, num_sims)

    def update(self, episodes: Iterable[tuple[int, bool]] = ()) -> float:
        """Record the episodes of one PPO iteration, apply the rule once, return the (new) tolerance."""
        self.record(episodes)
        self.calls += 1
        rate = self.success_rate
        if not self.enabled or rate is None or self.calls % self.update_every:
            return self.tolerance
        if rate >= self.shrink_at:
            new = max(self.end, self.tolerance - self.delta)
            # round away float drift so 25 steps land exactly on the end value
            self.tolerance = round(new, 10)
            self.last_adaption = True
        elif rate <= self.grow_at and self.last_adaption:
            self.tolerance = round(min(self.start, self.tolerance + self.delta), 10)
            self.last_adaption = False
        return self.tolerance

    def state_dict(self) -> dict:
        return {"tolerance": self.tolerance, "last_adaption": self.last_adaption, "calls": self.calls,
                "buffers": self._buffers_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_buffers(state["buffers"], "adr")
        self.tolerance = float(state["tolerance"])
        self.last_adaption = bool(state["last_adaption"])
        self.calls = int(state.get("calls", 0))
