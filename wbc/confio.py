"""Read one option of a config group from `conf/` without Hydra (its `defaults:` list merged in), for code that
must work outside a Hydra app (the gymnasium envs, evaluation of a stored run)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import Mapping

import yaml

# the repository's conf/, installed as the package wbc.conf (pyproject.toml): the same tree from a checkout or a wheel
CONF_DIR = Path(str(files("wbc.conf")))


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def load_option(group: str, name: str) -> dict:
    """conf/<group>/<name>.yaml with its defaults merged; a clear ValueError for an unknown option."""
    path = CONF_DIR / group / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"{group}: unknown option {name!r} (known: {', '.join(options(group))})")
    return _load(path)


def _load(path: Path) -> dict:
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    merged: dict = {}
    for entry in data.pop("defaults", []):
        if entry != "_self_":
            deep_update(merged, _load(path.with_name(f"{entry}.yaml")))
    return deep_update(merged, data)


def deep_update(dst: dict, src: Mapping) -> dict:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            deep_update(dst[k], v)
        else:
            dst[k] = v
    return dst
