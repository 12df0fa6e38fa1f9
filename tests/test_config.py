import itertools
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter

from wbc import config as schema

CONF = str(Path(__file__).resolve().parents[1] / "conf")
schema.register()


def make(overrides=()):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def options(group):
    return sorted(p.stem for p in (Path(CONF) / group).glob("*.yaml"))


GROUPS = ["env", "reward", "adr", "budget", "logger", "agent", "protocol"]


def pairwise(groups: dict[str, list[str]]) -> list[dict[str, str]]:
    """Combinations of one option per group that together contain every pair of options of two different groups
    (greedy: each combination starts from an uncovered pair and takes, group by group, the option that covers the
    most uncovered pairs). Where two groups' options interact, some combination holds them together."""
    names = list(groups)

    def pair(x: tuple[str, str], y: tuple[str, str]) -> tuple:
        return (x, y) if names.index(x[0]) < names.index(y[0]) else (y, x)

    uncovered = {((g, a), (h, b)) for i, g in enumerate(names) for h in names[i + 1:]
                 for a in groups[g] for b in groups[h]}
    combos = []
    while uncovered:
        (g, a), (h, b) = min(uncovered)
        combo = {g: a, h: b}
        for k in names:
            if k not in combo:
                combo[k] = max(groups[k], key=lambda o: sum(pair((k, o), (k2, v)) in uncovered
                                                             for k2, v in combo.items()))
        uncovered -= {pair((g, combo[g]), (h, combo[h])) for i, g in enumerate(names) for h in names[i + 1:]}
        combos.append(combo)
    return combos


def test_pairwise_covers_every_pair_of_options_in_far_fewer_combinations():
    groups = {g: options(g) for g in GROUPS}
    combos = pairwise(groups)
    held = {frozenset([(g, c[g]), (h, c[h])]) for c in combos for g in GROUPS for h in GROUPS if g != h}
    wanted = {frozenset([(g, a), (h, b)]) for g in GROUPS for h in GROUPS if g != h
              for a in groups[g] for b in groups[h]}
    assert held == wanted
    assert all(set(c) == set(GROUPS) and all(c[g] in groups[g] for g in GROUPS) for c in combos)
    assert len(combos) < len(list(itertools.product(*groups.values()))) / 10


def test_every_option_composes_and_checks():
    """Every option of every group, each beside every option of every other group (`pairwise`: a few dozen
    compositions instead of the full product's ~1,000), and every experiment file."""
    for combo in pairwise({g: options(g) for g in GROUPS}):
        cfg = make([f"{g}={o}" for g, o in combo.items()])
        assert schema.check(cfg) is None, combo
        plain = OmegaConf.to_container(cfg, resolve=True)
        assert plain["budget"]["frames"] > 0
    for exp in options("experiment"):
        assert schema.check(make([f"+experiment={exp}"])) is None, exp


def test_the_paper_protocol_is_the_paper_agent():
    cfg = make(["protocol=paper"])
    a = cfg.agent
    assert (a.clip_epsilon, a.clip_value, a.epochs, a.gamma, a.minibatches, a.gae_lambda) == \
        (0.2, False, 30, 0.999, 8, 0.8)
    assert a.entropy_coef == pytest.approx(0.00376, rel=1e-3)
    assert cfg.reward.name == "clamp" and cfg.env.id == "wbc/Gap-v0" and cfg.adr.tolerance_start_m == 0.5
    assert a.net == "paper" and cfg.adr.enabled and cfg.adr.after is None and cfg.budget.name == "laptop"
    assert cfg.curriculum.terms == {} and cfg.evaluation.envs == []
    paper = OmegaConf.to_container(make(["budget=paper", "env=corridor"]), resolve=True)["budget"]
    assert (paper["frames"], paper["num_workers"] * paper["sims_per_worker"], paper["steps_per_sim"]) == \
        (60_000_000, 32, 2048)
    gap = OmegaConf.to_container(make(["budget=paper"]), resolve=True)["budget"]
    assert (gap["frames"], gap["num_workers"]) == (30_000_000, 16)
    assert make(["reward=baseline"]).reward.weights.joint_limit == -20.0


