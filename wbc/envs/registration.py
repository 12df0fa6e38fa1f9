"""Gymnasium ids. Bump the version on any change to the MDP (observation, action, reward, dynamics).

Each id is a scene with its defaults (Corridor-env runs the continuous mode, SPEC §5.1).
`gym.make(id, **kwargs)` builds a `WBCEnvCfg` from those defaults and the keywords; `gym.make(id, cfg=cfg)` takes a
ready config, whose scene must be the id's."""

from functools import partial

import gymnasium as gym

from wbc.envs.config import ENV_IDS, as_env_cfg


def make(env_id: str, cfg=None, **kwargs):
    """The entry point of every id: `WBCEnv(cfg)`, or `WBCEnv` of the id's defaults with the keywords on top."""
    from wbc.envs.wbc_env import WBCEnv  # pybullet: imported when an env is made, not when the ids register

    if cfg is not None and kwargs:
        raise ValueError(f"{env_id}: pass a cfg or keywords, not both (got cfg and {sorted(kwargs)})")
    return WBCEnv(as_env_cfg(env_id, cfg if cfg is not None else kwargs))


def register_all() -> None:
    for env_id in ENV_IDS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=partial(make, env_id), disable_env_checker=False)
