"""nfsim.physics.deployment: sites' frames (round trips, isometry, the identity site), layouts and refusals."""

import math

import numpy as np
import pytest

from nfsim.physics import DMA
from nfsim.physics.deployment import Deployment, Site


def _random_sites(rng, n):
    return [Site(float(rng.uniform(-300, 300)), float(rng.uniform(-300, 300)), float(rng.uniform(-7, 7))) for _ in range(n)]


def test_world_to_site_and_back_is_exact_to_rounding():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-500, 500, 1000), rng.uniform(-500, 500, 1000)
    for site in _random_sites(rng, 20):
        lx, ly = site.to_local(x, y)
        bx, by = site.to_world(lx, ly)
        assert np.max(np.abs(bx - x)) < 1e-12 * 1000 and np.max(np.abs(by - y)) < 1e-12 * 1000
        # and the other way round
        wx, wy = site.to_world(x, y)
        lx2, ly2 = site.to_local(wx, wy)
        assert np.max(np.abs(lx2 - x)) < 1e-9 and np.max(np.abs(ly2 - y)) < 1e-9


def test_a_sites_frame_keeps_distances_and_its_polar_form_is_the_brute_force_one():
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-100, 100, 400), rng.uniform(-100, 100, 400)
    for site in _random_sites(rng, 10):
        r, phi = site.polar(x, y)
        # brute force: the distance to the site's origin, and the angle from its axis (cos yaw, sin yaw)
        dx, dy = x - site.x, y - site.y
        ref_r = np.hypot(dx, dy)
        ax, ay = math.cos(site.yaw), math.sin(site.yaw)
        ref_phi = np.arctan2(ax * dy - ay * dx, ax * dx + ay * dy)
        np.testing.assert_allclose(r, ref_r, rtol=1e-13)
        np.testing.assert_allclose(phi, ref_phi, atol=1e-12)
        # polar and back
        bx, by = site.from_polar(r, phi)
        assert np.max(np.abs(bx - x)) < 1e-11 and np.max(np.abs(by - y)) < 1e-11


def test_the_world_site_is_the_identity_bit_for_bit():
    # a one-site deployment at the origin is the chapter's single link: its coordinates unchanged
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-50, 50, 500), rng.uniform(0.1, 50, 500)
    site = Deployment.single().sites[0]
    lx, ly = site.to_local(x, y)
    assert np.array_equal(lx, x) and np.array_equal(ly, y)
    wx, wy = site.to_world(x, y)
    assert np.array_equal(wx, x) and np.array_equal(wy, y)
    # signed zeros and infinities too: (-5, -0.0) keeps its angle -pi
    lx, ly = site.to_local(np.array([-5.0, np.inf]), np.array([-0.0, 1.0]))
    assert np.signbit(ly[0]) and lx[1] == np.inf
    assert float(site.polar(-5.0, -0.0)[1]) == -math.pi


def test_the_boresight_and_the_array_axis_of_a_turned_site():
    site = Site(10.0, -4.0, math.pi / 2)  # array along the world's y axis, facing -x
    r, phi = site.polar(10.0 - 7.0, -4.0)  # 7 m along the boresight
    assert abs(float(r) - 7.0) < 1e-14 and abs(float(phi) - math.pi / 2) < 1e-15
    r, phi = site.polar(10.0, -4.0 + 3.0)  # 3 m along the array's axis: phi = 0
    assert abs(float(r) - 3.0) < 1e-14 and abs(float(phi)) < 1e-15
    assert Deployment((site,)).serves(10.0 - 7.0, -4.0)[0] and not Deployment((site,)).serves(10.0 + 7.0, -4.0)[0]


