"""Several base stations and the handover between them (nfsim.sim.multi_bs): planted crossings, A3's time to
trigger, radio link failure, ping-pongs, the one-site deployment as the single link, every scheme under every
policy, and bad input refused in one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

import nfsim
from nfsim.algorithms.handover import ms_to_ticks
from nfsim.algorithms.tracking import Fix, TrackFix
from nfsim.physics import Deployment, Site
from nfsim.sim import multi_bs
from nfsim.sim.mobility import WorldTrack
from nfsim.sim.multi_bs import HandoverParams, MultiBSConfig, simulate_multi_bs

TTI = 0.5e-3


def _corridor(n=2, spacing=20.0, *, scheme="adaptive", speed=10.0, policy="sensing", **handover):
    return MultiBSConfig(link=nfsim.LinkConfig(scheme=scheme, speed=speed), deployment=Deployment.corridor(n, spacing),
                         handover=HandoverParams(policy=policy, **handover))


@pytest.mark.parametrize("scheme", ["adaptive", "predictive", "nr"])
def test_a_one_site_deployment_is_the_single_link_bit_for_bit(scheme):
    link = nfsim.LinkConfig(scheme=scheme, r0=12.0, duration=0.4)
    single = nfsim.simulate(link, 7)
    multi = simulate_multi_bs(MultiBSConfig(link=link, deployment=Deployment.single(link.dma), track="link"), 7)
    assert multi.events["tti"].size == 0
    (segment,) = multi.segments
    for column in ("gain", "snr_db", "pilot", "r_m", "phi_rad"):
        np.testing.assert_array_equal(segment["tti"][column], np.asarray(single.tti[column]), err_msg=column)
    np.testing.assert_array_equal(multi.tti["gain"], np.asarray(single.tti["gain"]))
    np.testing.assert_array_equal(multi.tti["snr_db"], np.asarray(single.tti["snr_db"]))
    for column in ("tti", "r_hat_m", "phi_hat_rad", "pilots_used"):
        np.testing.assert_array_equal(segment["slots"][column], np.asarray(single.slots[column]), err_msg=column)
    assert multi.summary["mean_gain"] == single.summary["mean_gain"]
    assert multi.summary["pilot_overhead"] == pytest.approx(single.summary["pilot_overhead"], rel=1e-12)
    assert multi.summary["spectral_efficiency"] == pytest.approx(single.summary["spectral_efficiency"], rel=1e-12)


def test_genie_hands_over_at_the_planted_midpoints():
    # sites at x = 0, 20, 40 facing a lane 10 m in front; the UE from x = -10 at 10 m/s: equidistant from two
    # sites (the same DMA: the same SNR) at x = 10 and 30, t = 2 and 4 s, TTIs 4000 and 8000; the tie goes
    # to the lower index, so the next site serves from TTI 4001 and 8001
    res = simulate_multi_bs(_corridor(3, policy="genie"), 0)
    assert res.events["tti"].tolist() == [4001, 8001]
    assert res.events["source"].tolist() == [0, 1] and res.events["target"].tolist() == [1, 2]
    assert res.events["resumes_tti"].tolist() == [4001, 8001]  # no interruption
    assert (res.tti["serving"] >= 0).all()
    x = res.tti["x_m"]
    assert x[4000] == pytest.approx(10.0, abs=1e-9) and x[8000] == pytest.approx(30.0, abs=1e-9)
    assert res.summary["n_handovers"] == 2 and res.summary["ping_pong_rate"] == 0.0


@pytest.mark.parametrize("scheme", ["adaptive", "predictive"])
def test_sensing_hands_over_once_between_two_sites_near_the_crossing_with_the_track(scheme):
    res = simulate_multi_bs(_corridor(2, scheme=scheme, hysteresis_db=0.0), 3)
    assert res.events["kind"].tolist() == ["handover"]
    (end,) = res.events["tti"]
    crossing = 4000  # x = 10 m, equidistant
    seg0 = res.segments[0]["slots"]
    est = seg0["trigger"] != "initial"
    gap = int(np.max(np.diff(seg0["tti"][est])))  # the tracker's longest interval between slots
    assert crossing - 2 * gap <= end <= crossing + 2 * gap + ms_to_ticks(1.0, TTI), (end, gap)
    # the target starts from the transferred track (not the true position) with a sweep at once
    seg1 = res.segments[1]["slots"]
    assert seg1["trigger"][0] == "initial" and seg1["position_error_m"][0] > 0.0
    assert seg1["tti"][1] == 1 and seg1["trigger"][1] == "scheduled"
    (resumes,) = res.events["resumes_tti"]
    assert resumes - end == ms_to_ticks(32.0, TTI)
    assert (res.tti["serving"][end:resumes] == -1).all() and (res.tti["gain"][end:resumes] == 0.0).all()


def test_a3_fires_time_to_trigger_after_the_planted_crossing(monkeypatch):
    # planted filtered RSRPs: site 1 exceeds site 0 by more than offset + hysteresis (3 + 1 dB) from TTI 3000 on
    ttt_ms, period = 320, 40

    def planted(self):
        ks = np.arange(0, self.n, period)
        f = np.vstack([np.full(ks.size, 20.0), np.where(ks >= 3000, 24.5, 23.5)])
        return ks, f

    monkeypatch.setattr(multi_bs._Context, "filtered_rsrp", planted)
    res = simulate_multi_bs(_corridor(2, policy="a3", a3=dict(time_to_trigger_ms=ttt_ms), latency_ms=2.0), 0)
    ttt = ms_to_ticks(ttt_ms, TTI)
    report = 3000 + ttt  # an occasion: 3000 + 640
    assert report % period == 0
    assert res.events["tti"].tolist()[0] == report + 2 * ms_to_ticks(2.0, TTI)
    assert res.events["kind"].tolist()[0] == "handover" and res.events["target"].tolist()[0] == 1


def test_a3_on_real_rsrps_hands_over_late_but_once():
    res = simulate_multi_bs(_corridor(2, policy="a3"), 1)
    assert res.events["kind"].tolist() == ["handover"]
    assert res.events["tti"][0] > 4000  # the offset and hysteresis and timeToTrigger: after the crossing


def test_radio_link_failure_after_n310_out_of_sync_and_t310(monkeypatch):
    # a 60 dB blockage from 1.0 s to 1.3 s: out-of-sync indications every 10 ms (20 TTIs) from TTI 2000;
    # n310 = 2: T310 starts at the second (2020), 200 ms (400 TTIs) later the radio link fails
    cfg = _corridor(2, policy="a3", rlf=dict(t310_ms=200, n310=2))
    link = cfg.link.replace(blockages=((1.0, 0.3),), blockage_loss_db=60.0)
    res = simulate_multi_bs(MultiBSConfig(link=link, deployment=cfg.deployment, handover=cfg.handover), 2)
    assert res.events["kind"][0] == "rlf" and res.events["tti"][0] == 2020 + 400
    assert res.events["resumes_tti"][0] == 2420 + ms_to_ticks(200.0, TTI)
    assert res.summary["n_rlf"] >= 1


def test_a_planted_back_and_forth_counts_its_ping_pongs():
    def bounce(ctx, site, a, b, segment):
        end = a + 400  # 0.2 s a stay
        return (end, "handover", 1 - site) if end <= b else None

    multi_bs.register_handover("bounce", bounce)
    try:
        res = simulate_multi_bs(_corridor(2, policy="bounce", interruption_ms=0.0), 0)
    finally:
        multi_bs.unregister_handover("bounce")
    kinds = res.events["kind"].tolist()
    n = kinds.count("handover")
    assert n >= 5
    # every handover after the first returns to the site the previous one left, 0.2 s later
    assert res.events["ping_pong"].tolist()[:n] == [False] + [True] * (n - 1)
    assert res.summary["n_ping_pongs"] == n - 1


@pytest.mark.parametrize("policy", ["genie", "a3", "sensing"])
@pytest.mark.parametrize("scheme", nfsim.scheme_names())
def test_every_scheme_runs_under_every_policy(scheme, policy):
    res = simulate_multi_bs(_corridor(2, 15.0, scheme=scheme, speed=20.0, policy=policy), 4)
    s = res.summary
    assert s["n_handovers"] >= 1
    for key in ("mean_gain", "p05_gain", "spectral_efficiency", "pilot_overhead", "interruption_s"):
        assert math.isfinite(s[key]), (key, s[key])
    assert np.isfinite(res.tti["gain"]).all() and (res.tti["gain"] >= 0).all()
    assert s["spectral_efficiency"] <= s["genie_spectral_efficiency"] + 1e-9


def test_the_handed_over_start_is_checked():
    link = nfsim.LinkConfig(duration=0.05)
    with pytest.raises(nfsim.NfsimValueError, match="first < second <= 0"):
        nfsim.simulate(link, 0, start=(Fix(10.0, 1.5, -2), Fix(10.0, 1.5, 3)))
    with pytest.raises(nfsim.NfsimValueError, match=r"'start\[0\]' must have a finite r > 0"):
        nfsim.simulate(link, 0, start=(Fix(float("nan"), 1.5, -4), Fix(10.0, 1.5, -2)))
    with pytest.raises(nfsim.NfsimTypeError, match="'start' must be two Fix"):
        nfsim.simulate(link, 0, start=(1, 2))
    eye = tuple(float(i == j) for i in range(4) for j in range(4))
    for cov in (eye[:15], eye[:6] + (0.5,) + eye[7:], (float("nan"),) + eye[1:], (-1.0,) + eye[1:],
                eye[:1] + (0.2,) + eye[2:]):
        with pytest.raises(nfsim.NfsimValueError, match=r"'start\[1\].cov' must be 16 finite floats of a symmetric"):
            nfsim.simulate(link, 0, start=(Fix(10.0, 1.5, -4), TrackFix(10.0, 1.5, -2, 1.0, 0.0, cov)))
    with pytest.raises(nfsim.NfsimValueError, match=r"'start\[1\]' must have a finite velocity"):
        nfsim.simulate(link, 0, start=(Fix(10.0, 1.5, -4), TrackFix(10.0, 1.5, -2, float("inf"), 0.0, eye)))


def test_a_predictive_target_starts_from_the_track_it_receives():
    # the handed-over fix carries the source's mean and covariance of (x, y, vx, vy): every mode starts from them
    from nfsim.algorithms.tracking import PredictivePolicy
    policy = PredictivePolicy(nfsim.DMA(), tti=TTI)
    cov = np.array([[4e-4, 1e-4, 2e-4, 0.0], [1e-4, 9e-4, 0.0, 3e-4], [2e-4, 0.0, 0.5, 0.1], [0.0, 3e-4, 0.1, 0.7]])
    second = TrackFix(10.0, 1.2, -3, 4.0, -2.0, tuple(cov.ravel().tolist()))
    fs = policy.start(Fix(9.0, 1.2, -103), second).state.filter
    x, y = 10.0 * math.cos(1.2), 10.0 * math.sin(1.2)
    for j in range(fs.means.shape[0]):
        np.testing.assert_allclose(fs.means[j], [x, y, 4.0, -2.0], rtol=1e-15)
        np.testing.assert_array_equal(fs.covs[j], cov)
    plain = policy.start(Fix(9.0, 1.2, -103), Fix(10.0, 1.2, -3)).state.filter
    assert plain.covs[0, 0, 0] == 1e-8 and plain.covs[0, 2, 2] == policy.params.initial_velocity_std ** 2


def test_a_tracks_covariance_is_turned_into_the_targets_axes():
    rng = np.random.default_rng(4)
    a = rng.standard_normal((4, 4))
    cov = (a @ a.T).tolist()
    same = (Site(0.0, 0.0, 0.4), Site(30.0, 0.0, 0.4))
    assert multi_bs._turned_cov(multi_bs._turn(*same), cov) == tuple(v for row in cov for v in row)
    src, dst = Site(0.0, 0.0, 0.3), Site(25.0, 4.0, -1.1)
    there = np.array(multi_bs._turned_cov(multi_bs._turn(src, dst), cov)).reshape(4, 4)
    back = np.array(multi_bs._turned_cov(multi_bs._turn(dst, src), there.tolist())).reshape(4, 4)
    np.testing.assert_allclose(back, cov, atol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvalsh(there), np.linalg.eigvalsh(np.array(cov)), atol=1e-12)
    # the rotation by the yaw difference, as a velocity turned through the world's axes
    ang = 0.3 - (-1.1)
    vx, vy = multi_bs._apply(multi_bs._turn(src, dst), 1.0, 2.0)
    assert vx == pytest.approx(math.cos(ang) - 2 * math.sin(ang), abs=1e-14)
    assert vy == pytest.approx(math.sin(ang) + 2 * math.cos(ang), abs=1e-14)


def test_sensing_hands_a_predictive_track_over_with_its_covariance(monkeypatch):
    starts = []
    real = multi_bs.simulate

    def spy(*args, **kwargs):
        starts.append(kwargs.get("start"))
        return real(*args, **kwargs)

    monkeypatch.setattr(multi_bs, "simulate", spy)
    res = simulate_multi_bs(_corridor(2, scheme="predictive", hysteresis_db=0.0), 3)
    handed = [s for s in starts if s is not None]
    assert res.summary["n_handovers"] == 1 and handed
    second = handed[-1][1]
    assert isinstance(second, TrackFix)
    cov = np.array(second.cov).reshape(4, 4)
    # both sites face the street alike (yaw 0): the source's last reported covariance, unturned
    seg0 = res.segments[0]["slots"]
    j = int(np.flatnonzero(np.isfinite(seg0["cov_vxvx_m2ps2"]))[-1])
    np.testing.assert_array_equal(cov, np.array(multi_bs._track_cov(seg0, j)))
    assert cov[0, 0] > 0 and cov[2, 2] > 0 and np.all(np.linalg.eigvalsh(cov) > -1e-15)


@pytest.mark.parametrize("kwargs, match", [
    (dict(policy="nearest"), "'policy' must be one of genie, a3, sensing"),
    (dict(hysteresis_db=float("nan")), "'hysteresis_db'"),
    (dict(interruption_ms=-1.0), "'interruption_ms' must be >= 0"),
    (dict(a3=dict(time_to_trigger_ms=33)), "TimeToTrigger"),
    (dict(rlf=dict(n310=5)), "n310"),
    (dict(qout_db=-6.0, qin_db=-8.0), "'qin_db' must be >= -6"),
])
def test_bad_handover_settings_are_refused_in_one_line(kwargs, match):
    with pytest.raises((nfsim.NfsimValueError, nfsim.NfsimTypeError), match=match) as info:
        HandoverParams(**kwargs)
    assert "\n" not in str(info.value)


def test_bad_deployments_and_tracks_are_refused_in_one_line():
    with pytest.raises(nfsim.NfsimValueError, match="'track' must be one of straight, bezier"):
        MultiBSConfig(track="link")  # the link's own track needs one site
    with pytest.raises(nfsim.NfsimValueError, match="must stand at least"):
        Deployment((Site(), Site(x=0.01)))
    behind = WorldTrack(np.array([0.0, 1.0]), np.array([0.0, 5.0]), np.array([-5.0, -5.0]))
    with pytest.raises(nfsim.NfsimValueError, match="track") as info:
        simulate_multi_bs(_corridor(2), 0, track=behind)
    assert "\n" not in str(info.value)
    with pytest.raises(nfsim.NfsimTypeError, match="unknown multi_bs key 'sites' "):
        MultiBSConfig.from_dict({"handover": {}, "sites": 3})
    with pytest.raises(nfsim.NfsimValueError, match="'name' must not be a built-in"):
        multi_bs.unregister_handover("a3")


def test_a_segment_run_to_its_horizon_equals_one_run_to_the_end_of_its_service():
    """The policies' horizons (run a segment only as far as its decision needs) change no bit: runs are causal."""
    for name, decide, transfers in (("a3_full", multi_bs._decide_a3, False), ("sensing_full", multi_bs._decide_sensing, True),
                                    ("genie_full", multi_bs._decide_genie, False)):
        multi_bs.register_handover(name, decide, transfers_track=transfers)
    try:
        for scheme in ("adaptive", "predictive", "nr"):
            for policy in ("a3", "sensing", "genie"):
                kw = dict(interruption_ms=32.0)
                short = simulate_multi_bs(_corridor(3, scheme=scheme, policy=policy, **kw), 5)
                full = simulate_multi_bs(_corridor(3, scheme=scheme, policy=f"{policy}_full", **kw), 5)
                for key in ("gain", "snr_db", "pilot", "serving"):
                    np.testing.assert_array_equal(short.tti[key], full.tti[key], err_msg=f"{scheme} {policy} {key}")
                assert short.events["tti"].tolist() == full.events["tti"].tolist()
                assert short.summary["pilot_overhead"] == full.summary["pilot_overhead"], (scheme, policy)
    finally:
        for name in ("a3_full", "sensing_full", "genie_full"):
            multi_bs.unregister_handover(name)


