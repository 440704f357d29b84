"""Beam coherence under simultaneously focused beams: how far a user may move before its SINR, not its gain, falls.

The chapter's effective beam coherence (Sec. 3.3, Statements 3-4; :mod:`nfsim.physics.coherence`)
asks how far a UE may move before the gain of the beam focused at its last position loses
1 - kappa. With K beams from one DMA (:mod:`nfsim.physics.multiuser`) user k's SINR at a position
p under a fixed design is

    SINR_k(p) = |h(p) v_k|^2 / (sum_{j != k} |h(p) v_j|^2 + sigma^2),

h(p) the effective channel row of a receiver at p: the others' streams are fixed by the design, so
SINR_k is a function of user k's own position only. Moving loses on both counts: the own beam's
gain falls (the single-user coherence), and the nulls that zero forcing placed on the others'
streams stay behind, so interference rises; near a null it rises with the square of the
displacement, on the same scale as the gain falls, and it dominates once the SNR is high.

The **SINR coherence distance** along a unit direction u of the UE plane is the first t > 0 at
which SINR_k(p + t u) = (1 - f) SINR_k(p) (``fraction`` f). :func:`sinr_coherence` gives it in
closed form from the local quadratic model of the log-SINR, ln SINR_k(p + d) ~ ln SINR_k(p) + g.d +
d^T H d / 2 (g, H from central differences of the exact SINR on a stencil of step ``step``), with
the fastest-degradation direction (the direction of the shortest distance) and the SINR coherence
time of a velocity; :func:`sinr_coherence_exact` finds it by brute force along rays (the
reference the closed form is tested against, tests/test_ldma_coherence.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_int, check_scalar
from .dma import DMA, check_dma
from .fmath import cos as _cos, hypot as _hypot, log1p as _log1p, sin as _sin, vatan2, vcos, vhypot, vlog, vsin
from .multiuser import MultiuserBeamformer, UserChannels

__all__ = ["sinr_field", "SinrCoherence", "sinr_coherence", "sinr_coherence_exact"]


def _check(dma: DMA, beamformer, k) -> int:
    check_dma(dma)
    if not isinstance(beamformer, MultiuserBeamformer):
        raise NfsimTypeError(f"'beamformer' must be an nfsim.MultiuserBeamformer (got {type(beamformer).__name__})")
    return check_int("k", k, ge=0, le=beamformer.n_users - 1)


def sinr_field(dma: DMA, beamformer: MultiuserBeamformer, k: int, x, y, noise: float) -> np.ndarray:
    """SINR_k of a receiver at each UE-plane point (x, y) [m] (y > 0) under ``beamformer``, stream k its own.

    The exact model of :mod:`nfsim.physics.multiuser` (every element, the design's Lorentzian
    model); ``noise`` = sigma^2 [W]. Shape ``broadcast(x, y).shape``.
    """
    k = _check(dma, beamformer, k)
    noise = check_scalar("noise", noise, gt=0.0)
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    shape = x.shape
    x, y = x.ravel(), y.ravel()
    if not (np.isfinite(x).all() and np.isfinite(y).all() and (y > 0).all()):
        raise NfsimValueError("'x' and 'y' must be finite with y > 0 (in front of the array)")
    ch = UserChannels(dma, vhypot(x, y), vatan2(y, x), lorentzian=beamformer.lorentzian)
    s = ch.link_matrix(beamformer)
    power = s.real * s.real + s.imag * s.imag
    signal = power[:, k]
    interference = power.sum(axis=1) - signal
    return (signal / (interference + noise)).reshape(shape)


@dataclass(frozen=True)
class SinrCoherence:
    """The local quadratic model of user k's log-SINR at p = (x, y) and the distances it gives.

    ``gradient`` g [1/m] and ``hessian`` H [1/m^2] of ln SINR_k at p; ``sinr`` SINR_k(p);
    ``fraction`` f: the SINR may fall to (1 - f) of its value. :meth:`distance` along a direction,
    :attr:`fastest` the direction of the shortest distance and :attr:`min_distance` that distance,
    :meth:`time` the SINR coherence time of a velocity.
    """

    x: float
    y: float
    sinr: float
    gradient: tuple
    hessian: tuple
    fraction: float

    def distance(self, ux: float, uy: float) -> float:
        """The first t > 0 where g.u t + u^T H u t^2 / 2 = ln(1 - f) (inf where the model never falls so far)."""
        norm = _hypot(ux, uy)
        if not (math.isfinite(norm) and norm > 0):
            raise NfsimValueError(f"'(ux, uy)' must be a non-zero direction (got ({ux!r}, {uy!r}))")
        ux, uy = ux / norm, uy / norm
        (gx, gy), ((hxx, hxy), (_, hyy)) = self.gradient, self.hessian
        a = gx * ux + gy * uy
        b = hxx * ux * ux + 2.0 * hxy * ux * uy + hyy * uy * uy
        c = -_log1p(-self.fraction)  # > 0: the allowed fall of ln SINR
        # b t^2 / 2 + a t + c = 0, the smallest positive root
        if abs(b) < 1e-300:
            return c / -a if a < 0 else math.inf
        disc = a * a - 2.0 * b * c
        if disc < 0:
            return math.inf  # convex and rising: never that low in the model
        root = math.sqrt(disc)
        roots = [t for t in ((-a - root) / b, (-a + root) / b) if t > 0]
        return min(roots) if roots else math.inf

    def _distances(self, angles: np.ndarray) -> np.ndarray:
        """:meth:`distance` along the unit directions of ``angles``, vectorised (the same operations per direction)."""
        ux, uy = vcos(angles), vsin(angles)
        (gx, gy), ((hxx, hxy), (_, hyy)) = self.gradient, self.hessian
        a = gx * ux + gy * uy
        b = hxx * ux * ux + 2.0 * hxy * ux * uy + hyy * uy * uy
        c = -_log1p(-self.fraction)
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = a * a - 2.0 * b * c
            root = np.sqrt(np.maximum(disc, 0.0))
            t1, t2 = (-a - root) / b, (-a + root) / b
            t1, t2 = np.where(t1 > 0, t1, np.inf), np.where(t2 > 0, t2, np.inf)
            quadratic = np.where(disc < 0, np.inf, np.minimum(t1, t2))
            linear = np.where(a < 0, c / -a, np.inf)
        return np.where(np.abs(b) < 1e-300, linear, quadratic)

    @property
    def fastest(self) -> tuple[float, float]:
        """The unit direction (ux, uy) of the shortest distance (360 directions, then refined by golden section)."""
        angles = np.linspace(0.0, 2 * math.pi, 360, endpoint=False)
        d = self._distances(angles)
        j = int(np.argmin(d))
        lo, hi = angles[j] - 2 * math.pi / 360, angles[j] + 2 * math.pi / 360
        g = (math.sqrt(5) - 1) / 2
        for _ in range(40):
            a1, a2 = hi - g * (hi - lo), lo + g * (hi - lo)
            if self.distance(_cos(a1), _sin(a1)) < self.distance(_cos(a2), _sin(a2)):
                hi = a2
            else:
                lo = a1
        a = 0.5 * (lo + hi)
        return _cos(a), _sin(a)

    @property
    def min_distance(self) -> float:
        """The SINR coherence distance in the fastest-degradation direction [m]."""
        return self.distance(*self.fastest)

    def time(self, vx: float, vy: float) -> float:
        """The SINR coherence time [s] of a UE moving at (vx, vy) [m/s]: distance along v over |v|."""
        speed = _hypot(vx, vy)
        if not (math.isfinite(speed) and speed > 0):
            raise NfsimValueError(f"'(vx, vy)' must be a non-zero finite velocity (got ({vx!r}, {vy!r}))")
        return self.distance(vx, vy) / speed


def sinr_coherence(dma: DMA, beamformer: MultiuserBeamformer, k: int, x: float, y: float, noise: float, *,
                   fraction: float = 0.1, step: float | None = None) -> SinrCoherence:
    """User k's SINR coherence at (x, y) under ``beamformer`` (module docstring): the local quadratic model.

    ``step`` [m]: the central differences' stencil; by default a tenth of the shortest distance (a first
    model on lambda / 8 finds it). Nine or eighteen exact SINR evaluations. Every function is nfsim's own (fdlibm's), so the
    distances are the same bits on every machine.
    """
    fraction = check_scalar("fraction", fraction, gt=0.0, lt=1.0)
    x, y = check_scalar("x", x), check_scalar("y", y, gt=0.0)
    if step is not None:
        return _quadratic(dma, beamformer, k, x, y, noise, fraction, check_scalar("step", step, gt=0.0, lt=0.5 * y))
    # the stencil must be small against the distance it measures (a millimetre at 5 m with several users):
    # a first model on lambda / 8, then one on a tenth of its shortest distance
    first = _quadratic(dma, beamformer, k, x, y, noise, fraction, dma.wavelength / 8)
    d = first.min_distance
    if not math.isfinite(d) or d >= 10 * dma.wavelength / 8:
        return first
    return _quadratic(dma, beamformer, k, x, y, noise, fraction, 0.1 * d)


def _quadratic(dma, beamformer, k, x, y, noise, fraction, h) -> SinrCoherence:
    dx = np.array([0, 1, -1, 0, 0, 1, 1, -1, -1], dtype=float) * h
    dy = np.array([0, 0, 0, 1, -1, 1, -1, 1, -1], dtype=float) * h
    s = sinr_field(dma, beamformer, k, x + dx, y + dy, noise)
    if not (np.all(s > 0) and np.isfinite(s).all()):
        raise NfsimValueError(f"user {k}'s SINR must be positive and finite around ({x!r}, {y!r}) (got {s[0]!r})")
    ln = vlog(s)
    gx, gy = (ln[1] - ln[2]) / (2 * h), (ln[3] - ln[4]) / (2 * h)
    hxx = (ln[1] - 2 * ln[0] + ln[2]) / (h * h)
    hyy = (ln[3] - 2 * ln[0] + ln[4]) / (h * h)
    hxy = (ln[5] - ln[6] - ln[7] + ln[8]) / (4 * h * h)
    return SinrCoherence(x, y, float(s[0]), (float(gx), float(gy)), ((float(hxx), float(hxy)), (float(hxy), float(hyy))),
                         fraction)


def sinr_coherence_exact(dma: DMA, beamformer: MultiuserBeamformer, k: int, x: float, y: float, noise: float,
                         ux: float, uy: float, *, fraction: float = 0.1, max_distance: float = 2.0,
                         resolution: float = 1e-5) -> float:
    """The brute-force SINR coherence distance [m] along (ux, uy): the first t > 0 where the exact SINR_k(p + t u)
    falls to (1 - f) SINR_k(p), from a scan of 400 steps up to ``max_distance`` then bisection to ``resolution``
    (inf if it does not fall so far within ``max_distance``)."""
    fraction = check_scalar("fraction", fraction, gt=0.0, lt=1.0)
    norm = _hypot(ux, uy)
    ux, uy = ux / norm, uy / norm
    s0 = float(sinr_field(dma, beamformer, k, x, y, noise))
    target = (1.0 - fraction) * s0
    t = np.linspace(0.0, max_distance, 401)[1:]
    keep = y + t * uy > 1e-3
    t = t[keep]
    s = sinr_field(dma, beamformer, k, x + t * ux, y + t * uy, noise)
    below = np.flatnonzero(s <= target)
    if below.size == 0:
        return math.inf
    hi = float(t[below[0]])
    lo = float(t[below[0] - 1]) if below[0] > 0 else 0.0
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if float(sinr_field(dma, beamformer, k, x + mid * ux, y + mid * uy, noise)) <= target:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)
