"""Harmonic potential field path for the end effector (SPEC §5.2).

The potential solves the discrete Laplace equation of the reference's Jacobi iteration (each free cell equals the
mean of its 8 neighbours; obstacle cells fixed at -3, the goal cell at +1) on an occupancy grid of 8 cells/m. Here it
is solved exactly with one sparse LU factorisation instead of up to 25,000 sweeps. The path is greedy steepest ascent
over the 8 neighbours from the start cell to the goal cell, its last vertex replaced by the exact goal. Should ascent
stall (a plateau that floating point cannot resolve, far from the goal), the rest of the path is taken from a
shortest 8-connected path over free cells, so a path exists whenever the start is connected to the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.ndimage
import scipy.sparse
import scipy.sparse.csgraph
import scipy.sparse.linalg

PATH_PROGRESS = ("polyline", "geodesic")  # how d_pt is measured: reference polyline | GeodesicField
OBSTACLE_VALUE = -3.0
GOAL_VALUE = 1.0
_NEIGHBOURS = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]


@dataclass
class Grid:
    """Occupancy grid: cell (i, j) covers x in [x0 + i h, x0 + (i + 1) h), y likewise. Border cells are obstacles."""

    x0: float
    y0: float
    h: float
    occupied: np.ndarray  # bool [nx, ny]

    @classmethod
    def from_boxes(cls, bounds: tuple[float, float, float, float], boxes_xy: list[tuple[float, float, float, float]],
                   cells_per_m: float = 8.0) -> "Grid":
        """Rasterise boxes (xmin, ymin, xmax, ymax): a cell is occupied if its centre lies in a box. A one-cell
        obstacle border surrounds `bounds`."""
        x0, x1, y0, y1 = bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"hpf grid bounds {bounds} are empty")
        if cells_per_m <= 0:
            raise ValueError(f"hpf cells_per_m {cells_per_m} must be positive")
        h = 1.0 / cells_per_m
        nx = int(math.ceil((x1 - x0) / h)) + 2
        ny = int(math.ceil((y1 - y0) / h)) + 2
        gx0, gy0 = x0 - h, y0 - h
        cx = gx0 + (np.arange(nx) + 0.5) * h
        cy = gy0 + (np.arange(ny) + 0.5) * h
        b = np.asarray(boxes_xy, dtype=np.float64).reshape(-1, 4)
        ix = (cx >= b[:, :1]) & (cx <= b[:, 2:3])  # [boxes, nx]: the cell columns each box covers
        iy = (cy >= b[:, 1:2]) & (cy <= b[:, 3:4])
        occ = (ix.T.astype(np.float32) @ iy.astype(np.float32)) > 0  # a cell is occupied if any box covers both
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
        return cls(gx0, gy0, h, occ)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        nx, ny = self.occupied.shape
        i = min(max(int((x - self.x0) / self.h), 0), nx - 1)
        j = min(max(int((y - self.y0) / self.h), 0), ny - 1)
        return i, j

    def center(self, i: int, j: int) -> tuple[float, float]:
        return self.x0 + (i + 0.5) * self.h, self.y0 + (j + 0.5) * self.h


def _free_square(grid: Grid, x: float, y: float, half_m: float) -> np.ndarray:
    """Mask of the inner cells whose centres lie within +-half_m of (x, y)."""
    nx, ny = grid.occupied.shape
    cx = grid.x0 + (np.arange(nx) + 0.5) * grid.h
    cy = grid.y0 + (np.arange(ny) + 0.5) * grid.h
    m = np.zeros_like(grid.occupied)
    m[np.ix_(np.abs(cx - x) <= half_m, np.abs(cy - y) <= half_m)] = True
    m[0, :] = m[-1, :] = m[:, 0] = m[:, -1] = False
    return m


def prepare(grid: Grid, goal_xy: tuple[float, float], goal_clear_m: float = 0.2) -> tuple[np.ndarray, tuple[int, int]]:
    """Obstacle mask with a +-goal_clear_m square around the goal set free (SPEC §5.2 step 2), and the goal cell."""
    occ = grid.occupied & ~_free_square(grid, goal_xy[0], goal_xy[1], goal_clear_m)
    gi, gj = grid.cell(*goal_xy)
    nx, ny = occ.shape
    gi, gj = min(max(gi, 1), nx - 2), min(max(gj, 1), ny - 2)
    occ[gi, gj] = False
    return occ, (gi, gj)


def _index_cells(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Number the True cells of `mask`: (index grid with -1 elsewhere, their i, their j, count)."""
    idx = -np.ones(mask.shape, dtype=np.int64)
    ii, jj = np.nonzero(mask)
    idx[ii, jj] = np.arange(len(ii))
    return idx, ii, jj, len(ii)


