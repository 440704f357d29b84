"""SINR coherence under simultaneously focused beams (nfsim.physics.sinr_coherence) against brute force and limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

import nfsim
from nfsim.physics.sinr_coherence import sinr_coherence, sinr_coherence_exact, sinr_field

P_DL = float(nfsim.dbm_to_watt(5.0))
NOISE = float(nfsim.dbm_to_watt(-94.0))


def _users(dma, rng, k, r0):
    phi = rng.uniform(0.6, 2.5, k)
    r = np.asarray(dma.r_from_r0(np.full(k, float(r0)) * rng.uniform(0.8, 1.2, k)), dtype=float)
    return r, phi


def test_the_sinr_field_is_the_multiuser_sinr_of_each_position():
    dma = nfsim.DMA()
    r, phi = _users(dma, np.random.default_rng(1), 3, 10.0)
    bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    want = nfsim.multiuser_sinr(dma, bf, r, phi, NOISE)
    for k in range(3):
        got = sinr_field(dma, bf, k, r[k] * np.cos(phi[k]), r[k] * np.sin(phi[k]), NOISE)
        assert float(got) == pytest.approx(want[k], rel=1e-10)


def test_the_quadratic_model_matches_brute_force_where_the_sinr_falls_fastest():
    """The local quadratic model against rays of the exact SINR: 3 draws x 5 configurations (K = 2-8 at
    r0 = 5, 15, 45 m), user 0, 8 directions each. Measured on 6 other draws: the fastest direction within
    0.96-1.17 of brute force; all directions median 0.97, 5-95 % 0.92-1.10, extremes 0.62-1.57 (range
    directions, where the gain's fall is asymmetric: a cubic term the quadratic does not see)."""
    dma = nfsim.DMA()
    fastest, every = [], []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        for r0, k_users in ((5.0, 4), (15.0, 4), (45.0, 2), (5.0, 8), (15.0, 8)):
            r, phi = _users(dma, rng, k_users, r0)
            bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
            x, y = r[0] * math.cos(phi[0]), r[0] * math.sin(phi[0])
            model = sinr_coherence(dma, bf, 0, x, y, NOISE, fraction=0.1)
            ray = sinr_coherence_exact(dma, bf, 0, x, y, NOISE, *model.fastest, fraction=0.1,
                                       max_distance=4 * model.min_distance)
            fastest.append(model.min_distance / ray)
            for a in np.linspace(0, 2 * math.pi, 8, endpoint=False):
                u = (math.cos(a), math.sin(a))
                d = model.distance(*u)
                assert math.isfinite(d)  # ZF's nulls stay behind: the SINR falls in every direction
                every.append(d / sinr_coherence_exact(dma, bf, 0, x, y, NOISE, *u, fraction=0.1, max_distance=4 * d))
    fastest, every = np.array(fastest), np.array(every)
    assert np.all((fastest > 0.9) & (fastest < 1.25)), fastest
    assert abs(np.median(every) - 1.0) < 0.05
    assert np.percentile(every, 5) > 0.85 and np.percentile(every, 95) < 1.15
    assert np.all((every > 0.5) & (every < 1.7))


def test_one_user_has_the_single_links_gain_times_its_path_loss():
    # K = 1: SINR = SNR = P PL(r0) G_opt g / sigma^2, so along any ray the SINR's ratio is the chapter's
    # relative gain times the path loss's ratio; its coherence distance is the gain's, shortened where
    # the path loss falls with it (moving away from the array)
    dma = nfsim.DMA()
    for r0, phi in ((5.0, 1.2), (15.0, 0.9)):
        r = float(dma.r_from_r0(r0))
        bf = nfsim.design_beamformer("focused_zf", dma, [r], [phi], power=P_DL, noise=NOISE)
        x, y = r * math.cos(phi), r * math.sin(phi)
        t = np.linspace(0.0, 0.05 * r0, 7)
        xs, ys = x + 0.6 * t, y - 0.8 * t
        ratio = sinr_field(dma, bf, 0, xs, ys, NOISE) / float(sinr_field(dma, bf, 0, x, y, NOISE))
        rr, pp = np.hypot(xs, ys), np.arctan2(ys, xs)
        pl = nfsim.path_loss(dma, dma.r0_from_r(rr)) / nfsim.path_loss(dma, dma.r0_from_r(r))
        np.testing.assert_allclose(ratio, nfsim.relative_gain(dma, rr, pp, r, phi) * pl, rtol=1e-9)
        model = sinr_coherence(dma, bf, 0, x, y, NOISE, fraction=0.1)
        gain_only = nfsim.coherence_distance_exact(dma, r, phi, 0.9)
        assert 0.8 * gain_only < model.min_distance <= gain_only


def test_interference_makes_sinr_coherence_much_shorter_than_the_gains_at_short_range():
    # the zero-forcing nulls stay behind when a user moves: at 5 m the SINR's 10 % distance is a few mm,
    # the gain's ~3 cm
    dma = nfsim.DMA()
    r, phi = _users(dma, np.random.default_rng(3), 4, 5.0)
    bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    for k in range(4):
        d = sinr_coherence(dma, bf, k, r[k] * math.cos(phi[k]), r[k] * math.sin(phi[k]), NOISE).min_distance
        assert d < 0.25 * nfsim.coherence_distance_exact(dma, r[k], phi[k], 0.9)


def test_the_coherence_time_is_the_distance_along_the_velocity_over_the_speed():
    dma = nfsim.DMA()
    r, phi = _users(dma, np.random.default_rng(2), 2, 15.0)
    bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    c = sinr_coherence(dma, bf, 0, r[0] * math.cos(phi[0]), r[0] * math.sin(phi[0]), NOISE)
    assert c.time(3.0, 4.0) == pytest.approx(c.distance(0.6, 0.8) / 5.0, rel=1e-15)


def test_bad_inputs_are_refused_in_one_line():
    dma = nfsim.DMA()
    bf = nfsim.design_beamformer("focused_zf", dma, [5.0, 9.0], [1.0, 2.0], power=P_DL, noise=NOISE)
    with pytest.raises(ValueError, match=r"'k' must be <= 1 \(got 2\)"):
        sinr_coherence(dma, bf, 2, 1.0, 4.0, NOISE)
    with pytest.raises(ValueError, match=r"'fraction' must be in the open interval \(0, 1\) \(got 1.5\)"):
        sinr_coherence(dma, bf, 0, 1.0, 4.0, NOISE, fraction=1.5)
    with pytest.raises(ValueError, match=r"'y' must be > 0"):
        sinr_coherence(dma, bf, 0, 1.0, -4.0, NOISE)
    c = sinr_coherence(dma, bf, 0, 2.7, 4.2, NOISE)
    with pytest.raises(ValueError, match=r"'\(ux, uy\)' must be a non-zero direction"):
        c.distance(0.0, 0.0)
    with pytest.raises(ValueError, match=r"'\(vx, vy\)' must be a non-zero finite velocity"):
        c.time(0.0, math.nan)
    with pytest.raises(TypeError, match="'beamformer' must be an nfsim.MultiuserBeamformer"):
        sinr_field(dma, "zf", 0, 1.0, 4.0, NOISE)


def test_the_range_resolution_of_two_users_at_one_azimuth_grows_with_range():
    # tools/ldma_resolution.py's separation loss: resolved (above -3 dB) at 5 m with a 5 % range offset,
    # not at 45 m; not at all with a 0.5 % offset; at one range, resolved from ~4 degrees apart
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    from ldma_resolution import separation_loss_db
    dma = nfsim.DMA()
    assert separation_loss_db(dma, 5.0, 0.05, 0.0) > -3.0
    assert separation_loss_db(dma, 45.0, 0.05, 0.0) < -3.0
    assert separation_loss_db(dma, 45.0, 0.5, 0.0) > -3.0
    for r0 in (5.0, 15.0, 45.0):
        assert separation_loss_db(dma, r0, 0.005, 0.0) < -10.0
        assert separation_loss_db(dma, r0, 0.0, math.radians(5.0)) > -3.0
        assert separation_loss_db(dma, r0, 0.0, math.radians(1.0)) < -3.0
