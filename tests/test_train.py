"""End-to-end smoke runs through the real CLI (`python -m wbc.run`)."""

import csv
import gzip
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter

SMOKE = ["protocol=paper", "budget=smoke", "progress=false"]  # the pipeline under the paper's defaults


def run(tmp: Path, *overrides, timeout=300, cold=False):
    """One `python -m wbc.run` (cold: in a fresh interpreter, not forked from tests/warm_cli.py's server)."""
    argv = [sys.executable, "-m", "wbc.run", *SMOKE, *overrides, f"hydra.run.dir={tmp}"]
    p = (subprocess.run if cold else warm_cli.run)(argv, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


def rows(run_dir: Path):
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


# each env and each reward once in the default suite (tests/envs/test_golden.py steps every env under every reward);
# the rest of the product under `slow`
SMOKE_CELLS = [("gap", "clamp"), ("gap_test", "baseline"), ("corridor", "clamp")]


@pytest.mark.parametrize("env,reward", [
    pytest.param(e, r, marks=() if (e, r) in SMOKE_CELLS else pytest.mark.slow)
    for e in ("gap", "gap_test", "corridor") for r in ("clamp", "baseline")])
def test_smoke_run_writes_everything(tmp_path, env, reward):
    d = tmp_path / "run"
    run(d, f"env={env}", f"reward={reward}", "budget.frames=1024", cold=(env, reward) == ("gap", "clamp"))
    r = rows(d)
    assert [int(x["iteration"]) for x in r] == [1, 2] and int(r[-1]["frames"]) == 1024
    for col in ("frames", "adr/tolerance", "train/success_rate", "loss/loss_objective", "train/kl_approx",
                "time/fps", "episode/termination/collision", "reward/collision"):
        assert col in r[0]
    assert ("reward/joint_limit" in r[0]) == (reward == "baseline")
    assert (d / "checkpoints" / "latest.pt").is_file()
    assert list((d / "wandb").glob("offline-run-*"))
    assert (d / ".hydra" / "config.yaml").is_file() and (d / "train.log").is_file()
    assert (d / "plots" / "training.png").is_file()
    state = torch.load(d / "checkpoints" / "latest.pt", weights_only=True)
    assert state["frames"] == 1024 and state["config"]["reward"]["name"] == reward


def test_two_workers_use_the_multiprocess_collector(tmp_path):
    d = tmp_path / "run"
    run(d, "budget.num_workers=2", "budget.sims_per_worker=2", "budget.frames=1024", "logger=csv",
        "adr.tolerance_start_m=5.0", "adr.tolerance_end_m=1.0", "adr.steps=4")
    r = rows(d)
    assert int(r[-1]["frames"]) == 1024
    # the ADR tolerance reached the sims in both worker processes: episodes ended under the pushed value
    for x in r:
        if x["train/episode_tolerance"]:
            assert float(x["train/episode_tolerance"]) == pytest.approx(float(x["adr/tolerance"]))
    assert float(r[-1]["adr/tolerance"]) < 5.0


def test_prefetch_logs_the_curriculum_values_each_batch_was_collected_under(tmp_path):
    """budget.prefetch=true: batch k+1 is collected while the learner updates on batch k, so an ADR decision
    reaches the sims one batch later; the logged tolerance is still the one each batch's episodes ended under."""
    d = tmp_path / "run"
    run(d, "budget.prefetch=true", "budget.frames=2048", "logger=csv", "env.timeout_s=2.0",
        "adr.tolerance_start_m=5.0", "adr.tolerance_end_m=1.0", "adr.steps=4")
    r = rows(d)
    assert int(r[-1]["frames"]) == 2048
    checked = [x for x in r if x["train/episode_tolerance"]]
    for x in checked:
        assert float(x["train/episode_tolerance"]) == pytest.approx(float(x["adr/tolerance"]))
    assert len({x["adr/tolerance"] for x in checked}) >= 2  # the ADR moved during the run
    assert all(float(x["time/rollout_s"]) > 0.0 for x in r)  # the worker's own rollout time, beside the trainer's wait


def test_sigkill_then_resume_continues_to_the_same_budget(tmp_path):
    d = tmp_path / "run"
    args = [sys.executable, "-m", "wbc.run", *SMOKE, "budget.frames=4096", "logger=csv", "checkpoint_every=2",
            "checkpoint_keep=2", f"hydra.run.dir={d}"]
    proc = warm_cli.popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    latest = d / "checkpoints" / "latest.pt"
    deadline = time.time() + 240
    while time.time() < deadline and not latest.exists():
        time.sleep(0.2)
    assert latest.exists()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = torch.load(latest, weights_only=True)
    assert before["frames"] < 4096, "the run finished before it could be killed"
    p = warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", "progress=false"], capture_output=True,
                     text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    after = torch.load(latest, weights_only=True)
    assert after["frames"] == 4096 and after["iteration"] == 8
    steps = [s["step"] for s in after["optimizer"]["state"].values()]
    assert all(int(s) == 8 * 2 * 2 for s in steps)  # iterations x epochs x minibatches: the optimiser continued
    assert len(after["adr"]["buffers"]) == 4
    r = rows(d)
    assert [int(x["iteration"]) for x in r] == list(range(1, 9))
    assert [int(x["frames"]) for x in r] == [512 * k for k in range(1, 9)]
    assert list((d / ".hydra").glob("resume-*"))  # the original .hydra/config.yaml was not overwritten
    # checkpoint_keep=2: only the two newest numbered checkpoints are left
    assert sorted(p.name for p in (d / "checkpoints").glob("iter_*.pt")) == ["iter_000006.pt", "iter_000008.pt"]
    # segments.csv: the first stretch and the resumed one, each with the machine and the learner's precision
    with open(d / "segments.csv", newline="") as f:
        seg = list(csv.DictReader(f))
    assert [(int(s["iteration"]), int(s["frames"]), s["kind"]) for s in seg] == [
        (0, 0, "start"), (before["iteration"], before["frames"], "resume")]
    for s in seg:
        assert s["cpu"] and int(s["cores"]) >= 1 and s["torch"] == torch.__version__ and s["code"]
        assert s["precision"] in ("fp32", "bf16") and s["device"] == "cpu"
    assert "precision changes" not in (d / "train.log").read_text()  # same machine, same precision: no warning


def test_same_seed_same_metrics(tmp_path):
    runs = []
    for k in range(2):
        d = tmp_path / f"run{k}"
        run(d, "budget.frames=1024", "logger=csv", "seed=3")
        runs.append([{c: v for c, v in x.items() if not c.startswith("time/")} for x in rows(d)])
    assert runs[0] == runs[1]
    d = tmp_path / "other"
    run(d, "budget.frames=1024", "logger=csv", "seed=4")
    assert [{c: v for c, v in x.items() if not c.startswith("time/")} for x in rows(d)] != runs[0]


def test_resume_auto_finishes_once(tmp_path):
    # 600 frames: training stops at the first whole 512-frame batch past the budget (1,024 frames), as laptop runs
    # stop at 1,200,128 of 1,200,000; a re-launch must see that as finished, not as "more frames than the budget"
    d = tmp_path / "run"
    run(d, "budget.frames=600", "logger=csv", "resume=auto", "evaluation.envs=[gap]", "evaluation.tolerances=[0.5]",
        "budget.eval_episodes=1", "evaluation.workers=1")
    first = rows(d)
    assert (d / "eval-gap.json").is_file()
    assert int(first[-1]["frames"]) == 1024
    (d / "eval-gap.json").unlink()
    run(d, "budget.frames=600", "logger=csv", "resume=auto", "evaluation.envs=[gap]", "evaluation.tolerances=[0.5]",
        "budget.eval_episodes=1", "evaluation.workers=1")
    assert rows(d) == first  # nothing retrained
    assert (d / "eval-gap.json").is_file()  # but the missing evaluation was done


def test_resume_auto_keeps_the_config_the_run_trained_with(tmp_path):
    """A re-launched `resume=auto` job continues with the config in its checkpoint, not with today's composition
    (Hydra has rewritten .hydra/config.yaml by then): a changed value is named in a warning and not applied, while
    the resumable keys (more frames, threads, the self-collision floor) are."""
    d = tmp_path / "run"
    run(d, "budget.frames=512", "logger=csv", "resume=auto", "agent.lr=2e-4")
    p = run(d, "budget.frames=1024", "logger=csv", "resume=auto", "agent.lr=9e-4", "budget.learner_threads=2",
            "reward.self_collision_floor=true")
    assert "agent.lr=0.0002 (now 0.0009)" in p.stderr
    state = torch.load(d / "checkpoints" / "latest.pt", weights_only=True)
    assert state["frames"] == 1024
    assert state["config"]["agent"]["lr"] == 2e-4 and state["config"]["budget"]["learner_threads"] == 2
    assert state["config"]["reward"]["self_collision_floor"] is True
    assert [float(x["lr"]) for x in rows(d)] == pytest.approx([2e-4, 2e-4], rel=0.05)


def test_resume_names_a_change_of_the_learners_precision(tmp_path):
    """agent.precision=auto resolves per machine: a run resumed where it resolves otherwise says so (segments.csv
    tells the previous stretch's precision; here it is rewritten to the other one, as another machine would)."""
    d = tmp_path / "run"
    run(d, "budget.frames=512", "logger=csv", "resume=auto")
    seg = (d / "segments.csv").read_text().splitlines()
    here = seg[1].split(",")[seg[0].split(",").index("precision")]
    other = {"fp32": "bf16", "bf16": "fp32"}[here]
    (d / "segments.csv").write_text("\n".join([seg[0], seg[1].replace(f",{here},", f",{other},")]) + "\n")
    run(d, "budget.frames=1024", "logger=csv", "resume=auto")
    log = (d / "train.log").read_text()
    assert f"WARNING the learner's precision changes from {other}" in log and f"to {here}" in log
    with open(d / "segments.csv", newline="") as f:
        assert [r["precision"] for r in csv.DictReader(f)] == [other, here]


def test_resume_of_a_run_stored_before_a_reward_key_existed(tmp_path):
    """Runs stored before `reward.path_progress` was added resume with the key's default (polyline)."""
    import yaml

    d = tmp_path / "run"
    run(d, "budget.frames=512", "logger=csv")
    latest = d / "checkpoints" / "latest.pt"
    state = torch.load(latest, weights_only=True)
    del state["config"]["reward"]["path_progress"]
    torch.save(state, latest)
    stored = d / ".hydra" / "config.yaml"
    cfg = yaml.safe_load(stored.read_text())
    del cfg["reward"]["path_progress"]
    stored.write_text(yaml.safe_dump(cfg))
    p = warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", "budget.frames=1024", "progress=false"],
                     capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert torch.load(latest, weights_only=True)["frames"] == 1024


def test_fork_continues_another_runs_checkpoint_with_a_new_adr(tmp_path):
    """fork=<run>: weights, optimiser, running statistics and the frame count come from the source run; the ADR and
    budget from the new config; the curves start at frame 0 with the source's rows."""
    src, dst = tmp_path / "fixed", tmp_path / "adr"
    run(src, "agent=ppo_fast", "adr=fixed", "budget.frames=1024", "logger=csv")
    a = rows(src)
    with gzip.open(src / "metrics.csv.gz", "wb") as f:  # the source committed compressed, as large CSVs are
        f.write((src / "metrics.csv").read_bytes())
    (src / "metrics.csv").unlink()
    run(dst, "agent=ppo_fast", "adr=tolerance", "adr.tolerance_start_m=5.0", "adr.tolerance_end_m=1.0",
        "adr.steps=4", f"fork={src}", "budget.frames=2048", "logger=csv")
    b = rows(dst)
    assert [int(x["iteration"]) for x in b] == [1, 2, 3, 4] and int(b[-1]["frames"]) == 2048
    assert b[:2] == a  # the source's part of the curve, copied (uncompressed)
    with open(dst / "segments.csv", newline="") as f:  # the source's stretch, then the fork's
        assert [(int(s["iteration"]), s["kind"]) for s in csv.DictReader(f)] == [(0, "start"), (2, "fork")]
    assert float(b[2]["adr/tolerance"]) == 5.0  # the new run's ADR starts at its own start
    s = torch.load(src / "checkpoints" / "latest.pt", weights_only=True)
    d = torch.load(dst / "checkpoints" / "latest.pt", weights_only=True)
    assert d["config"]["fork"] == str(src) and d["frames"] == 2048
    # the observation statistics kept counting from the source's
    assert float(d["model"]["module.0.module.count"]) == pytest.approx(float(s["model"]["module.0.module.count"]) + 1024)
    bad = warm_cli.run([sys.executable, "-m", "wbc.run", *SMOKE, f"fork={tmp_path / 'nowhere'}",
                        f"hydra.run.dir={tmp_path / 'x'}"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "fork=" in bad.stderr
    # a forked run resumes from its own checkpoint, also where the fork's source is gone (a committed run)
    src.rename(tmp_path / "gone")
    with gzip.open(dst / "metrics.csv.gz", "wb") as f:  # its curve committed compressed too
        f.write((dst / "metrics.csv").read_bytes())
    (dst / "metrics.csv").unlink()
    warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={dst}", "budget.frames=3072"], capture_output=True,
                 text=True, timeout=300, check=True)
    # the resume unpacked the curve and appended to it: one plain file holds every iteration
    assert not (dst / "metrics.csv.gz").exists()
    assert rows(dst)[:4] == b and int(rows(dst)[-1]["frames"]) == 3072


def test_fork_may_change_the_scene_ranges_a_resume_may_not(tmp_path):
    """A fork fine-tunes on other layouts of the same env id (Gap-env-train's tunnel -> randomised tunnels); a resume
    keeps the layouts it trained on (the scene override is ignored, and said so)."""
    src, dst = tmp_path / "one-tunnel", tmp_path / "wider"
    run(src, "agent=ppo_fast", "adr=fixed", "budget.frames=1024", "logger=csv")
    run(dst, "agent=ppo_fast", "adr=fixed", "+env.scene.tunnel_width_m=[0.36,0.42]", f"fork={src}",
        "budget.frames=2048", "logger=csv")
    d = torch.load(dst / "checkpoints" / "latest.pt", weights_only=True)
    assert d["frames"] == 2048 and d["config"]["env"]["scene"]["tunnel_width_m"] == [0.36, 0.42]
    assert "fork: the source trained with env.scene={}" in (dst / "train.log").read_text()
    p = warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={src}", "budget.frames=2048", "progress=false",
                      "+env.scene.tunnel_width_m=[0.36,0.42]"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "ignored overrides: +env.scene.tunnel_width_m=[0.36,0.42]" in p.stderr
    assert torch.load(src / "checkpoints" / "latest.pt", weights_only=True)["config"]["env"]["scene"] == {}


def test_start_curriculum_run_records_its_library_and_logs_the_fraction(tmp_path):
    d = tmp_path / "run"
    run(d, "agent=ppo_fast", "start=reverse", "start.episodes=2", "start.step=0.5", "budget.frames=1024",
        "logger=csv", "evaluation.workers=1")
    r = rows(d)
    assert (d / "start_library.pkl").is_file()
    assert [float(x["start/fraction"]) for x in r][0] == 0.0
    state = torch.load(d / "checkpoints" / "latest.pt", weights_only=True)
    assert 0.0 <= state["start"]["fraction"] <= 1.0 and len(state["start"]["buffers"]) == 4  # smoke: 4 sims
    with open(d / "episodes.csv", newline="") as f:
        episodes = list(csv.DictReader(f))
    # starts at the end of solved episodes: short episodes, most of them successes at 0.5 m
    assert episodes and sum(int(e["success"]) for e in episodes) > 0


def test_curriculum_schedule_reaches_both_workers_and_resumes(tmp_path):
    """A linear schedule of the episode timeout over frames, two worker processes: every timed-out episode lasted
    the timeout in force when it ended; the values are logged, checkpointed and continue after a resume."""
    d = tmp_path / "run"
    term = "curriculum.terms.timeout"
    run(d, "budget.num_workers=2", "budget.sims_per_worker=2", "budget.steps_per_sim=64", "budget.frames=1024",
        "logger=csv", "agent=ppo_fast", f"+{term}.param=timeout_s", f"+{term}.kind=linear", f"+{term}.start=1.0",
        f"+{term}.end=2.0", f"+{term}.steps=2", f"+{term}.span_frames=1024")
    r = rows(d)
    assert [float(x["curriculum/timeout"]) for x in r] == [1.0, 1.0, 1.5, 1.5]
    with open(d / "episodes.csv", newline="") as f:
        episodes = list(csv.DictReader(f))
    lengths = {int(e["length"]) for e in episodes if e["termination"] == "timeout"}
    assert 25 in lengths and lengths <= {25, 38}  # 1.0 s and 1.5 s at 0.04 s per step
    state = torch.load(d / "checkpoints" / "latest.pt", weights_only=True)
    assert state["curricula"]["timeout"]["value"] == 2.0
    warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", "budget.frames=1536"], capture_output=True,
                 text=True, timeout=300, check=True)
    assert [float(x["curriculum/timeout"]) for x in rows(d)][4:] == [2.0, 2.0]


def test_the_take_off_trigger_switches_lr_and_entropy_once_and_resumes_switched(tmp_path):
    """protocol=learn on Gap-env in one run: the `take_off` trigger fires at its success rate (made reachable here
    with a 3 m tolerance), the next batches learn at its lr and entropy coefficient, the ADR starts only then, and a
    resumed run keeps the switched settings (they live in the trigger's checkpointed state, not in the config)."""
    d = tmp_path / "run"
    trig = "curriculum.terms.take_off"
    run(d, "protocol=learn", "env=gap", "logger=csv", "budget.frames=2048", "adr.tolerance_start_m=3.0", "adr.update_every=1",
        f"{trig}.advance_at=0.05", f"{trig}.update_every=1", "evaluation.envs=[]")
    r = rows(d)
    fired = [i for i, x in enumerate(r) if float(x["curriculum/take_off"]) == 1.0]
    assert fired and fired == list(range(fired[0], len(r))), "fires once, for good"
    first = fired[0]  # the row of the first iteration after the decision that fired it
    assert float(r[first - 1]["lr"]) == pytest.approx(2.5e-4) and float(r[first]["lr"]) == pytest.approx(5e-5)
    assert float(r[first - 1]["entropy_coef"]) == pytest.approx(0.00376, rel=1e-3)
    assert float(r[first]["entropy_coef"]) == pytest.approx(5e-4)
    assert all(float(x["adr/tolerance"]) == 3.0 for x in r[:first + 1])  # the ADR waited for the trigger
    warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", "budget.frames=3072"], capture_output=True,
                 text=True, timeout=300, check=True)
    # the trigger also switched the KL-adaptive lr on (target 0.003): from 5e-5 the lr moves in steps of 1.5x and never
    # above it, before and after the resume
    steps = [5e-5 / 1.5 ** k for k in range(12)]

    def on_a_step(x):
        return any(float(x["lr"]) == pytest.approx(v, rel=1e-6) for v in steps)

    assert all(on_a_step(x) for x in r[first:])
    assert all(float(x["train/kl_update"]) > 0 for x in r[first:])
    resumed = rows(d)[len(r):]
    assert resumed and all(on_a_step(x) for x in resumed)
    assert all(float(x["entropy_coef"]) == pytest.approx(5e-4) for x in resumed)


