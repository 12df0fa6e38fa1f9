"""What a run writes: metrics.csv (always), wandb offline files (optional), atomic checkpoints."""

from __future__ import annotations

import csv
import gzip
import math
import os
import pickle
import platform
import re
import shutil
import statistics
import subprocess
from pathlib import Path
from typing import Any, Mapping


CHECKPOINT_VERSION = 1
CHECKPOINT_KEYS = ("version", "model", "config", "frames", "iteration")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used, or a save that failed; the message is one line naming the file."""


class ForeignCheckpointError(CheckpointError):
    """A readable checkpoint of another env, reward or network than the run's."""


def atomic_torch_save(obj: Any, path: Path) -> None:
    """Write to a temporary file in the same directory, fsync, then rename: a reader never sees half a file. A
    failed write (a full disk) removes the temporary file and raises a one-line CheckpointError; the previous file
    at `path` is untouched."""
    path.parent.mkdir(parents=True, exist_ok=True)
    import torch  # here, not at the top: the table and figure scripts read run logs without torch's ~3 s import

    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except (OSError, RuntimeError) as e:  # torch.save reports a short write as RuntimeError
        tmp.unlink(missing_ok=True)
        reason = getattr(e, "strerror", None) or str(e).splitlines()[0]
        raise CheckpointError(f"saving {path} failed ({reason}); removed {tmp.name}, the previous "
                              f"{path.name} is unchanged") from None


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


def checkpoint_file(run_dir: Path, name: str) -> Path:
    """A checkpoint named on a command line: an existing `.pt` path as given, else `<run_dir>/checkpoints/<name>`
    (`.pt` added if missing: `latest`, `iter_000400`). The file may not exist; the caller says so."""
    given = Path(name)
    if given.suffix == ".pt" and given.is_file():
        return given
    return Path(run_dir) / "checkpoints" / f"{name.removesuffix('.pt')}.pt"


