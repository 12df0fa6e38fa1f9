"""The mobile manipulator: a kinematic omnidirectional base carrying a Panda held planar (SPEC §1, §3, §4.4).

State is kept in numpy (base pose and commanded velocities, the two actuated joints); PyBullet only holds the
poses for collision queries and rendering. Arm forward kinematics is planar and analytic (both actuated joint axes
are vertical); its constants are read off the Panda URDF once at construction, and a test checks them against
PyBullet's own link states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from wbc.sim.world import World

# Chassis collision box of the Ridgeback (SPEC §1, measured from the reference URDF), base_link at z = 0.08 m.
CHASSIS_SIZE_M = (0.938, 0.796, 0.28)
BASE_Z_M = 0.08
ARM_MOUNT_M = (0.317, 0.0, 0.723)  # panda_link0 relative to base_link (SPEC §1)
PEDESTAL_SIZE_M = (0.24, 0.24, 0.443)  # column between chassis top and the arm mount (mid_mount -> link0)
RACK_SIZE_M = (0.04, 0.45, 0.9)
RACK_CENTER_M = (ARM_MOUNT_M[0] - 0.34, 0.0, 0.28 + 0.45)  # 0.34 m behind mid_mount, z 0.28..1.18 above base_link
LASER_OFFSETS_M = ((0.3932, 0.0, 0.233), (-0.3932, 0.0, 0.233))  # front (facing +x), rear (facing -x)
# Fixed arm joints (SPEC §1): joints 1..7; entries 0 and 3 are the actuated q1, q4 and are overwritten.
FIXED_ARM_Q = (math.pi, math.pi / 2, math.pi / 2, 0.0, -math.pi / 2, math.pi, math.pi / 4)
Q1_INDEX, Q4_INDEX = 0, 3
EE_LINK = 11  # panda_grasptarget of pybullet_data's panda.urdf (SPEC §1 measurement)
# Links that count for collisions (SPEC §1): panda_link1..7, hand, fingers; and the chassis/pedestal.
PANDA_COLLISION_LINKS = (0, 1, 2, 3, 4, 5, 6, 8, 9, 10)
# Self-collision pairs that stay enabled: camera rack vs link5, link6, link7, hand, fingers.
RACK_SELF_COLLISION_LINKS = (4, 5, 6, 8, 9, 10)
BASE_RGBA = (0.2, 0.2, 0.22, 1.0)


JOINT_LIMIT_MODES = ("clamp", "terminate")
CLAMP_MODES = ("clip_cmd", "pybullet_only")


@dataclass(frozen=True)
class RobotParams:
    """Kinematic limits (SPEC §1, §3). Joint order is (q1, q4)."""

    dt_s: float = 0.04
    base_speed_max_mps: float = 0.1
    base_yaw_rate_max_radps: float = 0.2
    base_acc_max: tuple[float, float, float] = (0.15, 0.15, 0.3)  # m/s^2, m/s^2, rad/s^2
    joint_speed_max_radps: float = 0.5
    joint_acc_max_radps2: float = 0.8
    joint_lower_rad: tuple[float, float] = (-2.8973, -2.7)
    joint_upper_rad: tuple[float, float] = (2.8973, -0.0698)
    n_bins: int = 5
    base_acc_noise: float = 0.001  # std of the multiplicative actuation noise N(1, s)
    joint_acc_noise: float = 1e-4
    joint_limit_mode: str = "clamp"  # clamp | terminate
    clamp_mode: str = "clip_cmd"  # clip_cmd (SPEC §4.4 proposal) | pybullet_only (reference: stop, keep wind-up)
    clamp_eps_rad: float = 0.01
    joint_limit_tol_rad: float = 1e-3  # baseline: a joint this close to a limit terminates the episode
    collision_margin_m: float = 0.0
    # beyond the paper: with clip_cmd clamping, q4 is also kept above the arm's self-collision boundary for the
    # current q1 (mapped with PyBullet when the robot is built), so the arm cannot fold onto its own rack
    self_collision_floor: bool = False

    def __post_init__(self) -> None:
        if self.joint_limit_mode not in JOINT_LIMIT_MODES:
            raise ValueError(f"joint_limit_mode: {self.joint_limit_mode!r} not in {JOINT_LIMIT_MODES}")
        if self.clamp_mode not in CLAMP_MODES:
            raise ValueError(f"clamp_mode: {self.clamp_mode!r} not in {CLAMP_MODES}")
        if self.dt_s <= 0:
            raise ValueError(f"dt_s: {self.dt_s} must be positive")
        if self.n_bins < 2:
            raise ValueError(f"n_bins: {self.n_bins} must be >= 2")
        for i, (lo, hi) in enumerate(zip(self.joint_lower_rad, self.joint_upper_rad)):
            if not lo + 2 * self.clamp_eps_rad < hi:
                raise ValueError(f"joint_lower_rad/joint_upper_rad: joint {i} range [{lo}, {hi}] is empty")
        if self.clamp_eps_rad < 0 or self.collision_margin_m < 0:
            raise ValueError("clamp_eps_rad and collision_margin_m must be >= 0")
        if self.self_collision_floor and not (self.joint_limit_mode == "clamp" and self.clamp_mode == "clip_cmd"):
            raise ValueError("self_collision_floor: needs joint_limit_mode clamp with clamp_mode clip_cmd")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi), elementwise (the same operations as `_wrap`)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class RobotState:
    """The kinematic state of `n` robots as arrays, one row per sim: base pose (x, y, yaw), commanded base velocity
    (vx, vy, w) in the base frame, joints (q1, q4), the internal commanded joint velocity and the realised one."""

    FIELDS = ("pose", "base_vel", "q", "q_vel_cmd", "q_vel")

    def __init__(self, n: int) -> None:
        self.n = n
        self.pose = np.zeros((n, 3))
        self.base_vel = np.zeros((n, 3))
        self.q = np.zeros((n, 2))
        self.q_vel_cmd = np.zeros((n, 2))
        self.q_vel = np.zeros((n, 2))


@dataclass(frozen=True)
class Piece:
    """A collision shape of the robot bounded by a rectangle in one of its planar frames, with its height range."""

    frame: str  # base | mount (link0, turns with the base) | upper (turns with q1) | fore (turns with q1 and q4)
    center: tuple[float, float]  # in the frame
    half: tuple[float, float]
    z: tuple[float, float]
    rack_pair: bool = False  # one of the self-collision links that can touch the camera rack


class Kinematics:
    """Everything about the robot that is arithmetic, for `n` sims at once: integrating an action, the planar arm's
    forward kinematics, sensor poses, and the conservative test that tells whether a contact is possible at all
    (PyBullet is asked only then)."""

    def __init__(self, p: RobotParams, u1: np.ndarray, u2: np.ndarray, q4_sign: float, heading_offset: float,
                 pieces: tuple[Piece, ...], rack: Piece) -> None:
        self.p = p
        self.u1, self.u2 = np.asarray(u1, dtype=np.float64), np.asarray(u2, dtype=np.float64)
        self.q4_sign, self.heading_offset = q4_sign, heading_offset
        bins = np.linspace(-1.0, 1.0, p.n_bins)
        # velocity increment of each bin: linspace(-tau a_max, +tau a_max, n_bins) (SPEC §3), [5 dims, n_bins]
        self.dv = np.array([[float(b * a * p.dt_s) for b in bins]
                            for a in (*p.base_acc_max, p.joint_acc_max_radps2, p.joint_acc_max_radps2)])
        self.noise_std = np.array([p.base_acc_noise] * 2 + [p.joint_acc_noise] * 2)
        self.lower, self.upper = np.array(p.joint_lower_rad), np.array(p.joint_upper_rad)
        self.clip_cmd = p.joint_limit_mode == "clamp" and p.clamp_mode == "clip_cmd"
        self.q4_floor: tuple[np.ndarray, np.ndarray] | None = None  # (q1 grid, lowest safe q4): Robot sets it
        self.rack_clearance: RackClearance | None = None  # the arm-rack distance bound: Robot sets it
        self.pieces, self.rack = pieces, rack
        frames = ("base", "mount", "upper", "fore")
        self._piece_frame = np.array([frames.index(pc.frame) for pc in pieces])
        self._piece_c = np.array([pc.center for pc in pieces])
        self._piece_h = np.array([pc.half for pc in pieces])
        self._piece_z = np.array([pc.z for pc in pieces])
        self._rack_pairs = np.array([pc.rack_pair for pc in pieces])
        r = rack
        self._rack_box = np.array([r.center[0] - r.half[0], r.center[1] - r.half[1], r.z[0],
                                   r.center[0] + r.half[0], r.center[1] + r.half[1], r.z[1]])  # in the base frame

    # ------------------------------------------------------------------ dynamics
    def integrate(self, s: RobotState, actions: np.ndarray, noise_z: np.ndarray | None,
                  rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        """Integrate one action per sim (bins [n, 5]: base x, y, yaw in the base frame, q1, q4) over one step; with
        `noise_z` ([n, 4] standard normals) the increments get the multiplicative actuation noise (SPEC §3).

        Returns [n] bools: in `terminate` mode, an actuated joint came within `joint_limit_tol_rad` of a limit.
        """
        p = self.p
        dvx, dvy, dw = self.dv[0][actions[:, 0]], self.dv[1][actions[:, 1]], self.dv[2][actions[:, 2]]
        dq1, dq4 = self.dv[3][actions[:, 3]], self.dv[4][actions[:, 4]]
        if noise_z is not None:
            m = 1.0 + noise_z * self.noise_std
            dvx, dvy, dw, dq1, dq4 = dvx * m[:, 0], dvy * m[:, 0], dw * m[:, 1], dq1 * m[:, 2], dq4 * m[:, 3]
        bv, pose = s.base_vel[rows], s.pose[rows]
        vx, vy = bv[:, 0] + dvx, bv[:, 1] + dvy
        speed = np.hypot(vx, vy)
        vmax = p.base_speed_max_mps
        over = speed > vmax
        if over.any():
            vx = np.where(over, vx * vmax / np.where(over, speed, 1.0), vx)
            vy = np.where(over, vy * vmax / np.where(over, speed, 1.0), vy)
        wmax = p.base_yaw_rate_max_radps
        w = np.minimum(np.maximum(bv[:, 2] + dw, -wmax), wmax)
        x, y, yaw = pose[:, 0], pose[:, 1], pose[:, 2]
        cy, sy = np.cos(yaw), np.sin(yaw)
        dt = p.dt_s
        nx, ny, nyaw = x + (cy * vx - sy * vy) * dt, y + (sy * vx + cy * vy) * dt, wrap(yaw + w * dt)
        bv[:, 0], bv[:, 1], bv[:, 2] = vx, vy, w  # bv and pose are views of the state's rows
        pose[:, 0], pose[:, 1], pose[:, 2] = nx, ny, nyaw

        qdmax = p.joint_speed_max_radps
        q_old = s.q[rows].copy()
        qd = s.q_vel_cmd[rows].copy()
        qd[:, 0] += dq1
        qd[:, 1] += dq4
        qd = np.minimum(np.maximum(qd, -qdmax), qdmax)
        lo, hi = self.lower, self.upper
        if self.clip_cmd:
            eps = p.clamp_eps_rad
            # clip the commanded velocity so the joint stops at [lo + eps, hi - eps] (SPEC §4.4)
            qd = np.minimum(np.maximum(qd, (lo + eps - q_old) / dt), (hi - eps - q_old) / dt)
            q_new = q_old + qd * dt
            if self.q4_floor is not None:
                qd, q_new = self._above_floor(q_old, qd, q_new, dt)
            limit_hit = np.zeros(len(q_old), dtype=bool)
        else:
            q_new = np.minimum(np.maximum(q_old + qd * dt, lo), hi)  # the joint stops at its limit; the command winds up
            if p.joint_limit_mode == "terminate":
                tol = p.joint_limit_tol_rad
                limit_hit = ((q_new <= lo + tol) | (q_new >= hi - tol)).any(axis=1)
            else:
                limit_hit = np.zeros(len(q_old), dtype=bool)
        s.q_vel_cmd[rows] = qd
        s.q[rows] = q_new
        s.q_vel[rows] = (q_new - q_old) / dt
        return limit_hit

    def _above_floor(self, q_old: np.ndarray, qd: np.ndarray, q_new: np.ndarray, dt: float
                     ) -> tuple[np.ndarray, np.ndarray]:
        """The clamp's step kept off the self-collision region: where q1's move would put the floor above what q4
        can reach this step, q1 stays; then q4 is raised to the floor (at most as fast as q4 may move)."""
        grid, floor = self.q4_floor
        reach = np.minimum(q_old[:, 1] + self.p.joint_speed_max_radps * dt, self.upper[1] - self.p.clamp_eps_rad)
        stop = np.interp(q_new[:, 0], grid, floor) > reach
        if stop.any():
            qd[stop, 0] = 0.0
            q_new[stop, 0] = q_old[stop, 0]
        q4 = np.maximum(q_new[:, 1], np.minimum(np.interp(q_new[:, 0], grid, floor), reach))
        qd[:, 1] = (q4 - q_old[:, 1]) / dt
        q_new[:, 1] = q4
        return qd, q_new

    # ------------------------------------------------------------------ kinematics
    def joint1_xy(self, pose: np.ndarray) -> np.ndarray:
        """World (x, y) of panda_link0 / the joint-1 axis, [n, 2]."""
        x, y, yaw = pose[:, 0], pose[:, 1], pose[:, 2]
        cy, sy = np.cos(yaw), np.sin(yaw)
        mx, my = ARM_MOUNT_M[0], ARM_MOUNT_M[1]
        out = np.empty((len(pose), 2))
        out[:, 0], out[:, 1] = x + cy * mx - sy * my, y + sy * mx + cy * my
        return out

    def ee_poses(self, pose: np.ndarray, q: np.ndarray) -> np.ndarray:
        """End-effector (x, y, heading) in the world, [n, 3]: p_ee = p_j1 + R(yaw + q1) u1 + R(yaw + q1 + s q4) u2."""
        j1 = self.joint1_xy(pose)
        t1 = pose[:, 2] + q[:, 0]
        t2 = t1 + self.q4_sign * q[:, 1]
        c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
        u1, u2 = self.u1, self.u2
        out = np.empty((len(pose), 3))
        out[:, 0] = j1[:, 0] + (c1 * u1[0] - s1 * u1[1]) + (c2 * u2[0] - s2 * u2[1])
        out[:, 1] = j1[:, 1] + (s1 * u1[0] + c1 * u1[1]) + (s2 * u2[0] + c2 * u2[1])
        out[:, 2] = wrap(t2 + self.heading_offset)
        return out

    def laser_poses(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World origins [n, 2 sensors, 2] and headings [n, 2] of the front and rear laser."""
        x, y, yaw = pose[:, 0], pose[:, 1], pose[:, 2]
        cy, sy = np.cos(yaw), np.sin(yaw)
        origins = np.empty((len(pose), len(LASER_OFFSETS_M), 2))
        headings = np.empty((len(pose), len(LASER_OFFSETS_M)))
        for k, off in enumerate(LASER_OFFSETS_M):
            origins[:, k, 0] = x + cy * off[0] - sy * off[1]
            origins[:, k, 1] = y + sy * off[0] + cy * off[1]
            headings[:, k] = yaw + (0.0 if k == 0 else math.pi)
        return origins, headings

    @staticmethod
    def link0_velocity(base_vel: np.ndarray) -> np.ndarray:
        """(vx, vy, w) of panda_link0 in the base frame, [n, 3], as the reference measures it (SPEC §9 item 16)."""
        out = base_vel.copy()
        out[:, 0] -= base_vel[:, 2] * ARM_MOUNT_M[1]
        out[:, 1] += base_vel[:, 2] * ARM_MOUNT_M[0]
        return out

    # ------------------------------------------------------------------ broad phase
    def _piece_frames(self, pose: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Origins [n, 4, 2] and angles [n, 4] of the frames base, mount, upper, fore."""
        n = len(pose)
        j1 = self.joint1_xy(pose)
        t1 = pose[:, 2] + q[:, 0]
        c1, s1 = np.cos(t1), np.sin(t1)
        j4 = j1 + np.stack([c1 * self.u1[0] - s1 * self.u1[1], s1 * self.u1[0] + c1 * self.u1[1]], axis=1)
        origins = np.empty((n, 4, 2))
        origins[:, 0], origins[:, 1], origins[:, 2], origins[:, 3] = pose[:, :2], j1, j1, j4
        angles = np.stack([pose[:, 2], pose[:, 2], t1, t1 + self.q4_sign * q[:, 1]], axis=1)
        return origins, angles

    def _piece_obbs(self, origins: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, ...]:
        """Centres [n, P, 2], cos and sin [n, P] of every piece's rectangle."""
        o, a = origins[:, self._piece_frame], angles[:, self._piece_frame]
        c, s = np.cos(a), np.sin(a)
        lx, ly = self._piece_c[:, 0], self._piece_c[:, 1]
        centre = np.stack([o[..., 0] + c * lx - s * ly, o[..., 1] + s * lx + c * ly], axis=-1)
        return centre, c, s

    def may_touch(self, pose: np.ndarray, q: np.ndarray, boxes: np.ndarray, margin_m: float) -> np.ndarray:
        """[n] bools, False only where no piece of the robot comes within `margin_m` of any box (`boxes` [n, M, 6]
        as xmin, ymin, zmin, xmax, ymax, zmax; padding rows far away) nor of the camera rack: there PyBullet can
        report no contact, so it need not be asked. A separating-axis test of each piece's rectangle against each
        box's, with the height ranges compared too; the rectangles contain the links' own AABBs (measured in
        `collision_pieces`), so the test is conservative by construction (tests/sim/test_robot.py samples it). Where
        only the rack pieces overlap, `RackClearance`'s distance bound decides instead (also conservative)."""
        origins, angles = self._piece_frames(pose, q)
        centre, c, s = self._piece_obbs(origins, angles)
        touch = _any_overlap(centre, c, s, self._piece_h, self._piece_z, boxes, margin_m)
        # self-collision: the rack-pair pieces against the rack, in the base frame (the world at base pose zero)
        origins, angles = self._piece_frames(np.zeros_like(pose), q)
        centre, c, s = self._piece_obbs(origins, angles)
        sel = self._rack_pairs
        rack_hit = _any_overlap(centre[:, sel], c[:, sel], s[:, sel], self._piece_h[sel], self._piece_z[sel],
                                np.broadcast_to(self._rack_box, (len(pose), 1, 6)), margin_m)
        if self.rack_clearance is not None and rack_hit.any():  # the pieces are coarse: the distance bound decides
            rows = np.flatnonzero(rack_hit & ~touch)
            rack_hit[rows] = ~self.rack_clearance.clear(q[rows], margin_m)
        return touch | rack_hit


def _any_overlap(centre, c, s, half, z, boxes, margin: float) -> np.ndarray:
    """[n] bools: `_obb_aabb_any` on contiguous float64 copies where the inputs are views."""
    out = np.empty(len(centre), dtype=np.bool_)
    _obb_aabb_any(*(np.ascontiguousarray(a, dtype=np.float64) for a in (centre, c, s, half, z, boxes)),
                  float(margin), out)
    return out


@numba.njit(cache=True, nogil=True)
def _obb_aabb_any(centre, c, s, half, z, boxes, margin, out):  # pragma: no cover - compiled
    """out[i]: whether any piece p of sim i (rectangle centre [n, P, 2], rotation cos/sin [n, P], half extents
    [P, 2], heights [P, 2]) overlaps any box m (boxes [n, M, 6]) once both are grown by `margin`: separating axes
    (the box's two, the rectangle's two) and the height ranges. Compiled, stopping at a sim's first overlapping
    pair; tests/sim/test_robot.py keeps the [n, P, M] numpy version as its oracle."""
    n, pieces, m_boxes = centre.shape[0], centre.shape[1], boxes.shape[1]
    for i in range(n):
        hit = False
        for p in range(pieces):
            ac, as_ = abs(c[i, p]), abs(s[i, p])
            hx, hy = half[p, 0], half[p, 1]
            ext_x = ac * hx + as_ * hy
            ext_y = as_ * hx + ac * hy
            for m in range(m_boxes):
                if z[p, 0] > boxes[i, m, 5] + margin or z[p, 1] < boxes[i, m, 2] - margin:
                    continue
                bcx = (boxes[i, m, 0] + boxes[i, m, 3]) / 2
                bcy = (boxes[i, m, 1] + boxes[i, m, 4]) / 2
                bhx = (boxes[i, m, 3] - boxes[i, m, 0]) / 2
                bhy = (boxes[i, m, 4] - boxes[i, m, 1]) / 2
                dx = centre[i, p, 0] - bcx
                dy = centre[i, p, 1] - bcy
                if abs(dx) > bhx + ext_x + margin or abs(dy) > bhy + ext_y + margin:
                    continue
                du = c[i, p] * dx + s[i, p] * dy
                dv = -s[i, p] * dx + c[i, p] * dy
                if abs(du) > hx + ac * bhx + as_ * bhy + margin or abs(dv) > hy + as_ * bhx + ac * bhy + margin:
                    continue
                hit = True
                break
            if hit:
                break
        out[i] = hit


_Q4_FLOORS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}  # Robot._q4_floor's, per parameters


