#!/usr/bin/env python3
"""Portability: are nfsim's numbers the same on every CPU? The same cases under several targets, compared bit for bit.

nfsim's results must be a function of the seed and the versions, not of the CPU. What makes them follow
the CPU: numba's ``fastmath`` loops (a vectorised reduction sums in an order set by the vector width;
LLVM contracts a*b+c into an FMA only where the target has one), glibc's libm (it picks an FMA or an
SSE2 build of sin/exp/log/... when it loads), numpy's SIMD ufuncs (dispatched per CPU) and OpenBLAS
(kernels picked per CPU). This tool runs a set of cases in subprocesses, one per **target** (an
environment that makes this machine take another of those paths), hashes every result value column by
column and reports, per case, which targets differ from ``host`` and in which columns.

    python tools/portability.py --quick              # every case, every target, short durations (the test's run)
    python tools/portability.py                      # the cases' own durations (10-17 min: generic's kernels)
    python tools/portability.py --quick --plant      # adds a planted width-dependent reduction (must differ)
    python tools/portability.py --quick --targets host,generic --cases cell_k3,study_r0 --verbose
    python tools/portability.py --quick --json hashes.json   # every target's hashes, probes, times, differences
    python tools/portability.py --list               # the cases and the targets

Exit status: 0 if every case agrees across the targets; 1 if any differs or fails under a target; 2 if a
target's subprocess failed or its set-up could not be verified (a probe shows the environment was not
honoured, so the comparison would prove nothing). ``tests/test_portability.py`` runs it in the suite.

**Cases** (``--cases``, comma separated, ``none`` for none; default all):

- every case of ``tools/fingerprint.py``'s ``CASES`` (every scheme, ``nr`` and ``nr_near`` included),
  run by its ``compute()`` and hashed by its ``fingerprint()`` (per-TTI, per-slot, request and summary
  columns); ``--quick`` caps each one's ``duration`` / ``track_duration`` at its ``QUICK_DURATIONS``
  entry (0.005-0.3 s, a few estimation slots each). The comparison is target against target, not
  against tests/data/fingerprints.json;
- ``multi_bs_a3_coop``, ``multi_bs_sensing_predictive``: a UE past 3 small sites with a3 (RSRP errors,
  cooperative fusion) and with sensing (a handed-over predictive track): every per-TTI, event, segment
  and summary value;
- ``cell_k3``: a cell of 3 adaptive UEs (fifo); ``cell_k3_mixed``: 3 UEs on predictive, adaptive and
  nr_near (edf, random blockages, the small array of ``adaptive_small_array``); both
  ``nfsim.CellConfig`` run by ``nfsim.simulate``, hashing each UE's run as the fingerprints do
  (``ueN.tti``, ``ueN.slots``, ...), the per-UE table (``users``), the bursts and the cell's summary;
  ``cell_ldma_k3``: 3 adaptive UEs on one band (LDMA, zero forcing, a precoder latency, random
  blockages), also its per-TTI SINRs (``sinr``; not in ``--quick``'s default set, name it);
- ``study_r0``: a tiny study (2 trajectories x 2 r0 points, adaptive and the fixed benchmark derived
  from it, the small array) run serially by ``nfsim.study.run_study``, hashing its per-trajectory rows
  (``parts``: the parquet parts, exact), the aggregate table recomputed from them by
  ``nfsim.study.aggregate.aggregate`` (``aggregate``: what aggregate.csv is written from, exact) and
  the written ``aggregate.csv`` / ``summary.csv`` (10 significant digits);
- ``scene_canyon`` (where Sionna RT is installed): an adaptive link in ``simple_street_canyon`` on a
  straight track across the main street, traced once in this process into a shared trace cache
  (Sionna RT's float32 trace follows the CPU; nfsim's arithmetic on a given trace must not), hashed as
  the fingerprints do.

``n_events`` and ``wall_time_s`` (and any ``*wall*`` column) are left out: they describe the machinery.

**The plant** (``--plant``): each subprocess adds ``planted_fastmath_sum``, a numba kernel compiled with
``fastmath=True`` summing 2000 float64 terms sqrt(x_i) w_i, w_i = +-2^k_i (column ``values.fastmath``: its
vectorised reduction sums in an order set by the vector width and fuses FMAs where the target has
them), beside the same loop compiled without fastmath (``values.strict``, a control that must agree
everywhere). The harness must report ``values.fastmath`` as differing between ``generic`` and
``host``: that is what shows the check can fail.

**Targets** (``--targets``; default all that apply here; ``host`` always runs). Each subprocess starts
from this process's environment without the variables the targets set (``CONTROLLED``: NUMBA_CPU_NAME,
NUMBA_CPU_FEATURES, NUMBA_CACHE_DIR, NPY_DISABLE/ENABLE_CPU_FEATURES, GLIBC_TUNABLES, OPENBLAS_CORETYPE,
NFSIM_PREFER_256_BIT) and gets its own fresh ``NUMBA_CACHE_DIR`` in a temporary folder, so nothing
compiled for one target is loaded by another (``shipped`` excepted: it loads what the package ships):

- ``host``: nothing more (what a user gets on this machine);
- ``haswell``: ``NUMBA_CPU_NAME=haswell`` and ``NUMBA_CPU_FEATURES=""`` (Haswell's own features: AVX2
  and FMA, 256-bit vectors; with the name alone numba keeps the host's features);
- ``generic``: the x86-64 baseline throughout: ``NUMBA_CPU_NAME=generic`` (SSE2, no FMA: numba then
  passes no features), ``NPY_DISABLE_CPU_FEATURES`` = numpy's dispatch targets this CPU runs beyond its
  baseline (read from numpy in this process: ``X86_V3`` here on numpy 2.4, whose targets are the
  x86-64 levels), ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F`` (the names of glibc >= 2.33,
  2.36 here: libm's SSE2 builds) and ``OPENBLAS_CORETYPE=Prescott`` (OpenBLAS reports its core as
  Katmai then);
- ``skylake-avx512``: ``NUMBA_CPU_NAME=skylake-avx512``, ``NUMBA_CPU_FEATURES=""``, only where this CPU
  has AVX-512F (skipped otherwise, with a note: its code would not run);
- ``libm+1ulp``: ``host`` plus ``LD_PRELOAD`` of a shim compiled here with gcc (skipped, with a note,
  without gcc) wrapping libm's transcendental functions (sin cos tan sincos exp exp2 exp10 expm1 log
  log2 log10 log1p pow atan atan2 asin acos sinh cosh tanh asinh acosh atanh hypot cbrt erf erfc
  lgamma lgamma_r tgamma in double, float and long double, their ``__*_finite`` aliases, and the
  complex functions numpy calls): each returns the real result (``dlsym(RTLD_NEXT)``) moved one ulp
  towards +inf where it is finite and non-zero, so every number that still comes from libm changes.
- ``shipped``: ``host`` with no ``NUMBA_CACHE_DIR`` but an empty ``XDG_CACHE_HOME``, so nfsim fills its
  own cache folder with the kernels it ships compiled for haswell (nfsim._kernel_cache) and runs those
  instead of compiling (skipped, with a note, where this host would not load them).

**Set-up checks.** Every subprocess first runs probes (math.sin, np.sin in float64 and float32, np.exp,
complex np.exp, math.atan2 and a numba-compiled math.sin on 20001 points, a 50x50 matmul and
np.linalg.solve, the assembly of a fastmath dot product) and reports numba's CPU, numpy's enabled
dispatch targets, OpenBLAS's core and where nfsim was imported from. Required: generic changes np.sin's
bits (libm), the float32 np.sin's (numpy's dispatch) and the matmul's (OpenBLAS), dispatches nothing
beyond the baseline, and its numba code has neither ymm registers nor FMAs; haswell's numba code has
ymm and FMAs and no zmm; libm+1ulp moves math.sin(0.5), np.sin(0.5) and numba's math.sin(0.5) by
exactly one ulp (math.sin(-1.0) never calls libm: gcc folded it into CPython's math module).

**Same code for every target.** The working tree may be edited while this runs, so nfsim and this
tool (with fingerprint.py) are copied into the temporary folder first and every target runs the copy
(first on PYTHONPATH; each target's nfsim.__file__ is checked); the copy's digest is printed.

At most two subprocesses run at a time (``--jobs``), the slowest target (generic) first.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOLS = Path(__file__).resolve().parent

SKIP_COLUMNS = ("n_events", "wall_time_s", "design_time_s")
# --quick: each fingerprint case's duration (and track_duration) capped at this many seconds, chosen
# so each case keeps a few estimation slots (and its blockage / outage / request where it has one)
# while the generic target, whose compiled kernels run ~100x slower here (FMAs become software calls),
# stays affordable; a case not listed is capped at QUICK_DEFAULT
QUICK_DURATIONS = {
    "adaptive_25m": 0.1, "adaptive_5m": 0.01, "fixed_derived_15m": 0.05, "fixed_given_45m": 0.02,
    "every_tti_10m": 0.005, "genie_25m": 0.3, "adaptive_random_blockage": 0.06, "adaptive_forced_blockage": 0.16,
    "adaptive_straight_exact": 0.03, "adaptive_circle_exact_combiner": 0.05, "adaptive_fresnel_published": 0.1,
    "adaptive_lossy_kappa07": 0.1, "fixed_derived_blockage_kappa03": 0.1, "every_tti_few_pilots": 0.006,
    "adaptive_small_array": 0.1, "adaptive_fast_outages": 0.05, "genie_blockage": 0.3, "adaptive_seedsequence": 0.1,
    "fixed_seedsequence_growth": 0.05, "fixed_given_5m_outages": 0.02, "adaptive_moot_requests": 0.1,
    "adaptive_many_outages": 0.05, "predictive_5m": 0.1, "predictive_45m_blockage": 0.1, "nr_5m_blockage": 0.03,
    "nr_200m": 0.03, "nr_near_45m": 0.03,
}
QUICK_DEFAULT = 0.05
PLANT = "planted_fastmath_sum"

# variables the targets set: removed from the inherited environment so every target is well defined
CONTROLLED = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_CACHE_DIR", "NPY_DISABLE_CPU_FEATURES",
              "NPY_ENABLE_CPU_FEATURES", "GLIBC_TUNABLES", "OPENBLAS_CORETYPE", "NFSIM_PREFER_256_BIT",
              "NFSIM_SHIPPED_KERNELS", "XDG_CACHE_HOME")
GLIBC_HWCAPS = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F"
OPENBLAS_GENERIC = "Prescott"
_BASELINE_BLAS_CORES = ("Prescott", "Katmai", "Core2", "Penryn", "Dunnington", "Nehalem", "Atom")  # SSE-only kernels
TARGETS = ("host", "haswell", "generic", "skylake-avx512", "libm+1ulp", "shipped")
# the order subprocesses start in: the slowest first, so the other slot takes the rest meanwhile
_START_ORDER = ("generic", "libm+1ulp", "host", "haswell", "skylake-avx512", "shipped")

SMALL_DMA = dict(n_microstrips=4, n_elements=64, wavelength=0.005)  # fingerprint's adaptive_small_array's array

CELL_CASES = {
    # name -> (CellConfig fields, seed, --quick's duration)
    "cell_k3": (dict(link=dict(scheme="adaptive", r0=10.0, duration=0.3, speed=20.0, outage_gain=0.6),
                     users=3, scheduler="fifo"), 31, 0.02),
    "cell_k3_mixed": (dict(link=dict(r0=15.0, duration=0.3, blockage_rate=10.0, dma=SMALL_DMA),
                           users=({"scheme": "predictive"}, {"scheme": "adaptive", "r0": 8.0},
                                  {"scheme": "nr_near", "r0": 30.0}), scheduler="edf"), 32, 0.1),
    # every UE on one band: the designs (zero forcing, a latency) and each UE's SINR every TTI
    "cell_ldma_k3": (dict(link=dict(scheme="adaptive", r0=6.0, duration=0.2, speed=10.0, blockage_rate=10.0),
                          users=3, access="ldma", precoder_latency=2.5e-4), 33, 0.03),
}

# cases --quick leaves out unless named: LDMA's kernels are compiled for them alone (~30 s a target)
NOT_QUICK = ("cell_ldma_k3",)

MULTI_BS_CASES = {
    # name -> (MultiBSConfig.from_flat's link fields and [multi_bs] keys, seed, --quick's duration): a Bezier track
    # past 3 small sites, a3 with RSRP errors and cooperative fusion, and sensing with a handed-over track
    "multi_bs_a3_coop": (dict(link=dict(scheme="adaptive", speed=30.0, dma=SMALL_DMA),
                              flat=dict(sites=3, spacing=10.0, lane=5.0, margin=5.0, wiggle=1.0, track="bezier",
                                        policy="a3", rsrp_error_db=1.0, cooperative=True)), 41, 0.4),
    "multi_bs_sensing_predictive": (dict(link=dict(scheme="predictive", speed=30.0, dma=SMALL_DMA),
                                         flat=dict(sites=3, spacing=10.0, lane=5.0, margin=5.0, policy="sensing")),
                                    42, 0.4),
}

SCENE_CASES = {
    # name -> (LinkConfig fields, seed, --quick's duration): a link in simple_street_canyon (the rt extra), on a
    # straight track across the main street; the trace is made once in the parent (prepare_scenes) and read
    # from the shared cache by every target, so what is compared is nfsim's own arithmetic on it
    "scene_canyon": (dict(scheme="adaptive", r0=12.0, trajectory="straight", heading=0.0, speed=5.0, duration=0.3,
                          dma=dict(n_microstrips=4, n_elements=64),  # 30 GHz: the scene's ITU materials' range
                          environment=dict(scene="simple_street_canyon", spacing=0.25)), 51, 0.1),
}

STUDY_CASES = {
    # name -> (scenario mapping, --quick's duration): adaptive and the fixed benchmark derived from it
    "study_r0": (dict(study=dict(name="portability", seed=11, trajectories=2, batch=1, schemes=["adaptive", "fixed"],
                                 figure="r0"),
                      link=dict(kappa=0.5, duration=0.3), dma=SMALL_DMA, sweep=dict(r0=[5.0, 10.0])), 0.1),
}


# ---------------------------------------------------------------------------------------------
# hashing (tools/fingerprint.py's column_hash for plain columns)


def _fingerprint_module():
    sys.path.insert(0, str(TOOLS))
    try:
        import fingerprint  # noqa: PLC0415  (tools/fingerprint.py)
    finally:
        sys.path.remove(str(TOOLS))
    return fingerprint


def _hash_column(fp, values) -> str:
    import numpy as np

    arr = values.to_numpy() if hasattr(values, "to_numpy") else np.asarray(values)
    if arr.dtype == object and len(arr) and all(isinstance(v, np.ndarray) for v in arr):
        h = hashlib.sha256()  # a column of arrays (a study's gain histograms): their bytes
        for v in arr:
            h.update(str(v.dtype).encode() + str(v.shape).encode())
            h.update(np.ascontiguousarray(v).tobytes())
        return h.hexdigest()[:16]
    return fp.column_hash(arr)


def _hash_value(value) -> str:
    import numpy as np

    if isinstance(value, (float, np.floating)):
        return np.float64(value).tobytes().hex()
    if isinstance(value, np.ndarray):
        return hashlib.sha256(str(value.dtype).encode() + np.ascontiguousarray(value).tobytes()).hexdigest()[:16]
    return repr(value)


def _skip(column: str) -> bool:
    return column in SKIP_COLUMNS or "wall" in column


def _frame_hashes(fp, frame) -> dict:
    return {str(c): _hash_column(fp, frame[c]) for c in frame.columns if not _skip(str(c))}


# ---------------------------------------------------------------------------------------------
# the cases (run inside a target's subprocess)


def _cap(fields: dict, cap: float | None) -> dict:
    fields = dict(fields)
    if cap is not None:
        for key in ("duration", "track_duration"):
            if fields.get(key) is not None and fields[key] > cap:
                fields[key] = cap
    return fields


def _scenes_available() -> bool:
    try:
        from nfsim.scenes import sionna_available
    except ImportError:  # pragma: no cover - an nfsim without scenes
        return False
    return sionna_available()


def case_names() -> list[str]:
    """Every case; the scene cases only where Sionna RT is installed (the rt extra)."""
    fp = _fingerprint_module()
    return [*fp.CASES, *CELL_CASES, *MULTI_BS_CASES, *STUDY_CASES, *(SCENE_CASES if _scenes_available() else ())]


def _scene_config(name: str, quick: bool):
    import nfsim

    fields, seed, quick_duration = SCENE_CASES[name]
    fields = dict(fields)
    if quick:
        fields["duration"] = quick_duration
    return nfsim.LinkConfig.from_dict(fields), seed


def prepare_scenes(cases: list[str], quick: bool) -> None:
    """Trace the scene cases' tracks here, into ``$NFSIM_TRACE_CACHE`` (the targets inherit it): Sionna RT's own
    float32 trace follows this CPU, and a target must not trace it again in its environment."""
    import nfsim

    for name in cases:
        if name in SCENE_CASES:
            config, seed = _scene_config(name, quick)
            nfsim.simulate(config, seed=seed)


def _run_scene(fp, name: str, quick: bool) -> dict:
    import nfsim

    config, seed = _scene_config(name, quick)
    return fp.fingerprint(nfsim.simulate(config, seed=seed))


def _run_fingerprints(fp, names: list[str], quick: bool) -> dict:
    """fingerprint.compute over ``names``, on CASES with --quick's durations (compute reads fp.CASES)."""
    original = fp.CASES
    if quick:
        fp.CASES = {n: (_cap(f, QUICK_DURATIONS.get(n, QUICK_DEFAULT)), s) for n, (f, s) in original.items()}
    try:
        return {n: fp.compute([n])[n] for n in names}
    finally:
        fp.CASES = original


