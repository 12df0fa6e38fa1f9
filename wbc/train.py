"""PPO training, readable top to bottom: collect -> GAE -> epochs x minibatches -> ADR -> log -> checkpoint.

`train(cfg, run_dir)` takes the resolved config as a plain dict (Hydra stays in `wbc.run`) and writes into
`run_dir`: metrics.csv, episodes.csv, segments.csv (machine and precision of each stretch of training),
checkpoints/latest.pt (+ every `checkpoint_every` iterations), train.log, wandb/ and
plots/. It resumes from run_dir/checkpoints/latest.pt when `resume` is set.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import logging
import math
import shutil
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
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import EnvCreator
from tqdm import tqdm

from wbc.agent.models import actor_critic_for
from wbc.agent.ppo import learning_rate, make_loss, make_optimizer, pick_precision
from wbc.agent.reward_scaling import RewardScaler
from wbc.curriculum.adr import ToleranceADR, build_curricula
from wbc.curriculum.starts import StartCurriculum
from wbc.demos import record_library
from wbc.envs.batched import make_batched_env, make_worker_env
from wbc.envs.config import WBCEnvCfg
from wbc.envs.wbc_env import TERMINATIONS
from wbc.runlog import (CHECKPOINT_VERSION, CheckpointError, ForeignCheckpointError, MetricsCSV, RunLock,
                        WandbRun, atomic_torch_save, load_checkpoint, machine_record, newest_valid_checkpoint,
                        prune_checkpoints)

log = logging.getLogger("wbc.train")
# one line per PPO iteration: always in train.log; on the console only without the progress bar, which it would break
iter_log = logging.getLogger("wbc.train.iterations")


def env_cfg(cfg: dict, **overrides) -> WBCEnvCfg:
    """The typed config of one training sim from the `env` and `reward` groups (checked once, here; a bad value
    raises a one-line ValueError naming its config key). No simulator is started."""
    return WBCEnvCfg.from_config(cfg["env"], cfg["reward"], tolerance_m=cfg["adr"]["tolerance_start_m"],
                                 **overrides)


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device=cuda but no CUDA device is available")
    return torch.device(name)


def _collector(cfg: dict, policy, frames_per_batch: int, total_frames: int, seed: int,
               sim_cfg: WBCEnvCfg | None = None):
    """The collector over the budget's workers; `sim_cfg`: the sims' config if already built (else from `cfg`)."""
    b = cfg["budget"]
    factory = make_batched_env if b["num_workers"] == 1 else make_worker_env
    make = partial(factory, cfg["env"]["id"], b["sims_per_worker"], sim_cfg or env_cfg(cfg))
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
    if num_workers == 1:
        getattr(collector.env, method)(*args)
    else:
        collector.map_fn(f"env.{method}", list_of_args=[args] * num_workers)


def _push_curricula(collector, num_workers: int, adr, starts, curricula) -> None:
    _push(collector, num_workers, "set_tolerance", adr.tolerance)
    if starts.enabled:
        _push(collector, num_workers, "set_start_fraction", starts.fraction)
    for c in curricula:
        _push(collector, num_workers, "set_param", c.param, c.value)


def _update_curricula(adr, starts, curricula, outcomes, frames: int) -> None:
    """One iteration's decision of every curriculum; a gated one (`after`) acts only once its gate is done. The
    tolerance ADR acts once the start curriculum is done (and its own gate, `adr.after`)."""
    done = {"start": starts.done, "tolerance": adr.done, **{c.name: c.done for c in curricula}}
    for c in curricula:
        if c.after is None or done[c.after]:
            c.update(outcomes, frames)
    if not starts.done:
        starts.update(outcomes)
    elif adr.after is None or done[adr.after]:
        adr.update(outcomes)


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
        super().__init__(f"{signame}: stopped after iteration {iteration} ({frames} frames), checkpoint written")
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


def train(cfg: dict, run_dir: Path) -> dict:
    """Run (or resume) one training run; returns the last iteration's metrics. The run directory is locked for the
    whole run (a second process on it raises RunDirLocked); SIGTERM / SIGINT raise Interrupted after a checkpoint."""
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
                return _train(cfg, run_dir, stop)
        finally:
            if handler is not None:
                wbc_log.removeHandler(handler)
                iter_log.removeHandler(handler)
                handler.close()
            iter_log.propagate = True


def _train(cfg: dict, run_dir: Path, stop: _StopSignals) -> dict:
    # ---------------------------------------------------------------- derived sizes (one place)
    agent, budget = cfg["agent"], cfg["budget"]
    epochs = budget["epochs"] or agent["epochs"]
    minibatches = budget["minibatches"] or agent["minibatches"]
    num_sims = budget["num_workers"] * budget["sims_per_worker"]
    frames_per_batch = num_sims * budget["steps_per_sim"]
    total_frames = budget["frames"]
    minibatch_size = frames_per_batch // minibatches
    device = pick_device(cfg["device"])
    collect_threads = cfg.get("torch_threads", 1)
    learn_threads = budget.get("learner_threads") or collect_threads  # a synchronous update has the machine
    torch.set_num_threads(collect_threads)
    torch.manual_seed(cfg["seed"])

    # ---------------------------------------------------------------- model, loss, optimiser, curriculum
    sim_cfg = env_cfg(cfg)
    probe = make_batched_env(cfg["env"]["id"], 1, sim_cfg)
    sim = probe.sims[0]
    term_names = list(probe.term_names)
    ac = actor_critic_for(sim, agent)
    probe.close()
    actor_critic = ac.module.to(device)
    loss_fn, gae = make_loss(ac, agent)
    optimizer = make_optimizer(loss_fn.parameters(), agent)
    reward_scaler = RewardScaler(agent["gamma"], agent["reward_clip"]) if agent["reward_norm"] == "running" else None
    autocast_dtype = pick_precision(agent["precision"], device)
    learner_precision = (partial(torch.autocast, device.type, dtype=autocast_dtype) if autocast_dtype is not None
                         else contextlib.nullcontext)
    a = cfg["adr"]
    adr = ToleranceADR(a["tolerance_start_m"], a["tolerance_end_m"], a["steps"], a["shrink_at"], a["grow_at"],
                       a["window"], num_sims=num_sims, enabled=a["enabled"], update_every=a["update_every"],
                       after=a.get("after"))
    curricula = build_curricula(cfg.get("curriculum", {}).get("terms", {}), num_sims)
    st = cfg["start"]
    starts = StartCurriculum(st["step"], st["advance_at"], st["retreat_at"], st["window"], num_sims,
                             enabled=st["enabled"])
    library = _start_library(cfg, run_dir) if st["enabled"] else None

    # ---------------------------------------------------------------- resume
    frames, iteration, wandb_id = 0, 0, None
    latest = run_dir / "checkpoints" / "latest.pt"
    state = None
    if cfg.get("resume"):
        source, state = _resume_state(latest, cfg)
        # training stops at the first whole batch at or past budget.frames, so a finished run may hold up to one
        # batch more than the budget; only more than that means the budget was lowered
        if int(state["frames"]) >= total_frames + frames_per_batch:
            raise ValueError(f"resume: {latest} already has {state['frames']} frames > budget.frames={total_frames}")
        adr.load_state_dict(state["adr"])
        if starts.enabled:
            starts.load_state_dict(state["start"])
        for c in curricula:
            if c.name in state.get("curricula", {}):
                c.load_state_dict(state["curricula"][c.name])
            else:
                log.warning("resume: the checkpoint has no state of curriculum %s; it starts at %g", c.name, c.value)
        wandb_id = state.get("wandb_id")
    elif cfg.get("fork"):
        # a new run that starts where another one stands (same env, reward and network), with this run's ADR,
        # budget and the rest of its config: e.g. switch the tolerance ADR on once a fixed-tolerance run has learned
        source = fork_checkpoint(cfg["fork"])
        state = load_checkpoint(source, expect=cfg)
        # the curves start at frame 0, with the source's part (and its machines)
        for name in ("metrics.csv", "episodes.csv", "segments.csv"):
            if (source.parent.parent / name).is_file():
                shutil.copyfile(source.parent.parent / name, run_dir / name)
    if state is None and cfg.get("pretrain", {}).get("enabled"):  # a fresh run: imitate the scripted controller
        _pretrain(cfg, run_dir, ac, reward_scaler)
    if state is not None:  # the learner's state, from this run's checkpoint or the forked one
        actor_critic.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        if reward_scaler is not None and state.get("reward_scaler") is not None:
            reward_scaler.load_state_dict(state["reward_scaler"])
        torch.set_rng_state(state["torch_rng"])
        frames, iteration = int(state["frames"]), int(state["iteration"])
        log.info("%s %s at iteration %d, %d frames", "resumed from" if cfg.get("resume") else "forked from", source,
                 iteration, frames)
    continuing = state is not None
    metrics_csv = MetricsCSV(run_dir / "metrics.csv", resume_iteration=iteration if continuing else None)
    episodes_csv = MetricsCSV(run_dir / "episodes.csv", resume_iteration=frames if continuing else None,
                              key="frame")
    for note in metrics_csv.notes + episodes_csv.notes:  # a torn row or a lost file, repaired: say so
        log.warning("resume: %s", note)
        print(f"warning: resume: {note}", file=sys.stderr)
    # one row per stretch of training (start, each resume or fork): a run continued over several sessions may
    # have run on different machines, at different speeds and learner precisions ("auto" is resolved per machine)
    segment = {"iteration": iteration, "frames": frames,
               "started_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "kind": "resume" if cfg.get("resume") else "fork" if cfg.get("fork") else "start",
               **machine_record(), "device": str(device),
               "precision": "fp32" if autocast_dtype is None else "bf16",  # what agent.precision resolved to
               "collect_threads": collect_threads, "learner_threads": learn_threads}
    previous = _last_segment(run_dir / "segments.csv", before=iteration) if continuing else None
    # rows of earlier stretches that did no iteration (a resume that failed at once) are dropped with the rest
    MetricsCSV(run_dir / "segments.csv", resume_iteration=iteration - 1 if continuing else None).write(segment)
    if previous and previous.get("precision") and previous["precision"] != segment["precision"]:
        log.warning("the learner's precision changes from %s (on %s) to %s (on %s) at iteration %d: "
                    "agent.precision=%s resolves per machine; set it explicitly to keep one", previous["precision"],
                    previous.get("cpu") or "?", segment["precision"], segment["cpu"], iteration, agent["precision"])
    log.info("segment from iteration %d on %s (%d cores, %s), torch %s, code %s, learner %s", iteration,
             segment["cpu"], segment["cores"], segment["isa"], segment["torch"], segment["code"], segment["precision"])
    lg = cfg["logger"]
    wandb_run = None
    if lg["wandb"]:
        tags = [cfg["env"]["name"], cfg["reward"]["name"], f"seed{cfg['seed']}", budget["name"], *lg["tags"]]
        wandb_run = WandbRun(run_dir, cfg["run_name"], cfg, lg["project"], lg["group"], tags, run_id=wandb_id)

    # ---------------------------------------------------------------- collector (policy copy on the CPU)
    # the actor as plain tensor calls (ActorCritic.collector_policy: same outputs and random draws)
    policy = ac.collector_policy if device.type == "cpu" else copy.deepcopy(ac.collector_policy).cpu()
    remaining = total_frames - frames
    if remaining <= 0:
        log.info("nothing left to train: %d of %d frames done", frames, total_frames)
        if wandb_run is not None:
            wandb_run.finish()
        _evaluate_after_training(cfg, run_dir, skip_existing=True)
        return {}
    # A resumed run draws fresh episodes: its sims are re-seeded from the iteration it resumes at. The sims' first
    # reset happens inside the collector, so the start curriculum's fraction goes in with their constructor.
    if library:
        sim_cfg = sim_cfg.replace(start_library=str(library), start_fraction=starts.fraction)
    for c in curricula:  # the first episodes already run under the curricula's values
        sim_cfg = sim_cfg.with_param(c.param, c.value)
    collector = _collector(cfg, policy, frames_per_batch, math.ceil(remaining / frames_per_batch) * frames_per_batch,
                           seed=cfg["seed"] + 1009 * iteration, sim_cfg=sim_cfg)
    stop.install()  # again: building the workers' env in this process (TorchRL's specs) turned them off
    _push_curricula(collector, budget["num_workers"], adr, starts, curricula)
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames_per_batch, device=device),
                          sampler=SamplerWithoutReplacement(), batch_size=minibatch_size)
    # what ClipPPOLoss reads from a minibatch: the buffer holds only these (a missing one fails the loss loudly);
    # carrying the whole batch ("next", episode statistics) made sampling 2.5x slower (1.2 vs 0.46 ms of 512)
    tk = loss_fn.tensor_keys
    loss_keys = [*ac.actor.in_keys, tk.action, tk.sample_log_prob, tk.advantage, tk.value_target, tk.value]
    log.info("training %s: %d frames, %d sims, %d frames per batch, %d epochs x %d minibatches, device %s",
             cfg["run_name"], total_frames, num_sims, frames_per_batch, epochs, minibatches, device)
    bar = tqdm(total=total_frames, initial=frames, unit="frame", disable=not cfg.get("progress", True),
               dynamic_ncols=True)
    row: dict = {}
    t_collect = time.perf_counter()
    other_s = 0.0  # the previous iteration's logging and checkpointing (measured after its row was written)
    try:
        for batch in collector:
            collect_s = time.perf_counter() - t_collect
            t_learn = time.perf_counter()
            torch.set_num_threads(learn_threads)
            iteration += 1
            frames += batch.numel()
            # ------------------------------------------------------ learn
            lr = learning_rate(min(1.0, (frames - batch.numel()) / total_frames), agent)
            for group in optimizer.param_groups:
                group["lr"] = lr
            batch = batch.to(device)
            if reward_scaler is not None:  # the learner's rewards only; episode statistics stay unscaled
                batch["next", "reward"] = reward_scaler(batch["next", "reward"], batch["next", "done"])
            sums: dict[str, float] = {}
            n_updates = 0
            for epoch in range(epochs):
                if epoch == 0 or agent["recompute_gae_each_epoch"]:
                    with torch.no_grad():
                        gae(batch)
                    buffer.empty()
                    buffer.extend(batch.reshape(-1).select(*loss_keys))
                for _ in range(minibatches):
                    with learner_precision():
                        out = loss_fn(buffer.sample())
                    loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    grad_norm = torch.nn.utils.clip_grad_norm_(loss_fn.parameters(), agent["max_grad_norm"])
                    optimizer.step()
                    n_updates += 1
                    for k in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx",
                              "clip_fraction", "explained_variance"):
                        sums[k] = sums.get(k, 0.0) + float(out[k].detach().mean())
                    sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad_norm)
            # the batch was learned from with the statistics it was collected with; the next one sees it too
            ac.obs_norm.update(batch["observation"])
            if policy is not ac.collector_policy:
                TensorDict.from_module(ac.collector_policy).data.to("cpu").to_module(policy)
            collector.update_policy_weights_()
            torch.set_num_threads(collect_threads)
            t_learned = time.perf_counter()
            learn_s = t_learned - t_learn
            # ------------------------------------------------------ curriculum
            episode_stats, outcomes = _episode_metrics(batch.cpu(), term_names)
            tol_used, start_used = adr.tolerance, starts.fraction
            curricula_used = {f"curriculum/{c.name}": c.value for c in curricula}
            _update_curricula(adr, starts, curricula, outcomes, frames)
            _push_curricula(collector, budget["num_workers"], adr, starts, curricula)
            # ------------------------------------------------------ log
            row = {"iteration": iteration, "frames": frames, "adr/tolerance": tol_used,
                   "adr/next_tolerance": adr.tolerance, "adr/success_rate": adr.success_rate, "lr": lr,
                   "start/fraction": start_used, "start/success_rate": starts.success_rate, **curricula_used,
                   **{f"curriculum/{c.name}/success_rate": c.success_rate for c in curricula},
                   "time/fps": batch.numel() / (collect_s + learn_s + other_s),
                   "time/collect_fps": batch.numel() / collect_s,
                   "time/collect_s": collect_s, "time/learn_s": learn_s, "time/other_s": other_s,
                   **{f"loss/{k}" if k.startswith("loss") else f"train/{k}": v / n_updates for k, v in sums.items()},
                   "train/success_rate": None, "train/episode_return": None, "train/episode_length": None,
                   "train/episode_tolerance": None, "train/episodes": 0,
                   **{f"episode/termination/{r}": None for r in TERMINATIONS},
                   **{f"reward/{t}": None for t in term_names}}
            row.update(episode_stats)
            for ep_row in _episode_rows(batch.cpu(), frames - batch.numel()):
                episodes_csv.write(ep_row)
            metrics_csv.write(row)
            if wandb_run is not None:
                wandb_run.log(row, step=iteration)
            # ------------------------------------------------------ checkpoint
            state = {"version": CHECKPOINT_VERSION, "model": actor_critic.state_dict(),
                     "optimizer": optimizer.state_dict(), "adr": adr.state_dict(), "frames": frames,
                     "iteration": iteration, "torch_rng": torch.get_rng_state(), "config": cfg,
                     "wandb_id": wandb_run.id if wandb_run else None,
                     "reward_scaler": reward_scaler.state_dict() if reward_scaler is not None else None,
                     "start": starts.state_dict(), "curricula": {c.name: c.state_dict() for c in curricula}}
            atomic_torch_save(state, run_dir / "checkpoints" / "latest.pt")
            if iteration % cfg["checkpoint_every"] == 0:
                atomic_torch_save(state, run_dir / "checkpoints" / f"iter_{iteration:06d}.pt")
                prune_checkpoints(run_dir / "checkpoints", cfg.get("checkpoint_keep", 0))
            sr = row.get("train/success_rate")
            bar.set_postfix(fps=f"{row['time/fps']:.0f}", tol=f"{tol_used:.3f}",
                            sr="-" if sr is None else f"{sr:.2f}")
            bar.update(batch.numel())
            ret = row.get("train/episode_return")
            iter_log.info("iter %d frames %d tol %.3f success %s return %s fps %.0f", iteration, frames, tol_used,
                          "-" if sr is None else f"{sr:.2f}", "-" if ret is None else f"{ret:.1f}", row["time/fps"])
            if stop.received:
                raise Interrupted(stop.received, iteration, frames)
            if frames >= total_frames:
                break
            t_collect = time.perf_counter()
            other_s = t_collect - t_learned
    finally:
        bar.close()
        collector.shutdown()
        if wandb_run is not None:
            wandb_run.finish()
    from wbc.plots import training_curves

    training_curves(run_dir / "metrics.csv", run_dir / "plots")
    _evaluate_after_training(cfg, run_dir)
    return row


def _last_segment(path: Path, before: int) -> dict | None:
    """The stretch this one continues: the last row of segments.csv that started before iteration `before` (the
    rows the resume keeps; a stretch that did no iteration is not one), or None."""
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["iteration"]) < before]
    return rows[-1] if rows else None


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


def _pretrain(cfg: dict, run_dir: Path, ac, reward_scaler) -> None:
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
