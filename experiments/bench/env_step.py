"""Env throughput on one core: steps/s with random actions (resets timed apart), reset time with its HPF share,
and the floor of a step in the same scene (two LIDAR ray batches plus one collision query).

    python experiments/bench/env_step.py [--steps 3000] [--rounds 5] [--out path.json]

Prints a table and writes JSON (default: next to this script). Figures are medians over rounds; the floor and the
step are measured in the same process, alternating, so their ratio is robust to a busy machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import wbc  # noqa: F401  (registers the ids)
from wbc.planning import hpf
from wbc.runlog import machine_record

ENV_IDS = ("wbc/Gap-v0", "wbc/GapTest-v0", "wbc/Corridor-v0")


def _pin_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def bench_steps(env, steps: int, rng: np.random.Generator) -> tuple[float, list[float], list[float]]:
    """Seconds per step (resets excluded), reset seconds and HPF seconds of each reset."""
    step_s, reset_s, hpf_s = 0.0, [], []
    n = 0
    while n < steps:
        a = rng.integers(0, 5, size=5)
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        step_s += time.perf_counter() - t
        n += 1
        if term or trunc:
            t = time.perf_counter()
            _, info = env.reset()
            reset_s.append(time.perf_counter() - t)
            hpf_s.append(info["timing_s"]["hpf"])
    return step_s / steps, reset_s, hpf_s


def bench_floor(env, reps: int, backend: str) -> float:
    """Seconds for two ray batches (the env's LIDAR, `backend`) plus one collision query, robot where it is."""
    u = env.unwrapped
    lidar = u.lidar
    saved = lidar.p
    lidar.p = type(saved)(**{**saved.__dict__, "backend": backend})
    poses = u.robot.laser_poses()
    t = time.perf_counter()
    for _ in range(reps):
        lidar.ranges(poses)
        u.robot.collisions()
    lidar.p = saved
    return (time.perf_counter() - t) / reps


def bench_resets(env, n: int) -> tuple[list[float], list[float]]:
    reset_s, hpf_s = [], []
    for _ in range(n):
        t = time.perf_counter()
        _, info = env.reset()
        reset_s.append(time.perf_counter() - t)
        hpf_s.append(info["timing_s"]["hpf"])
    return reset_s, hpf_s


def bench_hpf_solvers(rng: np.random.Generator) -> dict:
    """The banded direct solve (what resets use) vs the general sparse one vs the reference's Jacobi iteration on one
    Corridor-env grid (cropped as in resets)."""
    env = gym.make("wbc/Corridor-v0")
    env.reset(seed=int(rng.integers(1 << 31)))
    u = env.unwrapped
    boxes = [(b.lo[0], b.lo[1], b.hi[0], b.hi[1]) for b in u.scene.planner_boxes()]
    x0, x1, y0, y1 = u.scene.grid_bounds
    gx, gy = u.scene.goal[:2]
    ex = u.robot.ee_pose()[0]
    bounds = (max(x0, min(ex, gx) - 1.0), min(x1, max(ex, gx) + 1.0), y0, y1)
    grid = hpf.Grid.from_boxes(bounds, boxes)
    occ, goal = hpf.prepare(grid, (gx, gy))
    t = time.perf_counter()
    for _ in range(5):
        phi = hpf.solve_potential(occ, goal)
    banded = (time.perf_counter() - t) / 5
    width, hpf.BANDED_MAX_HALF_WIDTH = hpf.BANDED_MAX_HALF_WIDTH, -1  # every system as a general sparse one
    try:
        t = time.perf_counter()
        for _ in range(5):
            hpf.solve_potential(occ, goal)
        sparse = (time.perf_counter() - t) / 5
    finally:
        hpf.BANDED_MAX_HALF_WIDTH = width
    t = time.perf_counter()
    jac = hpf.jacobi_potential(occ, goal, tol=1e-9, max_sweeps=25_000)
    jacobi = time.perf_counter() - t
    env.close()
    return {"grid_cells": int(occ.size), "banded_solve_ms": banded * 1e3, "sparse_solve_ms": sparse * 1e3,
            "jacobi_1e-9_ms": jacobi * 1e3,
            "max_abs_diff": float(np.max(np.abs(phi - jac)))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--resets", type=int, default=50)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".json"))
    args = ap.parse_args()
    _pin_one_core()
    rng = np.random.default_rng(0)
    results = {}
    for env_id in ENV_IDS:
        env = gym.make(env_id)
        env.reset(seed=0)
        step, floor_a, floor_b, resets, hpfs = [], [], [], [], []
        for _ in range(args.rounds):
            s, r, h = bench_steps(env, args.steps, rng)
            step.append(s)
            resets += r
            hpfs += h
            floor_a.append(bench_floor(env, 500, "analytic"))
            floor_b.append(bench_floor(env, 500, "bullet"))
        r, h = bench_resets(env, args.resets)
        resets += r
        hpfs += h
        env.close()
        med = statistics.median
        results[env_id] = {
            "steps_per_s": 1.0 / med(step), "step_ms": med(step) * 1e3,
            "floor_ms_analytic_rays": med(floor_a) * 1e3, "floor_ms_bullet_rays": med(floor_b) * 1e3,
            "step_over_floor": med(step) / med(floor_a),
            "step_over_bullet_floor": med(step) / med(floor_b),
            "reset_ms_median": med(resets) * 1e3, "reset_hpf_ms_median": med(hpfs) * 1e3, "resets": len(resets),
        }
    results["hpf_solver"] = bench_hpf_solvers(rng)
    meta = {"machine": platform.node(), "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(), "cores_used": 1, "steps_per_round": args.steps,
            "rounds": args.rounds, "date": time.strftime("%Y-%m-%d %H:%M:%S"), **machine_record()}
    out = {"meta": meta, "results": results}
    print(f"{'env':18s} {'steps/s':>8s} {'step ms':>8s} {'floor ms':>9s} {'ratio':>6s} {'bullet floor':>12s} "
          f"{'reset ms':>9s} {'hpf ms':>7s}")
    for env_id in ENV_IDS:
        r = results[env_id]
        print(f"{env_id:18s} {r['steps_per_s']:8.0f} {r['step_ms']:8.3f} {r['floor_ms_analytic_rays']:9.3f} "
              f"{r['step_over_floor']:6.2f} {r['floor_ms_bullet_rays']:12.3f} {r['reset_ms_median']:9.2f} "
              f"{r['reset_hpf_ms_median']:7.2f}")
    h = results["hpf_solver"]
    print(f"HPF on {h['grid_cells']} cells: banded {h['banded_solve_ms']:.2f} ms, general sparse "
          f"{h['sparse_solve_ms']:.2f} ms, Jacobi(1e-9) "
          f"{h['jacobi_1e-9_ms']:.1f} ms, max |diff| {h['max_abs_diff']:.2e}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
