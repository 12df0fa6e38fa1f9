import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments" / "bench"))
import core_contention  # noqa: E402


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2 or shutil.which("taskset") is None,
                    reason="the benchmark pins one copy per core with taskset: needs two cores and util-linux")
def test_it_times_each_workload_alone_and_two_at_once_and_writes_the_ratio(tmp_path, monkeypatch):
    monkeypatch.setattr(core_contention, "WORKLOADS", {"tiny": "x = sum(range(1000))"})
    out = tmp_path / "cc.json"
    monkeypatch.setattr(sys, "argv", ["core_contention.py", "--rounds", "2", "--out", str(out)])
    core_contention.main()
    row = json.loads(out.read_text())["workloads"]["tiny"]
    assert len(row["alone_s"]) == len(row["together_s"]) == 2 and min(row["alone_s"] + row["together_s"]) > 0
    ratios = sorted(t / a for t, a in zip(row["together_s"], row["alone_s"]))
    assert row["together_over_alone"] == pytest.approx(sum(ratios) / 2)  # the median of two rounds
    assert row["two_processes_over_one"] == pytest.approx(2.0 / row["together_over_alone"])


def test_zero_rounds_is_refused_by_name():
    script = Path(core_contention.__file__)
    r = subprocess.run([sys.executable, str(script), "--rounds", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "--rounds must be >= 1 (got 0)" in r.stderr
