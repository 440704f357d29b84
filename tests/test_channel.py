import numpy as np
import pytest
from scipy import stats

import nfsim
from conftest import brute_gain


def test_exact_distances_match_element_coordinates(dma):
    pos = dma.element_positions
    r, phi = 7.3, 1.1
    ue = np.array([r * np.cos(phi), r * np.sin(phi), 0.0])
    np.testing.assert_allclose(nfsim.element_distances(dma, r, phi), np.linalg.norm(pos - ue, axis=1), rtol=1e-14)


def test_fresnel_phase_error_bound_at_r_appr(dma):
    # eq. (r_bound): for r >= r_appr the Fresnel phase error stays below pi/8 at phi = pi/2
    k = dma.wavenumber
    err = k * np.abs(nfsim.element_distances(dma, dma.approx_range, np.pi / 2) - nfsim.fresnel_distances(dma, dma.approx_range, np.pi / 2))
    assert err.max() <= np.pi / 8
    err_near = k * np.abs(nfsim.element_distances(dma, 3.0, np.pi / 2) - nfsim.fresnel_distances(dma, 3.0, np.pi / 2))
    assert err_near.max() > np.pi / 8  # and the bound is not vacuous: it fails well inside r_appr


def test_fresnel_distance_converges_to_exact_far_away(dma):
    # the neglected terms fall at least as 1/r^2
    err = [np.abs(nfsim.element_distances(dma, r, 0.7) - nfsim.fresnel_distances(dma, r, 0.7)).max() for r in (50.0, 500.0)]
    assert err[1] < err[0] / 90


def test_focusing_vector_and_los_channel(dma):
    r, phi = 12.0, 2.0
    a = nfsim.focusing_vector(dma, r, phi)
    d = nfsim.element_distances(dma, r, phi)
    np.testing.assert_allclose(a, np.exp(-2j * np.pi * d / dma.wavelength))
    h = nfsim.los_channel(dma, r, phi)
    np.testing.assert_allclose(h, dma.wavelength / (4 * np.pi * d) * a)
    # radiative near field: path loss nearly constant over the aperture (Sec. 2.2)
    r0 = float(dma.r0_from_r(r))
    np.testing.assert_allclose(np.abs(h), dma.wavelength / (4 * np.pi * r0), rtol=0.01)


@pytest.mark.parametrize("p, q", [((5.0, 1.2), (5.07, 1.25)), ((25.0, 0.4), (23.0, 0.41)), ((3.0, 2.9), (3.0, 2.8))])
def test_relative_gain_equals_brute_force(dma, p, q):
    assert float(nfsim.relative_gain(dma, *p, *q)) == pytest.approx(brute_gain(dma, p, q), abs=1e-12)


def test_relative_gain_broadcasts_points_against_beams(dma):
    r = np.array([4.0, 9.0, 20.0])
    phi = np.array([0.5, 1.5, 2.5])
    r_hat = np.array([4.1, 19.0])
    phi_hat = np.array([0.52, 2.49])
    g = nfsim.relative_gain(dma, r[:, None], phi[:, None], r_hat[None, :], phi_hat[None, :])
    assert g.shape == (3, 2)
    for i in range(3):
        for j in range(2):
            assert g[i, j] == pytest.approx(brute_gain(dma, (r[i], phi[i]), (r_hat[j], phi_hat[j])), abs=1e-12)
    np.testing.assert_allclose(nfsim.relative_gain(dma, r, phi, r, phi), 1.0, atol=1e-12)


def test_lossy_relative_gain_is_tapered_and_normalised():
    dma = nfsim.DMA(attenuation=0.8)
    p, q = (6.0, 1.0), (6.2, 1.02)
    w = np.exp(-0.8 * dma.feed_distance)
    assert float(nfsim.relative_gain(dma, *p, *q)) == pytest.approx(brute_gain(dma, p, q, w), abs=1e-12)
    assert float(nfsim.relative_gain(dma, *p, *p)) == pytest.approx(1.0)


def test_microstrip_propagation_lossless_and_lossy():
    dma = nfsim.DMA(attenuation=0.7381, relative_permittivity=3.0)
    p = nfsim.microstrip_propagation(dma)
    rho = dma.feed_distance
    np.testing.assert_allclose(p, np.exp(-(0.7381 + 1j * 2 * np.pi / 0.01 * np.sqrt(3.0)) * rho))
    np.testing.assert_allclose(np.abs(nfsim.microstrip_propagation(dma, lossy=False)), 1.0)


