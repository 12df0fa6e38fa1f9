"""The env reproduces the golden trajectories recorded from the per-sim code it replaced (issue 9).

Tolerances: observations (float32) to 1e-5 absolute, rewards and reward terms to 1e-9 absolute, observation
checksums to 1e-9 relative; terminated / truncated / termination reason / success exactly. The array code does the
same float64 operations in a different order in a few places (vectorised sin/cos and hypot), which moves values by
an ulp or so; nothing that is learned can tell.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import record as golden  # noqa: E402

OBS_ATOL, VALUE_ATOL, CHECKSUM_RTOL = 1e-5, 1e-9, 1e-9


def load(env_id: str, reward: str) -> dict:
    with np.load(golden.fixture_path(env_id, reward)) as f:
        return {k: f[k] for k in f.files}


class Replay:
    """Collects the same per-step records as the fixture, for one sim."""

    def __init__(self, term_names):
        self.term_names = list(term_names)
        self.rows = {k: [] for k in ("reward", "terms", "terminated", "truncated", "termination", "success",
                                     "checksum")}
        self.obs, self.reset_checksum = [], []

    def add(self, t, obs, r, te, tr, info):
        self.rows["reward"].append(r)
        self.rows["terms"].append([info["reward_terms"][k] for k in self.term_names])
        self.rows["terminated"].append(te)
        self.rows["truncated"].append(tr)
        self.rows["termination"].append(golden.TERMINATION_CODES.index(info["termination"]))
        self.rows["success"].append(info["is_success"])
        self.rows["checksum"].append(golden.obs_checksums(obs))
        if t % golden.OBS_EVERY == 0:
            self.obs.append(obs)

    def check(self, g: dict) -> None:
        for k in ("terminated", "truncated", "termination", "success"):
            got = np.asarray(self.rows[k])
            bad = np.flatnonzero(got != g[k])
            assert bad.size == 0, f"{k} differs first at step {bad[0]}: {got[bad[0]]} vs {g[k][bad[0]]}"
        np.testing.assert_allclose(self.rows["reward"], g["reward"], rtol=0, atol=VALUE_ATOL)
        np.testing.assert_allclose(self.rows["terms"], g["terms"], rtol=0, atol=VALUE_ATOL)
        np.testing.assert_allclose(self.rows["checksum"], g["checksum"], rtol=CHECKSUM_RTOL, atol=1e-9)
        np.testing.assert_allclose(self.reset_checksum, g["reset_checksum"], rtol=CHECKSUM_RTOL, atol=1e-9)
        np.testing.assert_allclose(np.asarray(self.obs), g["obs"], rtol=0, atol=OBS_ATOL)


@pytest.mark.parametrize("env_id,reward", golden.CONFIGS)
def test_gym_env_reproduces_golden_trajectory(env_id, reward):
    g = load(env_id, reward)
    assert (g["termination"] > 0).sum() >= 4  # the fixture holds several episodes with resets
    env = gym.make(env_id, disable_env_checker=True, **golden.env_kwargs(env_id, reward))
    rep = Replay(g["term_names"])
    obs, _ = env.reset(seed=int(g["seed"]))
    rep.reset_checksum.append(golden.obs_checksums(obs))
    for t, a in enumerate(g["actions"]):
        if t == golden.STEPS // 2:
            env.unwrapped.set_tolerance(0.15)
        obs, r, te, tr, info = env.step(a)
        rep.add(t, obs, r, te, tr, info)
        if te or tr:
            obs, _ = env.reset()
            rep.reset_checksum.append(golden.obs_checksums(obs))
    env.close()
    rep.check(g)


@pytest.mark.parametrize("env_id,reward", [("wbc/Gap-v0", "clamp"), ("wbc/Corridor-v0", "baseline")])
def test_batch_reproduces_golden_trajectory_in_any_row(env_id, reward):
    """The golden sim stepped as row 1 of a 5-sim batch (the broad phase on) beside sims taking random actions:
    same trajectory, so actions, noise and resets reach the right sim and batching changes nothing."""
    from wbc.envs.sims import BROAD_PHASE_MIN_SIMS, TERMINATIONS, SimBatch

    g = load(env_id, reward)
    n, row = max(5, BROAD_PHASE_MIN_SIMS), 1
    sims = [gym.make(env_id, disable_env_checker=True, **golden.env_kwargs(env_id, reward)).unwrapped
            for _ in range(n)]
    batch = SimBatch(sims)
    rep = Replay(g["term_names"])
    for i, s in enumerate(sims):
        o, _ = s.reset(seed=int(g["seed"]) if i == row else 100 + i)
        if i == row:
            rep.reset_checksum.append(golden.obs_checksums(o))
    rng = np.random.default_rng(0)
    for t, a in enumerate(g["actions"]):
        if t == golden.STEPS // 2:
            sims[row].set_tolerance(0.15)
        actions = rng.integers(0, 5, (n, 5))
        actions[row] = a
        obs, r, te, tr, info = batch.step(actions)
        code = int(info["termination"][row])
        rep.add(t, obs[row], float(r[row]), bool(te[row]), bool(tr[row]),
                {"reward_terms": dict(zip(batch.term_names, info["terms"][row])),
                 "termination": TERMINATIONS[code - 1] if code else "", "is_success": bool(info["success"][row])})
        for i in np.flatnonzero(te | tr):
            o, _ = sims[i].reset()
            if i == row:
                rep.reset_checksum.append(golden.obs_checksums(o))
    for s in sims:
        s.close()
    rep.check(g)
