"""A link in a ray-traced scene (nfsim/sim/scene_link.py): the channel the sweeps see, the LoS the scene
occludes, the gains against the best focused beam, and the refusals. Needs the ``rt`` extra (test_scenes.py)."""

import math

import numpy as np
import pytest

from nfsim import DMA, LinkConfig, simulate
from nfsim._validate import NfsimTypeError, NfsimValueError
from nfsim.physics.channel import los_channel, relative_gain
from nfsim.physics.paths import image_sources, path_channel
from nfsim.scenes import Environment, Placement
from nfsim.sim.mobility import PolylineTrajectory
from nfsim.sim.scene_link import SceneChannel

from test_scenes import needs_rt

CANYON = dict(scene="simple_street_canyon", x=0.0, y=0.0, yaw=-math.pi / 2, ue_height=1.5)
SMALL = DMA(n_microstrips=4, n_elements=40)


def _corner_track(duration=0.5):
    """Down the street at the BS (LoS), then into the first cross street, where a building hides the BS."""
    pl = Placement(**CANYON)
    a, b = pl.to_local([[29.0, 6.0, 1.5], [29.0, 26.0, 1.5]])
    return PolylineTrajectory(np.array([0.0, duration]), np.array([a[0], b[0]]), np.array([a[1], b[1]]), name="corner")


def test_environment_config_is_validated_by_name():
    with pytest.raises(NfsimTypeError, match="unknown environment key 'floor'"):
        LinkConfig(environment={"floor": 2})
    with pytest.raises(NfsimValueError, match="'spacing' must be"):
        LinkConfig(environment={"spacing": 0.0})
    with pytest.raises(NfsimTypeError, match="'environment' must be an nfsim.scenes.Environment or a mapping"):
        LinkConfig(environment="street")
    with pytest.raises(NfsimValueError, match="'blockage_rate' must be 0 and 'blockages' empty with an environment"):
        LinkConfig(environment=CANYON, blockage_rate=1.0)


def test_environment_round_trips_and_leaves_free_space_dicts_alone():
    assert "environment" not in LinkConfig().to_dict()
    cfg = LinkConfig(environment=CANYON)
    assert isinstance(cfg.environment, Environment)
    again = LinkConfig.from_dict(cfg.to_dict())
    assert again.environment == cfg.environment and again == cfg


@needs_rt
def test_free_space_scene_is_the_chapters_link(tmp_path):
    """Nothing in the scene: one LoS path, channel power 1, the genie's gain 1, and a beam's gain the chapter's
    relative gain up to the elements' 1/r spread."""
    empty = tmp_path / "empty.xml"
    empty.write_text('<scene version="2.1.0"></scene>\n')
    cfg = LinkConfig(dma=SMALL, r0=8.0, speed=5.0, duration=0.2, environment={"scene": str(empty), "spacing": 0.25})
    run = simulate(cfg.replace(scheme="genie"), seed=3)
    assert np.allclose(run.tti["gain"], 1.0, atol=1e-12) and run.tti["los"].all()
    r, phi = run.tti["r_m"].to_numpy(), run.tti["phi_rad"].to_numpy()
    sc = SceneChannel(cfg, r, phi)
    assert np.allclose(sc.channel_power(), 1.0, atol=2e-5)  # Sionna's float32 coefficient
    k = np.arange(0, r.size, 17)
    r_hat, phi_hat = r[k] + 0.05, phi[k] - 0.004
    got = sc.gains(k, r_hat, phi_hat)
    want = relative_gain(SMALL, r[k], phi[k], r_hat, phi_hat)
    assert np.allclose(got, want, rtol=0.02, atol=1e-3)
    assert np.allclose(sc.channel(5), los_channel(SMALL, r[5], phi[5]), rtol=2e-5, atol=0)


@needs_rt
def test_the_scene_blocks_the_los_and_the_gain_is_against_the_best_focused_beam():
    cfg = LinkConfig(dma=SMALL, scheme="genie", environment=CANYON)
    traj = _corner_track()
    run = simulate(cfg, seed=1, trajectory=traj)
    los = run.tti["los"].to_numpy()
    assert los[0] and not los[-1]  # blocked once, by the building, for good
    assert np.count_nonzero(np.diff(los.astype(int))) == 1
    r, phi = run.tti["r_m"].to_numpy(), run.tti["phi_rad"].to_numpy()
    sc = SceneChannel(cfg, r, phi)
    assert sc.blockage_intervals() == [(int(np.argmin(los)), r.size)]
    for k in (10, r.size - 10):  # brute force: the channel, and every candidate focus
        paths = sc.paths.at(int(sc.sample[k]))
        h = path_channel(SMALL, r[k], phi[k], paths)
        assert np.allclose(sc.channel(k), h)
        w = SMALL.amplitude_taper
        ue = np.array([r[k] * math.cos(phi[k]), r[k] * math.sin(phi[k]), 0.0])
        img = image_sources(ue, paths.normals, paths.offsets, paths.depth)
        front = (img[:, 1] > 0) & (paths.depth > 0)
        foci = [(r[k], phi[k])] + [(math.hypot(p[0], p[1]), math.atan2(p[1], p[0])) for p in img[front]]

        def power(rf, pf):
            a = np.exp(-2j * np.pi * np.linalg.norm(SMALL.element_positions - [rf * math.cos(pf), rf * math.sin(pf), 0],
                                                    axis=1) / SMALL.wavelength)
            return abs(np.sum(w * np.conj(a) * h)) ** 2

        best = max(power(*f) for f in foci)
        assert sc.gains(np.array([k]), np.array([r[k]]), np.array([phi[k]]))[0] == pytest.approx(power(r[k], phi[k]) / best,
                                                                                                rel=1e-9)
    # in LoS the genie's beam at the UE is (nearly) the best focused beam; blocked, a reflection's is better
    gain = run.tti["gain"].to_numpy()
    assert gain[los].min() > 0.95 and np.median(gain[~los]) < 0.7
    power = sc.channel_power()
    assert (power[~los] < 0.5).all() and abs(np.median(power[los]) - 1) < 0.1
    # the SNR is the channel's own: no blockage loss on top
    snr = run.tti["snr_db"].to_numpy()
    assert np.all(np.isfinite(snr))


