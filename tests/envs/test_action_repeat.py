"""`action_repeat`: one action held for k simulator steps equals k steps with that action, in a single env and in a
batch where some sims end part-way through the k steps (their later steps are undone)."""

import gymnasium as gym
import numpy as np
import pytest

import wbc  # noqa: F401
from wbc.envs.config import WBCEnvCfg
from wbc.envs.sims import SimBatch


def _held(env, a, k):
    """k steps of `a` on a repeat-1 env, stopping where the episode ends: (obs, summed reward, te, tr, info)."""
    total = 0.0
    for _ in range(k):
        o, r, te, tr, info = env.step(a)
        total += r
        if te or tr:
            break
    return o, total, te, tr, info


def test_a_repeated_action_is_that_many_steps_of_it():
    rep = gym.make("wbc/Gap-v0", cfg=WBCEnvCfg(scene="gap", action_repeat=3))
    one = gym.make("wbc/Gap-v0", cfg=WBCEnvCfg(scene="gap"))
    assert np.array_equal(rep.reset(seed=3)[0], one.reset(seed=3)[0])
    rng = np.random.default_rng(0)
    for _ in range(500):
        a = rng.integers(0, 5, 5)
        o1, r1, te1, tr1, i1 = rep.step(a)
        o2, r2, te2, tr2, i2 = _held(one, a, 3)
        assert np.array_equal(o1, o2) and r1 == pytest.approx(r2, abs=1e-9)
        assert (te1, tr1, i1["termination"]) == (te2, tr2, i2["termination"])
        if te1 or tr1:
            break
    assert te1 or tr1  # the random policy ends its episode (a collision) well within 500 actions
    rep.close()
    one.close()


def test_in_a_batch_a_sim_that_ends_mid_action_stops_there():
    cfg = WBCEnvCfg(scene="gap", action_repeat=4, timeout_s=0.6)  # 15 steps: timeouts inside a held action
    envs = [gym.make("wbc/Gap-v0", cfg=cfg).unwrapped for _ in range(2)]
    refs = [gym.make("wbc/Gap-v0", cfg=cfg.replace(action_repeat=1)) for _ in range(2)]
    batch = SimBatch(envs)  # first: a reset writes the episode's path state into the sim's batch
    for i, (e, r) in enumerate(zip(envs, refs)):
        e.reset(seed=10 + i)
        r.reset(seed=10 + i)
    envs[1].steps = 2  # sim 1 times out two steps before sim 0, inside one held action
    refs[1].unwrapped.steps = 2
    acts = np.array([[2, 3, 2, 1, 2], [3, 2, 2, 2, 1]])
    ended = np.zeros(2, dtype=bool)
    for _ in range(4):
        obs, rew, te, tr, info = batch.act(acts, check=True)
        for i in range(2):
            if ended[i]:
                continue
            o, r, te_i, tr_i, _ = _held(refs[i], acts[i], 4)
            assert np.array_equal(obs[i], o) and rew[i] == pytest.approx(r, abs=1e-9)
            assert (bool(te[i]), bool(tr[i])) == (te_i, tr_i)
            ended[i] = te_i or tr_i
        if ended.all():
            break
    assert ended.all() and envs[1].steps == 15 and envs[0].steps == 15  # each stopped on its own last step
    for e in envs + refs:
        e.close()


def test_bad_action_repeat_is_refused():
    with pytest.raises(ValueError, match="action_repeat"):
        WBCEnvCfg(scene="gap", action_repeat=0)
