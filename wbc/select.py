"""`python -m wbc.select run=<run_dir> ...`: choose a run's checkpoint on validation episodes (see conf/select.yaml).

A run's late checkpoints can differ by tens of points on the same evaluation (`gap_widen/clamp-s1`: Gap-env-train
57 % at 15.37M frames, 93.5 % at 17M), so reporting whichever checkpoint a run stopped at is a draw, and picking
the best on the report env is selection on the test. This picks on other episodes:

1. candidates: the numbered checkpoints (`iter_*.pt`) at >= `from_frames` frames, and `latest.pt`;
2. each candidate's sampled policy at `tolerance_m` on every `val_envs` env, `val_episodes` episodes resetting with
   seeds `val_seed`.. (a range that must not overlap the report's `report_seed`.. range);
3. selected: the highest mean validation success over the val envs; on a tie, the later checkpoint;
4. the choice is written to `<run>/selection.json` (every candidate's rates) and copied to
   `<run>/checkpoints/selected.pt`; then `selected.pt` alone is evaluated on each `report_envs` env as
   `wbc.evaluate` would (sampled and greedy, report seeds), to `<run>/eval-<env>-selected.json`.

`selection.json` is rewritten after every candidate, and a rerun with the same validation settings reuses the
candidates it already scored, so an interrupted selection continues where it stopped.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from wbc.confio import load_option
from wbc.evaluate import _fail, writable

SELECTION_FILE = "selection.json"
SELECTED = "selected.pt"
RULE = "highest mean validation success over val_envs (sampled policy); ties: the later checkpoint"


def candidates(run: Path, from_frames: int, expect: dict) -> list[tuple[Path, dict]]:
    """(path, checkpoint meta) of the numbered checkpoints at >= `from_frames` frames and of latest.pt, in training
    order; latest.pt is left out where a numbered checkpoint holds the same iteration. Each must load as a
    checkpoint of this run (`expect`: its config), or `load_checkpoint`'s CheckpointError says which does not."""
    from wbc.runlog import load_checkpoint

    found = []
    for path in sorted((run / "checkpoints").glob("iter_*.pt")) + [run / "checkpoints" / "latest.pt"]:
        if not path.is_file():
            continue
        state = load_checkpoint(path, expect=expect)
        if int(state["frames"]) < from_frames:
            continue
        if path.name == "latest.pt" and any(m["iteration"] == int(state["iteration"]) for _, m in found):
            continue
        found.append((path, {"frames": int(state["frames"]), "iteration": int(state["iteration"])}))
    return found


def score(candidate: dict) -> tuple[float, int]:
    """The selection key: mean validation success over the val envs, then the later checkpoint."""
    rates = [v["success_rate"] for v in candidate["val"].values()]
    return (sum(rates) / len(rates), candidate["iteration"])


def _write_json(path: Path, payload: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, path)


def _checked(cfg: DictConfig) -> tuple[Path, dict, dict, dict, list]:
    """Every setting, env and candidate checked before the first episode: (run, its config, validation env
    configs, report env configs, candidates); a one-line error naming the bad key otherwise."""
    if cfg.run is None:
        _fail("run=<run_dir> is required")
    run = Path(cfg.run)
    stored = run / ".hydra" / "config.yaml"
    if not stored.is_file():
        _fail(f"run={run}: no .hydra/config.yaml there (not a training run directory)")
    if not (isinstance(cfg.tolerance_m, (int, float)) and cfg.tolerance_m > 0):
        _fail(f"tolerance_m={cfg.tolerance_m} must be a positive number")
    for key in ("val_episodes", "report_episodes", "workers"):
        if cfg[key] < 1:
            _fail(f"{key}={cfg[key]} must be >= 1")
    if cfg.val_seed < 0 or cfg.report_seed < 0:
        _fail(f"val_seed={cfg.val_seed} and report_seed={cfg.report_seed} must be >= 0")
    val_range = range(cfg.val_seed, cfg.val_seed + cfg.val_episodes)
    report_range = range(cfg.report_seed, cfg.report_seed + cfg.report_episodes)
    if cfg.report_envs and val_range.start < report_range.stop and report_range.start < val_range.stop:
        _fail(f"val_seed={cfg.val_seed} (episodes {val_range.start}-{val_range.stop - 1}) overlaps report_seed="
              f"{cfg.report_seed} (episodes {report_range.start}-{report_range.stop - 1}): the choice would see "
              f"report episodes")
    run_cfg = OmegaConf.to_container(OmegaConf.load(stored), resolve=False)
    for key in ("val_envs", "report_envs"):
        names = list(cfg[key] or [])
        if len(set(names)) != len(names):
            _fail(f"{key}={names}: an env appears twice")

    def option(key: str, name: str) -> dict:
        try:
            return load_option("env", name)
        except ValueError as e:
            _fail(f"{key}={name}: {e}")

    # null val_envs: the run's env as its config stored it (a curriculum's start, a fork's changed scene)
    val_envs = ({name: option("val_envs", name) for name in cfg.val_envs} if cfg.val_envs
                else {run_cfg["env"]["name"]: run_cfg["env"]})
    report_envs = {name: option("report_envs", name) for name in cfg.report_envs}

    from wbc.evaluation import eval_env_cfg
    from wbc.runlog import CheckpointError

    try:
        for env in [*val_envs.values(), *report_envs.values()]:
            eval_env_cfg(env, run_cfg["reward"])
    except (ValueError, KeyError) as e:
        _fail(str(e))
    try:  # every candidate is this run's
        found = candidates(run, int(cfg.from_frames), run_cfg)
    except CheckpointError as e:
        _fail(str(e))
    if not found:
        _fail(f"run={run}: no checkpoint at >= from_frames={cfg.from_frames} frames in {run / 'checkpoints'}")
    for out in [run / SELECTION_FILE] + [run / f"eval-{name}-selected.json" for name in report_envs]:
        if (problem := writable(out)) is not None:
            _fail(problem)
    return run, run_cfg, val_envs, report_envs, found


