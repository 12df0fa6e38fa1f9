"""PPO training, readable top to bottom: collect -> GAE -> epochs x minibatches -> ADR -> log -> checkpoint.

`train(cfg, run_dir)` takes the resolved config as a plain dict (Hydra stays in `wbc.run`) and writes into
`run_dir`: metrics.csv, episodes.csv, segments.csv (machine and precision of each stretch of training),
checkpoints/latest.pt (+ every `checkpoint_every` iterations), train.log, wandb/ and
plots/. It resumes from run_dir/checkpoints/latest.pt when `resume` is set.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import sys
import threading
import time
from datetime import datetime, timezone
from functools import partial
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import EnvCreator
from tqdm import tqdm

from wbc.agent.learner import PPOLearner, Sizes
from wbc.curriculum.curricula import Curricula
from wbc.demos import record_library
from wbc.envs.batched import make_batched_env, make_worker_env
from wbc.envs.config import WBCEnvCfg, env_cfg
from wbc.envs.prefetch import PrefetchCollector
from wbc.envs.wbc_env import TERMINATIONS
from wbc.runlog import (CHECKPOINT_VERSION, FORK_MAY_CHANGE, CheckpointError, ForeignCheckpointError, RunLock, RunLog,
                        copy_csv, identity, load_checkpoint, load_sim_state, machine_record, newest_valid_checkpoint)

log = logging.getLogger("wbc.train")
# one line per PPO iteration: always in train.log; on the console only without the progress bar, which it would break
iter_log = logging.getLogger("wbc.train.iterations")


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device=cuda but no CUDA device is available")
    return torch.device(name)


def _collector(cfg: dict, policy, frames_per_batch: int, total_frames: int, seed: int,
               sim_cfg: WBCEnvCfg | None = None, tag=None):
    """The collector over the budget's workers; `sim_cfg`: the sims' config if already built (else from `cfg`).
    `budget.prefetch`: the one batched env in a worker process that collects the next batch during the update
    (wbc.envs.prefetch; it stops with the trainer's budget, so `total_frames` does not apply; `tag` labels each
    job, wbc.envs.prefetch.PrefetchCollector)."""
    b = cfg["budget"]
    factory = make_batched_env if b["num_workers"] == 1 else make_worker_env
    make = partial(factory, cfg["env"]["id"], b["sims_per_worker"], sim_cfg or env_cfg(cfg))
    if b.get("prefetch"):
        return PrefetchCollector(make, policy, frames_per_batch, seed, threads=cfg.get("torch_threads", 1), tag=tag)
    # device="cpu": the policy, the sims and the batches all live there (a CUDA learner copies its weights into the
    # CPU policy); told so, TorchRL skips a device cast of the step's tensordict (+3-5 % collector frames/s, paired)
    common = dict(frames_per_batch=frames_per_batch, total_frames=total_frames, split_trajs=False,
                  auto_register_policy_transforms=False, device="cpu")
    if b["num_workers"] == 1:
        collector = Collector(make(), policy, **common)
    else:
        collector = Collector([EnvCreator(make)] * b["num_workers"], policy, num_collectors=b["num_workers"],
                              sync=True, **common)
    collector.set_seed(seed)  # sims reset with seed + i from here on...
    collector.reset()  # ...starting now: the collector's first reset happened before it knew the seed
    return collector


def _push(collector, num_workers: int, method: str, *args) -> None:
    """Call `method(*args)` on every sim in every worker before the next batch is collected (the ADR tolerance,
    the start curriculum's fraction, a curriculum's parameter)."""
    if isinstance(collector, PrefetchCollector):
        collector.env_call(method, *args)
    elif num_workers == 1:
        getattr(collector.env, method)(*args)
    else:
        collector.map_fn(f"env.{method}", list_of_args=[args] * num_workers)


def _episode_rows(batch: TensorDict, frames_before: int) -> list[dict]:
    """One row per finished episode: the global frame it ended at (frames_before + its index in the batch's time
    order), return, length, success, termination and tolerance; for Fig. 6 (return against termination step)."""
    batch = batch.reshape(-1, batch.shape[-1])
    done = batch["next", "done"].squeeze(-1)
    n_sims = done.shape[0]
    out = []
    for sim, t in torch.nonzero(done).tolist():
        ep = batch["next", "episode"][sim, t]
        out.append({"frame": frames_before + t * n_sims + sim + 1, "sim": sim, "return": float(ep["return"]),
                    "length": int(ep["length"]), "success": int(ep["success"]),
                    "termination": TERMINATIONS[int(ep["termination"])], "tolerance": float(ep["tolerance"])})
    return sorted(out, key=lambda r: r["frame"])


def _episode_metrics(batch: TensorDict, term_names: list[str]) -> tuple[dict, list[tuple[int, bool]]]:
    """Statistics of the episodes that ended in this batch, and (sim index, success) for the ADR.

    The batch is [sims, T] from one worker or [workers, sims, T] from several; rows of the flattened [-1, T] view
    are the global sim indices."""
    batch = batch.reshape(-1, batch.shape[-1])
    done = batch["next", "done"].squeeze(-1)
    n = int(done.sum())
    out: dict[str, float] = {"train/episodes": n}
    if n == 0:
        return out, []
    ep = batch["next", "episode"][done]
    sims = torch.nonzero(done)[:, 0].tolist()
    success = ep["success"].squeeze(-1)
    term = ep["termination"].squeeze(-1)
    out["train/success_rate"] = float(success.float().mean())
    out["train/episode_return"] = float(ep["return"].mean())
    out["train/episode_length"] = float(ep["length"].float().mean())
    out["train/episode_tolerance"] = float(ep["tolerance"].mean())
    for i, reason in enumerate(TERMINATIONS):
        out[f"episode/termination/{reason}"] = float((term == i).float().mean())
    for i, name in enumerate(term_names):
        out[f"reward/{name}"] = float(ep["terms"][:, i].mean())
    return out, list(zip(sims, success.tolist()))


class Interrupted(Exception):
    """Training stopped by SIGTERM or SIGINT after the last whole iteration was checkpointed (wbc.run exits with
    EXIT_INTERRUPTED; `resume=` continues it)."""

    def __init__(self, signame: str, iteration: int, frames: int) -> None:
        super().__init__(f"{signame}: stopped after iteration {iteration} ({frames} frames), checkpoint written"
                         if iteration else f"{signame}: stopped before the first iteration (no checkpoint yet; the "
                         f"recorded demonstrations are kept and reused by the same command)")
        self.signame, self.iteration, self.frames = signame, iteration, frames


class _StopSignals:
    """SIGTERM / SIGINT while training: the first one lets the current iteration finish and checkpoint, then stops;
    a second one abandons the iteration at once (the previous iteration's checkpoint stays the latest)."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        self.received: str | None = None
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        name = signal.Signals(signum).name
        if self.received is not None:
            raise KeyboardInterrupt(f"second {name}: iteration abandoned")
        self.received = name
        print(f"\n{name} received: finishing this iteration and its checkpoint (again to abandon it)",
              file=sys.stderr)

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                old = signal.signal(s, self._handle)
                self._old.setdefault(s, old)

    def __enter__(self) -> "_StopSignals":
        self.install()
        return self

    def __exit__(self, *exc) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)


