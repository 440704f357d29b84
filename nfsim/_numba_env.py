"""Let LLVM use full-width (512-bit) vectors in nfsim's compiled loops on CPUs with AVX-512.

LLVM tunes recent Intel cores to prefer 256-bit vectors (the "prefer-256-bit" tuning flag), so
numba's loops use ymm registers even where zmm exist. nfsim's hot loops (sqrt, then a
sin/cos polynomial, then sums, over the N elements) run ~25 % faster with zmm here
(docs/performance.md, tools/bench.py). numba reads NUMBA_CPU_FEATURES once, when it is first
imported, and keys its on-disk cache on it, so this runs before any nfsim module imports numba.
Nothing changes if the user set NUMBA_CPU_FEATURES, if numba was imported before nfsim, if
NFSIM_PREFER_256_BIT is set, or if the CPU lacks AVX-512F. The results are the same to rounding
(a wider vector sums in another order).
"""

from __future__ import annotations

import os
import sys


def _prefer_full_width() -> None:
    if "NUMBA_CPU_FEATURES" in os.environ or "numba" in sys.modules or os.environ.get("NFSIM_PREFER_256_BIT"):
        return
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - llvmlite missing or unable to query the host
        return
    if "+avx512f" in features.split(","):
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"


_prefer_full_width()
