"""One-line-per-run summary of training runs, from their metrics.csv and .hydra/overrides.yaml.

    python experiments/summarize_runs.py outputs/pilot/*/ --json pilots.json --md pilots.md --plot pilots.png

For each run: the overrides it was started with, frames, wall time (sum of the iterations' collect + learn time),
training episodes and successes, the lowest ADR tolerance reached, and, over the last 10 % of iterations, the
share of episodes per termination reason, mean episode return and path-progress reward; plus the best 20-iteration
mean of the path-progress reward (how far along the path the policy ever got) and the final policy entropy.
`--plot` draws, per run against frames, 20-iteration means of the path-progress reward and of the share of
episodes ending in a collision and in a success.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import yaml

from runio import read_rows
from wbc.runlog import ITERATION_TIME_COLUMNS

TERMINATIONS = ("success", "collision", "joint_limit", "timeout")


def _f(v: str | None) -> float | None:
    if v in (None, "", "nan", "None"):
        return None
    x = float(v)
    return None if math.isnan(x) else x


def _weighted(rows: list[dict], key: str) -> float | None:
    """Mean of a per-iteration episode statistic, weighted by the iteration's finished episodes."""
    num = den = 0.0
    for r in rows:
        v, n = _f(r.get(key)), _f(r.get("train/episodes")) or 0.0
        if v is not None and n > 0:
            num, den = num + v * n, den + n
    return num / den if den else None


def summarize(run_dir: Path) -> dict:
    rows = read_rows(run_dir / "metrics.csv")
    if not rows:
        raise ValueError(f"{run_dir}: metrics.csv has no rows")
    ov_path = run_dir / ".hydra" / "overrides.yaml"
    overrides = yaml.safe_load(ov_path.read_text()) if ov_path.is_file() else []
    tail = rows[-max(1, len(rows) // 10):]
    episodes = sum(int(_f(r["train/episodes"]) or 0) for r in rows)
    successes = sum(round((_f(r["train/episodes"]) or 0) * (_f(r.get("episode/termination/success")) or 0.0))
                    for r in rows)
    windows = [rows[i:i + 20] for i in range(0, len(rows), 20)]
    best_progress = max((p for w in windows if (p := _weighted(w, "reward/path_progress")) is not None),
                        default=None)
    wall = sum(sum(_f(r.get(k)) or 0.0 for k in ITERATION_TIME_COLUMNS) for r in rows)
    return {
        "run": run_dir.name, "overrides": overrides, "frames": int(_f(rows[-1]["frames"])),
        "iterations": len(rows), "train_wall_s": round(wall, 1),
        "frames_per_s": round(int(_f(rows[-1]["frames"])) / wall, 1) if wall else None,
        "episodes": episodes, "successes": successes,
        "min_tolerance_m": min(_f(r["adr/tolerance"]) for r in rows),
        "last10pct": {
            **{f"share_{t}": _weighted(tail, f"episode/termination/{t}") for t in TERMINATIONS},
            "episode_return": _weighted(tail, "train/episode_return"),
            "path_progress": _weighted(tail, "reward/path_progress"),
        },
        "best_path_progress_20it": best_progress,
        "final_entropy": _f(rows[-1].get("train/entropy")),
    }


def curves(run_dir: Path, window: int = 20) -> dict[str, list[float]]:
    """Episode-weighted means over consecutive `window`-iteration blocks, at each block's last frame count."""
    rows = read_rows(run_dir / "metrics.csv")
    out: dict[str, list[float]] = {"frames": [], "path_progress": [], "collision": [], "success": []}
    for i in range(0, len(rows), window):
        block = rows[i:i + window]
        vals = {"path_progress": _weighted(block, "reward/path_progress"),
                "collision": _weighted(block, "episode/termination/collision"),
                "success": _weighted(block, "episode/termination/success")}
        if any(v is None for v in vals.values()):
            continue
        out["frames"].append(float(block[-1]["frames"]))
        for k, v in vals.items():
            out[k].append(v)
    return out


def plot(run_dirs: list[Path], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for d in run_dirs:
        c = curves(d)
        for ax, key in zip(axes, ("path_progress", "collision", "success")):
            ax.plot(c["frames"], c[key], label=d.name)
    for ax, title in zip(axes, ("path-progress reward per episode (of 50)", "share of episodes: collision",
                                "share of episodes: success")):
        ax.set_xlabel("frames")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fmt(v, nd=2) -> str:
    return "–" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))


def to_markdown(items: list[dict]) -> str:
    head = ("| run | overrides | frames | wall | successes / episodes | min tol (m) | last 10 %: collision / timeout"
            " / joint limit | last 10 %: return | last 10 %: path progress | best path progress | entropy |")
    lines = [head, "|" + "---|" * 11]
    for s in items:
        t = s["last10pct"]
        ov = " ".join(o for o in s["overrides"] if not o.startswith(("hydra.", "progress")))
        lines.append(f"| {s['run']} | `{ov}` | {s['frames']:,} | {s['train_wall_s'] / 60:.0f} min | "
                     f"{s['successes']} / {s['episodes']} | {_fmt(s['min_tolerance_m'], 3)} | "
                     f"{_fmt(t['share_collision'])} / {_fmt(t['share_timeout'])} / {_fmt(t['share_joint_limit'])} | "
                     f"{_fmt(t['episode_return'], 1)} | {_fmt(t['path_progress'], 1)} | "
                     f"{_fmt(s['best_path_progress_20it'], 1)} | {_fmt(s['final_entropy'])} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--md", type=Path)
    ap.add_argument("--plot", type=Path)
    a = ap.parse_args(argv)
    bad = [str(r) for r in a.runs if not (r / "metrics.csv").is_file()]
    if bad:
        raise SystemExit(f"error: no metrics.csv in {', '.join(bad)}")
    items = [summarize(r) for r in a.runs]
    md = to_markdown(items)
    print(md, end="")
    if a.json:
        a.json.write_text(json.dumps(items, indent=2) + "\n")
    if a.md:
        a.md.write_text(md)
    if a.plot:
        plot(a.runs, a.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