class _QuietFileHandler(logging.FileHandler):
    """train.log's handler: a write that fails (disk full, file removed, no permission) says so once on stderr and
    turns the handler off, instead of one traceback per record and a changed exit code."""

    def handleError(self, record) -> None:
        if not getattr(self, "_failed", False):
            self._failed = True
            err = sys.exc_info()[1]
            print(f"warning: cannot write {self.baseFilename} ({err}); train.log stops here, training goes on",
                  file=sys.stderr)
        with contextlib.suppress(Exception):
            self.close()
        self.setLevel(logging.CRITICAL + 1)


def _log_handler(run_dir: Path) -> logging.Handler | None:
    try:
        handler = _QuietFileHandler(run_dir / "train.log")
    except OSError as e:
        print(f"warning: cannot open {run_dir / 'train.log'} ({e.strerror or e}); training without it",
              file=sys.stderr)
        return None
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    return handler


def train(cfg: dict, run_dir: Path, sim_cfg: WBCEnvCfg | None = None) -> dict:
    """Run (or resume) one training run; returns the last iteration's metrics. `sim_cfg`: the sims' typed config as
    the caller built and checked it from `cfg` (wbc.run does; built here if not given). The run directory is locked
    for the whole run (a second process on it raises RunDirLocked); SIGTERM / SIGINT raise Interrupted after a
    checkpoint."""
    run_dir = Path(run_dir)
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    with RunLock(run_dir) as lock:
        handler = _log_handler(run_dir)
        wbc_log = logging.getLogger("wbc")
        wbc_log.setLevel(logging.INFO)
        bar = cfg.get("progress", True)
        if handler is not None:
            wbc_log.addHandler(handler)
            if bar:
                iter_log.addHandler(handler)
        iter_log.propagate = not bar
        try:
            if lock.stale:
                log.warning("%s was left locked by a run that is gone (%s); taking it over", run_dir, lock.stale)
            with _StopSignals() as stop:
                return _train(cfg, run_dir, stop, sim_cfg or env_cfg(cfg))
        finally:
            if handler is not None:
                wbc_log.removeHandler(handler)
                iter_log.removeHandler(handler)
                handler.close()
            iter_log.propagate = True


