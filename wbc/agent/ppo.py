"""PPO pieces from the `agent` config: TorchRL's ClipPPOLoss and GAE, Adam, and the reference's lr schedule."""

from __future__ import annotations

import logging
from typing import Mapping

import torch
from tensordict.nn import CompositeDistribution
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

log = logging.getLogger("wbc.ppo")


def make_loss(ac, agent: Mapping) -> tuple["LeanClipPPOLoss", GAE]:
    """Clipped surrogate (clip 0.2, no value clipping by default), MSE value loss, entropy bonus; GAE(gamma, lambda).

    `ac` is a `wbc.agent.models.ActorCritic`: the loss uses its `loss_policy` (the actor's distribution as plain
    tensor calls) and its value head (the trunk runs once per minibatch), GAE its full critic. The loss is a
    `LeanClipPPOLoss` (ClipPPOLoss's terms without its unread diagnostics). `functional=False`:
    the loss runs the modules' own parameters instead of swapping a copy of them in on every call (less per-call
    overhead around a small network: experiments/bench/learner_update.py). The losses, gradients and the
    optimiser's parameter order are those of ClipPPOLoss over the TensorDict actor (tests/agent/test_models.py).

    With `agent.proximal_policy=update_start` the learner standardises each minibatch's advantages itself before
    weighting them (`decoupled_minibatch`), so the loss is built without its own normalisation."""
    decoupled = uses_proximal_policy(agent)
    loss = LeanClipPPOLoss(
        ac.loss_policy, ac.value_head,
        functional=False,
        clip_epsilon=agent["clip_epsilon"],
        entropy_coeff=agent["entropy_coef"],
        critic_coeff=agent["critic_coef"],
        loss_critic_type="l2",
        normalize_advantage=agent["normalize_advantage"] and not decoupled,
        clip_value=agent["clip_epsilon"] if agent["clip_value"] else None,
    )
    # deactivate_vmap: the critic takes any batch shape, so observations and next observations go through it as
    # two plain calls (which the fused scan kernel serves) instead of one functorch vmap call
    gae = GAE(gamma=agent["gamma"], lmbda=agent["gae_lambda"], value_network=ac.critic, average_gae=False,
              deactivate_vmap=True)
    return loss, gae


