"""Depth of focus: the range-mismatch correlation I(x) and the limits Delta^{+-}_kappa(r) (Statement 1).

With the Fresnel approximation the range part of a^H(r, phi) a(r_hat, phi) is an integral of a
chirp along the microstrip; its magnitude is I(a(Delta r)) with

    a(x) = sqrt(2 |x| / (r^2 + r x)) (N_e - 1) d_e / sqrt(lambda)
    I(x) = |[C(x + x q) - C(x q)] + j [S(x + x q) - S(x q)]| / x,   q = z0 / ((N_e - 1) d_e).

With microstrip losses the chirp is tapered by exp(-alpha (h - z0)) and the integral becomes an
error function of complex argument (erfi); it is evaluated here through the Faddeeva function
w(z) = exp(-z^2) erfc(-j z), the numerically stable form of erfi, and normalised by G_opt(alpha).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba
import numpy as np
from scipy import optimize, special

from .._validate import NfsimValueError, check_fraction, check_real, check_scalar
from .channel import relative_gain
from .closed_forms import depth_closed_form
from .dma import DMA, check_dma
from .fmath import cos as _cos, exp as _exp, expm1 as _expm1, hypot as _hypot, sincospi as _sincospi
from .roots import brent

__all__ = [
    "range_correlation",
    "range_correlation_factor",
    "mismatch_argument",
    "a_kappa",
    "focus_limit_range",
    "depth_limits",
    "depth_limits_exact",
    "attenuation_onset_elements",
]


def _correlation(x, q: float, w: float, u0: float = 0.0, u1: float = 1.0) -> np.ndarray:
    """|int_{u0}^{u1} e^{-w u} e^{j pi/2 (x (u + q))^2} du| / int_{u0}^{u1} e^{-w u} du, u = (h - z0) / L.

    [u0, u1] = [0, 1] is the chapter's continuous strip; the element sum is matched to O(1/N_e^2)
    by the midpoint limits [-1/(2(N_e-1)), 1 + 1/(2(N_e-1))] (``discrete=True`` below).
    """
    x = np.asarray(x, dtype=float)
    out = np.ones_like(x)
    # Below a chirp phase of 1e-8 rad over the whole strip I = 1 - O(1e-16): skip the formula,
    # which would divide by x -> 0. Tiny losses (w < 1e-12) change I by less than w: lossless.
    m = x * max(abs(q + u0), abs(q + u1)) > 1e-4
    if w < 1e-12:
        w = 0.0
    xm = x[m]
    t0, t1 = xm * (q + u0), xm * (q + u1)
    if w == 0.0:
        s1, c1 = _fresnel(t1)
        s0, c0 = _fresnel(t0)
        out[m] = np.hypot(c1 - c0, s1 - s0) / (xm * (u1 - u0))
        return out
    b = w / xm  # the taper exp(-w u) in the chirp variable t = x (u + q) is e^{w q} e^{-b t}
    ref = xm * q
    f1, s1 = _tapered_antiderivative(t1, b, ref)
    f0, s0 = _tapered_antiderivative(t0, b, ref)
    const = np.exp(b * ref + 1j * b * b / (2 * np.pi)) * (s1 - s0)  # e^{w q} e^{b^2/(4p)}
    integral = np.sqrt(np.pi) / (2 * _SQRT_P) * (const - (s1 * f1 - s0 * f0))
    norm = (np.expm1(-w * u0) - np.expm1(-w * u1)) / w
    out[m] = np.abs(integral) / (xm * norm)
    return out


_SQRT_P = np.sqrt(np.pi / 2) * np.exp(-0.25j * np.pi)  # sqrt(p), p = -j pi / 2


def _fresnel(t: np.ndarray):
    """scipy's Fresnel integrals (S, C), without their denormal slow path.

    For |t| < 1e-20 (e.g. t = x z0 / L with z0 ~ 1e-80 m) scipy's series underflows into denormals
    and costs ~850 ns a value instead of ~10 ns (a_kappa's scan took 2.7 s). There C(t) = t and
    |S(t)| = pi |t|^3 / 6 < 1e-60 to float64 precision.
    """
    small = np.abs(t) < 1e-20
    if not small.any():
        return special.fresnel(t)  # scipy returns (S, C)
    s, c = special.fresnel(np.where(small, 0.0, t))
    return np.where(small, 0.0, s), np.where(small, t, c)


def _tapered_antiderivative(t: np.ndarray, b: np.ndarray, ref: np.ndarray):
    """e^{b ref} * A(t) for A' = exp(j pi t^2 / 2 - b t), split into a bounded part and a sign.

    With z = sqrt(p) t + b / (2 sqrt(p)): erf(z) = 1 - e^{-z^2} w(jz) if t + b/pi >= 0, else
    -1 + e^{-z^2} w(-jz); and e^{b^2/(4p)} e^{-z^2} = e^{j pi t^2/2 - b t}, so every factor stays
    bounded (|w| <= 1 in the upper half plane). Returns (bounded, sign) with
    A = sqrt(pi) / (2 sqrt p) * (sign e^{b^2/(4p)} - sign e^{j pi t^2/2 - b t} w(sign j z)).
    """
    sign = np.where(t + b / np.pi >= 0, 1.0, -1.0)
    z = _SQRT_P * t + b / (2 * _SQRT_P)
    bounded = np.exp(1j * np.pi * t * t / 2 - b * (t - ref)) * special.wofz(sign * 1j * z)
    return bounded, sign


def _limits(dma: DMA, discrete: bool) -> tuple[float, float]:
    if not discrete:
        return 0.0, 1.0
    half = 0.5 / (dma.n_elements - 1)
    return -half, 1.0 + half


def range_correlation(dma: DMA, x, *, attenuation: float | None = None, discrete: bool = False) -> np.ndarray:
    """I(x) of Statement 1, eq. (prop_Dr); with microstrip losses I(x, alpha) (Sec. 3.2, erfi form).

    Parameters
    ----------
    dma : DMA
    x : array_like, >= 0
        The mismatch argument a(Delta r) (see :func:`mismatch_argument`).
    attenuation : float, optional
        alpha in 1/m; default the DMA's own. alpha = 0 uses the Fresnel-integral form exactly.
    discrete : bool
        False (default): the chapter's continuous strip of length (N_e - 1) d_e, which differs
        from the element-by-element sum by O(1/N_e) (about 7e-3 at N_e = 200). True: the
        midpoint-corrected strip, within O(1/N_e^2) of the element sum.

    Returns
    -------
    ndarray
        The range correlation in [0, 1] (I(0) = 1); its square approximates the relative gain.
    """
    check_dma(dma)
    x = check_real("x", x, ge=0.0)
    alpha = dma.attenuation if attenuation is None else check_scalar("attenuation", attenuation, ge=0.0)
    u0, u1 = _limits(dma, discrete)
    return np.minimum(_correlation(x, dma.height / dma.strip_length, alpha * dma.strip_length, u0, u1), 1.0)


def range_correlation_factor(dma: DMA, x, phi) -> np.ndarray:
    """K(x, phi) = I(x) (1 - pi^2/90 (x (N_m - 1) d_m / (2 (N_e - 1) d_e) |sin phi|)^4), Statement 1."""
    check_dma(dma)
    x = check_real("x", x, ge=0.0)
    phi = check_real("phi", phi)
    ratio = dma.width / (2 * dma.strip_length)
    return range_correlation(dma, x) * (1 - np.pi**2 / 90 * (x * ratio * np.abs(np.sin(phi))) ** 4)


def mismatch_argument(dma: DMA, r, delta_r) -> np.ndarray:
    """a(x) = sqrt(2 |x| / (r^2 + r x)) (N_e - 1) d_e / sqrt(lambda), Statement 1; x = r_hat - r > -r."""
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    x = check_real("delta_r", delta_r)
    if np.any(r + x <= 0):
        check_real("r + delta_r", r + x, gt=0.0)
    return np.sqrt(2 * np.abs(x) / (r * r + r * x)) * dma.strip_length / np.sqrt(dma.wavelength)


_GL_POINTS = 16  # Gauss-Legendre nodes per panel of the quadrature behind a_kappa
_GL_PHASE = 3.0  # the most phase [rad] a panel's chirp may turn (16 nodes integrate it to ~1e-20)


def _gauss_legendre(m: int) -> tuple[np.ndarray, np.ndarray]:
    """The m Gauss-Legendre nodes and weights on [-1, 1]: Newton's method on the three-term recurrence of P_m
    (plain Python floats: the same bits on every machine; run once)."""
    nodes, weights = [], []
    for i in range(m):
        x = float(_cos(math.pi * (i + 0.75) / (m + 0.5)))
        dp = 1.0
        for _ in range(100):
            p0, p1 = 1.0, x
            for k in range(2, m + 1):
                p0, p1 = p1, ((2 * k - 1) * x * p1 - (k - 1) * p0) / k
            dp = m * (x * p1 - p0) / (x * x - 1.0)
            dx = p1 / dp
            x -= dx
            if abs(dx) <= 1e-16:
                break
        nodes.append(x)
        weights.append(2.0 / ((1.0 - x * x) * dp * dp))
    return np.array(nodes), np.array(weights)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _correlation_quadrature(xs, q, w, u0, u1, nodes, weights, out):  # pragma: no cover - compiled by numba
    """I(x) of :func:`_correlation` by composite Gauss-Legendre quadrature of the chirp, one x at a time.

    The integrand e^{-w u} e^{j pi/2 (x (u + q))^2} on [u0, u1] is split into panels that each turn
    at most ``_GL_PHASE`` radians (its phase's slope is pi x^2 (u + q)) and decay by at most as many
    e-folds, normalised by the taper's integral on the same nodes; the phase is taken in
    half-cycles by :func:`nfsim.physics.fmath.sincospi`. IEEE operations only: the same bits on every
    machine, unlike a Fresnel integral from a C library (a_kappa fixes r_lim,kappa, which every
    grid and coherence time of a run use).
    """
    m = nodes.shape[0]
    for k in range(xs.shape[0]):
        x = xs[k]
        # each panel turns at most _GL_PHASE radians of chirp and spans at most _GL_PHASE e-folds of the taper
        slope = max(np.pi * x * x * max(abs(u0 + q), abs(u1 + q)), w)
        panels = 1 + int(slope * (u1 - u0) / _GL_PHASE)
        h = (u1 - u0) / panels
        sr = 0.0
        si = 0.0
        norm = 0.0  # the taper's integral by the same nodes: I(0) = 1 to rounding
        for pnl in range(panels):
            mid = u0 + (pnl + 0.5) * h
            for i in range(m):
                u = mid + 0.5 * h * nodes[i]
                t = x * (u + q)
                sn, cs = _sincospi(0.5 * t * t)
                a = 0.5 * h * weights[i] * (1.0 if w == 0.0 else _exp(-w * u))
                sr += a * cs
                si += a * sn
                norm += a
        out[k] = _hypot(sr, si) / norm


_NODES = None


def _correlation_exact(x, q: float, w: float, u0: float = 0.0, u1: float = 1.0) -> np.ndarray:
    """I(x) by :func:`_correlation_quadrature` (the machine-independent form, clipped to 1 like range_correlation)."""
    global _NODES
    if _NODES is None:
        _NODES = _gauss_legendre(_GL_POINTS)
    xs = np.ascontiguousarray(np.atleast_1d(np.asarray(x, dtype=np.float64)))
    out = np.empty(xs.size)
    _correlation_quadrature(xs, float(q), float(0.0 if w < 1e-12 else w), float(u0), float(u1), *_NODES, out)
    return np.minimum(out, 1.0)


@lru_cache(maxsize=4096)
def _a_kappa(q: float, w: float, kappa: float) -> float:
    """The root, or NaN where the bounded scan cannot reach it (cached too: a refusal is not rescanned).

    The correlation comes from :func:`_correlation_exact` (machine-independent quadrature; the
    Fresnel-integral form of :func:`range_correlation` agrees with it to ~1e-15, tests/test_depth.py).
    """
    def corr(x):
        return _correlation_exact(x, q, w)
    target = float(np.sqrt(kappa))
    # Step the scan finer than the chirp's oscillation in x (phase pi/2 x^2 (1+|q|)^2) so the
    # first crossing of I = sqrt(kappa) is never stepped over.
    spread = (1.0 + abs(q)) * (1.0 + abs(q))
    # Beyond x_max even the largest possible |integral| (< 2.2, the Cornu spiral's chord) is too
    # small: I(x) <= 2.2 / (x norm).
    norm = 1.0 if w == 0.0 else -float(_expm1(-w)) / w
    x_max = 2.2 / (norm * target) + 1.0
    lo = 0.0
    # The quadrature costs ~16 nodes per 3 rad of chirp, ~x^2 at x: the scan walks in blocks of 64 points,
    # stopping at the first crossing, and its budget counts nodes (a tiny kappa on a tall chirp is refused).
    budget = 1.5e7  # ~0.2 s of nodes
    while lo < x_max and budget > 0:
        step = 0.02 / (1.0 + lo * spread)
        grid = lo + step * np.arange(1, 2049)
        for start in range(0, grid.size, 64):
            block = grid[start:start + 64]
            slope = max(np.pi * block[-1] * block[-1] * (1.0 + 2.0 * abs(q)), w)
            budget -= block.size * _GL_POINTS * (2.0 + slope / _GL_PHASE)
            vals = corr(block)
            below = np.nonzero(vals <= target)[0]
            if below.size:
                j = start + below[0]
                a, b = (lo if j == 0 else grid[j - 1]), grid[j]
                return brent(lambda v: float(corr(v)[0]) - target, a, b, xtol=1e-14)
            if budget <= 0:
                break
        lo = grid[-1]
    return float("nan")


def a_kappa(dma: DMA, kappa, *, attenuation: float | None = None, name: str = "kappa") -> np.ndarray:
    """a_kappa: the smallest positive root of I^2(a) = kappa (below Statement 1); lossy: I^2(a, alpha) = kappa.

    A kappa so small that the gain reaches it only deep in the oscillating tail of I is refused
    (ValueError naming ``name``: "kappa", or e.g. "delta" when a grid resolution is passed in).
    """
    check_dma(dma)
    kappa = check_fraction(name, kappa)
    alpha = dma.attenuation if attenuation is None else check_scalar("attenuation", attenuation, ge=0.0)
    q, w = dma.height / dma.strip_length, alpha * dma.strip_length
    flat = [_a_kappa(q, w, float(k)) for k in kappa.ravel()]
    for k, a in zip(kappa.ravel(), flat):
        if a != a:
            raise NfsimValueError(
                f"'{name}' must be large enough for I^2(a) = {name} to be solved within the scan (got {k:g}; "
                f"the gain falls that low only deep in the oscillating tail of I for z0/L = {q:g})"
            )
    return np.asarray(flat).reshape(kappa.shape)


def focus_limit_range(dma: DMA, kappa, *, attenuation: float | None = None, name: str = "kappa") -> np.ndarray:
    """r_lim,kappa = 2 d_e^2 (N_e - 1)^2 / (lambda a_kappa^2): beyond it Delta^+_kappa is infinite (eq. Dr).

    ``name``: the field named in error messages (see :func:`a_kappa`).
    """
    check_dma(dma)
    return dma.focus_constant / a_kappa(dma, kappa, attenuation=attenuation, name=name) ** 2


def depth_limits(dma: DMA, r, kappa, *, attenuation: float | None = None,
                 name: str = "kappa") -> tuple[np.ndarray, np.ndarray]:
    """Depth-of-focus limits (Delta^-_kappa(r), Delta^+_kappa(r)), eq. (Dr), as non-negative magnitudes.

    Delta^{+-}_kappa(r) = r^2 / (r_lim,kappa -+ r): the beam focused at r keeps at least kappa of
    G_opt for r_hat in [r - Delta^-, r + Delta^+]. Delta^+ is +inf for r >= r_lim,kappa. With
    microstrip losses a_kappa solves I^2(a, alpha) = kappa (Delta^{+-}_kappa(r, alpha)).
    Arguments broadcast; r is the polar range in the UE plane. ``name``: the field named in error
    messages (see :func:`a_kappa`).
    """
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    return depth_closed_form(r, focus_limit_range(dma, kappa, attenuation=attenuation, name=name))


def depth_limits_exact(dma: DMA, r, phi, kappa, *, r_max_factor: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force depth limits: where the exact correlation (lossy if the DMA is) first falls to kappa.

    Walks out from the focus along r_hat at fixed phi and solves |a^H(r,phi) a(r_hat,phi)|^2/N^2 =
    kappa by bracketing and Brent's method. Delta^+ is +inf when the gain stays above kappa up to
    ``r_max_factor`` times the Rayleigh distance; Delta^- is r (the whole way to the array) when it
    stays above kappa down to r_hat = 1e-6 r (a very small array). This is the reference the closed forms are tested
    against; it costs about a hundred correlations per point (a thousand where the closed form is far off).
    """
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    phi = check_real("phi", phi)
    kappa = check_fraction("kappa", kappa)
    r_max_factor = check_scalar("r_max_factor", r_max_factor, gt=0.0)
    r, phi, kappa = np.broadcast_arrays(r, phi, kappa)
    minus = np.empty(r.shape)
    plus = np.empty(r.shape)
    r_far = r_max_factor * dma.rayleigh_distance
    for idx in np.ndindex(r.shape):
        rr, pp, kk = float(r[idx]), float(phi[idx]), float(kappa[idx])

        def excess(r_hat):
            return relative_gain(dma, rr, pp, r_hat, pp) - kk

        # First a short scan in steps of 1/20 of the closed-form limit (the correlation varies on
        # that scale), then, if no crossing is there, the full geometric walk.
        guess_m, guess_p = (float(v) for v in depth_limits(dma, rr, kk))
        steps = np.linspace(0.0, 3.0, 61)[1:]
        grid = rr - np.minimum(guess_m * steps, rr * (1 - 1e-6))
        root = _first_root(excess, rr, grid)
        if np.isnan(root):  # towards the array: r_hat in (0, r), geometric so small ranges resolve
            root = _first_root(excess, rr, rr * (1 - np.geomspace(1e-6, 1 - 1e-6, 400)))
        minus[idx] = rr if np.isnan(root) else rr - root
        root = _first_root(excess, rr, rr + guess_p * steps) if np.isfinite(guess_p) else np.nan
        if np.isnan(root) and r_far > rr:
            root = _first_root(excess, rr, rr + (r_far - rr) * np.geomspace(1e-8, 1.0, 600))
        plus[idx] = np.inf if np.isnan(root) else root - rr
    return minus, plus


def _first_root(f, start: float, grid: np.ndarray) -> float:
    """First sign change of f along ``grid`` (walking away from ``start``), refined by Brent; NaN if none."""
    if grid.size == 0:
        return np.nan
    vals = f(grid)
    neg = np.nonzero(vals <= 0)[0]
    if neg.size == 0:
        return np.nan
    j = neg[0]
    a = start if j == 0 else grid[j - 1]
    b = grid[j]
    return float(optimize.brentq(lambda v: float(f(v)), a, b, xtol=1e-10 * max(1.0, abs(b))))


def attenuation_onset_elements(attenuation: float, element_spacing: float, *, w: float = 3.1) -> int:
    """Elements per strip, rounded, at which w = 0.5 N_e d_e alpha reaches ``w`` (3.1: losses start to matter, Sec. 3.2)."""
    alpha = check_scalar("attenuation", attenuation, gt=0.0)
    d_e = check_scalar("element_spacing", element_spacing, gt=0.0)
    w = check_scalar("w", w, gt=0.0)
    return int(round(2 * w / (d_e * alpha)))
