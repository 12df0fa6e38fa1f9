"""Training frames/s of wbc (`agent=ppo_fast`) against Stable-Baselines3's PPO, same 64 x 64 MLPs, env and machine.

    python experiments/bench/wbc_vs_sb3.py [--frames 131072] [--rounds 1] [--out experiments/bench/wbc_vs_sb3.json]

Runs `experiments/compare_sb3.py` (seed 0, Gap-env, clamp, 0.5 m, 16 envs x 128 steps, 10 epochs x 4 minibatches)
for SB3 on its `DummyVecEnv`, wbc, SB3 on one `SimBatch` (wbc's batched env behind SB3's VecEnv API), wbc with
`budget.prefetch=true` (the next batch collected in a worker process during the update) and the same with
`agent.proximal_policy=update_start` (the clip taken against the policy as each update begins), one after the other
in each round, each in a fresh directory; frames/s as `compare_sb3.run_fps` reads them (wbc: the sum of
its iterations' collect, learn and logging time; SB3: its episode log's wall clock). Prints the medians and the
ratios, writes JSON. Needs the `sb3` extra (`pip install -e .[sb3]`). Measure on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
import compare_sb3  # noqa: E402
from wbc.runlog import machine_record  # noqa: E402

# (name, learner, SB3's vec env, extra wbc.run overrides)
RUNS = (("sb3_dummyvecenv", "sb3", "dummy", []), ("wbc_ppo_fast", "wbc", None, []),
        ("sb3_simbatch_vecenv", "sb3", "batched", []),
        ("wbc_ppo_fast_prefetch", "wbc", None, ["budget.prefetch=true"]),  # the next batch collected during the update
        ("wbc_ppo_fast_prefetch_proximal", "wbc", None, ["budget.prefetch=true", "agent.proximal_policy=update_start"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=131_072)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--out", type=Path, default=HERE / "wbc_vs_sb3.json")
    args = ap.parse_args()
    fps: dict[str, list[float]] = {name: [] for name, _, _, _ in RUNS}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name, learner, vec, overrides in RUNS:
                root = Path(tmp) / f"{name}-{r}"
                cmd = [sys.executable, str(HERE.parent / "compare_sb3.py"), "--learner", learner, "--seeds", "0",
                       "--frames", str(args.frames), "--root", str(root)]
                if vec is not None:
                    cmd += ["--sb3-vec", vec]
                if overrides:
                    cmd += ["--", *overrides]
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                value = compare_sb3.run_fps(learner, root / f"{learner}-s0")
                if value is None:
                    raise SystemExit(f"{name}: no frames/s in {root}")
                fps[name].append(value)
                print(f"round {r}: {name:20s} {value:7.0f} frames/s", flush=True)
    med = {k: statistics.median(v) for k, v in fps.items()}
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": f"{platform.node()} {platform.processor()}",
           "host": machine_record(),
           "how": f"python experiments/bench/wbc_vs_sb3.py --frames {args.frames} --rounds {args.rounds}",
           "network": "separate 64 x 64 tanh policy and value MLPs (wbc agent=ppo_fast, SB3 MlpPolicy), Gap-env, "
                      "clamp, 0.5 m, 16 envs x 128 steps, 10 epochs x 4 minibatches",
           "frames_per_s": med, "rounds": fps,
           "wbc_over_sb3_dummyvecenv": med["wbc_ppo_fast"] / med["sb3_dummyvecenv"],
           "wbc_over_sb3_simbatch": med["wbc_ppo_fast"] / med["sb3_simbatch_vecenv"],
           "wbc_prefetch_over_sb3_simbatch": med["wbc_ppo_fast_prefetch"] / med["sb3_simbatch_vecenv"],
           "wbc_prefetch_over_wbc": med["wbc_ppo_fast_prefetch"] / med["wbc_ppo_fast"],
           "wbc_prefetch_proximal_over_sb3_simbatch":
               med["wbc_ppo_fast_prefetch_proximal"] / med["sb3_simbatch_vecenv"]}
    print(f"wbc / SB3 (DummyVecEnv) {out['wbc_over_sb3_dummyvecenv']:.2f}x, "
          f"wbc / SB3 (SimBatch) {out['wbc_over_sb3_simbatch']:.2f}x, "
          f"wbc prefetch / SB3 (SimBatch) {out['wbc_prefetch_over_sb3_simbatch']:.2f}x, "
          f"wbc prefetch / wbc {out['wbc_prefetch_over_wbc']:.2f}x, "
          f"wbc prefetch + proximal / SB3 (SimBatch) {out['wbc_prefetch_proximal_over_sb3_simbatch']:.2f}x")
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
