import math

import numpy as np
import pytest

from wbc.sim import scenes
from wbc.sim.lidar import Lidar, LidarParams, ray_box_distances
from wbc.sim.robot import LASER_OFFSETS_M, Robot, RobotParams
from wbc.sim.scenes import Box
from wbc.sim.world import World


def test_ray_box_distances_hand_computed():
    boxes = np.array([[2.0, -1.0, 3.0, 1.0]])
    origins = np.zeros((4, 2))
    dirs = np.array([[1.0, 0.0], [-1.0, 0.0], [math.cos(0.3), math.sin(0.3)], [0.0, 1.0]])
    d = ray_box_distances(origins, dirs, boxes, 0.1, 5.0)
    np.testing.assert_allclose(d, [2.0, 5.0, 2.0 / math.cos(0.3), 5.0])
    # a start point inside a box reads r_min; a box entirely before r_min is not seen
    inside = ray_box_distances(np.array([[2.5, 0.0]]), np.array([[1.0, 0.0]]), boxes, 0.1, 5.0)
    assert inside[0] == pytest.approx(0.1)
    thin = np.array([[2.99, -1.0, 3.0, 1.0]])
    behind = ray_box_distances(np.array([[3.05, 0.0]]), np.array([[-1.0, 0.0]]), thin, 0.1, 5.0)
    assert behind[0] == pytest.approx(5.0)


def test_beam_layout():
    world = World()
    lidar = Lidar(world, LidarParams())
    assert len(lidar.angles) == 201
    assert lidar.angles[100] == 0.0
    assert math.degrees(lidar.angles[-1]) == pytest.approx(119.4, abs=0.05)  # SPEC §2
    world.close()


def test_analytic_backend_matches_pybullet_rays(rng):
    world = World()
    robot = Robot(world, RobotParams())
    analytic = Lidar(world, LidarParams(backend="analytic"))
    bullet = Lidar(world, LidarParams(backend="bullet"))
    checked = 0
    for k in range(3):
        scene = scenes.corridor(np.random.default_rng(k), scenes.CorridorParams())
        world.set_boxes(scene.boxes)
        for lid in (analytic, bullet):
            lid.set_scene(scene.boxes, 0.313)
        for _ in range(30):
            robot.reset(*scene.spawn.sample(rng))
            if robot.collisions():
                continue
            poses = robot.laser_poses()
            a, b = analytic.ranges(poses), bullet.ranges(poses)
            diff = np.abs(a - b)
            # equal up to PyBullet's float32 hit fractions, but for a rare beam grazing a box corner
            assert np.median(diff) < 1e-5 and np.mean(diff < 2e-3) > 0.99
            checked += 1
    assert checked > 30
    world.close()


def test_noise_model(rng):
    world = World()
    lidar = Lidar(world, LidarParams())
    clean = np.full(100_000, 2.0)
    noisy = lidar.add_noise(clean, rng)
    dropped = noisy == 5.0
    assert dropped.mean() == pytest.approx(0.025, abs=0.002)
    assert noisy[~dropped].std() == pytest.approx(0.015, rel=0.05)
    quiet = Lidar(world, LidarParams(noise=False))
    np.testing.assert_array_equal(quiet.add_noise(clean, rng), clean)
    world.close()


def test_safety_distance_is_zero_in_the_calibration_rectangle():
    world = World()
    robot = Robot(world, RobotParams())
    lidar = Lidar(world, LidarParams(noise=False))
    lidar.calibrate(LASER_OFFSETS_M)
    t = 0.05  # walls at x = +0.5, -0.52, y = +-0.41 around base_link (SPEC §4.1)
    walls = (Box((0.5, -1, 0), (0.5 + t, 1, 1)), Box((-0.52 - t, -1, 0), (-0.52, 1, 1)),
             Box((-1, 0.41, 0), (1, 0.41 + t, 1)), Box((-1, -0.41 - t, 0), (1, -0.41, 1)))
    lidar.set_scene(walls, 0.313)
    robot.reset(0.0, 0.0, 0.0, 0.0, -1.0)
    assert lidar.safety_distance(lidar.ranges(robot.laser_poses())) == pytest.approx(0.0, abs=1e-9)
    robot.reset(0.0, 0.05, 0.0, 0.0, -1.0)  # 5 cm closer to the left wall
    scan = lidar.ranges(robot.laser_poses())
    k = int(np.argmin(np.abs(lidar.angles - math.pi / 2)))  # the front sensor's beam closest to +90 deg
    expected = -0.05 / math.sin(lidar.angles[k])
    assert scan[k] - lidar.calibration[k] == pytest.approx(expected)
    assert lidar.safety_distance(scan) <= expected + 1e-9
    world.close()


def test_bad_params():
    with pytest.raises(ValueError, match="backend"):
        LidarParams(backend="gpu")
    with pytest.raises(ValueError, match="range_min_m"):
        LidarParams(range_min_m=6.0)


