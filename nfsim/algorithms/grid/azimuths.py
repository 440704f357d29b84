"""The azimuth axis of the search grid: Algorithm 1, steps 1-8 (Sec. 4.2, Statement 2).

Decision regions in azimuth and the stepping rules of steps 5-6, for three kinds of axis:

* ``"closed"``: Delta(phi) = s / sin(phi), eq. (Dphi), symmetric;
* ``"exact"``: |cos(phi) - cos(phi -+ Delta^-+)| = s, the chapter's remedy (regions uniform in cos);
* ``"uniform"``: a fixed half-width (the benchmark grid).

s = zeta_delta lambda / (pi N_m d_m) is the change of cos(phi) at which the gain falls to delta
(:func:`nfsim.physics.angular.cos_step`). The stepping of steps 2-8 is one compiled loop
(:func:`azimuth_samples`), IEEE float64 and libm sin/cos/acos as Python's ``math`` module calls
them, without fastmath; ``tests/oracles.py`` holds the Python loop it is tested against, bit for bit.
The closed-form width is eq. (Dphi)'s one kernel (:func:`nfsim.physics.closed_forms.width_closed`).
The exact kind steps with libm's ``acos`` inside the compiled loop while its decision regions use
:func:`nfsim.physics.closed_forms.exact_limits` (numpy's ``arccos``, as :func:`nfsim.angular_limits`):
the two can differ in the last ulp, so consecutive exact regions meet to within ~1e-15 rad rather
than exactly (tests/test_grid.py checks them edge to edge within 1e-12).

Where the covering rule deviates from the published text (module docstring of
:mod:`nfsim.algorithms.grid.builders`): step 1's extent (``"circle"``: the tangent points) and
steps 5-6's spacing (``"contiguous"``: each region's lower edge meets the previous upper edge).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._validate import NfsimValueError
from ...physics.closed_forms import exact_limits, width_closed
from ...physics.fmath import acos as _acos, asin as _asin, cos as _cos, vcos

__all__ = ["AzimuthAxis", "azimuth_samples", "azimuth_extent", "COS_TOL"]

COS_TOL = 1e-12  # cos(phi) this close to -+1 counts as the side (an error of ~1.4e-6 rad in phi)
_KINDS = {"closed": 0, "exact": 1, "uniform": 2}
_PI = math.pi
_jit = numba.njit(cache=True, nogil=True)


@_jit
def _lower_edge(p, s):  # pragma: no cover - compiled
    """The closed-form lower edge phi - Delta(phi) of eq. (Dphi), for phi in (0, pi)."""
    return p - width_closed(p, s)


@_jit
def solve_lower_edge(s, target, lo, hi):  # pragma: no cover - compiled
    """Root of phi - s / sin(phi) = target on [lo, hi] (increasing there): regula falsi alternating with bisection.

    A false-position step converges fast on these smooth edges; every other step bisects, so the
    bracket at least halves twice per three steps whatever the curvature.
    """
    flo, fhi = _lower_edge(lo, s) - target, _lower_edge(hi, s) - target
    if flo >= 0.0:
        return lo
    if fhi <= 0.0:
        return hi
    for it in range(200):
        x = hi - fhi * (hi - lo) / (fhi - flo) if it % 2 == 0 else 0.5 * (lo + hi)
        if not (lo < x and x < hi):
            x = 0.5 * (lo + hi)
        fx = _lower_edge(x, s) - target
        if fx == 0.0:
            return x
        if fx < 0.0:
            lo, flo = x, fx
        else:
            hi, fhi = x, fx
        if hi - lo <= 4e-16 * max(1.0, abs(hi)):
            break
    return lo if -flo <= fhi else hi


@_jit
def _clip(phi, lo_valid, hi_valid):  # pragma: no cover - compiled
    phi = phi if phi >= lo_valid else lo_valid
    return phi if phi <= hi_valid else hi_valid


@_jit
def _upper(kind, s, phi):  # pragma: no cover - compiled
    """The upper edge of the region of the sample at phi, clipped to pi."""
    if kind == 1:
        c = _cos(phi) - s
        return _PI if c <= -1.0 + COS_TOL else _acos(c)
    half = s if kind == 2 else width_closed(phi, s)  # inf at the sides: the edge is pi
    up = phi + half
    return up if up <= _PI else _PI


@_jit
def _next(kind, s, lo_valid, hi_valid, last, up, published):  # pragma: no cover - compiled
    """The next sample after ``last`` (whose upper edge is ``up``): steps 5-6 or the contiguous rule."""
    if published:  # phi_temp = phi + Delta(phi), phi' = phi_temp + Delta(phi_temp)
        if kind == 1:
            return _clip(_upper(kind, s, up), lo_valid, hi_valid) if up < _PI else hi_valid
        if kind == 2:
            return _clip(last + 2 * s, lo_valid, hi_valid)
        temp = last + width_closed(last, s)
        if temp >= _PI:
            return hi_valid
        return _clip(temp + width_closed(temp, s), lo_valid, hi_valid)
    # contiguous: the sample whose region's lower edge meets ``up``
    if kind == 1:
        c = _cos(up) - s
        return hi_valid if c <= -1.0 + s else _clip(_acos(c), lo_valid, hi_valid)
    if kind == 2:
        return _clip(up + s, lo_valid, hi_valid)
    # phi - s / sin(phi) is increasing on [lo_valid, hi_valid] (derivative 1 - x / tan x > 0 at the ends)
    if up >= _lower_edge(hi_valid, s):
        return hi_valid
    if up <= 0.0:
        return lo_valid
    return solve_lower_edge(s, up, lo_valid, hi_valid)


@_jit
def step_azimuths(kind, s, lo_valid, hi_valid, phi_lo, phi_hi, published, max_samples):  # pragma: no cover
    """Steps 2-8; returns max_samples + 1 azimuths when there would be more (the caller refuses)."""
    out = np.empty(16)
    out[0] = _clip(phi_lo, lo_valid, hi_valid)
    n = 1
    while True:
        last = out[n - 1]
        up = _upper(kind, s, last)
        if up > phi_hi or up >= _PI or last >= hi_valid:
            break
        # the published step of the exact kind steps from upper(last), which is ``up``
        nxt = _next(kind, s, lo_valid, hi_valid, last, up, published)
        if not nxt > last:  # cannot happen with finite widths; guards an endless loop
            break
        if n == out.size:
            grown = np.empty(2 * n)
            for j in range(n):
                grown[j] = out[j]
            out = grown
        out[n] = nxt
        n += 1
        if n > max_samples:
            break
    res = np.empty(n)
    for j in range(n):
        res[j] = out[j]
    return res


@_jit
def snap_edge(v):  # pragma: no cover - compiled
    """The last ulps of an edge onto the sides 0 and pi (lo_valid / hi_valid are built to touch them)."""
    if v <= 1e-12:
        return 0.0
    return _PI if v >= _PI - 1e-12 else v


@_jit
def closed_regions(phis, step, out):  # pragma: no cover - compiled
    """[phi -+ Delta(phi)] of eq. (Dphi) (inf at the sides), snapped onto [0, pi]."""
    for j in range(phis.shape[0]):
        p = phis[j]
        w = width_closed(p, step)
        out[j, 0] = snap_edge(p - w)
        out[j, 1] = snap_edge(p + w)


class AzimuthAxis:
    """Decision regions in azimuth and the stepping of steps 2-8 for one kind of axis (module docstring).

    Parameters
    ----------
    kind : {"closed", "exact", "uniform"}
    step : float
        s, the cos(phi) step of the kappa/delta limit ("closed", "exact"), or the fixed half-width
        Dphi [rad] ("uniform").

    ``lo_valid`` / ``hi_valid`` bound the samples: the samples whose regions reach the sides 0 and pi.
    """

    def __init__(self, kind: str, step: float) -> None:
        self.kind, self.s = kind, float(step)
        self.code = _KINDS[kind]
        if kind == "uniform":
            half = min(self.s, np.pi / 2)
            self.lo_valid, self.hi_valid = half, np.pi - half
        elif kind == "exact":
            # the sample whose region's lower edge is phi = 0: cos(phi) + s = 1
            lo = _acos(1.0 - self.s) if self.s < 1.0 else np.pi / 2
            self.lo_valid, self.hi_valid = lo, np.pi - lo
        else:
            # phi - s / sin(phi) = 0 has one root in (0, pi/2] iff s <= pi/2
            lo = np.pi / 2
            if self.s < np.pi / 2:
                lo = float(solve_lower_edge(self.s, 0.0, 1e-300, np.pi / 2))
            self.lo_valid, self.hi_valid = lo, np.pi - lo

    def regions(self, phis: np.ndarray) -> np.ndarray:
        """Decision regions [phi - Delta^-, phi + Delta^+] of the samples, shape (S_phi, 2), clipped to [0, pi]."""
        phis = np.asarray(phis, dtype=float)
        reg = np.empty((phis.size, 2))
        if self.kind == "closed":
            closed_regions(phis, self.s, reg)
            return reg
        if self.kind == "exact":
            minus, plus = exact_limits(phis, self.s)
            np.subtract(phis, minus, out=reg[:, 0])
            np.add(phis, plus, out=reg[:, 1])
            # arccos near -+1 turns an ulp of cos into ~1e-8 rad: decide "reaches the side" in cos
            c = vcos(phis)
            reg[c + self.s >= 1.0 - COS_TOL, 0] = 0.0
            reg[c - self.s <= -1.0 + COS_TOL, 1] = np.pi
        else:
            np.subtract(phis, self.s, out=reg[:, 0])
            np.add(phis, self.s, out=reg[:, 1])
        reg[reg <= 1e-12] = 0.0
        reg[reg >= np.pi - 1e-12] = np.pi
        return reg


def azimuth_samples(axis: AzimuthAxis, phi_lo: float, phi_hi: float, spacing: str, max_samples: int) -> np.ndarray:
    """Steps 2-8: azimuths from phi_lo while the last region's upper edge is <= phi_hi (and < pi).

    ``spacing`` is ``"published"`` (steps 5-6) or ``"contiguous"`` (edge to edge).
    """
    phis = step_azimuths(axis.code, axis.s, axis.lo_valid, axis.hi_valid, float(phi_lo), float(phi_hi),
                          spacing == "published", max_samples)
    if phis.size > max_samples:
        raise NfsimValueError(
            f"'delta' must give at most max_points = {max_samples} grid samples "
            f"(got more than {max_samples} azimuths)"
        )
    return phis


def azimuth_extent(r_hat: float, phi_hat: float, radius: float, extent: str) -> tuple[float, float]:
    """Step 1 clipped to [0, pi]: the azimuths the circle C([r_hat, phi_hat], radius) can reach.

    ``extent="circle"``: arcsin(c / r_hat), the tangent points; ``"published"``: arccos(1 - c^2 / (2 r_hat^2)).
    A circle that contains the origin (c >= r_hat) reaches every azimuth.
    """
    return extent_kernel(float(r_hat), float(phi_hat), float(radius), extent == "circle")


@_jit
def extent_kernel(r_hat, phi_hat, radius, circle):  # pragma: no cover - compiled
    """:func:`azimuth_extent` (``circle``: the tangent points) with libm's asin/acos, for the grid's compiled call too."""
    if radius >= r_hat:
        return 0.0, _PI  # the circle contains the origin: every azimuth
    if circle:
        half = _asin(radius / r_hat)  # tangent points
    else:
        half = _acos(min(max(1.0 - radius * radius / (2 * r_hat * r_hat), -1.0), 1.0))
    return max(phi_hat - half, 0.0), min(phi_hat + half, _PI)