class LeanClipPPOLoss(ClipPPOLoss):
    """`ClipPPOLoss` whose forward returns only what the learner reads: the three loss terms and `entropy`,
    `kl_approx`, `clip_fraction`, `explained_variance` (and `value_clip_fraction` with `clip_value`), as a dict.

    The terms are computed by ClipPPOLoss's own pieces in its forward's order and arithmetic
    (`_maybe_normalize_advantage`, `_log_weight`, the clipped surrogate, `_get_entropy`, `_weighted_loss_entropy`,
    `loss_critic`, `_reduce_loss`), so values and gradients are bit for bit its forward's (tests/agent/test_models.py).
    Left out is what nothing reads: the shallow copy of the input (the actor's "hidden" is written into `tensordict`
    itself), the effective-sample-size and max / mean ratio diagnostics (two logsumexps, an exp, a max and a mean per
    minibatch) and the output TensorDict with its `named_apply`: 13 % of the loss's forward on a 64 x 64 MLP's
    512-sample minibatch, beside two trainings (experiments/bench/learner_floor.py has the update against plain
    PyTorch). What `make_loss` never sets is refused: `delay_actor` and a ratio cap at construction (so the
    surrogate's ratio is the behaviour ratio, as in ClipPPOLoss without them), a composite distribution at the call."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.delay_actor or self.max_importance_ratio is not None:
            raise ValueError("LeanClipPPOLoss: delay_actor and max_importance_ratio are not supported")

    def forward(self, tensordict) -> dict[str, torch.Tensor]:
        advantage = tensordict.get(self.tensor_keys.advantage, None)
        if advantage is None:
            raise KeyError(f"LeanClipPPOLoss: no {self.tensor_keys.advantage!r} in the minibatch (GAE writes it "
                           "before the epochs)")
        advantage = self._maybe_normalize_advantage(advantage, tensordict, update_norm=False)
        # without delay_actor or a ratio cap, _log_weight's importance correction is None
        log_weight, dist, kl_approx, _ = self._log_weight(tensordict, adv_shape=advantage.shape[:-1])
        if isinstance(dist, CompositeDistribution) or advantage.shape != log_weight.shape:
            raise ValueError("LeanClipPPOLoss: one distribution with one log-prob per sample is supported")
        gain1 = log_weight.exp() * advantage
        log_weight_clip = log_weight.clamp(*self._clip_bounds)
        clip_fraction = (log_weight_clip != log_weight).to(log_weight.dtype).mean()
        gain2 = log_weight_clip.exp() * advantage
        gain = torch.stack([gain1, gain2], -1).min(dim=-1).values
        out = {"loss_objective": -gain, "clip_fraction": clip_fraction, "kl_approx": kl_approx.detach().mean()}
        if self.entropy_bonus:
            entropy = self._get_entropy(dist, adv_shape=advantage.shape[:-1])
            out["entropy"] = entropy.detach().mean()
            out["loss_entropy"] = self._weighted_loss_entropy(entropy)
        if self._has_critic:
            loss_critic, value_clip_fraction, explained_variance = self.loss_critic(tensordict)
            out["loss_critic"] = loss_critic
            if value_clip_fraction is not None:
                out["value_clip_fraction"] = value_clip_fraction
            if explained_variance is not None:
                out["explained_variance"] = explained_variance
        return {k: self._reduce_loss(v, tensordict).squeeze(-1) if k.startswith("loss_") else v
                for k, v in out.items()}


PROXIMAL_WEIGHT = "proximal_weight"  # a minibatch key: pi_proximal / pi_behaviour of each sample


def uses_proximal_policy(agent: Mapping) -> bool:
    """Whether the clip is taken against the policy as the update begins (`agent.proximal_policy=update_start`)."""
    return agent.get("proximal_policy", "behaviour") == "update_start"


def proximal_log_probs(loss: ClipPPOLoss, data, max_weight: float | None) -> tuple[torch.Tensor, torch.Tensor]:
    """For the decoupled objective (Hilton et al. 2021, "Batch size-invariance for policy optimization";
    `agent.proximal_policy=update_start`): the log-probs of `data`'s actions under the policy as it is now, the
    update's proximal policy (no gradient), and each sample's weight pi_proximal / pi_behaviour (truncated at
    `max_weight` unless None). The learner stores the first as the samples' log-probs, so ClipPPOLoss clips
    r = pi / pi_proximal, and `decoupled_minibatch` puts the weight w on the advantage: min(r w A, clip(r) w A) =
    w min(r A, clip(r) A), the decoupled objective, as w > 0. TorchRL's `delay_actor` computes the same objective
    in its functional mode only (1.12x the time of a 64 x 64 MLP update, paired, beside a training), with a
    proximal pass on every minibatch; here it is one pass per update (tests/agent/test_models.py holds both equal)."""
    tk = loss.tensor_keys
    behaviour = data[tk.sample_log_prob]
    with torch.no_grad():
        prox = loss.actor_network.get_dist(data.select(*loss.actor_network.in_keys)).log_prob(data[tk.action])
    prox = prox.to(behaviour.dtype)
    weight = (prox - behaviour).exp()
    return prox, (weight if max_weight is None else weight.clamp_max(max_weight))


def decoupled_minibatch(loss: ClipPPOLoss, mb, normalize: bool):
    """A minibatch whose log-probs and `PROXIMAL_WEIGHT` come from `proximal_log_probs`, for the loss: its
    advantages standardised as ClipPPOLoss does with `normalize_advantage` (over the minibatch, before any
    weighting), then multiplied by each sample's weight."""
    tk = loss.tensor_keys
    adv = mb[tk.advantage]
    if normalize and adv.numel() > 1:
        adv = (adv - adv.mean()) / adv.std().clamp_min(torch.finfo(torch.float).resolution)
    mb[tk.advantage] = adv * mb[PROXIMAL_WEIGHT].reshape(adv.shape)
    return mb


def pick_precision(precision: str, device: torch.device) -> torch.dtype | None:
    """The learner's autocast dtype: None (fp32) or torch.bfloat16. `auto` takes bf16 on CUDA and on CPUs with
    native bf16 matmuls (AMX or AVX-512 bf16, as oneDNN reports them), else fp32 with a log line."""
    if precision == "fp32":
        return None
    if precision == "bf16":
        return torch.bfloat16
    if device.type == "cuda":
        return torch.bfloat16
    if _cpu_has_fast_bf16():
        return torch.bfloat16
    log.info("agent.precision=auto: this CPU has no native bf16 matmuls, the learner runs in fp32")
    return None


def _cpu_has_fast_bf16() -> bool:
    caps = getattr(torch.backends.cpu, "get_cpu_capability", lambda: "")()
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        flags = ""
    return "amx_bf16" in flags or "avx512_bf16" in flags or caps == "AVX512_BF16"


def make_optimizer(params, agent: Mapping) -> torch.optim.Adam:
    """Adam with PyTorch's fused kernel (one pass over all parameters instead of ~10 elementwise ops per tensor:
    4-5 % of a paper-network PPO step on this CPU, benchmarks.md), the same update rule as the reference."""
    params = list(params)
    fused = all(p.device.type in ("cpu", "cuda") and p.is_floating_point() for p in params)
    return torch.optim.Adam(params, lr=agent["lr"], eps=agent["adam_eps"], fused=fused)


def learning_rate(progress: float, agent: Mapping) -> float:
    """lr at training progress in [0, 1] (SPEC §7.2): `lr` for the first `lr_hold_fraction`, then linear down to
    `lr_end` at `lr_decay_end_fraction`, then constant. `constant` keeps `lr` throughout."""
    lr, lr_end = agent["lr"], agent["lr_end"]
    if agent["lr_schedule"] == "constant":
        return lr
    hold, end = agent["lr_hold_fraction"], agent["lr_decay_end_fraction"]
    if progress <= hold:
        return lr
    if progress >= end:
        return lr_end
    return lr + (lr_end - lr) * (progress - hold) / (end - hold)
