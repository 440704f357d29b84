"""nfsim.algorithms.handover: planted answers for L3 filtering, A3's time to trigger, RLF, ping-pongs."""

import numpy as np
import pytest

from nfsim.algorithms.handover import (A3Params, A3Trigger, RadioLinkMonitor, RLFParams, filter_weight, genie_serving,
                                       l3_filter, ms_to_ticks, ping_pongs)

TTI = 0.5e-3


def test_l3_filter_is_the_recurrence_and_fc0_is_no_filtering():
    rng = np.random.default_rng(0)
    m = rng.normal(-80, 5, (3, 50))
    a = filter_weight(4)
    assert a == 0.5
    f = l3_filter(m, a)
    ref = np.empty_like(m)
    for c in range(3):  # brute force, one value at a time
        ref[c, 0] = m[c, 0]
        for n in range(1, 50):
            ref[c, n] = (1 - a) * ref[c, n - 1] + a * m[c, n]
    assert np.array_equal(f, ref)
    assert np.array_equal(l3_filter(m, filter_weight(0)), m)
    # a step settles geometrically: after n samples the error is (1 - a)^n of the step
    step = l3_filter(np.r_[0.0, np.full(10, 1.0)], 0.25)
    np.testing.assert_allclose(1.0 - step[1:], 0.75 ** np.arange(1, 11), rtol=1e-12)


@pytest.mark.parametrize("ttt_ms", [0, 40, 160, 640])
def test_a3_fires_exactly_time_to_trigger_after_the_planted_crossing(ttt_ms):
    # serving cell 0 falls, neighbour 2 rises; the entering condition Mn - Hys > Mp + Off first holds at
    # tick 400; measurements every 20 ms (40 ticks); cell 1 never qualifies
    params = A3Params(a3_offset_db=3.0, hysteresis_db=1.0, time_to_trigger_ms=ttt_ms)
    a3 = A3Trigger(params, tti=TTI, n_cells=3)
    fired = None
    for tick in range(0, 4000, 40):
        serving = -80.0 - 0.01 * tick
        neighbour = -90.0 + 0.01 * tick  # Mn - Mp - Hys - Off = 0.02 tick - 14 > 0 from tick 700 + ...
        f = np.array([serving, -120.0, neighbour])
        got = a3.step(tick, f, serving=0)
        if got is not None:
            fired = (tick, got)
            break
    # the condition: 0.02 tick - 10 - 1 - 3 > 0, i.e. tick > 700; first evaluated at 720
    assert fired == (720 + 2 * ttt_ms, 2)  # 2 ticks of 0.5 ms a millisecond


def test_a3_timer_restarts_when_the_condition_fails_once():
    a3 = A3Trigger(A3Params(a3_offset_db=0.0, hysteresis_db=0.0, time_to_trigger_ms=100), tti=TTI, n_cells=2)
    ttt = 200  # 100 ms of 0.5 ms ticks
    good, bad = np.array([-80.0, -70.0]), np.array([-80.0, -85.0])
    assert a3.step(0, good, 0) is None
    assert a3.step(150, good, 0) is None
    assert a3.step(180, bad, 0) is None  # one failure: the timer restarts
    assert a3.step(200, good, 0) is None
    assert a3.step(200 + ttt - 1, good, 0) is None
    assert a3.step(200 + ttt, good, 0) == 1


def test_a3_reports_the_best_of_the_due_neighbours():
    a3 = A3Trigger(A3Params(a3_offset_db=0.0, hysteresis_db=0.0, time_to_trigger_ms=0), tti=TTI, n_cells=4)
    assert a3.step(5, np.array([-80.0, -75.0, -72.0, -72.0]), 0) == 2  # ties: the lowest index


@pytest.mark.parametrize("seed", range(4))
def test_a3_first_makes_steps_decisions(seed):
    # random walks of 4 cells that cross often; first() must stop where step() first reports, with its target,
    # and leave the timers as step() leaves them when nothing fires
    rng = np.random.default_rng(seed)
    n = 300
    f = np.cumsum(rng.normal(0.0, 1.5, (4, n)), axis=1) - 80.0
    f[:, ::37] = np.round(f[:, ::37])  # some exact ties
    ticks = np.arange(n) * 40
    params = A3Params(a3_offset_db=float(rng.choice([0.0, 1.5])), hysteresis_db=0.5, time_to_trigger_ms=80)
    serving, pos, reports = int(seed % 4), 0, 0
    ref, fast = A3Trigger(params, tti=TTI, n_cells=4), A3Trigger(params, tti=TTI, n_cells=4)
    while pos < n:
        want = None
        for j in range(pos, n):
            target = ref.step(int(ticks[j]), f[:, j], serving)
            if target is not None:
                want = (j - pos, target)
                break
        got = fast.first(ticks[pos:], f[:, pos:], serving)
        assert got == want
        assert np.array_equal(fast._since, ref._since)
        if got is None:
            break
        reports += 1
        pos += got[0] + 1
        serving = got[1]
    assert reports >= 3  # the walks do cross
    with pytest.raises(ValueError, match="'filtered_db' must be 4 x 2 RSRPs"):
        fast.first(ticks[:2], f[:3, :2], 0)


