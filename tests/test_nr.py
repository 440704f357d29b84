"""5G NR beam management (issue 14): the schemes nr and nr_near, their codebooks, their 3GPP parameter sets,
beam-failure detection and recovery, and the far-field limit against the genie."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import nfsim
from nfsim.algorithms.tracking import nr as nrmod
from nfsim.algorithms.tracking.nr import NRParams, quantisation_gain, refinement_directions, refinement_split, ssb_codebook
from nfsim.physics import (DMA, FarFieldGain, PlaneWaveBank, aperture_mask, direction_cosines, far_field_gain,
                           plane_point, plane_wave_weights)


# -- 3GPP parameter sets ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name, allowed, bad", [
    ("ssb_periodicity_ms", nrmod.SSB_PERIODICITIES_MS, 15),
    ("ssb_beams", nrmod.SSB_BEAMS, 16),
    ("subcarrier_spacing_khz", nrmod.SSB_SUBCARRIER_SPACINGS_KHZ, 30),
    ("csi_rs_periodicity_slots", nrmod.CSI_RS_PERIODICITIES_SLOTS, 7),
    ("beam_failure_instance_max_count", nrmod.BFI_MAX_COUNTS, 7),
    ("beam_failure_detection_timer", nrmod.BFD_TIMERS, 9),
    ("filter_coefficient", nrmod.FILTER_COEFFICIENTS, 10),
])
def test_every_3gpp_field_outside_its_set_is_refused_naming_it_the_set_and_the_value(name, allowed, bad):
    for value in allowed:  # every allowed value is accepted
        assert getattr(NRParams(**{name: value}), name) == value
    if name in nrmod.ENUMERATED_NAMES:  # listed by the names TS 38.331 gives them
        prefix, field = nrmod.ENUMERATED_NAMES[name]
        default = NRParams.__dataclass_fields__[name].default
        message = (f"'{name}' must be one of {', '.join(f'{prefix}{v}' for v in allowed)} (TS 38.331 {field}) or its "
                   f"number, e.g. {default} for {prefix}{default} (got {bad!r})")
    else:
        message = f"'{name}' must be one of {', '.join(str(v) for v in allowed)} (got {bad!r})"
    with pytest.raises(ValueError) as info:
        NRParams(**{name: bad})
    assert str(info.value) == message
    for scheme in ("nr", "nr_near"):  # the same line through a LinkConfig (scenario files, the CLI)
        with pytest.raises(ValueError) as info:
            nfsim.LinkConfig(scheme=scheme, scheme_options={scheme: {name: bad}})
        assert str(info.value) == message
    with pytest.raises(ValueError, match=f"'{name}' must be one of"):
        NRParams(**{name: True})  # a bool is not a count


@pytest.mark.parametrize("name, text, number", [
    ("filter_coefficient", "fc3", 3), ("filter_coefficient", "fc19", 19), ("filter_coefficient", "fc0", 0),
    ("ssb_periodicity_ms", "ms20", 20), ("ssb_periodicity_ms", "ms160", 160),
    ("subcarrier_spacing_khz", "kHz240", 240), ("csi_rs_periodicity_slots", "slots40", 40),
    ("beam_failure_instance_max_count", "n3", 3), ("beam_failure_detection_timer", "pbfd10", 10),
])
def test_a_3gpp_enumerated_field_takes_its_ts_38_331_name(name, text, number):
    assert getattr(NRParams(**{name: text}), name) == number
    config = nfsim.LinkConfig(scheme="nr", scheme_options={"nr": {name: text}})
    assert getattr(config.params, name) == number


def test_a_3gpp_name_outside_the_enumerated_set_is_refused_with_the_names():
    with pytest.raises(ValueError) as info:
        NRParams(filter_coefficient="fc10")  # TS 38.331 has no fc10 (fc9, fc11, ...)
    assert str(info.value) == ("'filter_coefficient' must be one of fc0, fc1, fc2, fc3, fc4, fc5, fc6, fc7, fc8, fc9, "
                               "fc11, fc13, fc15, fc17, fc19 (TS 38.331 FilterCoefficient) or its number, e.g. 4 for "
                               "fc4 (got 'fc10')")
    for bad in ("ms", "pbfd", "20", "ms 20", "fc-1", True):
        with pytest.raises(ValueError, match="must be one of"):
            NRParams(ssb_periodicity_ms=bad)
    with pytest.raises(ValueError, match=r"'ssb_beams' must be one of 4, 8, 64 \(got 'L64'\)"):
        NRParams(ssb_beams="L64")  # L_max is no ENUMERATED of TS 38.331: numbers only


def test_the_command_line_takes_the_3gpp_name(capsys):
    from nfsim.cli import main

    assert main(["simulate", "--scheme", "nr", "--r0", "100", "--duration", "0.03", "--option",
                 "filter_coefficient=fc3", "--option", "ssb_periodicity_ms=ms5"]) == 0
    assert "mean_gain" in capsys.readouterr().out
    assert main(["simulate", "--scheme", "nr", "--duration", "0.03", "--option", "filter_coefficient=fc10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'filter_coefficient' must be one of fc0, fc1," in err[0] and "(got 'fc10')" in err[0]


def test_the_other_nr_parameters_are_validated_by_name():
    with pytest.raises(ValueError, match=r"'ssb_rows' must be <= 64 \(got 65\)"):
        NRParams(ssb_rows=65)
    with pytest.raises(ValueError, match=r"'csi_rs_resources' must be <= 64"):
        NRParams(csi_rs_resources=65)
    with pytest.raises(ValueError, match=r"'report_delay_ms' must be >= 0"):
        NRParams(report_delay_ms=-1.0)
    with pytest.raises(ValueError, match="'coverage_max_range_m' must be > coverage_min_range_m"):
        NRParams(coverage_min_range_m=50.0, coverage_max_range_m=10.0)
    with pytest.raises(ValueError, match=r"'q_out_snr_db' must be a number, not NaN \(got nan\)"):
        NRParams(q_out_snr_db=float("nan"))


# -- far-field physics beside the focused beams -------------------------------------------------------------
def test_plane_point_inverts_direction_cosines():
    dma = DMA()
    r = np.array([2.5, 5.0, 45.0, 400.0])
    phi = np.array([0.6, 1.2, 1.9, 2.4])
    rr, pp = plane_point(dma, *direction_cosines(dma, r, phi))
    np.testing.assert_allclose(rr, r, rtol=1e-12)
    np.testing.assert_allclose(pp, phi, rtol=1e-12)


def test_the_trusted_plane_point_of_one_direction_has_the_array_functions_bits():
    from nfsim.physics.far_field import array_centre_height, plane_point_trusted
    dma = DMA()
    cb = ssb_codebook(dma, NRParams())
    rows, cols = refinement_split(dma, NRParams(), cb)
    ux, uz = refinement_directions(cb, 3, rows, cols)
    ux, uz = np.concatenate([cb.ux, ux]), np.concatenate([cb.uz, uz])
    rr, pp = plane_point(dma, ux, uz)
    zc = array_centre_height(dma)
    for i in range(ux.size):
        r, phi = plane_point_trusted(zc, float(ux[i]), float(uz[i]))
        assert (r, phi) == (float(rr[i]), float(pp[i]))
        assert (r, phi) == tuple(float(v) for v in plane_point(dma, float(ux[i]), float(uz[i])))


def test_a_focused_sweep_whose_foci_are_not_valid_is_refused_by_name(monkeypatch):
    """The foci of a focused sweep are checked once per plan: a plan point at r = 0 (planted: no valid
    direction cosines give one) takes the checked path, which refuses it by name."""
    import types
    from nfsim.algorithms.tracking.protocol import BeamSweep
    from nfsim.sim import base_station
    config = nfsim.LinkConfig(r0=45.0)
    ue = types.SimpleNamespace(r=np.full(4, 45.0), phi=np.full(4, 1.2))
    streams = {k: np.random.default_rng(1) for k in ("scatterer", "noise")}
    sweep = BeamSweep("csi_rs", [0.3, 0.1], [-0.5, -0.4], focused=True)
    est = base_station.Estimator(config, streams, None, ue)
    est._snr_base = np.zeros(4)
    assert est._plane_points(sweep)[3] is True
    out = est.beam_sweep(sweep, 0, True)
    assert out.n_points == 2 and np.isfinite(out.rsrp).all()
    est = base_station.Estimator(config, streams, None, ue)
    est._snr_base = np.zeros(4)
    real = base_station.plane_point
    monkeypatch.setattr(base_station, "plane_point", lambda dma, ux, uz: (np.array([0.0, 5.0]), real(dma, ux, uz)[1]))
    assert est._plane_points(sweep)[3] is True  # a sweep's points are kept while it lives, across estimators
    sweep = BeamSweep("csi_rs", [0.3, 0.1], [-0.5, -0.4], focused=True)  # a new sweep: its points are computed
    assert est._plane_points(sweep)[3] is False
    with pytest.raises(ValueError, match=r"'r_hat' and 'phi_hat' must be finite with r_hat > 0 \(got \(0\.0, 1\.2"):
        est.beam_sweep(sweep, 0, True)


def test_a_sub_aperture_switches_the_other_elements_off_and_its_gain_is_the_brute_force_sum():
    dma = DMA(n_microstrips=6, n_elements=40, attenuation=0.5)
    mask = aperture_mask(dma, (3, 11))
    assert mask.sum() == 33
    grid = mask.reshape(6, 40)
    rows = np.flatnonzero(grid.any(axis=1))
    cols = np.flatnonzero(grid.any(axis=0))
    assert rows.tolist() == [1, 2, 3] and cols.tolist() == list(range(14, 25))  # centred
    w = plane_wave_weights(dma, 0.1, -0.2, active=(3, 11))
    assert np.all(np.abs(w[~mask]) < 1e-15)  # theta = -pi/2: a zero Lorentzian weight
    # the gain: element by element, the masked taper against the UE's exact spherical phases
    r, phi = 7.0, 1.3
    pos = dma.element_positions
    p = np.array([r * math.cos(phi), r * math.sin(phi), 0.0])
    d = np.linalg.norm(pos - p, axis=1)
    zc = dma.height + 0.5 * (dma.n_elements - 1) * dma.element_spacing
    taper = np.exp(-dma.attenuation * dma.feed_distance)
    total = sum(taper[e] * mask[e] * np.exp(2j * np.pi * (d[e] + 0.1 * pos[e, 0] - 0.2 * (pos[e, 2] - zc))
                                            / dma.wavelength) for e in range(dma.n_total))
    brute = abs(total) ** 2 / taper.sum() ** 2
    assert far_field_gain(dma, r, phi, 0.1, -0.2, active=(3, 11)) == pytest.approx(brute, rel=1e-10)
    assert FarFieldGain(dma, 0.1, -0.2, (3, 11)).gains(np.array([r]), np.array([phi]))[0] == pytest.approx(brute, rel=1e-9)


@pytest.mark.parametrize("active", [None, (9, 27)])
def test_the_plane_wave_bank_is_far_field_gain_over_a_codebook(active):
    dma = DMA(attenuation=0.3)
    rng = np.random.default_rng(5)
    ux = rng.uniform(-0.8, 0.8, 40)
    uz = rng.uniform(-0.55, -0.01, 40)
    for r, phi in [(3.0, 1.1), (45.0, 1.7), (300.0, 2.0)]:
        fast = PlaneWaveBank(dma, active).gains(r, phi, ux, uz)
        np.testing.assert_allclose(fast, far_field_gain(dma, r, phi, ux, uz, active=active), rtol=1e-8, atol=1e-12)


# -- codebooks ----------------------------------------------------------------------------------------------------
def test_the_ssb_codebook_tiles_the_field_of_view_and_its_worst_gain_is_the_exact_far_field_corner_gain():
    # a high array puts every UE-plane point at R >> the aperture^2 / lambda: the far-field limit, any u_z
    dma = DMA(n_microstrips=6, n_elements=60, height=2e5)
    p = NRParams(coverage_min_range_m=3.5e5, coverage_max_range_m=9.5e5)  # u_z from -0.5 to -0.2
    cb = ssb_codebook(dma, p)
    assert (cb.rows, cb.cols) == (9, 7) and cb.ux.size == 63  # odd columns: one on broadside
    assert abs(cb.ux[3]) < 1e-15
    ux, uz = cb.ux.reshape(9, 7), cb.uz.reshape(9, 7)  # row-major: beam = row * cols + col
    np.testing.assert_allclose(np.diff(ux, axis=1), cb.dx, rtol=1e-9)
    np.testing.assert_allclose(np.diff(uz, axis=0), cb.dz, rtol=1e-9)
    assert np.ptp(ux, axis=0).max() < 1e-12 and np.ptp(uz, axis=1).max() < 1e-12
    for beam in (8, 24, 38):  # interior cells
        ux, uz = cb.ux[beam] + 0.5 * cb.dx, cb.uz[beam] + 0.5 * cb.dz
        r, phi = plane_point(dma, ux, uz)
        exact = far_field_gain(dma, r, phi, cb.ux[beam], cb.uz[beam], active=cb.active)
        assert exact == pytest.approx(cb.worst_gain, rel=1e-4)
    # full-aperture SSB beams on the chapter's array leave far deeper gaps (module docstring)
    chapter = DMA()
    assert ssb_codebook(chapter).worst_gain > ssb_codebook(chapter, NRParams(ssb_active_elements=200)).worst_gain


def test_the_quantisation_gain_is_the_exact_far_field_gain_half_a_csi_rs_step_off():
    dma = DMA(n_microstrips=6, n_elements=60, height=2e5)
    p = NRParams(coverage_min_range_m=3.5e5, coverage_max_range_m=9.5e5)
    cb = ssb_codebook(dma, p)
    rows, cols = refinement_split(dma, p, cb)
    assert cols % 2 == 1 and rows * cols <= p.csi_rs_resources
    assert refinement_split(DMA()) == (10, 3)  # the chapter's array: 30 of the 32 resources
    ux, uz = refinement_directions(cb, 24, rows, cols)
    assert ux.min() > cb.ux[24] - cb.dx / 2 and ux.max() < cb.ux[24] + cb.dx / 2  # inside the SSB cell
    assert np.isclose(ux, cb.ux[24]).sum() == rows  # the middle column on the SSB beam's own u_x
    corner = (ux[0] + 0.5 * cb.dx / cols, uz[0] + 0.5 * cb.dz / rows)
    r, phi = plane_point(dma, *corner)
    assert far_field_gain(dma, r, phi, ux[0], uz[0]) == pytest.approx(quantisation_gain(dma, p), rel=1e-4)


# -- the schemes in the simulator ---------------------------------------------------------------------------------
def _still(dma, r, phi, duration=0.3, **fields):
    """A UE standing (almost) still at (r, phi) in the UE plane."""
    return nfsim.LinkConfig(dma=dma, r0=float(math.hypot(r, dma.centre_offset)), phi0=float(phi), trajectory="straight",
                            speed=1e-9, track_duration=duration, duration=duration, **fields)


def test_a_ue_still_on_a_codebook_direction_in_the_far_field_gets_the_ssb_beams_exact_gain():
    dma = DMA()
    p = NRParams(csi_rs_resources=0)  # P-1 only
    cb = ssb_codebook(dma, p)
    beam = (cb.rows - 1) * cb.cols + cb.cols // 2 + 1  # top row (the longest ranges), right of broadside
    r, phi = (float(v) for v in plane_point(dma, cb.ux[beam], cb.uz[beam]))
    assert r > 5 * 2 * (dma.element_spacing * cb.active[1]) ** 2 / dma.wavelength  # beyond 5x the SSB beam's r_RD
    run = nfsim.simulate(_still(dma, r, phi, scheme="nr", scheme_options={"nr": {"csi_rs_resources": 0}}), seed=3)
    ssb = run.slots[run.slots.grid_kind == "ssb"]
    assert len(ssb) == 14 and (ssb.nr_beam == beam).all()  # SSBs at TTIs 40, 80, ..., 560
    served = run.tti[run.tti.tti >= ssb.applied_tti.iloc[0]]
    expected = far_field_gain(dma, served.r_m.to_numpy(), served.phi_rad.to_numpy(), cb.ux[beam], cb.uz[beam],
                              active=cb.active)
    np.testing.assert_allclose(served.gain.to_numpy(), expected, rtol=1e-9)
    # the report delay: the first SSB (TTI 40, 5 TTIs of air) serves 2 ms = 4 TTIs after its burst ends
    first = ssb.iloc[0]
    assert first.tti == 40 and first.applied_tti == 40 + 5 - 1 + 4


def test_at_r0_far_beyond_r_rd_nr_keeps_the_genies_gain_within_the_computed_quantisation_loss():
    dma = DMA(n_microstrips=6, n_elements=24)  # aperture 0.12 m: r_RD = 2.9 m
    p = NRParams(csi_rs_resources=8)  # a coarse P-2 grid, so that the bound has something to bound
    cb = ssb_codebook(dma, p)
    beam = (cb.rows - 1) * cb.cols + cb.cols // 2
    # a UE well inside its SSB cell (no selection ambiguity), off every CSI-RS direction
    ux, uz = cb.ux[beam] + 0.13 * cb.dx, cb.uz[beam] + 0.21 * cb.dz
    r, phi = (float(v) for v in plane_point(dma, ux, uz))
    assert r > 10 * dma.rayleigh_distance
    # 30 dB above the default DL power (an SNR of ~47 dB): the UE's RSRP comparison then picks the best CSI-RS
    # beam whatever the noise draw (0 wrong picks in 100 seeds; at the default ~17 dB, 5 in 40)
    nr = nfsim.simulate(_still(dma, r, phi, scheme="nr", scheme_options={"nr": {"csi_rs_resources": 8}},
                               dl_power_dbm=35.0), seed=4)
    genie = nfsim.simulate(_still(dma, r, phi, scheme="genie", dl_power_dbm=35.0), seed=4)
    first = nr.slots[nr.slots.grid_kind == "csi_rs"].applied_tti.iloc[0]
    g_nr = nr.tti.gain.to_numpy()[first:]
    g_genie = genie.tti.gain.to_numpy()[first:]
    bound = quantisation_gain(dma, p)
    assert bound < 0.9  # the test means something: the grid is coarse enough to lose
    assert np.all(g_nr >= bound * g_genie)
    # and it is the best of its CSI-RS grid (the UE's measurement picked right at this SNR)
    rows, cols = refinement_split(dma, p, cb)
    qx, qz = refinement_directions(cb, beam, rows, cols)
    best = far_field_gain(dma, r, phi, qx, qz).max()
    assert g_nr[-1] == pytest.approx(best, rel=1e-6)


def test_a_planted_blockage_is_detected_after_exactly_the_configured_count_and_recovered_after_the_configured_time():
    # BFD period max(2 ms, CSI-RS 5 ms) = 10 TTIs; indications half a period after the sweeps: TTIs 5, 15, ...
    base = dict(scheme="nr", r0=45.0, duration=0.25, blockage_loss_db=100.0)
    for count, timer in [(3, 4), (2, 1), (5, 8), (1, 1)]:
        opts = {"nr": {"beam_failure_instance_max_count": count, "beam_failure_detection_timer": timer,
                       "recovery_time_ms": 4.0}}
        # blocked from TTI 103 on: instances at 105, 115, ... -> failure at 105 + 10 (count - 1)
        run = nfsim.simulate(nfsim.LinkConfig(blockages=((0.0515, 0.1),), scheme_options=opts, **base), seed=2)
        assert not run.tti.los.iloc[103] and run.tti.los.iloc[102]
        failures = run.requests[run.requests.reason == "beam_failure"]
        assert failures.detect_tti.iloc[0] == 105 + 10 * (count - 1)
        assert np.all(np.diff(failures.detect_tti.to_numpy()) >= 10 * count)  # the counter restarts
        recoveries = run.slots[run.slots.grid_kind == "recovery"]
        first = recoveries.iloc[0]
        before = run.slots[run.slots.tti < first.tti].iloc[-1]
        # the recovery starts at the detection, or when the sweep then under way has its beam serving ...
        assert first.tti == max(failures.detect_tti.iloc[0], before.applied_tti)
        assert first.trigger == "outage"
        # ... and its candidate serves 4 ms = 8 TTIs later
        assert first.applied_tti == first.tti + 8
        assert first.air_time_s == pytest.approx(4e-3)


def test_the_detection_timer_forgets_instances_that_are_too_far_apart():
    # four one-instance blockages between the sweeps (instances at TTIs 115, 125, 175, 185), max count
    # 3: 50 TTIs = 5 periods pass between the second and the third. A timer of 6 periods keeps counting
    # (failure at 175); one of 4 expires (restart at 175: 1, 2, no failure).
    tti = 0.5e-3
    blockages = tuple((k * tti, 5 * tti) for k in (113, 123, 173, 183))
    base = dict(scheme="nr", r0=45.0, duration=0.15, blockage_loss_db=100.0, blockages=blockages)
    runs = {timer: nfsim.simulate(nfsim.LinkConfig(scheme_options={"nr": {"beam_failure_detection_timer": timer}},
                                                   **base), seed=1) for timer in (4, 5, 6)}
    assert runs[6].requests.detect_tti.tolist() == [175]
    assert runs[5].requests.detect_tti.tolist() == [175]  # expired only after more than 5 periods
    assert runs[4].requests.detect_tti.tolist() == []


def test_nr_counts_its_ssb_and_csi_rs_air_time_as_overhead():
    run = nfsim.simulate(nfsim.LinkConfig(scheme="nr", r0=45.0, duration=0.5), seed=0)
    p = NRParams()
    ssb = (run.slots.grid_kind == "ssb").sum()
    csi = (run.slots.grid_kind == "csi_rs").sum()
    air = ssb * 63 * (4 * p.symbol_time + 1e-6) + csi * 30 * (p.symbol_time + 1e-6)  # 9 x 7 SSBs, 10 x 3 CSI-RS
    assert run.summary["pilot_overhead"] == pytest.approx(air / run.summary["duration_s"], rel=1e-12)
    assert ssb == 24 and run.summary["pilot_symbols"] == 0  # SSBs at TTIs 40, 80, ..., 960; no UL pilots


def test_the_near_field_refinement_focuses_and_recovers_the_short_range_gain():
    g = {}
    for scheme in ("nr", "nr_near"):
        runs = [nfsim.simulate(nfsim.LinkConfig(scheme=scheme, r0=5.0, duration=0.3), seed=s) for s in range(3)]
        g[scheme] = np.mean([run.summary["mean_gain"] for run in runs])
    assert g["nr"] < 0.2  # plane waves at 5 m: the near field (exactly pointed: 0.07)
    assert g["nr_near"] > 3 * g["nr"]


def test_the_nr_baseline_study_runs_and_draws_its_figure(tmp_path):
    from nfsim.study import load_scenario, run_study
    from nfsim.study.figures import draw_figures

    text = (Path(__file__).resolve().parents[1] / "scenarios" / "nr_baseline.toml").read_text()
    scenario = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "nr_baseline.toml")
    assert set(scenario.schemes) == {"nr", "nr_near", "adaptive", "every_tti", "genie"}
    assert scenario.trajectories == 200 and "r0" in scenario.swept and "speed" in scenario.swept
    small = text.replace("r0 = [3.0, 4.0, 5.0, 7.0, 10.0, 15.0, 25.0, 45.0, 70.0, 100.0, 150.0, 200.0, 300.0, 400.0]",
                         "r0 = [5.0, 100.0]").replace("speed = [3.0, 10.0, 30.0]", "speed = [10.0]")
    small = small.replace('schemes = ["nr", "nr_near", "adaptive", "every_tti", "genie"]', 'schemes = ["nr", "nr_near", "genie"]')
    assert small != text
    path = tmp_path / "nr.toml"
    path.write_text(small.replace("duration = 0.5", "duration = 0.2"))
    out = tmp_path / "out"
    run_study(load_scenario(path).with_overrides(trajectories=2), out, workers=0, progress=False)
    agg = pd.read_csv(out / "aggregate.csv")
    assert set(agg.scheme) == {"nr", "nr_near", "genie"} and agg.mean_gain.between(0, 1).all()
    assert (agg[agg.scheme == "nr"].mean_pilot_overhead > 0.1).all()  # SSB and CSI-RS air time
    assert [p.name for p in draw_figures(out)] == ["nr_vs_r0.png"]


@pytest.mark.parametrize("ssb_ms, csi_slots", [(20, 40), (20, 160), (20, 640), (10, 8), (40, 4), (80, 20), (5, 40)])
def test_ssbs_keep_their_periodic_grid_and_p2_follows_every_ssb_report(ssb_ms, csi_slots):
    opts = {"ssb_periodicity_ms": ssb_ms, "csi_rs_periodicity_slots": csi_slots}
    run = nfsim.simulate(nfsim.LinkConfig(scheme="nr", r0=45.0, duration=0.4, scheme_options={"nr": opts}), seed=3)
    slots = run.slots[run.slots.trigger != "initial"]
    period = round(ssb_ms * 1e-3 / 0.5e-3)
    ssb = slots[slots.grid_kind == "ssb"].tti.to_numpy()
    # every SSB occasion of the run, none off the grid (no recovery happens on this clear link)
    assert (slots.grid_kind != "recovery").all()
    assert ssb.tolist() == list(range(period, run.summary["n_tti"] - 5, period))  # logged once its 5 TTIs end
    csi = slots[slots.grid_kind == "csi_rs"]
    if ssb_ms > 5:  # room for P-2: a CSI-RS right after every SSB report that fits before the next SSB
        after = slots.tti.to_numpy()[np.flatnonzero(slots.grid_kind.to_numpy() == "ssb") + 1 if len(slots) else []]
        reported = [a for a, s in zip(slots.applied_tti.to_numpy()[slots.grid_kind.to_numpy() == "ssb"], ssb)
                    if a + 1 + 1 + 4 <= s + period]
        assert set(a + 1 for a in reported) <= set(csi.tti)
        assert len(csi) >= len(reported) and len(after) > 0
    else:  # a 5 ms SSB period and a 2 ms report delay leave no room for a CSI-RS
        assert csi.empty


def test_the_layer3_filter_and_the_hysteresis_move_the_anchor_as_planted():
    from nfsim.algorithms.tracking import Estimate, Fix

    def anchors(**opts):
        policy = nrmod.NRPolicy(DMA(), 0.5e-3, NRParams(**opts), near=False, reconfiguration_time=1e-6)
        state = policy.start(Fix(10.0, 1.5, 0), Fix(10.0, 1.5, 1)).state
        out = []
        for m5, m6 in [(1.0, 0.01), (0.6, 1.5), (0.6, 1.5)]:  # beam 6 overtakes beam 5 from the second report on
            k = state.next_ssb
            assert policy.plan(state, k, "scheduled").kind == "ssb"
            rsrp = np.full(policy.codebook.ux.size, 1e-3)
            rsrp[5], rsrp[6] = m5, m6
            state = policy.update(state, Estimate(0.0, 0.0, k, "scheduled", None, int(np.argmax(rsrp)), rsrp), k + 4).state
            out.append(state.ssb_best)
        return out

    # fc4 (a = 1/2): F2 = (0.8, 0.755) keeps beam 5, F3 = (0.7, 1.13) moves to 6; fc0 follows each report
    assert anchors() == [5, 5, 6]
    assert anchors(filter_coefficient=0) == [5, 6, 6]
    # a 3 dB hysteresis on the filtered values: F3 1.13 < 2 x 0.7, so beam 5 stays
    assert anchors(ssb_hysteresis_db=3.0) == [5, 5, 5]


def test_the_state_copy_is_dataclasses_replace():
    import dataclasses

    from nfsim.algorithms.tracking.nr import NRState

    state = NRState(40, 3, np.array([1.0, 2.0]), 0.25, -0.5, refined=True)
    for changes in ({}, {"ssb_best": 5, "trigger_csi": True}, {"ux": 0.1, "uz": 0.2, "refined": False},
                    {"next_ssb": 80, "ssb_rsrp": None}):
        got, want = state.replace(**changes), dataclasses.replace(state, **changes)
        assert type(got) is NRState and got.__dict__.keys() == want.__dict__.keys()
        assert all(got.__dict__[k] is want.__dict__[k] for k in want.__dict__)
        assert got is not state and state.next_ssb == 40 and state.refined
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.replace(ssb_best=1).ssb_best = 2
    with pytest.raises(TypeError, match="ssb_bets"):
        state.replace(ssb_bets=1)
