"""Front and rear 2D LIDARs (SPEC §2): 201 beams each over +-119.4 deg, 0.1-5.0 m, noise model.

Two backends cast the same 402 beams in one batch:
- `analytic` (default): exact ray/box slab tests in numpy against the scene boxes that cut the scan plane. Every
  obstacle in these scenes is an axis-aligned box and the robot is kept out of the scan (as a collision filter
  does in PyBullet), so this is the same geometry as PyBullet's query at a fraction of the cost;
  `tests/sim/test_lidar.py` checks both agree.
- `bullet`: PyBullet's `rayTestBatch` against the scene bodies.

Ranges are distances from the sensor origin (a beam that hits nothing reads the 5.0 m maximum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from wbc.sim.scenes import Box
from wbc.sim.world import World

# Calibration rectangle around base_link used for the safety distance (SPEC §4.1): x = +0.5, -0.52, y = +-0.41.
CALIB_RECT_M = (-0.52, 0.5, -0.41, 0.41)


@dataclass(frozen=True)
class LidarParams:
    n_beams: int = 201
    fov_half_rad: float = 2.0944 * 200 / 201  # beam i at (i - 100) * (2/201) * 2.0944 rad (SPEC §2)
    range_min_m: float = 0.1
    range_max_m: float = 5.0
    noise_std_m: float = 0.015
    dropout_prob: float = 0.025
    noise: bool = True
    backend: str = "analytic"  # analytic | bullet

    def __post_init__(self) -> None:
        if self.backend not in ("analytic", "bullet"):
            raise ValueError(f"lidar.backend: {self.backend!r} not in ('analytic', 'bullet')")
        if self.n_beams < 1:
            raise ValueError(f"lidar.n_beams: {self.n_beams} must be >= 1")
        if not 0 <= self.range_min_m < self.range_max_m:
            raise ValueError(f"lidar.range_min_m/range_max_m: [{self.range_min_m}, {self.range_max_m}] is empty")
        if self.noise_std_m < 0 or not 0 <= self.dropout_prob <= 1:
            raise ValueError("lidar.noise_std_m must be >= 0 and lidar.dropout_prob in [0, 1]")


# below this many boxes in a sim the LIDAR tests every box; above, only those within reach of each sensor
BROAD_PHASE_MIN_BOXES = 8


@numba.njit(cache=True, nogil=True, inline="always")
def _slab(boxes, i, m, ox, oy, ix, iy, r_min, r_max, best):  # pragma: no cover - compiled
    """`best` lowered to the entry distance of one ray into box m of sim i, where it enters within [r_min, r_max];
    both paths use it, so that they give the same bits."""
    ax = (boxes[i, m, 0] - ox) * ix
    bx = (boxes[i, m, 2] - ox) * ix
    ay = (boxes[i, m, 1] - oy) * iy
    by = (boxes[i, m, 3] - oy) * iy
    tnear = max(max(min(ax, bx), min(ay, by)), r_min)
    tfar = min(max(ax, bx), max(ay, by))
    if tnear <= tfar and tnear <= r_max and tnear < best:
        return tnear
    return best


@numba.njit(cache=True, nogil=True, inline="always")
def _first_hit(boxes, i, idx, k, ox, oy, dx, dy, r_min, r_max):  # pragma: no cover - compiled
    """The slab test of one ray against boxes idx[:k] of sim i (idx None: boxes 0..k-1)."""
    ix = 1.0 / (dx if dx != 0.0 else 1e-300)
    iy = 1.0 / (dy if dy != 0.0 else 1e-300)
    best = r_max
    for q in range(k):
        best = _slab(boxes, i, q if idx is None else idx[q], ox, oy, ix, iy, r_min, r_max, best)
    return best


# a sensor with at least this many beams, whose beam directions turn monotonically, is cast box by box over the
# beams inside each box's angular span (below, or for unordered beams, ray by ray against every box within reach)
SECTOR_MIN_RAYS = 16
_SECTOR_EPS = 1e-6  # each box's span is widened by this much (pseudo-angle units): a beam grazing a corner is tested


@numba.njit(cache=True, nogil=True, inline="always")
def _pseudo_angle(x, y):  # pragma: no cover - compiled
    """The "diamond angle" of direction (x, y): in [0, 4), increasing with the angle, p(-v) = p(v) + 2 (mod 4), no
    trigonometry. Only orders directions; spans and comparisons below are all made in these units."""
    if y >= 0.0:
        return y / (x + y) if x >= 0.0 else 1.0 - x / (y - x)
    return 2.0 - y / (-x - y) if x < 0.0 else 3.0 + x / (x - y)


@numba.njit(cache=True, nogil=True, inline="always")
def _cyc(a):  # pragma: no cover - compiled
    """a in [0, 4)."""
    while a >= 4.0:
        a -= 4.0
    while a < 0.0:
        a += 4.0
    return a


@numba.njit(cache=True, nogil=True, inline="always")
def _half(a):  # pragma: no cover - compiled
    """a in (-2, 2]: a pseudo-angle difference, signed."""
    while a > 2.0:
        a -= 4.0
    while a <= -2.0:
        a += 4.0
    return a


@numba.njit(cache=True, nogil=True)
def _cast_sector(boxes, i, near, k, origins, j0, j1, ref, rel, inv, r_min, r_max, out):  # pragma: no cover - compiled
    """Rays j0..j1-1 of sim i (one origin) against boxes near[:k]. `rel` [j1 - j0]: the rays' direction
    pseudo-angles relative to the first ray's (`ref`), increasing; `inv` [j1 - j0, 2]: the reciprocals of their
    direction components. Each box is tested only on the rays within its angular span as seen from the origin (a
    convex box seen from outside spans less than half a turn; from inside or on its boundary, every ray). The
    spans' ends are found by binary search, so the cost is the rays each box covers, not rays x boxes."""
    ox, oy = origins[i, j0, 0], origins[i, j0, 1]
    g = j1 - j0
    for j in range(j0, j1):
        out[i, j] = r_max
    for q in range(k):
        m = near[q]
        x0, y0, x1, y1 = boxes[i, m, 0], boxes[i, m, 1], boxes[i, m, 2], boxes[i, m, 3]
        lo, hi = 0.0, 0.0
        if x0 <= ox <= x1 and y0 <= oy <= y1:
            lo_j, hi_j = 0, g
            spans = 1
        else:
            c = _pseudo_angle(0.5 * (x0 + x1) - ox, 0.5 * (y0 + y1) - oy)
            d0 = _half(_pseudo_angle(x0 - ox, y0 - oy) - c)
            d1 = _half(_pseudo_angle(x1 - ox, y0 - oy) - c)
            d2 = _half(_pseudo_angle(x0 - ox, y1 - oy) - c)
            d3 = _half(_pseudo_angle(x1 - ox, y1 - oy) - c)
            base = _cyc(c - ref)
            lo = base + min(min(d0, d1), min(d2, d3)) - _SECTOR_EPS
            hi = base + max(max(d0, d1), max(d2, d3)) + _SECTOR_EPS
            spans = 3
        for t in range(spans):
            if spans == 3:  # the span, and its copies one turn either side (it may cross +-pi)
                shift = (t - 1) * 4.0
                if hi + shift < rel[0] or lo + shift > rel[g - 1]:
                    continue  # this copy misses the sensor's beams: its search would find no ray
                lo_j = np.searchsorted(rel, lo + shift, side="left")
                hi_j = np.searchsorted(rel, hi + shift, side="right")
            for j in range(lo_j, hi_j):
                out[i, j0 + j] = _slab(boxes, i, m, ox, oy, inv[j, 0], inv[j, 1], r_min, r_max, out[i, j0 + j])