def test_a_corridor_stands_every_spacing_along_the_street_facing_it():
    dep = Deployment.corridor(4, 20.0)
    assert [(s.x, s.y, s.yaw) for s in dep.sites] == [(0.0, 0.0, 0.0), (20.0, 0.0, 0.0), (40.0, 0.0, 0.0),
                                                    (60.0, 0.0, 0.0)]
    # a UE walking the street 10 m in front is in every site's near field and in front of all of them
    x = np.linspace(-10.0, 70.0, 81)
    y = np.full_like(x, 10.0)
    assert dep.serves(x, y).all()
    r, phi = dep.polar(x, y)
    assert r.shape == (4, 81) and np.all((phi > 0) & (phi < math.pi))
    # turned: the street along the direction yaw, each site's frame turned alike
    turned = Deployment.corridor(3, 40.0, x0=5.0, y0=-2.0, yaw=0.3)
    for k, s in enumerate(turned.sites):
        assert abs(s.x - (5.0 + 40.0 * k * math.cos(0.3))) < 1e-12 and abs(s.y - (-2.0 + 40.0 * k * math.sin(0.3))) < 1e-12
        assert s.yaw == 0.3


def test_from_dict_and_from_list_build_the_layouts():
    assert Deployment.from_dict({"layout": "corridor", "n": 3, "spacing": 40}) == Deployment.corridor(3, 40.0)
    assert Deployment.from_dict({}) == Deployment.single()
    dep = Deployment.from_dict({"layout": "list", "sites": [{"x": 0, "y": 0}, {"x": 30, "y": 5, "yaw": 0.1}],
                                "max_range": 120})
    assert [(s.x, s.y, s.yaw) for s in dep.sites] == [(0.0, 0.0, 0.0), (30.0, 5.0, 0.1)] and dep.max_range == 120.0
    small = DMA(n_microstrips=4, n_elements=40)
    assert all(s.dma == small for s in Deployment.corridor(2, 10.0, dma=small).sites)


@pytest.mark.parametrize("make, message", [
    (lambda: Deployment((Site(0.0, 0.0), Site(0.0, 0.0))), r"'sites\[1\]' must stand at least .* from 'sites\[0\]' \(got 0 m apart"),
    (lambda: Site(float("nan"), 0.0), r"'x' must be a number, not NaN"),
    (lambda: Site(0.0, 0.0, float("inf")), r"'yaw' must be finite"),
    (lambda: Deployment(()), r"'sites' must hold at least one site"),
    (lambda: Deployment.corridor(0, 20.0), r"'n' must be >= 1"),
    (lambda: Deployment.corridor(3, -1.0), r"'spacing' must be > 0"),
    (lambda: Deployment.corridor(2, 0.01), r"'spacing' must be at least the array's width 0.045 m \(got 0.01\)"),
    (lambda: Deployment.corridor(2, 20.0, x0=float("nan")), r"'x0' must be a number, not NaN"),
    (lambda: Deployment.from_dict({"layout": "corridor", "n": 0, "spacing": 9}), r"'deployment.n' must be >= 1"),
    (lambda: Deployment.from_dict({"layout": "corridor", "n": 2, "spacing": "far"}), r"'deployment.spacing' must be"),
    (lambda: Deployment.from_list({"x": 0, "y": 0}), r"'sites' must be a list of \{x, y, yaw\} tables"),
    (lambda: Site().to_local(np.zeros(3), np.zeros(2)), r"'x' and 'y' must broadcast together \(got shapes \(3,\) and \(2,\)\)"),
    (lambda: Deployment.from_dict({"layout": "ring"}), r"'deployment.layout' must be one of single, corridor, list \(got 'ring'\)"),
    (lambda: Deployment.from_dict({"layout": "corridor", "n": 3}), r"'deployment.spacing' must be given"),
    (lambda: Deployment.from_dict({"layout": "corridor", "n": 3, "spacing": 9, "gap": 1}), r"unknown key .*'gap'"),
    (lambda: Deployment.from_list([{"x": 0}]), r"'sites\[0\].y' must be given"),
    (lambda: Deployment.from_list([{"x": 0, "y": "a"}]), r"'sites\[0\].y' must be a real number"),
    (lambda: Deployment.single(max_range=0.0), r"'max_range' must be > 0"),
])
def test_bad_deployments_are_refused_in_one_line(make, message):
    with pytest.raises((ValueError, TypeError), match=message) as info:
        make()
    assert "\n" not in str(info.value)


