"""Location-division multiple access (nfsim.physics.multiuser, nfsim.algorithms.beamformers).

References: the dense complex model a^H P_m Q V of the chapter's Sec. 2.1 (eqs. (P_matrix),
(Q_matrix), (LoS_TX_to_UE_channel)) built with numpy here; the simulator's DL SNR
(nfsim/sim/results.py, "DL SNR"); Zhang et al., "Beam Focusing for Near-Field Multiuser MIMO
Communications" (IEEE TWC 2022) for the model and the sum-rate design.
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import nfsim
from nfsim import NfsimTypeError, NfsimValueError

P_DL = float(nfsim.dbm_to_watt(5.0))  # LinkConfig.dl_power_dbm
NOISE = float(nfsim.dbm_to_watt(-94.0))  # LinkConfig.noise_dbm
SMALL = dict(n_microstrips=4, n_elements=16, attenuation=5.0, relative_permittivity=3.0)
LOSSY = 0.7381  # 1/m, Duroid 5880 (chapter Fig. "Dr limits with attenuation")


# -- the dense reference -----------------------------------------------------------------------------
def dense_link(dma, element_phasors, precoder, r, phi, lorentzian):
    """H = diag(lambda / (4 pi r0_k)) A^* P_m Q (K x N_m) and S = H V with numpy's complex algebra."""
    pos = dma.element_positions
    r, phi = np.atleast_1d(r), np.atleast_1d(phi)
    users = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros_like(r)], axis=1)
    dist = np.linalg.norm(pos[None, :, :] - users[:, None, :], axis=2)  # (K, N)
    a = np.exp(-1j * dma.wavenumber * dist)
    rho = dma.feed_distance
    p_m = np.diag(np.exp(-(dma.attenuation + 1j * dma.microstrip_wavenumber) * rho))
    theta = np.angle(np.ravel(element_phasors)) + dma.microstrip_wavenumber * rho  # the chapter's theta
    lorentz = np.exp(1j * theta) if lorentzian == "chapter" else 1j + np.exp(1j * theta)
    q = 0.5 * lorentz / np.sqrt(dma.n_elements)
    big_q = np.zeros((dma.n_total, dma.n_microstrips), dtype=complex)
    for i in range(dma.n_microstrips):
        sl = slice(i * dma.n_elements, (i + 1) * dma.n_elements)
        big_q[sl, i] = q[sl]
    r0 = np.sqrt(r**2 + dma.centre_offset**2)
    h = (dma.wavelength / (4 * np.pi * r0))[:, None] * (a.conj() @ p_m @ big_q)
    return h, h @ precoder


def dense_sinr(s, noise):
    power = np.abs(s) ** 2
    signal = np.diag(power)
    return signal / (power.sum(axis=1) - signal + noise)


def simulator_snr(dma, r, phi, r_hat, phi_hat, *, tx_dbm=5.0, noise_dbm=-94.0):
    """The simulator's DL SNR: snr_db(r0) + 10 log10 G_opt(1 W) + 10 log10 g (nfsim/sim/results.py)."""
    r0 = dma.r0_from_r(r)
    g = nfsim.relative_gain(dma, r, phi, r_hat, phi_hat)
    snr = (nfsim.snr_db(dma, r0, tx_power_dbm=tx_dbm, noise_dbm=noise_dbm) + 10 * np.log10(nfsim.optimal_gain(dma))
           + 10 * np.log10(g))
    return 10 ** (snr / 10)


def random_users(rng, dma, k, r0_lo, r0_hi, phi_lo=np.pi / 3, phi_hi=2 * np.pi / 3):
    r = dma.r_from_r0(rng.uniform(r0_lo, r0_hi, k))
    return np.asarray(r, dtype=float), rng.uniform(phi_lo, phi_hi, k)


def random_beamformer(rng, dma, k, lorentzian):
    theta = rng.uniform(-np.pi, np.pi, (dma.n_microstrips, dma.n_elements))
    x = np.exp(1j * theta)
    v = rng.normal(size=(dma.n_microstrips, k)) + 1j * rng.normal(size=(dma.n_microstrips, k))
    v *= np.sqrt(P_DL / np.sum(np.abs(v) ** 2))
    return nfsim.MultiuserBeamformer(x, v, lorentzian)