@numba.njit(cache=True, nogil=True)
def _cast_kernel(origins, dirs, boxes, counts, r_min, r_max, out):  # pragma: no cover - compiled
    n, rays = dirs.shape[0], dirs.shape[1]
    near = np.empty(boxes.shape[1], dtype=np.int64)  # the boxes within reach of the current origin
    rel = np.empty(rays)
    inv = np.empty((rays, 2))
    reach2 = (r_max + 1e-6) * (r_max + 1e-6)
    for i in range(n):
        if counts[i] <= BROAD_PHASE_MIN_BOXES:  # a few boxes (Gap-env): testing them all is cheaper
            for j in range(rays):
                out[i, j] = _first_hit(boxes, i, None, counts[i], origins[i, j, 0], origins[i, j, 1],
                                       dirs[i, j, 0], dirs[i, j, 1], r_min, r_max)
            continue
        j0 = 0
        while j0 < rays:  # one sensor at a time: a run of rays with one origin
            ox, oy = origins[i, j0, 0], origins[i, j0, 1]
            j1 = j0 + 1
            while j1 < rays and origins[i, j1, 0] == ox and origins[i, j1, 1] == oy:
                j1 += 1
            # broad phase: a box farther than r_max from the origin cannot be entered within r_max (the slab
            # entry distance is at least the point-box distance); the margin keeps rounding from dropping a
            # grazing box
            k = 0
            for m in range(counts[i]):
                ddx = max(boxes[i, m, 0] - ox, 0.0, ox - boxes[i, m, 2])
                ddy = max(boxes[i, m, 1] - oy, 0.0, oy - boxes[i, m, 3])
                if ddx * ddx + ddy * ddy <= reach2:
                    near[k] = m
                    k += 1
            ordered = j1 - j0 >= SECTOR_MIN_RAYS
            if ordered:  # each beam's direction relative to the first, in [0, 4): must increase along the sensor
                ref = _pseudo_angle(dirs[i, j0, 0], dirs[i, j0, 1])
                for j in range(j0, j1):
                    dx, dy = dirs[i, j, 0], dirs[i, j, 1]
                    inv[j - j0, 0] = 1.0 / (dx if dx != 0.0 else 1e-300)
                    inv[j - j0, 1] = 1.0 / (dy if dy != 0.0 else 1e-300)
                    rel[j - j0] = _cyc(_pseudo_angle(dx, dy) - ref)
                    if j > j0 and rel[j - j0] <= rel[j - j0 - 1]:
                        ordered = False
                        break
            if ordered:
                _cast_sector(boxes, i, near, k, origins, j0, j1, ref, rel[:j1 - j0], inv, r_min, r_max, out)
            else:
                for j in range(j0, j1):
                    out[i, j] = _first_hit(boxes, i, near, k, ox, oy, dirs[i, j, 0], dirs[i, j, 1], r_min, r_max)
            j0 = j1


