"""Every curriculum of a run, as one object the trainer owns: the reverse start curriculum (`start`), the goal
tolerance ADR (`adr`) and the `curriculum.terms` over other env parameters and stage triggers.

Once per PPO iteration `update` applies each rule to the iteration's finished episodes; `push` sends every value
to every sim; `agent_values` are the learner settings the fired stage triggers put in force; `row` is what
metrics.csv logs; `state_dict` goes into the checkpoint. Order and gates: the start curriculum acts first and
alone; the tolerance ADR acts once it is done and once `adr.after` (a term) is done; a term with `after` acts once
that curriculum is done.
"""

from __future__ import annotations

import logging
from typing import Callable

from wbc.curriculum.adr import Term, ToleranceADR, build_curricula
from wbc.curriculum.starts import StartCurriculum

log = logging.getLogger("wbc.curriculum")


class Curricula:
    def __init__(self, cfg: dict, num_sims: int) -> None:
        a, st = cfg["adr"], cfg["start"]
        self.adr = ToleranceADR(a["tolerance_start_m"], a["tolerance_end_m"], a["steps"], a["shrink_at"],
                                a["grow_at"], a["window"], num_sims=num_sims, enabled=a["enabled"],
                                update_every=a["update_every"], after=a.get("after"),
                                retreat=a.get("retreat", "once"))
        self.starts = StartCurriculum(st["step"], st["advance_at"], st["retreat_at"], st["window"], num_sims,
                                      enabled=st["enabled"])
        self.terms: list[Term] = build_curricula(
            cfg.get("curriculum", {}).get("terms", {}), num_sims)

    def update(self, outcomes: list[tuple[int, bool]], frames: int) -> None:
        """One iteration's decision of every curriculum (`outcomes`: (sim, success) of its finished episodes)."""
        done = {"start": self.starts.done, "tolerance": self.adr.done, **{c.name: c.done for c in self.terms}}
        for c in self.terms:
            if c.after is None or done[c.after]:
                c.update(outcomes, frames)
        if not self.starts.done:
            self.starts.update(outcomes)
        elif self.adr.after is None or done[self.adr.after]:
            self.adr.update(outcomes)

    def push(self, call: Callable[..., None]) -> None:
        """`call(method, *args)` on every sim: the tolerance, the start fraction, each term's parameter."""
        call("set_tolerance", self.adr.tolerance)
        if self.starts.enabled:
            call("set_start_fraction", self.starts.fraction)
        for c in self.terms:
            for param, value in c.env_values().items():
                call("set_param", param, value)

    def sim_cfg(self, sim_cfg):
        """The sims' config with the terms' current values (the first episodes start under them)."""
        for c in self.terms:
            for param, value in c.env_values().items():
                sim_cfg = sim_cfg.with_param(param, value)
        return sim_cfg

    def agent_values(self) -> dict[str, float]:
        """The learner settings in force ({"lr": .., "entropy_coef": ..}): those of every fired stage trigger."""
        out: dict[str, float] = {}
        for c in self.terms:
            out.update(c.agent_values())
        return out

    def row(self) -> dict:
        """The values in force for the iteration about to be logged (read before `update`)."""
        return {"adr/tolerance": self.adr.tolerance, "start/fraction": self.starts.fraction,
                **{f"curriculum/{c.name}": c.value for c in self.terms}}

    def row_after(self) -> dict:
        return {"adr/next_tolerance": self.adr.tolerance, "adr/success_rate": self.adr.success_rate,
                "start/success_rate": self.starts.success_rate,
                **{f"curriculum/{c.name}/success_rate": c.success_rate for c in self.terms}}

    def state_dict(self) -> dict:
        return {"adr": self.adr.state_dict(), "start": self.starts.state_dict(),
                "curricula": {c.name: c.state_dict() for c in self.terms}}

    def load_state_dict(self, state: dict) -> None:
        self.adr.load_state_dict(state["adr"])
        if self.starts.enabled:
            self.starts.load_state_dict(state["start"])
        for c in self.terms:
            if c.name in state.get("curricula", {}):
                c.load_state_dict(state["curricula"][c.name])
            else:
                log.warning("resume: the checkpoint has no state of curriculum %s; it starts at %g", c.name, c.value)