def _numpy_slab(origins, dirs, boxes_2d, r_min, r_max):
    """The slab test written with numpy broadcasting (rays [N, 2] x boxes [M, 4]): the kernel's oracle."""
    if len(boxes_2d) == 0:
        return np.full(len(dirs), r_max)
    inv = 1.0 / np.where(dirs == 0.0, 1e-300, dirs)
    ox, oy, ix, iy = origins[:, 0:1], origins[:, 1:2], inv[:, 0:1], inv[:, 1:2]
    ax, bx = (boxes_2d[:, 0] - ox) * ix, (boxes_2d[:, 2] - ox) * ix
    ay, by = (boxes_2d[:, 1] - oy) * iy, (boxes_2d[:, 3] - oy) * iy
    tnear = np.maximum(np.maximum(np.minimum(ax, bx), np.minimum(ay, by)), r_min)
    tfar = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
    return np.where((tnear <= tfar) & (tnear <= r_max), tnear, r_max).min(axis=1)


def test_compiled_kernel_equals_the_numpy_slab_test():
    """cast_rays (numba, padded per-sim box lists) gives exactly the numpy slab test's numbers, sim by sim."""
    from wbc.sim.lidar import cast_rays

    rng = np.random.default_rng(3)
    n, rays = 6, 402
    counts = np.array([0, 1, 3, 7, 12, 25])
    boxes = np.full((n, counts.max(), 4), 1e6)
    origins = rng.uniform(-3, 3, (n, rays, 2))
    ang = rng.uniform(-np.pi, np.pi, (n, rays))
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    dirs[0, :5] = (1.0, 0.0)  # axis-parallel rays (the 1e-300 guard)
    dirs[1, :5] = (0.0, -1.0)
    for i, k in enumerate(counts):
        lo = rng.uniform(-4, 4, (k, 2))
        boxes[i, :k] = np.hstack([lo, lo + rng.uniform(0.05, 2.0, (k, 2))])
    got = cast_rays(origins, dirs, boxes, counts, 0.1, 5.0)
    for i, k in enumerate(counts):
        want = _numpy_slab(origins[i], dirs[i], boxes[i, :k], 0.1, 5.0)
        np.testing.assert_array_equal(got[i], want)
    assert (got < 5.0).sum() > 500  # many rays hit something


def test_sensor_beams_cast_box_by_box_over_each_span_equal_the_numpy_slab_test():
    """With real sensors (201 beams sharing an origin, angles increasing) cast_rays takes the angular-span path over
    Corridor-like box counts; it must give the slab test's exact numbers, also for origins inside or on a box, boxes
    behind the sensor, spans across +-pi, and a sensor whose beams are not ordered (the per-ray fallback)."""
    from wbc.sim.lidar import SECTOR_MIN_RAYS, cast_rays

    rng = np.random.default_rng(11)
    n, beams = 40, 201
    fov = 2.0944 * 200 / 201
    counts = rng.integers(9, 30, n)
    boxes = np.full((n, counts.max(), 4), 1e6)
    origins = np.empty((n, 2 * beams, 2))
    dirs = np.empty((n, 2 * beams, 2))
    for i, k in enumerate(counts):
        lo = rng.uniform(-5, 5, (k, 2))
        boxes[i, :k] = np.hstack([lo, lo + rng.uniform(0.02, 3.0, (k, 2))])
        for s in range(2):  # front and rear sensor, headings anywhere (spans then cross +-pi somewhere)
            o = rng.uniform(-3, 3, 2)
            if i % 5 == 0 and s == 0:
                o = boxes[i, 0, :2] + 0.5 * (boxes[i, 0, 2:] - boxes[i, 0, :2])  # inside a box
            if i % 5 == 1 and s == 0:
                o = np.array([boxes[i, 0, 0], boxes[i, 0, 1] + 0.01])  # on a box's edge
            head = rng.uniform(-np.pi, np.pi) + s * np.pi
            ang = head + np.linspace(-fov, fov, beams)
            if i % 7 == 3 and s == 1:
                ang = rng.permutation(ang)  # not ordered: ray by ray
            origins[i, s * beams:(s + 1) * beams] = o
            dirs[i, s * beams:(s + 1) * beams] = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    dirs[2, 0:3] = (1.0, 0.0)  # axis-parallel beams inside an ordered sensor: three equal angles -> fallback there
    got = cast_rays(origins, dirs, boxes, counts, 0.1, 5.0)
    for i, k in enumerate(counts):
        want = _numpy_slab(origins[i], dirs[i], boxes[i, :k], 0.1, 5.0)
        np.testing.assert_array_equal(got[i], want)
    assert beams >= SECTOR_MIN_RAYS and (got < 5.0).sum() > 0.3 * got.size and (got == 0.1).sum() > beams
