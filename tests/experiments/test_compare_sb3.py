import csv
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))
import compare_sb3  # noqa: E402
import learn_check  # noqa: E402


def _episodes(path: Path, rows: list[tuple[int, int, float]], wall: bool) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "success", "return", "length"] + (["wall_s"] if wall else []))
        for i, (frame, ok, ret) in enumerate(rows):
            w.writerow([frame, ok, ret, 10] + ([float(i + 1)] if wall else []))


def test_windows_and_frames_to_levels(tmp_path):
    # window 100: (0,100] 0 of 2, (100,200] 1 of 2, (200,300] empty, (300,400] 2 of 2
    rows = [(10, 0, -1.0), (90, 0, -3.0), (150, 1, 5.0), (199, 0, 1.0), (310, 1, 7.0), (400, 1, 9.0)]
    curve = compare_sb3.windows([{"frame": f, "success": s, "return": r} for f, s, r in rows], 100, 500)
    assert curve["frames"] == [100, 200, 300, 400]
    assert curve["success_rate"] == [0.0, 0.5, None, 1.0]
    assert curve["return"] == [-2.0, 3.0, None, 8.0]
    assert compare_sb3.frames_to(curve, 0.5) == 200 and compare_sb3.frames_to(curve, 0.9) == 400
    assert compare_sb3.frames_to(curve, 1.1) is None


def test_report_json_has_both_learners_and_medians(tmp_path):
    root = tmp_path / "runs"
    _episodes(root / "sb3-s0" / "episodes.csv", [(50, 0, 0.0), (150, 1, 1.0), (250, 1, 1.0)], wall=True)
    _episodes(root / "wbc-s0" / "episodes.csv", [(50, 1, 1.0), (150, 1, 1.0)], wall=False)
    _episodes(root / "wbc-s1" / "episodes.csv", [(50, 0, 0.0), (150, 0, 0.0)], wall=False)
    out = tmp_path / "cmp"
    payload = compare_sb3.report(root, out, "gap", 300, 100)
    on_disk = json.loads(out.with_suffix(".json").read_text())
    assert on_disk["env"] == "gap" and on_disk["frames_budget"] == 300
    assert [e["seed"] for e in payload["wbc"]] == [0, 1] and payload["wbc"][0]["frames_to_90"] == 100
    assert payload["wbc"][1]["frames_to_90"] is None
    assert payload["sb3"][0]["frames_to_90"] == 200 and payload["sb3"][0]["fps"] == 250 / 3.0
    assert payload["wbc_median_frames_to_90"] is None  # median of (100, never) is never
    assert payload["sb3_median_frames_to_90"] == 200
    assert out.with_suffix(".png").is_file()


def test_learn_check_first_and_last_tenth(tmp_path):
    path = tmp_path / "episodes.csv"
    _episodes(path, [(i, int(i >= 50), 0.0) for i in range(100)], wall=False)
    assert learn_check.success_share(path, 0.1) == (0.0, 1.0, 100)
