#!/usr/bin/env python3
"""The cost of an estimation slot inside ``nfsim.simulate`` against its compiled floor.

For one scheme and configuration, over a few seeds:

- ``slot_us``: the wall time of the run's event loop (``env.run``: the tracker, the UE's watcher,
  the front end, every slot's Python and compiled work) minus the compiled per-TTI gain kernels the
  UE calls (its beam's gains between slots, timed alone on the same inputs), per estimation slot.
  Everything a slot costs beyond its arithmetic is in it: SimPy events, the policy, the log, the
  watcher's reaction to the new beam. Per-run setup and the result tables are outside ``env.run``.
- ``slot_floor_us``: every compiled (numba) call the slots make (grid, burst channel, projections,
  scan, estimate, the policy's closed forms and filters), recorded with copies of their arguments
  during one run and replayed alone, the best of a few repeats of each call, per slot.

The recording sees every call Python makes of a numba dispatcher that is a module attribute of
``nfsim`` (the entry points; compiled callees run inside them, unrecorded): while it records, each
dispatcher's class is a recording subclass. It tags the calls made under ``UE._evaluate``,
``UE._fill`` and ``UE.gain_at`` as per-TTI gains. Timed runs are separate, unrecorded runs of the same seeds.

    python tools/slot_floor.py [--quick]
    python tools/slot_floor.py --study scenarios/paper_kappa.toml scenarios/paper_r0.toml [--sample 8]
    python tools/slot_floor.py --breakdown adaptive 5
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


# slot_us is judged only where the replayed per-TTI gains are at most this share of the event loop
GAIN_SHARE_MAX = 0.5
# the UE's methods that compute its per-TTI gains (the general path, the cached look-ahead, NR's one-TTI reads)
GAIN_METHODS = ("_evaluate", "_fill", "gain_at")


def _copy(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple):
        return tuple(_copy(v) for v in value)
    return value


class Recorder:
    """Records nfsim's numba calls from Python as [tag, dispatcher, copied args, result] while ``active``."""

    def __init__(self) -> None:
        self.calls: list = []
        self.active = False
        self.gain_depth = 0
        self._patched: list = []
        self._swapped: list = []

    def __enter__(self):
        from numba.core.registry import CPUDispatcher

        from nfsim.sim import ue as ue_module

        recorder = self

        # Each dispatcher's class is swapped for a recording subclass, rather than each module attribute
        # for a Python wrapper: a kernel compiled while recording (a fresh numba cache, a new signature)
        # resolves its callees (cis2pi, _nb_levels, ...) from its module's globals, and a wrapper there
        # is a Python function numba cannot type; numba failed on it, and kept failing after the restore.
        def __call__(dispatcher, *args, **kwargs):
            if not recorder.active:
                return CPUDispatcher.__call__(dispatcher, *args, **kwargs)
            record = ["gain" if recorder.gain_depth else "slot", dispatcher, _copy(args), None]
            recorder.calls.append(record)
            record[3] = result = CPUDispatcher.__call__(dispatcher, *args, **kwargs)
            return result

        recording = type("RecordingDispatcher", (CPUDispatcher,), {"__slots__": (), "__call__": __call__})
        for name, module in list(sys.modules.items()):
            if not name.startswith("nfsim") or module is None:
                continue
            for obj in list(vars(module).values()):
                if type(obj) is CPUDispatcher:
                    obj.__class__ = recording
                    self._swapped.append(obj)
        for name in GAIN_METHODS:
            method = getattr(ue_module.UE, name)
            self._patched.append((ue_module.UE, name, method))
            setattr(ue_module.UE, name, self._tagged(method))
        return self

    def _tagged(self, method):
        def tagged(ue, *args, **kwargs):
            self.gain_depth += 1
            try:
                return method(ue, *args, **kwargs)
            finally:
                self.gain_depth -= 1

        return tagged

    def __exit__(self, *exc) -> None:
        from numba.core.registry import CPUDispatcher

        for obj in self._swapped:
            obj.__class__ = CPUDispatcher
        self._swapped.clear()
        for owner, attr, obj in reversed(self._patched):
            setattr(owner, attr, obj)
        self._patched.clear()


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
    for tag, dispatcher, args, _ in calls:
        times = []
        for _ in range(repeats):
            a = _copy(args)
            t0 = time.perf_counter()
            dispatcher(*a)
            times.append(time.perf_counter() - t0)
        out[tag] += min(times)
    return out


