"""Curricula over env parameters: success-rate levels (the seed's ADR rule) and linear schedules over frames.

A curriculum drives one numeric env parameter (`WBCEnvCfg.with_param`'s names: `tolerance_m`, `timeout_s`,
`scene.spawn_range_x_m`, `scene.shelf_gap_m.1`, ...). The trainer owns the curricula, calls `update` once per PPO
iteration with the finished episodes and the frame count, and pushes every value to every sim
(`BatchedWBCEnv.set_param`); each is logged as `curriculum/<name>` and stored in the checkpoint (`state_dict`).

`LevelCurriculum` is the rule of the seed's reference code (SPEC §6), for any parameter and either direction: the
value moves from `start` towards `end` in `steps` equal steps. Each sim keeps a ring buffer of its last `window`
episode outcomes; the success rate is the mean over sims of their buffer means. Once per iteration (or every
`update_every` iterations): at >= `advance_at` the value takes one step towards `end` (and that is remembered); at
<= `retreat_at`, and only if a step is remembered, it goes one step back and the memory is cleared. The goal-tolerance
ADR is the instance `ToleranceADR` (0.5 -> 0.05 m in 25 steps at 0.63 / 0.10). `retreat="always"` (beyond the paper)
drops the memory condition: every decision at <= `retreat_at` steps back, so a policy that stops succeeding is
walked back to easier values until it succeeds again.

`LinearSchedule` is the reference training script's `-cl param:start:end:begin:steps`: the value goes linearly from
`start` (until frame `begin_frames`) to `end` (at `begin_frames + span_frames`), in `steps` equal jumps (0: smoothly).

`StageTrigger` is a one-way switch on the same success signal: once the rate reaches `advance_at` it fires, for good,
and from then on its `set` values are in force: learner settings (`agent.lr`, `agent.entropy_coef`) and env
parameters. A curriculum gated on it (`after`) starts then. Its value is 0 before and 1 after. It is how one run
holds the two stages that take Gap-env to 0.05 m (learn at 0.5 m, then the ADR with a smaller lr and entropy bonus).

`update_every`: the reference decides once per 32,768-frame batch (16 sims x 2,048 steps), by when every sim's
5-episode buffer holds fresh outcomes. With small batches (2,048 frames) a decision every batch acts on outcomes
from before the last change and shrinks several steps in a row (measured: 0.5 -> 0.43 in 4 batches, then success
0.19); `update_every=16` restores the reference's cadence in frames.
"""

from __future__ import annotations

from collections import deque
from typing import Iterable


class SuccessBuffers:
    """Per-sim ring buffers of the last `window` episode outcomes; the success signal of the level curricula."""

    def __init__(self, window: int, num_sims: int) -> None:
        self.buffers = [deque(maxlen=window) for _ in range(num_sims)]

    def record(self, episodes: Iterable[tuple[int, bool]]) -> None:
        """Add finished episodes as (sim index, success)."""
        for sim, success in episodes:
            self.buffers[sim].append(1.0 if success else 0.0)

    @property
    def success_rate(self) -> float | None:
        """Mean over sims (with at least one episode) of their buffer means; None before any episode."""
        means = [sum(b) / len(b) for b in self.buffers if b]
        return sum(means) / len(means) if means else None

    def _buffers_state(self) -> list[list[float]]:
        return [list(b) for b in self.buffers]

    def _load_buffers(self, values: list[list[float]], what: str) -> None:
        if len(values) != len(self.buffers):
            raise ValueError(f"{what} state has {len(values)} sims, this run has {len(self.buffers)}")
        for b, v in zip(self.buffers, values):
            b.clear()
            b.extend(float(x) for x in v)


class ParamTerm:
    """A curriculum over one env parameter (`param`, its current `value`)."""

    param: str
    value: float

    def env_values(self) -> dict[str, float]:
        """The env parameters it sets now (pushed to every sim after each iteration)."""
        return {self.param: self.value}

    def agent_values(self) -> dict[str, float]:
        """The learner settings it puts in force (only a stage trigger has any)."""
        return {}


# when a `levels` curriculum steps back at `retreat_at`: "once" right after each advance (SPEC §6, the paper's rule:
# one step back per step forward), "always" at every decision whose rate is that low (beyond the paper: a policy
# that stops succeeding gets an easier value back, step by step, down to the start)
RETREAT_RULES = ("once", "always")


