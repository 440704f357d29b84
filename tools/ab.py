#!/usr/bin/env python3
"""Paired A/B timing of two versions of nfsim on one case: is a change faster, on a host whose speed drifts?

This machine's speed moves by 10-25 % within minutes (docs/performance.md), more than most single
steps change a slot. So the two versions are timed alternately, in two long-lived processes (one
per version, each with its numba cache warm), in pairs (A B, then B A, ...): each pair's ratio
B/A is taken within seconds, and the median of the ratios is the result, with the spread of the
middle half. Each measurement is the event loop of ``simulate`` (``env.run``, as
``tools/slot_floor.py`` times it) per estimation slot, over the case's seeds. Both versions must
give the same runs: the per-TTI gains and the slot table are hashed and compared bit for bit.

    python tools/ab.py --before HEAD~1 [--after WORKTREE] --case adaptive_r0_5m [--case ...] [--pairs 15]

``--before`` / ``--after``: a git revision (exported with ``git archive``) or a folder holding
``nfsim/``; ``--after`` defaults to this checkout. Cases: tools/slot_floor.py's CASES, or ``SCHEME:R0`` (e.g.
``predictive:25``; 1 s Bezier tracks, the scheme's defaults).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the worker: one version of nfsim, commands on stdin ("case seeds" as JSON), one JSON line per answer
WORKER = r'''
import hashlib, json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1] + "/tools")
import nfsim, slot_floor
from nfsim.sim import engine
cases = dict(slot_floor.CASES)


def case(label):
    """A CASES label, or SCHEME:R0 (e.g. predictive:25)."""
    if label in cases:
        return dict(cases[label])
    scheme, r0 = label.split(":")
    return dict(scheme=scheme, r0=float(r0))


clock = {"s": 0.0}
run = engine.CountingEnvironment.run
def timed(env, *a, **k):
    t0 = time.perf_counter()
    try:
        return run(env, *a, **k)
    finally:
        clock["s"] += time.perf_counter() - t0
engine.CountingEnvironment.run = timed
for line in sys.stdin:
    label, seeds, duration = json.loads(line)
    fields = case(label)
    extra = slot_floor.FIXED if fields["scheme"] == "fixed" else {}
    config = nfsim.LinkConfig(**fields, **extra, duration=duration)
    clock["s"] = 0.0
    runs = [nfsim.simulate(config, seed=s, keep_grids=False) for s in seeds]
    h = hashlib.sha256()
    slots = 0
    for r in runs:
        h.update(np.ascontiguousarray(r.tti_columns["gain"]).tobytes())
        for name in ("r_hat_m", "phi_hat_rad", "tti"):
            h.update(np.ascontiguousarray(r.slot_columns[name]).tobytes())
        slots += int(np.sum(r.slot_columns["trigger"] != "initial"))
    print(json.dumps({"seconds": clock["s"], "slots": slots, "hash": h.hexdigest()}), flush=True)
'''


def _export(rev: str, into: Path) -> Path:
    """A folder holding the version: ``rev`` itself if it is one, else ``git archive rev`` unpacked."""
    if Path(rev, "nfsim").is_dir():
        return Path(rev).resolve()
    into.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def nfsim_schemes() -> list[str]:
    sys.path.insert(0, str(ROOT))
    from nfsim.algorithms.tracking.registry import scheme_names

    return list(scheme_names())


def _positive(text: str) -> bool:
    try:
        return float(text) > 0
    except ValueError:
        return False


class Worker:
    def __init__(self, root: Path, script: Path) -> None:
        self.root = root
        self.proc = subprocess.Popen([sys.executable, "-u", str(script), str(root)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, cwd=str(root),
                                     env={**os.environ, "PYTHONPATH": str(root)})

    def measure(self, label: str, seeds: list[int], duration: float) -> dict:
        self.proc.stdin.write(json.dumps([label, seeds, duration]) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker of {self.root} stopped (run it by hand to see why)")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def compare(before: Worker, after: Worker, label: str, *, pairs: int, seeds: list[int], duration: float) -> dict:
    """Paired ratios after/before of the event loop per slot (module docstring)."""
    import numpy as np

    first = [w.measure(label, seeds, duration) for w in (before, after)]  # warm-up: compiled code, caches
    if first[0]["hash"] != first[1]["hash"]:
        raise SystemExit(f"{label}: the two versions' runs differ (gains or slot table): not the same numbers")
    ratios, a_us, b_us = [], [], []
    for i in range(pairs):
        order = (before, after) if i % 2 == 0 else (after, before)
        got = {id(w): w.measure(label, seeds, duration) for w in order}
        a, b = got[id(before)], got[id(after)]
        a_us.append(a["seconds"] / a["slots"] * 1e6)
        b_us.append(b["seconds"] / b["slots"] * 1e6)
        ratios.append(b_us[-1] / a_us[-1])
    q1, med, q3 = (float(v) for v in np.percentile(ratios, [25, 50, 75]))
    return {"case": label, "pairs": pairs, "slots": first[0]["slots"], "ratio_median": med, "ratio_q1": q1,
            "ratio_q3": q3, "before_us_min": min(a_us), "after_us_min": min(b_us),
            "before_us_median": float(np.median(a_us)), "after_us_median": float(np.median(b_us))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", required=True, help="git revision or folder")
    p.add_argument("--after", default=str(ROOT), help="git revision or folder (default: this checkout)")
    p.add_argument("--case", action="append", required=True, help="a tools/slot_floor.py case label or SCHEME:R0")
    p.add_argument("--pairs", type=int, default=15)
    p.add_argument("--seeds", type=int, default=2, help="seeds per measurement (0, 1, ...)")
    p.add_argument("--duration", type=float, default=1.0, help="seconds of each track")
    p.add_argument("--json", help="write the results here")
    args = p.parse_args(argv)
    sys.path.insert(0, str(ROOT / "tools"))
    import slot_floor

    known = dict(slot_floor.CASES)
    schemes = nfsim_schemes()
    for label in args.case:
        scheme, _, r0 = label.partition(":")
        if label not in known and not (scheme in schemes and _positive(r0)):
            p.error(f"--case must be one of {', '.join(known)} or SCHEME:R0 with a scheme of {', '.join(schemes)} "
                    f"and R0 > 0 in metres (got {label!r})")
    if args.pairs < 2 or args.seeds < 1 or not 0 < args.duration <= 10:
        p.error(f"--pairs must be >= 2, --seeds >= 1 and --duration in (0, 10] s (got {args.pairs}, {args.seeds}, "
                f"{args.duration})")
    results = []
    with tempfile.TemporaryDirectory(prefix="nfsim-ab-") as tmp:
        script = Path(tmp, "worker.py")
        script.write_text(WORKER)
        roots = [_export(rev, Path(tmp, name)) for rev, name in ((args.before, "before"), (args.after, "after"))]
        workers = [Worker(r, script) for r in roots]
        try:
            for label in args.case:
                r = compare(*workers, label, pairs=args.pairs, seeds=list(range(args.seeds)), duration=args.duration)
                results.append(r)
                print(f"{label:22s} after/before {r['ratio_median']:.3f} (middle half {r['ratio_q1']:.3f}-"
                      f"{r['ratio_q3']:.3f}, {r['pairs']} pairs); us per slot, median {r['before_us_median']:.0f}"
                      f" -> {r['after_us_median']:.0f}, best {r['before_us_min']:.0f} -> {r['after_us_min']:.0f};"
                      f" runs identical", flush=True)
        finally:
            for w in workers:
                w.close()
    if args.json:
        Path(args.json).write_text(json.dumps({"before": args.before, "after": args.after, "results": results},
                                              indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
