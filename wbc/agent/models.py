"""The reference policy network (SPEC §7.1) as TorchRL modules.

Scan block (shared by front and rear scans) -> scan fusion -> combination block with the proprioceptive inputs ->
a policy head with 5 x 5 logits (one categorical per action dimension) and a value head. Leaky ReLU (slope 0.2)
everywhere, 'valid' convolutions with stride 1. 367,182 parameters with biases, as counted from the layer sizes.
Inputs are normalised inside the network with the env's Box bounds (SPEC §2): o_n = (o - (hi + lo)/2) / (hi - lo).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import distributions as D
from torch import nn
from torchrl.modules import ActorValueOperator, ProbabilisticActor, ValueOperator

N_SCAN = 201
N_PROPRIO = 10  # goal (3) + base velocity (3) + q (2) + dq (2)


@dataclass(frozen=True)
class NetConfig:
    """Layer sizes (SPEC §7.1); the defaults are the reference's."""

    conv: tuple[tuple[int, int], ...] = ((2, 11), (4, 7), (8, 3), (0, 3), (8, 7), (8, 5), (0, 3), (8, 3))
    scan_dense: tuple[int, ...] = (128, 64, 64)
    fusion: tuple[int, ...] = (128, 64, 64)
    combination: tuple[int, ...] = (512, 256, 256, 128, 128, 64, 64, 32)
    value_head: tuple[int, ...] = (64, 32, 16)
    policy_head: tuple[int, ...] = (64, 32)
    leaky_slope: float = 0.2


def _mlp(sizes: list[int], slope: float, last_activation: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if last_activation or i < len(sizes) - 2:
            layers.append(nn.LeakyReLU(slope))
    return nn.Sequential(*layers)


class ScanBlock(nn.Module):
    """Conv1D stack (a channel count of 0 means MaxPool with that kernel and stride) + dense layers."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        ch, length = 1, N_SCAN
        for out, k in cfg.conv:
            if out == 0:
                layers.append(nn.MaxPool1d(k, stride=k))
                length //= k
            else:
                layers += [nn.Conv1d(ch, out, k), nn.LeakyReLU(cfg.leaky_slope)]
                ch, length = out, length - k + 1
        self.conv = nn.Sequential(*layers, nn.Flatten())
        self.dense = _mlp([ch * length, *cfg.scan_dense], cfg.leaky_slope)
        self.out_dim = cfg.scan_dense[-1]

    def forward(self, scan: torch.Tensor) -> torch.Tensor:
        return self.dense(self.conv(scan.unsqueeze(-2)))


class Trunk(nn.Module):
    """Observation [..., 412] -> 32 features shared by the policy and value heads."""

    def __init__(self, obs_low: torch.Tensor, obs_high: torch.Tensor, cfg: NetConfig = NetConfig()) -> None:
        super().__init__()
        self.register_buffer("obs_mid", (obs_high + obs_low) / 2)
        self.register_buffer("obs_range", obs_high - obs_low)
        self.scan = ScanBlock(cfg)
        self.fusion = _mlp([2 * self.scan.out_dim, *cfg.fusion], cfg.leaky_slope)
        self.combination = _mlp([cfg.fusion[-1] + N_PROPRIO, *cfg.combination], cfg.leaky_slope)
        self.out_dim = cfg.combination[-1]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        o = (obs - self.obs_mid) / self.obs_range
        batch = o.shape[:-1]
        flat = o.reshape(-1, o.shape[-1])
        front, rear = flat[:, N_PROPRIO:N_PROPRIO + N_SCAN], flat[:, N_PROPRIO + N_SCAN:]
        scans = self.scan(torch.cat([front, rear], dim=0))  # one pass for both scans (shared weights)
        fused = self.fusion(torch.cat(scans.chunk(2, dim=0), dim=-1))
        out = self.combination(torch.cat([fused, flat[:, :N_PROPRIO]], dim=-1))
        return out.reshape(*batch, -1)


class PolicyHead(nn.Module):
    def __init__(self, in_dim: int, n_dims: int, n_bins: int, cfg: NetConfig = NetConfig()) -> None:
        super().__init__()
        self.n_dims, self.n_bins = n_dims, n_bins
        self.net = _mlp([in_dim, *cfg.policy_head, n_dims * n_bins], cfg.leaky_slope, last_activation=False)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.net(h).unflatten(-1, (self.n_dims, self.n_bins))


class MultiCategorical(D.Independent):
    """One categorical per action dimension: joint log-prob [B] and summed entropy (STACK_NOTES)."""

    def __init__(self, logits: torch.Tensor) -> None:
        super().__init__(D.Categorical(logits=logits), 1)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.base_dist.logits.argmax(-1)

    @property
    def mode(self) -> torch.Tensor:
        return self.deterministic_sample


@dataclass
class ActorCritic:
    """The modules of one shared-trunk actor-critic.

    `actor` (trunk -> "hidden" -> "logits" -> action) and `critic` (trunk -> "state_value") share the trunk's
    parameters. `value_head` reads "hidden" only: inside ClipPPOLoss the actor has just written "hidden" into the
    same tensordict, so the loss evaluates the trunk once instead of twice (half the learner time; gradients equal
    to the two-pass loss, tests/agent). GAE, which has no actor pass, uses the full `critic`.
    """

    module: ActorValueOperator
    actor: ProbabilisticActor
    critic: ValueOperator
    value_head: ValueOperator

    def parameters(self):
        return self.module.parameters()


def make_actor_critic(obs_low, obs_high, n_dims: int = 5, n_bins: int = 5, cfg: NetConfig = NetConfig()
                      ) -> ActorCritic:
    """Shared trunk ("hidden"), a ProbabilisticActor over "logits" (one categorical per dimension), a value head."""
    trunk = Trunk(torch.as_tensor(obs_low, dtype=torch.float32), torch.as_tensor(obs_high, dtype=torch.float32), cfg)
    common = TensorDictModule(trunk, in_keys=["observation"], out_keys=["hidden"])
    policy = ProbabilisticActor(
        TensorDictModule(PolicyHead(trunk.out_dim, n_dims, n_bins, cfg), in_keys=["hidden"], out_keys=["logits"]),
        in_keys=["logits"], distribution_class=MultiCategorical, return_log_prob=True)
    value = ValueOperator(_mlp([trunk.out_dim, *cfg.value_head, 1], cfg.leaky_slope, last_activation=False),
                          in_keys=["hidden"])
    module = ActorValueOperator(common, policy, value)
    return ActorCritic(module, module.get_policy_operator(), module.get_value_operator(),
                       ValueOperator(module.get_value_head().module, in_keys=["hidden"]))
