"""A reverse start-state curriculum from the scripted controller's solved episodes (issue 12).

The library holds, for each solved scripted episode, its layout and the robot's (x, y, yaw, q1, q4) after every
step. With the curriculum at fraction f, a sim that resets draws a library episode and starts at a uniformly drawn
state in the last f of it (f = 0: the last state, the EE already on the goal; f = 1: anywhere, back to the spawn),
at rest. The fraction grows by `step` when the success rate (mean over sims of their last `window` episodes) reaches
`advance_at`, and falls back one step at `retreat_at` after an advance, like the tolerance ADR; at f >= 1 the
curriculum is done and the sims spawn as the paper's env does. The trainer composes it with the tolerance ADR: the
ADR acts only after the start curriculum is done. Evaluation never uses it.
"""

from __future__ import annotations

from typing import Iterable

from wbc.curriculum.adr import SuccessBuffers


class StartCurriculum(SuccessBuffers):
    def __init__(self, step: float, advance_at: float, retreat_at: float, window: int, num_sims: int,
                 enabled: bool = True) -> None:
        super().__init__(window, num_sims)
        self.step, self.advance_at, self.retreat_at = float(step), float(advance_at), float(retreat_at)
        self.enabled = bool(enabled)
        self.fraction = 0.0 if enabled else 1.0
        self.last_advance = False

    @property
    def done(self) -> bool:
        return self.fraction >= 1.0

    def update(self, episodes: Iterable[tuple[int, bool]]) -> float:
        """Record (sim, success) of one iteration's episodes, apply the rule once, return the fraction."""
        if self.done:
            return self.fraction
        self.record(episodes)
        if not all(self.buffers):  # every sim has finished an episode since the last change
            return self.fraction
        rate = self.success_rate
        if rate >= self.advance_at:
            self.fraction = round(min(1.0, self.fraction + self.step), 10)
            self.last_advance = True
        elif rate <= self.retreat_at and self.last_advance:
            self.fraction = round(max(0.0, self.fraction - self.step), 10)
            self.last_advance = False
        else:
            return self.fraction
        for b in self.buffers:
            b.clear()
        return self.fraction

    def state_dict(self) -> dict:
        return {"fraction": self.fraction, "last_advance": self.last_advance, "buffers": self._buffers_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_buffers(state["buffers"], "start")
        self.fraction, self.last_advance = float(state["fraction"]), bool(state["last_advance"])
