"""Policy logic of Algorithm 2 and its benchmarks (nfsim.algorithms.tracking), chapter Sec. 4.3 + NOTES.md errata.

The policies follow the time-aware protocol of nfsim.algorithms.tracking.protocol: start(first, second),
plan(state, now, trigger), update(state, estimate, now); a decision carries a beam schedule.
"""

import math

import numpy as np
import pytest

import nfsim
from nfsim.algorithms.tracking import (
    AdaptivePolicy,
    Alg2Params,
    Estimate,
    EveryTTIPolicy,
    Fix,
    FixedFocus,
    FixedParams,
    FixedPolicy,
    FollowTruth,
    GeniePolicy,
    TrackerState,
    coherence_time,
    interval_ttis,
    measured_speed,
    predict_velocity,
    search_radius,
    velocity_weights,
)

TTI = 0.5e-3


# -- eq. (predict_velocity) with the NOTES.md erratum --------------------------------------------
@pytest.mark.parametrize("gamma", [1.1, 1.5, 2.0, 3.0, 10.0])
@pytest.mark.parametrize("n", [1, 2, 5, 17, 60])
def test_weights_are_normalised_and_favour_the_newest(gamma, n):
    w = velocity_weights(n, gamma)
    assert w.shape == (n,)
    assert math.isclose(w.sum(), 1.0, rel_tol=1e-12)
    assert np.all(np.diff(w) > 0)  # newest (last) weighs most
    # brute force: (gamma - 1) gamma^j / (gamma^n - 1)
    brute = (gamma - 1) * gamma ** np.arange(n) / (gamma**n - 1)
    np.testing.assert_allclose(w, brute, rtol=1e-12)


def test_weights_equal_the_printed_ones_at_gamma_2():
    # the chapter's w_j = gamma^j / (gamma^t - 1) sums to one only for gamma = 2 (NOTES.md)
    n = 7
    printed = 2.0 ** np.arange(n) / (2.0**n - 1)
    np.testing.assert_allclose(velocity_weights(n, 2.0), printed, rtol=1e-14)
    assert not math.isclose((3.0 ** np.arange(n) / (3.0**n - 1)).sum(), 1.0)


def test_weights_do_not_overflow_for_long_histories():
    w = velocity_weights(5000, 2.0)
    assert np.all(np.isfinite(w)) and math.isclose(w.sum(), 1.0, rel_tol=1e-12)
    assert math.isclose(w[-1], 0.5, rel_tol=1e-12)  # the limit (gamma - 1) / gamma


def test_predicted_velocity_planted_values():
    # (1 * 1 + 2 * 2 + 4 * 3) / 7 at gamma = 2
    assert math.isclose(predict_velocity([1.0, 2.0, 3.0], 2.0, 0.1), 17 / 7, rel_tol=1e-14)
    assert math.isclose(predict_velocity([10.0] * 9, 1.7, 2.5), 10.0, rel_tol=1e-14)
    # the floor u_th keeps the prediction away from zero
    assert predict_velocity([0.0, 0.1, 0.2], 2.0, 2.5) == 2.5


def test_measured_speed_is_the_planar_distance_over_the_interval():
    # (3, 0) -> (3, 4) in Cartesian coordinates: 4 m in 2 s
    r1, phi1 = 5.0, math.atan2(4, 3)
    assert math.isclose(measured_speed(3.0, 0.0, r1, phi1, 2.0), 2.0, rel_tol=1e-14)
    with pytest.raises(ValueError, match="'elapsed' must be > 0"):
        measured_speed(3.0, 0.0, r1, phi1, 0.0)


def test_interval_is_floor_of_tc_over_tti_and_at_least_one():
    assert interval_ttis(3 * TTI, TTI) == 3  # an exact multiple keeps its last TTI
    assert interval_ttis(3.999 * TTI, TTI) == 3
    assert interval_ttis(0.2 * TTI, TTI) == 1
    assert interval_ttis(0.0, TTI) == 1
    assert math.isclose(search_radius(2.0, 1.5), 5.0)
    assert math.isclose(coherence_time(1.5, 2.0, 0.5), 0.5)


# -- the adaptive policy ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def adaptive(dma):
    return AdaptivePolicy(dma)


