import json
import sys

import warm_cli  # tests/warm_cli.py: the commands forked from a warm interpreter

from wbc.evaluation import evaluate


def test_gap_controller_solves_gap_env_at_5cm():
    result = evaluate("wbc/Gap-v0", {"prob_proceed": 0.0}, [0.05], 3, 0, ["scripted"], None, workers=1)
    result = result["scripted"]["0.05"]
    assert result["episodes"] == 3
    assert result["terminations"]["success"] >= 2
    assert sum(result["terminations"].values()) == 3


def test_scripted_evaluation_command_writes_json(tmp_path):
    out = tmp_path / "s.json"
    p = warm_cli.run([sys.executable, "-m", "wbc.evaluate", "policy=scripted", "eval_env=gap", "tolerances=[0.05]",
                      "episodes=1", "workers=1", "reward=baseline", f"out={out}"], capture_output=True, text=True,
                     timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    payload = json.loads(out.read_text())
    assert payload["results"]["scripted"]["0.05"]["episodes"] == 1