def cast_rays(origins: np.ndarray, dirs: np.ndarray, boxes_2d: np.ndarray, counts: np.ndarray, r_min: float,
              r_max: float) -> np.ndarray:
    """Distance along each ray (origins [n, N, 2], unit directions [n, N, 2]) of sim i to the first of its first
    `counts[i]` boxes (`boxes_2d` [n, M, 4] as xmin, ymin, xmax, ymax) hit within [r_min, r_max], by the slab
    method; [n, N], r_max where nothing is hit, r_min for a ray starting inside a box. Compiled: one pass over the
    rays without the [n, N, M] temporaries a numpy version needs (40x slower on Corridor-env's ~25 boxes;
    tests/sim/test_lidar.py keeps that version as the kernel's oracle). In a sim with more than
    BROAD_PHASE_MIN_BOXES boxes each sensor (a run of rays with one origin) tests only the boxes within reach, and
    where its beams turn monotonically each such box only on the beams inside its angular span (half the kernel's
    time on Corridor-env: experiments/bench/lidar_kernel.py); every path computes the same bits."""
    out = np.empty(dirs.shape[:2])
    _cast_kernel(np.ascontiguousarray(origins, dtype=np.float64), np.ascontiguousarray(dirs, dtype=np.float64),
                 np.ascontiguousarray(boxes_2d, dtype=np.float64), np.ascontiguousarray(counts, dtype=np.int64),
                 float(r_min), float(r_max), out)
    return out


def ray_box_distances(origins: np.ndarray, dirs: np.ndarray, boxes_2d: np.ndarray, r_min: float,
                      r_max: float) -> np.ndarray:
    """`cast_rays` for one sim: rays [N, 2] against boxes [M, 4]; [N] distances."""
    boxes = np.asarray(boxes_2d, dtype=np.float64).reshape(-1, 4)
    return cast_rays(origins[None], dirs[None], boxes[None], np.array([len(boxes)]), r_min, r_max)[0]