def _run_cell(fp, name: str, quick: bool) -> dict:
    import nfsim

    fields, seed, quick_duration = CELL_CASES[name]
    link = dict(fields["link"])
    if quick:
        link["duration"] = quick_duration
    cell = nfsim.simulate(nfsim.CellConfig(**{**fields, "link": link}), seed=seed)
    out = {}
    for u, run in enumerate(cell.runs):
        for table, cols in fp.fingerprint(run).items():
            out[f"ue{u}.{table}"] = cols
    out["users"] = _frame_hashes(fp, cell.users)
    out["bursts"] = _frame_hashes(fp, cell.bursts)
    if cell.sinr is not None:
        out["sinr"] = _frame_hashes(fp, cell.sinr)
    out["summary"] = {k: _hash_value(v) for k, v in cell.summary.items() if not _skip(k)}
    return out


def _run_multi_bs(fp, name: str, quick: bool) -> dict:
    import nfsim
    from nfsim.sim import MultiBSConfig, simulate_multi_bs

    fields, seed, quick_duration = MULTI_BS_CASES[name]
    link = dict(fields["link"])
    if quick:
        link["duration"] = quick_duration
    result = simulate_multi_bs(MultiBSConfig.from_flat(nfsim.LinkConfig.from_dict(link), dict(fields["flat"])), seed)
    out = {"tti": {c: _hash_column(fp, v) for c, v in result.tti.items()},
           "events": {c: _hash_column(fp, v) for c, v in result.events.items()},
           "summary": {k: _hash_value(v) for k, v in result.summary.items() if not _skip(k)}}
    for i, segment in enumerate(result.segments):
        for table in ("tti", "slots"):
            out[f"segment{i}.{table}"] = {c: _hash_column(fp, v) for c, v in segment[table].items()}
    return out


