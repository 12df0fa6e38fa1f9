"""The mobile manipulator: a kinematic omnidirectional base carrying a Panda held planar (SPEC §1, §3, §4.4).

State is kept in numpy (base pose and commanded velocities, the two actuated joints); PyBullet only holds the
poses for collision queries and rendering. Arm forward kinematics is planar and analytic (both actuated joint axes
are vertical); its constants are read off the Panda URDF once at construction, and a test checks them against
PyBullet's own link states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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

    def __post_init__(self) -> None:
        if self.joint_limit_mode not in ("clamp", "terminate"):
            raise ValueError(f"joint_limit_mode: {self.joint_limit_mode!r} not in ('clamp', 'terminate')")
        if self.clamp_mode not in ("clip_cmd", "pybullet_only"):
            raise ValueError(f"clamp_mode: {self.clamp_mode!r} not in ('clip_cmd', 'pybullet_only')")
        if self.dt_s <= 0:
            raise ValueError(f"dt_s: {self.dt_s} must be positive")
        if self.n_bins < 2:
            raise ValueError(f"n_bins: {self.n_bins} must be >= 2")
        for i, (lo, hi) in enumerate(zip(self.joint_lower_rad, self.joint_upper_rad)):
            if not lo + 2 * self.clamp_eps_rad < hi:
                raise ValueError(f"joint_lower_rad/joint_upper_rad: joint {i} range [{lo}, {hi}] is empty")
        if self.clamp_eps_rad < 0 or self.collision_margin_m < 0:
            raise ValueError("clamp_eps_rad and collision_margin_m must be >= 0")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Robot:
    """Base pose (x, y, yaw), commanded velocities and joints (q1, q4); PyBullet bodies mirror that state."""

    def __init__(self, world: World, params: RobotParams) -> None:
        self.world = world
        self.p = params
        ped_center = (ARM_MOUNT_M[0], 0.0, CHASSIS_SIZE_M[2] + PEDESTAL_SIZE_M[2] / 2)
        self.base_body = world.add_box_body((CHASSIS_SIZE_M, (0.0, 0.0, CHASSIS_SIZE_M[2] / 2)),
                                            [(PEDESTAL_SIZE_M, ped_center), (RACK_SIZE_M, RACK_CENTER_M)],
                                            BASE_RGBA, BASE_Z_M)
        self.arm_body = world.load_urdf("franka_panda/panda.urdf")
        # PyBullet places a base by its inertial frame; panda_link0's sits 5 cm above the URDF frame.
        self._arm_com = world.inertial_offset(self.arm_body)
        for j, v in enumerate(FIXED_ARM_Q):
            world.set_joint(self.arm_body, j, v)
        world.make_robot_bodies((self.base_body, self.arm_body),
                                [(self.base_body, self.arm_body, 1, link) for link in RACK_SELF_COLLISION_LINKS])
        self._calibrate_planar_arm()
        self.lower = np.array(params.joint_lower_rad)
        self.upper = np.array(params.joint_upper_rad)
        # velocity increment of each bin: linspace(-tau a_max, +tau a_max, n_bins) (SPEC §3)
        bins = np.linspace(-1.0, 1.0, params.n_bins)
        self._dv_base_x = [float(b * params.base_acc_max[0] * params.dt_s) for b in bins]
        self._dv_base_y = [float(b * params.base_acc_max[1] * params.dt_s) for b in bins]
        self._dv_base_w = [float(b * params.base_acc_max[2] * params.dt_s) for b in bins]
        self._dv_joint_l = [float(b * params.joint_acc_max_radps2 * params.dt_s) for b in bins]
        self._noise_std = np.array([params.base_acc_noise] * 2 + [params.joint_acc_noise] * 2)
        self._lower_l, self._upper_l = list(params.joint_lower_rad), list(params.joint_upper_rad)
        self._clip_cmd = params.joint_limit_mode == "clamp" and params.clamp_mode == "clip_cmd"
        self.pose = np.zeros(3)
        self.base_vel = np.zeros(3)  # commanded (vx, vy, w) in the base frame
        self.q = np.zeros(2)
        self.q_vel_cmd = np.zeros(2)  # internal commanded joint velocity state
        self.q_vel = np.zeros(2)  # realised joint velocity of the last step

    # ------------------------------------------------------------------ construction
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
        p = self.p
        a0, a1, a2, a3, a4 = np.asarray(action).tolist()
        dvx, dvy, dw = self._dv_base_x[a0], self._dv_base_y[a1], self._dv_base_w[a2]
        dq1, dq4 = self._dv_joint_l[a3], self._dv_joint_l[a4]
        if rng is not None:
            lin, ang, n1, n2 = (1.0 + rng.standard_normal(4) * self._noise_std).tolist()
            dvx, dvy, dw, dq1, dq4 = dvx * lin, dvy * lin, dw * ang, dq1 * n1, dq4 * n2
        vx, vy = float(self.base_vel[0]) + dvx, float(self.base_vel[1]) + dvy
        speed = math.hypot(vx, vy)
        vmax = p.base_speed_max_mps
        if speed > vmax:
            vx, vy = vx * vmax / speed, vy * vmax / speed
        wmax = p.base_yaw_rate_max_radps
        w = min(max(float(self.base_vel[2]) + dw, -wmax), wmax)
        self.base_vel = np.array([vx, vy, w])
        x, y, yaw = (float(v) for v in self.pose)
        cy, sy = math.cos(yaw), math.sin(yaw)
        dt = p.dt_s
        self.pose = np.array([x + (cy * vx - sy * vy) * dt, y + (sy * vx + cy * vy) * dt, _wrap(yaw + w * dt)])

        qdmax = p.joint_speed_max_radps
        q_old = self.q
        qd = [min(max(float(self.q_vel_cmd[0]) + dq1, -qdmax), qdmax),
              min(max(float(self.q_vel_cmd[1]) + dq4, -qdmax), qdmax)]
        limit_hit = False
        q_new = [0.0, 0.0]
        for i in (0, 1):
            lo, hi, q = self._lower_l[i], self._upper_l[i], float(q_old[i])
            if self._clip_cmd:
                eps = p.clamp_eps_rad
                # clip the commanded velocity so the joint stops at [lo + eps, hi - eps] (SPEC §4.4)
                qd[i] = min(max(qd[i], (lo + eps - q) / dt), (hi - eps - q) / dt)
                q_new[i] = q + qd[i] * dt
            else:
                q_new[i] = min(max(q + qd[i] * dt, lo), hi)  # the joint stops at its limit; the command winds up
                if p.joint_limit_mode == "terminate":
                    tol = p.joint_limit_tol_rad
                    limit_hit = limit_hit or q_new[i] <= lo + tol or q_new[i] >= hi - tol
        self.q_vel_cmd = np.array(qd)
        self.q = np.array(q_new)
        self.q_vel = (self.q - q_old) / dt
        self.sync()
        return limit_hit

    def sync(self) -> None:
        """Write the numpy state into the PyBullet bodies."""
        w = self.world
        x, y, yaw = self.pose
        w.set_pose(self.base_body, (x, y, BASE_Z_M), yaw)
        mx, my = self.link0_xy() + self.to_world(self._arm_com[:2]) - self.pose[:2]
        w.set_pose(self.arm_body, (mx, my, BASE_Z_M + ARM_MOUNT_M[2] + self._arm_com[2]), yaw)
        w.set_joint(self.arm_body, Q1_INDEX, float(self.q[0]))
        w.set_joint(self.arm_body, Q4_INDEX, float(self.q[1]))

    # ------------------------------------------------------------------ kinematics
    def to_world(self, local_xy: tuple[float, float]) -> np.ndarray:
        x, y, yaw = self.pose
        cy, sy = math.cos(yaw), math.sin(yaw)
        return np.array([x + cy * local_xy[0] - sy * local_xy[1], y + sy * local_xy[0] + cy * local_xy[1]])

    def link0_xy(self) -> np.ndarray:
        return self.to_world(ARM_MOUNT_M[:2])

    def ee_pose(self, q: np.ndarray | None = None, pose: np.ndarray | None = None) -> np.ndarray:
        """End-effector (x, y, heading) in the world, for the current (or the given) joints and base pose."""
        q1, q4 = self.q if q is None else q
        x, y, yaw = self.pose if pose is None else pose
        cy, sy = math.cos(yaw), math.sin(yaw)
        j1 = np.array([x + cy * ARM_MOUNT_M[0] - sy * ARM_MOUNT_M[1], y + sy * ARM_MOUNT_M[0] + cy * ARM_MOUNT_M[1]])
        t1 = yaw + q1
        t2 = t1 + self.q4_sign * q4
        c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
        ee = j1 + (c1 * self.u1[0] - s1 * self.u1[1], s1 * self.u1[0] + c1 * self.u1[1]) \
            + (c2 * self.u2[0] - s2 * self.u2[1], s2 * self.u2[0] + c2 * self.u2[1])
        return np.array([ee[0], ee[1], _wrap(t2 + self.heading_offset)])

    def link0_velocity(self) -> np.ndarray:
        """(vx, vy, w) of panda_link0 in the base frame, as the reference measures it (SPEC §9 item 16)."""
        vx, vy, w = self.base_vel
        return np.array([vx - w * ARM_MOUNT_M[1], vy + w * ARM_MOUNT_M[0], w])

    def laser_poses(self) -> list[tuple[np.ndarray, float, float]]:
        """World (x, y), heading and height of the front and rear laser."""
        out = []
        for k, off in enumerate(LASER_OFFSETS_M):
            out.append((self.to_world(off[:2]), self.pose[2] + (0.0 if k == 0 else math.pi), BASE_Z_M + off[2]))
        return out

    def arm_extent(self) -> tuple[float, float, float, float]:
        """World AABB (xmin, xmax, ymin, ymax) of the arm's collision links."""
        boxes = np.array([self.world.link_aabb(self.arm_body, link) for link in PANDA_COLLISION_LINKS])
        return boxes[:, 0].min(), boxes[:, 3].max(), boxes[:, 1].min(), boxes[:, 4].max()

    def rack_clearance(self, max_dist_m: float) -> float:
        """Distance between the arm and the camera rack, capped at `max_dist_m`."""
        return self.world.distance(self.arm_body, self.base_body, 1, max_dist_m)

    def collisions(self) -> list[tuple[int, int, int, int]]:
        return self.world.contacts((self.base_body, self.arm_body), self.p.collision_margin_m)
