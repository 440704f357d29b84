"""Effective beam coherence (chapter Sec. 3.3, Statement 3, Statement 4).

How far the UE can move before the beam focused at its last position loses 1 - kappa of G_opt:
the joint correlation M(x, y) = I(x) L(y), the direction of fastest deterioration on a circle of
radius c, the distance c_min,kappa (exact, numeric; and the chapter's approximation) and the
effective beam coherence time T_c = c_min / u. Statement 4 bounds the radial samples of Alg. 1.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize

from .._validate import NfsimValueError, check_choice, check_fraction, check_int, check_real, check_scalar
from .angular import array_factor, azimuth_mismatch, cos_step
from .channel import relative_gain
from .closed_forms import coherence_closed, coherence_closed_form
from .depth import a_kappa, focus_limit_range, mismatch_argument, range_correlation
from .dma import DMA, check_dma

__all__ = [
    "joint_correlation",
    "circle_correlation",
    "fastest_deterioration",
    "coherence_distance",
    "coherence_distance_exact",
    "beam_coherence_time",
    "sampling_ratio",
    "radial_samples_bound",
    "ANGULAR",
    "CoherencePlan",
]

ANGULAR = ("closed", "exact")  # eq. (Dphi) as published, or the exact azimuth limits


def joint_correlation(dma: DMA, x, y) -> np.ndarray:
    """M(x, y) = I(x) L(y), Statement 3: range and azimuth mismatch together (M^2 ~ relative gain)."""
    check_dma(dma)
    y = check_real("y", y)
    return range_correlation(dma, x) * array_factor(y, dma.n_microstrips)


def _circle_angle(r, c, d):
    """y(d) = arccos(1 - (c^2 - d^2) / (2 r^2 + 2 r d)): the azimuth step on the circle (cosine law)."""
    arg = 1.0 - (c * c - d * d) / (2 * r * r + 2 * r * d)
    return np.arccos(np.clip(arg, -1.0, 1.0))


def circle_correlation(dma: DMA, r, phi, c, d, *, side: float = 1.0) -> np.ndarray:
    """M(d) of eq. (BF_gain_for_movement_d): I(a(d)) L(zeta(+-y(d))) for a move of length c.

    The UE leaves (r, phi) for [r + d, phi + side * y(d)], |d| <= c < r. Both branches of the
    published equation are this one expression: they differ only through the sign of d in a(d).
    """
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    c = check_real("c", c, ge=0.0)
    d = check_real("d", d)
    y = _circle_angle(r, c, d)
    x = mismatch_argument(dma, r, d)
    return range_correlation(dma, x) * array_factor(azimuth_mismatch(dma, phi, side * y), dma.n_microstrips)


def fastest_deterioration(dma: DMA, r: float, phi: float, c: float):
    """The direction of fastest gain deterioration (Sec. 3.3.1) for a move of length c from (r, phi).

    Minimises M(d) over d in [-c, c] and both azimuth sides (a dense scan refined by a bounded
    scalar search). The minimum lies on d in [-c, 0] (NOTES.md erratum).

    Returns
    -------
    d_min : float
        The radial part of the worst move [m].
    p_min : tuple of float
        p_t,min = (r + d_min, phi +- y(d_min)) [m, rad].
    m_min : float
        M(d_min), the predicted correlation there (its square approximates the gain).
    """
    check_dma(dma)
    r = check_scalar("r", r, gt=0.0)
    phi = check_scalar("phi", phi, ge=0.0, le=np.pi)
    c = check_scalar("c", c, ge=0.0, lt=r)
    if c == 0.0:
        return 0.0, (r, phi), 1.0
    best = (np.inf, 0.0, 1.0)
    grid = np.linspace(-c, c, 2001)
    for side in (1.0, -1.0):
        vals = circle_correlation(dma, r, phi, c, grid, side=side)
        j = int(np.argmin(vals))
        lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
        res = optimize.minimize_scalar(
            lambda v: float(circle_correlation(dma, r, phi, c, v, side=side)), bounds=(lo, hi), method="bounded",
            options={"xatol": 1e-12 * c},
        )
        cand = (float(res.fun), float(res.x), side) if res.fun < vals[j] else (float(vals[j]), float(grid[j]), side)
        best = min(best, cand)
    m_min, d_min, side = best
    return d_min, (r + d_min, phi + side * float(_circle_angle(r, c, d_min))), m_min


def coherence_distance(dma: DMA, r, phi, kappa, *, angular: str = "closed") -> np.ndarray:
    """c_min,kappa ~ min{Delta^-_kappa(r), 2 r sin(Delta_kappa(phi) / 2)}, the chapter's approximation (Sec. 3.3.1).

    ``angular="closed"`` uses eq. (Dphi) as published (Alg. 2, step 13); ``"exact"`` uses the
    smaller of the exact azimuth limits (:func:`angular_limits`). Arguments broadcast [m].
    """
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    phi = check_real("phi", phi, ge=0.0, le=np.pi)
    r_lim = focus_limit_range(dma, kappa)
    check_choice("angular", angular, ANGULAR)
    return coherence_closed_form(r, phi, r_lim, cos_step(dma, kappa), angular)


def coherence_distance_exact(dma: DMA, r: float, phi: float, kappa: float, *, n_directions: int = 72) -> float:
    """c_min,kappa from the exact correlation: the shortest move after which the gain falls to kappa.

    The beam stays focused at (r, phi); the UE moves along straight rays in the UE plane. For each
    of ``n_directions`` directions the first crossing of the exact relative gain with kappa is
    bracketed and solved; the best direction is then refined by a bounded search over the angle.
    +inf when the gain stays above kappa along every ray up to 0.999 r (a very small array).
    """
    check_dma(dma)
    r = check_scalar("r", r, gt=0.0)
    phi = check_scalar("phi", phi, ge=0.0, le=np.pi)
    kappa = check_scalar("kappa", kappa, gt=0.0, lt=1.0)
    n_directions = check_int("n_directions", n_directions, ge=1)
    x0, y0 = r * np.cos(phi), r * np.sin(phi)

    def gain_along(theta, s):
        x = x0 + s * np.cos(theta)
        y = y0 + s * np.sin(theta)
        rr = np.maximum(np.hypot(x, y), 1e-9)
        return relative_gain(dma, rr, np.arctan2(np.abs(y), x), r, phi)

    s_max = 2.0 * max(float(coherence_distance(dma, r, phi, kappa)), 1e-6)
    s_max = min(s_max, 0.999 * r)  # rays never pass through the array's axis
    fractions = np.linspace(0.0, 1.0, 65)[1:]

    def crossing(theta, s_hi):
        s = s_hi * fractions
        g = gain_along(theta, s)
        below = np.nonzero(g <= kappa)[0]
        if below.size == 0:
            return np.inf
        j = below[0]
        lo = 0.0 if j == 0 else s[j - 1]
        return float(optimize.brentq(lambda v: float(gain_along(theta, v)) - kappa, lo, s[j], xtol=1e-12 * r))

    thetas = np.linspace(0, 2 * np.pi, n_directions, endpoint=False)
    while True:
        cross = np.array([crossing(t, s_max) for t in thetas])
        if np.isfinite(cross).any() or s_max >= 0.999 * r:
            break
        s_max = min(2 * s_max, 0.999 * r)
    if not np.isfinite(cross).any():
        return np.inf
    j = int(np.argmin(cross))
    step = 2 * np.pi / n_directions
    res = optimize.minimize_scalar(
        lambda t: min(crossing(t, s_max), 10 * s_max), bounds=(thetas[j] - step, thetas[j] + step), method="bounded",
        options={"xatol": 1e-6},
    )
    return float(min(cross[j], res.fun))


def beam_coherence_time(dma: DMA, r, phi, speed, kappa, *, speed_margin: float = 0.0, angular: str = "closed"):
    """Effective beam coherence time T_c,kappa = c_min,kappa / (u (1 + e_u)) [s] (Sec. 3.3, Alg. 2 step 14).

    ``speed`` u in m/s (> 0); ``speed_margin`` e_u >= 0 (0 by default: the plain T_c = c / u).
    Uses the chapter's approximation of c_min,kappa (:func:`coherence_distance`).
    """
    check_dma(dma)
    speed = check_real("speed", speed, gt=0.0)
    e_u = check_real("speed_margin", speed_margin, ge=0.0)
    return coherence_distance(dma, r, phi, kappa, angular=angular) / (speed * (1.0 + e_u))


def sampling_ratio(dma: DMA, kappa, delta) -> np.ndarray:
    """eta_{kappa,delta} = a_kappa^2 / a_delta^2 (Statement 4)."""
    check_dma(dma)
    check_fraction("kappa", kappa)
    check_fraction("delta", delta)
    return a_kappa(dma, kappa) ** 2 / a_kappa(dma, delta, name="delta") ** 2


def radial_samples_bound(dma: DMA, r, kappa, delta) -> np.ndarray:
    """S_r,UB = eta + r a_kappa^2 / (2 r_RD) (eta - 1) + 1, Statement 4: radial samples of Alg. 1 on C(p, c_kappa).

    Statement 4 samples the circle of radius c_kappa at a resolution delta >= kappa (regions no wider
    than the circle, eta >= 1, S_r,UB >= 2); a delta below kappa is refused (the formula would fall
    below one sample, even below zero).
    """
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    kappa = check_fraction("kappa", kappa)
    delta = check_fraction("delta", delta)
    if np.any(delta < kappa):
        k, d = np.broadcast_arrays(kappa, delta)
        j = np.flatnonzero(d < k)[0]
        raise NfsimValueError(f"'delta' must be >= kappa in Statement 4 (got delta = {float(d.flat[j])!r}, kappa = {float(k.flat[j])!r})")
    eta = sampling_ratio(dma, kappa, delta)
    return eta + r * a_kappa(dma, kappa) ** 2 / (2 * dma.rayleigh_distance) * (eta - 1) + 1


class CoherencePlan:
    """c_kappa at many estimates for one array and kappa: the constants once, then floats (Alg. 2 step 14).

    The same closed forms as :func:`coherence_distance` (:mod:`nfsim.physics.closed_forms`), with
    r_lim,kappa and the cos(phi) step computed once; ``distance(r, phi)`` takes floats r > 0 and
    phi in [0, pi] (a tracker's own estimates) and is not validated again.

    Examples
    --------
    >>> import nfsim
    >>> plan = nfsim.CoherencePlan(nfsim.DMA(), 0.5)
    >>> plan.distance(20.0, 1.2) == float(nfsim.coherence_distance(nfsim.DMA(), 20.0, 1.2, 0.5))
    True
    """

    def __init__(self, dma: DMA, kappa, *, angular: str = "closed") -> None:
        check_dma(dma)
        kappa = check_scalar("kappa", check_fraction("kappa", kappa))
        self.angular = check_choice("angular", angular, ANGULAR)
        self.r_lim = float(focus_limit_range(dma, kappa))
        self.step = float(cos_step(dma, kappa))

    def distance(self, r: float, phi: float) -> float:
        """c_kappa = min{Delta^-_kappa(r), |2 r sin(Delta_kappa(phi) / 2)|} [m] at a float r > 0, phi in [0, pi]."""
        if not (type(r) is float and type(phi) is float and 0.0 < r < math.inf and 0.0 <= phi <= math.pi):
            r = check_scalar("r", r, gt=0.0)  # a bad value is refused by name here
            phi = check_scalar("phi", phi, ge=0.0, le=np.pi)
        if self.angular == "closed":
            return coherence_closed(r, phi, self.r_lim, self.step)
        return float(coherence_closed_form(r, phi, self.r_lim, self.step, "exact"))
