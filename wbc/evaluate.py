"""`python -m wbc.evaluate run=<run_dir> ...`: success rates at fixed tolerances -> eval JSON (see conf/evaluate.yaml).

Writes {"results": {"sampled"|"greedy"|"scripted": {"<tolerance>": summary}}, ...} where a summary has the success
rate with its 95 % Wilson interval, the termination histogram, the collision episodes per robot part (`base`, a
Panda link) and per obstacle kind touched, the mean final EE-goal distance of unsuccessful
episodes, the mean episode time and return; with `bins=[<feature>, ...]` also `by_feature`: the same per
equal-width bin (`bin_count`) of each layout feature the env's scenes record (Gap-env: tunnel_width_m,
tunnel_length_m, goal_depth_m, goal_lateral_m), and `episode_rows`: each episode's seed, ending, final distance, time,
contacts and layout features, for splits by several features at once. `+scene.<field>=<value>` replaces a field of
the evaluation env's scene generator (one factor of the layouts at a time; recorded as `scene_overrides`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from wbc.confio import load_option


def _fail(msg: str) -> None:
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


@hydra.main(version_base="1.3", config_path="pkg://wbc.conf", config_name="evaluate")
def main(cfg: DictConfig) -> dict:
    tolerances = [cfg.tolerance_m] if cfg.tolerance_m is not None else list(cfg.tolerances)
    if not tolerances or any(not (isinstance(t, (int, float)) and t > 0) for t in tolerances):
        _fail(f"tolerances={tolerances} must be positive numbers")
    if len({float(t) for t in tolerances}) != len(tolerances):
        _fail(f"tolerances={tolerances}: a tolerance appears twice (its episodes would be counted twice)")
    if cfg.episodes < 1 or cfg.workers < 1:
        _fail(f"episodes={cfg.episodes} and workers={cfg.workers} must be >= 1")
    if cfg.seed < 0:
        _fail(f"seed={cfg.seed} must be >= 0")
    if cfg.policy not in ("learned", "scripted", "random"):
        _fail(f"policy={cfg.policy!r} not in (learned, scripted, random)")
    if cfg.eval_env is not None:
        try:
            eval_env_cfg = load_option("env", cfg.eval_env)
        except ValueError as e:
            _fail(f"eval_env={cfg.eval_env}: {e}")
    checkpoint, meta = None, {}
    if cfg.policy == "learned":
        if cfg.run is None:
            _fail("run=<run_dir> is required for policy=learned")
        run = Path(cfg.run)
        from wbc.evaluation import checkpoint_meta
        from wbc.runlog import CheckpointError, checkpoint_file, load_checkpoint

        ck = checkpoint_file(run, str(cfg.checkpoint))
        if not ck.is_file():
            _fail(f"checkpoint={cfg.checkpoint}: {ck} does not exist")

        stored = run / ".hydra" / "config.yaml"
        expect = OmegaConf.to_container(OmegaConf.load(stored), resolve=False) if stored.is_file() else None
        try:  # a checkpoint copied in from another run must not be evaluated as this run's
            state = load_checkpoint(ck, expect=expect)
        except CheckpointError as e:
            _fail(str(e))
        if cfg.get("reward") is not None:
            _fail(f"reward={cfg.reward.name}: a learned policy is evaluated under its run's reward")
        meta = checkpoint_meta(state, run, ck)
        checkpoint = str(ck)
        reward_cfg = state["config"]["reward"]
        env_cfg = state["config"]["env"] if cfg.eval_env is None else eval_env_cfg
    else:
        if cfg.eval_env is None:
            _fail(f"eval_env=<corridor|gap|gap_test> is required for policy={cfg.policy}")
        env_cfg = eval_env_cfg
        reward = cfg.get("reward")
        reward_cfg = OmegaConf.to_container(reward) if reward is not None else load_option("reward", "clamp")
        run = None
    from wbc.evaluation import eval_env_cfg, with_scene, write_eval

    scene = OmegaConf.to_container(cfg.scene) if cfg.get("scene") else {}
    if scene:  # one factor of the layouts changed: its results must not take the unmodified env's file
        if cfg.out is None:
            _fail(f"scene={scene}: give out=<path> (the default eval file holds the unmodified env's results)")
        env_cfg = with_scene(env_cfg, scene)
    try:
        sims = eval_env_cfg(env_cfg, reward_cfg)  # the sims' typed config, checked before any episode runs
    except (ValueError, KeyError) as e:
        _fail(str(e))
    bins = None
    if cfg.bins:
        from wbc.sim.scenes import GAP_FEATURES, GapParams

        known = GAP_FEATURES if isinstance(sims.scene_params, GapParams) else ()
        unknown = [b for b in cfg.bins if b not in known]
        if unknown:
            _fail(f"bins={list(cfg.bins)}: {env_cfg['name']} layouts record no {', '.join(map(str, unknown))} "
                  f"(they record: {', '.join(known) or 'nothing'})")
        if cfg.bin_count < 1:
            _fail(f"bin_count={cfg.bin_count} must be >= 1")
        bins = {str(b): int(cfg.bin_count) for b in cfg.bins}
    if cfg.out is not None:
        out = Path(cfg.out)
    else:
        base = run if run is not None else Path("outputs") / "scripted"
        suffix = ("" if cfg.eval_env is None else f"-{env_cfg['name']}") + \
            (f"-tol{cfg.tolerance_m:g}" if cfg.tolerance_m is not None else "")
        out = base / f"eval{suffix}.json"
    if (problem := writable(out)) is not None:  # before the first episode, not after the last
        _fail(problem)
    payload = write_eval(out, policy=cfg.policy, env_cfg=env_cfg, reward_cfg=reward_cfg, tolerances=tolerances,
                         episodes=cfg.episodes, seed=cfg.seed, workers=cfg.workers, checkpoint=checkpoint, meta=meta,
                         video=cfg.video, video_episodes=cfg.video_episodes, bins=bins,
                         extra={"scene_overrides": scene} if scene else None)
    for mode, per_tol in payload["results"].items():
        line = ", ".join(f"{tol}: {s['success_rate']:.2f}" for tol, s in per_tol.items())
        print(f"{mode:9s} success {line}")
        for tol, s in per_tol.items():
            if s.get("collisions_by_part"):
                parts = ", ".join(f"{k} {n}" for k, n in s["collisions_by_part"].items())
                kinds = ", ".join(f"{k} {n}" for k, n in s["collisions_by_obstacle"].items())
                print(f"{'':9s} {tol} collisions: {s['terminations']['collision']} episodes; parts: {parts}; "
                      f"touched: {kinds}")
            for name, rows in s.get("by_feature", {}).items():
                cells = ", ".join(f"[{r['range'][0]:.3f}, {r['range'][1]:.3f}]: {r['successes']}/{r['episodes']}"
                                  for r in rows)
                print(f"{'':9s} {tol} by {name}: {cells}")
    print(f"wrote {out}")
    return payload


def writable(out: Path) -> str | None:
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.with_name(f".{out.name}.write-test")
        probe.touch()
        probe.unlink()
    except OSError as e:
        return f"out={out}: cannot write there ({e.strerror or e})"
    return None


if __name__ == "__main__":
    main()