@hydra.main(version_base="1.3", config_path="pkg://wbc.conf", config_name="select")
def main(cfg: DictConfig) -> dict:
    run, run_cfg, val_envs, report_envs, found = _checked(cfg)
    from wbc.evaluation import checkpoint_meta, eval_env_cfg, evaluate, write_eval
    from wbc.runlog import load_checkpoint, machine_record

    reward_cfg, tol = run_cfg["reward"], f"{float(cfg.tolerance_m):g}"
    settings = {"tolerance_m": float(cfg.tolerance_m), "val_envs": list(val_envs), "val_seed": int(cfg.val_seed),
                "val_episodes": int(cfg.val_episodes)}
    done = {}
    record = run / SELECTION_FILE
    if record.is_file():  # an interrupted or earlier selection under the same settings: reuse its scores
        old = json.loads(record.read_text())
        if old.get("settings") == settings:
            done = {(c["checkpoint"], c["iteration"]): c for c in old["candidates"]}
    val_sims = {name: eval_env_cfg(env, reward_cfg) for name, env in val_envs.items()}
    t = time.perf_counter()
    scored = []
    for path, meta in found:
        key = (path.name, meta["iteration"])
        if key not in done:
            val = {}
            for name, env in val_envs.items():
                res = evaluate(env["id"], val_sims[name], [cfg.tolerance_m], cfg.val_episodes, cfg.val_seed,
                               ["sampled"], str(path), cfg.workers)["sampled"][tol]
                val[name] = {k: res[k] for k in ("episodes", "successes", "success_rate", "wilson95", "terminations")}
            done[key] = {"checkpoint": path.name, **meta, "val": val}
        scored.append(done[key])
        line = ", ".join(f"{n} {v['success_rate']:.2f}" for n, v in done[key]["val"].items())
        print(f"{path.name:18s} {meta['frames'] / 1e6:6.2f}M frames  validation: {line}", flush=True)
        _write_json(record, {"run": str(run), "settings": settings, "rule": RULE, "candidates": scored,
                             "selected": None, "host": machine_record()})
    best = max(scored, key=score)
    dst = run / "checkpoints" / SELECTED
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.copyfile(run / "checkpoints" / best["checkpoint"], tmp)
    os.replace(tmp, dst)
    payload = {"run": str(run), "settings": settings, "rule": RULE, "candidates": scored,
               "selected": {**best, "score": score(best)[0], "copied_to": str(dst)}, "wall_s": time.perf_counter() - t,
               "host": machine_record()}
    _write_json(record, payload)
    print(f"selected {best['checkpoint']} ({best['frames'] / 1e6:.2f}M frames, mean validation success "
          f"{score(best)[0]:.3f}) -> {dst}")

    meta = checkpoint_meta(load_checkpoint(dst, expect=run_cfg), run, dst)
    for name, env in report_envs.items():
        out = run / f"eval-{name}-selected.json"
        rep = write_eval(out, policy="learned", env_cfg=env, reward_cfg=reward_cfg, tolerances=[cfg.tolerance_m],
                         episodes=cfg.report_episodes, seed=cfg.report_seed, workers=cfg.workers,
                         checkpoint=str(dst), meta=meta,
                         extra={"selected_from": best["checkpoint"], "selection": str(record)})
        line = ", ".join(f"{mode} {r[tol]['success_rate']:.3f}" for mode, r in rep["results"].items())
        print(f"report {name}: {line} -> {out}")
    return payload


if __name__ == "__main__":
    main()
