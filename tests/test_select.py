"""`python -m wbc.select`: a run's checkpoint chosen on validation episodes, then only that one evaluated."""

import json
import sys

import pytest

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter

from wbc.select import score

SMOKE = ["protocol=paper", "budget=smoke", "progress=false", "logger=csv", "agent=ppo_fast", "checkpoint_every=1"]


def _select(run, *overrides, timeout=600):
    return warm_cli.run([sys.executable, "-m", "wbc.select", f"run={run}", "workers=1", *overrides],
                        capture_output=True, text=True, timeout=timeout)


def test_score_prefers_mean_validation_success_then_the_later_checkpoint():
    def cand(iteration, *rates):
        return {"iteration": iteration, "val": {f"e{k}": {"success_rate": r} for k, r in enumerate(rates)}}

    pool = [cand(1, 0.9, 0.1), cand(2, 0.4, 0.7), cand(3, 0.6, 0.5)]
    assert max(pool, key=score)["iteration"] == 3  # 0.55 against 0.5 and 0.55: the tie goes to the later one
    assert max(pool[:2], key=score)["iteration"] == 2


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """A smoke training with a numbered checkpoint every iteration (iter_000001..4: 512 frames each)."""
    run = tmp_path_factory.mktemp("select") / "run"
    p = warm_cli.run([sys.executable, "-m", "wbc.run", *SMOKE, f"hydra.run.dir={run}"], capture_output=True,
                     text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert len(list((run / "checkpoints").glob("iter_*.pt"))) == 4
    return run


def test_select_scores_late_checkpoints_copies_the_choice_and_reports_it(smoke_run):
    run = smoke_run
    p = _select(run, "from_frames=1024", "val_envs=[gap]", "val_episodes=2", "tolerance_m=0.5",
                "report_envs=[gap_test]", "report_episodes=2")
    assert p.returncode == 0, p.stderr[-2000:]
    sel = json.loads((run / "selection.json").read_text())
    # iter_000002..4 are at >= 1024 frames; latest.pt holds iteration 4 and is not scored twice
    assert [c["checkpoint"] for c in sel["candidates"]] == ["iter_000002.pt", "iter_000003.pt", "iter_000004.pt"]
    assert [c["frames"] for c in sel["candidates"]] == [1024, 1536, 2048]
    assert all(c["val"]["gap"]["episodes"] == 2 for c in sel["candidates"])
    best = max(sel["candidates"], key=score)
    assert sel["selected"]["checkpoint"] == best["checkpoint"]
    chosen = run / "checkpoints" / best["checkpoint"]
    assert (run / "checkpoints" / "selected.pt").read_bytes() == chosen.read_bytes()
    rep = json.loads((run / "eval-gap_test-selected.json").read_text())
    assert rep["selected_from"] == best["checkpoint"] and rep["seed"] == 100000 and rep["episodes"] == 2
    assert set(rep["results"]) == {"sampled", "greedy"} and rep["iteration"] == best["iteration"]

    # a rerun under the same settings reuses the stored scores: planted ones decide the choice
    sel["candidates"][0]["val"]["gap"]["success_rate"] = 1.0
    sel["selected"] = None
    (run / "selection.json").write_text(json.dumps(sel))
    p = _select(run, "from_frames=1024", "val_envs=[gap]", "val_episodes=2", "tolerance_m=0.5")
    assert p.returncode == 0, p.stderr[-2000:]
    again = json.loads((run / "selection.json").read_text())
    assert again["selected"]["checkpoint"] == "iter_000002.pt"
    assert (run / "checkpoints" / "selected.pt").read_bytes() == (run / "checkpoints" / "iter_000002.pt").read_bytes()


def test_select_refuses_bad_input_before_any_episode(smoke_run, tmp_path):
    run = smoke_run
    before = (run / "selection.json").read_bytes() if (run / "selection.json").exists() else None
    cases = [
        (["val_seed=100050", "report_envs=[gap_test]"], "overlaps report_seed"),  # validation sees report episodes
        (["val_envs=[gap_tset]"], "gap_tset"),
        (["val_envs=[gap,gap]"], "appears twice"),
        (["from_frames=99999999"], "from_frames"),
        (["tolerance_m=-1"], "tolerance_m"),
    ]
    for overrides, needle in cases:
        p = _select(run, *overrides, timeout=120)
        assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr, (overrides, p.stderr)
    p = _select(tmp_path / "nowhere", timeout=120)
    assert p.returncode == 2 and "config.yaml" in p.stderr
    after = (run / "selection.json").read_bytes() if (run / "selection.json").exists() else None
    assert after == before  # nothing written by a refused selection
