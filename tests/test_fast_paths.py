"""The simulator's per-slot fast paths against the public, validated reference paths and the Python oracles.

Each estimation slot (nfsim.sim) calls public plans: ``GridPlan`` (Algorithm 1, compiled stepping
and selection), ``BurstChannel`` (the fused burst), ``SweepPlan`` (the fused sweep kernels) and the
tracker's ``CoherencePlan``; the closed forms are one compiled kernel each
(nfsim.physics.closed_forms). They must give the same numbers as the public functions and the
slow Python oracles (tests/oracles.py): bit for bit where the arithmetic is the same (grid,
tracker, closed forms), and to rounding where only a summation order differs (the sweep's sums
over elements and strips) or a loop is fused with fastmath (the burst channel, ~1e-11).
"""

import math
import re

import numpy as np
import pytest

import nfsim
import oracles
from nfsim.algorithms.codebook import SweepCodebook, digital_combiner
from nfsim.algorithms.grid import azimuths as azimuth_mod
from nfsim.algorithms.grid.levels import dynamic_levels
from nfsim.algorithms.tracking import AdaptivePolicy, Estimate, Fix, predict_velocity, velocity_weights
from nfsim.physics import closed_forms
from nfsim import NfsimValueError

DMA0 = nfsim.DMA()


def _circles(rng, n):
    for _ in range(n):
        r_hat = float(rng.uniform(2.0, 80.0))
        phi_hat = float(rng.uniform(0.02, np.pi - 0.02))
        radius = float(rng.uniform(0.0, 0.45) * r_hat) if rng.uniform() < 0.9 else float(rng.uniform(1.0, 1.5) * r_hat)
        yield r_hat, phi_hat, radius


# -- the closed forms: one compiled kernel each, bit for bit the numpy expressions -----------------------------
def test_closed_form_kernels_equal_the_numpy_expressions():
    rng = np.random.default_rng(10)
    r = np.concatenate([rng.uniform(0.01, 5000.0, 20000), [1.0, 2707.0, 1e-300, 1e300]])
    for r_lim in (5.0, 138.7, 2707.3, float(nfsim.focus_limit_range(DMA0, 0.99))):
        got, want = closed_forms.depth_closed_form(r, r_lim), oracles.depth_numpy(r, r_lim)
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)
        reg = closed_forms.range_regions(r, r_lim)
        np.testing.assert_array_equal(reg, np.stack([r - want[0], r + want[1]], axis=1))
    phi = np.concatenate([rng.uniform(0.0, np.pi, 20000), [0.0, np.pi, 1e-310, np.pi / 2]])
    for step in (1e-4, 0.0123, 0.5, 2.0):
        np.testing.assert_array_equal(closed_forms.width_closed_form(phi, step), oracles.width_numpy(phi, step))
    # broadcasting against an array of fractions, as the public functions do
    kappa = np.array([[0.3], [0.5], [0.9]])
    got = nfsim.depth_limits(DMA0, r[:50], kappa)
    want = oracles.depth_numpy(r[:50], nfsim.focus_limit_range(DMA0, kappa))
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


def test_coherence_plan_equals_coherence_distance_and_the_old_tracker():
    rng = np.random.default_rng(16)
    for angular in ("closed", "exact"):
        for kappa in (0.3, 0.5, 0.9):
            plan = nfsim.CoherencePlan(DMA0, kappa, angular=angular)
            r_lim, step = float(nfsim.focus_limit_range(DMA0, kappa)), float(nfsim.cos_step(DMA0, kappa))
            for _ in range(300):
                r, phi = float(rng.uniform(1.0, 300.0)), float(rng.uniform(0.0, np.pi))
                c = plan.distance(r, phi)
                assert c == float(nfsim.coherence_distance(DMA0, r, phi, kappa, angular=angular))
                assert c == oracles.coherence_python(r, phi, r_lim, step, angular)