@needs_rt
def test_nr_beams_are_measured_on_the_scenes_channel():
    """Plane-wave beams' gains are their steering vectors' correlation with the traced channel; NR's sweeps and
    beam-failure detection run on it (no blockage loss), and a beam vector equal to a focusing vector reads
    the focused beam's gain."""
    from nfsim.physics.channel import focusing_vector
    from nfsim.physics.far_field import direction_cosines, plane_wave_vector

    cfg = LinkConfig(dma=SMALL, scheme="genie", environment=CANYON)
    traj = _corner_track()
    r, phi = traj.polar(np.arange(0, 1000) * cfg.tti)
    sc = SceneChannel(cfg, np.asarray(r), np.asarray(phi))
    k = np.array([3, 400, 950])
    a = focusing_vector(SMALL, r[k[0]] + 0.3, phi[k[0]] + 0.01)
    assert sc.vector_gains(k[:1], a[None])[0, 0] == pytest.approx(
        sc.gains(k[:1], np.array([r[k[0]] + 0.3]), np.array([phi[k[0]] + 0.01]))[0], rel=1e-12)
    ux, uz = direction_cosines(SMALL, r[k], phi[k])
    beams = plane_wave_vector(SMALL, ux, uz)
    g = sc.vector_gains(k, beams)
    assert g.shape == (3, 3) and np.all(g >= 0) and np.all(np.isfinite(g))
    for scheme in ("nr", "nr_near"):
        run = simulate(LinkConfig(scheme=scheme, environment=CANYON, duration=0.3), seed=2,
                       trajectory=_corner_track(duration=0.6))
        gain = run.tti["gain"].to_numpy()
        assert np.isfinite(gain).all() and gain.max() < 1.05 and run.summary["n_estimations"] > 0


@needs_rt
def test_sweeping_schemes_lock_on_a_reflection_when_the_scene_blocks_the_los():
    cfg = LinkConfig(dma=SMALL, scheme="every_tti", environment=CANYON, pilots=60)
    run = simulate(cfg, seed=1, trajectory=_corner_track())
    los = run.tti["los"].to_numpy()
    genie = simulate(cfg.replace(scheme="genie"), seed=1, trajectory=_corner_track())
    blocked = ~los
    assert run.tti["gain"].to_numpy()[blocked].mean() > genie.tti["gain"].to_numpy()[blocked].mean() + 0.2


@needs_rt
def test_a_track_through_a_building_is_refused_in_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("NFSIM_TRACE_CACHE", str(tmp_path))
    pl = Placement(**CANYON)
    a, b = pl.to_local([[10.0, 0.0, 1.5], [10.0, 30.0, 1.5]])  # across the street's wall
    traj = PolylineTrajectory(np.array([0.0, 3.0]), np.array([a[0], b[0]]), np.array([a[1], b[1]]), name="wall")
    with pytest.raises(NfsimValueError, match="'environment' must leave the UE's track in the open") as info:
        simulate(LinkConfig(dma=SMALL, environment=CANYON), seed=1, trajectory=traj)
    assert "\n" not in str(info.value)
    assert not list(tmp_path.glob("*"))  # nothing traced, nothing written


@pytest.mark.parametrize("argv, match", [
    (["simulate", "--scene-pose", "0,0,0"], "'--scene-pose' places the BS in a scene: give '--scene' too"),
    (["simulate", "--scene", "atlantis"], "'scene' must be one of simple_street_canyon"),
    (["simulate", "--scene", "simple_street_canyon", "--scene-pose", "1,2"], "expected X,Y,YAW"),
])
def test_cli_scene_options_are_refused_in_one_line(argv, match, capsys):
    from nfsim.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert match in err[-1] and err[-1].startswith("nfsim")  # the message is the last line (argparse prints its usage above)


