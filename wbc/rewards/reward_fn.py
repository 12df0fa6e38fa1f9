"""A reward built from named, weighted terms, with a per-term breakdown and the accumulated hold reward I_h."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import yaml

from wbc.rewards.terms import HOLD_TERMS, TERMS, StepContext

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
PRESET_KEYS = ("name", "joint_limit_mode", "clamp_mode", "clamp_eps_rad", "hold_time_s", "hold_distance_shape",
               "safety_threshold_m", "weights")


def _load_yaml(path: Path) -> dict:
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    merged: dict = {}
    for entry in data.pop("defaults", []):
        if entry == "_self_":
            continue
        _deep_update(merged, _load_yaml(path.with_name(f"{entry}.yaml")))
    _deep_update(merged, data)
    return merged


def _deep_update(dst: dict, src: Mapping) -> dict:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _deep_update(dst[k], v)
        else:
            dst[k] = v
    return dst


def load_preset(reward: str | Mapping[str, Any]) -> dict:
    """The reward variant `conf/reward/<name>.yaml` (or an already composed mapping), validated."""
    if isinstance(reward, str):
        path = CONF_DIR / "reward" / f"{reward}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in (CONF_DIR / "reward").glob("*.yaml"))
            raise ValueError(f"reward: unknown variant {reward!r} (known: {', '.join(known)})")
        preset = _load_yaml(path)
    else:
        preset = _deep_update({}, dict(reward))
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
    """Sum of enabled terms; keeps I_h (the weighted hold reward accumulated since the EE entered the tolerance)."""

    def __init__(self, weights: Mapping[str, float | None]) -> None:
        validate_weights(weights)
        self.weights = {k: float(v) for k, v in weights.items() if v is not None and v != 0}
        self.accumulated_hold = 0.0

    def reset(self) -> None:
        self.accumulated_hold = 0.0

    def __call__(self, ctx: StepContext) -> tuple[float, dict[str, float]]:
        """Reward of one step and its breakdown {term: weighted value} (sums exactly to the reward)."""
        terms = {k: w * TERMS[k](ctx) for k, w in self.weights.items()}
        if ctx.left_tolerance:
            self.accumulated_hold = 0.0
        else:
            self.accumulated_hold += sum(terms.get(k, 0.0) for k in HOLD_TERMS)
        return float(sum(terms.values())), terms
