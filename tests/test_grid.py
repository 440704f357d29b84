"""Algorithm 1, the dynamic polar search grid (nfsim.algorithms.grid), chapter Sec. 4.2.

Reference behaviour: the chapter's Alg. 1 and Statement 4; NOTES.md ("Table of sampling points").
Numbers quoted in comments were measured with the default DMA (z0 = 1 m) unless said otherwise.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nfsim
from nfsim.algorithms.grid.levels import dynamic_levels as _dynamic_levels

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
DMA0 = nfsim.DMA()


def _disk(rng, r_hat, phi_hat, radius, n, floor):
    """n points uniform in the circle, kept in the half plane y > 0 and at r >= floor (what the grid searches)."""
    out_r, out_p = [], []
    for _ in range(100):  # a circle of (almost) zero area on the axis y = 0 has no such points: give up
        if sum(a.size for a in out_r) >= n:
            break
        rad = radius * np.sqrt(rng.uniform(size=2 * n))
        th = rng.uniform(0, 2 * np.pi, 2 * n)
        x = r_hat * np.cos(phi_hat) + rad * np.cos(th)
        y = r_hat * np.sin(phi_hat) + rad * np.sin(th)
        r, p = np.hypot(x, y), np.arctan2(y, x)
        ok = (y > 0) & (r >= floor)
        out_r.append(r[ok])
        out_p.append(p[ok])
    return np.concatenate(out_r)[:n], np.concatenate(out_p)[:n]


def _coverage_configs():
    """Centres at r0 = 5, 15, 45 m (phi_hat near 0, pi/2, pi; radius c_50 and 2.5 c_50), plus
    the chapter's Fig. 'sampling' circle and one that contains the origin."""
    out = []
    for r0 in (5.0, 15.0, 45.0):
        r = float(DMA0.r_from_r0(r0))
        for phi in (0.05, np.pi / 2, np.pi - 0.05):
            c50 = float(nfsim.coherence_distance(DMA0, r, phi, 0.5))
            out += [(r, phi, c50), (r, phi, 2.5 * c50)]
    out += [(70.0, np.pi / 2, 30.0), (70.0, 0.3, 30.0), (3.0, 1.0, 5.0)]  # the last contains the origin
    return out


# -- radial levels (steps 9-13) -----------------------------------------------------------------------
def _literal_levels(dma, r_start, r_stop, delta):
    """Steps 9-13 exactly as printed, with nfsim.depth_limits for Delta^+ (brute force)."""
    levels = [r_start]
    while math.isfinite(levels[-1]):
        plus = float(nfsim.depth_limits(dma, levels[-1], delta)[1])
        if not levels[-1] + plus <= r_stop:
            return np.array(levels)
        temp = levels[-1] + plus
        levels.append(temp + float(nfsim.depth_limits(dma, temp, delta)[1]))
        assert len(levels) < 10_000
    return np.array(levels)


def test_radial_half_steps_change_inverse_range_by_one_over_r_lim():
    # The lead's note: r + D+(r) = r R/(R - r), r - D-(r) = r R/(R + r), R = r_lim,delta.
    r = np.geomspace(1.0, 2000.0, 50)
    for delta in (0.8, 0.99):
        R = float(nfsim.focus_limit_range(DMA0, delta))
        minus, plus = nfsim.depth_limits(DMA0, r, delta)
        ok = r < R
        np.testing.assert_allclose(1 / (r[ok] + plus[ok]), 1 / r[ok] - 1 / R, rtol=1e-12)
        np.testing.assert_allclose(1 / (r - minus), 1 / r + 1 / R, rtol=1e-12)
        assert np.all(np.isinf(plus[~ok]))


def test_closed_form_levels_replay_the_published_loop():
    rng = np.random.default_rng(11)
    for _ in range(200):
        delta = rng.choice([0.5, 0.8, 0.9, 0.99])
        R = float(nfsim.focus_limit_range(DMA0, delta))
        r_start = float(np.exp(rng.uniform(np.log(1.0), np.log(3 * R))))
        r_stop = r_start * float(np.exp(rng.uniform(0.0, 1.5)))
        want = _literal_levels(DMA0, r_start, r_stop, delta)
        got = _dynamic_levels(R, r_start, r_stop, 10_000)
        if np.isfinite(want[-1]):
            np.testing.assert_allclose(got, want, rtol=1e-10)
        else:  # published step lands on r = inf (r_temp >= r_lim): the level is put at r_stop instead
            np.testing.assert_allclose(got[:-1], want[:-1], rtol=1e-10)
            assert got[-1] == pytest.approx(r_stop)


