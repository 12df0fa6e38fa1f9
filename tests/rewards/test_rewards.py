import dataclasses

import pytest

from wbc.rewards import terms
from wbc.envs.config import RewardCfg
from wbc.rewards.reward_fn import RewardFn
from wbc.rewards.terms import StepContext

BASE = StepContext(dt_s=0.04, timeout_s=120.0, hold_time_s=1.0, tolerance_m=0.2, goal_dist_m=1.0, in_tolerance=False,
                   left_tolerance=False, accumulated_hold=0.0, path_dev_prev_m=0.1, path_dev_m=0.12,
                   path_left_prev_m=2.0, path_left_m=1.9, path_left_init_m=4.0, collision=False, joint_limit=False,
                   success=False, safety_dist_m=1.0, safety_threshold_m=0.3, base_speed_mps=0.1)


def ctx(**kw):
    return dataclasses.replace(BASE, **kw)


def test_presets_match_the_seed_appendix():
    clamp, base = RewardCfg.preset("clamp"), RewardCfg.preset("baseline")
    assert clamp.weights == {"time": -15.0, "path_deviation": -10.0, "path_progress": 50.0, "hold_time": 20.0,
                                "hold_distance": 40.0, "hold_refund": -1.0, "collision": -60.0, "success": 10.0,
                                "joint_limit": None, "safety_margin": None}
    assert base.weights["joint_limit"] == -20.0 and base.weights["safety_margin"] == -1.0
    assert {k: v for k, v in base.weights.items() if k not in ("joint_limit", "safety_margin")} == \
        {k: v for k, v in clamp.weights.items() if k not in ("joint_limit", "safety_margin")}
    assert clamp.joint_limit_mode == "clamp" and base.joint_limit_mode == "terminate"
    assert clamp.hold_time_s == base.hold_time_s == 1.0


def test_terms_hand_computed():
    c = ctx()
    assert terms.time(c) == pytest.approx(0.04 / 120.0)
    assert terms.path_deviation(c) == pytest.approx(0.02)
    assert terms.path_progress(c) == pytest.approx(0.1 / 4.0)
    assert terms.hold_time(c) == 0.0 and terms.hold_distance(c) == 0.0
    held = ctx(in_tolerance=True, goal_dist_m=0.05)
    assert terms.hold_time(held) == pytest.approx(0.04)
    assert terms.hold_distance(held) == pytest.approx((1 - 0.25) * 0.04)
    assert terms.hold_distance(dataclasses.replace(held, hold_distance_shape="quadratic")) == \
        pytest.approx(0.75 ** 2 * 0.04)
    assert terms.hold_time(ctx(in_tolerance=True, success=True)) == 0.0
    assert terms.safety_margin(c) == 0.0
    assert terms.safety_margin(ctx(safety_dist_m=0.1)) == pytest.approx(0.04 * (1 - 0.1 / 0.3) * 0.1)
    assert terms.hold_refund(ctx(left_tolerance=True, accumulated_hold=3.5)) == 3.5
    assert terms.collision(ctx(collision=True)) == 1.0 and terms.success(ctx(success=True)) == 1.0


def test_weighted_sum_and_breakdown():
    fn = RewardFn(RewardCfg.preset("baseline").weights)
    c = ctx(collision=True, safety_dist_m=0.15)
    r, br = fn(c)
    assert r == pytest.approx(sum(br.values()))
    expected = {"time": -15 * 0.04 / 120, "path_deviation": -10 * 0.02, "path_progress": 50 * 0.025,
                "hold_time": 0.0, "hold_distance": 0.0, "hold_refund": 0.0, "collision": -60.0, "success": 0.0,
                "joint_limit": 0.0, "safety_margin": -1 * 0.04 * 0.5 * 0.1}
    assert br == pytest.approx(expected)


def test_accumulated_hold_is_refunded_on_leaving():
    fn = RewardFn(RewardCfg.preset("clamp").weights)
    total = 0.0
    for _ in range(5):
        _, br = fn(ctx(in_tolerance=True, goal_dist_m=0.1))
        total += br["hold_time"] + br["hold_distance"]
    assert fn.accumulated_hold == pytest.approx(5 * (20 * 0.04 + 40 * 0.5 * 0.04))
    _, br = fn(ctx(left_tolerance=True, accumulated_hold=fn.accumulated_hold))
    assert br["hold_refund"] == pytest.approx(-total)
    assert fn.accumulated_hold == 0.0


def test_null_weight_switches_a_term_off():
    fn = RewardFn({"time": -15.0, "collision": None})
    _, br = fn(ctx(collision=True))
    assert set(br) == {"time"}


@pytest.mark.parametrize("bad,match", [({"weights": {"speed": 1.0}}, "speed"),
                                       ({"weights": {"time": "x"}}, "reward.weights.time"),
                                       ({"weights": {"time": float("nan")}}, "reward.weights.time"),
                                       ({"colour": 1}, "colour"), ({"hold_time_s": 0}, "reward.hold_time_s"),
                                       ({"joint_limit_mode": "soft"}, "reward.joint_limit_mode"),
                                       ({"path_progress": "straight"}, "reward.path_progress"),
                                       ({"hold_distance_shape": 3}, "reward.hold_distance_shape")])
def test_bad_presets(bad, match):
    with pytest.raises(ValueError, match=match) as e:
        RewardCfg.from_mapping({"name": "x", **bad})
    assert "\n" not in str(e.value)


def test_unknown_variant():
    with pytest.raises(ValueError, match="nope"):
        RewardCfg.preset("nope")