# -- the model against brute force -------------------------------------------------------------------
@pytest.mark.parametrize("lorentzian", ["chapter", "exact"])
@pytest.mark.parametrize("array", ["small", "default"])
def test_effective_channel_and_sinr_match_the_dense_model(array, lorentzian):
    dma = nfsim.DMA(**SMALL) if array == "small" else nfsim.DMA(attenuation=LOSSY)
    rng = np.random.default_rng(7 if array == "small" else 8)
    k = dma.n_microstrips if array == "small" else 6
    r, phi = random_users(rng, dma, k, 1.5 if array == "small" else 4.0, 6.0 if array == "small" else 40.0)
    bf = random_beamformer(rng, dma, k, lorentzian)
    h_ref, s_ref = dense_link(dma, bf.element_phasors, bf.precoder, r, phi, lorentzian)
    h = nfsim.effective_channel(dma, bf, r, phi)
    assert h.shape == (k, dma.n_microstrips)
    assert np.max(np.abs(h - h_ref)) <= 1e-10 * np.max(np.abs(h_ref))
    plan = nfsim.UserChannels(dma, r, phi, lorentzian=lorentzian)
    s = plan.link_matrix(bf)
    assert np.max(np.abs(s - s_ref)) <= 1e-10 * np.max(np.abs(s_ref))
    sinr = nfsim.multiuser_sinr(dma, bf, r, phi, NOISE)
    np.testing.assert_allclose(sinr, dense_sinr(s_ref, NOISE), rtol=1e-9)
    theta = bf.lorentzian_phases(dma)  # the Lorentzian phases of q = 0.5 (j + e^{j theta}) / sqrt(N_e)
    assert np.all((theta >= 0) & (theta < 2 * np.pi))
    ref_theta = np.angle(bf.element_phasors) + dma.microstrip_wavenumber * dma.feed_distance.reshape(theta.shape)
    assert np.max(np.abs(np.exp(1j * theta) - np.exp(1j * ref_theta))) < 1e-11
    # the lossless, chapter-model focusing at one user reproduces the chapter's hybrid beamformer
    if array == "default" and lorentzian == "exact":
        dma0 = nfsim.DMA()
        x = nfsim.focusing_vector(dma0, r[0], phi[0]).reshape(dma0.n_microstrips, dma0.n_elements)
        ones = np.full((dma0.n_microstrips, 1), np.sqrt(P_DL / dma0.n_microstrips), dtype=complex)
        one = nfsim.MultiuserBeamformer(x, ones, "exact")
        s1 = nfsim.UserChannels(dma0, r[:1], phi[:1], lorentzian="exact").link_matrix(one)[0, 0]
        xvec = nfsim.hybrid_beamformer(dma0, r[0], phi[0], power=P_DL)  # eq. (Hybrid Analog and Digital Config)
        ref = dma0.wavelength / (4 * np.pi * dma0.r0_from_r(r[0])) * np.vdot(nfsim.focusing_vector(dma0, r[0], phi[0]),
                                                                          xvec)
        assert abs(s1 - ref) <= 1e-9 * abs(ref)


def test_digital_sinr_matches_the_dense_model():
    dma = nfsim.DMA(**SMALL)
    rng = np.random.default_rng(3)
    r, phi = random_users(rng, dma, 3, 1.0, 4.0)
    f = rng.normal(size=(dma.n_total, 3)) + 1j * rng.normal(size=(dma.n_total, 3))
    pos = dma.element_positions
    users = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros(3)], axis=1)
    a = np.exp(-1j * dma.wavenumber * np.linalg.norm(pos[None] - users[:, None], axis=2))
    amp = dma.wavelength / (4 * np.pi * np.sqrt(r**2 + dma.centre_offset**2))
    s_ref = amp[:, None] * (a.conj() @ f)
    s = nfsim.UserChannels(dma, r, phi).digital_link_matrix(f)
    assert np.max(np.abs(s - s_ref)) <= 1e-10 * np.max(np.abs(s_ref))
    np.testing.assert_allclose(nfsim.digital_sinr(dma, f, r, phi, NOISE), dense_sinr(s_ref, NOISE), rtol=1e-9)