def test_scenario_environment_table_is_validated_before_any_work(tmp_path):
    from nfsim.study.scenario import ScenarioError, load_scenario

    good = load_scenario("scenarios/street_canyon.toml")
    assert good.environment["scene"] == "simple_street_canyon"
    assert good.link_config(good.points()[0], "adaptive").environment.spacing == 0.1
    bad = tmp_path / "bad.toml"
    bad.write_text('[study]\nname = "x"\n[environment]\nscene = "atlantis"\n')
    with pytest.raises(ScenarioError, match=r"\[environment\] 'scene' must be one of"):
        load_scenario(bad)
    bad.write_text('[study]\nname = "x"\n[environment]\nfloor = 1\n')
    with pytest.raises(ScenarioError, match=r"\[environment\] unknown environment key 'floor'"):
        load_scenario(bad)
    bad.write_text('[study]\nname = "x"\n[cell]\nusers = 2\n[environment]\nscene = "simple_street_canyon"\n')
    with pytest.raises(ScenarioError, match=r"\[environment\] is for one UE and one BS"):
        load_scenario(bad)


@needs_rt
def test_the_scenes_page_example_runs():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "scenes.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "docs/scenes.md", "exec"), {"__name__": "docs"})


@needs_rt
def test_the_summary_says_what_multipath_did():
    cfg = LinkConfig(dma=SMALL, scheme="every_tti", environment=CANYON, pilots=60)
    run = simulate(cfg, seed=1, trajectory=_corner_track())
    s, tti, slots = run.summary, run.tti, run.slots
    los = tti["los"].to_numpy()
    assert s["los_fraction"] == los.mean() and s["n_blockages"] == 1
    assert s["mean_gain_blocked"] == pytest.approx(tti["gain"].to_numpy()[~los].mean())
    # planted: the estimate is the UE itself in LoS, a reflection's image behind the corner
    est = slots[slots.trigger != "initial"]
    assert 0.0 <= s["reflection_lock_share"] <= 1.0
    blocked_slots = est[~los[est.tti.to_numpy()]]
    assert s["reflection_lock_share"] >= 0.5 * len(blocked_slots) / len(est)
    gain = tti["gain"].to_numpy()
    start = int(np.argmin(los))
    first = np.flatnonzero(gain[start:] >= cfg.kappa)
    assert s["reacquired_share"] == (1.0 if first.size else 0.0)
    if first.size:
        assert s["mean_reacquire_s"] == pytest.approx(first[0] * cfg.tti)
    assert list(s)[-1] == "wall_time_s"
    genie = simulate(cfg.replace(scheme="genie"), seed=1, trajectory=_corner_track()).summary
    assert math.isnan(genie["reflection_lock_share"])  # no estimations


@needs_rt
def test_a_reflection_lock_is_an_estimate_nearer_an_image_than_the_ue():
    cfg = LinkConfig(dma=SMALL, scheme="genie", environment=CANYON)
    r, phi = _corner_track().polar(np.arange(0, 1000) * cfg.tti)
    sc = SceneChannel(cfg, np.asarray(r), np.asarray(phi))
    k = 900  # behind the corner: reflections only
    paths = sc.paths.at(int(sc.sample[k]))
    ue = np.array([r[k] * math.cos(phi[k]), r[k] * math.sin(phi[k]), 0.0])
    img = image_sources(ue, paths.normals, paths.offsets, paths.depth)
    front = img[(img[:, 1] > 0) & (paths.depth > 0)]
    assert front.size
    planted = {"trigger": np.array(["initial", "outage", "outage"]), "tti": np.array([0, k, k]),
               "r_hat_m": np.array([r[0], r[k] + 0.01, math.hypot(front[0, 0], front[0, 1])]),
               "phi_hat_rad": np.array([phi[0], phi[k], math.atan2(front[0, 1], front[0, 0])])}
    out = sc.summary(planted, np.ones(r.size), 0.5, cfg.tti)
    assert out["reflection_lock_share"] == 0.5  # the second of the two estimations
    assert out["reacquired_share"] == 1.0 and out["mean_reacquire_s"] == 0.0


@needs_rt
def test_a_carrier_the_scenes_materials_do_not_cover_is_refused_in_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("NFSIM_TRACE_CACHE", str(tmp_path))
    cfg = LinkConfig(dma=DMA(n_microstrips=4, n_elements=64, wavelength=0.005), environment=CANYON, duration=0.1)
    with pytest.raises(NfsimValueError, match=r"'dma.wavelength' must give a carrier the materials of "
                                              r"simple_street_canyon are defined at \(got 0.005 m, 59.96 GHz") as info:
        simulate(cfg, seed=1)
    assert "\n" not in str(info.value)


@needs_rt
def test_a_bs_inside_a_building_is_refused_in_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("NFSIM_TRACE_CACHE", str(tmp_path))
    inside = dict(CANYON, x=10.0, y=30.0)  # in a building block
    with pytest.raises(NfsimValueError, match=r"'environment' must stand the BS in the open: its array at scene "
                                              r"\(10.00, 30.00, 2.50\) m is inside") as info:
        simulate(LinkConfig(dma=SMALL, environment=inside, scheme="genie", duration=0.1), seed=1,
                 trajectory=_corner_track())
    assert "\n" not in str(info.value) and not list(tmp_path.glob("*"))
