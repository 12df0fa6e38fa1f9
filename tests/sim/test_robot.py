import math

import numpy as np
import pytest

from wbc.sim.robot import EE_LINK, Robot, RobotParams
from wbc.sim.world import World


@pytest.fixture
def robot():
    world = World()
    yield Robot(world, RobotParams())
    world.close()


def make_robot(**kw):
    world = World()
    return world, Robot(world, RobotParams(**kw))


def test_planar_fk_matches_pybullet(robot, rng):
    c = robot.world.client
    for _ in range(20):
        x, y, yaw = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        q1, q4 = rng.uniform(-2.8, 2.8), rng.uniform(-2.7, -0.07)
        robot.reset(x, y, yaw, q1, q4)
        state = c.getLinkState(robot.arm_body, EE_LINK, computeForwardKinematics=True)
        approach = np.array(c.getMatrixFromQuaternion(state[5])).reshape(3, 3)[:, 2]
        ee = robot.ee_pose()
        np.testing.assert_allclose(ee[:2], state[4][:2], atol=1e-6)
        assert abs((ee[2] - math.atan2(approach[1], approach[0]) + math.pi) % (2 * math.pi) - math.pi) < 1e-6
        assert state[4][2] == pytest.approx(1.224, abs=1e-3)  # SPEC §1: EE plane 0.421 m above the mount


def test_reach_matches_spec(robot):
    # SPEC §1: horizontal EE distance from the joint-1 axis 0.917 m (q4 = -0.0698), 0.674 (-2.0), 0.453 (-2.7)
    for q4, reach in ((-0.0698, 0.917), (-2.0, 0.674), (-2.7, 0.453)):
        robot.reset(0.0, 0.0, 0.0, 0.0, q4)
        assert np.linalg.norm(robot.ee_pose()[:2] - robot.link0_xy()) == pytest.approx(reach, abs=2e-3)


def test_bins_are_velocity_increments_without_noise(robot):
    robot.reset(0.0, 0.0, 0.0, 0.0, -1.0)
    robot.apply_action([4, 0, 3, 4, 1], None)
    # SPEC §3: +0.006, -0.006 m/s; +0.006 rad/s; +0.032, -0.016 rad/s
    np.testing.assert_allclose(robot.base_vel, [0.006, -0.006, 0.006], atol=1e-12)
    np.testing.assert_allclose(robot.q_vel_cmd, [0.032, -0.016], atol=1e-12)
    np.testing.assert_allclose(robot.pose, [0.006 * 0.04, -0.006 * 0.04, 0.006 * 0.04], atol=1e-12)
    np.testing.assert_allclose(robot.q, [0.032 * 0.04, -1.0 - 0.016 * 0.04], atol=1e-12)


def test_velocity_limits(robot):
    robot.reset(0.0, 0.0, 0.0, 0.0, -1.5)
    for _ in range(200):
        robot.apply_action([4, 4, 4, 2, 2], None)
    assert math.hypot(*robot.base_vel[:2]) == pytest.approx(0.1)  # norm limit, not per axis
    assert robot.base_vel[2] == pytest.approx(0.2)
    for _ in range(40):
        robot.apply_action([2, 2, 2, 4, 0], None)
    assert np.all(np.abs(robot.q_vel_cmd) <= 0.5 + 1e-12)


def test_clip_cmd_clamp_stops_inside_the_limits():
    world, robot = make_robot(joint_limit_mode="clamp", clamp_mode="clip_cmd")
    robot.reset(0.0, 0.0, 0.0, 2.5, -0.5)
    for _ in range(500):
        hit = robot.apply_action([2, 2, 2, 4, 4], None)
        assert not hit
        assert robot.lower[0] + 0.01 - 1e-9 <= robot.q[0] <= robot.upper[0] - 0.01 + 1e-9
        assert robot.lower[1] + 0.01 - 1e-9 <= robot.q[1] <= robot.upper[1] - 0.01 + 1e-9
    np.testing.assert_allclose(robot.q, [2.8973 - 0.01, -0.0698 - 0.01], atol=1e-9)
    assert np.all(np.abs(robot.q_vel) < 1e-9)  # held at the limit
    world.close()


