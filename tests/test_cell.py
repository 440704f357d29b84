"""The seams for many users: a cell of several UEs on one base station (nfsim.sim.engine._run_cell).

A one-UE run is a cell of one (its numbers: tests/test_fingerprints.py). With several UEs the
front end serialises the bursts: it never holds two at once, a waiting burst is granted when the
front end frees, and no UE starves.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nfsim
from nfsim.sim import engine
from nfsim.sim.streams import ue_streams


def _cell(seed, n_ues, **fields):
    base = nfsim.LinkConfig(**{"tti": 5e-5, "duration": 0.05, "r0": 8.0, "speed": 25.0, "outage_gain": 0.7,
                               "request_delay": 5e-5, **fields})
    members, n_tti = [], None
    for u in range(n_ues):
        cfg = base.replace(r0=base.r0 + 2.0 * u)
        streams = ue_streams(seed, u)
        track = engine.make_trajectory(cfg, streams["trajectory"])
        n = int(np.floor(min(cfg.duration, track.duration) / cfg.tti + 1e-9)) + 1
        n_tti = n if n_tti is None else min(n_tti, n)
        members.append((cfg, track, streams))
    return engine._run_cell(members, n_tti), n_tti


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10**6), n_ues=st.integers(2, 4), scheme=st.sampled_from(["adaptive", "every_tti"]))
def test_the_front_end_never_holds_two_bursts_and_no_ue_starves(seed, n_ues, scheme):
    (env, bs, served), n_tti = _cell(seed, n_ues, scheme=scheme)
    bursts = sorted(bs.front_end.bursts, key=lambda b: b.start)
    for a, b in zip(bursts, bursts[1:]):
        assert b.start >= a.start + a.ttis, (a, b)  # one burst at a time, whole TTIs
    assert bs.front_end.holder is None or bs.front_end.holder is bs.trackers[[t.ue for t in bs.trackers].index(
        bs.front_end.holder.ue)]
    longest = max((b.ttis for b in bursts), default=1)
    for ue, tracker, _ in served:
        cols, _ = tracker.slot_log.columns()
        wait = cols["tti"][2:] - cols["due_tti"][2:]
        # fifo: a due burst waits at most for one burst of each other UE (each has one pending at most)
        assert ((0 <= wait) & (wait <= (n_ues - 1) * longest)).all(), wait
    # a burst still waiting at the end came due within the last bursts' time
    for _, since, _, _ in bs.front_end.queue:
        assert since >= n_tti - n_ues * longest


def test_a_burst_due_while_another_holds_the_front_end_waits_for_it():
    import simpy

    from nfsim.sim.base_station import FrontEnd

    class T:
        def __init__(self, i):
            self.ue = type("U", (), {"index": i})()

    env = simpy.Environment()
    fe, a, b, log = FrontEnd(env), T(0), T(1), []

    def ue_a():
        assert fe.request(a, env.now) is None  # free: taken at once
        yield from fe.hold(a, 0, 5, 1e-4)  # a burst in TTIs 0-4
        fe.release(a, 5)

    def ue_b():
        yield env.timeout(4)  # due in TTI 4, after A's release but before the front end frees
        yield fe.request(b, env.now)
        log.append(env.now)

    env.process(ue_a())
    env.process(ue_b())
    env.run(until=50)
    assert log == [5] and not fe.queue and fe.holder is b
    with pytest.raises(RuntimeError, match="does not hold it"):
        fe.release(a, 10)
