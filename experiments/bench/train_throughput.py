"""Training throughput, every figure of issue 9 measured in one run on one machine, with the ratios printed:

1. raw env sim-steps/s on one core: the single-sim gymnasium loop against the batched arrays (`SimBatch`), Gap-env
   and Corridor-env, random actions, resets included;
2. collector frames/s (TorchRL collector, the paper network's policy in the loop) for each worker x sims layout;
3. learner samples/s, fp32 against bf16 autocast, paired rounds (the paper network, one PPO epoch over a batch);
4. end-to-end training frames/s (`python -m wbc.run`, a few dozen iterations, medians of its `time/fps`) for runs
   given as `NAME=OVERRIDES`, optionally with another checkout's code (`--old-tree`, for the code before a change).

    python experiments/bench/train_throughput.py [--rounds 3] [--skip-e2e] [--old-tree /path/to/checkout]
        [--e2e "old=budget=laptop agent.precision=fp32@old" "new=budget=laptop"] [--device cuda]

A run's name ending in `@old` uses `--old-tree`'s code (PYTHONPATH). Writes JSON (default: next to this script).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import EnvCreator

import wbc  # noqa: F401  (registers the ids)
from wbc.agent.models import make_actor_critic
from wbc.agent.ppo import make_loss, make_optimizer
from wbc.confio import load_option
from wbc.envs.batched import make_batched_env
from wbc.envs.sims import SimBatch
from wbc.runlog import machine_record

# the paper agent's PPO settings, from conf/agent/ppo.yaml (the benchmark times the configuration users train with)
AGENT = load_option("agent", "ppo")
ENV_IDS = ("wbc/Gap-v0", "wbc/Corridor-v0")
DEFAULT_E2E = ("old=budget=laptop agent.precision=fp32@old", "new=budget=laptop",
               "new-learner-1-thread=budget=laptop budget.learner_threads=1",
               "new-pytorch-scan-inference=budget=laptop agent.fused_scan_inference=false",
               "paper_cpu=budget=paper_cpu",
               "new-4096-frame-batches=budget=laptop budget.sims_per_worker=16 budget.minibatches=8",
               "ppo_fast-old=agent=ppo_fast budget=compare agent.precision=fp32@old",
               "ppo_fast-new=agent=ppo_fast budget=compare")


def _one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


# ------------------------------------------------------------------------------------------------ 1. env
def env_single(env_id: str, steps: int, seed: int = 0) -> float:
    """Sim-steps/s of one gymnasium env stepped in a loop (random actions, resets included)."""
    env = gym.make(env_id, disable_env_checker=True)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, te, tr, _ = env.step(rng.integers(0, 5, 5))
        if te or tr:
            env.reset()
    dt = time.perf_counter() - t
    env.close()
    return steps / dt


def env_batched(env_id: str, sims: int, steps: int, seed: int = 0, warmup: int = 20) -> float:
    """Sim-steps/s of `sims` sims stepped as one SimBatch (random actions, finished sims reset), timed after
    `warmup` untimed steps: the first steps of a process load compiled kernels and fill caches (a Corridor-env
    batch measured first in its process read 0.25x of Gap-env's over 62 steps, 0.73-0.77x in the next rounds)."""
    envs = [gym.make(env_id, disable_env_checker=True).unwrapped for _ in range(sims)]
    batch = SimBatch(envs)
    rng = np.random.default_rng(seed)
    for i, e in enumerate(envs):
        e.reset(seed=seed + i)

    def run(k: int) -> None:
        for _ in range(k):
            _, _, te, tr, _ = batch.step(rng.integers(0, 5, (sims, 5)))
            for i in np.flatnonzero(te | tr):
                envs[i].reset()

    run(warmup)
    t = time.perf_counter()
    run(steps)
    dt = time.perf_counter() - t
    for e in envs:
        e.close()
    return sims * steps / dt


_SINGLE_SNIPPET = """
import json, sys, time, numpy as np, gymnasium as gym, wbc
env = gym.make(sys.argv[1], disable_env_checker=True); rng = np.random.default_rng(0); env.reset(seed=0)
t = time.perf_counter()
for _ in range(int(sys.argv[2])):
    _, _, te, tr, _ = env.step(rng.integers(0, 5, 5))
    if te or tr:
        env.reset()
print(json.dumps(int(sys.argv[2]) / (time.perf_counter() - t)))
"""


def tree_env(tree: Path) -> dict:
    """Environment variables for a subprocess that runs `tree`'s code and `tree`'s conf/ (run it with cwd=tree:
    the working directory comes first on sys.path). Checked: a checkout without `wbc/conf` would import the
    installed package's conf (the editable install maps `wbc.conf` to this checkout's conf/), so it gets the link
    that the wheel's package mapping would give it."""
    tree = tree.resolve()
    link = tree / "wbc" / "conf"
    if not link.exists():
        link.symlink_to("../conf")
    env = {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    probe = subprocess.run([sys.executable, "-c", "import wbc, wbc.confio as c; print(wbc.__file__); "
                            "print(c.CONF_DIR.resolve())"], env=env, cwd=tree, capture_output=True, text=True,
                           check=True).stdout.split()
    if not all(Path(p).resolve().is_relative_to(tree) for p in probe):
        raise SystemExit(f"error: --old-tree {tree}: its code or conf does not load from it ({probe})")
    return env


def env_single_tree(env_id: str, steps: int, tree: Path) -> float:
    """`env_single` with another checkout's code, in a subprocess on this process's core."""
    out = subprocess.run([sys.executable, "-c", _SINGLE_SNIPPET, env_id, str(steps)], env=tree_env(tree),
                         cwd=tree.resolve(), capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------------------------------------ 2. collector
def collector_fps(env_id: str, sims: int, steps: int, workers: int, policy, batches: int) -> float:
    make = partial(make_batched_env, env_id, sims, {})
    kw = dict(frames_per_batch=workers * sims * steps, total_frames=-1, auto_register_policy_transforms=False,
              device="cpu")  # as the trainer builds it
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
    torch.set_num_threads(1)  # a MultiSyncCollector's shutdown raises the thread count again
    return frames / dt


# ------------------------------------------------------------------------------------------------ 3. learner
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


# ------------------------------------------------------------------------------------------------ 4. end to end
def e2e_fps(overrides: str, iterations: int, tree: Path | None, workdir: Path) -> dict:
    """Median `time/fps` (and collect / learn seconds) of a short `wbc.run` after its first 3 iterations."""
    run_dir = workdir / f"run{len(list(workdir.iterdir()))}"
    args = shlex.split(overrides)
    frames_per_batch = None
    cmd = [sys.executable, "-m", "wbc.run", "protocol=paper", "env=gap", "reward=clamp", "seed=0", "logger=csv",
           "progress=false",
           "evaluation.envs=[]", f"hydra.run.dir={run_dir}", *args]
    env = dict(os.environ) if tree is None else tree_env(tree)
    cwd = None if tree is None else tree.resolve()
    # the budget's batch size, to ask for `iterations` batches
    probe = subprocess.run([*cmd, "--cfg", "job", "--resolve"], env=env, cwd=cwd, capture_output=True, text=True,
                           check=True)
    import yaml

    budget = yaml.safe_load(probe.stdout)["budget"]
    frames_per_batch = budget["num_workers"] * budget["sims_per_worker"] * budget["steps_per_sim"]
    t = time.perf_counter()
    subprocess.run([*cmd, f"budget.frames={iterations * frames_per_batch}"], env=env, cwd=cwd, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))[3:]
    med = statistics.median
    return {"overrides": overrides, "code": str(tree) if tree else "this checkout", "iterations": len(rows) + 3,
            "frames_per_batch": frames_per_batch, "fps": med(float(r["time/fps"]) for r in rows),
            "collect_s": med(float(r["time/collect_s"]) for r in rows),
            "learn_s": med(float(r["time/learn_s"]) for r in rows), "wall_s": wall,
            # logging + checkpointing, counted in time/fps since issue 9 (runs of older code leave it out)
            "other_s": med(float(r["time/other_s"]) for r in rows) if "time/other_s" in rows[0] else None,
            "layout": f"{budget['num_workers']} x {budget['sims_per_worker']} x {budget['steps_per_sim']}"}


def markdown(out: dict) -> str:
    """The JSON as the Markdown section of experiments/results/benchmarks.md."""
    m, r = out["meta"], out["results"]
    lines = [f"## Training throughput: `python experiments/bench/train_throughput.py` ({m['date']}, {m['cpus']} CPUs, "
             f"{m.get('cpu', m['processor'])}, torch {m['torch']}, medians of {m['rounds']} rounds)", ""]
    lines += ["### Env sim-steps/s, one core, random actions, resets included", "",
              "| env | single-sim gym env | " + " | ".join(k for k in next(iter(
                  r["env_sim_steps_per_s_one_core"].values())) if k != "single") + " |",
              "|---|---|" + "---|" * (len(next(iter(r["env_sim_steps_per_s_one_core"].values()))) - 1)]
    for env_id, e in r["env_sim_steps_per_s_one_core"].items():
        lines.append(f"| {env_id} | {e['single']:.0f} | " + " | ".join(
            f"{v:.2f}x" if "over" in k else f"{v:.0f}" for k, v in e.items() if k != "single") + " |")
    lines += ["", "### Collector frames/s (TorchRL, the paper network's policy, 128 steps per sim)", "",
              "| workers x sims | frames/s |", "|---|---|"]
    lines += [f"| {k} | {v:.2f}x |" if "_over_" in k else f"| {k} | {v:.0f} |"
              for k, v in r["collector_frames_per_s"].items()]
    lr_ = r["learner_samples_per_s"]
    lines += ["", f"### Learner (paper network, one PPO epoch, minibatch {lr_['minibatch']})", "",
              f"fp32 {lr_['fp32']:.0f} samples/s, bf16 autocast {lr_['bf16']:.0f} ({lr_['bf16_over_fp32']:.2f}x, "
              f"median of paired rounds), bf16 on all threads {lr_['bf16_all_threads']:.0f} "
              f"({lr_['bf16_all_threads_over_one']:.2f}x one thread)."]
    if r.get("end_to_end"):
        lines += ["", "### End to end (`python -m wbc.run env=gap reward=clamp ...`, median `time/fps` after 3 "
                      "iterations; new code counts logging and checkpointing, `other s`, in it, old code did not)", "",
                  "| run | overrides | code | layout | frames/s | collect s | learn s | other s |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, v in r["end_to_end"].items():
            if isinstance(v, dict):
                other = "-" if v.get("other_s") is None else f"{v['other_s']:.3f}"
                lines.append(f"| {name} | `{v['overrides']}` | {v['code']} | {v['layout']} | {v['fps']:.0f} | "
                             f"{v['collect_s']:.2f} | {v['learn_s']:.2f} | {other} |")
        ratios = {k: v for k, v in r["end_to_end"].items() if not isinstance(v, dict)}
        if ratios:
            lines += [""] + [f"- {k}: {v:.2f}x" for k, v in ratios.items()]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sims", type=int, nargs="+", default=[16, 64], help="batched-env sizes")
    ap.add_argument("--env-steps", type=int, default=3000, help="sim-steps per env measurement (per sim for batches: "
                                                                 "this / sims)")
    ap.add_argument("--layouts", nargs="+", default=["1x16", "2x8", "2x16"], help="collector workers x sims")
    ap.add_argument("--steps", type=int, default=128, help="steps per sim per batch")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--minibatches", type=int, default=4)
    ap.add_argument("--e2e", nargs="*", default=list(DEFAULT_E2E), help="NAME=OVERRIDES[@old] end-to-end runs")
    ap.add_argument("--e2e-iterations", type=int, default=30)
    ap.add_argument("--old-tree", type=Path, default=None, help="checkout whose code `@old` runs use")
    ap.add_argument("--skip-e2e", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".json"))
    ap.add_argument("--markdown", type=Path, nargs="?", const=Path(__file__).with_suffix(".json"),
                    help="print the Markdown of a JSON this script wrote (default: its own) and exit")
    args = ap.parse_args()
    if args.markdown is not None:
        print(markdown(json.loads(args.markdown.read_text())))
        return
    torch.set_num_threads(1)
    torch.manual_seed(0)
    med = statistics.median
    res: dict = {}

    # 1. env, one core (the rest runs unpinned: collectors and end-to-end use both cores)
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    _one_core()
    env_res = {}
    rounds: dict[str, list[dict]] = {env_id: [] for env_id in ENV_IDS}
    # single and batched alternate, and so do the envs, round by round, so that all see the same load (this VM's
    # speed drifts by more than the envs differ between minutes)
    for _ in range(args.rounds):
        for env_id in ENV_IDS:
            row = {"single": env_single(env_id, args.env_steps)}
            if args.old_tree is not None:
                row["single_old_code"] = env_single_tree(env_id, args.env_steps, args.old_tree)
            for n in args.sims:
                row[f"batched_{n}"] = env_batched(env_id, n, max(1, args.env_steps // n))
            rounds[env_id].append(row)
    for env_id in ENV_IDS:
        rs = rounds[env_id]
        e = {k: med(r[k] for r in rs) for k in rs[0]}
        for n in args.sims:
            e[f"batched_{n}_over_single"] = med(r[f"batched_{n}"] / r["single"] for r in rs)
            if args.old_tree is not None:
                e[f"batched_{n}_over_single_old_code"] = med(r[f"batched_{n}"] / r["single_old_code"] for r in rs)
        env_res[env_id] = e
    res["env_sim_steps_per_s_one_core"] = env_res
    # Corridor-env's rate over Gap-env's, per round (the two measured next to each other), then the median
    gap, corridor = rounds.get("wbc/Gap-v0"), rounds.get("wbc/Corridor-v0")
    if gap and corridor:
        res["corridor_over_gap_paired"] = {f"batched_{n}": med(c[f"batched_{n}"] / g[f"batched_{n}"]
                                                             for g, c in zip(gap, corridor)) for n in args.sims}
    if affinity is not None:
        os.sched_setaffinity(0, affinity)

    # 2. collector, the paper network's policy
    probe = make_batched_env("wbc/Gap-v0", 1)
    sim = probe.sims[0]
    ac = make_actor_critic(sim.obs_norm_low, sim.obs_norm_high)
    probe.close()
    col = {}
    scan = ac.common_net.scan
    for layout in args.layouts:
        w, n = (int(v) for v in layout.split("x"))
        rounds = []
        for _ in range(args.rounds):  # alternating: what the trainer runs (the actor as plain tensor calls, the
            # fused scan kernel), the TensorDict actor with the fused kernel, and the TensorDict actor without it
            new = collector_fps("wbc/Gap-v0", n, args.steps, w, ac.collector_policy, 3)
            td_actor = collector_fps("wbc/Gap-v0", n, args.steps, w, ac.actor, 3)
            scan.fused_inference = False
            unfused = collector_fps("wbc/Gap-v0", n, args.steps, w, ac.actor, 3)
            scan.fused_inference = True
            rounds.append((new, td_actor, unfused))
        col[layout] = med(r[0] for r in rounds)
        col[f"{layout}_tensordict_actor"] = med(r[1] for r in rounds)
        col[f"{layout}_tensordict_actor_pytorch_scan_kernels"] = med(r[2] for r in rounds)
        col[f"{layout}_plain_over_tensordict_actor"] = med(r[0] / r[1] for r in rounds)
        col[f"{layout}_fused_over_pytorch"] = med(r[1] / r[2] for r in rounds)
    res["collector_frames_per_s"] = col

    # 3. learner: fp32 and bf16 rounds interleaved, so that both see the same machine load
    env = make_batched_env("wbc/Gap-v0", 16, seed=0)
    with torch.no_grad():
        batch = env.rollout(args.steps, ac.actor, break_when_any_done=False)
    env.close()
    torch.set_num_threads(1)
    cpu = torch.device("cpu")
    pairs = []
    for _ in range(args.rounds):
        f = learner_sps(ac, batch, cpu, args.minibatches)
        b = learner_sps(ac, batch, cpu, args.minibatches, torch.bfloat16)
        torch.set_num_threads(os.cpu_count() or 1)  # both cores: the collector idles while a sync PPO learns
        b_all = learner_sps(ac, batch, cpu, args.minibatches, torch.bfloat16)
        torch.set_num_threads(1)
        pairs.append((f, b, b_all))
    res["learner_samples_per_s"] = {"fp32": med(p[0] for p in pairs), "bf16": med(p[1] for p in pairs),
                                    "bf16_over_fp32": med(p[1] / p[0] for p in pairs),
                                    "bf16_all_threads": med(p[2] for p in pairs),
                                    "bf16_all_threads_over_one": med(p[2] / p[1] for p in pairs),
                                    "minibatch": batch.numel() // args.minibatches}
    if args.device == "cuda":
        ac.module.to(args.device)
        dev = torch.device(args.device)
        gpu = med(learner_sps(ac, batch, dev, args.minibatches) for _ in range(args.rounds))
        res["learner_samples_per_s"].update({"cuda_fp32": gpu, "cuda_over_cpu_fp32": gpu / res[
            "learner_samples_per_s"]["fp32"], "cuda_device": torch.cuda.get_device_name(0)})

    # 4. end to end
    if not args.skip_e2e:
        e2e = {}
        with tempfile.TemporaryDirectory() as tmp:
            for spec in args.e2e:
                name, overrides = spec.split("=", 1)
                old = overrides.endswith("@old")
                overrides = overrides.removesuffix("@old")
                if old and args.old_tree is None:
                    print(f"skipping {name}: needs --old-tree", file=sys.stderr)
                    continue
                e2e[name] = e2e_fps(overrides, args.e2e_iterations, args.old_tree if old else None, Path(tmp))
        for a, b in (("new", "old"), ("new-4096-frame-batches", "old"), ("ppo_fast-new", "ppo_fast-old"),
                     ("new", "new-pytorch-scan-inference")):
            if a in e2e and b in e2e:
                e2e[f"{a}_over_{b}"] = e2e[a]["fps"] / e2e[b]["fps"]
        res["end_to_end"] = e2e

    meta = {"machine": platform.node(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "torch": torch.__version__, "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            "rounds": args.rounds, "steps_per_sim": args.steps, **machine_record()}
    out = {"meta": meta, "results": res}
    for env_id, e in env_res.items():
        if "single_old_code" in e:
            print(f"{env_id:16s} single, code before the array step {e['single_old_code']:7.0f} sim-steps/s")
        print(f"{env_id:16s} single {e['single']:7.0f} sim-steps/s | " + " | ".join(
            f"batched {n}: {e[f'batched_{n}']:7.0f} ({e[f'batched_{n}_over_single']:.1f}x)" for n in args.sims))
    for k, v in res.get("corridor_over_gap_paired", {}).items():
        print(f"Corridor-env / Gap-env, {k.replace('_', ' ')} sims, median of the rounds' ratios: {v:.2f}x")
    for layout, v in col.items():
        print(f"collector {layout:5s} {v:7.2f}x" if "_over_" in layout else
              f"collector {layout:5s} {v:7.0f} frames/s")
    lr_ = res["learner_samples_per_s"]
    print(f"learner fp32 {lr_['fp32']:7.0f} | bf16 {lr_['bf16']:7.0f} samples/s ({lr_['bf16_over_fp32']:.2f}x, paired) | "
          f"bf16 on all threads {lr_['bf16_all_threads']:7.0f} ({lr_['bf16_all_threads_over_one']:.2f}x one)")
    for name, v in res.get("end_to_end", {}).items():
        if isinstance(v, dict):
            print(f"e2e {name:14s} {v['fps']:7.0f} frames/s  (collect {v['collect_s']:.2f} s, learn {v['learn_s']:.2f} s"
                  f" per {v['frames_per_batch']}-frame batch, {v['layout']}, {v['code']})")
        else:
            print(f"e2e {name:28s} {v:.2f}x")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
