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