def measure(config: nfsim.LinkConfig, seeds, repeats: int = 5) -> dict:
    """slot_us and slot_floor_us of ``config`` over ``seeds`` (module docstring), in ``repeats`` rounds.

    This host's speed drifts by 10-25 % within minutes (docs/performance.md), more than the margin
    the ratio is judged on, so each round times the event loop and replays the compiled calls back
    to back, and the ratio is the median of the rounds' own ratios (slot_us and slot_floor_us: the
    medians of the rounds' values).
    """
    for s in seeds:  # compiled code loaded, caches warm
        nfsim.simulate(config, seed=s, keep_grids=False)
    recorder = Recorder()
    with recorder, EventLoopClock(recorder):
        runs = [nfsim.simulate(config, seed=s, keep_grids=False) for s in seeds]
    slots = sum(int(np.sum(r.slot_columns["trigger"] != "initial")) for r in runs)
    loops, gains, floors = [], [], []
    for _ in range(repeats):
        with EventLoopClock() as clock:
            for s in seeds:
                nfsim.simulate(config, seed=s, keep_grids=False)
        replay = replay_seconds(recorder.calls)
        loops.append(clock.seconds)
        gains.append(replay["gain"])
        floors.append(replay["slot"])
    slot_us = [(loop - gain) / slots * 1e6 for loop, gain in zip(loops, gains)]
    floor_us = [f / slots * 1e6 for f in floors]
    calls = sum(1 for c in recorder.calls if c[0] == "slot")
    return {"slots": slots, "slot_us": float(np.median(slot_us)), "slot_floor_us": float(np.median(floor_us)),
            "ratio": float(np.median(np.divide(slot_us, floor_us))),
            "rounds": [round(a / b, 3) for a, b in zip(slot_us, floor_us)],
            "compiled_calls_per_slot": calls / slots, "event_loop_s": float(np.median(loops)),
            "gain_kernels_s": float(np.median(gains))}


def measurable(m: dict) -> bool:
    """Whether a measurement's slot_us can be judged: its replayed gains are at most GAIN_SHARE_MAX of its event loop."""
    return bool(m["gain_kernels_s"] <= GAIN_SHARE_MAX * m["event_loop_s"])


def bench(quick: bool = False) -> dict:
    seeds = range(1 if quick else 4)
    out = {}
    for label, fields in CASES:
        if fields["scheme"] not in nfsim.scheme_names():
            continue
        extra = FIXED if fields["scheme"] == "fixed" else {}
        config = nfsim.LinkConfig(**fields, **extra, duration=0.25 if quick else 1.0)
        m = measure(config, seeds, repeats=1 if quick else 5)
        # slot_us is the event loop minus the replayed gains: where the gains are most of the loop
        # (a few slots over long segments: Algorithm 2 and predictive at 45 m) it is mostly the error
        # of that subtraction (it can come out below the floor), and no target is judged on it
        m["measurable"] = measurable(m)
        out[label] = m
    return out


def study_floor(path: str | Path, sample: int = 8) -> dict:
    """A study's compiled floor, estimated from ``sample`` of its tracks per point and scheme (the study's own seeds).

    Per run: the wall time of ``simulate`` and the sum of every compiled call it makes (slots, per-TTI
    gains, the tables' remaining gains), each replayed alone. A benchmark derived from pooled runs takes
    the parameters published in docs/results/<study>_fixed_parameters.csv. Returns, scaled to the
    study's tracks: worker-seconds of ``simulate`` and of its compiled calls (slot and gain parts).
    """
    import csv

    from nfsim.algorithms.tracking import get_scheme
    from nfsim.study import load_scenario
    from nfsim.study.tasks import trajectory_seed

    scenario = load_scenario(path)
    root = Path(__file__).resolve().parents[1]
    fixed_csv = root / "docs" / "results" / f"{scenario.name}_fixed_parameters.csv"
    derived_rows = list(csv.DictReader(open(fixed_csv))) if fixed_csv.exists() else []
    totals = {"simulate_s": 0.0, "compiled_s": 0.0, "slot_s": 0.0, "gain_s": 0.0}
    per_point = []
    for i, point in enumerate(scenario.points()):
        for scheme in scenario.schemes:
            derived = None
            spec = get_scheme(scheme)
            if spec.derivation is not None:
                row = derived_rows[i]
                derived = {f: float(row[f]) for f in spec.derivation.fields}
            config = scenario.link_config(point, scheme, derived=derived)
            seeds = [trajectory_seed(scenario.seed, point, j) for j in range(sample)]
            nfsim.simulate(config, seed=seeds[0], keep_grids=False)  # warm
            t0 = time.perf_counter()
            for s in seeds:
                nfsim.simulate(config, seed=s, keep_grids=False)
            wall = (time.perf_counter() - t0) / sample
            recorder = Recorder()
            with recorder:
                recorder.active = True
                for s in seeds:
                    nfsim.simulate(config, seed=s, keep_grids=False)
                recorder.active = False
            replay = replay_seconds(recorder.calls)
            slot, gain = replay["slot"] / sample, replay["gain"] / sample
            n = scenario.trajectories
            per_point.append({"point": point, "scheme": scheme, "simulate_s": wall, "slot_s": slot, "gain_s": gain})
            totals["simulate_s"] += n * wall
            totals["slot_s"] += n * slot
            totals["gain_s"] += n * gain
            totals["compiled_s"] += n * (slot + gain)
    return {"totals": totals, "per_point": per_point}


