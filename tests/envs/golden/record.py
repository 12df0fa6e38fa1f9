"""Golden trajectories of the env (issue 9): fixed seeds, fixed action sequences, resets included, all three envs and
both rewards. Recorded once from the per-sim env that the batched array code replaced; `tests/envs/test_golden.py`
replays the same actions through today's env and compares.

    python tests/envs/golden/record.py            # (re)writes tests/envs/golden/<env>-<reward>.npz

Episodes cycle through three kinds of action sequence: the scripted controller's with 5 % of the steps replaced by
random bins (episodes reach the goal, hold and succeed), random bins with the base pushed forward (collisions), and
random bins with joint 4 pushed to its limit (clamping; the baseline's joint-limit termination). The tolerance
changes once mid-way, as the ADR does. Per step the fixture keeps the reward, every reward term, terminated,
truncated, the termination reason and success, and two checksums of the observation; the full observation is kept
every `OBS_EVERY` steps (the whole trajectory would be 15 MB).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

HERE = Path(__file__).resolve().parent
STEPS = 3000
OBS_EVERY = 30
CONFIGS = [(env_id, reward) for env_id in ("wbc/Gap-v0", "wbc/GapTest-v0", "wbc/Corridor-v0")
           for reward in ("clamp", "baseline")]
# short episodes so that a fixture holds many resets; the Corridor also draws continuation goals
ENV_KWARGS = {"timeout_s": 40.0, "tolerance_m": 0.3}
CORRIDOR_KWARGS = {"prob_proceed": 0.5, "timeout_s": 100.0}
SEEDS = {"wbc/Corridor-v0": 0}  # a seed whose first corridor episodes the scripted controller solves
TERMINATION_CODES = ("", "success", "collision", "joint_limit", "timeout")


def fixture_path(env_id: str, reward: str) -> Path:
    return HERE / f"{env_id.split('/')[1].split('-')[0].lower()}-{reward}.npz"


def env_kwargs(env_id: str, reward: str) -> dict:
    kw = {"reward": reward, **ENV_KWARGS}
    if env_id == "wbc/Corridor-v0":
        kw.update(CORRIDOR_KWARGS)
    return kw


def obs_checksums(obs: np.ndarray) -> np.ndarray:
    """Two numbers per observation that change with any entry: the sum and an index-weighted sum (float64)."""
    o = np.asarray(obs, dtype=np.float64)
    return np.array([o.sum(), (o * np.arange(1, o.shape[-1] + 1)).sum()])


def record(env_id: str, reward: str, seed: int | None = None) -> dict:
    seed = SEEDS.get(env_id, 3) if seed is None else seed
    from wbc.controllers.scripted import make_controller

    env = gym.make(env_id, disable_env_checker=True, **env_kwargs(env_id, reward))
    u = env.unwrapped
    ctrl = make_controller(env)
    rng = np.random.default_rng(seed + 1000)
    term_names = list(u.reward_fn.weights)
    out = {k: [] for k in ("actions", "reward", "terms", "terminated", "truncated", "termination", "success",
                           "checksum", "reset_checksum")}
    obs_rows, obs_steps = [], []
    obs, _ = env.reset(seed=seed)
    ctrl.reset()
    out["reset_checksum"].append(obs_checksums(obs))
    episode = 0
    eps = 0.0 if env_id == "wbc/Corridor-v0" else 0.05  # the corridor plan is long and fragile
    for t in range(STEPS):
        if t == STEPS // 2:
            u.set_tolerance(0.15)
        kind = episode % 3
        a = ctrl.act(obs) if kind == 0 else None  # the controller keeps its plan position every step
        if kind != 0 or rng.random() < eps:
            a = rng.integers(0, u.robot_p.n_bins, 5)
        if kind == 1 and rng.random() < 0.7:
            a[0] = u.robot_p.n_bins - 1
        if kind == 2 and rng.random() < 0.7:
            a[4] = u.robot_p.n_bins - 1
        a = np.asarray(a, dtype=np.int64)
        obs, r, te, tr, info = env.step(a)
        out["actions"].append(a)
        out["reward"].append(r)
        out["terms"].append([info["reward_terms"][k] for k in term_names])
        out["terminated"].append(te)
        out["truncated"].append(tr)
        out["termination"].append(TERMINATION_CODES.index(info["termination"]))
        out["success"].append(info["is_success"])
        out["checksum"].append(obs_checksums(obs))
        if t % OBS_EVERY == 0:
            obs_rows.append(obs)
            obs_steps.append(t)
        if te or tr:
            episode += 1
            obs, _ = env.reset()
            ctrl.reset()
            out["reset_checksum"].append(obs_checksums(obs))
    ctrl.close()
    env.close()
    arrays = {k: np.asarray(v) for k, v in out.items()}
    arrays["obs"] = np.asarray(obs_rows, dtype=np.float32)
    arrays["obs_steps"] = np.asarray(obs_steps)
    arrays["term_names"] = np.asarray(term_names)
    arrays["seed"] = np.asarray(seed)
    return arrays


def main() -> None:
    for env_id, reward in CONFIGS:
        arrays = record(env_id, reward)
        np.savez_compressed(fixture_path(env_id, reward), **arrays)
        codes = np.bincount(arrays["termination"], minlength=len(TERMINATION_CODES))
        print(f"{env_id} {reward}: {len(arrays['reset_checksum']) - 1} episodes ended, terminations "
              f"{dict(zip(TERMINATION_CODES[1:], codes[1:].tolist()))} -> {fixture_path(env_id, reward).name}")


if __name__ == "__main__":
    main()
