"""The one owner of a PyBullet client: scene boxes, the robot's kinematic bodies (built, posed and queried through
the small body API below), collision queries, the optional PyBullet ray query, rendering.

Every env makes its own `World` (one DIRECT client each, no global client). Nothing is ever dynamically stepped:
the robot is kinematic (SPEC §1: fixed base moved by velocity resets, arm joints tracking velocity targets with
force 1e10), so the world only needs poses written and collision detection run.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
from collections.abc import Callable

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils import bullet_client

from wbc.sim.scenes import Box

# Collision groups: scene bodies are group 1, robot bodies group 2. Robot bodies collide with the scene only;
# the few robot-robot pairs that count (SPEC §1 self-collision) are enabled one by one.
SCENE_GROUP = 1
ROBOT_GROUP = 2

_COLOURS = {
    "wall": (0.75, 0.75, 0.72, 1.0),
    "obstacle": (0.55, 0.42, 0.30, 1.0),
    "bookcase": (0.92, 0.92, 0.90, 1.0),
    "block": (0.45, 0.55, 0.70, 1.0),
}


@contextlib.contextmanager
def _silenced_stdout():
    """PyBullet's C code prints 'argv[0]=' on every connect; keep it off stdout (where JSON results go)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


# PyBullet frees neither a removed body's memory nor a collision or visual shape's (removeCollisionShape included;
# measured: ~0.1 MiB per Corridor-env layout, whose obstacles have sizes of their own), which over a long training
# run grows each sim's client by gigabytes. Every this many new layouts the world is emptied with resetSimulation,
# which does free it, and its bodies are built again in their first order (so they get their first ids back).
FRESH_START_EVERY = 200

# Scene boxes per PyBullet body (`World.set_boxes`): `createMultiBody` silently drops links past its 127th
# (measured: 128 links build a body whose last link has no state), so a scene is split into bodies of at most this many.
SCENE_LINKS_PER_BODY = 100


