import json
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments" / "bench"))
import prefetch_lag  # noqa: E402


def _run(d: Path, seed: int, prefetch: bool, successes: list[int], proximal: str | None = None) -> None:
    (d / ".hydra").mkdir(parents=True)
    agent = {} if proximal is None else {"proximal_policy": proximal}  # runs from before the key existed: none
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"seed": seed, "budget": {"prefetch": prefetch},
                                                              "agent": agent}))
    (d / "metrics.csv").write_text("iteration,frames,time/fps,time/collect_s,time/learn_s,time/other_s\n"
                                   "1,1000,100,4,5,1\n2,2000,200,2,2,1\n3,3000,300,2,2,\n")
    (d / "episodes.csv").write_text("frame,success\n" + "".join(f"{100 * (i + 1)},{s}\n"
                                                               for i, s in enumerate(successes)))


def test_runs_mode_reports_finished_runs_without_training(tmp_path, monkeypatch):
    _run(tmp_path / "pre", 0, True, [0, 0, 1, 1, 1, 1])
    _run(tmp_path / "sync", 0, False, [0, 1, 1, 1, 1, 1])
    _run(tmp_path / "prox", 0, True, [0, 1, 1, 1, 1, 1], proximal="update_start")
    monkeypatch.setattr(prefetch_lag, "run_one", lambda *a: pytest.fail("--runs must not train"))
    out = tmp_path / "lag.json"
    monkeypatch.setattr(sys, "argv", ["prefetch_lag.py", "--runs", str(tmp_path / "prox"), str(tmp_path / "pre"),
                                      str(tmp_path / "sync"), "--window", "2", "--levels", "0.5", "1.0",
                                      "--out", str(out)])
    prefetch_lag.main()
    runs = json.loads(out.read_text())["runs"]
    assert [r["mode"] for r in runs] == ["sync", "prefetch", "prefetch_proximal"]  # by seed, then this order
    assert [r["prefetch"] for r in runs] == [False, True, True]
    sync, pre, _ = runs
    assert sync["to"] == {"0.5": 200, "1": 300} and pre["to"] == {"0.5": 300, "1": 400}
    assert sync["wall_s"] == 10 + 5 + 4 and sync["frames"] == 3000 and sync["train_fps"] == 250
    with pytest.raises(SystemExit, match="not a run directory"):
        prefetch_lag.existing_run(tmp_path / "nowhere")