# -- one user is the single link ---------------------------------------------------------------------
@pytest.mark.parametrize("attenuation", [0.0, LOSSY])
@pytest.mark.parametrize("focus", ["exact", "misfocused"])
def test_one_user_gets_the_single_links_snr_with_every_beamformer(attenuation, focus):
    dma = nfsim.DMA(attenuation=attenuation)
    rng = np.random.default_rng(11)
    for _ in range(3):
        r0 = rng.uniform(4.0, 45.0)
        r, phi = float(dma.r_from_r0(r0)), rng.uniform(0.4, 2.7)
        if focus == "exact":
            r_hat, phi_hat = r, phi
        else:  # 2-10 % in range, 10-30 mrad in azimuth: g from a few % to ~0.9
            r_hat = r * (1 + rng.choice([-1, 1]) * rng.uniform(0.02, 0.1))
            phi_hat = phi + rng.choice([-1, 1]) * rng.uniform(0.01, 0.03)
        ref = float(simulator_snr(dma, r, phi, r_hat, phi_hat))
        if focus == "misfocused":
            assert ref < 0.95 * float(simulator_snr(dma, r, phi, r, phi))  # the mis-focus is real
        alone = nfsim.single_link_snr(dma, [r], [phi], [r_hat], [phi_hat], power=P_DL, noise=NOISE)
        assert alone[0] == pytest.approx(ref, rel=1e-12)
        for name in nfsim.beamformer_names():
            bf = nfsim.design_beamformer(name, dma, [r_hat], [phi_hat], power=P_DL, noise=NOISE)
            np.testing.assert_allclose(bf.precoder, np.sqrt(P_DL / dma.n_microstrips), rtol=1e-13, atol=0)
            sinr = nfsim.multiuser_sinr(dma, bf, [r], [phi], NOISE)
            assert sinr[0] == pytest.approx(ref, rel=1e-12), name
        assert nfsim.fdma_sum_se([ref]) == pytest.approx(math.log2(1 + ref), rel=1e-15)


def test_one_user_of_the_fully_digital_array_gets_the_full_array_gain():
    dma = nfsim.DMA()
    r, phi = float(dma.r_from_r0(12.0)), 1.1
    fd = nfsim.fully_digital_bound(dma, [r], [phi], P_DL, NOISE)
    pl = float(nfsim.path_loss(dma, dma.r0_from_r(r)))
    # MRT with all N elements: P PL N / sigma^2, four times (6 dB) the DMA's G_opt = 0.25 P N
    assert fd.sinr(dma, [r], [phi], NOISE)[0] == pytest.approx(P_DL * pl * dma.n_total / NOISE, rel=1e-12)


def test_the_exact_lorentzian_model_changes_one_users_snr_by_little():
    dma = nfsim.DMA(attenuation=LOSSY)
    r, phi = float(dma.r_from_r0(10.0)), 1.3
    ref = nfsim.single_link_snr(dma, [r], [phi], [r], [phi], power=P_DL, noise=NOISE)[0]
    chapter = nfsim.design_beamformer("focused_zf", dma, [r], [phi], power=P_DL, noise=NOISE)
    exact = nfsim.design_beamformer("focused_zf", dma, [r], [phi], power=P_DL, noise=NOISE,
                                    options={"lorentzian": "exact"})
    seen = nfsim.multiuser_sinr(dma, chapter, [r], [phi], NOISE, lorentzian="exact")[0]  # chapter weights, true model
    designed = nfsim.multiuser_sinr(dma, exact, [r], [phi], NOISE)[0]
    assert designed >= seen * (1 - 1e-12)  # MRT on the exact channel is the best precoder for it
    for value in (seen, designed):
        assert abs(10 * np.log10(value / ref)) < 0.5  # the unfocused j-part is a weak addition
        assert value != ref


