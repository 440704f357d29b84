"""Slow Python references of the compiled fast paths (the oracles the tests compare them with, bit for bit).

Each function here is the straightforward Python or numpy form of a compiled kernel in nfsim; the
kernels are transcribed operation for operation (IEEE float64, nfsim.physics.fmath's elementary functions, no fastmath), so the two
must agree exactly. They live here, not in the package: the package keeps one formula per place.
"""

from __future__ import annotations

import math

import numpy as np

from nfsim.physics import fmath as fm

COS_TOL = 1e-12


# -- eq. (Dr), eq. (Dphi) and the exact azimuth limits in numpy (the public functions before issue 11) --------
def depth_numpy(r, r_lim):
    r, r_lim = np.broadcast_arrays(np.asarray(r, dtype=float), np.asarray(r_lim, dtype=float))
    with np.errstate(divide="ignore", over="ignore"):
        minus = r * r / (r_lim + r)
        plus = np.where(r < r_lim, r * r / np.where(r < r_lim, r_lim - r, 1.0), np.inf)
    return minus, plus


def width_numpy(phi, step):
    phi = np.asarray(phi, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        width = np.abs(step / fm.vsin(phi))
    return np.where(fm.vsin(phi) == 0, np.inf, width)


def coherence_python(r: float, phi: float, r_lim: float, step: float, angular: str = "closed") -> float:
    """The tracker's c_kappa before issue 11: floats, numpy's sin (and arccos for the exact limits)."""
    minus = r * r / (r_lim + r)
    if angular == "closed":
        sn = float(fm.vsin(phi))
        width = math.inf if sn == 0 else abs(step / sn)
    else:
        c = fm.vcos(np.asarray(phi, dtype=float))
        plus = np.where(c - step >= -1.0, fm.vacos(np.clip(c - step, -1.0, 1.0)) - phi, np.pi - phi)
        lower = np.where(c + step <= 1.0, phi - fm.vacos(np.clip(c + step, -1.0, 1.0)), phi)
        width = float(np.minimum(np.maximum(lower, 0.0), np.maximum(plus, 0.0)))
    chord = 2 * r * float(fm.vsin(0.5 * min(width, np.pi)))
    return min(minus, abs(chord))


# -- Algorithm 1, steps 2-8: the azimuth stepping in Python --------------------------------------------------
def solve_increasing(f, target: float, lo: float, hi: float) -> float:
    """Root of f(x) = target for an increasing f on [lo, hi]: regula falsi alternating with bisection."""
    flo, fhi = f(lo) - target, f(hi) - target
    if flo >= 0.0:
        return lo
    if fhi <= 0.0:
        return hi
    for it in range(200):
        x = hi - fhi * (hi - lo) / (fhi - flo) if it % 2 == 0 else 0.5 * (lo + hi)
        if not lo < x < hi:
            x = 0.5 * (lo + hi)
        fx = f(x) - target
        if fx == 0.0:
            return x
        if fx < 0.0:
            lo, flo = x, fx
        else:
            hi, fhi = x, fx
        if hi - lo <= 4e-16 * max(1.0, abs(hi)):
            break
    return lo if -flo <= fhi else hi


class AxisReference:
    """The scalar rules of the azimuth axis (closed, exact, uniform), as Python floats."""

    def __init__(self, kind: str, step: float):
        self.kind, self.s = kind, float(step)
        if kind == "uniform":
            half = min(self.s, np.pi / 2)
            self.lo_valid, self.hi_valid = half, np.pi - half
        elif kind == "exact":
            lo = fm.acos(1.0 - self.s) if self.s < 1.0 else np.pi / 2
            self.lo_valid, self.hi_valid = lo, np.pi - lo
        else:
            lo = np.pi / 2
            if self.s < np.pi / 2:
                lo = solve_increasing(lambda p: p - self.s / fm.sin(p), 0.0, 1e-300, np.pi / 2)
            self.lo_valid, self.hi_valid = lo, np.pi - lo

    def upper(self, phi: float) -> float:
        if self.kind == "exact":
            c = fm.cos(phi) - self.s
            return np.pi if c <= -1.0 + COS_TOL else fm.acos(c)
        half = self.s if self.kind == "uniform" else self.s / max(fm.sin(phi), 1e-300)
        return min(phi + half, np.pi)

    def clip(self, phi: float) -> float:
        return min(max(phi, self.lo_valid), self.hi_valid)

    def next_published(self, phi: float) -> float:
        if self.kind == "exact":
            temp = self.upper(phi)
            return self.clip(self.upper(temp)) if temp < np.pi else self.hi_valid
        if self.kind == "uniform":
            return self.clip(phi + 2 * self.s)
        temp = phi + self.s / fm.sin(phi)
        if temp >= np.pi:
            return self.hi_valid
        return self.clip(temp + self.s / fm.sin(temp))

    def next_contiguous(self, edge: float) -> float:
        if self.kind == "exact":
            c = fm.cos(edge) - self.s
            return self.hi_valid if c <= -1.0 + self.s else self.clip(fm.acos(c))
        if self.kind == "uniform":
            return self.clip(edge + self.s)
        f = lambda p: p - self.s / fm.sin(p)  # noqa: E731
        if edge >= f(self.hi_valid):
            return self.hi_valid
        if edge <= 0.0:
            return self.lo_valid
        return solve_increasing(f, edge, self.lo_valid, self.hi_valid)


def azimuth_samples_python(axis: AxisReference, phi_lo: float, phi_hi: float, spacing: str,
                           max_samples: int) -> np.ndarray:
    """The reference loop of steps 2-8."""
    phis = [axis.clip(phi_lo)]
    while True:
        last = phis[-1]
        up = axis.upper(last)
        if up > phi_hi or up >= np.pi or last >= axis.hi_valid:
            break
        nxt = axis.next_published(last) if spacing == "published" else axis.next_contiguous(up)
        if not nxt > last:
            break
        phis.append(nxt)
        if len(phis) > max_samples:
            break
    return np.asarray(phis)


# -- Algorithm 1, steps 14-15: the kept sets by testing every (level, azimuth) pair --------------------------
def level_extent(ranges, range_regions, r_hat, radius, r_floor, selection) -> np.ndarray:
    """Half-angle of the circle seen by each level: at r_s ("arc") or over its whole band ("band")."""
    def arc(r):
        r = np.asarray(r, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            arg = (r * r + r_hat * r_hat - radius * radius) / (2 * r * r_hat)
        return fm.vacos(np.clip(np.where(r > 0, arg, -1.0), -1.0, 1.0))

    if selection == "arc":
        return arc(ranges)
    lo = np.maximum(range_regions[:, 0], max(r_hat - radius, r_floor))
    hi = np.maximum(np.minimum(range_regions[:, 1], r_hat + radius), lo)
    r_star = np.minimum(np.maximum(math.sqrt(max(r_hat * r_hat - radius * radius, 0.0)), lo), hi)
    arg = (r_star * r_star + r_hat * r_hat - radius * radius) / (2 * r_star * r_hat)
    return fm.vacos(np.minimum(np.maximum(arg, -1.0), 1.0))


def kept_sets(grid) -> tuple:
    """The azimuths each level keeps, from every (level, azimuth) pair (steps 14-15, no blocks assumed)."""
    half = level_extent(grid.ranges, grid.range_regions, grid.centre[0], grid.radius, grid.options["min_range"],
                        grid.options["selection"])
    reg = grid.azimuth_regions
    keep = (reg[None, :, 1] >= grid.centre[1] - half[:, None]) & (reg[None, :, 0] <= grid.centre[1] + half[:, None])
    return tuple(np.nonzero(row)[0] for row in keep)
