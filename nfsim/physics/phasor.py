"""The phasor primitive of every compiled kernel: exp(-2 pi j c) without libm (chapter Sec. 2.2's e^{-jk r}).

:func:`cis2pi` gives (cos 2 pi c, sin 2 pi c) for a phase already reduced to c in [-1/2, 1/2]
cycles: the quarter angle y = pi c / 2, near-minimax polynomials for sin y (degree 11) and cos y
(degree 10) on [-pi/4, pi/4] (coefficients fitted by Chebyshev approximation at 40 digits with
mpmath), then two double-angle steps. Every multiply-add is an explicit :func:`fma`, so the
result is the same bits on every CPU and compilation target (docs/architecture.md, "Numbers
that do not depend on the machine"); the complex error is below 4e-12 (tests/test_channel.py).
:func:`reduce_cycles` is the exact reduction c - rint(c) of any phase in cycles, and
:func:`phasors` applies both to an array: e.g. a focusing vector exp(-jk r) = ``phasors(r / lambda)``.
"""

from __future__ import annotations

import numba
import numpy as np

from .fmath import fma, rint

__all__ = ["cis2pi", "reduce_cycles", "phasors"]

# sin y = y + y t (S1 + t (S2 + t (S3 + t (S4 + t S5)))), t = y^2, |y| <= pi/4: error 1.3e-14
_S1, _S2, _S3, _S4, _S5 = (-0.16666666666663885, 0.008333333331079223, -0.00019841266916985966,
                           2.755599092956532e-06, -2.4805636241834762e-08)
# cos y = 1 + t (-1/2 + t (C2 + t (C3 + t (C4 + t C5)))): error 8.9e-13
_C2, _C3, _C4, _C5 = 0.0416666666643212, -0.001388888767201679, 2.480060037715673e-05, -2.730095920390147e-07


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cis2pi(cyc):  # pragma: no cover - compiled by numba, inlined into the kernels
    """(cos 2 pi c, sin 2 pi c) for c in [-1/2, 1/2]: quarter-angle polynomials and two double-angle steps."""
    y = cyc * 1.5707963267948966  # (2 pi c) / 4, in [-pi/4, pi/4]
    t = y * y
    sn = fma(y * t, fma(t, fma(t, fma(t, fma(t, _S5, _S4), _S3), _S2), _S1), y)
    cs = fma(t, fma(t, fma(t, fma(t, fma(t, _C5, _C4), _C3), _C2), -0.5), 1.0)
    s2 = (sn + sn) * cs
    c2 = fma(cs, cs, -(sn * sn))
    return fma(c2, c2, -(s2 * s2)), (s2 + s2) * c2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reduce_cycles(cyc):  # pragma: no cover - compiled by numba, inlined into the kernels
    """c - rint(c): a phase in cycles reduced to [-1/2, 1/2], exactly (|c| < 2^52)."""
    return cyc - rint(cyc)


@numba.njit(cache=True, nogil=True)
def _phasors_kernel(cycles, out):  # pragma: no cover - compiled by numba
    """out = exp(-2 pi j cycles) for float64 cycles (e.g. distance / lambda), reduced then :func:`cis2pi`."""
    flat_c = cycles.ravel()
    flat_o = out.ravel()
    for i in range(flat_c.shape[0]):
        re, im = cis2pi(reduce_cycles(flat_c[i]))
        flat_o[i] = complex(re, -im)


def phasors(cycles) -> np.ndarray:
    """exp(-2 pi j cycles) as complex128, e.g. a focusing vector exp(-jk r) = phasors(r / lambda).

    ~1 ns per value instead of numpy's ~35, within 4e-12 of numpy's ``exp`` and the same bits on
    every machine (tests/test_channel.py).
    """
    cycles = np.ascontiguousarray(cycles, dtype=np.float64)
    out = np.empty(cycles.shape, dtype=np.complex128)
    _phasors_kernel(cycles, out)
    return out