@pytest.mark.parametrize("delta", [0.8, 0.99])
def test_range_regions_meet_edge_to_edge_and_span_the_circle(delta):
    for r_hat, phi_hat, radius in _coverage_configs():
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta)
        reg = g.range_regions
        assert np.all(np.diff(g.ranges) > 0)
        # consecutive regions touch (uniform in 1/r) or overlap (a last level moved to r_hat + c)
        assert np.all(reg[1:, 0] <= reg[:-1, 1] * (1 + 1e-12))
        np.testing.assert_allclose(reg[1:-1, 0], reg[:-2, 1], rtol=1e-12)
        assert reg[0, 0] <= max(r_hat - radius, g.options["min_range"]) + 1e-12
        assert reg[-1, 1] >= r_hat + radius


def test_level_beyond_r_lim_covers_everything_above_and_stops():
    R = float(nfsim.focus_limit_range(DMA0, 0.99))  # 2707 m
    g = nfsim.polar_grid(DMA0, 1.5 * R, 1.0, 0.2 * R, 0.99)
    assert g.S_r == 1 and np.isinf(g.range_regions[0, 1])
    # r_temp past r_lim: the published r_temp + Delta^+(r_temp) is infinite; the level goes to r_hat + c
    g = nfsim.polar_grid(DMA0, 1.2 * R, 1.0, 0.6 * R, 0.99)  # r_1 = 0.6 R, r_temp = 1.5 R
    assert g.S_r == 2 and np.all(np.isfinite(g.ranges)) and g.ranges[-1] == pytest.approx(1.8 * R)
    assert np.isinf(g.range_regions[-1, 1]) and g.range_regions[-1, 0] <= g.range_regions[-2, 1]


# -- azimuths (steps 1-8) -------------------------------------------------------------------------------
def test_exact_limits_make_published_steps_contiguous_and_uniform_in_cos():
    for phi_hat in (0.3, 1.2, np.pi / 2, 2.6):
        pub = nfsim.polar_grid(DMA0, 40.0, phi_hat, 10.0, 0.99, angular="exact", spacing="published")
        cov = nfsim.polar_grid(DMA0, 40.0, phi_hat, 10.0, 0.99, angular="exact", spacing="contiguous")
        np.testing.assert_allclose(pub.azimuths, cov.azimuths, rtol=0, atol=1e-12)
        reg = cov.azimuth_regions
        np.testing.assert_allclose(reg[1:, 0], reg[:-1, 1], rtol=0, atol=1e-12)
        s = float(nfsim.angular_width(DMA0, np.pi / 2, 0.99))
        inner = cov.azimuths[1:-1]  # the ends may be clipped at the sides
        np.testing.assert_allclose(np.diff(np.cos(inner)), -2 * s, rtol=1e-9)


def test_closed_form_published_steps_leave_gaps_below_broadside():
    # Steps 5-6 with Delta(phi) = s / sin(phi): moving towards broadside the width shrinks, so
    # phi_{j+1} - Delta(phi_{j+1}) > phi_j + Delta(phi_j). Measured on this grid (delta = 0.99,
    # r = 40 m, c = 30 m, phi_hat = 0.7, all 44 azimuths below broadside): a gap between every
    # pair, the largest 1.05e-2 rad (6.6 % of that spacing). Beyond broadside regions overlap.
    pub = nfsim.polar_grid(DMA0, 40.0, 0.7, 30.0, 0.99, spacing="published")
    reg, phis = pub.azimuth_regions, pub.azimuths
    gap = reg[1:, 0] - reg[:-1, 1]
    below = phis[1:] < np.pi / 2 - 0.05
    assert np.all(gap[below] > 0) and gap.max() > 1e-4
    cov = nfsim.polar_grid(DMA0, 40.0, 0.7, 30.0, 0.99)
    np.testing.assert_allclose(cov.azimuth_regions[1:, 0], cov.azimuth_regions[:-1, 1], rtol=0, atol=1e-13)


