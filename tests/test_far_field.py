"""Far-field (plane-wave) beams of the DMA (nfsim.physics.far_field): brute force, limits and measured values."""

import numpy as np
import pytest

import nfsim
from nfsim.physics.far_field import (FarFieldGain, array_centre_height, direction_cosines, far_field_gain,
                                     far_field_vector, plane_wave_weights)


def _brute(dma, r, phi, ux, uz):
    """Element by element: the exact distances and the plane-wave phases, one loop."""
    zc = array_centre_height(dma)
    p = np.array([r * np.cos(phi), r * np.sin(phi), 0.0])
    total, wsum = 0j, 0.0
    for e, w in zip(dma.element_positions, dma.amplitude_taper):
        d = np.linalg.norm(p - e)
        a = np.exp(-2j * np.pi * d / dma.wavelength)
        aff = np.exp(2j * np.pi * (ux * e[0] + uz * (e[2] - zc)) / dma.wavelength)
        total += w * np.conj(a) * aff
        wsum += w
    return abs(total) ** 2 / wsum**2


@pytest.mark.parametrize("dma", [nfsim.DMA(n_microstrips=4, n_elements=30), nfsim.DMA(n_microstrips=3, n_elements=40,
                                                                                      attenuation=2.0)])
def test_the_gain_is_the_element_by_element_correlation(dma):
    rng = np.random.default_rng(3)
    for _ in range(5):
        r, phi = rng.uniform(2, 60), rng.uniform(0.4, 2.7)
        ux, uz = rng.uniform(-0.7, 0.7), rng.uniform(-0.5, 0.0)
        ref = _brute(dma, r, phi, ux, uz)
        assert far_field_gain(dma, r, phi, ux, uz) == pytest.approx(ref, abs=1e-10)
        assert FarFieldGain(dma, ux, uz)(r, phi) == pytest.approx(ref, abs=1e-9)


def test_a_focused_beam_becomes_the_plane_wave_as_its_focus_recedes():
    dma = nfsim.DMA()
    zc = array_centre_height(dma)
    ux, uz = 0.3, -0.05
    uy = np.sqrt(1 - ux * ux - uz * uz)
    aff = far_field_vector(dma, ux, uz)
    errors = []
    for big_r in (1e3, 1e4, 1e5, 1e6):
        p = np.array([0.0, 0.0, zc]) + big_r * np.array([ux, uy, uz])
        d = np.linalg.norm(p - dma.element_positions, axis=1)
        a = np.exp(-2j * np.pi * d / dma.wavelength)
        errors.append(1 - abs(np.vdot(a, aff)) / dma.n_total)  # |a^H a_ff| / N -> 1
    assert errors[-1] < 1e-6
    assert all(b < a for a, b in zip(errors, errors[1:]))  # monotone, ~ aperture^2 / (lambda R)
    # the phase error falls as 1 / R, the lost amplitude as its square
    assert errors[0] / errors[2] == pytest.approx(1e4, rel=0.05)


def test_plane_wave_weights_realise_the_steering_vector_like_the_focused_ones():
    dma = nfsim.DMA(n_microstrips=2, n_elements=20)
    q = plane_wave_weights(dma, 0.2, -0.1)
    prop = nfsim.microstrip_propagation(dma)
    beam = prop * q * np.sqrt(1.0 / dma.n_microstrips)  # P_m Q v with P_b = 1
    expected = 0.5 * np.sqrt(1.0 / dma.n_total) * (far_field_vector(dma, 0.2, -0.1)
                                                   + 1j * np.exp(-1j * dma.microstrip_wavenumber * dma.feed_distance))
    assert np.allclose(beam, expected, atol=1e-12)


def test_a_plane_wave_at_a_broadside_ue_loses_the_near_field_and_recovers_far_away():
    # the measurement: 0.07 at r0 = 5 m, 0.09 at 15 m, 0.76 at 45 m, 0.95 at 100 m, 0.99 at 200 m
    dma = nfsim.DMA()
    got = {}
    for r0 in (5.0, 15.0, 45.0, 100.0, 200.0):
        r = float(dma.r_from_r0(r0))
        ux, uz = direction_cosines(dma, r, np.pi / 2)
        got[r0] = float(far_field_gain(dma, r, np.pi / 2, ux, uz))
    assert got[5.0] == pytest.approx(0.07, abs=0.01) and got[15.0] == pytest.approx(0.09, abs=0.01)
    assert got[45.0] == pytest.approx(0.76, abs=0.01) and got[100.0] == pytest.approx(0.95, abs=0.01)
    assert got[200.0] == pytest.approx(0.99, abs=0.01)


