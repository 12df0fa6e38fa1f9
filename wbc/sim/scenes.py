"""Scene generators: pure geometry from an RNG and keyword parameters (SPEC §5).

Nothing here imports pybullet. A :class:`Scene` is a list of axis-aligned boxes, a goal point, the rectangle the
HPF grid covers and the region the robot spawns in. `wbc.sim.world` turns the boxes into bodies; the LIDAR and the
HPF planner read the same boxes, so every consumer sees one geometry.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

# IKEA Kallax 4x4 (SPEC §5.1): 1.47 m wide, 0.39 m deep; shelf layer k sits at z = 0.037 + k * 0.355 m.
KALLAX_WIDTH_M = 1.47
KALLAX_DEPTH_M = 0.39
KALLAX_HEIGHT_M = 1.47
KALLAX_LAYER0_Z_M = 0.037
KALLAX_LAYER_PITCH_M = 0.355
KALLAX_OUTER_PANEL_M = 0.039
KALLAX_INNER_PANEL_M = 0.016
KALLAX_GOAL_LAYER = 3
# Goal x offset from the bookcase centre (HEAD params, SPEC §9 item 15) and its depth range (SPEC §5.1).
GOAL_X_OFFSET_M = 0.5325
GOAL_Y_BASE_M = 0.195
# The bookcases of Corridor-env stand against wall y = 0 at these x (SPEC §5.1).
CORRIDOR_BOOKCASE_X_M = (4.0, 12.0)
# Height of scene walls and blocks that nothing may pass over.
TALL_M = 3.0


@dataclass(frozen=True)
class Box:
    """An axis-aligned box, in metres, in the world frame."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    kind: str = "obstacle"  # obstacle | wall | bookcase | block; only used for colours and the HPF grid

    @property
    def center(self) -> tuple[float, float, float]:
        return tuple((a + b) / 2 for a, b in zip(self.lo, self.hi))

    @property
    def half_extents(self) -> tuple[float, float, float]:
        return tuple((b - a) / 2 for a, b in zip(self.lo, self.hi))