def _train(cfg: dict, run_dir: Path, stop: _StopSignals, sim_cfg: WBCEnvCfg) -> dict:
    sizes = Sizes.of(cfg)
    device = pick_device(cfg["device"])
    collect_threads = cfg.get("torch_threads", 1)
    learn_threads = cfg["budget"].get("learner_threads") or collect_threads  # a synchronous update has the machine
    torch.set_num_threads(collect_threads)
    torch.manual_seed(cfg["seed"])
    probe = make_batched_env(cfg["env"]["id"], 1, sim_cfg)
    term_names = list(probe.term_names)
    learner = PPOLearner(cfg["agent"], probe.sims[0], sizes, device)
    probe.close()
    curricula = Curricula(cfg, sizes.num_sims)
    library = _start_library(cfg, run_dir) if curricula.starts.enabled else None
    frames, iteration, state = _restore(cfg, run_dir, learner, curricula, sizes, stop)
    learner.set_agent_values(curricula.agent_values())  # a resumed run's fired stages stay in force
    segment = {"iteration": iteration, "frames": frames,
               "started_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "kind": "resume" if cfg.get("resume") else "fork" if cfg.get("fork") else "start",
               **machine_record(), "device": str(device), "precision": learner.precision_name,
               "collect_threads": collect_threads, "learner_threads": learn_threads}
    runlog = RunLog(cfg, run_dir, iteration, frames, state is not None, segment,
                    state.get("wandb_id") if state is not None and cfg.get("resume") else None, log, _warn)
    if frames >= sizes.total_frames:
        log.info("nothing left to train: %d of %d frames done", frames, sizes.total_frames)
        runlog.finish()
        _evaluate_after_training(cfg, run_dir, skip_existing=True)
        return {}
    # A resumed run draws fresh episodes: its sims are re-seeded from the iteration it resumes at. The sims' first
    # reset happens inside the collector, so the curricula's values go in with their constructor.
    if library:
        sim_cfg = sim_cfg.replace(start_library=str(library), start_fraction=curricula.starts.fraction)
    # endless (-1): the loop stops at the budget itself, so that the collector's sims are still open when the last
    # iteration's checkpoint records their state (TorchRL closes them on yielding its last batch)
    collector = _collector(cfg, learner.policy, sizes.frames_per_batch, -1,
                           seed=cfg["seed"] + 1009 * iteration, sim_cfg=curricula.sim_cfg(sim_cfg), tag=curricula.row)
    stop.install()  # again: building the workers' env in this process (TorchRL's specs) turned them off
    push = partial(_push, collector, cfg["budget"]["num_workers"])
    curricula.push(push)
    prefetch, one_process = isinstance(collector, PrefetchCollector), cfg["budget"]["num_workers"] == 1
    if state is not None and cfg.get("resume"):
        exact = _continue_episodes(collector, run_dir, state, cfg["budget"]["num_workers"])
        if not exact and learner.reward_scaler is not None:
            learner.reward_scaler._ret = None  # fresh episodes: fresh discounted returns
    log.info("training %s: %d frames, %d sims, %d frames per batch, %d epochs x %d minibatches, device %s",
             cfg["run_name"], sizes.total_frames, sizes.num_sims, sizes.frames_per_batch, sizes.epochs,
             sizes.minibatches, device)
    bar = tqdm(total=sizes.total_frames, initial=frames, unit="frame", disable=not cfg.get("progress", True),
               dynamic_ncols=True)
    row: dict = {}
    t_collect = time.perf_counter()
    other_s = 0.0  # the previous iteration's logging and checkpointing (measured after its row was written)
    try:
        for batch in collector:
            # ---------------------------------------------------------- learn
            collect_s = time.perf_counter() - t_collect
            t_learn = time.perf_counter()
            torch.set_num_threads(learn_threads)
            iteration += 1
            frames += batch.numel()
            lr, entropy_coef = learner.lr_at(frames - batch.numel()), learner.agent["entropy_coef"]
            batch = batch.to(device)
            losses = learner.update(batch, lr)
            collector.update_policy_weights_()
            torch.set_num_threads(collect_threads)
            t_learned = time.perf_counter()
            learn_s = t_learned - t_learn
            # ---------------------------------------------------------- curricula
            episode_stats, outcomes = _episode_metrics(batch.cpu(), term_names)
            used = collector.batch_tag if prefetch else curricula.row()  # the values it was collected under
            curricula.update(outcomes, frames)
            curricula.push(push)
            learner.set_agent_values(curricula.agent_values())  # a stage that fired applies from the next batch
            # ---------------------------------------------------------- log, checkpoint
            row = {"iteration": iteration, "frames": frames, **used, **curricula.row_after(), "lr": lr,
                   "entropy_coef": entropy_coef,
                   **_timings(batch.numel(), collect_s, learn_s, other_s, collector.rollout_s if prefetch else None),
                   **losses,
                   **_empty_episode_stats(term_names), **episode_stats}
            runlog.write(row, _episode_rows(batch.cpu(), frames - batch.numel()))
            runlog.checkpoint({"version": CHECKPOINT_VERSION, **learner.state_dict(), **curricula.state_dict(),
                               "frames": frames, "iteration": iteration, "torch_rng": torch.get_rng_state(),
                               "config": cfg, "wandb_id": runlog.wandb_id},
                              sims=_sims_state(collector, one_process))
            _report(bar, row, batch.numel())
            if stop.received:
                raise Interrupted(stop.received, iteration, frames)
            if frames >= sizes.total_frames:
                break
            t_collect = time.perf_counter()
            other_s = t_collect - t_learned
    finally:
        bar.close()
        collector.shutdown()
        runlog.finish()
    from wbc.plots import training_curves

    training_curves(run_dir / "metrics.csv", run_dir / "plots")
    _evaluate_after_training(cfg, run_dir)
    return row