def test_pybullet_only_clamp_keeps_wind_up():
    world, robot = make_robot(joint_limit_mode="clamp", clamp_mode="pybullet_only")
    robot.reset(0.0, 0.0, 0.0, 0.0, -0.2)
    for _ in range(100):
        robot.apply_action([2, 2, 2, 2, 4], None)
    assert robot.q[1] == pytest.approx(-0.0698)
    assert robot.q_vel_cmd[1] == pytest.approx(0.5)  # the command winds up against the stop
    world.close()


def test_terminate_mode_reports_the_limit():
    world, robot = make_robot(joint_limit_mode="terminate")
    robot.reset(0.0, 0.0, 0.0, 0.0, -0.0698 - 0.0015)
    assert not robot.apply_action([2, 2, 2, 2, 2], None)  # 1.5 mrad away, not moving
    assert robot.apply_action([2, 2, 2, 2, 4], None)  # +0.032 rad/s * 0.04 s = 1.28 mrad: now within 1e-3
    world.close()


def test_self_collision_only_with_the_camera_rack(robot):
    robot.reset(0.0, 0.0, 0.0, 0.0, -0.0698)
    assert robot.collisions() == []
    robot.reset(0.0, 0.0, 0.0, 1.84, -2.7)  # forearm folded back onto the rack
    pairs = robot.collisions()
    assert pairs and all({a, b} == {robot.base_body, robot.arm_body} for a, _, b, _ in pairs)
    assert any(1 in (la, lb) for _, la, _, lb in pairs)  # link 1 of the base body is the rack


@pytest.mark.parametrize("kw", [{"joint_limit_mode": "nope"}, {"clamp_mode": "x"}, {"dt_s": -1.0},
                                {"joint_lower_rad": (1.0, -2.7), "joint_upper_rad": (0.5, -0.07)}])
def test_bad_params(kw):
    with pytest.raises(ValueError, match=next(iter(kw)).split("_rad")[0]):
        RobotParams(**kw)


@pytest.mark.parametrize("scene", ["gap", "corridor"])
def test_contact_broad_phase_never_misses_a_contact(scene):
    """Kinematics.may_touch is False only where PyBullet finds no contact: sampled over robot states around a
    scene's boxes (and folded arm states that touch the rack). It must also prune (else it is useless)."""
    from wbc.envs.sims import BROAD_PHASE_MARGIN_M
    from wbc.sim import scenes

    rng = np.random.default_rng(5)
    world = World()
    robot = Robot(world, RobotParams())
    layout = scenes.gap(rng, scenes.GapParams()) if scene == "gap" else scenes.corridor(rng, scenes.CorridorParams())
    world.set_boxes(layout.boxes)
    boxes = np.array([(*b.lo, *b.hi) for b in layout.boxes])[None]
    x0, x1, y0, y1 = layout.grid_bounds
    contacts = pruned = free = 0
    for k in range(1500):
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        yaw = rng.uniform(-math.pi, math.pi)
        q1 = rng.uniform(-2.89, 2.89) if k % 3 else rng.choice([-1, 1]) * rng.uniform(1.4, 2.89)
        q4 = rng.uniform(-2.7, -0.07)
        robot.reset(x, y, yaw, q1, q4)
        touching = bool(robot.collisions())
        may = bool(robot.kin.may_touch(robot.pose[None], robot.q[None], boxes, BROAD_PHASE_MARGIN_M)[0])
        assert may or not touching, f"missed contact at {(x, y, yaw, q1, q4)}"
        contacts += touching
        free += not touching
        pruned += not may
    world.close()
    assert contacts >= 100  # the sample holds many contacts (scene and rack)
    assert pruned >= 0.2 * free