def test_analog_weights_are_lorentzian_and_beamformer_matches_the_closed_form(dma):
    r, phi, power = 9.0, 1.3, 2.0
    q = nfsim.analog_weights(dma, r, phi)
    # every weight lies on the Lorentzian circle |q sqrt(Ne) - j/2| = 1/2 (eq. Q_matrix)
    np.testing.assert_allclose(np.abs(q * np.sqrt(dma.n_elements) - 0.5j), 0.5, rtol=1e-12)
    x = nfsim.hybrid_beamformer(dma, r, phi, power=power)
    a = nfsim.focusing_vector(dma, r, phi)
    closed = 0.5 * np.sqrt(power / dma.n_total) * (a + 1j * np.exp(-1j * dma.microstrip_wavenumber * dma.feed_distance))
    np.testing.assert_allclose(x, closed, atol=1e-14)  # eq. (Hybrid Analog and Digital Config)
    g = float(nfsim.beamforming_gain(dma, x, r, phi))
    g_opt = nfsim.optimal_gain(dma, power=power)
    assert g_opt == pytest.approx(0.25 * power * dma.n_total)
    # the e^{-j beta rho} term adds only an incoherent O(sqrt N) part
    assert abs(g / g_opt - 1) < 4 / np.sqrt(dma.n_total)
    # a beam focused elsewhere reproduces the relative gain up to that same small term
    g_mis = float(nfsim.beamforming_gain(dma, nfsim.hybrid_beamformer(dma, 9.4, 1.31, power=power), r, phi))
    assert g_mis / g_opt == pytest.approx(float(nfsim.relative_gain(dma, r, phi, 9.4, 1.31)), abs=4 / np.sqrt(dma.n_total))


def test_scatterer_term_magnitude_and_uniform_reflection_phase(dma):
    rng = np.random.default_rng(7)
    r, phi, sr, sphi = 10.0, 1.2, 10.5, 1.25
    h = nfsim.scatterer_channel(dma, r, phi, np.full(400, sr), np.full(400, sphi), rng=rng)
    d = np.hypot(r * np.cos(phi) - sr * np.cos(sphi), r * np.sin(phi) - sr * np.sin(sphi))
    los_s = nfsim.los_channel(dma, sr, sphi)
    g = h[:, 0] / los_s[0]
    np.testing.assert_allclose(np.abs(g), dma.wavelength / (4 * np.pi * d))
    # g = e^{-jw} e^{-jk d} lambda / (4 pi d): recover w and test it is U(-pi, pi) (KS, 1 % level)
    w = np.angle(g * np.exp(1j * dma.wavenumber * d))
    assert stats.kstest(w, stats.uniform(loc=-np.pi, scale=2 * np.pi).cdf).pvalue > 0.01
    # every element of one term shares the same g
    np.testing.assert_allclose(h[0] / los_s, g[0])


def test_channel_sums_los_and_scatterers(dma):
    rng1, rng2 = np.random.default_rng(3), np.random.default_rng(3)
    h = nfsim.channel(dma, 8.0, 1.0, [(8.3, 1.05)], rng=rng1)
    expected = nfsim.los_channel(dma, 8.0, 1.0) + nfsim.scatterer_channel(dma, 8.0, 1.0, 8.3, 1.05, rng=rng2)
    np.testing.assert_allclose(h, expected)
    with pytest.raises(ValueError, match="'rng'"):
        nfsim.channel(dma, 8.0, 1.0, [(8.3, 1.05)])
    with pytest.raises(TypeError, match="'rng'"):
        nfsim.scatterer_channel(dma, 8.0, 1.0, 8.3, 1.05, rng=3)


def test_phasors_are_the_exact_phasor_within_4e_12_and_reduce_cycles_exactly():
    # the kernels' phasor polynomial against 30-digit values, over raw phases of up to 10^4 cycles (a 45 m path)
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 30
    rng = np.random.default_rng(21)
    cycles = np.concatenate([rng.uniform(-0.5, 0.5, 3000), rng.uniform(-1e4, 1e4, 3000), [0.0, 0.5, -0.5, 0.25, 1e4]])
    z = nfsim.phasors(cycles)
    ref = np.array([complex(mp.cos(2 * mp.pi * mp.mpf(float(c))), -mp.sin(2 * mp.pi * mp.mpf(float(c)))) for c in cycles])
    assert np.max(np.abs(z - ref)) < 4e-12
    assert nfsim.phasors(np.array([0.0]))[0] == 1.0  # the focus itself: no phase, no error
