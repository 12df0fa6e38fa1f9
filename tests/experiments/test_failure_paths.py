import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))
import failure_paths  # noqa: E402


class _EEAtBase:
    """Kinematics stand-in: the end effector sits 1 m ahead of the base in x."""

    @staticmethod
    def ee_poses(pose, q):
        out = np.array(pose, dtype=float)
        out[:, 0] += 1.0
        return out


def _episode(xs, success=False, termination="timeout", seed=0):
    states = np.zeros((len(xs), 5))
    states[:, 0] = xs
    return SimpleNamespace(states=states, scene=SimpleNamespace(goal=(10.0, 0.0, 0.5, 0.0)), success=success,
                           termination=termination, seed=seed, time_s=0.16 * (len(xs) - 1), collided=())


@pytest.mark.parametrize("xs, success, expected", [
    ([5.0, 7.0, 9.0], True, "success"),
    ([5.0, 8.97, 8.5], False, "left the goal"),  # inside 0.07 m at the second decision, then away
    ([5.0, 8.8, 8.85], False, "near the goal"),  # 0.15 m at best: never inside, within 0.3 m
    ([5.0, 6.0] + [6.1] * 200, False, "stalled"),  # far, and the base moved 0.1 m over its last 20 s
    ([5.0 + 0.01 * i for i in range(300)], False, "on the way"),  # far, still moving
])
def test_each_unsuccessful_episode_gets_one_class(xs, success, expected):
    r = failure_paths.episode_record(_episode(xs, success), _EEAtBase(), tol=0.07, decision_s=0.16, tail_s=20.0,
                                     stall_m=0.25, near_m=0.3)
    assert r["class"] == expected
    assert r["start_dist_m"] == pytest.approx(abs(10.0 - xs[0] - 1.0))
    assert r["final_dist_m"] == pytest.approx(abs(10.0 - xs[-1] - 1.0))
    assert r["min_dist_m"] == pytest.approx(min(abs(10.0 - x - 1.0) for x in xs))


def test_entries_and_the_tail_are_counted_from_the_states():
    xs = [8.0, 8.98, 8.5, 8.99, 9.0, 8.0] + [8.0] * 130  # inside twice; then 130 decisions (20.8 s) standing
    r = failure_paths.episode_record(_episode(xs), _EEAtBase(), 0.07, 0.16, 20.0, 0.25, 0.3)
    assert r["tolerance_entries"] == 2 and r["min_at_s"] == pytest.approx(4 * 0.16)
    assert r["base_moved_last_20s_m"] == 0.0 and r["base_path_m"] == pytest.approx(0.98 + 0.48 + 0.49 + 0.01 + 1.0)


def test_summary_groups_the_failures_by_ending():
    rows = [{"class": "success", "termination": "success", "final_dist_m": 0.0, "min_dist_m": 0.0},
            {"class": "near the goal", "termination": "timeout", "final_dist_m": 0.1, "min_dist_m": 0.08},
            {"class": "stalled", "termination": "timeout", "final_dist_m": 3.0, "min_dist_m": 2.0},
            {"class": "on the way", "termination": "collision", "final_dist_m": 1.0, "min_dist_m": 0.9}]
    s = failure_paths.summary(rows)
    assert s["episodes"] == 4 and s["successes"] == 1 and s["unsuccessful"] == 3
    assert s["timeout"]["classes"] == {"near the goal": 1, "stalled": 1}
    assert s["timeout"]["median_final_dist_m"] == pytest.approx(1.55) and s["collision"]["episodes"] == 1


def test_scene_overrides_read_values_as_yaml():
    assert failure_paths.scene_overrides(["goal_depth_m=[0.55,0.62]", "tunnel_length_m=[1.0, 1.0]"]) == {
        "goal_depth_m": [0.55, 0.62], "tunnel_length_m": [1.0, 1.0]}
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        failure_paths.scene_overrides(["goal_depth_m"])
