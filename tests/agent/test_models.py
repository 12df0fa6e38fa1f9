import contextlib
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from wbc.agent.models import make_actor_critic
from wbc.agent.ppo import PROXIMAL_WEIGHT, decoupled_minibatch, learning_rate, make_loss, proximal_log_probs

AGENT = dict(lr=2.5e-4, lr_end=2.0e-4, lr_schedule="piecewise", lr_hold_fraction=0.005, lr_decay_end_fraction=0.8,
             clip_epsilon=0.2, clip_value=False, gamma=0.999, gae_lambda=0.8, entropy_coef=0.00376, critic_coef=0.5,
             normalize_advantage=True)


@pytest.fixture
def ac():
    torch.manual_seed(0)
    return make_actor_critic(torch.zeros(412), torch.ones(412))


def test_parameter_count_matches_the_reference(ac):
    assert sum(p.numel() for p in ac.parameters()) == 367_182  # SPEC §7.1


def test_one_categorical_per_dimension(ac):
    td = TensorDict({"observation": torch.rand(7, 412)}, batch_size=[7])
    out = ac.actor(td)
    assert out["action"].shape == (7, 5) and out["action"].dtype == torch.int64
    assert out["logits"].shape == (7, 5, 5)
    assert out["action_log_prob"].shape == (7,)
    dist = ac.actor.get_dist(td)
    per_dim = torch.distributions.Categorical(logits=out["logits"])
    torch.testing.assert_close(dist.log_prob(out["action"]), per_dim.log_prob(out["action"]).sum(-1))
    torch.testing.assert_close(dist.entropy(), per_dim.entropy().sum(-1))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        greedy = ac.actor(TensorDict({"observation": td["observation"]}, batch_size=[7]))
    torch.testing.assert_close(greedy["action"], out["logits"].argmax(-1))
    assert ac.critic(td)["state_value"].shape == (7, 1)


@pytest.mark.parametrize("rows", [16, 512])
def test_multicategorical_is_torchs_independent_categorical_bit_for_bit(rows):
    """The lean distribution: the same values, gradients and random draws as Independent(Categorical(logits), 1)."""
    from torch.distributions import Categorical, Independent

    from wbc.agent.models import MultiCategorical

    raw = torch.randn(rows, 5, 5) * 3
    outs = []
    for make in (MultiCategorical, lambda lg: Independent(Categorical(logits=lg), 1)):
        logits = raw.clone().requires_grad_(True)
        torch.manual_seed(3)
        dist = make(logits)
        action, several = dist.sample(), dist.sample((4,))
        log_prob, entropy = dist.log_prob(action), dist.entropy()
        (log_prob.sum() + 0.1 * entropy.sum() + dist.log_prob(several).sum()).backward()
        outs.append((action, several, log_prob, entropy, dist.log_prob(several), logits.grad,
                     torch.tensor(dist.batch_shape), torch.tensor(dist.event_shape)))
    for mine, torchs in zip(*outs):
        assert torch.equal(mine, torchs)
    assert not torch.equal(outs[0][0], outs[0][1][0])  # the draws are random, not a constant


def _loss_batch(ac, n: int = 64) -> TensorDict:
    """Observations with the actor's actions and log-probs, random advantages and value targets."""
    td = TensorDict({"observation": torch.rand(n, 412)}, batch_size=[n])
    with torch.no_grad():
        ac.actor(td)
    td["advantage"] = torch.randn(n, 1)
    td["value_target"] = torch.randn(n, 1)
    return td


def _clip_ppo(actor, critic, clip_value: bool = False):
    """ClipPPOLoss with AGENT's settings over the given TensorDict modules, TorchRL's default functional mode."""
    from torchrl.objectives import ClipPPOLoss

    return ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=0.00376, critic_coeff=0.5,
                       loss_critic_type="l2", normalize_advantage=True, clip_value=0.2 if clip_value else None)


def _backward(ac, loss, td: TensorDict) -> TensorDict:
    """The loss's terms on a copy of `td`, their sum backpropagated into zeroed gradients."""
    ac.module.zero_grad()
    out = loss(td.clone())
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    return out


