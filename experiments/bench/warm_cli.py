"""What the tests' warm command server (`tests/warm_cli.py`) saves per command: the same commands, cold and warm.

Runs each command `--repeats` times in a fresh interpreter (`subprocess`) and as a fork of the warm server,
alternating cold and warm, and reports the median wall seconds of each and their ratio, plus the server's own start
(paid once per pytest worker). Run it with nothing else on the machine.

    python experiments/bench/warm_cli.py [--repeats 3] [--out experiments/bench/warm_cli.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
import warm_cli  # noqa: E402

from wbc.runlog import machine_record  # noqa: E402

# what the end-to-end tests run most, each with the exit status it must end with: a bad value (2), a two-iteration
# smoke run and a scripted evaluation (0)
COMMANDS = {
    "bad_value": (2, ["-m", "wbc.run", "agent.lr=-1", "hydra.run.dir={tmp}/bad"]),
    "smoke_run": (0, ["-m", "wbc.run", "protocol=paper", "budget=smoke", "progress=false", "logger=csv",
                      "budget.frames=1024", "hydra.run.dir={tmp}/smoke"]),
    "scripted_eval": (0, ["-m", "wbc.evaluate", "policy=scripted", "eval_env=gap", "tolerances=[0.05]", "episodes=1",
                          "workers=1", "out={tmp}/eval.json"]),
}


def _time(runner, argv, status: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        p = runner([sys.executable, *(a.format(tmp=tmp) for a in argv)], capture_output=True, text=True, timeout=600)
        seconds = time.perf_counter() - t
    if p.returncode != status:
        raise SystemExit(f"{argv}: exit {p.returncode}, expected {status}\n{p.stderr[-2000:]}")
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "bench" / "warm_cli.json")
    args = ap.parse_args()
    if args.repeats < 1:
        raise SystemExit(f"--repeats: {args.repeats} must be >= 1")
    t = time.perf_counter()
    warm_cli._get_server()
    start_s = time.perf_counter() - t
    print(f"warm server start: {start_s:.1f} s")
    rows = {}
    for name, (status, argv) in COMMANDS.items():
        cold, warm = [], []
        for _ in range(args.repeats):
            cold.append(_time(subprocess.run, argv, status))
            warm.append(_time(warm_cli.run, argv, status))
        c, w = statistics.median(cold), statistics.median(warm)
        rows[name] = {"cold_s": cold, "warm_s": warm, "cold_median_s": c, "warm_median_s": w,
                      "warm_over_cold": w / c}
        print(f"{name:14s} cold {c:6.1f} s  warm {w:6.1f} s  warm/cold {w / c:.2f}")
    args.out.write_text(json.dumps({"machine": machine_record(), "repeats": args.repeats,
                                    "server_start_s": start_s, "commands": rows}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