# -- Algorithm 1 ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["closed", "exact", "uniform"])
@pytest.mark.parametrize("spacing", ["contiguous", "published"])
def test_compiled_azimuth_stepping_equals_the_python_loop(kind, spacing):
    rng = np.random.default_rng(11)
    for _ in range(60):
        step = float(10 ** rng.uniform(-3.5, -0.3))
        axis = azimuth_mod.AzimuthAxis(kind, step)
        ref = oracles.AxisReference(kind, step)
        assert (axis.lo_valid, axis.hi_valid) == (ref.lo_valid, ref.hi_valid)
        lo = float(rng.uniform(0.0, np.pi))
        hi = float(rng.uniform(lo, np.pi))
        want = oracles.azimuth_samples_python(ref, lo, hi, spacing, 10**6)
        np.testing.assert_array_equal(azimuth_mod.azimuth_samples(axis, lo, hi, spacing, 10**6), want)


def _reference_grid(g):
    """The same grid through the validating constructor, kept sets by testing every (level, azimuth) pair."""
    return nfsim.PolarGrid(g.ranges, g.range_regions, g.azimuths, g.azimuth_regions, oracles.kept_sets(g), g.centre,
                           g.radius, g.delta, g.options)


@pytest.mark.parametrize("angular", ["closed", "exact"])
@pytest.mark.parametrize("rule", ["covering", "published"])
def test_grid_plan_equals_the_validated_construction(angular, rule):
    rng = np.random.default_rng(12)
    for r_hat, phi_hat, radius in _circles(rng, 40):
        delta = float(rng.choice([0.8, 0.9, 0.99]))
        g = nfsim.GridPlan.dynamic(DMA0, delta, angular=angular, rule=rule)(r_hat, phi_hat, radius)
        pub = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta, angular=angular, rule=rule)
        ref = _reference_grid(g)
        for name in ("ranges", "range_regions", "azimuths", "azimuth_regions", "points", "level_index",
                     "azimuth_index", "level_sizes"):
            np.testing.assert_array_equal(getattr(g, name), getattr(ref, name), err_msg=name)
            np.testing.assert_array_equal(getattr(pub, name), getattr(ref, name), err_msg=name)
        for a, b in zip(g.level_azimuth_index, ref.level_azimuth_index, strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(g.level_azimuths, ref.level_azimuths, strict=True):
            np.testing.assert_array_equal(a, b)
        assert g.options == pub.options
        # the regions are the public closed forms, bit for bit
        minus, plus = nfsim.depth_limits(DMA0, g.ranges, delta)
        np.testing.assert_array_equal(g.range_regions, np.stack([g.ranges - minus, g.ranges + plus], axis=1))
        if angular == "closed":
            width = nfsim.angular_width(DMA0, g.azimuths, delta)
            want = np.stack([g.azimuths - width, g.azimuths + width], axis=1)
            want[want <= 1e-12] = 0.0
            want[want >= np.pi - 1e-12] = np.pi
            np.testing.assert_array_equal(g.azimuth_regions, want)


def test_uniform_grid_plan_equals_the_validated_construction():
    rng = np.random.default_rng(13)
    for r_hat, phi_hat, radius in _circles(rng, 30):
        dr, dphi = float(rng.uniform(0.02, 0.5)), float(rng.uniform(0.002, 0.05))
        g = nfsim.GridPlan.uniform(DMA0, dr, dphi, delta=0.99)(r_hat, phi_hat, radius)
        ref = _reference_grid(g)
        for name in ("ranges", "range_regions", "azimuths", "azimuth_regions", "points", "level_index"):
            np.testing.assert_array_equal(getattr(g, name), getattr(ref, name), err_msg=name)
        pub = nfsim.uniform_grid(DMA0, r_hat, phi_hat, radius, dr, dphi, delta=0.99)
        np.testing.assert_array_equal(g.points, pub.points)


def test_grid_plan_checks_its_circle_and_builds_frozen_grids_with_lazy_level_tuples():
    plan = nfsim.GridPlan.dynamic(DMA0, 0.99)
    g = plan(20.0, 1.0, 3.0)
    assert "level_azimuth_index" not in vars(g)
    assert len(g.level_azimuth_index) == g.S_r == len(g.level_azimuths)
    assert g.level_azimuth_index is g.level_azimuth_index  # built once
    for arr in (g.points, g.ranges, g.level_index, *g.level_azimuth_index, *g.level_azimuths):
        with pytest.raises(ValueError):
            arr[...] = 0
    with pytest.raises(AttributeError):
        g.delta = 0.5
    with pytest.raises(AttributeError):
        g.no_such_field
    for args, message in (((0.0, 1.0, 1.0), "'r_hat' must be > 0"), ((5.0, 4.0, 1.0), "'phi_hat' must be"),
                          ((5.0, 1.0, -1.0), "'radius' must be >= 0"), ((5.0, np.nan, 1.0), "'phi_hat' must be a number")):
        with pytest.raises(ValueError, match=message):
            plan(*args)
    with pytest.raises(ValueError, match="'delta' must be in the open interval"):
        nfsim.GridPlan.dynamic(DMA0, 1.5)


def test_compiled_radial_levels_equal_the_numpy_expression():
    # steps 9-13 in closed form: levels 1 / (u1 - 2 j / r_lim), the last moved to 1 / uf if u <= 0
    rng = np.random.default_rng(18)
    for _ in range(3000):
        r_lim = float(rng.uniform(5.0, 500.0))
        r_start = float(rng.uniform(1.0, 100.0))
        r_stop = r_start + float(rng.uniform(0.0, 3.0 * r_start))
        got = dynamic_levels(r_lim, r_start, r_stop, 10**6)
        u1, uf = 1.0 / r_start, 1.0 / r_stop
        more = max(math.floor(((u1 - uf) * r_lim + 1.0) / 2.0), 0) if u1 - 1.0 / r_lim >= uf else 0
        u = u1 - 2.0 * np.arange(more + 1) / r_lim
        if u[-1] <= 0.0:
            u[-1] = uf
        np.testing.assert_array_equal(got, 1.0 / u)


# -- the burst and the sweep -----------------------------------------------------------------------------------
def test_burst_channel_equals_channel():
    # the fused burst (both positions in one compiled pass, with fastmath) is channel() to the
    # phasor polynomial's accuracy (~1e-11), with the same draw
    rng = np.random.default_rng(14)
    burst = nfsim.BurstChannel(DMA0)
    worst = 0.0
    for _ in range(100):
        r, phi = float(rng.uniform(1.5, 80.0)), float(rng.uniform(0.01, np.pi - 0.01))
        scat = (float(rng.uniform(1.5, 80.0)), float(rng.uniform(0.01, np.pi - 0.01)))
        seed = int(rng.integers(2**32))
        want = nfsim.channel(DMA0, r, phi, [scat], rng=np.random.default_rng(seed))
        got_rng = np.random.default_rng(seed)
        got = burst(r, phi, scat, rng=got_rng)
        worst = max(worst, np.max(np.abs(got - want)) / np.max(np.abs(want)))
        ref_rng = np.random.default_rng(seed)
        nfsim.scatterer_channel(DMA0, r, phi, *scat, rng=ref_rng)
        assert got_rng.uniform() == ref_rng.uniform()  # one draw, as scatterer_channel
        blocked = 0.1 * nfsim.los_channel(DMA0, r, phi) + nfsim.scatterer_channel(
            DMA0, r, phi, *scat, rng=np.random.default_rng(seed))
        got = burst(r, phi, scat, rng=np.random.default_rng(seed), los_amplitude=0.1)
        worst = max(worst, np.max(np.abs(got - blocked)) / np.max(np.abs(blocked)))
    assert worst < 1e-10
    with pytest.raises(ValueError, match="scatterer_r"):
        burst(10.0, 1.0, (10.0, 1.0), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="'r' and 'scatterer' must be finite"):
        burst(-1.0, 1.0, (10.0, 1.0), rng=np.random.default_rng(0))


def test_fused_sweep_matches_the_stored_combiners_and_the_sweep_plan_is_sweep():
    rng = np.random.default_rng(15)
    plan = nfsim.SweepPlan(DMA0, pilots=200)
    for r_hat, phi_hat, radius in _circles(rng, 12):
        radius = min(radius, 0.3 * r_hat)
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, 0.99)
        if g.S_r > 200:
            continue
        h = nfsim.channel(DMA0, r_hat * 1.001, phi_hat, [(r_hat * 0.99, phi_hat * 1.01)], rng=rng)
        fused = SweepCodebook(DMA0, g)
        stored = SweepCodebook(DMA0, g)
        y1 = fused.noiseless(h)  # one channel: the fused kernel
        y2 = stored.noiseless(h[None, :])[0]  # a batch: the stored Qbar (einsum)
        np.testing.assert_allclose(y1, y2, rtol=0, atol=1e-11 * np.max(np.abs(y2)))
        s1, s2 = fused.scan(y2), stored.scan(y2[None])[0]
        # rounding is relative to the sum's terms, not to a score that nearly cancels: bound it by the largest score
        np.testing.assert_allclose(s1, s2, rtol=1e-12, atol=1e-12 * np.max(s2))
        # the scan's digital combiner is digital_combiner's: two strips expose the phase between them
        two = np.zeros_like(y2)
        two[:, 3], two[:, 5] = 1.0, 1j
        v = digital_combiner(DMA0, g.points[:, 0], g.points[:, 1], phi_centre=g.centre[1])
        np.testing.assert_allclose(fused.scan(two), np.abs(np.conj(v[:, 3]) + 1j * np.conj(v[:, 5])) ** 2,
                                   rtol=1e-14, atol=1e-14)
        # the simulator's SweepPlan is sweep's estimate with the same draw
        seed = int(rng.integers(2**32))
        est = nfsim.sweep(DMA0, g, h, rng=np.random.default_rng(seed))
        assert plan(g, h, rng=np.random.default_rng(seed)) == (est.r, est.phi, est.pilots_used)
    g = nfsim.polar_grid(DMA0, 20.0, 1.0, 1.0, 0.99)
    with pytest.raises(ValueError, match="'pilots' must be >= the number of radial levels"):
        nfsim.SweepPlan(DMA0, pilots=1)(g, np.ones(DMA0.n_total, dtype=complex), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="'channel' must be a complex128 array"):
        plan(g, np.ones(5, dtype=complex), rng=np.random.default_rng(0))