def load_checkpoint(path: Path, expect: Mapping[str, Any] | None = None, may_differ: tuple[str, ...] = ()) -> dict:
    """The one loader for resume, evaluation and the after-training evaluation. Any unreadable, empty, truncated,
    unsafe (refused by `weights_only`), wrong-version or foreign checkpoint raises a one-line CheckpointError.
    `expect`: the run's config; the checkpoint's env, reward and network must match it, except the `identity` keys
    in `may_differ` (a fork's `FORK_MAY_CHANGE`)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    if path.stat().st_size == 0:
        raise CheckpointError(f"checkpoint {path}: the file is empty")
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        text = str(e)
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", text)
        what = (f"it holds a pickled object ({found.group(1)}), refused by torch.load(weights_only=True)" if found
                else "corrupt: not a torch checkpoint (refused by torch.load(weights_only=True))")
        raise CheckpointError(f"checkpoint {path}: {what}") from None
    except Exception as e:  # truncated zip, random bytes, ...: torch raises several types
        first = re.split(r"(?<=[.:])\s", str(e).strip(), maxsplit=1)[0][:120] if str(e).strip() else ""
        raise CheckpointError(f"checkpoint {path}: unreadable, truncated or corrupt ({type(e).__name__}: {first})"
                              ) from None
    if not isinstance(state, dict) or any(k not in state for k in CHECKPOINT_KEYS):
        missing = [k for k in CHECKPOINT_KEYS if not isinstance(state, dict) or k not in state]
        raise CheckpointError(f"checkpoint {path}: not a wbc training checkpoint (missing {', '.join(missing)})")
    if state["version"] != CHECKPOINT_VERSION:
        raise CheckpointError(f"checkpoint {path}: format version {state['version']!r}, this wbc reads version "
                              f"{CHECKPOINT_VERSION}")
    if expect is not None:
        theirs, ours = identity(state["config"]), identity(expect)
        diff = [k for k in ours if k not in may_differ and theirs.get(k) != ours[k]]
        if diff:
            k = diff[0]
            raise ForeignCheckpointError(f"checkpoint {path}: trained with {k}={theirs.get(k)!r}, but this run has "
                                  f"{k}={ours[k]!r}: a checkpoint from another run?")
    return state


# what a fork may change against its source: the scene generator's ranges (the same env id, so the same observations
# and actions), e.g. fine-tuning a policy of Gap-env-train's one tunnel on randomised tunnels
FORK_MAY_CHANGE = ("env.scene",)


def identity(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """What must agree between a checkpoint and the run that loads it: env, reward and network. The reward's
    `self_collision_floor` may differ (a resume or fork may switch it on): it narrows the joints the same policy
    acts on and changes no observation, action or reward term."""
    from wbc.envs.config import RewardCfg

    agent = cfg.get("agent", {})
    reward = {k: v for k, v in RewardCfg.with_defaults(cfg["reward"]).items() if k != "self_collision_floor"}
    return {"env.id": cfg["env"]["id"], "env.scene": dict(cfg["env"].get("scene", {})),
            "reward": reward, "agent.net": agent.get("net", "paper"),
            "agent.obs_norm": agent.get("obs_norm", "box"), "agent.mlp_hidden": list(agent.get("mlp_hidden", [64, 64]))}


def newest_valid_checkpoint(folder: Path, expect: Mapping[str, Any] | None = None) -> tuple[Path, dict] | None:
    """The newest numbered checkpoint (iter_*.pt) in `folder` that loads, or None."""
    for path in sorted(Path(folder).glob("iter_*.pt"), reverse=True):
        try:
            return path, load_checkpoint(path, expect)
        except CheckpointError:
            continue
    return None


def cpu_model() -> str:
    """The CPU's model name as /proc/cpuinfo gives it ("Intel(R) Xeon(R) Platinum 8488C", "AMD EPYC 7571"), else
    `platform.processor()` or the architecture."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_vector_isa() -> str:
    """The widest vector instructions the CPU reports that matter to the learner's speed: amx_bf16, avx512_bf16,
    avx512f, avx2 or sse (Linux flags; empty elsewhere)."""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return ""
    return next((isa for isa in ("amx_bf16", "avx512_bf16", "avx512f", "avx2") if isa in flags), "sse")


def code_version() -> str:
    """The wbc package's git commit (with "+dirty" for uncommitted changes) when it runs from a checkout, else its
    installed version."""
    src = Path(__file__).resolve().parent
    try:
        # only a checkout that tracks this very file: an installed copy inside some repository's ignored .venv is not
        tracked = subprocess.run(["git", "ls-files", "--error-unmatch", Path(__file__).name], cwd=src,
                                 capture_output=True, text=True, timeout=10)
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=src, capture_output=True, text=True,
                              timeout=10)
        if tracked.returncode == 0 and head.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "."], cwd=src,
                                   capture_output=True, text=True, timeout=10)
            return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wbc")
    except PackageNotFoundError:
        return "unknown"


def machine_record() -> dict[str, Any]:
    """What a figure measured here depends on: host CPU, the cores this process may use, the vector ISA, torch and
    Python versions and the code's version. Written with every training segment (segments.csv) and benchmark."""
    import torch

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu_model(), "cores": cores, "isa": cpu_vector_isa(), "torch": torch.__version__,
            "python": platform.python_version(), "code": code_version()}


def stored_csv(path: Path) -> Path | None:
    """Where a run's CSV lies: `path`, else its gzip copy `path.gz` (a committed result over a few MB is stored
    compressed: `gzip -9 episodes.csv`), else None."""
    path = Path(path)
    if path.is_file():
        return path
    packed = path.with_name(path.name + ".gz")
    return packed if packed.is_file() else None


