import numpy as np
import pytest

from wbc.planning import hpf


def _random_map(rng, nx, ny, p):
    occ = rng.uniform(size=(nx, ny)) < p
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    goal = (nx // 2, ny // 2)
    occ[goal] = False
    return occ, goal


@pytest.mark.parametrize("seed", range(4))
def test_sparse_solution_equals_converged_jacobi(seed):
    rng = np.random.default_rng(seed)
    occ, goal = _random_map(rng, 14, 11, 0.15)
    exact = hpf.solve_potential(occ, goal)
    jac = hpf.jacobi_potential(occ, goal, tol=1e-13)
    assert np.max(np.abs(exact - jac)) < 1e-6
    free = ~occ
    free[goal] = False
    # each free cell is the mean of its 8 neighbours
    p = exact
    for i, j in zip(*np.nonzero(free)):
        assert p[i, j] == pytest.approx(np.mean([p[i + a, j + b] for a in (-1, 0, 1) for b in (-1, 0, 1)
                                                 if (a, b) != (0, 0)]), abs=1e-10)


@pytest.mark.parametrize("shape", [(60, 17), (17, 60)])
def test_banded_solve_equals_the_general_sparse_one_either_way_round(shape, monkeypatch):
    """The banded LU (free cells numbered along the longer axis) gives the general sparse LU's potential."""
    occ, goal = _random_map(np.random.default_rng(5), *shape, 0.2)
    banded = hpf.solve_potential(occ, goal)
    monkeypatch.setattr(hpf, "BANDED_MAX_HALF_WIDTH", -1)  # every system as a general sparse one
    sparse = hpf.solve_potential(occ, goal)
    np.testing.assert_allclose(banded, sparse, rtol=0, atol=1e-12)
    assert banded[goal] == hpf.GOAL_VALUE and (banded[occ] == hpf.OBSTACLE_VALUE).all()


def _u_map():
    """A U-shaped wall between the start (left) and the goal (inside the U, opening to the right)."""
    grid = hpf.Grid.from_boxes((0.0, 4.0, 0.0, 3.0), [(1.5, 0.5, 1.75, 2.5), (1.5, 0.5, 3.0, 0.75),
                                                     (1.5, 2.25, 3.0, 2.5)])
    return grid


def test_path_goes_around_obstacles():
    grid = _u_map()
    planner = hpf.HPFPlanner(crop=False)
    start, goal = (0.5, 1.5), (2.2, 1.5)
    path = planner.plan((0.0, 4.0, 0.0, 3.0), [(1.5, 0.5, 1.75, 2.5), (1.5, 0.5, 3.0, 0.75),
                                              (1.5, 2.25, 3.0, 2.5)], start, goal)
    v = path.vertices
    np.testing.assert_allclose(v[0], start)
    np.testing.assert_allclose(v[-1], goal)
    for x, y in v[1:-1]:
        assert not grid.occupied[grid.cell(x, y)]
    assert v[:, 0].max() > 3.0  # it had to go round the far end of the U
    steps = np.linalg.norm(np.diff(v, axis=0), axis=1)
    assert steps[1:-1].max() <= np.hypot(0.125, 0.125) + 1e-9  # 8-connected moves between cell centres
    assert planner.fallbacks == 0 and planner.disconnected == 0


def test_path_distances_hand_computed():
    path = hpf.Path(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]))
    assert path.length == pytest.approx(3.0)
    d_pd, d_pt = path.distances(np.array([0.5, 0.3]))
    assert (d_pd, d_pt) == pytest.approx((0.3, 2.5))
    d_pd, d_pt = path.distances(np.array([2.4, 0.5]))
    assert (d_pd, d_pt) == pytest.approx((0.4, 0.5))
    assert path.distances(np.array([2.0, 1.0])) == pytest.approx((0.0, 0.0))


def test_geodesic_progress_goes_around_obstacles_and_is_a_function_of_position():
    # A wall between the start side and the goal, open only at the top: a point behind the wall is near the goal in a
    # straight line but far from it through free space.
    wall = [(1.0, 0.0, 1.2, 2.2)]
    planner = hpf.HPFPlanner(crop=False, progress="geodesic")
    path = planner.plan((0.0, 3.0, 0.0, 3.0), wall, (0.5, 0.5), (1.6, 0.5))
    field = path.progress_field
    assert field is not None and path.length > 3.0  # over the top of the wall
    behind = np.array([0.8, 0.5])  # 0.8 m from the goal in a straight line, through the wall
    assert path.distances(behind)[1] > 3.0
    assert path.distances(np.array([1.6, 0.5]))[1] == pytest.approx(0.0, abs=1e-9)
    start_left = path.distances(np.array(path.vertices[0]))[1]
    assert 0.8 * path.length < start_left <= path.length  # the HPF path keeps clear of walls; geodesic cuts close
    # along the HPF path the distance falls (up to a fraction of a cell)
    left = [path.distances(v)[1] for v in path.vertices]
    assert all(b <= a + 0.05 for a, b in zip(left, left[1:]))  # the HPF path rounds corners wider
    # potential-based: summed decreases over any loop are zero, and far-off points stay finite
    loop = [np.array(p) for p in [(0.5, 0.5), (2.5, 2.8), (2.9, 0.1), (0.2, 2.9), (0.5, 0.5)]]
    d = [path.distances(p)[1] for p in loop]
    assert sum(a - b for a, b in zip(d, d[1:])) == pytest.approx(0.0)
    assert np.isfinite(path.distances(np.array([10.0, -5.0]))[1])


def test_geodesic_progress_in_the_gap_env_does_not_pay_for_going_around_the_blocks():
    import gymnasium as gym

    import wbc.envs.registration  # noqa: F401

    out = {}
    for progress in ("polyline", "geodesic"):
        env = gym.make("wbc/Gap-v0", disable_env_checker=True, path_progress=progress).unwrapped
        env.reset(seed=1000)
        out[progress] = env.path.distances(np.array([7.96, 0.01]))[1]  # right of block B, beside the goal
        env.close()
    assert out["polyline"] < 0.3 and out["geodesic"] > 3.0


def test_disconnected_start_gives_a_straight_segment_not_an_error():
    planner = hpf.HPFPlanner(crop=False)
    walls = [(1.0, 0.0, 1.2, 3.0)]  # splits the map
    path = planner.plan((0.0, 3.0, 0.0, 3.0), walls, (0.5, 1.5), (2.0, 1.5))
    assert planner.disconnected == 1
    np.testing.assert_allclose(path.vertices, [[0.5, 1.5], [2.0, 1.5]])


def test_shortest_path_fallback_finishes_a_stalled_ascent():
    occ, goal = _random_map(np.random.default_rng(0), 12, 12, 0.0)
    flat = np.full(occ.shape, -3.0)  # a potential with no ascent anywhere
    flat[goal] = 1.0
    cells, used = hpf.ascend(flat, occ, (2, 2), goal)
    assert used and cells[0] == (2, 2) and cells[-1] == goal


def test_bad_grid():
    with pytest.raises(ValueError, match="bounds"):
        hpf.Grid.from_boxes((1.0, 0.0, 0.0, 1.0), [])
