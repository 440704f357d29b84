"""The hybrid beam sweep (nfsim.algorithms.codebook, nfsim.algorithms.sweep), chapter Sec. 4.2.1 and Alg. 2 steps 4-11.

Reference behaviour: eqs. (Q_r), (v_phi), (P_matrix), (DMA_UE); NOTES.md "The analog combiner of
eq. (Q_r)" (the r = 5 m measurement) and "Receive noise". Numbers quoted in comments were
measured with the default DMA (z0 = 1 m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import nfsim
from nfsim.algorithms.codebook import COMBINERS

DMA0 = nfsim.DMA()


def _disk_point(rng, r_hat, phi_hat, radius):
    """One point uniform in the circle, in the half plane y > 0."""
    while True:
        rad, th = radius * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        x = r_hat * np.cos(phi_hat) + rad * np.cos(th)
        y = r_hat * np.sin(phi_hat) + rad * np.sin(th)
        if y > 0:
            return float(np.hypot(x, y)), float(np.arctan2(y, x))


def _exact_gains(dma, r, phi, points):
    """|a^H(ue) a(point)|^2 / N^2 for UE positions (P,) against grid points (K, 2): (P, K)."""
    a = nfsim.focusing_vector(dma, points[:, 0], points[:, 1])
    u = nfsim.focusing_vector(dma, np.atleast_1d(r), np.atleast_1d(phi))
    return np.abs(np.conj(u) @ a.T) ** 2 / dma.n_total**2


def _tracker_circle(r0, phi_hat):
    """The area of interest of Alg. 2: centre [r(r0), phi_hat], radius c_50 (1 + e_c), e_c = 1.5."""
    r = float(DMA0.r_from_r0(r0))
    return r, phi_hat, 2.5 * float(nfsim.coherence_distance(DMA0, r, phi_hat, 0.5))


# -- combiners: sign conventions and identities -----------------------------------------------------
def test_fresnel_combiner_is_half_the_fresnel_focusing_vector():
    # Footnote to eq. (v_phi): without microstrip propagation, v_phi^H Qbar_r^H = 0.5 a^H(r, phi).
    # Qbar^H = e^{j beta rho} (-j + e^{j(k F - beta rho)}) / 2: removing the Lorentzian offset
    # -j e^{j beta rho} / 2 must leave exactly 0.5 conj(a_Fresnel) (up to a phase common to all
    # elements). A sign error in beta rho or in P_m leaves a residual phase along every strip.
    k = DMA0.wavenumber
    for r, phi in ((5.0, 1.1), (20.0, np.pi / 2), (45.0, 2.5)):
        qbar = nfsim.analog_combiner(DMA0, r, combiner="fresnel").reshape(DMA0.n_microstrips, -1)
        v = nfsim.digital_combiner(DMA0, r, phi, combiner="fresnel")
        beta_rho = DMA0.microstrip_wavenumber * np.arange(DMA0.n_elements) * DMA0.element_spacing
        phase_part = np.conj(qbar) + 0.5j * np.exp(1j * beta_rho)
        combined = (np.conj(v)[:, None] * phase_part).ravel()
        a = nfsim.focusing_vector(DMA0, r, phi, approximation="fresnel")
        ratio = combined / (0.5 * np.conj(a))
        np.testing.assert_allclose(ratio, ratio[0], rtol=0, atol=1e-9)
        assert abs(ratio[0]) == pytest.approx(1.0)
        # the common phase is exp(-jk(r + z0^2 / (2r))), the part of the Fresnel distance without i or n
        assert np.angle(ratio[0] * np.exp(1j * k * (r + DMA0.height**2 / (2 * r)))) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("combiner", COMBINERS)
def test_combined_response_is_coherent_on_the_los(combiner):
    # v^H Qbar^H h for h = a(r, phi): close to N / 2 when the combiners aim at (r, phi); the
    # Lorentzian offset adds a small incoherent term. Measured |.| / (N/2) in 0.99..1.01 at 20 m.
    r, phi = 20.0, 1.2
    qbar = nfsim.analog_combiner(DMA0, r, combiner=combiner, phi_centre=phi).reshape(DMA0.n_microstrips, -1)
    v = nfsim.digital_combiner(DMA0, r, phi, combiner=combiner, phi_centre=phi)
    a = nfsim.focusing_vector(DMA0, r, phi).reshape(DMA0.n_microstrips, -1)
    y = np.sum(np.conj(qbar) * a, axis=1)
    assert abs(np.vdot(v, y)) / (DMA0.n_total / 2) == pytest.approx(1.0, abs=0.02)
    # and no more than a sidelobe a few beam widths away in azimuth (Dirichlet kernel: 0.22 here)
    v_off = nfsim.digital_combiner(DMA0, r, phi + 0.3, combiner=combiner, phi_centre=phi)
    assert abs(np.vdot(v_off, y)) / (DMA0.n_total / 2) < 0.25


def test_centred_combiner_at_its_centre_is_the_exact_focusing_vector():
    r, phi = 7.0, 0.9
    qbar = nfsim.analog_combiner(DMA0, r, combiner="centred", phi_centre=phi).reshape(DMA0.n_microstrips, -1)
    v = nfsim.digital_combiner(DMA0, r, phi, combiner="centred", phi_centre=phi)
    np.testing.assert_allclose(v, 1.0)
    beta_rho = DMA0.microstrip_wavenumber * np.arange(DMA0.n_elements) * DMA0.element_spacing
    phase_part = (np.conj(qbar) + 0.5j * np.exp(1j * beta_rho)).ravel()
    np.testing.assert_allclose(phase_part, 0.5 * np.conj(nfsim.focusing_vector(DMA0, r, phi)), atol=1e-12)


def test_microstrip_losses_taper_the_combiner():
    lossy = DMA0.replace(attenuation=0.8)
    q = nfsim.analog_combiner(lossy, 10.0, combiner="exact")
    q0 = nfsim.analog_combiner(DMA0, 10.0, combiner="exact")
    np.testing.assert_allclose(q, q0 * lossy.amplitude_taper, rtol=1e-12)


# -- NOTES.md: why the default is not the published combiner ---------------------------------------------
def _power_peak(combiner, r_ue, phi, r_scan):
    h = nfsim.los_channel(DMA0, r_ue, phi).reshape(DMA0.n_microstrips, -1)
    qbar = nfsim.analog_combiner(DMA0, r_scan, combiner=combiner, phi_centre=phi)
    y = np.einsum("sin,in->si", np.conj(qbar.reshape(r_scan.size, DMA0.n_microstrips, -1)), h)
    v = nfsim.digital_combiner(DMA0, r_scan, phi, combiner=combiner, phi_centre=phi)
    power = np.abs(np.sum(np.conj(v) * y, axis=1)) ** 2
    best = float(r_scan[np.argmax(power)])
    return best, float(nfsim.relative_gain(DMA0, r_ue, phi, best, phi))


def test_notes_measurement_fresnel_combiner_is_biased_at_5_m():
    # NOTES.md: UE at r = 5 m (broadside): the Fresnel sweep peaks at 5.235 m and a beam there keeps
    # 3 % of the gain; the exact vertical path peaks at 5.000 m, gain 1.0; at 15 m they agree.
    # Measured here (step 0.25 mm): Fresnel 5.2350 m / 0.030; exact 5.0005 m / 0.99995;
    # centred 5.0005 m / 0.99995; at 15 m Fresnel 15.085 m / 0.990, exact 14.987 m / 0.9998.
    scan = np.arange(4.9, 5.4, 2.5e-4)
    best, gain = _power_peak("fresnel", 5.0, np.pi / 2, scan)
    assert best == pytest.approx(5.235, abs=1e-3) and gain == pytest.approx(0.03, abs=0.005)
    for combiner in ("exact", "centred"):
        best, gain = _power_peak(combiner, 5.0, np.pi / 2, scan)
        assert abs(best - 5.0) < 2e-3 and gain > 0.999
    scan = np.arange(14.8, 15.3, 1e-3)
    f_best, f_gain = _power_peak("fresnel", 15.0, np.pi / 2, scan)
    e_best, e_gain = _power_peak("exact", 15.0, np.pi / 2, scan)
    assert 0.98 < f_gain < 0.995 and e_gain > 0.999


def _on_grid_misses(combiner, r0):
    """UE placed on each kept point of five tracker grids: how many points the noiseless sweep misses."""
    misses = total = 0
    for phi_hat in (0.4, 1.0, np.pi / 2, 2.2, 2.8):
        g = nfsim.polar_grid(DMA0, *_tracker_circle(r0, phi_hat), 0.99)
        h = nfsim.los_channel(DMA0, g.points[:, 0], g.points[:, 1])
        est = nfsim.sweep(DMA0, g, h, noise_dbm=None, rng=np.random.default_rng(0), combiner=combiner)
        misses += int(np.sum(est.point_index != np.arange(g.n_points)))
        total += g.n_points
    return misses, total


@pytest.mark.parametrize("r0", [5.0, 15.0, 25.0, 35.0, 45.0])
def test_planted_ue_on_a_grid_point_is_recovered(r0):
    # Default combiner ("centred"): measured 0 misses of 291 / 631 / 949 / 1217 / 1240 points.
    misses, total = _on_grid_misses("centred", r0)
    assert misses == 0, (misses, total)


def test_default_combiner_chosen_by_measurement():
    # Same planted test with the other two combiners: measured misses at r0 = 5 m: "exact" vertical
    # path 137 / 291 (its analog part ignores that each element sees the UE at its own elevation,
    # which couples cos(phi) with the element height: wrong off broadside at short range), the
    # published "fresnel" 285 / 291; at 10 m 36 and 446 of 456; from 25 m on both miss none.
    assert nfsim.sweep.__kwdefaults__["combiner"] == "centred"
    assert _on_grid_misses("exact", 5.0)[0] > 50
    assert _on_grid_misses("fresnel", 5.0)[0] > 200
    assert _on_grid_misses("exact", 45.0)[0] == 0 and _on_grid_misses("fresnel", 45.0)[0] == 0


# -- the estimator tests ----------------------------------------------------------------------------
@pytest.mark.xfail(strict=True, reason=(
    "measured (this test): the noiseless sweep misses the best kept point for 12 / 6 / 4 of 200 UE "
    "positions at r0 = 5 / 15 / 45 m, all near-ties (best and runner-up within 1.3 % in exact gain; the "
    "returned point keeps >= 0.986 of the best). Cause: the Lorentzian offset j/2 of every weight q "
    "leaks -j/2 sum_n e^{j beta rho} h_n into each RF chain, the same at every level (~1 % of the "
    "coherent part); with the offset removed, 1 miss in 200 (a 1e-4 tie from the per-element path loss)."))
def test_noiseless_sweep_returns_the_best_kept_point():
    rng = np.random.default_rng(21)
    for r0 in (5.0, 15.0, 45.0):
        for phi_hat in (0.4, 1.0, np.pi / 2, 2.2, 2.8):
            r_hat, phi_c, radius = _tracker_circle(r0, phi_hat)
            g = nfsim.polar_grid(DMA0, r_hat, phi_c, radius, 0.99)
            ue = np.array([_disk_point(rng, r_hat, phi_c, radius) for _ in range(40)])
            h = nfsim.los_channel(DMA0, ue[:, 0], ue[:, 1])
            est = nfsim.sweep(DMA0, g, h, noise_dbm=None, rng=rng)
            best = _exact_gains(DMA0, ue[:, 0], ue[:, 1], g.points).argmax(axis=1)
            np.testing.assert_array_equal(est.point_index, best)


@pytest.mark.parametrize("r0, trials", [(5.0, 200), (45.0, 600)])
def test_noisy_sweep_with_a_scatterer_keeps_99_percent_of_the_best(r0, trials):
    # Chapter SNRs (23 dB at 5 m, 4 dB at 45 m; P_u = 5 dBm, sigma^2 = -94 dBm, N_p = 200), one
    # scatterer uniform in the circle (g of eq. TX_to_UE_channel), the tracker's circle (radius
    # (1 + e_c) c_50), phi_hat ~ U(0.2, pi - 0.2), UE uniform in the circle. Criterion of the
    # issue: gain >= 0.99 x the best kept point's in >= 95 % of the trials. Measured rates over
    # 1000 trials: 1.000 at 5 m, 0.965 +- 0.006 at 45 m (0.99 with radius c_50, 0.983 without the
    # Lorentzian offset). At 45 m the averaged noise (M ~ 14 pilots per level) moves the scores by
    # ~1 %, the gap between neighbouring points. With a true rate of 0.965, 200 trials fall below
    # 0.95 for about one seed in six (this seed: 0.945 over its first 200), so at 45 m the test
    # runs 600 trials (0.95 is then 2 standard deviations below the rate; this seed: 0.958).
    rng = np.random.default_rng(2024)
    ratios = []
    for _ in range(trials):
        r_hat, phi_hat, radius = _tracker_circle(r0, rng.uniform(0.2, np.pi - 0.2))
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, 0.99)
        ue, sc = _disk_point(rng, r_hat, phi_hat, radius), _disk_point(rng, r_hat, phi_hat, radius)
        h = nfsim.channel(DMA0, *ue, [sc], rng=rng)
        est = nfsim.sweep(DMA0, g, h, pilots=200, tx_power_dbm=5.0, noise_dbm=-94.0, rng=rng)
        gains = _exact_gains(DMA0, ue[0], ue[1], g.points)[0]
        ratios.append(gains[est.point_index] / gains.max())
    ratios = np.array(ratios)
    assert np.mean(ratios >= 0.99) >= 0.95, (np.mean(ratios >= 0.99), ratios.min())


@pytest.mark.slow
def test_noisy_sweep_rate_at_45_m_over_many_trials():
    # The criterion over 2000 trials (standard error ~0.0044). Measured: 0.9595 (this seed);
    # with 1000 other trials 0.965. The rate meets 0.95 but only by ~2 standard errors: a 99 %
    # lower confidence bound (0.949) would not clear it, so the margin is reported, not claimed.
    rng = np.random.default_rng(77)
    hits = 0
    n = 2000
    for _ in range(n):
        r_hat, phi_hat, radius = _tracker_circle(45.0, rng.uniform(0.2, np.pi - 0.2))
        g = nfsim.polar_grid(DMA0, r_hat, phi_hat, radius, 0.99)
        ue, sc = _disk_point(rng, r_hat, phi_hat, radius), _disk_point(rng, r_hat, phi_hat, radius)
        est = nfsim.sweep(DMA0, g, nfsim.channel(DMA0, *ue, [sc], rng=rng), rng=rng)
        gains = _exact_gains(DMA0, ue[0], ue[1], g.points)[0]
        hits += gains[est.point_index] >= 0.99 * gains.max()
    p = hits / n
    assert p >= 0.95, p


# -- Alg. 2 bookkeeping, brute force ---------------------------------------------------------------------
def test_sweep_matches_explicit_matrices():
    # Build Qbar_r as the full N x N_m block-diagonal matrix and compute v^H Qbar^H h by hand.
    rng = np.random.default_rng(31)
    dma = nfsim.DMA(n_microstrips=4, n_elements=30)
    g = nfsim.polar_grid(dma, 10.0, 1.3, 1.0, 0.99)
    assert g.S_r >= 3
    h = nfsim.channel(dma, 9.6, 1.25, [(10.3, 1.4)], rng=rng)
    est = nfsim.sweep(dma, g, h, pilots=64, noise_dbm=None, rng=rng)
    x_u = np.sqrt(nfsim.dbm_to_watt(5.0))
    scores = np.empty(g.n_points)
    for k, ((r, phi), s) in enumerate(zip(g.points, g.level_index)):
        flat = nfsim.analog_combiner(dma, g.ranges[s], phi_centre=g.centre[1])
        Q = np.zeros((dma.n_total, dma.n_microstrips), complex)
        for i in range(dma.n_microstrips):
            Q[i * dma.n_elements:(i + 1) * dma.n_elements, i] = flat[i * dma.n_elements:(i + 1) * dma.n_elements]
        v = nfsim.digital_combiner(dma, r, phi, phi_centre=g.centre[1])
        scores[k] = abs(np.vdot(v, Q.conj().T @ h * x_u)) ** 2
    np.testing.assert_allclose(est.scores, scores, rtol=1e-10)
    for s in range(g.S_r):
        on = np.nonzero(g.level_index == s)[0]
        j = on[np.argmax(scores[on])]
        assert est.level_gains[s] == pytest.approx(scores[j], rel=1e-10)
        np.testing.assert_allclose(est.level_best[s], g.points[j])
    s_max = int(np.argmax(est.level_gains))
    assert (est.r, est.phi) == tuple(est.level_best[s_max]) and est.level == s_max
    assert est.pilots_per_level == 64 // g.S_r and est.pilots_used == est.pilots_per_level * g.S_r


def test_batch_codebook_and_single_calls_agree():
    rng = np.random.default_rng(41)
    g = nfsim.polar_grid(DMA0, 25.0, 1.2, 3.0, 0.99)
    ue = np.array([_disk_point(rng, 25.0, 1.2, 3.0) for _ in range(6)])
    h = nfsim.los_channel(DMA0, ue[:, 0], ue[:, 1])
    cb = nfsim.SweepCodebook(DMA0, g)
    batch = nfsim.sweep(DMA0, cb, h, noise_dbm=None, rng=rng)
    assert batch.r.shape == (6,) and batch.level_best.shape == (6, g.S_r, 2)
    for b in range(6):
        one = nfsim.sweep(DMA0, g, h[b], noise_dbm=None, rng=rng)
        assert (one.r, one.phi) == (batch.r[b], batch.phi[b])
        # rounding is relative to the sums' terms, not to a level gain that nearly cancels
        np.testing.assert_allclose(one.level_gains, batch.level_gains[b], rtol=1e-12,
                                   atol=1e-12 * float(np.max(batch.level_gains[b])))
    # with noise: the same seed gives the same draw through the codebook or the grid
    a = nfsim.sweep(DMA0, cb, h[0], rng=np.random.default_rng(5))
    b = nfsim.sweep(DMA0, g, h[0], rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.scores, b.scores)


def test_a_level_without_azimuths_reports_zero_gain():
    # Possible with rule="published" (a level's arc can fall in a gap of steps 5-6); built by hand here.
    g0 = nfsim.polar_grid(DMA0, 20.0, 1.0, 1.0, 0.99)
    idx = list(g0.level_azimuth_index)
    idx[1] = np.array([], dtype=int)
    g = nfsim.PolarGrid(g0.ranges, g0.range_regions, g0.azimuths, g0.azimuth_regions, tuple(idx), g0.centre,
                        g0.radius, g0.delta, g0.options)
    est = nfsim.sweep(DMA0, g, nfsim.los_channel(DMA0, 20.2, 1.01), noise_dbm=None, rng=np.random.default_rng(0))
    assert est.level_gains[1] == 0.0 and np.isnan(est.level_best[1, 1]) and est.level_best[1, 0] == g.ranges[1]
    assert est.level != 1 and np.all(est.level_gains[[0, 2, 3]] > 0)


def test_refined_sweep_stays_in_the_coarse_region():
    rng = np.random.default_rng(51)
    r_hat, phi_hat, radius = 30.0, 1.3, 4.0
    for _ in range(10):
        ue = _disk_point(rng, r_hat, phi_hat, radius)
        h = nfsim.los_channel(DMA0, *ue)
        est = nfsim.refined_sweep(DMA0, r_hat, phi_hat, radius, h, coarse_delta=0.5, delta=0.99, pilots=200,
                                  noise_dbm=None, rng=rng)
        coarse = est.coarse
        assert est.grid.options["mode"] == "local" and est.pilots_used <= 200
        lo, hi = est.grid.options["range_interval"]
        assert lo <= est.r <= hi
        g_fine = nfsim.relative_gain(DMA0, *ue, est.r, est.phi)
        g_coarse = nfsim.relative_gain(DMA0, *ue, coarse.r, coarse.phi)
        assert g_fine >= g_coarse  # measured: 0.981 .. 0.999 (fine) vs 0.41 .. 0.997 (coarse)


# -- noise: direct draw against explicit element noise -----------------------------------------------------
def test_direct_noise_matches_element_noise():
    # Small array (N_m = 3, N_e = 5), M = 7 pilots, 4000 bursts of noise only (h = 0), two
    # combiners. Whitened by sqrt(sigma^2 diag(Qbar^H Qbar) / M), each RF chain's averaged noise is
    # CN(0, 1). Family-wise significance alpha = 1e-3, Bonferroni over all checks: two-sample KS on
    # real and imaginary parts, chi-square on the power of each chain (both draws), the mean, and the
    # cross-correlation of chains (zero: Qbar^H Qbar is diagonal).
    dma = nfsim.DMA(n_microstrips=3, n_elements=5)
    m, n, sigma2_dbm = 7, 4000, -94.0
    sigma2 = float(nfsim.dbm_to_watt(sigma2_dbm))
    g = nfsim.polar_grid(dma, 0.4, 1.2, 0.2, 0.9, min_range=0.05)
    cb = nfsim.SweepCodebook(dma, g)
    h = np.zeros((n, dma.n_total), complex)
    direct = cb.received(h, pilots_per_level=m, noise_dbm=sigma2_dbm, rng=np.random.default_rng(1))
    elements = cb.received(h, pilots_per_level=m, noise_dbm=sigma2_dbm, rng=np.random.default_rng(2), noise="elements")
    scale = np.sqrt(sigma2 * cb.noise_power / m)  # (S_r, N_m)
    zd, ze = direct / scale, elements / scale  # (n, S_r, N_m)
    chains = zd.shape[1] * zd.shape[2]
    n_tests = chains * 2 + chains * 2 + 2 + chains * (chains - 1) // 2
    alpha = 1e-3 / n_tests
    pvals = []
    for part in (np.real, np.imag):
        for a, b in zip(part(zd).reshape(n, -1).T, part(ze).reshape(n, -1).T):
            pvals.append(stats.ks_2samp(a, b).pvalue)
    for z in (zd, ze):
        power = 2 * np.sum(np.abs(z.reshape(n, -1)) ** 2, axis=0)  # ~ chi^2(2n) per chain
        cdf = stats.chi2.cdf(power, 2 * n)
        pvals += list(2 * np.minimum(cdf, 1 - cdf))
        mean_stat = 2 * n * np.sum(np.abs(z.reshape(n, -1).mean(axis=0)) ** 2)  # ~ chi^2(2 chains)
        pvals.append(stats.chi2.sf(mean_stat, 2 * chains))
    flat = ze.reshape(n, -1)
    for i in range(chains):
        for j in range(i + 1, chains):
            rho = np.vdot(flat[:, i], flat[:, j]) / n  # ~ CN(0, 1/n): 2 n |rho|^2 ~ chi^2(2)
            pvals.append(stats.chi2.sf(2 * n * abs(rho) ** 2, 2))
    assert len(pvals) == n_tests
    assert min(pvals) > alpha, min(pvals)
    # the test has power: a 10 % error in the direct draw's variance is rejected
    wrong = 2 * np.sum(np.abs((direct * np.sqrt(1.1) / scale).reshape(n, -1)) ** 2, axis=0)
    assert np.min(stats.chi2.sf(wrong, 2 * n)) < alpha


def test_noise_scales_with_sigma_over_m():
    # ybar - Qbar^H h x_u has per-chain variance sigma^2 diag(Qbar^H Qbar) / M (seeded, 20000 draws, 3 sigma)
    g = nfsim.polar_grid(DMA0, 20.0, 1.0, 0.5, 0.99)
    cb = nfsim.SweepCodebook(DMA0, g)
    h = np.broadcast_to(nfsim.los_channel(DMA0, 20.0, 1.0), (20000, DMA0.n_total))
    y = cb.received(h, pilots_per_level=9, noise_dbm=-90.0, rng=np.random.default_rng(3))
    clean = cb.noiseless(h[0]) * np.sqrt(nfsim.dbm_to_watt(5.0))
    var = np.mean(np.abs(y - clean) ** 2, axis=0)
    want = nfsim.dbm_to_watt(-90.0) * cb.noise_power / 9
    np.testing.assert_allclose(var / want, 1.0, atol=3 * np.sqrt(1 / 20000))


# -- bad input --------------------------------------------------------------------------------------------
def test_pilots_fewer_than_radial_levels_are_refused():
    g = nfsim.polar_grid(DMA0, 5.0, 1.0, 0.2, 0.99)
    h = nfsim.los_channel(DMA0, 5.0, 1.0)
    with pytest.raises(ValueError) as err:
        nfsim.sweep(DMA0, g, h, pilots=g.S_r - 1, rng=np.random.default_rng(0))
    msg = str(err.value)
    assert "'pilots'" in msg and f"S_r = {g.S_r}" in msg and f"(got {g.S_r - 1})" in msg
    est = nfsim.sweep(DMA0, g, h, pilots=g.S_r, rng=np.random.default_rng(0))
    assert est.pilots_per_level == 1


@pytest.mark.parametrize("kwargs, field", [
    ({"combiner": "ideal"}, "combiner"),
    ({"noise": "white"}, "noise"),
    ({"pilots": 0}, "pilots"),
    ({"tx_power_dbm": float("nan")}, "tx_power_dbm"),
])
def test_bad_sweep_options(kwargs, field):
    g = nfsim.polar_grid(DMA0, 20.0, 1.0, 0.5, 0.99)
    h = nfsim.los_channel(DMA0, 20.0, 1.0)
    with pytest.raises(ValueError, match=f"'{field}'"):
        nfsim.sweep(DMA0, g, h, rng=np.random.default_rng(0), **kwargs)


def test_bad_channel_and_rng():
    g = nfsim.polar_grid(DMA0, 20.0, 1.0, 0.5, 0.99)
    with pytest.raises(ValueError, match="'channel'"):
        nfsim.sweep(DMA0, g, np.ones(10, complex), rng=np.random.default_rng(0))
    h = nfsim.los_channel(DMA0, 20.0, 1.0)
    h[3] = np.nan
    with pytest.raises(ValueError, match="'channel'"):
        nfsim.sweep(DMA0, g, h, rng=np.random.default_rng(0))
    with pytest.raises(TypeError, match="'rng'"):
        nfsim.sweep(DMA0, g, nfsim.los_channel(DMA0, 20.0, 1.0), rng=None)


# -- off-grid refinement (issue 12) ------------------------------------------------------------------
@pytest.mark.parametrize("r0, shrink", [(5.0, 5.0), (25.0, 5.0), (45.0, 3.0)])
def test_offgrid_refinement_recovers_planted_ues_between_grid_points(r0, shrink):
    # UEs planted at random between the grid points of tracker-sized circles, high SNR: the refined
    # estimate is several times closer than the grid point, and never worse than half a cell
    rng = np.random.default_rng(int(r0))
    plan = nfsim.SweepPlan(DMA0, pilots=200, tx_power_dbm=60.0)
    grid_err, ref_err = [], []
    for _ in range(60):
        r = float(DMA0.r_from_r0(r0))
        phi = float(rng.uniform(0.8, 2.3))
        c = 2.5 * float(nfsim.coherence_distance(DMA0, r, phi, 0.5))
        g = nfsim.polar_grid(DMA0, r, phi, c, 0.99)
        rho, ang = 0.5 * c * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        x, y = r * math.cos(phi) + rho * math.cos(ang), r * math.sin(phi) + rho * math.sin(ang)
        h = nfsim.channel(DMA0, math.hypot(x, y), math.atan2(y, x))
        seed = int(rng.integers(1 << 30))
        for refine, store in ((False, grid_err), (True, ref_err)):
            rh, ph, _ = plan(g, h, rng=np.random.default_rng(seed), refine=refine)
            store.append(math.hypot(rh * math.cos(ph) - x, rh * math.sin(ph) - y))
        # the public sweep refines the same way, with the same draw
        est = nfsim.sweep(DMA0, g, h, tx_power_dbm=60.0, rng=np.random.default_rng(seed), refine=True)
        assert (est.r, est.phi) == plan(g, h, rng=np.random.default_rng(seed), refine=True)[:2]
    assert np.mean(ref_err) * shrink < np.mean(grid_err), (np.mean(ref_err), np.mean(grid_err))


def test_offgrid_refinement_keeps_the_grid_value_without_neighbours():
    g = nfsim.polar_grid(DMA0, 20.0, 1.2, 1e-6, 0.99)  # one point
    assert g.n_points == 1
    from nfsim.algorithms.codebook import refine_offgrid

    assert refine_offgrid(g, np.array([1.0]), 0) == (float(g.points[0, 0]), float(g.points[0, 1]))
    with pytest.raises(ValueError, match="'refine' must be False for a batch"):
        nfsim.sweep(DMA0, g, np.ones((2, DMA0.n_total), dtype=complex), rng=np.random.default_rng(0), refine=True)