def open_stored(where: Path, binary: bool = False):
    """Open a file `stored_csv` found for reading, decompressing a `.gz` copy (text mode keeps the CSV's own line
    ends, as `csv` needs)."""
    if where.suffix == ".gz":
        return gzip.open(where, "rb") if binary else gzip.open(where, "rt", newline="")
    return open(where, "rb") if binary else open(where, newline="")


def copy_csv(source: Path, dest: Path) -> bool:
    """Copy a run's CSV (plain or its `.gz` copy, see `stored_csv`) to `dest`, uncompressed, through a temporary
    file; False when there is none."""
    where = stored_csv(source)
    if where is None:
        return False
    tmp = dest.with_name(dest.name + ".tmp")
    with open_stored(where, binary=True) as src, open(tmp, "wb") as out:
        shutil.copyfileobj(src, out)
    os.replace(tmp, dest)
    return True


class MetricsCSV:
    """A CSV written row by row. The header is fixed by the first row; resuming keeps the rows whose `key` column is
    at most the checkpoint's value (later rows belong to work the checkpoint does not hold) and appends after them.

    At a resume the file is checked: rows with too few or too many cells or a key that is not a number (a row torn
    by a kill, a second header) are dropped, and a file that is missing although the run has done work is started
    anew; either way `notes` says what happened (the trainer prints it)."""

    def __init__(self, path: Path, resume_iteration: int | None = None, key: str = "iteration") -> None:
        self.path = path
        self.fields: list[str] | None = None
        self.notes: list[str] = []
        if resume_iteration is not None and not path.exists() and stored_csv(path):
            # a committed run stored compressed: its rows come back as the plain file the resume appends to
            copy_csv(path, path)
            path.with_name(path.name + ".gz").unlink()
        if resume_iteration is not None and not path.exists() and resume_iteration > 0:
            self.notes.append(f"{path.name} is missing: its rows up to {key} {resume_iteration} are lost; the "
                              f"resumed rows start a new file")
        if resume_iteration is not None and path.exists():
            with open(path, newline="") as f:
                reader = csv.DictReader(f)
                self.fields = list(reader.fieldnames or [])
                rows, torn = [], 0
                for r in reader:
                    try:
                        whole = None not in r and None not in r.values()
                        k = int(float(r[key])) if whole else None
                    except (TypeError, ValueError):
                        k = None
                    if k is None:
                        torn += 1
                    elif k <= resume_iteration:
                        rows.append(r)
            if torn:
                self.notes.append(f"{path.name}: dropped {torn} torn or foreign row(s) (wrong number of cells or a "
                                  f"{key} that is not a number)")
            self._rewrite(rows)
        elif path.exists():
            path.unlink()

    def write(self, row: Mapping[str, Any]) -> None:
        new = self.fields is None
        if new:
            self.fields = list(row)
        elif extra := [k for k in row if k not in self.fields]:
            self._widen(extra)
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: _fmt(row.get(k)) for k in self.fields})
            f.flush()
            os.fsync(f.fileno())

    def _widen(self, keys: list[str]) -> None:
        """A row with columns the file lacks (a fork or resume whose config logs more, e.g. a new curriculum term):
        the file is rewritten once with them appended to the header, empty in the earlier rows (via a temporary
        file and a rename, so a kill leaves the old file or the new one, never a mix)."""
        self.fields = [*self.fields, *keys]
        with open(self.path, newline="") as f:
            rows = list(csv.DictReader(f))
        self._rewrite(rows)

    def _rewrite(self, rows: list[dict]) -> None:
        """The file as `rows` under the current header, written to a temporary file and renamed over it."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields)
            w.writeheader()
            w.writerows(rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)


def _fmt(v: Any) -> Any:
    """A CSV cell: empty for None / NaN; a float with 9 significant digits, which gives back every float32 (the
    losses and statistics) exactly and a timer of under 100 s to 0.1 us or better, at about 2/3 of the size of
    Python's 17 digits."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return format(v, ".9g")
    return v


