import numpy as np
import pytest

from wbc.sim import scenes
from wbc.sim.scenes import CorridorParams, GapParams


def test_corridor_layout_rules():
    p = CorridorParams()
    for seed in range(20):
        s = scenes.corridor(np.random.default_rng(seed), p)
        x0, length, y0, width = s.grid_bounds
        assert 14.0 <= length <= 17.0 and 2.35 <= width <= 3.2
        # goal on the top layer of one of the bookcases at x = 4.0 or 12.0, offset +0.5325 m (SPEC §5.1)
        gx, gy, gz, _ = s.goal
        assert any(gx == pytest.approx(b + 1.47 / 2 + 0.5325) for b in (4.0, 12.0))
        assert 0.295 <= gy <= 0.385 and gz == pytest.approx(0.037 + 3 * 0.355)
        lo, hi = s.spawn.x
        assert s.spawn.y == (width / 2, width / 2) and lo >= 0 and hi <= length and hi - lo <= 16.0
        # every obstacle leaves the clearance to the opposite wall and to opposite obstacles nearby
        obst = [b for b in s.boxes if b.kind == "obstacle"]
        side0 = [b for b in obst if b.lo[1] == 0.0] + [b for b in s.boxes if b.kind == "bookcase"]
        side1 = [b for b in obst if b.hi[1] == pytest.approx(width)]
        for a in side0:
            assert width - a.hi[1] >= p.min_clearance_m - 1e-9
            for b in side1:
                if a.lo[0] < b.hi[0] + p.min_clearance_m and b.lo[0] < a.hi[0] + p.min_clearance_m:
                    assert b.lo[1] - a.hi[1] >= p.min_clearance_m - 1e-9
        # none within 0.3 m of the bookcases on their side
        for b in (o for o in obst if o.lo[1] == 0.0):
            for x_bc in (4.0, 12.0):
                assert b.hi[0] <= x_bc - 0.3 or b.lo[0] >= x_bc + 1.47 + 0.3


def test_corridor_same_seed_same_layout_different_seed_different():
    p = CorridorParams()
    a = scenes.corridor(np.random.default_rng(1), p)
    assert a == scenes.corridor(np.random.default_rng(1), p)
    assert a.boxes != scenes.corridor(np.random.default_rng(2), p).boxes


def test_gap_train_geometry_matches_spec():
    for seed in range(10):
        s = scenes.gap(np.random.default_rng(seed), GapParams())
        a, b, back = [x for x in s.boxes if x.kind == "block"]
        assert (a.lo[0], a.lo[1], a.hi[0], a.hi[1]) == pytest.approx((4.25, 0.05, 5.05, 1.05))
        assert (b.lo[0], b.lo[1], b.hi[0], b.hi[1]) == pytest.approx((5.40, 0.05, 6.20, 1.05))
        assert (back.lo[0], back.lo[1], back.hi[0], back.hi[1]) == pytest.approx((4.5, -0.2, 6.5, 0.0))
        assert b.lo[0] - a.hi[0] == pytest.approx(0.35)
        assert s.goal[0] == pytest.approx(5.2675) and 0.295 <= s.goal[1] <= 0.385
        assert s.spawn.x == pytest.approx((4.99, 5.01)) and s.spawn.y == pytest.approx((2.99, 3.01))
        assert s.grid_bounds == (3.0, 7.5, -0.5, 4.0)


def test_gap_test_ranges():
    p = GapParams(**scenes.GAP_TEST)
    widths = []
    for seed in range(50):
        s = scenes.gap(np.random.default_rng(seed), p)
        a, b = [x for x in s.boxes if x.kind == "block"][:2]
        w, length = b.lo[0] - a.hi[0], a.hi[1] - a.lo[1]
        widths.append(w)
        assert 0.30 <= w <= 0.45 and 0.8 <= length <= 1.2
        depth = a.hi[1] - s.goal[1]
        assert 0.55 <= depth <= 0.76
        assert abs(s.goal[0] - (a.hi[0] + b.lo[0]) / 2) <= 0.05 + 1e-9
    assert np.ptp(widths) > 0.1