# -- separation, nulling ------------------------------------------------------------------------------
def _alone_with_its_strips(dma, bf, k, r, phi):
    """User k served alone by the same weights, matched filter on the strips given to it, at the power given to it."""
    strips = np.arange(dma.n_microstrips) % bf.n_users == k
    v = np.zeros((dma.n_microstrips, 1), dtype=complex)
    v[strips, 0] = 1.0
    v *= np.sqrt(np.sum(np.abs(bf.precoder[:, k]) ** 2) / strips.sum())
    one = nfsim.MultiuserBeamformer(bf.element_phasors, v, bf.lorentzian)
    alone = nfsim.multiuser_sinr(dma, one, [r[k]], [phi[k]], NOISE)[0]
    assert nfsim.alone_on_its_strips(dma, bf, k, r, phi, NOISE) == alone  # the library's, by the same arithmetic
    return alone


def test_two_users_far_apart_in_range_at_one_azimuth_are_separated(dma):
    r = np.asarray(dma.r_from_r0(np.array([4.0, 12.0])), dtype=float)
    phi = np.full(2, np.pi / 2)
    bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    sinr = nfsim.multiuser_sinr(dma, bf, r, phi, NOISE)
    for k in range(2):
        alone = _alone_with_its_strips(dma, bf, k, r, phi)
        assert abs(10 * np.log10(sinr[k] / alone)) < 1.0, (k, sinr[k], alone)
    # and the matched filter, which does not null, loses more than 3 dB to interference at the far user
    mf = nfsim.design_beamformer("focused_mf", dma, r, phi, power=P_DL, noise=NOISE)
    assert nfsim.multiuser_sinr(dma, mf, r, phi, NOISE)[1] < 0.5 * _alone_with_its_strips(dma, mf, 1, r, phi)


@pytest.mark.parametrize("lorentzian", ["chapter", "exact"])
def test_zero_forcing_nulls_a_planted_interferer(dma, lorentzian):
    rng = np.random.default_rng(5)
    r, phi = random_users(rng, dma, 4, 6.0, 20.0)
    r = np.append(r, r[0] + 0.3)  # 30 cm behind user 0 at its azimuth: strongly correlated with it
    phi = np.append(phi, phi[0])
    bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE, options={"lorentzian": lorentzian})
    s = np.abs(nfsim.UserChannels(dma, r, phi, lorentzian=lorentzian).link_matrix(bf)) ** 2
    signal = np.diag(s)
    off = s - np.diag(signal)
    assert np.all(off.max(axis=1) < 1e-10 * signal)
    # the matched filter with the same weights does not null it
    mf = nfsim.design_beamformer("focused_mf", dma, r, phi, power=P_DL, noise=NOISE, options={"lorentzian": lorentzian})
    s_mf = np.abs(nfsim.UserChannels(dma, r, phi, lorentzian=lorentzian).link_matrix(mf)) ** 2
    assert s_mf[0, 4] > 1e-4 * s_mf[0, 0]


# -- sum rate: never below its start, never above the fully digital bound ---------------------------
@pytest.mark.parametrize("array", ["small", "default"])
def test_sum_rate_never_loses_to_its_start_nor_beats_the_fully_digital_bound(array):
    dma = nfsim.DMA(**SMALL) if array == "small" else nfsim.DMA()
    rng = np.random.default_rng(21 if array == "small" else 22)
    options = {"max_iterations": 60}
    draws = 8 if array == "small" else 6
    for t in range(draws):
        k = int(rng.integers(2, dma.n_microstrips + 1))
        lo, hi = (1.5, 6.0) if array == "small" else ((4.0, 8.0), (12.0, 18.0), (36.0, 50.0))[t % 3]
        r, phi = random_users(rng, dma, k, lo, hi)
        exact = t % 2 == 0
        r_hat = r if exact else r + rng.normal(0.0, 0.02, k)
        phi_hat = phi if exact else phi + rng.normal(0.0, 2e-3, k)
        zf = nfsim.design_beamformer("focused_zf", dma, r_hat, phi_hat, power=P_DL, noise=NOISE)
        sr = nfsim.design_beamformer("sum_rate", dma, r_hat, phi_hat, power=P_DL, noise=NOISE, options=options)
        mf = nfsim.design_beamformer("focused_mf", dma, r_hat, phi_hat, power=P_DL, noise=NOISE)
        # the estimated sum SE never falls, from exactly focused_zf's
        assert sr.info["start_sum_se"] == zf.info["estimated_sum_se"]
        history = np.asarray(sr.info["history"])
        assert np.all(np.diff(history) >= 0.0) and sr.info["estimated_sum_se"] >= zf.info["estimated_sum_se"]
        for bf in (zf, sr):
            assert bf.power == pytest.approx(P_DL, rel=1e-12)
        if exact:  # estimated = true: the bound holds for the achieved rates
            fd = nfsim.fully_digital_bound(dma, r, phi, P_DL, NOISE)
            bound = nfsim.sum_se(fd.sinr(dma, r, phi, NOISE))
            assert bound == pytest.approx(fd.info["estimated_sum_se"], rel=1e-9)
            assert bound >= nfsim.sum_se(nfsim.fully_digital_bound(dma, r, phi, P_DL, NOISE, {"method": "zf"})
                                         .sinr(dma, r, phi, NOISE)) * (1 - 1e-12)
            achieved = {bf.info["name"]: nfsim.sum_se(nfsim.multiuser_sinr(dma, bf, r, phi, NOISE))
                        for bf in (zf, mf, sr)}
            assert achieved["sum_rate"] >= achieved["focused_zf"] * (1 - 1e-12)
            assert max(achieved.values()) < bound, (achieved, bound)