@pytest.mark.parametrize("angular", ["closed", "exact"])
def test_azimuths_stay_in_the_half_plane_never_nan(angular):
    cases = [(45.0, 0.0, 5.0), (45.0, np.pi, 5.0), (45.0, 0.02, 20.0), (45.0, np.pi - 0.02, 20.0),
             (5.0, 1.0, 5.0), (5.0, 1.0, 50.0), (3.0, 2.0, 1e-9), (1e5, 1.0, 10.0), (0.5, 1.0, 0.2)]
    for args in cases:
        for delta in (0.5, 0.8, 0.99):
            g = nfsim.polar_grid(DMA0, *args, delta, angular=angular)
            for arr in (g.ranges, g.azimuths, g.points, g.azimuth_regions):
                assert np.all(np.isfinite(arr))
            assert np.all(g.ranges > 0) and np.all(g.range_regions[:, 0] > 0)
            assert np.all((g.azimuths > 0) & (g.azimuths < np.pi))
            assert np.all((g.azimuth_regions >= 0) & (g.azimuth_regions <= np.pi))
            assert np.all(np.diff(g.azimuths) > 0)
            assert g.n_points >= g.S_r  # every level keeps at least one azimuth
            assert np.all(g.level_sizes >= 1)


@settings(max_examples=60, deadline=None)
@given(
    r_hat=st.floats(0.3, 5000.0),
    phi_hat=st.floats(0.0, np.pi),
    rel_radius=st.floats(0.0, 1.5),
    delta=st.sampled_from([0.3, 0.8, 0.99]),
    angular=st.sampled_from(["closed", "exact"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_grid_invariants_and_coverage_property(r_hat, phi_hat, rel_radius, delta, angular, seed):
    radius = rel_radius * r_hat
    try:
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta, angular=angular, max_points=50_000)
    except ValueError as err:  # only the documented size guard may refuse valid input
        assert "max_points" in str(err)
        return
    assert np.all(np.isfinite(g.points)) and np.all(g.level_sizes >= 1)
    assert np.all((g.azimuths > 0) & (g.azimuths < np.pi)) and np.all(g.ranges > 0)
    if radius > 0:
        r, phi = _disk(np.random.default_rng(seed), r_hat, phi_hat, radius, 300, g.options["min_range"])
        assert r.size > 0 or radius < 1e-9 or phi_hat in (0.0, np.pi)  # only a degenerate circle has none
        assert g.covers(r, phi).all()


def test_edge_cases_of_the_circle():
    # r_hat - c <= 0: the search starts at min_range (default: the aperture D ~ 0.996 m)
    g = nfsim.polar_grid(DMA0, 3.0, 1.0, 5.0, 0.8)
    assert g.ranges[0] == pytest.approx(DMA0.aperture) and g.options["azimuth_extent"] == (0.0, np.pi)
    g = nfsim.polar_grid(DMA0, 3.0, 1.0, 5.0, 0.8, min_range=2.0)
    assert g.ranges[0] == pytest.approx(2.0)
    # a centre under the array (r_hat < min_range): the floor drops to r_hat
    g = nfsim.polar_grid(DMA0, 0.5, 1.0, 0.2, 0.8)
    assert g.ranges[0] == pytest.approx(0.5)
    # zero and tiny radius: one level at the centre's range
    for c in (0.0, 1e-12):
        g = nfsim.polar_grid(DMA0, 20.0, 1.0, c, 0.99)
        assert g.S_r == 1 and g.ranges[0] == pytest.approx(20.0) and 1 <= g.n_points <= 2
    # a huge radius: refused with a clear message instead of building ~10^8 samples
    with pytest.raises(ValueError, match="max_points"):
        nfsim.polar_grid(DMA0, 20.0, 1.0, 1e6, 0.99, min_range=1e-3)


# -- coverage (the test) --------------------------------------------------------------------------
@pytest.mark.parametrize("angular", ["closed", "exact"])
@pytest.mark.parametrize("delta", [0.8, 0.99])
def test_every_point_of_the_circle_is_in_some_kept_decision_region(angular, delta):
    rng = np.random.default_rng(3)
    for r_hat, phi_hat, radius in _coverage_configs():
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta, angular=angular)
        r, phi = _disk(rng, r_hat, phi_hat, radius, 10_000, g.options["min_range"])
        covered = g.covers(r, phi)
        assert covered.all(), (r_hat, phi_hat, radius, 1 - covered.mean())


def test_fast_coverage_query_agrees_with_the_brute_force_one():
    rng = np.random.default_rng(4)
    for r_hat, phi_hat, radius in _coverage_configs()[::3]:
        for kw in ({}, {"rule": "published"}, {"angular": "exact"}):
            g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, 0.9, **kw)
            # points in a box around the circle: inside and outside
            r = rng.uniform(max(r_hat - 1.5 * radius, 0.5), r_hat + 1.5 * radius, 3000)
            phi = rng.uniform(0, np.pi, 3000)
            np.testing.assert_array_equal(g.covers(r, phi), g.covering(r, phi).any(axis=-1))