@pytest.mark.parametrize("net,clip_value", [("paper", False), ("mlp", False), ("mlp", True)])
def test_the_lean_loss_is_the_tensordict_actors_loss(net, clip_value):
    """`make_loss` (`LeanClipPPOLoss` on the plain-tensor `loss_policy`, `functional=False`) against ClipPPOLoss on
    the actor's TensorDict modules in TorchRL's default functional mode: every term the lean loss returns equal bit
    for bit, the same gradients and the same parameters in the same order (the optimiser's state in a checkpoint is
    per position)."""
    torch.manual_seed(0)
    ac = make_actor_critic(torch.zeros(412), torch.ones(412), net=net)
    td = _loss_batch(ac)
    if clip_value:  # the values the batch was collected with, apart from the critic's so that some are clipped
        td["state_value"] = ac.critic(td.clone())["state_value"].detach() + torch.randn(len(td), 1)
    lean, _ = make_loss(ac, {**AGENT, "clip_value": clip_value})
    plain = _clip_ppo(ac.actor, ac.value_head, clip_value)
    assert [id(p) for p in lean.parameters()] == [id(p) for p in plain.parameters()]
    outs, grads = [], []
    for loss in (lean, plain):
        outs.append(_backward(ac, loss, td))
        grads.append([p.grad.clone() for p in loss.parameters()])
    keys = {"loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx", "clip_fraction",
            "explained_variance"} | ({"value_clip_fraction"} if clip_value else set())
    assert set(outs[0]) == keys
    if clip_value:
        assert 0 < outs[1]["value_clip_fraction"] < 1
    for k in keys:
        torch.testing.assert_close(outs[0][k], outs[1][k], rtol=0, atol=0)
    for a, b in zip(*grads):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("net", ["paper", "mlp"])
def test_the_update_start_proximal_policy_is_torchrls_decoupled_objective(net):
    """`agent.proximal_policy=update_start` (the proximal policy's log-probs and weights computed once, the weights
    put on the standardised advantages) against ClipPPOLoss's own `delay_actor` (functional, its proximal copy set
    to the current parameters) on a batch collected by an older policy: the same loss terms and gradients."""
    from torchrl.objectives import ClipPPOLoss, HardUpdate

    torch.manual_seed(0)
    ac = make_actor_critic(torch.zeros(412), torch.ones(412), net=net, obs_norm="running")
    td = _loss_batch(ac)
    td["action_log_prob"] = td["action_log_prob"] + 0.3 * torch.randn(len(td))  # the behaviour policy: older
    agent = {**AGENT, "proximal_policy": "update_start"}
    lean, _ = make_loss(ac, agent)
    data = td.clone()
    data["action_log_prob"], data[PROXIMAL_WEIGHT] = proximal_log_probs(lean, data, None)
    reference = ClipPPOLoss(ac.loss_policy, ac.value_head, functional=True, delay_actor=True, clip_epsilon=0.2,
                            entropy_coeff=0.00376, critic_coeff=0.5, loss_critic_type="l2", normalize_advantage=True)
    HardUpdate(reference)  # copies the current parameters into the proximal policy
    outs, grads = [], []
    for loss, batch in ((lean, decoupled_minibatch(lean, data, True)), (reference, td)):
        outs.append(_backward(ac, loss, batch))
        grads.append([p.grad.clone() for p in loss.parameters()])
    assert outs[1]["clip_fraction"] > 0 or outs[1]["mean_ratio"] != 1  # the batch is off-policy
    for k in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "clip_fraction"):
        torch.testing.assert_close(outs[0][k], outs[1][k], rtol=1e-5, atol=1e-7)
    for a, b in zip(*grads):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-7)


def test_single_trunk_pass_loss_has_the_two_pass_gradients(ac):
    td = _loss_batch(ac)
    fast, _ = make_loss(ac, AGENT)
    slow = _clip_ppo(ac.actor, ac.critic)
    grads = []
    for loss in (fast, slow):
        _backward(ac, loss, td)
        grads.append(torch.cat([p.grad.flatten() for p in ac.parameters()]))
    torch.testing.assert_close(grads[0], grads[1], atol=1e-6, rtol=1e-5)
    assert {id(p) for p in fast.parameters()} == {id(p) for p in ac.parameters()}  # the optimiser moves the policy


def test_learning_rate_schedule():
    # SPEC §7.2: lr = clip(2.5e-4 + 6.289e-5 (f - 0.995), 2e-4, 2.5e-4), f = 1 - progress
    for p in (0.0, 0.003, 0.1, 0.4, 0.79, 0.9, 1.0):
        f = 1 - p
        ref = min(max(2.5e-4 + 6.289e-5 * (f - 0.995), 2.0e-4), 2.5e-4)
        assert learning_rate(p, AGENT) == pytest.approx(ref, rel=2e-3)
    assert learning_rate(0.5, {**AGENT, "lr_schedule": "constant"}) == 2.5e-4
    assert not math.isnan(learning_rate(0.005, AGENT))