def test_rlf_after_exactly_n310_out_of_sync_and_t310():
    params = RLFParams(t310_ms=200, n310=3, n311=2)
    t310 = 400  # 200 ms of 0.5 ms ticks
    mon = RadioLinkMonitor(params, tti=TTI)
    # indications every 10 ms (20 ticks): out of sync from tick 100 on
    got = None
    for k, tick in enumerate(range(0, 5000, 20)):
        got = mon.indicate(tick, in_sync=tick < 100)
        if got is not None:
            break
    # the third out-of-sync indication is at tick 140: T310 starts there and runs out 400 ticks later
    assert got == 140 + t310
    # N311 consecutive in-sync indications stop T310: no failure
    mon = RadioLinkMonitor(params, tti=TTI)
    seq = [False, False, False, True, True] + [False] * 2 + [True] * 50
    fails = [mon.indicate(20 * k, s) for k, s in enumerate(seq)]
    assert all(f is None for f in fails) and mon.expiry() is None
    # one in-sync is not N311 = 2: T310 keeps running and expires
    mon = RadioLinkMonitor(params, tti=TTI)
    seq = [False, False, False, True] + [False] * 40
    fails = [mon.indicate(20 * k, s) for k, s in enumerate(seq)]
    assert [f for f in fails if f is not None][0] == 40 + t310


def test_t310_of_zero_fails_at_the_n310th_indication():
    mon = RadioLinkMonitor(RLFParams(t310_ms="ms0", n310="n2"), tti=TTI)
    assert mon.indicate(0, False) is None
    assert mon.indicate(20, False) == 20


def test_a_planted_back_and_forth_counts_one_ping_pong():
    s = 1.0 / TTI  # ticks per second
    ticks = [0, int(0.4 * s), int(3.0 * s), int(5.0 * s), int(5.5 * s)]
    sources = [0, 1, 0, 1, 2]
    targets = [1, 0, 1, 2, 1]
    pp = ping_pongs(ticks, sources, targets, tti=TTI)
    # 0 -> 1 and back after 0.4 s: one; back to 0 -> 1 after 2.6 s is not; 1 -> 2 -> 1 after 0.5 s: one
    assert pp.tolist() == [False, True, False, False, True]
    assert ping_pongs(ticks[:2], sources[:2], targets[:2], tti=TTI, min_stay_s=0.3).tolist() == [False, False]


def test_genie_serving_is_the_best_cell():
    snr = np.array([[10.0, 5.0, 5.0], [9.0, 6.0, 5.0]])
    assert genie_serving(snr).tolist() == [0, 1, 0]