def test_the_kl_adaptive_lr_follows_each_updates_kl_and_is_switched_on_at_a_resume(tmp_path):
    """`agent.desired_kl` off: the schedule's lr. Switched on at a resume with a target no update can stay under:
    every update divides the next lr by 1.5, from the schedule's; the scale is checkpointed and carries on."""
    d = tmp_path / "run"
    run(d, "agent=ppo_fast", "logger=csv", "budget.frames=1024")
    assert [float(x["lr"]) for x in rows(d)] == [2.5e-4, 2.5e-4]
    for frames in (2560, 3584):
        warm_cli.run([sys.executable, "-m", "wbc.run", f"resume={d}", f"budget.frames={frames}",
                      "agent.desired_kl=1e-12"], capture_output=True, text=True, timeout=300, check=True)
    lrs = [float(x["lr"]) for x in rows(d)][2:]
    assert lrs == pytest.approx([2.5e-4 / 1.5 ** k for k in range(5)])
    assert torch.load(d / "checkpoints" / "latest.pt", weights_only=True)["lr_scale"] == pytest.approx(1.5 ** -5)


def test_prefetch_with_the_update_start_proximal_policy_logs_the_samples_weights(tmp_path):
    """budget.prefetch=true with agent.proximal_policy=update_start trains end to end and logs each batch's
    pi_proximal / pi_behaviour: 1 for the first batch (the initial policy collected it and is the first update's
    proximal policy), then off 1, within the cap, once batches come from the policy one update old."""
    d = tmp_path / "run"
    run(d, "budget.prefetch=true", "budget.frames=2048", "logger=csv", "agent.proximal_policy=update_start",
        "agent.max_proximal_weight=4.0")
    r = rows(d)
    assert int(r[-1]["frames"]) == 2048 and len(r) >= 3
    means = [float(x["train/proximal_weight_mean"]) for x in r]
    assert means[0] == pytest.approx(1.0, abs=1e-5) and float(r[0]["train/proximal_weight_max"]) < 1.001
    assert all(m != pytest.approx(1.0, abs=1e-5) for m in means[1:])
    assert all(0.0 < float(x["train/proximal_weight_max"]) <= 4.0 for x in r)
