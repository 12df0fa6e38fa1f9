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

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from wbc.curriculum.adr import SuccessBuffers


@dataclass
class StartLibrary:
    scenes: list  # wbc.sim.scenes.Scene per episode
    states: list[np.ndarray]  # [T_i + 1, 5] per episode

    def save(self, path: Path) -> None:
        tmp = Path(path).with_name(Path(path).name + ".tmp")
        with open(tmp, "wb") as f:
            pickle.dump({"scenes": self.scenes, "states": self.states}, f)
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> "StartLibrary":
        with open(path, "rb") as f:  # written by this package (record_library), never a downloaded file
            data = pickle.load(f)
        return cls(data["scenes"], data["states"])

    def sample(self, rng: np.random.Generator, fraction: float) -> tuple[object, np.ndarray]:
        """(scene, robot state) of a start in the last `fraction` of a random episode."""
        k = int(rng.integers(len(self.states)))
        states = self.states[k]
        last = len(states) - 1
        back = int(np.floor(rng.uniform(0.0, min(1.0, fraction)) * last + 0.5))
        return self.scenes[k], states[last - back]


def record_library(env_id: str, env_kwargs: dict, episodes: int, seed: int, tolerance_m: float,
                   workers: int) -> StartLibrary:
    """Roll out the scripted controller (through wbc.evaluation) and keep the solved episodes."""
    from wbc.evaluation import rollouts

    results = rollouts(env_id, env_kwargs, tolerance_m, list(range(seed, seed + episodes)), "scripted", None,
                       workers, record_states=True)
    solved = [r for r in results if r.success]
    if not solved:
        raise RuntimeError(f"start curriculum: the scripted controller solved none of {episodes} episodes of {env_id}")
    return StartLibrary([r.scene for r in solved], [r.states for r in solved])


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
