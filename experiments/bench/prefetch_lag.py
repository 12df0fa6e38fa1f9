"""What the prefetch worker's one-update policy lag costs in samples, and what it buys in time (issue 23 item 2).

Trains the same configuration with `budget.prefetch=false` and `=true` for each seed (each run its own process,
one after the other) and reports, per run, the frames at which the success rate over the last `--window` training
episodes first reaches each `--levels` value ("never" if it does not), the success of the last 10 % of episodes,
and the wall time and frames/s. Sample efficiency does not depend on the machine's load (the runs are seeded); the
times do: read them only from a run with nothing else on the machine.

    python experiments/bench/prefetch_lag.py [--seeds 0 1] [--config learn_check] [--modes ...] [-- overrides...]
    python experiments/bench/prefetch_lag.py --config gap_stage1 --seeds 0 1      # Gap-env stage 1, 3M frames
    python experiments/bench/prefetch_lag.py --runs DIR [DIR ...] --out F.json     # report on runs already made

`--modes` (default: sync prefetch): `sync` is `budget.prefetch=false`, `prefetch` is `budget.prefetch=true`, and
`prefetch_proximal` is `budget.prefetch=true agent.proximal_policy=update_start` (the clip taken against the policy
as each update begins instead of the one-update-older policy that collected the batch).

`--runs` trains nothing: it reads finished run directories (each run's seed and `budget.prefetch` from its
`.hydra/config.yaml`, e.g. the ablation's `none-s<seed>` rows beside `budget.prefetch=true` runs of the same
command), and gives each run's wall time as the sum of its iterations' times (`wbc.runlog.iteration_seconds`).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import yaml  # noqa: E402
from runio import frames_to, read_rows  # noqa: E402

from wbc.runlog import iteration_seconds, machine_record  # noqa: E402

CONFIGS = {
    # `make learn-check`'s configuration (conf/experiment/learn_check.yaml): 409,600 frames
    "learn_check": ["+experiment=learn_check"],
    # Gap-env stage 1 of the learning protocol: the fixed 0.5 m tolerance, 3M frames
    "gap_stage1": ["protocol=paper", "agent=ppo_fast", "env=gap", "reward=clamp", "adr=fixed", "budget=compare",
                   "logger=csv", "evaluation.envs=[]"],
}


# each mode's overrides: (budget.prefetch, agent.proximal_policy)
MODES = {"sync": (False, "behaviour"), "prefetch": (True, "behaviour"), "prefetch_proximal": (True, "update_start")}


def mode_of(prefetch: bool, proximal: str) -> str:
    return {v: k for k, v in MODES.items()}.get((prefetch, proximal), f"prefetch={prefetch} proximal_policy={proximal}")


def _mode_order(mode: str) -> int:
    return list(MODES).index(mode) if mode in MODES else len(MODES)


def run_one(root: Path, config: str, seed: int, mode: str, extra: list[str]) -> dict:
    d = root / f"{config}-{mode}-s{seed}"
    prefetch, proximal = MODES[mode]
    cmd = [sys.executable, "-m", "wbc.run", *CONFIGS[config], f"seed={seed}", f"budget.prefetch={prefetch}",
           f"agent.proximal_policy={proximal}", "progress=false", "hydra.mode=RUN", f"hydra.run.dir={d}", *extra]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    return summarize(d, seed, mode, prefetch, wall)


def summarize(d: Path, seed: int, mode: str, prefetch: bool, wall: float, metrics: list[dict] | None = None) -> dict:
    metrics = metrics if metrics is not None else read_rows(d / "metrics.csv")
    return {"seed": seed, "mode": mode, "prefetch": prefetch, "run_dir": str(d),
            "wall_s": round(wall, 1),
            "frames": int(metrics[-1]["frames"]),
            "train_fps": round(statistics.median(float(r["time/fps"]) for r in metrics[1:]), 1),
            "episodes": read_rows(d / "episodes.csv")}


def existing_run(d: Path) -> dict:
    """A finished run directory as `run_one` reports it: seed and mode from its stored config, wall time the sum of
    its iterations' times."""
    stored, metrics = d / ".hydra" / "config.yaml", read_rows(d / "metrics.csv")
    if not stored.is_file() or not metrics:
        raise SystemExit(f"error: --runs {d}: not a run directory with .hydra/config.yaml and metrics.csv")
    cfg = yaml.safe_load(stored.read_text())
    wall = sum(iteration_seconds(r) for r in metrics)
    prefetch = bool(cfg["budget"].get("prefetch", False))
    mode = mode_of(prefetch, cfg["agent"].get("proximal_policy", "behaviour"))
    return summarize(d, int(cfg["seed"]), mode, prefetch, wall, metrics)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", choices=sorted(CONFIGS), default="learn_check")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--modes", nargs="+", choices=sorted(MODES), default=["sync", "prefetch"])
    ap.add_argument("--levels", type=float, nargs="+", default=[0.5, 0.8, 0.9])
    ap.add_argument("--window", type=int, default=200, help="training episodes per success rate")
    ap.add_argument("--root", type=Path, default=Path("outputs/prefetch_lag"))
    ap.add_argument("--out", type=Path, default=Path("experiments/bench/prefetch_lag.json"))
    ap.add_argument("--runs", type=Path, nargs="+", default=None,
                    help="report on these finished run directories instead of training (--config, --seeds, --modes, "
                         "--root and overrides are not used)")
    ap.add_argument("overrides", nargs="*", help="extra config overrides for every run")
    args = ap.parse_args()
    if args.runs:
        made = sorted((existing_run(d) for d in args.runs), key=lambda r: (r["seed"], _mode_order(r["mode"])))
        args.config = "runs: " + " ".join(map(str, args.runs))
    else:
        made = (run_one(args.root, args.config, seed, mode, args.overrides)
                for seed in args.seeds for mode in args.modes)
    runs = []
    for r in made:
        eps = r.pop("episodes")
        k = max(1, len(eps) // 10)
        r["to"] = {f"{lv:g}": frames_to(eps, lv, args.window) for lv in args.levels}
        r["last_10pct_success"] = round(sum(int(e["success"]) for e in eps[-k:]) / k, 4)
        runs.append(r)
        print(json.dumps(r), flush=True)
    print(f"\n{args.config}: frames to the success over {args.window} episodes (never: -)")
    print("| seed | mode | " + " | ".join(f"to {lv:g}" for lv in args.levels) + " | last 10 % | frames/s | wall s |")
    print("|---|---|" + "---|" * len(args.levels) + "---|---|---|")
    for r in runs:
        cells = [f"{r['to'][f'{lv:g}']:,}" if r["to"][f"{lv:g}"] is not None else "-" for lv in args.levels]
        print(f"| {r['seed']} | {r['mode']} | " + " | ".join(cells) +
              f" | {r['last_10pct_success']:.2f} | {r['train_fps']:.0f} | {r['wall_s']:.0f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": machine_record(), "config": args.config, "window": args.window,
                                    "overrides": args.overrides, "runs": runs}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
