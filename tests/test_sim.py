"""The event-driven TDD link simulator (nfsim.sim): issue 4's "must show" list, chapter Secs. 4.3-5."""

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import nfsim
from nfsim.sim import LinkConfig, fixed_parameters, simulate

TTI = 0.5e-3
ISSUE_SUMMARY_FIELDS = (
    "scheme trajectory seed r0_m kappa delta duration_s mean_gain p05_gain min_gain frac_below_kappa "
    "n_estimations n_outage_requests mean_interval_s pilot_symbols pilot_overhead mean_radial_levels "
    "mean_points mean_position_error_m spectral_efficiency"
).split()


@pytest.fixture(scope="module")
def adaptive_run():
    """An adaptive run on a Bezier track at r0 = 25 m, 0.6 s (1201 TTIs)."""
    return simulate(LinkConfig(scheme="adaptive", r0=25.0, duration=0.6), seed=1)


# -- per-TTI gains ------------------------------------------------------------------------------------
def test_recorded_gain_is_the_exact_relative_gain_at_random_ttis(adaptive_run, dma):
    tti = adaptive_run.tti
    rng = np.random.default_rng(0)
    picks = rng.choice(len(tti), size=40, replace=False)
    for k in picks:
        row = tti.iloc[k]
        exact = float(nfsim.relative_gain(dma, row.r_m, row.phi_rad, row.focus_r_m, row.focus_phi_rad))
        # the simulator uses the fused BeamGain kernel (float64 polynomial trig, tested < 1e-9 in test_kernel)
        assert math.isclose(row.gain, exact, rel_tol=0.0, abs_tol=1e-9)


def test_beam_focus_is_the_estimate_of_the_latest_applied_slot(adaptive_run):
    tti, slots = adaptive_run.tti, adaptive_run.slots
    latest = np.searchsorted(slots.applied_tti.to_numpy(), tti.tti.to_numpy(), side="right") - 1
    np.testing.assert_array_equal(tti.focus_r_m.to_numpy(), slots.r_hat_m.to_numpy()[latest])
    np.testing.assert_array_equal(tti.focus_phi_rad.to_numpy(), slots.phi_hat_rad.to_numpy()[latest])
    # the two initial positions are known exactly; the true track is the trajectory's
    assert list(slots.trigger[:2]) == ["initial", "initial"] and slots.position_error_m[:2].max() == 0.0
    x, y = adaptive_run.trajectory.position(tti.time_s.to_numpy())
    np.testing.assert_allclose(tti.x_m, x, atol=1e-12)
    np.testing.assert_allclose(tti.y_m, y, atol=1e-12)