# -- the tracker's step ---------------------------------------------------------------------------------------
def test_policy_fast_paths_equal_the_public_functions():
    # predict_velocity's recurrences are the closed-form weights' weighted mean, to rounding
    rng = np.random.default_rng(4)
    for gamma in (1.05, 2.0, 3.7):
        for n in (1, 2, 7, 255, 1200, 3000):
            speeds = rng.uniform(0.0, 30.0, n)
            np.testing.assert_allclose(predict_velocity(speeds, gamma, 1e-9), velocity_weights(n, gamma) @ speeds,
                                       rtol=1e-13)
    # a tracker over many slots predicts what predict_velocity gives for the whole history
    pol = AdaptivePolicy(DMA0)
    state = pol.start(Fix(10.0, 1.0, 0), Fix(10.001, 1.0, 1)).state
    for k in range(2, 400):
        est = Estimate(10.0 + 0.002 * k + 1e-4 * math.sin(k), 1.0 + 1e-4 * k, k, "scheduled")
        state = pol.update(state, est, k).state
        if k % 37 == 0:
            assert state.u_pred == predict_velocity(state.speeds, pol.params.gamma, pol.params.speed_threshold)
            assert state.c_kappa == float(nfsim.coherence_distance(DMA0, state.r_hat, state.phi_hat, 0.5))
    # a state the policy has not seen (no memo) gives the same decision as one it has
    est = Estimate(11.0, 1.05, 400, "scheduled")
    fresh = AdaptivePolicy(DMA0).update(state, est, 400)
    again = pol.update(state, est, 400)
    assert fresh == again


