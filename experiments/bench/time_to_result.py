"""Minutes to the Gap-env result: the clamp two-stage protocol from scratch to 0.05 m, per seed, timed.

    python experiments/bench/time_to_result.py [--seeds 0 1] [--protocol one-run|two-runs] [--with-speed-rows]
        [--parallel 2]

`--protocol one-run` (default): the command a user runs, `python -m wbc.run env=gap reward=clamp seed=N`
(`protocol=learn`: both stages in one run, switched by its `take_off` trigger), stopped once the last `--window`
finished training episodes were all at 0.05 m and succeed >= `--final-success` (80 %), or at `--stage2-frames`.

`--protocol two-runs`: how Table II's committed runs were made. Stage 1 (`agent=ppo_fast env=gap reward=clamp adr=fixed budget=compare`) trains at 0.5 m until the last `--window`
finished training episodes succeed >= `--stage1-success` (90 %); stage 2 (`+experiment=gap_adr_finetune`, forked from
stage 1) runs the tolerance ADR until the last `--window` episodes were all at 0.05 m and succeed >= `--final-success`
(80 %). Each stage is a `wbc.run` process in `--runs-dir`, watched through its `episodes.csv` and stopped with SIGTERM
(it checkpoints and exits 75) when its goal is met, or at its frame cap. Minutes are wall time of both processes,
start to exit. Measure alone on the machine: a training beside it halves what it gets. A run of the default budget
takes one core (`torch_threads: 1`, no `budget.learner_threads`), so `--parallel 2` trains two seeds at once, each
pinned to its own core with one learner thread: two seeds in the time of one on a 2-core machine. Each row then
names its `core`; compare its frames/s with the speed rows' `wbc_ppo_fast` (alone) to see what the neighbour cost.

JSON: {"cpu", "machine", "protocol", "seeds": [{"seed", "minutes", "frames", "final_tolerance", "train_success",
"stage1": {...}, "stage2": {...}}], "median_minutes"} (one-run: "run" instead of the stages); `train_success` is the
success of the last 10 % of the (last stage's) training episodes at the final tolerance; `frames_to_50_at_0.5` and
`frames_to_90_at_0.5` (the issue's sample-efficiency measure) are the frames at which the success over the last
`--window` episodes at the start tolerance first reached 50 % and 90 % (None: never), and one-run's `take_off_frame`
is the first iteration after its trigger fired. The JSON is rewritten after
the speed rows and after every seed, so a stopped run keeps what it measured. `--with-speed-rows` also runs
`wbc_vs_sb3.py`, `env_step.py` and `train_throughput.py`'s batched-env rows (16 sims, one core) first and stores their
JSON under "speed", with the issue's ratios under "speed"/"ratios" (`speed_ratios`), so that one command gives every
speed figure of a session.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))
from runio import frames_to, read_rows  # noqa: E402  (experiments/runio.py)
EXIT_INTERRUPTED = 75  # wbc.run's exit code after a clean SIGTERM stop
FINAL_TOLERANCE_M = 0.05
START_TOLERANCE_M = 0.5


def episodes(run_dir: Path) -> list[tuple[int, bool, float]]:
    """(frame, success, tolerance) of every finished training episode so far (a half-written last line skipped)."""
    path = run_dir / "episodes.csv"
    if not path.is_file():
        return []
    out = []
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            try:
                out.append((int(row["frame"]), row["success"] in ("1", "True", "true"), float(row["tolerance"])))
            except (KeyError, TypeError, ValueError):
                continue
    return out


def last_iteration(run_dir: Path) -> tuple[int, float | None]:
    """Frames and ADR tolerance of the run's last logged iteration (`metrics.csv`); (0, None) before the first."""
    path = run_dir / "metrics.csv"
    if not path.is_file():
        return 0, None
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if (r.get("frames") or "").isdigit()]
    return (int(rows[-1]["frames"]), float(rows[-1]["adr/tolerance"])) if rows else (0, None)


