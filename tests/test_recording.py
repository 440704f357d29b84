"""Rerun recordings of runs (nfsim.recording): read back with rerun.chunk.RrdReader."""

import numpy as np
import pytest

from nfsim.recording import ENTITIES, FILTER_ENTITIES, MemoryRecorder, NullRecorder, Recorder, RerunRecorder
from nfsim.sim import LinkConfig, simulate


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, monkeypatch_module):
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    memory = MemoryRecorder()
    cfg = LinkConfig(scheme="adaptive", r0=15.0, duration=0.5, blockages=((0.2, 0.02),))
    run = simulate(cfg, seed=1, record=path, recorder=memory)
    return run, path, memory


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    mp.setenv("CI", "1")  # rerun sends no analytics
    yield mp
    mp.undo()


def _read(path):
    import rerun.chunk as rc

    reader = rc.RrdReader(path)
    chunks = {}
    for chunk in reader.stream().to_chunks():
        chunks.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk)
    return reader, chunks


def _column(chunks, name):
    """All rows of one component column of an entity, concatenated over its chunks (sorted by TTI)."""
    rows, ttis = [], []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        rows += batch.column(name).to_pylist()
        ttis += batch.column("tti").to_pylist() if "tti" in batch.schema.names else [None] * batch.num_rows
    if None in ttis:
        return rows, ttis
    order = np.argsort(ttis, kind="stable")
    return [rows[i] for i in order], [ttis[i] for i in order]


def test_rrd_holds_the_entities_and_a_blueprint(recorded):
    run, path, _ = recorded
    reader, chunks = _read(path)
    assert set(ENTITIES) - set(FILTER_ENTITIES) <= set(chunks) and not set(FILTER_ENTITIES) & set(chunks)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    assert all(c.is_static for c in chunks["world/array"]) and all(c.is_static for c in chunks["world/track"])
    positions, _ = _column(chunks["world/array"], "Points3D:positions")
    assert len(positions[0]) == run.config.dma.n_total


def test_one_gain_per_tti_equal_to_the_table(recorded):
    run, path, _ = recorded
    _, chunks = _read(path)
    values, ttis = _column(chunks["metrics/gain"], "Scalars:scalars")
    assert ttis == list(range(len(run.tti)))
    np.testing.assert_allclose([v[0] for v in values], run.tti.gain.to_numpy(), rtol=0, atol=0)
    ue, ue_ttis = _column(chunks["world/ue"], "Points3D:positions")
    assert len(ue) == len(run.tti) and ue_ttis == ttis
    np.testing.assert_allclose(np.array([p[0] for p in ue])[:, :2], run.tti[["x_m", "y_m"]].to_numpy(), atol=1e-5)


def test_one_grid_per_estimation_slot(recorded):
    run, path, _ = recorded
    _, chunks = _read(path)
    est = run.slots[run.slots.trigger != "initial"]
    grids, ttis = _column(chunks["world/grid"], "Points3D:positions")
    assert ttis == est.tti.tolist()
    assert [len(g) for g in grids] == est.points.tolist()
    circles, _ = _column(chunks["world/search_circle"], "LineStrips3D:strips")
    assert len(circles) == len(est)
    t_c, _ = _column(chunks["metrics/t_c_ms"], "Scalars:scalars")
    assert len(t_c) == len(est) + 1  # the second initial slot schedules the first T_c


def test_events_are_logged_as_text(recorded):
    run, path, _ = recorded
    _, chunks = _read(path)
    texts, _ = _column(chunks["events"], "TextLog:text")
    flat = [t[0] for t in texts]
    assert sum(t.startswith("slot ") for t in flat) == len(run.slots)
    assert "LoS blocked" in flat and "LoS restored" in flat
    assert any(t.startswith("UE request (blockage)") for t in flat)
    assert any("[outage]" in t for t in flat)


def test_memory_recorder_holds_the_same_content(recorded):
    run, _, memory = recorded
    assert memory.runs == [run]
    assert set(memory.entities) == set(ENTITIES) - set(FILTER_ENTITIES)
    np.testing.assert_array_equal(memory.entities["metrics/gain"]["values"], run.tti.gain.to_numpy())
    est = run.slots[run.slots.trigger != "initial"]
    np.testing.assert_array_equal(memory.entities["world/grid"]["lengths"], est.points.to_numpy())
    # the beam focus is logged once per beam change
    assert len(memory.entities["world/beam"]["tti"]) == run.tti.segment.nunique()