def _radial_positions(dma, r0, speed, ttis):
    r = float(dma.r_from_r0(r0)) + speed * np.asarray(ttis) * TTI
    return r, np.full_like(r, np.pi / 2)


def _start(policy, r, phi, k=(0, 1)):
    return policy.start(Fix(r[0], phi[0], k[0]), Fix(r[1], phi[1], k[1]))


def _update(policy, state, r, phi, k, trigger="scheduled"):
    return policy.update(state, Estimate(r, phi, k, trigger), k)


def test_start_seeds_u0_from_the_two_known_positions(dma, adaptive):
    r, phi = _radial_positions(dma, 25.0, 10.0, [0, 1])
    dec = _start(adaptive, r, phi)
    st = dec.state
    u = dec.report["u_measured_mps"]
    assert math.isclose(u, 10.0, rel_tol=1e-9)
    assert st.speeds == (u,) and math.isclose(st.u_pred, 10.0, rel_tol=1e-9)
    assert dec.beam == FixedFocus(r[1], phi[1])  # the beam on the second known position
    assert dec.report == {"t_c_s": st.t_c, "u_measured_mps": u, "u_hat_mps": st.u_pred, "c_kappa_m": st.c_kappa}
    c = float(nfsim.coherence_distance(dma, r[1], phi[1], 0.5))
    assert math.isclose(st.c_kappa, c, rel_tol=1e-12)
    assert math.isclose(st.t_c, c / (10.0 * 1.5), rel_tol=1e-9)
    assert dec.interval_ttis == math.floor(st.t_c / TTI)
    assert st.tti == 1 and st.streak == 0


def test_update_follows_alg2_steps_12_to_15(dma, adaptive):
    r, phi = _radial_positions(dma, 15.0, 8.0, [0, 1, 40, 90])
    dec = _start(adaptive, r, phi)
    dec = _update(adaptive, dec.state, r[2], phi[2], 40)
    dec = _update(adaptive, dec.state, r[3], phi[3], 90)
    st = dec.state
    assert dec.beam == FixedFocus(r[3], phi[3])  # the beam on the estimate
    # every measured speed is 8 m/s on this constant-speed radial track, so is the prediction
    np.testing.assert_allclose(st.speeds, 8.0, rtol=1e-9)
    assert math.isclose(st.u_pred, 8.0, rel_tol=1e-9)
    c = float(nfsim.coherence_distance(dma, r[3], phi[3], 0.5))
    assert math.isclose(st.t_c, c / (8.0 * 1.5), rel_tol=1e-9)
    assert dec.interval_ttis == max(1, math.floor(st.t_c / TTI))


def test_slow_ue_is_floored_at_u_th(dma, adaptive):
    r, phi = _radial_positions(dma, 25.0, 0.5, [0, 1])
    st = _start(adaptive, r, phi).state
    assert st.u_pred == 2.5
    assert math.isclose(st.t_c, st.c_kappa / (2.5 * 1.5), rel_tol=1e-12)


def test_plan_radius_grows_on_consecutive_outages_and_is_capped(dma, adaptive):
    st = TrackerState(20.0, 1.2, 10, (10.0,), 10.0, 0.4, 0.02, 0)
    plan = adaptive.plan(st, 15, "scheduled")
    assert plan.grid == "nonuniform" and math.isclose(plan.radius, 0.4 * 2.5)
    assert (plan.r_hat, plan.phi_hat, plan.delta) == (20.0, 1.2, 0.99)
    assert math.isclose(adaptive.plan(st, 15, "outage").radius, 0.4 * 2.5 * 2.0)
    second = TrackerState(20.0, 1.2, 10, (10.0,), 10.0, 0.4, 0.02, 1)  # after one outage slot
    assert math.isclose(adaptive.plan(second, 15, "outage").radius, 0.4 * 2.5 * 4.0)
    many = TrackerState(20.0, 1.2, 10, (10.0,), 10.0, 0.4, 0.02, 10)
    assert math.isclose(adaptive.plan(many, 15, "outage").radius, 0.5 * 20.0)  # max_radius_fraction * r_hat
    # a scheduled slot resets the streak
    dec = _update(adaptive, second, 20.01, 1.2, 20)
    assert dec.state.streak == 0
    assert _update(adaptive, second, 20.01, 1.2, 20, "outage").state.streak == 2


