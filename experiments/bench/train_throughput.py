"""Training throughput, measured in one run: raw env steps/s, collector frames/s (TorchRL's overhead as a ratio to
the raw steps) and learner samples/s for one PPO epoch (forward + backward + Adam step over all minibatches).

    python experiments/bench/train_throughput.py [--sims 16] [--steps 128] [--workers 1 2] [--device cpu|cuda]
                                                 [--out path.json]

Raw env and single-process collector figures use one core; the multi-worker collector uses `--workers` processes.
Medians over `--rounds`; writes JSON (default: next to this script).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import statistics
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import EnvCreator

from wbc.agent.models import make_actor_critic
from wbc.agent.ppo import make_loss, make_optimizer
from wbc.envs.batched import make_batched_env

AGENT = {"lr": 2.5e-4, "adam_eps": 1e-5, "clip_epsilon": 0.2, "clip_value": False, "entropy_coef": 0.00376,
         "critic_coef": 0.5, "normalize_advantage": True, "gamma": 0.999, "gae_lambda": 0.8}


def raw_env(env_id: str, sims: int, steps: int) -> float:
    """Steps/s of the sims stepped directly (gymnasium API, random actions, resets included)."""
    env = make_batched_env(env_id, sims, seed=0)
    rng = np.random.default_rng(0)
    for s in env.sims:
        s.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        for s in env.sims:
            _, _, te, tr, _ = s.step(rng.integers(0, 5, 5))
            if te or tr:
                s.reset()
    dt = time.perf_counter() - t
    env.close()
    return sims * steps / dt


def collector_fps(env_id: str, sims: int, steps: int, workers: int, policy, batches: int) -> float:
    make = partial(make_batched_env, env_id, sims, {})
    kw = dict(frames_per_batch=workers * sims * steps, total_frames=-1, auto_register_policy_transforms=False)
    if workers == 1:
        col = Collector(make(), policy, **kw)
    else:
        col = Collector([EnvCreator(make)] * workers, policy, num_collectors=workers, sync=True, **kw)
    col.set_seed(0)
    it = iter(col)
    next(it)  # warm-up (worker start, first resets)
    t = time.perf_counter()
    frames = sum(next(it).numel() for _ in range(batches))
    dt = time.perf_counter() - t
    col.shutdown()
    return frames / dt


def learner_sps(ac, batch, device: torch.device, minibatches: int, dtype: torch.dtype | None = None) -> float:
    """Samples/s of one PPO epoch; `dtype=torch.bfloat16` autocasts the network as `agent.precision=bf16` does."""
    loss_fn, gae = make_loss(ac, AGENT)
    opt = make_optimizer(loss_fn.parameters(), AGENT)
    batch = batch.to(device)
    rb = ReplayBuffer(storage=LazyTensorStorage(batch.numel(), device=device), sampler=SamplerWithoutReplacement(),
                      batch_size=batch.numel() // minibatches)
    with torch.no_grad():
        gae(batch)
    rb.extend(batch.reshape(-1))
    if device.type == "cuda":
        torch.cuda.synchronize()
    t = time.perf_counter()
    for _ in range(minibatches):
        with torch.autocast(device.type, dtype=dtype) if dtype is not None else contextlib.nullcontext():
            out = loss_fn(rb.sample())
        loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return batch.numel() / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="wbc/Gap-v0")
    ap.add_argument("--sims", type=int, default=16)
    ap.add_argument("--steps", type=int, default=128)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--minibatches", type=int, default=4)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    device = torch.device(args.device)
    probe = make_batched_env(args.env, 1)
    sim = probe.sims[0]
    ac = make_actor_critic(sim.obs_norm_low, sim.obs_norm_high)
    probe.close()
    med = statistics.median
    raw = med(raw_env(args.env, args.sims, args.steps) for _ in range(args.rounds))
    col = {w: med(collector_fps(args.env, args.sims, args.steps, w, ac.actor, 2) for _ in range(args.rounds))
           for w in args.workers}
    # one batch as the trainer sees it, for the learner
    env = make_batched_env(args.env, args.sims, seed=0)
    with torch.no_grad():
        batch = env.rollout(args.steps, ac.actor, break_when_any_done=False)
    env.close()
    torch.set_num_threads(1)  # a MultiSyncCollector's shutdown raises the thread count again
    cpu = med(learner_sps(ac, batch, torch.device("cpu"), args.minibatches) for _ in range(args.rounds))
    # fp32 and bf16 rounds interleaved, so that both see the same machine load
    pairs = [(learner_sps(ac, batch, torch.device("cpu"), args.minibatches),
              learner_sps(ac, batch, torch.device("cpu"), args.minibatches, torch.bfloat16)) for _ in range(args.rounds)]
    bf16 = med(b for _, b in pairs)
    bf16_ratio = med(b / f for f, b in pairs)
    res = {"raw_env_steps_per_s": raw, "collector_frames_per_s": {str(w): v for w, v in col.items()},
           "collector_over_raw_1_worker": col.get(1, float("nan")) / raw if 1 in col else None,
           "learner_samples_per_s_cpu": cpu, "learner_samples_per_s_cpu_bf16": bf16,
           "learner_bf16_over_fp32_cpu": bf16_ratio}
    if device.type == "cuda":
        ac.module.to(device)
        gpu = med(learner_sps(ac, batch, device, args.minibatches) for _ in range(args.rounds))
        res["learner_samples_per_s_cuda"] = gpu
        res["learner_cuda_over_cpu"] = gpu / cpu
        res["cuda_device"] = torch.cuda.get_device_name(0)
    frames = args.sims * args.steps
    res["batch_frames"] = frames
    res["per_batch_s"] = {"collect_1_worker": frames / col[1] if 1 in col else None,
                          "learn_one_epoch_cpu": frames / cpu}
    meta = {"machine": platform.node(), "processor": platform.processor() or platform.machine(),
            "torch": torch.__version__, "threads": torch.get_num_threads(), "env": args.env, "sims": args.sims,
            "steps": args.steps, "rounds": args.rounds, "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    out = {"meta": meta, "results": res}
    print(f"raw env            {raw:9.0f} steps/s  ({args.sims} sims, 1 core)")
    for w, v in col.items():
        print(f"collector {w} worker{'s' if w > 1 else ' '} {v:9.0f} frames/s" +
              (f"  ({v / raw:.2f} of raw)" if w == 1 else ""))
    print(f"learner (cpu)      {cpu:9.0f} samples/s per epoch (fp32)")
    print(f"learner (cpu bf16) {bf16:9.0f} samples/s per epoch ({bf16_ratio:.2f}x fp32, median of paired rounds)")
    if "learner_samples_per_s_cuda" in res:
        print(f"learner (cuda)     {res['learner_samples_per_s_cuda']:9.0f} samples/s ({res['learner_cuda_over_cpu']:.1f}x)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