def test_beam_gain_fast_path_is_its_call_and_checks_its_input():
    rng = np.random.default_rng(17)
    for dma in (DMA0, nfsim.DMA(attenuation=2.0)):
        for _ in range(20):
            r_hat, phi_hat = float(rng.uniform(1.5, 60.0)), float(rng.uniform(0.0, np.pi))
            r, phi = rng.uniform(1.5, 60.0, 50), rng.uniform(0.0, np.pi, 50)
            beam = nfsim.BeamGain(dma, r_hat, phi_hat)
            np.testing.assert_array_equal(beam.gains(r, phi), beam(r, phi))
            trusted = nfsim.BeamGain.trusted(dma, r_hat, phi_hat)
            np.testing.assert_array_equal(trusted.gains(r, phi), beam.gains(r, phi))
            assert trusted.focus == beam.focus and trusted.backend == beam.backend == "numba"
    with pytest.raises(ValueError, match="must be 1-D float64 arrays"):
        nfsim.BeamGain(DMA0, 10.0, 1.0).gains([10.0], [1.0])


def test_trusted_burst_and_sweep_are_their_checked_calls():
    rng = np.random.default_rng(19)
    burst, plan = nfsim.BurstChannel(DMA0), nfsim.algorithms.SweepPlan(DMA0)
    grids = nfsim.GridPlan.dynamic(DMA0, 0.99)
    for _ in range(20):
        r, phi = float(rng.uniform(2.0, 50.0)), float(rng.uniform(0.2, 2.9))
        scat, amp = (r + float(rng.uniform(0.1, 1.0)), phi + float(rng.uniform(-0.05, 0.05))), float(rng.uniform(0, 1))
        seed = int(rng.integers(1 << 30))
        h = burst(r, phi, scat, rng=np.random.default_rng(seed), los_amplitude=amp)
        np.testing.assert_array_equal(burst.trusted(r, phi, *scat, np.random.default_rng(seed), amp), h)
        grid = grids(r, phi, 0.2 * r)
        for refine in (False, True):
            assert (plan.trusted(grid, h, np.random.default_rng(seed), refine)
                    == plan(grid, h, rng=np.random.default_rng(seed), refine=refine))
    with pytest.raises(NfsimValueError, match="away from the UE"):
        burst.trusted(10.0, 1.0, 10.0, 1.0, rng, 1.0)


