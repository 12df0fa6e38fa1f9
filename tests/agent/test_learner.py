import types

import pytest

from wbc.agent.learner import KL_LR_SCALE_RANGE, KL_LR_STEP, PPOLearner


def _learner(desired_kl):
    """The two attributes `adapt_lr` reads and writes, without building a network and a sim."""
    return types.SimpleNamespace(agent={"desired_kl": desired_kl}, lr_scale=1.0)


def test_the_kl_adaptive_lr_steps_down_above_twice_the_target_and_up_below_half_within_its_range():
    ln = _learner(0.01)
    PPOLearner.adapt_lr(ln, 0.03)
    assert ln.lr_scale == pytest.approx(1 / KL_LR_STEP)
    PPOLearner.adapt_lr(ln, 0.015)  # inside [target / 2, 2 x target]: unchanged
    assert ln.lr_scale == pytest.approx(1 / KL_LR_STEP)
    PPOLearner.adapt_lr(ln, 0.001)
    assert ln.lr_scale == pytest.approx(1.0)
    PPOLearner.adapt_lr(ln, 0.001)  # never above the schedule's lr
    assert ln.lr_scale == KL_LR_SCALE_RANGE[1]
    for _ in range(50):
        PPOLearner.adapt_lr(ln, 1.0)
    assert ln.lr_scale == KL_LR_SCALE_RANGE[0]


def test_the_kl_adaptive_lr_off_changes_nothing():
    ln = _learner(None)
    PPOLearner.adapt_lr(ln, 1.0)
    assert ln.lr_scale == 1.0
