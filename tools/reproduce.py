#!/usr/bin/env python3
"""Reproduce the chapter at its scale: the kappa study, the r0 study (1000 trajectories per point)
and the table of sampling points, then their figures. Reports the wall time of each step and the
peak memory of the whole process tree (sampled every 0.2 s), its CPU seconds (user + system of every
process it started) and the machine's steal time (a shared host's vCPUs taken by others), and writes them
to OUT/reproduce.json.

    python tools/reproduce.py --out out/chapter [--trajectories 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]


def tree_rss(proc: psutil.Process) -> int:
    total = 0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total


def cpu_stat() -> tuple[float, float]:
    """(steal, total) jiffies of the machine from /proc/stat (zeros where there is none)."""
    try:
        fields = [float(v) for v in open("/proc/stat").readline().split()[1:]]
    except OSError:
        return 0.0, 0.0
    return (fields[7] if len(fields) > 7 else 0.0), sum(fields[:8])


def children_cpu() -> float:
    """User + system CPU seconds of every finished (waited-for) descendant."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(cmd, log) -> tuple[float, int, int]:
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        # this checkout's nfsim, installed or not (the scenario scripts run as files, not with -m)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
        ps = psutil.Process(proc.pid)
        peak = [0]

        def sample():
            while proc.poll() is None:
                try:
                    peak[0] = max(peak[0], tree_rss(ps))
                except psutil.Error:
                    pass
                time.sleep(0.2)

        t = threading.Thread(target=sample, daemon=True)
        t.start()
        rc = proc.wait()
        t.join()
    return time.perf_counter() - t0, peak[0], rc


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/chapter")
    p.add_argument("--trajectories", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    nfsim = [sys.executable, "-m", "nfsim.cli"]
    steps = [
        ("paper_kappa", [*nfsim, "run", "scenarios/paper_kappa.toml", "--out", str(out / "kappa"),
                         "--trajectories", str(args.trajectories), "--workers", str(args.workers)]),
        ("paper_r0", [*nfsim, "run", "scenarios/paper_r0.toml", "--out", str(out / "r0"),
                      "--trajectories", str(args.trajectories), "--workers", str(args.workers)]),
        ("table_sampling_points", [sys.executable, "scenarios/table_sampling_points.py", "--out", str(out / "table")]),
        ("figures_kappa", [*nfsim, "figures", str(out / "kappa")]),
        ("figures_r0", [*nfsim, "figures", str(out / "r0")]),
    ]
    report = {"trajectories": args.trajectories, "workers": args.workers, "steps": {}}
    t_all = time.perf_counter()
    peak_all = 0
    for name, cmd in steps:
        cpu0, (steal0, total0) = children_cpu(), cpu_stat()
        wall, peak, rc = run(cmd, out / f"{name}.log")
        cpu, (steal1, total1) = children_cpu() - cpu0, cpu_stat()
        # on a shared host the VM's vCPUs may be "stolen": the CPU seconds of the step's processes
        # compare runs made under different steal better than the wall time
        steal = (steal1 - steal0) / (total1 - total0) if total1 > total0 else 0.0
        peak_all = max(peak_all, peak)
        report["steps"][name] = {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "steal": round(steal, 3),
                                 "peak_rss_mb": round(peak / 2**20, 1), "rc": rc}
        print(f"{name:<24} {wall:8.1f} s  cpu {cpu:8.1f} s  steal {100 * steal:4.1f} %  peak {peak / 2**20:8.1f} MB  "
              f"rc={rc}", flush=True)
        if rc != 0:
            print(f"  failed: see {out / (name + '.log')}", flush=True)
            break
    report["total_wall_s"] = round(time.perf_counter() - t_all, 1)
    report["peak_rss_mb"] = round(peak_all / 2**20, 1)
    print(f"{'total':<24} {report['total_wall_s']:8.1f} s  peak {report['peak_rss_mb']:8.1f} MB")
    (out / "reproduce.json").write_text(json.dumps(report, indent=2) + "\n")
    return 0 if all(s["rc"] == 0 for s in report["steps"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
