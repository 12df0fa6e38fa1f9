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


def _ppo_fast(*overrides):
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from wbc import config as schema

    schema.register()
    conf = str(Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        return OmegaConf.to_container(compose(config_name="config", overrides=[
            "budget=smoke", "agent=ppo_fast", "budget.sims_per_worker=4", "budget.steps_per_sim=64",
            *overrides]), resolve=True)


def _collect(learner, sim, steps: int = 64, n: int = 4):
    """A batch [n, steps] in the layout TorchRL's collector gives: observations near the sim's box, the learner's
    collector policy's actions and log-probs, random rewards, an episode end every 16 steps."""
    import torch
    from tensordict import TensorDict

    low = torch.as_tensor(sim.obs_norm_low, dtype=torch.float32)
    high = torch.as_tensor(sim.obs_norm_high, dtype=torch.float32)
    obs = low + (high - low) * torch.rand(n, steps + 1, len(low))
    td = TensorDict({"observation": obs[:, :-1]}, [n, steps])
    with torch.no_grad():
        learner.policy(td)
    done = torch.zeros(n, steps, 1, dtype=torch.bool)
    done[:, 15::16] = True
    td["next"] = TensorDict({"observation": obs[:, 1:], "reward": torch.randn(n, steps, 1), "done": done,
                             "terminated": done.clone()}, [n, steps])
    return td


def test_clipping_against_the_update_start_policy_is_ppo_on_a_fresh_batch_and_tracks_the_learner():
    """agent.proximal_policy=update_start: on a batch the current policy collected it is PPO, bit for bit; on a
    batch one update old (what budget.prefetch=true gives) each sample is weighted by pi / pi_behaviour of the
    policy as that update begins."""
    import torch

    from wbc.agent.learner import Sizes
    from wbc.envs.batched import make_batched_env

    probe = make_batched_env("wbc/Gap-v0", 1)
    sim = probe.sims[0]
    learners, params = {}, {}
    for prox in ("behaviour", "update_start"):
        cfg = _ppo_fast(f"agent.proximal_policy={prox}")
        torch.manual_seed(0)
        learners[prox] = ln = PPOLearner(cfg["agent"], sim, Sizes.of(cfg), torch.device("cpu"))
        stats = ln.update(_collect(ln, sim), 2.5e-4)
        params[prox] = [p.detach().clone() for p in ln.module.parameters()]
    probe.close()
    assert all(torch.equal(a, b) for a, b in zip(params["behaviour"], params["update_start"]))
    assert stats["train/proximal_weight_mean"] == 1.0 and stats["train/proximal_weight_max"] == 1.0

    ln = learners["update_start"]
    torch.manual_seed(1)
    stale = _collect(ln, sim)  # the policy after update 1 collects ...
    ln.update(_collect(ln, sim), 2.5e-4)  # ... then learns from a batch of its own
    flat = stale.reshape(-1)
    with torch.no_grad():  # the policy as the next update begins, on the stale batch's actions
        lp = ln.ac.loss_policy.get_dist(flat.select("observation")).log_prob(flat["action"])
    weight = (lp - flat["action_log_prob"]).exp()
    assert not torch.allclose(weight, torch.ones_like(weight))
    stats = ln.update(stale, 2.5e-4)
    assert stats["train/proximal_weight_mean"] == pytest.approx(float(weight.mean()), rel=1e-6)
    assert stats["train/proximal_weight_max"] == pytest.approx(float(weight.max()), rel=1e-6)


@pytest.mark.parametrize("recompute_gae", [False, True])
def test_minibatches_are_those_of_a_replay_buffer_holding_the_batch(recompute_gae):
    """The learner gathers its minibatches itself (index_select over the batch's columns) with TorchRL's
    SamplerWithoutReplacement: the rows, their order and the random draws are those of a ReplayBuffer holding the
    batch, emptied and refilled where the learner gathers the batch anew (each epoch with
    `recompute_gae_each_epoch`, else once per update), so seeded runs are those of the buffer-based learner."""
    import torch
    from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement

    from wbc.agent.learner import Sizes
    from wbc.envs.batched import make_batched_env

    probe = make_batched_env("wbc/Gap-v0", 1)
    sim = probe.sims[0]
    cfg = _ppo_fast("budget.epochs=3", "budget.minibatches=4", f"agent.recompute_gae_each_epoch={recompute_gae}")
    sizes = Sizes.of(cfg)
    torch.manual_seed(0)
    ln = PPOLearner(cfg["agent"], sim, sizes, torch.device("cpu"))
    batch = _collect(ln, sim)
    probe.close()
    flat = batch.reshape(-1)
    seen = []
    gather = ln._minibatch
    ln._minibatch = lambda columns, sampler: seen.append(gather(columns, sampler)) or seen[-1]
    torch.manual_seed(7)
    ln.update(batch.clone(), 2.5e-4)
    after = torch.rand(4)

    torch.manual_seed(7)
    buffer = ReplayBuffer(storage=LazyTensorStorage(sizes.frames_per_batch), sampler=SamplerWithoutReplacement(),
                          batch_size=sizes.minibatch_size)
    expected = []
    for epoch in range(sizes.epochs):
        if epoch == 0 or recompute_gae:
            buffer.empty()
            buffer.extend(flat.select("observation", "action"))
        expected += [buffer.sample() for _ in range(sizes.minibatches)]
    assert len(seen) == len(expected) == sizes.epochs * sizes.minibatches
    for got, want in zip(seen, expected):
        assert got.batch_size == want.batch_size
        assert torch.equal(got["observation"], want["observation"]) and torch.equal(got["action"], want["action"])
    assert torch.equal(torch.rand(4), after)  # the same random draws in between
    assert len({tuple(mb["action"][:, 0].tolist()) for mb in seen}) == len(seen)  # the draws do differ