def test_a_track_outside_every_service_area_is_refused_naming_the_point():
    dep = Deployment.corridor(2, 40.0, max_range=60.0)
    dep.check_track([0.0, 20.0, 40.0], [5.0, 5.0, 5.0])
    with pytest.raises(ValueError, match=r"'track' must stay within some site's service area .* \(got point 2 at \(20, -3\) m"):
        dep.check_track([0.0, 20.0, 20.0], [5.0, 5.0, -3.0])  # behind both arrays
    with pytest.raises(ValueError, match=r"got point 1 at \(200, 5\) m"):
        dep.check_track([0.0, 200.0], [5.0, 5.0])  # beyond the range of both
    with pytest.raises(ValueError, match=r"'track.y' must be a number, not NaN"):
        dep.check_track([0.0], [float("nan")])


def test_each_sites_snr_is_the_free_space_budget_from_its_array_centre():
    from nfsim.physics import optimal_gain
    dma = DMA()
    dep = Deployment((Site(), Site(30.0, 0.0, 0.2, dma), Site(-20.0, 15.0, -0.4, dma)), max_range=150.0)
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-60, 60, 300), rng.uniform(1, 60, 300)
    snr = dep.snr_db(x, y, tx_power_dbm=5.0, noise_dbm=-94.0)
    served = dep.serves(x, y)
    assert snr.shape == (3, 300) and np.all(np.isneginf(snr[~served])) and np.all(np.isfinite(snr[served]))
    for i, s in enumerate(dep.sites):
        # brute force: the 3-D distance from the array's centre (in the site's plane, at the centre's height)
        d = np.sqrt((x - s.x) ** 2 + (y - s.y) ** 2 + dma.centre_offset ** 2)
        pl = (dma.wavelength / (4 * np.pi * d)) ** 2
        ref = 5.0 + 94.0 + 10 * np.log10(pl) + 10 * np.log10(optimal_gain(dma))
        np.testing.assert_allclose(snr[i][served[i]], ref[served[i]], atol=1e-9)
    # the world site's coordinates and budget are the single link's, bit for bit: a genie run (gain 1) on
    # the default track records snr_db = snr_db(r0) + 10 log10 G_opt
    import nfsim
    run = nfsim.simulate(nfsim.LinkConfig(scheme="genie", duration=0.05), seed=3)
    px, py = run.trajectory.position(run.tti["time_s"])
    r, phi = Deployment.single().sites[0].polar(px, py)
    assert np.array_equal(r, run.tti["r_m"]) and np.array_equal(phi, run.tti["phi_rad"])
    assert np.array_equal(Deployment.single().snr_db(px, py)[0], run.tti["snr_db"])


def test_the_link_budget_is_polar_serves_and_snr_bit_for_bit():
    rng = np.random.default_rng(6)
    dep = Deployment(tuple(_random_sites(rng, 3)), max_range=250.0)
    x, y = rng.uniform(-300, 300, (2, 40)), rng.uniform(-300, 300, (2, 40))
    r, phi, served, snr = dep.link_budget(x, y, tx_power_dbm=10.0, noise_dbm=-90.0)
    pr, pphi = dep.polar(x, y)
    assert r.shape == served.shape == (3, 2, 40) and 0 < served.sum() < served.size
    assert np.array_equal(r, pr) and np.array_equal(phi, pphi) and np.array_equal(served, dep.serves(x, y))
    from nfsim.physics import optimal_gain
    from nfsim.physics.fmath import vlog10
    from nfsim.physics.link import snr_db
    for i, site in enumerate(dep.sites):  # each site's budget where it serves, from its own polar view
        dma = site.dma
        budget = (snr_db(dma, dma.r0_from_r(site.polar(x, y)[0]), tx_power_dbm=10.0, noise_dbm=-90.0)
                  + 10 * float(vlog10(optimal_gain(dma))))
        assert np.array_equal(snr[i][served[i]], budget[served[i]])
    assert np.all(np.isneginf(snr[~served])) and np.all(np.isfinite(snr[served]))


