"""Running observation statistics, reward scaling, the MLP network and the learner's precision."""

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from wbc.agent.models import RunningNorm, make_actor_critic
from wbc.agent.ppo import make_loss, pick_precision
from wbc.agent.reward_scaling import RewardScaler

AGENT = dict(clip_epsilon=0.2, clip_value=False, gamma=0.99, gae_lambda=0.95, entropy_coef=0.00376, critic_coef=0.5,
             normalize_advantage=True)


def test_running_norm_matches_the_moments_of_everything_seen():
    g = torch.Generator().manual_seed(0)
    data = [torch.randn(n, 3, generator=g) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([2.0, -1.0, 7.0])
            for n in (10, 300, 57)]
    norm = RunningNorm(3, clip=10.0)
    for d in data:
        norm.update(d)
    everything = torch.cat(data).double()
    # the statistics start as a pseudo-sample of weight 1e-4 with mean 0 and variance 1 (SB3's RunningMeanStd)
    w0, n = 1e-4, everything.shape[0]
    mean = everything.sum(0) / (n + w0)
    var = (w0 * (1 + mean.square()) + (everything - mean).square().sum(0)) / (n + w0)
    torch.testing.assert_close(norm.mean, mean, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(norm.var, var, rtol=1e-10, atol=1e-12)
    z = norm(everything.float())
    torch.testing.assert_close(z.mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(z.std(0, unbiased=False), torch.ones(3), atol=2e-3, rtol=0)  # the prior, again
    assert norm(torch.full((1, 3), 1e6)).max().item() == 10.0  # clipped


def test_reward_scaler_divides_by_the_std_of_the_discounted_return():
    gamma = 0.9
    # 2 sims x 4 steps; sim 0's episode ends at t = 1
    r = torch.tensor([[1.0, 2.0, 3.0, 4.0], [0.5, 0.5, 0.5, 0.5]]).unsqueeze(-1)
    d = torch.zeros_like(r, dtype=torch.bool)
    d[0, 1] = True
    sc = RewardScaler(gamma, clip=100.0)
    out = sc(r, d)
    # returns by hand: sim 0: 1, 2.9, (reset) 3, 6.7; sim 1: 0.5, 0.95, 1.355, 1.7195
    rets = np.array([1, 2.9, 3, 6.7, 0.5, 0.95, 1.355, 1.7195])
    n0 = 1e-4  # the statistics' initial count (mean 0, var 1)
    mean = rets.sum() / (n0 + 8)
    var = (n0 * 1 + rets.var() * 8 + (rets.mean()) ** 2 * n0 * 8 / (n0 + 8)) / (n0 + 8)
    assert mean == pytest.approx(float(sc.mean), rel=1e-9)
    assert var == pytest.approx(float(sc.var), rel=1e-9)
    torch.testing.assert_close(out, r / math.sqrt(var + 1e-8))
    # the per-sim return carries into the next batch (sim 1's episode goes on), and the clip applies
    sc2 = RewardScaler(gamma, clip=0.1)
    sc2(r, d)
    assert sc2._ret.tolist() == pytest.approx([6.7, 1.7195])
    assert sc2(r, d).abs().max().item() == pytest.approx(0.1)
    state = sc.state_dict()
    fresh = RewardScaler(gamma)
    fresh.load_state_dict(state)
    assert float(fresh.var) == float(sc.var) and float(fresh.count) == float(sc.count)


def test_mlp_net_is_sb3s_layout_with_orthogonal_init():
    torch.manual_seed(0)
    ac = make_actor_critic(torch.zeros(412), torch.ones(412), net="mlp", obs_norm="running", init="orthogonal")
    # policy 412-64-64-25 and value 412-64-64-1, separate: (412*64+64 + 64*64+64) * 2 + 64*25+25 + 64+1
    assert sum(p.numel() for p in ac.parameters()) == (412 * 64 + 64 + 64 * 64 + 64) * 2 + 64 * 25 + 25 + 65
    out_layer = ac.policy_net.net[-1]
    assert out_layer.weight.abs().max().item() < 0.05 and out_layer.bias.abs().max().item() == 0.0
    w = ac.policy_net.net[0].weight
    torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(64), atol=1e-4, rtol=0)  # orthogonal rows, gain sqrt(2)
    td = TensorDict({"observation": torch.randn(6, 412)}, batch_size=[6])
    out = ac.actor(td)
    assert out["logits"].shape == (6, 5, 5) and out["action_log_prob"].shape == (6,)
    torch.testing.assert_close(ac.logits(td["observation"]), out["logits"])
    assert ac.critic(td)["state_value"].shape == (6, 1)
    # the statistics live in the state dict, so checkpoints and evaluation carry them
    ac.obs_norm.update(torch.randn(100, 412) * 3 + 1)
    keys = [k for k in ac.module.state_dict() if k.endswith(("mean", "var", "count"))]
    assert len(keys) == 3
    twin = make_actor_critic(torch.zeros(412), torch.ones(412), net="mlp", obs_norm="running", init="orthogonal")
    twin.module.load_state_dict(ac.module.state_dict())
    torch.testing.assert_close(twin.logits(td["observation"]), ac.logits(td["observation"]))


def _grads(ac, td, dtype):
    loss_fn, _ = make_loss(ac, AGENT)
    ac.module.zero_grad()
    ctx = torch.autocast("cpu", dtype=dtype) if dtype is not None else torch.autocast("cpu", enabled=False)
    with ctx:
        out = loss_fn(td.clone())
    assert out["loss_objective"].dtype == torch.float32  # losses stay in fp32 under autocast
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    return torch.cat([p.grad.flatten() for p in ac.parameters()])


def test_bf16_gradients_agree_with_fp32_on_a_fixed_batch():
    """One PPO update's gradient, paper network: bf16 autocast vs fp32, cosine >= 0.99, norms within 5 %."""
    torch.manual_seed(0)
    ac = make_actor_critic(torch.zeros(412), torch.ones(412))
    n = 512
    td = TensorDict({"observation": torch.rand(n, 412)}, batch_size=[n])
    with torch.no_grad():
        ac.actor(td)
    td["action"] = torch.randint(0, 5, (n, 5))
    td["action_log_prob"] = ac.actor.get_dist(td).log_prob(td["action"]).detach()
    td["advantage"] = torch.randn(n, 1)
    td["value_target"] = torch.randn(n, 1)
    g32 = _grads(ac, td, None)
    g16 = _grads(ac, td, torch.bfloat16)
    cos = torch.nn.functional.cosine_similarity(g32, g16, dim=0).item()
    rel = (g16.norm() / g32.norm()).item()
    assert cos >= 0.99, cos
    assert abs(rel - 1) <= 0.05, rel


def test_precision_choice():
    assert pick_precision("fp32", torch.device("cpu")) is None
    assert pick_precision("bf16", torch.device("cpu")) is torch.bfloat16
    assert pick_precision("auto", torch.device("cuda")) is torch.bfloat16
    assert pick_precision("auto", torch.device("cpu")) in (None, torch.bfloat16)
