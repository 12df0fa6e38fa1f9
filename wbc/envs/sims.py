"""The step of `n` sims as arrays (issue 9): robot integration, kinematics, LIDAR, observation, reward terms and
terminations operate on [n] / [n, k] arrays, the way Isaac Lab's terms take the env and return one value per env.

Each sim keeps what is its own: a PyBullet world (scene bodies, the robot's bodies for contact queries and
rendering), its scene and HPF path, its random generator, and its reset logic (`WBCEnv.reset`). A `SimBatch` holds
the per-step state of all of them in rows; the gymnasium env `wbc/*-v0` is a batch of one, the TorchRL
`BatchedWBCEnv` a batch of `num_sims`: one implementation of the step for both.

What is per sim in a step: the random draws (each sim's generator, in the order the per-sim env drew them, so
trajectories are reproducible one sim at a time), and PyBullet's contact query, asked only for sims where the
conservative broad phase (`Kinematics.may_touch`) says a contact is possible.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.planning.hpf import SEGMENT_PAD, Path, polyline_distances
from wbc.rewards.reward_fn import RewardFn
from wbc.rewards.terms import StepContext
from wbc.sim.lidar import cast_rays
from wbc.sim.robot import RobotState, wrap


TERMINATIONS = ("success", "collision", "joint_limit", "timeout")
NO_TERMINATION, SUCCESS, COLLISION, JOINT_LIMIT, TIMEOUT = 0, 1, 2, 3, 4  # codes: 1 + index in TERMINATIONS
FAR_M = 1.0e6  # padding boxes sit this far away: never hit, never touched
# Contact broad phase: a sim whose pieces stay this far from every box (on top of PyBullet's AABBs and the robot's
# `collision_margin_m`) cannot be in contact, and PyBullet is not asked. 0: the pieces contain the links' AABBs,
# which contain the shapes with PyBullet's margin, so a contact (signed distance below `collision_margin_m`) needs
# an overlap; an extra 2 cm here tripled the queries and changed no trajectory (experiments/results/benchmarks.md).
BROAD_PHASE_MARGIN_M = 0.0
BROAD_PHASE_MIN_SIMS = 4


class _PaddedRows:
    """Per-sim lists of rows of different lengths as one array [n, K, d] (K the longest so far) plus a count per
    sim; the rest of a sim's rows hold `fill`. A row is rewritten in place; the array grows when one is longer."""

    def __init__(self, n: int, fill: np.ndarray) -> None:
        self.fill = np.asarray(fill, dtype=np.float64)
        self.array = np.broadcast_to(self.fill, (n, 1, len(self.fill))).copy()
        self.counts = np.zeros(n, dtype=np.int64)

    def set(self, row: int, values: np.ndarray) -> None:
        k = len(values)
        if k > self.array.shape[1]:
            grown = np.broadcast_to(self.fill, (len(self.array), k, len(self.fill))).copy()
            grown[:, :self.array.shape[1]] = self.array
            self.array = grown
        self.array[row] = self.fill
        self.array[row, :k] = values
        self.counts[row] = k