def test_recorders_follow_the_protocol(tmp_path):
    assert all(isinstance(r, Recorder) for r in (NullRecorder(), MemoryRecorder(), RerunRecorder(tmp_path / "x.rrd")))
    run = simulate(LinkConfig(scheme="genie", duration=0.05), seed=1, recorder=NullRecorder())
    assert len(run.tti) == 101
    path = tmp_path / "genie.rrd"
    RerunRecorder(path).record(run)
    _, chunks = _read(path)
    values, _ = _column(chunks["metrics/gain"], "Scalars:scalars")
    assert len(values) == 101 and "world/grid" not in chunks
    beam, _ = _column(chunks["world/beam"], "Points3D:positions")
    assert len(beam) == 101  # the genie's beam follows the UE in every TTI


def test_a_recording_that_fails_midway_leaves_the_path_as_it_was(tmp_path, monkeypatch):
    import nfsim.recording

    run = simulate(LinkConfig(scheme="genie", duration=0.05), seed=1)
    path = tmp_path / "run.rrd"
    path.write_bytes(b"the previous recording")

    def interrupted(run, sink):
        raise KeyboardInterrupt  # Ctrl-C while the run is being logged

    monkeypatch.setattr(nfsim.recording, "_log_run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        RerunRecorder(path).record(run)
    assert path.read_bytes() == b"the previous recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no half-written temporary file either
    monkeypatch.undo()
    RerunRecorder(path).record(run)  # complete: replaced at once
    assert path.read_bytes()[:4] == b"RRF2" and sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_a_recording_that_cannot_be_created_is_an_os_error(tmp_path):
    run = simulate(LinkConfig(scheme="genie", duration=0.05), seed=1)
    with pytest.raises(OSError, match="cannot write the recording"):
        RerunRecorder(tmp_path / "gone" / "run.rrd").record(run)


def test_a_predictive_run_records_its_predicted_track_ellipses_and_search_regions(tmp_path, monkeypatch_module):
    path = tmp_path / "predictive.rrd"
    memory = MemoryRecorder()
    run = simulate(LinkConfig(scheme="predictive", r0=10.0, duration=0.3), seed=2, record=path, recorder=memory)
    _, chunks = _read(path)
    assert set(ENTITIES) <= set(chunks)
    slots = run.slots[run.slots.filter_x_m.notna()]
    tracks, ttis = _column(chunks["world/predicted_track"], "LineStrips3D:strips")
    assert ttis == slots.tti.tolist()
    for strip, row in zip(tracks, slots.itertuples()):
        strip = np.asarray(strip[0])
        # it starts at the filter's estimate and runs along its velocity for the interval to the next sweep
        np.testing.assert_allclose(strip[0, :2], [row.filter_x_m, row.filter_y_m], atol=1e-5)
        end = np.array([row.filter_x_m, row.filter_y_m]) + row.interval_ttis * run.config.tti * np.array(
            [row.filter_vx_mps, row.filter_vy_mps])
        np.testing.assert_allclose(strip[-1, :2], end, atol=1e-4)
    ellipses, _ = _column(chunks["world/covariance"], "LineStrips3D:strips")
    for ring, row in zip(ellipses, slots.itertuples()):
        d = np.asarray(ring[0])[:, :2] - [row.filter_x_m, row.filter_y_m]
        cov = np.array([[row.cov_xx_m2, row.cov_xy_m2], [row.cov_xy_m2, row.cov_yy_m2]])
        # every point of the ring is at Mahalanobis distance 3 (float32 positions)
        m = np.einsum("na,ab,nb->n", d, np.linalg.inv(cov), d)
        np.testing.assert_allclose(np.sqrt(m), 3.0, rtol=2e-3)
    # the search circles are centred on the predicted position of each plan
    est = run.slots[run.slots.trigger != "initial"]
    circles, _ = _column(chunks["world/search_circle"], "LineStrips3D:strips")
    centres = np.array([np.asarray(c[0])[:-1, :2].mean(axis=0) for c in circles])
    np.testing.assert_allclose(centres[:, 0], est.centre_r_m * np.cos(est.centre_phi_rad), atol=1e-3)
    assert len(memory.entities["world/predicted_track"]["tti"]) == len(slots)


def test_the_blueprint_builds_in_strict_mode(recorded, tmp_path):
    """Rerun only logs a warning for a blueprint field it cannot convert; strict mode makes that an error."""
    import rerun as rr

    run, _, _ = recorded
    strict = rr.strict_mode()
    rr.set_strict_mode(True)
    try:
        RerunRecorder(tmp_path / "strict.rrd").record(run)
    finally:
        rr.set_strict_mode(strict)
    import rerun.chunk as rc

    assert len(rc.RrdReader(tmp_path / "strict.rrd").blueprints()) == 1