def test_a_beam_in_the_ue_plane_is_the_focused_beam_at_infinity_and_misses_the_ue_below_it():
    # a beam focused at 1e7 m in the UE plane is the plane wave towards it (u_z = -z_c / 1e7 ~ 0); measured
    # here: 0.9 % of G_opt at r0 = 45 m, 5.4 % at 100 m, 9.5 % at 200 m, 61 % at 400 m (the issue's
    # "< 1 % even at 200 m" holds up to ~50 m only: the elevation offset z_c / R shrinks with range)
    dma = nfsim.DMA()
    got = []
    for r0 in (45.0, 100.0, 200.0, 400.0):
        r = float(dma.r_from_r0(r0))
        plane = float(far_field_gain(dma, r, np.pi / 2, 0.0, 0.0))
        # the focus's own direction (u_z = -1.5e-7): the limit up to the Fresnel term ~ 1 m^2 / (lambda 1e7 m)
        towards = float(far_field_gain(dma, r, np.pi / 2, *direction_cosines(dma, 1e7, np.pi / 2)))
        assert towards == pytest.approx(float(nfsim.relative_gain(dma, r, np.pi / 2, 1e7, np.pi / 2)), abs=1e-6)
        got.append(plane)
    assert got[0] < 0.01 and got == sorted(got)
    assert got[-1] == pytest.approx(0.614, abs=0.005)


def test_bad_directions_are_refused_in_one_line():
    with pytest.raises(nfsim.NfsimValueError, match=r"u_x\^2 \+ u_z\^2 < 1"):
        far_field_vector(nfsim.DMA(), 0.8, -0.7)
    with pytest.raises(nfsim.NfsimValueError, match=r"'u_x' must be a number, not NaN \(got nan\)"):
        FarFieldGain(nfsim.DMA(), float("nan"), 0.0)


def test_a_trusted_plan_shares_the_arrays_and_gives_the_same_gains_bit_for_bit():
    # FarFieldGain.trusted (the simulator's plan of a PlaneWave beam) skips the checks and reuses the
    # per-array constants; its gains must be the validated plan's exactly, its arrays read-only
    dma = nfsim.DMA(n_microstrips=5, n_elements=37, attenuation=1.5)
    rng = np.random.default_rng(11)
    r, phi = rng.uniform(2, 60, 50), rng.uniform(0.4, 2.7, 50)
    for active in (None, (3, 11), [5, 37]):
        ux, uz = float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.5, -0.01))
        checked = FarFieldGain(dma, ux, uz, active)
        key = None if active is None else tuple(active)
        trusted = FarFieldGain.trusted(dma, ux, uz, key)
        assert np.array_equal(checked.gains(r, phi), trusted.gains(r, phi))
        assert trusted._xl is checked._xl and not trusted._w.flags.writeable
        assert np.allclose(trusted.gains(r, phi), far_field_gain(dma, r, phi, ux, uz, active), rtol=0, atol=1e-9)
    # a sub-aperture larger than the array is refused by name, on the trusted path too
    with pytest.raises(nfsim.NfsimValueError, match=r"'active' strips must be an integer in \[1, 5\] \(got 6\)"):
        FarFieldGain.trusted(dma, 0.1, -0.2, (6, 3))


def test_a_ue_served_by_a_plane_wave_gets_its_exact_gain_per_tti():
    # a scheme whose decisions carry PlaneWave beams: the UE's per-TTI gain is far_field_gain at its true
    # positions (here a UE standing still on the beam's own direction in the far field: the SSB beam's gain)
    from nfsim.algorithms.tracking import Decision, PlaneWave, SearchPlan

    class Still:
        estimates = True

        def __init__(self, link, params):
            self.dma = link.dma

        def start(self, first, second):
            ux, uz = direction_cosines(self.dma, second.r, second.phi)
            return Decision(None, 10**9, PlaneWave(float(ux), float(uz)))

        def plan(self, state, now, trigger):  # pragma: no cover - never due
            return SearchPlan(1.0, 1.0, 0.1, "nonuniform", 0.99)

        def update(self, state, estimate, now):  # pragma: no cover
            return self.start(None, estimate)

    nfsim.register_scheme("still_plane", Still, description="a plane wave towards the second fix")
    try:
        dma = nfsim.DMA()
        link = nfsim.LinkConfig(scheme="still_plane", trajectory="straight", r0=150.0, speed=1e-3,
                                track_duration=0.05, outage_gain=0.0)
        run = nfsim.simulate(link, seed=1)
        t = run.tti
        served = t.tti >= link.initial_gap_ttis
        k = int(link.initial_gap_ttis)
        ux, uz = direction_cosines(dma, float(t.r_m[k]), float(t.phi_rad[k]))
        expected = far_field_gain(dma, t.r_m[served].to_numpy(), t.phi_rad[served].to_numpy(), float(ux), float(uz))
        assert np.allclose(t.gain[served], expected, atol=1e-9)
        assert t.gain[served].min() > 0.97  # 150 m: the plane wave keeps ~0.97-0.98 of G_opt at broadside
        assert t.focus_r_m[served].isna().all()
    finally:
        nfsim.unregister_scheme("still_plane")
    with pytest.raises(nfsim.NfsimValueError, match="direction cosines"):
        PlaneWave(0.9, -0.6)


