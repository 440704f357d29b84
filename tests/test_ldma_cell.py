"""LDMA cells: the trackers' beams through one multi-user design, every UE's SINR every TTI (nfsim.sim.ldma)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import nfsim
from nfsim.sim.cell import CellConfig

P_DL = float(nfsim.dbm_to_watt(5.0))
NOISE = float(nfsim.dbm_to_watt(-94.0))


@pytest.mark.parametrize("scheme, r0, extra", [
    ("adaptive", 5.0, {}),
    ("predictive", 15.0, dict(blockages=((0.05, 0.04),))),
    ("genie", 25.0, {}),
])
def test_a_cell_of_one_has_the_single_links_snr_every_tti(scheme, r0, extra):
    link = nfsim.LinkConfig(scheme=scheme, r0=r0, duration=0.15, **extra)
    cell = nfsim.simulate(CellConfig(link, users=1, access="ldma"), seed=4)
    run = nfsim.simulate(link, seed=4)
    sinr = cell.sinr
    assert sinr["tti"].tolist() == list(range(run.summary["n_tti"]))
    np.testing.assert_allclose(sinr["sinr_db"].to_numpy(), run.tti["snr_db"].to_numpy(), rtol=0, atol=1e-9)
    assert cell.summary["sum_spectral_efficiency"] == pytest.approx(run.summary["spectral_efficiency"], rel=1e-11)
    assert cell.summary["access"] == "ldma" and cell.summary["n_designs"] >= 1
    if extra:  # the blockage loss reaches the SINR
        assert (~run.tti["los"]).any()


def _brute_force(cell_result, ue_rows):
    """Each sampled row's SINR recomputed: the design from every present UE's focus at the TTI it was made,
    evaluated by nfsim.multiuser_sinr at the true positions of the serving TTI (LoS assumed)."""
    cfg = cell_result.config
    runs = cell_result.runs
    latency = math.ceil(cfg.precoder_latency / cfg.link.tti - 1e-9)
    lengths = [int(r.summary["n_tti"]) for r in runs]
    fr = [r.tti["focus_r_m"].to_numpy() for r in runs]
    fp = [r.tti["focus_phi_rad"].to_numpy() for r in runs]
    changes = [0] + [t for t in range(1, max(lengths)) if any(
        (t < n and (fr[u][t] != fr[u][t - 1] or fp[u][t] != fp[u][t - 1])) or t == n for u, n in enumerate(lengths))]
    out = []
    for u, t in ue_rows:
        made = max(c for c in changes if c == 0 or c + latency <= t)
        users = [v for v, n in enumerate(lengths) if made < n]
        bf = nfsim.design_beamformer(cfg.beamformer, cfg.link.dma, [fr[v][made] for v in users],
                                     [fp[v][made] for v in users], power=P_DL, noise=NOISE,
                                     options=cfg.beamformer_options)
        present = [v for v in users if t < lengths[v]]
        r = [runs[v].tti["r_m"].iloc[t] for v in present]
        phi = [runs[v].tti["phi_rad"].iloc[t] for v in present]
        # the rows of the users present; a stream of a user who left still interferes
        ch = nfsim.UserChannels(cfg.link.dma, r, phi)
        s = ch.link_matrix(bf)
        j = users.index(u)
        i = present.index(u)
        signal = abs(s[i, j]) ** 2
        out.append(signal / (float(np.sum(np.abs(s[i]) ** 2)) - signal + NOISE))
    return np.array(out)


@pytest.mark.parametrize("beamformer, latency", [("focused_zf", 0.0), ("focused_mf", 0.0), ("focused_zf", 4e-4)])
def test_every_sinr_is_the_design_of_the_estimates_at_the_true_positions(beamformer, latency):
    # three users, one leaving early (a shorter track): its stream interferes until the next design
    link = nfsim.LinkConfig(scheme="adaptive", r0=8.0, duration=0.12)
    users = [{}, {"track_duration": 0.05, "trajectory": "straight", "speed": 5.0}, {"r0": 12.0}]
    cell = nfsim.simulate(CellConfig(link, users=users, access="ldma", beamformer=beamformer,
                                     precoder_latency=latency), seed=9)
    table = cell.sinr
    lengths = [int(r.summary["n_tti"]) for r in cell.runs]
    assert lengths[1] < lengths[0]
    rng = np.random.default_rng(0)
    picks = table.iloc[rng.choice(len(table), 25, replace=False)]
    # and the TTIs around the early user's departure, where the design's streams and its users differ
    n1 = lengths[1]
    around = table[(table["tti"] >= n1 - 1) & (table["tti"] <= n1 + 4)]
    picks = np.concatenate([picks[["ue", "tti"]].to_numpy(), around[["ue", "tti"]].to_numpy()])
    want = _brute_force(cell, [tuple(map(int, p)) for p in picks])
    got = np.array([table[(table.ue == u) & (table.tti == t)]["sinr_db"].iloc[0] for u, t in picks])
    np.testing.assert_allclose(got, 10 * np.log10(want), rtol=0, atol=1e-9)


def test_a_latency_keeps_the_old_design_serving():
    link = nfsim.LinkConfig(scheme="adaptive", r0=6.0, duration=0.1)
    fast = nfsim.simulate(CellConfig(link, users=3, access="ldma"), seed=2)
    slow = nfsim.simulate(CellConfig(link, users=3, access="ldma", precoder_latency=1e-3), seed=2)
    # the trackers do not see the design: the same beams, bursts and overhead
    assert fast.summary["pilot_overhead"] == slow.summary["pilot_overhead"]
    d_fast, d_slow = fast.sinr["design"].to_numpy(), slow.sinr["design"].to_numpy()
    latency = math.ceil(1e-3 / link.tti - 1e-9)
    first = fast.sinr[fast.sinr.ue == 0]
    change = int(first["tti"][first["design"].diff().fillna(0).to_numpy() != 0].iloc[0])
    row = slow.sinr[(slow.sinr.ue == 0) & (slow.sinr.tti < change + latency)]
    assert (row["design"] == 0).all()  # the first design serves until the change plus the latency
    assert slow.summary["mean_sinr_db"] < fast.summary["mean_sinr_db"]  # stale designs cost SINR
    assert d_slow.max() <= d_fast.max()


def test_two_users_separated_in_range_at_one_azimuth_both_beat_fdma():
    # LDMA's point: two users at one azimuth, 4 and 12 m, each on the whole band (the design-level
    # separation, within 1 dB of each alone on its strips, is tests/test_ldma.py's)
    link = nfsim.LinkConfig(scheme="genie", duration=0.05, speed=0.5)
    users = [{"r0": 4.0}, {"r0": 12.0}]
    ldma = nfsim.simulate(CellConfig(link, users=users, layout="same", access="ldma"), seed=1)
    fdma = nfsim.simulate(CellConfig(link, users=users, layout="same"), seed=1)
    assert (ldma.users["spectral_efficiency"] > fdma.users["spectral_efficiency"]).all()
    assert ldma.summary["sum_spectral_efficiency"] > 1.5 * fdma.summary["sum_spectral_efficiency"]
    # zero forcing gives both the same SINR (unit effective gains, one power scale), below each alone
    sinr = ldma.users["mean_sinr_db"].to_numpy()
    assert sinr[0] == pytest.approx(sinr[1], abs=0.05)
    assert (sinr < fdma.users["mean_sinr_db"].to_numpy()).all()


def test_fdma_cells_report_their_snr_as_sinr_and_no_designs():
    link = nfsim.LinkConfig(scheme="adaptive", r0=10.0, duration=0.1)
    cell = nfsim.simulate(CellConfig(link, users=2), seed=5)
    assert cell.sinr is None
    assert cell.summary["access"] == "fdma" and cell.summary["n_designs"] == 0
    for u, run in enumerate(cell.runs):
        assert cell.users["mean_sinr_db"].iloc[u] == pytest.approx(run.tti["snr_db"].mean(), rel=1e-15)
    assert cell.summary["worst_spectral_efficiency"] == cell.users["spectral_efficiency"].min()


@pytest.mark.parametrize("kwargs, message", [
    (dict(users=11, access="ldma"), r"'users' must be at most the DMA's 10 RF chains \(n_microstrips\) for access "
                                    r"'ldma' \(got 11\)"),
    (dict(users=2, access="tdma"), r"'access' must be 'fdma' or 'ldma' \(got 'tdma'\)"),
    (dict(users=2, access="ldma", beamformer="zf"), r"'beamformer' must be one of focused_zf, focused_mf, sum_rate"),
    (dict(users=2, access="ldma", shares=(1, 2)), r"'shares' splits the band .* \(got shares \(1, 2\)\)"),
    (dict(users=2, access="ldma", precoder_latency=-1.0), r"'precoder_latency' must be >= 0"),
    (dict(users=2, access="ldma", beamformer="sum_rate", beamformer_options={"max_iter": 3}),
     r"unknown 'sum_rate' option 'max_iter'"),
    (dict(users=[{"scheme": "nr"}, {}], access="ldma"), r"'users\[0\].scheme' must serve focused beams"),
    (dict(users=2, access="ldma", groups="some"), r"'groups' must be 'one' or 'auto' \(got 'some'\)"),
    (dict(users=2, groups="auto"), r"'groups' time-shares LDMA designs \(access 'ldma'\)"),
    (dict(users=2, access="ldma", groups="auto", regroup_interval=0.0), r"'regroup_interval' must be > 0"),
    (dict(users=2, access="ldma", coherence="snr"), r"'coherence' must be 'gain' or 'sinr' \(got 'snr'\)"),
    (dict(users=2, coherence="sinr"), r"'coherence' 'sinr' times the estimations by the SINR under an LDMA design"),
    (dict(users=2, access="ldma", groups="auto", coherence="sinr"), r"'coherence' 'sinr' takes the design of every UE"),
])
def test_bad_ldma_cells_are_refused_in_one_line(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        CellConfig(nfsim.LinkConfig(duration=0.1), **kwargs)


def test_access_belongs_to_a_cell_on_the_command_line_and_in_scenarios(tmp_path, capsys):
    from nfsim.cli import main
    assert main(["simulate", "--users", "12", "--access", "ldma"]) != 0
    assert "'users' must be at most the DMA's 10 RF chains" in capsys.readouterr().err
    assert main(["simulate", "--sites", "2", "--access", "ldma"]) != 0
    assert "'--access' is a cell's" in capsys.readouterr().err
    assert main(["simulate", "--users", "2", "--groups", "auto"]) != 0
    assert "'groups' time-shares LDMA designs (access 'ldma')" in capsys.readouterr().err
    assert main(["simulate", "--sites", "2", "--groups", "auto"]) != 0
    assert "'--groups' is a cell's" in capsys.readouterr().err
    assert main(["simulate", "--sites", "2", "--coherence", "sinr"]) != 0
    assert "'--coherence' is a cell's" in capsys.readouterr().err
    assert main(["simulate", "--users", "2", "--coherence", "sinr"]) != 0
    assert "'coherence' 'sinr' times the estimations by the SINR under an LDMA design" in capsys.readouterr().err
    with pytest.raises(ValueError, match="'counts' must hold at least one number of groups"):
        nfsim.choose_access(nfsim.DMA(), [5.0, 6.0], [1.0, 2.0], P_DL, NOISE, counts=[])
    with pytest.raises(ValueError, match="'counts' must be <= 2"):
        nfsim.choose_access(nfsim.DMA(), [5.0, 6.0], [1.0, 2.0], P_DL, NOISE, counts=[3])
    with pytest.raises(TypeError, match="unknown LinkConfig field .access."):
        nfsim.LinkConfig.from_dict({"access": "ldma"})
    from nfsim.study.scenario import ScenarioError, load_scenario
    path = tmp_path / "bad.toml"
    path.write_text('[study]\nname = "x"\ntrajectories = 1\n[cell]\nusers = 12\naccess = "ldma"\n')
    with pytest.raises(ScenarioError, match="at most the DMA's 10 RF chains"):
        load_scenario(path)
    path.write_text('[study]\nname = "x"\ntrajectories = 1\n[cell]\nusers = 2\naccess = "ldma"\ngroups = "many"\n')
    with pytest.raises(ScenarioError, match="'groups' must be 'one' or 'auto'"):
        load_scenario(path)
    path.write_text('[study]\nname = "x"\ntrajectories = 1\n[cell]\nusers = 2\ncoherence = "sinr"\n')
    with pytest.raises(ScenarioError, match="'coherence' 'sinr' times the estimations by the SINR"):
        load_scenario(path)


def test_an_ldma_cell_recording_holds_each_ues_sinr_timeline(tmp_path):
    import rerun as rr
    import rerun.chunk as rc

    from nfsim.recording import MemoryRecorder, RerunRecorder

    link = nfsim.LinkConfig(scheme="adaptive", r0=8.0, duration=0.05)
    cell = nfsim.simulate(CellConfig(link, users=3, access="ldma"), seed=4, keep_grids=True)
    mem = MemoryRecorder()
    mem.record_cell(cell)
    table = cell.sinr
    for u in range(3):
        got = mem.entities[f"metrics/ue{u}/sinr_db"]
        assert np.array_equal(got["values"], table[table.ue == u]["sinr_db"].to_numpy())
        assert np.array_equal(got["tti"], table[table.ue == u]["tti"].to_numpy())
    fdma = MemoryRecorder()
    fdma.record_cell(nfsim.simulate(CellConfig(link, users=3), seed=4, keep_grids=True))
    assert not any(e.endswith("sinr_db") for e in fdma.entities)
    strict = rr.strict_mode()
    rr.set_strict_mode(True)
    try:
        RerunRecorder(tmp_path / "ldma.rrd").record_cell(cell)
    finally:
        rr.set_strict_mode(strict)
    assert len(rc.RrdReader(tmp_path / "ldma.rrd").blueprints()) == 1
    entities = {c.entity_path.lstrip("/") for c in rc.RrdReader(tmp_path / "ldma.rrd").stream().to_chunks()}
    assert {"metrics/ue0/sinr_db", "metrics/ue2/sinr_db", "metrics/ue1/gain"} <= entities


def test_users_zero_forcing_cannot_tell_apart_are_refused_in_one_line():
    # two UEs on one straight track: their beams focus at one point, and zero forcing has nothing to invert
    link = nfsim.LinkConfig(scheme="genie", duration=0.02, trajectory="straight", speed=5.0)
    cell = CellConfig(link, users=2, layout="same", access="ldma")
    with pytest.raises(ValueError, match=r"access 'ldma': the 'focused_zf' design of TTI 0 cannot serve UEs \[0, 1\] "
                                         r"at their estimates: .*singular"):
        nfsim.simulate(cell, seed=1)
    nfsim.simulate(cell.replace(beamformer="focused_mf"), seed=1)  # the matched filter inverts nothing


def test_a_cell_config_is_hashable_with_design_options():
    link = nfsim.LinkConfig(duration=0.1)
    for access in ("fdma", "ldma"):
        cell = CellConfig(link, users=2, access=access, beamformer="sum_rate", beamformer_options={"max_iterations": 5})
        hash(cell)
        assert cell.beamformer_options.max_iterations == 5


def _planted_runs(positions, n=40):
    """Static UEs at planted (r, phi), each beam focused exactly on its UE, LoS clear: stand-ins for the runs."""
    from types import SimpleNamespace
    runs = []
    for r, phi in positions:
        col = dict(r_m=np.full(n, r), phi_rad=np.full(n, phi), focus_r_m=np.full(n, r), focus_phi_rad=np.full(n, phi),
                   los=np.ones(n, dtype=bool))
        runs.append(SimpleNamespace(summary={"n_tti": n}, tti_columns=col))
    return runs


def test_the_safeguard_falls_back_to_fdma_where_one_design_cannot_serve():
    from nfsim.sim.ldma import ldma_downlink
    link = nfsim.LinkConfig(duration=0.1)
    same = _planted_runs([(45.0, 1.2), (45.0, 1.2)])  # one place: zero forcing cannot separate them
    with pytest.raises(ValueError, match="cannot serve UEs \\[0, 1\\]"):
        ldma_downlink(CellConfig(link, users=2, access="ldma"), same, 40)
    cols, info = ldma_downlink(CellConfig(link, users=2, access="ldma", groups="auto"), same, 40)
    _, alone = ldma_downlink(CellConfig(link, users=1, access="ldma"), same[:1], 40)
    for u in range(2):  # each UE alone on half the band: its own focused beam's SNR, the single link's
        assert np.array_equal(info["sinr"][u], alone["sinr"][0])
        assert np.all(info["share"][u] == 0.5)
    assert np.all(cols["share"] == 0.5)


def test_users_meeting_between_two_groupings_are_served_alone():
    from nfsim.sim.ldma import ldma_downlink
    link = nfsim.LinkConfig(duration=0.1)
    runs = _planted_runs([(45.0, 1.2), (20.0, 1.2)])
    for key in ("r_m", "focus_r_m"):  # UE 1 moves onto UE 0's place at TTI 20, after the grouping of TTI 0
        runs[1].tti_columns[key][20:] = 45.0
    cell = CellConfig(link, users=2, access="ldma", groups="auto", regroup_interval=1.0)
    cols, info = ldma_downlink(cell, runs, 40)
    _, alone = ldma_downlink(CellConfig(link, users=1, access="ldma"), runs[:1], 40)
    assert np.all(info["share"][0][:20] == info["share"][0][0])  # one grouping until TTI 20
    for u in range(2):
        assert np.all(info["share"][u][20:] == 0.5)
        np.testing.assert_array_equal(info["sinr"][u][20:], alone["sinr"][0][20:])
    with pytest.raises(ValueError, match="design of TTI 20 cannot serve UEs \\[0, 1\\]"):
        ldma_downlink(CellConfig(link, users=2, access="ldma"), runs, 40)


def test_the_safeguard_keeps_one_design_where_it_separates_the_users():
    from nfsim.sim.ldma import group_counts, ldma_downlink
    assert group_counts(1) == (1,) and group_counts(8) == (1, 2, 4, 8) and group_counts(10) == (1, 2, 4, 8, 10)
    link = nfsim.LinkConfig(duration=0.1)
    apart = _planted_runs([(4.0, 1.0), (12.0, 1.0), (6.0, 2.0)])  # apart in range and angle: LDMA separates them
    one = ldma_downlink(CellConfig(link, users=3, access="ldma"), apart, 40)[1]
    auto = ldma_downlink(CellConfig(link, users=3, access="ldma", groups="auto", regroup_interval=5e-3), apart, 40)[1]
    for u in range(3):
        assert np.array_equal(auto["sinr"][u], one["sinr"][u]) and np.all(auto["share"][u] == 1.0)
    # a redesign at each grouping decision (every 10 TTIs of 0.5 ms), the same design each time
    assert one["n_designs"] == 1 and auto["n_designs"] == 4


def test_a_safeguarded_cell_is_never_below_fdma_on_stacked_users_at_45m():
    link = nfsim.LinkConfig(r0=45.0, duration=0.1)
    fdma = nfsim.simulate(CellConfig(link, users=8, layout="same"), seed=3)
    one = nfsim.simulate(CellConfig(link, users=8, layout="same", access="ldma"), seed=3)
    auto = nfsim.simulate(CellConfig(link, users=8, layout="same", access="ldma", groups="auto"), seed=3)
    assert one.summary["sum_spectral_efficiency"] < fdma.summary["sum_spectral_efficiency"]  # one design fails here
    assert auto.summary["sum_spectral_efficiency"] >= fdma.summary["sum_spectral_efficiency"]
    assert set(auto.sinr["share"].unique()) <= {1.0, 0.5, 0.25, 0.125}


@pytest.mark.parametrize("scheme, r0, users", [("adaptive", 15.0, 3), ("predictive", 15.0, 3), ("adaptive", 45.0, 1)])
def test_the_sinr_rule_cuts_each_interval_to_the_sinr_coherence_of_the_design_at_the_foci(scheme, r0, users):
    from nfsim.algorithms.beamformers import design_beamformer
    from nfsim.physics.sinr_coherence import sinr_coherence

    link = nfsim.LinkConfig(scheme=scheme, r0=r0, duration=0.12)
    gain = nfsim.simulate(CellConfig(link, users=users, access="ldma"), seed=2)
    cell = nfsim.simulate(CellConfig(link, users=users, access="ldma", coherence="sinr"), seed=2)
    assert cell.summary["sinr_rule_evaluations"] >= users and cell.summary["sinr_rule_s"] > 0
    # re-estimated at least as often as by the gain: the rule only shortens intervals
    assert all(len(c.slot_columns["tti"]) >= len(g.slot_columns["tti"]) for c, g in zip(cell.runs, gain.runs))
    tti = cell.tti
    from nfsim.algorithms.tracking.predictive import PredictiveParams
    k_sigma = PredictiveParams().k_sigma if scheme == "predictive" else 0.0
    checked = 0
    for u, run in enumerate(cell.runs):
        slots = run.slots
        for j in np.flatnonzero(np.isfinite(slots["sinr_distance_m"].to_numpy())):
            row = slots.iloc[j]
            now = int(row["applied_tti"])
            # the design of every present UE's focus at that TTI (this UE's new beam serves from it); a UE whose
            # beam changed in the same TTI may have been decided after this one: such rows are left out
            foci = tti[tti["tti"] == now].sort_values("ue")
            before = tti[tti["tti"] == now - 1].sort_values("ue")
            others = (foci["ue"] != u).to_numpy()
            if now == 0 or not np.array_equal(foci["focus_r_m"].to_numpy()[others], before["focus_r_m"].to_numpy()[others]):
                continue
            if checked >= 3 * (u + 1):
                break
            rs, phis = foci["focus_r_m"].tolist(), foci["focus_phi_rad"].tolist()
            me = foci["ue"].tolist().index(u)
            bf = design_beamformer("focused_zf", link.dma, rs, phis, power=P_DL, noise=NOISE)
            model = sinr_coherence(link.dma, bf, me, rs[me] * math.cos(phis[me]), rs[me] * math.sin(phis[me]), NOISE,
                                   fraction=1.0 - link.kappa)
            if scheme == "predictive":
                distance = model.distance(row["filter_vx_mps"], row["filter_vy_mps"])
            else:
                distance = model.min_distance
            assert row["sinr_distance_m"] == pytest.approx(distance, rel=1e-9)
            t = max(distance - k_sigma * (row["sigma_m"] if scheme == "predictive" else 0.0), 0.0) / row["u_hat_mps"]
            assert row["sinr_t_c_s"] == pytest.approx(t, rel=1e-9)
            assert row["interval_ttis"] <= max(1, int(t / link.tti) + 1)
            checked += 1
    assert checked >= 1


def test_a_lone_ues_sinr_coherence_distance_is_its_gain_coherence_distance():
    # K = 1: SINR = SNR, proportional to the beam's gain, so the SINR falling to kappa of its value is the
    # gain falling to kappa: the rule's distance (the quadratic model of ln SINR in the fastest direction) and
    # Algorithm 2's c_kappa (the chapter's closed form) measure one thing; at 45 m they agree within 2 %
    link = nfsim.LinkConfig(scheme="adaptive", r0=45.0, duration=0.3)
    slots = nfsim.simulate(CellConfig(link, users=1, access="ldma", coherence="sinr"), seed=1).runs[0].slots
    d, c = slots["sinr_distance_m"].to_numpy(), slots["c_kappa_m"].to_numpy()
    ok = np.isfinite(d) & np.isfinite(c)
    assert ok.sum() >= 3
    np.testing.assert_allclose(d[ok], c[ok], rtol=0.02)
