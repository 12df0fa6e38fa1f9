"""Structured-config schema and value checks for `conf/`.

The dataclasses are stored in Hydra's ConfigStore as `schema` (first in `conf/config.yaml`'s defaults), so an unknown
key or a wrong type fails at composition with Hydra's message. `check()` then tests ranges and cross-field rules and
returns the first problem as one line naming the key, before anything is built.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from wbc.curriculum.adr import AGENT_PARAMS, RETREAT_RULES
from wbc.envs.config import NoiseCfg, WBCEnvCfg, default_of, hydra_schema
from wbc.envs.config import RewardCfg as EnvRewardCfg
from wbc.sim.lidar import LidarParams

# defaults below that the sims' config also has are read from it (one place per default)


@dataclass
class LidarCfg:
    noise: bool = default_of(LidarParams, "noise")
    backend: str = default_of(LidarParams, "backend")


@dataclass
class PaperBudgetCfg:
    frames: int = MISSING
    sims: int = MISSING


@dataclass
class LearnBudgetCfg:
    frames: int = MISSING  # protocol=learn's frame cap on this env (`budget=learn`)


@dataclass
class EnvCfg:
    name: str = MISSING
    id: str = MISSING
    timeout_s: float = default_of(WBCEnvCfg, "timeout_s")
    action_repeat: int = default_of(WBCEnvCfg, "action_repeat")  # simulator steps per action (one decision every
    # action_repeat x 0.04 s)
    prob_new_layout: float = default_of(WBCEnvCfg, "prob_new_layout")
    prob_proceed: float = default_of(WBCEnvCfg, "prob_proceed")
    obs_noise: bool = default_of(NoiseCfg, "obs")
    action_noise: bool = default_of(NoiseCfg, "action")
    lidar: LidarCfg = field(default_factory=LidarCfg)
    scene: Dict[str, Any] = field(default_factory=dict)
    paper: PaperBudgetCfg = field(default_factory=PaperBudgetCfg)
    learn: LearnBudgetCfg = field(default_factory=LearnBudgetCfg)


# the reward group's node: the fields of the sims' frozen RewardCfg (wbc.envs.config), mutable for Hydra's merges;
# its values are checked when WBCEnvCfg is built (once, in wbc.run before training starts)
RewardCfg = hydra_schema(EnvRewardCfg, "RewardCfg", name=MISSING)


@dataclass
class AdrCfg:
    enabled: bool = True
    tolerance_start_m: float = default_of(WBCEnvCfg, "tolerance_m")
    tolerance_end_m: float = 0.05
    steps: int = 25
    shrink_at: float = 0.63
    grow_at: float = 0.10
    window: int = 5
    update_every: int = 1
    after: Optional[str] = None  # a curriculum term the ADR waits for (it acts once that term is done)
    retreat: str = "once"  # once (the paper: grow back one step only right after a shrink) | always (every low window)


@dataclass
class CurriculumTermCfg:
    """One curriculum (wbc.curriculum.adr): `levels` (the ADR's success-rate rule over an env parameter), `linear`
    (an env parameter scheduled over frames) or `trigger` (a one-way stage switch on the success rate that puts
    `set` in force: learner settings `agent.lr` / `agent.entropy_coef` and env parameters)."""

    param: Optional[str] = None  # levels / linear: tolerance_m | timeout_s | prob_new_layout | scene.<field>[.<0|1>]
    kind: str = "levels"
    start: Optional[float] = None  # levels / linear
    end: Optional[float] = None  # levels / linear
    steps: int = 10  # levels: steps from start to end; linear: equal jumps (0: smooth)
    advance_at: float = 0.63  # levels: step towards `end` at this success rate; trigger: fire at it
    retreat_at: float = 0.10
    retreat: str = "once"  # levels: once (step back only right after an advance, the paper's rule) | always
    window: int = 5
    update_every: int = 1
    after: Optional[str] = None  # levels / trigger: act only once this curriculum ("start", "tolerance", a term) is done
    begin_frames: int = 0  # linear: the value leaves `start` here...
    span_frames: int = 1  # ...and reaches `end` this many frames later
    # trigger: {agent.lr | agent.entropy_coef | agent.desired_kl | env param: value}
    set: Dict[str, float] = field(default_factory=dict)


@dataclass
class CurriculumCfg:
    # name -> CurriculumTermCfg's fields; a plain mapping so that a term can be added from the command line
    # (`+curriculum.terms.<name>={param: timeout_s, kind: linear, ...}`); `curriculum_terms` checks each one
    terms: Dict[str, Any] = field(default_factory=dict)


def curriculum_terms(cfg) -> dict[str, dict]:
    """`curriculum.terms` with every term checked against `CurriculumTermCfg` (unknown keys, types, missing values)
    and completed with its defaults; a bad term raises one ValueError naming its key."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    out = {}
    for name, t in (cfg.curriculum.terms or {}).items():
        try:
            node = OmegaConf.merge(OmegaConf.structured(CurriculumTermCfg), t)
            term = OmegaConf.to_container(node, throw_on_missing=True)
        except OmegaConfBaseException as e:
            msg = str(e).splitlines()[0]
            raise ValueError(f"curriculum.terms.{name}: {msg}") from None
        if term["kind"] != "trigger":
            for k in ("param", "start", "end"):
                if term[k] is None:
                    raise ValueError(f"curriculum.terms.{name}: Missing mandatory value: {k}")
        out[str(name)] = term
    return out


@dataclass
class StartCfg:
    enabled: bool = False
    episodes: int = 64
    seed: int = 500000
    tolerance_m: float = 0.05
    step: float = 0.05
    advance_at: float = 0.63
    retreat_at: float = 0.10
    window: int = 5


@dataclass
class PretrainCfg:
    """Imitation of the scripted controller before PPO (wbc.demos; beyond the paper)."""

    enabled: bool = False
    episodes: int = 192  # scripted episodes recorded once per run (run_dir/demos.npz)
    seed: int = 600000  # their reset seeds (away from the evaluation's 100000+ and the start library's 500000+)
    tolerance_m: Optional[float] = None  # the tolerance they are recorded at; null: adr.tolerance_start_m
    epochs: int = 20
    minibatch: int = 1024
    lr: float = 1.0e-3
    dagger_rounds: int = 0  # DAgger rounds after the demonstrations: the policy drives, the controller labels
    dagger_episodes: int = 64  # episodes per round
    dagger_expert_prob: float = 0.0  # probability that the controller's action is executed instead


@dataclass
class AgentCfg:
    name: str = "ppo"
    lr: float = 2.5e-4
    lr_end: float = 2.0e-4
    lr_schedule: str = "piecewise"
    lr_hold_fraction: float = 0.005
    lr_decay_end_fraction: float = 0.8
    # the KL-adaptive learning rate (beyond the paper; null: off): after an update whose exact mean KL (the action
    # distributions before and after it, `train/kl_update`) is above 2 x desired_kl the lr is divided by 1.5, below
    # desired_kl / 2 multiplied by 1.5, within 1 % and 100 % of the schedule's lr (PPOLearner.adapt_lr)
    desired_kl: Optional[float] = None
    clip_epsilon: float = 0.2
    # what the clip is taken against (beyond the paper): `behaviour`, the policy that collected the batch (PPO);
    # `update_start`, the policy as the update begins, the surrogate weighted by its ratio to the behaviour policy
    # (the decoupled objective of Hilton et al. 2021, TorchRL's `delay_actor`): with `budget.prefetch=true` the batch
    # comes from the policy one update older, whose clip region the last update has already spent
    proximal_policy: str = "behaviour"
    max_proximal_weight: Optional[float] = None  # update_start: cap on each sample's pi_proximal / pi_behaviour
    clip_value: bool = False
    gamma: float = 0.999
    gae_lambda: float = 0.8
    entropy_coef: float = 0.003760312514286235
    critic_coef: float = 0.5
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5
    epochs: int = 30
    minibatches: int = 8
    normalize_advantage: bool = True
    recompute_gae_each_epoch: bool = False
    net: str = "paper"
    mlp_hidden: List[int] = field(default_factory=lambda: [64, 64])
    init: str = "default"
    obs_norm: str = "box"
    obs_clip: float = 10.0
    reward_norm: str = "none"
    reward_clip: float = 10.0
    precision: str = "auto"  # auto: bf16 on CUDA and on CPUs with native bf16 matmuls, else fp32
    fused_scan_inference: bool = True  # the scan block's conv stack as one fused kernel without autograd on CPU


@dataclass
class BudgetCfg:
    name: str = MISSING
    frames: int = MISSING
    num_workers: int = 1
    sims_per_worker: int = 1
    steps_per_sim: int = 2048
    epochs: Optional[int] = None
    minibatches: Optional[int] = None
    eval_episodes: int = 100
    learner_threads: Optional[int] = None  # intra-op threads during the PPO update; null: torch_threads
    # collect the next batch in a worker process during the update (num_workers 1; the policy lags one update;
    # wbc.envs.prefetch, docs/training.md "Prefetch")
    prefetch: bool = False


@dataclass
class EvaluationCfg:
    envs: List[str] = field(default_factory=list)
    tolerances: List[float] = field(default_factory=lambda: [0.5, 0.2, 0.1, 0.07])
    seed: int = 100000
    workers: int = 2


@dataclass
class LoggerCfg:
    wandb: bool = True
    project: str = "wbc"
    group: Optional[str] = None
    tags: List[str] = field(default_factory=list)


@dataclass
class Config:
    env: EnvCfg = MISSING
    reward: RewardCfg = MISSING
    adr: AdrCfg = MISSING
    start: StartCfg = field(default_factory=StartCfg)
    curriculum: CurriculumCfg = field(default_factory=CurriculumCfg)
    pretrain: PretrainCfg = field(default_factory=PretrainCfg)
    agent: AgentCfg = MISSING
    budget: BudgetCfg = MISSING
    logger: LoggerCfg = MISSING
    evaluation: EvaluationCfg = field(default_factory=EvaluationCfg)
    seed: int = 0
    device: str = "auto"
    run_name: str = "run"
    resume: Optional[str] = None
    fork: Optional[str] = None
    checkpoint_every: int = 10
    checkpoint_keep: int = 20
    progress: bool = True
    torch_threads: int = 1


PRECISIONS = ("fp32", "bf16", "auto")  # auto: bf16 where the learner device supports it fast, else fp32
PROXIMAL_POLICIES = ("behaviour", "update_start")  # AgentCfg.proximal_policy


def register() -> None:
    ConfigStore.instance().store(name="schema", node=Config)


def _positive(cfg, key: str) -> str | None:
    v = _get(cfg, key)
    return None if v is not None and v > 0 else f"{key}={v} must be > 0"


def _get(cfg, key: str):
    node = cfg
    for part in key.split("."):
        node = node[part]
    return node


def leaves(node, prefix: str = ""):
    """(dotted key, value) of every scalar in a plain nested dict / list."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from leaves(v, f"{prefix}{k}.")
    elif isinstance(node, (list, tuple)):
        for i, v in enumerate(node):
            yield from leaves(v, f"{prefix[:-1]}[{i}].")
    else:
        yield prefix[:-1], node


def check(cfg) -> str | None:
    """First problem with the composed config, as one line naming the key; None if it is fine."""
    from omegaconf import OmegaConf

    for key, v in leaves(OmegaConf.to_container(cfg, resolve=True)):
        if isinstance(v, float) and not math.isfinite(v):  # nan passes every range check below (nan < 0 is False)
            return f"{key}={v} must be a finite number"
    if cfg.seed < 0:
        return f"seed={cfg.seed} must be >= 0"
    if cfg.fork is not None and cfg.resume is None:  # a resumed fork continues its own checkpoint
        from pathlib import Path

        ck = Path(cfg.fork) / "checkpoints" / "latest.pt" if Path(cfg.fork).is_dir() else Path(cfg.fork)
        if not ck.is_file():
            return f"fork={cfg.fork}: no checkpoint there (a run directory with checkpoints/latest.pt, or a .pt file)"
    for key in ("agent.lr", "agent.lr_end", "agent.clip_epsilon", "agent.gae_lambda", "agent.adam_eps",
                "agent.max_grad_norm", "agent.epochs", "agent.minibatches", "agent.obs_clip", "agent.reward_clip",
                "budget.frames", "budget.num_workers", "budget.sims_per_worker", "budget.steps_per_sim",
                "budget.eval_episodes", "adr.tolerance_start_m", "adr.tolerance_end_m", "adr.steps", "adr.window",
                "adr.update_every", "start.episodes", "start.tolerance_m", "start.step", "start.window",
                "pretrain.episodes", "pretrain.epochs", "pretrain.minibatch", "pretrain.lr",
                "checkpoint_every", "torch_threads", "evaluation.workers"):
        if (msg := _positive(cfg, key)) is not None:
            return msg
    if cfg.start.retreat_at >= cfg.start.advance_at or not 0 <= cfg.start.retreat_at or cfg.start.advance_at > 1:
        return f"start: need 0 <= start.retreat_at ({cfg.start.retreat_at}) < start.advance_at ({cfg.start.advance_at}) <= 1"
    for key in ("agent.gamma", "agent.gae_lambda", "adr.shrink_at", "adr.grow_at", "agent.lr_hold_fraction",
                "agent.lr_decay_end_fraction"):
        v = _get(cfg, key)
        if not 0.0 <= v <= 1.0:
            return f"{key}={v} must be in [0, 1]"
    for key in ("agent.entropy_coef", "agent.critic_coef", "checkpoint_keep"):
        if _get(cfg, key) < 0:
            return f"{key}={_get(cfg, key)} must be >= 0"
    for key in ("budget.epochs", "budget.minibatches", "budget.learner_threads"):
        v = _get(cfg, key)
        if v is not None and v < 1:
            return f"{key}={v} must be >= 1 or null"
    if cfg.adr.tolerance_end_m > cfg.adr.tolerance_start_m:
        return (f"adr.tolerance_end_m={cfg.adr.tolerance_end_m} > adr.tolerance_start_m="
                f"{cfg.adr.tolerance_start_m}")
    if cfg.adr.grow_at >= cfg.adr.shrink_at:
        return f"adr.grow_at={cfg.adr.grow_at} must be < adr.shrink_at={cfg.adr.shrink_at}"
    if cfg.adr.retreat not in RETREAT_RULES:
        return f"adr.retreat={cfg.adr.retreat!r} not in {RETREAT_RULES}"
    if cfg.agent.lr_schedule not in ("piecewise", "constant"):
        return f"agent.lr_schedule={cfg.agent.lr_schedule!r} not in (piecewise, constant)"
    if cfg.agent.max_proximal_weight is not None and not cfg.agent.max_proximal_weight >= 1:
        return (f"agent.max_proximal_weight={cfg.agent.max_proximal_weight}: a cap on pi_proximal / pi_behaviour "
                "must be >= 1 (or null: none)")
    if cfg.agent.desired_kl is not None and not cfg.agent.desired_kl > 0:
        return f"agent.desired_kl={cfg.agent.desired_kl}: the KL-adaptive lr needs a target > 0 (or null: off)"
    from wbc.agent.choices import INITS, NETS, OBS_NORMS

    for key, choices in (("agent.net", NETS), ("agent.obs_norm", OBS_NORMS), ("agent.init", INITS),
                         ("agent.reward_norm", ("none", "running")), ("agent.precision", PRECISIONS),
                         ("agent.proximal_policy", PROXIMAL_POLICIES)):
        if _get(cfg, key) not in choices:
            return f"{key}={_get(cfg, key)!r} not in ({', '.join(choices)})"
    if not cfg.agent.mlp_hidden or any(h < 1 for h in cfg.agent.mlp_hidden):
        return f"agent.mlp_hidden={list(cfg.agent.mlp_hidden)} must be a non-empty list of positive sizes"
    if cfg.device not in ("auto", "cpu", "cuda"):
        return f"device={cfg.device!r} not in (auto, cpu, cuda)"
    if cfg.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            return "device=cuda but this machine has no CUDA device (use device=auto or device=cpu)"
    from wbc.confio import options

    for name in cfg.evaluation.envs:
        if name not in options("env"):
            return f"evaluation.envs: unknown env {name!r} (known: {', '.join(options('env'))})"
    if any(t <= 0 for t in cfg.evaluation.tolerances):
        return f"evaluation.tolerances={list(cfg.evaluation.tolerances)} must be positive"
    if not 0.0 <= cfg.pretrain.dagger_expert_prob <= 1.0:
        return f"pretrain.dagger_expert_prob={cfg.pretrain.dagger_expert_prob} must be in [0, 1]"
    if cfg.pretrain.dagger_rounds < 0 or cfg.pretrain.dagger_episodes < 1:
        return (f"pretrain: dagger_rounds={cfg.pretrain.dagger_rounds} must be >= 0 and dagger_episodes="
                f"{cfg.pretrain.dagger_episodes} >= 1")
    if cfg.pretrain.tolerance_m is not None and not cfg.pretrain.tolerance_m > 0:
        return f"pretrain.tolerance_m={cfg.pretrain.tolerance_m} must be > 0 or null"
    if (msg := _check_curricula(cfg)) is not None:
        return msg
    if cfg.budget.prefetch and cfg.budget.num_workers != 1:
        return (f"budget.prefetch=true needs budget.num_workers=1 (got {cfg.budget.num_workers}): the prefetch worker "
                f"is the one collector process")
    batch = cfg.budget.num_workers * cfg.budget.sims_per_worker * cfg.budget.steps_per_sim
    minibatches = cfg.budget.minibatches or cfg.agent.minibatches
    if batch % minibatches:
        return (f"budget: frames per batch {batch} (num_workers x sims_per_worker x steps_per_sim) is not divisible "
                f"by minibatches={minibatches}")
    return None


def _check_curricula(cfg) -> str | None:
    """The curriculum terms' kinds, numbers and gates (their parameter names are checked against the env's typed
    config in wbc.run, where it is built)."""
    try:
        terms = {n: types.SimpleNamespace(**t) for n, t in curriculum_terms(cfg).items()}
    except ValueError as e:
        return str(e)
    names = {"start", "tolerance", *terms}
    if "start" in terms or "tolerance" in terms:
        return "curriculum.terms: 'start' and 'tolerance' are the start curriculum's and the ADR's names"
    driven: dict[str, str] = {}  # env parameter -> the term that drives it
    for name, t in terms.items():
        key = f"curriculum.terms.{name}"
        if t.kind not in ("levels", "linear", "trigger"):
            return f"{key}.kind={t.kind!r} not in (levels, linear, trigger)"
        if t.kind == "trigger":
            if not t.set:
                return f"{key}.set: a trigger needs at least one value to set (e.g. {{agent.lr: 5e-5}})"
            for k in ("window", "update_every"):
                if getattr(t, k) < 1:
                    return f"{key}.{k}={getattr(t, k)} must be >= 1"
            if not 0.0 < t.advance_at <= 1.0:
                return f"{key}.advance_at={t.advance_at}: need 0 < advance_at <= 1"
            for k, v in t.set.items():
                if (k in ("agent.lr", "agent.desired_kl") and not v > 0) or (k == "agent.entropy_coef" and not v >= 0):
                    return f"{key}.set.{k}={v}: must be {'>= 0' if k == 'agent.entropy_coef' else '> 0'}"
            params = list(t.set)
        else:
            params = [t.param]
        for p in params:
            if p.startswith("agent.") and (t.kind != "trigger" or p not in AGENT_PARAMS):
                return (f"{key}: {p!r}: a learner setting is set by a trigger term, one of "
                        f"{', '.join(AGENT_PARAMS)}")
            if p == "tolerance_m" and cfg.adr.enabled:
                return f"{key}: tolerance_m: the tolerance ADR drives it (adr=fixed to schedule it here)"
            if p in driven:
                return f"{key}: {p} is already driven by curriculum.terms.{driven[p]}"
            driven[p] = name
        if t.kind in ("levels", "trigger"):
            if t.after is not None and (t.after not in names or t.after == name):
                return f"{key}.after={t.after!r}: not another curriculum (known: {', '.join(sorted(names))})"
        if t.kind == "levels":
            for k in ("steps", "window", "update_every"):
                if getattr(t, k) < 1:
                    return f"{key}.{k}={getattr(t, k)} must be >= 1"
            if not 0.0 <= t.retreat_at < t.advance_at <= 1.0:
                return f"{key}: need 0 <= retreat_at ({t.retreat_at}) < advance_at ({t.advance_at}) <= 1"
            if t.retreat not in RETREAT_RULES:
                return f"{key}.retreat={t.retreat!r} not in {RETREAT_RULES}"
        elif t.kind == "linear":
            if t.after is not None:
                return f"{key}.after: a linear schedule follows the frame count, not another curriculum"
            if t.steps < 0 or t.begin_frames < 0 or t.span_frames < 1:
                return f"{key}: need steps >= 0, begin_frames >= 0 and span_frames >= 1"
    if cfg.adr.after is not None and cfg.adr.after not in terms:
        return f"adr.after={cfg.adr.after!r}: no such curriculum term (known: {', '.join(terms) or 'none'})"
    # gates must not wait on each other in a circle
    gate = {n: t.after for n, t in terms.items()}
    gate["tolerance"] = cfg.adr.after
    for n in gate:
        seen, cur = {n}, gate[n]
        while cur is not None and cur in gate:
            if cur in seen:
                return f"curriculum: {n} waits for itself through 'after' ({cur})"
            seen.add(cur)
            cur = gate[cur]
    return None