def _run_study(fp, name: str, quick: bool) -> dict:
    import pandas as pd

    from nfsim.study import run_study, scenario_from_dict

    raw, quick_duration = STUDY_CASES[name]
    raw = json.loads(json.dumps(raw))  # a deep copy
    if quick:
        raw["link"]["duration"] = quick_duration
    scenario = scenario_from_dict(raw, source=f"<{name}>")
    with tempfile.TemporaryDirectory(prefix="nfsim-portability-study-") as tmp:
        out_dir = Path(tmp) / "out"
        run_study(scenario, out_dir, workers=0, progress=False)
        parts = sorted((out_dir / "parts").glob("*.parquet"))
        frame = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)
        out = {"parts": _frame_hashes(fp, frame)}
        try:
            from nfsim.study.aggregate import aggregate
        except ImportError:  # pragma: no cover - the study's internals moved: the written tables still count
            aggregate = None
        if aggregate is not None:
            out["aggregate"] = _frame_hashes(fp, aggregate(frame, scenario))
        for table in ("aggregate", "summary"):
            csv = pd.read_csv(out_dir / f"{table}.csv")
            out[f"{table}_csv"] = _frame_hashes(fp, csv)
    return out


def _plant_kernels():
    import numba

    def body(x, w):
        s = 0.0
        for i in range(x.shape[0]):
            s += math.sqrt(x[i]) * w[i]
        return s

    fast = numba.njit(fastmath=True)(body)
    strict = numba.njit(body)
    return fast, strict


