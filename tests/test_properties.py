"""Property tests (hypothesis) of the physics layer's invariants."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import nfsim

DMA = nfsim.DMA()
CENTRED = DMA.centred()

ranges = st.floats(0.5, 400.0)
angles = st.floats(1e-3, np.pi - 1e-3)
fractions = st.floats(0.01, 0.995)


@settings(max_examples=60, deadline=None)
@given(r=ranges, phi=angles, r_hat=ranges, phi_hat=angles)
def test_relative_gain_in_unit_interval_and_one_at_the_focus(r, phi, r_hat, phi_hat):
    g = float(nfsim.relative_gain(DMA, r, phi, r_hat, phi_hat))
    assert 0.0 <= g <= 1.0
    assert float(nfsim.relative_gain(DMA, r, phi, r, phi)) == 1.0 or abs(float(nfsim.relative_gain(DMA, r, phi, r, phi)) - 1) < 1e-12


@settings(max_examples=60, deadline=None)
@given(r=ranges, kappa=fractions, centred=st.booleans())
def test_depth_minus_below_plus(r, kappa, centred):
    dma = CENTRED if centred else DMA
    minus, plus = nfsim.depth_limits(dma, r, kappa)
    assert 0 < minus < plus and minus < r
    assert np.isfinite(minus)


@settings(max_examples=40, deadline=None)
@given(r=ranges, phi=angles, k1=fractions, k2=fractions)
def test_limits_grow_as_kappa_falls(r, phi, k1, k2):
    lo, hi = sorted((k1, k2))
    if hi - lo < 1e-6:
        return
    m_lo, p_lo = nfsim.depth_limits(DMA, r, lo)
    m_hi, p_hi = nfsim.depth_limits(DMA, r, hi)
    assert m_lo > m_hi and p_lo >= p_hi
    assert nfsim.angular_width(DMA, phi, lo) > nfsim.angular_width(DMA, phi, hi)
    am_lo, ap_lo = nfsim.angular_limits(DMA, phi, lo)
    am_hi, ap_hi = nfsim.angular_limits(DMA, phi, hi)
    assert am_lo >= am_hi and ap_lo >= ap_hi
    assert nfsim.coherence_distance(DMA, r, phi, lo) >= nfsim.coherence_distance(DMA, r, phi, hi)


@settings(max_examples=40, deadline=None)
@given(r=ranges, phi=angles, speed=st.floats(0.01, 100.0), factor=st.floats(1.01, 50.0), kappa=fractions)
def test_coherence_time_scales_as_one_over_speed(r, phi, speed, factor, kappa):
    t1 = float(nfsim.beam_coherence_time(DMA, r, phi, speed, kappa))
    t2 = float(nfsim.beam_coherence_time(DMA, r, phi, speed * factor, kappa))
    assert t1 > 0 and np.isclose(t1 / t2, factor, rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(0.0, 50.0), alpha=st.floats(0.0, 5.0), ne=st.integers(2, 5000), z0=st.floats(-5.0, 5.0))
def test_range_correlation_is_finite_and_bounded(x, alpha, ne, z0):
    dma = nfsim.DMA(n_elements=ne, attenuation=alpha, height=z0)
    i = float(nfsim.range_correlation(dma, x))
    assert 0.0 <= i <= 1.0
