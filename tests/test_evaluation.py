import json
import sys

import pytest
import torch

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter

from wbc.agent.models import actor_critic_for
from wbc.confio import load_option
from wbc.evaluation import eval_env_cfg, evaluate, wilson_interval, write_eval


def test_wilson_interval_known_values():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(81, 100) == pytest.approx((0.7222, 0.8749), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_wilson_interval_is_scipys_bit_for_bit():
    from statistics import NormalDist

    import scipy.stats

    from wbc.evaluation import Z95

    assert Z95 == pytest.approx(NormalDist().inv_cdf(0.975), abs=1e-15)
    for n in (*range(1, 41), 99, 100, 200, 300, 1000):
        for k in range(n + 1):
            ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            assert wilson_interval(k, n) == (float(ci.low), float(ci.high)), (k, n)


def test_scripted_evaluation_summary():
    kw = eval_env_cfg(load_option("env", "gap"), load_option("reward", "clamp"))
    res = evaluate("wbc/Gap-v0", kw, [0.05], episodes=2, seed=0, policies=["scripted"], checkpoint=None, workers=1)
    s = res["scripted"]["0.05"]
    assert s["episodes"] == 2 and sum(s["terminations"].values()) == 2
    assert s["success_rate"] == s["successes"] / 2
    lo, hi = s["wilson95"]
    assert 0 <= lo <= s["success_rate"] <= hi <= 1
    assert s["mean_episode_time_s"] > 0


def test_episodes_binned_by_the_layouts_features():
    """Gap-env-test draws tunnel width, length and goal depth per layout: the layouts record the values they drew
    (inside the test's ranges), and `by_feature` splits the episodes into equal-width bins that partition them."""
    from wbc.sim.scenes import GAP_FEATURES, GAP_TEST

    kw = eval_env_cfg(load_option("env", "gap_test"), load_option("reward", "clamp"))
    res = evaluate("wbc/GapTest-v0", kw, [0.5], episodes=6, seed=0, policies=["random"], checkpoint=None,
                   workers=1, bins={"tunnel_width_m": 2, "goal_depth_m": 3})
    s = res["random"]["0.5"]
    by = s["by_feature"]
    assert set(by) == {"tunnel_width_m", "goal_depth_m"} and len(by["tunnel_width_m"]) == 2
    for name, rows in by.items():
        assert sum(r["episodes"] for r in rows) == s["episodes"] == 6
        assert sum(r["successes"] for r in rows) == s["successes"]
        assert all(a["range"][1] == pytest.approx(b["range"][0]) for a, b in zip(rows, rows[1:]))
        assert sum(sum(r["terminations"].values()) for r in rows) == 6
    rows = s["episode_rows"]  # one per episode, in seed order, with the features the bins were made from
    assert [r["seed"] for r in rows] == list(range(6)) and sum(r["success"] for r in rows) == s["successes"]
    assert {r["termination"] for r in rows} <= set(s["terminations"]) and all(set(GAP_FEATURES) <= set(r) for r in rows)
    first = by["goal_depth_m"][0]
    assert sum(first["range"][0] <= r["goal_depth_m"] <= first["range"][1] for r in rows) >= first["episodes"]
    lo, hi = by["tunnel_width_m"][0]["range"][0], by["tunnel_width_m"][-1]["range"][1]
    assert GAP_TEST["tunnel_width_m"][0] <= lo < hi <= GAP_TEST["tunnel_width_m"][1]
    from wbc.evaluation import rollouts

    eps = rollouts("wbc/GapTest-v0", kw, 0.5, [0, 1, 2], "random", None, workers=1)
    for e in eps:
        f = dict(e.features)
        assert tuple(f) == GAP_FEATURES
        assert GAP_TEST["tunnel_length_m"][0] <= f["tunnel_length_m"] <= GAP_TEST["tunnel_length_m"][1]
        assert GAP_TEST["goal_depth_m"][0] - 1e-9 <= f["goal_depth_m"] <= GAP_TEST["goal_depth_m"][1] + 1e-9
        assert abs(f["goal_lateral_m"]) <= f["tunnel_width_m"] / 2


def test_episode_time_counts_simulator_steps_under_action_repeat():
    """With each action held for 4 simulator steps, an episode's time is its simulator steps x 0.04 s, not its
    decisions x 0.04 s: a 0.4 s timeout (10 steps) ends inside the third held action, after 0.4 s."""
    from wbc.evaluation import rollouts, summarise

    still = eval_env_cfg({**load_option("env", "gap"), "action_repeat": 4}, load_option("reward", "clamp"))
    kw = still.replace(timeout_s=0.4)
    eps = rollouts("wbc/Gap-v0", kw, 0.05, [0, 1], "random", None, workers=1)
    assert [e.termination for e in eps] == ["timeout", "timeout"]
    assert [e.steps for e in eps] == [3, 3] and [e.time_s for e in eps] == pytest.approx([0.4, 0.4])
    assert summarise(eps)["mean_episode_time_s"] == pytest.approx(0.4)


def test_collisions_say_which_robot_part_touched_what():
    """A collision episode records its contacts as `<robot part> -> <what>` (the base or a Panda link, against a
    scene box's kind or the robot itself); other endings record none; the summary counts episodes per part and per
    obstacle kind."""
    from wbc.evaluation import rollouts, summarise

    kw = eval_env_cfg(load_option("env", "corridor"), load_option("reward", "clamp"))
    eps = rollouts("wbc/Corridor-v0", kw, 0.5, list(range(6)), "random", None, workers=1)
    hits = [e for e in eps if e.termination == "collision"]
    assert hits, "random actions in Corridor-env end some episodes in a collision"
    kinds = {"wall", "obstacle", "bookcase", "block", "robot"}
    for e in eps:
        assert bool(e.collided) == (e.termination == "collision")
        for c in e.collided:
            part, what = c.split(" -> ")
            assert (part == "base" or part.startswith("panda_")) and what in kinds
    s = summarise(eps)
    assert sum(s["collisions_by_part"].values()) >= len(hits) and max(s["collisions_by_part"].values()) <= len(hits)
    assert set(s["collisions_by_obstacle"]) <= kinds


@pytest.fixture(params=["ppo", "ppo_fast"])
def tiny_checkpoint(tmp_path, request):
    """An untrained checkpoint as the trainer writes it, for the paper network and for the MLP preset (whose
    running observation statistics must reach the evaluation through the state dict)."""
    torch.manual_seed(0)
    env_cfg, reward_cfg = load_option("env", "gap"), load_option("reward", "baseline")
    agent = load_option("agent", request.param)
    from wbc.envs.wbc_env import WBCEnv

    sim = WBCEnv(scene="gap")
    ac = actor_critic_for(sim, agent)
    sim.close()
    ac.obs_norm.update(torch.randn(64, 412) * 2 + 1)
    cfg = {"env": env_cfg, "reward": reward_cfg, "agent": agent, "budget": {"name": "smoke", "frames": 0}, "seed": 0}
    path = tmp_path / "run" / "checkpoints" / "latest.pt"
    path.parent.mkdir(parents=True)
    torch.save({"model": ac.module.state_dict(), "config": cfg, "frames": 0, "iteration": 0}, path)
    return path


def test_learned_policy_sampled_and_greedy_reproducible(tiny_checkpoint, tmp_path):
    state = torch.load(tiny_checkpoint, weights_only=True)
    cfg = state["config"]
    outs = [write_eval(tmp_path / f"e{k}.json", policy="learned", env_cfg=cfg["env"], reward_cfg=cfg["reward"],
                       tolerances=[0.5], episodes=2, seed=7, workers=1, checkpoint=str(tiny_checkpoint))
            for k in range(2)]
    assert set(outs[0]["results"]) == {"sampled", "greedy"}
    assert outs[0]["results"] == outs[1]["results"]  # same seeds, same episodes
    on_disk = json.loads((tmp_path / "e0.json").read_text())
    assert on_disk["results"]["greedy"]["0.5"]["episodes"] == 2
    assert on_disk["host"]["cpu"] and on_disk["host"]["torch"] == torch.__version__ and on_disk["workers"] == 1


def test_cli_scripted_and_bad_input(tmp_path):
    out = tmp_path / "s.json"
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap", "tolerances=[0.05]",
                      "episodes=1", "workers=1", f"out={out}"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(out.read_text())["results"]["scripted"]["0.05"]["episodes"] == 1
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "run=/nonexistent"], capture_output=True, text=True,
                     timeout=120)
    assert p.returncode == 2 and "does not exist" in p.stderr and "Traceback" not in p.stderr
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap", "tolerances=[-1]"],
                     capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "tolerances" in p.stderr


