"""Actor-critic networks as TorchRL modules: the reference network (SPEC §7.1) and a small-MLP alternative.

`net="paper"` (the reference): scan block (shared by front and rear scans) -> scan fusion -> combination block with
the proprioceptive inputs -> a policy head with 5 x 5 logits (one categorical per action dimension) and a value
head. Leaky ReLU (slope 0.2) everywhere, 'valid' convolutions with stride 1. 367,182 parameters with biases, as
counted from the layer sizes.

`net="mlp"`: separate policy and value MLPs (default 64 x 64, tanh) on the whole 412-vector, the layout of
Stable-Baselines3's `MlpPolicy`, which learns Gap-env in ~2M frames here (docs/training.md).

Observations are normalised inside the network, so checkpoints carry the statistics and evaluation needs nothing
else: `obs_norm="box"` with the env's Box bounds (SPEC §2): o_n = (o - (hi + lo)/2) / (hi - lo); `obs_norm="running"`
with a running mean and variance that the trainer updates from each collected batch (clipped at +-`obs_clip`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.nn.probabilistic import InteractionType, interaction_type
from torch import distributions as D
from torch.distributions.utils import lazy_property
from torch import nn
from torch.nn import functional as F
from torchrl.modules import ActorValueOperator, ProbabilisticActor, ValueOperator

from wbc.agent.choices import INITS, NETS, OBS_NORMS  # noqa: F401  (this module's options)
from wbc.agent.running import merge_moments
from wbc.agent.scan_kernel import conv_params, fused_forward, layer_table, leaky_slope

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


def _plain_cpu(t: torch.Tensor) -> bool:
    """A CPU tensor with its own storage: not a vmap / functorch wrapper, a fake tensor or a tensor subclass
    (the fused kernel reads the memory through numpy)."""
    return (type(t) is torch.Tensor and t.device.type == "cpu" and not torch.compiler.is_compiling()
            and not torch._C._functorch.is_functorch_wrapped_tensor(t))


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
        self.table, self.n_acts = layer_table(self.conv, N_SCAN)
        self.slope = leaky_slope(self.conv)
        self.fused_inference = True  # without autograd on CPU, the conv stack runs as one fused kernel

    def forward(self, scan: torch.Tensor) -> torch.Tensor:
        """scan [N, 201] -> [N, out_dim], with the reference's parameters and arithmetic, laid out for speed
        (experiments/bench/scan_block.py measures both against `forward_1d`):

        - each Conv1d / MaxPool1d runs as a 1 x k conv2d / max_pool2d on a channels-last [N, C, 1, L] tensor:
          oneDNN's channels-last kernels for 2-8 channels beat its 1-D ones over forward + backward;
        - a LeakyReLU followed by a MaxPool runs after the pool, on a third of the elements: the activation is
          strictly increasing, so max(f(x)) = f(max(x)) and the gradient goes to the same element;
        - without autograd on CPU (the collector's and evaluation's policy calls, GAE's values) the conv stack runs
          as one fused kernel (`wbc.agent.scan_kernel`, fp32, 1.2-4x faster than the calls below at 16-4,096 scans),
          unless `fused_inference` is set False."""
        if self.fused_inference and not torch.is_grad_enabled() and _plain_cpu(scan):
            return self.dense(fused_forward(scan, conv_params(self.conv), self.table, self.n_acts, self.slope))
        h = scan.reshape(-1, 1, 1, scan.shape[-1])
        mods = list(self.conv)
        i = 0
        while i < len(mods):
            m = mods[i]
            if isinstance(m, nn.Conv1d):
                h = F.conv2d(h, m.weight.unsqueeze(2).contiguous(memory_format=torch.channels_last), m.bias)
            elif isinstance(m, nn.LeakyReLU) and i + 1 < len(mods) and isinstance(mods[i + 1], nn.MaxPool1d):
                p = mods[i + 1]
                h = m(F.max_pool2d(h, (1, p.kernel_size), (1, p.stride)))
                i += 1
            elif isinstance(m, nn.MaxPool1d):
                h = F.max_pool2d(h, (1, m.kernel_size), (1, m.stride))
            elif isinstance(m, nn.Flatten):
                h = h.flatten(1)  # (C, L) order, as the 1-D stack flattens
            else:
                h = m(h)
            i += 1
        return self.dense(h)

    def forward_1d(self, scan: torch.Tensor) -> torch.Tensor:
        """The same block through its Conv1d modules as written (the reference the 2-D path is tested against)."""
        return self.dense(self.conv(scan.unsqueeze(-2)))


class BoxNorm(nn.Module):
    """o_n = (o - (hi + lo) / 2) / (hi - lo) with the env's fixed observation bounds (SPEC §2, the reference)."""

    def __init__(self, obs_low: torch.Tensor, obs_high: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("obs_mid", (obs_high + obs_low) / 2)
        self.register_buffer("obs_range", obs_high - obs_low)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mid) / self.obs_range

    def update(self, obs: torch.Tensor) -> None:
        """Fixed bounds: nothing to learn."""


class RunningNorm(nn.Module):
    """o_n = clip((o - mean) / sqrt(var + eps), -clip, clip) with running statistics over every observation seen.

    Stable-Baselines3's `VecNormalize` semantics (its `RunningMeanStd`: count starts at eps, batches merged with
    Chan's parallel formula), but updated by the trainer once per batch after the PPO epochs, so that the batch is
    learned from with the statistics it was collected with (stored log-probs stay exact)."""

    def __init__(self, dim: int, clip: float, eps: float = 1e-8) -> None:
        super().__init__()
        self.clip, self.eps = clip, eps
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mean, std = self.mean.to(obs.dtype), torch.sqrt(self.var + self.eps).to(obs.dtype)
        return ((obs - mean) / std).clamp(-self.clip, self.clip)

    @torch.no_grad()
    def update(self, obs: torch.Tensor) -> None:
        mean, var, count = merge_moments(self.mean, self.var, self.count, obs.reshape(-1, obs.shape[-1]))
        self.mean.copy_(mean)
        self.var.copy_(var)
        self.count.copy_(count)


class Trunk(nn.Module):
    """Observation [..., 412] -> 32 features shared by the policy and value heads (the reference network)."""

    def __init__(self, norm: nn.Module, cfg: NetConfig = NetConfig()) -> None:
        super().__init__()
        self.norm = norm
        self.scan = ScanBlock(cfg)
        self.fusion = _mlp([2 * self.scan.out_dim, *cfg.fusion], cfg.leaky_slope)
        self.combination = _mlp([cfg.fusion[-1] + N_PROPRIO, *cfg.combination], cfg.leaky_slope)
        self.out_dim = cfg.combination[-1]

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        for name in ("obs_mid", "obs_range"):  # checkpoints written before the normaliser was its own module
            if prefix + name in state_dict:
                state_dict[prefix + "norm." + name] = state_dict.pop(prefix + name)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        o = self.norm(obs)
        batch = o.shape[:-1]
        flat = o.reshape(-1, o.shape[-1])
        front, rear = flat[:, N_PROPRIO:N_PROPRIO + N_SCAN], flat[:, N_PROPRIO + N_SCAN:]
        scans = self.scan(torch.cat([front, rear], dim=0))  # one pass for both scans (shared weights)
        fused = self.fusion(torch.cat(scans.chunk(2, dim=0), dim=-1))
        out = self.combination(torch.cat([fused, flat[:, :N_PROPRIO]], dim=-1))
        return out.reshape(*batch, -1)


class Float32Out(nn.Module):
    """Runs `net` and returns float32: under bf16 autocast the distribution and the losses stay in fp32."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        for key in [k for k in state_dict if k.startswith(prefix) and not k.startswith(prefix + "net.")]:
            state_dict[prefix + "net." + key[len(prefix):]] = state_dict.pop(key)  # checkpoints from before the wrapper
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).float()


class PolicyHead(nn.Module):
    """features -> logits [..., n_dims, n_bins] (float32)."""

    def __init__(self, net: nn.Module, n_dims: int, n_bins: int) -> None:
        super().__init__()
        self.n_dims, self.n_bins = n_dims, n_bins
        self.net = net

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.net(h).float().unflatten(-1, (self.n_dims, self.n_bins))


def _tanh_mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def orthogonal_init(net: nn.Sequential, out_gain: float) -> None:
    """Orthogonal weights (gain sqrt(2) for hidden layers, `out_gain` for the last), zero biases: the init of
    Stable-Baselines3's and CleanRL's PPO (0.01 for the policy output, 1 for the value output)."""
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    for i, m in enumerate(linears):
        nn.init.orthogonal_(m.weight, gain=out_gain if i == len(linears) - 1 else math.sqrt(2))
        nn.init.zeros_(m.bias)


class MultiCategorical(D.Distribution):
    """One categorical per action dimension over logits [..., dims, bins]: joint log-prob [...] and summed entropy
    (STACK_NOTES).

    The arithmetic of `Independent(Categorical(logits), 1)` op for op (normalised logits, softmax probs, the same
    `torch.multinomial` draw, the same gather and sums), so values, gradients and random draws are bit for bit
    theirs (tests/agent/test_models.py), without their per-call argument and sample validation and wrapper
    layers: 1.2-1.6x less time per call at the collector's 16 rows and the loss's 512 (beside a training)."""

    arg_constraints: dict = {}

    def __init__(self, logits: torch.Tensor) -> None:
        self.logits = logits - logits.logsumexp(dim=-1, keepdim=True)
        super().__init__(logits.shape[:-2], logits.shape[-2:-1], validate_args=False)

    @lazy_property
    def probs(self) -> torch.Tensor:
        return F.softmax(self.logits, dim=-1)

    def sample(self, sample_shape=torch.Size()) -> torch.Tensor:
        with torch.no_grad():
            probs_2d = self.probs.reshape(-1, self.logits.shape[-1])
            draws = torch.multinomial(probs_2d, torch.Size(sample_shape).numel(), True).T
            return draws.reshape(self._extended_shape(torch.Size(sample_shape)))

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        value, log_pmf = torch.broadcast_tensors(value.long().unsqueeze(-1), self.logits)
        return log_pmf.gather(-1, value[..., :1]).squeeze(-1).sum(-1)

    def entropy(self) -> torch.Tensor:
        logits = torch.clamp(self.logits, min=torch.finfo(self.logits.dtype).min)
        return -(logits * self.probs).sum(-1).sum(-1)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.logits.argmax(-1)

    @property
    def mode(self) -> torch.Tensor:
        return self.deterministic_sample


class SamplingPolicy(TensorDictModuleBase):
    """The collector's policy: "observation" -> "logits", "action", "action_log_prob", computed as
    `ActorCritic.actor` computes them (the same modules, the same distribution, the same random draws in the same
    order; tests/agent/test_models.py holds them equal) but as plain tensor calls: the actor's nested TensorDict
    modules cost more per step than the network itself at the collector's batch sizes. It does not write "hidden",
    which the loss recomputes anyway."""

    def __init__(self, common_net: nn.Module, policy_net: nn.Module, default: InteractionType) -> None:
        super().__init__()
        self.common_net, self.policy_net = common_net, policy_net
        self.default_interaction_type = default
        self.in_keys = ["observation"]
        self.out_keys = ["logits", "action", "action_log_prob"]

    def forward(self, tensordict):
        logits = self.policy_net(self.common_net(tensordict.get("observation")))
        dist = MultiCategorical(logits)
        kind = interaction_type() or self.default_interaction_type
        if kind is InteractionType.RANDOM:
            action = dist.sample()
        elif kind in (InteractionType.DETERMINISTIC, InteractionType.MODE):
            action = dist.deterministic_sample
        else:
            raise ValueError(f"SamplingPolicy: interaction type {kind} is not defined for categorical actions")
        tensordict.set("logits", logits)
        tensordict.set("action", action)
        tensordict.set("action_log_prob", dist.log_prob(action))
        return tensordict


class LossPolicy(TensorDictModuleBase):
    """ClipPPOLoss's actor: `get_dist(td)` through the same modules as `ActorCritic.actor` (the same distribution)
    as plain tensor calls, writing "hidden" for the value head that the loss runs next. TorchRL's loss takes any
    module with `get_dist`; the actor's nested TensorDict modules cost more per minibatch than a 64 x 64 MLP's
    forward (benchmarks.md)."""

    def __init__(self, common_net: nn.Module, policy_net: nn.Module) -> None:
        super().__init__()
        self.common_net, self.policy_net = common_net, policy_net
        self.in_keys = ["observation"]
        self.out_keys = ["hidden", "logits"]

    def get_dist(self, tensordict) -> MultiCategorical:
        hidden = self.common_net(tensordict.get("observation"))
        # a call without autograd after the loss's own (TorchRL's `delay_actor` proximal policy, which
        # tests/agent/test_models.py uses) must not replace the "hidden" the value head backpropagates through
        if torch.is_grad_enabled() or "hidden" not in tensordict.keys():
            tensordict.set("hidden", hidden)
        return MultiCategorical(self.policy_net(hidden))

    def forward(self, tensordict):
        tensordict.set("logits", self.get_dist(tensordict).logits)
        return tensordict


@dataclass
class ActorCritic:
    """The modules of one actor-critic.

    `actor` (common -> "hidden" -> "logits" -> action) and `critic` (common -> "state_value") share the common
    module: the paper's trunk, or for `net="mlp"` only the normaliser ("hidden" is the normalised observation).
    `value_head` reads "hidden" only: inside ClipPPOLoss the actor has just written "hidden" into the same
    tensordict, so the loss evaluates the common module once instead of twice (half the learner time; gradients
    equal to the two-pass loss, tests/agent). GAE, which has no actor pass, uses the full `critic`.
    """

    module: ActorValueOperator
    actor: ProbabilisticActor
    critic: ValueOperator
    value_head: ValueOperator
    obs_norm: nn.Module
    common_net: nn.Module
    policy_net: nn.Module
    collector_policy: SamplingPolicy  # the actor as plain tensor calls (same outputs and random draws as `actor`)
    loss_policy: LossPolicy  # the actor's distribution as plain tensor calls, for ClipPPOLoss

    def parameters(self):
        return self.module.parameters()

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        """obs [N, 412] -> logits [N, dims, bins] straight through the nn modules (no TensorDict per step)."""
        return self.policy_net(self.common_net(obs))


def make_actor_critic(obs_low, obs_high, n_dims: int = 5, n_bins: int = 5, cfg: NetConfig = NetConfig(), *,
                      net: str = "paper", obs_norm: str = "box", init: str = "default", obs_clip: float = 10.0,
                      mlp_hidden: tuple[int, ...] = (64, 64), fused_scan_inference: bool = True) -> ActorCritic:
    """Common module ("hidden"), a ProbabilisticActor over "logits" (one categorical per dimension), a value head.

    The defaults are the reference's network (SPEC §7.1) on Box-normalised inputs with PyTorch's default init."""
    low = torch.as_tensor(obs_low, dtype=torch.float32)
    high = torch.as_tensor(obs_high, dtype=torch.float32)
    norm = BoxNorm(low, high) if obs_norm == "box" else RunningNorm(low.shape[-1], obs_clip)
    n_out = n_dims * n_bins
    if net == "paper":
        common_net: nn.Module = Trunk(norm, cfg)
        common_net.scan.fused_inference = fused_scan_inference
        policy_mlp = _mlp([common_net.out_dim, *cfg.policy_head, n_out], cfg.leaky_slope, last_activation=False)
        value_mlp = _mlp([common_net.out_dim, *cfg.value_head, 1], cfg.leaky_slope, last_activation=False)
    else:
        common_net = norm
        policy_mlp = _tanh_mlp([low.shape[-1], *mlp_hidden, n_out])
        value_mlp = _tanh_mlp([low.shape[-1], *mlp_hidden, 1])
    if init == "orthogonal":
        for m in common_net.modules():  # the paper's trunk (the MLP net's common module is only the normaliser)
            if isinstance(m, (nn.Linear, nn.Conv1d)):
                nn.init.orthogonal_(m.weight, gain=math.sqrt(2))
                nn.init.zeros_(m.bias)
        orthogonal_init(policy_mlp, 0.01)
        orthogonal_init(value_mlp, 1.0)
    common = TensorDictModule(common_net, in_keys=["observation"], out_keys=["hidden"])
    policy_net = PolicyHead(policy_mlp, n_dims, n_bins)
    policy = ProbabilisticActor(TensorDictModule(policy_net, in_keys=["hidden"], out_keys=["logits"]),
                                in_keys=["logits"], distribution_class=MultiCategorical, return_log_prob=True)
    value = ValueOperator(Float32Out(value_mlp), in_keys=["hidden"])
    module = ActorValueOperator(common, policy, value)
    actor = module.get_policy_operator()
    sampling = SamplingPolicy(common_net, policy_net, policy.default_interaction_type)
    return ActorCritic(module, actor, module.get_value_operator(),
                       ValueOperator(module.get_value_head().module, in_keys=["hidden"]), norm, common_net, policy_net,
                       sampling, LossPolicy(common_net, policy_net))


def actor_critic_for(sim, agent: dict) -> ActorCritic:
    """The one "probe env -> network" constructor: the `agent` config's network for a `wbc` sim's spaces."""
    return make_actor_critic(sim.obs_norm_low, sim.obs_norm_high, n_dims=len(sim.action_space.nvec),
                             n_bins=int(sim.action_space.nvec[0]), net=agent.get("net", "paper"),
                             obs_norm=agent.get("obs_norm", "box"), init=agent.get("init", "default"),
                             obs_clip=agent.get("obs_clip", 10.0), mlp_hidden=tuple(agent.get("mlp_hidden", (64, 64))),
                             fused_scan_inference=bool(agent.get("fused_scan_inference", True)))