def test_genie_has_gain_one_in_every_tti_and_no_pilots():
    run = simulate(LinkConfig(scheme="genie", r0=25.0, duration=0.5), seed=2)
    gain = run.tti.gain.to_numpy()
    assert gain.size == 1001
    np.testing.assert_allclose(gain, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(run.tti.focus_r_m, run.tti.r_m)
    s = run.summary
    assert (s["n_estimations"], s["pilot_symbols"], s["pilot_overhead"], len(run.slots)) == (0, 0, 0.0, 0)
    assert not run.tti.pilot.any()


def test_dl_snr_and_spectral_efficiency_follow_their_definitions(adaptive_run, dma):
    tti, s = adaptive_run.tti, adaptive_run.summary
    k = 77
    r0 = float(dma.r0_from_r(tti.r_m[k]))
    expected = (float(nfsim.snr_db(dma, r0, tx_power_dbm=5.0, noise_dbm=-94.0)) + 10 * math.log10(dma.n_total / 4)
                + 10 * math.log10(tti.gain[k]))
    assert math.isclose(tti.snr_db[k], expected, rel_tol=1e-12)
    est = adaptive_run.slots[adaptive_run.slots.trigger != "initial"]
    air = est.S_r * 1e-6 + est.pilots_used * 1e-6
    overhead = air.sum() / (len(tti) * TTI)
    assert math.isclose(s["pilot_overhead"], overhead, rel_tol=1e-12)
    rate = np.log2(1 + 10 ** (tti.snr_db / 10)).mean()
    assert math.isclose(s["spectral_efficiency"], (1 - overhead) * rate, rel_tol=1e-12)
    assert s["pilot_symbols"] == est.pilots_used.sum() and (est.pilots_used <= 200).all()
    # M = floor(N_p / S_r) pilots on each of the S_r analog configurations
    np.testing.assert_array_equal(est.pilots_used, (200 // est.S_r) * est.S_r)
    assert tti.pilot.sum() == len(est)  # each burst fits in one TTI with the default timing


def test_summary_holds_the_issue_fields(adaptive_run):
    s = adaptive_run.summary
    assert set(ISSUE_SUMMARY_FIELDS) <= set(s)
    assert s["scheme"] == "adaptive" and s["trajectory"] == "bezier" and s["seed"] == 1 and s["r0_m"] == 25.0
    assert math.isclose(s["duration_s"], 1201 * TTI)
    gain = adaptive_run.tti.gain
    assert math.isclose(s["mean_gain"], gain.mean()) and math.isclose(s["min_gain"], gain.min())
    assert math.isclose(s["frac_below_kappa"], (gain < 0.5).mean())
    cols = {"time_s", "tti", "r_m", "phi_rad", "x_m", "y_m", "focus_r_m", "focus_phi_rad", "gain", "snr_db", "pilot",
            "los"}
    assert cols <= set(adaptive_run.tti.columns)
    cols = {"time_s", "tti", "trigger", "r_hat_m", "phi_hat_rad", "position_error_m", "S_r", "points", "pilots_used",
            "t_c_s", "u_hat_mps", "radius_m"}
    assert cols <= set(adaptive_run.slots.columns)


# -- event count ----------------------------------------------------------------------------------------
def _fixed_straight(duration, tti=TTI):
    cfg = LinkConfig(scheme="fixed", r0=25.0, trajectory="straight", track_duration=2.0, duration=duration, tti=tti,
                     t_fix=0.01, dr_fix=0.23, dphi_fix=0.011)
    return simulate(cfg, seed=4)


def test_events_grow_with_estimations_not_with_ttis():
    base = _fixed_straight(0.2)
    longer = _fixed_straight(2.0)
    finer = _fixed_straight(0.2, tti=TTI / 10)
    sb, sl, sf = base.summary, longer.summary, finer.summary
    # 10x longer at the same estimation rate: ~10x the estimations and ~10x the events
    assert 9 <= sl["n_estimations"] / sb["n_estimations"] <= 11
    assert 8 <= sl["n_events"] / sb["n_events"] <= 12
    # 10x finer TTIs, the same estimations: ~the same events, though 10x the TTIs (measured 85 -> 104:
    # a 0.22 ms burst now spans 5 TTIs of 0.05 ms, one more timeout per slot)
    assert sf["n_tti"] == 10 * (sb["n_tti"] - 1) + 1
    assert abs(sf["n_estimations"] - sb["n_estimations"]) <= 1
    assert 0.8 <= sf["n_events"] / sb["n_events"] <= 1.5
    assert sf["n_events"] < sf["n_tti"] / 10


def test_adaptive_run_wakes_far_less_often_than_every_tti(adaptive_run):
    s = adaptive_run.summary
    assert s["n_events"] < 0.3 * s["n_tti"]


# -- schedules ------------------------------------------------------------------------------------------
def test_adaptive_intervals_are_floor_tc_over_tti_from_its_own_estimates(dma):
    """Constant-speed straight track: recompute Alg. 2 steps 12-15 from the slots table, independently."""
    cfg = LinkConfig(scheme="adaptive", r0=20.0, trajectory="straight", heading=0.4, track_duration=1.2,
                     outage_gain=0.0)
    slots = simulate(cfg, seed=5).slots
    assert (slots.trigger[2:] == "scheduled").all() and len(slots) >= 8
    k = slots.tti.to_numpy()
    x = slots.r_hat_m * np.cos(slots.phi_hat_rad)
    y = slots.r_hat_m * np.sin(slots.phi_hat_rad)
    speeds = []
    for i in range(1, len(slots)):
        speeds.append(math.hypot(x[i] - x[i - 1], y[i] - y[i - 1]) / ((k[i] - k[i - 1]) * TTI))
        n = len(speeds)
        w = np.array([2.0**j for j in range(n)]) / (2.0**n - 1)  # gamma = 2: the printed weights
        u_hat = max(float(np.dot(w, speeds)), 2.5)
        c = float(nfsim.coherence_distance(dma, slots.r_hat_m[i], slots.phi_hat_rad[i], 0.5))
        t_c = c / (u_hat * 1.5)
        assert math.isclose(slots.t_c_s[i], t_c, rel_tol=1e-9)
        assert math.isclose(slots.u_hat_mps[i], u_hat, rel_tol=1e-9)
        if i + 1 < len(slots):
            assert k[i + 1] - k[i] == max(1, math.floor(t_c / TTI))


def test_fixed_keeps_its_interval():
    run = _fixed_straight(0.5)
    gaps = np.diff(run.slots.tti.to_numpy()[1:])
    assert run.summary["n_outage_requests"] == 0
    np.testing.assert_array_equal(gaps, 20)  # floor(10 ms / 0.5 ms)


def test_every_tti_estimates_in_every_tti():
    run = simulate(LinkConfig(scheme="every_tti", r0=25.0, duration=0.02), seed=3)
    np.testing.assert_array_equal(run.slots.tti, np.arange(41))
    assert list(run.slots.trigger[2:].unique()) == ["scheduled"]
    np.testing.assert_array_equal(run.tti.pilot, np.arange(41) >= 2)


def test_fixed_without_parameters_takes_them_from_an_adaptive_run():
    cfg = LinkConfig(scheme="adaptive", r0=25.0, duration=0.4)
    adaptive = simulate(cfg, seed=6)
    derived = fixed_parameters(adaptive.slots)
    est = adaptive.slots[adaptive.slots.trigger != "initial"]
    assert math.isclose(derived["t_fix"], est.t_c_s.mean())
    assert math.isclose(derived["dr_fix"], (0.5 * (est.depth_minus_m + est.depth_plus_m)).mean())
    assert math.isclose(derived["dphi_fix"], est.width_rad.mean())
    fixed = simulate(cfg.replace(scheme="fixed"), seed=6)
    assert math.isclose(fixed.config.t_fix, derived["t_fix"]) and math.isclose(fixed.config.dr_fix, derived["dr_fix"])
    pd.testing.assert_frame_equal(fixed.tti[["x_m", "y_m"]], adaptive.tti[["x_m", "y_m"]])
    # the result says what was derived, from what
    rec = fixed.derived
    assert rec["source"] == "adaptive" and rec["seed"] == 6 and rec["n_slots"] == len(est)
    assert (rec["t_fix"], rec["dr_fix"], rec["dphi_fix"]) == (derived["t_fix"], derived["dr_fix"], derived["dphi_fix"])
    assert adaptive.derived is None
    given = simulate(cfg.replace(scheme="fixed", t_fix=0.01, dr_fix=0.05, dphi_fix=0.01), seed=6)
    assert given.derived is None


def test_cli_simulate_says_what_the_fixed_benchmark_was_derived_from(capsys):
    from nfsim.cli import main

    assert main(["simulate", "--scheme", "fixed", "--duration", "0.2", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "derived from the adaptive run on the same track and seed 3" in out


# -- outages --------------------------------------------------------------------------------------------
def test_forced_blockage_triggers_an_outage_request_after_the_delay():
    block_at, delay = 0.2, 2e-3
    cfg = LinkConfig(scheme="adaptive", r0=25.0, trajectory="straight", track_duration=0.5,
                     blockages=((block_at, 0.05),), request_delay=delay)
    run = simulate(cfg, seed=3)
    start = round(block_at / TTI)
    req = run.requests.iloc[0]
    assert (req.detect_tti, req.arrive_tti, req.reason, bool(req.served)) == (start, start + 4, "blockage", True)
    slot = run.slots[run.slots.tti == start + 4].iloc[0]
    assert slot.trigger == "outage" and not slot.los
    before = run.slots[run.slots.tti < start + 4].iloc[-1]
    assert before.tti + before.interval_ttis > start + 4  # the BS's wait was cut short
    los = run.tti.los.to_numpy()
    np.testing.assert_array_equal(np.flatnonzero(~los), np.arange(start, start + 100))
    # the blocked LoS costs 30 dB of DL SNR
    k = start + 2
    assert math.isclose(run.tti.snr_db[k] - run.tti.snr_db[k - 3], 10 * math.log10(run.tti.gain[k] / run.tti.gain[k - 3])
                        - 30.0, abs_tol=0.01)


def test_gain_outage_is_found_from_the_segment_and_requested():
    """A fixed beam kept for 1 s on a fast radial track: the UE asks when its gain drops below 0.1."""
    cfg = LinkConfig(scheme="fixed", r0=10.0, trajectory="straight", heading=np.pi / 2, track_duration=0.3,
                     t_fix=1.0, dr_fix=0.05, dphi_fix=0.011, outage_gain=0.1, request_delay=1e-3)
    run = simulate(cfg, seed=3)
    gain = run.tti.gain.to_numpy()
    assert len(run.requests) >= 2
    applied = run.slots.applied_tti.to_numpy()
    for q in run.requests.itertuples():
        seg_start = applied[applied <= q.detect_tti].max()
        first_below = seg_start + int(np.argmax(gain[seg_start:] < 0.1))
        assert q.detect_tti == first_below and q.reason == "gain" and q.arrive_tti == q.detect_tti + 2
        assert run.slots.set_index("tti").loc[q.arrive_tti, "trigger"] == "outage"
    # consecutive outage slots search a growing circle (capped at half the range)
    out = run.slots[run.slots.trigger == "outage"]
    assert (out.radius_m.to_numpy() <= 0.5 * run.slots.r_hat_m.shift(1)[out.index].to_numpy() + 1e-12).all()


# -- seeds ----------------------------------------------------------------------------------------------
def test_same_seed_same_tables_and_different_seeds_differ():
    cfg = LinkConfig(scheme="adaptive", r0=15.0, duration=0.3)
    a, b, c = simulate(cfg, seed=7), simulate(cfg, seed=7), simulate(cfg, seed=8)
    pd.testing.assert_frame_equal(a.tti, b.tti)
    pd.testing.assert_frame_equal(a.slots, b.slots)
    assert not np.allclose(a.tti.x_m, c.tti.x_m)
    assert not a.slots.r_hat_m.equals(c.slots.r_hat_m)
    # a SeedSequence object passed twice gives the same run (it is not consumed)
    ss = np.random.SeedSequence(7)
    pd.testing.assert_frame_equal(simulate(cfg, seed=ss).slots, simulate(cfg, seed=ss).slots)


def test_streams_are_independent():
    """Switching random blockage on changes neither the trajectory nor the first slots' noise."""
    cfg = LinkConfig(scheme="adaptive", r0=25.0, duration=0.3)
    plain = simulate(cfg, seed=9)
    blocked = simulate(cfg.replace(blockage_rate=20.0, blockage_mean_duration=0.01), seed=9)
    pd.testing.assert_frame_equal(plain.tti[["x_m", "y_m"]], blocked.tti[["x_m", "y_m"]])
    assert not blocked.tti.los.all()
    # the first estimation slot searches about the same exact initial position with the same scatterer
    # draw, scaled to its circle (an outage request may have grown that circle)

    def offset(run):
        sl = run.slots
        dx = sl.scatterer_r_m[2] * np.cos(sl.scatterer_phi_rad[2]) - sl.r_hat_m[1] * np.cos(sl.phi_hat_rad[1])
        dy = sl.scatterer_r_m[2] * np.sin(sl.scatterer_phi_rad[2]) - sl.r_hat_m[1] * np.sin(sl.phi_hat_rad[1])
        return np.array([dx, dy]) / sl.radius_m[2]

    np.testing.assert_allclose(offset(plain), offset(blocked), atol=1e-9)


def test_sampled_user_track_is_used():
    t = np.linspace(0, 0.2, 5)
    tr = nfsim.sampled_trajectory(t, 1.0 + 10 * t, np.full(5, 20.0))
    run = simulate(LinkConfig(scheme="adaptive"), seed=1, trajectory=tr)
    assert run.summary["trajectory"] == "sampled" and len(run.tti) == 401
    np.testing.assert_allclose(run.tti.y_m, 20.0)


# -- the chapter's claim on a seeded batch of Bezier trajectories -------------------------------------
def _batch(r0, seeds, *, duration=None, scheme="adaptive"):
    runs = [simulate(LinkConfig(scheme=scheme, r0=r0, kappa=0.5, duration=duration), seed=s) for s in seeds]
    gains = np.concatenate([run.tti.gain.to_numpy() for run in runs])
    return runs, float(np.mean(gains >= 0.5))


def _claim(n_trajectories, n_pilot_compare, pilot_duration):
    for r0 in (5.0, 25.0, 45.0):
        runs, share = _batch(r0, range(n_trajectories))
        assert share >= 0.95, f"r0 = {r0} m: gain >= kappa in {share:.4f} of the TTIs"
        # every_tti spends more pilots than adaptive on the same tracks (over a common window:
        # every_tti costs one sweep per TTI)
        ad, _ = _batch(r0, range(n_pilot_compare), duration=pilot_duration)
        ev, _ = _batch(r0, range(n_pilot_compare), duration=pilot_duration, scheme="every_tti")
        assert sum(r.summary["pilot_symbols"] for r in ev) > sum(r.summary["pilot_symbols"] for r in ad)


def test_adaptive_keeps_kappa_on_a_small_seeded_batch():
    """CI variant of the chapter's claim: 4 Bezier trajectories per r0 (the full 30 is marked slow)."""
    _claim(4, 2, 0.05)


@pytest.mark.slow
def test_adaptive_keeps_kappa_on_30_bezier_trajectories():
    """The chapter's claim (Sec. 5, Fig. 'mean_snr_over_kappa'): 30 trajectories per r0 = 5, 25, 45 m."""
    _claim(30, 10, 0.1)


# -- bad configuration ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(kappa=1.5), "'kappa' must be in the open interval (0, 1) (got 1.5)"),
        (dict(scheme="greedy"), "'scheme' must be one of adaptive, fixed, every_tti, genie, predictive, nr, nr_near (got 'greedy')"),
        (dict(tti=0.0), "'tti' must be > 0 (got 0.0)"),
        (dict(pilots=0), "'pilots' must be >= 1 (got 0)"),
        (dict(r0=0.5), "'r0' must be > 1.4975 (got 0.5)"),
        (dict(outage_gain=1.0), "'outage_gain' must be >= 0 and < 1 (got 1.0)"),
        (dict(request_delay=-1e-3), "'request_delay' must be >= 0 (got -0.001)"),
        (dict(speed=float("nan")), "'speed' must be a number, not NaN (got nan)"),
        (dict(trajectory="spiral"), "'trajectory' must be one of bezier, straight, circle (got 'spiral')"),
        (dict(blockages=((0.1, -1.0),)), "'blockages duration' must be > 0 (got -1.0)"),
        (dict(t_fix=0.0), "'t_fix' must be > 0 (got 0.0)"),
        (dict(duration=1e-4), "'duration' must be >= 0.001 s, 3 TTIs of 0.0005 s (got 0.0001)"),
        (dict(duration=0.05, tti=0.05), "'duration' must be >= 0.1 s, 3 TTIs of 0.05 s (got 0.05)"),
        (dict(dma=nfsim.DMA(n_elements=100_000)), "'r0' must be > 250.998 (got 25.0): no UE is nearer the array centre "
                                                  "than the UE plane is, 250.998 m away (|z0 + (N_e - 1) d_e / 2| with "
                                                  "z0 = 1 m, N_e = 100000, d_e = 0.005 m)"),
    ],
)
def test_bad_config_values_name_field_rule_and_value(kwargs, message):
    with pytest.raises(ValueError) as exc:
        LinkConfig(**kwargs)
    assert message in str(exc.value)


def test_config_from_dict_refuses_unknown_keys_and_round_trips():
    with pytest.raises(TypeError, match="unknown LinkConfig field 'kapa'"):
        LinkConfig.from_dict({"kapa": 0.5})
    cfg = LinkConfig(scheme="fixed", r0=15.0, t_fix=0.02, blockages=((0.1, 0.02),), dma=nfsim.DMA(n_elements=100))
    assert LinkConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(TypeError, match="unknown LinkConfig field 'r00'"):
        cfg.replace(r00=3)


def test_a_run_too_short_names_the_field_that_made_it_so(tmp_path):
    from nfsim.sim import check_track, sampled_trajectory

    with pytest.raises(ValueError) as info:  # the track's duration is its length / speed
        simulate(LinkConfig(speed=1e9), seed=1)
    assert str(info.value) == ("'speed' must be <= 2.405e+04 m/s on this track at 'tti' = 0.0005 s (got 1000000000.0): "
                               "its 24.05 m would last 2.4e-08 s, less than 3 TTIs")
    with pytest.raises(ValueError, match=r"^'track_duration' must be >= 0.001 s, 3 TTIs of 0.0005 s \(got 0.0002\)$"):
        simulate(LinkConfig(trajectory="straight", track_duration=2e-4), seed=1)
    short = sampled_trajectory([0.0, 2e-4], [0.0, 1.0], [20.0, 20.0])
    with pytest.raises(ValueError, match=r"^'trajectory' must last at least 0.001 s, 3 TTIs of 0.0005 s \(got a track "
                                         r"of 0.0002 s\)$"):
        simulate(LinkConfig(), seed=1, trajectory=short)
    # before any work, without a draw (the scenario loader checks every point so)
    with pytest.raises(ValueError, match=r"^'speed' must be <= 1.414e\+05 m/s at 'tti' = 0.0005 s \(got 1000000000.0\)"):
        check_track(LinkConfig(speed=1e9))
    with pytest.raises(ValueError, match="'min_range' must be below the scenario point's distance"):
        check_track(LinkConfig(min_range=1000.0))
    with pytest.raises(ValueError, match=r"'pilots' must be <= 2000 \(got 1000000\)"):
        check_track(LinkConfig(trajectory="circle", duration=2e-3, pilots=10**6))
    check_track(LinkConfig())


def test_a_record_that_cannot_be_written_is_refused_before_the_run(tmp_path, monkeypatch):
    import nfsim.sim.engine as engine

    monkeypatch.setattr(engine, "_run_cell", lambda *a, **k: pytest.fail("the run started"))
    for bad in (tmp_path / "no" / "run.rrd", tmp_path, tmp_path / "run.txt"):
        with pytest.raises(ValueError, match=r"^'record' must be "):
            simulate(LinkConfig(duration=0.05), seed=1, record=bad)
    with pytest.raises(ValueError, match=r"^'record' must be a file in an existing folder"):
        simulate(nfsim.CellConfig(LinkConfig(duration=0.05), users=2), seed=1, record=tmp_path / "no" / "c.rrd")


def test_run_level_errors():
    # duration caps the run at the track's end
    capped = simulate(LinkConfig(trajectory="straight", track_duration=0.1, duration=0.2, scheme="genie"), seed=1)
    assert capped.summary["duration_s"] == pytest.approx(0.1005)  # 201 TTIs of 0.5 ms
    with pytest.raises(ValueError, match="'seed' must be >= 0"):
        simulate(LinkConfig(duration=0.1), seed=-1)
    with pytest.raises(TypeError, match="'config' must be a LinkConfig"):
        simulate("adaptive")


def test_cli_simulate_prints_the_summary(capsys):
    from nfsim.cli import main

    assert main(["simulate", "--scheme", "adaptive", "--r0", "25", "--seed", "1", "--duration", "0.1"]) == 0
    out = capsys.readouterr().out
    for field in ISSUE_SUMMARY_FIELDS:
        assert field in out
    assert "adaptive" in out


def test_cli_compare_prints_four_schemes(capsys):
    from nfsim.cli import main

    assert main(["compare", "--duration", "0.02"]) == 0
    out = capsys.readouterr().out
    for scheme in ("adaptive", "fixed", "every_tti", "genie"):
        assert scheme in out
    assert "mean_gain" in out and "spectral_efficiency" in out


def test_cli_bad_value_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "-m", "nfsim.cli", "simulate", "--kappa", "1.5", "--duration", "0.1"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "'kappa' must be in the open interval (0, 1) (got 1.5)" in lines[0]


# -- the policy protocol's seams: plans in the slot table, beam schedules that move --------------------------
def test_the_slot_table_stores_each_plan():
    run = simulate(LinkConfig(scheme="adaptive", r0=15.0, duration=0.5, blockage_rate=10.0), seed=12)
    s = run.slots
    est = s[s.trigger != "initial"]
    prev = s.shift(1)[s.trigger != "initial"]
    # Algorithm 2 searches around its previous estimate, c_kappa (1 + e_c) wide, grown on outages
    np.testing.assert_array_equal(est.centre_r_m, prev.r_hat_m)
    np.testing.assert_array_equal(est.centre_phi_rad, prev.phi_hat_rad)
    sched = est.trigger == "scheduled"
    np.testing.assert_allclose(est.plan_radius_m[sched], np.minimum(2.5 * prev.c_kappa_m[sched],
                                                                    0.5 * prev.r_hat_m[sched]), rtol=1e-12)
    assert (est.radius_m <= est.plan_radius_m).all() and set(est.grid_kind) == {"nonuniform"}
    assert (s.ue == 0).all() and (run.tti.ue == 0).all()
    assert np.isnan(s.centre_r_m[s.trigger == "initial"]).all()


def test_a_beam_schedule_that_moves_between_estimations():
    from nfsim.algorithms.tracking import Decision, LinearFocus, SearchPlan

    class Steer:
        """Every 40 TTIs an estimate; between them the beam moves on along the last two estimates' line."""

        estimates = True

        def __init__(self, link, params):
            self.tti, self.delta = link.tti, link.delta

        def _decision(self, prev, new, now):
            (x0, y0, k0), (x1, y1, k1) = prev, new
            vx, vy = (x1 - x0) / ((k1 - k0) * self.tti), (y1 - y0) / ((k1 - k0) * self.tti)
            # the beam is applied at ``now``: the focus at now is the estimate moved on by (now - k1) TTIs
            t = (now - k1) * self.tti
            beam = LinearFocus(now, x1 + vx * t, y1 + vy * t, vx, vy, self.tti, every=3)
            return Decision(new, 40, beam)

        def start(self, first, second):
            xy = lambda f: (f.r * np.cos(f.phi), f.r * np.sin(f.phi), f.tti)  # noqa: E731
            self.prev = xy(first)
            return self._decision(self.prev, xy(second), second.tti)

        def plan(self, state, now, trigger):
            return SearchPlan(float(np.hypot(state[0], state[1])), float(np.arctan2(state[1], state[0])), 0.3,
                              "nonuniform", self.delta)

        def update(self, state, estimate, now):
            new = (estimate.r * np.cos(estimate.phi), estimate.r * np.sin(estimate.phi), estimate.tti)
            return self._decision(state, new, now)

    nfsim.register_scheme("steer_test", Steer)
    try:
        cfg = LinkConfig(scheme="steer_test", r0=20.0, trajectory="straight", speed=10.0, track_duration=0.3)
        run = simulate(cfg, seed=2)
    finally:
        nfsim.unregister_scheme("steer_test")
    tti = run.tti
    # the focus moves inside a segment, held for 3 TTIs at a time
    seg = tti.segment.to_numpy()
    fr = tti.focus_r_m.to_numpy()
    inside = (seg[1:] == seg[:-1])
    changes = inside & (fr[1:] != fr[:-1])
    assert changes.sum() > 50
    k = tti.tti.to_numpy()
    starts = np.asarray(run.slots.applied_tti)
    since = k - starts[seg]
    assert not (changes & (since[1:] % 3 != 0)).any()
    # each refocus is marked and costs one analog reconfiguration of air time
    refocus = tti.refocus.to_numpy()
    np.testing.assert_array_equal(refocus, (since > 0) & (since % 3 == 0))  # every 3 TTIs after the decision
    assert not (changes & ~refocus[1:]).any()  # the focus changes only when it is refocused
    est = run.slots[run.slots.trigger != "initial"]
    air = est.air_time_s.sum() + refocus.sum() * cfg.reconfiguration_time
    assert np.isclose(run.summary["pilot_overhead"], air / (len(tti) * cfg.tti), rtol=1e-12)
    # and every TTI's gain is the exact relative gain of its own focus
    exact = nfsim.relative_gain(cfg.dma, tti.r_m, tti.phi_rad, tti.focus_r_m, tti.focus_phi_rad)
    np.testing.assert_allclose(tti.gain, exact, rtol=0, atol=1e-9)
    # on a straight track at constant speed the steered beam stays on the UE (noise-limited estimates aside)
    assert run.summary["mean_gain"] > 0.8


def test_compile_clock_counts_a_first_compile_and_not_a_second_call():
    import time

    import numba

    from nfsim.sim.commands import CompileClock

    @numba.njit(cache=False)
    def fresh(x):  # a kernel no other test compiled: its first call compiles it here
        return x * 2.0 + 1.0

    with CompileClock() as clock:
        assert fresh(1.0) == 3.0
    first = clock.seconds
    assert first > 0.0
    with CompileClock() as again:
        fresh(2.0)
    assert again.seconds == 0.0
    assert "compiling" not in again.closing(time.perf_counter())
    clock.seconds = 9.1
    assert clock.closing(time.perf_counter()).endswith(", 9.1 s of it compiling kernels on first use (cached for the next runs)")