def test_update_refuses_time_going_backwards(adaptive):
    st = TrackerState(20.0, 1.2, 10, (10.0,), 10.0, 0.4, 0.02, 0)
    with pytest.raises(ValueError, match="'tti' must follow the previous slot's TTI 10"):
        _update(adaptive, st, 20.0, 1.2, 10)


def test_exact_angular_limits_change_c_kappa_off_broadside(dma):
    # c_kappa is the smaller of the depth limit and the azimuth chord; the azimuth one binds only far
    # out (about 100 m at phi = 0.3 rad), where the closed form of eq. (Dphi) is too wide
    closed, exact = AdaptivePolicy(dma), AdaptivePolicy(dma, angular="exact")
    assert math.isclose(closed.coherence_distance(20, 0.3), float(nfsim.depth_limits(dma, 20, 0.5)[0]))
    assert math.isclose(closed.coherence_distance(20, 0.3), exact.coherence_distance(20, 0.3))
    assert exact.coherence_distance(100, 0.3) < closed.coherence_distance(100, 0.3)


# -- the benchmarks --------------------------------------------------------------------------------
def test_every_tti_always_asks_for_the_next_tti(dma):
    pol = EveryTTIPolicy(dma)
    r, phi = _radial_positions(dma, 25.0, 10.0, [0, 1, 2])
    dec = _start(pol, r, phi)
    assert dec.interval_ttis == 1
    assert _update(pol, dec.state, r[2], phi[2], 2).interval_ttis == 1
    assert pol.plan(dec.state, 2, "scheduled").radius == AdaptivePolicy(dma).plan(dec.state, 2, "scheduled").radius


def test_fixed_keeps_its_interval_and_uniform_resolution(dma):
    pol = FixedPolicy(dma, params=FixedParams(t_fix=0.0203, dr_fix=0.2, dphi_fix=0.011))
    r, phi = _radial_positions(dma, 10.0, 10.0, [0, 1, 41, 81])
    dec = _start(pol, r, phi)
    intervals = [dec.interval_ttis]
    for k, rr in zip([41, 81], r[2:]):
        dec = _update(pol, dec.state, rr, np.pi / 2, k)
        intervals.append(dec.interval_ttis)
    assert intervals == [40, 40, 40]  # floor(20.3 ms / 0.5 ms)
    plan = pol.plan(dec.state, 81, "scheduled")
    assert (plan.grid, plan.dr, plan.dphi) == ("uniform", 0.2, 0.011)
    # the circle covers the displacement expected over T_fix, with Alg. 2's margins
    assert math.isclose(plan.radius, 2.5 * 1.5 * dec.state.u_pred * 0.0203, rel_tol=1e-12)


def test_genie_does_not_estimate_and_follows_the_truth():
    g = GeniePolicy()
    assert g.name == "genie" and g.estimates is False
    assert g.start().beam == FollowTruth()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(kappa=1.0), "'kappa' must be in the open interval (0, 1) (got 1.0)"),
        (dict(params=dict(gamma=1.0)), "'gamma' must be > 1 (got 1.0)"),
        (dict(params=dict(speed_threshold=0.0)), "'speed_threshold' must be > 0 (got 0.0)"),
        (dict(params=dict(radius_margin=-0.1)), "'radius_margin' must be >= 0 (got -0.1)"),
        (dict(angular="wide"), "'angular' must be 'closed' or 'exact' (got 'wide')"),
        (dict(params=dict(outage_growth=0.5)), "'outage_growth' must be >= 1 (got 0.5)"),
        (dict(tti=0.0), "'tti' must be > 0 (got 0.0)"),
    ],
)
def test_bad_policy_parameters_are_refused_by_name(dma, kwargs, message):
    with pytest.raises(ValueError) as exc:
        if "params" in kwargs:
            AdaptivePolicy(dma, params=Alg2Params(**kwargs["params"]))
        else:
            AdaptivePolicy(dma, **kwargs)
    assert message in str(exc.value)


def test_bad_fixed_parameters_are_refused_by_name(dma):
    with pytest.raises(ValueError, match=r"'t_fix' must be > 0 \(got 0.0\)"):
        FixedParams(t_fix=0.0)
    with pytest.raises(ValueError, match=r"'t_fix', 'dr_fix' and 'dphi_fix' must be set for the fixed policy"):
        FixedPolicy(dma, params=FixedParams(t_fix=0.01))
