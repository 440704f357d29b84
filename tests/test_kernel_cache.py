"""The kernels shipped compiled (nfsim._kernel_cache, tools/kernel_cache.py): the archive fits today's
sources, a fresh cache folder is filled with it only where its code may run, and then nothing compiles.

That the shipped code gives the same bits as code compiled on the host is tests/test_portability.py's
``shipped`` target.
"""

from __future__ import annotations

import importlib.util
import io
import json
import lzma
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from nfsim import _kernel_cache as kc

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("kernel_cache_tool", ROOT / "tools" / "kernel_cache.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TOOL = _tool()
REFUSAL = kc.host_refusal(False) if kc.archive_path().is_file() else "no archive"


def _clean_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "NFSIM_"))}
    env.update(extra)
    return env


def test_the_archive_fits_the_sources():
    """A kernel's sources (its file, its callees' and constants' files) changed without a rebuilt
    archive: a fresh install would compile again. Rebuild: python tools/kernel_cache.py."""
    assert TOOL.check() == [], "\n".join(TOOL.check())


def test_the_check_names_a_changed_source_and_a_new_dependency(tmp_path):
    archive = kc.load_archive()
    manifest = archive["manifest"]
    changed = dict(manifest, sources={**manifest["sources"], "physics/phasor.py": "0" * 64})
    changed["sources"].pop("physics/fmath.py")
    path = tmp_path / "a.xz"
    with lzma.open(path, "wb") as fh:
        pickle.dump({"manifest": changed, "files": {}}, fh)
    problems = TOOL.check(path)
    assert "physics/phasor.py changed" in problems
    assert "physics/fmath.py: a shipped kernel now reads a name from it" in problems


def test_dependencies_follow_imported_names_to_their_defining_file():
    # closed_forms' kernels call fmath's sin/vacos/vcos (imported by name); phasor's call fmath's fma
    assert TOOL.dependencies({"physics/closed_forms.py"}) == {"physics/closed_forms.py", "physics/fmath.py"}
    assert "physics/fmath.py" in TOOL.dependencies({"physics/phasor.py"})
    # only the names the kernels read count: codebook's Python also uses _validate, dma and draws
    assert TOOL.dependencies({"algorithms/codebook.py"}) == {"algorithms/codebook.py", "physics/phasor.py",
                                                            "physics/fmath.py"}
    # a name re-exported by a package is followed to the file that defines it
    assert TOOL._origin("nfsim.algorithms.codebook", "phasors", set()) == "physics/phasor.py"
    assert TOOL._origin("nfsim.algorithms.codebook", "DMA", set()) == "physics/dma.py"
    assert TOOL._origin("nfsim.algorithms.codebook", "np", set()) is None


@pytest.mark.skipif(REFUSAL is not None, reason=f"the shipped kernels are not used here: {REFUSAL}")
def test_a_fresh_install_loads_the_shipped_kernels_and_compiles_nothing(tmp_path):
    script = """
import json, time, nfsim
from numba.core import event
from nfsim.sim.commands import CompileClock
with CompileClock() as clock:
    run = nfsim.simulate(nfsim.LinkConfig(scheme="adaptive", r0=25.0, duration=0.2), seed=3)
print(json.dumps({"shipped": nfsim._numba_env.shipped_kernels, "compile_s": clock.seconds,
                  "gain": float(run.summary["mean_gain"])}))
"""
    out = subprocess.run([sys.executable, "-c", script], env=_clean_env(XDG_CACHE_HOME=str(tmp_path)),
                         capture_output=True, text=True, check=True, cwd=tmp_path)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["shipped"].startswith("used: "), got
    assert got["compile_s"] < 0.05, got  # loads only (a compilation of the smallest kernel takes ~40 ms)
    (cache,) = (tmp_path / "nfsim" / "numba").iterdir()
    assert (cache / kc.MARKER).read_text().startswith("used: ")


def test_the_decision_is_kept_and_not_redone(tmp_path):
    (tmp_path / kc.MARKER).write_text("not used: planted\n")
    assert kc.seed(tmp_path, False) == "not used: planted"
    assert sorted(p.name for p in tmp_path.iterdir()) == [kc.MARKER]


@pytest.mark.parametrize("setting, user_target, want", [
    ({"NFSIM_SHIPPED_KERNELS": "0"}, False, "turned off"),
    ({}, True, "target chosen by the user"),
])
def test_not_used_when_turned_off_or_the_user_chose_the_target(tmp_path, monkeypatch, setting, user_target, want):
    for k, v in setting.items():
        monkeypatch.setenv(k, v)
    reason = kc.seed(tmp_path, user_target)
    assert reason.startswith("not used: ") and want in reason
    assert [p.name for p in tmp_path.iterdir()] == [kc.MARKER]


