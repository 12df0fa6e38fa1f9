"""wbc: RL whole-body control of a mobile manipulator with joint clamping (Hadjivelichkov et al.)."""

import wbc.envs  # noqa: F401  (registers wbc/Corridor-v0, wbc/Gap-v0, wbc/GapTest-v0)

__version__ = "0.1.0"