def _timings(frames: int, collect_s: float, learn_s: float, other_s: float, rollout_s: float | None) -> dict:
    """An iteration's `time/` columns of metrics.csv; `rollout_s`: the prefetch worker's own seconds for the batch's
    rollout (prefetch runs only; their `time/collect_s` is the trainer's wait for it)."""
    row = {"time/fps": frames / (collect_s + learn_s + other_s), "time/collect_fps": frames / collect_s,
           "time/collect_s": collect_s, "time/learn_s": learn_s, "time/other_s": other_s}
    return row if rollout_s is None else {**row, "time/rollout_s": rollout_s}


def _sims_state(collector, one_process: bool) -> dict:
    """The sims' state for an exact resume: this process's batch, or every worker's batch and torch generator (the
    workers are idle between batches: a synchronous collector sends them "continue" at the next iteration), or the
    prefetch worker's at the start of the job it is collecting, with that job."""
    if isinstance(collector, PrefetchCollector):
        return {"prefetch": {**collector.sims_state, "in_flight": collector.in_flight}}
    if one_process:
        return {"one": collector.env.sim_state()}
    return {"workers": collector.map_fn("env.sim_state"), "worker_rng": collector.map_fn("env.torch_rng_state")}


def _continue_episodes(collector, run_dir: Path, state: dict, num_workers: int) -> bool:
    """Exact resume: the sims continue the episodes they were in at the checkpoint, with their generators, and the
    torch generators (this process's; each worker's, which samples its actions) are where the checkpoint left
    them, so the run goes on as if never stopped."""
    sims = load_sim_state(run_dir, int(state["iteration"]))
    prefetch = isinstance(collector, PrefetchCollector)
    layout = "prefetch" if prefetch else "one" if num_workers == 1 else "workers"
    if sims is None or layout not in sims or (layout == "workers" and len(sims["workers"]) != num_workers):
        log.info("resume: no sim state for iteration %d and this layout; every sim starts a fresh episode",
                 int(state["iteration"]))
        return False
    if prefetch:  # the job in flight at the checkpoint is collected again, from the same sims
        collector.load_sims_state(sims["prefetch"])
        collector.resend(sims["prefetch"]["in_flight"])
    elif layout == "one":
        obs = collector.env.load_sim_state(sims["one"])
        collector._carrier.set("observation", torch.from_numpy(obs))  # the observation the next action is chosen on
    else:
        obs = collector.map_fn("env.load_sim_state", [(w,) for w in sims["workers"]])
        collector.map_fn("_carrier.set", [("observation", torch.from_numpy(o)) for o in obs])
        collector.map_fn("env.set_torch_rng_state", [(r,) for r in sims["worker_rng"]])
    torch.set_rng_state(state["torch_rng"])  # building the collector re-seeded it
    log.info("resume: the sims continue their episodes (exact resume)")
    return True


