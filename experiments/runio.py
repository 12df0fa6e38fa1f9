"""Reading run directories for experiments/: one CSV reader, one binning of rows into windows of frames, the
frame at which a training success rate first reaches a level, and the run config that `python -m wbc.run
<overrides>` would compose (checked as `wbc.run` checks it), for scripts that train or time in their own process.

    rows = read_rows(run / "episodes.csv")                 # [] if missing; reads episodes.csv.gz if only that exists
    for lo, hi, part in frame_windows(rows, 250_000):      # episodes with lo < frame <= hi
        ...
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterator

from wbc.runlog import open_stored, stored_csv

CONF = Path(__file__).resolve().parents[1] / "conf"


def read_rows(path: Path) -> list[dict]:
    """The rows of a CSV file (or of its `.gz` copy, `wbc.runlog.stored_csv`) as dicts of strings; [] when neither
    exists."""
    where = stored_csv(path)
    if where is None:
        return []
    with open_stored(where) as f:
        return list(csv.DictReader(f))


def frame_windows(rows: list[dict], width: float, key: str = "frame", end: float | None = None,
                  join_tail: float = 0.0) -> Iterator[tuple[int, int, list[dict]]]:
    """(lo, hi, rows with lo < row[key] <= hi) for consecutive windows of `width` frames from 0 up to `end` (default:
    the largest key). An episode that ended at frame f counts in the window whose end is the first >= f; an
    iteration row (key "frames") in the window its batch completed in. `join_tail`: a last window shorter than this
    fraction of `width` joins the one before (a run stopped just past a boundary)."""
    values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
    top = end if end is not None else max(values, default=0.0)
    lo = 0.0
    while lo < top:
        hi = lo + width
        if top - hi < join_tail * width:  # what would be left is short (or nothing): this window runs to the end
            hi = top
        hi = min(hi, top)
        yield int(lo), int(hi), [r for r in rows if r.get(key) not in (None, "") and lo < float(r[key]) <= hi]
        lo = hi


def frames_to(episodes: list[dict], level: float, window: int) -> int | None:
    """The frame at which the success rate over the last `window` finished episodes (episodes.csv rows, in the
    order they ended) first reaches `level`; None if it never does."""
    ok = [int(r["success"] in ("1", "1.0", "True", "true")) for r in episodes]
    s = 0
    for i, v in enumerate(ok):
        s += v
        if i >= window:
            s -= ok[i - window]
        if i + 1 >= window and s / window >= level:
            return int(float(episodes[i]["frame"]))
    return None


def reward_label(reward: dict) -> str:
    """A run's reward (its config's `reward` group) as tables and figures name it: the reward's name, and
    `clamp + floor` where the clamp also keeps the arm off its rack (`self_collision_floor`, beyond the paper), so
    that those runs get rows and colours of their own."""
    return f"{reward['name']} + floor" if reward.get("self_collision_floor") else reward["name"]


def compose(overrides: list[str]) -> dict:
    """The resolved run config of `python -m wbc.run <overrides>`; a bad key or value exits with a one-line error."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from wbc import config as schema

    schema.register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=overrides)
    problem = schema.check(cfg)
    if problem:
        raise SystemExit(f"error: {problem}")
    return OmegaConf.to_container(cfg, resolve=True)