# -- tracks in the world frame ---------------------------------------------------------------------------------
def test_a_straight_corridor_track_crosses_every_cell_at_the_planted_midpoints():
    from nfsim.algorithms.handover import genie_serving
    from nfsim.sim.mobility import corridor_track

    dep = Deployment.corridor(4, 20.0)
    track = corridor_track(dep, speed=10.0, lane=10.0, margin=10.0)
    assert track.duration == 8.0 and abs(track.length / track.duration - 10.0) < 1e-12
    t = np.arange(0, 8001) * 1e-3  # 1 ms samples: 1 cm steps
    x, y = track.position(t)
    assert np.all(y == 10.0) and x[0] == -10.0 and x[-1] == 70.0
    serving = genie_serving(dep.snr_db(x, y))
    switches = np.flatnonzero(np.diff(serving)) + 1
    # the best site changes where the UE passes the midpoint between two sites (equal distances)
    assert serving[0] == 0 and serving[-1] == 3 and len(switches) == 3
    np.testing.assert_allclose(x[switches], [10.0, 30.0, 50.0], atol=0.011)
    # each site sees the track in its own polar coordinates: phi = pi / 2 where the UE passes in front of it
    for k, site in enumerate(dep.sites):
        r, phi = track.polar_at(site, (10.0 + 20.0 * k) / 10.0)
        assert abs(float(r) - 10.0) < 1e-12 and abs(float(phi) - np.pi / 2) < 1e-12


def test_a_turned_corridor_track_keeps_its_lane_in_the_sites_frames():
    from nfsim.sim.mobility import corridor_track

    dep = Deployment.corridor(3, 30.0, x0=5.0, y0=-2.0, yaw=0.4)
    track = corridor_track(dep, speed=5.0, lane=12.0, margin=4.0)
    lx, ly = dep.sites[0].to_local(track.x, track.y)
    np.testing.assert_allclose(ly, 12.0, atol=1e-12)
    np.testing.assert_allclose(lx, [-4.0, 64.0], atol=1e-12)


def test_a_bezier_corridor_track_is_seeded_and_stays_within_its_wiggle():
    from nfsim.sim.mobility import corridor_track

    dep = Deployment.corridor(3, 40.0)
    a = corridor_track(dep, speed=10.0, kind="bezier", rng=np.random.default_rng(4), wiggle=3.0)
    b = corridor_track(dep, speed=10.0, kind="bezier", rng=np.random.default_rng(4), wiggle=3.0)
    c = corridor_track(dep, speed=10.0, kind="bezier", rng=np.random.default_rng(5), wiggle=3.0)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y) and not np.array_equal(a.y, c.y)
    assert a.y.min() >= 7.0 and a.y.max() <= 13.0  # the curve stays in the control points' convex hull
    assert abs(a.length / a.duration - 10.0) < 1e-9


@pytest.mark.parametrize("make, message", [
    (lambda nt: nt.corridor_track(Deployment.corridor(2, 20.0), speed=10.0, lane=0.0), r"'lane' must be > 0"),
    (lambda nt: nt.corridor_track(Deployment.corridor(2, 20.0), speed=-1.0), r"'speed' must be > 0"),
    (lambda nt: nt.corridor_track(Deployment.corridor(2, 20.0), speed=1.0, kind="zigzag"), r"'kind' must be 'straight' or 'bezier' \(got 'zigzag'\)"),
    (lambda nt: nt.corridor_track(Deployment.corridor(2, 20.0), speed=1.0, kind="bezier", rng=np.random.default_rng(0),
                                  wiggle=10.0), r"'wiggle' must be >= 0 and < 10"),
    (lambda nt: nt.corridor_track(Deployment.corridor(2, 20.0, max_range=30.0), speed=1.0, lane=40.0),
     r"'track' must stay within some site's service area"),
    (lambda nt: nt.WorldTrack(np.array([0.0, 1.0, 1.0]), np.zeros(3), np.zeros(3)), r"'t' must be strictly increasing"),
    (lambda nt: nt.WorldTrack(np.array([0.0, 1.0]), np.zeros(3), np.zeros(3)), r"must be 1-D arrays of one length"),
])
def test_bad_world_tracks_are_refused_in_one_line(make, message):
    from nfsim.sim import mobility

    with pytest.raises((ValueError, TypeError), match=message) as info:
        make(mobility)
    assert "\n" not in str(info.value)
