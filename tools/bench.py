#!/usr/bin/env python3
"""nfsim benchmark: the per-TTI gain kernels (fixed and moving focus) against a naive reference and
the machine's floor, the cost of an estimation slot in simulate against its compiled floor (every scheme,
r0 = 5 and 45 m; tools/slot_floor.py), of a simulated second (and the trajectory-aware
scheme's against Algorithm 2's at 5, 25 and 45 m), and a study's
throughput with 1 and 2 Dask workers beside the machine's own 1 -> 2 process scaling of the same
compiled loop, measured in the same run. Prints a table and writes JSON (``--json out.json``).
Plain timing, best of a few repeats; a comparison of two workloads (a scheme against Algorithm 2, a cell
against its users alone, 2 workers against 1) runs in rounds of alternating order and takes the median of
the rounds' ratios. Run it on an otherwise idle machine.

    python tools/bench.py --json out.json [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import nfsim  # noqa: E402

# a built-in scheme's slot within 2x of its compiled floor: the bar for a Python scheme seam
TARGETS = {"slot_vs_floor": 2.0, "cell_vs_alone": 1.3, "kernel_vs_naive": 25.0, "kernel_vs_floor": 3.0, "moving_vs_fixed": 2.0, "study_vs_machine": 0.9,
           "predictive_vs_adaptive": 1.0, "nr_vs_every_tti": 1.0, "multi_bs_vs_one_bs": 1.5,
           "ldma_vs_fdma": 3.0}


def _cpu_model() -> str:
    """The CPU's model name and its widest vector extension (bench numbers are comparable only on one CPU)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or "unknown"
    name = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")), "unknown")
    flags = next((line.split(":", 1)[1].split() for line in info.splitlines() if line.startswith("flags")), [])
    widest = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE2"
    return f"{name} ({widest})"


def best(fn, repeats=5):
    fn()  # warm-up (allocations, caches, lazy imports)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def workload(dma, n_tti=4000):
    """A 4000-TTI track near r0 = 5 m (10 m/s, 0.5 ms TTIs) and a fixed beam near its start."""
    t = np.arange(n_tti) * 0.5e-3
    r0 = 5.0
    r_start = float(dma.r_from_r0(r0))
    x = r_start * np.cos(1.2) + 10.0 * t * np.cos(0.3)
    y = r_start * np.sin(1.2) + 10.0 * t * np.sin(0.3)
    return np.hypot(x, y), np.arctan2(y, x), (r_start, 1.2)


def naive_gains(dma, r, phi, focus):
    """The straightforward reference: one complex128 evaluation per TTI, Python loop over TTIs."""
    pos = dma.element_positions
    k = dma.wavenumber
    ue_hat = np.array([focus[0] * np.cos(focus[1]), focus[0] * np.sin(focus[1]), 0.0])
    a_hat = np.exp(-1j * k * np.linalg.norm(pos - ue_hat, axis=1))
    out = np.empty(r.size)
    for t in range(r.size):
        ue = np.array([r[t] * np.cos(phi[t]), r[t] * np.sin(phi[t]), 0.0])
        a = np.exp(-1j * k * np.sqrt(np.sum((pos - ue) ** 2, axis=1)))
        out[t] = abs(np.vdot(a, a_hat)) ** 2 / dma.n_total**2
    return out


def fused_floor(n_elements, n_tti):
    """The machine's limit for the unavoidable arithmetic, fused and vectorised: one float64 sqrt
    and one sin/cos pair (the same vectorisable polynomials the kernel uses) per element and TTI,
    streaming over precomputed inputs, accumulated so nothing is optimised away."""
    import numba

    try:
        from nfsim.physics.phasor import cis2pi as _cis2pi
    except ImportError:  # older nfsim without the moving-focus plan (to run this bench on it, back to back)
        from nfsim.physics.kernel import _cis2pi

    @numba.njit(fastmath=True)
    def floor_loop(d2, reps, out):
        n = d2.shape[0]
        for p in range(reps):
            sr = 0.0
            si = 0.0
            for i in range(n):
                c, s = _cis2pi(np.sqrt(d2[i] + 1e-12 * p) - 1.25)  # argument in [-1/2, 1/2], like a reduced phase
                sr += c
                si += s
            out[p] = sr + si

    d2 = np.random.default_rng(0).uniform(1.0, 2.5, n_elements)
    out = np.empty(n_tti)
    return best(lambda: floor_loop(d2, n_tti, out), 7) / (n_tti * n_elements) * 1e9