def _run_plant() -> dict:
    import numpy as np

    fast, strict = _plant_kernels()
    x = 1.0 + 0.37 * np.arange(2000, dtype=np.float64)
    # weights +-2^k, k in [-20, 20] (exact: no libm): the sum cancels, so any other order of its
    # additions (or an FMA) shows in its last bits
    rng = np.random.default_rng(0)
    k = rng.integers(-20, 21, x.size)
    w = np.ldexp(np.where(rng.integers(0, 2, x.size) == 0, 1.0, -1.0), k)
    return {"values": {"fastmath": _hash_value(fast(x, w)), "strict": _hash_value(strict(x, w))}}


# ---------------------------------------------------------------------------------------------
# probes: what each target's environment did (run inside every subprocess)


def _openblas_corename() -> str | None:
    import ctypes
    import glob

    import numpy as np

    base = Path(np.__file__).resolve().parent
    for lib in sorted(glob.glob(str(base.parent / "numpy.libs" / "*openblas*"))) + sorted(
            glob.glob(str(base / ".dylibs" / "*openblas*"))):
        try:
            handle = ctypes.CDLL(lib)
        except OSError:
            continue
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename64_",
                       "openblas_get_corename"):
            f = getattr(handle, symbol, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                return f().decode()
    return None


def _asm_evidence() -> dict:
    """What numba's code for a fastmath dot product uses: 256/512-bit registers, FMA instructions."""
    import numba
    import numpy as np

    @numba.njit(fastmath=True)
    def dot(x, y):
        s = 0.0
        for i in range(x.shape[0]):
            s += x[i] * y[i]
        return s

    x = np.ones(64)
    dot(x, x)
    asm = next(iter(dot.inspect_asm().values()))
    return {"ymm": "ymm" in asm, "zmm": "zmm" in asm, "fma": "vfmadd" in asm}


def _probes() -> tuple[dict, dict]:
    import llvmlite.binding as llvm
    import numba
    import numpy as np
    from numba.core import config as numba_config

    x = np.linspace(-50.0, 50.0, 20001)
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((50, 50)), rng.standard_normal((50, 50))

    @numba.njit
    def nb_sin(v):
        out = np.empty_like(v)
        for i in range(v.shape[0]):
            out[i] = math.sin(v[i])
        return out

    def h(arr):
        arr = np.ascontiguousarray(arr)
        return hashlib.sha256(str(arr.dtype).encode() + arr.tobytes()).hexdigest()[:16]

    probes = {
        "math.sin": h(np.array([math.sin(v) for v in x])),
        "np.sin": h(np.sin(x)),
        "np.sin.float32": h(np.sin(x.astype(np.float32))),
        "np.exp": h(np.exp(x / 10.0)),
        "np.exp.complex": h(np.exp(1j * x)),
        "math.atan2": h(np.array([math.atan2(v, 1.3) for v in x])),
        "numba.sin": h(nb_sin(x)),
        "matmul": h(a @ b),
        "solve": h(np.linalg.solve(a, b)),
        # single values (float64 hex): libm+1ulp must move each by exactly one ulp
        "value.math.sin": float(math.sin(0.5)).hex(),
        "value.np.sin": float(np.sin(np.float64(0.5))).hex(),
        "value.numba.sin": float(nb_sin(np.array([0.5]))[0]).hex(),
    }
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import _multiarray_umath as umath
    info = {
        "numba_cpu_name": numba_config.CPU_NAME or llvm.get_host_cpu_name(),
        "numba_cpu_features_set": numba_config.CPU_FEATURES,
        "numba_asm": _asm_evidence(),
        "numpy_dispatch_enabled": [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)],
        "openblas_core": _openblas_corename(),
        "glibc_tunables": os.environ.get("GLIBC_TUNABLES"),
        "ld_preload": os.environ.get("LD_PRELOAD"),
        "numpy": np.__version__,
        "numba": numba.__version__,
    }
    return probes, info