ITERATION_TIME_COLUMNS = ("time/collect_s", "time/learn_s", "time/other_s")


def iteration_seconds(row: Mapping[str, Any]) -> float:
    """Wall seconds of one metrics.csv row: collecting, learning and the previous iteration's logging and
    checkpointing (`time/other_s`, absent from runs written before it existed; empty cells count 0). Raises
    KeyError / ValueError for a row without collect and learn times."""
    secs = float(row["time/collect_s"]) + float(row["time/learn_s"])
    other = row.get("time/other_s")
    return secs + (float(other) if other not in (None, "") else 0.0)


PAUSE_FACTOR = 10.0


def training_seconds(seconds: list[float], factor: float = PAUSE_FACTOR) -> list[float]:
    """Each iteration's seconds of a stretch with the time it spent stopped rather than training taken out
    (SIGSTOP for a benchmark, a suspended machine): an iteration counts at most `factor` times the stretch's median
    iteration. Pass one stretch on one machine at a time (`segments.csv`): a slower machine's iterations are not
    pauses. An iteration's real variation (checkpointing, a busy neighbour) stays within a few times the median, so
    10x caps only pauses; a pause shorter than ~9 iterations' time goes unnoticed."""
    if not seconds:
        return []
    cap = factor * statistics.median(seconds)
    return [min(s, cap) for s in seconds]


def paused_seconds(seconds: list[float], factor: float = PAUSE_FACTOR) -> float:
    """Time a stretch of iterations spent stopped rather than training: the sum of each iteration's excess over
    what `training_seconds` counts of it."""
    return sum(s - t for s, t in zip(seconds, training_seconds(seconds, factor)))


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


class RunDirLocked(RuntimeError):
    """Another live process holds the run directory's lock."""


class RunLock:
    """An exclusive lock on a run directory (`<run_dir>/.lock`, `fcntl.flock`) for as long as a training writes it.

    A second process on the same directory is refused with one line naming the holder's pid, host and start time
    (read from the lock file). The kernel drops the lock when its holder exits, however it exits, so a lock file
    left by a killed run is stale by construction: the next run takes it over (and says so). flock works across
    processes of one host and on most cluster file systems (NFSv4, Lustre and GPFS with their lock support)."""

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self._fd: int | None = None
        self.stale: str | None = None  # the previous holder's record when a dead run's lock file was taken over

    def __enter__(self) -> "RunLock":
        import fcntl
        import socket
        from datetime import datetime, timezone

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "an unknown process"
            os.close(fd)
            raise RunDirLocked(f"{self.path.parent} is in use by {holder} (its .lock is held); wait for it to "
                               f"finish or stop it") from None
        previous = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        self.stale = previous or None
        record = (f"pid {os.getpid()} on host {socket.gethostname()} since "
                  f"{datetime.now(timezone.utc).isoformat(timespec='seconds')}")
        os.ftruncate(fd, 0)
        os.pwrite(fd, record.encode(), 0)
        os.fsync(fd)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        import fcntl

        if self._fd is not None:
            os.ftruncate(self._fd, 0)  # an empty lock file: nobody holds it
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def load_sim_state(run_dir: Path, iteration: int) -> dict | None:
    """The sims' state saved with checkpoint `iteration` (checkpoints/latest.sims.pkl), or None if there is none
    for that iteration (a run from before exact resume, several workers, or a fallback to an older checkpoint)."""
    path = Path(run_dir) / "checkpoints" / "latest.sims.pkl"
    if not path.is_file():
        return None
    try:
        with open(path, "rb") as f:  # written by this package's trainer into its own run directory
            data = pickle.load(f)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
        return None
    return data["sims"] if data.get("iteration") == iteration else None


def last_segment(path: Path, before: int) -> dict | None:
    """The stretch a resumed run continues: the last row of segments.csv that started before iteration `before`
    (the rows the resume keeps; a stretch that did no iteration is not one), or None."""
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["iteration"]) < before]
    return rows[-1] if rows else None


