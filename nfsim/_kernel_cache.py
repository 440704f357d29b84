"""Kernels shipped compiled: a fresh install's first run loads them instead of compiling them.

numba compiles nfsim's ~130 kernels on first use, ~25 s on a laptop-class core. nfsim ships numba's
own on-disk cache of the kernels its main commands use (``nfsim/_kernels/<python>.xz``, built by
``tools/kernel_cache.py``), compiled for LLVM's ``haswell`` target: x86-64 with AVX2 and FMA. On
the first import with a fresh cache folder (nfsim's own, :mod:`nfsim._numba_env`), its entries are
written into that folder, keyed to this host's target, when all of these hold:

- the host is x86-64 with every instruction-set feature the ``haswell`` target may use
  (:data:`HASWELL_FEATURES`), and without AVX-512F, where numba's native 512-bit code is the faster
  one (``NFSIM_SHIPPED_KERNELS=1`` ships them there too);
- the user chose neither numba's cache folder nor its target (``NUMBA_CACHE_DIR``,
  ``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``);
- Python, numba, llvmlite and numpy are the versions the archive was built with;
- every source file the shipped kernels are compiled from (each file defining one, and each nfsim
  module a kernel reads a name from) is byte for byte the one they were built from. numba itself
  checks only a kernel's own file; a callee from another file is compiled into its caller.

Otherwise nothing is written and numba compiles on first use, as it would without the archive.
Either way the numbers are the same: nfsim's kernels give the same bits under every target
(docs/architecture.md, "Numbers that do not depend on the machine"), which the test suite checks
for the shipped code too. ``NFSIM_SHIPPED_KERNELS=0`` turns the shipped kernels off.
"""

from __future__ import annotations

import hashlib
import lzma
import os
import pickle
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
ARCHIVE_DIR = ROOT / "_kernels"
MARKER = ".nfsim-shipped-kernels"  # in a cache folder: its seeding was decided (the text says how)
BUILD_TARGET = ("haswell", "")  # NUMBA_CPU_NAME, NUMBA_CPU_FEATURES the archive is compiled with
# The ISA features of LLVM's haswell processor (X86.td: ProcessorFeatures::HSWFeatures and those it
# extends); the host must have each for haswell code to run on it.
HASWELL_FEATURES = frozenset(
    "64bit cmov cx8 fxsr mmx sse sse2 sse3 ssse3 sse4.1 sse4.2 cx16 sahf popcnt pclmul avx xsave xsaveopt "
    "f16c fsgsbase rdrnd avx2 bmi bmi2 fma invpcid lzcnt movbe".split())
VERSIONED = ("numba", "llvmlite", "numpy")


def archive_path() -> Path:
    """The archive for this Python (``cpython-311.xz``...)."""
    return ARCHIVE_DIR / f"{sys.implementation.cache_tag}.xz"


def file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def versions() -> dict[str, str]:
    from importlib.metadata import version

    return {dist: version(dist) for dist in VERSIONED}


def load_archive(path: Path | None = None) -> dict:
    """The archive: ``{"manifest": {...}, "files": {"physics/x.nbi": bytes, ...}}``."""
    with lzma.open(path or archive_path(), "rb") as fh:
        return pickle.load(fh)


def stale_sources(manifest: dict) -> list[str]:
    """The archive's source files (package-relative) that differ from, or are missing in, this tree."""
    stale = []
    for rel, digest in sorted(manifest["sources"].items()):
        path = ROOT / rel
        if not path.is_file() or file_hash(path) != digest:
            stale.append(rel)
    return stale


def host_refusal(user_target: bool) -> str | None:
    """Why this host must not load the haswell code, or None."""
    mode = os.environ.get("NFSIM_SHIPPED_KERNELS", "auto")
    if mode == "0":
        return "turned off (NFSIM_SHIPPED_KERNELS=0)"
    if user_target:
        return "numba's target chosen by the user (NUMBA_CPU_NAME / NUMBA_CPU_FEATURES)"
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return f"not x86-64 ({platform.machine()})"
    import llvmlite.binding as llvm

    have = {name for name, on in llvm.get_host_cpu_features().items() if on}
    missing = sorted(HASWELL_FEATURES - have)
    if missing:
        return "the CPU lacks " + ", ".join(missing)
    if "avx512f" in have and mode != "1":
        return "AVX-512F: numba's native code is used (NFSIM_SHIPPED_KERNELS=1 ships the AVX2 code here too)"
    return None


def seed(cache_dir: Path, user_target: bool) -> str:
    """Write the shipped kernels into a fresh numba cache folder, once; returns what was decided.

    The decision is kept in the folder (:data:`MARKER`), so later imports cost one ``stat``. Entries
    numba has already written are left alone; each file is written whole (temporary name, then
    renamed), so a process that starts meanwhile sees either nothing or the complete file.
    """
    marker = cache_dir / MARKER
    if marker.exists():
        return marker.read_text().strip()
    try:
        reason = _seed(cache_dir, user_target)
    except Exception as exc:  # a damaged archive or an unwritable folder: compile as without one
        reason = f"not used: {type(exc).__name__}: {exc}"
    try:
        tmp = marker.with_name(f"{MARKER}.{os.getpid()}")
        tmp.write_text(reason + "\n")
        os.replace(tmp, marker)
    except OSError:
        pass
    return reason


def _seed(cache_dir: Path, user_target: bool) -> str:
    refusal = host_refusal(user_target)
    if refusal:
        return "not used: " + refusal
    path = archive_path()
    if not path.is_file():
        return f"not used: no archive for {sys.implementation.cache_tag}"
    archive = load_archive(path)
    manifest = archive["manifest"]
    if manifest["versions"] != versions():
        return f"not used: built with {manifest['versions']}, installed {versions()}"
    stale = stale_sources(manifest)
    if stale:
        return "not used: sources changed since it was built: " + ", ".join(stale)

    from numba.core.caching import _CacheLocator
    from numba.core.registry import cpu_target
    from numba.core.serialize import dumps

    host = cpu_target.target_context.codegen().magic_tuple()
    built = tuple(manifest["magic"])
    if host[0] != built[0]:
        return f"not used: built for {built[0]}, host {host[0]}"
    written = 0
    # data files first, so that no index names a file not yet there
    for rel in sorted(archive["files"], key=lambda r: r.endswith(".nbi")):
        blob = archive["files"][rel]
        folder, name = rel.rsplit("/", 1) if "/" in rel else ("", rel)
        subpath = _CacheLocator.get_suitable_cache_subpath(str(ROOT / folder / "x.py"))
        target = cache_dir / subpath / name
        if target.exists():
            continue
        if name.endswith(".nbi"):
            blob = _rekey(blob, built, host, dumps)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f"{name}.tmp.{os.getpid()}")
        tmp.write_bytes(blob)
        os.replace(tmp, target)
        written += 1
    return f"used: {written} files of {path.name} ({manifest['kernels']} kernels, built for {built[1]})"


def _rekey(blob: bytes, built: tuple, host: tuple, dumps) -> bytes:
    """A numba index (its version, then ``(source stamp, {(sig, target, code hashes): data file})``)
    with the build target's entries keyed to the host's target."""
    import io

    stream = io.BytesIO(blob)
    version = pickle.load(stream)
    stamp, overloads = pickle.loads(stream.read())
    overloads = {((key[0], host, *key[2:]) if tuple(key[1]) == built else key): value
                 for key, value in overloads.items()}
    out = io.BytesIO()
    pickle.dump(version, out, protocol=-1)
    out.write(dumps((stamp, overloads)))
    return out.getvalue()
