"""Curricula over env parameters: the levels rule in either direction, linear schedules, gates, state."""

import pytest

from wbc.curriculum.adr import LevelCurriculum, LinearSchedule, StageTrigger, ToleranceADR, build_curricula
from wbc.curriculum.curricula import Curricula


def rate(n_sims, r):
    k = round(r * n_sims)
    return [(i, i < k) for i in range(n_sims)]


def test_levels_grow_a_parameter_in_steps_and_stop_at_the_end():
    c = LevelCurriculum("spawn", "scene.spawn_range_x_m", 2.0, 8.0, steps=10, num_sims=4, window=1)
    assert c.value == 2.0 and not c.done
    c.update(rate(4, 0.5))  # below 0.63: stays
    assert c.value == 2.0
    c.update(rate(4, 0.75))
    assert c.value == pytest.approx(2.6) and c.last_adaption
    c.update(rate(4, 0.0))  # one step back after an advance...
    assert c.value == pytest.approx(2.0)
    c.update(rate(4, 0.0))  # ...and no further
    assert c.value == 2.0
    for _ in range(20):
        c.update(rate(4, 1.0))
    assert c.value == 8.0 and c.done  # exactly the end value after 10 steps, then held


def test_tolerance_adr_is_a_level_curriculum_with_the_same_values():
    adr = ToleranceADR(num_sims=2, window=1)
    gen = LevelCurriculum("t", "tolerance_m", 0.5, 0.05, 25, 0.63, 0.10, 1, 2)
    for r in [1.0, 1.0, 0.0, 0.5, 1.0] + [1.0] * 30 + [0.0]:
        assert adr.update(rate(2, r)) == gen.update(rate(2, r))
    assert adr.tolerance == gen.value and adr.param == "tolerance_m"


def test_linear_schedule_in_jumps_or_smoothly():
    s = LinearSchedule("t", "timeout_s", 10.0, 20.0, begin_frames=1000, span_frames=1000, steps=4)
    assert [s.update(frames=f) for f in (0, 1000, 1249, 1250, 1999, 2000, 9000)] == [10, 10, 10, 12.5, 17.5, 20, 20]
    smooth = LinearSchedule("t", "timeout_s", 10.0, 20.0, begin_frames=0, span_frames=100, steps=0)
    assert smooth.update(frames=25) == pytest.approx(12.5)
    assert smooth.success_rate is None


def test_state_round_trips():
    a = LevelCurriculum("s", "scene.spawn_range_x_m", 2.0, 8.0, num_sims=3)
    a.update(rate(3, 1.0))
    b = LevelCurriculum("s", "scene.spawn_range_x_m", 2.0, 8.0, num_sims=3)
    b.load_state_dict(a.state_dict())
    assert b.state_dict() == a.state_dict() and b.value == pytest.approx(2.6)
    s = LinearSchedule("t", "timeout_s", 1.0, 2.0, span_frames=10)
    s.update(frames=5)
    s2 = LinearSchedule("t", "timeout_s", 1.0, 2.0, span_frames=10)
    s2.load_state_dict(s.state_dict())
    assert s2.value == s.value == pytest.approx(1.5)


def _term(param, start, end, **kw):
    return dict(param=param, kind="levels", start=start, end=end, steps=1, advance_at=0.63, retreat_at=0.1,
                window=1, update_every=1, after=None, begin_frames=0, span_frames=1, **kw)


def test_gates_the_adr_waits_for_its_term_and_terms_for_theirs():
    n = 2
    adr = dict(tolerance_start_m=0.5, tolerance_end_m=0.05, steps=25, shrink_at=0.63, grow_at=0.10, window=1,
               enabled=True, update_every=1, after="spawn")
    start = dict(enabled=False, step=0.5, advance_at=0.63, retreat_at=0.1, window=1)
    terms = {"spawn": _term("scene.spawn_range_x_m", 2.0, 3.0),
             "follower": {**_term("scene.min_clearance_m", 1.5, 1.25), "after": "spawn"}}
    cur = Curricula({"adr": adr, "start": start, "curriculum": {"terms": terms}}, n)
    spawn, follower = cur.terms
    cur.update(rate(n, 1.0), frames=0)
    # the spawn term advanced to its end; the gated ones did not see this iteration's outcomes
    assert spawn.value == 3.0 and follower.value == 1.5 and cur.adr.tolerance == 0.5
    assert follower.success_rate is None
    cur.update(rate(n, 1.0), frames=0)
    assert follower.value == 1.25 and cur.adr.tolerance == pytest.approx(0.482)
    row = cur.row()
    assert row["curriculum/spawn"] == 3.0 and row["adr/tolerance"] == pytest.approx(0.482)
    pushed = []
    cur.push(lambda method, *args: pushed.append((method, *args)))
    assert pushed == [("set_tolerance", pytest.approx(0.482)), ("set_param", "scene.spawn_range_x_m", 3.0),
                      ("set_param", "scene.min_clearance_m", 1.25)]
    again = Curricula({"adr": adr, "start": start, "curriculum": {"terms": terms}}, n)
    again.load_state_dict(cur.state_dict())
    assert again.row() == cur.row()