def test_plain_decisions_and_foci_pass_the_quick_test_and_the_others_the_full_checks():
    from nfsim.algorithms.tracking import Decision, FixedFocus, NEVER
    beam = FixedFocus(5.0, 1.0)
    d = Decision(None, 3, beam, {"t_c_s": 0.1})
    assert d.interval_ttis == 3 and d.delay_ttis == 0
    # numpy numbers are still converted, bad values still refused by name
    d = Decision(None, np.int64(4), beam, {"t_c_s": np.float64(0.1)}, delay_ttis=np.int32(2))
    assert type(d.interval_ttis) is int and type(d.delay_ttis) is int and d.interval_ttis == 4
    for bad, match in (((None, 0, beam), "interval_ttis"), ((None, NEVER + 1, beam), "interval_ttis"),
                       ((None, 1, "beam"), "'beam'"), ((None, 1, beam, {"x": True}), "'report'"),
                       ((None, 1, beam, {1: 0.5}), "'report'"), ((None, 1.0, beam), "interval_ttis")):
        with pytest.raises((NfsimValueError, TypeError), match=match):
            Decision(*bad)
    f = FixedFocus(np.float64(5.0), 1)
    assert type(f.r) is float and type(f.phi) is float
    for r, phi in ((0.0, 1.0), (float("nan"), 1.0), (5.0, float("inf")), (-1.0, 0.0)):
        with pytest.raises(NfsimValueError):
            FixedFocus(r, phi)


