"""`WBCEnvCfg`: the one typed, frozen config of a sim, checked once (issue 9, item 2)."""

import dataclasses
import pickle

import gymnasium as gym
import pytest

import wbc.config
from wbc.envs.batched import make_batched_env
from wbc.envs.config import RewardCfg, WBCEnvCfg
from wbc.sim import scenes


def test_defaults_follow_the_scene_and_the_reward_variant():
    c = WBCEnvCfg()
    assert c.reward == RewardCfg.preset("clamp") and c.robot.joint_limit_mode == "clamp"
    assert c.scene_params == scenes.GapParams()
    t = WBCEnvCfg(scene="gap_test", reward=RewardCfg.preset("baseline"))
    assert t.scene_params == scenes.GapParams(**scenes.GAP_TEST) and t.robot.joint_limit_mode == "terminate"
    assert WBCEnvCfg(scene="corridor").scene_params == scenes.CorridorParams()


def test_frozen_comparable_and_picklable():
    c = WBCEnvCfg.from_kwargs(reward="baseline", tolerance_m=0.2, scene_params={"tunnel_width_m": (0.3, 0.4)})
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.tolerance_m = 0.1
    assert pickle.loads(pickle.dumps(c)) == c
    assert c.replace(tolerance_m=0.1).tolerance_m == 0.1 and c.tolerance_m == 0.2
    with pytest.raises(ValueError, match="tolerance_m"):
        c.replace(tolerance_m=-1.0)  # a changed copy is checked as a new config


def test_keyword_and_config_forms_build_the_same_sim():
    kw = gym.make("wbc/Corridor-v0", reward="baseline", tolerance_m=0.3).unwrapped
    cfg = WBCEnvCfg.from_kwargs(scene="corridor", prob_proceed=0.25, reward="baseline", tolerance_m=0.3)
    typed = gym.make("wbc/Corridor-v0", cfg=cfg).unwrapped
    assert kw.cfg == typed.cfg == cfg and typed.prob_proceed == 0.25  # the id's continuous-mode default
    assert kw.reset(seed=3)[0].tolist() == typed.reset(seed=3)[0].tolist()
    kw.close(), typed.close()


@pytest.mark.parametrize("make,match", [
    (lambda: gym.make("wbc/Gap-v0", cfg=WBCEnvCfg(), tolerance_m=0.1), "not both"),
    (lambda: gym.make("wbc/Gap-v0", cfg=WBCEnvCfg(scene="corridor")), "cfg.scene"),
    (lambda: WBCEnvCfg(reward=RewardCfg.preset("baseline"), robot=WBCEnvCfg().robot), "robot.joint_limit_mode"),
    (lambda: WBCEnvCfg(scene="corridor", scene_params=scenes.GapParams()), "scene_params"),
    (lambda: WBCEnvCfg(reward="clamp"), "RewardCfg"),
    (lambda: WBCEnvCfg(start_fraction=0.5), "start_library"),
    (lambda: WBCEnvCfg(render_mode="human"), "render_mode"),
    (lambda: WBCEnvCfg.from_kwargs(reward_weights={"time": float("inf")}), "reward.weights.time"),
    (lambda: WBCEnvCfg.from_kwargs(robot_params={"n_bins": 1}), "robot.n_bins"),
    (lambda: WBCEnvCfg.from_kwargs(goal_obs_noise=-1.0), "noise.goal_obs_std"),
])
def test_inconsistent_configs_are_one_line_errors(make, match):
    with pytest.raises(ValueError, match=match) as e:
        make()
    assert "\n" not in str(e.value)


def test_a_batch_checks_its_config_once(monkeypatch):
    calls = []
    original = RewardCfg.__post_init__
    monkeypatch.setattr(RewardCfg, "__post_init__", lambda self: (calls.append(1), original(self))[1])
    env = make_batched_env("wbc/Gap-v0", 4, {"reward": "baseline"})
    assert len(calls) == 1 and all(s.cfg is env.sims[0].cfg for s in env.sims)
    env.close()


def test_hydra_reward_schema_is_the_typed_reward_fields():
    typed = [(f.name, f.type) for f in dataclasses.fields(RewardCfg)]
    node = [(f.name, f.type) for f in dataclasses.fields(wbc.config.RewardCfg)]
    assert [n for n, _ in node] == [n for n, _ in typed]
    assert not wbc.config.RewardCfg.__dataclass_params__.frozen  # Hydra merges overrides into it
