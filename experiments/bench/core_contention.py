"""How much two busy cores slow each other on this machine: each workload alone on core 0, then one copy per core
at once, alternating, `--rounds` times.

    python experiments/bench/core_contention.py [--rounds 3] [--out experiments/bench/core_contention.json]

Workloads: `python` (an interpreter loop, no memory traffic: what a shared physical core or a hypervisor's
scheduling costs) and `numpy_16mb` (elementwise passes over a 16 MB array, larger than the shared L3: what memory
bandwidth costs). The ratio `together / alone` is 1.0 where the cores are independent; it bounds what any overlap of
two processes (prefetch collection beside the update, two seeds at once) can gain: two processes do at most
2 / ratio times the work of one. Measure on an otherwise idle machine. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
from wbc.runlog import machine_record  # noqa: E402

WORKLOADS = {
    "python": "x = 0\nfor i in range(6_000_000):\n    x += i * i",
    "numpy_16mb": "import numpy as np\na = np.random.default_rng(0).random(2_000_000)\n"
                  "for _ in range(150):\n    a = a * 1.0000001 + 1e-9",
}
TIMED = "import time\nt = time.perf_counter()\n{body}\nprint(time.perf_counter() - t)"


def start(body: str, core: int) -> subprocess.Popen:
    return subprocess.Popen(["taskset", "-c", str(core), sys.executable, "-c", TIMED.format(body=body)],
                            stdout=subprocess.PIPE, text=True)


def seconds(proc: subprocess.Popen) -> float:
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"a workload failed (exit {proc.returncode})")
    return float(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=HERE / "core_contention.json")
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1 (got {args.rounds})")
    if len(os.sched_getaffinity(0)) < 2:
        raise SystemExit("core_contention: needs two cores (this process may use "
                         f"{sorted(os.sched_getaffinity(0))})")
    rows = {}
    for name, body in WORKLOADS.items():
        alone, together = [], []
        for _ in range(args.rounds):
            alone.append(seconds(start(body, 0)))
            pair = [start(body, 0), start(body, 1)]
            together.append(statistics.mean(seconds(p) for p in pair))
        ratio = statistics.median(t / a for t, a in zip(together, alone))
        rows[name] = {"alone_s": alone, "together_s": together, "together_over_alone": ratio,
                      "two_processes_over_one": 2.0 / ratio}
        print(f"{name:12s} alone {statistics.median(alone):6.2f} s  together {statistics.median(together):6.2f} s  "
              f"ratio {ratio:4.2f}x  (two processes do {2.0 / ratio:4.2f}x the work of one)", flush=True)
    payload = {"machine": machine_record(), "rounds": args.rounds, "workloads": rows}
    args.out.write_text(json.dumps(payload, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
