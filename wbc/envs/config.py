"""The one typed configuration of a sim: `WBCEnvCfg` (scene, reward, robot, lidar, noise, tolerance, episode).

A frozen dataclass of frozen dataclasses. It is the env's only constructor argument (`WBCEnv(cfg)`,
`gym.make("wbc/Gap-v0", cfg=cfg)`); the keyword form (`gym.make("wbc/Gap-v0", reward="baseline", tolerance_m=0.2)`)
is a convenience that builds one (`WBCEnvCfg.from_kwargs`), and `WBCEnvCfg.from_config` builds one from the Hydra
`env` and `reward` groups. Every value is checked once, when the dataclass is constructed (`__post_init__`), with a
one-line `ValueError` that starts with the value's dotted path (`reward.hold_time_s: 0.0 must be > 0`);
`from_config` renames that path to the config key (`reward.hold_time_s`, `env.timeout_s`, `env.scene.<field>`).
Nothing downstream re-validates: `RewardFn` takes `RewardCfg.weights` as they are, the sims read the fields.

Why frozen: a sim's configuration cannot drift after it was checked, two sims can be compared for equality (the
batch requires equal robot, lidar and reward), and the whole thing pickles to a worker process as one object.
Hydra's own schema for the `reward` group (`wbc.config`) is a mutable copy generated from `RewardCfg`'s fields
(OmegaConf makes a frozen dataclass node read-only, so the command line could not override it): one list of fields.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any, Dict, Mapping, Optional, Union

import numpy as np

from wbc.sim import scenes
from wbc.sim.lidar import LidarParams
from wbc.sim.robot import CLAMP_MODES, JOINT_LIMIT_MODES, RobotParams

SCENES = ("corridor", "gap", "gap_test")
HOLD_SHAPES = ("linear", "quadratic")
ROBOT_FROM_REWARD = ("joint_limit_mode", "clamp_mode", "clamp_eps_rad", "self_collision_floor")  # the reward variant sets these
RENDER_MODES = (None, "rgb_array")
# the gymnasium ids and their defaults (Corridor-env runs the continuous mode, SPEC §5.1); registered by
# wbc.envs.registration. Bump an id's version on any change to the MDP (observation, action, reward, dynamics).
ENV_IDS = {
    "wbc/Corridor-v0": {"scene": "corridor", "prob_proceed": 0.25},
    "wbc/Gap-v0": {"scene": "gap"},
    "wbc/GapTest-v0": {"scene": "gap_test"},
}
# numeric fields a curriculum may change between episodes (besides the scene generator's, `scene.<field>`)
TOP_LEVEL_PARAMS = ("tolerance_m", "timeout_s", "prob_new_layout", "prob_proceed")


# ---------------------------------------------------------------------------------------------- field checks
def _fits(v: Any, hint: Any) -> bool:
    """Whether `v` is a valid value of the type `hint` (finite numbers, tuples of them, bools, strings)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(v, a) for a in args)
    if hint is type(None):
        return v is None
    if origin is tuple:
        if not isinstance(v, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(x, args[0]) for x in v)
        return len(v) == len(args) and all(_fits(x, a) for x, a in zip(v, args))
    if hint is bool:
        return isinstance(v, (bool, np.bool_))
    if hint is int:
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool)
    if hint is float:
        return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
    if hint is str:
        return isinstance(v, str)
    if dataclasses.is_dataclass(hint):
        return isinstance(v, hint)
    return True


def _type_name(hint: Any) -> str:
    return str(hint).replace("typing.", "") if typing.get_origin(hint) else getattr(hint, "__name__", str(hint))