class RackClearance:
    """A lower bound on the distance between the arm and its camera rack for any (q1, q4), so that the batched step
    need not ask PyBullet about a self-contact that cannot happen (`Kinematics.may_touch`).

    The rack-pair pieces' rectangles are coarse: a policy that holds its arm folded near the rack (as the clamp
    with `self_collision_floor` does, ~2 cm away) overlaps them on ~90 % of its steps, and each such step cost a
    PyBullet sync and contact query. Here PyBullet's own distance between the rack and the arm links that may touch
    it (`RACK_SELF_COLLISION_LINKS`) is taken at the nearest node of a `STEP_RAD` grid over (q1, q4), computed the
    third time a state needs that node (in a private PyBullet client holding only the robot, so no sim's bodies
    move; until then the rack is asked about as before) and kept for the process. Between the node and q the
    distance can shrink by at most `r1 |dq1| + r4 |dq4|`: turning a joint by dq moves no point further than its distance from the joint's axis
    times |dq|. r4 bounds the links beyond joint 4 (their AABB corners' distance from its axis point, rigid), r1
    adds the fixed distance between the two axes. A state is clear when that bound exceeds the contact margin by
    `EPS_M` (slack for the difference between PyBullet's closest-point and contact computations)."""

    STEP_RAD = math.radians(0.5)
    PROBE_AFTER_VISITS = 3  # a probe costs about one PyBullet contact query: worth it for nodes a policy returns to
    EPS_M = 1e-3
    MAX_M = 0.2  # distances beyond this are stored as this (a lower bound still)

    def __init__(self, params: RobotParams) -> None:
        self.params = params
        self.lower, self.upper = np.array(params.joint_lower_rad), np.array(params.joint_upper_rad)
        self.shape = tuple(int(np.ceil((self.upper[k] - self.lower[k]) / self.STEP_RAD)) + 1 for k in range(2))
        self.dist = np.full(self.shape, np.nan)  # per node, NaN until probed
        self.visits = np.zeros(self.shape, dtype=np.int64)  # calls that needed the node before it was probed
        self._robot: Robot | None = None
        self.r1 = self.r4 = math.inf

    def _start(self) -> Robot:
        """The private robot (base at the origin, yaw 0: the arm-rack distance does not depend on the base pose) and
        the two radii."""
        from dataclasses import replace

        robot = Robot(World(), replace(self.params, self_collision_floor=False))
        robot.pose[:] = 0.0
        robot.sync()
        w, arm = robot.world, robot.arm_body
        axis1, axis4 = w.link_frame(arm, Q1_INDEX)[0], w.link_frame(arm, Q4_INDEX)[0]
        corners = []
        for link in RACK_SELF_COLLISION_LINKS:
            box = np.array(w.link_aabb(arm, link)).reshape(2, 3)  # lo, hi
            corners += [box[[bx, by, bz], [0, 1, 2]] for bx in (0, 1) for by in (0, 1) for bz in (0, 1)]
        self.r4 = float(np.linalg.norm(np.array(corners) - axis4, axis=1).max())
        self.r1 = float(np.linalg.norm(axis4 - axis1)) + self.r4
        return robot

    def _nodes(self, idx: np.ndarray) -> np.ndarray:
        """(q1, q4) [n, 2] of grid nodes `idx` [n, 2] (the last node of each axis is its upper limit)."""
        return np.minimum(self.lower + idx * self.STEP_RAD, self.upper)

    def _probe(self, i: int, j: int) -> float:
        if self._robot is None:
            self._robot = self._start()
        r = self._robot
        q1, q4 = self._nodes(np.array([[i, j]]))[0]
        r.world.set_joint(r.arm_body, Q1_INDEX, float(q1))
        r.world.set_joint(r.arm_body, Q4_INDEX, float(q4))
        pts = r.world.client.getClosestPoints(r.arm_body, r.base_body, self.MAX_M, linkIndexB=1)
        return min((pt[8] for pt in pts if pt[3] in RACK_SELF_COLLISION_LINKS), default=self.MAX_M)

    def clear(self, q: np.ndarray, margin_m: float) -> np.ndarray:
        """[n] bools for joints `q` [n, 2]: True where the arm is certainly more than `margin_m` from its rack."""
        idx = np.rint((q - self.lower) / self.STEP_RAD).astype(np.int64)
        for k in range(2):
            np.clip(idx[:, k], 0, self.shape[k] - 1, out=idx[:, k])
        d = self.dist[idx[:, 0], idx[:, 1]]
        for i, j in {(int(a), int(b)) for a, b in idx[np.isnan(d)]}:
            self.visits[i, j] += 1
            if self.visits[i, j] >= self.PROBE_AFTER_VISITS:
                self.dist[i, j] = self._probe(i, j)
        d = self.dist[idx[:, 0], idx[:, 1]]
        out = np.zeros(len(q), dtype=bool)  # not clear where the node is not probed yet
        ok = np.flatnonzero(~np.isnan(d))
        nodes = self._nodes(idx[ok])
        lost = self.r1 * np.abs(q[ok, 0] - nodes[:, 0]) + self.r4 * np.abs(q[ok, 1] - nodes[:, 1])
        out[ok] = d[ok] - lost > margin_m + self.EPS_M
        return out