def test_cli_scene_override_changes_one_layout_factor(tmp_path):
    """`+scene.<field>=` replaces a field of the evaluation env's generator: Gap-env-test's goals drawn from the
    given depth range only (the other ranges kept), the override recorded; it needs out=, and an unknown field is
    named before any episode runs."""
    out = tmp_path / "shallow.json"
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap_test", "tolerances=[0.5]",
                      "episodes=3", "workers=1", "+scene.goal_depth_m=[0.55,0.58]", "bins=[goal_depth_m,tunnel_width_m]",
                      f"out={out}"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    e = json.loads(out.read_text())
    assert e["scene_overrides"] == {"goal_depth_m": [0.55, 0.58]}
    rows = e["results"]["scripted"]["0.5"]["episode_rows"]
    assert len(rows) == 3 and all(0.55 - 1e-9 <= r["goal_depth_m"] <= 0.58 + 1e-9 for r in rows)
    assert len({round(r["tunnel_width_m"], 6) for r in rows}) > 1  # the test's width range still drawn
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap_test",
                      "+scene.goal_depth_m=[0.55,0.58]"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "out=" in p.stderr and "Traceback" not in p.stderr
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap_test",
                      "+scene.goal_dpth_m=[0.5,0.6]", f"out={tmp_path / 'x.json'}"], capture_output=True, text=True,
                     timeout=120)
    assert p.returncode == 2 and "goal_dpth_m" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "x.json").exists()
