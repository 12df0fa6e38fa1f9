"""Every bad input gets one clear line naming the bad key or value, exits non-zero and starts no simulator
(issue 10). The entry points run in this process with a patched `sys.argv`; `World` (the one owner of a PyBullet
client) is patched to fail the test if anything builds a simulator."""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import wbc.sim.world
from wbc import run as wbc_run
from wbc.runlog import CheckpointError, atomic_torch_save, load_checkpoint

BAD = [  # (override, text the one-line error must contain)
    ("agent.entropy_coef=nan", "agent.entropy_coef=nan"),
    ("agent.critic_coef=nan", "agent.critic_coef=nan"),
    ("agent.lr=inf", "agent.lr=inf"),
    ("agent.lr=-1", "agent.lr=-1"),
    ("agent.max_grad_norm=nan", "agent.max_grad_norm"),
    ("agent.gamma=1.5", "agent.gamma=1.5"),
    ("agent.gae_lambda=-0.1", "agent.gae_lambda"),
    ("agent.clip_epsilon=0", "agent.clip_epsilon=0"),
    ("agent.epochs=0", "agent.epochs=0"),
    ("agent.net=cnn", "agent.net='cnn'"),
    ("agent.obs_norm=zscore", "agent.obs_norm"),
    ("agent.reward_norm=yes", "agent.reward_norm"),
    ("agent.precision=fp16", "agent.precision"),
    ("agent.mlp_hidden=[64,0]", "agent.mlp_hidden"),
    ("agent.obs_clip=-1", "agent.obs_clip"),
    ("agent.desired_kl=0", "agent.desired_kl=0"),
    ("agent.proximal_policy=ewma", "agent.proximal_policy='ewma'"),
    ("agent.max_proximal_weight=0.5", "agent.max_proximal_weight=0.5"),
    ("device=tpu", "device='tpu'"),
    ("env.timeout_s=inf", "env.timeout_s=inf"),
    ("env.timeout_s=0", "env.timeout_s: 0"),
    ("env.prob_new_layout=2", "env.prob_new_layout: 2"),
    ("seed=-1", "seed=-1"),
    ("+env.scene.spawn_x_m=abc", "env.scene.spawn_x_m"),
    ("+env.scene.block_width_m=-1", "block_width_m"),
    ("+env.scene.tunnel_width_m=[0.1,0.1]", "tunnel_width_m"),
    ("+env.scene.spawn_xy_noise_m=nan", "spawn_xy_noise_m"),
    ("+env.scene.nonsense=1", "nonsense"),
    ("env.lidar.backend=laser", "env.lidar.backend"),
    ("reward.path_progress=straight", "reward.path_progress"),
    ("reward.hold_time_s=0", "reward.hold_time_s"),
    ("reward.hold_distance_shape=cubic", "reward.hold_distance_shape"),
    ("reward.weights.time=nan", "reward.weights.time=nan"),
    ("adr.tolerance_end_m=0.9", "adr.tolerance_end_m"),
    ("adr.grow_at=0.9", "adr.grow_at"),
    ("adr.retreat=sometimes", "adr.retreat='sometimes'"),
    ("adr.tolerance_start_m=nan", "adr.tolerance_start_m=nan"),
    ("budget.frames=0", "budget.frames=0"),
    ("budget.sims_per_worker=0", "budget.sims_per_worker"),
    ("budget.minibatches=3", "minibatches=3"),
    ("evaluation.envs=[moon]", "moon"),
    ("evaluation.tolerances=[-0.1]", "evaluation.tolerances"),
    ("checkpoint_keep=-1", "checkpoint_keep"),
    ("torch_threads=0", "torch_threads"),
    ("curriculum=spawn_distance", "GapParams has no field 'spawn_range_x_m'"),  # a corridor curriculum on Gap-env
    ("+curriculum.terms.t={param:timeout_s,kind:cosine,start:1,end:2}", "curriculum.terms.t.kind='cosine'"),
    ("+curriculum.terms.t={param:timeout_s,start:1}", "curriculum.terms.t: Missing mandatory value: end"),
    ("+curriculum.terms.t={param:timeout_s,start:1,end:0}", "curriculum.terms.t: timeout_s: 0.0 must be > 0"),
    ("+curriculum.terms.t={param:scene.nope,start:1,end:2}", "no field 'nope'"),
    ("+curriculum.terms.t={param:timeout_s,start:1,end:2,after:t}", "curriculum.terms.t.after='t'"),
    ("adr.after=nothing", "adr.after='nothing'"),
    ("+curriculum.terms.t={kind:trigger}", "curriculum.terms.t.set: a trigger needs at least one value"),
    ("+curriculum.terms.t={kind:trigger,set:{agent.gamma:0.9}}", "curriculum.terms.t: 'agent.gamma'"),
    ("+curriculum.terms.t={kind:trigger,set:{agent.lr:0}}", "curriculum.terms.t.set.agent.lr=0.0: must be > 0"),
    ("+curriculum.terms.t={kind:trigger,set:{agent.desired_kl:-1}}", "curriculum.terms.t.set.agent.desired_kl=-1.0"),
    ("+curriculum.terms.t={kind:trigger,advance_at:0,set:{agent.lr:1e-4}}", "curriculum.terms.t.advance_at=0"),
    ("+curriculum.terms.t={kind:trigger,set:{scene.nope:1}}", "no field 'nope'"),
    ("+curriculum.terms.t={kind:trigger,set:{tolerance_m:0.1}}", "curriculum.terms.t: tolerance_m: the tolerance ADR"),
    ("+curriculum.terms.t={param:agent.lr,start:1e-4,end:1e-5}", "curriculum.terms.t: 'agent.lr': a learner setting"),
    ("+curriculum.terms.t={kind:trigger,set:{timeout_s:60},after:nope}", "curriculum.terms.t.after='nope'"),
    ("pretrain.episodes=0", "pretrain.episodes=0"),
]


