"""Statements 2-3 (azimuth width, joint mismatch) against the exact correlation."""

import numpy as np
import pytest

import nfsim


def test_array_factor_forms_and_zeta_kappa(dma):
    x = np.linspace(0, 3, 31)
    d = nfsim.array_factor(x, 10)
    assert d[0] == 1.0 and np.all(np.diff(d) < 0)
    # brute force: the Dirichlet kernel is the normalised sum over the strips
    i_x = np.arange(10) - 4.5
    for xi in (0.4, 1.3, 2.9):
        brute = abs(np.exp(2j * xi / 10 * i_x).sum()) / 10
        assert float(nfsim.array_factor(xi, 10)) == pytest.approx(brute, abs=1e-12)
    # L -> sinc for many strips
    assert float(nfsim.array_factor(1.0, 10**6)) == pytest.approx(float(nfsim.array_factor(1.0, 10, form="sinc")), abs=1e-9)
    for kappa in (0.5, 0.8, 0.99):
        z = float(nfsim.zeta_kappa(dma, kappa))
        assert float(nfsim.array_factor(z, 10)) ** 2 == pytest.approx(kappa, abs=1e-12)
    assert float(nfsim.zeta_kappa(dma, 0.5, form="sinc")) == pytest.approx(1.39156, abs=1e-5)  # sin x / x = 1/sqrt 2
    assert np.isinf(nfsim.zeta_kappa(nfsim.DMA(n_microstrips=1), 0.5))  # one strip: no azimuth resolution


def test_closed_form_width_is_eq_dphi(dma):
    phi = np.array([0.3, np.pi / 2, 2.5])
    z = float(nfsim.zeta_kappa(dma, 0.5))
    np.testing.assert_allclose(nfsim.angular_width(dma, phi, 0.5), np.abs(z * 0.01 / (np.pi * 10 * 0.005 * np.sin(phi))))
    assert np.isinf(nfsim.angular_width(dma, 0.0, 0.5))


def test_exact_limits_solve_the_cosine_equation(dma):
    phi = np.linspace(0.5, np.pi - 0.5, 9)
    m, p = nfsim.angular_limits(dma, phi, 0.5)
    c = float(nfsim.zeta_kappa(dma, 0.5)) * 0.01 / (np.pi * 10 * 0.005)
    np.testing.assert_allclose(np.cos(phi) - np.cos(phi + p), c, atol=1e-12)
    np.testing.assert_allclose(np.cos(phi - m) - np.cos(phi), c, atol=1e-12)
    # asymmetric off broadside, symmetric at broadside
    assert m[1] > p[1] and m[-2] < p[-2]  # the beam widens towards the nearer side
    mb, pb = nfsim.angular_limits(dma, np.pi / 2, 0.5)
    assert mb == pytest.approx(pb)


def test_exact_limits_stay_finite_at_the_sides(dma):
    m, p = nfsim.angular_limits(dma, np.array([0.0, 1e-9, np.pi - 1e-9, np.pi]), 0.8)
    assert np.all(np.isfinite(m)) and np.all(np.isfinite(p))
    np.testing.assert_allclose(m[:2], [0.0, 1e-9])  # clipped: the beam reaches phi = 0
    np.testing.assert_allclose(p[2:], [1e-9, 0.0], atol=1e-15)


@pytest.mark.parametrize("kappa", [0.5, 0.8, 0.9, 0.99])
def test_exact_angular_limits_give_kappa(dma, kappa):
    phis = np.linspace(0.05, np.pi - 0.05, 41)
    c = float(nfsim.zeta_kappa(dma, kappa)) * 0.01 / (np.pi * 10 * 0.005)
    for r0 in (5.0, 15.0, 45.0, 150.0):
        r = float(dma.r_from_r0(r0))
        m, p = nfsim.angular_limits(dma, phis, kappa)
        gm = nfsim.relative_gain(dma, r, phis, r, phis - m)
        gp = nfsim.relative_gain(dma, r, phis, r, phis + p)
        inner_m = np.cos(phis) + c <= 1
        inner_p = np.cos(phis) - c >= -1
        assert np.max(np.abs(gm[inner_m] - kappa)) < 0.04
        assert np.max(np.abs(gp[inner_p] - kappa)) < 0.04
        # where the limit is clipped at the side, the gain there is still at least kappa
        assert np.all(gm[~inner_m] >= kappa - 0.02) and np.all(gp[~inner_p] >= kappa - 0.02)


@pytest.mark.parametrize("kappa", [0.5, 0.8, 0.9])
def test_closed_form_width_near_broadside(dma, kappa):
    phis = np.linspace(np.pi / 2 - np.pi / 12, np.pi / 2 + np.pi / 12, 11)
    w = nfsim.angular_width(dma, phis, kappa)
    for r0 in (dma.approx_distance, 25.0, 45.0, 150.0):
        r = float(dma.r_from_r0(r0))
        for sign in (1, -1):
            assert np.max(np.abs(nfsim.relative_gain(dma, r, phis, r, phis + sign * w) - kappa)) < 0.02
    # towards the side the closed form is too wide: the gain falls clearly below kappa (NOTES.md)
    g_side = float(nfsim.relative_gain(dma, 25.0, 0.35, 25.0, 0.35 + float(nfsim.angular_width(dma, 0.35, kappa))))
    assert g_side < kappa - 0.025


def test_joint_limits_give_kappa_squared(centred):
    kappa = 0.5
    for phi in (np.pi / 4, np.pi / 3, np.pi / 2, 2 * np.pi / 3):
        r0 = np.geomspace(3.0, 250.0, 25)
        r = centred.r_from_r0(r0)
        minus, plus = nfsim.depth_limits(centred, r, kappa)
        am, ap = nfsim.angular_limits(centred, phi, kappa)
        g = nfsim.relative_gain(centred, r, phi, r - minus, phi + ap)
        assert np.max(np.abs(g - kappa**2)) < 0.03
        fin = np.isfinite(plus)
        g = nfsim.relative_gain(centred, r[fin], phi, r[fin] + plus[fin], phi - am)
        assert np.max(np.abs(g - kappa**2)) < 0.03
        # Statement 3: M^2 predicts the same
        x = nfsim.mismatch_argument(centred, r, -minus)
        y = nfsim.azimuth_mismatch(centred, phi, ap)
        np.testing.assert_allclose(nfsim.joint_correlation(centred, x, y) ** 2, kappa**2, atol=1e-9)
