"""Reward terms (SPEC §4): each a pure function of one step's context returning a non-negative magnitude; the
weight in `conf/reward/*.yaml` carries the sign (Isaac Lab convention), and a null weight switches a term off.

The context's fields are scalars for one sim or [n] arrays for a batch of sims (Isaac Lab's terms take the env and
return one value per env); every term is written with numpy's elementwise operations, so both work."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepContext:
    """What the reward needs from one step; distances in metres, times in seconds."""

    dt_s: float
    timeout_s: float
    hold_time_s: float
    tolerance_m: float  # d_h (fields from here on: a float, or an [n] array for n sims)
    goal_dist_m: float  # d_g
    in_tolerance: bool
    left_tolerance: bool  # first step outside the tolerance after holding
    accumulated_hold: float  # I_h before this step
    path_dev_prev_m: float
    path_dev_m: float
    path_left_prev_m: float
    path_left_m: float
    path_left_init_m: float
    collision: bool
    joint_limit: bool
    success: bool
    safety_dist_m: float
    safety_threshold_m: float
    base_speed_mps: float
    hold_distance_shape: str = "linear"


def time(c: StepContext) -> float:
    """tau / T_t every step (w_t < 0 makes it a time penalty totalling w_t over a full timeout)."""
    return c.dt_s / c.timeout_s


def path_deviation(c: StepContext) -> np.ndarray:
    """Increase of the EE's distance to the HPF path this step (signed; w_pd < 0)."""
    return np.subtract(c.path_dev_m, c.path_dev_prev_m)


def path_progress(c: StepContext) -> np.ndarray:
    """Decrease of the remaining HPF path length this step, over its length at reset (signed; w_pt > 0)."""
    return np.subtract(c.path_left_prev_m, c.path_left_m) / np.maximum(c.path_left_init_m, 1e-6)


def _holding(c: StepContext) -> np.ndarray:
    return np.logical_and(c.in_tolerance, np.logical_not(c.success))


def hold_time(c: StepContext) -> np.ndarray:
    """tau / T_h for each step the EE holds within d_h of the goal (the success step itself pays D_h instead)."""
    return np.where(_holding(c), c.dt_s / c.hold_time_s, 0.0)


def hold_distance(c: StepContext) -> np.ndarray:
    """shape(d_g / d_h) * tau / T_h while holding: 1 - min(1, x) (paper) or (1 - x)^2 (reference code)."""
    x = np.minimum(1.0, np.divide(c.goal_dist_m, c.tolerance_m))
    shape = (1.0 - x) if c.hold_distance_shape == "linear" else (1.0 - x) ** 2
    return np.where(_holding(c), shape * c.dt_s / c.hold_time_s, 0.0)


def hold_refund(c: StepContext) -> np.ndarray:
    """I_h, the hold reward accumulated so far, on the first step that leaves the tolerance (weight -1)."""
    return np.where(c.left_tolerance, c.accumulated_hold, 0.0)


def collision(c: StepContext) -> np.ndarray:
    return np.where(c.collision, 1.0, 0.0)


def success(c: StepContext) -> np.ndarray:
    return np.where(c.success, 1.0, 0.0)


def joint_limit(c: StepContext) -> np.ndarray:
    return np.where(c.joint_limit, 1.0, 0.0)


def safety_margin(c: StepContext) -> np.ndarray:
    """tau * (1 - d_sm / d_th) * |v_base,xy| while the LIDAR clearance d_sm is within d_th (baseline only)."""
    with np.errstate(invalid="ignore"):
        value = c.dt_s * (1.0 - np.divide(c.safety_dist_m, c.safety_threshold_m)) * c.base_speed_mps
    return np.where(np.greater(c.safety_dist_m, c.safety_threshold_m), 0.0, value)


TERMS = {f.__name__: f for f in (time, path_deviation, path_progress, hold_time, hold_distance, hold_refund,
                                   collision, success, joint_limit, safety_margin)}
HOLD_TERMS = ("hold_time", "hold_distance")