def test_not_used_off_x86_64_or_without_haswell_features(tmp_path, monkeypatch):
    import llvmlite.binding as llvm

    monkeypatch.delenv("NFSIM_SHIPPED_KERNELS", raising=False)
    monkeypatch.setattr(kc.platform, "machine", lambda: "aarch64")
    assert kc.host_refusal(False) == "not x86-64 (aarch64)"
    monkeypatch.setattr(kc.platform, "machine", lambda: "x86_64")
    features = {name: True for name in kc.HASWELL_FEATURES}
    monkeypatch.setattr(llvm, "get_host_cpu_features", lambda: {**features, "fma": False, "avx2": False})
    assert kc.host_refusal(False) == "the CPU lacks avx2, fma"
    monkeypatch.setattr(llvm, "get_host_cpu_features", lambda: {**features, "avx512f": True})
    assert kc.host_refusal(False).startswith("AVX-512F")
    monkeypatch.setenv("NFSIM_SHIPPED_KERNELS", "1")
    assert kc.host_refusal(False) is None
    monkeypatch.setattr(llvm, "get_host_cpu_features", lambda: features)
    monkeypatch.delenv("NFSIM_SHIPPED_KERNELS")
    assert kc.host_refusal(False) is None


def _planted_archive(tmp_path, monkeypatch, **manifest_changes):
    archive = kc.load_archive()
    archive["manifest"] = {**archive["manifest"], **manifest_changes}
    path = tmp_path / "archive" / kc.archive_path().name
    path.parent.mkdir(parents=True)
    with lzma.open(path, "wb") as fh:
        pickle.dump(archive, fh)
    monkeypatch.setattr(kc, "archive_path", lambda: path)
    monkeypatch.setattr(kc, "host_refusal", lambda user_target: None)
    cache = tmp_path / "cache"
    cache.mkdir()
    return cache


def test_not_used_when_a_source_or_a_version_differs(tmp_path, monkeypatch):
    sources = dict(kc.load_archive()["manifest"]["sources"], **{"physics/fmath.py": "0" * 64})
    cache = _planted_archive(tmp_path / "source", monkeypatch, sources=sources)
    assert kc.seed(cache, False) == "not used: sources changed since it was built: physics/fmath.py"
    assert [p.name for p in cache.iterdir()] == [kc.MARKER]
    cache = _planted_archive(tmp_path / "version", monkeypatch, versions={**kc.versions(), "numba": "0.1"})
    assert kc.seed(cache, False).startswith("not used: built with ")
    assert [p.name for p in cache.iterdir()] == [kc.MARKER]


def test_a_damaged_archive_is_not_used(tmp_path, monkeypatch):
    path = tmp_path / "bad.xz"
    path.write_bytes(b"not an archive")
    monkeypatch.setattr(kc, "archive_path", lambda: path)
    monkeypatch.setattr(kc, "host_refusal", lambda user_target: None)
    reason = kc.seed(tmp_path, False)
    assert reason.startswith("not used: LZMAError"), reason
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([kc.MARKER, "bad.xz"])


def test_seeding_writes_every_file_and_keys_the_indices_to_the_host(tmp_path, monkeypatch):
    from numba.core.caching import _CacheLocator
    from numba.core.registry import cpu_target

    cache = _planted_archive(tmp_path, monkeypatch)
    archive = kc.load_archive()
    reason = kc.seed(cache, False)
    assert reason.startswith(f"used: {len(archive['files'])} files"), reason
    host = cpu_target.target_context.codegen().magic_tuple()
    rel = next(r for r in archive["files"] if r.startswith("physics/fmath.") and r.endswith(".nbi"))
    target = cache / _CacheLocator.get_suitable_cache_subpath(str(kc.ROOT / "physics" / "x.py")) / rel.split("/")[1]
    stream = io.BytesIO(target.read_bytes())
    assert pickle.load(stream) == pickle.load(io.BytesIO(archive["files"][rel]))  # numba's version
    stamp, overloads = pickle.loads(stream.read())
    shipped = TOOL._overloads(archive["files"][rel])
    assert [(k[0], k[2]) for k in overloads] == [(k[0], k[2]) for k in shipped]
    assert {k[1] for k in overloads} == {host} and list(overloads.values()) == list(shipped.values())
    # an entry numba has already written is left alone
    for written in cache.rglob("*.nb?"):
        written.unlink()
    target.write_bytes(b"numba's own")
    (cache / kc.MARKER).unlink()
    assert kc.seed(cache, False).startswith(f"used: {len(archive['files']) - 1} files")
    assert target.read_bytes() == b"numba's own"


def test_a_named_target_keeps_its_own_features_and_an_avx512_host_its_full_width(tmp_path):
    # nfsim lets LLVM use 512-bit vectors on AVX-512 hosts by setting NUMBA_CPU_FEATURES to the host's; with a
    # target named (NUMBA_CPU_NAME=generic) those features would turn generic code into the host's (FMA, zmm)
    import llvmlite.binding as llvm

    script = "import os, nfsim; print(os.environ.get('NUMBA_CPU_FEATURES', 'unset'))"
    named = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                           env=_clean_env(XDG_CACHE_HOME=str(tmp_path), NUMBA_CPU_NAME="generic"))
    assert named.stdout.strip() == "unset"
    host = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                          env=_clean_env(XDG_CACHE_HOME=str(tmp_path)))
    if "+avx512f" in llvm.get_host_cpu_features().flatten().split(","):
        assert host.stdout.strip().endswith(",-prefer-256-bit")
    else:
        assert host.stdout.strip() == "unset"