@dataclass(frozen=True)
class SpawnRegion:
    """Where and how the robot starts: uniform ranges (lo, hi) for base x, y, yaw and joints q1, q4."""

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float]
    q1: tuple[float, float]
    q4: tuple[float, float]

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Return (x, y, yaw, q1, q4)."""
        lo = np.array([self.x[0], self.y[0], self.yaw[0], self.q1[0], self.q4[0]])
        hi = np.array([self.x[1], self.y[1], self.yaw[1], self.q1[1], self.q4[1]])
        return rng.uniform(lo, hi)


@dataclass(frozen=True)
class Scene:
    """Everything a layout fixes: boxes, goal (x, y, z, yaw), HPF grid rectangle, spawn region."""

    boxes: tuple[Box, ...]
    goal: tuple[float, float, float, float]
    grid_bounds: tuple[float, float, float, float]  # x0, x1, y0, y1 of the HPF grid
    spawn: SpawnRegion
    goal_slots: tuple[tuple[float, float], ...] = ()  # bookcase x-ranges a new goal can be drawn on
    # the generator's drawn values that describe the layout ((name, value), ...; `GAP_FEATURES` for Gap-env), which
    # the evaluation can bin its episodes by (`wbc.evaluate bins=[...]`)
    features: tuple[tuple[str, float], ...] = ()

    def planner_boxes(self) -> list[Box]:
        """Boxes the HPF grid marks as obstacles: all but the corridor walls, which only the grid border stands for
        (SPEC §5.2 step 1)."""
        return [b for b in self.boxes if b.kind != "wall"]


def _check_range(name: str, rng_pair: tuple[float, float], minimum: float | None = None) -> tuple[float, float]:
    lo, hi = (float(v) for v in rng_pair)
    if not lo <= hi:
        raise ValueError(f"{name}: range min {lo} > max {hi}")
    if minimum is not None and lo < minimum:
        raise ValueError(f"{name}: min {lo} < {minimum}")
    return lo, hi


def _check_signs(what: str, p: object, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()) -> None:
    for name in positive:
        if not getattr(p, name) > 0:
            raise ValueError(f"{what}.{name}: {getattr(p, name)} must be positive")
    for name in non_negative:
        if not getattr(p, name) >= 0:
            raise ValueError(f"{what}.{name}: {getattr(p, name)} must be >= 0")


def _u(rng: np.random.Generator, pair: tuple[float, float]) -> float:
    return float(rng.uniform(pair[0], pair[1]))


def kallax(x0: float, y0: float, dividers: bool) -> list[Box]:
    """A Kallax standing at x in [x0, x0 + 1.47], y in [y0, y0 + 0.39], open towards +y.

    The lower three rows are one solid box (the robot never reaches into them: its arm plane is at z ~ 1.0-1.3 m);
    the goal row is open, with side panels, a back panel, a top plate and, if `dividers`, the three inner dividers.
    """
    x1, y1 = x0 + KALLAX_WIDTH_M, y0 + KALLAX_DEPTH_M
    floor_z = KALLAX_LAYER0_Z_M + KALLAX_GOAL_LAYER * KALLAX_LAYER_PITCH_M
    t, ti = KALLAX_OUTER_PANEL_M, KALLAX_INNER_PANEL_M
    boxes = [
        Box((x0, y0, 0.0), (x1, y1, floor_z), "bookcase"),
        Box((x0, y0, KALLAX_HEIGHT_M - t), (x1, y1, KALLAX_HEIGHT_M), "bookcase"),
        Box((x0, y0, floor_z), (x0 + t, y1, KALLAX_HEIGHT_M - t), "bookcase"),
        Box((x1 - t, y0, floor_z), (x1, y1, KALLAX_HEIGHT_M - t), "bookcase"),
        Box((x0 + t, y0, floor_z), (x1 - t, y0 + 0.01, KALLAX_HEIGHT_M - t), "bookcase"),
    ]
    if dividers:
        pitch = KALLAX_WIDTH_M / 4
        for k in (1, 2, 3):
            xc = x0 + k * pitch
            boxes.append(Box((xc - ti / 2, y0, floor_z), (xc + ti / 2, y1, KALLAX_HEIGHT_M - t), "bookcase"))
    return boxes


def goal_on_kallax(rng: np.random.Generator, x0: float, depth_range: tuple[float, float]) -> tuple[float, ...]:
    """Goal on the top open layer of the Kallax at x0 (SPEC §5.1): x fixed offset, y = 0.195 + U(depth_range)."""
    x = x0 + KALLAX_WIDTH_M / 2 + GOAL_X_OFFSET_M
    y = GOAL_Y_BASE_M + _u(rng, depth_range)
    z = KALLAX_LAYER0_Z_M + KALLAX_GOAL_LAYER * KALLAX_LAYER_PITCH_M
    yaw = -math.pi / 2 + _u(rng, (-0.4, 0.4))
    return (x, y, z, yaw)


# --------------------------------------------------------------------------------------------------- corridor


@dataclass(frozen=True)
class CorridorParams:
    """Corridor-env generator parameters (SPEC §5.1); lengths in metres, angles in radians."""

    length_m: tuple[float, float] = (14.0, 17.0)
    width_m: tuple[float, float] = (2.35, 3.2)
    wall_thickness_m: tuple[float, float] = (0.05, 0.3)
    wall_height_m: tuple[float, float] = (1.5, 1.51)
    wall_segment_m: tuple[float, float] = (0.3, 7.5)
    door_m: tuple[float, float] = (0.75, 2.5)
    room_wall_prob: float = 0.5
    room_wall_half_length_m: tuple[float, float] = (0.0, 3.0)
    shelf_length_m: tuple[float, float] = (0.3, 1.75)
    shelf_depth_m: tuple[float, float] = (0.05, 1.5)
    shelf_height_m: tuple[float, float] = (1.25, 1.5)
    shelf_gap_m: tuple[float, float] = (-0.5, 5.5)
    min_clearance_m: float = 1.25
    bookcase_keepout_m: float = 0.3
    bookcase_dividers: bool = True
    goal_depth_m: tuple[float, float] = (0.1, 0.19)
    spawn_range_x_m: float = 8.0
    spawn_end_margin_m: float = 0.6
    q1_range_rad: tuple[float, float] = (-2.8973, 2.8973)
    q4_range_rad: tuple[float, float] = (-2.7, -0.0698)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                _check_range(f"corridor.{f.name}", v)
        if self.length_m[0] < CORRIDOR_BOOKCASE_X_M[1] + KALLAX_WIDTH_M + 0.5:
            raise ValueError(f"corridor.length_m: min {self.length_m[0]} too short for the second bookcase")
        if self.width_m[0] < self.min_clearance_m:
            raise ValueError(f"corridor.width_m: min {self.width_m[0]} < min_clearance_m {self.min_clearance_m}")
        if not 0.0 <= self.room_wall_prob <= 1.0:
            raise ValueError(f"corridor.room_wall_prob: {self.room_wall_prob} not in [0, 1]")
        if self.wall_segment_m[0] <= 0 or self.door_m[0] < 0 or self.shelf_length_m[0] <= 0:
            raise ValueError("corridor.wall_segment_m/door_m/shelf_length_m must be positive")
        _check_signs("corridor", self, positive=("spawn_range_x_m", "min_clearance_m"),
                     non_negative=("bookcase_keepout_m", "spawn_end_margin_m"))


def _side_walls(rng: np.random.Generator, p: CorridorParams, length: float, width: float) -> list[Box]:
    boxes: list[Box] = []
    for side in (0, 1):
        x = 0.0
        while x < length:
            seg = min(_u(rng, p.wall_segment_m), length - x)
            t = _u(rng, p.wall_thickness_m)
            h = _u(rng, p.wall_height_m)
            y_in = 0.0 if side == 0 else width
            y_lo, y_hi = (y_in - t, y_in) if side == 0 else (y_in, y_in + t)
            boxes.append(Box((x, y_lo, 0.0), (x + seg, y_hi, h), "wall"))
            if rng.uniform() < p.room_wall_prob:
                # Two "room" walls perpendicular to the corridor, outside it, at the segment ends.
                half = _u(rng, p.room_wall_half_length_m)
                if half > 0:
                    y_out = y_lo if side == 0 else y_hi
                    ys = (y_out - 2 * half, y_out) if side == 0 else (y_out, y_out + 2 * half)
                    for xe in (x, x + seg - t):
                        boxes.append(Box((xe, ys[0], 0.0), (xe + t, ys[1], h), "wall"))
            x += seg + _u(rng, p.door_m)
    # End walls close the corridor, as the HPF grid border does.
    t = p.wall_thickness_m[1]
    h = p.wall_height_m[1]
    boxes.append(Box((-t, -t, 0.0), (0.0, width + t, h), "wall"))
    boxes.append(Box((length, -t, 0.0), (length + t, width + t, h), "wall"))
    return boxes


def _shelves(rng: np.random.Generator, p: CorridorParams, length: float, width: float,
             keepout: list[tuple[float, float]]) -> list[Box]:
    """Obstacles along both sides; each keeps `min_clearance_m` free to the opposite side (wall or obstacle,
    including opposite obstacles up to `min_clearance_m` before or after it along the corridor)."""
    # side, x0, x1, depth; the bookcases stand on side 0 and count for the clearance like any obstacle
    placed: list[tuple[int, float, float, float]] = [(0, a, b, KALLAX_DEPTH_M) for a, b in keepout]
    boxes: list[Box] = []
    for side in (0, 1):
        x = _u(rng, (0.0, max(p.shelf_gap_m[1], 0.0)))
        while x < length:
            ln = _u(rng, p.shelf_length_m)
            x0, x1 = max(x, 0.0), min(x + ln, length)
            blocked = side == 0 and any(x1 > a - p.bookcase_keepout_m and x0 < b + p.bookcase_keepout_m
                                        for a, b in keepout)
            if x1 - x0 > 0.05 and not blocked:
                # opposite obstacles within min_clearance along x count too, so that staggered obstacles leave a
                # diagonal passage as wide as a straight one (the base is 0.94 m long)
                c = p.min_clearance_m
                opposite = max((d for s, a, b, d in placed if s != side and a < x1 + c and b > x0 - c), default=0.0)
                cap = width - p.min_clearance_m - opposite
                depth = min(_u(rng, p.shelf_depth_m), cap)
                if depth > 0.02:
                    h = _u(rng, p.shelf_height_m)
                    y_lo, y_hi = (0.0, depth) if side == 0 else (width - depth, width)
                    boxes.append(Box((x0, y_lo, 0.0), (x1, y_hi, h), "obstacle"))
                    placed.append((side, x0, x1, depth))
            x += ln + _u(rng, p.shelf_gap_m)
    return boxes


def corridor(rng: np.random.Generator, p: CorridorParams) -> Scene:
    """A new Corridor-env layout (SPEC §5.1)."""
    length = _u(rng, p.length_m)
    width = _u(rng, p.width_m)
    slots = tuple((x0, x0 + KALLAX_WIDTH_M) for x0 in CORRIDOR_BOOKCASE_X_M)
    boxes = _side_walls(rng, p, length, width)
    for x0, _ in slots:
        boxes += kallax(x0, 0.0, p.bookcase_dividers)
    boxes += _shelves(rng, p, length, width, list(slots))
    goal_x0 = slots[int(rng.integers(len(slots)))][0]
    goal = goal_on_kallax(rng, goal_x0, p.goal_depth_m)
    return Scene(tuple(boxes), goal, (0.0, length, 0.0, width), corridor_spawn(p, goal, length, width), slots)


def corridor_spawn(p: CorridorParams, goal: tuple[float, ...], length: float, width: float) -> SpawnRegion:
    """Spawn rule (SPEC §5.1): x ~ U(x_goal -/+ 8 m) inside the corridor, y = W/2, any yaw, q1, q4 ~ U(limits)."""
    m = p.spawn_end_margin_m
    x_lo = float(np.clip(goal[0] - p.spawn_range_x_m, m, length - m))
    x_hi = float(np.clip(goal[0] + p.spawn_range_x_m, m, length - m))
    return SpawnRegion((x_lo, x_hi), (width / 2, width / 2), (-math.pi, math.pi), p.q1_range_rad, p.q4_range_rad)


def corridor_new_goal(rng: np.random.Generator, p: CorridorParams, scene: Scene) -> Scene:
    """Same layout, a new goal on one of its bookcases (re-randomisation without a new corridor)."""
    goal_x0 = scene.goal_slots[int(rng.integers(len(scene.goal_slots)))][0]
    goal = goal_on_kallax(rng, goal_x0, p.goal_depth_m)
    _, length, _, width = scene.grid_bounds
    return dataclasses.replace(scene, goal=goal, spawn=corridor_spawn(p, goal, length, width))


# --------------------------------------------------------------------------------------------------- gap


# Narrowest tunnel the arm can be inserted into with the base at the mouth: 0.22 m, found by searching (q1, q4, base x)
# for a collision-free insertion with pybullet_data's panda.urdf (tests/sim/test_scenes.py), plus 1 cm.
MIN_TUNNEL_WIDTH_M = 0.23


@dataclass(frozen=True)
class GapParams:
    """Gap-env parameters (SPEC §5.4). Train: fixed tunnel; test: ranges for width, length and goal placement."""

    tunnel_center_x_m: float = 5.225
    tunnel_width_m: tuple[float, float] = (0.35, 0.35)
    tunnel_length_m: tuple[float, float] = (1.0, 1.0)
    tunnel_y0_m: float = 0.05
    block_width_m: float = 0.8
    goal_depth_m: tuple[float, float] | None = None  # depth from the mouth; None = train rule 0.195 + U(0.1, 0.19)
    goal_lateral_m: tuple[float, float] = (0.0425, 0.0425)
    goal_train_depth_m: tuple[float, float] = (0.1, 0.19)
    max_reach_depth_m: float = 0.76  # deepest goal the EE reaches with the base at the mouth (SPEC §5.4)
    spawn_xy_noise_m: float = 0.01
    spawn_yaw_noise_rad: float = math.radians(1.0)
    spawn_x_m: float = 5.0
    spawn_y_m: float = 3.0
    q1_noise_rad: float = math.radians(5.0)
    q4_range_rad: tuple[float, float] = (-2.7, -0.0698)
    grid_bounds_m: tuple[float, float, float, float] = (3.0, 7.5, -0.5, 4.0)  # SPEC §9 item 13
    # share of layouts that are Gap-env-train's tunnel and goal rule instead of draws from the ranges above (a mixture,
    # beyond the paper: randomised tunnels that keep the training layout in the draw); 0 draws no extra number
    train_layout_prob: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.train_layout_prob <= 1.0:
            raise ValueError(f"gap.train_layout_prob: {self.train_layout_prob} is not a probability in [0, 1]")
        for name in ("tunnel_width_m", "tunnel_length_m", "goal_lateral_m", "goal_train_depth_m", "q4_range_rad"):
            _check_range(f"gap.{name}", getattr(self, name))
        if self.goal_depth_m is not None:
            _check_range("gap.goal_depth_m", self.goal_depth_m, minimum=0.0)
        if self.tunnel_width_m[0] < MIN_TUNNEL_WIDTH_M:
            raise ValueError(f"gap.tunnel_width_m: min {self.tunnel_width_m[0]} m is narrower than the arm "
                             f"({MIN_TUNNEL_WIDTH_M} m)")
        if self.tunnel_length_m[0] <= 0:
            raise ValueError(f"gap.tunnel_length_m: min {self.tunnel_length_m[0]} must be positive")
        if self.goal_depth_m is not None and self.goal_depth_m[0] > self.max_reach_depth_m:
            raise ValueError(f"gap.goal_depth_m: min {self.goal_depth_m[0]} m is beyond the arm's reach "
                             f"({self.max_reach_depth_m} m)")
        half = self.tunnel_width_m[0] / 2
        if max(abs(v) for v in self.goal_lateral_m) >= half:
            raise ValueError(f"gap.goal_lateral_m: {self.goal_lateral_m} puts the goal outside the tunnel")
        _check_signs("gap", self, positive=("block_width_m", "max_reach_depth_m"),
                     non_negative=("spawn_xy_noise_m", "spawn_yaw_noise_rad", "q1_noise_rad"))
        x0, x1, y0, y1 = self.grid_bounds_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"gap.grid_bounds_m: {self.grid_bounds_m} is empty")


def gap(rng: np.random.Generator, p: GapParams) -> Scene:
    """A Gap-env layout: two tall blocks forming a tunnel open towards +y, the goal inside it (SPEC §5.4).

    The test variant draws width, length and goal placement; goals deeper than the arm can reach from the tunnel
    mouth are rejected and redrawn (a bounded loop: the parameter check guarantees an admissible depth exists).
    With `train_layout_prob` > 0, that share of layouts is Gap-env-train's (its tunnel, lateral offset and goal rule).
    """
    if p.train_layout_prob > 0.0 and rng.random() < p.train_layout_prob:
        p = _gap_train_layout(p)
    w = _u(rng, p.tunnel_width_m)
    ln = _u(rng, p.tunnel_length_m)
    xc, y0 = p.tunnel_center_x_m, p.tunnel_y0_m
    mouth = y0 + ln
    boxes = [
        Box((xc - w / 2 - p.block_width_m, y0, 0.0), (xc - w / 2, mouth, TALL_M), "block"),
        Box((xc + w / 2, y0, 0.0), (xc + w / 2 + p.block_width_m, mouth, TALL_M), "block"),
        # Back wall x in [4.5, 6.5], y in [-0.2, 0.0] for the train layout; an obstacle on the HPF grid too.
        Box((xc - 0.725, y0 - 0.25, 0.0), (xc + 1.275, y0 - 0.05, TALL_M), "block"),
    ]
    boxes += kallax(4.0, 0.0, dividers=False)
    lateral = _u(rng, p.goal_lateral_m)
    lateral = float(np.clip(lateral, -w / 2 + 0.02, w / 2 - 0.02))
    if p.goal_depth_m is None:
        y = GOAL_Y_BASE_M + _u(rng, p.goal_train_depth_m)
    else:
        lo, hi = p.goal_depth_m[0], min(p.goal_depth_m[1], p.max_reach_depth_m, ln)
        y = mouth - _u(rng, (lo, max(lo, hi)))
    goal = (xc + lateral, y, KALLAX_LAYER0_Z_M + KALLAX_GOAL_LAYER * KALLAX_LAYER_PITCH_M,
            -math.pi / 2 + _u(rng, (-0.1, 0.1)))
    n = p.spawn_xy_noise_m
    spawn = SpawnRegion((p.spawn_x_m - n, p.spawn_x_m + n), (p.spawn_y_m - n, p.spawn_y_m + n),
                        (-math.pi / 2 - p.spawn_yaw_noise_rad, -math.pi / 2 + p.spawn_yaw_noise_rad),
                        (-p.q1_noise_rad, p.q1_noise_rad), p.q4_range_rad)
    features = (("tunnel_width_m", w), ("tunnel_length_m", ln), ("goal_depth_m", mouth - y),
                ("goal_lateral_m", goal[0] - xc))
    return Scene(tuple(boxes), goal, p.grid_bounds_m, spawn, features=tuple((k, float(v)) for k, v in features))


def _gap_train_layout(p: GapParams) -> GapParams:
    """`p` with Gap-env-train's tunnel, lateral offset and goal rule (its noises, spawn and grid kept)."""
    t = GapParams()
    return dataclasses.replace(p, tunnel_width_m=t.tunnel_width_m, tunnel_length_m=t.tunnel_length_m,
                               goal_depth_m=None, goal_lateral_m=t.goal_lateral_m,
                               goal_train_depth_m=t.goal_train_depth_m, train_layout_prob=0.0)


GAP_FEATURES = ("tunnel_width_m", "tunnel_length_m", "goal_depth_m", "goal_lateral_m")
"""What a Gap-env layout records about itself: the tunnel's width and length, the goal's depth from the tunnel mouth
and its lateral offset from the tunnel's centre line (m)."""

GAP_TEST = dict(tunnel_width_m=(0.30, 0.45), tunnel_length_m=(0.8, 1.2), goal_depth_m=(0.55, 0.75),
                goal_lateral_m=(-0.05, 0.05))
"""Gap-env-test ranges (SPEC §5.4 proposal)."""
