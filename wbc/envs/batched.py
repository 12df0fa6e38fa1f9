"""Several sims stepped as one TorchRL env (batch size [num_sims]) in one process.

TorchRL's per-step bookkeeping is paid once per batch, not once per sim (STACK_NOTES: ~0.3 ms per `GymEnv` step on
this machine), and the step itself is one `SimBatch` step over arrays of all sims (wbc.envs.sims). Each sim is a
`wbc` gymnasium env adopted into that batch (its reset logic and PyBullet world stay its own); finished sims are
reset through TorchRL's partial-reset mask, so the collector keeps the true last observation of every episode in
`("next", "observation")` for GAE bootstrapping.

Besides the observation, every step outputs the statistics of the episode a sim just finished (zeros otherwise):
`episode/return`, `episode/length` (decisions: frames, each `action_repeat` simulator steps), `episode/success`, `episode/termination` (index into TERMINATIONS) and
`episode/terms` (per-episode sum of each reward term, in `term_names` order) and `episode/tolerance` (the
goal tolerance the episode ended under). The trainer reads them where `done`.
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

import wbc.envs  # noqa: F401  (registers the ids in spawned workers)
from wbc.envs.config import WBCEnvCfg, as_env_cfg
from wbc.envs.sims import SimBatch


class BatchedWBCEnv(EnvBase):
    """`num_sims` sims of one gymnasium id as a TorchRL env."""

    def __init__(self, env_id: str, num_sims: int, env_kwargs: WBCEnvCfg | Mapping[str, Any] | None = None,
                 seed: int | None = None) -> None:
        if num_sims < 1:
            raise ValueError(f"num_sims: {num_sims} must be >= 1")
        super().__init__(batch_size=torch.Size([num_sims]), device="cpu")
        cfg = as_env_cfg(env_id, env_kwargs)  # checked once for all sims
        self.sims = [gym.make(env_id, disable_env_checker=True, cfg=cfg).unwrapped for _ in range(num_sims)]
        self.batch = SimBatch(self.sims)
        first = self.sims[0]
        self.term_names = self.batch.term_names
        n, k = num_sims, len(self.term_names)
        obs_space = first.observation_space
        self.observation_spec = Composite(
            observation=Bounded(torch.as_tensor(np.broadcast_to(obs_space.low, (n, obs_space.shape[0])).copy()),
                                torch.as_tensor(np.broadcast_to(obs_space.high, (n, obs_space.shape[0])).copy()),
                                shape=(n, obs_space.shape[0]), dtype=torch.float32),
            episode=Composite(
                {"return": Unbounded((n, 1)), "length": Unbounded((n, 1), dtype=torch.int64),
                 "success": Unbounded((n, 1), dtype=torch.bool), "termination": Unbounded((n, 1), dtype=torch.int64),
                 "tolerance": Unbounded((n, 1)),
                 "terms": Unbounded((n, k))}, shape=(n,)),
            shape=(n,))
        self.action_spec = Categorical(int(first.action_space.nvec[0]), shape=(n, len(first.action_space.nvec)),
                                       dtype=torch.int64)
        self.reward_spec = Unbounded((n, 1))
        self.done_spec = Composite({k: Categorical(2, (n, 1), dtype=torch.bool)
                                    for k in ("done", "terminated", "truncated")}, shape=(n,))
        self._obs = np.zeros((n, obs_space.shape[0]), dtype=np.float32)
        self._ret = np.zeros(n)
        self._len = np.zeros(n, dtype=np.int64)
        self._terms = np.zeros((n, k))
        self._seeds: list[int | None] = [seed + i if seed is not None else None for i in range(n)]

    # ------------------------------------------------------------------ knobs the trainer uses
    def set_tolerance(self, tolerance_m: float) -> None:
        for s in self.sims:
            s.set_tolerance(tolerance_m)

    def set_start_fraction(self, fraction: float) -> None:
        for s in self.sims:
            s.set_start_fraction(fraction)

    def set_param(self, name: str, value: float) -> None:
        """A curriculum's parameter on every sim (`WBCEnv.set_param`)."""
        for s in self.sims:
            s.set_param(name, value)

    def get_param(self, name: str) -> float:
        return self.sims[0].param(name)

    def sim_state(self) -> dict:
        """Every sim's state and the running episode statistics (`WBCEnv.sim_state`)."""
        return {"sims": [s.sim_state() for s in self.sims], "obs": self._obs.copy(), "ret": self._ret.copy(),
                "len": self._len.copy(), "terms": self._terms.copy(), "seeds": list(self._seeds)}

    def load_sim_state(self, state: dict) -> np.ndarray:
        """Restore `sim_state`; returns the current observations (what the collector carries into the next step)."""
        if len(state["sims"]) != len(self.sims):
            raise ValueError(f"sim state of {len(state['sims'])} sims, this env has {len(self.sims)}")
        for s, st in zip(self.sims, state["sims"]):
            s.load_sim_state(st)
        self._obs[:], self._ret[:], self._len[:], self._terms[:] = state["obs"], state["ret"], state["len"], \
            state["terms"]
        self._seeds = list(state["seeds"])
        return self._obs.copy()

    @staticmethod
    def torch_rng_state() -> torch.Tensor:
        """The torch generator of the process this env lives in (a collector worker samples its actions from it)."""
        return torch.get_rng_state()

    @staticmethod
    def set_torch_rng_state(state: torch.Tensor) -> None:
        torch.set_rng_state(state)

    def get_tolerance(self) -> float:
        return self.sims[0].tolerance_m

    def _set_seed(self, seed: int | None) -> None:
        """Sim i is reset with seed + i on its next reset; returns nothing (TorchRL 0.14 convention)."""
        if seed is not None:
            self._seeds = [int(seed) + i for i in range(len(self.sims))]

    # ------------------------------------------------------------------ TorchRL API
    def _td(self, source: dict) -> TensorDict:
        """A [num_sims] TensorDict on the env's device (TorchRL would copy it there otherwise) of tensors this env
        built there with the batch dimension first, so without TensorDict's per-value checks: they cost 17x the
        construction itself, ~0.5 ms of every batched step (tests/envs hold the outputs to the specs)."""
        return TensorDict._new_unsafe(source, batch_size=torch.Size([len(self.sims)]), device=self.device)

    def _episode_td(self, ret, length, success, term, terms, tol) -> TensorDict:
        n = len(self.sims)
        return self._td({"return": torch.as_tensor(ret, dtype=torch.float32).view(n, 1),
                         "tolerance": torch.as_tensor(tol, dtype=torch.float32).view(n, 1),
                         "length": torch.as_tensor(length, dtype=torch.int64).view(n, 1),
                         "success": torch.as_tensor(success, dtype=torch.bool).view(n, 1),
                         "termination": torch.as_tensor(term, dtype=torch.int64).view(n, 1),
                         "terms": torch.as_tensor(terms, dtype=torch.float32)})

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = len(self.sims)
        mask = np.ones(n, dtype=bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n).numpy()
        for i in np.flatnonzero(mask):
            obs, _ = self.sims[i].reset(seed=self._seeds[i])
            self._seeds[i] = None
            self._obs[i] = obs
            self._ret[i], self._len[i] = 0.0, 0
            self._terms[i] = 0.0
        zeros = np.zeros(n)
        done = torch.zeros((n, 1), dtype=torch.bool)
        return self._td({"observation": torch.from_numpy(self._obs.copy()),
                         "episode": self._episode_td(zeros, zeros, zeros, zeros, np.zeros_like(self._terms), zeros),
                         "done": done, "terminated": done.clone(), "truncated": done.clone()})

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = len(self.sims)
        obs, reward, term, trunc, info = self.batch.act(tensordict.get("action").numpy())
        self._obs[:] = obs
        self._ret += reward
        self._len += 1
        self._terms += info["terms"]
        done_np = term | trunc
        ep_ret, ep_len, ep_succ = np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool)
        ep_term, ep_terms, ep_tol = np.zeros(n, dtype=np.int64), np.zeros_like(self._terms), np.zeros(n)
        ep_ret[done_np], ep_len[done_np], ep_succ[done_np] = self._ret[done_np], self._len[done_np], \
            info["success"][done_np]
        ep_term[done_np] = info["termination"][done_np] - 1  # index into TERMINATIONS
        ep_terms[done_np] = self._terms[done_np]
        ep_tol[done_np] = info["tolerance_m"][done_np]
        done = torch.from_numpy(done_np).view(n, 1)
        return self._td({"observation": torch.from_numpy(obs),
                         "reward": torch.from_numpy(reward.astype(np.float32)).view(n, 1),
                         "episode": self._episode_td(ep_ret, ep_len, ep_succ, ep_term, ep_terms, ep_tol),
                         "done": done, "terminated": torch.from_numpy(term).view(n, 1),
                         "truncated": torch.from_numpy(trunc).view(n, 1)})

    def close(self, *, raise_if_closed: bool = True) -> None:
        for s in self.sims:
            s.close()
        self.sims = []
        super().close(raise_if_closed=raise_if_closed)


def make_batched_env(env_id: str, num_sims: int, env_kwargs: WBCEnvCfg | Mapping[str, Any] | None = None,
                     seed: int | None = None) -> BatchedWBCEnv:
    """Top-level factory (picklable for TorchRL's spawned workers). `env_kwargs`: a `WBCEnvCfg` for every sim, or
    keywords on top of the id's defaults (`wbc.envs.config.as_env_cfg`)."""
    return BatchedWBCEnv(env_id, num_sims, env_kwargs, seed)


def make_worker_env(env_id: str, num_sims: int, env_kwargs: WBCEnvCfg | Mapping[str, Any] | None = None,
                    seed: int | None = None) -> BatchedWBCEnv:
    """`make_batched_env` for a collector's worker process, which ignores SIGINT and SIGTERM: a Ctrl-C or a cluster's
    SIGTERM reaches the whole process group, and the trainer stops its workers itself after a checkpoint. (TorchRL
    may also call the factory once in the trainer's process for the specs; the trainer re-installs its handlers.)"""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return BatchedWBCEnv(env_id, num_sims, env_kwargs, seed)
