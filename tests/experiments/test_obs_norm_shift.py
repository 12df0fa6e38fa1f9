import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))
import obs_norm_shift  # noqa: E402


def test_the_normalisers_moments_are_read_from_the_checkpoint_and_a_box_run_is_refused():
    var = torch.linspace(0.01, 4.0, 412, dtype=torch.float64)
    state = {"config": {"agent": {"obs_norm": "running", "obs_clip": 5.0}},
             "model": {"module.0.module.mean": torch.full((412,), 2.0, dtype=torch.float64),
                       "module.0.module.var": var, "module.0.module.count": torch.tensor(3.0)}}
    mean, std, clip = obs_norm_shift.running_stats(state)
    assert clip == 5.0 and mean.shape == (412,) and (mean == 2.0).all()
    np.testing.assert_allclose(std, np.sqrt(var.numpy() + 1e-8))
    state["config"]["agent"]["obs_norm"] = "box"
    with pytest.raises(SystemExit, match="obs_norm='box'"):
        obs_norm_shift.running_stats(state)


def test_the_parts_tile_the_observation():
    covered = sorted(i for sl in obs_norm_shift.PARTS.values() for i in range(412)[sl])
    assert covered == list(range(412))
