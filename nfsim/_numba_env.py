"""numba's environment, set before any nfsim module imports numba: its on-disk cache and its vector width.

**The cache.** numba keys a cached kernel on its own source file only: a kernel whose callee in
another module changed (say ``closed_forms.width_closed`` inlined into ``builders.grid_kernel``)
is loaded from the cache with the old callee inside. So, unless the user set
``NUMBA_CACHE_DIR``, nfsim's kernels are cached under ``$XDG_CACHE_HOME/nfsim/numba/<key>``
(``~/.cache`` by default), the key a hash of every nfsim source file and the Python, numpy and
numba versions: any change to nfsim gets a fresh cache, and processes of one installation (Dask
workers, tests in subprocesses) share theirs. The eight newest caches are kept. If the folder
cannot be created, numba's own default (``__pycache__`` beside the sources) is left alone.

**Shipped kernels.** A fresh cache folder of nfsim's own is first filled with the kernels shipped
compiled in the package, where this host can run them (:mod:`nfsim._kernel_cache`), so a fresh
install's first run does not spend ~25 s compiling.

**The vector width.** LLVM tunes recent Intel cores to prefer 256-bit vectors ("prefer-256-bit"),
so numba's loops use ymm registers even where zmm exist; nfsim's element loops run ~25 % faster
with zmm (docs/performance.md). On CPUs with AVX-512F this turns that tuning off, unless the user
set ``NUMBA_CPU_FEATURES``, ``NUMBA_CPU_NAME`` (a named target keeps its own features) or
``NFSIM_PREFER_256_BIT``, or numba was imported before nfsim. The
width changes no number: nfsim's loops reduce in a fixed order whatever the width
(docs/architecture.md, "Numbers that do not depend on the machine").
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from pathlib import Path

_KEEP = 8  # caches of other versions kept beside the current one


def _source_key() -> str:
    """A hash of nfsim's sources (names and bytes) and of the versions numba's code depends on."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    try:
        from importlib.metadata import version

        for dist in ("numpy", "numba", "llvmlite"):
            h.update(f"{dist}={version(dist)}".encode())
    except Exception:  # pragma: no cover - metadata missing: the sources alone
        pass
    h.update(sys.version.encode())
    return h.hexdigest()[:16]


def _set_cache_dir() -> Path | None:
    """nfsim's own cache folder, set as ``NUMBA_CACHE_DIR``; None where the user's or numba's is used."""
    if "NUMBA_CACHE_DIR" in os.environ or "numba" in sys.modules:
        return None
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nfsim" / "numba"
    try:
        target = base / _source_key()
        target.mkdir(parents=True, exist_ok=True)
        if not os.access(target, os.W_OK):
            return None
        others = sorted((p for p in base.iterdir() if p.is_dir() and p != target), key=lambda p: p.stat().st_mtime)
        for old in others[:max(0, len(others) - _KEEP)]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    return target


def _prefer_full_width() -> None:
    # a target the user named (NUMBA_CPU_NAME=generic, haswell...) gets its own features, not this host's
    if ("NUMBA_CPU_FEATURES" in os.environ or "NUMBA_CPU_NAME" in os.environ or "numba" in sys.modules
            or os.environ.get("NFSIM_PREFER_256_BIT")):
        return
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - llvmlite missing or unable to query the host
        return
    if "+avx512f" in features.split(","):
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"


# what became of the shipped kernels: "used: ..." or "not used: why"
shipped_kernels = "not used: numba's cache folder is not nfsim's (NUMBA_CACHE_DIR set, or numba imported first)"
_own_cache = _set_cache_dir()
_user_target = "NUMBA_CPU_NAME" in os.environ or "NUMBA_CPU_FEATURES" in os.environ
_prefer_full_width()
if _own_cache is not None:
    from ._kernel_cache import seed as _seed

    shipped_kernels = _seed(_own_cache, _user_target)