@pytest.fixture
def no_simulator(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a simulator was started for a bad input")

    monkeypatch.setattr(wbc.sim.world.World, "__init__", refuse)


def _run_main(monkeypatch, args):
    monkeypatch.setattr(sys, "argv", ["wbc.run", *args])
    with pytest.raises(SystemExit) as exc:
        wbc_run.main()
    return exc.value.code


@pytest.mark.parametrize("override,named", BAD, ids=[b[0] for b in BAD])
def test_bad_override_is_one_line_naming_the_key(override, named, tmp_path, monkeypatch, capsys, no_simulator):
    code = _run_main(monkeypatch, ["budget=smoke", "logger=csv", override, f"hydra.run.dir={tmp_path / 'run'}"])
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("error: ")]
    assert code == 2 and len(errors) == 1, err
    assert named in errors[0], errors[0]
    assert not any("Traceback" in line for line in err)
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_self_collision_floor_with_the_baseline_names_the_key(tmp_path, monkeypatch, capsys, no_simulator):
    code = _run_main(monkeypatch, ["budget=smoke", "logger=csv", "reward=baseline", "reward.self_collision_floor=true",
                                   f"hydra.run.dir={tmp_path / 'run'}"])
    errors = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("error: ")]
    assert code == 2 and len(errors) == 1 and "reward.self_collision_floor" in errors[0], errors
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_cuda_without_a_device(tmp_path, monkeypatch, capsys, no_simulator):
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    code = _run_main(monkeypatch, ["budget=smoke", "device=cuda", f"hydra.run.dir={tmp_path}"])
    assert code == 2 and "device=cuda" in capsys.readouterr().err


def test_unwritable_run_dir_is_reported_before_hydra():
    msg = wbc_run.check_output_dirs(["hydra.run.dir=/proc/wbc-cannot-exist"])
    assert msg.startswith("hydra.run.dir=/proc/wbc-cannot-exist: cannot write there")
    assert wbc_run.check_output_dirs(["budget=smoke"]) is None


# ------------------------------------------------------------------ checkpoints
def _valid_state(cfg_env="wbc/Gap-v0"):
    return {"version": 1, "model": {"w": torch.zeros(2)}, "frames": 10, "iteration": 1,
            "config": {"env": {"id": cfg_env, "scene": {}}, "reward": {"name": "clamp"}, "agent": {"net": "paper"}}}


@pytest.mark.parametrize("content,says", [
    (b"", "empty"),
    (b"\x00\x01garbage" * 100, "corrupt"),
    ("truncated", "unreadable, truncated or corrupt"),
    ("foreign_class", "pickled object (numpy.random"),
    ("not_ours", "not a wbc training checkpoint"),
    ("old_version", "format version 0"),
], ids=["empty", "random-bytes", "truncated", "unsafe", "not-ours", "version"])
def test_unusable_checkpoints_give_one_line(tmp_path, content, says):
    path = tmp_path / "latest.pt"
    if content == "truncated":
        torch.save(_valid_state(), path)
        path.write_bytes(path.read_bytes()[:200])
    elif content == "foreign_class":
        torch.save({"obj": np.random.default_rng(0)}, path)  # a pickled class: refused by weights_only
    elif content == "not_ours":
        torch.save({"model": {}}, path)
    elif content == "old_version":
        torch.save({**_valid_state(), "version": 0}, path)
    else:
        path.write_bytes(content)
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(path)
    assert says in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value)


def test_foreign_checkpoint_is_named(tmp_path):
    path = tmp_path / "latest.pt"
    torch.save(_valid_state("wbc/Corridor-v0"), path)
    run_cfg = _valid_state()["config"]
    with pytest.raises(CheckpointError, match="trained with env.id='wbc/Corridor-v0'"):
        load_checkpoint(path, expect=run_cfg)
    assert load_checkpoint(path)["frames"] == 10