def test_the_bound_holds_where_two_users_nearly_coincide(dma):
    # four users at one azimuth, two of them 1 cm apart (a seeded draw of the measurement): the sum-rate
    # optimum leaves one of the pair out, which WMMSE from zero-forcing reaches only after ~20000 iterations
    # (28.6 bit/s/Hz after 2000, below sum_rate's 32.1); the greedy water-filled start has it at once (43.1)
    r = np.asarray(dma.r_from_r0(np.array([13.4526266, 12.42000213, 10.98672652, 13.46286978])), dtype=float)
    phi = np.full(4, np.pi / 2)
    sr = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE)
    fd = nfsim.fully_digital_bound(dma, r, phi, P_DL, NOISE)
    achieved = nfsim.sum_se(nfsim.multiuser_sinr(dma, sr, r, phi, NOISE))
    assert achieved > 30.0 and nfsim.sum_se(fd.sinr(dma, r, phi, NOISE)) > achieved + 5.0
    assert fd.info["start"] == "greedy_zf" and fd.info["ends"]["zf"] < achieved  # the single start would fail


def test_sum_rate_recovers_what_zero_forcing_loses_where_users_crowd(dma):
    # eight users over 60 degrees at 36-54 m: focused_zf's channel is ill-conditioned. Measured: 20.9 bit/s/Hz,
    # 39.4 with the WMMSE precoder alone on its weights, 42.8 with the element updates too (200 iterations)
    rng = np.random.default_rng(3)
    r, phi = random_users(rng, dma, 8, 36.0, 54.0)
    zf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    sr = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE, options={"max_iterations": 200})
    precoder_only = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE,
                                            options={"max_iterations": 200, "update_elements": False})
    assert np.array_equal(precoder_only.element_phasors, zf.element_phasors)
    se_zf, se_sr, se_v = (nfsim.sum_se(nfsim.multiuser_sinr(dma, bf, r, phi, NOISE)) for bf in (zf, sr, precoder_only))
    alone = nfsim.single_link_snr(dma, r, phi, r, phi, power=P_DL, noise=NOISE)
    assert se_sr > se_zf + 10.0 and se_sr > nfsim.fdma_sum_se(alone) + 10.0, (se_zf, nfsim.fdma_sum_se(alone), se_sr)
    assert se_sr > se_v + 2.0 and se_v >= se_zf, (se_v, se_sr)  # the element updates add to the precoder's gain
    exact = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE,
                                    options={"max_iterations": 200, "lorentzian": "exact"})
    assert np.all(np.diff(exact.info["history"]) >= 0.0)
    assert nfsim.sum_se(nfsim.multiuser_sinr(dma, exact, r, phi, NOISE)) > se_zf + 10.0