# ---------------------------------------------------------------------------------------------
# the worker: one target's subprocess


def worker(cases: list[str], quick: bool, plant: bool, out: Path) -> int:
    t0 = time.perf_counter()
    result: dict = {"cases": {}, "errors": {}, "times": {}}
    # nfsim first: it sets numba's cache folder and vector width (nfsim._numba_env) before numba is imported
    import nfsim  # noqa: F401

    result["import_s"] = round(time.perf_counter() - t0, 2)
    result["probes"], result["info"] = _probes()
    result["info"]["nfsim_file"] = nfsim.__file__
    result["info"]["shipped_kernels"] = nfsim._numba_env.shipped_kernels
    fp = _fingerprint_module()
    todo = [(n, "fp") for n in cases if n in fp.CASES]
    todo += [(n, "cell") for n in cases if n in CELL_CASES]
    todo += [(n, "multi_bs") for n in cases if n in MULTI_BS_CASES]
    todo += [(n, "study") for n in cases if n in STUDY_CASES]
    todo += [(n, "scene") for n in cases if n in SCENE_CASES]
    if plant:
        todo.append((PLANT, "plant"))
    for name, kind in todo:
        start = time.perf_counter()
        try:
            if kind == "fp":
                result["cases"][name] = _run_fingerprints(fp, [name], quick)[name]
            elif kind == "cell":
                result["cases"][name] = _run_cell(fp, name, quick)
            elif kind == "multi_bs":
                result["cases"][name] = _run_multi_bs(fp, name, quick)
            elif kind == "study":
                result["cases"][name] = _run_study(fp, name, quick)
            elif kind == "scene":
                result["cases"][name] = _run_scene(fp, name, quick)
            else:
                result["cases"][name] = _run_plant()
        except Exception:  # a case that fails under a target is a difference, reported as such
            result["errors"][name] = traceback.format_exc(limit=8)
        result["times"][name] = round(time.perf_counter() - start, 2)
    result["total_s"] = round(time.perf_counter() - t0, 2)
    out.write_text(json.dumps(result, indent=1, sort_keys=True))
    return 0


# ---------------------------------------------------------------------------------------------
# the targets (set up in the parent)


def _host_has(feature: str) -> bool:
    try:
        import llvmlite.binding as llvm

        return f"+{feature}" in llvm.get_host_cpu_features().flatten().split(",")
    except Exception:  # pragma: no cover - llvmlite unable to query the host
        return False


def host_has_avx512f() -> bool:
    return _host_has("avx512f")


def host_has_fma() -> bool:
    return _host_has("fma") and _host_has("avx2")