def goal_met(eps: list[tuple[int, bool, float]], window: int, success: float, tolerance: float | None) -> bool:
    """The last `window` episodes succeed >= `success` (and, with `tolerance`, were all at most that tolerance)."""
    if len(eps) < window:
        return False
    last = eps[-window:]
    if tolerance is not None and any(t > tolerance + 1e-9 for _, _, t in last):
        return False
    return sum(s for _, s, _ in last) / window >= success


def run_stage(args: list[str], run_dir: Path, window: int, success: float, tolerance: float | None,
              poll_s: float, core: int | None = None) -> dict:
    """Start `python -m wbc.run <args>` (on CPU `core` only, if given), stop it when the goal is met; its timing and
    outcome."""
    cmd = [sys.executable, "-m", "wbc.run", *args, f"hydra.run.dir={run_dir}", "progress=false", "logger=csv",
           "evaluation.envs=[]"]
    t0 = time.perf_counter()
    log = (run_dir.parent / f"{run_dir.name}.out").open("w")
    pin = None if core is None else (lambda: os.sched_setaffinity(0, {core}))
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, preexec_fn=pin)
    met = False
    while proc.poll() is None:
        time.sleep(poll_s)
        if goal_met(episodes(run_dir), window, success, tolerance):
            met = True
            proc.send_signal(signal.SIGTERM)
            break
    rc = proc.wait()
    log.close()
    minutes = (time.perf_counter() - t0) / 60
    if rc not in (0, EXIT_INTERRUPTED):
        raise SystemExit(f"{' '.join(cmd)} exited {rc}; see {run_dir.parent / (run_dir.name + '.out')}")
    frames, tolerance = last_iteration(run_dir)
    return {"run_dir": str(run_dir), "minutes": minutes, "goal_met": met, "frames": frames,
            "episodes": len(episodes(run_dir)), "final_tolerance": tolerance}


def frames_to_at_start(run_dir: Path, window: int, levels: tuple[float, ...] = (0.5, 0.9)) -> dict:
    """The issue's sample-efficiency measure: the frame at which the success over the last `window` training episodes
    at the start tolerance (0.5 m, before the tolerance ADR moved) first reaches each level; None if it never did."""
    rows = [r for r in read_rows(run_dir / "episodes.csv") if r.get("tolerance")]  # a half-written last line skipped
    at_start = [r for r in rows if float(r["tolerance"]) >= START_TOLERANCE_M - 1e-9]
    return {f"frames_to_{round(level * 100)}_at_0.5": frames_to(at_start, level, window) for level in levels}


def take_off_frame(run_dir: Path) -> int | None:
    """The frame of the first iteration after `take_off` fired (metrics.csv's `curriculum/take_off`), if it did."""
    return next((int(r["frames"]) for r in read_rows(run_dir / "metrics.csv")
                 if (r.get("frames") or "").isdigit() and float(r.get("curriculum/take_off") or 0) > 0), None)


