"""tools/slot_floor.py, the bench's slot floor: its recording must hold every compiled call of the slots, with
inputs that replay to the same results, so that the floor it reports is the run's own arithmetic."""

import sys
from pathlib import Path

import numpy as np
import pytest

import nfsim

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import slot_floor  # noqa: E402


def _recorded(config, seeds):
    recorder = slot_floor.Recorder()
    with recorder, slot_floor.EventLoopClock(recorder) as clock:
        runs = [nfsim.simulate(config, seed=s, keep_grids=False) for s in seeds]
    return recorder, clock, runs


def test_the_recording_replays_to_the_run_and_counts_one_sweep_per_slot():
    config = nfsim.LinkConfig(scheme="adaptive", r0=5.0, duration=0.05)
    recorder, clock, runs = _recorded(config, [0, 1])
    slots = sum(int(np.sum(r.slot_columns["trigger"] != "initial")) for r in runs)
    sweeps = [c for c in recorder.calls if c[1].py_func.__name__ == "_nb_slot"]
    assert slots > 5 and len(sweeps) == slots and all(c[0] == "slot" for c in sweeps)
    gains = [c for c in recorder.calls if c[0] == "gain"]
    # the beam's plan (its focus's cos and cycles) and its gains
    assert gains and {c[1].py_func.__name__ for c in gains} <= {"gains_kernel", "watch_kernel", "focus_cycles", "cos"}
    for tag, dispatcher, args, result in recorder.calls:
        again = slot_floor._copy(args)
        got = dispatcher(*again)
        if isinstance(result, tuple):
            for a, b in zip(got, result, strict=True):
                np.testing.assert_array_equal(a, b)
        else:
            assert got == result
    # the sweeps' best points are the run's estimates, in order
    est = np.concatenate([r.slot_columns["r_hat_m"][r.slot_columns["trigger"] != "initial"] for r in runs])
    for (_, _, args, best), r_hat in zip(sweeps, est, strict=True):
        ranges, level = args[0], args[17]
        assert ranges[level[best]] == r_hat
    assert clock.seconds > 0
    # unwrapped afterwards: the module attributes are the dispatchers again
    from nfsim.algorithms import codebook
    assert type(codebook._nb_slot).__name__ == "CPUDispatcher"


def test_measure_reports_a_floor_below_the_slot_and_the_gains_apart():
    m = slot_floor.measure(nfsim.LinkConfig(scheme="fixed", r0=25.0, duration=0.1, **slot_floor.FIXED), [0], repeats=1)
    assert m["slots"] > 3 and 0 < m["slot_floor_us"] < m["slot_us"] and m["gain_kernels_s"] > 0
    assert m["compiled_calls_per_slot"] >= 3  # grid, burst, sweep (and the policy's closed form)


def test_measure_pairs_each_round_and_takes_the_median_of_their_ratios(monkeypatch):
    # planted rounds: each round's event loop and replay are one pair (a host whose speed jumps between rounds
    # changes both), the ratio is the median of the pairs' ratios, not the best slot over the best floor
    loops = iter([4e-3, 9e-3, 2e-3, 6e-3, 3e-3])
    floors = iter([2e-3, 3e-3, 1e-3, 2e-3, 1.5e-3])  # ratios 2, 3, 2, 3, 2: the median 2; best over best 1.5

    class Clock:
        def __enter__(self):
            self.seconds = next(loops)
            return self

        def __exit__(self, *exc):
            return None

    real = slot_floor.EventLoopClock
    monkeypatch.setattr(slot_floor, "replay_seconds", lambda calls, repeats=3: {"slot": next(floors), "gain": 0.0})
    monkeypatch.setattr(slot_floor, "EventLoopClock", lambda recorder=None: real(recorder) if recorder else Clock())
    m = slot_floor.measure(nfsim.LinkConfig(scheme="fixed", r0=25.0, duration=0.05, **slot_floor.FIXED), [0],
                           repeats=5)
    assert m["rounds"] == [2.0, 3.0, 2.0, 3.0, 2.0] and m["ratio"] == pytest.approx(2.0, rel=1e-12)
    assert m["slot_us"] == pytest.approx(4e-3 / m["slots"] * 1e6) and m["slot_floor_us"] == pytest.approx(2e-3 / m["slots"] * 1e6)


def test_a_slot_is_judged_only_where_the_gains_are_not_most_of_the_event_loop():
    assert slot_floor.measurable({"gain_kernels_s": 0.1, "event_loop_s": 1.0})
    assert slot_floor.measurable({"gain_kernels_s": 0.5, "event_loop_s": 1.0})
    assert not slot_floor.measurable({"gain_kernels_s": 0.9, "event_loop_s": 1.0})


def test_the_recording_keeps_the_ue_methods_keywords():
    import simpy

    from nfsim.algorithms.tracking import FixedFocus
    from nfsim.sim.ue import UE

    # UE.gains passes _fill a keyword (chunk=): the tagged methods must pass it through
    ue = UE(simpy.Environment(), 0, nfsim.DMA(), np.full(20, 10.0), np.full(20, 1.2), outage_gain=0.5,
            request_delay_ttis=1)
    ue.serve(0, FixedFocus(10.0, 1.2))
    recorder = slot_floor.Recorder()
    with recorder:
        recorder.active = True
        got = ue.gains(0, 20)
    assert got.shape == (20,) and {c[0] for c in recorder.calls} == {"gain"}
    # an NR run: its beam-failure indications read one-TTI gains through UE.gain_at
    recorder, clock, runs = _recorded(nfsim.LinkConfig(scheme="nr", r0=5.0, duration=0.05), [0])
    assert runs[0].slot_columns["trigger"].size > 1 and clock.seconds > 0
    assert any(c[0] == "gain" for c in recorder.calls)
    # the beam's per-TTI gains are all tagged as gains, wherever the UE reads them (UE.gain_at's one-TTI reads too)
    assert all(c[0] == "gain" for c in recorder.calls if c[1].py_func.__name__ in ("gains_kernel", "watch_kernel"))


def test_a_kernel_compiled_while_recording_compiles_and_works_after():
    # a fresh numba cache compiles the kernels inside the recording: their callees must stay typable
    # (module globals replaced by Python wrappers made numba fail then, and afterwards)
    import numba

    from nfsim.physics import phasor

    @numba.njit
    def fresh(c):  # a new kernel: compiled at its first call, which is recorded
        return phasor.cis2pi(c)[0] + phasor.cis2pi(-c)[1]

    phasor.fresh_kernel_for_test = fresh  # a module attribute of nfsim, as the recording finds kernels
    try:
        recorder = slot_floor.Recorder()
        with recorder:
            recorder.active = True
            got = phasor.fresh_kernel_for_test(0.125)
        assert [c[1].py_func.__name__ for c in recorder.calls] == ["fresh"] and got == fresh(0.125)
        assert type(phasor.cis2pi).__name__ == type(fresh).__name__ == "CPUDispatcher"

        @numba.njit
        def after(c):  # compiled after the recording: its callee is a dispatcher again
            return phasor.cis2pi(c)[1]

        assert abs(after(0.25) - 1.0) < 1e-12
    finally:
        del phasor.fresh_kernel_for_test
