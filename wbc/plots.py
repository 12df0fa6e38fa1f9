"""Per-run plots written at the end of training: ADR tolerance, success rate and return against frames."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from wbc.runlog import read_metrics  # noqa: E402


def training_curves(metrics_csv: Path, out_dir: Path) -> Path:
    """plots/training.png: tolerance and success rate (top), mean episode return (bottom) against frames."""
    rows = read_metrics(metrics_csv)
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = [r["frames"] for r in rows]
    fig, (ax1, ax3) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax1.plot(frames, [r["adr/tolerance"] for r in rows], color="tab:blue", label="ADR tolerance")
    ax1.set_ylabel("goal tolerance (m)", color="tab:blue")
    ax2 = ax1.twinx()
    ax2.plot(frames, [r.get("train/success_rate", math.nan) for r in rows], ".", color="tab:orange", ms=3,
             label="success rate (batch)")
    ax2.plot(frames, [r.get("adr/success_rate", math.nan) for r in rows], color="tab:red", lw=1,
             label="success rate (ADR window)")
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_ylabel("success rate", color="tab:red")
    ax2.legend(loc="upper right", fontsize=8)
    ax3.plot(frames, [r.get("train/episode_return", math.nan) for r in rows], color="tab:green")
    ax3.set_ylabel("mean episode return")
    ax3.set_xlabel("frames")
    fig.tight_layout()
    path = out_dir / "training.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