def numpy_dispatchable() -> list[str]:
    """numpy's dispatch targets this CPU runs beyond the baseline (what NPY_DISABLE_CPU_FEATURES can turn off)."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import _multiarray_umath as umath
    baseline = set(umath.__cpu_baseline__)
    return [f for f in umath.__cpu_dispatch__ if f not in baseline and umath.__cpu_features__.get(f)]


SHIM_SOURCE = r"""
/* libm+1ulp: libm's transcendental functions, each result moved one ulp towards +inf
   (finite, non-zero results only). Built by tools/portability.py, loaded with LD_PRELOAD. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <complex.h>
#include <stdio.h>
#include <stdlib.h>

static double up(double r) { return (isfinite(r) && r != 0.0) ? nextafter(r, INFINITY) : r; }
static float upf(float r) { return (isfinite(r) && r != 0.0f) ? nextafterf(r, INFINITY) : r; }
static long double upl(long double r) { return (isfinite(r) && r != 0.0L) ? nextafterl(r, INFINITY) : r; }

static void *real(const char *name, const char *version, const char *fallback) {
    void *p = version ? dlvsym(RTLD_NEXT, name, version) : dlsym(RTLD_NEXT, name);
    if (!p && fallback) p = dlsym(RTLD_NEXT, fallback);
    if (!p) { fprintf(stderr, "libm+1ulp shim: no %s\n", name); abort(); }
    return p;
}

#define R1(T, U, N) T N(T x) { static T (*f)(T); if (!f) f = (T (*)(T))real(#N, 0, 0); return U(f(x)); }
#define R2(T, U, N) T N(T x, T y) { static T (*f)(T, T); if (!f) f = (T (*)(T, T))real(#N, 0, 0); return U(f(x, y)); }
#define F1(T, U, N, P) T N(T x) { static T (*f)(T); if (!f) f = (T (*)(T))real(#N, "GLIBC_2.15", #P); return U(f(x)); }
#define F2(T, U, N, P) T N(T x, T y) { static T (*f)(T, T); if (!f) f = (T (*)(T, T))real(#N, "GLIBC_2.15", #P); \
    return U(f(x, y)); }
#define ALL3(M, N) M(double, up, N) M(float, upf, N##f) M(long double, upl, N##l)
#define C1(T, U, N) T complex N(T complex z) { static T complex (*f)(T complex); \
    if (!f) f = (T complex (*)(T complex))real(#N, 0, 0); T complex r = f(z); return U(creal(r)) + U(cimag(r)) * I; }
#define C2(T, U, N) T complex N(T complex z, T complex w) { static T complex (*f)(T complex, T complex); \
    if (!f) f = (T complex (*)(T complex, T complex))real(#N, 0, 0); T complex r = f(z, w); \
    return U(creal(r)) + U(cimag(r)) * I; }
#define CR(T, U, N) T N(T complex z) { static T (*f)(T complex); if (!f) f = (T (*)(T complex))real(#N, 0, 0); \
    return U(f(z)); }

ALL3(R1, sin) ALL3(R1, cos) ALL3(R1, tan) ALL3(R1, exp) ALL3(R1, exp2) ALL3(R1, exp10) ALL3(R1, expm1)
ALL3(R1, log) ALL3(R1, log2) ALL3(R1, log10) ALL3(R1, log1p) ALL3(R2, pow) ALL3(R1, atan) ALL3(R2, atan2)
ALL3(R1, asin) ALL3(R1, acos) ALL3(R1, sinh) ALL3(R1, cosh) ALL3(R1, tanh) ALL3(R1, asinh) ALL3(R1, acosh)
ALL3(R1, atanh) ALL3(R2, hypot) ALL3(R1, cbrt) ALL3(R1, erf) ALL3(R1, erfc) ALL3(R1, lgamma) ALL3(R1, tgamma)

#define SINCOS(T, U, N) void N(T x, T *s, T *c) { static void (*f)(T, T *, T *); \
    if (!f) f = (void (*)(T, T *, T *))real(#N, 0, 0); f(x, s, c); *s = U(*s); *c = U(*c); }
SINCOS(double, up, sincos) SINCOS(float, upf, sincosf) SINCOS(long double, upl, sincosl)

#define LGR(T, U, N, V, P) T N(T x, int *sign) { static T (*f)(T, int *); \
    if (!f) f = (T (*)(T, int *))real(#N, V, #P); return U(f(x, sign)); }
LGR(double, up, lgamma_r, 0, lgamma_r) LGR(float, upf, lgammaf_r, 0, lgammaf_r)
LGR(long double, upl, lgammal_r, 0, lgammal_r)
LGR(double, up, __lgamma_r_finite, "GLIBC_2.15", lgamma_r) LGR(float, upf, __lgammaf_r_finite, "GLIBC_2.15", lgammaf_r)

#define FIN(N) F1(double, up, __##N##_finite, N) F1(float, upf, __##N##f_finite, N##f)
#define FIN2(N) F2(double, up, __##N##_finite, N) F2(float, upf, __##N##f_finite, N##f)
FIN(exp) FIN(exp2) FIN(exp10) FIN(log) FIN(log2) FIN(log10) FIN(asin) FIN(acos) FIN(sinh) FIN(cosh)
FIN(acosh) FIN(atanh) FIN2(pow) FIN2(atan2) FIN2(hypot)

#define CALL(M, N) M(double, up, N) M(float, upf, N##f)
CALL(C1, cexp) CALL(C1, clog) CALL(C2, cpow) CALL(C1, csin) CALL(C1, ccos) CALL(C1, ctan) CALL(C1, csinh)
CALL(C1, ccosh) CALL(C1, ctanh) CALL(C1, casin) CALL(C1, cacos) CALL(C1, catan) CALL(C1, casinh) CALL(C1, cacosh)
CALL(C1, catanh) CALL(CR, cabs) CALL(CR, carg)
"""


def build_shim(folder: Path) -> tuple[Path | None, str]:
    """Compile the libm+1ulp shim into ``folder``; (path, "") or (None, why not)."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        return None, "gcc is missing: cannot build the libm+1ulp shim"
    src, lib = folder / "libm_plus_1ulp.c", folder / "libm_plus_1ulp.so"
    src.write_text(SHIM_SOURCE)
    proc = subprocess.run([gcc, "-O2", "-shared", "-fPIC", "-fno-builtin", "-o", str(lib), str(src), "-ldl", "-lm"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None, f"the libm+1ulp shim did not compile: {proc.stderr.strip()[:500]}"
    return lib, ""


def snapshot_source(folder: Path) -> tuple[Path, str]:
    """Copy nfsim and this tool (with tools/fingerprint.py) into ``folder``; (root, digest of the copied files).

    Every target runs this copy, so all of them run the same code even while the working tree is
    being edited (the copy comes first on PYTHONPATH, before the editable install's finder).
    """
    root = folder / "src"
    shutil.copytree(ROOT / "nfsim", root / "nfsim",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
    (root / "tools").mkdir(parents=True)
    for name in ("fingerprint.py", Path(__file__).name):
        shutil.copy2(TOOLS / name, root / "tools" / name)
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return root, h.hexdigest()[:16]


def shipped_refusal() -> str | None:
    """Why this host would not load the shipped kernels (None: it would)."""
    from nfsim import _kernel_cache

    if not _kernel_cache.archive_path().is_file():
        return f"no archive for {sys.implementation.cache_tag}"
    return _kernel_cache.host_refusal(False)


def base_environment(root: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in CONTROLLED}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH")) if p)
    return env


def target_environments(names, folder: Path) -> tuple[dict, dict]:
    """({target: environment additions}, {target: why skipped}) for ``names``."""
    envs, skipped = {}, {}
    for name in names:
        if name == "host":
            envs[name] = {}
        elif name == "haswell":
            envs[name] = {"NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": ""}
        elif name == "generic":
            env = {"NUMBA_CPU_NAME": "generic", "GLIBC_TUNABLES": GLIBC_HWCAPS, "OPENBLAS_CORETYPE": OPENBLAS_GENERIC}
            disable = numpy_dispatchable()
            if disable:
                env["NPY_DISABLE_CPU_FEATURES"] = " ".join(disable)
            envs[name] = env
        elif name == "skylake-avx512":
            if host_has_avx512f():
                envs[name] = {"NUMBA_CPU_NAME": "skylake-avx512", "NUMBA_CPU_FEATURES": ""}
            else:
                skipped[name] = "this CPU has no AVX-512F (code for skylake-avx512 would not run)"
        elif name == "shipped":
            why = shipped_refusal()
            if why:
                skipped[name] = f"the shipped kernels do not run here: {why}"
            else:  # nfsim's own cache folder, empty: filled with the shipped kernels on import
                envs[name] = {"XDG_CACHE_HOME": str(folder / "xdg-shipped")}
        elif name == "libm+1ulp":
            lib, why = build_shim(folder)
            if lib is None:
                skipped[name] = why
            else:
                preload = os.environ.get("LD_PRELOAD")
                envs[name] = {"LD_PRELOAD": f"{lib} {preload}" if preload else str(lib)}
        else:
            raise SystemExit(f"unknown target {name!r} (known: {', '.join(TARGETS)})")
    return envs, skipped


def run_target(name: str, additions: dict, cases: list[str], quick: bool, plant: bool, folder: Path, root: Path,
               timeout: float | None) -> dict:
    out = folder / f"{name}.json"
    env = {**base_environment(root), **additions}
    if name != "shipped":
        env["NUMBA_CACHE_DIR"] = str(folder / f"numba-cache-{name}")
    else:
        env.setdefault("XDG_CACHE_HOME", str(folder / "xdg-shipped"))
    cmd = [sys.executable, str(root / "tools" / Path(__file__).name), "--worker", "--cases", ",".join(cases) or "none",
           "--out", str(out)] + (["--quick"] if quick else []) + (["--plant"] if plant else [])
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"failed": f"timed out after {timeout} s", "wall_s": round(time.perf_counter() - start, 1)}
    wall = round(time.perf_counter() - start, 1)
    if proc.returncode != 0 or not out.exists():
        return {"failed": f"exit status {proc.returncode}: {proc.stderr.strip()[-3000:]}", "wall_s": wall}
    result = json.loads(out.read_text())
    result["wall_s"] = wall
    result["env"] = additions
    return result


# ---------------------------------------------------------------------------------------------
# the comparison


def check_setup(results: dict) -> list[str]:
    """The probes' evidence that each target's environment was honoured; one line per problem."""
    problems = [f"{name}: {res['setup_problem']}" for name, res in results.items() if res.get("setup_problem")]
    host = results.get("host")
    if host is None or "failed" in host:
        return problems
    hp = host["probes"]
    for name, res in results.items():
        if name == "host" or "failed" in res:
            continue
        p, info = res["probes"], res["info"]
        shipped = str(info.get("shipped_kernels", ""))
        if (name == "shipped") != shipped.startswith("used"):
            problems.append(f"{name}: shipped kernels {shipped!r}")
        if name in ("haswell", "generic", "skylake-avx512") and info["numba_cpu_name"] != name:
            problems.append(f"{name}: numba compiles for {info['numba_cpu_name']!r}, not {name!r}")
        asm = info["numba_asm"]
        if name == "generic" and (asm["ymm"] or asm["zmm"] or asm["fma"]):
            problems.append(f"generic: numba's fastmath dot product still uses {asm} (want SSE2, no FMA)")
        if name == "haswell" and not (asm["ymm"] and asm["fma"] and not asm["zmm"]):
            problems.append(f"haswell: numba's fastmath dot product uses {asm} (want 256-bit vectors and FMA)")
        if name == "generic":
            # (where the host itself has no FMA, libm's SSE2 build is what host runs too; likewise OpenBLAS)
            checks = [("np.sin", "glibc's libm (GLIBC_TUNABLES)")] if host_has_fma() else []
            core, host_core = info["openblas_core"], host["info"]["openblas_core"]
            if core is None or core != host_core:
                checks.append(("matmul", "OpenBLAS (OPENBLAS_CORETYPE)"))
            elif core not in _BASELINE_BLAS_CORES:
                problems.append(f"generic: OpenBLAS runs host's core {core!r}: OPENBLAS_CORETYPE not honoured")
            for probe, what in checks:
                if p[probe] == hp[probe]:
                    problems.append(f"generic: {probe} has the host's bits: {what} not switched")
            if res["env"].get("NPY_DISABLE_CPU_FEATURES"):
                if info["numpy_dispatch_enabled"]:
                    problems.append(f"generic: numpy still dispatches {info['numpy_dispatch_enabled']}")
                if p["np.sin.float32"] == hp["np.sin.float32"]:
                    problems.append("generic: np.sin (float32) has the host's bits: numpy's dispatch not switched")
        if name == "libm+1ulp":
            import numpy as np

            for probe in ("math.sin", "np.sin", "numba.sin"):
                want = float(np.nextafter(float.fromhex(hp[f"value.{probe}"]), np.inf)).hex()
                if p[f"value.{probe}"] != want:
                    problems.append(f"libm+1ulp: {probe}(0.5) = {p[f'value.{probe}']}, "
                                    f"not the host's + 1 ulp ({want})")
    return problems


def compare(results: dict) -> dict:
    """{case: {target: [differing "table.column" or "error: ..."]}} for every target differing from host."""
    host = results["host"]
    out: dict = {}
    names = list(dict.fromkeys([*host["cases"], *host["errors"]]))
    for name, res in results.items():
        if name == "host" or "failed" in res:
            continue
        names += [n for n in [*res["cases"], *res["errors"]] if n not in names]
    for case in names:
        for target, res in results.items():
            if target == "host" or "failed" in res:
                continue
            diffs = []
            if case in host["errors"] or case in res["errors"]:
                if case in res["errors"] and case in host["errors"]:
                    mine, theirs = _last_line(res["errors"][case]), _last_line(host["errors"][case])
                    if mine != theirs:
                        diffs.append(f"error: {mine} (host: {theirs})")
                else:
                    where = "here" if case in res["errors"] else "on host"
                    err = res["errors"].get(case) or host["errors"][case]
                    diffs.append(f"error {where}: {_last_line(err)}")
            elif case not in host["cases"] or case not in res["cases"]:
                diffs.append("not computed " + ("on host" if case not in host["cases"] else "here"))
            else:
                a, b = host["cases"][case], res["cases"][case]
                for table in dict.fromkeys([*a, *b]):
                    ta, tb = a.get(table, {}), b.get(table, {})
                    for col in dict.fromkeys([*ta, *tb]):
                        if ta.get(col) != tb.get(col):
                            diffs.append(f"{table}.{col}")
            if diffs:
                out.setdefault(case, {})[target] = diffs
    return out


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else text


def _summarise(diffs: list[str], limit: int) -> str:
    if len(diffs) <= limit:
        return ", ".join(diffs)
    return ", ".join(diffs[:limit]) + f", ... ({len(diffs)} columns)"


def run(cases: list[str] | None = None, targets: list[str] | None = None, *, quick: bool = False,
        plant: bool = False, jobs: int = 2, timeout: float | None = None, log=print) -> dict:
    """Run ``cases`` under ``targets`` and compare; returns a report dict (``main`` prints it).

    Keys: ``results`` (per target: cases' hashes, errors, probes, info, times, or ``failed``),
    ``skipped`` (target: why), ``setup_problems``, ``differences`` (case: {target: [columns]}),
    ``cases``, ``targets``, ``wall_s``.
    """
    start = time.perf_counter()
    all_cases = case_names()
    # the default set; --quick leaves out the cases whose kernels only they compile (the suite's time)
    cases = ([c for c in all_cases if not (quick and c in NOT_QUICK)] if cases is None else list(cases))
    unknown = [c for c in cases if c not in all_cases]
    if unknown:
        raise SystemExit(f"unknown case(s) {', '.join(unknown)} (--list shows them)")
    targets = list(TARGETS) if targets is None else list(targets)
    if "host" not in targets:
        targets.insert(0, "host")  # everything is compared with host
    with tempfile.TemporaryDirectory(prefix="nfsim-portability-") as tmp:
        folder = Path(tmp)
        if any(c in SCENE_CASES for c in cases):
            os.environ.setdefault("NFSIM_TRACE_CACHE", str(folder / "traces"))
            prepare_scenes(cases, quick)
        root, digest = snapshot_source(folder)
        log(f"source: a copy of {ROOT / 'nfsim'} (digest {digest}) for every target")
        envs, skipped = target_environments(targets, folder)
        for name, why in skipped.items():
            log(f"skipped target {name}: {why}")
        order = sorted(envs, key=lambda t: _START_ORDER.index(t) if t in _START_ORDER else len(_START_ORDER))
        for name in order:
            log(f"target {name}: " + (" ".join(f"{k}={v!r}" for k, v in envs[name].items()) or "(default)"))

        def one(name):
            res = run_target(name, envs[name], cases, quick, plant, folder, root, timeout)
            if "failed" not in res and not str(res["info"].get("nfsim_file", "")).startswith(str(root)):
                res["setup_problem"] = f"ran nfsim from {res['info'].get('nfsim_file')}, not the copy in {root}"
            log(f"  {name}: " + (f"FAILED ({res['failed'][:300]})" if "failed" in res else
                                 f"{res['wall_s']} s (import {res['import_s']} s, cases {res['total_s']} s)"))
            return name, res

        with ThreadPoolExecutor(max_workers=min(max(1, jobs), 2)) as pool:  # 2 cores here: never more than 2
            results = dict(pool.map(one, order))
    results = {t: results[t] for t in targets if t in results}
    report = dict(results=results, skipped=skipped, cases=cases, targets=list(results), plant=plant, quick=quick,
                  source_digest=digest)
    failed = {t: r["failed"] for t, r in results.items() if "failed" in r}
    report["failed"] = failed
    report["setup_problems"] = check_setup(results)
    report["differences"] = compare(results) if "host" in results and "failed" not in results["host"] else {}
    report["errors"] = {}
    for target, res in results.items():
        for case, text in res.get("errors", {}).items():
            report["errors"].setdefault(case, {})[target] = _last_line(text)
    report["wall_s"] = round(time.perf_counter() - start, 1)
    return report


def print_report(report: dict, log=print, limit: int = 8) -> None:
    for target, why in report["failed"].items():
        log(f"target {target} FAILED: {why}")
    for line in report["setup_problems"]:
        log(f"SET-UP NOT VERIFIED: {line}")
    diffs = report["differences"]
    compared = [t for t in report["targets"] if t != "host" and t not in report["failed"]]
    all_cases = list(dict.fromkeys([*report["cases"], *([PLANT] if report["plant"] else [])]))
    for case in all_cases:
        per = diffs.get(case, {})
        for target, line in report["errors"].get(case, {}).items():
            log(f"{case}: FAILED under {target}: {line}")
        if not per and case in report["errors"]:
            continue
        if not per:
            log(f"{case}: same on {', '.join(['host', *compared])}")
            continue
        same = [t for t in compared if t not in per]
        log(f"{case}: differs from host under {', '.join(per)}" + (f" (same: {', '.join(same)})" if same else ""))
        for target, cols in per.items():
            log(f"    {target}: {_summarise(cols, limit)}")
    n = len(diffs)
    failed = f", {len(report['errors'])} failed" if report["errors"] else ""
    log(f"{n} of {len(all_cases)} case(s) differ{failed} across targets {', '.join(['host', *compared])}"
        + (f"; skipped: {', '.join(report['skipped'])}" if report["skipped"] else "")
        + f" ({report['wall_s']} s)")


def exit_status(report: dict) -> int:
    if report["failed"] or report["setup_problems"]:
        return 2
    return 1 if report["differences"] or report["errors"] else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", help="comma-separated case names (default: all; --list shows them)")
    p.add_argument("--targets", help=f"comma-separated targets (default: {','.join(TARGETS)}; host always runs)")
    p.add_argument("--json", metavar="PATH", help="write every target's hashes, probes, times and the differences")
    p.add_argument("--plant", action="store_true", help=f"add {PLANT}, a fastmath reduction that must differ")
    p.add_argument("--quick", action="store_true", help="shortened durations (QUICK_DURATIONS; what the test runs)")
    p.add_argument("--jobs", type=int, default=2, choices=(1, 2), help="subprocesses at a time (default 2, at most 2)")
    p.add_argument("--timeout", type=float, default=None, help="seconds per target's subprocess")
    p.add_argument("--verbose", action="store_true", help="list every differing column")
    p.add_argument("--list", action="store_true", help="list the cases and targets and exit")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        cases = [] if args.cases in (None, "", "none") else args.cases.split(",")
        return worker(cases, args.quick, args.plant, Path(args.out))
    if args.list:
        print("cases:", " ".join(case_names()))
        print("targets:", " ".join(TARGETS))
        return 0
    cases = None if args.cases is None else [c for c in args.cases.split(",") if c and c != "none"]
    targets = None if args.targets is None else [t for t in args.targets.split(",") if t]
    report = run(cases, targets, quick=args.quick, plant=args.plant, jobs=args.jobs, timeout=args.timeout)
    print_report(report, limit=10**6 if args.verbose else 8)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    return exit_status(report)


if __name__ == "__main__":
    sys.exit(main())