def floor_cost(n_elements, n_tti, block=32):
    """One float64 sqrt and one float32 sin/cos pair per element and TTI, cache-resident blocks.

    Also returns the same with float64 sin/cos (numpy's float64 trig is scalar here).
    """
    rng = np.random.default_rng(0)
    d2 = rng.uniform(1e6, 1e8, (block, n_elements))
    buf = np.empty_like(d2)
    ang = rng.uniform(-np.pi, np.pi, (block, n_elements)).astype(np.float32)
    out32 = np.empty_like(ang)
    ang64 = ang.astype(np.float64)
    reps = max(1, n_tti // block)

    def f32():
        for _ in range(reps):
            np.sqrt(d2, out=buf)
            np.sin(ang, out=out32)
            np.cos(ang, out=out32)

    def f64():
        for _ in range(reps):
            np.sqrt(d2, out=buf)
            np.sin(ang64, out=buf)
            np.cos(ang64, out=buf)

    per = reps * block * n_elements
    return best(f32) / per * 1e9, best(f64, 3) / per * 1e9


def bench_kernel(results, quick):
    dma = nfsim.DMA()
    r, phi, focus = workload(dma)
    n = dma.n_total
    n_naive = 400 if quick else 4000
    t_naive = best(lambda: naive_gains(dma, r[:n_naive], phi[:n_naive], focus), 2 if quick else 3)
    ref = naive_gains(dma, r, phi, focus)
    beam = nfsim.BeamGain(dma, *focus)
    t_kernel = best(lambda: beam(r, phi), 7)
    diff = float(np.max(np.abs(beam(r, phi) - ref)))
    floor32, floor64 = floor_cost(n, r.size)
    fused = fused_floor(n, r.size)
    beam_np = nfsim.BeamGain(dma, *focus, backend="numpy")
    t_np = best(lambda: beam_np(r, phi), 5)
    results.update(
        naive_ns_per_element_tti=t_naive / (n_naive * n) * 1e9,
        kernel_ns_per_element_tti=t_kernel / (r.size * n) * 1e9,
        kernel_backend=beam.backend,
        kernel_max_abs_diff=diff,
        kernel_numpy_ns_per_element_tti=t_np / (r.size * n) * 1e9,
        kernel_numpy_max_abs_diff=float(np.max(np.abs(beam_np(r, phi) - ref))),
        floor_ns_per_element_tti=fused,
        floor_numpy_f32_trig_ns_per_element_tti=floor32,
        floor_numpy_f64_trig_ns_per_element_tti=floor64,
    )
    results["kernel_speedup_vs_naive"] = results["naive_ns_per_element_tti"] / results["kernel_ns_per_element_tti"]
    results["kernel_over_floor"] = results["kernel_ns_per_element_tti"] / fused
    if not hasattr(nfsim, "MovingBeamGain"):  # an nfsim without the moving-focus plan
        return
    # the moving focus: every TTI its own focus, 2 cm behind the UE along the track
    moving = nfsim.MovingBeamGain(dma)
    r_hat, phi_hat = r - 0.02, phi.copy()
    t_moving = best(lambda: moving.gains(r, phi, r_hat, phi_hat), 7)
    results["moving_kernel_ns_per_element_tti"] = t_moving / (r.size * n) * 1e9
    results["moving_kernel_max_abs_diff"] = float(np.max(np.abs(moving.gains(r, phi, r_hat, phi_hat)
                                                                - nfsim.relative_gain(dma, r, phi, r_hat, phi_hat))))
    results["moving_over_fixed"] = results["moving_kernel_ns_per_element_tti"] / results["kernel_ns_per_element_tti"]


def bench_slot(results, quick):
    """An estimation slot inside ``simulate`` (``slot_us``) against its compiled calls replayed alone
    (``slot_floor_us``), per scheme at r0 = 5 and 45 m (tools/slot_floor.py has the definitions); and
    ``public_slot_us``, the public one-shot ``polar_grid`` + ``sweep`` of one slot (the path a user's own script takes)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import slot_floor

    measured = slot_floor.bench(quick)
    results["slot_us"] = {k: m["slot_us"] for k, m in measured.items()}
    results["slot_floor_us"] = {k: m["slot_floor_us"] for k, m in measured.items()}
    results["slot_over_floor"] = {k: m["ratio"] for k, m in measured.items()}
    results["slot_detail"] = measured
    bench_public_slot(results, quick)


def bench_public_slot(results, quick):
    from nfsim.algorithms import SweepCodebook, polar_grid, sweep

    dma = nfsim.DMA()
    out = {}
    for r0 in (5.0, 45.0):
        r = float(dma.r_from_r0(r0))
        phi = 1.2
        c = float(nfsim.coherence_distance(dma, r, phi, 0.5)) * 2.5  # c_hat = c_50 (1 + e_c)
        rng = np.random.default_rng(1)
        true = (r + 0.3 * c, phi + 0.2 * c / r)
        h = nfsim.channel(dma, *true, [(r + 0.5 * c, phi)], rng=rng)

        def slot():
            grid = polar_grid(dma, r, phi, c, 0.99)
            return sweep(dma, SweepCodebook(dma, grid), h, pilots=200, rng=rng)

        n = 20 if quick else 200
        t = best(lambda: [slot() for _ in range(n)], 5) / n
        out[f"r0_{int(r0)}m"] = t * 1e6
    results["public_slot_us"] = out


def bench_trajectory(results, quick):
    out = {}
    for scheme in ("adaptive", "every_tti"):
        config = nfsim.LinkConfig(scheme=scheme, r0=25.0, duration=0.25 if quick else 1.0)
        duration = nfsim.simulate(config, seed=3).summary["duration_s"]
        out[scheme] = best(lambda: nfsim.simulate(config, seed=3), 3) / duration
    results["trajectory_s_per_simulated_s"] = out


def bench_predictive(results, quick):
    """Wall time per simulated second of the trajectory-aware scheme against Algorithm 2 (the target at
    25 m: no more than Algorithm 2), whole Bezier tracks of 8 seeds (2 quick) at 5, 25 and 45 m.

    The two schemes run in alternating rounds (A P, then P A, ...; 4 rounds, 2 quick): ``ratio_r0_*`` is the
    median of the rounds' ratios, so a host that speeds up or slows down during the bench (10-25 % within
    minutes here) moves both sides of a ratio alike; the per-scheme figures are the best round."""
    if "predictive" not in nfsim.scheme_names():  # an nfsim without the trajectory-aware scheme
        return
    seeds = range(2 if quick else 8)
    rounds = 2 if quick else 4
    out = {}
    for r0 in (5.0, 25.0, 45.0):
        configs = {scheme: nfsim.LinkConfig(scheme=scheme, r0=r0) for scheme in ("adaptive", "predictive")}
        duration = {scheme: sum(nfsim.simulate(c, seed=s).summary["duration_s"] for s in seeds)  # also the warm-up
                    for scheme, c in configs.items()}
        walls = {scheme: [] for scheme in configs}
        for i in range(rounds):
            for scheme in (("adaptive", "predictive") if i % 2 == 0 else ("predictive", "adaptive")):
                t0 = time.perf_counter()
                for s in seeds:
                    nfsim.simulate(configs[scheme], seed=s)
                walls[scheme].append((time.perf_counter() - t0) / duration[scheme])
        for scheme, w in walls.items():
            out[f"{scheme}_r0_{int(r0)}m"] = min(w)
        out[f"ratio_r0_{int(r0)}m"] = float(np.median(np.divide(walls["predictive"], walls["adaptive"])))
    results["predictive_s_per_simulated_s"] = out


def bench_nr(results, quick):
    """Wall time per simulated second of the 5G NR schemes against every_tti (target: no more), whole Bezier
    tracks of 4 seeds (1 quick) at 5 and 45 m, best of 3."""
    if "nr" not in nfsim.scheme_names():  # an nfsim without the NR schemes
        return
    seeds = range(1 if quick else 4)
    out = {}
    for r0 in (5.0, 45.0):
        for scheme in ("every_tti", "nr", "nr_near"):
            config = nfsim.LinkConfig(scheme=scheme, r0=r0, duration=0.25 if quick else None)
            duration = sum(nfsim.simulate(config, seed=s).summary["duration_s"] for s in seeds)
            out[f"{scheme}_r0_{int(r0)}m"] = best(lambda: [nfsim.simulate(config, seed=s) for s in seeds], 3) / duration
        for scheme in ("nr", "nr_near"):
            out[f"ratio_{scheme}_r0_{int(r0)}m"] = out[f"{scheme}_r0_{int(r0)}m"] / out[f"every_tti_r0_{int(r0)}m"]
    results["nr_s_per_simulated_s"] = out


def bench_cell(results, quick):
    """A cell's cost per UE and simulated second against its users run alone (target: within 1.3x at K = 64),
    and its peak traced memory per UE (flat in K). r0 = 25 m, Algorithm 2, 1 s of motion, the "same" layout
    (so UE u is the same track whatever K), K = 1, 8, 64; "alone" runs each UE of the K = 64 cell by itself
    (nfsim.sim.streams.ue_seed). Per K the best of 3 (1 quick); the K = 64 cell and its users alone also in 4
    rounds of alternating order (1 quick), whose median ratio is ``ratio_k64_vs_alone``: ``cell_k64`` is the best
    of all its 7 timings and ``alone_k64`` of its 4, so their quotient need not be that ratio."""
    import tracemalloc

    if not hasattr(nfsim, "CellConfig"):  # an nfsim without cells
        return
    from nfsim.sim import CellConfig, simulate_cell
    from nfsim.sim.streams import ue_seed

    link = nfsim.LinkConfig(r0=25.0, duration=1.0)
    repeats = 1 if quick else 3
    out = {}
    cells, ue_s = {}, {}  # per K: the cell and its UE-seconds
    for k in (1, 8, 64):
        cell = cells[k] = CellConfig(link, users=k, layout="same", scheduler="edf")
        ue_s[k] = sum(len(r.tti_columns["gain"]) for r in simulate_cell(cell, seed=7).runs) * link.tti
        out[f"cell_k{k}"] = best(lambda: simulate_cell(cell, seed=7), repeats) / ue_s[k]
        tracemalloc.start()
        simulate_cell(cell, seed=7)
        out[f"peak_bytes_per_ue_k{k}"] = tracemalloc.get_traced_memory()[1] / k
        tracemalloc.stop()
    configs = CellConfig(link, users=64, layout="same").configs
    alone_s = sum(nfsim.simulate(cfg, seed=ue_seed(7, u)).summary["duration_s"] for u, cfg in enumerate(configs))

    def cell64():
        simulate_cell(cells[64], seed=7)

    def alone():
        for u, cfg in enumerate(configs):
            nfsim.simulate(cfg, seed=ue_seed(7, u))

    # the target's ratio from rounds of opposite order (cell, alone; alone, cell; ...): the host drifts
    # 10-25 % within minutes, so a cell timed before its users alone can miss or meet the target by that much
    times = {cell64: [], alone: []}
    for i in range(1 if quick else 4):
        for fn in ((cell64, alone) if i % 2 == 0 else (alone, cell64)):
            t0 = time.perf_counter()
            fn()
            times[fn].append(time.perf_counter() - t0)
    out["cell_k64"] = min(out["cell_k64"], min(times[cell64]) / ue_s[64])
    out["alone_k64"] = min(times[alone]) / alone_s
    out["ratio_k64_vs_alone"] = float(np.median([(c / ue_s[64]) / (a / alone_s)
                                                 for c, a in zip(times[cell64], times[alone])]))
    results["cell_s_per_ue_simulated_s"] = out


def bench_ldma(results, quick):
    """An LDMA cell of 8 UEs (focused_zf) against the FDMA cell of the same UEs, per simulated UE-second
    (target: within 3x; ``safeguard_ratio_*``: with the fewer-users safeguard, ``sinr_rule_ratio_*``: with
    estimations timed by the SINR and the rule's cost per evaluation, not judged), and each
    design's cost per recomputation (focused_zf; sum_rate capped at 200 iterations). Algorithm 2 at r0 = 5 and 15 m, 0.5 s, seeds 0-1; rounds of alternating order (1 quick),
    their median ratio judged; the design costs are the best of 5 on 8 users' estimates at 5 m."""
    try:
        from nfsim.sim import CellConfig, simulate_cell
    except ImportError:
        return
    if "access" not in CellConfig.__dataclass_fields__:  # an nfsim without LDMA cells
        return
    out = {}
    seeds = range(2)
    for r0 in (5.0, 15.0):
        link = nfsim.LinkConfig(r0=r0, duration=0.5)
        cells = {access: CellConfig(link, users=8, access=access) for access in ("fdma", "ldma")}
        if "groups" in CellConfig.__dataclass_fields__:  # the fewer-users safeguard (not judged)
            cells["ldma_auto"] = CellConfig(link, users=8, access="ldma", groups="auto")
        if "coherence" in CellConfig.__dataclass_fields__:  # estimations timed by the SINR (not judged)
            cells["ldma_sinr"] = CellConfig(link, users=8, access="ldma", coherence="sinr")
        ue_s = sum(len(r.tti_columns["gain"]) for s in seeds for r in simulate_cell(cells["fdma"], seed=s).runs) * link.tti
        runs = {a: (lambda c=c: [simulate_cell(c, seed=s) for s in seeds]) for a, c in cells.items()}
        for fn in runs.values():
            fn()  # compiled and warm
        times = {a: [] for a in runs}
        for i in range(1 if quick else 3):
            for a in (list(runs) if i % 2 == 0 else list(runs)[::-1]):
                t0 = time.perf_counter()
                runs[a]()
                times[a].append(time.perf_counter() - t0)
        key = f"r0_{r0:g}m"
        out[f"fdma_{key}"] = min(times["fdma"]) / ue_s
        out[f"ldma_{key}"] = min(times["ldma"]) / ue_s
        out[f"ratio_{key}"] = float(np.median([b / a for a, b in zip(times["fdma"], times["ldma"])]))
        if "ldma_auto" in times:
            out[f"safeguard_ratio_{key}"] = float(np.median([b / a for a, b in zip(times["fdma"], times["ldma_auto"])]))
        if "ldma_sinr" in times:
            out[f"sinr_rule_ratio_{key}"] = float(np.median([b / a for a, b in zip(times["fdma"], times["ldma_sinr"])]))
            timed = [simulate_cell(cells["ldma_sinr"], seed=s).summary for s in seeds]
            out[f"sinr_rule_s_per_evaluation_{key}"] = (sum(t["sinr_rule_s"] for t in timed)
                                                        / max(1, sum(t["sinr_rule_evaluations"] for t in timed)))
        designs = sum(simulate_cell(cells["ldma"], seed=s).summary["n_designs"] for s in seeds)
        out[f"designs_per_ue_s_{key}"] = designs / ue_s
    dma = nfsim.DMA()
    rng = np.random.default_rng(0)
    phi = rng.uniform(0.6, 2.5, 8)
    r = np.array(dma.r_from_r0(np.full(8, 5.0) * rng.uniform(0.8, 1.2, 8)), dtype=float)
    power, noise = float(nfsim.dbm_to_watt(5.0)), float(nfsim.dbm_to_watt(-94.0))
    for name, options in (("focused_zf", None), ("sum_rate", {"max_iterations": 200})):
        def design(name=name, options=options):
            # a new estimate moves one focus: the design recomputed with the others' phasors remembered
            r[0] *= 1.0 + 1e-6
            nfsim.design_beamformer(name, dma, r, phi, power=power, noise=noise, options=options)
        design()
        out[f"design_s_{name}"] = best(design, 5)
    results["ldma_vs_fdma"] = out


def bench_multi_bs(results, quick):
    """Several base stations: a UE crossing a corridor of 4 sites 20 m apart (straight, 10 m/s, 8 s), per scheme
    and handover policy, seeds 0-1, against the same UE-seconds on one BS (target: within 1.5x):
    ``ratio_vs_segments`` times the corridor against its segments run alone, each on its serving site's
    local track as a single link (the same motion relative to the serving BS: what the other sites, their
    measurements and the handovers add). ``ratio`` is against the same world track served by one site: the
    UE is then up to ~71 m from it instead of ~14 m, so that run makes fewer estimation slots (the ratio per
    slot is shown beside it). The three are timed in 3 rounds of rotating order (1 quick), each ratio the
    median of its rounds' (the host's speed drifts by 10-25 % within minutes)."""
    try:
        from nfsim.physics import Deployment
        from nfsim.sim import HandoverParams, MultiBSConfig, simulate_multi_bs
        from nfsim.sim.mobility import corridor_track, sampled_trajectory
    except ImportError:  # an nfsim without several base stations
        return
    corridor = Deployment.corridor(4, 20.0)
    track = corridor_track(corridor, speed=10.0)
    rounds, seeds = (1, range(1)) if quick else (3, range(2))
    out = {}
    for scheme in ("adaptive", "predictive"):
        for policy in ("genie", "a3", "sensing"):
            jobs, slots = {}, {}
            for name, dep in (("four", corridor), ("one", Deployment.single())):
                cfg = MultiBSConfig(link=nfsim.LinkConfig(scheme=scheme), deployment=dep,
                                    handover=HandoverParams(policy=policy))
                runs = [simulate_multi_bs(cfg, s, track=track) for s in seeds]
                slots[name] = sum(int(np.sum(seg["slots"]["trigger"] != "initial")) for r in runs for seg in r.segments)
                jobs[name] = (lambda cfg=cfg: [simulate_multi_bs(cfg, s, track=track) for s in seeds])
                if name == "four":  # its segments alone: each on its serving site's local track, a single link
                    pieces = [sampled_trajectory(np.asarray(seg["tti"]["time_s"]) - seg["tti"]["time_s"][0],
                                                 np.asarray(seg["tti"]["x_m"]), np.asarray(seg["tti"]["y_m"]))
                              for r in runs for seg in r.segments if len(seg["tti"]["time_s"]) >= 2]
            link = nfsim.LinkConfig(scheme=scheme)
            jobs["alone"] = lambda pieces=pieces, link=link: [
                nfsim.simulate(link, seed=j, trajectory=piece, keep_grids=False) for j, piece in enumerate(pieces)]
            names = list(jobs)
            times = {name: [] for name in names}
            for i in range(rounds):
                for name in names[i % 3:] + names[:i % 3]:
                    t0 = time.perf_counter()
                    jobs[name]()
                    times[name].append(time.perf_counter() - t0)
            key = f"{scheme}_{policy}"
            ratio = {other: float(np.median([a / b for a, b in zip(times["four"], times[other])]))
                     for other in ("one", "alone")}
            out[f"ratio_vs_segments_{key}"] = ratio["alone"]
            out[f"ratio_{key}"] = ratio["one"]
            out[f"per_slot_ratio_{key}"] = ratio["one"] * max(slots["one"], 1) / max(slots["four"], 1)
            out[f"four_sites_s_{key}"] = min(times["four"])
    results["multi_bs_vs_one_bs"] = out


def _kernel_worker(args):
    """One process's share of the scaling measurement: the gain kernel over the bench track, timed after a barrier."""
    start, repeats = args
    import nfsim as nf

    dma = nf.DMA()
    r, phi, focus = workload(dma)
    beam = nf.BeamGain(dma, *focus)
    beam(r, phi)  # compiled code loaded before the clock starts
    while time.time() < start:
        time.sleep(0.001)
    t0 = time.perf_counter()
    for _ in range(repeats):
        beam(r, phi)
    return time.perf_counter() - t0


def bench_machine_scaling(results, quick):
    """The machine's own 1 -> 2 process throughput ratio of the compiled gain loop (two processes at once).

    Five alternating rounds (one process alone, then two together) and the median of their ratios:
    single rounds on this VM ranged 1.40-1.89.
    """
    import multiprocessing as mp

    repeats = 40 if quick else 120
    ctx = mp.get_context("spawn")
    ones, twos = [], []
    with ctx.Pool(2) as pool:
        pool.map(_kernel_worker, [(0.0, 1), (0.0, 1)])  # both processes started and compiled
        for _ in range(2 if quick else 5):
            ones.append(pool.map(_kernel_worker, [(time.time() + 0.3, repeats)])[0])
            twos.append(max(pool.map(_kernel_worker, [(time.time() + 0.3, repeats)] * 2)))
    ratios = sorted(2 * a / b for a, b in zip(ones, twos))
    results["machine_scaling"] = {"one_process_s": float(np.median(ones)), "two_processes_s": float(np.median(twos)),
                                  "ratio": float(np.median(ratios)), "rounds": ratios}


def bench_study(results, quick):
    """The paper_r0 study's trajectories per second on 1 and 2 workers, two rounds of opposite order (one
    quick); ``ratio`` is the median of the rounds' 2 / 1 ratios, ``workers_*`` the best rate of each."""
    from nfsim.study import load_scenario, run_study

    root = Path(__file__).resolve().parents[1]
    # The paper_r0 study itself (9 distances, adaptive + pooled fixed benchmark), fewer tracks:
    # ~40 s of work on one worker, in tasks of 4 tracks, cluster start-up (~2 s with the numba
    # cache loading) included. With 512-bit vectors the single worker is ~18 % faster while two
    # workers gain nothing, so the ratio is ~1.72 rather than ~2.0 (docs/performance.md).
    from nfsim.study import scenario_from_dict

    n = 4 if quick else 32
    raw = load_scenario(root / "scenarios" / "paper_r0.toml").with_overrides(trajectories=n)._raw()
    raw["study"]["batch"] = 4
    scenario = scenario_from_dict(raw, source="bench")
    runs = len(scenario.points()) * len(scenario.schemes) * n
    # two rounds in opposite orders (1 then 2 workers, 2 then 1): a host that drifts during the bench
    # (10-25 % within minutes) moves the ratio of one sequential pair by as much as the target's margin
    rates = {1: [], 2: []}
    for order in ((1, 2),) if quick else ((1, 2), (2, 1)):
        for workers in order:
            tmp = tempfile.mkdtemp(prefix="nfsim-bench-")
            try:
                t0 = time.perf_counter()
                run_study(scenario, tmp, workers=workers, progress=False)
                rates[workers].append(runs / (time.perf_counter() - t0))
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    out = {"workers_1": max(rates[1]), "workers_2": max(rates[2]),
           "ratio": float(np.median(np.divide(rates[2], rates[1]))), "rounds": [b / a for a, b in zip(rates[1], rates[2])]}
    results["study_trajectories_per_s"] = out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", help="write the results here")
    p.add_argument("--quick", action="store_true", help="smaller workloads (a smoke run, not a measurement)")
    p.add_argument("--skip-study", action="store_true", help="leave out the Dask study throughput")
    args = p.parse_args(argv)
    import numba

    results = {"machine": {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__,
                           "nfsim": nfsim.__version__, "cpus": os.cpu_count(), "cpu": _cpu_model(),
                           "platform": platform.platform()}}
    t0 = time.perf_counter()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from reproduce import cpu_stat  # the host's steal time, to read the numbers by

    steal0, total0 = cpu_stat()
    bench_kernel(results, args.quick)
    bench_slot(results, args.quick)
    bench_trajectory(results, args.quick)
    bench_predictive(results, args.quick)
    bench_cell(results, args.quick)
    bench_nr(results, args.quick)
    bench_multi_bs(results, args.quick)
    bench_ldma(results, args.quick)
    bench_machine_scaling(results, args.quick)
    if not args.skip_study:
        bench_study(results, args.quick)
    results["bench_wall_s"] = time.perf_counter() - t0
    steal1, total1 = cpu_stat()
    # a shared host's steal: the share of this VM's CPU time its host gave to others during the bench
    results["machine"]["steal_during_bench"] = (steal1 - steal0) / (total1 - total0) if total1 > total0 else 0.0
    checks = {
        "kernel >= 25x below naive": results["kernel_speedup_vs_naive"] >= TARGETS["kernel_vs_naive"],
        "kernel within 3x of floor": results["kernel_over_floor"] <= TARGETS["kernel_vs_floor"],
        "kernel max abs diff < 1e-6": results["kernel_max_abs_diff"] < 1e-6,
    }
    not_judged = []
    for label, ratio in results["slot_over_floor"].items():
        if results["slot_detail"][label].get("measurable", True):
            checks[f"slot within {TARGETS['slot_vs_floor']:g}x of its compiled floor: {label}"] = ratio <= TARGETS["slot_vs_floor"]
        else:
            not_judged.append(label)
    if "moving_over_fixed" in results:
        checks["moving focus within 2x of fixed"] = results["moving_over_fixed"] <= TARGETS["moving_vs_fixed"]
        checks["moving focus max abs diff < 1e-6"] = results["moving_kernel_max_abs_diff"] < 1e-6
    if "predictive_s_per_simulated_s" in results:
        checks["predictive wall time at 25 m <= Algorithm 2's"] = (
            results["predictive_s_per_simulated_s"]["ratio_r0_25m"] <= TARGETS["predictive_vs_adaptive"])
    if "study_trajectories_per_s" in results:
        # the study's 1 -> 2 worker ratio against the machine's own for the same compiled loop (this VM's
        # two vCPUs share vector units: two AVX-512 loops scale 1.56-1.72x, not 2x)
        checks["study scaling within 10 % of the machine's"] = (
            results["study_trajectories_per_s"]["ratio"] >= TARGETS["study_vs_machine"] * results["machine_scaling"]["ratio"])
    if "cell_s_per_ue_simulated_s" in results:
        checks["cell of 64 within 1.3x of its users alone"] = (
            results["cell_s_per_ue_simulated_s"]["ratio_k64_vs_alone"] <= TARGETS["cell_vs_alone"])
    if "nr_s_per_simulated_s" in results:
        checks["nr and nr_near cost no more than every_tti"] = all(
            v <= TARGETS["nr_vs_every_tti"] for k, v in results["nr_s_per_simulated_s"].items() if k.startswith("ratio"))
    if "multi_bs_vs_one_bs" in results:
        checks[f"4-BS corridor within {TARGETS['multi_bs_vs_one_bs']:g}x of its UE-seconds on one BS"] = all(
            v <= TARGETS["multi_bs_vs_one_bs"] for k, v in results["multi_bs_vs_one_bs"].items()
            if k.startswith("ratio_vs_segments"))
    if "ldma_vs_fdma" in results:
        checks[f"LDMA cell of 8 within {TARGETS['ldma_vs_fdma']:g}x of its FDMA cell"] = all(
            v <= TARGETS["ldma_vs_fdma"] for k, v in results["ldma_vs_fdma"].items() if k.startswith("ratio"))
    results["targets_met"] = checks
    results["slot_not_judged"] = not_judged
    if args.json:  # first: a bench of several minutes is never lost to the printing
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    print_table(results)
    return 0


def _shown(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):  # e.g. the rounds of a paired measurement
        return ", ".join(format(v, ".4g") for v in value)
    return format(value, ".4g")


def print_table(results: dict) -> None:
    """The bench's table of every measured number, then its targets (PASS / MISS / N/A)."""
    rows = [
        ("naive reference [ns / element / TTI]", results["naive_ns_per_element_tti"]),
        ("nfsim kernel [ns / element / TTI]", results["kernel_ns_per_element_tti"]),
        ("floor: fused sqrt + sincos, vectorised [ns]", results["floor_ns_per_element_tti"]),
        ("numpy primitives: sqrt f64 + sincos f32 [ns]", results["floor_numpy_f32_trig_ns_per_element_tti"]),
        ("numpy primitives: sqrt f64 + sincos f64 [ns]", results["floor_numpy_f64_trig_ns_per_element_tti"]),
        ("numpy-backend kernel [ns / element / TTI]", results["kernel_numpy_ns_per_element_tti"]),
        ("kernel speed-up over naive", results["kernel_speedup_vs_naive"]),
        ("kernel / floor", results["kernel_over_floor"]),
        ("kernel max |diff| to reference", results["kernel_max_abs_diff"]),
        *[(name, results[key]) for name, key in (
            ("moving-focus kernel [ns / element / TTI]", "moving_kernel_ns_per_element_tti"),
            ("moving / fixed focus", "moving_over_fixed"),
            ("moving-focus max |diff| to reference", "moving_kernel_max_abs_diff")) if key in results],
        ("machine 2 / 1 processes (gain loop)", results["machine_scaling"]["ratio"]),
        *[(f"slot {k} [us]: in simulate / compiled floor", f"{v:.4g} / {results['slot_floor_us'][k]:.4g}")
          for k, v in results["slot_us"].items()],
        *[(f"public polar_grid + sweep {k} [us]", v) for k, v in results["public_slot_us"].items()],
        *[(f"{k} [s wall / s simulated]", v) for k, v in results["trajectory_s_per_simulated_s"].items()],
        *[(f"{k} [s wall / s simulated]" if not k.startswith("ratio") else f"predictive / adaptive {k[6:]}", v)
          for k, v in results.get("predictive_s_per_simulated_s", {}).items()],
        *[(f"{k} [s wall / s simulated]" if not k.startswith("ratio") else f"{k[6:]} / every_tti", v)
          for k, v in results.get("nr_s_per_simulated_s", {}).items()],
        *[(f"4 BS / 1 BS {k[6:]}" if k.startswith("ratio") else (f"4 BS / 1 BS per slot {k[15:]}"
           if k.startswith("per_slot") else f"{k} [s]"), v) for k, v in results.get("multi_bs_vs_one_bs", {}).items()],
        *[(f"study {k} [trajectories / s]" if k.startswith("workers") else f"study 2 / 1 workers ({k})", v)
          for k, v in results.get("study_trajectories_per_s", {}).items()],
        ("bench wall time [s]", results["bench_wall_s"]),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {_shown(value)}")
    for name, ok in results["targets_met"].items():
        print(f"{'PASS' if ok else 'MISS'}  {name}")
    for label in results["slot_not_judged"]:
        print(f"N/A   slot within {TARGETS['slot_vs_floor']:g}x of its compiled floor: {label} (its per-TTI gains are most of the event loop)")


if __name__ == "__main__":
    sys.exit(main())
