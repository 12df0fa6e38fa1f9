"""The gymnasium env: world + robot + LIDAR + scene + HPF path + reward, composed; `step()` stays short.

Observation (412 float32, SPEC §2): goal (x, y, yaw) in the EE frame | panda_link0 velocity (vx, vy, w) in the base
frame | q1, q4 | dq1, dq4 | 201 front ranges | 201 rear ranges. Action: MultiDiscrete([5] * 5) accelerations of base
x, y, yaw (base frame) and q1, q4 (SPEC §3).

This class is one sim: its configuration, PyBullet world, scene, path and reset logic. The step itself is
`wbc.envs.sims.SimBatch`'s array code; a standalone env is a batch of one, and `BatchedWBCEnv` adopts many envs into
one batch.
"""

from __future__ import annotations

import math
import time
from typing import Any

import gymnasium as gym
import numpy as np

from wbc.envs.config import WBCEnvCfg
from wbc.envs.start_library import StartLibrary
from wbc.envs.sims import TERMINATIONS, SimBatch
from wbc.planning.hpf import HPFPlanner, Path
from wbc.rewards.reward_fn import RewardFn
from wbc.sim import scenes
from wbc.sim.lidar import Lidar
from wbc.sim.robot import BASE_Z_M, LASER_OFFSETS_M, Robot
from wbc.sim.world import World

GOAL_RANGE_M = 20.0  # world.size of the reference: Box bound of the goal position (SPEC §2)
MAX_SPAWN_TRIES = 150  # per layout, then a new layout (SPEC §5.1)
MAX_LAYOUTS = 50


