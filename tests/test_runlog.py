"""The machine record a run and a benchmark write beside their figures (wbc.runlog.machine_record)."""

import importlib.util
import re
import shutil
import subprocess
from importlib.metadata import version
from pathlib import Path

import pytest
import torch

import wbc.runlog
from wbc.runlog import code_version, machine_record

REPO = Path(wbc.runlog.__file__).resolve().parents[1]


def test_machine_record_fields():
    rec = machine_record()
    assert rec["cpu"] and rec["cores"] >= 1 and rec["torch"] == torch.__version__
    assert rec["isa"] in ("amx_bf16", "avx512_bf16", "avx512f", "avx2", "sse", "")
    assert re.fullmatch(r"3\.\d+\.\d+", rec["python"])


def test_code_version_is_the_checkouts_commit_or_the_installed_version():
    v = code_version()
    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=REPO, capture_output=True, text=True)
    tracked = subprocess.run(["git", "ls-files", "--error-unmatch", "wbc/runlog.py"], cwd=REPO, capture_output=True)
    if head.returncode == 0 and tracked.returncode == 0:
        assert re.fullmatch(re.escape(head.stdout.strip()) + r"(\+dirty)?", v)
    else:
        assert v == version("wbc")


def test_a_copy_in_an_untracked_folder_of_a_repository_does_not_claim_its_commit(tmp_path):
    """An installed copy inside a repository (a .venv in the checkout) is not that repository's code."""
    if subprocess.run(["git", "init", "-q", str(tmp_path)], capture_output=True).returncode != 0:
        pytest.skip("no git here: code_version falls back to the installed version (the test above)")
    subprocess.run(["git", "-C", str(tmp_path), "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-q",
                    "--allow-empty", "-m", "x"], check=True, capture_output=True)
    (tmp_path / "site").mkdir()
    shutil.copy(wbc.runlog.__file__, tmp_path / "site" / "runlog.py")
    spec = importlib.util.spec_from_file_location("runlog_copy", tmp_path / "site" / "runlog.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.code_version() == version("wbc")


def test_paused_seconds_counts_only_the_excess_over_ten_median_iterations():
    from wbc.runlog import paused_seconds

    assert paused_seconds([]) == 0.0
    assert paused_seconds([1.0, 1.2, 0.9, 3.0, 9.5]) == 0.0  # slow iterations, not pauses
    assert paused_seconds([1.0, 1.0, 1.0, 30.0, 12.0]) == pytest.approx(20.0 + 2.0)
    assert paused_seconds([1.0, 1.0, 1.0, 30.0], factor=20) == pytest.approx(10.0)


def test_training_seconds_caps_each_iteration_and_with_the_pauses_gives_back_the_total():
    from wbc.runlog import paused_seconds, training_seconds

    assert training_seconds([]) == []
    assert training_seconds([1.0, 1.2, 0.9, 3.0, 9.5]) == [1.0, 1.2, 0.9, 3.0, 9.5]
    secs = [1.0, 1.0, 1.0, 30.0, 12.0]
    assert training_seconds(secs) == [1.0, 1.0, 1.0, 10.0, 10.0]
    assert sum(training_seconds(secs)) + paused_seconds(secs) == pytest.approx(sum(secs))


def test_metrics_csv_writes_floats_that_give_back_every_float32(tmp_path):
    """9 significant digits: a float32 loss reads back as the same float32, a timer to 9 digits, ints and empties
    as they were; resuming keeps the rows up to the checkpoint's iteration."""
    import csv

    import numpy as np

    from wbc.runlog import MetricsCSV

    loss = float(np.float32(0.15514603))  # as a float32 statistic reaches the CSV
    out = MetricsCSV(tmp_path / "metrics.csv")
    out.write({"iteration": 1, "frames": 2048, "loss": loss, "time": 2.5864458970027044, "kl": float("nan"),
               "note": None})
    out.write({"iteration": 2, "frames": 4096, "loss": -loss, "time": 1 / 3, "kl": 0.0, "note": None})
    text = (tmp_path / "metrics.csv").read_text().splitlines()
    assert text == ["iteration,frames,loss,time,kl,note", "1,2048,0.155146033,2.5864459,,",
                    "2,4096,-0.155146033,0.333333333,0,"]
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert np.float32(float(rows[0]["loss"])) == np.float32(loss)  # the float32 it was, bit for bit
    MetricsCSV(tmp_path / "metrics.csv", resume_iteration=1)
    assert (tmp_path / "metrics.csv").read_text().splitlines() == text[:2]


def test_metrics_csv_keeps_the_columns_a_continued_run_adds(tmp_path):
    """A fork or resume whose config logs more columns than the file it continues (a new curriculum term's value)
    widens the header once; the earlier rows get empty cells, nothing already written changes."""
    import csv

    from wbc.runlog import MetricsCSV

    path = tmp_path / "metrics.csv"
    out = MetricsCSV(path)
    for i in (1, 2):
        out.write({"iteration": i, "frames": 2048 * i, "adr/tolerance": 0.5})
    cont = MetricsCSV(path, resume_iteration=2)  # as a fork continues the source's copied curves
    cont.write({"iteration": 3, "frames": 6144, "adr/tolerance": 0.05, "curriculum/width_lo": 0.34125})
    cont.write({"iteration": 4, "frames": 8192, "adr/tolerance": 0.05, "curriculum/width_lo": 0.3325})
    rows = list(csv.DictReader(open(path)))
    assert list(rows[0]) == ["iteration", "frames", "adr/tolerance", "curriculum/width_lo"]
    assert [r["curriculum/width_lo"] for r in rows] == ["", "", "0.34125", "0.3325"]
    assert [r["frames"] for r in rows] == ["2048", "4096", "6144", "8192"]
    assert not path.with_name("metrics.csv.tmp").exists()


def test_checkpoint_file_takes_a_path_or_a_name_in_the_run(tmp_path):
    from wbc.runlog import checkpoint_file

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    outside = tmp_path / "elsewhere.pt"
    outside.write_bytes(b"")
    assert checkpoint_file(run, str(outside)) == outside  # an existing .pt file, as given
    assert checkpoint_file(run, "latest") == run / "checkpoints" / "latest.pt"
    assert checkpoint_file(run, "iter_000400.pt") == run / "checkpoints" / "iter_000400.pt"
    # a missing absolute path stays itself, so the caller's "does not exist" names what was asked for
    assert checkpoint_file(run, str(tmp_path / "missing.pt")) == tmp_path / "missing.pt"
    assert not checkpoint_file(run, "missing").is_file()
