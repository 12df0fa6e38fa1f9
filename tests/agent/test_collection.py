from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from wbc import config as schema
from wbc.agent.models import make_actor_critic
from wbc.envs.batched import make_batched_env
from wbc.train import _collector

CONF = str(Path(__file__).resolve().parents[2] / "conf")


def test_collector_samples_an_action_per_sim_and_step():
    """The trainer's collector must explore with independent samples: outside a collector TorchRL's actor returns
    the mode, and a near-uniform initial policy then gives every sim the same action."""
    schema.register()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = OmegaConf.to_container(compose(config_name="config", overrides=[
            "budget=smoke", "budget.num_workers=1", "budget.sims_per_worker=4", "env.lidar.noise=false"]),
            resolve=True)
    torch.manual_seed(0)
    probe = make_batched_env(cfg["env"]["id"], 1)
    sim = probe.sims[0]
    ac = make_actor_critic(sim.obs_norm_low, sim.obs_norm_high)  # as the trainer builds it
    probe.close()
    collector = _collector(cfg, ac.actor, frames_per_batch=32, total_frames=32, seed=0)
    batch = next(iter(collector))
    collector.shutdown()
    actions = batch["action"]  # [4 sims, 8 steps, 5]
    assert actions.shape == (4, 8, 5)
    distinct_rows = {tuple(a.tolist()) for a in actions.reshape(-1, 5)}
    assert len(distinct_rows) > 24  # 32 draws from 5^5 joint actions: almost all distinct when sampled
    lp = ac.actor.get_dist(batch.reshape(-1)).log_prob(actions.reshape(-1, 5))
    torch.testing.assert_close(lp, batch["action_log_prob"].reshape(-1))


def test_running_statistics_reach_the_collector_workers():
    """agent.obs_norm=running: the statistics are buffers of the policy; after `update_policy_weights_` every
    worker process must normalise with the trainer's new statistics, or stored log-probs would be wrong."""
    from wbc.agent.models import actor_critic_for

    schema.register()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = OmegaConf.to_container(compose(config_name="config", overrides=[
            "budget=smoke", "agent=ppo_fast", "budget.num_workers=2", "budget.sims_per_worker=2"]), resolve=True)
    torch.manual_seed(0)
    probe = make_batched_env(cfg["env"]["id"], 1)
    ac = actor_critic_for(probe.sims[0], cfg["agent"])
    probe.close()
    collector = _collector(cfg, ac.actor, frames_per_batch=16, total_frames=32, seed=0)
    try:
        batches = iter(collector)
        first = next(batches)
        ac.obs_norm.update(torch.randn(100, 412) * 5 + 3)
        collector.update_policy_weights_()
        second = next(batches)
    finally:
        collector.shutdown()
    # for the MLP net "hidden" is the normalised observation the workers' policy computed
    assert not torch.allclose(second["hidden"], second["observation"].clamp(-10, 10))
    torch.testing.assert_close(second["hidden"], ac.obs_norm(second["observation"]))
    assert first["hidden"].shape == (2, 2, 4, 412)