@pytest.mark.parametrize("scheme", ["adaptive", "predictive"])
def test_the_target_keeps_the_ue_it_receives_at_speed(scheme):
    # the handed-over track: two fixes 50 ms apart (a velocity, not the noise of two estimates a TTI apart), in
    # the target's frame; the target's tracker keeps the UE focused from its first sweep on
    res = simulate_multi_bs(_corridor(3, 40.0, scheme=scheme, speed=30.0), 1)
    assert res.summary["n_handovers"] == 2 and res.summary["n_ping_pongs"] == 0
    for segment in res.segments[1:]:
        assert segment["tti"]["gain"].mean() > 0.9
        assert segment["slots"]["position_error_m"][1:4].max() < 1.0  # its first sweeps find the UE


def test_a_several_bs_study_runs_from_a_scenario_and_refuses_bad_keys(tmp_path):
    from nfsim.study.scenario import ScenarioError, scenario_from_dict
    from nfsim.study.tasks import plan_tasks, run_task

    raw = {"study": {"name": "mb", "seed": 3, "trajectories": 2, "batch": 2, "schemes": ["adaptive"],
                     "figure": "multi_bs"},
           "link": {"speed": 20.0}, "multi_bs": {"sites": 2},
           "sweep": {"multi_bs.policy": ["genie", "sensing"]}}
    scenario = scenario_from_dict(raw)
    tasks = plan_tasks(scenario)
    rows = [run_task(scenario, t) for t in tasks]
    assert [len(r) for r in rows] == [2, 2]
    # every policy sees the same tracks (common random numbers): the genie's and sensing's tracks start alike
    assert rows[0].n_tti.tolist() == rows[1].n_tti.tolist()
    assert (rows[0].n_handovers == 1).all() and (rows[1].n_handovers == 1).all()
    for bad, match in (({"multi_bs": {"sitez": 2}}, "unknown key 'multi_bs.sitez'"),
                       ({"multi_bs": {"policy": "nearest"}}, r"\[multi_bs\] 'policy' must be one of"),
                       ({"multi_bs": {"sites": 0}}, r"\[multi_bs\] 'sites' must be >= 1"),
                       ({"sweep": {"multi_bs.spacing": [20.0, 0.01]}}, "multi_bs.spacing=0.01.*'spacing'")):
        with pytest.raises(ScenarioError, match=match) as info:
            scenario_from_dict({**raw, **bad})
        assert "\n" not in str(info.value)


