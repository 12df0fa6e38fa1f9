"""Scan block layouts on this CPU: the reference Conv1d stack vs the same parameters as 1 x k conv2d on channels-last
tensors (what `wbc.agent.models.ScanBlock.forward` runs with autograd), fp32 and bf16 autocast, forward + backward
at a learner minibatch; and forward-only at collector batches, where the fused kernel (`wbc.agent.scan_kernel`,
what it runs without autograd) joins. Paired rounds (all layouts in each round), medians, one thread.

    python experiments/bench/scan_block.py [--rounds 15] [--out experiments/bench/scan_block.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import torch

from wbc.agent.models import NetConfig, ScanBlock
from wbc.runlog import machine_record


def _time(fn, reps: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--minibatch", type=int, default=512, help="learner minibatch (2 scans per sample)")
    ap.add_argument("--infer", type=int, nargs="+", default=[8, 16, 64, 2048],
                    help="batches without autograd, in sims (2 scans each): the collector's, and GAE's over a batch")
    ap.add_argument("--out", type=Path, default=Path("experiments/bench/scan_block.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    block = ScanBlock(NetConfig())
    x = torch.randn(2 * args.minibatch, 201)
    res: dict = {"machine": platform.processor() or platform.machine(), "torch": torch.__version__,
                 "minibatch": args.minibatch, "rounds": args.rounds, "fwd_bwd_ms": {}, "infer_ms": {},
                 "host": machine_record()}
    for name, dtype in (("fp32", None), ("bf16", torch.bfloat16)):
        def ctx():
            return torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype is not None)

        def fb(f):
            def run():
                with ctx():
                    y = f(x)
                y.float().sum().backward()
            return run

        pairs = [(_time(fb(block.forward_1d), 3), _time(fb(block.forward), 3)) for _ in range(args.rounds)]
        one, two = statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)
        res["fwd_bwd_ms"][name] = {"conv1d": one * 1e3, "conv2d_channels_last": two * 1e3, "speedup": one / two}
        for n in args.infer:
            xi = torch.randn(2 * n, 201)

            def inf(f, fused=False):
                def run():
                    block.fused_inference = fused
                    with torch.inference_mode(), ctx():
                        f(xi)
                return run
            reps = max(2, 4096 // n)
            triples = [(_time(inf(block.forward_1d), reps), _time(inf(block.forward), reps),
                        _time(inf(block.forward, fused=True), reps)) for _ in range(args.rounds)]
            one, two, fused = (statistics.median(p[i] for p in triples) for i in range(3))
            res["infer_ms"][f"{name}_sims{n}"] = {"conv1d": one * 1e3, "conv2d_channels_last": two * 1e3,
                                                  "speedup": one / two, "fused": fused * 1e3,
                                                  "fused_speedup": two / fused}
    block.fused_inference = True
    for k, v in {**res["fwd_bwd_ms"], **res["infer_ms"]}.items():
        line = (f"{k:12s} conv1d {v['conv1d']:7.2f} ms | conv2d channels-last {v['conv2d_channels_last']:7.2f} ms "
                f"| {v['speedup']:.2f}x")
        if "fused" in v:
            line += f" | fused {v['fused']:7.2f} ms, {v['fused_speedup']:.2f}x over channels-last"
        print(line)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