def check_types(obj: Any, prefix: str) -> None:
    """Every field of dataclass `obj` against its annotation; a bad one raises `<prefix>.<field>: <v> is not ...`."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.name in hints and not _fits(v, hints[f.name]):
            raise ValueError(f"{prefix}{f.name}: {v!r} is not a valid {_type_name(hints[f.name])}")


def build(cls, kwargs: Mapping[str, Any] | None, prefix: str):
    """`cls(**kwargs)` for a params dataclass (lists become tuples); an unknown key or a value of the wrong type is
    one line naming `<prefix>.<key>`, and the dataclass's own checks run as it is constructed."""
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in dict(kwargs or {}).items()}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ValueError(f"{prefix}: unknown parameter(s) {unknown}")
    hints = typing.get_type_hints(cls)
    for k, v in kwargs.items():
        if not _fits(v, hints[k]):
            raise ValueError(f"{prefix}.{k}: {v!r} is not a valid {_type_name(hints[k])}")
    try:
        return cls(**kwargs)
    except ValueError as e:  # the params' own messages name the field; put it under its parent
        msg = str(e)
        head, _, rest = msg.partition(".")
        if head in ("gap", "corridor") and rest:  # the scene generators' own prefix
            msg = rest
        raise ValueError(msg if msg.startswith(prefix) else f"{prefix}.{msg}") from None


def _positive(prefix: str, **values: float) -> None:
    for name, v in values.items():
        if not v > 0:
            raise ValueError(f"{prefix}{name}: {v!r} must be > 0")


def _unit(prefix: str, **values: float) -> None:
    for name, v in values.items():
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"{prefix}{name}: {v!r} not in [0, 1]")


def _choice(prefix: str, name: str, v: Any, choices: tuple) -> None:
    if v not in choices:
        raise ValueError(f"{prefix}{name}: {v!r} not in {choices}")