def test_a_several_bs_run_is_recorded_with_every_site_the_link_and_its_handovers(tmp_path):
    import rerun.chunk as rc

    path = tmp_path / "mbs.rrd"
    res = simulate_multi_bs(_corridor(3, scheme="predictive"), 2, record=path)
    chunks = {}
    for chunk in rc.RrdReader(path).stream().to_chunks():
        chunks.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk)
    expected = {"world/site0/array", "world/site1/array", "world/site2/array", "world/track", "world/ue", "world/link",
                "world/beam", "metrics/gain", "metrics/snr_db", "metrics/best_snr_db", "metrics/serving", "events"}
    assert expected <= set(chunks), sorted(set(chunks))
    texts = [t for c in chunks["events"] for t in c.to_record_batch().column("TextLog:text").to_pylist()]
    assert len(texts) == res.events["tti"].size == 2
    assert all(str(t[0] if isinstance(t, list) else t).startswith("handover: site") for t in texts)
    serving = [v for c in chunks["metrics/serving"] for v in c.to_record_batch().column("Scalars:scalars").to_pylist()]
    flat = [x[0] if isinstance(x, list) else x for x in serving]
    # a step: site 0, the interruption, site 1, the interruption, site 2 (each value repeated, none between)
    assert [v for i, v in enumerate(flat) if i == 0 or v != flat[i - 1]] == [0.0, -1.0, 1.0, -1.0, 2.0]
    with pytest.raises(nfsim.NfsimValueError, match="'record'"):
        simulate_multi_bs(_corridor(2), 0, record=tmp_path / "missing" / "x.rrd")