def test_compiled_broad_phase_equals_the_array_version():
    """`_obb_aabb_any` (compiled, early exit) answers exactly `_obb_aabb_overlap(...).any()` (the numpy oracle below) on
    random robot states among a Corridor-env layout's boxes, padding rows included, for several margins."""
    from wbc.envs.sims import FAR_M
    from wbc.sim import scenes
    from wbc.sim.robot import _obb_aabb_any

    rng = np.random.default_rng(11)
    world = World()
    robot = Robot(world, RobotParams())
    layout = scenes.corridor(rng, scenes.CorridorParams())
    boxes = np.array([(*b.lo, *b.hi) for b in layout.boxes])
    pad = np.array([[FAR_M, FAR_M, FAR_M, FAR_M + 1, FAR_M + 1, FAR_M + 1]] * 3)
    n = 400
    x0, x1, y0, y1 = layout.grid_bounds
    pose = np.stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(-math.pi, math.pi, n)], axis=1)
    q = np.stack([rng.uniform(-2.89, 2.89, n), rng.uniform(-2.7, -0.07, n)], axis=1)
    all_boxes = np.broadcast_to(np.concatenate([boxes, pad]), (n, len(boxes) + 3, 6)).copy()
    kin = robot.kin
    centre, c, s = kin._piece_obbs(*kin._piece_frames(pose, q))
    for margin in (0.0, 0.02, 0.3):
        want = _obb_aabb_overlap(centre, c, s, kin._piece_h, kin._piece_z, all_boxes, margin).any(axis=(1, 2))
        got = np.empty(n, dtype=np.bool_)
        _obb_aabb_any(centre, c, s, kin._piece_h, kin._piece_z, all_boxes, margin, got)
        np.testing.assert_array_equal(got, want)
        assert 0 < want.sum() < n  # both answers occur
    world.close()


def _obb_aabb_overlap(centre: np.ndarray, c: np.ndarray, s: np.ndarray, half: np.ndarray, z: np.ndarray,
                      boxes: np.ndarray, margin: float) -> np.ndarray:
    """[n, P, M]: whether rectangle p (centre [n, P, 2], rotation cos/sin [n, P], half extents [P, 2], heights
    [P, 2]) and box m ([n, M, 6]) overlap once both are grown by `margin` (separating axes: the box's two, the
    rectangle's two; and the height ranges)."""
    bc = (boxes[:, None, :, 0:2] + boxes[:, None, :, 3:5]) / 2  # [n, 1, M, 2]
    bh = (boxes[:, None, :, 3:5] - boxes[:, None, :, 0:2]) / 2
    d = centre[:, :, None, :] - bc  # [n, P, M, 2]
    ac, as_ = np.abs(c)[:, :, None], np.abs(s)[:, :, None]
    hx, hy = half[None, :, None, 0], half[None, :, None, 1]
    ext_x = ac * hx + as_ * hy  # the rectangle's extent along world x
    ext_y = as_ * hx + ac * hy
    sep = (np.abs(d[..., 0]) > bh[..., 0] + ext_x + margin) | (np.abs(d[..., 1]) > bh[..., 1] + ext_y + margin)
    du = c[:, :, None] * d[..., 0] + s[:, :, None] * d[..., 1]  # along the rectangle's own axes
    dv = -s[:, :, None] * d[..., 0] + c[:, :, None] * d[..., 1]
    sep |= np.abs(du) > hx + ac * bh[..., 0] + as_ * bh[..., 1] + margin
    sep |= np.abs(dv) > hy + as_ * bh[..., 0] + ac * bh[..., 1] + margin
    sep |= (z[None, :, None, 0] > boxes[:, None, :, 5] + margin) | (z[None, :, None, 1] < boxes[:, None, :, 2] - margin)
    return ~sep


