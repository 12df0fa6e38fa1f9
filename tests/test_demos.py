"""Pretraining from scripted demonstrations (wbc.demos)."""

import numpy as np
import pytest
import torch

from wbc.agent.models import actor_critic_for
from wbc.agent.reward_scaling import RewardScaler
from wbc.envs.config import WBCEnvCfg
from wbc.evaluation import rollouts
from wbc.demos import Demos, discounted_returns, fit_statistics, pretrain, record_demos

AGENT = {"net": "mlp", "obs_norm": "running", "init": "orthogonal", "mlp_hidden": [64, 64]}


def test_discounted_returns_restart_at_every_episode():
    r = np.array([1.0, 1.0, 1.0, 2.0, 2.0])
    ep = np.array([0, 0, 0, 1, 1])
    assert discounted_returns(r, ep, 0.5).tolist() == [1.75, 1.5, 1.0, 3.0, 2.0]


def test_recorded_transitions_replay_the_episode():
    """The recorded actions, stepped again from the same reset seed, give the recorded rewards: each observation is
    the one its action was chosen on."""
    import gymnasium as gym

    (res,) = rollouts("wbc/Gap-v0", {"prob_proceed": 0.0}, 0.5, [7], "scripted", None, 1, record_transitions=True)
    obs, acts, rews = res.transitions
    assert len(obs) == len(acts) == len(rews) == res.steps and rews.sum() == pytest.approx(res.ret)
    env = gym.make("wbc/Gap-v0", cfg=WBCEnvCfg(tolerance_m=0.5))
    o, _ = env.reset(seed=7)
    # observation noise is drawn from the env's generator, so the first observation repeats exactly
    assert np.array_equal(o, obs[0])
    replay = [env.step(a)[1] for a in acts]
    assert np.allclose(replay, rews)
    env.close()


def test_pretrain_fits_the_solved_episodes_actions(tmp_path):
    import gymnasium as gym

    demos = record_demos("wbc/Gap-v0", {"prob_proceed": 0.0}, 2, 11, 0.5, 1)
    demos.save(tmp_path / "d.npz")
    demos = Demos.load(tmp_path / "d.npz")
    assert demos.obs.shape == (len(demos.actions), 412) and demos.success.any()
    env = gym.make("wbc/Gap-v0").unwrapped
    torch.manual_seed(0)
    ac = actor_critic_for(env, AGENT)
    obs, acts = torch.from_numpy(demos.obs), torch.from_numpy(demos.actions)

    def nll():
        with torch.no_grad():
            lp = torch.log_softmax(ac.logits(obs), -1).gather(-1, acts.unsqueeze(-1)).sum((-1, -2))
        return float(-lp.mean())

    before = nll()
    scaler = RewardScaler(0.99)
    fit_statistics(ac, demos, scaler)
    stats = pretrain(ac, demos, gamma=0.99, reward_scaler=scaler, epochs=25, minibatch=256, lr=1e-3, seed=0)
    assert nll() < 0.6 * before and stats["last"]["nll"] < stats["first"]["nll"]
    # the observation statistics and the reward scaler start from the demonstrations
    assert float(ac.obs_norm.count) == pytest.approx(len(obs), abs=1e-3) and float(scaler.count) > len(obs) - 1
    env.close()


def test_dagger_labels_with_the_controller_and_with_expert_prob_1_is_the_controller(tmp_path):
    import gymnasium as gym

    from wbc.demos import record_dagger

    env = gym.make("wbc/Gap-v0").unwrapped
    torch.manual_seed(0)
    ac = actor_critic_for(env, AGENT)
    ck = tmp_path / "p.pt"
    torch.save({"config": {"agent": AGENT}, "model": ac.module.state_dict()}, ck)
    scripted = record_demos("wbc/Gap-v0", {"prob_proceed": 0.0}, 1, 21, 0.5, 1)
    same = record_dagger("wbc/Gap-v0", {"prob_proceed": 0.0}, str(ck), 1, 21, 0.5, 1, expert_prob=1.0)
    assert np.array_equal(same.actions, scripted.actions) and np.allclose(same.rewards, scripted.rewards)
    assert same.imitate.all()  # every labelled step is imitated, solved or not
    learner = record_dagger("wbc/Gap-v0", {"prob_proceed": 0.0}, str(ck), 1, 21, 0.5, 1, expert_prob=0.0)
    # the near-uniform policy drives elsewhere, so its states and hence the labels differ from the controller's run
    assert len(learner.obs) != len(scripted.obs) or not np.array_equal(learner.obs, scripted.obs)
    both = scripted + learner
    assert both.episodes == 2 and both.episode[-1] == 1 and len(both.imitate) == len(both.obs)
    env.close()