def test_ppo_steps_move_the_collectors_policy_towards_advantaged_actions(ac):
    """The trainer's optimiser (over `loss.parameters()`) must update the very modules the collector samples from,
    in the direction of the advantage: actions with bin 4 on dimension 0 get A = +1, all others A = -1."""
    from wbc.agent.ppo import make_optimizer

    n = 256
    obs = torch.rand(n, 412)
    td = TensorDict({"observation": obs}, batch_size=[n])
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # the collectors' default
        ac.actor(td)
    assert td["action"][:, 0].unique().numel() == 5  # one sample per row, not one action broadcast
    td["advantage"] = torch.where(td["action"][:, :1] == 4, 1.0, -1.0)
    td["value_target"] = torch.zeros(n, 1)
    loss_fn, _ = make_loss(ac, AGENT)
    opt = make_optimizer(loss_fn.parameters(), dict(AGENT, lr=1e-3, adam_eps=1e-5))

    def p_bin4() -> float:
        with torch.no_grad():
            return torch.softmax(ac.actor(TensorDict({"observation": obs}, batch_size=[n]))["logits"][:, 0], -1)[
                :, 4].mean().item()

    before = p_bin4()
    for _ in range(20):
        out = loss_fn(td.clone())
        opt.zero_grad()
        (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
        opt.step()
    after = p_bin4()
    assert 0.1 < before < 0.3  # about uniform over 5 bins at initialisation
    # the clipped surrogate lets the ratio of an A > 0 sample grow to about 1 + clip (0.2) on a fixed batch
    assert 1.15 * before < after < 1.6 * before, (before, after)


def test_scan_block_channels_last_layout_is_the_reference_arithmetic():
    """`ScanBlock.forward` (1 x k conv2d on channels-last tensors, activation after the pool) against the Conv1d
    stack it is built from: fp32 outputs and every parameter's gradient agree to float rounding; under bf16
    autocast the outputs stay within bf16 rounding of each other."""
    from wbc.agent.models import NetConfig, ScanBlock

    torch.manual_seed(0)
    block = ScanBlock(NetConfig())
    scan = torch.randn(64, 201)
    ref, fast = block.forward_1d(scan), block(scan)
    torch.testing.assert_close(fast, ref, rtol=1e-5, atol=1e-6)
    g_ref = torch.autograd.grad(ref.square().sum(), list(block.parameters()))
    g_fast = torch.autograd.grad(fast.square().sum(), list(block.parameters()))
    for a, b in zip(g_fast, g_ref):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        ref16, fast16 = block.forward_1d(scan).float(), block(scan).float()
    assert (fast16 - ref16).abs().max() <= 0.02 * ref.abs().max()
    # a batch of one (the gym env's policy) and an odd batch go through the same reshape
    torch.testing.assert_close(block(scan[:1]), ref[:1], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("net", ["paper", "mlp"])
@pytest.mark.parametrize("mode", [None, ExplorationType.RANDOM, ExplorationType.DETERMINISTIC])
def test_collector_policy_equals_the_actor(net, mode):
    torch.manual_seed(0)
    ac = make_actor_critic(-torch.ones(412), torch.ones(412), net=net)
    obs = torch.rand(16, 412) * 2 - 1
    outs = []
    for policy in (ac.actor, ac.collector_policy):
        torch.manual_seed(7)  # the same random draws for both
        with torch.no_grad(), (set_exploration_type(mode) if mode is not None else contextlib.nullcontext()):
            outs.append(policy(TensorDict({"observation": obs.clone()}, batch_size=[16])))
    ref, fast = outs
    for key in ("logits", "action", "action_log_prob"):
        assert torch.equal(ref[key], fast[key]), key
    if mode is ExplorationType.RANDOM:
        torch.manual_seed(8)
        with torch.no_grad(), set_exploration_type(mode):
            other = ac.collector_policy(TensorDict({"observation": obs.clone()}, batch_size=[16]))
        assert not torch.equal(other["action"], fast["action"])  # it really samples
    assert set(ac.collector_policy.out_keys) <= set(ac.actor.out_keys)