@pytest.mark.parametrize("lorentzian", ["chapter", "exact"])
def test_each_element_update_is_the_exact_minimiser_on_the_lorentzian_set(lorentzian):
    """The sweep's closed form against a grid: the last element's new phase minimises the weighted MSE."""
    from nfsim.algorithms import beamformers as bfm  # the kernel under test (its tests are its other reader)

    dma = nfsim.DMA(n_microstrips=3, n_elements=5, attenuation=3.0)
    rng = np.random.default_rng(9)
    r, phi = random_users(rng, dma, 2, 1.5, 3.0)
    plan = nfsim.UserChannels(dma, r, phi, lorentzian=lorentzian)
    start = random_beamformer(rng, dma, 2, lorentzian)
    x = [np.ascontiguousarray(start.element_phasors.real), np.ascontiguousarray(start.element_phasors.imag)]
    v = [np.ascontiguousarray(start.precoder.real), np.ascontiguousarray(start.precoder.imag)]
    s0 = plan.link_matrix(start)
    s = [np.ascontiguousarray(s0.real), np.ascontiguousarray(s0.imag)]
    noise = 1e-3 * float(np.mean(np.abs(s0) ** 2))
    u = np.diag(s0) / (np.sum(np.abs(s0) ** 2, axis=1) + noise)  # MMSE receivers and weights of the start
    w = 1.0 / (1.0 - np.real(np.conj(u) * np.diag(s0)))
    bfm._element_sweep(plan.phasor_re, plan.phasor_im, plan.amplitude, plan.element_gain, plan.offset_re,
                       plan.offset_im, x[0], x[1], v[0], v[1], s[0], s[1], u.real.copy(), u.imag.copy(), w)
    phasors = x[0] + 1j * x[1]
    np.testing.assert_allclose(np.abs(phasors), 1.0, atol=1e-14)
    after = nfsim.MultiuserBeamformer(phasors, start.precoder, lorentzian)
    np.testing.assert_allclose(s[0] + 1j * s[1], plan.link_matrix(after), rtol=0, atol=1e-12 * np.max(np.abs(s0)))

    def mse(ph):
        s_ = dense_link(dma, ph, start.precoder, r, phi, lorentzian)[1]
        e = np.abs(u) ** 2 * (np.sum(np.abs(s_) ** 2, axis=1) + noise) - 2 * np.real(np.conj(u) * np.diag(s_)) + 1
        return float(np.sum(w * e))

    before = mse(start.element_phasors)
    chosen = mse(phasors)
    assert chosen < before
    grid = []
    for t in np.linspace(-np.pi, np.pi, 721):
        trial = phasors.copy()
        trial[-1, -1] = np.exp(1j * t)
        grid.append(mse(trial))
    assert chosen <= min(grid) + 1e-12 * abs(chosen)


def test_sum_rate_stops_on_its_tolerance_or_its_cap(dma):
    rng = np.random.default_rng(2)
    r, phi = random_users(rng, dma, 6, 10.0, 20.0)
    capped = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE, options={"max_iterations": 3})
    assert capped.info["iterations"] == 3 and capped.info["stop"] == "cap" and len(capped.info["history"]) == 4
    loose = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE,
                                    options={"max_iterations": 500, "tolerance": 0.05})
    assert loose.info["stop"] in ("tolerance", "stalled") and loose.info["iterations"] < 500
    start = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE, options={"max_iterations": 0})
    zf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    assert np.array_equal(start.precoder, zf.precoder) and np.array_equal(start.element_phasors, zf.element_phasors)


def test_designs_are_reproducible_bit_for_bit(dma):
    rng = np.random.default_rng(4)
    r, phi = random_users(rng, dma, 5, 8.0, 30.0)
    a = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE, options={"max_iterations": 20})
    b = nfsim.design_beamformer("sum_rate", dma, r, phi, power=P_DL, noise=NOISE, options={"max_iterations": 20})
    assert np.array_equal(a.precoder, b.precoder) and np.array_equal(a.element_phasors, b.element_phasors)
    assert a.info["history"] == b.info["history"]


# -- FDMA and the "fewer users" safeguard ------------------------------------------------------------
def test_fdma_and_time_shared_sum_se_follow_their_formulas():
    snr = np.array([1e3, 10.0, 0.5])
    assert nfsim.fdma_sum_se(snr) == pytest.approx(np.mean(np.log2(1 + snr)), rel=1e-15)
    assert nfsim.sum_se(snr) == pytest.approx(np.sum(np.log2(1 + snr)), rel=1e-15)
    assert nfsim.time_shared_sum_se([snr[:1], snr[1:2], snr[2:]]) == pytest.approx(nfsim.fdma_sum_se(snr), rel=1e-15)
    assert nfsim.time_shared_sum_se([snr]) == pytest.approx(nfsim.sum_se(snr), rel=1e-15)