# above this half-bandwidth of the system (cells between a cell and its farthest neighbour in the numbering) the
# potential is solved as a general sparse system instead of a banded one
BANDED_MAX_HALF_WIDTH = 200


def solve_potential(occ: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Exact solution of phi = 8-neighbour mean on free cells, phi = -3 on obstacles, +1 at the goal.

    The free cells are numbered along the grid's longer axis, so every cell's neighbours lie within about one row of
    the short axis in the numbering and the system is banded (half-width ~ the short side: 23 cells on a Corridor-env
    grid). A banded LU (LAPACK's gbsv) then costs n x width^2 with no fill-in bookkeeping, ~1.8x faster there than a
    general sparse LU with its column ordering; the same solution to rounding (tests/planning/test_hpf.py)."""
    nx, ny = occ.shape
    if ny > nx:  # the stencil is symmetric under transposition: number along the longer axis
        return solve_potential(occ.T, (goal[1], goal[0])).T
    phi = np.full((nx, ny), OBSTACLE_VALUE)
    phi[goal] = GOAL_VALUE
    unknown = ~occ
    unknown[goal] = False
    idx, ii, jj, n = _index_cells(unknown)
    if n == 0:
        return phi
    rows, cols, vals = [np.arange(n)], [np.arange(n)], [np.full(n, 8.0)]
    rhs = np.zeros(n)
    for di, dj in _NEIGHBOURS:
        ni, nj = ii + di, jj + dj  # unknown cells are never on the border, so neighbours are in range
        k = idx[ni, nj]
        inner = k >= 0
        rows.append(np.arange(n)[inner])
        cols.append(k[inner])
        vals.append(np.full(int(inner.sum()), -1.0))
        rhs[~inner] += phi[ni[~inner], nj[~inner]]
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    width = int(np.abs(r - c).max())
    if width <= BANDED_MAX_HALF_WIDTH:
        ab = np.zeros((2 * width + 1, n))
        ab[width + r - c, c] = v  # LAPACK's band storage; every (row, col) occurs once
        phi[unknown] = scipy.linalg.solve_banded((width, width), ab, rhs, overwrite_ab=True, overwrite_b=True,
                                                 check_finite=False)
    else:
        a = scipy.sparse.csc_matrix((v, (r, c)), shape=(n, n))
        phi[unknown] = scipy.sparse.linalg.spsolve(a, rhs)
    return phi


def jacobi_potential(occ: np.ndarray, goal: tuple[int, int], tol: float = 1e-12, max_sweeps: int = 200_000
                     ) -> np.ndarray:
    """The reference's Jacobi iteration (for tests and the benchmark; slow)."""
    phi = np.full(occ.shape, OBSTACLE_VALUE)
    phi[~occ] = 0.0
    phi[goal] = GOAL_VALUE
    fixed = occ.copy()
    fixed[goal] = True
    for _ in range(max_sweeps):
        p = np.pad(phi, 1, constant_values=OBSTACLE_VALUE)
        s = sum(p[1 + di:p.shape[0] - 1 + di, 1 + dj:p.shape[1] - 1 + dj] for di, dj in _NEIGHBOURS) / 8.0
        new = np.where(fixed, phi, s)
        if np.max(np.abs(new - phi)) < tol:
            return new
        phi = new
    return phi


def _cell_graph(mask: np.ndarray, h: float = 1.0) -> tuple[scipy.sparse.csr_matrix, np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """The 8-connected graph over the True cells of `mask` (none on the border), edge lengths h * |step|:
    (graph, index grid with -1 elsewhere, cell i, cell j)."""
    idx, ii, jj, n = _index_cells(mask)
    rows, cols, vals = [], [], []
    for di, dj in _NEIGHBOURS:
        k = idx[ii + di, jj + dj]
        ok = k >= 0
        rows.append(np.arange(n)[ok])
        cols.append(k[ok])
        vals.append(np.full(int(ok.sum()), h * math.hypot(di, dj)))
    graph = scipy.sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return graph, idx, ii, jj


def _shortest_path(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """8-connected shortest path over free cells (the goal cell counts as free), by scipy's Dijkstra."""
    mask = ~occ
    mask[goal] = True
    graph, idx, ii, jj = _cell_graph(mask)
    s, g = int(idx[start]), int(idx[goal])
    _, prev = scipy.sparse.csgraph.dijkstra(graph, indices=s, return_predecessors=True)
    if g != s and prev[g] < 0:
        return None
    out = [g]
    while out[-1] != s:
        out.append(int(prev[out[-1]]))
    return [(int(ii[k]), int(jj[k])) for k in reversed(out)]


def _nearest_free(occ: np.ndarray, cell: tuple[int, int]) -> tuple[int, int]:
    if not occ[cell]:
        return cell
    free = np.argwhere(~occ)
    k = int(np.argmin(np.sum((free - np.array(cell)) ** 2, axis=1)))
    return int(free[k, 0]), int(free[k, 1])


def ascend(phi: np.ndarray, occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
           ) -> tuple[list[tuple[int, int]], bool]:
    """Steepest ascent from `start` to `goal`; returns the cells and whether the shortest-path fallback was used.
    An occupied start cell (the EE above a low obstacle) starts from the nearest free cell."""
    cell = _nearest_free(occ, start)
    cells = [start] if cell != start else []
    cells.append(cell)
    seen = {cell}
    while cell != goal:
        i, j = cell
        best, best_v = None, phi[cell]
        for di, dj in _NEIGHBOURS:
            n = (i + di, j + dj)
            if phi[n] > best_v and (not occ[n] or n == goal):
                best, best_v = n, phi[n]
        if best is None or best in seen:
            rest = _shortest_path(occ, cell, goal)
            if rest is None:
                raise ValueError(f"hpf: start cell {start} is not connected to the goal cell {goal}")
            return cells + rest[1:], True
        cells.append(best)
        seen.add(best)
        cell = best
    return cells, False


class GeodesicField:
    """Obstacle-avoiding distance to the goal, D(x, y), over the planner's free cells.

    Dijkstra from the goal cell over the 8-connected free cells gives D at cell centres; a point maps to
    min over the free cells c around it of D(c) + |p - centre(c)| (occupied cells are replaced by their nearest free
    cell), so D is a function of position only. Progress measured as the decrease of D is potential-based shaping:
    it sums to D(start) - D(end) over any trajectory, so detours and loops cannot earn it. The reference's remaining
    polyline length from the nearest segment can: an EE that leaves the path and comes near its end (e.g. around the
    blocks of the Gap env) is credited with the whole path.
    """

    def __init__(self, grid: Grid, occ: np.ndarray, goal_cell: tuple[int, int], goal_xy: tuple[float, float]) -> None:
        free = ~occ
        graph, idx, _, _ = _cell_graph(free, grid.h)  # free cells are never on the obstacle border
        d_free = scipy.sparse.csgraph.dijkstra(graph, directed=False, indices=int(idx[goal_cell]))
        gc = grid.center(*goal_cell)
        self.dist = np.full(occ.shape, np.inf)
        self.dist[free] = d_free + math.hypot(gc[0] - goal_xy[0], gc[1] - goal_xy[1])
        # nearest cell connected to the goal, for every cell (itself if it is)
        _, (ni, nj) = scipy.ndimage.distance_transform_edt(~np.isfinite(self.dist), return_indices=True)
        self._ni, self._nj = ni, nj
        self.grid, self.goal_xy, self.goal_cell = grid, (float(goal_xy[0]), float(goal_xy[1])), goal_cell
        self._cache: dict[tuple[int, int], tuple[tuple[float, float, float], ...]] = {}

    def _candidates(self, ci: int, cj: int) -> tuple[tuple[float, float, float], ...]:
        """(D, x, y) of the distinct connected cells standing in for the 3 x 3 cells around (ci, cj); the goal
        itself (D = 0 at the exact goal point) when the goal cell is among them."""
        nx, ny = self.dist.shape
        seen: dict[tuple[int, int], tuple[float, float, float]] = {}
        for i in range(max(ci - 1, 0), min(ci + 2, nx)):
            for j in range(max(cj - 1, 0), min(cj + 2, ny)):
                f = (int(self._ni[i, j]), int(self._nj[i, j]))
                if f not in seen:
                    seen[f] = (float(self.dist[f]), *self.grid.center(*f))
        out = list(seen.values())
        if self.goal_cell in seen:
            out.append((0.0, *self.goal_xy))
        return tuple(out)

    def __call__(self, x: float, y: float) -> float:
        key = self.grid.cell(x, y)
        cand = self._cache.get(key)
        if cand is None:
            cand = self._cache[key] = self._candidates(*key)
        return min(d + math.hypot(x - cx, y - cy) for d, cx, cy in cand)


# Padding row of `Path.segments` for a batch of paths of different lengths: far away, never the nearest segment.
SEGMENT_PAD = np.array([1.0e6, 1.0e6, 0.0, 0.0, 1.0, 0.0, 0.0])


def polyline_distances(segments: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(d_pd, d_pt) [n] of points xy [n, 2] to n polylines given as `Path.segments` rows [n, V, 7] (padded with
    `SEGMENT_PAD`): distance to the nearest segment, and the path length left from the projection on it."""
    ax, ay, sx, sy, inv2, seg_len, rem = (segments[..., j] for j in range(7))
    dx, dy = xy[:, 0:1] - ax, xy[:, 1:2] - ay
    t = np.clip((dx * sx + dy * sy) * inv2, 0.0, 1.0)
    ex, ey = dx - t * sx, dy - t * sy
    d2 = ex * ex + ey * ey
    k = np.argmin(d2, axis=1)
    idx = np.arange(len(k))
    return np.sqrt(d2[idx, k]), (1.0 - t[idx, k]) * seg_len[idx, k] + rem[idx, k]


class Path:
    """A polyline with point-to-path distance d_pd and remaining length d_pt (SPEC §5.2 step 6).

    With a `progress_field` (a GeodesicField), d_pt is instead the field's distance to the goal at the point.
    """

    def __init__(self, vertices: np.ndarray, progress_field: GeodesicField | None = None) -> None:
        self.progress_field = progress_field
        if len(vertices) == 1:
            vertices = np.vstack([vertices, vertices])
        self.vertices = np.asarray(vertices, dtype=np.float64)
        a, seg = self.vertices[:-1], np.diff(self.vertices, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        remaining_after = np.concatenate([np.cumsum(self.seg_len[::-1])[::-1][1:], [0.0]])
        self.length = float(self.seg_len.sum())
        # per segment: start x, y, direction x, y, 1 / length^2, length, length remaining after it
        self.segments = np.column_stack([a[:, 0], a[:, 1], seg[:, 0], seg[:, 1],
                                         1.0 / np.maximum(self.seg_len ** 2, 1e-12), self.seg_len, remaining_after])

    def distances(self, xy: np.ndarray) -> tuple[float, float]:
        """(d_pd, d_pt) for a point (x, y): distance to the nearest segment, and the path length left from the
        projection on it."""
        x, y = float(xy[0]), float(xy[1])
        dev, left = polyline_distances(self.segments[None], np.array([[x, y]]))
        if self.progress_field is not None:
            return float(dev[0]), self.progress_field(x, y)
        return float(dev[0]), float(left[0])


@dataclass
class HPFPlanner:
    """Computes the EE path for one episode: grid from the planner boxes, potential, ascent path."""

    cells_per_m: float = 8.0
    goal_clear_m: float = 0.2
    crop_margin_m: float = 1.0
    crop: bool = True
    progress: str = "polyline"  # one of PATH_PROGRESS
    fallbacks: int = 0  # paths finished by the shortest-path fallback
    disconnected: int = 0  # starts not connected to the goal: a straight segment is used

    def plan(self, bounds: tuple[float, float, float, float], boxes_xy: list[tuple[float, float, float, float]],
             start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> Path:
        x0, x1, y0, y1 = bounds
        if self.crop:
            # Crop the x-range to the start and goal +- margin (SPEC §5.2 step 3).
            x0 = max(x0, min(start_xy[0], goal_xy[0]) - self.crop_margin_m)
            x1 = min(x1, max(start_xy[0], goal_xy[0]) + self.crop_margin_m)
        grid = Grid.from_boxes((x0, x1, y0, y1), boxes_xy, self.cells_per_m)
        occ, goal = prepare(grid, goal_xy, self.goal_clear_m)
        phi = solve_potential(occ, goal)
        try:
            cells, used_fallback = ascend(phi, occ, grid.cell(*start_xy), goal)
        except ValueError:
            self.disconnected += 1
            return Path(np.array([start_xy, goal_xy], dtype=np.float64))
        self.fallbacks += int(used_fallback)
        verts = np.array([grid.center(*c) for c in cells])
        verts[0] = start_xy
        verts[-1] = goal_xy
        field = GeodesicField(grid, occ, goal, goal_xy) if self.progress == "geodesic" else None
        return Path(verts, field)