_RACK_CLEARANCES: dict[tuple, RackClearance] = {}  # per parameters, shared by a process's sims


def rack_clearance(params: RobotParams) -> RackClearance:
    """The process's `RackClearance` for these joint limits (the other parameters do not change the geometry)."""
    key = (params.joint_lower_rad, params.joint_upper_rad)
    if key not in _RACK_CLEARANCES:
        _RACK_CLEARANCES[key] = RackClearance(params)
    return _RACK_CLEARANCES[key]


class Robot:
    """One sim's robot: its PyBullet bodies and a row of a `RobotState` (its own, or a batch's after `bind`); the
    arithmetic is `Kinematics`', shared with the batched env."""

    def __init__(self, world: World, params: RobotParams) -> None:
        self.world = world
        self.p = params
        world.build(self._make_bodies)
        self._calibrate_planar_arm()
        self.lower = np.array(params.joint_lower_rad)
        self.upper = np.array(params.joint_upper_rad)
        self.kin = Kinematics(params, self.u1, self.u2, self.q4_sign, self.heading_offset,
                              *self._collision_pieces())
        self._synced = False
        self.bind(RobotState(1), 0)
        if params.self_collision_floor:
            self.kin.q4_floor = self._q4_floor()
        self.kin.rack_clearance = rack_clearance(params)

    def bind(self, state: RobotState, row: int) -> None:
        """Keep this robot's state in row `row` of `state` (copying the current values there)."""
        old = getattr(self, "state", None)
        for name in RobotState.FIELDS:
            if old is not None:
                getattr(state, name)[row] = getattr(self, name)
            setattr(self, name, getattr(state, name)[row])  # a view: writes go to the batch's arrays
        self.state, self.row = state, row

    # ------------------------------------------------------------------ construction
    def _make_bodies(self) -> None:
        """The base (chassis, pedestal, rack) and the Panda in the world; again after the world's fresh start."""
        w = self.world
        ped_center = (ARM_MOUNT_M[0], 0.0, CHASSIS_SIZE_M[2] + PEDESTAL_SIZE_M[2] / 2)
        self.base_body = w.add_box_body((CHASSIS_SIZE_M, (0.0, 0.0, CHASSIS_SIZE_M[2] / 2)),
                                        [(PEDESTAL_SIZE_M, ped_center), (RACK_SIZE_M, RACK_CENTER_M)],
                                        BASE_RGBA, BASE_Z_M)
        self.arm_body = w.load_urdf("franka_panda/panda.urdf")
        # PyBullet places a base by its inertial frame; panda_link0's sits 5 cm above the URDF frame.
        self._arm_com = w.inertial_offset(self.arm_body)
        for j, v in enumerate(FIXED_ARM_Q):
            w.set_joint(self.arm_body, j, v)
        w.make_robot_bodies((self.base_body, self.arm_body),
                            [(self.base_body, self.arm_body, 1, link) for link in RACK_SELF_COLLISION_LINKS])
        self._synced = False  # the new bodies stand at the origin until the next query syncs them

    FLOOR_Q1_CELLS, FLOOR_Q4_CELLS, FLOOR_MARGIN_RAD = 73, 49, 0.03

    def _q4_floor(self) -> tuple[np.ndarray, np.ndarray]:
        """(q1 grid, lowest q4 clear of the rack) over the joint limits: per q1 cell the highest q4 cell at which
        PyBullet reports a contact between the arm and the base, plus one q4 cell and a margin, taken as the larger
        of each pair of neighbouring q1 cells (the boundary between grid points is not known); q4's lower limit
        where nothing touches. Computed once per process for a given set of parameters (~1-3 s)."""
        key = (self.p.joint_lower_rad, self.p.joint_upper_rad, self.p.collision_margin_m)
        if key not in _Q4_FLOORS:
            lo, hi = self.lower, self.upper
            q1s, q4s = np.linspace(lo[0], hi[0], self.FLOOR_Q1_CELLS), np.linspace(lo[1], hi[1], self.FLOOR_Q4_CELLS)
            floor = np.full(len(q1s), lo[1])
            saved = self.pose.copy(), self.q.copy()
            for a, q1 in enumerate(q1s):
                for q4 in q4s[::-1]:  # from the top: the first contact is the boundary
                    self.q[:] = (q1, q4)
                    self.sync()
                    if self.self_contacts():
                        floor[a] = min(q4 + (q4s[1] - q4s[0]) + self.FLOOR_MARGIN_RAD,
                                       hi[1] - 2 * self.p.clamp_eps_rad)
                        break
            self.pose[:], self.q[:] = saved
            self.sync()
            floor = np.maximum(floor, np.maximum(np.r_[floor[1:], floor[-1]], np.r_[floor[0], floor[:-1]]))
            _Q4_FLOORS[key] = (q1s, floor)
        return _Q4_FLOORS[key]

    def _calibrate_planar_arm(self) -> None:
        """Read the planar arm constants off the URDF with link0 at the origin, yaw 0.

        p_ee = p_j1 + R(yaw + q1) u1 + R(yaw + q1 + s q4) u2 and heading_ee = yaw + q1 + s q4 + c.
        """
        w, arm = self.world, self.arm_body
        w.set_pose(arm, tuple(self._arm_com), 0.0)

        def probe(q4):
            w.set_joint(arm, Q1_INDEX, 0.0)
            w.set_joint(arm, Q4_INDEX, q4)
            j4 = w.link_frame(arm, Q4_INDEX)[0][:2]
            ee_xyz, ee_rot = w.link_frame(arm, EE_LINK)
            approach = ee_rot[:, 2]
            return j4, ee_xyz[:2], math.atan2(approach[1], approach[0]), ee_xyz[2]

        j4, ee0, head0, z = probe(0.0)
        _, ee1, _, _ = probe(-1.0)
        self.u1 = j4.copy()
        self.u2 = ee0 - j4
        d1 = ee1 - j4
        # q4 = -1 rad turns the forearm by -s rad.
        turn = _wrap(math.atan2(d1[1], d1[0]) - math.atan2(self.u2[1], self.u2[0]))
        self.q4_sign = -1.0 if turn > 0 else 1.0
        self.heading_offset = _wrap(head0)
        self.ee_height_m = z + ARM_MOUNT_M[2] + BASE_Z_M

    def _collision_pieces(self) -> tuple[tuple[Piece, ...], Piece]:
        """Each collision link's PyBullet AABB at base pose 0 and q1 = q4 = 0, as a rectangle in the planar frame it
        turns with, and the camera rack's. PyBullet's AABBs contain the shapes (with its contact margin), so at any
        pose the rectangle turned with its frame still contains the link."""
        w, arm, base = self.world, self.arm_body, self.base_body
        w.set_pose(base, (0.0, 0.0, BASE_Z_M), 0.0)
        j1 = np.array(ARM_MOUNT_M[:2])
        w.set_pose(arm, (j1[0] + self._arm_com[0], j1[1] + self._arm_com[1],
                         BASE_Z_M + ARM_MOUNT_M[2] + self._arm_com[2]), 0.0)
        w.set_joint(arm, Q1_INDEX, 0.0)
        w.set_joint(arm, Q4_INDEX, 0.0)
        j4 = j1 + self.u1

        def piece(body, link, frame, origin, rack_pair=False):
            lo, hi = np.array(w.link_aabb(body, link)[:3]), np.array(w.link_aabb(body, link)[3:])
            c = (lo[:2] + hi[:2]) / 2 - origin
            return Piece(frame, (float(c[0]), float(c[1])), tuple(float(v) for v in (hi[:2] - lo[:2]) / 2),
                         (float(lo[2]), float(hi[2])), rack_pair)

        zero = np.zeros(2)
        pieces = [piece(base, link, "base", zero) for link in (-1, 0, 1)]
        pieces.append(piece(arm, -1, "mount", j1))
        for link in range(w.num_links(arm)):
            if not w.has_collision_shape(arm, link):
                continue
            frame, origin = ("upper", j1) if link < Q4_INDEX else ("fore", j4)
            pieces.append(piece(arm, link, frame, origin, rack_pair=link in RACK_SELF_COLLISION_LINKS))
        rack = piece(base, 1, "base", zero)
        return tuple(pieces), rack

    # ------------------------------------------------------------------ state
    def reset(self, x: float, y: float, yaw: float, q1: float, q4: float) -> None:
        self.pose[:] = (x, y, yaw)
        self.q[:] = (q1, q4)
        self.base_vel[:] = 0.0
        self.q_vel_cmd[:] = 0.0
        self.q_vel[:] = 0.0
        self.sync()

    def apply_action(self, action: np.ndarray, rng: np.random.Generator | None) -> bool:
        """Integrate one action (bin per dim: base x, y, yaw in the base frame; q1, q4) over one step dt.

        Returns True if, in `terminate` mode, an actuated joint came within `joint_limit_tol_rad` of a limit.
        """
        z = rng.standard_normal(4)[None] if rng is not None else None
        hit = self.kin.integrate(self.state, np.asarray(action, dtype=np.int64).reshape(1, 5), z,
                                 rows=slice(self.row, self.row + 1))
        self.sync()
        return bool(hit[0])

    def sync(self) -> None:
        """Write the numpy state into the PyBullet bodies."""
        w = self.world
        x, y, yaw = self.pose
        w.set_pose(self.base_body, (x, y, BASE_Z_M), yaw)
        mx, my = self.link0_xy() + self.to_world(self._arm_com[:2]) - self.pose[:2]
        w.set_pose(self.arm_body, (mx, my, BASE_Z_M + ARM_MOUNT_M[2] + self._arm_com[2]), yaw)
        w.set_joint(self.arm_body, Q1_INDEX, float(self.q[0]))
        w.set_joint(self.arm_body, Q4_INDEX, float(self.q[1]))
        self._synced = True

    def mark_moved(self) -> None:
        """The state changed without `sync` (the batched step writes PyBullet poses only where a contact is
        possible); the next PyBullet query syncs first."""
        self._synced = False

    def ensure_synced(self) -> None:
        if not self._synced:
            self.sync()

    # ------------------------------------------------------------------ kinematics
    def to_world(self, local_xy: tuple[float, float]) -> np.ndarray:
        x, y, yaw = self.pose
        cy, sy = math.cos(yaw), math.sin(yaw)
        return np.array([x + cy * local_xy[0] - sy * local_xy[1], y + sy * local_xy[0] + cy * local_xy[1]])

    def link0_xy(self) -> np.ndarray:
        return self.kin.joint1_xy(self.pose[None])[0]

    def ee_pose(self, q: np.ndarray | None = None, pose: np.ndarray | None = None) -> np.ndarray:
        """End-effector (x, y, heading) in the world, for the current (or the given) joints and base pose."""
        q = self.q if q is None else np.asarray(q, dtype=np.float64)
        pose = self.pose if pose is None else np.asarray(pose, dtype=np.float64)
        return self.kin.ee_poses(pose[None], q[None])[0]

    def link0_velocity(self) -> np.ndarray:
        """(vx, vy, w) of panda_link0 in the base frame, as the reference measures it (SPEC §9 item 16)."""
        return self.kin.link0_velocity(self.base_vel[None])[0]

    def laser_poses(self) -> list[tuple[np.ndarray, float, float]]:
        """World (x, y), heading and height of the front and rear laser."""
        origins, headings = self.kin.laser_poses(self.pose[None])
        return [(origins[0, k], float(headings[0, k]), BASE_Z_M + off[2]) for k, off in enumerate(LASER_OFFSETS_M)]

    def arm_extent(self) -> tuple[float, float, float, float]:
        """World AABB (xmin, xmax, ymin, ymax) of the arm's collision links."""
        self.ensure_synced()
        boxes = np.array([self.world.link_aabb(self.arm_body, link) for link in PANDA_COLLISION_LINKS])
        return boxes[:, 0].min(), boxes[:, 3].max(), boxes[:, 1].min(), boxes[:, 4].max()

    def rack_clearance(self, max_dist_m: float) -> float:
        """Distance between the arm and the camera rack, capped at `max_dist_m`."""
        self.ensure_synced()
        return self.world.distance(self.arm_body, self.base_body, 1, max_dist_m)

    def part_name(self, body: int, link: int) -> str:
        """The robot part a contact names: `base` (chassis, pedestal and rack) or the Panda link's URDF name."""
        if body == self.base_body:
            return "base"
        if body == self.arm_body:
            return self.world.link_name(body, link)
        return f"body {body}"

    def self_contacts(self) -> list[tuple[int, int, int, int]]:
        """The contacts between the robot's own bodies (the arm on its base)."""
        return [c for c in self.collisions() if c[2] in (self.base_body, self.arm_body)]

    def collisions(self) -> list[tuple[int, int, int, int]]:
        self.ensure_synced()
        return self.world.contacts((self.base_body, self.arm_body), self.p.collision_margin_m)