def test_dma_identity_hash_and_equality():
    # the per-array caches key on DMA: equal fields <-> equal and same hash; a copy is found
    a, b = nfsim.DMA(), nfsim.DMA()
    assert a == b and hash(a) == hash(b) and {a: 1}[b] == 1
    assert a != nfsim.DMA(n_elements=100) and a != a.replace(height=2.0)
    assert (a == "DMA") is False


@pytest.mark.parametrize("mode", ["dynamic", "uniform"])
@pytest.mark.parametrize("rule", ["covering", "published"])
def test_grid_kernel_is_the_step_by_step_grid_bit_for_bit(mode, rule):
    """GridPlan's one compiled call (grid_kernel) against the step-by-step path it replaces, on every array it
    returns and the options: circles of every size (containing the origin too), at the sides, every extent and
    spacing with the band selection; the published rule (arc selection) keeps the step-by-step path."""
    rng = np.random.default_rng(15)
    circles = list(_circles(rng, 60)) + [(5.0, 0.0, 0.3), (5.0, np.pi, 0.3), (3.0, 1.0, 3.5), (2.0, 0.5, 0.0),
                                         (1e6, 1.2, 1e3), (1.5, 1e-9, 0.01)]
    for extent in ("circle", "published"):
        for spacing in ("contiguous", "published"):
            if mode == "dynamic":
                plan = nfsim.GridPlan.dynamic(DMA0, 0.95, rule=rule, extent=extent, spacing=spacing)
            else:
                plan = nfsim.GridPlan.uniform(DMA0, 0.05, 0.01, rule=rule, extent=extent, spacing=spacing)
            assert plan._fused == (rule == "covering")
            for r_hat, phi_hat, radius in circles:
                r_floor = min(plan.aperture, r_hat)
                g = plan.trusted(float(r_hat), float(phi_hat), float(radius))
                ref = plan._stepwise(float(r_hat), float(phi_hat), float(radius), r_floor)
                for name in ("ranges", "range_regions", "azimuths", "azimuth_regions", "points", "level_index",
                             "azimuth_index", "level_sizes"):
                    a, b = getattr(g, name), getattr(ref, name)
                    assert a.dtype == b.dtype and a.flags.writeable == b.flags.writeable, name
                    np.testing.assert_array_equal(a, b, err_msg=name)
                assert list(g.options.items()) == list(ref.options.items())
                assert g.centre == ref.centre and g.radius == ref.radius and g.delta == ref.delta


def test_grid_kernel_leaves_size_limits_to_the_step_by_step_messages():
    for plan, circle, rule in ((nfsim.GridPlan.dynamic(DMA0, 0.99, max_points=5), (20.0, 1.2, 5.0), "max_points = 5"),
                               (nfsim.GridPlan.uniform(DMA0, 0.001, 0.01, max_points=50), (20.0, 1.2, 5.0),
                                "'range_resolution' must give at most max_points = 50"),
                               (nfsim.GridPlan.uniform(DMA0, 1.0, 1e-4, max_points=50), (20.0, 1.2, 1.0),
                                "max_points = 50"),
                               # a level count beyond int64 (it once wrapped round in the compiled call: 1 level)
                               (nfsim.GridPlan.uniform(DMA0, 1e-20, 0.01), (20.0, 1.2, 1.0),
                                "got 100000000000000000000 radial levels")):
        with pytest.raises(NfsimValueError, match=re.escape(rule)):
            plan.trusted(*circle)