def test_published_rule_leaves_part_of_the_circle_uncovered():
    # Measured (10^4 points each, closed form): r0 = 45 m, phi_hat = pi/2, c = c_50 = 4 m: 14.9 %
    # (delta 0.8) and 3.1 % (0.99) uncovered, almost all from steps 14-15 (the arc at r_s);
    # phi_hat = 0.05, c = 13 m, delta = 0.99: 3.6 % from the gaps of steps 5-6; the chapter's
    # Fig. 'sampling' circle (70 m, 30 m): 1.5 % (0.8); step 1 alone (extent 2 asin(c / 2r)
    # instead of asin(c / r)) at r = 20 m, c = 18 m, delta = 0.99: 3.5 %. The covering rule: 0.
    rng = np.random.default_rng(5)
    r45 = float(DMA0.r_from_r0(45.0))
    cases = [((r45, np.pi / 2, 4.0, 0.8), {}, 0.10), ((r45, 0.05, 13.24, 0.99), {"selection": "band"}, 0.02),
             ((70.0, np.pi / 2, 30.0, 0.8), {}, 0.01),
             ((20.0, np.pi / 2, 18.0, 0.99), {"spacing": "contiguous", "selection": "band"}, 0.02)]
    for (r_hat, phi_hat, radius, delta), override, at_least in cases:
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta, rule="published", **override)
        r, phi = _disk(rng, r_hat, phi_hat, radius, 10_000, 1.0)
        assert 1 - g.covers(r, phi).mean() > at_least
        assert nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta).covers(r, phi).all()


def _best_covering_gain(g, r, phi):
    """The exact gain of the best kept point among those whose region contains the UE (<= the best over all)."""
    cover = g.covering(r, phi)
    ue, k = np.nonzero(cover)
    gain = nfsim.relative_gain(DMA0, r[ue], phi[ue], g.points[k, 0], g.points[k, 1])
    best = np.zeros(r.size)
    np.maximum.at(best, ue, gain)
    return best


@pytest.mark.parametrize("delta", [0.8, 0.99])
def test_exact_limits_keep_delta_squared_everywhere(delta):
    # The text's worst case: gain (delta)^2 at a region's corner. Measured minima (this seed):
    # delta 0.8 -> 0.6395 vs 0.63 (r0 = 45 m, phi_hat = pi - 0.05); delta 0.99 -> 0.9801 vs 0.9701.
    rng = np.random.default_rng(7)
    for r_hat, phi_hat, radius in _coverage_configs()[:-3] + [(70.0, 0.3, 30.0)]:
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta, angular="exact")
        r, phi = _disk(rng, r_hat, phi_hat, radius, 1500, g.options["min_range"])
        assert _best_covering_gain(g, r, phi).min() >= delta**2 - 0.01, (r_hat, phi_hat, radius)


@pytest.mark.parametrize("delta", [0.8, 0.99])
def test_closed_form_keeps_delta_squared_near_broadside(delta):
    # phi_hat in [pi/3, 2 pi/3]. Measured minima (this seed): 0.6367 (delta 0.8, 45 m, 2 pi/3)
    # and 0.9801 (0.99). Outside it the closed form is too wide (next test).
    rng = np.random.default_rng(8)
    for r0 in (5.0, 15.0, 45.0):
        r_hat = float(DMA0.r_from_r0(r0))
        for phi_hat in (np.pi / 3, np.pi / 2, 2 * np.pi / 3):
            radius = 2.5 * float(nfsim.coherence_distance(DMA0, r_hat, phi_hat, 0.5))
            g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, delta)
            r, phi = _disk(rng, r_hat, phi_hat, radius, 1500, g.options["min_range"])
            assert _best_covering_gain(g, r, phi).min() >= delta**2 - 0.01, (r0, phi_hat)