@pytest.mark.parametrize("make, message", [
    (lambda: A3Params(time_to_trigger_ms=150), r"'time_to_trigger_ms' must be one of ms0, ms40, .* \(TS 38.331 TimeToTrigger\) .*\(got 150\)"),
    (lambda: A3Params(time_to_trigger_ms="ms99"), r"'time_to_trigger_ms' must be one of"),
    (lambda: A3Params(hysteresis_db=0.3), r"'hysteresis_db' must be a multiple of 0.5 dB in \[0, 15\] \(TS 38.331 Hysteresis\)"),
    (lambda: A3Params(hysteresis_db=16), r"'hysteresis_db' must be a multiple of 0.5 dB in \[0, 15\] .*\(got 16\)"),
    (lambda: A3Params(a3_offset_db=-15.5), r"'a3_offset_db' must be a multiple of 0.5 dB in \[-15, 15\] \(TS 38.331 a3-Offset\)"),
    (lambda: A3Params(filter_coefficient="fc10"), r"'filter_coefficient' must be one of fc0"),
    (lambda: RLFParams(t310_ms=300), r"'t310_ms' must be one of ms0, ms50"),
    (lambda: RLFParams(n310=5), r"'n310' must be one of n1, n2, n3, n4, n6, n8, n10, n20"),
    (lambda: RLFParams(n311=7), r"'n311' must be one of n1, n2, n3, n4, n5, n6, n8, n10"),
    (lambda: ping_pongs([2, 1], [0, 1], [1, 0], tti=TTI), r"'ticks' must be in time order"),
    (lambda: ping_pongs([0.5, 1], [0, 1], [1, 0], tti=TTI), r"'ticks' must be a 1-D sequence of whole numbers"),
    (lambda: A3Trigger(A3Params(), tti=TTI, n_cells=0), r"'n_cells' must be >= 1"),
    (lambda: A3Trigger(A3Params(), tti=0.0, n_cells=2), r"'tti' must be > 0"),
    (lambda: A3Trigger(A3Params(), tti=TTI, n_cells=2).step(0, [1.0, float("nan")], 0), r"'filtered_db' must be a number, not NaN"),
    (lambda: A3Trigger(A3Params(), tti=TTI, n_cells=2).step(0, [1.0, 2.0, 3.0], 0), r"'filtered_db' must be 2 RSRPs"),
    (lambda: A3Trigger(A3Params(), tti=TTI, n_cells=2).step(0, [1.0, 2.0], 2), r"'serving' must be <= 1"),
    (lambda: A3Trigger(A3Params(), tti=TTI, n_cells=2).step(0, [1.0, 2.0], -1), r"'serving' must be >= 0"),
    (lambda: l3_filter(3.0, 0.5), r"'m_db' must hold samples along its last axis"),
    (lambda: l3_filter([1.0, float("nan")], 0.5), r"'m_db' must be a number, not NaN"),
    (lambda: filter_weight(10), r"'filter_coefficient' must be one of fc0"),
    (lambda: ms_to_ticks(-1, TTI), r"'ms' must be >= 0"),
    (lambda: genie_serving([[1.0, float("nan")]]), r"'snr_db' must be a number, not NaN"),
])
def test_values_outside_the_ts_38_331_sets_are_refused_in_one_line(make, message):
    with pytest.raises(ValueError, match=message) as info:
        make()
    assert "\n" not in str(info.value)


def test_3gpp_names_are_taken():
    p = A3Params(time_to_trigger_ms="ms320", filter_coefficient="fc11")
    assert (p.time_to_trigger_ms, p.filter_coefficient) == (320, 11)
    r = RLFParams(t310_ms="ms2000", n310="n10", n311="n5")
    assert (r.t310_ms, r.n310, r.n311) == (2000, 10, 5)
    assert ms_to_ticks(64, TTI) == 128 and ms_to_ticks(1, 0.3e-3) == 4


def test_a_stay_of_exactly_the_minimum_is_not_a_ping_pong():
    # 0.9 s of 0.3 ms ticks is 3000 ticks (0.9 / 0.3e-3 is 3000.0000000000005 in floating point)
    assert ping_pongs([0, 3000], [0, 1], [1, 0], tti=0.3e-3, min_stay_s=0.9).tolist() == [False, False]
    assert ping_pongs([0, 2999], [0, 1], [1, 0], tti=0.3e-3, min_stay_s=0.9).tolist() == [False, True]


def test_the_monitor_refuses_time_going_backwards_and_an_indication_at_expiry_is_too_late():
    mon = RadioLinkMonitor(RLFParams(t310_ms=100, n310=1, n311=1), tti=TTI)
    assert mon.indicate(10, False) is None and mon.expiry() == 10 + ms_to_ticks(100, TTI)
    with pytest.raises(ValueError, match=r"'tick' must be >= 10"):
        mon.indicate(5, True)
    assert mon.indicate(mon.expiry(), True) == 210  # T310 ran out as the in-sync arrived
    assert mon.expiry() is None
    with pytest.raises(TypeError, match=r"'in_sync' must be a bool"):
        mon.indicate(300, 1)


def test_the_adapted_filter_keeps_its_time_constant_at_another_rate():
    # ten samples at a tenth of the period decay a step exactly as one sample at the period does
    from nfsim.algorithms.handover import adapted_weight, filter_weight, l3_filter

    for k in (1, 4, 11):
        slow = l3_filter([0.0, 10.0], filter_weight(k))[-1]
        fast = l3_filter([0.0] + [10.0] * 10, adapted_weight(k, 20.0, 200.0))[-1]
        assert fast == pytest.approx(slow, rel=1e-12)
    assert adapted_weight(0, 20.0, 200.0) == 1.0  # fc0: no filtering at any rate
    assert adapted_weight(4, 200.0, 200.0) == filter_weight(4)