def test_self_collision_floor_keeps_the_folded_arm_off_the_rack():
    """Random arm actions from random joint states: without the floor the arm reaches its rack inside the joint
    limits; with it (the clamp also holds q4 above the mapped boundary for the current q1) it never does."""
    from wbc.sim.robot import Robot, RobotParams
    from wbc.sim.world import World

    def self_contacts(params) -> int:
        world = World()
        robot = Robot(world, params)
        rng = np.random.default_rng(0)
        hits = 0
        for _ in range(20):
            robot.reset(0.0, 0.0, 0.0, rng.uniform(0.5, 2.8), rng.uniform(-1.0, -0.2))
            for _ in range(150):
                robot.apply_action(np.array([2, 2, 2, rng.integers(0, 5), rng.integers(0, 5)]), None)
                hits += bool(robot.self_contacts())
                assert robot.lower[1] <= robot.q[1] <= robot.upper[1]
        world.close()
        return hits

    assert self_contacts(RobotParams()) > 0
    assert self_contacts(RobotParams(self_collision_floor=True)) == 0
    with pytest.raises(ValueError, match="self_collision_floor"):
        RobotParams(joint_limit_mode="terminate", self_collision_floor=True)


def test_rack_clearance_is_a_lower_bound_and_clears_the_arm_held_at_the_floor():
    """`RackClearance.clear(q, m)` is True only where PyBullet's arm-rack distance exceeds m (and so no self-contact
    is reported), sampled uniformly and in a band around the contact boundary; and it clears the states a policy
    that rides the self-collision floor holds (~2 cm from the rack), which the rack pieces alone cannot."""
    from wbc.sim.robot import RACK_SELF_COLLISION_LINKS, RackClearance

    world = World()
    robot = Robot(world, RobotParams(joint_limit_mode="clamp", clamp_mode="clip_cmd", self_collision_floor=True))
    kin = robot.kin
    rc = kin.rack_clearance = RackClearance(robot.p)  # a fresh one: the process's is shared with other tests
    q1s, floor = kin.q4_floor
    rng = np.random.default_rng(3)
    n = 600
    q1 = rng.uniform(robot.lower[0], robot.upper[0], n)
    band = np.interp(q1, q1s, floor) + rng.uniform(-0.15, 0.1, n)
    q = np.stack([q1, np.where(np.arange(n) % 2, band, rng.uniform(robot.lower[1], robot.upper[1], n))], axis=1)
    q[:, 1] = np.clip(q[:, 1], robot.lower[1], robot.upper[1])

    def distance(qq) -> float:
        robot.reset(0.0, 0.0, 0.0, *qq)
        pts = world.client.getClosestPoints(robot.arm_body, robot.base_body, 1.0, linkIndexB=1)
        return min(pt[8] for pt in pts if pt[3] in RACK_SELF_COLLISION_LINKS)

    d = np.array([distance(qq) for qq in q])
    assert not rc.clear(q, 0.0).any()  # nothing is probed before a node's third visit ...
    for _ in range(rc.PROBE_AFTER_VISITS - 1):
        rc.clear(q, 0.0)
    for margin in (0.0, 0.01):  # ... then every one is
        clear = rc.clear(q, margin)
        assert not np.any(clear & (d <= margin)), q[clear & (d <= margin)]
        assert clear[d > margin + 0.02].mean() > 0.95  # and it is not vacuous
    contacts = np.array([bool(robot.reset(0.0, 0.0, 0.0, *qq) or robot.self_contacts()) for qq in q])
    assert contacts.sum() >= 50 and not np.any(contacts & rc.clear(q, 0.0))

    at_floor = np.stack([q1, np.interp(q1, q1s, floor)], axis=1)[q1 > 0.6]  # where the floor is above q4's limit
    saved, kin.rack_clearance = kin.rack_clearance, None
    pieces = kin.may_touch(np.zeros((len(at_floor), 3)), at_floor, np.full((len(at_floor), 1, 6), 1e3), 0.0)
    kin.rack_clearance = saved
    for _ in range(rc.PROBE_AFTER_VISITS - 1):
        kin.may_touch(np.zeros((len(at_floor), 3)), at_floor, np.full((len(at_floor), 1, 6), 1e3), 0.0)
    with_bound = kin.may_touch(np.zeros((len(at_floor), 3)), at_floor, np.full((len(at_floor), 1, 6), 1e3), 0.0)
    assert pieces.mean() > 0.3 and with_bound.mean() < 0.05, (pieces.mean(), with_bound.mean())
    world.close()
