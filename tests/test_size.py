"""Resource-exhausting input is refused before a run starts: TTIs, elements, users, memory (nfsim/sim/size.py)."""

import tracemalloc

import pytest

import nfsim
from nfsim.cli import main
from nfsim.sim import size


def test_cli_simulate_with_a_nanosecond_tti_is_refused_in_one_line(capsys):
    assert main(["simulate", "--tti", "1e-9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "one run must span at most 1e+07 TTIs" in err[0] and "'tti' 1e-09 s" in err[0], err[0]


def test_simulate_refuses_too_many_ttis_and_elements():
    with pytest.raises(ValueError, match="at most 1e\\+07 TTIs"):
        nfsim.simulate(nfsim.LinkConfig(tti=1e-8, duration=1.0))
    big = nfsim.DMA(n_microstrips=64, n_elements=100_000, element_spacing=1e-4, height=-5.0)
    with pytest.raises(ValueError, match="at most 1e\\+06 elements"):
        nfsim.simulate(nfsim.LinkConfig(dma=big, r0=20.0, duration=0.01))


def test_a_run_beyond_the_free_memory_is_refused(monkeypatch):
    monkeypatch.setattr(size, "available_memory", lambda: 50e6)
    with pytest.raises(ValueError, match="needs up to .* GB .*, more than the 0.04 GB of memory free now"):
        nfsim.simulate(nfsim.LinkConfig(duration=0.01))
    with pytest.raises(ValueError, match="x 4 runs at once"):
        size.check_run_size(nfsim.LinkConfig(duration=0.01), parallel=4)


@pytest.mark.parametrize("scheme, r0, duration", [("every_tti", 5.0, 0.1), ("adaptive", 5.0, 0.4),
                                                  ("adaptive", 25.0, 1.0), ("genie", 25.0, 0.5)])
def test_the_memory_estimate_bounds_the_measured_peak(scheme, r0, duration):
    cfg = nfsim.LinkConfig(scheme=scheme, r0=r0, duration=duration)
    nfsim.simulate(cfg, seed=1)  # compiled code and caches first
    tracemalloc.start()
    try:
        run = nfsim.simulate(cfg, seed=1)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    estimate = size.run_size(cfg, n_tti=run.summary["n_tti"], estimates=scheme != "genie")
    assert peak <= estimate.bytes
    # and not absurdly above it where the slots dominate (every TTI estimates)
    if scheme == "every_tti":
        assert estimate.bytes - size.WORKING_BYTES < 3 * peak
    # without the grids, an estimating run stays within its bound too
    if scheme != "genie":
        tracemalloc.start()
        try:
            run = nfsim.simulate(cfg, seed=1, keep_grids=False)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert run.grids == ()
        assert peak <= size.run_size(cfg, n_tti=run.summary["n_tti"], keep_grids=False).bytes


def test_a_scenario_point_beyond_the_limits_is_refused_before_any_work(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[study]\nname = "s"\n[link]\nduration = 1.0\n[sweep]\ntti = [5e-4, 1e-8]\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[sweep] at tti=1e-08" in err[0] and "at most 1e+07 TTIs" in err[0]
    assert not (tmp_path / "o").exists()


def test_a_study_whose_workers_do_not_fit_together_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    from nfsim.study import load_scenario, run_study
    from nfsim.study.storage import StudyError

    path = tmp_path / "s.toml"
    path.write_text('[study]\nname = "s"\ntrajectories = 1\n[link]\nduration = 0.05\n')
    scenario = load_scenario(path)
    assert scenario.max_run_bytes > size.WORKING_BYTES

    room = scenario.max_run_bytes * 3 / size.MEMORY_FRACTION  # room for three runs at once
    monkeypatch.setattr(size, "available_memory", lambda: room)
    with pytest.raises(StudyError, match="4 workers running one run each need up to"):
        run_study(scenario, tmp_path / "o", workers=4, progress=False)
    assert not (tmp_path / "o").exists()


def test_the_slot_log_keeps_each_reported_value_in_its_row_and_column():
    import numpy as np

    from nfsim.sim.slot_log import SlotLog

    log = SlotLog()
    reports = [{"t_c_s": 0.5, "nis": 1.0}, None, {"miss": 1.0, "nis": 2.0}, {"t_c_s": 0.25, "nis": 3.0}, {}]
    for j, report in enumerate(reports):
        log.append(tti=j, trigger="scheduled", applied=j, due=j, los=True, estimate=(1.0, 2.0, 0.1, 1e-3, 5.0, 1.0),
                   grid=(2, 10, 200), report=report, interval=3, plan=None)
    out, extra = log.columns()
    np.testing.assert_array_equal(out["t_c_s"], [0.5, np.nan, np.nan, 0.25, np.nan])
    assert np.all(np.isnan(out["u_hat_mps"])) and list(extra) == ["nis", "miss"]  # the order names first appear
    np.testing.assert_array_equal(extra["nis"], [1.0, np.nan, 2.0, 3.0, np.nan])
    np.testing.assert_array_equal(extra["miss"], [np.nan, np.nan, 1.0, np.nan, np.nan])
    assert out["r_hat_m"].tolist() == [1.0] * 5 and out["interval_ttis"].tolist() == [3] * 5