# ---------------------------------------------------------------------------------------------- reward
@dataclass(frozen=True)
class RewardCfg:
    """A reward variant (conf/reward/<name>.yaml): its weighted terms and the joint-limit handling it comes with.

    `weights` maps term names (wbc.rewards.terms.TERMS) to a weight, or None for a term the variant drops."""

    name: str = "custom"
    joint_limit_mode: str = "clamp"  # clamp (the paper) | terminate (Kindle et al.)
    clamp_mode: str = "clip_cmd"
    clamp_eps_rad: float = 0.01
    self_collision_floor: bool = False  # beyond the paper: the clamp also keeps the arm off its rack (RobotParams)
    hold_time_s: float = 1.0
    hold_distance_shape: str = "linear"
    safety_threshold_m: float = 0.3
    path_progress: str = "polyline"
    weights: Dict[str, Optional[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from wbc.planning.hpf import PATH_PROGRESS  # scipy: imported when a config is built, not with the schema
        from wbc.rewards.terms import TERMS

        p = "reward."
        if not isinstance(self.weights, Mapping):
            raise ValueError(f"{p}weights: {self.weights!r} is not a mapping of term -> weight")
        weights = {}
        for k, v in self.weights.items():
            if k not in TERMS:
                raise ValueError(f"{p}weights: unknown term {k!r} (known: {', '.join(TERMS)})")
            if v is not None and not _fits(v, float):
                raise ValueError(f"{p}weights.{k}: {v!r} is not a finite number or null")
            weights[k] = None if v is None else float(v)
        object.__setattr__(self, "weights", weights)  # a private copy: the caller's dict cannot change it later
        check_types(self, p)
        _choice(p, "joint_limit_mode", self.joint_limit_mode, JOINT_LIMIT_MODES)
        _choice(p, "clamp_mode", self.clamp_mode, CLAMP_MODES)
        _choice(p, "hold_distance_shape", self.hold_distance_shape, HOLD_SHAPES)
        _choice(p, "path_progress", self.path_progress, PATH_PROGRESS)
        _positive(p, hold_time_s=self.hold_time_s, safety_threshold_m=self.safety_threshold_m)
        if self.self_collision_floor and (self.joint_limit_mode, self.clamp_mode) != ("clamp", "clip_cmd"):
            raise ValueError(f"{p}self_collision_floor: true needs joint_limit_mode clamp with clamp_mode clip_cmd "
                             f"(got {self.joint_limit_mode}, {self.clamp_mode})")
        if self.clamp_eps_rad < 0:
            raise ValueError(f"{p}clamp_eps_rad: {self.clamp_eps_rad!r} must be >= 0")

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> RewardCfg:
        unknown = sorted(set(m) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"reward: unknown key(s) {unknown}")
        return cls(**dict(m))

    @classmethod
    def with_defaults(cls, m: Mapping[str, Any]) -> dict:
        """A stored reward mapping completed with the defaults of keys added after it was stored (old checkpoints),
        as plain values (what the Hydra node holds)."""
        out = {f.name: m[f.name] if f.name in m else default_of(cls, f.name) for f in dataclasses.fields(cls)}
        return {**out, **{k: v for k, v in m.items() if k not in out}}

    @classmethod
    def preset(cls, name: str) -> RewardCfg:
        """`conf/reward/<name>.yaml` (clamp | baseline)."""
        from wbc.confio import load_option

        return cls.from_mapping(load_option("reward", name))

    @property
    def active_weights(self) -> dict[str, float]:
        """The terms that contribute, in the variant's order (the order of `episode/terms` and the CSV columns)."""
        return {k: v for k, v in self.weights.items() if v is not None and v != 0}


# ---------------------------------------------------------------------------------------------- noise
@dataclass(frozen=True)
class NoiseCfg:
    """Observation and actuation noise (SPEC §2-3); the LIDAR's own noise is `LidarParams.noise`."""

    obs: bool = True  # goal and velocity observation noise
    action: bool = True  # multiplicative acceleration noise (RobotParams.base_acc_noise / joint_acc_noise)
    goal_obs_std: float = 2.5e-4
    vel_obs_std: float = 1e-3

    def __post_init__(self) -> None:
        check_types(self, "noise.")
        for name in ("goal_obs_std", "vel_obs_std"):
            if getattr(self, name) < 0:
                raise ValueError(f"noise.{name}: {getattr(self, name)!r} must be >= 0")


# ---------------------------------------------------------------------------------------------- the sim
SceneParams = Union[scenes.GapParams, scenes.CorridorParams]


@dataclass(frozen=True)
class WBCEnvCfg:
    """Everything one sim is built from. `scene_params` defaults to the scene's generator (Gap-env-test's ranges for
    `gap_test`) and `robot` to `RobotParams()` with the reward's joint-limit handling."""

    scene: str = "gap"
    scene_params: Optional[SceneParams] = None
    reward: RewardCfg = field(default_factory=lambda: RewardCfg.preset("clamp"))
    robot: Optional[RobotParams] = None
    lidar: LidarParams = field(default_factory=LidarParams)
    noise: NoiseCfg = field(default_factory=NoiseCfg)
    tolerance_m: float = 0.5
    timeout_s: float = 120.0
    action_repeat: int = 1  # simulator steps per action (1: the paper's 25 Hz decisions)
    prob_new_layout: float = 0.25
    prob_proceed: float = 0.0  # Corridor-env's continuous mode (SPEC §5.1)
    hpf_cells_per_m: float = 8.0
    start_library: Optional[str] = None
    start_fraction: float = 1.0
    render_mode: Optional[str] = None
    render_size: tuple[int, int] = (480, 360)

    def __post_init__(self) -> None:
        _choice("", "scene", self.scene, SCENES)
        check_types(self, "")
        if self.scene_params is None:
            default = (scenes.CorridorParams() if self.scene == "corridor" else
                       scenes.GapParams(**scenes.GAP_TEST) if self.scene == "gap_test" else scenes.GapParams())
            object.__setattr__(self, "scene_params", default)
        want = scenes.CorridorParams if self.scene == "corridor" else scenes.GapParams
        if not isinstance(self.scene_params, want):
            raise ValueError(f"scene_params: a {type(self.scene_params).__name__} for scene {self.scene!r} "
                             f"(needs {want.__name__})")
        if not isinstance(self.reward, RewardCfg):
            raise ValueError(f"reward: {self.reward!r} is not a RewardCfg (RewardCfg.preset(name) builds one)")
        if self.robot is None:
            object.__setattr__(self, "robot", build(RobotParams, {k: getattr(self.reward, k)
                                                                  for k in ROBOT_FROM_REWARD}, "robot"))
        for k in ROBOT_FROM_REWARD:
            if getattr(self.robot, k) != getattr(self.reward, k):
                raise ValueError(f"robot.{k}: {getattr(self.robot, k)!r} differs from reward.{k}="
                                 f"{getattr(self.reward, k)!r} (the reward variant sets it)")
        if isinstance(self.render_size, tuple) and self.render_size and min(self.render_size) < 1:
            raise ValueError(f"render_size: {self.render_size!r} must be positive")
        _positive("", tolerance_m=self.tolerance_m, timeout_s=self.timeout_s, hpf_cells_per_m=self.hpf_cells_per_m)
        if not 1 <= self.action_repeat <= 100:
            raise ValueError(f"action_repeat: {self.action_repeat} must be in 1..100")
        _unit("", prob_new_layout=self.prob_new_layout, prob_proceed=self.prob_proceed,
              start_fraction=self.start_fraction)
        _choice("", "render_mode", self.render_mode, RENDER_MODES)
        if self.start_library is not None and not FilePath(self.start_library).is_file():
            raise ValueError(f"start_library: {self.start_library} is not a file")
        if self.start_fraction < 1.0 and self.start_library is None:
            raise ValueError(f"start_fraction: {self.start_fraction} < 1 needs a start_library")

    def replace(self, **changes: Any) -> WBCEnvCfg:
        """A copy with some fields changed (checked again as a new config)."""
        return dataclasses.replace(self, **changes)

    def with_param(self, name: str, value: float) -> WBCEnvCfg:
        """A copy with one numeric parameter a curriculum drives set to `value` (checked again, so an out-of-range
        value raises the field's one-line ValueError). `name` is one of `TOP_LEVEL_PARAMS`, `scene.<field>` for a
        number of the scene generator, or `scene.<field>.<i>` for one end of a range (`scene.shelf_gap_m.1`)."""
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name}: {value!r} is not a number")
        value = float(value)
        if name in TOP_LEVEL_PARAMS:
            return self.replace(**{name: value})
        parts = name.split(".")
        if parts[0] != "scene" or len(parts) not in (2, 3):
            raise ValueError(f"curriculum parameter {name!r}: not one of {', '.join(TOP_LEVEL_PARAMS)}, "
                             f"scene.<field> or scene.<field>.<index>")
        p = self.scene_params
        names = {f.name for f in dataclasses.fields(p)}
        if parts[1] not in names:
            raise ValueError(f"curriculum parameter {name!r}: {type(p).__name__} has no field {parts[1]!r} "
                             f"(scene {self.scene!r})")
        current = getattr(p, parts[1])
        if len(parts) == 2:
            if isinstance(current, bool) or not isinstance(current, (int, float)):
                raise ValueError(f"curriculum parameter {name!r}: {current!r} is not a number "
                                 f"(a range takes an index: {name}.0 or {name}.1)")
            new = type(current)(value) if isinstance(current, float) else value
        else:
            if not (isinstance(current, tuple) and parts[2] in ("0", "1") and len(current) == 2):
                raise ValueError(f"curriculum parameter {name!r}: {parts[1]} is not a (min, max) range")
            new = list(current)
            new[int(parts[2])] = value
            new = tuple(new)
        try:
            scene_p = dataclasses.replace(p, **{parts[1]: new})
        except ValueError as e:
            raise ValueError(f"{name}: {value:g} is not allowed ({e})") from None
        return self.replace(scene_params=scene_p)

    def param(self, name: str) -> float:
        """The current value of a curriculum parameter (see `with_param`)."""
        if name in TOP_LEVEL_PARAMS:
            return float(getattr(self, name))
        parts = name.split(".")
        v = getattr(self.scene_params, parts[1])
        return float(v[int(parts[2])] if len(parts) == 3 else v)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_kwargs(cls, scene: str = "gap", reward: str | Mapping[str, Any] | RewardCfg = "clamp",
                    reward_weights: Mapping[str, float | None] | None = None, hold_time_s: float | None = None,
                    hold_distance_shape: str | None = None, path_progress: str | None = None,
                    safety_threshold_m: float | None = None, scene_params: Mapping[str, Any] | None = None,
                    robot_params: Mapping[str, Any] | None = None, lidar_params: Mapping[str, Any] | None = None,
                    obs_noise: bool | None = None, action_noise: bool | None = None,
                    goal_obs_noise: float | None = None, vel_obs_noise: float | None = None,
                    **fields: Any) -> WBCEnvCfg:
        """The keyword form of the gymnasium env: a reward variant by name or mapping plus optional overrides of
        its fields, the params dataclasses as mappings of overrides (`scene_params` on top of the scene's
        generator defaults), the noise switches, and any of `WBCEnvCfg`'s own fields (`tolerance_m`, `timeout_s`,
        `action_repeat`, ...). What is not given takes the dataclasses' defaults: they are the only ones."""
        unknown = sorted(set(fields) - set(PASSTHROUGH_FIELDS))
        if unknown:
            raise ValueError(f"unknown keyword(s) {unknown} (WBCEnvCfg fields: {', '.join(PASSTHROUGH_FIELDS)})")
        if isinstance(fields.get("render_size"), list):
            fields["render_size"] = tuple(fields["render_size"])
        noise = {k: v for k, v in (("obs", obs_noise), ("action", action_noise), ("goal_obs_std", goal_obs_noise),
                                   ("vel_obs_std", vel_obs_noise)) if v is not None}
        if isinstance(reward, RewardCfg):
            rew = dataclasses.asdict(reward)
        elif isinstance(reward, str):
            from wbc.confio import load_option

            rew = load_option("reward", reward)
        elif isinstance(reward, Mapping):
            rew = {k: (dict(v) if k == "weights" and isinstance(v, Mapping) else v) for k, v in reward.items()}
        else:
            raise ValueError(f"reward: {reward!r} is not a variant name, a mapping or a RewardCfg")
        rew["weights"] = {**dict(rew.get("weights") or {}), **dict(reward_weights or {})}
        for k, v in (("hold_time_s", hold_time_s), ("hold_distance_shape", hold_distance_shape),
                     ("path_progress", path_progress), ("safety_threshold_m", safety_threshold_m)):
            if v is not None:
                rew[k] = v
        robot_kw = dict(robot_params or {})
        for k in ROBOT_FROM_REWARD:  # a robot override of the joint-limit handling is an override of the variant's
            if k in robot_kw:
                rew[k] = robot_kw[k]
        reward_cfg = RewardCfg.from_mapping(rew)
        robot_kw.update({k: getattr(reward_cfg, k) for k in ROBOT_FROM_REWARD})
        if scene not in SCENES:
            raise ValueError(f"scene: {scene!r} not in {SCENES}")
        if scene == "corridor":
            scene_p = build(scenes.CorridorParams, scene_params, "scene_params")
        else:
            base = dict(scenes.GAP_TEST) if scene == "gap_test" else {}
            base.update(scene_params or {})
            scene_p = build(scenes.GapParams, base, "scene_params")
        return cls(scene=scene, scene_params=scene_p, reward=reward_cfg, robot=build(RobotParams, robot_kw, "robot"),
                   lidar=build(LidarParams, lidar_params, "lidar"), noise=NoiseCfg(**noise), **fields)

    @classmethod
    def from_config(cls, env: Mapping[str, Any], reward: Mapping[str, Any], **overrides: Any) -> WBCEnvCfg:
        """From the Hydra `env` and `reward` groups (plain dicts), with the gymnasium id's defaults (its scene,
        Corridor-env's continuous mode) and keyword `overrides` (e.g. tolerance_m). A bad value's message names
        its config key (`env.timeout_s: 0.0 must be > 0`, `env.scene.tunnel_width_m: ...`)."""
        kwargs = {"reward": reward, "timeout_s": env["timeout_s"], "prob_new_layout": env["prob_new_layout"],
                  "prob_proceed": env["prob_proceed"], "obs_noise": env["obs_noise"],
                  "action_noise": env["action_noise"], "lidar_params": dict(env["lidar"]),
                  "scene_params": dict(env["scene"]), "action_repeat": env.get("action_repeat", 1), **overrides}
        try:
            return as_env_cfg(env["id"], kwargs)
        except ValueError as e:
            raise ValueError(config_key_message(str(e))) from None


# field path of a WBCEnvCfg message -> the Hydra config key it came from
CONFIG_KEYS = (("env id:", "env.id:"), ("scene_params.", "env.scene."), ("lidar.", "env.lidar."),
               ("noise.obs:", "env.obs_noise:"), ("noise.action:", "env.action_noise:"), ("timeout_s:", "env.timeout_s:"),
               ("action_repeat:", "env.action_repeat:"),
               ("prob_new_layout:", "env.prob_new_layout:"), ("prob_proceed:", "env.prob_proceed:"))


def config_key_message(msg: str) -> str:
    for path, key in CONFIG_KEYS:
        if msg.startswith(path):
            return key + msg[len(path):]
    return msg


def hydra_schema(cls, cls_name: str, **defaults: Any):
    """A mutable dataclass with `cls`'s fields, types and defaults (`defaults` replaces some), without its checks:
    Hydra's structured-config node for a frozen config (OmegaConf makes frozen nodes read-only)."""
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        if f.name in defaults:
            spec = field(default=defaults[f.name])
        elif f.default_factory is not dataclasses.MISSING:
            spec = field(default_factory=f.default_factory)
        else:
            spec = field(default=f.default)
        specs.append((f.name, hints[f.name], spec))
    return dataclasses.make_dataclass(cls_name, specs)


# WBCEnvCfg's fields that the keyword form takes as they are (the others are built from their own keywords)
PASSTHROUGH_FIELDS = tuple(f.name for f in dataclasses.fields(WBCEnvCfg)
                           if f.name not in ("scene", "scene_params", "reward", "robot", "lidar", "noise"))


def default_of(cls, name: str) -> Any:
    """The default of dataclass `cls`'s field `name` (for schemas that must not repeat it)."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def env_cfg(cfg: Mapping[str, Any], **overrides) -> WBCEnvCfg:
    """The typed config of one training sim from a run's config (its `env` and `reward` groups, the ADR's start
    tolerance), checked once, here: a bad value raises a one-line ValueError naming its config key. No simulator
    is started, and nothing heavier than this module is imported (`wbc.run` checks a config with it before torch)."""
    return WBCEnvCfg.from_config(cfg["env"], cfg["reward"], tolerance_m=cfg["adr"]["tolerance_start_m"],
                                 **overrides)


def as_env_cfg(env_id: str, spec: WBCEnvCfg | Mapping[str, Any] | None = None) -> WBCEnvCfg:
    """The config of one sim of gymnasium id `env_id`: `spec` itself (its scene must be the id's), or the id's
    defaults with `spec`'s keywords on top (`WBCEnvCfg.from_kwargs`)."""
    if env_id not in ENV_IDS:
        raise ValueError(f"env id: {env_id!r} not in {sorted(ENV_IDS)}")
    if isinstance(spec, WBCEnvCfg):
        if spec.scene != ENV_IDS[env_id]["scene"]:
            raise ValueError(f"cfg.scene: {spec.scene!r}, but {env_id} is scene {ENV_IDS[env_id]['scene']!r}")
        return spec
    return WBCEnvCfg.from_kwargs(**{**ENV_IDS[env_id], **dict(spec or {})})
