"""The reverse start curriculum's library (wbc.curriculum.starts): solved scripted episodes a sim can start in.

Recorded by the trainer through `wbc.demos.record_library`; read by `WBCEnv.reset` when its start fraction is
below 1.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np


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
