"""Gymnasium ids. Bump the version on any change to the MDP (observation, action, reward, dynamics)."""

import gymnasium as gym

ENV_IDS = {
    "wbc/Corridor-v0": {"scene": "corridor", "prob_proceed": 0.25},
    "wbc/Gap-v0": {"scene": "gap"},
    "wbc/GapTest-v0": {"scene": "gap_test"},
}


def register_all() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="wbc.envs.wbc_env:WBCEnv", kwargs=kwargs, disable_env_checker=False)