def _warn(msg: str, echo: bool = True) -> None:
    log.warning(msg)
    if echo:
        print(f"warning: {msg}", file=sys.stderr)


def _empty_episode_stats(term_names: list[str]) -> dict:
    """The episode columns of an iteration in which no episode ended (so every row has every column)."""
    return {"train/success_rate": None, "train/episode_return": None, "train/episode_length": None,
            "train/episode_tolerance": None, "train/episodes": 0,
            **{f"episode/termination/{r}": None for r in TERMINATIONS}, **{f"reward/{t}": None for t in term_names}}


def _report(bar, row: dict, n: int) -> None:
    """The progress bar and the iteration's log line."""
    sr, ret = row.get("train/success_rate"), row.get("train/episode_return")
    bar.set_postfix(fps=f"{row['time/fps']:.0f}", tol=f"{row['adr/tolerance']:.3f}",
                    sr="-" if sr is None else f"{sr:.2f}")
    bar.update(n)
    iter_log.info("iter %d frames %d tol %.3f success %s return %s fps %.0f", row["iteration"], row["frames"],
                  row["adr/tolerance"], "-" if sr is None else f"{sr:.2f}", "-" if ret is None else f"{ret:.1f}",
                  row["time/fps"])


def _restore(cfg: dict, run_dir: Path, learner: PPOLearner, curricula: Curricula, sizes: Sizes,
             stop: _StopSignals) -> tuple[int, int, dict | None]:
    """(frames, iteration, state): a resume continues this run's checkpoint (learner, curricula, RNG); a fork
    starts from another run's learner with this run's curricula and copies its CSVs; a fresh run may pretrain."""
    latest = run_dir / "checkpoints" / "latest.pt"
    state = None
    if cfg.get("resume"):
        source, state = _resume_state(latest, cfg)
        # training stops at the first whole batch at or past budget.frames, so a finished run may hold up to one
        # batch more than the budget; only more than that means the budget was lowered
        if int(state["frames"]) >= sizes.total_frames + sizes.frames_per_batch:
            raise ValueError(f"resume: {latest} already has {state['frames']} frames > budget.frames="
                             f"{sizes.total_frames}")
        curricula.load_state_dict(state)
    elif cfg.get("fork"):
        # a new run that starts where another one stands (same env, reward and network), with this run's ADR,
        # budget and the rest of its config: e.g. switch the tolerance ADR on once a fixed-tolerance run has learned
        source = fork_checkpoint(cfg["fork"])
        state = load_checkpoint(source, expect=cfg, may_differ=FORK_MAY_CHANGE)
        theirs = identity(state["config"])["env.scene"]
        if theirs != identity(cfg)["env.scene"]:
            log.info("fork: the source trained with env.scene=%s, this run has env.scene=%s", theirs,
                     identity(cfg)["env.scene"])
        # the curves start at frame 0, with the source's part (and its machines)
        for name in ("metrics.csv", "episodes.csv", "segments.csv"):
            copy_csv(source.parent.parent / name, run_dir / name)
    elif cfg.get("pretrain", {}).get("enabled"):  # a fresh run: imitate the scripted controller
        _pretrain(cfg, run_dir, learner.ac, learner.reward_scaler, stop)
    if state is None:
        return 0, 0, None
    learner.load_state_dict(state)
    torch.set_rng_state(state["torch_rng"])
    frames, iteration = int(state["frames"]), int(state["iteration"])
    log.info("%s %s at iteration %d, %d frames", "resumed from" if cfg.get("resume") else "forked from", source,
             iteration, frames)
    return frames, iteration, state