def test_the_cli_simulates_several_sites_and_refuses_bad_flags_in_one_line(capsys, tmp_path):
    from nfsim.cli import main

    assert main(["simulate", "--sites", "2", "--speed", "20", "--handover", "genie"]) == 0
    out = capsys.readouterr().out
    assert "n_handovers                1" in out and "TTI 2001: handover, site 0 -> site 1" in out  # x = 10 m after 1 s
    for argv, match in ((["--handover", "nearest"], "'--handover' must be one of genie, a3, sensing"),
                        (["--sites", "0"], "'--sites' must be >= 1"),
                        (["--spacing", "nan"], "'--spacing' must be a finite number"),
                        (["--users", "3"], "'--users' must be 1 with '--sites'")):
        full = ["simulate", "--sites", "2", *argv] if argv[0] != "--sites" else ["simulate", *argv]
        assert main(full) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], err


def test_cooperative_localisation_fuses_the_neighbours_sweeps_of_each_burst():
    # adaptive at 10 m/s past 3 sites 20 m apart, 3 seeds: the fused estimates are closer to the UE than the
    # estimates without cooperation (measured: 0.060 m against 0.078 m), at no extra air time
    with_, without = [], []
    for seed in range(3):
        for coop, out in ((True, with_), (False, without)):
            cfg = MultiBSConfig.from_flat(nfsim.LinkConfig(scheme="adaptive"), dict(sites=3, policy="sensing",
                                                                                   cooperative=coop))
            res = simulate_multi_bs(cfg, seed)
            out.append((res.summary["mean_position_error_m"], res.summary["mean_own_position_error_m"],
                        res.summary["pilot_overhead"]))
    fused = np.mean([e for e, _, _ in with_])
    alone = np.mean([e for e, _, _ in without])
    assert fused < 0.9 * alone, (fused, alone)
    # the serving site's own estimates, before the fusion, are no better than the fused ones
    assert np.mean([own for _, own, _ in with_]) > fused
    assert all(own == e for e, own, _ in without)  # without cooperation the two are one number
    # predictive's refined estimates are far better than a neighbour's: the gate keeps the fusion from spoiling them
    errors = {}
    for coop in (False, True):
        cfg = MultiBSConfig.from_flat(nfsim.LinkConfig(scheme="predictive"), dict(sites=3, cooperative=coop))
        errors[coop] = np.mean([simulate_multi_bs(cfg, seed).summary["mean_position_error_m"] for seed in range(3)])
    assert errors[True] <= 1.05 * errors[False], errors
    with pytest.raises(nfsim.NfsimTypeError, match="'cooperative' must be true or false"):
        MultiBSConfig(cooperative="yes")


