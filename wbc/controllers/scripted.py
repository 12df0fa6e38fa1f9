"""A scripted (non-learned) whole-body controller: the proof that the tasks are solvable and a reference row in
every results table.

It reads the privileged state (base pose, joints, goal, scene) from `env.unwrapped`, plans with the same HPF
planner and planar kinematics the env uses, and outputs the env's discrete accelerations: each step it picks, per
action dimension, the bin whose velocity increment brings the commanded velocity closest to a desired velocity.

Gap-env: straighten the arm along the tunnel axis while moving the base in front of the mouth, then drive the base
straight towards the tunnel until the end effector is on the goal, then hold.
Corridor-env: turn the base along the corridor and fold the arm, follow an HPF path for the base (planned on a grid
inflated by the footprint) to a stand-off pose beside the goal's bookcase, then reach with planar IK and hold.

    python -m wbc.controllers.scripted --env wbc/Gap-v0 --episodes 100 --tolerance 0.05 --seed 0
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from wbc.planning.hpf import HPFPlanner
from wbc.sim.robot import ARM_MOUNT_M, CHASSIS_SIZE_M, Robot
from wbc.sim.world import World
from wbc.sim.scenes import KALLAX_DEPTH_M

_HALF_LEN = CHASSIS_SIZE_M[0] / 2
_HALF_WID = CHASSIS_SIZE_M[1] / 2
FOLD_RACK_CLEARANCE_M = 0.05


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _approach_speed(err: float, v_max: float, acc: float, gain: float) -> float:
    """Velocity towards a set point: proportional near it, bounded by v_max and by a braking profile."""
    brake = math.sqrt(2.0 * acc * abs(err))
    return math.copysign(min(v_max, gain * abs(err), brake), err)


@dataclass
class ServoGains:
    base_gain: float = 1.5
    yaw_gain: float = 1.5
    joint_gain: float = 2.0
    acc_fraction: float = 0.6  # of the acceleration limit, for the braking profile


class Probe:
    """A private copy of the robot in its own PyBullet world: the controller's model for checking a configuration
    before commanding it (the env's own world is never touched)."""

    def __init__(self, robot_params) -> None:
        self.world = World()
        self.robot = Robot(self.world, robot_params)
        self._boxes = None

    def set_scene(self, boxes) -> None:
        if boxes != self._boxes:
            self.world.set_boxes(boxes)
            self._boxes = boxes

    def clearance(self, pose: np.ndarray, q: np.ndarray, max_dist_m: float = 0.1) -> float:
        self.robot.reset(pose[0], pose[1], pose[2], q[0], q[1])
        if self.robot.collisions():
            return -1.0
        return self.world.clearance((self.robot.base_body, self.robot.arm_body), max_dist_m)

    def close(self) -> None:
        self.world.close()


@dataclass
class Waypoint:
    """A set point for the servo: base position (None = stay), heading, joints; reached within `tol`."""

    base_xy: np.ndarray | None
    yaw: float
    q: np.ndarray
    tol: float = 0.004
    v_max: float | None = None


class ScriptedController:
    """Executes a list of waypoints planned at reset; turns desired velocities into action bins."""

    def __init__(self, env: gym.Env, gains: ServoGains | None = None) -> None:
        self.env = env.unwrapped
        self.robot = self.env.robot
        self.probe = Probe(self.robot.p)
        self.g = gains or ServoGains()
        rp = self.robot.p
        self.lim_v, self.lim_w, self.lim_qd = rp.base_speed_max_mps, rp.base_yaw_rate_max_radps, rp.joint_speed_max_radps
        self.acc = np.array(list(rp.base_acc_max) + [rp.joint_acc_max_radps2] * 2)
        self.bins = np.linspace(-1.0, 1.0, rp.n_bins)
        self.dt = rp.dt_s
        self.plan: list[Waypoint] = []
        self.k = 0

    def reset(self) -> None:
        self.probe.set_scene(self.env.scene.boxes)
        self.plan = self.make_plan()
        self.k = 0

    def make_plan(self) -> list[Waypoint]:  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        self.probe.close()

    @property
    def phase(self) -> int:
        return self.k

    # ------------------------------------------------------------------ primitives
    def _bins_for(self, v_base_world: np.ndarray, w: float, qd: np.ndarray) -> np.ndarray:
        yaw = self.robot.pose[2]
        c, s = math.cos(yaw), math.sin(yaw)
        vb = np.array([c * v_base_world[0] + s * v_base_world[1], -s * v_base_world[0] + c * v_base_world[1], w])
        speed = math.hypot(vb[0], vb[1])
        if speed > self.lim_v:
            vb[:2] *= self.lim_v / speed
        desired = np.concatenate([vb, qd])
        current = np.concatenate([self.robot.base_vel, self.robot.q_vel_cmd])
        step = self.acc * self.dt
        # per dimension, the bin whose increment brings the commanded velocity closest to the desired one
        k = np.argmin(np.abs((desired - current)[:, None] - self.bins[None, :] * step[:, None]), axis=1)
        return k.astype(np.int64)

    def servo(self, wp: Waypoint) -> np.ndarray:
        g, a = self.g, self.acc * self.g.acc_fraction
        v = np.zeros(2)
        if wp.base_xy is not None:
            e = wp.base_xy - self.robot.pose[:2]
            dist = float(np.linalg.norm(e))
            if dist > 1e-9:
                v = e / dist * _approach_speed(dist, wp.v_max or self.lim_v, a[0], g.base_gain)
        w = _approach_speed(_wrap(wp.yaw - self.robot.pose[2]), self.lim_w, a[2], g.yaw_gain)
        # both joints arrive together, so the arm follows the straight joint-space segment the probe checked
        e = wp.q - self.robot.q
        big = float(np.max(np.abs(e)))
        qd = e / big * _approach_speed(big, self.lim_qd, a[3], g.joint_gain) if big > 1e-9 else np.zeros(2)
        return self._bins_for(v, w, qd)

    def reached(self, wp: Waypoint) -> bool:
        r = self.robot
        ok = abs(_wrap(r.pose[2] - wp.yaw)) < wp.tol and float(np.max(np.abs(r.q - wp.q))) < wp.tol
        return ok and (wp.base_xy is None or float(np.linalg.norm(r.pose[:2] - wp.base_xy)) < wp.tol)

    def act(self, obs: np.ndarray) -> np.ndarray:
        while self.k < len(self.plan) - 1 and self.reached(self.plan[self.k]):
            self.k += 1
        return self.servo(self.plan[self.k])

    def base_offset_of_ee(self, q: np.ndarray, yaw: float) -> np.ndarray:
        """EE position relative to the base centre for joints q and base heading yaw."""
        return self.robot.ee_pose(q=q, pose=np.array([0.0, 0.0, yaw]))[:2]

    def segment_clear(self, pose_a: np.ndarray, q_a: np.ndarray, pose_b: np.ndarray, q_b: np.ndarray,
                      n: int = 12, margin: float = 0.0) -> bool:
        """Whether the straight joint/pose interpolation from a to b is collision-free in the probe (at least
        `n` checks, and one per 0.02 rad of the largest joint or heading change)."""
        span = max(float(np.max(np.abs(q_b - q_a))), abs(_wrap(pose_b[2] - pose_a[2])))
        for t in np.linspace(0.0, 1.0, max(n, int(span / 0.02) + 2)):
            pose = pose_a + t * np.array([pose_b[0] - pose_a[0], pose_b[1] - pose_a[1], _wrap(pose_b[2] - pose_a[2])])
            if self.probe.clearance(pose, q_a + t * (q_b - q_a), max_dist_m=max(margin, 1e-3)) <= margin:
                return False
        return True


class GapController(ScriptedController):
    """Base to the tunnel mouth with the arm nearly straight along the tunnel, then insert the arm.

    At reset it searches the final configuration: for a grid of (q1, q4) near the straight arm, the base pose that
    puts the EE on the goal (or as deep as the base's front edge at the mouth allows), kept if the probe finds it
    collision-free; the one with the largest clearance among those within 40 % of the tolerance wins.
    """

    def __init__(self, env: gym.Env, standoff_m: float = 0.015, stage_back_m: float = 0.35,
                 gains: ServoGains | None = None) -> None:
        super().__init__(env, gains)
        self.standoff_m = standoff_m
        self.stage_back_m = stage_back_m

    def make_plan(self) -> list[Waypoint]:
        env, rp = self.env, self.robot.p
        scene = env.scene
        mouth = max(b.hi[1] for b in scene.boxes if b.kind == "block")
        gx, gy = scene.goal[:2]
        yaw = -math.pi / 2
        y_min = mouth + self.standoff_m + _HALF_LEN  # base centre with its front edge just off the mouth
        q4_hi = rp.joint_upper_rad[1] - rp.clamp_eps_rad - 0.005
        best, best_key = None, None
        for q4 in q4_hi - np.array([0.0, 0.04, 0.08, 0.12, 0.16, 0.2, 0.25]):
            for q1 in np.arange(-0.3, 0.301, 0.02):
                q = np.array([q1, q4])
                off = self.base_offset_of_ee(q, yaw)
                base = np.array([gx - off[0], max(gy - off[1], y_min), yaw])
                ee = base[:2] + off
                d = math.hypot(ee[0] - gx, ee[1] - gy)
                ok = d <= 0.4 * env.tolerance_m
                if best_key is not None and best_key[0] and not ok:
                    continue
                clear = self.probe.clearance(base, q)
                key = (ok, clear if ok else -d) if clear > 0 else (False, -10 - d)
                if best_key is None or key > best_key:
                    best, best_key = (base, q), key
        base, q = best
        # stage with the EE outside the mouth, then drive straight in
        ee_y = base[1] + self.base_offset_of_ee(q, yaw)[1]
        stage = base[:2] + np.array([0.0, max(self.stage_back_m, mouth + 0.1 - ee_y)])
        return [Waypoint(stage, yaw, q), Waypoint(base[:2], yaw, q, v_max=0.05)]


class CorridorController(ScriptedController):
    """Fold the arm, turn along the corridor, follow an HPF path for the base (planned on a grid inflated by the
    footprint) to a stand-off beside the goal's bookcase, swing the folded arm round, then unfold it onto the goal
    with planar IK. Every arm motion and the final pose are checked in the probe first."""

    def __init__(self, env: gym.Env, clearance_m: float = 0.04, standoff_m: float = 0.12,
                 gains: ServoGains | None = None) -> None:
        super().__init__(env, gains)
        self.clearance_m = clearance_m
        self.standoff_m = standoff_m
        self.planner = HPFPlanner(cells_per_m=16.0, crop=False)
        self.q_fold = self._fold_pose()

    def _fold_pose(self) -> np.ndarray:
        """Folded arm that stays within the chassis width, sticks out least ahead and keeps off the camera rack
        (searched once in the probe with no scene). Sets `arm_ahead_m`, the overhang past the chassis front."""
        best, best_x = None, math.inf
        pr = self.probe.robot
        for q4 in np.arange(pr.lower[1] + 0.05, pr.lower[1] + 0.6, 0.05):
            for q1 in np.arange(-1.6, 1.6, 0.05):
                pr.reset(0.0, 0.0, 0.0, q1, q4)
                if pr.collisions() or pr.rack_clearance(0.1) < FOLD_RACK_CLEARANCE_M:
                    continue
                x0, x1, y0, y1 = pr.arm_extent()
                if max(-y0, y1) < _HALF_WID - 0.03 and x1 < best_x:
                    best, best_x = np.array([q1, q4]), x1
        self.arm_ahead_m = max(0.0, best_x - _HALF_LEN)
        return best

    def _reach(self, base: np.ndarray) -> np.ndarray | None:
        """Planar IK: joints that put the EE on the goal from base pose (x, y, yaw), the straighter solution."""
        r = self.robot
        gx, gy = self.env.scene.goal[:2]
        c, s = math.cos(base[2]), math.sin(base[2])
        j1 = base[:2] + np.array([c * ARM_MOUNT_M[0], s * ARM_MOUNT_M[0]])
        d = np.array([gx, gy]) - j1
        l1, l2 = float(np.linalg.norm(r.u1)), float(np.linalg.norm(r.u2))
        dist = float(np.linalg.norm(d))
        if not abs(l1 - l2) < dist < l1 + l2:
            return None
        inner = math.acos(np.clip((l1 ** 2 + l2 ** 2 - dist ** 2) / (2 * l1 * l2), -1.0, 1.0))
        alpha = math.acos(np.clip((l1 ** 2 + dist ** 2 - l2 ** 2) / (2 * l1 * dist), -1.0, 1.0))
        a1, a2 = math.atan2(r.u1[1], r.u1[0]), math.atan2(r.u2[1], r.u2[0])
        best = None
        for sign in (1.0, -1.0):
            t1 = math.atan2(d[1], d[0]) - sign * alpha  # direction of the upper-arm vector
            q = np.array([_wrap(t1 - a1 - base[2]), _wrap((sign * (math.pi - inner) + a1 - a2) / r.q4_sign)])
            if (r.lower[0] < q[0] < r.upper[0] and r.lower[1] + 0.02 < q[1] < r.upper[1] - 0.02
                    and (best is None or q[1] > best[1])):
                best = q
        return best

    def make_plan(self) -> list[Waypoint]:
        env, r = self.env, self.robot
        scene = env.scene
        gx, gy = scene.goal[:2]
        start = r.pose.copy()
        y_stand = KALLAX_DEPTH_M + _HALF_WID + self.standoff_m
        # 1. final pose: heading along the corridor, base x near the goal, IK reach clear in the probe
        best, best_key = None, None
        for yaw, dx, dy in itertools.product((0.0, math.pi), np.arange(-0.6, 0.61, 0.05), (0.0, 0.08, -0.04)):
                base = np.array([gx - math.cos(yaw) * ARM_MOUNT_M[0] + dx, y_stand + dy, yaw])
                q = self._reach(base)
                if q is None:
                    continue
                swing = np.array([q[0], self.q_fold[1]])
                clear = self.probe.clearance(base, q, 0.1)
                if clear <= 0.01 or not (self.segment_clear(base, self.q_fold, base, swing)
                                         and self.segment_clear(base, swing, base, q)):
                    continue
                key = (round(clear, 2), -abs(dx))
                if best_key is None or key > best_key:
                    best, best_key = (base, q, swing), key
        if best is None:  # nothing verified: aim at the bookcase anyway
            base = np.array([gx - ARM_MOUNT_M[0], y_stand, 0.0])
            best = (base, self._reach(base) if self._reach(base) is not None else self.q_fold, self.q_fold)
        base, q_reach, q_swing = best
        yaw = float(base[2])
        plan = self._fold_and_turn(start, yaw)
        # 2. base path on the footprint-inflated grid (yaw fixed along the corridor)
        x0, x1, y0, y1 = scene.grid_bounds
        # a box blocks the base centre within half a footprint of it, plus the folded arm's overhang on the side
        # the base faces
        ahead = _HALF_LEN + self.arm_ahead_m + self.clearance_m
        behind, hy = _HALF_LEN + self.clearance_m, _HALF_WID + self.clearance_m
        hx_lo, hx_hi = (ahead, behind) if math.cos(yaw) > 0 else (behind, ahead)
        boxes = [(b.lo[0] - hx_lo, b.lo[1] - hy, b.hi[0] + hx_hi, b.hi[1] + hy) for b in scene.boxes]
        walls = [(x0 - 1, y0 - 1, x1 + 1, y0 + hy), (x0 - 1, y1 - hy, x1 + 1, y1 + 1)]
        path = self.planner.plan((x0, x1, y0, y1), boxes + walls, tuple(start[:2]), tuple(base[:2]))
        for v in path.vertices[1:-1]:
            plan.append(Waypoint(np.array(v), yaw, self.q_fold, tol=0.12))
        plan.append(Waypoint(base[:2], yaw, self.q_fold, tol=0.01))
        # 3. swing the folded arm round, then unfold onto the goal
        plan.append(Waypoint(base[:2], yaw, q_swing, tol=0.02))
        plan.append(Waypoint(base[:2], yaw, q_reach))
        return plan

    def _fold_and_turn(self, start: np.ndarray, yaw: float) -> list[Waypoint]:
        """Fold the arm from its random start along a probe-checked joint path, then turn the base to `yaw`
        in whichever direction the probe finds clear."""
        q0 = self.robot.q.copy()
        qf = self.q_fold
        options = [[qf], [np.array([q0[0], qf[1]]), qf], [np.array([qf[0], q0[1]]), qf],
                   [np.array([q0[0], -1.0]), np.array([qf[0], -1.0]), qf]]
        chosen = options[0]
        for via in options:
            pts = [q0] + via
            if all(self.segment_clear(start, a, start, b) for a, b in zip(pts[:-1], pts[1:])):
                chosen = via
                break
        plan = [Waypoint(None, float(start[2]), q, tol=0.02) for q in chosen]
        turn = _wrap(yaw - start[2])
        for direction in (turn, turn - math.copysign(2 * math.pi, turn) if turn else 0.0):
            steps = max(1, int(abs(direction) / (math.pi / 4)) + 1)
            yaws = [start[2] + direction * (k + 1) / steps for k in range(steps)]
            poses = [np.array([start[0], start[1], y]) for y in [start[2]] + yaws]
            if all(self.segment_clear(a, qf, b, qf, n=6) for a, b in zip(poses[:-1], poses[1:])):
                plan += [Waypoint(None, float(_wrap(y)), qf, tol=0.05) for y in yaws]
                return plan
        plan.append(Waypoint(None, yaw, qf, tol=0.05))
        return plan


def make_controller(env: gym.Env) -> ScriptedController:
    kind = env.unwrapped.scene_kind
    return CorridorController(env) if kind == "corridor" else GapController(env)


def run_episodes(env_id: str, episodes: int, tolerance_m: float, seed: int, reward: str = "clamp",
                 env_kwargs: dict | None = None) -> dict:
    """Roll out the scripted controller; returns success rate, termination histogram and timings."""
    env = gym.make(env_id, reward=reward, tolerance_m=tolerance_m, prob_proceed=0.0, **(env_kwargs or {}))
    ctrl = make_controller(env)
    try:
        return _rollouts(env, ctrl, env_id, episodes, tolerance_m, seed, reward)
    finally:
        ctrl.close()
        env.close()


def _rollouts(env, ctrl, env_id, episodes, tolerance_m, seed, reward) -> dict:
    counts = {k: 0 for k in ("success", "collision", "joint_limit", "timeout")}
    final_dist, lengths = [], []
    t0 = time.perf_counter()
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        ctrl.reset()
        while True:
            obs, _, term, trunc, info = env.step(ctrl.act(obs))
            if term or trunc:
                counts[info["termination"]] += 1
                if info["termination"] != "success":
                    final_dist.append(info["goal_dist_m"])
                lengths.append(env.unwrapped.steps)
                break
    return {"env": env_id, "reward": reward, "tolerance_m": tolerance_m, "episodes": episodes, "seed": seed,
            "success_rate": counts["success"] / episodes, "terminations": counts,
            "mean_final_goal_dist_unsuccessful_m": float(np.mean(final_dist)) if final_dist else None,
            "mean_episode_steps": float(np.mean(lengths)), "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="wbc/Gap-v0")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--tolerance", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reward", default="clamp")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes {args.episodes} must be >= 1")
    if not args.tolerance > 0:
        ap.error(f"--tolerance {args.tolerance} must be positive")
    import wbc  # noqa: F401  (registers the ids)

    try:
        result = run_episodes(args.env, args.episodes, args.tolerance, args.seed, args.reward)
    except (ValueError, gym.error.Error) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