class World:
    """A PyBullet DIRECT client with the scene's boxes addressed as one group. The robot's bodies and markers are
    made by builders (`build`), which run again after each fresh start of the client (`FRESH_START_EVERY`)."""

    def __init__(self) -> None:
        with _silenced_stdout():
            self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.client.setGravity(0, 0, 0)
        self._scene_bodies: list[int] = []
        self._shapes: dict[tuple, tuple[int, int]] = {}
        self._builders: list[Callable[[], None]] = []
        self.fresh_start_every = FRESH_START_EVERY
        self._layouts = 0  # scenes set since the client was last emptied
        self.fresh_starts = 0

    def build(self, builder: Callable[[], None]) -> None:
        """Run `builder()` (it makes bodies in this world) now, and again after every fresh start, in order."""
        self._builders.append(builder)
        builder()

    def _fresh_start(self) -> None:
        c = self.client
        c.resetSimulation()
        c.setGravity(0, 0, 0)
        self._scene_bodies, self._shapes, self._layouts = [], {}, 0
        self.fresh_starts += 1
        for builder in self._builders:
            builder()

    # ------------------------------------------------------------------ scene
    def set_boxes(self, boxes: tuple[Box, ...]) -> None:
        """Replace the scene by these boxes (static, in the scene collision group). They are built as the fixed links
        of a few bodies (`SCENE_LINKS_PER_BODY` each) whose bases sit at the origin without a shape of their own, so
        that each box's world pose is its centre exactly. A `createMultiBody` call costs about the same whatever it
        holds, so a Corridor-env layout of ~40 boxes goes from ~40 calls to one (6.4 -> 1.4 ms per layout alone on
        the EPYC; docs/world.md)."""
        c = self.client
        if self._layouts >= self.fresh_start_every:
            self._fresh_start()
        self._layouts += 1
        for b in self._scene_bodies:
            c.removeBody(b)
        self._scene_bodies = []
        shapes = []
        for box in boxes:
            he = tuple(round(v, 6) for v in box.half_extents)
            key = (he, box.kind)
            if key not in self._shapes:
                col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=he)
                vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=he, rgbaColor=_COLOURS[box.kind])
                self._shapes[key] = (col, vis)
            shapes.append(self._shapes[key])
        for first in range(0, len(boxes), SCENE_LINKS_PER_BODY):
            part = range(first, min(len(boxes), first + SCENE_LINKS_PER_BODY))
            n = len(part)
            body = c.createMultiBody(
                baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1, basePosition=(0.0, 0.0, 0.0),
                linkMasses=[0.0] * n, linkCollisionShapeIndices=[shapes[i][0] for i in part],
                linkVisualShapeIndices=[shapes[i][1] for i in part], linkPositions=[boxes[i].center for i in part],
                linkOrientations=[(0.0, 0.0, 0.0, 1.0)] * n, linkInertialFramePositions=[(0.0, 0.0, 0.0)] * n,
                linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * n, linkParentIndices=[0] * n,
                linkJointTypes=[pybullet.JOINT_FIXED] * n, linkJointAxis=[(0.0, 0.0, 1.0)] * n)
            for link in range(n):
                c.setCollisionFilterGroupMask(body, link, SCENE_GROUP, SCENE_GROUP | ROBOT_GROUP)
            self._scene_bodies.append(body)

    def scene_box_index(self, body: int, link: int) -> int | None:
        """The position in the last `set_boxes` call of the box that is this link of a scene body; None for any
        other body."""
        try:
            k = self._scene_bodies.index(body)
        except ValueError:
            return None
        return k * SCENE_LINKS_PER_BODY + link if link >= 0 else None

    def link_name(self, body: int, link: int) -> str:
        """A body's link name (link -1: its base link's)."""
        c = self.client
        return (c.getBodyInfo(body)[0] if link < 0 else c.getJointInfo(body, link)[12]).decode()

    # ------------------------------------------------------------------ kinematic bodies (the robot model's)
    def load_urdf(self, path: str) -> int:
        """A fixed-base body from pybullet_data (or an absolute path)."""
        return self.client.loadURDF(path, [0, 0, 0], useFixedBase=True)

    def add_box_body(self, base: tuple[tuple[float, float, float], tuple[float, float, float]],
                     links: list[tuple[tuple[float, float, float], tuple[float, float, float]]],
                     rgba: tuple[float, float, float, float], z_m: float) -> int:
        """A massless body of boxes: `base` = (size, collision offset), `links` = [(size, centre)] fixed to it."""
        c = self.client

        def shapes(size, offset):
            he = [v / 2 for v in size]
            return (c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=he, collisionFramePosition=offset),
                    c.createVisualShape(pybullet.GEOM_BOX, halfExtents=he, rgbaColor=rgba, visualFramePosition=offset))

        base_col, base_vis = shapes(*base)
        link_shapes = [shapes(size, (0.0, 0.0, 0.0)) for size, _ in links]
        n = len(links)
        return c.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=base_col, baseVisualShapeIndex=base_vis,
            basePosition=[0, 0, z_m], baseInertialFramePosition=[0, 0, 0],
            linkMasses=[0.0] * n, linkCollisionShapeIndices=[s[0] for s in link_shapes],
            linkVisualShapeIndices=[s[1] for s in link_shapes], linkPositions=[centre for _, centre in links],
            linkOrientations=[[0, 0, 0, 1]] * n, linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=[0] * n,
            linkJointTypes=[pybullet.JOINT_FIXED] * n, linkJointAxis=[[0, 0, 1]] * n)

    def make_robot_bodies(self, bodies: tuple[int, ...], self_collision: list[tuple[int, int, int, int]]) -> None:
        """Put every link of `bodies` in the robot group (they collide with the scene only), then enable the listed
        (bodyA, bodyB, linkA, linkB) robot-robot pairs."""
        c = self.client
        for body in bodies:
            for link in range(-1, c.getNumJoints(body)):
                c.setCollisionFilterGroupMask(body, link, ROBOT_GROUP, SCENE_GROUP)
        for a, b, la, lb in self_collision:
            c.setCollisionFilterPair(a, b, la, lb, 1)

    def inertial_offset(self, body: int) -> np.ndarray:
        """Where PyBullet places `body`'s base frame relative to its URDF frame (its inertial frame position)."""
        return np.array(self.client.getDynamicsInfo(body, -1)[3])

    def set_pose(self, body: int, xyz: tuple[float, float, float], yaw: float) -> None:
        self.client.resetBasePositionAndOrientation(body, xyz, (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))

    def set_joint(self, body: int, joint: int, q: float) -> None:
        self.client.resetJointState(body, joint, q)

    def link_frame(self, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position [3] and rotation matrix [3, 3] of a link's frame (forward kinematics)."""
        state = self.client.getLinkState(body, link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(self.client.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def num_links(self, body: int) -> int:
        return self.client.getNumJoints(body)

    def has_collision_shape(self, body: int, link: int) -> bool:
        return len(self.client.getCollisionShapeData(body, link)) > 0

    def link_aabb(self, body: int, link: int) -> tuple[float, ...]:
        """(xmin, ymin, zmin, xmax, ymax, zmax) of a link."""
        lo, hi = self.client.getAABB(body, link)
        return (*lo, *hi)

    def distance(self, body_a: int, body_b: int, link_b: int, max_dist_m: float) -> float:
        """Smallest distance between `body_a` and link `link_b` of `body_b`, capped at `max_dist_m`."""
        pts = self.client.getClosestPoints(body_a, body_b, max_dist_m, linkIndexB=link_b)
        return min((pt[8] for pt in pts), default=max_dist_m)

    def add_marker(self, radius_m: float, rgba: tuple[float, float, float, float]) -> int:
        """A visual-only sphere (no collision shape: rays and contacts ignore it)."""
        c = self.client
        vis = c.createVisualShape(pybullet.GEOM_SPHERE, radius=radius_m, rgbaColor=rgba)
        return c.createMultiBody(0.0, -1, vis, (0.0, 0.0, -5.0))

    def move(self, body: int, position: tuple[float, float, float]) -> None:
        self.client.resetBasePositionAndOrientation(body, position, (0.0, 0.0, 0.0, 1.0))

    # ------------------------------------------------------------------ queries
    def contacts(self, bodies: tuple[int, ...], margin_m: float = 0.0) -> list[tuple[int, int, int, int]]:
        """Run collision detection once and return (bodyA, linkA, bodyB, linkB) of every contact of `bodies`
        whose signed distance is below `margin_m` (0 = touching or penetrating)."""
        c = self.client
        c.performCollisionDetection()
        out = []
        for body in bodies:
            for pt in c.getContactPoints(bodyA=body):
                if pt[8] < margin_m:
                    out.append((pt[1], pt[3], pt[2], pt[4]))
        return out

    def clearance(self, bodies: tuple[int, ...], max_dist_m: float) -> float:
        """Smallest signed distance between `bodies` and the scene, capped at `max_dist_m` (negative: penetration)."""
        c = self.client
        best = max_dist_m
        for body in bodies:
            for other in self._scene_bodies:
                for pt in c.getClosestPoints(body, other, max_dist_m):
                    best = min(best, pt[8])
        return best

    def ray_ranges(self, origins: np.ndarray, directions: np.ndarray, r_min: float, r_max: float) -> np.ndarray:
        """PyBullet ray batch from origin + r_min * d to origin + r_max * d against scene bodies only.

        Returns the distance from the origin to the hit (r_max when nothing is hit), shape [N].
        """
        start = origins + r_min * directions
        end = origins + r_max * directions
        hits = self.client.rayTestBatch(start, end, 1, collisionFilterMask=SCENE_GROUP)
        frac = np.fromiter((h[2] if h[0] >= 0 else 1.0 for h in hits), dtype=np.float64, count=len(hits))
        return r_min + frac * (r_max - r_min)

    # ------------------------------------------------------------------ rendering
    def render(self, target: tuple[float, float, float], width: int, height: int, distance_m: float = 3.5,
               yaw_deg: float = 45.0, pitch_deg: float = -50.0) -> np.ndarray:
        """An RGB image [H, W, 3] from TinyRenderer (works without a display)."""
        c = self.client
        view = c.computeViewMatrixFromYawPitchRoll(target, distance_m, yaw_deg, pitch_deg, 0.0, 2)
        proj = c.computeProjectionMatrixFOV(60.0, width / height, 0.05, 40.0)
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        if self.client is not None:
            try:
                self.client.disconnect()
            except pybullet.error:
                pass
            self.client = None