class SimBatch:
    """The per-step state of `sims` (all built with the same configuration) and their step, as arrays."""

    def __init__(self, sims: list) -> None:  # of wbc.envs.wbc_env.WBCEnv (which builds its own batch of one)
        if not sims:
            raise ValueError("SimBatch: no sims")
        first = sims[0]
        for s in sims[1:]:
            if (s.robot_p, s.lidar_p, s.reward_fn.weights, s.scene_kind, s.timeout_s, s.hold_time_s,
                    s.hold_shape, s.action_repeat) != (first.robot_p, first.lidar_p, first.reward_fn.weights,
                                                       first.scene_kind, first.timeout_s, first.hold_time_s,
                                                       first.hold_shape, first.action_repeat):
                raise ValueError("SimBatch: sims must share one configuration")
        self.sims = sims
        self.n = n = len(sims)
        self.kin = first.robot.kin
        self.lidar = first.lidar
        self.robot_state = RobotState(n)
        self.reward_fn = RewardFn(first.reward_fn.weights)
        self.reward_fn.reset(n)
        self.term_names = list(self.reward_fn.weights)
        self.tolerance = np.full(n, first.tolerance_m)
        self.hold_count = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.path_dev = np.zeros(n)
        self.path_left = np.zeros(n)
        self.path_left_init = np.ones(n)
        self.goal = np.zeros((n, 4))
        self._scan_boxes = _PaddedRows(n, [FAR_M, FAR_M, FAR_M + 1, FAR_M + 1])  # the LIDAR's, 2D
        self._boxes = _PaddedRows(n, [FAR_M, FAR_M, FAR_M, FAR_M + 1, FAR_M + 1, FAR_M + 1])  # all, for contacts
        self._segments = _PaddedRows(n, SEGMENT_PAD)  # the HPF paths' (Path.segments)
        self._paths: list[Path | None] = [None] * n
        self._geodesic = False
        self._touching = np.ones(n, dtype=bool)  # contacts were queried at the last step (the reset checks them)
        # each sim's contacts (bodyA, linkA, bodyB, linkB) at its last colliding step, for `WBCEnv.collision_report`
        self.last_contacts: list[tuple] = [()] * n
        for i, s in enumerate(sims):
            s._adopt(self, i)
        self._box_low, self._box_high = first._box_low, first._box_high
        self._needs_safety = "safety_margin" in self.reward_fn.weights

    # ------------------------------------------------------------------ per-sim updates (at reset)
    def set_scene(self, row: int, scan_boxes_2d: np.ndarray, boxes_3d: np.ndarray, goal) -> None:
        self.goal[row] = goal
        self._scan_boxes.set(row, scan_boxes_2d)
        self._boxes.set(row, boxes_3d)

    def set_path(self, row: int, path: Path) -> None:
        self._paths[row] = path
        self._segments.set(row, path.segments)
        self._geodesic = any(p is not None and p.progress_field is not None for p in self._paths)

    def reset_row(self, row: int, path_dev: float, path_left: float) -> None:
        self.path_dev[row], self.path_left[row] = path_dev, path_left
        self.path_left_init[row] = path_left
        self.reward_fn.accumulated_hold[row] = 0.0
        self.hold_count[row] = 0
        self.steps[row] = 0
        self._touching[row] = True
        self.last_contacts[row] = ()

    ROW_FIELDS = ("tolerance", "hold_count", "steps", "path_dev", "path_left", "path_left_init", "goal", "_touching")

    def row_state(self, row: int) -> dict:
        """Sim `row`'s per-step state (robot, hold, path, tolerance), for an exact resume."""
        st = self.robot_state
        return {**{f"robot.{f}": getattr(st, f)[row].copy() for f in st.FIELDS},
                **{k: np.copy(getattr(self, k)[row]) for k in self.ROW_FIELDS},
                "accumulated_hold": float(self.reward_fn.accumulated_hold[row])}

    def load_row_state(self, row: int, state: dict) -> None:
        st = self.robot_state
        for f in st.FIELDS:
            getattr(st, f)[row] = state[f"robot.{f}"]
        for k in self.ROW_FIELDS:
            getattr(self, k)[row] = state[k]
        self.reward_fn.accumulated_hold[row] = state["accumulated_hold"]

    # ------------------------------------------------------------------ arithmetic shared by step and reset
    def path_distances(self, ee_xy: np.ndarray, rows=slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """(d_pd, d_pt) [n] of the EE points [n, 2] to each sim's path (Path.distances, for all sims at once)."""
        dev, left = polyline_distances(self._segments.array[rows], ee_xy)
        if self._geodesic:
            ids = np.arange(self.n)[rows]
            for j, i in enumerate(ids):
                field = self._paths[i].progress_field
                if field is not None:
                    left[j] = field(float(ee_xy[j, 0]), float(ee_xy[j, 1]))
        return dev, left

    def scan(self, rows=slice(None)) -> np.ndarray:
        """Noise-free ranges [n, 2 * n_beams] of all sims' lasers (analytic backend: one batch of slab tests;
        bullet backend: each sim's PyBullet ray batch)."""
        pose = self.robot_state.pose[rows]
        if self.lidar.p.backend == "bullet":
            ids = np.arange(self.n)[rows]
            return np.stack([self.sims[i].lidar.ranges(self.sims[i].robot.laser_poses()) for i in ids])
        origins, headings = self.kin.laser_poses(pose)
        o, d = self.lidar.beams_batched(origins, headings)
        p = self.lidar.p
        return cast_rays(o, d, self._scan_boxes.array[rows], self._scan_boxes.counts[rows], p.range_min_m,
                         p.range_max_m)

    def observe(self, ee: np.ndarray, clean: np.ndarray, scan_noise, obs_noise, rows=slice(None)) -> np.ndarray:
        """Observations [n, 412] float32 (SPEC §2) for EE poses [n, 3] and noise-free scans; `scan_noise` is (z, u)
        or None, `obs_noise` [n, 6] standard normals or None."""
        first = self.sims[0]
        scan = self.lidar.noisy(clean, *scan_noise) if scan_noise is not None else clean.copy()
        g = self.goal[rows]
        dx, dy = g[:, 0] - ee[:, 0], g[:, 1] - ee[:, 1]
        c, s = np.cos(ee[:, 2]), np.sin(ee[:, 2])
        goal = np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(g[:, 3] - ee[:, 2])], axis=1)
        st = self.robot_state
        vel = self.kin.link0_velocity(st.base_vel[rows])
        if obs_noise is not None:
            goal *= 1.0 + obs_noise[:, 0:3] * first.goal_obs_noise
            vel *= 1.0 + obs_noise[:, 3:6] * first.vel_obs_noise
        obs = np.concatenate([goal, vel, st.q[rows], st.q_vel[rows], scan], axis=1).astype(np.float32)
        return np.clip(obs, self._box_low, self._box_high)

    def draw_obs_noise(self, rng: np.random.Generator) -> tuple[tuple[np.ndarray, np.ndarray] | None,
                                                                 np.ndarray | None]:
        """One sim's observation draws, in the step's order: scan normals, scan uniforms, goal and velocity."""
        k = 2 * self.lidar.p.n_beams
        scan = (rng.standard_normal(k), rng.random(k)) if self.lidar.p.noise else None
        obs = rng.standard_normal(6) if self.sims[0].obs_noise else None
        return scan, obs

    # ------------------------------------------------------------------ the step
    def act(self, actions: np.ndarray, check: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                                    dict]:
        """One action of every sim, held for `action_repeat` simulator steps (`step`'s returns, the rewards and the
        reward terms summed over the steps; with action_repeat 1 exactly `step`). A sim whose episode ends on a step
        stops there: its later steps are undone (robot, hold and path state, its last termination), so it returns
        the observation, termination and state of the step it ended on, as with one step per action."""
        repeat = self.sims[0].action_repeat
        if repeat == 1:
            return self.step(actions, check)
        # the observation of a step inside the repeat is only used where the sim's episode ends on it: the others
        # are not computed (their noise is still drawn, so every generator advances as before)
        obs, reward, terminated, truncated, info = self.step(actions, check, observe_all=False)
        reward, info = reward.copy(), {k: v.copy() for k, v in info.items()}
        for k in range(1, repeat):
            ended = terminated | truncated
            if ended.all():
                break
            frozen = self._row_state(ended)
            o, r, te, tr, inf = self.step(actions, check=False, observe_all=k == repeat - 1)
            self._restore_rows(ended, frozen)
            live = ~ended
            obs[live], reward[live] = o[live], reward[live] + r[live]
            terminated, truncated = terminated | (te & live), truncated | (tr & live)
            info["terms"][live] += inf["terms"][live]
            for key in ("termination", "success", "goal_dist_m", "tolerance_m"):
                info[key][live] = inf[key][live]
        return obs, reward, terminated, truncated, info

    def _row_state(self, rows: np.ndarray) -> dict:
        st = self.robot_state
        return {**{f: getattr(st, f)[rows].copy() for f in st.FIELDS},
                **{k: getattr(self, k)[rows].copy() for k in ("hold_count", "steps", "path_dev", "path_left")},
                "accumulated_hold": np.asarray(self.reward_fn.accumulated_hold)[rows].copy(),
                "touching": self._touching[rows].copy(),
                "last_termination": [self.sims[i]._last_termination for i in np.flatnonzero(rows)],
                "last_contacts": [self.last_contacts[i] for i in np.flatnonzero(rows)]}

    def _restore_rows(self, rows: np.ndarray, saved: dict) -> None:
        st = self.robot_state
        for f in st.FIELDS:
            getattr(st, f)[rows] = saved[f]
        for k in ("hold_count", "steps", "path_dev", "path_left"):
            getattr(self, k)[rows] = saved[k]
        acc = np.array(self.reward_fn.accumulated_hold, dtype=np.float64, copy=True)
        acc[rows] = saved["accumulated_hold"]
        self.reward_fn.accumulated_hold = acc
        self._touching[rows] = saved["touching"]
        for i, last, contacts in zip(np.flatnonzero(rows), saved["last_termination"], saved["last_contacts"]):
            self.sims[i]._last_termination = last
            self.last_contacts[i] = contacts
            self.sims[i].robot.mark_moved()  # PyBullet's bodies are synced from the restored state when next asked

    def step(self, actions: np.ndarray, check: bool = True, observe_all: bool = True) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One step of every sim. `actions` [n, 5] integer bins (checked unless the caller did, `check=False`).
        Returns observations [n, 412] float32, rewards [n], terminated [n], truncated [n] and per-sim arrays: `terms`
        [n, k] (in `term_names` order), `termination` [n] codes (0 none, else 1 + index in TERMINATIONS), `success`,
        `goal_dist_m`, `tolerance_m`. With `observe_all=False` only the sims whose episode ends on this step are
        observed (the other rows are zeros): what `act` needs inside an action repeat."""
        n, first, st = self.n, self.sims[0], self.robot_state
        if check:
            bins = first.robot_p.n_bins
            if not (actions.dtype.kind in "iu" and actions.shape == (n, 5) and actions.min() >= 0
                    and actions.max() < bins):
                raise ValueError(f"actions: need integer bins 0..{bins - 1} of shape ({n}, 5), got {actions.dtype} "
                                 f"{actions.shape} in [{actions.min()}, {actions.max()}]")
        lidar_noise, obs_noise_on, act_noise = self.lidar.p.noise, first.obs_noise, first.action_noise
        k = 2 * self.lidar.p.n_beams
        act_z = np.empty((n, 4)) if act_noise else None
        scan_z, scan_u = (np.empty((n, k)), np.empty((n, k))) if lidar_noise else (None, None)
        obs_z = np.empty((n, 6)) if obs_noise_on else None
        for i, s in enumerate(self.sims):  # each sim's generator: actuation, then what `observe` needs
            rng = s.np_random
            if act_noise:
                act_z[i] = rng.standard_normal(4)
            scan, obs = self.draw_obs_noise(rng)
            if lidar_noise:
                scan_z[i], scan_u[i] = scan
            if obs_noise_on:
                obs_z[i] = obs

        joint_limit = self.kin.integrate(st, actions, act_z)
        # contacts: PyBullet only where the broad phase allows one (and once more on the step after, so that its
        # contact cache sees the robot leave); elsewhere the bodies are left where they were
        if n >= BROAD_PHASE_MIN_SIMS:
            near = self.kin.may_touch(st.pose, st.q, self._boxes.array, BROAD_PHASE_MARGIN_M
                                      + first.robot_p.collision_margin_m)
        else:  # for a sim or two, asking PyBullet costs less than the broad phase's array calls
            near = np.ones(n, dtype=bool)
        query = near | self._touching
        self._touching = near
        collision = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(query):
            r = self.sims[i].robot
            r.sync()
            contacts = r.collisions()
            collision[i] = bool(contacts)
            if contacts:
                self.last_contacts[i] = tuple(contacts)
        for i in np.flatnonzero(~query):
            self.sims[i].robot.mark_moved()

        ee = self.kin.ee_poses(st.pose, st.q)
        clean = self.scan() if observe_all or self._needs_safety else None
        d_goal = np.hypot(self.goal[:, 0] - ee[:, 0], self.goal[:, 1] - ee[:, 1])
        path_dev, path_left = self.path_distances(ee[:, :2])
        self.steps += 1

        in_tol = d_goal <= self.tolerance
        success = in_tol & (self.hold_count >= first.hold_steps_needed) & ~(collision | joint_limit)
        left = ~in_tol & (self.hold_count > 0)
        self.hold_count = np.where(in_tol, self.hold_count + 1, 0)
        safety = (np.min(clean - self.lidar.calibration, axis=1) if self._needs_safety else np.full(n, math.inf))
        ctx = StepContext(
            dt_s=first.dt, timeout_s=first.timeout_s, hold_time_s=first.hold_time_s, tolerance_m=self.tolerance,
            goal_dist_m=d_goal, in_tolerance=in_tol, left_tolerance=left,
            accumulated_hold=self.reward_fn.accumulated_hold, path_dev_prev_m=self.path_dev, path_dev_m=path_dev,
            path_left_prev_m=self.path_left, path_left_m=path_left, path_left_init_m=self.path_left_init,
            collision=collision, joint_limit=joint_limit, success=success, safety_dist_m=safety,
            safety_threshold_m=first.safety_threshold_m, base_speed_mps=np.hypot(st.base_vel[:, 0], st.base_vel[:, 1]),
            hold_distance_shape=first.hold_shape)
        reward, terms = self.reward_fn(ctx)
        self.path_dev, self.path_left = path_dev, path_left

        code = np.where(collision, COLLISION, np.where(joint_limit, JOINT_LIMIT, np.where(
            success, SUCCESS, np.where(self.steps >= first.max_steps, TIMEOUT, NO_TERMINATION))))
        for i in np.flatnonzero(code):
            self.sims[i]._last_termination = TERMINATIONS[code[i] - 1]
        for i in np.flatnonzero(code == NO_TERMINATION):
            self.sims[i]._last_termination = None
        term_arr = np.empty((n, len(self.term_names)))
        for j, name in enumerate(self.term_names):
            term_arr[:, j] = terms[name]
        terminated = (code == COLLISION) | (code == JOINT_LIMIT) | (code == SUCCESS)
        info = {"terms": term_arr, "termination": code, "success": success, "goal_dist_m": d_goal,
                "tolerance_m": self.tolerance.copy()}
        if observe_all:
            obs = self.observe(ee, clean, (scan_z, scan_u) if lidar_noise else None, obs_z)
        else:
            obs = np.zeros((n, len(self._box_low)), dtype=np.float32)
            rows = np.flatnonzero(code)
            if len(rows):
                obs[rows] = self.observe(ee[rows], clean[rows] if clean is not None else self.scan(rows),
                                         (scan_z[rows], scan_u[rows]) if lidar_noise else None,
                                         obs_z[rows] if obs_noise_on else None, rows)
        return obs, np.asarray(reward, dtype=np.float64), terminated, code == TIMEOUT, info