def test_the_safeguard_falls_back_to_fdma_when_users_cannot_be_told_apart(dma):
    # four users within a few centimetres at 45 m: one beam covers them all, zero-forcing collapses
    r = np.asarray(dma.r_from_r0(45.0 + np.array([0.0, 0.03, 0.06, 0.09])), dtype=float)
    phi = np.pi / 2 + np.array([0.0, 1e-4, -1e-4, 2e-4])
    choice = nfsim.choose_access(dma, r, phi, P_DL, NOISE)
    assert choice.mode == "fdma" and len(choice.groups) == 4
    alone = nfsim.single_link_snr(dma, r, phi, r, phi, power=P_DL, noise=NOISE)
    assert choice.sum_se_at(dma, r, phi, NOISE) == pytest.approx(nfsim.fdma_sum_se(alone), rel=1e-12)
    ldma = dict(choice.candidates)[1]
    assert ldma < choice.sum_se
    # two users far apart are served together
    r2 = np.asarray(dma.r_from_r0(np.array([6.0, 8.0])), dtype=float)
    together = nfsim.choose_access(dma, r2, np.array([1.2, 1.9]), P_DL, NOISE)
    assert together.mode == "ldma" and together.groups == ((0, 1),)


# -- the registry and bad input ----------------------------------------------------------------------
def test_the_registry_lists_designs_and_takes_new_ones(dma):
    assert {"focused_zf", "focused_mf", "sum_rate"} <= set(nfsim.beamformer_names())
    spec = nfsim.get_beamformer("focused_zf")
    assert spec.description and spec.make_options() == nfsim.FocusedOptions()

    def toy(dma_, r_hat, phi_hat, power, noise, options):
        return nfsim.get_beamformer("focused_mf")(dma_, r_hat, phi_hat, power, noise)

    nfsim.register_beamformer("toy_mf", toy)
    try:
        assert "toy_mf" in nfsim.beamformer_names()
        with pytest.raises(NfsimValueError, match="not yet registered"):
            nfsim.register_beamformer("toy_mf", toy)
        bf = nfsim.design_beamformer("toy_mf", dma, [10.0, 20.0], [1.0, 2.0], power=P_DL, noise=NOISE)
        assert bf.n_users == 2
    finally:
        nfsim.unregister_beamformer("toy_mf")
    assert "toy_mf" not in nfsim.beamformer_names()


def _one_line(excinfo, *words):
    text = str(excinfo.value)
    assert "\n" not in text
    for word in words:
        assert word in text, text


