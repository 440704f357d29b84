"""The phasor primitive of every compiled kernel: exp(-2 pi j c) without libm (chapter Sec. 2.2's e^{-jk r}).

:func:`cis2pi` gives (cos 2 pi c, sin 2 pi c) for a phase already reduced to c in [-1/2, 1/2]
cycles, by quarter-angle Taylor polynomials (errors < 1e-11) and two double-angle steps. It calls
no libm function, so the loops that inline it (the per-TTI gain, the burst channel, the sweep's
projections and scan, the bench's floor) vectorise. :func:`phasors` applies it to an array:
e.g. a focusing vector exp(-jk r) = ``phasors(r / lambda)``, within ~1e-11 of numpy's ``exp``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["cis2pi", "phasors"]


@numba.njit(inline="always", fastmath=True, cache=True)
def cis2pi(cyc):  # pragma: no cover - compiled by numba, inlined into the kernels
    """(cos 2 pi c, sin 2 pi c) for c in [-1/2, 1/2]: quarter-angle Taylor polynomials and two double-angle steps."""
    y = cyc * 1.5707963267948966  # (2 pi c) / 4, in [-pi/4, pi/4]
    y2 = y * y
    sn = y * (1.0 + y2 * (-1.6666666666666666e-01 + y2 * (8.3333333333333333e-03 + y2 * (
        -1.9841269841269841e-04 + y2 * (2.7557319223985891e-06 + y2 * -2.5052108385441720e-08)))))
    cs = 1.0 + y2 * (-0.5 + y2 * (4.1666666666666667e-02 + y2 * (-1.3888888888888889e-03 + y2 * (
        2.4801587301587302e-05 + y2 * (-2.7557319223985891e-07 + y2 * 2.0876756987868099e-09)))))
    s2 = 2.0 * sn * cs
    c2 = cs * cs - sn * sn
    return c2 * c2 - s2 * s2, 2.0 * s2 * c2


@numba.njit(fastmath=True, cache=True, nogil=True)
def _phasors_kernel(cycles, out):  # pragma: no cover - compiled by numba
    """out = exp(-2 pi j cycles) for float64 cycles (e.g. distance / lambda), reduced then :func:`cis2pi`."""
    flat_c = cycles.ravel()
    flat_o = out.ravel()
    for i in range(flat_c.shape[0]):
        cyc = flat_c[i]
        cyc -= np.floor(cyc + 0.5)
        re, im = cis2pi(cyc)
        flat_o[i] = complex(re, -im)


def phasors(cycles) -> np.ndarray:
    """exp(-2 pi j cycles) as complex128, e.g. a focusing vector exp(-jk r) = phasors(r / lambda).

    ~1 ns per value instead of numpy's ~35, within ~1e-11 of numpy's ``exp`` (tests/test_channel.py).
    """
    cycles = np.ascontiguousarray(cycles, dtype=np.float64)
    out = np.empty(cycles.shape, dtype=np.complex128)
    _phasors_kernel(cycles, out)
    return out
