"""wbc.train against Stable-Baselines3's PPO on the same env, tolerance and frame budget (issue 12).

    python experiments/compare_sb3.py --learner sb3 --seeds 0 1 2            # SB3 runs (resumable)
    python experiments/compare_sb3.py --learner wbc --seeds 0 1 2            # wbc.run with --preset (resume=auto)
    python experiments/compare_sb3.py --report                               # JSON + figure from what exists

Each run lives in <root>/<learner>-s<seed>/ with an episodes.csv (one row per finished episode: the global frame it
ended at, success, return, length). The report bins each run's episodes into windows of `--window` frames and
writes `<out>.json` ({"env", "frames_budget", "window", "wbc": [per seed], "sb3": [per seed]}) and `<out>.png`
(success rate and return against frames, both learners). SB3 is an optional extra (`pip install -e .[sb3]`); it is
imported only here.

SB3's settings are the ones that learned Gap-env on this machine (issue 12): 16 envs in a DummyVecEnv under
VecMonitor + VecNormalize(gamma=0.99), MlpPolicy (64 x 64 tanh, separate policy and value nets, orthogonal init),
n_steps 128, batch 512, 10 epochs, gamma 0.99, lambda 0.95, the paper's entropy coefficient, lr 2.5e-4.
Both learners build their envs from the same `conf/env` and `conf/reward` options (wbc.train.env_cfg).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from runio import frame_windows, read_rows, stored_csv

ROOT = Path("outputs/compare_sb3_gap")
SB3_CHECKPOINT_FRAMES = 100_000  # SB3 model + normalisation statistics saved this often (resume point)


def env_setup(env: str, reward: str, tolerance_m: float):
    """(gymnasium id, WBCEnvCfg) exactly as wbc.train builds one sim for `env=<env> reward=<reward> adr=fixed`."""
    from wbc.confio import load_option
    from wbc.train import env_cfg

    group = load_option("env", env)
    cfg = {"env": group, "reward": load_option("reward", reward), "adr": {"tolerance_start_m": tolerance_m}}
    return group["id"], env_cfg(cfg)


# ------------------------------------------------------------------------------------------------ SB3 side
def sim_batch_vec_env(env_id: str, cfg, n_envs: int):
    """A Stable-Baselines3 VecEnv over one `SimBatch` (the array step wbc.train's workers use), with SB3's
    auto-reset semantics (`terminal_observation`, `TimeLimit.truncated`): SB3 on the same batched env as wbc."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecEnv

    from wbc.envs.sims import SimBatch

    class SimBatchVecEnv(VecEnv):
        def __init__(self) -> None:
            self.envs = [gym.make(env_id, disable_env_checker=True, cfg=cfg).unwrapped for _ in range(n_envs)]
            self.batch = SimBatch(self.envs)
            super().__init__(n_envs, self.envs[0].observation_space, self.envs[0].action_space)
            self._actions = None

        def reset(self):
            obs = np.stack([e.reset(seed=self._seeds[i])[0] for i, e in enumerate(self.envs)])
            self._reset_seeds()
            return obs

        def step_async(self, actions) -> None:
            self._actions = np.asarray(actions, dtype=np.int64)

        def step_wait(self):
            obs, reward, term, trunc, info = self.batch.act(self._actions)
            dones = term | trunc
            infos = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(dones):
                infos[i] = {"terminal_observation": obs[i].copy(), "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                            "is_success": bool(info["success"][i])}
                obs[i], _ = self.envs[i].reset()
            return obs, reward.astype(np.float32), dones, infos

        def close(self) -> None:
            for e in self.envs:
                e.close()

        def get_attr(self, name, indices=None):
            return [getattr(self.envs[i], name) for i in self._get_indices(indices)]

        def set_attr(self, name, value, indices=None) -> None:
            for i in self._get_indices(indices):
                setattr(self.envs[i], name, value)

        def env_method(self, name, *args, indices=None, **kw):
            return [getattr(self.envs[i], name)(*args, **kw) for i in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    return SimBatchVecEnv()


def run_sb3(run_dir: Path, env: str, reward: str, tolerance_m: float, frames: int, seed: int, n_envs: int,
            vec: str = "dummy") -> None:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    import wbc  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    env_id, cfg = env_setup(env, reward, tolerance_m)
    run_dir.mkdir(parents=True, exist_ok=True)
    model_path, norm_path = run_dir / "model.zip", run_dir / "vecnormalize.pkl"
    setup = run_dir / "sb3_vec.txt"  # which vector env the run started with; a resumed run keeps it
    if setup.is_file() and setup.read_text().strip() != vec:
        raise SystemExit(f"error: {run_dir} was started with --sb3-vec {setup.read_text().strip()}, not {vec}")
    if not model_path.is_file() and not setup.is_file():
        setup.write_text(vec + "\n")

    def make():
        return gym.make(env_id, disable_env_checker=True, cfg=cfg)

    # PPO(seed=...) seeds the vector env: env i resets with seed + i
    base = DummyVecEnv([make] * n_envs) if vec == "dummy" else sim_batch_vec_env(env_id, cfg, n_envs)
    venv = VecMonitor(base, info_keywords=("is_success",))
    resumed = model_path.is_file() and norm_path.is_file()
    if resumed:
        venv = VecNormalize.load(str(norm_path), venv)
        model = PPO.load(str(model_path), env=venv, device="cpu")
    else:
        # the settings of wbc's `agent=ppo_fast budget=compare` (conf/), so that both learners train alike
        from wbc.confio import load_option

        ag, bud = load_option("agent", "ppo_fast"), load_option("budget", "compare")
        venv = VecNormalize(venv, gamma=ag["gamma"], clip_obs=ag["obs_clip"], clip_reward=ag["reward_clip"])
        model = PPO("MlpPolicy", venv, n_steps=bud["steps_per_sim"],
                    batch_size=n_envs * bud["steps_per_sim"] // ag["minibatches"], n_epochs=ag["epochs"],
                    gamma=ag["gamma"], gae_lambda=ag["gae_lambda"], ent_coef=ag["entropy_coef"],
                    learning_rate=ag["lr"], clip_range=ag["clip_epsilon"], vf_coef=ag["critic_coef"],
                    max_grad_norm=ag["max_grad_norm"], seed=seed, device="cpu", verbose=0)
    episodes = run_dir / "episodes.csv"
    done_frames = model.num_timesteps
    if resumed:  # drop episodes logged after the checkpoint (they are collected again)
        _truncate_csv(episodes, done_frames)
    new_file = not episodes.is_file()
    fh = open(episodes, "a", newline="")
    writer = csv.DictWriter(fh, fieldnames=["frame", "success", "return", "length", "wall_s"])
    if new_file:
        writer.writeheader()
    t0 = time.perf_counter()
    wall_before = _last_wall(episodes)

    class Log(BaseCallback):
        def _on_step(self) -> bool:
            for i, info in enumerate(self.locals["infos"]):
                ep = info.get("episode")
                if ep is not None:
                    writer.writerow({"frame": self.num_timesteps - n_envs + i + 1,
                                     "success": int(bool(ep.get("is_success", False))), "return": float(ep["r"]),
                                     "length": int(ep["l"]), "wall_s": round(wall_before + time.perf_counter() - t0, 2)})
            if self.num_timesteps % SB3_CHECKPOINT_FRAMES < n_envs:
                fh.flush()
                self.model.save(str(model_path))
                venv.save(str(norm_path))
            return True

    model.learn(total_timesteps=frames - done_frames, callback=Log(), reset_num_timesteps=not resumed)
    fh.close()
    model.save(str(model_path))
    venv.save(str(norm_path))
    venv.close()


def _truncate_csv(path: Path, frame: int) -> None:
    if not path.is_file():
        return
    rows = read_rows(path)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["frame", "success", "return", "length", "wall_s"])
        w.writeheader()
        w.writerows(r for r in rows if int(r["frame"]) <= frame)


def _last_wall(path: Path) -> float:
    rows = read_rows(path)
    return float(rows[-1]["wall_s"]) if rows else 0.0


# ------------------------------------------------------------------------------------------------ wbc side
def run_wbc(run_dir: Path, env: str, reward: str, tolerance_m: float, frames: int, seed: int, preset: str,
            extra: list[str]) -> None:
    """wbc.run as a user would call it (fixed tolerance, budget=compare, resume=auto continues a stopped run)."""
    cmd = [sys.executable, "-m", "wbc.run", "protocol=paper", f"env={env}", f"reward={reward}", f"agent={preset}",
           "adr=fixed",
           f"adr.tolerance_start_m={tolerance_m}", "budget=compare", f"budget.frames={frames}", f"seed={seed}",
           "logger=csv", "progress=false", "resume=auto", f"hydra.run.dir={run_dir}", *extra]
    subprocess.run(cmd, check=True)


# ------------------------------------------------------------------------------------------------ report
def read_episodes(run_dir: Path) -> list[dict]:
    return [{"frame": int(r["frame"]), "success": int(r["success"]), "return": float(r["return"])}
            for r in read_rows(run_dir / "episodes.csv")]


def windows(rows: list[dict], window: int, frames_budget: int) -> dict:
    """Success rate and mean return of the episodes that ended in each window of `window` frames."""
    out = {"frames": [], "success_rate": [], "return": [], "episodes": []}
    last = max((r["frame"] for r in rows), default=0)
    for _, hi, ep in frame_windows(rows, window, end=frames_budget):
        if not ep and hi > last:
            break
        out["frames"].append(hi)
        out["episodes"].append(len(ep))
        out["success_rate"].append(sum(r["success"] for r in ep) / len(ep) if ep else None)
        out["return"].append(float(np.mean([r["return"] for r in ep])) if ep else None)
    return out


def frames_to(curve: dict, level: float) -> int | None:
    """First window end at which the windowed success rate reaches `level` (None: never)."""
    for f, s in zip(curve["frames"], curve["success_rate"]):
        if s is not None and s >= level:
            return f
    return None


def run_fps(learner: str, run_dir: Path) -> float | None:
    """Training frames per second of a run: wbc from metrics.csv (sum of collect, learn and logging time), SB3 from the
    episode log's wall clock."""
    if learner == "wbc":
        from wbc.runlog import iteration_seconds

        rows = read_rows(run_dir / "metrics.csv")
        if not rows:
            return None
        secs = sum(iteration_seconds(r) for r in rows)
        return int(rows[-1]["frames"]) / secs if secs else None
    rows = read_rows(run_dir / "episodes.csv")
    return int(rows[-1]["frame"]) / float(rows[-1]["wall_s"]) if rows and float(rows[-1]["wall_s"]) > 0 else None


def report(root: Path, out: Path, env: str, frames_budget: int, window: int) -> dict:
    payload: dict = {"env": env, "frames_budget": frames_budget, "window": window}
    for learner in ("wbc", "sb3"):
        entries = []
        for run_dir in sorted(root.glob(f"{learner}-s*")):
            if stored_csv(run_dir / "episodes.csv") is None:
                continue
            curve = windows(read_episodes(run_dir), window, frames_budget)
            entries.append({"seed": int(run_dir.name.split("-s")[-1]), **curve,
                            "frames_to_50": frames_to(curve, 0.5), "frames_to_90": frames_to(curve, 0.9),
                            "fps": run_fps(learner, run_dir),
                            **({"vec_env": (run_dir / "sb3_vec.txt").read_text().strip()
                                if (run_dir / "sb3_vec.txt").is_file() else "dummy"} if learner == "sb3" else {})})
        payload[learner] = entries
    for learner in ("wbc", "sb3"):
        f90 = [e["frames_to_90"] if e["frames_to_90"] is not None else math.inf for e in payload[learner]]
        med = float(np.median(f90)) if f90 else math.inf
        payload[f"{learner}_median_frames_to_90"] = med if math.isfinite(med) else None  # None: never (or no runs)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(payload, indent=1))
    _plot(payload, out.with_suffix(".png"))
    return payload


def _plot(payload: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for learner, colour in (("wbc", "tab:blue"), ("sb3", "tab:orange")):
        for i, e in enumerate(payload[learner]):
            x = np.array(e["frames"]) / 1e6
            sr = [np.nan if s is None else s for s in e["success_rate"]]
            ret = [np.nan if r is None else r for r in e["return"]]
            style = ("-", "--", ":")[i % 3]
            label = f"{learner} s{e['seed']}"
            axes[0].plot(x, sr, style, color=colour, label=label)
            axes[1].plot(x, ret, style, color=colour, label=label)
    axes[0].set_ylabel(f"success rate per {payload['window'] // 1000}k frames")
    axes[1].set_ylabel("mean episode return")
    for ax in axes:
        ax.set_xlabel("frames (M)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{payload['env']}: wbc vs Stable-Baselines3 PPO")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learner", choices=("sb3", "wbc"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--env", default="gap", help="conf/env option")
    ap.add_argument("--reward", default="clamp", help="conf/reward option")
    ap.add_argument("--tolerance", type=float, default=0.5, help="fixed goal tolerance (m)")
    ap.add_argument("--frames", type=int, default=3_000_000)
    ap.add_argument("--preset", default="ppo_fast", help="wbc agent option")
    ap.add_argument("--n-envs", type=int, default=16, help="SB3 envs (wbc: budget=compare's 16 sims)")
    ap.add_argument("--sb3-vec", choices=("dummy", "batched"), default="dummy",
                    help="SB3's vector env: DummyVecEnv of gym envs (the issue's setup) or one SimBatch (wbc's "
                         "batched step; a run dir keeps the choice it started with)")
    ap.add_argument("--root", type=Path, default=ROOT, help="run directories")
    ap.add_argument("--report", action="store_true", help="write the JSON and figure from the runs in --root")
    ap.add_argument("--out", type=Path, default=Path("experiments/results/compare_sb3_gap"))
    ap.add_argument("--window", type=int, default=100_000)
    ap.add_argument("wbc_overrides", nargs="*", help="extra wbc.run overrides (after --)")
    args = ap.parse_args()
    if args.learner is None and not args.report:
        ap.error("give --learner and/or --report")
    for seed in args.seeds if args.learner else []:
        run_dir = args.root / f"{args.learner}-s{seed}"
        if args.learner == "sb3":
            run_sb3(run_dir, args.env, args.reward, args.tolerance, args.frames, seed, args.n_envs, args.sb3_vec)
        else:
            run_wbc(run_dir, args.env, args.reward, args.tolerance, args.frames, seed, args.preset,
                    args.wbc_overrides)
    if args.report:
        payload = report(args.root, args.out, args.env, args.frames, args.window)
        for learner in ("wbc", "sb3"):
            for e in payload[learner]:
                print(f"{learner} s{e['seed']}: frames to 50 % {e['frames_to_50']}, to 90 % {e['frames_to_90']}, "
                      f"fps {e['fps'] and round(e['fps'])}")


if __name__ == "__main__":
    main()
