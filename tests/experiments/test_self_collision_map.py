import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))
import self_collision_map  # noqa: E402


def test_the_map_marks_the_folded_arm_over_the_rack_and_not_the_stretched_arm():
    res = self_collision_map.collision_map(cells=9)
    q1, q4, hit = np.array(res["q1"]), np.array(res["q4"]), np.array(res["self_collision"], dtype=bool)
    assert hit.shape == (9, 9) and res["fraction"] == hit.mean()
    assert q1[0] == res["joint_lower_rad"][0] and q4[-1] == res["joint_upper_rad"][1]  # the grid spans the limits
    assert not hit[:, -1].any()  # q4 at its upper limit (the arm nearly straight): never on the base
    assert hit.any() and res["cells_per_part"].get("base", 0) > 0  # folded back, it touches the base
