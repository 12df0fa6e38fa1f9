"""Entry point: `python -m wbc.run reward=clamp env=gap [budget=smoke] [seed=1] [resume=<run_dir>]`.

The only module (with wbc/config.py) that imports Hydra. It composes and checks the config, then hands a plain dict
to `wbc.train.train`. A bad value exits with status 2 and one line naming the key, before any sim starts.

Resuming: `resume=<run_dir>` continues that run in its own directory from checkpoints/latest.pt, with the config
stored there (only RESUME_OVERRIDABLE keys may change, e.g. `budget.frames` to extend a run); Hydra's files for the
resuming invocation go to <run_dir>/.hydra/resume-<time>/ so nothing the original run wrote is overwritten.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "offline")  # before anything can import wandb

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from hydra.types import RunMode  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from wbc import config as schema  # noqa: E402

schema.register()


# exit status of a run stopped by SIGTERM / SIGINT after checkpointing its last whole iteration (EX_TEMPFAIL: try
# again; a SLURM script can requeue on it); 2: bad input; 1: a failure
EXIT_INTERRUPTED = 75

# keys a resuming call may change; everything else comes from the stored config
RESUME_OVERRIDABLE = ("budget.frames", "progress", "checkpoint_every", "checkpoint_keep", "torch_threads",
                      "budget.learner_threads", "budget.prefetch", "evaluation.envs", "evaluation.tolerances",
                      "evaluation.workers", "budget.eval_episodes",
                      "adr.retreat",  # a stuck run can be given the rule that walks the tolerance back
                      "reward.self_collision_floor",  # ... or the clamp that keeps the arm off its rack
                      "agent.desired_kl")  # ... or the KL-adaptive lr, where its updates have grown too large


def _overridden(key: str) -> bool:
    return any(o.split("=", 1)[0].lstrip("+~") == key for o in HydraConfig.get().overrides.task)


class JobConfigError(ValueError):
    """A bad value in one job of a multirun: the job fails, the sweep runs its other jobs and then reports it."""


# the failed jobs of a multirun whose jobs run in this process (Hydra's basic launcher), reported after the sweep
FAILED_JOBS: list[str] = []


def _fail(msg: str) -> None:
    """One line naming the bad value, exit 2; in a multirun job, the job fails and the sweep goes on: with the basic
    launcher the sweep reports every failed job at its end (exit 2), with the others Hydra marks the job failed."""
    print(f"error: {msg}", file=sys.stderr)
    if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        overrides = " ".join(HydraConfig.get().overrides.task)
        line = f"job #{HydraConfig.get().job.num} ({overrides}): {msg}"
        if "BasicLauncher" in str(HydraConfig.get().launcher.get("_target_", "")):
            FAILED_JOBS.append(line)
            raise _JobFailed(line)
        raise JobConfigError(line)
    sys.exit(2)


class _JobFailed(Exception):
    """Unwinds a failed in-process multirun job back to `main` (which returns; the sweep continues)."""


@hydra.main(version_base="1.3", config_path="pkg://wbc.conf", config_name="config")
def main(cfg: DictConfig) -> dict | None:
    try:
        return _main(cfg)
    except _JobFailed:
        return None


def _main(cfg: DictConfig) -> dict | None:
    resume = cfg.get("resume")
    if resume == "auto":
        # continue this run directory if it holds a checkpoint (a requeued or re-launched sweep job), else start
        here = Path(HydraConfig.get().runtime.output_dir)
        if (here / "checkpoints" / "latest.pt").is_file():
            cfg = _stored_training_config(here, cfg)
            cfg.resume = str(here)
            return _start(cfg, here, warn_ignored=False)
        cfg.resume = None
        resume = None
    if resume:
        run_dir = Path(resume)
        stored = run_dir / ".hydra" / "config.yaml"
        if not (run_dir / "checkpoints" / "latest.pt").is_file() or not stored.is_file():
            _fail(f"resume={resume}: no checkpoints/latest.pt and .hydra/config.yaml there")
        cfg_now = cfg
        cfg = OmegaConf.merge(OmegaConf.structured(schema.Config), OmegaConf.load(stored))
        cfg.resume = str(run_dir)
        for key in RESUME_OVERRIDABLE:  # e.g. extend a run: resume=<dir> budget.frames=3000000
            if _overridden(key):
                OmegaConf.update(cfg, key, OmegaConf.select(cfg_now, key))
    else:
        run_dir = Path(HydraConfig.get().runtime.output_dir)
    return _start(cfg, run_dir, warn_ignored=bool(resume))


def _stored_training_config(run_dir: Path, cfg_now: DictConfig) -> DictConfig:
    """resume=auto: the config the run trained with (the one in its checkpoint; Hydra has just overwritten
    .hydra/config.yaml with today's composition), with this call's RESUME_OVERRIDABLE overrides. So a changed
    default (a new precision, a new reward default) does not silently apply to a resumed run; each key that
    differs from today's composition is named in one warning line."""
    from wbc.runlog import CheckpointError, load_checkpoint, newest_valid_checkpoint  # torch: only when resuming

    try:
        state = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
    except CheckpointError:  # torn: the trainer falls back to the same iter_*.pt, with its own message
        found = newest_valid_checkpoint(run_dir / "checkpoints")
        state = found[1] if found is not None else None
    if state is None or not isinstance(state.get("config"), dict):
        return cfg_now
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(schema.Config), state["config"])
    except Exception as e:  # a key this version no longer has: continue under today's composition, and say so
        print(f"warning: resume=auto: the checkpoint's config does not fit this version ({e}); "
              f"continuing {run_dir} with today's composition", file=sys.stderr)
        return cfg_now
    for key in RESUME_OVERRIDABLE:
        if _overridden(key):
            OmegaConf.update(cfg, key, OmegaConf.select(cfg_now, key))
    stored = dict(schema.leaves(OmegaConf.to_container(cfg, resolve=True)))
    now = dict(schema.leaves(OmegaConf.to_container(cfg_now, resolve=True)))
    differ = [f"{k}={stored.get(k)!r} (now {now.get(k)!r})" for k in sorted(set(stored) | set(now))
              if k != "resume" and stored.get(k) != now.get(k)]
    if differ:
        print(f"warning: resume=auto continues {run_dir} with its stored config: {'; '.join(differ)}",
              file=sys.stderr)
    return cfg