def _start_library(cfg: dict, run_dir: Path) -> Path:
    """run_dir/start_library.pkl: the scripted controller's solved episodes (recorded once per run)."""
    from wbc.evaluation import eval_env_cfg

    path = run_dir / "start_library.pkl"
    if not path.is_file():
        st = cfg["start"]
        t = time.perf_counter()
        lib = record_library(cfg["env"]["id"], eval_env_cfg(cfg["env"], cfg["reward"]), st["episodes"],
                             st["seed"], st["tolerance_m"], cfg["evaluation"]["workers"])
        lib.save(path)
        log.info("start library: %d solved scripted episodes of %d in %.0f s -> %s", len(lib.states),
                 st["episodes"], time.perf_counter() - t, path)
    return path


def _pretrain(cfg: dict, run_dir: Path, ac, reward_scaler, stop: _StopSignals) -> None:
    """pretrain=scripted: record the scripted demonstrations once (run_dir/demos.npz) and fit `ac` to them."""
    import json

    from wbc.evaluation import eval_env_cfg
    from wbc.demos import Demos, fit_statistics, pretrain, record_dagger, record_demos

    p = cfg["pretrain"]
    tol = p["tolerance_m"] or cfg["adr"]["tolerance_start_m"]
    sims, workers = eval_env_cfg(cfg["env"], cfg["reward"]), cfg["evaluation"]["workers"]
    fit = partial(pretrain, gamma=cfg["agent"]["gamma"], reward_scaler=reward_scaler, epochs=p["epochs"],
                  minibatch=p["minibatch"], lr=p["lr"], seed=cfg["seed"])
    rounds = []
    demos = None
    for r in range(p["dagger_rounds"] + 1):  # round 0: the controller's own episodes; then DAgger's
        if stop.received:  # the rounds recorded so far stay on disk: a rerun of the run fits them again
            raise Interrupted(stop.received, 0, 0)
        path = run_dir / ("demos.npz" if r == 0 else f"dagger_{r}.npz")
        if not path.is_file():  # recorded once per run; a restarted pretraining reads them back
            t = time.perf_counter()
            if r == 0:
                new = record_demos(cfg["env"]["id"], sims, p["episodes"], p["seed"], tol, workers)
            else:
                policy = run_dir / "checkpoints" / "pretrain.pt"
                torch.save({"config": cfg, "model": ac.module.state_dict()}, policy)
                new = record_dagger(cfg["env"]["id"], sims, str(policy), p["dagger_episodes"],
                                    p["seed"] + 10_000 * r, tol, workers, p["dagger_expert_prob"])
            new.save(path)
            log.info("pretrain round %d: %d episodes (%d solved), %d steps at %g m in %.0f s -> %s", r,
                     new.episodes, int(new.success.sum()), len(new.obs), tol, time.perf_counter() - t, path)
        new = Demos.load(path)
        fit_statistics(ac, new, reward_scaler)
        demos = new if demos is None else demos + new
        stats = fit(ac, demos)
        # the round's own episodes (from round 1 on, driven by the policy of the round before) and the fit
        rounds.append({"round": r, "round_episodes": new.episodes, "round_solved": int(new.success.sum()),
                       "round_steps": len(new.obs), **stats})
        log.info("pretrain round %d: fitted %d steps of %d episodes in %.0f s: nll %.3f -> %.3f, accuracy %.3f", r,
                 stats["steps"], stats["episodes"], stats["seconds"], stats["first"]["nll"], stats["last"]["nll"],
                 stats["last"]["accuracy"])
    (run_dir / "pretrain.json").write_text(json.dumps({"tolerance_m": tol, "rounds": rounds}, indent=1))


