import pytest

from wbc.curriculum.adr import ToleranceADR


def outcomes(n_sims, rate_per_sim):
    """One episode per sim: the first round(rate * n) succeed."""
    k = round(rate_per_sim * n_sims)
    return [(i, i < k) for i in range(n_sims)]


def test_shrinks_at_threshold_and_stays_in_bounds():
    adr = ToleranceADR(num_sims=10)
    assert adr.tolerance == 0.5 and adr.delta == pytest.approx(0.018)
    adr.update(outcomes(10, 0.6))  # 0.6 < 0.63: no change
    assert adr.tolerance == 0.5
    adr2 = ToleranceADR(num_sims=10)
    for _ in range(40):
        adr2.update(outcomes(10, 0.7))
    assert adr2.tolerance == pytest.approx(0.05)  # 25 steps of 0.018 m, then clamped at the end
    adr3 = ToleranceADR(num_sims=100, window=1)
    adr3.update(outcomes(100, 0.63))
    assert adr3.tolerance == pytest.approx(0.482)


def test_grows_back_only_after_a_shrink():
    adr = ToleranceADR(num_sims=4, window=1)
    adr.update(outcomes(4, 0.0))  # failing at the start: nothing to undo
    assert adr.tolerance == 0.5
    adr.update(outcomes(4, 1.0))
    assert adr.tolerance == pytest.approx(0.482) and adr.last_adaption
    adr.update(outcomes(4, 0.0))
    assert adr.tolerance == pytest.approx(0.5) and not adr.last_adaption
    adr.update(outcomes(4, 0.0))  # at most one step back per step forward
    assert adr.tolerance == pytest.approx(0.5)


def test_retreat_always_walks_back_at_every_low_window_up_to_the_start():
    adr = ToleranceADR(num_sims=4, window=1, retreat="always")
    for _ in range(3):
        adr.update(outcomes(4, 1.0))
    assert adr.tolerance == pytest.approx(0.446)
    adr.update(outcomes(4, 0.0))
    adr.update(outcomes(4, 0.0))  # the paper's rule would stop after the first step back
    assert adr.tolerance == pytest.approx(0.482)
    adr.update(outcomes(4, 0.5))  # between the thresholds: stays
    assert adr.tolerance == pytest.approx(0.482)
    for _ in range(3):
        adr.update(outcomes(4, 0.0))
    assert adr.tolerance == pytest.approx(0.5)  # never past the start
    with pytest.raises(ValueError, match="retreat"):
        ToleranceADR(retreat="sometimes")


def test_success_rate_is_mean_of_per_sim_windows():
    adr = ToleranceADR(num_sims=2, window=5)
    adr.record([(0, True)] * 5 + [(1, False)] * 4 + [(1, True)])
    assert adr.success_rate == pytest.approx((1.0 + 0.2) / 2)
    adr.record([(0, False)])  # the ring buffer drops the oldest outcome
    assert adr.success_rate == pytest.approx((0.8 + 0.2) / 2)
    assert ToleranceADR(num_sims=3).success_rate is None


def test_state_round_trip():
    a = ToleranceADR(num_sims=3)
    a.update([(0, True), (1, True), (2, True)])
    b = ToleranceADR(num_sims=3)
    b.load_state_dict(a.state_dict())
    assert b.state_dict() == a.state_dict()
    b.update([(0, False)] * 5 + [(1, False)] * 5 + [(2, False)] * 5)
    assert b.tolerance == pytest.approx(0.5)


def test_disabled_is_a_fixed_tolerance():
    adr = ToleranceADR(start_m=0.1, end_m=0.05, num_sims=2, enabled=False)
    for _ in range(5):
        adr.update([(0, True), (1, True)])
    assert adr.tolerance == 0.1


@pytest.mark.parametrize("kw", [{"start_m": -0.1}, {"end_m": 0.6}, {"shrink_at": 0.05}, {"window": 0}])
def test_bad_parameters(kw):
    with pytest.raises(ValueError):
        ToleranceADR(**kw)


def test_update_every_decides_only_every_kth_update():
    adr = ToleranceADR(0.5, 0.05, 25, 0.63, 0.10, window=5, num_sims=1, update_every=3)
    assert [adr.update([(0, True)]) for _ in range(6)] == [0.5, 0.5, 0.482, 0.482, 0.482, 0.464]
    twin = ToleranceADR(0.5, 0.05, 25, 0.63, 0.10, window=5, num_sims=1, update_every=3)
    twin.load_state_dict(adr.state_dict())
    assert twin.calls == 6 and twin.update([(0, True)]) == 0.464
