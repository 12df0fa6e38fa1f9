"""A run directory cannot be corrupted: one process at a time (a lock naming its holder), SIGTERM / SIGINT stop
after a checkpoint with a distinct exit status, torn or missing CSVs are repaired with a warning at resume, a
train.log that cannot be written does not fail the run, a multirun runs every valid job and names the bad ones."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter

from wbc.run import EXIT_INTERRUPTED
from wbc.runlog import MetricsCSV, RunDirLocked, RunLock

SMOKE = ["protocol=paper", "budget=smoke", "progress=false", "logger=csv", "agent=ppo_fast"]


def wbc_run(run_dir: Path, *overrides, timeout=300, **kw):
    return warm_cli.run([sys.executable, "-m", "wbc.run", *SMOKE, *overrides, f"hydra.run.dir={run_dir}"],
                        capture_output=True, text=True, timeout=timeout, **kw)


def rows(path: Path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_lock_refuses_a_second_process_with_one_line_and_a_dead_holders_lock_is_taken_over(tmp_path):
    d = tmp_path / "run"
    with RunLock(d) as lock:
        assert lock.stale is None and f"pid {os.getpid()}" in (d / ".lock").read_text()
        with pytest.raises(RunDirLocked, match=f"in use by pid {os.getpid()} on host"):
            RunLock(d).__enter__()
        p = wbc_run(d, "budget.frames=512")
        errors = [line for line in p.stderr.splitlines() if line.startswith("error: ")]
        assert p.returncode == 2 and len(errors) == 1 and f"pid {os.getpid()}" in errors[0], p.stderr[-2000:]
        assert "Traceback" not in p.stderr and not (d / "metrics.csv").exists()
    assert (d / ".lock").read_text() == ""  # released
    # a holder killed with SIGKILL leaves its record but not the lock: the next run takes it over
    holder = subprocess.Popen([sys.executable, "-c", f"from wbc.runlog import RunLock; import time\n"
                               f"RunLock({str(d)!r}).__enter__(); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    holder.kill()
    holder.wait()
    with RunLock(d) as lock:
        assert lock.stale is not None and f"pid {holder.pid}" in lock.stale


def test_sigterm_checkpoints_exits_75_and_the_run_resumes(tmp_path):
    d = tmp_path / "run"
    p = warm_cli.popen([sys.executable, "-m", "wbc.run", *SMOKE, "budget.frames=100000",
                       f"hydra.run.dir={d}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and not ((d / "metrics.csv").is_file() and len(rows(d / "metrics.csv")) >= 2):
        time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == EXIT_INTERRUPTED, err[-2000:]
    assert "Traceback" not in err and sum(line.startswith("interrupted (SIGTERM") for line in err.splitlines()) == 1
    import torch

    state = torch.load(d / "checkpoints" / "latest.pt", weights_only=True)
    done = rows(d / "metrics.csv")
    assert int(done[-1]["iteration"]) == state["iteration"]  # the last row is the checkpointed iteration
    r = warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", f"budget.frames={state['frames'] + 1024}"],
                     capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    after = rows(d / "metrics.csv")
    assert [int(x["iteration"]) for x in after] == list(range(1, state["iteration"] + 3))


def test_torn_and_missing_csvs_are_repaired_with_a_warning(tmp_path):
    d = tmp_path / "run"
    assert wbc_run(d, "budget.frames=1024", "env.timeout_s=2.0").returncode == 0  # short episodes: episodes.csv
    with open(d / "metrics.csv", "a") as f:  # a row torn by a kill, and a second header
        f.write("3,1536,0.5\n")
        f.write(",".join(rows(d / "metrics.csv")[0].keys()) + "\n")
    notes = MetricsCSV(d / "metrics.csv", resume_iteration=2).notes
    assert notes == ["metrics.csv: dropped 2 torn or foreign row(s) (wrong number of cells or a iteration that is "
                     "not a number)"]
    assert [int(x["iteration"]) for x in rows(d / "metrics.csv")] == [1, 2]
    (d / "episodes.csv").unlink()
    r = warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", "budget.frames=1536"], capture_output=True,
                     text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "warning: resume: episodes.csv is missing: its rows up to frame 1024 are lost" in r.stderr


def test_unwritable_train_log_warns_once_and_the_run_succeeds(tmp_path):
    d = tmp_path / "run"
    (d / "train.log").mkdir(parents=True)  # cannot be opened as a file
    r = wbc_run(d, "budget.frames=1024")
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stderr.count("train.log") >= 1 and "--- Logging error ---" not in r.stderr
    assert sum("cannot open" in line and "train.log" in line for line in r.stderr.splitlines()) == 1
    assert len(rows(d / "metrics.csv")) == 2


def test_multirun_runs_every_valid_job_and_lists_the_bad_ones(tmp_path):
    r = warm_cli.run([sys.executable, "-m", "wbc.run", "-m", *SMOKE, "budget.frames=512", "seed=-1,0,-2",
                      f"hydra.sweep.dir={tmp_path}"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    lines = r.stderr.splitlines()
    i = lines.index("multirun: 2 job(s) failed, the others ran:")
    assert lines[i + 1].startswith("  job #0 (") and lines[i + 1].endswith("seed=-1): seed=-1 must be >= 0")
    assert lines[i + 2].startswith("  job #2 (") and lines[i + 2].endswith("seed=-2): seed=-2 must be >= 0")
    finished = [p for p in tmp_path.iterdir() if (p / "checkpoints" / "latest.pt").is_file()]
    assert [p.name.endswith("seed=0") for p in finished] == [True]


def test_evaluation_refuses_duplicate_tolerances_and_caps_its_workers(tmp_path, monkeypatch):
    r = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap",
                      "tolerances=[0.05,0.05]", "episodes=2", f"out={tmp_path / 'e.json'}"], capture_output=True,
                     text=True, timeout=120)
    assert r.returncode == 2 and "error: tolerances=[0.05, 0.05]: a tolerance appears twice" in r.stderr
    import wbc.evaluation as ev

    started = []

    class FakePool:
        def __init__(self, n):
            started.append(n)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            pass

        def map(self, fn, jobs):
            return [[] for _ in jobs]

    class Ctx:
        Pool = FakePool

    monkeypatch.setattr(ev.mp, "get_context", lambda method: Ctx)
    ev.rollouts("wbc/Gap-v0", {}, 0.5, [1, 2], "random", None, workers=64)
    assert started == [2]  # one process per job, not 64


@pytest.mark.parametrize("layout", ["one", "two", "prefetch"])
def test_a_resumed_run_equals_the_uninterrupted_one_bit_for_bit(tmp_path, layout):
    """The checkpoint carries the sims' generators and mid-episode states and each worker's torch generator
    (checkpoints/latest.sims.pkl), so stopping at iteration 3 and resuming gives the same metrics (every column but
    the timers) and the same episodes as running 6 iterations at once: in one process, with two workers, or with
    the prefetch worker (whose batch in flight at the checkpoint is collected again)."""
    workers = 2 if layout == "two" else 1
    common = ["env.timeout_s=3.0",  # episodes of 75 steps: several end on each side of the resume
              f"budget.num_workers={workers}", f"budget.sims_per_worker={4 // workers}",
              f"budget.prefetch={layout == 'prefetch'}"]
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    assert wbc_run(whole, "budget.frames=3072", *common).returncode == 0
    assert wbc_run(parts, "budget.frames=1536", *common).returncode == 0
    r = warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={parts}", "budget.frames=3072"],
                     capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "the sims continue their episodes" in (parts / "train.log").read_text()
    for name in ("metrics.csv", "episodes.csv"):
        a, b = rows(whole / name), rows(parts / name)
        assert len(a) == len(b) and len(a) > 0
        for x, y in zip(a, b):
            assert {k: v for k, v in x.items() if not k.startswith("time/")} == \
                   {k: v for k, v in y.items() if not k.startswith("time/")}
    assert len(rows(whole / "episodes.csv")) > 10