def _start(cfg: DictConfig, run_dir: Path, warn_ignored: bool) -> dict | None:
    problem = schema.check(cfg)
    if problem:
        _fail(problem)
    if warn_ignored:
        ignored = [o for o in HydraConfig.get().overrides.task if not o.startswith(("resume=", "hydra."))
                   and o.split("=", 1)[0].lstrip("+~") not in RESUME_OVERRIDABLE]
        if ignored:
            print(f"warning: resuming with the stored config; ignored overrides: {' '.join(ignored)}",
                  file=sys.stderr)
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain["curriculum"] = {"terms": schema.curriculum_terms(cfg)}  # each term with its defaults
    from wbc.envs.config import env_cfg

    try:
        sims = env_cfg(plain)  # the sims' typed config, checked before anything starts
    except ValueError as e:
        _fail(str(e))
    for name, t in plain.get("curriculum", {}).get("terms", {}).items():
        try:  # each curriculum's parameter exists for this env, and both ends (a trigger's values) are allowed
            pairs = ([(t["param"], v) for v in (t["start"], t["end"])] if t["kind"] != "trigger" else
                     [(k, v) for k, v in t["set"].items() if k not in schema.AGENT_PARAMS])
            for param, v in pairs:
                sims.with_param(param, v)
        except ValueError as e:
            _fail(f"curriculum.terms.{name}: {e}")
    import torch.multiprocessing as mp  # heavy imports only after the config is known to be good

    from wbc.runlog import CheckpointError, RunDirLocked
    from wbc.train import Interrupted, train

    # joblib's loky start method breaks TorchRL workers (STACK_NOTES); spawn is what TorchRL uses anyway
    mp.set_start_method("spawn", force=True)
    try:
        result = train(plain, run_dir, sims)  # the typed config built and checked above, passed down
    except (CheckpointError, RunDirLocked) as e:  # unusable checkpoint, a failed save (full disk), a locked dir
        _fail(str(e))
    except Interrupted as e:  # SIGTERM / SIGINT: the last whole iteration is checkpointed
        how = f"python -m wbc.run resume={run_dir}" if e.iteration else "the same command, hydra.run.dir included"
        print(f"interrupted ({e}); continue with: {how}", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    except KeyboardInterrupt as e:  # a second signal: the iteration under way is abandoned, the last checkpoint stands
        print(f"interrupted ({e or 'KeyboardInterrupt'}); the last checkpoint stands; continue with: python -m wbc.run "
              f"resume={run_dir}", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    evals = sorted(p.name for p in run_dir.glob("eval-*.json"))
    tols = ",".join(f"{t:g}" for t in plain["evaluation"]["tolerances"])  # the tolerances of the run's own table
    print(f"\nrun written to {run_dir}/: config .hydra/config.yaml, metrics.csv, episodes.csv, train.log, "
          f"checkpoints/latest.pt, plots/{', ' + ', '.join(evals) if evals else ''}\n"
          f"evaluate it:  python -m wbc.evaluate run={run_dir} tolerances=[{tols}] episodes=100\n"
          f"continue it:  python -m wbc.run resume={run_dir} budget.frames=<more>", file=sys.stderr)
    return result


def _route_resume(argv: list[str]) -> list[str]:
    """Send Hydra's own output of a resuming invocation into the resumed run's directory."""
    resume = next((a.split("=", 1)[1] for a in argv if a.startswith("resume=")), None)
    if resume and resume not in ("null", "None", "auto") and not any(a.startswith("hydra.run.dir=") for a in argv):
        argv = argv + [f"hydra.run.dir={resume}", f"hydra.output_subdir=.hydra/resume-{time.strftime('%Y%m%d-%H%M%S')}"]
    return argv


def check_output_dirs(argv: list[str]) -> str | None:
    """One line if Hydra could not create the run (or sweep) directory given on the command line, before Hydra
    tries (its own failure is a traceback). Creating the directory now loses nothing: Hydra would create it."""
    for arg in argv:
        key, _, value = arg.partition("=")
        if key in ("hydra.run.dir", "hydra.sweep.dir") and value and "${" not in value:
            try:
                Path(value).mkdir(parents=True, exist_ok=True)
                probe = Path(value) / f".wbc-write-test-{os.getpid()}"
                probe.touch()
                probe.unlink()
            except OSError as e:
                return f"{key}={value}: cannot write there ({e.strerror or e})"
    return None


if __name__ == "__main__":
    sys.argv = [sys.argv[0]] + _route_resume(sys.argv[1:])
    if (problem := check_output_dirs(sys.argv[1:])) is not None:
        _fail(problem)
    main()
    if FAILED_JOBS:
        print(f"multirun: {len(FAILED_JOBS)} job(s) failed, the others ran:", file=sys.stderr)
        for line in FAILED_JOBS:
            print(f"  {line}", file=sys.stderr)
        sys.exit(2)
