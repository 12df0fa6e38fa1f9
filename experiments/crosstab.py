"""Success split by two layout features at once, from the per-episode rows of evaluations made with `bins=[...]`.

    python experiments/crosstab.py <eval.json> [<eval.json> ...] --rows goal_depth_m --cols tunnel_length_m
        [--bins 3] [--policy sampled] [--tolerance 0.05] [--out table.md]

Each JSON is a `wbc.evaluate ... bins=[...]` output (its `episode_rows`); several files (seeds of one policy on the
same layouts, or different policies) are tabulated one after another with shared bin edges: equal-width bins over the
range all of them observed. A cell is `successes/episodes (rate)`; the last row and column are the margins. Prints
markdown (and writes it with `--out`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from wbc.evaluation import bin_edges, bin_index  # the bins `by_feature` uses


def episode_rows(path: Path, policy: str, tolerance: str) -> list[dict]:
    data = json.loads(path.read_text())
    try:
        summary = data["results"][policy][tolerance]
    except KeyError:
        have = {p: sorted(t) for p, t in data.get("results", {}).items()}
        raise SystemExit(f"error: {path}: no results for policy={policy} tolerance={tolerance} (it has {have})")
    if "episode_rows" not in summary:
        raise SystemExit(f"error: {path}: no episode_rows (evaluate again with bins=[...] on this code)")
    return summary["episode_rows"]


def table(rows: list[dict], row_feature: str, col_feature: str, row_edges: np.ndarray, col_edges: np.ndarray) -> str:
    r = bin_index(np.array([e[row_feature] for e in rows]), row_edges)
    c = bin_index(np.array([e[col_feature] for e in rows]), col_edges)
    ok = np.array([bool(e["success"]) for e in rows])

    def cell(mask: np.ndarray) -> str:
        n = int(mask.sum())
        return f"{int(ok[mask].sum())}/{n} ({100 * ok[mask].mean():.0f} %)" if n else "–"

    span = lambda e, i: f"{e[i]:.3f}-{e[i + 1]:.3f}"  # noqa: E731
    head = f"| {row_feature} \\ {col_feature} | " + " | ".join(span(col_edges, j) for j in range(len(col_edges) - 1))
    lines = [head + " | all |", "|---|" + "---|" * len(col_edges)]
    for i in range(len(row_edges) - 1):
        cells = [cell((r == i) & (c == j)) for j in range(len(col_edges) - 1)]
        lines.append(f"| {span(row_edges, i)} | " + " | ".join(cells) + f" | {cell(r == i)} |")
    lines.append("| all | " + " | ".join(cell(c == j) for j in range(len(col_edges) - 1)) +
                 f" | {cell(np.ones(len(rows), dtype=bool))} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evals", type=Path, nargs="+")
    ap.add_argument("--rows", required=True, help="layout feature of the rows, e.g. goal_depth_m")
    ap.add_argument("--cols", required=True, help="layout feature of the columns, e.g. tunnel_length_m")
    ap.add_argument("--bins", type=int, default=3)
    ap.add_argument("--policy", default="sampled", help="sampled | greedy | scripted | random")
    ap.add_argument("--tolerance", default="0.05")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.bins < 1:
        ap.error("--bins must be >= 1")
    per_file = {p: episode_rows(p, args.policy, args.tolerance) for p in args.evals}
    every = [e for rows in per_file.values() for e in rows]
    for name in (args.rows, args.cols):
        if name not in every[0]:
            raise SystemExit(f"error: the episodes record no {name} (they record: "
                             f"{', '.join(k for k in every[0] if k.endswith('_m'))})")
    re_ = bin_edges(np.array([e[args.rows] for e in every]), args.bins)
    ce = bin_edges(np.array([e[args.cols] for e in every]), args.bins)
    parts = [f"# Success by {args.rows} and {args.cols} ({args.policy}, {args.tolerance} m): "
             f"`python experiments/crosstab.py {' '.join(map(str, args.evals))} --rows {args.rows} --cols {args.cols} "
             f"--bins {args.bins} --policy {args.policy} --tolerance {args.tolerance}`", ""]
    for path, rows in per_file.items():
        parts += [f"`{path}` ({len(rows)} episodes)", "", table(rows, args.rows, args.cols, re_, ce), ""]
    text = "\n".join(parts)
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return text


if __name__ == "__main__":
    main(sys.argv[1:])
