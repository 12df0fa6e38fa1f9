import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from wbc.envs import ENV_IDS
from wbc.planning.hpf import Path

IDS = list(ENV_IDS)
STILL = np.array([2, 2, 2, 2, 2])


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_without_warnings(env_id, make_env):
    env = make_env(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert env.observation_space.shape == (412,)
    assert env.action_space.nvec.tolist() == [5] * 5


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_actions_same_trajectory(env_id, make_env):
    runs = []
    for _ in range(2):
        env = make_env(env_id)
        obs, _ = env.reset(seed=7)
        actions = np.random.default_rng(3)
        traj = [obs]
        for _ in range(150):
            obs, r, term, trunc, info = env.step(actions.integers(0, 5, 5))
            traj += [obs, np.array([r])]
            if term or trunc:
                traj.append(env.reset()[0])
        runs.append(np.concatenate([np.ravel(t) for t in traj]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_different_seeds_different_layouts(make_env):
    env = make_env("wbc/Corridor-v0")
    env.reset(seed=1)
    a = env.unwrapped.scene
    env.reset(seed=2)
    assert env.unwrapped.scene.boxes != a.boxes
    gap = make_env("wbc/GapTest-v0")
    gap.reset(seed=1)
    b = gap.unwrapped.scene
    gap.reset(seed=2)
    assert gap.unwrapped.scene.boxes != b.boxes and gap.unwrapped.scene.goal != b.goal


@pytest.mark.parametrize("reward", ["clamp", "baseline"])
def test_breakdown_sums_to_reward_and_reasons(reward, make_env):
    env = make_env("wbc/Gap-v0", reward=reward)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    reasons = set()
    for _ in range(600):
        _, r, term, trunc, info = env.step(rng.integers(0, 5, 5))
        assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert info["termination"] in ("", "success", "collision", "joint_limit", "timeout")
        if term or trunc:
            assert info["termination"] != ""
            reasons.add(info["termination"])
            env.reset()
    assert reasons
    expected = {"time", "path_deviation", "path_progress", "hold_time", "hold_distance", "hold_refund",
                "collision", "success"} | ({"joint_limit", "safety_margin"} if reward == "baseline" else set())
    assert set(info["reward_terms"]) == expected


def quiet_env(make_env, reward, env_id="wbc/Gap-v0", **kw):
    env = make_env(env_id, reward=reward, obs_noise=False, action_noise=False,
                   lidar_params={"noise": False}, **kw)
    env.reset(seed=0)
    return env, env.unwrapped


@pytest.mark.parametrize("reward", ["clamp", "baseline"])
def test_move_towards_goal_hand_computed(reward, make_env):
    env, u = quiet_env(make_env, reward)
    u.robot.reset(5.0, 3.0, -math.pi / 2, 0.0, -1.0)
    ee = u.robot.ee_pose()
    # a straight 2 m path from the EE along -y (the tunnel direction)
    u.path = Path(np.array([ee[:2], ee[:2] + (0.0, -2.0)]))
    u.path_dev, u.path_left, u.path_left_init = 0.0, 2.0, 2.0
    _, r, term, trunc, info = env.step(np.array([4, 2, 2, 2, 2]))  # +0.006 m/s forward (= -y)
    moved = 0.006 * 0.04
    t = info["reward_terms"]
    assert t["time"] == pytest.approx(-15 * 0.04 / 120)
    assert t["path_progress"] == pytest.approx(50 * moved / 2.0, rel=1e-6)
    assert t["path_deviation"] == pytest.approx(0.0, abs=1e-9)
    assert t["collision"] == t["success"] == t["hold_time"] == 0.0
    if reward == "baseline":
        assert t["safety_margin"] == 0.0 and t["joint_limit"] == 0.0  # 1.95 m from the blocks, far above d_th
    assert r == pytest.approx(-0.005 + 50 * moved / 2.0, rel=1e-6)
    assert not (term or trunc)


@pytest.mark.parametrize("reward", ["clamp", "baseline"])
def test_collision_terminates_with_penalty(reward, make_env):
    env, u = quiet_env(make_env, reward)
    u.robot.reset(5.0, 1.05 + 0.469 + 0.001, -math.pi / 2, 0.0, -2.0)  # front edge 1 mm off the block faces
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.array([4, 2, 2, 2, 2]))
        if term:
            break
    assert info["termination"] == "collision"
    assert info["reward_terms"]["collision"] == -60.0


def test_joint_limit_terminates_baseline_only(make_env):
    env, u = quiet_env(make_env, "baseline")
    u.robot.reset(5.0, 3.0, -math.pi / 2, 0.0, -0.0698 - 0.05)
    for k in range(100):
        _, r, term, trunc, info = env.step(np.array([2, 2, 2, 2, 4]))
        if term:
            break
    assert info["termination"] == "joint_limit"
    assert info["reward_terms"]["joint_limit"] == -20.0
    env, u = quiet_env(make_env, "clamp")
    u.robot.reset(5.0, 3.0, -math.pi / 2, 0.0, -0.0698 - 0.05)
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.array([2, 2, 2, 2, 4]))
        assert not term
    assert "joint_limit" not in info["reward_terms"]
    assert u.robot.q[1] == pytest.approx(-0.0698 - 0.01)


@pytest.mark.parametrize("reward", ["clamp", "baseline"])
def test_full_hold_to_success(reward, make_env):
    env, u = quiet_env(make_env, reward)
    u.set_tolerance(5.0)  # the EE is well within 5 m of the goal from the start
    d = math.hypot(*(np.array(u.scene.goal[:2]) - u.robot.ee_pose()[:2]))
    held = 0.0
    for k in range(1, 27):
        _, r, term, trunc, info = env.step(STILL)
        t = info["reward_terms"]
        if k <= 25:  # T_h = 1 s = 25 steps of holding, success on the 26th (SPEC §4.1)
            assert not term
            assert t["hold_time"] == pytest.approx(20 * 0.04 / 1.0)
            assert t["hold_distance"] == pytest.approx(40 * (1 - d / 5.0) * 0.04, rel=1e-6)
            held += t["hold_time"] + t["hold_distance"]
        else:
            assert term and info["termination"] == "success" and info["is_success"]
            assert t["success"] == 10.0 and t["hold_time"] == 0.0
    assert u.accumulated_hold == pytest.approx(held)


def test_leaving_the_tolerance_refunds_the_hold(make_env):
    env, u = quiet_env(make_env, "clamp")
    u.set_tolerance(5.0)
    held = 0.0
    for _ in range(10):
        _, _, _, _, info = env.step(STILL)
        held += info["reward_terms"]["hold_time"] + info["reward_terms"]["hold_distance"]
    u.set_tolerance(0.01)
    _, r, term, _, info = env.step(STILL)
    assert info["reward_terms"]["hold_refund"] == pytest.approx(-held)
    assert not term and u.accumulated_hold == 0.0


def test_clamp_holds_joint_at_limit_for_500_steps(make_env):
    env, u = quiet_env(make_env, "clamp", timeout_s=1000.0)
    u.robot.reset(5.0, 3.0, -math.pi / 2, 0.0, -1.0)
    lo, hi = u.robot.lower, u.robot.upper
    for k in range(500):
        a = np.array([2, 2, 2, 2, 4 if k < 250 else 0])  # straighten into the upper, then fold into the lower limit
        _, _, term, trunc, info = env.step(a)
        assert not (term or trunc), info["termination"]
        assert np.all(u.robot.q >= lo) and np.all(u.robot.q <= hi)
        assert env.observation_space.contains(_last_obs(u))
    assert u.robot.q[1] == pytest.approx(lo[1] + 0.01)


def _last_obs(u):
    return u._observe(np.random.default_rng(0), u.robot.ee_pose())[0]


def test_set_tolerance_through_unwrapped(make_env):
    env = make_env("wbc/Gap-v0", tolerance_m=0.3)
    env.reset(seed=0)
    env.unwrapped.set_tolerance(0.05)
    _, _, _, _, info = env.step(STILL)
    assert info["tolerance_m"] == 0.05


@pytest.mark.parametrize("kw,name", [
    ({"reward_weights": {"bogus": 1.0}}, "bogus"), ({"tolerance_m": -0.1}, "tolerance_m"),
    ({"scene_params": {"tunnel_width_m": (0.4, 0.3)}}, "tunnel_width_m"), ({"reward": "nope"}, "nope"),
    ({"scene_params": {"nonsense": 1}}, "nonsense"), ({"timeout_s": 0}, "timeout_s"),
    ({"lidar_params": {"backend": "gpu"}}, "backend"), ({"prob_proceed": 2.0}, "prob_proceed"),
])
def test_bad_kwargs_are_one_line_value_errors(kw, name):
    with pytest.raises(ValueError, match=name) as e:
        gym.make("wbc/Gap-v0", **kw)
    assert "\n" not in str(e.value)


def test_render_rgb_array(make_env):
    env = make_env("wbc/Gap-v0", render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.reshape(-1, 3).std(axis=0).max() > 10  # not a blank frame


def test_observation_layout(make_env):
    env, u = quiet_env(make_env, "clamp")
    obs, _ = env.reset(seed=0)
    ee = u.robot.ee_pose()
    g = np.array(u.scene.goal[:2]) - ee[:2]
    c, s = math.cos(ee[2]), math.sin(ee[2])
    np.testing.assert_allclose(obs[:2], [c * g[0] + s * g[1], -s * g[0] + c * g[1]], atol=1e-5)
    np.testing.assert_allclose(obs[6:8], u.robot.q, atol=1e-6)
    clean = u.lidar.ranges(u.robot.laser_poses())
    np.testing.assert_allclose(obs[10:], clean, atol=1e-5)
    low, high = u.obs_norm_low, u.obs_norm_high
    assert low[10] == 0.5 and high[10] == 5.0 and high[0] == 20.0 and high[3] == 0.1


def test_set_param_changes_the_next_spawns_and_names_a_bad_parameter():
    env = gym.make("wbc/Corridor-v0", prob_proceed=0.0)
    u = env.unwrapped
    u.set_param("scene.spawn_range_x_m", 0.5)
    assert u.param("scene.spawn_range_x_m") == 0.5
    for k in range(10):
        env.reset(seed=k)
        # the base spawns within 0.5 m of the goal along the corridor (link0 sits 0.317 m ahead of the base)
        assert abs(u.robot.link0_xy()[0] - u.scene.goal[0]) <= 0.5 + 0.317 + 1e-9
    u.set_param("timeout_s", 2.0)
    assert u.max_steps == 50 and u.param("timeout_s") == 2.0
    u.set_param("scene.shelf_gap_m.1", 2.0)
    assert u.scene_p.shelf_gap_m == (-0.5, 2.0)
    for name, value, match in [("scene.nope", 1.0, "no field 'nope'"), ("scene.spawn_range_x_m", -1.0, "positive"),
                               ("foo", 1.0, "not one of"), ("scene.length_m", 3.0, "range takes an index"),
                               ("timeout_s", 0.0, "timeout_s")]:
        with pytest.raises(ValueError, match=match):
            u.set_param(name, value)
    assert u.param("scene.spawn_range_x_m") == 0.5  # a refused value changes nothing
    env.close()


def test_the_settings_are_views_of_the_one_config():
    """A sim's settings are read from its `cfg` (no copies that a curriculum could leave behind); its saved state
    carries the config, and a state saved before the tolerance lived there still loads."""
    u = gym.make("wbc/Gap-v0").unwrapped
    u.reset(seed=0)
    u.set_param("tolerance_m", 0.2)
    u.set_param("prob_new_layout", 0.5)
    assert u.cfg.tolerance_m == u.tolerance_m == u._batch.tolerance[u._row] == 0.2
    assert u.cfg.prob_new_layout == u.prob_new_layout == 0.5
    with pytest.raises(AttributeError):
        u.timeout_s = 3.0  # read-only: change the config instead (set_param)
    state = u.sim_state()
    fresh = gym.make("wbc/Gap-v0").unwrapped
    fresh.reset(seed=1)
    fresh.load_sim_state(state)
    assert fresh.cfg == u.cfg and fresh._batch.tolerance[fresh._row] == 0.2
    old = {k: v for k, v in state.items()}
    old.update(cfg=state["cfg"].replace(tolerance_m=0.5), tolerance_m=0.3, start_fraction=1.0)  # the old layout
    fresh.load_sim_state(old)
    assert fresh.tolerance_m == 0.3 and fresh._batch.tolerance[fresh._row] == 0.3
    u.close()
    fresh.close()


def test_a_world_emptied_between_layouts_gives_the_same_trajectories():
    """World's fresh start (resetSimulation, the robot and marker built again; what bounds PyBullet's memory over a
    long run) changes nothing an episode sees: the same seeded episodes with the client emptied at every new layout
    and never, random actions, collisions included."""
    from wbc.envs.sims import TERMINATIONS, SimBatch

    runs = []
    for every in (1, 10**9):
        sims = [gym.make("wbc/Corridor-v0", disable_env_checker=True).unwrapped for _ in range(4)]
        for s in sims:
            s.world.fresh_start_every = every
        batch, rng, out, ends = SimBatch(sims), np.random.default_rng(0), [], []
        for i, s in enumerate(sims):
            out.append(s.reset(seed=i)[0])
        for t in range(600):
            obs, r, te, tr, info = batch.step(rng.integers(0, 5, (4, 5)))
            out += [obs, r]
            for i in np.flatnonzero(te | tr):
                ends.append(TERMINATIONS[info["termination"][i] - 1])
                out.append(sims[i].reset(seed=int(1000 + 10 * t + i))[0])  # a new layout at every reset
        runs.append((np.concatenate([np.ravel(x) for x in out]), ends, sum(s.world.fresh_starts for s in sims)))
        for s in sims:
            s.close()
    (a, ends_a, fresh_a), (b, ends_b, fresh_b) = runs
    assert fresh_a >= 3 and fresh_b == 0 and "collision" in ends_a
    assert ends_a == ends_b
    np.testing.assert_array_equal(a, b)