@pytest.mark.parametrize("scheme", ["adaptive", "predictive"])
def test_the_fused_estimates_covariances_are_consistent_with_their_errors(scheme):
    # NEES against the true position, mean 2 for a consistent estimator (chi-square, 2 degrees of freedom): the
    # serving site's and the neighbours' estimates at 4 sites 40 m apart, 2 seeds apart from the calibration's.
    # Refined estimates err with heavy tails (most by far less than the bound, a few by more), so the band is
    # wide; the covariances before the calibration gave the neighbours' refined estimates a mean NEES of ~20
    nees = {"own": [], "neighbour": []}
    for seed in (11, 12):
        cfg = MultiBSConfig.from_flat(nfsim.LinkConfig(scheme=scheme, speed=10.0),
                                      dict(sites=4, spacing=40.0, policy="sensing", cooperative=True))
        summary = simulate_multi_bs(cfg, seed).summary
        for who in nees:
            assert summary[f"n_{who}_estimates"] > 20
            nees[who].append((summary[f"mean_nees_{who}"], summary[f"n_{who}_estimates"]))
    for who, values in nees.items():
        mean = sum(m * n for m, n in values) / sum(n for _, n in values)
        assert 0.7 <= mean <= 3.5, (who, mean)


def test_long_bursts_keep_the_horizon_exact_and_the_estimates_causal():
    # bursts of 100 TTIs (pilots of 0.25 ms): a segment run only to its decision and a pad must still hold every
    # slot whose estimate applied before the segment's end, and none after it
    link = nfsim.LinkConfig(scheme="adaptive", speed=10.0, pilot_symbol_time=2.5e-4)
    multi_bs.register_handover("a3_whole", multi_bs._decide_a3)
    try:
        for seed in range(3):
            cut = simulate_multi_bs(MultiBSConfig(link=link, deployment=Deployment.corridor(2, 20.0),
                                                  handover=HandoverParams(policy="a3", interruption_ms=52.0)), seed)
            whole = simulate_multi_bs(MultiBSConfig(link=link, deployment=Deployment.corridor(2, 20.0),
                                                    handover=HandoverParams(policy="a3_whole", interruption_ms=52.0)),
                                      seed)
            for key in ("pilot_overhead", "mean_position_error_m", "spectral_efficiency"):
                assert cut.summary[key] == whole.summary[key], (seed, key)
            end = int(cut.events["tti"][0])
            assert (cut.segments[0]["slots"]["applied_tti"] < end).all()  # the estimates the source had in time
    finally:
        multi_bs.unregister_handover("a3_whole")


