import torch
from torchrl.collectors import Collector

from wbc.agent.models import make_actor_critic
from wbc.envs.batched import make_batched_env


def test_collector_samples_an_action_per_sim_and_step():
    """The trainer's collector must explore with independent samples: outside a collector TorchRL's actor returns
    the mode, and a near-uniform initial policy then gives every sim the same action."""
    torch.manual_seed(0)
    env = make_batched_env("wbc/Gap-v0", 4, {"lidar_params": {"noise": False}}, seed=0)
    low, high = env.observation_spec["observation"].space.low[0], env.observation_spec["observation"].space.high[0]
    ac = make_actor_critic(low, high)
    collector = Collector(env, ac.actor, frames_per_batch=32, total_frames=32, split_trajs=False,
                          auto_register_policy_transforms=False)
    batch = next(iter(collector))
    collector.shutdown()
    actions = batch["action"]  # [4 sims, 8 steps, 5]
    assert actions.shape == (4, 8, 5)
    distinct_rows = {tuple(a.tolist()) for a in actions.reshape(-1, 5)}
    assert len(distinct_rows) > 24  # 32 draws from 5^5 joint actions: almost all distinct when sampled
    lp = ac.actor.get_dist(batch.reshape(-1)).log_prob(actions.reshape(-1, 5))
    torch.testing.assert_close(lp, batch["action_log_prob"].reshape(-1))
