"""A bracketing root finder in plain Python floats: Brent's method, the same iterates on every machine.

scipy's ``brentq`` is C code, and a compiler may contract its interpolation's multiply-adds into
fused ones on some platforms (GCC does by default where the CPU has FMA, e.g. on aarch64): its
iterates, and so the root's last bits, would then follow the platform. CPython rounds every float
operation on its own, so this transcription of Brent's algorithm (R. P. Brent, *Algorithms for
Minimization without Derivatives*, 1973, ch. 4: the ``zero`` procedure) gives the same root
everywhere. The roots that fix a run's numbers (a_kappa, zeta_kappa) are found with it.
"""

from __future__ import annotations

import math

from .._validate import NfsimValueError

__all__ = ["brent"]

_EPS = 2.0**-52


def brent(f, a: float, b: float, *, xtol: float = 1e-12, rtol: float = 4 * _EPS, maxiter: int = 200) -> float:
    """A root of ``f`` in the bracket [a, b] (f(a) and f(b) of opposite signs, or one of them 0), within
    ``xtol + rtol |x|``: inverse quadratic interpolation, secant steps and bisection (Brent 1973, ch. 4).

    Raises ValueError if f(a) and f(b) have the same sign.
    """
    a, b = float(a), float(b)
    fa, fb = float(f(a)), float(f(b))
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0.0) == (fb > 0.0):
        raise NfsimValueError(f"'f' must change sign on the bracket (got f({a!r}) = {fa!r}, f({b!r}) = {fb!r})")
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        if (fb > 0.0) == (fc > 0.0):  # keep the root between b and c
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):  # b is the best estimate
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2.0 * rtol * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # secant
                p = 2.0 * m * s
                q = 1.0 - s
            else:  # inverse quadratic interpolation
                q = fa / fc
                r = fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m  # bisection
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = float(f(b))
    return b