@pytest.mark.parametrize("cls,kw,name", [
    (CorridorParams, {"width_m": (3.0, 2.5)}, "width_m"),
    (CorridorParams, {"shelf_depth_m": (1.0, 0.5)}, "shelf_depth_m"),
    (CorridorParams, {"length_m": (10.0, 12.0)}, "length_m"),
    (GapParams, {"tunnel_width_m": (0.2, 0.3)}, "tunnel_width_m"),
    (GapParams, {"tunnel_length_m": (1.2, 0.8)}, "tunnel_length_m"),
    (GapParams, {"goal_depth_m": (0.9, 1.0)}, "goal_depth_m"),
    (GapParams, {"goal_lateral_m": (0.2, 0.3)}, "goal_lateral_m"),
])
def test_impossible_requests_are_clear_errors(cls, kw, name):
    with pytest.raises(ValueError, match=name) as e:
        cls(**kw)
    assert "\n" not in str(e.value)


def _insertion_exists(width, q1_step=0.02, x_step=0.01):
    """Is there a collision-free pose with the arm 0.6 m deep in a tunnel of this width, base at the mouth?"""
    from wbc.sim.robot import Robot, RobotParams
    from wbc.sim.scenes import Box
    from wbc.sim.world import World

    world = World()
    robot = Robot(world, RobotParams())
    world.set_boxes((Box((-width / 2 - 0.8, 0, 0), (-width / 2, 1.0, 3), "block"),
                     Box((width / 2, 0, 0), (width / 2 + 0.8, 1.0, 3), "block")))
    try:
        for q4 in (-0.0848, -0.12, -0.16):
            for q1 in np.arange(-0.3, 0.3, q1_step):
                for bx in np.arange(-0.3, 0.3, x_step):
                    robot.reset(bx, 1.0 + 0.469 + 0.01, -np.pi / 2, q1, q4)
                    if not robot.collisions():
                        return True
        return False
    finally:
        world.close()


def test_min_tunnel_width_is_what_the_arm_needs():
    assert _insertion_exists(scenes.MIN_TUNNEL_WIDTH_M, 0.01, 0.005)
    assert not _insertion_exists(0.20)


def test_gap_mixture_keeps_a_share_of_train_layouts():
    """train_layout_prob: that share of layouts is Gap-env-train's (tunnel 0.35 x 1.0 m, goal 0.665-0.755 m deep,
    0.0425 m off the centre line), the rest drawn from the ranges; at 0 the draws are the ranges' own, number for
    number (no extra random number), and a value outside [0, 1] is refused by name."""
    import dataclasses

    ranges = GapParams(**scenes.GAP_TEST)
    mix = dataclasses.replace(ranges, train_layout_prob=0.5)
    feats = [dict(scenes.gap(np.random.default_rng(seed), mix).features) for seed in range(200)]
    train = [f for f in feats if abs(f["tunnel_width_m"] - 0.35) < 1e-12 and abs(f["tunnel_length_m"] - 1.0) < 1e-12]
    assert 70 <= len(train) <= 130
    assert all(0.665 - 1e-9 <= f["goal_depth_m"] <= 0.755 + 1e-9 and abs(f["goal_lateral_m"] - 0.0425) < 1e-9
               for f in train)
    others = [f for f in feats if f not in train]
    assert min(f["goal_depth_m"] for f in others) < 0.6 and min(f["tunnel_width_m"] for f in others) < 0.33
    for seed in range(5):
        a = scenes.gap(np.random.default_rng(seed), ranges)
        b = scenes.gap(np.random.default_rng(seed), dataclasses.replace(ranges, train_layout_prob=0.0))
        assert a == b
    with pytest.raises(ValueError, match="train_layout_prob"):
        GapParams(train_layout_prob=1.5)
