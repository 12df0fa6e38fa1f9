"""Where a policy's unsuccessful evaluation episodes go: for each, the closest the end effector came to the goal and
when, how far the base moved in the episode's last seconds, and a figure of the base and end-effector paths over
the layouts. Answers "does it fail at the goal (the paper's failures, 0.11 m away at 0.07 m) or on the way?".

    python experiments/failure_paths.py --run <run_dir> [--tolerance 0.07] [--episodes 100] [--seed 100000]
                                        [--policy sampled|greedy] [--out <stem>]
                                        [--eval-env gap_test] [--scene goal_depth_m=[0.55,0.62] ...]

The episodes are the evaluation's: `wbc.evaluation.rollouts` on one worker at the evaluation's seeds draws the same
layouts and the same sampled actions as `wbc.evaluate workers=1` (the script checks its success count against the
run's eval-<env>.json when that has the cell). Each unsuccessful episode is classed as:
- `left the goal`: the end effector was within the tolerance at some step and the episode still failed;
- `near the goal`: never within the tolerance, but within `--near-m` of the goal at some step (the paper's
  failures at 0.07 m end 0.11 m away on average);
- `stalled`: never near; the base moved less than `--stall-m` over the last `--tail-s` seconds;
- `on the way`: none of these (still moving, or a collision before it got near).
Writes <stem>.json (per episode and a summary) and <stem>.png (up to 12 unsuccessful episodes).
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml
from omegaconf import OmegaConf

import wbc  # noqa: F401  (registers the ids)
from wbc.confio import load_option
from wbc.evaluation import eval_env_cfg, rollouts, with_scene
from wbc.runlog import checkpoint_file


def episode_record(e, kin, tol: float, decision_s: float, tail_s: float, stall_m: float, near_m: float) -> dict:
    """One episode's path measures from its recorded states (x, y, yaw, q1, q4 at reset and after each decision)."""
    s = e.states
    ee = kin.ee_poses(s[:, :3], s[:, 3:5])
    d = np.hypot(ee[:, 0] - e.scene.goal[0], ee[:, 1] - e.scene.goal[1])
    k = min(len(s) - 1, max(1, round(tail_s / decision_s)))
    tail = s[-k - 1:, :2]
    moved = float(np.hypot(*(tail[-1] - tail[0])))
    inside = d <= tol
    entries = int(inside[0]) + int(np.count_nonzero(inside[1:] & ~inside[:-1]))
    if e.success:
        kind = "success"
    elif entries:
        kind = "left the goal"
    elif d.min() <= near_m:
        kind = "near the goal"
    elif moved < stall_m:
        kind = "stalled"
    else:
        kind = "on the way"
    return {"seed": e.seed, "termination": e.termination, "class": kind, "time_s": e.time_s,
            "start_dist_m": float(d[0]), "final_dist_m": float(d[-1]), "min_dist_m": float(d.min()),
            "min_at_s": float(np.argmin(d) * decision_s), "tolerance_entries": entries,
            f"base_moved_last_{tail_s:g}s_m": moved, "base_path_m": float(np.hypot(*np.diff(s[:, :2], axis=0).T).sum()),
            "collided": list(e.collided)}


def summary(rows: list[dict]) -> dict:
    failed = [r for r in rows if r["class"] != "success"]
    out = {"episodes": len(rows), "successes": len(rows) - len(failed), "unsuccessful": len(failed)}
    for end in sorted({r["termination"] for r in failed}):
        mine = [r for r in failed if r["termination"] == end]
        out[end] = {"episodes": len(mine), "classes": dict(collections.Counter(r["class"] for r in mine)),
                    "median_final_dist_m": float(np.median([r["final_dist_m"] for r in mine])),
                    "median_min_dist_m": float(np.median([r["min_dist_m"] for r in mine]))}
    return out


