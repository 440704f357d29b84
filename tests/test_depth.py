"""Statement 1 (depth of focus) against the exact element-by-element correlation."""

import numpy as np
import pytest
from scipy import integrate

import nfsim

KAPPAS = [0.5, 0.8, 0.9, 0.99]
PHIS = np.linspace(np.pi / 6, 5 * np.pi / 6, 5)


def _gains_at_limits(dma, r0, kappa):
    """Exact gains at r - Delta^- and r + Delta^+ (where finite), shape (len(r0), len(PHIS))."""
    r = dma.r_from_r0(r0)[:, None]
    minus, plus = nfsim.depth_limits(dma, r, kappa)
    g_minus = nfsim.relative_gain(dma, r, PHIS, r - minus, PHIS)
    finite = np.isfinite(plus)
    g_plus = nfsim.relative_gain(dma, r, PHIS, np.where(finite, r + np.where(finite, plus, 0), r), PHIS)
    return g_minus, np.where(finite, g_plus, np.nan)


def test_i_is_one_at_zero_and_decays():
    dma = nfsim.DMA()
    x = np.linspace(0, float(nfsim.a_kappa(dma, 0.5)), 50)
    i = nfsim.range_correlation(dma, x)
    assert i[0] == 1.0 and np.all(np.diff(i) < 0)
    assert float(nfsim.range_correlation(dma, 1e-7)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("z0", [-0.4975, 1.0, 3.0])
def test_i_matches_quadrature_of_the_chirp(z0):
    dma = nfsim.DMA(height=z0)
    q = z0 / dma.strip_length
    for x in (0.3, 1.1, 2.7, 6.0):
        u = np.linspace(0, 1, 400001)
        ref = abs(integrate.trapezoid(np.exp(0.5j * np.pi * (x * (u + q)) ** 2), u))
        assert float(nfsim.range_correlation(dma, x)) == pytest.approx(ref, abs=1e-8)


def test_a_kappa_solves_i_squared_equals_kappa(dma, centred):
    for d in (dma, centred):
        for kappa in KAPPAS:
            a = float(nfsim.a_kappa(d, kappa))
            assert float(nfsim.range_correlation(d, a)) ** 2 == pytest.approx(kappa, abs=1e-10)
            # smallest positive root: I^2 > kappa everywhere before it
            assert np.all(nfsim.range_correlation(d, np.linspace(0, a, 400)[:-1]) ** 2 > kappa)


def test_mismatch_argument_inverts_to_the_closed_form_limits(centred):
    r = np.array([3.0, 10.0, 20.0])
    minus, plus = nfsim.depth_limits(centred, r, 0.5)
    a50 = float(nfsim.a_kappa(centred, 0.5))
    np.testing.assert_allclose(nfsim.mismatch_argument(centred, r, -minus), a50, rtol=1e-12)
    np.testing.assert_allclose(nfsim.mismatch_argument(centred, r, plus), a50, rtol=1e-12)
    assert np.all(minus < plus)
    # eq. (Dr) and r_lim,kappa
    r_lim = float(nfsim.focus_limit_range(centred, 0.5))
    assert r_lim == pytest.approx(2 * 0.005**2 * 199**2 / (0.01 * a50**2))
    np.testing.assert_allclose(plus, r**2 / (r_lim - r))
    assert np.isinf(nfsim.depth_limits(centred, r_lim * 1.001, 0.5)[1])


@pytest.mark.parametrize("kappa", KAPPAS)
def test_closed_form_depth_is_tight_for_a_centred_array(centred, kappa):
    r_lim0 = float(centred.r0_from_r(nfsim.focus_limit_range(centred, kappa)))
    r0 = np.geomspace(3.0, 0.98 * r_lim0, 14)
    g_minus, g_plus = _gains_at_limits(centred, r0, kappa)
    assert np.max(np.abs(g_minus - kappa)) < 0.02
    assert np.nanmax(np.abs(g_plus - kappa)) < 0.02


@pytest.mark.parametrize("kappa", KAPPAS)
def test_closed_form_depth_with_z0_one_metre_tight_beyond_r0_appr_conservative_below(dma, kappa):
    r_lim0 = float(dma.r0_from_r(nfsim.focus_limit_range(dma, kappa)))
    far = np.geomspace(dma.approx_distance, min(0.98 * r_lim0, 150.0), 10)
    g_minus, g_plus = _gains_at_limits(dma, far, kappa)
    assert np.max(np.abs(g_minus - kappa)) < 0.02
    assert np.nanmax(np.abs(g_plus - kappa)) < 0.02
    near = np.geomspace(3.0, dma.approx_distance, 10)
    g_minus, g_plus = _gains_at_limits(dma, near, kappa)
    assert np.min(g_minus) >= kappa - 0.02 and np.nanmin(g_plus) >= kappa - 0.02
    # ... and it really is conservative there, not merely tight
    if kappa <= 0.9:
        assert np.max(g_minus) > kappa + 0.02


def test_brute_force_limits_agree_with_the_closed_form(centred):
    r = np.array([4.0, 15.0])
    minus, plus = nfsim.depth_limits(centred, r, 0.5)
    em, ep = nfsim.depth_limits_exact(centred, r, np.pi / 3, 0.5)
    np.testing.assert_allclose(em, minus, rtol=0.03)
    np.testing.assert_allclose(ep, plus, rtol=0.03)
    g = nfsim.relative_gain(centred, r, np.pi / 3, r - em, np.pi / 3)
    np.testing.assert_allclose(g, 0.5, atol=1e-8)
    _, ep_far = nfsim.depth_limits_exact(centred, 40.0, np.pi / 3, 0.5)
    assert np.isinf(ep_far)  # beyond r_lim,50 = 28.5 m the gain never falls to 0.5 going outwards


def test_k_factor_is_a_small_correction_of_i(dma):
    x = np.linspace(0, 2.5, 20)
    k = nfsim.range_correlation_factor(dma, x, np.pi / 2)
    i = nfsim.range_correlation(dma, x)
    assert np.all(k <= i) and np.max(i - k) < 1e-6  # footnote of Statement 1: the phi term -> 0


# --- microstrip losses -----------------------------------------------------------------------

def _element_sum(dma, x):
    ne = dma.n_elements
    u = np.arange(ne) / (ne - 1)
    q = dma.height / dma.strip_length
    w = np.exp(-dma.attenuation * dma.strip_length * u)
    return np.abs((w * np.exp(0.5j * np.pi * (x[:, None] * (u + q)) ** 2)).sum(1)) / w.sum()


@pytest.mark.parametrize("alpha", [0.7381, 0.8629, 3.0])
@pytest.mark.parametrize("ne, z0", [(200, None), (200, 1.0), (1000, None), (5000, 1.0)])
def test_lossy_i_matches_direct_summation_over_tapered_elements(alpha, ne, z0):
    dma = nfsim.DMA(n_elements=ne, attenuation=alpha)
    dma = dma.centred() if z0 is None else dma
    x = np.linspace(0, 8, 161)
    direct = _element_sum(dma, x)
    # the midpoint-corrected strip is within 1e-3 of the element sum for every Ne
    assert np.max(np.abs(nfsim.range_correlation(dma, x, discrete=True) - direct)) < 1e-3
    # The chapter's continuous strip differs by O(1/Ne) (measured 7.6e-3 at Ne = 200, centred, lossy):
    # Euler-Maclaurin end corrections of at most (1 + e^-w)/2 on numerator and denominator.
    w = alpha * dma.strip_length
    bound = (1 + np.exp(-w)) / ((ne - 1) * (-np.expm1(-w) / w))
    assert np.max(np.abs(nfsim.range_correlation(dma, x) - direct)) < bound


@pytest.mark.parametrize("alpha", [0.7381, 20.0])
def test_lossy_i_matches_fine_quadrature(alpha):
    dma = nfsim.DMA(n_elements=2000, attenuation=alpha).centred()
    w = alpha * dma.strip_length
    u = np.linspace(0, 1, 400001)
    taper = np.exp(-w * u)
    for x in (0.01, 0.5, 2.0, 7.0):
        ref = abs(integrate.trapezoid(taper * np.exp(0.5j * np.pi * (x * (u - 0.5)) ** 2), u)) / integrate.trapezoid(taper, u)
        assert float(nfsim.range_correlation(dma, x)) == pytest.approx(ref, abs=1e-7)


def test_alpha_to_zero_gives_the_lossless_forms(centred):
    x = np.linspace(0, 6, 61)
    lossless = nfsim.range_correlation(centred, x)
    # alpha = 0 is the lossless value exactly
    np.testing.assert_array_equal(nfsim.range_correlation(centred, x, attenuation=0.0), lossless)
    for alpha in (1e-4, 1e-7):
        assert np.max(np.abs(nfsim.range_correlation(centred, x, attenuation=alpha) - lossless)) < 2 * alpha
    m0, p0 = nfsim.depth_limits(centred, 20.0, 0.5)
    m1, p1 = nfsim.depth_limits(centred.replace(attenuation=1e-7), 20.0, 0.5)
    assert m1 == pytest.approx(m0, rel=1e-6) and p1 == pytest.approx(p0, rel=1e-6)
    assert nfsim.depth_limits(centred.replace(attenuation=0.0), 20.0, 0.5) == (m0, p0)


@pytest.mark.parametrize("alpha", [0.7381, 0.8629])
@pytest.mark.parametrize("ne", [200, 1000, 2000])
def test_lossy_closed_form_limits_match_brute_force_on_the_lossy_array(alpha, ne):
    # Fig. 'Dr limits with attenuation': r = 28 m, phi = pi/4, z0 = -(Ne-1) d_e / 2, kappa = 0.5
    dma = nfsim.DMA(n_elements=ne, attenuation=alpha).centred()
    r = 28.0
    minus, plus = nfsim.depth_limits(dma, r, 0.5)
    em, ep = nfsim.depth_limits_exact(dma, r, np.pi / 4, 0.5)
    assert float(em) == pytest.approx(float(minus), rel=0.03)
    if r <= 0.5 * float(nfsim.focus_limit_range(dma, 0.5)):
        assert float(ep) == pytest.approx(float(plus), rel=0.03)


def test_attenuation_onset_element_counts():
    # w = 0.5 Ne d_e alpha reaches 3.1 at Ne = 6.2 / (d_e alpha)
    assert nfsim.attenuation_onset_elements(0.7381, 0.005) == 1680  # Duroid 5880, as the chapter says
    # RO 3003: the chapter prints 1432; alpha = 0.8629 1/m gives 1437 (1432 would need alpha = 0.8659)
    assert nfsim.attenuation_onset_elements(0.8629, 0.005) == 1437