def test_a_track_hovering_at_the_midpoint_with_long_bursts_runs():
    t = np.arange(0, 0.5, 1e-3)
    track = WorldTrack(t, 10.0 + 0.3 * np.sin(2 * np.pi * t / 0.04), np.full(t.size, 10.0))
    cfg = MultiBSConfig(link=nfsim.LinkConfig(pilot_symbol_time=3e-4), deployment=Deployment.corridor(2, 20.0),
                        handover=HandoverParams(policy="genie"))
    res = simulate_multi_bs(cfg, 0, track=track)
    assert res.summary["n_handovers"] >= 1 and np.isfinite(res.summary["spectral_efficiency"])


def test_the_ping_pong_stay_starts_when_the_ue_arrives():
    # stays of 0.2 s after 0.9 s interruptions: 1.1 s between handovers, but 0.2 s in the cell: ping-pongs
    def bounce(ctx, site, a, b, segment):
        end = a + 400
        return (end, "handover", 1 - site) if end <= b else None

    multi_bs.register_handover("bounce_slow", bounce)
    try:
        cfg = MultiBSConfig(link=nfsim.LinkConfig(speed=5.0), deployment=Deployment.corridor(2, 20.0),
                            handover=HandoverParams(policy="bounce_slow", interruption_ms=900.0))
        res = simulate_multi_bs(cfg, 0)
    finally:
        multi_bs.unregister_handover("bounce_slow")
    assert np.diff(res.events["tti"]).min() > 2000  # more than 1 s between handovers
    assert res.events["ping_pong"].tolist()[1:] == [True] * (res.events["tti"].size - 1)