def test_the_best_beam_of_a_bank_at_many_positions_is_the_banks_maximum_within_rounding():
    # the compiled many-position path (active elements only, phasor products) against the bank beam by beam
    from nfsim.algorithms.tracking.nr import NRParams, ssb_codebook
    from nfsim.physics import DMA, PlaneWaveBank

    for dma in (DMA(), DMA(n_microstrips=4, n_elements=64, wavelength=0.005)):
        cb = ssb_codebook(dma, NRParams())
        bank = PlaneWaveBank(dma, cb.active)
        rng = np.random.default_rng(8)
        r, phi = rng.uniform(2.0, 200.0, 300), rng.uniform(0.02, np.pi - 0.02, 300)
        best = bank.best_gains(r, phi, cb.ux, cb.uz)
        ref = np.array([bank.gains(a, b, cb.ux, cb.uz).max() for a, b in zip(r, phi)])
        np.testing.assert_allclose(best, ref, rtol=1e-9, atol=1e-12)
        assert bank.best_gains(r[:0], phi[:0], cb.ux, cb.uz).shape == (0,)


@pytest.mark.parametrize("n_beams", [3, 40])
@pytest.mark.parametrize("active", [None, (8, 30), (3, 11)])
def test_a_bank_beam_is_its_far_field_plan_bit_for_bit_on_a_sub_aperture(n_beams, active):
    # the bank computes only the elements that weigh (an SSB beam: 8 x 30 of 10 x 200); the others leave their
    # lanes unchanged, so each beam's gain is the one its FarFieldGain sums over every element, to the bit
    dma = nfsim.DMA(attenuation=0.3)
    rng = np.random.default_rng(11)
    ux = rng.uniform(-0.8, 0.8, n_beams)
    uz = rng.uniform(-0.55, -0.01, n_beams)
    bank = nfsim.PlaneWaveBank(dma, active)
    for r, phi in [(2.5, 0.4), (12.0, 1.3), (300.0, 2.6)]:
        got = bank.gains(r, phi, ux, uz)
        want = [FarFieldGain(dma, float(u), float(v), active).gains(np.array([r]), np.array([phi]))[0]
                for u, v in zip(ux, uz)]
        np.testing.assert_array_equal(got, np.array(want))


@pytest.mark.parametrize("loss", [None, 0.03])
def test_a_banks_rsrp_in_one_call_is_numpys_expression_bit_for_bit(loss):
    dma = nfsim.DMA(attenuation=0.3)
    rng = np.random.default_rng(2)
    ux, uz = rng.uniform(-0.8, 0.8, 63), rng.uniform(-0.55, -0.01, 63)
    normals = rng.standard_normal((2, 63))
    bank = nfsim.PlaneWaveBank(dma, (8, 30))
    best, rsrp = bank.rsrp(7.0, 1.2, ux, uz, 251.0, loss, normals, 0.3)
    g = bank.gains(7.0, 1.2, ux, uz)
    if loss is not None:
        g = g * loss
    noise = normals * 0.3
    a = np.sqrt(251.0 * g) + noise[0]
    want = a * a + noise[1] * noise[1]
    np.testing.assert_array_equal(rsrp, want)
    assert best == int(np.argmax(want))


@pytest.mark.parametrize("values", [[1.0, 3.0, 3.0, 2.0], [0.5, np.nan, 4.0, np.nan], [2.0, 1.0, 0.0, 2.0]])
def test_the_rsrp_kernels_best_beam_is_numpys_argmax_with_ties_and_nans(values):
    from nfsim.physics.beam_gain import rsrp_kernel
    values = np.array(values)
    # gains g with a zero noise: the RSRP is snr * g, rounded once
    out = np.empty(values.size)
    best = rsrp_kernel(values, 1.0, 1.0, False, np.zeros((2, values.size)), 1.0, out)
    np.testing.assert_array_equal(out, np.sqrt(values) ** 2 + 0.0)
    assert best == int(np.argmax(out))