def test_gains_into_slices_is_gains_and_the_ue_look_ahead_fills_only_what_it_has_not_seen():
    import simpy

    from nfsim.algorithms.tracking import FixedFocus
    from nfsim.sim.ue import UE

    dma = nfsim.DMA()
    rng = np.random.default_rng(7)
    n = 300
    r = 20.0 + 0.5 * rng.standard_normal(n)
    phi = 1.2 + 0.02 * rng.standard_normal(n)
    plan = nfsim.BeamGain(dma, 20.0, 1.2)
    ref = plan.gains(r, phi)
    out = np.full(n, np.nan)
    plan.gains_into(r[10:250], phi[10:250], out[10:250])  # views, written in place
    np.testing.assert_array_equal(out[10:250], ref[10:250])  # bit for bit
    assert np.all(np.isnan(out[:10])) and np.all(np.isnan(out[250:]))
    # the UE's cache: what was evaluated with this beam is left alone, the rest filled, then searched
    ue = UE(simpy.Environment(), 0, dma, r, phi, outage_gain=0.5, request_delay_ttis=1)
    ue.serve(0, FixedFocus(20.0, 1.2))
    ue._gain[40:60], ue._gain_seg[40:60] = 5.0, 0
    assert ue._fill(0, 10, 250) == -1
    np.testing.assert_array_equal(ue._gain[10:40], ref[10:40])
    np.testing.assert_array_equal(ue._gain[60:250], ref[60:250])
    assert np.all(ue._gain[40:60] == 5.0) and np.all(np.isnan(ue._gain[:10])) and np.all(ue._gain_seg[:10] == -1)
    thr = float(np.sort(ref[100:])[5])
    first = 100 + int(np.flatnonzero(ref[100:] < thr)[0])
    assert ue._fill(0, 100, n, thr) == first
    assert ue._fill(0, 5, 5, 2.0) == -1  # an empty range
    # one TTI at a time (no masks) is the stretch's kernel bit for bit, for a fixed and a plane-wave beam
    from nfsim.algorithms.tracking import PlaneWave

    for v, beam in ((1, FixedFocus(20.2, 1.19)), (2, PlaneWave(0.3, -0.05))):
        ue.serve(v, beam)
        one = UE(simpy.Environment(), 0, dma, r, phi, outage_gain=0.5, request_delay_ttis=1)
        one.seg_start, one.seg_beam, one.version = list(ue.seg_start), list(ue.seg_beam), v
        ue._fill(v, v, n)
        got = [one.gain_at(k) for k in range(v, n)]
        assert got == ue._gain[v:n].tolist() and np.all(one._gain_seg[v:n] == v)
        thr = float(np.median(got))
        hits = [one._fill(v, k, k + 1, thr) for k in range(v, n)]
        assert hits == [k if g < thr else -1 for k, g in zip(range(v, n), got)]
        one._gain[v + 3] = 7.0  # cached: a TTI already evaluated with this beam is not evaluated again
        assert one.gain_at(v + 3) == 7.0