def test_build_from_config_terms():
    terms = {"spawn": dict(param="scene.spawn_range_x_m", kind="levels", start=2.0, end=8.0, steps=10,
                           advance_at=0.63, retreat_at=0.1, window=5, update_every=16, after=None, begin_frames=0,
                           span_frames=1),
             "time": dict(param="timeout_s", kind="linear", start=30.0, end=120.0, steps=0, advance_at=0.63,
                          retreat_at=0.1, window=5, update_every=1, after=None, begin_frames=0, span_frames=10**6)}
    spawn, time = build_curricula(terms, num_sims=4)
    assert isinstance(spawn, LevelCurriculum) and spawn.update_every == 16 and len(spawn.buffers) == 4
    assert isinstance(time, LinearSchedule) and time.update(frames=500_000) == pytest.approx(75.0)
    with pytest.raises(ValueError, match="kind"):
        build_curricula({"x": {**terms["time"], "kind": "cosine"}}, 1)


def _trigger(**kw):
    return dict(param=None, kind="trigger", start=None, end=None, steps=10, advance_at=0.9, retreat_at=0.1,
                window=1, update_every=2, after=None, begin_frames=0, span_frames=1,
                set={"agent.lr": 5e-5, "agent.entropy_coef": 5e-4, "timeout_s": 60.0}, **kw)


def test_a_trigger_fires_once_on_its_cadence_and_never_goes_back():
    (t,) = build_curricula({"take_off": _trigger()}, num_sims=4)
    assert isinstance(t, StageTrigger) and not t.done and t.value == 0.0
    assert t.agent_values() == {} and t.env_values() == {}
    t.update(rate(4, 1.0), frames=100)  # call 1 of every 2: not a decision
    assert not t.fired
    t.update(rate(4, 0.75), frames=200)  # a decision, below 0.9 (window 1: this iteration's outcomes)
    assert not t.fired
    t.update(rate(4, 1.0), frames=300)
    t.update(rate(4, 1.0), frames=400)
    assert t.fired and t.done and t.fired_at == 400 and t.value == 1.0
    assert t.agent_values() == {"lr": 5e-5, "entropy_coef": 5e-4} and t.env_values() == {"timeout_s": 60.0}
    for f in range(500, 1000, 100):  # failures afterwards change nothing
        t.update(rate(4, 0.0), frames=f)
    assert t.fired_at == 400
    again = build_curricula({"take_off": _trigger()}, num_sims=4)[0]
    again.load_state_dict(t.state_dict())
    assert again.state_dict() == t.state_dict() and again.fired


def test_a_trigger_releases_the_adr_and_puts_its_values_in_force():
    n = 2
    adr = dict(tolerance_start_m=0.5, tolerance_end_m=0.05, steps=25, shrink_at=0.63, grow_at=0.10, window=1,
               enabled=True, update_every=1, after="take_off")
    start = dict(enabled=False, step=0.5, advance_at=0.63, retreat_at=0.1, window=1)
    cur = Curricula({"adr": adr, "start": start,
                     "curriculum": {"terms": {"take_off": {**_trigger(), "update_every": 1}}}}, n)
    cur.update(rate(n, 0.5), frames=10)
    assert cur.agent_values() == {} and cur.adr.tolerance == 0.5 and cur.row()["curriculum/take_off"] == 0.0
    pushed = []
    cur.push(lambda method, *args: pushed.append((method, *args)))
    assert pushed == [("set_tolerance", 0.5)]  # nothing of the trigger's before it fires
    cur.update(rate(n, 1.0), frames=20)  # fires; the ADR saw none of this iteration's outcomes
    assert cur.agent_values() == {"lr": 5e-5, "entropy_coef": 5e-4} and cur.adr.tolerance == 0.5
    cur.update(rate(n, 1.0), frames=30)
    assert cur.adr.tolerance == pytest.approx(0.482) and cur.row()["curriculum/take_off"] == 1.0
    pushed.clear()
    cur.push(lambda method, *args: pushed.append((method, *args)))
    assert ("set_param", "timeout_s", 60.0) in pushed
    again = Curricula({"adr": adr, "start": start,
                       "curriculum": {"terms": {"take_off": {**_trigger(), "update_every": 1}}}}, n)
    again.load_state_dict(cur.state_dict())
    assert again.agent_values() == cur.agent_values() and again.row() == cur.row()
