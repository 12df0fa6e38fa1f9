"""The reverse start-state curriculum: its rule, the library's sampling, and starts in the env."""

import numpy as np
import pytest

from wbc.curriculum.starts import StartCurriculum
from wbc.demos import record_library
from wbc.envs.start_library import StartLibrary


def test_rule_advances_retreats_and_finishes():
    c = StartCurriculum(step=0.4, advance_at=0.6, retreat_at=0.2, window=2, num_sims=2)
    assert c.fraction == 0.0 and not c.done
    assert c.update([(0, True)]) == 0.0  # sim 1 has not finished an episode yet: no decision
    assert c.update([(1, True)]) == 0.4  # rate 1.0 over both sims: advance, buffers cleared
    assert c.update([(0, True)]) == 0.4  # the old outcomes no longer count: waits for sim 1 again
    assert c.update([(1, False)]) == 0.4  # rate 0.5: hold (buffers kept)
    assert c.update([(0, False), (1, False)]) == 0.4  # sims 0.5 and 0.0: rate 0.25, hold
    assert c.update([(0, False), (1, False)]) == 0.0  # rate 0.0 after an advance: one step back, cleared
    assert c.update([(0, False), (1, False)]) == 0.0  # no advance remembered since: no second step back
    assert [c.update([(0, True), (1, True)]) for _ in range(4)] == [0.0, 0.4, 0.8, 1.0]  # window refills first
    assert c.done
    assert c.update([(0, False), (1, False)]) == 1.0  # done is final
    twin = StartCurriculum(0.4, 0.6, 0.2, 2, 2)
    twin.load_state_dict(c.state_dict())
    assert twin.fraction == 1.0 and twin.done
    assert StartCurriculum(0.4, 0.6, 0.2, 2, 2, enabled=False).done


def test_library_samples_the_last_fraction():
    states = np.arange(101, dtype=float)[:, None].repeat(5, 1)  # state k has every entry k
    lib = StartLibrary(["scene"], [states])
    rng = np.random.default_rng(0)
    assert {lib.sample(rng, 0.0)[1][0] for _ in range(20)} == {100.0}
    picks = np.array([lib.sample(rng, 0.3)[1][0] for _ in range(2000)])
    assert picks.min() >= 70 and picks.max() == 100 and picks.mean() == pytest.approx(85, abs=1.0)
    assert np.array([lib.sample(rng, 1.0)[1][0] for _ in range(2000)]).min() <= 1


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    lib = record_library("wbc/Gap-v0", {"reward": "clamp", "prob_proceed": 0.0}, 2, 500000, 0.05, workers=1)
    path = tmp_path_factory.mktemp("lib") / "lib.pkl"
    lib.save(path)
    return lib, path


def test_env_starts_from_the_library(make_env, library):
    lib, path = library
    assert len(lib.states) == 2 and all(s.shape[1] == 5 and len(s) > 100 for s in lib.states)
    env = make_env("wbc/Gap-v0", tolerance_m=0.05, start_library=str(path), start_fraction=0.0).unwrapped
    env.reset(seed=1)
    # fraction 0: the last state of a solved episode, the EE on the goal
    assert any(np.allclose(np.r_[env.robot.pose, env.robot.q], s[-1]) for s in lib.states)
    assert env.scene in lib.scenes
    ee = env.robot.ee_pose()
    assert np.hypot(*(np.array(env.scene.goal[:2]) - ee[:2])) <= 0.05
    for _ in range(30):  # standing still there holds the goal: success after T_h
        _, _, term, _, info = env.step(np.full(5, 2))
        if term:
            break
    assert info["termination"] == "success"
    env.set_start_fraction(1.0)  # off: the paper's spawn again
    env.reset(seed=1)
    assert not any(np.allclose(np.r_[env.robot.pose, env.robot.q], s[-1]) for s in lib.states)
    with pytest.raises(ValueError, match="start fraction"):
        env.set_start_fraction(1.5)
    with pytest.raises(ValueError, match="without start_library"):
        make_env("wbc/Gap-v0").unwrapped.set_start_fraction(0.5)