class Lidar:
    """Both scanners of the base. `scan()` returns (noisy [2*n], noise-free [2*n]) ranges, front then rear."""

    def __init__(self, world: World, params: LidarParams) -> None:
        self.world = world
        self.p = params
        i = np.arange(params.n_beams)
        half = (params.n_beams - 1) / 2
        self.angles = (i - half) / max(half, 1) * params.fov_half_rad
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self._boxes_2d = np.zeros((0, 4))
        self.calibration = None

    def set_scene(self, boxes: tuple[Box, ...], scan_height_m: float) -> None:
        """Keep the boxes that cut the scan plane, as 2D rectangles."""
        rows = [(b.lo[0], b.lo[1], b.hi[0], b.hi[1]) for b in boxes if b.lo[2] <= scan_height_m <= b.hi[2]]
        self._boxes_2d = np.array(rows, dtype=np.float64).reshape(-1, 4)

    def beams(self, sensors: list[tuple[np.ndarray, float, float]]) -> tuple[np.ndarray, np.ndarray]:
        """World origins [2n, 2] and unit directions [2n, 2] of all beams, for (xy, heading, z) sensor poses."""
        origins = np.array([xy for xy, _, _ in sensors], dtype=np.float64)[None]
        headings = np.array([h for _, h, _ in sensors], dtype=np.float64)[None]
        o, d = self.beams_batched(origins, headings)
        return o[0], d[0]

    def beams_batched(self, origins: np.ndarray, headings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Beam origins and unit directions [n, k * n_beams, 2] for k sensors per sim (origins [n, k, 2], headings
        [n, k]), sensor after sensor."""
        c, s = np.cos(headings)[..., None], np.sin(headings)[..., None]  # [n, k, 1]
        dirs = np.stack([c * self._cos - s * self._sin, s * self._cos + c * self._sin], axis=-1)  # [n, k, beams, 2]
        n, k = headings.shape
        o = np.broadcast_to(origins[:, :, None, :], dirs.shape)
        return o.reshape(n, k * len(self.angles), 2), dirs.reshape(n, k * len(self.angles), 2)

    def ranges(self, sensors: list[tuple[np.ndarray, float, float]]) -> np.ndarray:
        """Noise-free ranges of all beams, front then rear."""
        p = self.p
        origins, dirs = self.beams(sensors)
        if p.backend == "analytic":
            return ray_box_distances(origins, dirs, self._boxes_2d, p.range_min_m, p.range_max_m)
        z = sensors[0][2]
        o3 = np.hstack([origins, np.full((len(origins), 1), z)])
        d3 = np.hstack([dirs, np.zeros((len(dirs), 1))])
        return self.world.ray_ranges(o3, d3, p.range_min_m, p.range_max_m)

    def add_noise(self, clean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Additive N(0, 0.015 m); with p = 0.025 a beam reads the maximum; clipped to [0, max] (SPEC §2)."""
        if not self.p.noise:
            return clean.copy()
        return self.noisy(clean, rng.standard_normal(clean.shape), rng.random(clean.shape))

    def noisy(self, clean: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """`add_noise` with its draws given (standard normals `z`, uniforms `u`, shaped like `clean`), for any batch
        shape."""
        p = self.p
        noisy = clean + z * p.noise_std_m
        noisy[u < p.dropout_prob] = p.range_max_m
        np.minimum(noisy, p.range_max_m, out=noisy)
        return np.maximum(noisy, 0.0, out=noisy)

    def calibrate(self, laser_offsets: tuple[tuple[float, float, float], ...]) -> np.ndarray:
        """Ranges of every beam to the calibration rectangle around base_link, robot at the origin (SPEC §4.1)."""
        x0, x1, y0, y1 = CALIB_RECT_M
        sensors = [(np.array(off[:2]), 0.0 if k == 0 else math.pi, off[2]) for k, off in enumerate(laser_offsets)]
        origins, dirs = self.beams(sensors)
        with np.errstate(divide="ignore"):
            tx = np.where(dirs[:, 0] > 0, (x1 - origins[:, 0]) / dirs[:, 0], (x0 - origins[:, 0]) / dirs[:, 0])
            ty = np.where(dirs[:, 1] > 0, (y1 - origins[:, 1]) / dirs[:, 1], (y0 - origins[:, 1]) / dirs[:, 1])
        self.calibration = np.minimum(np.abs(tx), np.abs(ty))
        return self.calibration

    def safety_distance(self, clean: np.ndarray) -> float:
        """d_sm = min over beams of (noise-free range - calibration range)."""
        return float(np.min(clean - self.calibration))
