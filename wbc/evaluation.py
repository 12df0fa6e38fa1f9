"""Policy evaluation at fixed goal tolerances (ADR off), fresh episodes with fixed seeds, in parallel workers.

Pure Python (no Hydra): `wbc.evaluate` is the command-line front end. Each worker steps several envs together and
evaluates the policy once per step for all of them; episode k always uses reset seed `seed + k`, so every policy
(learned sampled, learned greedy, scripted, random) meets the same layouts. `random` draws uniform actions (the
chance level of a configuration, e.g. for `make learn-check`).
"""

from __future__ import annotations

import math
import multiprocessing as mp
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from wbc.envs.config import WBCEnvCfg, as_env_cfg
from wbc.envs.sims import COLLISION
from wbc.envs.wbc_env import TERMINATIONS


# the standard normal's 97.5 % quantile as scipy.special.ndtri gives it (statistics.NormalDist's is 1 ulp smaller),
# so that the intervals are bit for bit scipy's `binomtest(k, n).proportion_ci(method="wilson")`
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion, without continuity correction, in Newcombe's (1998)
    form; (0, 1) when there is no episode. Written out rather than taken from scipy.stats, whose import is ~3 s of
    every training process's start on this machine; tests/test_evaluation.py holds it equal to scipy's."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 2 * (n + Z95**2)
    center = (2 * n * p + Z95**2) / denom
    delta = Z95 / denom * math.sqrt(4 * n * p * (1 - p) + Z95**2)
    return (0.0 if successes == 0 else center - delta, 1.0 if successes == n else center + delta)


@dataclass
class EpisodeResult:
    seed: int
    termination: str
    success: bool
    final_goal_dist_m: float
    steps: int
    ret: float
    scene: Any = None  # with `record_states`: the episode's layout (wbc.sim.scenes.Scene)
    states: np.ndarray | None = None  # with `record_states`: robot (x, y, yaw, q1, q4) at reset and after each step
    # with `record_transitions`: (observations [T, 412], actions [T, 5], rewards [T]) of every step
    transitions: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    features: tuple[tuple[str, float], ...] = ()  # the layout's drawn values (wbc.sim.scenes.Scene.features)
    collided: tuple[str, ...] = ()  # a collision's `<robot part> -> <what>` contacts (WBCEnv.collision_report)
    # the episode's simulated time: its simulator steps x the step's 0.04 s (`steps` counts decisions, each held for
    # `action_repeat` simulator steps; an episode can end inside a held action)
    time_s: float = 0.0


@dataclass
class EvalJob:
    """One worker's share: these episode seeds at this tolerance with this policy."""

    env_id: str
    env_cfg: WBCEnvCfg | dict  # a config, or keywords on top of the id's defaults (wbc.envs.config.as_env_cfg)
    tolerance_m: float
    seeds: list[int]
    policy: str  # sampled | greedy | scripted | random | dagger (the checkpoint's sampled policy acts, the scripted
    # controller labels: recorded transitions carry its action; with probability `expert_prob` it also acts)
    checkpoint: str | None = None
    parallel_envs: int = 8
    torch_seed: int = 0
    video_dir: str | None = None
    video_episodes: int = 0
    record_states: bool = False
    record_transitions: bool = False
    expert_prob: float = 0.0


def _load_policy(checkpoint: str, sim):
    import torch

    from wbc.agent.models import actor_critic_for

    state = torch.load(checkpoint, map_location="cpu", weights_only=True)
    ac = actor_critic_for(sim, state["config"]["agent"])
    ac.module.load_state_dict(state["model"])
    ac.module.eval()
    return ac


class _Actor:
    """The job's policy over the batch: actions for the sims with an episode (and, for dagger, the controller's
    labels); scripted controllers are reset with their sim's episode."""

    def __init__(self, job: EvalJob, envs: list) -> None:
        import torch

        self.job, self.envs, self.torch = job, envs, torch
        self.rng = np.random.default_rng(job.torch_seed)
        self.ctrls, self.logits_fn = None, None
        if job.policy in ("scripted", "dagger"):
            from wbc.controllers.scripted import make_controller

            self.ctrls = [make_controller(e) for e in envs]
        if job.policy not in ("random", "scripted"):
            self.logits_fn = _load_policy(job.checkpoint, envs[0]).logits

    def reset(self, i: int) -> None:
        if self.ctrls is not None:
            self.ctrls[i].reset()

    def __call__(self, obs: np.ndarray, idx: list[int]) -> tuple[dict, dict | None]:
        job, torch = self.job, self.torch
        if job.policy == "random":
            return {i: self.rng.integers(0, self.envs[i].action_space.nvec) for i in idx}, None
        if job.policy == "scripted":
            return {i: self.ctrls[i].act(obs[i]) for i in idx}, None
        with torch.no_grad():
            logits = self.logits_fn(torch.from_numpy(obs[idx]))
            acts = logits.argmax(-1) if job.policy == "greedy" else torch.distributions.Categorical(
                logits=logits).sample()
        actions = dict(zip(idx, acts.numpy()))
        if job.policy != "dagger":
            return actions, None
        labels = {i: self.ctrls[i].act(obs[i]) for i in idx}  # the controller's action where the learner drove
        for i in idx:
            if self.rng.uniform() < job.expert_prob:
                actions[i] = labels[i]
        return actions, labels

    def close(self) -> None:
        for c in self.ctrls or []:
            c.close()


