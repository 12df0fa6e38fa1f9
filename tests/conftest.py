import os

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import wbc  # noqa: E402,F401  (registers the env ids)


@pytest.fixture
def make_env():
    """Factory that closes every env it made."""
    envs = []

    def _make(env_id="wbc/Gap-v0", **kwargs):
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield _make
    for env in envs:
        env.close()


@pytest.fixture
def rng():
    return np.random.default_rng(0)