def plot(episodes: list, rows: list[dict], kin, path: Path, tol: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    colours = {"wall": "0.35", "obstacle": "tab:brown", "bookcase": "tab:blue", "block": "tab:purple"}
    shown = [(e, r) for e, r in zip(episodes, rows) if r["class"] != "success"][:12]
    if not shown:
        return
    cols = 3
    fig, axes = plt.subplots((len(shown) + cols - 1) // cols, cols, figsize=(5.2 * cols, 3.0 * ((len(shown) + 2) // 3)),
                             squeeze=False)
    for ax in axes.flat[len(shown):]:
        ax.axis("off")
    for ax, (e, r) in zip(axes.flat, shown):
        for b in e.scene.boxes:
            ax.add_patch(Rectangle(b.lo[:2], b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], color=colours.get(b.kind, "0.6"),
                                   alpha=0.6, lw=0))
        ee = kin.ee_poses(e.states[:, :3], e.states[:, 3:5])
        ax.plot(e.states[:, 0], e.states[:, 1], color="tab:orange", lw=1.0, label="base")
        ax.plot(ee[:, 0], ee[:, 1], color="tab:green", lw=0.6, alpha=0.8, label="end effector")
        ax.plot(*e.states[0, :2], "o", color="tab:orange", ms=4)
        ax.plot(*e.states[-1, :2], "x", color="k", ms=6)
        ax.add_patch(plt.Circle(e.scene.goal[:2], tol, color="tab:red", fill=False, lw=1.0))
        ax.plot(*e.scene.goal[:2], "*", color="tab:red", ms=8)
        ax.set_aspect("equal")
        ax.set_title(f"seed {r['seed']}: {r['termination']} at {r['time_s']:.0f} s, {r['class']}\n"
                     f"closest {r['min_dist_m']:.2f} m, final {r['final_dist_m']:.2f} m", fontsize=8)
        ax.tick_params(labelsize=7)
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scene_overrides(items: list[str]) -> dict:
    """`FIELD=VALUE` strings -> {field: value}, each value read as YAML (`goal_depth_m=[0.55,0.62]` -> a list)."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"--scene {item}: expected FIELD=VALUE")
        out[key.strip()] = yaml.safe_load(value)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True, help="a training run directory")
    ap.add_argument("--checkpoint", default="latest", help="latest | a file in <run>/checkpoints | a .pt path")
    ap.add_argument("--policy", choices=("sampled", "greedy"), default="sampled")
    ap.add_argument("--tolerance", type=float, default=0.07)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=100000, help="first reset seed (the evaluation's: 100000)")
    ap.add_argument("--tail-s", type=float, default=20.0, help="the episode's last seconds for `stalled`")
    ap.add_argument("--stall-m", type=float, default=0.25, help="base displacement below which it `stalled`")
    ap.add_argument("--near-m", type=float, default=0.3, help="end-effector distance to the goal for `near the goal`")
    ap.add_argument("--out", type=Path, default=None, help="output stem (default <run>/failure_paths-[<eval env>-]<tol>)")
    ap.add_argument("--eval-env", default=None, help="env option to run in (gap_test, ...; default: the run's)")
    ap.add_argument("--scene", nargs="+", default=[], metavar="FIELD=VALUE",
                    help="scene generator fields replaced (YAML values), e.g. goal_depth_m=[0.55,0.62]; needs --out")
    args = ap.parse_args()
    try:
        scene = scene_overrides(args.scene)
    except ValueError as e:
        ap.error(str(e))
    if scene and args.out is None:
        ap.error("--scene: give --out (the default stem is the unmodified env's)")
    if not (args.run / ".hydra" / "config.yaml").is_file():
        ap.error(f"--run {args.run}: no .hydra/config.yaml (not a training run directory)")
    if args.tolerance <= 0 or args.episodes < 1 or args.tail_s <= 0 or args.stall_m <= 0 or args.near_m <= 0:
        ap.error("--tolerance, --tail-s, --stall-m and --near-m must be positive and --episodes at least 1")
    checkpoint = checkpoint_file(args.run, args.checkpoint)
    if not checkpoint.is_file():
        ap.error(f"--checkpoint {args.checkpoint}: {checkpoint} does not exist")
    cfg = OmegaConf.to_container(OmegaConf.load(args.run / ".hydra" / "config.yaml"), resolve=True)
    try:
        env = cfg["env"] if args.eval_env is None else load_option("env", args.eval_env)
        env = with_scene(env, scene)
        env_cfg = eval_env_cfg(env, cfg["reward"])
    except (ValueError, KeyError) as e:
        ap.error(str(e))
    probe = gym.make(env["id"], disable_env_checker=True, cfg=env_cfg).unwrapped
    kin, decision_s = probe.robot.kin, env_cfg.robot.dt_s * env_cfg.action_repeat
    probe.close()
    seeds = list(range(args.seed, args.seed + args.episodes))
    eps = rollouts(env["id"], env_cfg, args.tolerance, seeds, args.policy, str(checkpoint), workers=1,
                   record_states=True)
    rows = [episode_record(e, kin, args.tolerance, decision_s, args.tail_s, args.stall_m, args.near_m) for e in eps]
    out = {"run": str(args.run), "checkpoint": str(checkpoint), "policy": args.policy, "tolerance_m": args.tolerance,
           "seed": args.seed, "tail_s": args.tail_s, "stall_m": args.stall_m, "near_m": args.near_m, "summary": summary(rows),
           "env": env["name"], "scene_overrides": scene, "episodes": rows}
    ev = args.run / f"eval-{env['name']}.json"
    if ev.is_file() and checkpoint.name == "latest.pt" and not scene:
        e = json.loads(ev.read_text())
        cell = e.get("results", {}).get(args.policy, {}).get(f"{args.tolerance:g}")
        if cell is not None and e.get("seed") == args.seed and e.get("episodes") == args.episodes:
            out["eval_file_successes"] = cell["successes"]
            if cell["successes"] != out["summary"]["successes"]:
                print(f"warning: {out['summary']['successes']} successes here, {cell['successes']} in {ev} "
                      "(another checkpoint or code version)")
    where = "" if args.eval_env is None else f"{env['name']}-"
    stem = args.out or args.run / f"failure_paths-{where}{args.tolerance:g}"
    stem.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{stem}.json").write_text(json.dumps(out, indent=1) + "\n")
    plot(eps, rows, kin, Path(f"{stem}.png"), args.tolerance)
    print(json.dumps(out["summary"], indent=1))
    print(f"wrote {stem}.json and {stem}.png")


if __name__ == "__main__":
    main()