def test_the_default_protocol_is_the_one_that_learns_here_per_env():
    """`python -m wbc.run reward=clamp env=gap` is the one-run two-stage Gap-env protocol; env=corridor the scan-block
    learner of Table I; each env's part applies to its env only, and every experiment names its protocol."""
    gap = OmegaConf.to_container(make(), resolve=True)
    assert (gap["agent"]["name"], gap["agent"]["net"], gap["budget"]["name"]) == ("ppo_fast", "mlp", "learn")
    assert (gap["budget"]["frames"], gap["budget"]["sims_per_worker"], gap["budget"]["steps_per_sim"]) == \
        (12_000_000, 16, 128)
    take_off = schema.curriculum_terms(make())["take_off"]
    assert take_off["kind"] == "trigger" and take_off["advance_at"] == 0.9
    assert take_off["set"] == {"agent.lr": 5e-5, "agent.entropy_coef": 5e-4, "agent.desired_kl": 0.003}
    assert gap["adr"]["after"] == "take_off" and gap["adr"]["update_every"] == 16
    assert gap["evaluation"]["envs"] == ["gap", "gap_test"] and schema.check(make()) is None
    assert make(["env=gap_test"]).adr.after == "take_off"
    corridor = OmegaConf.to_container(make(["env=corridor"]), resolve=True)
    assert corridor["agent"]["net"] == "paper" and corridor["env"]["action_repeat"] == 4
    assert corridor["curriculum"]["terms"] == {} and corridor["adr"]["after"] is None
    assert corridor["agent"]["entropy_coef"] == 5e-4 and corridor["evaluation"]["envs"] == ["corridor"]
    assert corridor["budget"]["frames"] == 30_000_000
    assert (corridor["agent"]["epochs"], corridor["agent"]["lr"]) == (4, 1e-4)  # the scan net's smaller update
    smoke = OmegaConf.to_container(make(["budget=smoke"]), resolve=True)["budget"]
    assert (smoke["name"], smoke["frames"]) == ("smoke", 2048)  # a budget on the command line wins whole
    for exp in options("experiment"):
        text = (Path(CONF) / "experiment" / f"{exp}.yaml").read_text()
        assert "override /protocol:" in text, exp


def test_schema_rejects_typos_and_types():
    with pytest.raises(HydraException):
        make(["reward=nope"])
    with pytest.raises((HydraException, OmegaConfBaseException), match="budget.frames"):
        make(["budget.frames=abc"])
    with pytest.raises((HydraException, OmegaConfBaseException), match="lrr"):
        make(["agent.lrr=1"])


@pytest.mark.parametrize("override,key", [("agent.lr=-1", "agent.lr"), ("adr.tolerance_start_m=-0.1",
                                                                         "adr.tolerance_start_m"),
                                          ("budget.steps_per_sim=0", "budget.steps_per_sim"),
                                          ("adr.tolerance_end_m=0.9", "adr.tolerance_end_m"),
                                          ("agent.gamma=1.5", "agent.gamma")])
def test_value_checks_name_the_key(override, key):
    msg = schema.check(make([override]))
    assert msg is not None and msg.startswith(key) and "\n" not in msg


@pytest.mark.parametrize("override,key", [("reward.path_progress=nearest", "reward.path_progress"),
                                          ("reward.hold_time_s=-1", "reward.hold_time_s"),
                                          ("reward.clamp_eps_rad=-0.1", "reward.clamp_eps_rad"),
                                          ("reward.joint_limit_mode=soft", "reward.joint_limit_mode"),
                                          ("env.prob_proceed=1.5", "env.prob_proceed"),
                                          ("env.lidar.backend=laser", "env.lidar.backend"),
                                          ("+env.scene.tunnel_width_m=[0.3,0.2]", "env.scene.tunnel_width_m")])
def test_env_and_reward_values_are_checked_once_by_the_typed_env_config(override, key):
    """The env and reward groups' values are checked where the sims' WBCEnvCfg is built (not by schema.check),
    and the one-line message names the config key."""
    from wbc.train import env_cfg

    plain = OmegaConf.to_container(make([override]), resolve=True)
    assert schema.check(make([override])) is None
    with pytest.raises(ValueError) as e:
        env_cfg(plain)
    assert str(e.value).startswith(key) and "\n" not in str(e.value), str(e.value)


# `python -m wbc.run <args>` that reports, on its last stdout line, whether torch was imported by the time it exited
RUN_AND_TELL_TORCH = ("import runpy, sys\n"
                      "sys.argv = ['wbc.run', *sys.argv[1:]]\n"
                      "try:\n    runpy.run_module('wbc.run', run_name='__main__', alter_sys=True)\n"
                      "finally:\n    print('torch imported:', 'torch' in sys.modules)")