def fork_checkpoint(fork: str) -> Path:
    """The checkpoint a `fork=` value names: a run directory (its checkpoints/latest.pt) or a .pt file."""
    path = Path(fork)
    return path / "checkpoints" / "latest.pt" if path.is_dir() else path


def _resume_state(latest: Path, cfg: dict) -> tuple[Path, dict]:
    """(file, state) of latest.pt, or where it cannot be used (torn, truncated), of the newest valid iter_*.pt, with
    a warning naming both; a checkpoint of another env, reward or network is an error, not a fallback."""
    try:
        return latest, load_checkpoint(latest, expect=cfg)
    except ForeignCheckpointError:
        raise
    except CheckpointError as e:
        found = newest_valid_checkpoint(latest.parent, expect=cfg)
        if found is None:
            raise CheckpointError(f"{e}; no valid iter_*.pt to fall back to") from None
        log.warning("resume: %s; falling back to %s (iteration %d)", e, found[0], int(found[1]["iteration"]))
        print(f"warning: {e}; resuming from {found[0]} instead", file=sys.stderr)
        return found


def _evaluate_after_training(cfg: dict, run_dir: Path, skip_existing: bool = False) -> None:
    """eval-<env>.json for each env in `evaluation.envs` (the training env keeps its own overrides)."""
    from wbc.confio import load_option
    from wbc.evaluation import checkpoint_meta, write_eval

    ev = cfg.get("evaluation", {})
    latest = run_dir / "checkpoints" / "latest.pt"
    names = [n for n in ev.get("envs", []) if not (skip_existing and (run_dir / f"eval-{n}.json").is_file())]
    if not names:
        return
    meta = checkpoint_meta(load_checkpoint(latest), run_dir, latest)
    for name in names:
        env_cfg = cfg["env"] if name == cfg["env"]["name"] else load_option("env", name)
        log.info("evaluating %s on %s at %s", latest, name, ev["tolerances"])
        payload = write_eval(run_dir / f"eval-{name}.json", policy="learned", env_cfg=env_cfg,
                             reward_cfg=cfg["reward"], tolerances=list(ev["tolerances"]),
                             episodes=cfg["budget"]["eval_episodes"], seed=ev["seed"], workers=ev["workers"],
                             checkpoint=str(latest), meta=meta)
        for mode, per_tol in payload["results"].items():
            log.info("eval %s %s: %s", name, mode, {t: s["success_rate"] for t, s in per_tol.items()})
