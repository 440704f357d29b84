"""UE trajectories (nfsim.sim.mobility): chapter Sec. 5 and NOTES.md "Trajectories"."""

import math

import numpy as np
import pytest
from scipy.special import comb

from nfsim.sim.mobility import (
    CircleTrajectory,
    bezier_control_box,
    bezier_trajectory,
    circle_trajectory,
    de_casteljau,
    sampled_trajectory,
    straight_trajectory,
)


def _bernstein(control, t):
    """Brute force: sum_i C(n, i) t^i (1 - t)^(n - i) P_i."""
    control = np.asarray(control)
    n = len(control) - 1
    t = np.asarray(t)[:, None]
    return sum(comb(n, i) * t**i * (1 - t) ** (n - i) * control[i] for i in range(n + 1))


def test_de_casteljau_equals_the_bernstein_form():
    rng = np.random.default_rng(3)
    control = rng.normal(size=(6, 2))
    t = rng.uniform(size=50)
    np.testing.assert_allclose(de_casteljau(control, t), _bernstein(control, t), rtol=1e-12, atol=1e-12)
    ends = de_casteljau(control, [0.0, 1.0])
    np.testing.assert_allclose(ends, control[[0, -1]], atol=1e-15)


@pytest.mark.parametrize("r0", [5.0, 25.0, 45.0])
def test_bezier_track_shape_speed_and_region(dma, r0):
    rng = np.random.default_rng(11)
    xc, yc, half = bezier_control_box(dma, r0)
    for _ in range(20):
        tr = bezier_trajectory(dma, r0, rng=rng)
        assert tr.times.size == 100 and tr.name == "bezier"
        assert math.isclose(tr.mean_speed, 10.0, rel_tol=1e-12)  # time scaled to a 10 m/s average
        # the curve stays in the control box (convex hull): y >= min_range, phi in (0, pi)
        assert np.all(np.abs(tr.x - xc) <= half + 1e-12) and np.all(np.abs(tr.y - yc) <= half + 1e-12)
        assert tr.y.min() >= 2.0 - 1e-12
        r, phi = tr.polar(tr.times)
        assert np.all((phi > 0) & (phi < np.pi)) and np.all(r >= 2.0 - 1e-12)
        # time is proportional to the Bezier parameter, so the speed varies along the curve
        speeds = np.hypot(np.diff(tr.x), np.diff(tr.y)) / np.diff(tr.times)
        assert speeds.std() > 0.05 * speeds.mean()


def test_control_box_documented_values(dma):
    # r0 = 25 m: the box is centred at broadside range r_from_r0(25) with the full 10 m half-width
    xc, yc, half = bezier_control_box(dma, 25.0)
    assert abs(xc) < 1e-12 and math.isclose(yc, float(dma.r_from_r0(25.0))) and half == 10.0
    # r0 = 5 m: the half-width shrinks so that y >= min_range
    xc, yc, half = bezier_control_box(dma, 5.0)
    assert math.isclose(half, yc - 2.0)
    with pytest.raises(ValueError, match="'min_range' must be below"):
        bezier_control_box(dma, 5.0, min_range=6.0)


def test_control_points_are_uniform_in_the_box(dma):
    """Seeded statistics: a curve's mean point is about the mean of its control points.

    The average over t of a Bernstein basis polynomial is 1/(n+1), so the curve's mean x is the
    mean of the 6 control x's: its std is s / sqrt(3 * 6) for U(-s, s) draws. Over 300 curves the
    mean of those means lies within 4 standard errors of the box centre, and their spread matches.
    """
    rng = np.random.default_rng(2024)
    xc, yc, half = bezier_control_box(dma, 25.0)
    means = []
    for _ in range(300):
        tr = bezier_trajectory(dma, 25.0, rng=rng)
        t = np.linspace(0, tr.duration, 2001)
        means.append(np.mean(tr.position(t)[0]))
    means = np.array(means)
    sd = half / math.sqrt(18)
    assert abs(means.mean() - xc) < 4 * sd / math.sqrt(means.size)
    assert 0.8 * sd < means.std() < 1.2 * sd


def test_seeded_bezier_is_reproducible(dma):
    a = bezier_trajectory(dma, 25.0, rng=np.random.default_rng(5))
    b = bezier_trajectory(dma, 25.0, rng=np.random.default_rng(5))
    c = bezier_trajectory(dma, 25.0, rng=np.random.default_rng(6))
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.allclose(a.x, c.x)


def test_polyline_interpolates_linearly_in_time():
    tr = sampled_trajectory([1.0, 2.0, 4.0], [0.0, 1.0, 1.0], [3.0, 3.0, 5.0])
    np.testing.assert_allclose(tr.times, [0.0, 1.0, 3.0])  # shifted to start at t = 0
    x, y = tr.position([0.0, 0.5, 2.0, 3.0, 10.0])
    np.testing.assert_allclose(x, [0.0, 0.5, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(y, [3.0, 3.0, 4.0, 5.0, 5.0])  # clipped past the end
    assert math.isclose(tr.length, 3.0) and math.isclose(tr.duration, 3.0)


def test_straight_track_has_constant_velocity(dma):
    tr = straight_trajectory(dma, 25.0, speed=10.0, duration=2.0, heading=0.3)
    t = np.linspace(0, 2.0, 41)
    x, y = tr.position(t)
    v = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    np.testing.assert_allclose(v, 10.0, rtol=1e-12)
    r, phi = tr.polar(0.0)
    assert math.isclose(float(dma.r0_from_r(r)), 25.0) and math.isclose(float(phi), np.pi / 2)
    np.testing.assert_allclose(np.arctan2(np.diff(y), np.diff(x)), 0.3, atol=1e-12)
    with pytest.raises(ValueError, match=r"'speed' x 'track_duration' must be < 4.77 m on this heading, to keep the straight track in front of the array \(y > 0\) \(got 10.0 m/s x 2.0 s"):
        straight_trajectory(dma, 5.0, speed=10.0, duration=2.0, heading=-np.pi / 2)


def test_circle_track_keeps_its_range(dma):
    tr = circle_trajectory(dma, 25.0, speed=10.0, duration=1.0, phi0=1.0)
    assert isinstance(tr, CircleTrajectory)
    t = np.linspace(0, 1.0, 101)
    r, phi = tr.polar(t)
    np.testing.assert_allclose(r, float(dma.r_from_r0(25.0)))
    x, y = tr.position(t)
    np.testing.assert_allclose(np.hypot(x, y), r, rtol=1e-12)
    assert math.isclose(tr.length, 10.0) and math.isclose(float(phi[-1] - phi[0]), 10.0 / r[0])
    with pytest.raises(ValueError, match=r"'speed' x 'track_duration' must be < 7.493 m from phi0 = 1.571 rad at range 4.77 m, to keep the circle inside phi in \(0, pi\) \(got 10.0 m/s x 2.0 s"):
        circle_trajectory(dma, 5.0, speed=10.0, duration=2.0)


@pytest.mark.parametrize(
    "t, x, y, message",
    [
        ([0, 1, 1], [0, 0, 0], [1, 1, 1], "'t' must be strictly increasing"),
        ([0, 1], [0, 0], [1, -1], "'y' must be > 0"),
        ([0], [0], [1], "'t' must hold at least 2 samples"),
        ([0, 1], [0, 0, 1], [1, 1], "must be 1-D arrays of one length"),
        ([0, np.nan], [0, 0], [1, 1], "'t' must be a number, not NaN"),
    ],
)
def test_bad_sampled_tracks_are_refused(t, x, y, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        sampled_trajectory(t, x, y)