def test_cli_bad_value_fails_fast_without_traceback(tmp_path):
    """A bad value, in the schema's checks or in the env's typed config, is reported before torch, TensorDict or
    TorchRL is imported (seconds, not the ~10 s their import takes on this machine)."""
    p = subprocess.run([sys.executable, "-c", RUN_AND_TELL_TORCH, "agent.lr=-1", f"hydra.run.dir={tmp_path}/run"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1] == "error: agent.lr=-1.0 must be > 0"
    assert "Traceback" not in p.stderr and p.stdout.strip().splitlines()[-1] == "torch imported: False"
    p = subprocess.run([sys.executable, "-c", RUN_AND_TELL_TORCH, "+env.scene.tunnel_width_m=[0.1,0.2]",
                        f"hydra.run.dir={tmp_path}/run2"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "tunnel_width_m" in p.stderr and "Traceback" not in p.stderr
    assert p.stdout.strip().splitlines()[-1] == "torch imported: False"
    assert not (tmp_path / "run2" / "metrics.csv").exists()


def test_cli_help_and_cfg_job():
    p = warm_cli.run([sys.executable, "-m", "wbc.run", "--help"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "reward: baseline, clamp" in p.stdout
    p = warm_cli.run([sys.executable, "-m", "wbc.run", "--cfg", "job", "reward=baseline"], capture_output=True,
                     text=True, timeout=120)
    assert p.returncode == 0 and "joint_limit: -20.0" in p.stdout


def test_gap_mix_is_gap_random_with_a_share_of_train_layouts():
    from wbc.envs.config import WBCEnvCfg

    cfg = OmegaConf.to_container(make(["env=gap_mix"]), resolve=True)
    rnd = OmegaConf.to_container(make(["env=gap_random"]), resolve=True)
    assert cfg["evaluation"]["envs"] == ["gap", "gap_test"] and cfg["adr"]["after"] == "take_off"
    assert cfg["env"]["scene"] == {**rnd["env"]["scene"], "train_layout_prob": 0.5}
    assert WBCEnvCfg.from_config(cfg["env"], cfg["reward"]).scene_params.train_layout_prob == 0.5


def test_randomised_tunnels_draw_layouts_around_both_gap_envs():
    """env=gap_random (issue 24, beyond the paper): its ranges contain Gap-env-train's tunnel and goal and
    Gap-env-test's ranges, its layouts spread over them, and its runs are evaluated on Table II's two cells."""
    import numpy as np

    from wbc.envs.config import WBCEnvCfg
    from wbc.sim import scenes

    cfg = OmegaConf.to_container(make(["env=gap_random"]), resolve=True)
    assert cfg["evaluation"]["envs"] == ["gap", "gap_test"] and cfg["adr"]["after"] == "take_off"
    p = WBCEnvCfg.from_config(cfg["env"], cfg["reward"]).scene_params
    train, test = scenes.GapParams(), scenes.GapParams(**scenes.GAP_TEST)
    train_depth = (train.tunnel_y0_m + train.tunnel_length_m[0] - scenes.GOAL_Y_BASE_M - train.goal_train_depth_m[1],
                   train.tunnel_y0_m + train.tunnel_length_m[0] - scenes.GOAL_Y_BASE_M - train.goal_train_depth_m[0])
    for name, lo, hi in (("tunnel_width_m", *train.tunnel_width_m), ("tunnel_length_m", *train.tunnel_length_m),
                         ("goal_lateral_m", *train.goal_lateral_m), ("goal_depth_m", *train_depth)):
        r, t = getattr(p, name), getattr(test, name)
        assert r[0] <= min(lo, t[0]) and r[1] >= max(hi, t[1]), name
    feats = [dict(scenes.gap(np.random.default_rng(seed), p).features) for seed in range(200)]
    for name, (lo, hi) in (("tunnel_width_m", p.tunnel_width_m), ("tunnel_length_m", p.tunnel_length_m),
                           ("goal_depth_m", p.goal_depth_m)):
        v = np.array([f[name] for f in feats])
        assert v.min() >= lo - 1e-9 and v.max() <= hi + 1e-9, name
        assert v.min() < lo + 0.1 * (hi - lo) and v.max() > hi - 0.1 * (hi - lo), name


def test_gap_widen_grows_gap_env_train_into_gap_random_by_the_success_rule():
    """+experiment=gap_widen (beyond the paper): eight `levels` terms, one per range end, start at Gap-env-train's
    layout, end at env=gap_random's ranges, decide together, and every intermediate layout rule is a valid one."""
    from wbc.envs.config import WBCEnvCfg

    cfg = make(["+experiment=gap_widen", "fork=x"])
    assert schema.check(cfg) is None
    plain = OmegaConf.to_container(cfg, resolve=True)
    terms = schema.curriculum_terms(cfg)
    rnd = OmegaConf.to_container(make(["env=gap_random"]), resolve=True)["env"]["scene"]
    assert len(terms) == 8 and {t["kind"] for t in terms.values()} == {"levels"}
    assert len({(t["steps"], t["advance_at"], t["retreat_at"], t["window"], t["update_every"])
                for t in terms.values()}) == 1  # one decision for all
    env = WBCEnvCfg.from_config(plain["env"], plain["reward"])
    train_depth = (0.665, 0.755)  # Gap-env-train's goal rule 0.195 + U(0.1, 0.19) m, as depths from the mouth
    for t in terms.values():
        field, end = t["param"].split(".")[1], int(t["param"].split(".")[2])
        assert env.param(t["param"]) == pytest.approx(t["start"]), t["param"]
        assert t["end"] == pytest.approx(rnd[field][end]), t["param"]
        if field == "goal_depth_m":
            assert t["start"] == pytest.approx(train_depth[end])
    assert (plain["adr"]["enabled"], plain["adr"]["tolerance_start_m"]) == (False, 0.05)
    assert plain["evaluation"]["envs"] == ["gap", "gap_test"] and plain["budget"]["frames"] == 17_000_000
    for k in range(1, 9):  # the layout rule at every level the eight terms step through together
        for t in terms.values():
            env = env.with_param(t["param"], t["start"] + (t["end"] - t["start"]) * k / 8)
    for field in ("tunnel_width_m", "tunnel_length_m", "goal_depth_m", "goal_lateral_m"):
        assert tuple(getattr(env.scene_params, field)) == pytest.approx(tuple(rnd[field])), field