def train_success(run_dir: Path, after_frame: int = 0) -> float | None:
    """Success of the last 10 % of the run's training episodes after `after_frame` (a fork's CSV starts with its
    source's) that were at its final tolerance."""
    eps = [e for e in episodes(run_dir) if e[0] > after_frame]
    if not eps:
        return None
    tail = eps[-max(1, len(eps) // 10):]
    at_final = [s for _, s, t in tail if abs(t - eps[-1][2]) < 1e-9]
    return sum(at_final) / len(at_final) if at_final else None


# the speed benchmarks of `--with-speed-rows`: (name, script, arguments); each writes experiments/bench/<name>.json.
# The batched-env rows time 600 steps per sim (after 20 untimed): random-action episodes last hundreds of steps, and
# the Corridor / Gap ratio depends on the window (beside a training, 2026-12-24: 0.73-0.77x over 62 steps per sim,
# 0.83-0.93x over 600-1,500), so the window is about as long as a random-action episode
SPEED_ROWS = (("wbc_vs_sb3", "wbc_vs_sb3.py", ()), ("env_step", "env_step.py", ()),
              ("train_throughput_s16", "train_throughput.py",
               ("--sims", "16", "--layouts", "1x16", "--skip-e2e", "--rounds", "5", "--env-steps", "9600")))


def speed_rows() -> dict:
    out = {}
    for name, script, extra in SPEED_ROWS:
        path = HERE / f"{name}.json"
        subprocess.run([sys.executable, str(HERE / script), *extra, "--out", str(path)], cwd=ROOT, check=True)
        out[name] = json.loads(path.read_text())
    out["ratios"] = speed_ratios(out)
    return out


def speed_ratios(rows: dict) -> dict:
    """The issue's speed ratios from the rows of one run: wbc (synchronous and with prefetch) over SB3 stepping the
    same `SimBatch`, Corridor-env's batched step at 16 sims over Gap-env's, and the learning preset's end-to-end
    frames/s (with prefetch) over one core's batched Gap-env rate."""
    fps = rows["wbc_vs_sb3"]["frames_per_s"]
    results = rows["train_throughput_s16"]["results"]
    env = results["env_sim_steps_per_s_one_core"]
    gap, corridor = env["wbc/Gap-v0"]["batched_16"], env["wbc/Corridor-v0"]["batched_16"]
    # the per-round ratio where the benchmark measured the two envs next to each other, else the medians' ratio
    paired = results.get("corridor_over_gap_paired", {}).get("batched_16")
    return {"wbc_over_sb3_simbatch": fps["wbc_ppo_fast"] / fps["sb3_simbatch_vecenv"],
            "wbc_prefetch_over_sb3_simbatch": fps["wbc_ppo_fast_prefetch"] / fps["sb3_simbatch_vecenv"],
            "wbc_prefetch_proximal_over_sb3_simbatch": (fps["wbc_ppo_fast_prefetch_proximal"] / fps["sb3_simbatch_vecenv"]
                                                        if "wbc_ppo_fast_prefetch_proximal" in fps else None),
            "corridor_over_gap_batched_16": paired if paired is not None else corridor / gap,
            "e2e_prefetch_over_gap_batched_16": fps["wbc_ppo_fast_prefetch"] / gap}


def run_seed(args: argparse.Namespace, one_run: list[str], seed: int, core: int | None) -> dict:
    """One seed from scratch under `args.protocol`: its row of the JSON. `core`: pin its processes to that CPU
    (`--parallel`), with one thread for the learner as for the collector."""
    base = args.runs_dir / f"s{seed}"
    base.mkdir(parents=True, exist_ok=False)  # a fresh directory: the figures are from scratch
    pin = [] if core is None else ["torch_threads=1", "budget.learner_threads=1"]
    stage = partial(run_stage, window=args.window, poll_s=args.poll_s, core=core)
    if args.protocol == "one-run":
        run = stage([*one_run, f"seed={seed}", f"budget.frames={args.stage2_frames}", *pin, *args.extra],
                    base / "run", success=args.final_success, tolerance=FINAL_TOLERANCE_M)
        row = {"seed": seed, "core": core, "minutes": run["minutes"], "frames": run["frames"],
               "final_tolerance": run["final_tolerance"], "train_success": train_success(base / "run"),
               "reached": run["goal_met"], **frames_to_at_start(base / "run", args.window),
               "take_off_frame": take_off_frame(base / "run"), "run": run}
        print(json.dumps({k: v for k, v in row.items() if k != "run"}), flush=True)
        return row
    s1 = stage(["protocol=paper", "agent=ppo_fast", "env=gap", "reward=clamp", "adr=fixed", "budget=compare",
                f"seed={seed}", f"budget.frames={args.stage1_frames}", *pin, *args.extra], base / "stage1",
               success=args.stage1_success, tolerance=None)
    # the fork continues stage 1's frame count (and copies its CSVs): stage 2's budget and frames are totals
    s2 = stage(["+experiment=gap_adr_finetune", f"fork={base / 'stage1'}", f"seed={seed}",
                f"budget.frames={s1['frames'] + args.stage2_frames}", *pin, *args.extra], base / "stage2",
               success=args.final_success, tolerance=FINAL_TOLERANCE_M)
    row = {"seed": seed, "core": core, "minutes": s1["minutes"] + s2["minutes"], "frames": s2["frames"],
           "final_tolerance": s2["final_tolerance"],
           "train_success": train_success(base / "stage2", after_frame=s1["frames"]),
           "reached": s1["goal_met"] and s2["goal_met"], **frames_to_at_start(base / "stage1", args.window),
           "stage1": s1, "stage2": s2}
    print(json.dumps({k: v for k, v in row.items() if not k.startswith("stage")}), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--protocol", choices=("one-run", "two-runs"), default="one-run")
    ap.add_argument("--window", type=int, default=200, help="training episodes the goals are judged on")
    ap.add_argument("--stage1-success", type=float, default=0.9)
    ap.add_argument("--final-success", type=float, default=0.8)
    ap.add_argument("--stage1-frames", type=int, default=6_000_000, help="stage 1's cap")
    ap.add_argument("--stage2-frames", type=int, default=20_000_000, help="stage 2's cap (one-run: the run's cap)")
    ap.add_argument("--runs-dir", type=Path, default=ROOT / "outputs" / "time_to_result")
    ap.add_argument("--poll-s", type=float, default=5.0)
    ap.add_argument("--with-speed-rows", action="store_true")
    ap.add_argument("--extra", nargs="*", default=[], help="overrides added to both stages (e.g. budget.smoke)")
    ap.add_argument("--parallel", type=int, default=1,
                    help="seeds trained at once, each pinned to its own core (one learner thread): on a 2-core "
                         "machine, 2 gives two seeds in the time of one (a run of the default budget uses one core)")
    ap.add_argument("--out", type=Path, default=HERE / "time_to_result.json")
    args = ap.parse_args()
    if not 1 <= args.parallel <= (os.cpu_count() or 1):
        ap.error(f"--parallel must be between 1 and the machine's {os.cpu_count()} cores (got {args.parallel})")
    if args.window < 1 or not (0 < args.stage1_success <= 1 and 0 < args.final_success <= 1):
        ap.error("--window must be >= 1 and the success thresholds in (0, 1]")
    sys.path.insert(0, str(ROOT))
    from wbc.runlog import cpu_model, machine_record

    one_run = ["env=gap", "reward=clamp"]  # protocol=learn, the default
    protocol = {"name": args.protocol, "one_run": " ".join(one_run),
                "stage1": "protocol=paper agent=ppo_fast env=gap reward=clamp adr=fixed budget=compare",
                "stage2": "+experiment=gap_adr_finetune fork=<stage 1>", "window": args.window,
                "stage1_success": args.stage1_success, "final_success": args.final_success, "extra": args.extra,
                "parallel": args.parallel}
    payload: dict = {"cpu": cpu_model(), "machine": machine_record(), "protocol": protocol}
    def write(payload: dict, seeds: list[dict]) -> None:  # after the speed rows and after every seed
        payload["seeds"] = seeds
        payload["median_minutes"] = statistics.median(r["minutes"] for r in seeds) if seeds else None
        args.out.write_text(json.dumps(payload, indent=1) + "\n")

    seeds: list[dict] = []
    if args.with_speed_rows:
        payload["speed"] = speed_rows()
        write(payload, seeds)
    # the seeds in groups of --parallel at once, each group's runs on cores 0, 1, ... (unpinned when one at a time)
    lock = threading.Lock()
    def one(seed: int, core: int | None) -> None:
        row = run_seed(args, one_run, seed, core)
        with lock:
            seeds.append(row)
            seeds.sort(key=lambda r: args.seeds.index(r["seed"]))
            write(payload, seeds)
    with ThreadPoolExecutor(max_workers=args.parallel) as pool:
        for group in range(0, len(args.seeds), args.parallel):
            batch = args.seeds[group:group + args.parallel]
            cores = [None] * len(batch) if args.parallel == 1 else range(len(batch))
            for f in [pool.submit(one, seed, core) for core, seed in zip(cores, batch)]:
                f.result()  # a failed seed stops the benchmark with its error
    write(payload, seeds)
    print(f"median {payload['median_minutes']:.1f} minutes over seeds {args.seeds}; wrote {args.out}")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
