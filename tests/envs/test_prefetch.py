"""wbc.envs.prefetch: the worker collects batch k+1 with the weights and env calls as they were when batch k
arrived, so the policy lags the learner by exactly one update, and a seeded run gives the same batches."""

from functools import partial

import pytest
import torch

from wbc.agent.models import actor_critic_for
from wbc.envs.batched import make_batched_env, make_worker_env
from wbc.envs.prefetch import PrefetchCollector

SIMS, STEPS = 2, 8


def _policy():
    probe = make_batched_env("wbc/Gap-v0", 1)
    ac = actor_critic_for(probe.sims[0], {"net": "mlp", "obs_norm": "running", "init": "orthogonal"})
    probe.close()
    return ac


def _force(ac, bin_: int) -> None:
    """Every action dimension picks `bin_` whatever the observation (the policy head's output layer)."""
    last = [m for m in ac.policy_net.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(-50.0)
        last.bias.view(-1, 5)[:, bin_] = 50.0


def _collector(ac, seed=0, tag=None):
    # 0.2 s episodes (5 steps): every sim ends an episode in every 8-step batch
    make = partial(make_worker_env, "wbc/Gap-v0", SIMS, {"tolerance_m": 0.5, "timeout_s": 0.2})
    return PrefetchCollector(make, ac.collector_policy, SIMS * STEPS, seed, tag=tag)


def test_each_batch_is_collected_with_the_weights_before_the_last_update():
    ac = _policy()
    version = {"v": 0}
    _force(ac, 0)
    c = _collector(ac, tag=lambda: version["v"])
    seen = []
    try:
        for k, batch in enumerate(c):
            assert batch.numel() == SIMS * STEPS
            seen.append((set(batch["action"].unique().tolist()), c.batch_tag))
            assert isinstance(c.rollout_s, float) and c.rollout_s > 0.0  # the worker's time for this batch
            if k == 3:
                break
            version["v"] = k + 1  # "update k": new weights, new tag, both for the next job sent
            _force(ac, k + 1)
            c.update_policy_weights_()
    finally:
        c.shutdown()
    # batch 0 and 1 were sent before the first update; batch k >= 1 carries update k - 1
    assert seen == [({0}, 0), ({0}, 0), ({1}, 1), ({2}, 2)]


def test_env_calls_reach_the_sims_one_job_later_and_a_seed_repeats_its_batches():
    def batches(seed):
        torch.manual_seed(0)  # the same network each time
        ac = _policy()
        c = _collector(ac, seed=seed)
        obs, tols = [], []
        try:
            for k, batch in enumerate(c):
                obs.append(batch["next", "observation"].clone())
                done = batch["next", "done"].squeeze(-1)
                tols.append(sorted(set(batch["next", "episode", "tolerance"][done].flatten().tolist())))
                c.env_call("set_tolerance", 0.25 + 0.125 * k)  # goes with job k + 2 (job k + 1 is in flight)
                if k == 4:
                    state = c.sims_state  # the sims at the start of the job in flight
                    break
        finally:
            c.shutdown()
        return obs, tols, state

    a, tols, state = batches(0)
    assert tols == [[0.5], [0.5], [0.25], [0.375], [0.5]]
    b, _, _ = batches(0)
    other, _, _ = batches(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, other))
    assert set(state) == {"one", "rng"} and len(state["one"]["sims"]) == SIMS


def test_a_worker_error_is_raised_in_the_trainer():
    ac = _policy()
    c = _collector(ac)
    try:
        c.env_call("no_such_method")  # goes with the first job
        with pytest.raises(RuntimeError, match="no_such_method"):
            next(iter(c))
    finally:
        c.shutdown()