class LevelCurriculum(SuccessBuffers, ParamTerm):
    """One env parameter moved between `start` and `end` in `steps` steps by the success-rate rule."""

    kind = "levels"

    def __init__(self, name: str, param: str, start: float, end: float, steps: int = 10, advance_at: float = 0.63,
                 retreat_at: float = 0.10, window: int = 5, num_sims: int = 1, enabled: bool = True,
                 update_every: int = 1, after: str | None = None, retreat: str = "once") -> None:
        if retreat not in RETREAT_RULES:
            raise ValueError(f"curriculum {name}: retreat={retreat!r} not in {RETREAT_RULES}")
        if steps < 1 or window < 1 or num_sims < 1 or update_every < 1:
            raise ValueError(f"curriculum {name}: steps ({steps}), window ({window}), num_sims ({num_sims}) and "
                             f"update_every ({update_every}) must be >= 1")
        if not 0.0 <= retreat_at < advance_at <= 1.0:
            raise ValueError(f"curriculum {name}: need 0 <= retreat_at ({retreat_at}) < advance_at ({advance_at}) "
                             f"<= 1")
        self.name, self.param, self.after = name, param, after
        self.start, self.end, self.steps = float(start), float(end), int(steps)
        self.step_size = (self.end - self.start) / self.steps  # signed: towards `end`
        self.lo, self.hi = min(self.start, self.end), max(self.start, self.end)
        self.advance_at, self.retreat_at, self.window = float(advance_at), float(retreat_at), int(window)
        self.enabled = bool(enabled)
        self.update_every = int(update_every)
        self.retreat = retreat
        self.calls = 0
        self.value = self.start
        self.last_adaption = False
        super().__init__(self.window, num_sims)

    @property
    def done(self) -> bool:
        """At the end value (what a curriculum gated on this one waits for)."""
        return not self.enabled or self.value == self.end

    def _move(self, sign: int) -> None:
        # round away float drift so `steps` steps land exactly on the end value
        self.value = round(min(self.hi, max(self.lo, self.value + sign * self.step_size)), 10)

    def update(self, episodes: Iterable[tuple[int, bool]] = (), frames: int = 0) -> float:
        """Record the episodes of one PPO iteration, apply the rule once, return the (new) value."""
        self.record(episodes)
        self.calls += 1
        rate = self.success_rate
        if not self.enabled or rate is None or self.calls % self.update_every:
            return self.value
        if rate >= self.advance_at:
            self._move(+1)
            self.last_adaption = True
        elif rate <= self.retreat_at and (self.last_adaption or self.retreat == "always"):
            self._move(-1)
            self.last_adaption = False
        return self.value

    def state_dict(self) -> dict:
        return {"value": self.value, "last_adaption": self.last_adaption, "calls": self.calls,
                "buffers": self._buffers_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_buffers(state["buffers"], self.name)
        self.value = float(state["value"])
        self.last_adaption = bool(state["last_adaption"])
        self.calls = int(state.get("calls", 0))


class LinearSchedule(ParamTerm):
    """One env parameter as a function of the frame count (the reference's `-cl param:start:end:begin:steps`)."""

    kind = "linear"

    def __init__(self, name: str, param: str, start: float, end: float, begin_frames: int = 0,
                 span_frames: int = 1, steps: int = 0) -> None:
        if begin_frames < 0 or span_frames < 1 or steps < 0:
            raise ValueError(f"curriculum {name}: need begin_frames >= 0 ({begin_frames}), span_frames >= 1 "
                             f"({span_frames}) and steps >= 0 ({steps})")
        self.name, self.param, self.after = name, param, None
        self.start, self.end = float(start), float(end)
        self.begin, self.span, self.steps = int(begin_frames), int(span_frames), int(steps)
        self.value = self.start
        self.success_rate = None  # no success signal: a schedule

    def at(self, frames: int) -> float:
        f = min(1.0, max(0.0, (frames - self.begin) / self.span))
        if self.steps:
            f = int(f * self.steps + 1e-9) / self.steps
        return round(self.start + f * (self.end - self.start), 10)

    @property
    def done(self) -> bool:
        return self.value == self.end

    def update(self, episodes: Iterable[tuple[int, bool]] = (), frames: int = 0) -> float:
        self.value = self.at(frames)
        return self.value

    def state_dict(self) -> dict:
        return {"value": self.value}

    def load_state_dict(self, state: dict) -> None:
        self.value = float(state["value"])


AGENT_PARAMS = ("agent.lr", "agent.entropy_coef", "agent.desired_kl")  # the learner settings a stage trigger may set


class StageTrigger(SuccessBuffers):
    """Fires once, for good, when the success rate reaches `advance_at` (checked every `update_every` calls); from
    then on `set` ({name: value}, learner settings `AGENT_PARAMS` or env parameters) is in force."""

    kind = "trigger"

    def __init__(self, name: str, set_values: dict[str, float], advance_at: float = 0.9, window: int = 5,
                 num_sims: int = 1, update_every: int = 1, after: str | None = None) -> None:
        if window < 1 or num_sims < 1 or update_every < 1:
            raise ValueError(f"curriculum {name}: window ({window}), num_sims ({num_sims}) and update_every "
                             f"({update_every}) must be >= 1")
        if not 0.0 < advance_at <= 1.0:
            raise ValueError(f"curriculum {name}: need 0 < advance_at ({advance_at}) <= 1")
        if not set_values:
            raise ValueError(f"curriculum {name}: a trigger needs at least one value to `set`")
        self.name, self.after, self.param = name, after, None
        self.set_values = {str(k): float(v) for k, v in set_values.items()}
        self.advance_at, self.window, self.update_every = float(advance_at), int(window), int(update_every)
        self.calls = 0
        self.fired_at: int | None = None  # the frame count of the decision that fired it
        super().__init__(self.window, num_sims)

    @property
    def fired(self) -> bool:
        return self.fired_at is not None

    done = fired
    value = property(lambda self: 1.0 if self.fired else 0.0)

    def agent_values(self) -> dict[str, float]:
        """The learner settings in force from this trigger ({"lr": ..}; empty before it fires)."""
        if not self.fired:
            return {}
        return {k.split(".", 1)[1]: v for k, v in self.set_values.items() if k in AGENT_PARAMS}

    def env_values(self) -> dict[str, float]:
        if not self.fired:
            return {}
        return {k: v for k, v in self.set_values.items() if k not in AGENT_PARAMS}

    def update(self, episodes: Iterable[tuple[int, bool]] = (), frames: int = 0) -> float:
        self.record(episodes)
        self.calls += 1
        rate = self.success_rate
        if not self.fired and rate is not None and self.calls % self.update_every == 0 and rate >= self.advance_at:
            self.fired_at = int(frames)
        return self.value

    def state_dict(self) -> dict:
        return {"fired_at": self.fired_at, "calls": self.calls, "buffers": self._buffers_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_buffers(state["buffers"], self.name)
        self.fired_at = None if state["fired_at"] is None else int(state["fired_at"])
        self.calls = int(state.get("calls", 0))


class ToleranceADR(LevelCurriculum):
    """The goal-tolerance ADR (SPEC §6): `tolerance_m` from `start_m` down to `end_m`."""

    def __init__(self, start_m: float = 0.5, end_m: float = 0.05, steps: int = 25, shrink_at: float = 0.63,
                 grow_at: float = 0.10, window: int = 5, num_sims: int = 1, enabled: bool = True,
                 update_every: int = 1, after: str | None = None, retreat: str = "once") -> None:
        if not (start_m > 0 and end_m > 0):
            raise ValueError(f"adr: tolerances must be positive (start {start_m}, end {end_m})")
        if end_m > start_m:
            raise ValueError(f"adr.tolerance_end_m {end_m} > adr.tolerance_start_m {start_m}")
        if steps < 1 or window < 1 or num_sims < 1 or update_every < 1:
            raise ValueError(f"adr: steps ({steps}), window ({window}) and num_sims ({num_sims}) must be >= 1")
        if not 0.0 <= grow_at < shrink_at <= 1.0:
            raise ValueError(f"adr: need 0 <= grow_at ({grow_at}) < shrink_at ({shrink_at}) <= 1")
        super().__init__("tolerance", "tolerance_m", start_m, end_m, steps, shrink_at, grow_at, window, num_sims,
                         enabled, update_every, after, retreat)

    # the ADR's own names for the general fields
    tolerance = property(lambda self: self.value, lambda self, v: setattr(self, "value", v))
    shrink_at = property(lambda self: self.advance_at)
    grow_at = property(lambda self: self.retreat_at)
    delta = property(lambda self: -self.step_size)

    def state_dict(self) -> dict:
        return {"tolerance": self.value, "last_adaption": self.last_adaption, "calls": self.calls,
                "buffers": self._buffers_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_buffers(state["buffers"], "adr")
        self.value = float(state["tolerance"])
        self.last_adaption = bool(state["last_adaption"])
        self.calls = int(state.get("calls", 0))


Term = LevelCurriculum | LinearSchedule | StageTrigger


def build_curricula(terms: dict, num_sims: int) -> list[Term]:
    """The curricula of the config's `curriculum.terms` (name -> fields of `wbc.config.CurriculumTermCfg`)."""
    out: list[Term] = []
    for name, t in terms.items():
        if t["kind"] == "levels":
            out.append(LevelCurriculum(name, t["param"], t["start"], t["end"], t["steps"], t["advance_at"],
                                       t["retreat_at"], t["window"], num_sims, update_every=t["update_every"],
                                       after=t.get("after"), retreat=t.get("retreat", "once")))
        elif t["kind"] == "linear":
            out.append(LinearSchedule(name, t["param"], t["start"], t["end"], t["begin_frames"], t["span_frames"],
                                      t["steps"]))
        elif t["kind"] == "trigger":
            out.append(StageTrigger(name, t["set"], t["advance_at"], t["window"], num_sims,
                                    update_every=t["update_every"], after=t.get("after")))
        else:
            raise ValueError(f"curriculum.terms.{name}.kind={t['kind']!r} not in (levels, linear, trigger)")
    return out
