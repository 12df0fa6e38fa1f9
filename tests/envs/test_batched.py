import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from wbc.envs.batched import BatchedWBCEnv
from wbc.envs.wbc_env import TERMINATIONS


@pytest.fixture
def env():
    e = BatchedWBCEnv("wbc/Gap-v0", 3, {"reward": "baseline"}, seed=0)
    yield e
    e.close()


def test_specs(env):
    check_env_specs(env)
    assert env.batch_size == (3,)


def test_episode_statistics_match_the_rewards(env):
    td = env.rollout(400, break_when_any_done=False)
    done = td["next", "done"].squeeze(-1)
    assert done.any()
    for sim in range(3):
        ends = torch.nonzero(done[sim]).flatten().tolist()
        start = 0
        for end in ends:
            ep = td["next", "episode"][sim, end]
            rewards = td["next", "reward"][sim, start:end + 1].sum()
            assert float(ep["return"]) == pytest.approx(float(rewards), rel=1e-4, abs=1e-4)
            assert int(ep["length"]) == end - start + 1
            assert float(ep["terms"].sum()) == pytest.approx(float(ep["return"]), rel=1e-4, abs=1e-4)
            assert TERMINATIONS[int(ep["termination"])] in TERMINATIONS
            assert float(ep["tolerance"]) == pytest.approx(0.5)
            start = end + 1
    not_done = ~done
    assert float(td["next", "episode", "return"][not_done].abs().sum()) == 0.0


def test_same_seed_same_rollout():
    rolls = []
    for _ in range(2):
        e = BatchedWBCEnv("wbc/Gap-v0", 2, seed=5)
        torch.manual_seed(0)
        rolls.append(e.rollout(50, break_when_any_done=False)["next", "observation"])
        e.close()
    torch.testing.assert_close(rolls[0], rolls[1])


def test_set_tolerance_reaches_every_sim(env):
    env.set_tolerance(0.123)
    assert all(s.tolerance_m == 0.123 for s in env.sims)
    np.testing.assert_equal(env.get_tolerance(), 0.123)