def test_the_watchers_compiled_look_is_the_gains_then_the_first_below_for_every_built_in_beam():
    import simpy

    from nfsim.algorithms.tracking import FixedFocus, LinearFocus, PlaneWave
    from nfsim.sim.ue import UE

    dma = nfsim.DMA()
    rng = np.random.default_rng(11)
    n = 400
    r = 12.0 + 0.3 * rng.standard_normal(n)
    phi = 1.1 + 0.01 * rng.standard_normal(n)
    moving = LinearFocus(0, 12.0 * np.cos(1.1), 12.0 * np.sin(1.1), 0.5, -0.2, 1e-3, 3)
    for beam in (FixedFocus(12.0, 1.1), PlaneWave(0.35, -0.05), moving):
        k = np.arange(n)
        if isinstance(beam, LinearFocus):
            fr, fp = beam.focus_at(k)
            ref = nfsim.MovingBeamGain(dma).gains(r, phi, fr, fp)
        elif isinstance(beam, PlaneWave):
            ref = nfsim.physics.FarFieldGain(dma, beam.ux, beam.uz).gains(r, phi)
        else:
            ref = nfsim.BeamGain(dma, beam.r, beam.phi).gains(r, phi)
        ue = UE(simpy.Environment(), 0, dma, r, phi, outage_gain=0.5, request_delay_ttis=1)
        ue.serve(0, beam)
        ue._gain[50:80], ue._gain_seg[50:80] = 5.0, 0  # seen with this beam: kept
        ue._gain_seg[200:210] = 3  # seen with another beam: evaluated again
        assert ue._fill(0, 20, 300, chunk=64) == -1
        np.testing.assert_array_equal(ue._gain[20:50], ref[20:50])  # bit for bit, in chunks or not
        np.testing.assert_array_equal(ue._gain[80:300], ref[80:300])
        assert np.all(ue._gain[50:80] == 5.0) and np.all(ue._gain_seg[20:300] == 0) and np.all(np.isnan(ue._gain[300:]))
        thr = float(np.sort(ref[300:])[3])
        assert ue._fill(0, 300, n, thr, chunk=32) == 300 + int(np.flatnonzero(ref[300:] < thr)[0])
        ue._gain[399], ue._gain_seg[399] = np.nan, 0  # NaN is not below a threshold (as numpy's comparison)
        assert ue._fill(0, 399, n, 2.0) == -1 and ue._fill(0, 398, n, 2.0) == 398


def test_prefetched_streams_serve_the_generators_own_numbers_in_order():
    from nfsim.sim.streams import Prefetched

    direct, ahead = np.random.default_rng(11), Prefetched(np.random.default_rng(11), "uniform", first=4, largest=64)
    for _ in range(500):  # across many block boundaries; the calls the slot makes (numpy's formula)
        assert ahead.uniform() == direct.uniform()
        assert ahead.uniform(0.0, 2 * math.pi) == direct.uniform(0.0, 2 * math.pi)
        assert ahead.uniform(-np.pi, np.pi) == direct.uniform(-np.pi, np.pi)
    # the normals: the Box-Muller pairs of nfsim.physics.draws, the same stream whatever the block sizes
    from nfsim.physics.draws import standard_normals

    direct, ahead = np.random.default_rng(12), Prefetched(np.random.default_rng(12), "normal", first=8, largest=256)
    for s_r in [1, 3, 7, 2, 40, 5] * 20:  # shapes larger than a block, too (even sizes: whole pairs)
        got = ahead.standard_normal((s_r, 40, 2))
        np.testing.assert_array_equal(got, standard_normals(direct, (s_r, 40, 2)))
        assert got.shape == (s_r, 40, 2) and got.flags.c_contiguous
    with pytest.raises(TypeError, match="serves standard normals"):
        ahead.uniform()
    with pytest.raises(TypeError, match="serves uniforms"):
        Prefetched(np.random.default_rng(0), "uniform").standard_normal((2, 3))
    with pytest.raises(ValueError, match="'kind'"):
        Prefetched(np.random.default_rng(0), "poisson")


def test_beam_constants_follow_the_array_of_each_call():
    # the latest array's constants are served without hashing it; another array, or an equal one
    # built anew (a study's next task), still gets its own
    plain, lossy = nfsim.DMA(), nfsim.DMA(attenuation=2.0)
    r, phi = np.linspace(9.0, 11.0, 7), np.full(7, 1.0)
    ref_plain = nfsim.relative_gain(plain, r, phi, 10.0, 1.0)
    ref_lossy = nfsim.relative_gain(lossy, r, phi, 10.0, 1.0)
    for dma, ref in ((plain, ref_plain), (lossy, ref_lossy), (plain, ref_plain), (nfsim.DMA(), ref_plain),
                     (nfsim.DMA(attenuation=2.0), ref_lossy)):
        np.testing.assert_allclose(nfsim.BeamGain(dma, 10.0, 1.0).gains(r, phi), ref, atol=1e-10)
    assert not np.allclose(ref_plain, ref_lossy, atol=1e-6)  # the two arrays' gains differ: the check can fail
