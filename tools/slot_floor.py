#!/usr/bin/env python3
"""The cost of an estimation slot inside ``nfsim.simulate`` against its compiled floor (issue 15).

For one scheme and configuration, over a few seeds:

- ``slot_us``: the wall time of the run's event loop (``env.run``: the tracker, the UE's watcher,
  the front end, every slot's Python and compiled work) minus the compiled per-TTI gain kernels the
  UE calls (its beam's gains between slots, timed alone on the same inputs), per estimation slot.
  Everything a slot costs beyond its arithmetic is in it: SimPy events, the policy, the log, the
  watcher's reaction to the new beam. Per-run setup and the result tables are outside ``env.run``.
- ``slot_floor_us``: every compiled (numba) call the slots make (grid, burst channel, projections,
  scan, estimate, the policy's closed forms and filters), recorded with copies of their arguments
  during one run and replayed alone, the best of a few repeats of each call, per slot.

The recording wraps every numba dispatcher that is a module attribute of ``nfsim`` (the entry
points Python calls; compiled callees run inside them) and tags the calls made under
``UE._evaluate`` as per-TTI gains. Timed runs are separate, unwrapped runs of the same seeds.

    python tools/slot_floor.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import nfsim  # noqa: E402

# (label, LinkConfig fields): the schemes whose slots the issue names, at r0 = 5 and 45 m
CASES = [
    ("adaptive_r0_5m", dict(scheme="adaptive", r0=5.0)),
    ("adaptive_r0_45m", dict(scheme="adaptive", r0=45.0)),
    ("fixed_r0_5m", dict(scheme="fixed", r0=5.0)),
    ("fixed_r0_45m", dict(scheme="fixed", r0=45.0)),
    ("every_tti_r0_45m", dict(scheme="every_tti", r0=45.0)),
    ("predictive_r0_5m", dict(scheme="predictive", r0=5.0)),
    ("predictive_r0_45m", dict(scheme="predictive", r0=45.0)),
    ("nr_r0_5m", dict(scheme="nr", r0=5.0)),
    ("nr_near_r0_45m", dict(scheme="nr_near", r0=45.0)),
]
# the fixed benchmark with the parameters the chapter's r0 study derives over all its slots
# (docs/results/paper_r0_fixed_parameters.csv), so a run is one simulation and not two
FIXED = dict(t_fix=0.01481132927, dr_fix=0.03765684752, dphi_fix=0.01169617869)


def _copy(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple):
        return tuple(_copy(v) for v in value)
    return value


class Recorder:
    """Wraps nfsim's numba entry points; records (tag, dispatcher, copied args) while ``active``."""

    def __init__(self) -> None:
        self.calls: list = []
        self.active = False
        self.gain_depth = 0
        self._patched: list = []

    def __enter__(self):
        from numba.core.registry import CPUDispatcher

        from nfsim.sim import ue as ue_module

        wrappers: dict = {}
        for name, module in list(sys.modules.items()):
            if not name.startswith("nfsim") or module is None:
                continue
            for attr, obj in list(vars(module).items()):
                if isinstance(obj, CPUDispatcher):
                    wrapper = wrappers.get(id(obj))
                    if wrapper is None:
                        wrapper = wrappers[id(obj)] = self._wrap(obj)
                    self._patched.append((module, attr, obj))
                    setattr(module, attr, wrapper)
        evaluate = ue_module.UE._evaluate

        def tagged(ue, *args):
            self.gain_depth += 1
            try:
                return evaluate(ue, *args)
            finally:
                self.gain_depth -= 1

        self._patched.append((ue_module.UE, "_evaluate", evaluate))
        ue_module.UE._evaluate = tagged
        return self

    def __exit__(self, *exc) -> None:
        for owner, attr, obj in reversed(self._patched):
            setattr(owner, attr, obj)
        self._patched.clear()

    def _wrap(self, dispatcher):
        def call(*args):
            if self.active:
                self.calls.append(("gain" if self.gain_depth else "slot", dispatcher, _copy(args)))
            return dispatcher(*args)

        return call


class EventLoopClock:
    """Times ``CountingEnvironment.run`` (the event loop of every run) while installed."""

    def __init__(self, recorder: Recorder | None = None) -> None:
        self.seconds = 0.0
        self.recorder = recorder

    def __enter__(self):
        from nfsim.sim import engine

        self._run = run = engine.CountingEnvironment.run
        clock = self

        def timed(env, *args, **kwargs):
            if clock.recorder is not None:
                clock.recorder.active = True
            t0 = time.perf_counter()
            try:
                return run(env, *args, **kwargs)
            finally:
                clock.seconds += time.perf_counter() - t0
                if clock.recorder is not None:
                    clock.recorder.active = False

        engine.CountingEnvironment.run = timed
        return self

    def __exit__(self, *exc) -> None:
        from nfsim.sim import engine

        engine.CountingEnvironment.run = self._run


def replay_seconds(calls, repeats: int = 3) -> dict:
    """Sum, per tag, of each recorded call's best time over ``repeats`` replays (on fresh argument copies)."""
    out = {"slot": 0.0, "gain": 0.0}
    for tag, dispatcher, args in calls:
        times = []
        for _ in range(repeats):
            a = _copy(args)
            t0 = time.perf_counter()
            dispatcher(*a)
            times.append(time.perf_counter() - t0)
        out[tag] += min(times)
    return out


def measure(config: nfsim.LinkConfig, seeds, repeats: int = 3) -> dict:
    """slot_us and slot_floor_us of ``config`` over ``seeds`` (module docstring)."""
    for s in seeds:  # compiled code loaded, caches warm
        nfsim.simulate(config, seed=s, keep_grids=False)
    recorder = Recorder()
    with recorder, EventLoopClock(recorder):
        runs = [nfsim.simulate(config, seed=s, keep_grids=False) for s in seeds]
    slots = sum(int(np.sum(r.slot_columns["trigger"] != "initial")) for r in runs)
    replay = replay_seconds(recorder.calls)
    best = np.inf
    for _ in range(repeats):
        with EventLoopClock() as clock:
            for s in seeds:
                nfsim.simulate(config, seed=s, keep_grids=False)
        best = min(best, clock.seconds)
    calls = sum(1 for c in recorder.calls if c[0] == "slot")
    return {"slots": slots, "slot_us": (best - replay["gain"]) / slots * 1e6,
            "slot_floor_us": replay["slot"] / slots * 1e6, "compiled_calls_per_slot": calls / slots,
            "event_loop_s": best, "gain_kernels_s": replay["gain"]}


def bench(quick: bool = False) -> dict:
    seeds = range(1 if quick else 4)
    out = {}
    for label, fields in CASES:
        if fields["scheme"] not in nfsim.scheme_names():
            continue
        extra = FIXED if fields["scheme"] == "fixed" else {}
        config = nfsim.LinkConfig(**fields, **extra, duration=0.25 if quick else 1.0)
        m = measure(config, seeds, repeats=1 if quick else 3)
        m["ratio"] = m["slot_us"] / m["slot_floor_us"]
        out[label] = m
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    for label, m in bench(args.quick).items():
        print(f"{label:<20} slots {m['slots']:5d}  slot {m['slot_us']:7.1f} us  floor {m['slot_floor_us']:7.1f} us  "
              f"ratio {m['ratio']:5.2f}  compiled calls/slot {m['compiled_calls_per_slot']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
