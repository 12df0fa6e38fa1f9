"""experiments/crosstab.py: two-feature splits of an evaluation's per-episode rows."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "experiments"))

import crosstab  # noqa: E402


def _eval(path: Path, rows: list[dict]) -> Path:
    path.write_text(json.dumps({"results": {"sampled": {"0.05": {"episode_rows": rows}}}}))
    return path


def test_cells_count_the_episodes_of_both_bins_and_the_margins_add_up(tmp_path):
    # depth 0.55 / 0.75 x length 0.8 / 1.2: success only for shallow goals in long tunnels
    rows = [{"seed": i, "success": d < 0.6 and ln > 1.0, "goal_depth_m": d, "tunnel_length_m": ln}
            for i, (d, ln) in enumerate([(0.55, 0.8), (0.55, 1.2), (0.55, 1.2), (0.75, 0.8), (0.75, 1.2)])]
    text = crosstab.main([str(_eval(tmp_path / "a.json", rows)), "--rows", "goal_depth_m", "--cols",
                          "tunnel_length_m", "--bins", "2", "--out", str(tmp_path / "t.md")])
    lines = [ln for ln in text.splitlines() if ln.startswith("| 0.") or ln.startswith("| all")]
    assert lines[0].split(" | ")[1:] == ["0/1 (0 %)", "2/2 (100 %)", "2/3 (67 %) |"]
    assert lines[1].split(" | ")[1:] == ["0/1 (0 %)", "0/1 (0 %)", "0/2 (0 %) |"]
    assert lines[2].split(" | ")[1:] == ["0/2 (0 %)", "2/3 (67 %)", "2/5 (40 %) |"]
    assert (tmp_path / "t.md").read_text() == text


def test_a_missing_feature_or_rows_is_a_clear_error(tmp_path):
    path = _eval(tmp_path / "a.json", [{"seed": 0, "success": True, "goal_depth_m": 0.6}])
    with pytest.raises(SystemExit, match="record no tunnel_width_m"):
        crosstab.main([str(path), "--rows", "goal_depth_m", "--cols", "tunnel_width_m"])
    (tmp_path / "b.json").write_text(json.dumps({"results": {"sampled": {"0.05": {"episodes": 1}}}}))
    with pytest.raises(SystemExit, match="no episode_rows"):
        crosstab.main([str(tmp_path / "b.json"), "--rows", "goal_depth_m", "--cols", "goal_depth_m"])
    with pytest.raises(SystemExit, match="no results for policy=greedy"):
        crosstab.main([str(path), "--rows", "goal_depth_m", "--cols", "goal_depth_m", "--policy", "greedy"])