def run_job(job: EvalJob) -> list[EpisodeResult]:
    """Evaluate `job.seeds` episodes; several envs step together as one `SimBatch` (sims without an episode left
    step in place, their outputs unused: each sim's trajectory depends only on its own actions and generator), one
    policy call per step."""
    import torch

    from wbc.envs.sims import SimBatch

    torch.set_num_threads(1)
    torch.manual_seed(job.torch_seed)
    n_par = max(1, min(job.parallel_envs, len(job.seeds)))
    render = job.video_dir is not None and job.video_episodes > 0
    cfg = as_env_cfg(job.env_id, job.env_cfg).replace(tolerance_m=job.tolerance_m)
    envs = [gym.make(job.env_id, disable_env_checker=True,
                     cfg=cfg.replace(render_mode="rgb_array") if render and i == 0 else cfg).unwrapped
            for i in range(n_par)]
    batch = SimBatch(envs)
    still = np.full(5, (envs[0].robot_p.n_bins - 1) // 2, dtype=np.int64)  # zero acceleration
    actor = _Actor(job, envs)
    queue = list(job.seeds)
    active: list[dict | None] = [None] * n_par
    obs = np.zeros((n_par,) + envs[0].observation_space.shape, dtype=np.float32)
    results: list[EpisodeResult] = []
    frames: list[np.ndarray] = []
    videos_done = 0

    def start(i: int) -> None:
        seed = queue.pop(0)
        obs[i], _ = envs[i].reset(seed=seed)
        actor.reset(i)
        active[i] = {"seed": seed, "ret": 0.0, "steps": 0, "states": [_robot_state(envs[i])] if job.record_states
                     else None, "steps_seen": ([], [], []) if job.record_transitions else None}

    for i in range(n_par):
        if queue:
            start(i)
    while any(a is not None for a in active):
        idx = [i for i, a in enumerate(active) if a is not None]
        actions, labels = actor(obs, idx)
        step_actions = np.tile(still, (n_par, 1))
        for i in idx:
            step_actions[i] = envs[i]._checked_action(actions[i])  # before the int64 row would cast a float
        obs_before = obs.copy() if job.record_transitions else None
        all_obs, rewards, terminated, truncated, infos = batch.act(step_actions, check=False)
        for i in idx:
            obs[i] = all_obs[i]
            r, a = float(rewards[i]), active[i]
            if a["steps_seen"] is not None:  # the observation the action was chosen on, the action, its reward
                act = step_actions[i].copy() if labels is None else np.asarray(labels[i], dtype=np.int64)
                for seen, v in zip(a["steps_seen"], (obs_before[i], act, r)):
                    seen.append(v)
            a["ret"] += r
            a["steps"] += 1
            if a["states"] is not None:
                a["states"].append(_robot_state(envs[i]))
            if render and i == 0 and videos_done < job.video_episodes and a["steps"] % 4 == 1:
                frames.append(envs[0].render())
            if terminated[i] or truncated[i]:
                results.append(_result(a, infos, i, envs[i], job.record_states))
                if render and i == 0 and videos_done < job.video_episodes:
                    videos_done += 1
                active[i] = None
                if queue:
                    start(i)
    if render and frames:
        import imageio

        path = Path(job.video_dir) / f"{job.policy}_tol{job.tolerance_m:g}.gif"
        path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimsave(path, frames, duration=0.16, loop=0)
    for e in envs:
        e.close()
    actor.close()
    return results


def _result(a: dict, infos: dict, i: int, env, with_scene: bool = False) -> EpisodeResult:
    """The finished episode of sim i (`env`), with its layout's features (and, `with_scene`, its layout)."""
    code = int(infos["termination"][i])
    return EpisodeResult(a["seed"], TERMINATIONS[code - 1] if code else "", bool(infos["success"][i]),
                         float(infos["goal_dist_m"][i]), a["steps"], float(a["ret"]),
                         env.scene if with_scene else None,
                         np.array(a["states"]) if a["states"] is not None else None,
                         tuple(np.array(v) for v in a["steps_seen"]) if a["steps_seen"] is not None else None,
                         env.scene.features, env.collision_report() if code == COLLISION else (),
                         float(env.steps * env.cfg.robot.dt_s))


def _robot_state(env) -> np.ndarray:
    return np.concatenate([env.robot.pose, env.robot.q])


def summarise(results: list[EpisodeResult], bins: dict[str, int] | None = None) -> dict[str, Any]:
    """Success rate (Wilson 95 %), endings, the collision episodes per robot part and per obstacle kind they touched
    (`collisions_by_part`, `collisions_by_obstacle`: an episode counts once under each part / kind its contacts
    name), the mean final EE-goal distance of unsuccessful episodes, mean time and return; with `bins`
    ({feature: count}) also `by_feature`: the same per equal-width bin of each layout feature, and `episode_rows`:
    one row per episode (reset seed, ending, success, final EE-goal distance, time and every layout feature), so
    that the episodes can be split by two features at once afterwards without running them again."""
    out = _rates(results)
    if bins:
        out["by_feature"] = {name: feature_bins(results, name, count) for name, count in bins.items()}
        out["episode_rows"] = [{"seed": r.seed, "termination": r.termination, "success": r.success,
                                "final_goal_dist_m": r.final_goal_dist_m, "time_s": r.time_s,
                                "collided": list(r.collided), **dict(r.features)} for r in results]
    return out


def feature_bins(results: list[EpisodeResult], name: str, count: int) -> list[dict[str, Any]]:
    """`count` equal-width bins over the observed range of layout feature `name` (the last bin closed; one bin if
    every episode has the same value), each with its range and `summarise`'s rates."""
    values = np.array([dict(r.features)[name] for r in results])
    edges = bin_edges(values, count)
    which = bin_index(values, edges)
    return [{"range": [float(edges[b]), float(edges[b + 1])],
             **_rates([r for r, w in zip(results, which) if w == b])} for b in range(len(edges) - 1)]


def bin_edges(values: np.ndarray, count: int) -> np.ndarray:
    """`count` equal-width bins' edges over the observed range of `values` (one bin if they are all equal)."""
    lo, hi = float(values.min()), float(values.max())
    return np.linspace(lo, hi, (count if hi > lo else 1) + 1)


def bin_index(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The bin of each value under `edges` (the last bin closed)."""
    return np.minimum(np.searchsorted(edges, values, side="right") - 1, len(edges) - 2)


def _rates(results: list[EpisodeResult]) -> dict[str, Any]:
    n = len(results)
    k = sum(r.success for r in results)
    failed = [r.final_goal_dist_m for r in results if not r.success]
    lo, hi = wilson_interval(k, n)
    parts, touched = Counter(), Counter()  # collision episodes per robot part and per what it touched
    for r in results:
        parts.update({c.split(" -> ")[0] for c in r.collided})
        touched.update({c.split(" -> ")[1] for c in r.collided})
    return {"episodes": n, "successes": k, "success_rate": k / n if n else None, "wilson95": [lo, hi],
            "terminations": {t: sum(r.termination == t for r in results) for t in TERMINATIONS},
            "collisions_by_part": dict(parts.most_common()), "collisions_by_obstacle": dict(touched.most_common()),
            "mean_final_goal_dist_unsuccessful_m": float(np.mean(failed)) if failed else None,
            "mean_episode_time_s": float(np.mean([r.time_s for r in results])) if n else None,
            "mean_return": float(np.mean([r.ret for r in results])) if n else None}


def _jobs(env_id: str, env_cfg: WBCEnvCfg | dict, tolerance_m: float, seeds: list[int], policy: str,
          checkpoint: str | None,
          workers: int, video_dir: str | None = None, video_episodes: int = 0,
          record_states: bool = False, record_transitions: bool = False,
          expert_prob: float = 0.0) -> list[EvalJob]:
    shares = [seeds[w::workers] for w in range(workers) if seeds[w::workers]]
    return [EvalJob(env_id, env_cfg, float(tolerance_m), share, policy, checkpoint, torch_seed=seeds[0] + 7919 * w,
                    video_dir=video_dir if w == 0 else None, video_episodes=video_episodes if w == 0 else 0,
                    record_states=record_states, record_transitions=record_transitions, expert_prob=expert_prob)
            for w, share in enumerate(shares)]


def _run(jobs: list[EvalJob], workers: int) -> list[list[EpisodeResult]]:
    workers = min(workers, len(jobs))  # no process without a job (workers=64 for 2 episodes starts 2)
    if workers > 1:
        with mp.get_context("spawn").Pool(workers) as pool:
            return pool.map(run_job, jobs)
    return [run_job(j) for j in jobs]


def rollouts(env_id: str, env_cfg: WBCEnvCfg | dict, tolerance_m: float, seeds: list[int], policy: str,
             checkpoint: str | None, workers: int, record_states: bool = False,
             record_transitions: bool = False, expert_prob: float = 0.0) -> list[EpisodeResult]:
    """Episodes at these reset seeds, split over `workers` processes, in seed order."""
    jobs = _jobs(env_id, env_cfg, tolerance_m, seeds, policy, checkpoint, workers, record_states=record_states,
                 record_transitions=record_transitions, expert_prob=expert_prob)
    return sorted((r for out in _run(jobs, workers) for r in out), key=lambda r: r.seed)


def evaluate(env_id: str, env_cfg: WBCEnvCfg | dict, tolerances: list[float], episodes: int, seed: int,
             policies: list[str],
             checkpoint: str | None, workers: int, video_dir: str | None = None,
             video_episodes: int = 0, bins: dict[str, int] | None = None) -> dict:
    """{policy: {tolerance: summary}} over `episodes` fresh episodes per tolerance (seeds seed .. seed+episodes-1);
    every (policy, tolerance) share goes to one pool of `workers` processes. `bins`: see `summarise`."""
    if len(set(map(float, tolerances))) != len(tolerances):
        raise ValueError(f"tolerances={list(tolerances)}: a tolerance appears twice (its episodes would be counted "
                         f"twice)")
    seeds = list(range(seed, seed + episodes))
    jobs, keys = [], []
    for policy in policies:
        for tol in map(float, tolerances):
            share = _jobs(env_id, env_cfg, tol, seeds, policy, checkpoint, workers, video_dir, video_episodes)
            jobs += share
            keys += [(policy, tol)] * len(share)
    grouped: dict[tuple[str, float], list[EpisodeResult]] = {}
    for key, out in zip(keys, _run(jobs, workers)):
        grouped.setdefault(key, []).extend(out)
    return {policy: {f"{tol:g}": summarise(sorted(grouped[(policy, tol)], key=lambda r: r.seed), bins)
                     for tol in map(float, tolerances)} for policy in policies}


def with_scene(env_cfg: dict, scene: dict) -> dict:
    """The env option `env_cfg` with the scene generator's fields in `scene` replaced (one layout factor changed)."""
    return {**env_cfg, "scene": {**(env_cfg.get("scene") or {}), **scene}} if scene else env_cfg


def eval_env_cfg(env_cfg: dict, reward_cfg: dict) -> WBCEnvCfg:
    """The sims' config for evaluation: as in training, but no continuous mode (fresh episodes, SPEC §9 item 11);
    the tolerance is set per job."""
    return WBCEnvCfg.from_config(env_cfg, reward_cfg, prob_proceed=0.0)


def write_eval(out: Path, *, policy: str, env_cfg: dict, reward_cfg: dict, tolerances: list[float], episodes: int,
               seed: int, workers: int, checkpoint: str | None = None, meta: dict | None = None,
               video: bool = False, video_episodes: int = 0, extra: dict | None = None,
               bins: dict[str, int] | None = None) -> dict:
    """Evaluate (learned: sampled + greedy; or scripted) and write the eval JSON atomically; returns it."""
    import json
    import os
    import time

    from wbc.runlog import machine_record

    modes = [policy] if policy in ("scripted", "random") else ["sampled", "greedy"]
    t = time.perf_counter()
    results = evaluate(env_cfg["id"], eval_env_cfg(env_cfg, reward_cfg), tolerances, episodes, seed, modes,
                       checkpoint, workers, video_dir=str(out.parent / "videos") if video else None,
                       video_episodes=video_episodes, bins=bins)
    payload = {**(meta or {}), "policy": policy, "env": env_cfg["name"], "env_id": env_cfg["id"],
               "reward": reward_cfg["name"], "episodes": episodes, "seed": seed,
               "tolerances": [float(x) for x in tolerances], "wall_s": time.perf_counter() - t, "workers": workers,
               "host": machine_record(), "results": results, **(extra or {})}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, out)
    return payload


def checkpoint_meta(state: dict, run_dir: Path, checkpoint: Path) -> dict:
    c = state["config"]
    return {"run": str(run_dir), "checkpoint": str(checkpoint), "frames": int(state["frames"]),
            "iteration": int(state["iteration"]), "train_env": c["env"]["name"], "budget": c["budget"]["name"],
            "train_seed": c["seed"], "train_reward": c["reward"]["name"]}