def breakdown(config: nfsim.LinkConfig, seeds) -> dict:
    """Per slot, the wall time inside each step of the slot path (wrapped methods; each includes its callees),
    over ``seeds``: where the event loop's time goes. Wrapping costs ~0.3 us a call."""
    import functools
    import importlib

    from nfsim.sim import base_station, engine, ue

    modules = {name: importlib.import_module(name) for name in (
        "nfsim.algorithms.codebook", "nfsim.algorithms.grid.builders", "nfsim.physics.channel",
        "nfsim.physics.beam_gain", "nfsim.algorithms.tracking.alg2")}
    policy_cls = type(engine.make_policy(config))
    steps = [(engine.CountingEnvironment, "run"), (base_station.Estimator, "__call__"),
             (base_station.Estimator, "_grid"), (base_station.Estimator, "_scatterer"),
             (modules["nfsim.physics.channel"].BurstChannel, "trusted"),
             (modules["nfsim.algorithms.codebook"].SweepPlan, "trusted"),
             (modules["nfsim.algorithms.grid.builders"].GridPlan, "trusted"), (policy_cls, "plan"),
             (policy_cls, "update"), (base_station.Tracker, "log"), (ue.UE, "first_outage"), (ue.UE, "_evaluate"),
             (ue.UE, "_fill"), (ue.UE, "gain_at"), (ue.UE, "serve"), (modules["nfsim.algorithms.codebook"], "_nb_slot"),
             (modules["nfsim.algorithms.grid.builders"], "grid_kernel"), (modules["nfsim.physics.beam_gain"], "gains_kernel")]
    acc: dict = {}
    restore = []

    def wrap(owner, name):
        f = getattr(owner, name)
        label = f"{getattr(owner, '__name__', owner)}.{name}".replace("nfsim.", "")

        @functools.wraps(f)
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[label] = acc.get(label, 0.0) + time.perf_counter() - t0

        restore.append((owner, name, f))
        setattr(owner, name, timed)

    for s in seeds:
        nfsim.simulate(config, seed=s, keep_grids=False)
    for owner, name in steps:
        if hasattr(owner, name):
            wrap(owner, name)
    try:
        runs = [nfsim.simulate(config, seed=s, keep_grids=False) for s in seeds]
    finally:
        for owner, name, f in reversed(restore):
            setattr(owner, name, f)
    slots = sum(int(np.sum(r.slot_columns["trigger"] != "initial")) for r in runs)
    return {k: v / slots * 1e6 for k, v in sorted(acc.items(), key=lambda kv: -kv[1])}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--study", nargs="*", help="estimate these scenarios' compiled floor instead (study_floor)")
    p.add_argument("--sample", type=int, default=8, help="tracks per point and scheme for --study")
    p.add_argument("--breakdown", nargs=2, metavar=("SCHEME", "R0"), help="where a slot's time goes instead")
    args = p.parse_args(argv)
    if args.breakdown:
        scheme, r0 = args.breakdown[0], float(args.breakdown[1])
        config = nfsim.LinkConfig(scheme=scheme, r0=r0, duration=1.0, **(FIXED if scheme == "fixed" else {}))
        for label, us in breakdown(config, range(4)).items():
            print(f"{label:<40} {us:8.1f} us per slot")
        return 0
    if args.study:
        for path in args.study:
            out = study_floor(path, args.sample)
            for row in out["per_point"]:
                print(f"{Path(path).stem} {row['scheme']:<9} {row['point']}  simulate {row['simulate_s'] * 1e3:7.1f} ms  "
                      f"compiled: slots {row['slot_s'] * 1e3:6.1f} ms, gains {row['gain_s'] * 1e3:6.1f} ms")
            t = out["totals"]
            print(f"{Path(path).stem}: {t['simulate_s']:.0f} worker-s of simulate, {t['compiled_s']:.0f} of compiled calls "
                  f"({t['slot_s']:.0f} slots, {t['gain_s']:.0f} gains)")
        return 0
    for label, m in bench(args.quick).items():
        print(f"{label:<20} slots {m['slots']:5d}  slot {m['slot_us']:7.1f} us  floor {m['slot_floor_us']:7.1f} us  "
              f"ratio {m['ratio']:5.2f}  compiled calls/slot {m['compiled_calls_per_slot']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
