import sys

import pytest

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter


@pytest.mark.slow
def test_two_job_sweep_through_submitit_local(tmp_path):
    sweep = tmp_path / "sweep"
    p = warm_cli.run([sys.executable, "-m", "wbc.run", "-m", "hydra/launcher=submitit_local", "reward=baseline,clamp",
                      "budget=smoke", "budget.frames=512", "logger=csv", "progress=false",
                      f"hydra.sweep.dir={sweep}", "hydra.sweep.subdir=${reward.name}",
                      "hydra.launcher.timeout_min=20"], capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    for reward in ("baseline", "clamp"):
        assert (sweep / reward / "metrics.csv").is_file()
        assert (sweep / reward / "checkpoints" / "latest.pt").is_file()
    assert list(sweep.glob(".submitit/*"))