def test_bad_policy_decisions_estimators_and_keys_are_refused_in_one_line():
    multi_bs.register_handover("broken", lambda ctx, site, a, b, segment: (a, "handover", 7))
    try:
        with pytest.raises(nfsim.NfsimValueError, match="handover policy 'broken' must return None or") as info:
            simulate_multi_bs(_corridor(2, policy="broken"), 0)
        assert "\n" not in str(info.value)
    finally:
        multi_bs.unregister_handover("broken")
    with pytest.raises(nfsim.NfsimTypeError, match="unknown handover key 'polcy'"):
        MultiBSConfig.from_dict({"handover": {"polcy": "a3"}})
    with pytest.raises(nfsim.NfsimTypeError, match="unknown a3 key 'ttt'"):
        HandoverParams(a3={"ttt": 160})
    with pytest.raises(nfsim.NfsimTypeError, match="'estimator' must be callable"):
        nfsim.simulate(nfsim.LinkConfig(duration=0.05), 0, estimator=5)
    from nfsim.algorithms.fusion import nees

    with pytest.raises(nfsim.NfsimValueError, match=r"'errors' must be \(n, 2\)"):
        nees([1.0, 2.0], [[[1.0, 0.0], [0.0, 1.0]]])


def test_a_fixed_benchmark_runs_in_a_several_bs_study():
    from nfsim.study.scenario import scenario_from_dict
    from nfsim.study.tasks import plan_tasks, run_task

    raw = {"study": {"name": "mbf", "seed": 3, "trajectories": 1, "batch": 1, "schemes": ["adaptive", "fixed"]},
           "link": {"speed": 20.0}, "multi_bs": {"sites": 2}}
    scenario = scenario_from_dict(raw)
    tasks = plan_tasks(scenario)
    assert {t.stage for t in tasks} == {0}  # each segment derives its own benchmark
    rows = [run_task(scenario, t) for t in tasks]
    assert all(len(r) == 1 and r.n_handovers.iloc[0] == 1 and np.isfinite(r.wall_time_s.iloc[0]) for r in rows)


def test_sensings_time_to_trigger_delays_the_handover_by_at_least_its_time():
    ends = {}
    for ttt in (0.0, 200.0):
        res = simulate_multi_bs(_corridor(2, scheme="adaptive", sensing_ttt_ms=ttt), 3)
        ends[ttt] = int(res.events["tti"][0])
    assert ends[200.0] - ends[0.0] >= ms_to_ticks(200.0, TTI)
    with pytest.raises(nfsim.NfsimValueError, match="'sensing_ttt_ms' must be >= 0"):
        HandoverParams(sensing_ttt_ms=-1.0)