def test_failed_save_removes_its_temporary_file(tmp_path, monkeypatch):
    path = tmp_path / "latest.pt"
    atomic_torch_save({"a": 1}, path)

    def full_disk(obj, f, *a, **k):
        f.write(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(CheckpointError, match="No space left on device"):
        atomic_torch_save({"a": 2}, path)
    assert not (tmp_path / "latest.pt.tmp").exists()
    monkeypatch.undo()
    assert torch.load(path, weights_only=True) == {"a": 1}  # the previous checkpoint is intact


# ------------------------------------------------------------------ actions
@pytest.mark.parametrize("action", [[-1, 0, 0, 0, 0], [7, 0, 0, 0, 0], [1.0, 0, 0, 0, 0], [1.5, 0, 0, 0, 0], [1, 2],
                                    np.full(5, np.nan), np.zeros((1, 5), dtype=int), "aaaaa"],
                         ids=["negative", "too-large", "float", "fraction", "short", "nan", "2d", "string"])
def test_bad_actions_raise_one_value_error(make_env, action):
    env = make_env("wbc/Gap-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action .* is not in MultiDiscrete"):
        env.unwrapped.step(action)


def test_numpy_scalars_are_accepted(make_env):
    env = make_env("wbc/Gap-v0")
    env.reset(seed=0)
    env.unwrapped.step([np.int64(1), np.int32(2), 3, 4, 0])
    env.unwrapped.step(np.array([1, 2, 3, 4, 0], dtype=np.int32))
    env.unwrapped.set_tolerance(np.float32(0.1))
    assert env.unwrapped.tolerance_m == pytest.approx(0.1)
    with pytest.raises(ValueError, match="tolerance_m"):
        env.unwrapped.set_tolerance(np.float64("nan"))


# ------------------------------------------------------------------ wbc.evaluate
@pytest.fixture
def gap_run(tmp_path):
    """A run directory as the trainer leaves it: .hydra/config.yaml and an (untrained) checkpoint."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from wbc import config as schema
    from wbc.agent.models import make_actor_critic
    from wbc.runlog import CHECKPOINT_VERSION

    schema.register()
    with initialize_config_dir(config_dir=str(Path(__file__).resolve().parents[1] / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["protocol=paper", "budget=smoke"])  # the paper's network
    run = tmp_path / "gap-run"
    (run / ".hydra").mkdir(parents=True)
    (run / "checkpoints").mkdir()
    OmegaConf.save(cfg, run / ".hydra" / "config.yaml")
    plain = OmegaConf.to_container(cfg, resolve=True)
    ac = make_actor_critic(torch.zeros(412), torch.ones(412))
    state = {"version": CHECKPOINT_VERSION, "model": ac.module.state_dict(), "config": plain, "frames": 0,
             "iteration": 0}
    torch.save(state, run / "checkpoints" / "latest.pt")
    foreign = {**state, "config": {**plain, "env": {**plain["env"], "id": "wbc/Corridor-v0", "name": "corridor"}}}
    torch.save(foreign, run / "checkpoints" / "corridor.pt")
    return run


def _evaluate(monkeypatch, args):
    from wbc import evaluate as wbc_evaluate

    monkeypatch.setattr(sys, "argv", ["wbc.evaluate", *args])
    with pytest.raises(SystemExit) as exc:
        wbc_evaluate.main()
    return exc.value.code


@pytest.mark.parametrize("args,named", [
    (["checkpoint=corridor"], "trained with env.id='wbc/Corridor-v0'"),
    (["out=/proc/wbc-nowhere/eval.json"], "out=/proc/wbc-nowhere/eval.json: cannot write there"),
    (["eval_env=moon"], "eval_env=moon"),
    (["seed=-5"], "seed=-5"),
    (["tolerances=[nan]"], "tolerances=[nan]"),
    (["checkpoint=nope"], "checkpoint=nope"),
    (["policy=foo"], "policy='foo'"),
    (["bins=[tunnel_widht_m]"], "gap layouts record no tunnel_widht_m (they record: tunnel_width_m,"),
    (["eval_env=corridor", "bins=[goal_depth_m]"], "corridor layouts record no goal_depth_m"),
    (["bins=[goal_depth_m]", "bin_count=0"], "bin_count=0 must be >= 1"),
], ids=["foreign-checkpoint", "unwritable-out", "eval-env", "seed", "nan-tolerance", "missing-checkpoint", "policy",
        "bins-typo", "bins-corridor", "bin-count"])
def test_evaluate_bad_input_is_one_line(gap_run, args, named, monkeypatch, capsys, no_simulator):
    code = _evaluate(monkeypatch, [f"run={gap_run}", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and named in err[0], err
    assert not list(gap_run.glob("eval*.json"))  # nothing written into the run
