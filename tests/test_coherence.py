"""Sec. 3.3 (direction of fastest deterioration, c_min, T_c) and Statement 4."""

import numpy as np
import pytest

import nfsim


def test_circle_correlation_is_m_of_the_moved_point(dma):
    r, phi, c = 20.0, 1.0, 1.5
    d = np.linspace(-c, c, 7)
    y = np.arccos(1 - (c**2 - d**2) / (2 * r**2 + 2 * r * d))
    # the moved point really is at distance c (cosine law of Sec. 3.3.1)
    dist = np.sqrt(r**2 + (r + d) ** 2 - 2 * r * (r + d) * np.cos(y))
    np.testing.assert_allclose(dist, c, rtol=1e-9)
    expected = nfsim.joint_correlation(dma, nfsim.mismatch_argument(dma, r, d), nfsim.azimuth_mismatch(dma, phi, y))
    np.testing.assert_allclose(nfsim.circle_correlation(dma, r, phi, c, d), expected)


@pytest.mark.parametrize("r, phi", [(5.0, np.pi / 2), (25.0, np.pi / 3), (45.0, 2.0)])
def test_fastest_deterioration_is_the_minimum_on_the_circle(dma, r, phi):
    c = float(nfsim.coherence_distance(dma, r, phi, 0.5))
    d_min, (r_min, phi_min), m_min = nfsim.fastest_deterioration(dma, r, phi, c)
    assert -c <= d_min <= 0.0  # NOTES.md: the minimum lies on d in [-c, 0]
    assert np.hypot(r_min * np.cos(phi_min) - r * np.cos(phi), r_min * np.sin(phi_min) - r * np.sin(phi)) == pytest.approx(c, rel=1e-6)
    d = np.linspace(-c, c, 4001)
    for side in (1.0, -1.0):
        assert np.all(nfsim.circle_correlation(dma, r, phi, c, d, side=side) >= m_min - 1e-9)


def test_fastest_deterioration_edge_cases(dma):
    assert nfsim.fastest_deterioration(dma, 10.0, 1.0, 0.0) == (0.0, (10.0, 1.0), 1.0)
    with pytest.raises(ValueError, match="'c' must be"):
        nfsim.fastest_deterioration(dma, 10.0, 1.0, 12.0)


@pytest.mark.parametrize("r0, phi", [(5.0, np.pi / 2), (15.0, 1.0), (25.0, np.pi / 3), (45.0, 2.2)])
def test_exact_coherence_distance_is_the_first_crossing_of_kappa(dma, r0, phi):
    r = float(dma.r_from_r0(r0))
    c = nfsim.coherence_distance_exact(dma, r, phi, 0.5)
    theta = np.linspace(0, 2 * np.pi, 721)
    x = r * np.cos(phi) + c * np.cos(theta)
    y = r * np.sin(phi) + c * np.sin(theta)
    rr, pp = np.hypot(x, y), np.arctan2(np.abs(y), x)
    g = nfsim.relative_gain(dma, rr, pp, r, phi)
    assert g.min() == pytest.approx(0.5, abs=2e-3)  # some direction reaches kappa at c ...
    x2 = r * np.cos(phi) + 0.98 * c * np.cos(theta)
    y2 = r * np.sin(phi) + 0.98 * c * np.sin(theta)
    g2 = nfsim.relative_gain(dma, np.hypot(x2, y2), np.arctan2(np.abs(y2), x2), r, phi)
    assert g2.min() > 0.5  # ... and none does earlier


def test_chapter_approximation_of_c_min(dma):
    # measured (NOTES-style): the approximation is conservative at 5 m, within a few % beyond r_appr
    for r0, phi, lo, hi in [(5.0, np.pi / 2, 0.7, 1.0), (25.0, np.pi / 3, 0.95, 1.05), (45.0, np.pi / 3, 0.95, 1.06)]:
        r = float(dma.r_from_r0(r0))
        ratio = float(nfsim.coherence_distance(dma, r, phi, 0.5)) / nfsim.coherence_distance_exact(dma, r, phi, 0.5)
        assert lo <= ratio <= hi, (r0, ratio)
    r = np.array([5.0, 30.0])
    minus, _ = nfsim.depth_limits(dma, r, 0.5)
    w = nfsim.angular_width(dma, 1.2, 0.5)
    np.testing.assert_allclose(nfsim.coherence_distance(dma, r, 1.2, 0.5), np.minimum(minus, 2 * r * np.sin(w / 2)))


def test_beam_coherence_time(dma):
    c = float(nfsim.coherence_distance(dma, 20.0, 1.0, 0.5))
    assert float(nfsim.beam_coherence_time(dma, 20.0, 1.0, 10.0, 0.5)) == pytest.approx(c / 10)
    # Alg. 2 step 14: T_c = c / (u (1 + e_u))
    assert float(nfsim.beam_coherence_time(dma, 20.0, 1.0, 10.0, 0.5, speed_margin=0.5)) == pytest.approx(c / 15)
    with pytest.raises(ValueError, match="'speed' must be > 0"):
        nfsim.beam_coherence_time(dma, 20.0, 1.0, 0.0, 0.5)


def test_statement_4_bound(dma):
    eta = float(nfsim.sampling_ratio(dma, 0.5, 0.99))
    a50 = float(nfsim.a_kappa(dma, 0.5))
    assert eta == pytest.approx(a50**2 / float(nfsim.a_kappa(dma, 0.99)) ** 2)
    r = np.array([1.0, 25.0, 100.0])
    expected = eta + r * a50**2 / (2 * dma.rayleigh_distance) * (eta - 1) + 1
    np.testing.assert_allclose(nfsim.radial_samples_bound(dma, r, 0.5, 0.99), expected)
    # r << r_RD / a_kappa^2: S_r,UB -> eta + 1
    assert float(nfsim.radial_samples_bound(dma, 1e-3, 0.5, 0.99)) == pytest.approx(eta + 1, rel=1e-5)


def test_snr_of_the_chapter(dma):
    # Sec. 5: P_u = 5 dBm, sigma^2 = -94 dBm: 23 dB at r0 = 5 m and 4 dB at r0 = 45 m
    snr = nfsim.snr_db(dma, [5.0, 45.0])
    assert np.round(snr).tolist() == [23.0, 4.0]
    assert float(nfsim.dbm_to_watt(30.0)) == pytest.approx(1.0)


def test_dbm_to_watt_of_a_scalar_is_the_array_path_bit_for_bit():
    # a scalar takes fmath's scalar pow, an array its compiled loop: the same function, the same bits
    values = np.array([5.0, -94.0, 0.0, 23.5, -30.1, 499.0, -499.0, 30.0])
    arrays = nfsim.dbm_to_watt(values)
    for v, a in zip(values, arrays):
        got = nfsim.dbm_to_watt(float(v))
        assert isinstance(got, np.float64) and got.tobytes() == a.tobytes()
        assert got == pytest.approx(10.0 ** ((v - 30.0) / 10.0), rel=1e-15)
    assert nfsim.dbm_to_watt(np.float64(5.0)).tobytes() == arrays[0].tobytes()
    assert nfsim.dbm_to_watt([[5.0]]).shape == (1, 1)
