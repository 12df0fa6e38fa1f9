"""experiments/bench/time_to_result.py: its stopping rules, and (slow) both stages end to end at tiny caps."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "experiments" / "bench"))

import time_to_result as ttr  # noqa: E402


def _write_episodes(run_dir: Path, rows):
    run_dir.mkdir(parents=True, exist_ok=True)
    with (run_dir / "episodes.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "sim", "return", "length", "success", "termination", "tolerance"])
        for frame, success, tol in rows:
            w.writerow([frame, 0, 1.0, 10, int(success), "success" if success else "collision", tol])
        f.write("99999,0,1.0")  # a half-written last line is skipped


def test_goals_judge_the_last_window_and_the_tolerance(tmp_path):
    rows = [(i, i % 10 != 0, 0.5) for i in range(100)]  # 90 % successes at 0.5 m
    _write_episodes(tmp_path, rows)
    eps = ttr.episodes(tmp_path)
    assert len(eps) == 100
    assert ttr.goal_met(eps, 50, 0.9, None) and not ttr.goal_met(eps, 50, 0.95, None)
    assert not ttr.goal_met(eps, 101, 0.5, None)  # fewer episodes than the window
    assert not ttr.goal_met(eps, 50, 0.5, 0.05)  # not at the final tolerance
    rows += [(100 + i, True, 0.05) for i in range(50)]
    _write_episodes(tmp_path, rows)
    eps = ttr.episodes(tmp_path)
    assert ttr.goal_met(eps, 50, 1.0, 0.05) and not ttr.goal_met(eps, 51, 0.5, 0.05)
    assert ttr.train_success(tmp_path) == 1.0  # the last 10 % (15 episodes), all at 0.05 m
    assert ttr.train_success(tmp_path, after_frame=10_000) is None


def test_frames_to_levels_count_only_the_start_tolerance(tmp_path):
    # 100 failures, then successes at 0.5 m from frame 100; then 0.3 m episodes (the ADR moved), all successes
    rows = [(i, i >= 100, 0.5) for i in range(200)] + [(200 + i, True, 0.3) for i in range(100)]
    _write_episodes(tmp_path, rows)
    got = ttr.frames_to_at_start(tmp_path, 100, levels=(0.5, 0.9, 1.0))
    # the window of 100 reaches 50 % at the 150th episode (frame 149), 90 % at frame 189, 100 % at frame 199;
    # the 0.3 m episodes do not count, so a higher level than the 0.5 m episodes reached stays None
    assert got == {"frames_to_50_at_0.5": 149, "frames_to_90_at_0.5": 189, "frames_to_100_at_0.5": 199}
    assert ttr.frames_to_at_start(tmp_path, 300) == {"frames_to_50_at_0.5": None, "frames_to_90_at_0.5": None}
    assert ttr.take_off_frame(tmp_path) is None  # no metrics.csv


@pytest.mark.slow
@pytest.mark.parametrize("protocol", ["two-runs", "one-run"])
def test_the_protocol_runs_and_the_json_is_written(tmp_path, protocol):
    out = tmp_path / "ttr.json"
    extra = ["budget.num_workers=1", "budget.sims_per_worker=2", "budget.steps_per_sim=64", "budget.epochs=1",
             "budget.minibatches=1", "evaluation.envs=[]"]
    p = subprocess.run([sys.executable, str(ROOT / "experiments" / "bench" / "time_to_result.py"), "--seeds", "3",
                        "--protocol", protocol, "--stage1-frames", "128", "--stage2-frames", "128",
                        "--runs-dir", str(tmp_path / "runs"), "--poll-s", "0.5", "--out", str(out), "--extra", *extra],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    r = json.loads(out.read_text())
    (seed,) = r["seeds"]
    assert seed["seed"] == 3 and not seed["reached"]  # 128 frames: the goals cannot be met, the caps end both
    assert seed["final_tolerance"] == 0.5 and r["protocol"]["name"] == protocol
    if protocol == "two-runs":
        assert seed["stage1"]["frames"] == 128 and seed["frames"] == 256
    else:
        assert seed["run"]["frames"] == seed["frames"] == 128
    assert r["cpu"] and r["median_minutes"] == seed["minutes"] > 0


def test_parallel_out_of_range_is_refused_before_any_run(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "experiments" / "bench" / "time_to_result.py"), "--parallel", "0",
                        "--runs-dir", str(tmp_path / "runs"), "--out", str(tmp_path / "ttr.json")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--parallel must be between 1 and" in p.stderr
    assert not (tmp_path / "runs").exists() and not (tmp_path / "ttr.json").exists()


@pytest.mark.slow
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs two cores")
def test_two_seeds_in_parallel_each_on_its_core(tmp_path):
    out = tmp_path / "ttr.json"
    extra = ["budget.sims_per_worker=2", "budget.steps_per_sim=64", "budget.epochs=1", "budget.minibatches=1"]
    p = subprocess.run([sys.executable, str(ROOT / "experiments" / "bench" / "time_to_result.py"), "--seeds", "4", "5",
                        "--parallel", "2", "--stage2-frames", "128", "--runs-dir", str(tmp_path / "runs"),
                        "--poll-s", "0.5", "--out", str(out), "--extra", *extra],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    r = json.loads(out.read_text())
    assert [s["seed"] for s in r["seeds"]] == [4, 5] and [s["core"] for s in r["seeds"]] == [0, 1]
    assert r["protocol"]["parallel"] == 2 and all(s["frames"] == 128 for s in r["seeds"])
    for s in (4, 5):  # each run was told to use one learner thread
        stored = (tmp_path / "runs" / f"s{s}" / "run" / ".hydra" / "config.yaml").read_text()
        assert "learner_threads: 1" in stored


def test_speed_ratios_are_read_off_the_rows_of_one_run():
    rows = {"wbc_vs_sb3": {"frames_per_s": {"wbc_ppo_fast": 3000.0, "wbc_ppo_fast_prefetch": 6000.0,
                                            "sb3_simbatch_vecenv": 4000.0, "sb3_dummyvecenv": 1000.0}},
            "train_throughput_s16": {"results": {"env_sim_steps_per_s_one_core": {
                "wbc/Gap-v0": {"batched_16": 20000.0}, "wbc/Corridor-v0": {"batched_16": 15000.0}}}}}
    r = ttr.speed_ratios(rows)
    assert r == {"wbc_over_sb3_simbatch": 0.75, "wbc_prefetch_over_sb3_simbatch": 1.5,
                 "wbc_prefetch_proximal_over_sb3_simbatch": None,  # a row from before the proximal run existed
                 "corridor_over_gap_batched_16": 0.75, "e2e_prefetch_over_gap_batched_16": 0.3}
    rows["wbc_vs_sb3"]["frames_per_s"]["wbc_ppo_fast_prefetch_proximal"] = 5000.0
    assert ttr.speed_ratios(rows)["wbc_prefetch_proximal_over_sb3_simbatch"] == 1.25
    assert {name for name, _, _ in ttr.SPEED_ROWS} == {"wbc_vs_sb3", "env_step", "train_throughput_s16"}
    rows["train_throughput_s16"]["results"]["corridor_over_gap_paired"] = {"batched_16": 0.9}  # measured in pairs
    assert ttr.speed_ratios(rows)["corridor_over_gap_batched_16"] == 0.9