class WBCEnv(gym.Env):
    """Reach-and-hold with a mobile manipulator in Corridor-env or Gap-env (train / test)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, cfg: WBCEnvCfg | None = None, **kwargs: Any) -> None:
        """`WBCEnv(cfg)` with a `WBCEnvCfg`, or `WBCEnv(**kwargs)` with `WBCEnvCfg.from_kwargs`'s keywords."""
        super().__init__()
        if cfg is None:
            cfg = WBCEnvCfg.from_kwargs(**kwargs)
        elif not isinstance(cfg, WBCEnvCfg):
            raise ValueError(f"cfg: {type(cfg).__name__} is not a WBCEnvCfg")
        elif kwargs:
            raise ValueError(f"WBCEnv: pass a cfg or keywords, not both (got cfg and {sorted(kwargs)})")
        self._configure(cfg)
        self._build()

    def _configure(self, cfg: WBCEnvCfg) -> None:
        """The sim's one configuration (already checked) and the reward function built from it; no PyBullet here.
        Every setting below is read from `self.cfg`, so a curriculum that changes one replaces `cfg` and nothing
        else can lag behind."""
        self.cfg = cfg
        self.reward_fn = RewardFn(cfg.reward.active_weights)

    # the settings, as read-only views of `cfg` (what the sim, the batch and the controllers read)
    robot_p = property(lambda self: self.cfg.robot)
    lidar_p = property(lambda self: self.cfg.lidar)
    scene_kind = property(lambda self: self.cfg.scene)
    scene_p = property(lambda self: self.cfg.scene_params)
    tolerance_m = property(lambda self: self.cfg.tolerance_m)
    timeout_s = property(lambda self: self.cfg.timeout_s)
    action_repeat = property(lambda self: self.cfg.action_repeat)
    dt = property(lambda self: self.cfg.robot.dt_s)
    max_steps = property(lambda self: int(round(self.cfg.timeout_s / self.cfg.robot.dt_s)))
    hold_time_s = property(lambda self: self.cfg.reward.hold_time_s)
    hold_steps_needed = property(lambda self: int(round(self.cfg.reward.hold_time_s / self.cfg.robot.dt_s)))
    hold_shape = property(lambda self: self.cfg.reward.hold_distance_shape)
    safety_threshold_m = property(lambda self: self.cfg.reward.safety_threshold_m)
    path_progress = property(lambda self: self.cfg.reward.path_progress)
    obs_noise = property(lambda self: self.cfg.noise.obs)
    action_noise = property(lambda self: self.cfg.noise.action)
    goal_obs_noise = property(lambda self: self.cfg.noise.goal_obs_std)
    vel_obs_noise = property(lambda self: self.cfg.noise.vel_obs_std)
    prob_new_layout = property(lambda self: self.cfg.prob_new_layout)
    prob_proceed = property(lambda self: self.cfg.prob_proceed)
    render_mode = property(lambda self: self.cfg.render_mode)
    render_size = property(lambda self: self.cfg.render_size)
    hpf_cells_per_m = property(lambda self: self.cfg.hpf_cells_per_m)
    start_library_path = property(lambda self: self.cfg.start_library)
    start_fraction = property(lambda self: self.cfg.start_fraction)  # the reverse start curriculum; 1 = off

    def _build(self) -> None:
        """World, robot, sensors, planner and spaces."""
        self.world = World()
        self.robot = Robot(self.world, self.robot_p)
        self.lidar = Lidar(self.world, self.lidar_p)
        self.lidar.calibrate(LASER_OFFSETS_M)
        self.scan_z = BASE_Z_M + LASER_OFFSETS_M[0][2]
        self.planner = HPFPlanner(cells_per_m=self.hpf_cells_per_m, progress=self.path_progress)
        self.world.build(self._make_marker)

        self.action_space = gym.spaces.MultiDiscrete([self.robot_p.n_bins] * 5)
        self.obs_norm_low, self.obs_norm_high = self._norm_bounds()
        low, high = self.obs_norm_low.copy(), self.obs_norm_high.copy()
        lin = self.robot_p.base_speed_max_mps + self.robot_p.base_yaw_rate_max_radps * 0.317
        low[3:5], high[3:5] = -2 * lin, 2 * lin  # link0 velocity includes w x r (SPEC §9 item 16)
        low[5], high[5] = -2 * self.robot_p.base_yaw_rate_max_radps, 2 * self.robot_p.base_yaw_rate_max_radps
        low[10:], high[10:] = 0.0, self.lidar_p.range_max_m  # ranges can be below the 0.5 m normalisation bound
        self.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._box_low, self._box_high = self.observation_space.low, self.observation_space.high

        self.scene: scenes.Scene | None = None
        self._starts = None  # the start library, loaded at the first curriculum start
        self._boxes_in_world: tuple | None = None
        self._boxes_3d = np.zeros((0, 6))
        self._last_termination: str | None = None
        self._batch: SimBatch | None = None
        self.path = None
        SimBatch([self])

    def _adopt(self, batch: SimBatch, row: int) -> None:
        """Keep this sim's per-step state in row `row` of `batch` (SimBatch calls this)."""
        self.robot.bind(batch.robot_state, row)
        self._batch, self._row = batch, row
        batch.tolerance[row] = self.tolerance_m
        if self.scene is not None:
            batch.set_scene(row, self.lidar._boxes_2d, self._boxes_3d, self.scene.goal)
            batch.set_path(row, self.path)

    # per-step state, kept in the batch (settable, for tests and tools that pose a situation by hand)
    def _batch_field(name: str, kind: type):
        return property(lambda self: kind(getattr(self._batch, name)[self._row]),
                        lambda self, v: getattr(self._batch, name).__setitem__(self._row, v))

    hold_count = _batch_field("hold_count", int)
    steps = _batch_field("steps", int)
    path_dev = _batch_field("path_dev", float)
    path_left = _batch_field("path_left", float)
    path_left_init = _batch_field("path_left_init", float)
    del _batch_field

    @property
    def path(self) -> Path | None:
        return self._path

    @path.setter
    def path(self, path: Path | None) -> None:
        self._path = path
        if path is not None and getattr(self, "_batch", None) is not None:
            self._batch.set_path(self._row, path)

    accumulated_hold = property(lambda self: float(self._batch.reward_fn.accumulated_hold[self._row]))

    # ------------------------------------------------------------------ public knobs
    def _checked_action(self, action) -> np.ndarray:
        """The action as an int array if it lies in `action_space` (integer bins, right shape), else one ValueError:
        gymnasium's `contains` alone would let floats such as 1.5 through, and list indexing would wrap -1."""
        a = np.asarray(action)
        # the space's test, written out: gymnasium's `contains` costs ~30 us, 5 % of a step
        if not (a.dtype.kind in "iu" and a.shape == self.action_space.shape and a.min() >= 0
                and a.max() < self.robot_p.n_bins):
            raise ValueError(f"action {action!r} is not in {self.action_space} (integer bins 0..{self.robot_p.n_bins - 1},"
                             f" shape {self.action_space.shape})")
        return a

    def set_start_fraction(self, fraction: float) -> None:
        """Reverse start curriculum (needs `start_library`): resets start in the last `fraction` of a solved scripted
        episode; 1 (the default) spawns as the paper's env does."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"start fraction: {fraction!r} not in [0, 1]")
        if fraction < 1.0 and self.start_library_path is None:
            raise ValueError("set_start_fraction: this env was made without start_library")
        self.cfg = self.cfg.replace(start_fraction=float(fraction))

    def set_tolerance(self, tolerance_m: float) -> None:
        """Goal tolerance d_h in metres, used from the next step on (ADR drives it)."""
        if not (isinstance(tolerance_m, (int, float, np.integer, np.floating)) and not isinstance(tolerance_m, bool)
                and math.isfinite(tolerance_m) and tolerance_m > 0):
            raise ValueError(f"tolerance_m: {tolerance_m!r} must be a positive number")
        self.cfg = self.cfg.replace(tolerance_m=float(tolerance_m))
        if getattr(self, "_batch", None) is not None:
            self._batch.tolerance[self._row] = self.tolerance_m

    def set_param(self, name: str, value: float) -> None:
        """Set one numeric parameter a curriculum drives (`WBCEnvCfg.with_param`'s names; checked the same way):
        `tolerance_m` acts from the next step on, `timeout_s` from the next step on (the time term and the step
        limit), `prob_*` and `scene.<field>` at the next reset (the next layout, goal and spawn)."""
        self.cfg = self.cfg.with_param(name, value)
        if name == "tolerance_m":
            self.set_tolerance(self.cfg.tolerance_m)  # the batch's per-step copy too

    def sim_state(self) -> dict:
        """Everything the next steps and resets of this sim depend on (its generator, layout, path, start
        fraction, curriculum-set config, last termination, per-step state): `load_sim_state` on a sim built from
        the same configuration continues bit for bit. Picklable; for an exact resume of a training."""
        return {"rng": self.np_random.bit_generator.state, "cfg": self.cfg, "scene": self.scene, "path": self.path,
                "last_termination": self._last_termination, "row": self._batch.row_state(self._row)}

    def load_sim_state(self, state: dict) -> None:
        self.np_random.bit_generator.state = state["rng"]
        cfg = state["cfg"]
        if "tolerance_m" in state:  # saved before the tolerance and the start fraction lived in cfg only
            cfg = cfg.replace(tolerance_m=state["tolerance_m"], start_fraction=state["start_fraction"])
        self.cfg = cfg
        self._set_scene(state["scene"])
        self.path = state["path"]
        self._last_termination = state["last_termination"]
        self._batch.load_row_state(self._row, state["row"])
        self._batch.tolerance[self._row] = self.tolerance_m
        self.robot.mark_moved()

    def param(self, name: str) -> float:
        """The current value of a curriculum parameter."""
        return self.tolerance_m if name == "tolerance_m" else self.cfg.param(name)

    def _norm_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds the policy normalises with (SPEC §2): o_n = (o - (high + low) / 2) / (high - low)."""
        rp, n = self.robot_p, self.lidar_p.n_beams
        low = np.concatenate([[-GOAL_RANGE_M, -GOAL_RANGE_M, -math.pi],
                              [-rp.base_speed_max_mps, -rp.base_speed_max_mps, -rp.base_yaw_rate_max_radps],
                              rp.joint_lower_rad, [-rp.joint_speed_max_radps] * 2, [0.5] * (2 * n)])
        high = np.concatenate([[GOAL_RANGE_M, GOAL_RANGE_M, math.pi],
                               [rp.base_speed_max_mps, rp.base_speed_max_mps, rp.base_yaw_rate_max_radps],
                               rp.joint_upper_rad, [rp.joint_speed_max_radps] * 2,
                               [self.lidar_p.range_max_m] * (2 * n)])
        return low, high

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        t_start = time.perf_counter()
        super().reset(seed=seed)
        rng = self.np_random
        proceed = (self._last_termination == "success" and seed is None and self.scene is not None
                   and self.scene_kind == "corridor" and rng.uniform() < self.prob_proceed)
        if proceed:
            # Continuous mode (SPEC §5.1): keep world and robot state, draw a new goal.
            self._set_scene(scenes.corridor_new_goal(rng, self.scene_p, self.scene))
        elif self.start_fraction < 1.0:
            self._start_from_library(rng)
        else:
            self._spawn(rng, new_layout=seed is not None or self.scene is None
                        or rng.uniform() < self.prob_new_layout)
        ee = self.robot.ee_pose()
        t_hpf = time.perf_counter()
        self.path = self.planner.plan(self.scene.grid_bounds, [(b.lo[0], b.lo[1], b.hi[0], b.hi[1])
                                                               for b in self.scene.planner_boxes()],
                                      (ee[0], ee[1]), self.scene.goal[:2])
        t_hpf = time.perf_counter() - t_hpf
        b, row = self._batch, self._row
        dev, left = b.path_distances(ee[None, :2], rows=[row])
        b.reset_row(row, float(dev[0]), float(left[0]))
        self._last_termination = None
        obs, _ = self._observe(rng, ee)
        timing = {"hpf": t_hpf, "total": time.perf_counter() - t_start}
        return obs, {"tolerance_m": self.tolerance_m, "path_length_m": self.path.length, "proceed": proceed,
                     "timing_s": timing}

    def _make_marker(self) -> None:  # placed at each scene's goal by `_set_scene`
        self._goal_marker = self.world.add_marker(0.04, (0.1, 0.8, 0.2, 1.0))

    def _new_layout(self, rng: np.random.Generator) -> scenes.Scene:
        if self.scene_kind == "corridor":
            return scenes.corridor(rng, self.scene_p)
        return scenes.gap(rng, self.scene_p)

    def _set_scene(self, scene: scenes.Scene) -> None:
        self.scene = scene
        if scene.boxes != self._boxes_in_world:
            self.world.set_boxes(scene.boxes)
            self.lidar.set_scene(scene.boxes, self.scan_z)
            self._boxes_in_world = scene.boxes
            self._boxes_3d = np.array([(*b.lo, *b.hi) for b in scene.boxes], dtype=np.float64).reshape(-1, 6)
        g = scene.goal
        self.world.move(self._goal_marker, g[:3])
        self._batch.set_scene(self._row, self.lidar._boxes_2d, self._boxes_3d, g)

    def _start_from_library(self, rng: np.random.Generator) -> None:
        if self._starts is None:
            self._starts = StartLibrary.load(self.start_library_path)
        scene, state = self._starts.sample(rng, self.start_fraction)
        self._set_scene(scene)
        self.robot.reset(*state)

    def _spawn(self, rng: np.random.Generator, new_layout: bool) -> None:
        for attempt in range(MAX_LAYOUTS):
            if new_layout or attempt > 0 or self.scene_kind != "corridor":
                scene = self._new_layout(rng)  # the Gap envs draw a new goal (and test geometry) every episode
            else:
                scene = scenes.corridor_new_goal(rng, self.scene_p, self.scene)
            self._set_scene(scene)
            for _ in range(MAX_SPAWN_TRIES):
                self.robot.reset(*scene.spawn.sample(rng))
                if not self.robot.collisions():
                    return
        raise RuntimeError(f"no collision-free spawn in {MAX_LAYOUTS} layouts x {MAX_SPAWN_TRIES} tries: "
                           f"check scene_params")

    def step(self, action):
        action = self._checked_action(action)
        b = self._batch
        if b.n != 1:
            raise RuntimeError("this sim belongs to a batch of several: step the batch (BatchedWBCEnv)")
        obs, reward, terminated, truncated, info = b.act(action[None], check=False)
        code = int(info["termination"][0])
        info = {"reward_terms": {k: float(info["terms"][0, j]) for j, k in enumerate(b.term_names)},
                "termination": TERMINATIONS[code - 1] if code else "", "is_success": bool(info["success"][0]),
                "goal_dist_m": float(info["goal_dist_m"][0]), "tolerance_m": self.tolerance_m}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    # ------------------------------------------------------------------ observation
    def _observe(self, rng: np.random.Generator, ee: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation and the noise-free scan, for the EE pose `ee` (x, y, heading), drawing the noise from
        `rng` (the batch's observation code, for this sim's row)."""
        b, rows = self._batch, [self._row]
        scan_noise, obs_noise = b.draw_obs_noise(rng)
        clean = b.scan(rows)
        obs = b.observe(np.asarray(ee, dtype=np.float64)[None], clean,
                        None if scan_noise is None else (scan_noise[0][None], scan_noise[1][None]),
                        None if obs_noise is None else obs_noise[None], rows)
        return obs[0], clean[0]

    # ------------------------------------------------------------------ rendering
    def collision_report(self) -> tuple[str, ...]:
        """What this sim's last collision touched, as sorted unique `<robot part> -> <what>` strings: the part is
        `base` or a Panda link (`panda_link5`, `panda_hand`, ...), what it touched a scene box's kind (`wall`,
        `obstacle`, `bookcase`, `block`) or `robot` (a self-collision); () before any collision this episode."""
        robot_bodies = (self.robot.base_body, self.robot.arm_body)
        out = set()
        for body_a, link_a, body_b, link_b in self._batch.last_contacts[self._row]:
            if body_b in robot_bodies:
                what = "robot"
            else:
                k = self.world.scene_box_index(body_b, link_b)
                what = self.scene.boxes[k].kind if k is not None else f"body {body_b}"
            out.add(f"{self.robot.part_name(body_a, link_a)} -> {what}")
        return tuple(sorted(out))

    def render(self):
        """A view from above and behind the base, centred between base and goal, so that the arm is visible
        inside a tunnel or a shelf."""
        if self.render_mode != "rgb_array":
            return None
        self.robot.ensure_synced()
        x, y, yaw = self.robot.pose
        gx, gy = self.scene.goal[:2]
        w, h = self.render_size
        target = ((x + gx) / 2, (y + gy) / 2, 0.9)
        dist = max(2.5, 0.9 * math.hypot(gx - x, gy - y) + 1.5)
        return self.world.render(target, w, h, distance_m=dist, yaw_deg=math.degrees(yaw) - 90.0, pitch_deg=-72.0)

    def close(self) -> None:
        if getattr(self, "world", None) is not None:
            self.world.close()
            self.world = None
        super().close()