class RunLog:
    """What a training writes into its run directory besides Hydra's files: metrics.csv (one row per iteration),
    episodes.csv (one row per finished episode), segments.csv (one row per stretch of training: start, resume,
    fork, with the machine), wandb's offline run and the checkpoints (latest.pt every iteration, iter_*.pt every
    `checkpoint_every`, pruned to `checkpoint_keep`)."""

    def __init__(self, cfg: Mapping[str, Any], run_dir: Path, iteration: int, frames: int, continuing: bool,
                 segment: Mapping[str, Any], wandb_id: str | None, log, warn) -> None:
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.metrics = MetricsCSV(self.run_dir / "metrics.csv", resume_iteration=iteration if continuing else None)
        self.episodes = MetricsCSV(self.run_dir / "episodes.csv", resume_iteration=frames if continuing else None,
                                   key="frame")
        for note in self.metrics.notes + self.episodes.notes:  # a torn row or a lost file, repaired: say so
            warn(f"resume: {note}")
        previous = last_segment(self.run_dir / "segments.csv", before=iteration) if continuing else None
        # rows of earlier stretches that did no iteration (a resume that failed at once) are dropped with the rest
        MetricsCSV(self.run_dir / "segments.csv", resume_iteration=iteration - 1 if continuing else None).write(
            segment)
        if previous and previous.get("precision") and previous["precision"] != segment["precision"]:
            warn(f"the learner's precision changes from {previous['precision']} (on {previous.get('cpu') or '?'}) "
                 f"to {segment['precision']} (on {segment['cpu']}) at iteration {iteration}: agent.precision="
                 f"{cfg['agent']['precision']} resolves per machine; set it explicitly to keep one", echo=False)
        log.info("segment from iteration %d on %s (%d cores, %s), torch %s, code %s, learner %s", iteration,
                 segment["cpu"], segment["cores"], segment["isa"], segment["torch"], segment["code"],
                 segment["precision"])
        lg = cfg["logger"]
        self.wandb = None
        if lg["wandb"]:
            tags = [cfg["env"]["name"], cfg["reward"]["name"], f"seed{cfg['seed']}", cfg["budget"]["name"],
                    *lg["tags"]]
            self.wandb = WandbRun(self.run_dir, cfg["run_name"], cfg, lg["project"], lg["group"], tags,
                                  run_id=wandb_id)

    @property
    def wandb_id(self) -> str | None:
        return self.wandb.id if self.wandb is not None else None

    def write(self, row: Mapping[str, Any], episodes: list[Mapping[str, Any]]) -> None:
        for ep in episodes:
            self.episodes.write(ep)
        self.metrics.write(row)
        if self.wandb is not None:
            self.wandb.log(dict(row), step=row["iteration"])

    def checkpoint(self, state: Mapping[str, Any], sims: Mapping[str, Any] | None = None) -> None:
        """latest.pt (and iter_*.pt on the cadence); `sims`: the sims' state for an exact resume, written first to
        latest.sims.pkl with the iteration it belongs to (a resume uses it only when the two agree)."""
        folder = self.run_dir / "checkpoints"
        if sims is not None:
            tmp = folder / "latest.sims.pkl.tmp"
            with open(tmp, "wb") as f:
                pickle.dump({"iteration": state["iteration"], "sims": sims}, f, protocol=pickle.HIGHEST_PROTOCOL)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, folder / "latest.sims.pkl")
        atomic_torch_save(dict(state), folder / "latest.pt")
        if state["iteration"] % self.cfg["checkpoint_every"] == 0:
            atomic_torch_save(dict(state), folder / f"iter_{state['iteration']:06d}.pt")
            prune_checkpoints(folder, self.cfg.get("checkpoint_keep", 0))

    def finish(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()
            self.wandb = None
