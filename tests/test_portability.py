"""Portability: every number is the same on every CPU (tools/portability.py), and the check can fail.

The harness runs each case (every ``tools/fingerprint.py`` case with --quick's short durations,
two 3-UE cells, a tiny study's aggregate) in one subprocess per target: ``host``, ``haswell``,
``generic`` (x86-64 baseline: numba without FMA/AVX, numpy's dispatch off, glibc's SSE2 libm,
OpenBLAS's Prescott kernels), ``libm+1ulp`` (libm's transcendental functions moved one ulp by an
LD_PRELOAD shim) and ``skylake-avx512`` where this CPU has AVX-512F, each with its own fresh
numba cache, and compares every column's hash with host's.

The harness runs once for the module with the planted fastmath reduction added (~3.7 CPU-minutes:
numba's cold compiles in four fresh caches, ~35-45 s each, and the generic target's kernels, ~100x
slower than host's; measured 4m55s wall while other jobs shared the 2 cores, ~2.5 min expected on
idle ones), and once more with the plant alone on host and generic (~6 s). The cases' own durations
run in the ``slow`` variant (10-17 min, generic most of it). Expected to fail (a) until nfsim's
numerics are machine-independent; (b) shows the check can fail.
"""

import importlib.util
import json
import platform
import shutil
from pathlib import Path

import pytest

# the harness's targets are x86-64's (haswell, the x86-64 baseline, glibc's x86 hwcaps, OpenBLAS's x86
# kernels); elsewhere (aarch64) tests/test_fingerprints.py compares every case with the values recorded on
# x86-64 instead, and tests/test_fmath.py compares the host with its ISA's generic target
pytestmark = pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"),
                                reason=f"x86-64 compilation targets; this host is {platform.machine()}")

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("nfsim_portability", ROOT / "tools" / "portability.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TOOL = _tool()
PLANT = TOOL.PLANT
TARGETS = ["host", "haswell", "generic", "libm+1ulp", "shipped"] + (["skylake-avx512"] if TOOL.host_has_avx512f() else [])
TIMEOUT = 900  # s per target's subprocess: a hang fails the test instead of stalling CI


def _listing(report: dict, cases) -> str:
    lines = []
    for case in cases:
        for target, line in report["errors"].get(case, {}).items():
            lines.append(f"{case}: FAILED under {target}: {line}")
        for target, cols in report["differences"].get(case, {}).items():
            shown = ", ".join(cols[:6]) + (f", ... ({len(cols)} columns)" if len(cols) > 6 else "")
            lines.append(f"{case}: {target} differs from host in {shown}")
    return "\n".join(lines)


@pytest.fixture(scope="module")
def report():
    return TOOL.run(targets=TARGETS, quick=True, plant=True, timeout=TIMEOUT)


def test_every_target_ran_and_was_set_up_as_intended(report):
    assert report["failed"] == {}, report["failed"]
    # the probes: generic's libm, numpy dispatch, OpenBLAS and numba target switched; the shim moves
    # math.sin, np.sin and numba's math.sin by one ulp; haswell compiles for Haswell
    assert report["setup_problems"] == [], "\n".join(report["setup_problems"])
    expected_skips = set()
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        expected_skips.add("libm+1ulp")
    if TOOL.shipped_refusal():
        expected_skips.add("shipped")
    assert set(report["skipped"]) <= expected_skips | {"skylake-avx512"}, report["skipped"]
    assert set(report["results"]) == set(TARGETS) - set(report["skipped"])


def test_every_case_agrees_across_targets(report):
    """(a) Every fingerprint case, the cells and the study give the same bits under every target."""
    cases = report["cases"]
    scenes = {"scene_canyon"} if TOOL._scenes_available() else set()  # the rt extra (CI requires it)
    assert len(cases) >= 32 and {"cell_k3", "study_r0", "nr_200m", "nr_near_45m", "multi_bs_a3_coop",
                                 "multi_bs_sensing_predictive"} | scenes <= set(cases)
    bad = [c for c in cases if c in report["differences"] or c in report["errors"]]
    assert not bad, f"{len(bad)} of {len(cases)} cases depend on the CPU:\n" + _listing(report, bad)


def test_the_planted_width_dependent_reduction_is_caught(report):
    """(b) The fastmath sum differs between host and generic, in its own column only; its strict twin does not."""
    planted = report["differences"].get(PLANT, {})
    assert planted.get("generic") == ["values.fastmath"], planted
    assert all(cols == ["values.fastmath"] for cols in planted.values()), planted
    assert PLANT not in report["errors"]


def test_the_plant_alone_is_reported_and_nothing_else(tmp_path):
    """(b) With no other case, the harness reports exactly the planted case, between host and generic, and fails."""
    out = tmp_path / "plant.json"
    status = TOOL.main(["--cases", "none", "--targets", "host,generic", "--plant", "--json", str(out),
                        "--timeout", str(TIMEOUT)])
    got = json.loads(out.read_text())
    assert got["setup_problems"] == [] and got["failed"] == {} and got["errors"] == {}
    assert got["differences"] == {PLANT: {"generic": ["values.fastmath"]}}
    assert status == 1


@pytest.mark.slow
def test_every_case_agrees_across_targets_at_full_durations():
    """The bigger variant: fingerprint.py's own durations (and the cells' and study's), ~10 min here."""
    full = TOOL.run(targets=TARGETS, quick=False, timeout=3600)
    assert full["failed"] == {} and full["setup_problems"] == []
    bad = [c for c in full["cases"] if c in full["differences"] or c in full["errors"]]
    assert not bad, f"{len(bad)} of {len(full['cases'])} cases depend on the CPU:\n" + _listing(full, bad)
