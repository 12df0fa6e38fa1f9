import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments" / "bench"))
import ab_train  # noqa: E402


def _run(d: Path, loss: str, fps: list[int], success: str = "1") -> Path:
    d.mkdir(parents=True)
    (d / "metrics.csv").write_text("iteration,frames,loss/loss_objective,time/fps,time/learn_s\n" + "".join(
        f"{i + 1},{2048 * (i + 1)},{loss},{f},{f / 1000}\n" for i, f in enumerate(fps)))
    (d / "episodes.csv").write_text(f"frame,success,return\n1500,{success},3.5\n")
    return d


def test_same_training_ignores_the_timings_and_sees_any_other_difference(tmp_path):
    a = ab_train.learned(_run(tmp_path / "a", "0.125", [900, 1000, 1100]))
    assert a == ab_train.learned(_run(tmp_path / "b", "0.125", [300, 2000, 50]))  # other speed, same learning
    assert a != ab_train.learned(_run(tmp_path / "c", "0.126", [900, 1000, 1100]))  # a loss differs
    assert a != ab_train.learned(_run(tmp_path / "d", "0.125", [900, 1000, 1100], success="0"))  # an episode


def test_the_speed_figure_skips_the_warm_up_iterations_and_a_too_short_run_is_refused(tmp_path, monkeypatch):
    done = type("Done", (), {"returncode": 0, "stderr": ""})()
    monkeypatch.setattr(ab_train.subprocess, "run", lambda *a, **k: done)
    long_run = _run(tmp_path / "long", "0.1", [50, 60, 1000, 1200, 1100])
    assert ab_train.train(tmp_path, long_run, 10240, "sync") == 1100  # median of the last three
    short = _run(tmp_path / "short", "0.1", [50, 60])
    with pytest.raises(SystemExit, match="too few iterations"):
        ab_train.train(tmp_path, short, 4096, "prefetch")
