import json
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))
import summarize_runs  # noqa: E402

COLS = ["iteration", "frames", "adr/tolerance", "time/collect_s", "time/learn_s", "train/episodes",
        "train/episode_return", "episode/termination/success", "episode/termination/collision",
        "episode/termination/joint_limit", "episode/termination/timeout", "reward/path_progress", "train/entropy"]


def _run(tmp: Path, rows: list[list]) -> Path:
    d = tmp / "r"
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(["reward=clamp", "hydra.run.dir=x"]))
    (d / "metrics.csv").write_text("\n".join([",".join(COLS)] + [",".join(map(str, r)) for r in rows]) + "\n")
    return d


def test_summary_weights_by_episodes_and_counts_successes(tmp_path):
    # 10 iterations; the last (the "last 10 %") has 4 episodes: 1 success, 3 collisions
    rows = [[i, 100 * i, 0.5, 1.0, 2.0, 0, "", "", "", "", "", "", 7.0] for i in range(1, 10)]
    rows[3][5:12] = [2, -10.0, 0.0, 0.0, 0.0, 1.0, 5.0]          # 2 timeouts
    rows.append([10, 1000, 0.482, 1.0, 2.0, 4, 20.0, 0.25, 0.75, 0.0, 0.0, 30.0, 6.5])
    d = _run(tmp_path, rows)
    s = summarize_runs.summarize(d)
    assert s["frames"] == 1000 and s["iterations"] == 10 and s["train_wall_s"] == pytest.approx(30.0)
    assert s["episodes"] == 6 and s["successes"] == 1 and s["min_tolerance_m"] == pytest.approx(0.482)
    assert s["last10pct"]["share_collision"] == pytest.approx(0.75)
    assert s["last10pct"]["episode_return"] == pytest.approx(20.0)
    # the only 20-iteration window: (2 x 5 + 4 x 30) / 6
    assert s["best_path_progress_20it"] == pytest.approx(130 / 6)
    assert s["final_entropy"] == pytest.approx(6.5)
    md = summarize_runs.to_markdown([s])
    assert "| r | `reward=clamp` | 1,000 |" in md and "1 / 6" in md


def test_cli_writes_json_and_names_a_run_without_metrics(tmp_path, capsys):
    d = _run(tmp_path, [[1, 100, 0.5, 1.0, 1.0, 1, -5.0, 0.0, 1.0, 0.0, 0.0, 2.0, 8.0]])
    out = tmp_path / "s.json"
    assert summarize_runs.main([str(d), "--json", str(out), "--plot", str(tmp_path / "p.png")]) == 0
    assert json.loads(out.read_text())[0]["episodes"] == 1
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert summarize_runs.curves(d) == {"frames": [100.0], "path_progress": [2.0], "collision": [1.0],
                                        "success": [0.0]}
    with pytest.raises(SystemExit, match="no metrics.csv in .*nowhere"):
        summarize_runs.main([str(tmp_path / "nowhere")])
