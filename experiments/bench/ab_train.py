"""Training end to end, this checkout against another commit, side by side: frames/s of the learning preset and
whether both versions trained the same (every logged loss, statistic and episode), alternating the two code
versions round by round.

    python experiments/bench/ab_train.py --base <rev> [--rounds 2] [--frames 65536] [--modes sync prefetch]
        [--out path.json]

Each measurement is a fresh `python -m wbc.run agent=ppo_fast env=gap reward=clamp adr=fixed budget=compare` of
`--frames` frames, seed 0, in its own tree (the base commit checked out into a temporary git worktree, removed
afterwards) and its own run directory. `sync` is the default budget's synchronous loop on one core (the last one:
`torch_threads: 1`, as a run of the default budget uses one); `prefetch` adds `budget.prefetch=true` on every core
(its collector worker and the trainer). The figure per run is the median `time/fps` of its metrics.csv past the
first two iterations; per mode the medians over rounds and the new/base ratio of each round's pair. "Same
training": the two versions' metrics.csv and episodes.csv agree in every column but the timings, in every round (a
plumbing change must not change what is learned). Measure alone on the machine; writes JSON (default: next to
this script).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from ab_sims import base_worktree, short_rev, this_version  # noqa: E402

PRESET = ["agent=ppo_fast", "env=gap", "reward=clamp", "adr=fixed", "budget=compare", "seed=0", "progress=false",
          "logger.wandb=false", "evaluation.envs=[]", "hydra.mode=RUN"]
MODES = {"sync": [], "prefetch": ["budget.prefetch=true"]}
SKIP_ITERATIONS = 2  # the first iterations pay for imports and warm-up


def train(tree: Path, run_dir: Path, frames: int, mode: str) -> float:
    """Train in `tree`; the run's median frames/s past its first iterations."""
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = ["taskset", "-c", str(cores[-1])] if cores and mode == "sync" else []
    cmd = [*pin, sys.executable, "-m", "wbc.run", *PRESET, *MODES[mode], f"budget.frames={frames}",
           f"hydra.run.dir={run_dir}"]
    done = subprocess.run(cmd, cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)}, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (in {tree}) exited {done.returncode}:\n{done.stderr[-2000:]}")
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))[SKIP_ITERATIONS:]
    if not rows:
        raise SystemExit(f"--frames {frames}: too few iterations to time (more than {SKIP_ITERATIONS} needed)")
    return statistics.median(float(r["time/fps"]) for r in rows)


def learned(run_dir: Path) -> dict[str, list[dict]]:
    """What a run learned and saw: its metrics.csv and episodes.csv less every timing column."""
    out = {}
    for name in ("metrics.csv", "episodes.csv"):
        rows = list(csv.DictReader((run_dir / name).open()))
        out[name] = [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare against (e.g. HEAD, main~3)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--frames", type=int, default=65_536, help="frames per run (2,048 per iteration)")
    ap.add_argument("--modes", nargs="+", choices=sorted(MODES), default=["sync", "prefetch"])
    ap.add_argument("--out", type=Path, default=HERE / "ab_train.json")
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error(f"--rounds {args.rounds}: at least 1")
    sys.path.insert(0, str(ROOT))
    from wbc.runlog import machine_record

    rev = short_rev(args.base)
    rows = []
    with base_worktree(rev) as base, tempfile.TemporaryDirectory() as runs:
        for mode in args.modes:
            fps: dict[str, list[float]] = {"base": [], "new": []}
            same = True
            for k in range(args.rounds):
                seen = {}
                for name, tree in (("base", base), ("new", ROOT)):
                    run_dir = Path(runs) / f"{mode}-{name}-{k}"
                    fps[name].append(train(tree, run_dir, args.frames, mode))
                    seen[name] = learned(run_dir)
                same = same and seen["base"] == seen["new"]
            med = {k: statistics.median(v) for k, v in fps.items()}
            ratios = [n / b for n, b in zip(fps["new"], fps["base"])]
            row = {"mode": mode, "base_frames_per_s": med["base"], "new_frames_per_s": med["new"],
                   "ratio_new_over_base": statistics.median(ratios), "round_ratios": ratios, "rounds": fps,
                   "same_training": same}
            rows.append(row)
            print(f"{mode:9s}: base {med['base']:6.0f}  new {med['new']:6.0f} frames/s  new/base "
                  f"{row['ratio_new_over_base']:.3f} (rounds {', '.join(f'{r:.3f}' for r in ratios)})  "
                  f"same training: {same}", flush=True)
    payload = {"machine": machine_record(), "base": rev, "new": this_version(), "frames": args.frames,
               "preset": PRESET, "rows": rows}
    args.out.write_text(json.dumps(payload, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