def test_closed_form_is_too_wide_towards_the_sides():
    rng = np.random.default_rng(9)
    g = nfsim.polar_grid(DMA0, 70.0, 0.3, 30.0, 0.8)
    r, phi = _disk(rng, 70.0, 0.3, 30.0, 2000, 1.0)
    # the best over ALL kept points, so the failure is the grid's, not the candidate set's
    a = nfsim.focusing_vector(DMA0, g.points[:, 0], g.points[:, 1])
    u = nfsim.focusing_vector(DMA0, r, phi)
    best = (np.abs(np.conj(u) @ a.T) ** 2).max(axis=1) / DMA0.n_total**2
    # measured: minimum 0.592 < 0.63, at 0.75 % of the points (near the corners of the widest regions)
    assert best.min() < 0.8**2 - 0.01
    assert (best < 0.8**2 - 0.01).mean() < 0.05


# -- counts (Statement 4, the table) ------------------------------------------------------------------
def test_radial_samples_never_exceed_statement_4_bound():
    for r0 in (5.0, 15.0, 25.0, 35.0, 45.0):
        r = float(DMA0.r_from_r0(r0))
        bound = float(nfsim.radial_samples_bound(DMA0, r, 0.5, 0.99))
        for phi_hat in np.linspace(0.01, np.pi - 0.01, 37):
            c50 = float(nfsim.coherence_distance(DMA0, r, phi_hat, 0.5))
            for angular in ("closed", "exact"):
                g = nfsim.polar_grid(DMA0, r, phi_hat, c50, 0.99, angular=angular)
                assert g.S_r <= bound, (r0, phi_hat, g.S_r, bound)


def test_counts_are_consistent():
    g = nfsim.polar_grid(DMA0, 70.0, np.pi / 2, 30.0, 0.8)
    assert g.n_product == g.S_r * g.S_phi
    assert g.n_points == int(g.level_sizes.sum()) == g.points.shape[0] == g.level_index.size
    for s, phis in enumerate(g.level_azimuths):
        np.testing.assert_array_equal(g.points[g.level_index == s, 1], phis)
        assert np.all(g.points[g.level_index == s, 0] == g.ranges[s])
    assert g.range_regions.shape == (g.S_r, 2) and g.azimuth_regions.shape == (g.S_phi, 2)


def test_chapter_figure_sampling_counts():
    # Chapter, Fig. 'sampling' (r_hat = 70 m, phi_hat = pi/2, delta = 80 %, c_hat = 30 m): "only 5
    # azimuth angles are selected (first arc), while at the next radial level, 9 are chosen".
    # Steps 14-15 as printed (the arc at r_s) keep 1 and 7 on those levels; selecting by the
    # level's band reproduces 5, and with the published steps 1 and 5-6 also the 9.
    def sizes(**kw):
        return list(nfsim.polar_grid(DMA0, 70.0, np.pi / 2, 30.0, 0.8, **kw).level_sizes)

    assert sizes(rule="published")[:2] == [1, 7]
    assert sizes(rule="published", selection="band")[:2] == [5, 9]
    assert sizes()[:2] == [5, 8]
    assert nfsim.polar_grid(DMA0, 70.0, np.pi / 2, 30.0, 0.8).S_phi == 9


# -- other grids -----------------------------------------------------------------------------------------
def test_uniform_grid_has_fixed_steps_and_covers():
    rng = np.random.default_rng(12)
    dr, dphi = 0.05, 0.004
    g = nfsim.polar_grid(DMA0, 20.0, 1.2, 1.0, 0.99, mode="uniform", range_resolution=dr, azimuth_resolution=dphi)
    np.testing.assert_allclose(np.diff(g.ranges), 2 * dr, rtol=1e-12)
    np.testing.assert_allclose(np.diff(g.azimuths), 2 * dphi, rtol=1e-9)
    np.testing.assert_allclose(g.range_regions[:, 1] - g.range_regions[:, 0], 2 * dr, rtol=1e-12)
    r, phi = _disk(rng, 20.0, 1.2, 1.0, 10_000, 1.0)
    assert g.covers(r, phi).all()


