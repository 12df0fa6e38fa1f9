import json

import pytest

from wbc.controllers import scripted


def test_gap_controller_solves_gap_env_at_5cm():
    result = scripted.run_episodes("wbc/Gap-v0", episodes=3, tolerance_m=0.05, seed=0)
    assert result["episodes"] == 3
    assert result["terminations"]["success"] >= 2
    assert sum(result["terminations"].values()) == 3


def test_cli_prints_json_last(capsys):
    assert scripted.main(["--env", "wbc/Gap-v0", "--episodes", "1", "--tolerance", "0.05", "--seed", "1"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["episodes"] == 1 and 0.0 <= out["success_rate"] <= 1.0


def test_cli_rejects_bad_tolerance(capsys):
    with pytest.raises(SystemExit) as e:
        scripted.main(["--tolerance", "-1"])
    assert e.value.code == 2
    assert "--tolerance" in capsys.readouterr().err
