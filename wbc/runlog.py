"""What a run writes: metrics.csv (always), wandb offline files (optional), atomic checkpoints."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Mapping

import torch


def atomic_torch_save(obj: Any, path: Path) -> None:
    """Write to a temporary file in the same directory, fsync, then rename: a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def prune_checkpoints(folder: Path, keep: int) -> list[Path]:
    """Delete all but the newest `keep` numbered checkpoints (iter_<n>.pt) in `folder`; keep=0 keeps all.
    latest.pt is never touched. Returns the deleted paths."""
    if keep <= 0:
        return []
    numbered = sorted(folder.glob("iter_*.pt"))  # zero-padded iteration numbers sort in order
    doomed = numbered[:-keep]
    for path in doomed:
        path.unlink(missing_ok=True)
    return doomed


def load_checkpoint(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


class MetricsCSV:
    """A CSV written row by row. The header is fixed by the first row; resuming keeps the rows whose `key` column is
    at most the checkpoint's value (later rows belong to work the checkpoint does not hold) and appends after them."""

    def __init__(self, path: Path, resume_iteration: int | None = None, key: str = "iteration") -> None:
        self.path = path
        self.fields: list[str] | None = None
        if resume_iteration is not None and path.exists():
            with open(path, newline="") as f:
                reader = csv.DictReader(f)
                self.fields = list(reader.fieldnames or [])
                rows = [r for r in reader if int(float(r[key])) <= resume_iteration]
            tmp = path.with_name(path.name + ".tmp")
            with open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=self.fields)
                w.writeheader()
                w.writerows(rows)
            os.replace(tmp, path)
        elif path.exists():
            path.unlink()

    def write(self, row: Mapping[str, Any]) -> None:
        new = self.fields is None
        if new:
            self.fields = list(row)
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: _fmt(row.get(k)) for k in self.fields})
            f.flush()
            os.fsync(f.fileno())


def _fmt(v: Any) -> Any:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return v


def read_metrics(path: Path) -> list[dict[str, float]]:
    """metrics.csv as a list of rows of floats (empty cells are NaN)."""
    with open(path, newline="") as f:
        return [{k: float(v) if v != "" else math.nan for k, v in r.items()} for r in csv.DictReader(f)]


class WandbRun:
    """wandb in offline mode; WANDB_MODE=offline is set before wandb is imported (STACK_NOTES)."""

    def __init__(self, run_dir: Path, name: str, config: dict, project: str, group: str | None, tags: list[str],
                 run_id: str | None = None) -> None:
        os.environ["WANDB_MODE"] = "offline"
        os.environ.setdefault("WANDB_SILENT", "true")
        os.environ.setdefault("WANDB_DISABLE_GIT", "true")
        import wandb

        self._wandb = wandb
        self.run = wandb.init(dir=str(run_dir), project=project, name=name, group=group, tags=tags, config=config,
                              id=run_id, resume="allow" if run_id else None, mode="offline",
                              settings=wandb.Settings(console="off", x_disable_stats=True))
        self.id = self.run.id

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        self.run.log({k: v for k, v in metrics.items() if v is not None}, step=step)

    def finish(self) -> None:
        self.run.finish()