def test_bad_inputs_are_refused_in_one_line(dma):
    good = dict(power=P_DL, noise=NOISE)
    r, phi = [10.0, 12.0], [1.0, 2.0]
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("focused_zf", dma, np.full(11, 10.0), np.linspace(0.5, 2.5, 11), **good)
    _one_line(e, "'r_hat'", "at most", "10", "11")
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("no_such", dma, r, phi, **good)
    _one_line(e, "'beamformer'", "focused_zf", "no_such")
    for bad_phi, shown in (([1.0, 0.0], "0"), ([1.0, np.pi], "3.14"), ([1.0, -0.5], "-0.5")):
        with pytest.raises(NfsimValueError) as e:
            nfsim.design_beamformer("focused_zf", dma, r, bad_phi, **good)
        _one_line(e, "'phi_hat'", "open interval", shown)
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("focused_zf", dma, [10.0, np.nan], phi, **good)
    _one_line(e, "'r_hat'", "NaN")
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("sum_rate", dma, r, [1.0, np.nan], **good)
    _one_line(e, "'phi_hat'", "NaN")
    for bad in (0.0, -1.0):
        with pytest.raises(NfsimValueError) as e:
            nfsim.design_beamformer("focused_zf", dma, r, phi, power=bad, noise=NOISE)
        _one_line(e, "'power'", "> 0")
        with pytest.raises(NfsimValueError) as e:
            nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=bad)
        _one_line(e, "'noise'", "> 0")
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("focused_zf", dma, [10.0, 12.0, 13.0], phi, **good)
    _one_line(e, "one entry per user", "3", "2")
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("focused_zf", dma, [10.0, -1.0], phi, **good)
    _one_line(e, "'r_hat'", "> 0", "-1")
    with pytest.raises(NfsimTypeError) as e:
        nfsim.design_beamformer("sum_rate", dma, r, phi, options={"max_iter": 3}, **good)
    _one_line(e, "max_iter", "max_iterations")
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("sum_rate", dma, r, phi, options={"tolerance": 0.0}, **good)
    _one_line(e, "'tolerance'", "0")
    with pytest.raises(NfsimValueError) as e:
        nfsim.design_beamformer("focused_mf", dma, r, phi, options={"lorentzian": "lossy"}, **good)
    _one_line(e, "'lorentzian'", "chapter", "lossy")
    with pytest.raises(NfsimValueError) as e:  # two users at one estimated position: no zero-forcing
        nfsim.design_beamformer("focused_zf", dma, [10.0, 10.0], [1.0, 1.0], **good)
    _one_line(e, "linearly independent", "singular")
    with pytest.raises(NfsimValueError) as e:
        nfsim.MultiuserBeamformer(np.full((10, 200), 2.0 + 0j), np.ones((10, 1)))
    _one_line(e, "'element_phasors'", "unit modulus")
    with pytest.raises(NfsimValueError) as e:
        nfsim.multiuser_sinr(dma, nfsim.MultiuserBeamformer(np.ones((10, 200)), np.ones((10, 2))), [10.0], [1.0], NOISE)
    _one_line(e, "one stream per user", "1", "2")
    with pytest.raises(NfsimValueError) as e:
        nfsim.fdma_sum_se([1.0, -2.0])
    _one_line(e, "'snr'", ">= 0")


# -- the same bits on another compilation target -----------------------------------------------------
_DIGEST = """
import hashlib, json, numpy as np, nfsim
dma = nfsim.DMA(attenuation=0.7381)
P, N0 = float(nfsim.dbm_to_watt(5.0)), float(nfsim.dbm_to_watt(-94.0))
r = np.asarray(dma.r_from_r0(np.array([5.0, 9.0, 14.0, 30.0])), dtype=float); phi = np.array([0.9, 1.4, 1.7, 2.2])
out = {}
for name in ("focused_zf", "focused_mf", "sum_rate"):
    opts = {"max_iterations": 30} if name == "sum_rate" else None
    bf = nfsim.design_beamformer(name, dma, r, phi, power=P, noise=N0, options=opts)
    s = nfsim.multiuser_sinr(dma, bf, r + 0.01, phi, N0, lorentzian="exact")
    out[name] = hashlib.sha256(bf.precoder.tobytes() + bf.element_phasors.tobytes() + s.tobytes()).hexdigest()
fd = nfsim.fully_digital_bound(dma, r, phi, P, N0, {"max_iterations": 30})
out["digital"] = hashlib.sha256(fd.precoder.tobytes()).hexdigest()
print(json.dumps(out))
"""


@pytest.mark.slow
def test_designs_give_the_same_bits_on_the_generic_target(tmp_path):
    """Compiled for the x86-64 baseline (no FMA, no AVX) in a fresh cache: the same bits as the host's (~1-2 min)."""
    def run(extra):
        env = dict(os.environ, **extra)
        out = subprocess.run([sys.executable, "-c", _DIGEST], env=env, capture_output=True, text=True, timeout=900)
        assert out.returncode == 0, out.stderr[-2000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    host = run({"NUMBA_CACHE_DIR": str(tmp_path / "host")})
    generic = run({"NUMBA_CACHE_DIR": str(tmp_path / "generic"), "NUMBA_CPU_NAME": "generic"})
    assert host == generic


def test_a_plan_leaves_the_callers_arrays_writable():
    dma = nfsim.DMA()
    r, phi = np.array([5.0, 9.0]), np.array([1.0, 2.0])
    nfsim.UserChannels(dma, r, phi)
    nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    r[0] = 6.0  # still the caller's, still writable
    phi[1] = 1.9
