"""The trajectory-aware tracker (issue 12): motion models, the IMM filter, the scheme's rules, its calibration."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate, linalg, stats

import nfsim
from nfsim._validate import NfsimValueError
from nfsim.algorithms.tracking import calibration
from nfsim.algorithms.tracking.motion import (
    IMM,
    ConstantVelocity,
    Singer,
    _van_loan,
    carried_probabilities,
    discretise,
    expm,
    jacobi_eigh,
    make_imm,
    mode_generator,
)
from nfsim.algorithms.tracking.predictive import (
    PredictiveParams,
    PredictivePolicy,
    measurement_covariance,
    whitened_sigma,
)
from nfsim.algorithms.tracking.protocol import Estimate, Fix, LinearFocus
from nfsim.cli import main

DMA0 = nfsim.DMA()
TTI = 0.5e-3


# -- motion models ---------------------------------------------------------------------------------
def test_constant_velocity_closed_form_is_van_loans():
    for q, dt in ((0.0, 1e-3), (21.0, 0.05), (4000.0, 0.7)):
        f, qm = discretise(ConstantVelocity(q), dt)
        f2, q2 = _van_loan(ConstantVelocity(q), dt)
        np.testing.assert_allclose(f, f2, rtol=1e-12, atol=1e-13)  # expm rounds to ~1e-14
        np.testing.assert_allclose(qm, q2, rtol=1e-9, atol=1e-15)


def test_singer_discretisation_is_the_integral_of_its_noise():
    # brute force: F = expm(A dt) and Q = int_0^dt e^{A s} W e^{A^T s} ds by adaptive quadrature
    model = Singer(30.0, 0.4)
    a, w = model.continuous()
    for dt in (1e-3, 0.1, 1.0, 30.0):
        f, q = discretise(model, dt)
        ref, _ = integrate.quad_vec(lambda s: linalg.expm(a * s) @ w @ linalg.expm(a * s).T, 0.0, dt, epsabs=1e-14,
                                    epsrel=1e-11)
        np.testing.assert_allclose(f, linalg.expm(a * dt), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(q, ref, rtol=1e-8, atol=1e-14 * np.abs(ref).max())


def test_the_jacobi_eigendecomposition_is_lapacks_up_to_rounding():
    # the IMM's chain is decomposed by explicit Jacobi rotations (LAPACK's bits vary by CPU); against numpy's eigh
    rng = np.random.default_rng(5)
    cases = [mode_generator(k, rate, chain) for k in (2, 3, 4, 6) for rate in (0.5, 2.0, 40.0)
             for chain in ("adjacent", "uniform")]
    cases += [(lambda m: m + m.T)(rng.standard_normal((k, k))) for k in (1, 2, 5, 8)]
    cases += [np.diag([3.0, 1.0, 2.0]), np.zeros((3, 3))]
    for a in cases:
        vals, vecs = jacobi_eigh(np.ascontiguousarray(a))
        ref = np.linalg.eigvalsh(a)
        scale = max(1.0, float(np.abs(a).max()))
        np.testing.assert_allclose(vals, ref, rtol=0, atol=1e-13 * scale)
        assert np.all(np.diff(vals) >= 0)
        np.testing.assert_allclose(vecs @ np.diag(vals) @ vecs.T, a, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(vecs.T @ vecs, np.eye(a.shape[0]), rtol=0, atol=1e-14)


def test_the_matrix_exponential_is_scipys_up_to_rounding():
    # scaling and squaring with a Taylor polynomial, explicit loops: against scipy's Pade expm
    rng = np.random.default_rng(6)
    mats = [rng.standard_normal((d, d)) * s for d in (1, 2, 4, 6, 12) for s in (1e-3, 0.3, 1.0, 5.0)]
    mats += [np.zeros((3, 3)), np.diag([-40.0, 0.0, 2.0]), np.array([[0.0, 1.0], [-1.0, 0.0]]) * 30]
    for m in mats:
        got, ref = expm(np.ascontiguousarray(m)), linalg.expm(m)
        np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-13 * max(1.0, float(np.abs(ref).max())))


def test_singer_acceleration_is_stationary_at_its_rms():
    # the limit t -> infinity: the acceleration's variance tends to sigma_a^2 whatever it started at
    f, q = discretise(Singer(12.0, 0.2), 20.0)
    assert q[4, 4] == pytest.approx(144.0, rel=1e-9) and abs(f[4, 4]) < 1e-40


@pytest.mark.parametrize("chain", ["adjacent", "uniform"])
def test_the_mode_chain_is_a_markov_semigroup(chain):
    imm = make_imm("imm", (1.0, 10.0, 100.0, 1000.0), tti=TTI, switch_rate=2.0, chain=chain)
    g = mode_generator(4, 2.0, chain)
    assert np.allclose(g.sum(axis=1), 0.0) and np.allclose(g, g.T)
    for n, m in ((1, 1), (7, 300), (1000, 3000)):
        p = imm.transition(n)
        assert np.allclose(p.sum(axis=1), 1.0) and np.all(p >= 0)
        np.testing.assert_allclose(imm.transition(n) @ imm.transition(m), imm.transition(n + m), atol=1e-12)
        np.testing.assert_allclose(p, linalg.expm(g * n * TTI), atol=1e-12)
    np.testing.assert_allclose(imm.transition(10**7), np.full((4, 4), 0.25), atol=1e-9)  # t -> infinity: uniform
    if chain == "adjacent":  # two levels apart takes two switches: second order in the rate
        p = imm.transition(20)
        assert p[0, 2] < 0.02 * p[0, 1] and p[0, 3] < 0.02 * p[0, 2]


@pytest.mark.parametrize("chain", ["adjacent", "uniform"])
def test_carried_probabilities_are_the_chains_transition_applied(chain):
    # brute force: expm(G t)^T probs (clipped at 0 and renormalised as the kernel does), for one and many
    # modes; the kernel carries V^T probs, computed once, through e^{Lambda t}
    rng = np.random.default_rng(11)
    for k in (1, 2, 4):
        imm = make_imm("imm", (1.0, 10.0, 100.0, 1000.0)[:k], tti=TTI, switch_rate=2.0, chain=chain)
        g = mode_generator(k, 2.0, chain) if k > 1 else np.zeros((1, 1))
        for t in (0.0, 1e-3, 0.05, 0.7, 30.0):
            probs = rng.dirichlet(np.ones(k))
            got = carried_probabilities(imm._evals, imm._evecs, probs, t)
            want = np.maximum(linalg.expm(g * t).T @ probs, 0.0)
            np.testing.assert_allclose(got, want / want.sum(), rtol=0, atol=1e-12)
            assert got.sum() == pytest.approx(1.0, abs=1e-15)


# -- filter consistency on planted tracks ------------------------------------------------------------
def _nees_runs(filter_q: float, truth_q: float, r_scale: float, *, runs: int, steps: int, every: int, seed: int):
    """Average NEES (4 dof) of a single-model CV filter over ``runs`` planted tracks, at each of ``steps`` updates.

    The truth starts from the filter's prior and moves by a CV model of PSD truth_q (0: a straight
    line at constant velocity); the measurement is its position every ``every`` TTIs plus Gaussian
    noise of covariance R (rotated, anisotropic); the filter is told R * r_scale.
    """
    rng = np.random.default_rng(seed)
    imm = make_imm("cv", (filter_q,), tti=TTI, switch_rate=0.0)
    dt = every * TTI
    f_true, q_true = discretise(ConstantVelocity(truth_q), dt)
    rot = np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]])
    r_cov = rot @ np.diag([0.05**2, 0.02**2]) @ rot.T
    l_r = np.linalg.cholesky(r_cov)
    p0, v0 = np.array([2.0, 20.0]), np.array([7.0, -5.0])
    pos_var, vel_var = 0.04**2, 1.5**2
    nees = np.zeros(steps)
    for _ in range(runs):
        x = np.concatenate([p0 + rng.normal(0, math.sqrt(pos_var), 2), v0 + rng.normal(0, math.sqrt(vel_var), 2)])
        fs = imm.start(0, p0, v0, position_var=pos_var, velocity_var=vel_var)
        for k in range(steps):
            x = f_true @ x + (np.linalg.cholesky(q_true + 1e-300 * np.eye(4)) @ rng.standard_normal(4) if truth_q else 0)
            fs = imm.predict(fs, fs.tti + every)
            z = x[:2] + l_r @ rng.standard_normal(2)
            fs, _ = imm.update(fs, z, r_cov * r_scale)
            e = x - fs.mean
            nees[k] += e @ np.linalg.solve(fs.cov, e)
    return nees / runs


def _band(runs: int, dof: int, alpha: float) -> tuple[float, float]:
    return stats.chi2.ppf(alpha / 2, dof * runs) / runs, stats.chi2.ppf(1 - alpha / 2, dof * runs) / runs


def test_the_cv_filter_is_consistent_on_planted_straight_tracks():
    # the mean NEES over 300 straight tracks lies in its chi-square band at every one of 12 updates
    # (two-sided, family-wise 1 % by Bonferroni); measured 3.86-4.07 against the expectation 4, band 3.48-4.57
    runs, steps = 300, 12
    lo, hi = _band(runs, 4, 0.01 / steps)
    nees = _nees_runs(0.0, 0.0, 1.0, runs=runs, steps=steps, every=40, seed=11)
    assert np.all((nees > lo) & (nees < hi)), (nees, lo, hi)
    # the test can fail: a filter told a quarter of the measurement noise is overconfident
    bad = _nees_runs(0.0, 0.0, 0.25, runs=runs, steps=steps, every=40, seed=11)
    assert np.mean(bad > hi) > 0.5, bad


def test_the_cv_filter_is_consistent_on_planted_white_acceleration_tracks():
    runs, steps = 300, 12
    lo, hi = _band(runs, 4, 0.01 / steps)
    nees = _nees_runs(270.0, 270.0, 1.0, runs=runs, steps=steps, every=40, seed=12)
    assert np.all((nees > lo) & (nees < hi)), (nees, lo, hi)
    # a filter that assumes ten times less process noise than the truth's is overconfident
    bad = _nees_runs(27.0, 270.0, 1.0, runs=runs, steps=steps, every=40, seed=12)
    assert np.mean(bad > hi) > 0.5, bad


def test_the_imm_is_never_overconfident_on_planted_straight_tracks():
    # on a straight line its agitated modes keep some probability: NEES below the band's upper edge
    # (not inside the band: the agitated modes' spread is a cushion; measured 1.6-2.1 against the expectation 4)
    runs, steps, every = 200, 12, 40
    rng = np.random.default_rng(13)
    imm = make_imm("imm", calibration.Q_LEVELS, tti=TTI, switch_rate=calibration.SWITCH_RATE)
    r_cov = np.diag([0.03**2, 0.03**2])
    nees = np.zeros(steps)
    for _ in range(runs):
        v = rng.normal(0, 10.0, 2)
        p = np.array([0.0, 25.0])
        fs = imm.start(0, p, v + rng.normal(0, 1.0, 2), position_var=1e-8, velocity_var=1.0)
        for k in range(steps):
            fs = imm.predict(fs, fs.tti + every)
            p = p + v * every * TTI
            fs, _ = imm.update(fs, p + rng.normal(0, 0.03, 2), r_cov)
            e = np.concatenate([p, v]) - fs.mean
            nees[k] += e @ np.linalg.solve(fs.cov, e) / runs
    _, hi = _band(runs, 4, 0.01 / steps)
    assert np.all(nees < hi), nees


@pytest.mark.parametrize("level", [0, 2])
def test_the_imm_picks_the_planted_manoeuvre_level(level):
    # planted answer: tracks moving by the CV model at one of the calibrated levels; over the second
    # half of each track the IMM's most probable mode is that level (in most updates)
    q_levels = calibration.Q_LEVELS
    rng = np.random.default_rng(20 + level)
    imm = make_imm("imm", q_levels, tti=TTI, switch_rate=calibration.SWITCH_RATE)
    every = 100
    f_true, q_true = discretise(ConstantVelocity(q_levels[level]), every * TTI)
    l_q = np.linalg.cholesky(q_true)
    votes = np.zeros(len(q_levels))
    for _ in range(40):
        x = np.array([0.0, 20.0, 5.0, 3.0])
        fs = imm.start(0, x[:2], x[2:], position_var=1e-8, velocity_var=1e-4)
        for k in range(40):
            x = f_true @ x + l_q @ rng.standard_normal(4)
            fs = imm.predict(fs, fs.tti + every)
            fs, _ = imm.update(fs, x[:2] + rng.normal(0, 0.01, 2), np.eye(2) * 1e-4)
            if k >= 20:
                votes[int(np.argmax(fs.probs))] += 1
    assert np.argmax(votes) == level and votes[level] > 0.6 * votes.sum(), votes


# -- the scheme's rules ------------------------------------------------------------------------------
def _policy(**params) -> PredictivePolicy:
    return PredictivePolicy(DMA0, kappa=0.5, delta=0.99, tti=TTI, params=PredictiveParams(**params))


def _started(policy, r=15.0, phi=1.2, v=(6.0, -4.0)):
    x0, y0 = r * math.cos(phi), r * math.sin(phi)
    x1, y1 = x0 + v[0] * TTI, y0 + v[1] * TTI
    return policy.start(Fix(r, phi, 0), Fix(math.hypot(x1, y1), math.atan2(y1, x1), 1))


def test_whitened_sigma_is_one_on_the_coherence_region():
    # limits: a covariance whose one standard deviation is the kappa-coherence region's radial (or
    # tangential) semi-axis has whitened sigma 1; an isotropic one the larger of the two ratios
    policy = _policy()
    from nfsim.physics.closed_forms import depth_closed_form, width_closed_form

    for r, phi in ((5.0, 1.0), (30.0, 1.9)):
        a_r = float(depth_closed_form(np.array([r]), policy.r_lim)[0][0])
        a_t = 2 * r * math.sin(0.5 * float(width_closed_form(np.array([phi]), policy.step)[0]))
        u, t = np.array([math.cos(phi), math.sin(phi)]), np.array([-math.sin(phi), math.cos(phi)])
        x, y = r * u
        for cov in (a_r**2 * np.outer(u, u), a_t**2 * np.outer(t, t)):
            assert whitened_sigma(np.array([x]), np.array([y]), cov[None], policy.r_lim, policy.step)[0] == pytest.approx(1.0)
        iso = whitened_sigma(np.array([x]), np.array([y]), 0.01 * np.eye(2)[None], policy.r_lim, policy.step)[0]
        assert iso == pytest.approx(0.1 / min(a_r, a_t))


def test_the_due_tti_is_the_first_at_which_k_sigma_reaches_the_region():
    # brute force: predict the filter TTI by TTI (per-mode Kalman prediction, the mixture's moments),
    # whiten, and find the first TTI at which k sigma >= 1; the scheme's fused search agrees
    policy = _policy()
    rng = np.random.default_rng(5)
    for _ in range(6):
        fs = _started(policy, r=float(rng.uniform(5, 45)), phi=float(rng.uniform(0.8, 2.3)),
                      v=tuple(rng.normal(0, 8, 2))).state.filter
        probs = rng.dirichlet(np.ones(len(fs.probs)))
        fs = dataclasses.replace(fs, probs=probs)
        due = policy._due(fs)
        ns = np.arange(1, min(policy._max_n, due + 3) + 1)
        sig = np.array([whitened_sigma(np.array([policy.filter.predict(fs, fs.tti + n).mean[0]]),
                                       np.array([policy.filter.predict(fs, fs.tti + n).mean[1]]),
                                       policy.filter.predict(fs, fs.tti + n).cov[None, :2, :2], policy.r_lim,
                                       policy.step)[0] for n in ns])
        over = np.flatnonzero(policy.params.k_sigma * sig >= 1.0)
        expected = max(1, int(ns[over[0]]) - 1) if over.size else policy._max_n
        assert due == expected


def test_the_linear_focus_is_numpys_expression_bit_for_bit():
    # the reference: the numpy expression of the schedule (hold, mid-hold time, clip in front of the array),
    # then the polar form by fmath's hypot and atan2: the compiled schedule must give the same floats
    from nfsim.physics.fmath import vatan2, vhypot

    rng = np.random.default_rng(21)
    for _ in range(200):
        start, every = int(rng.integers(0, 5000)), int(rng.integers(1, 60))
        beam = LinearFocus(start, float(rng.normal(0, 20)), float(rng.uniform(-1, 40)), float(rng.normal(0, 15)),
                           float(rng.normal(0, 15)), float(rng.choice([0.5e-3, 0.125e-3, 1e-3])), every)
        k = start + rng.integers(0, 20000, size=int(rng.integers(1, 300)))
        held = start + ((k - start) // every) * every
        t = (held - start + 0.5 * (every - 1)) * beam.tti
        x = beam.x0 + beam.vx * t
        y = np.maximum(beam.y0 + beam.vy * t, 1e-9)
        r, phi = beam.focus_at(k)
        np.testing.assert_array_equal(r, vhypot(x, y))
        np.testing.assert_array_equal(phi, vatan2(y, x))
    r, phi = beam.focus_at(int(k[0]))  # a scalar TTI gives scalars
    assert np.ndim(r) == 0 and np.ndim(phi) == 0 and r == beam.focus_at(k[:1])[0][0]


def test_a_linear_focus_takes_numpy_scalars_as_python_ones_and_names_a_bad_field():
    # the constructor's fast path (exact Python types) and its full checks must agree: numpy scalars are
    # converted to the same values, and a bad value is refused naming its field whichever path it meets
    from nfsim._validate import NfsimTypeError

    plain = LinearFocus(7, 1.5, 20.0, -3.0, 2.0, 0.5e-3, 3)
    converted = LinearFocus(np.int64(7), np.float64(1.5), np.float32(20.0), -3, np.float64(2.0), np.float64(0.5e-3),
                            np.int32(3))
    assert dataclasses.astuple(converted) == dataclasses.astuple(plain)
    assert all(type(v) is type(w) for v, w in zip(dataclasses.astuple(converted), dataclasses.astuple(plain)))
    np.testing.assert_array_equal(converted.focus_at(np.arange(7, 40)), plain.focus_at(np.arange(7, 40)))
    # a start before TTI 0 is a prediction from a track handed over by another BS: allowed, within 2^62
    assert LinearFocus(**(dataclasses.asdict(plain) | {"start": -40})).start == -40
    bad = {"start": 2**63, "x0": math.nan, "y0": math.inf, "vx": -math.inf, "vy": math.nan, "tti": 0.0, "every": 0}
    for field, value in bad.items():
        args = dataclasses.asdict(plain) | {field: value}
        with pytest.raises(NfsimValueError, match=f"'{field}'"):
            LinearFocus(**args)
    for field, value in (("start", 1.0), ("every", True), ("tti", "1e-3")):
        with pytest.raises((NfsimTypeError, NfsimValueError), match=f"'{field}'"):
            LinearFocus(**(dataclasses.asdict(plain) | {field: value}))


def test_measurement_covariance_is_the_decision_regions_uniform_error():
    # brute force: points uniform in the (r, phi) decision region of a grid point, their covariance in x, y
    rng = np.random.default_rng(8)
    for r0 in (5.0, 25.0, 45.0):
        r, phi = float(DMA0.r_from_r0(r0)), 1.3
        grid = nfsim.polar_grid(DMA0, r, phi, 0.5 * float(nfsim.coherence_distance(DMA0, r, phi, 0.5)), 0.99)
        k = grid.n_points // 2
        s, j = int(grid.level_index[k]), int(grid.azimuth_index[k])
        (r_lo, r_hi), (p_lo, p_hi) = grid.range_regions[s], grid.azimuth_regions[j]
        if not math.isfinite(r_hi):
            continue
        rc, pc = 0.5 * (r_lo + r_hi), 0.5 * (p_lo + p_hi)
        rs, ps = rng.uniform(r_lo, r_hi, 200_000), rng.uniform(p_lo, p_hi, 200_000)
        pts = np.column_stack([rs * np.cos(ps), rs * np.sin(ps)])
        brute = np.cov((pts - [rc * math.cos(pc), rc * math.sin(pc)]).T, bias=True)
        got = measurement_covariance(grid, rc, pc, 1.0)
        np.testing.assert_allclose(got, brute, rtol=0.03, atol=0.03 * np.abs(brute).max())
        np.testing.assert_allclose(measurement_covariance(grid, rc, pc, 0.2), 0.04 * got, rtol=1e-12)


def _touches_edge_reference(grid, r, phi):
    """The edge test written out in Python, element by element: the region's six far points against the
    circle, and the point's neighbours on the grid (its level's kept azimuths, the first and last level)."""
    s = min(int(np.searchsorted(grid.range_regions[:, 1], r)), grid.S_r - 1)
    j = min(int(np.searchsorted(grid.azimuth_regions[:, 1], phi)), grid.S_phi - 1)
    (r_lo, r_hi), (p_lo, p_hi) = grid.range_regions[s], grid.azimuth_regions[j]
    r_hi = r_hi if math.isfinite(r_hi) else 2 * r - r_lo
    rc, pc = grid.centre
    far = max(math.hypot(rr * math.cos(pp) - rc * math.cos(pc), rr * math.sin(pp) - rc * math.sin(pc))
              for rr in (r_lo, r_hi) for pp in (p_lo, p_hi, phi))
    kept = grid.azimuth_index[grid.level_index == s]
    edge = s in (0, grid.S_r - 1) or kept.size == 0 or j <= kept.min() or j >= kept.max()
    return far > grid.radius and grid.n_points > 1 and edge


def test_the_compiled_edge_test_matches_its_reference_inside_on_and_beyond_the_circle():
    rng = np.random.default_rng(26)
    seen = {True: 0, False: 0}
    for r0 in (3.0, 5.0, 25.0, 45.0):
        r, phi = float(DMA0.r_from_r0(r0)), float(rng.uniform(0.6, 2.5))
        grid = nfsim.polar_grid(DMA0, r, phi, 0.5 * float(nfsim.coherence_distance(DMA0, r, phi, 0.5)), 0.99)
        # estimates at every kept point, and random positions in and around the circle
        rs = np.concatenate([grid.points[:, 0], r + grid.radius * rng.uniform(-1.5, 1.5, 300)])
        ps = np.concatenate([grid.points[:, 1], phi + grid.radius / r * rng.uniform(-1.5, 1.5, 300)])
        for rr, pp in zip(rs, ps):
            want = _touches_edge_reference(grid, float(rr), float(pp))
            assert PredictivePolicy._touches_edge(grid, float(rr), float(pp)) == want, (r0, rr, pp)
            seen[bool(want)] += 1
    assert min(seen.values()) > 50  # both outcomes exercised


def test_the_beam_follows_a_planted_straight_track_exactly_given_the_true_state():
    # the two exact initial positions of a straight track give the filter its true position and
    # velocity: refocused every TTI, the beam sits on the UE until the first sweep, so every gain
    # equals the genie's (the beam on the true position); and the schedule's foci are the track's
    cfg = nfsim.LinkConfig(scheme="predictive", r0=15.0, trajectory="straight", speed=10.0, heading=0.4,
                           track_duration=0.3, scheme_options={"predictive": {"refocus_every": 1}})
    run = nfsim.simulate(cfg, seed=3)
    genie = nfsim.simulate(dataclasses.replace(cfg, scheme="genie"), seed=3)
    first = int(run.slot_columns["tti"][2])  # the first sweep (slots 0, 1: the initial positions)
    assert first > 20
    g, g_true = run.tti_columns["gain"][1:first], genie.tti_columns["gain"][1:first]
    np.testing.assert_allclose(g, g_true, rtol=1e-9, atol=0)
    policy = _policy(refocus_every=1)
    traj = nfsim.straight_trajectory(DMA0, 15.0, speed=10.0, duration=0.3, heading=0.4)
    r, phi = traj.polar(np.arange(400) * TTI)
    beam = policy.start(Fix(float(r[0]), float(phi[0]), 0), Fix(float(r[1]), float(phi[1]), 1)).beam
    fr, fp = beam.focus_at(np.arange(1, 400))
    np.testing.assert_allclose(fr, r[1:], rtol=1e-9)
    np.testing.assert_allclose(fp, phi[1:], rtol=0, atol=1e-9)


def _sweep_at(plan, ue, seed: int):
    grid = nfsim.GridPlan.dynamic(DMA0, plan.delta)(plan.r_hat, plan.phi_hat, plan.radius)
    rng = np.random.default_rng(seed)
    h = nfsim.BurstChannel(DMA0)(*ue, (plan.r_hat, plan.phi_hat), rng=rng, los_amplitude=None)
    r, phi, _ = nfsim.SweepPlan(DMA0)(grid, h, rng=rng, refine=plan.refine)
    return grid, r, phi


def test_a_ue_outside_the_search_region_is_a_miss_and_widens_the_search_at_once():
    policy = _policy()
    decision = _started(policy, r=20.0, phi=1.4, v=(5.0, 0.0))
    now = decision.interval_ttis + 1
    plan = policy.plan(decision.state, now, "scheduled")
    xc, yc = plan.r_hat * math.cos(plan.phi_hat), plan.r_hat * math.sin(plan.phi_hat)
    # planted outside the circle, tangentially: 1.6 radii from its centre
    tx, ty = -math.sin(plan.phi_hat), math.cos(plan.phi_hat)
    x, y = xc + 1.6 * plan.radius * tx, yc + 1.6 * plan.radius * ty
    ue = (math.hypot(x, y), math.atan2(y, x))
    grid, r, phi = _sweep_at(plan, ue, 1)
    missed = policy.update(decision.state, Estimate(r, phi, now, "scheduled", grid), now + 1)
    assert missed.interval_ttis == 1 and missed.report["miss"] == 1.0 and missed.state.misses == 1
    assert missed.state.filter is decision.state.filter  # no update from a miss
    wider = policy.plan(missed.state, now + 1, "scheduled")
    assert wider.radius == pytest.approx(policy.params.outage_growth * plan.radius, rel=0.02)
    grid2, r2, phi2 = _sweep_at(wider, ue, 2)
    found = policy.update(missed.state, Estimate(r2, phi2, now + 1, "scheduled", grid2), now + 2)
    assert found.report["miss"] == 0.0 and found.state.streak == 0
    m = found.state.filter.mean
    assert math.hypot(m[0] - x, m[1] - y) < 0.3 * plan.radius  # the filter moved onto the UE


def test_a_ue_inside_the_search_region_is_no_miss():
    policy = _policy()
    rng = np.random.default_rng(4)
    misses = 0
    for i in range(20):
        decision = _started(policy, r=float(rng.uniform(5, 45)), phi=float(rng.uniform(0.9, 2.2)), v=(4.0, 2.0))
        now = decision.interval_ttis + 1
        plan = policy.plan(decision.state, now, "scheduled")
        rho, ang = 0.5 * plan.radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        x = plan.r_hat * math.cos(plan.phi_hat) + rho * math.cos(ang)
        y = plan.r_hat * math.sin(plan.phi_hat) + rho * math.sin(ang)
        grid, r, phi = _sweep_at(plan, (math.hypot(x, y), math.atan2(y, x)), 10 + i)
        misses += policy.update(decision.state, Estimate(r, phi, now, "scheduled", grid), now + 1).report["miss"]
    assert misses == 0


def test_each_refocus_is_one_reconfiguration_in_the_overhead():
    cfg = nfsim.LinkConfig(scheme="predictive", r0=5.0, duration=0.2)
    run = nfsim.simulate(cfg, seed=9)
    n_refocus = int(run.tti_columns["refocus"].sum())
    assert n_refocus > 10
    air = run.slot_columns["air_time_s"].sum() + n_refocus * cfg.reconfiguration_time
    assert run.summary["pilot_overhead"] == pytest.approx(air / run.summary["duration_s"], rel=1e-9)


# -- calibration -------------------------------------------------------------------------------------
def test_the_calibration_is_reproduced_from_its_seed():
    from nfsim.study.calibration import calibrate

    got = calibrate()
    assert got["seed"] == calibration.CALIBRATION_SEED
    assert got["q_levels"] == calibration.Q_LEVELS
    assert got["measurement_scale"] == calibration.MEASUREMENT_SCALE
    assert calibrate(tracks=5, sweeps=5) == calibrate(tracks=5, sweeps=5)


def test_the_track_psd_of_a_planted_white_acceleration_track():
    # planted answer: a polyline whose velocity steps are white with PSD q per axis has track_psd ~ q
    rng = np.random.default_rng(30)
    q, dt, n = 50.0, 1e-3, 20_000
    v = np.cumsum(rng.normal(0, math.sqrt(q * dt), (n, 2)), axis=0)
    p = np.vstack([[0, 0], np.cumsum(v * dt, axis=0)])
    t = np.arange(n + 1) * dt
    assert calibration.track_psd(t, p[:, 0], p[:, 1]) == pytest.approx(q, rel=0.03)
    assert np.mean(calibration.local_psds(t, p[:, 0], p[:, 1])) == pytest.approx(q, rel=0.03)


# -- bad parameters: one line ------------------------------------------------------------------------
@pytest.mark.parametrize("params, needle", [
    (dict(k_sigma=0.0), "'k_sigma' must be > 0 (got 0.0)"),
    (dict(k_sigma=-2), "'k_sigma' must be > 0 (got -2"),
    (dict(q_levels=(1.0, -3.0)), "'q_levels' must be > 0 (got -3.0)"),
    (dict(q_levels=()), "'q_levels' must hold at least one level"),
    (dict(motion_model="kalman"), "'motion_model' must be one of"),
    (dict(mode_chain="ring"), "'mode_chain' must be 'adjacent' or 'uniform' (got 'ring')"),
    (dict(switch_rate=-1.0), "'switch_rate' must be >= 0"),
    (dict(refocus_every=-1), "'refocus_every' must be"),
    (dict(measurement_scale=float("nan")), "'measurement_scale'"),
])
def test_bad_parameters_are_refused_in_one_line(params, needle):
    with pytest.raises(NfsimValueError) as err:
        PredictiveParams(**params)
    text = str(err.value)
    assert needle in text and "\n" not in text


def test_bad_parameters_on_the_command_line_are_one_line(capsys):
    for option, needle in (("k_sigma=0", "'k_sigma' must be > 0"), ("q_levels=[1, -5]", "'q_levels' must be > 0"),
                           ('motion_model="kalman"', "'motion_model' must be one of")):
        assert main(["simulate", "--scheme", "predictive", "--option", option, "--duration", "0.01"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err


def test_the_scheme_runs_from_the_command_line(capsys):
    assert main(["simulate", "--scheme", "predictive", "--r0", "10", "--duration", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "predictive" in out and "n_estimations" in out


def test_a_prediction_into_the_array_searches_around_the_last_fix():
    # a filter starved of sweeps (a saturated cell) predicts a UE moving at 20 m/s towards the array to pass
    # the array after 0.3 s: the plan and the beam hold the last fix instead of a grid of ~1e5 levels
    policy = _policy(motion_model="cv")
    tti = policy.tti
    decision = policy.start(Fix(5.0, math.pi / 2, 0), Fix(5.0 - 20 * 2 * tti, math.pi / 2, 2))
    state = decision.state
    far = 2 + int(0.3 / tti)
    plan = policy.plan(state, far, "scheduled")
    x, y = (float(v) for v in state.filter.mean[:2])
    assert plan.r_hat == pytest.approx(math.hypot(x, y)) and plan.phi_hat == pytest.approx(math.atan2(y, x))
    beam = policy._beam(state.filter, far)
    assert math.hypot(beam.x0, beam.y0) == pytest.approx(math.hypot(x, y)) and beam.vx == beam.vy == 0.0
    near = policy.plan(state, 2 + int(0.05 / tti), "scheduled")  # 1 m closer: still the prediction
    assert near.r_hat == pytest.approx(5.0 - 20 * (2 + int(0.05 / tti)) * tti, abs=0.05)


def test_a_starved_filter_behind_the_array_still_plans_a_search_in_front_of_it():
    # a filter whose mean drifted behind the array (a UE starved of sweeps in a saturated cell) predicts into
    # the array: the plan searches around its last mean, kept in front (it was refused as phi < 0)
    from nfsim.algorithms.tracking.predictive import PredictiveState
    policy = PredictivePolicy(DMA0, kappa=0.5, delta=0.99, tti=TTI)
    fs = policy.filter.start(100, np.array([-0.5, -0.5]), np.array([40.0, 40.0]), position_var=1e-4,
                             velocity_var=1.0)
    state = PredictiveState(fs)
    x, y = policy.filter.predict(fs, 110).mean[:2]
    assert y < 0 and math.hypot(x, max(y, 1e-6)) < 1.0  # the prediction lands inside the array's floor: the fallback
    plan = policy.plan(state, 110, "scheduled")
    assert 0.0 < plan.phi_hat < math.pi and plan.r_hat > 0 and np.isfinite(plan.radius)



@pytest.mark.parametrize("model, r0", [("imm", 5.0), ("imm", 30.0), ("cv", 8.0)])
def test_the_one_call_plan_and_update_are_the_step_by_step_ones_bit_for_bit(monkeypatch, model, r0):
    # plan and update of constant-velocity modes run as one compiled call each; the Python steps they replace
    # (still the path of Singer models and of values refused by name) must give every bit of a run alike
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("nfsim_fingerprint",
                                                  Path(__file__).resolve().parents[1] / "tools" / "fingerprint.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    calls = {"plan": 0, "update": 0}
    for name in calls:
        def counted(self, *a, _one_call=getattr(PredictivePolicy, name), _name=name):
            calls[_name] += 1
            return _one_call(self, *a)

        monkeypatch.setattr(PredictivePolicy, name, counted)
    config = nfsim.LinkConfig(scheme="predictive", r0=r0, duration=0.6,
                              scheme_options={"predictive": {"motion_model": model}})
    one_call = [tool.fingerprint(nfsim.simulate(config, seed=s, keep_grids=False)) for s in range(3)]
    assert calls["plan"] >= 10 and calls["update"] >= 10
    monkeypatch.setattr(PredictivePolicy, "plan", lambda self, state, now, trigger: self._plan_steps(
        state, now, state.streak + 1 if trigger == "outage" else state.streak))
    monkeypatch.setattr(PredictivePolicy, "update", PredictivePolicy._update_steps)
    steps = [tool.fingerprint(nfsim.simulate(config, seed=s, keep_grids=False)) for s in range(3)]
    assert one_call == steps
