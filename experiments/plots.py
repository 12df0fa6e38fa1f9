"""Figures from finished runs: the paper's Fig. 6 and success rate against tolerance (Table I).

    python experiments/plots.py <run_or_sweep_dir> [more dirs ...] [--out experiments/results] [--name tag]
                                [--paper-marks] [--diagnostics]

- fig6_left_<name>.png: ADR tolerance against training frames, both rewards, every seed; `--paper-marks` adds the
  paper's milestones as its text gives them (clamp 0.05 m at ~40M, baseline 0.1 m at 60M; Corridor-env, 60M frames).
- fig6_right_<name>.png: episode return against the frame the episode ended at, running mean with factor 0.95
  (from each run's episodes.csv; runs without one fall back to per-iteration mean returns from metrics.csv).
- diagnostics_<name>.png (`--diagnostics`): policy entropy per update and the episodes' endings per window of frames.
- success_vs_tolerance_<name>.png: success rate against tolerance from eval-corridor.json (Table I), if present.
A directory counts as a run if it has metrics.csv; otherwise its sub-directories are searched.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402
from runio import frame_windows, read_rows, reward_label, stored_csv  # noqa: E402

from wbc.paper import PAPER, PAPER_FIG6  # noqa: E402

COLOURS = {"baseline": "tab:blue", "clamp": "tab:red", "clamp + floor": "tab:purple"}


def find_runs(paths: list[Path]) -> list[Path]:
    runs = []
    for p in paths:
        if (p / "metrics.csv").is_file():
            runs.append(p)
        elif p.is_dir():
            runs += sorted(d.parent for d in p.rglob("metrics.csv"))
    return runs


def _label(run: Path) -> tuple[str, str]:
    cfg_path = run / ".hydra" / "config.yaml"
    if cfg_path.is_file():
        cfg = yaml.safe_load(cfg_path.read_text())
        return reward_label(cfg["reward"]), f"s{cfg['seed']}"
    return run.name, ""


def running_mean(values: list[float], factor: float = 0.95) -> list[float]:
    out, m = [], None
    for v in values:
        m = v if m is None else factor * m + (1 - factor) * v
        out.append(m)
    return out


def _finish(fig, ax, xlabel: str, ylabel: str, title: str, path: Path, legend_outside: bool = False) -> Path:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8, **({"loc": "upper left", "bbox_to_anchor": (1.02, 1.0)} if legend_outside else {}))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig6(runs: list[Path], out: Path, name: str, paper_marks: bool = False) -> list[Path]:
    fig, ax = plt.subplots(figsize=(6, 4))
    for run in runs:
        reward, seed = _label(run)
        rows = read_rows(run / "metrics.csv")
        ax.plot([float(r["frames"]) for r in rows], [float(r["adr/tolerance"]) for r in rows],
                color=COLOURS.get(reward), label=f"{reward} {seed}", alpha=0.8)
    if paper_marks:  # the paper's milestones, from its text (Corridor-env, 60M frames): beside, not the same task
        for reward, (frames, tol, text) in PAPER_FIG6.items():
            ax.scatter([frames], [tol], marker="*", s=120, color=COLOURS.get(reward), edgecolor="black", zorder=5,
                       label=f"paper ({reward}): {text}")
    left = _finish(fig, ax, "training frames", "ADR goal tolerance (m)", "Fig. 6 (left): tolerance adaptation",
                   out / f"fig6_left_{name}.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    for run in runs:
        reward, seed = _label(run)
        if stored_csv(run / "episodes.csv"):
            rows = read_rows(run / "episodes.csv")
            x = [float(r["frame"]) for r in rows]
            y = running_mean([float(r["return"]) for r in rows])
        else:
            rows = [r for r in read_rows(run / "metrics.csv") if r.get("train/episode_return")]
            x = [float(r["frames"]) for r in rows]
            y = running_mean([float(r["train/episode_return"]) for r in rows])
        ax.plot(x, y, color=COLOURS.get(reward), label=f"{reward} {seed}", alpha=0.8)
    right = _finish(fig, ax, "episode termination step (frames)", "episode return (running mean, 0.95)",
                    "Fig. 6 (right): training return", out / f"fig6_right_{name}.png")
    return [left, right]


def diagnostics(runs: list[Path], out: Path, name: str, window: int = 500_000) -> Path:
    """diagnostics_<name>.png: policy entropy per PPO update (top) and how episodes ended, as fractions of the
    episodes that ended in each `window` of frames (one panel per run, from episodes.csv's `termination`)."""
    fig, axes = plt.subplots(1 + len(runs), 1, figsize=(7, 2.6 * (1 + len(runs))), sharex=True)
    ax = axes[0]
    for run in runs:
        reward, seed = _label(run)
        rows = [r for r in read_rows(run / "metrics.csv") if r.get("train/entropy")]
        ax.plot([float(r["frames"]) for r in rows], [float(r["train/entropy"]) for r in rows],
                color=COLOURS.get(reward), label=f"{reward} {seed}", lw=0.8)
    ax.set_ylabel("policy entropy (nats)")
    ax.set_title("policy entropy and episode endings")
    ax.legend(fontsize=8)
    colours = {"success": "tab:green", "collision": "tab:red", "joint_limit": "tab:purple", "timeout": "tab:grey"}
    for ax, run in zip(axes[1:], runs):
        reward, seed = _label(run)
        eps = [e for e in read_rows(run / "episodes.csv") if e.get("termination")]
        if not eps:
            ax.set_title(f"{reward} {seed}: no episodes.csv with terminations")
            continue
        bins = list(frame_windows(eps, window))
        kinds = sorted({e["termination"] for e in eps}, key=lambda k: list(colours).index(k) if k in colours else 9)
        counts = {k: [sum(e["termination"] == k for e in part) for _, _, part in bins] for k in kinds}
        totals = [len(part) or 1 for _, _, part in bins]
        mids = [lo + window / 2 for lo, _, _ in bins]
        bottom = [0.0] * len(mids)
        for k in kinds:
            frac = [c / t for c, t in zip(counts[k], totals)]
            ax.bar(mids, frac, width=window * 0.9, bottom=bottom, color=colours.get(k), label=k)
            bottom = [b + f for b, f in zip(bottom, frac)]
        ax.set_ylabel("fraction of episodes")
        ax.set_title(f"{reward} {seed}: how episodes ended, per {window / 1e6:g}M frames", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("training frames")
    fig.tight_layout()
    path = out / f"diagnostics_{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def success_vs_tolerance(runs: list[Path], out: Path, name: str) -> Path | None:
    """Success rate against tolerance from each run's eval-corridor.json (sampled actions, 95 % Wilson bars), the
    scripted controller where `<sweep>/scripted/eval-corridor.json` exists, and the paper's Table I (dashed)."""
    series: dict[str, list[tuple[float, float, float, float]]] = {}
    scripted: dict | None = None
    for run in runs:
        f = run / "eval-corridor.json"
        if not f.is_file():
            continue
        e = json.loads(f.read_text())
        reward, seed = _label(run)
        for tol, s in e["results"]["sampled"].items():
            series.setdefault(f"{reward} {seed}", []).append((float(tol), s["success_rate"], *s["wilson95"]))
        sf = run.parent / "scripted" / "eval-corridor.json"
        if scripted is None and sf.is_file():
            scripted = json.loads(sf.read_text())
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(7.5, 4))
    for label, pts in sorted(series.items()):
        pts.sort()
        x, y = [p[0] for p in pts], [p[1] for p in pts]
        err = [[max(0.0, p[1] - p[2]) for p in pts], [max(0.0, p[3] - p[1]) for p in pts]]  # float round-off at 0 and 1
        ax.errorbar(x, y, yerr=err, fmt="o-", capsize=3, color=COLOURS.get(label.split()[0]), label=label)
    if scripted is not None:
        pts = sorted((float(t), s["success_rate"]) for t, s in scripted["results"]["scripted"].items())
        ax.plot(*zip(*pts), "s:", color="tab:gray", label="scripted")
    for reward, ref in PAPER["table1"].items():
        ax.plot(*zip(*sorted((float(t), v) for t, v in ref.items())), "--", color=COLOURS.get(reward), alpha=0.6,
                label=f"paper ({reward})")
    ax.set_xscale("log")
    ax.set_ylim(-0.02, 1.02)
    return _finish(fig, ax, "goal tolerance (m)", "success rate", "Corridor-env: success against tolerance",
                   out / f"success_vs_tolerance_{name}.png", legend_outside=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", type=Path, nargs="+")
    ap.add_argument("--out", type=Path, default=Path("experiments/results"))
    ap.add_argument("--name", default="runs")
    ap.add_argument("--paper-marks", action="store_true",
                    help="mark on Fig. 6 (left) the tolerance each reward reached in the paper and when (its text)")
    ap.add_argument("--diagnostics", action="store_true",
                    help="also diagnostics_<name>.png: policy entropy and how episodes ended, against frames")
    args = ap.parse_args()
    runs = find_runs(args.paths)
    if not runs:
        ap.error(f"no run (a directory with metrics.csv) under {', '.join(map(str, args.paths))}")
    args.out.mkdir(parents=True, exist_ok=True)
    written = fig6(runs, args.out, args.name, paper_marks=args.paper_marks)
    if args.diagnostics:
        written.append(diagnostics(runs, args.out, args.name))
    extra = success_vs_tolerance(runs, args.out, args.name)
    for p in written + ([extra] if extra else []):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
