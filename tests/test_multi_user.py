"""Many users on one DMA base station (nfsim.sim.cell): exactness against the single link, contention, schedulers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nfsim
from nfsim.sim import CellConfig, simulate_cell
from nfsim.sim.base_station import FrontEnd
from nfsim.sim.streams import ue_seed

SHORT = dict(duration=0.3)


def _same_columns(a: dict, b: dict, skip=()):
    assert set(a) == set(b)
    for col in a:
        if col in skip:
            continue
        x, y = np.asarray(a[col]), np.asarray(b[col])
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), col
        else:
            assert (x == y).all(), col


@pytest.mark.parametrize("scheme, r0", [("adaptive", 5.0), ("adaptive", 25.0), ("predictive", 10.0), ("genie", 25.0),
                                        ("fixed", 15.0), ("every_tti", 25.0)])
def test_a_cell_of_one_is_the_single_link_bit_for_bit(scheme, r0):
    link = nfsim.LinkConfig(scheme=scheme, r0=r0, **SHORT)
    alone = nfsim.simulate(link, seed=11)
    cell = nfsim.simulate(CellConfig(link, users=1), seed=11)
    _same_columns(alone.tti_columns, cell.runs[0].tti_columns)
    _same_columns(alone.slot_columns, cell.runs[0].slot_columns)
    for key, value in alone.summary.items():
        if key != "wall_time_s":
            other = cell.runs[0].summary[key]
            assert value == other or (value != value and other != other), key  # NaN == NaN here
    assert cell.summary["pilot_overhead"] == pytest.approx(alone.summary["pilot_overhead"], rel=1e-12)
    assert cell.users["spectral_efficiency"][0] == pytest.approx(alone.summary["spectral_efficiency"], rel=1e-12)


def test_two_ues_whose_bursts_never_meet_track_exactly_as_alone():
    # at 45 m Algorithm 2 sweeps every ~0.2 s for a TTI or two: find a seed whose two UEs never contend
    link = nfsim.LinkConfig(r0=45.0, duration=1.0)
    for seed in range(20):
        cell = simulate_cell(CellConfig(link, users=2), seed=seed)
        if (cell.bursts["queue_ttis"] == 0).all():
            break
    else:  # pragma: no cover
        pytest.fail("no seed without contention")
    union = np.zeros(cell.summary["n_tti"], dtype=bool)
    for run in cell.runs:
        n = len(run.tti_columns["pilot"])
        union[:n] |= np.asarray(run.tti_columns["pilot"])
    for u, cfg in enumerate(cell.config.configs):
        alone = nfsim.simulate(cfg, seed=ue_seed(seed, u))
        mine = cell.runs[u]
        # the same estimates, beams and per-TTI gains; the pilot column marks every UE's bursts (TDD)
        _same_columns(alone.tti_columns, mine.tti_columns, skip=("pilot", "ue", "snr_db"))
        _same_columns(alone.slot_columns, mine.slot_columns, skip=("ue",))
        assert (np.asarray(mine.tti_columns["pilot"]) == union[:len(mine.tti_columns["pilot"])]).all()
        assert (np.asarray(mine.tti_columns["pilot"]) >= np.asarray(alone.tti_columns["pilot"])).all()


class _T:
    """A tracker as the front end sees it: its UE, when its request was placed, its deadline."""

    def __init__(self, i, placed, deadline):
        self.ue = type("U", (), {"index": i})()
        self.placed, self.deadline, self.due = placed, deadline, placed


def _contend(scheduler):
    """C holds the front end until TTI 15; A (placed 0, deadline 10) and B (placed 3, deadline 5) wait."""
    import simpy

    env = simpy.Environment()
    fe = FrontEnd(env, scheduler)
    a, b, c = _T(0, 0, 10), _T(1, 3, 5), _T(2, 0, 0)
    order = []

    def burst(t, at, ttis):
        yield env.timeout(at)
        t.due = at
        grant = fe.request(t, at)
        if grant is not None:
            yield grant
        start = int(env.now)
        order.append((t.ue.index, start))
        yield from fe.hold(t, start, ttis, ttis * 1e-4)
        fe.release(t, start + ttis)

    env.process(burst(c, 0, 15))
    env.process(burst(a, 12, 2))
    env.process(burst(b, 12, 3))
    env.run(until=40)
    return order, fe


def test_a_planted_contention_is_served_in_edf_order_with_the_expected_lateness():
    order, fe = _contend("edf")
    assert order == [(2, 0), (1, 15), (0, 18)]  # B's deadline (5) before A's (10)
    late = {b.ue: b.start - b.deadline for b in fe.bursts}
    assert late == {2: 0, 1: 10, 0: 8}
    assert _contend("fifo")[0] == [(2, 0), (0, 15), (1, 17)]  # A placed its request first
    assert _contend("round_robin")[0] == [(2, 0), (0, 15), (1, 17)]  # after UE 2: UE 0, then 1


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10**6), k=st.integers(2, 6), scheduler=st.sampled_from(["fifo", "round_robin", "edf"]),
       scheme=st.sampled_from(["adaptive", "predictive"]))
def test_the_front_end_never_holds_two_bursts_in_any_cell(seed, k, scheduler, scheme):
    cell = simulate_cell(CellConfig(nfsim.LinkConfig(scheme=scheme, r0=8.0, duration=0.1), users=k,
                                    scheduler=scheduler), seed=seed)
    b = cell.bursts.sort_values("start")
    start, ttis = b["start"].to_numpy(), b["ttis"].to_numpy()
    assert (start[1:] >= start[:-1] + ttis[:-1]).all()
    assert (b["queue_ttis"] >= 0).all() and (b["lateness_ttis"] >= 0).all()
    s = cell.summary
    assert s["pilot_overhead"] == pytest.approx(
        (b["air_time_s"].sum() + cell.users["n_refocus"].sum() * cell.config.link.reconfiguration_time)
        / s["duration_s"])
    assert s["share_users_ok"] == pytest.approx(np.mean(cell.users["frac_below_kappa"] <= 0.05))
    assert np.isfinite([v for v in s.values() if isinstance(v, float)]).all()


def test_the_ues_streams_do_not_depend_on_k():
    link = nfsim.LinkConfig(r0=25.0, duration=0.2)
    small = simulate_cell(CellConfig(link, users=2, layout="same"), seed=5)
    large = simulate_cell(CellConfig(link, users=5, layout="same"), seed=5)
    for u in range(2):
        a, b = small.runs[u].tti_columns, large.runs[u].tti_columns
        n = min(len(a["r_m"]), len(b["r_m"]))
        assert np.array_equal(np.asarray(a["r_m"])[:n], np.asarray(b["r_m"])[:n])  # the same track
    # different UEs draw different tracks
    assert not np.array_equal(np.asarray(large.runs[0].tti_columns["r_m"])[:50],
                              np.asarray(large.runs[1].tti_columns["r_m"])[:50])


def test_the_azimuth_layout_spreads_the_boxes_and_shares_split_the_band():
    cell = CellConfig(nfsim.LinkConfig(), users=4, shares=(1, 1, 2, 4))
    phis = [c.phi0 for c in cell.configs]
    assert phis == pytest.approx(np.pi / 2 + (np.arange(4) - 1.5) * (2 * np.pi / 3) / 4)
    assert [cell.share(u) for u in range(4)] == pytest.approx([0.125, 0.125, 0.25, 0.5])
    mixed = CellConfig(nfsim.LinkConfig(), users=[{"scheme": "predictive"}, {"r0": 10.0, "phi0": 1.0}])
    assert [c.scheme for c in mixed.configs] == ["predictive", "adaptive"]
    assert mixed.configs[1].phi0 == 1.0 and mixed.configs[1].r0 == 10.0


@pytest.mark.parametrize("kwargs, message", [
    (dict(users=0), "'users' must be >= 1 (got 0)"),
    (dict(users=2000), "'users' must be <= 1024 (got 2000)"),
    (dict(users=[]), "'users' must hold at least one user (got an empty list)"),
    (dict(scheduler="lifo"), "'scheduler' must be one of fifo, round_robin, edf (got 'lifo')"),
    (dict(users=[{"kappa": 2.0}]), "users[0]: 'kappa' must be in the open interval (0, 1) (got 2.0)"),
    (dict(users=[{}, {"tti": 1e-3}]), "'users[1].tti' cannot differ per user"),
    (dict(users=[{"colour": 1}]), "users[0]: unknown LinkConfig field 'colour'"),
    (dict(users=[3]), "'users[0]' must be a mapping of LinkConfig fields (got 3)"),
    (dict(users=2, shares=(1.0,)), "'shares' must hold one share per user (2) (got 1)"),
    (dict(users=2, shares=(1.0, -1.0)), "'shares[1]' must be > 0 (got -1.0)"),
    (dict(layout="ring"), "'layout' must be 'azimuth' or 'same' (got 'ring')"),
])
def test_bad_cells_are_refused_in_one_line(kwargs, message):
    with pytest.raises((nfsim.NfsimValueError, nfsim.NfsimTypeError)) as info:
        CellConfig(nfsim.LinkConfig(), **kwargs)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_a_many_user_study_runs_aggregates_and_finds_the_capacity(tmp_path):
    from nfsim.study.runner import run_study
    from nfsim.study.scenario import scenario_from_dict

    raw = {"study": {"name": "mu", "seed": 3, "trajectories": 2, "batch": 2, "schemes": ["adaptive"],
                     "figure": "multi_user"},
           "link": {"duration": 0.05, "r0": 25.0}, "cell": {"scheduler": "edf"},
           "sweep": {"cell.users": [1, 3], "cell.scheduler": ["fifo", "edf"]}}
    scenario = scenario_from_dict(raw)
    run_study(scenario, tmp_path, workers=0)
    import pandas as pd

    agg = pd.read_csv(tmp_path / "aggregate.csv")
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert len(agg) == 4 and set(agg.n_users) == {1, 3}
    for _, row in agg.iterrows():
        cells = summary[(summary["cell.users"] == row["cell.users"]) & (summary["cell.scheduler"] == row["cell.scheduler"])]
        assert row.share_users_ok == pytest.approx(cells.n_users_ok.sum() / cells.n_users.sum())
    # the cell of 3 at point (3, fifo): its first cell equals simulate_cell on the same seed
    from nfsim.study.tasks import cell_seed, trajectory_seed

    point = {"cell.users": 3, "cell.scheduler": "fifo"}
    direct = simulate_cell(scenario.cell_config(point, "adaptive"), seed=cell_seed(3, point, 0))
    # common random numbers: the same cells for every scheduler and K (UE 0's track of the K = 1 cell)
    assert cell_seed(3, point, 0).spawn_key == trajectory_seed(3, {}, 0).spawn_key
    one = summary[(summary["cell.users"] == 1)]
    assert one.groupby("cell.scheduler").mean_gain.apply(list).apply(tuple).nunique() == 1
    first = summary[(summary["cell.users"] == 3) & (summary["cell.scheduler"] == "fifo")].iloc[0]
    assert first.pilot_overhead == pytest.approx(direct.summary["pilot_overhead"], rel=1e-12)
    cap = pd.read_csv(tmp_path / "capacity.csv")
    assert set(cap.columns) >= {"scheme", "cell.scheduler", "capacity"}
    from nfsim.study.figures import draw_figures

    assert [p.name for p in draw_figures(tmp_path)] == ["multi_user_vs_k.png"]


def test_the_capacity_is_the_largest_k_up_to_which_95_percent_keep_kappa():
    import pandas as pd

    from nfsim.study.aggregate import capacity
    from nfsim.study.scenario import scenario_from_dict

    scenario = scenario_from_dict({"study": {"schemes": ["adaptive"]}, "sweep": {"cell.users": [1, 2, 4, 8]}})
    agg = pd.DataFrame({"scheme": "adaptive", "cell.users": [1, 2, 4, 8], "n_users": [1, 2, 4, 8],
                        "share_users_ok": [1.0, 0.96, 0.9, 0.97]})
    row = capacity(agg, scenario).iloc[0]
    assert row.capacity == 2 and row.k_max_studied == 8 and row.k_max_ok_any == 8  # K = 8 passes again: not counted
    agg["share_users_ok"] = 0.5
    assert capacity(agg, scenario).iloc[0].capacity == 0


@pytest.mark.parametrize("raw, message", [
    ({"cell": {"users": 0}}, "[cell] 'users' must be >= 1 (got 0)"),
    ({"cell": {"colour": 1}}, "unknown key 'cell.colour' (known: users, scheduler, layout, azimuth_span, access, beamformer, beamformer_options, precoder_latency, groups, regroup_interval, coherence)"),
    ({"sweep": {"cell.users": [1, 2000]}}, "'users' must be <= 1024 (got 2000)"),
    ({"sweep": {"cell.scheduler": ["edf", "lifo"]}}, "'scheduler' must be one of fifo, round_robin, edf (got 'lifo')"),
    ({"sweep": {"cell.queue": [1]}}, "unknown key 'sweep.cell.queue' (cell keys: users, scheduler, layout"),
])
def test_bad_many_user_scenarios_are_refused_in_one_line(raw, message):
    from nfsim.study.scenario import ScenarioError, scenario_from_dict

    with pytest.raises(ScenarioError) as info:
        scenario_from_dict({"study": {"schemes": ["adaptive"]}, **raw}, source="mu.toml")
    assert message in str(info.value) and str(info.value).startswith("mu.toml: ")
    assert "\n" not in str(info.value)


def test_the_multi_user_scenario_file_loads():
    from nfsim.study.scenario import load_scenario

    s = load_scenario("scenarios/multi_user.toml")
    assert s.cell is not None and s.trajectories == 200
    assert len(s.points()) == 7 * 3 * 2
    assert set(s.schemes) == {"adaptive", "predictive"}


def test_cli_compare_users_shows_every_scheduler(capsys):
    from nfsim.cli import main

    assert main(["compare", "--users", "2", "--duration", "0.05", "--r0", "25"]) == 0
    out = capsys.readouterr().out
    for name in ("fifo", "round_robin", "edf", "adaptive", "predictive", "share_users_ok"):
        assert name in out
    assert main(["compare", "--users", "0"]) == 2
    assert "'users' must be >= 1 (got 0)" in capsys.readouterr().err


def test_a_cell_recording_holds_every_ue_and_the_front_end(tmp_path):
    from nfsim.recording import MemoryRecorder, RerunRecorder

    cell = simulate_cell(CellConfig(nfsim.LinkConfig(r0=8.0, duration=0.05), users=3, scheduler="edf"), seed=4,
                         keep_grids=True)
    mem = MemoryRecorder()
    mem.record_cell(cell)
    for u in range(3):
        for name in ("world/ue{u}/track", "world/ue{u}/ue", "world/ue{u}/beam", "world/ue{u}/grid",
                     "metrics/ue{u}/gain", "events/ue{u}"):
            assert name.format(u=u) in mem.entities, name.format(u=u)
        gain = mem.entities[f"metrics/ue{u}/gain"]["values"]
        assert np.array_equal(gain, np.asarray(cell.runs[u].tti_columns["gain"]))
    holder = mem.entities["frontend/holder"]
    b = cell.bursts.sort_values("start")
    # at each burst's first TTI the holder is that burst's UE
    at = dict(zip(holder["tti"].tolist(), holder["values"].tolist()))
    assert all(at[s] == u for s, u in zip(b.start, b.ue))
    assert set(holder["values"]) <= {-1.0, 0.0, 1.0, 2.0}
    assert "world/array" in mem.entities and "world/ue1/array" not in mem.entities
    path = tmp_path / "cell.rrd"
    RerunRecorder(path).record_cell(cell)
    import rerun.chunk as rc

    entities = {c.entity_path.lstrip("/") for c in rc.RrdReader(path).stream().to_chunks()}
    assert {"frontend/holder", "frontend/bursts", "world/array", "world/ue2/track", "metrics/ue2/gain"} <= entities


def test_the_cell_blueprint_builds_in_strict_mode(tmp_path):
    import rerun as rr
    import rerun.chunk as rc

    from nfsim.recording import RerunRecorder

    cell = simulate_cell(CellConfig(nfsim.LinkConfig(r0=25.0, duration=0.02), users=8), seed=1, keep_grids=True)
    strict = rr.strict_mode()
    rr.set_strict_mode(True)
    try:
        RerunRecorder(tmp_path / "cell.rrd").record_cell(cell)
    finally:
        rr.set_strict_mode(strict)
    assert len(rc.RrdReader(tmp_path / "cell.rrd").blueprints()) == 1


@pytest.mark.parametrize("scheme", ["adaptive", "predictive"])
def test_a_ue_whose_track_ends_first_leaves_the_cell(scheme):
    # the faster UE's Bezier track is shorter: it leaves, the other goes on; both keep their own TTIs
    link = nfsim.LinkConfig(scheme=scheme, r0=8.0)
    cell = simulate_cell(CellConfig(link, users=[{"speed": 40.0}, {"speed": 10.0}]), seed=2)
    n0, n1 = (len(run.tti_columns["gain"]) for run in cell.runs)
    assert n0 < n1 == cell.summary["n_tti"]
    assert (cell.bursts[cell.bursts.ue == 0].start < n0).all()
    for run in cell.runs:
        gain = np.asarray(run.tti_columns["gain"])
        assert np.isfinite(gain).all() and ((0 <= gain) & (gain <= 1)).all()
        assert (np.asarray(run.slot_columns["tti"]) < len(gain)).all()