def test_local_grid_tiles_the_coarse_region():
    rng = np.random.default_rng(13)
    r_bar, phi_bar = 30.0, 1.1
    g = nfsim.local_grid(DMA0, r_bar, phi_bar, 0.5, 0.99)
    assert all(s == g.S_phi for s in g.level_sizes)  # steps 14-15 skipped
    lo, hi = g.options["range_interval"]
    minus, plus = nfsim.depth_limits(DMA0, r_bar, 0.5)
    assert lo == pytest.approx(r_bar - float(minus)) and hi == pytest.approx(r_bar + float(plus))
    half = float(nfsim.angular_width(DMA0, phi_bar, 0.5))
    r = rng.uniform(lo, hi, 5000)
    phi = rng.uniform(phi_bar - half, phi_bar + half, 5000)
    assert g.covers(r, phi).all()
    with pytest.raises(ValueError, match="max_range"):
        nfsim.local_grid(DMA0, 500.0, 1.0, 0.5, 0.99)  # beyond r_lim,50 = 337 m: Delta^+ infinite
    g = nfsim.local_grid(DMA0, 500.0, 1.0, 0.5, 0.99, max_range=600.0)
    assert g.range_regions[-1, 1] >= 600.0


def test_grid_is_frozen():
    g = nfsim.polar_grid(DMA0, 20.0, 1.0, 1.0, 0.99)
    with pytest.raises(ValueError):
        g.ranges[0] = 1.0
    with pytest.raises(AttributeError):
        g.delta = 0.5


# -- bad input -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, field, rule, value",
    [
        ({"delta": 1.0}, "delta", "in the open interval (0, 1)", "1.0"),
        ({"delta": 0.0}, "delta", "in the open interval (0, 1)", "0.0"),
        ({"delta": -0.2}, "delta", "in the open interval (0, 1)", "-0.2"),
        ({"radius": -1.0}, "radius", ">= 0", "-1.0"),
        ({"r_hat": float("nan")}, "r_hat", "not NaN", "nan"),
        ({"phi_hat": float("nan")}, "phi_hat", "not NaN", "nan"),
        ({"r_hat": -3.0}, "r_hat", "> 0", "-3.0"),
        ({"phi_hat": 4.0}, "phi_hat", "<= 3.14159", "4.0"),
    ],
)
def test_bad_input_names_field_rule_and_value(kwargs, field, rule, value):
    args = {"r_hat": 20.0, "phi_hat": 1.0, "radius": 1.0, "delta": 0.99, **kwargs}
    with pytest.raises(ValueError) as err:
        nfsim.polar_grid(DMA0, args["r_hat"], args["phi_hat"], args["radius"], args["delta"])
    msg = str(err.value)
    assert f"'{field}'" in msg and rule in msg and value in msg
    assert "\n" not in msg


def test_bad_options_are_refused_by_name():
    for kw, name in (({"angular": "approx"}, "angular"), ({"rule": "faithful"}, "rule"),
                     ({"selection": "disk"}, "selection"), ({"mode": "grid"}, "mode"),
                     ({"mode": "uniform"}, "range_resolution")):
        with pytest.raises(ValueError, match=f"'{name}'"):
            nfsim.polar_grid(DMA0, 20.0, 1.0, 1.0, 0.99, **kw)
    with pytest.raises(TypeError, match="'dma'"):
        nfsim.polar_grid("dma", 20.0, 1.0, 1.0, 0.99)


# -- the table and figure scripts --------------------------------------------------------------------------
def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"_nfsim_scenario_{name}", SCENARIOS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_table_script_columns_and_bound(tmp_path):
    table = _load("table_sampling_points")
    df, csv, _ = table.run(tmp_path, n_phi=12)
    assert list(df["r0_m"]) == [5.0, 15.0, 25.0, 35.0, 45.0]
    for col in ("S_r", "S_r_HR", "S_r_UB", "S_r_S_phi", "S_r_HR_S_phi_HR", "points_kept"):
        assert col in df.columns
    assert np.all(df["S_r"] <= df["S_r_UB"])
    assert np.all(df["S_r_HR_S_phi_HR"] >= df["S_r_S_phi"])
    assert np.all(df["points_kept"] <= df["S_r_S_phi"])
    back = pd.read_csv(csv)
    np.testing.assert_allclose(back["S_r"], df["S_r"])


def test_figure_script_writes_png(tmp_path):
    fig = _load("fig_sampling")
    grid, png = fig.run(tmp_path)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert grid.S_r == 5 and math.isclose(grid.centre[0], 70.0)
