"""Where in the clamp box the arm touches its own base: a grid over (q1, q4) inside the joint limits, each cell the
robot alone in an empty world (base at the origin) asked for contacts by PyBullet, as the env asks at every step.

    python experiments/self_collision_map.py [--cells 73] [--out experiments/results/self_collision_map]

Writes <out>.json (the limits, the grid, the fraction of the box that self-collides, the links involved) and
<out>.png (the map). Self-collisions end an episode in both rewards; under `clamp` the joints stop at their limits,
so what this map shows inside the limits is what clamping does not prevent.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import numpy as np

from wbc.sim.robot import Robot, RobotParams
from wbc.sim.world import World


def collision_map(cells: int) -> dict:
    world = World()
    robot = Robot(world, RobotParams())
    lo, hi = robot.lower, robot.upper
    q1s, q4s = np.linspace(lo[0], hi[0], cells), np.linspace(lo[1], hi[1], cells)
    hit = np.zeros((cells, cells), dtype=bool)
    links: collections.Counter = collections.Counter()
    for a, q1 in enumerate(q1s):
        for b, q4 in enumerate(q4s):
            robot.reset(0.0, 0.0, 0.0, float(q1), float(q4))
            contacts = robot.self_contacts()
            hit[a, b] = bool(contacts)
            links.update({robot.part_name(c[0], c[1]) for c in contacts})
    world.close()
    return {"joint_lower_rad": lo.tolist(), "joint_upper_rad": hi.tolist(), "cells": cells, "q1": q1s.tolist(),
            "q4": q4s.tolist(), "self_collision": hit.astype(int).tolist(), "fraction": float(hit.mean()),
            "cells_per_part": dict(links.most_common())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=73)
    ap.add_argument("--out", type=Path, default=Path("experiments/results/self_collision_map"))
    args = ap.parse_args()
    if args.cells < 2:
        ap.error(f"--cells {args.cells}: need >= 2")
    res = collision_map(args.cells)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(res))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.imshow(np.array(res["self_collision"]).T, origin="lower", aspect="auto", cmap="Reds",
              extent=(res["q1"][0], res["q1"][-1], res["q4"][0], res["q4"][-1]))
    ax.set_xlabel("q1 (rad)")
    ax.set_ylabel("q4 (rad)")
    ax.set_title(f"self-collision inside the joint limits: {100 * res['fraction']:.1f} % of the box")
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=120)
    print(f"self-collision in {100 * res['fraction']:.1f} % of the (q1, q4) box; parts: {res['cells_per_part']}")
    print(f"wrote {args.out.with_suffix('.json')} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
