"""Fast exact relative gain of one fixed beam at many UE positions (the simulator's per-TTI path).

The same quantity as :func:`nfsim.relative_gain`, |sum_n w_n e^{jk(r_n(p) - r_n(p_hat))}|^2 /
(sum w)^2 with the exact distances, organised for speed (docs/performance.md). The beam's
distances, the element constants and the weights are computed once (a plan object, like
scipy.signal's chirp-z plan). Two back-ends:

- ``"numba"`` (default): one fused float64 loop per point: squared distance as a*1 + b*x_n + c_n,
  sqrt, phase reduced to [-1/2, 1/2] cycles, sin/cos by quarter-angle Taylor polynomials and two
  double-angle steps (no libm call, so LLVM vectorises it), weighted accumulation. Within ~1e-10
  of the complex128 reference (tested).
- ``"numpy"``: blocks of points in the L2 cache; distances and phases in float64, the reduced phase
  handed to numpy's vectorised float32 sin/cos (float64 trig is scalar here). The float32 rounding
  of a reduced phase is < 1.2e-7 rad and float32 sin/cos add < 7e-8: within ~1e-6 (tested).
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import NfsimValueError, check_real, check_scalar
from .dma import DMA, check_dma

__all__ = ["BeamGain", "BACKENDS", "phasors"]

_TWO_PI = 2.0 * np.pi


try:  # numba is a dependency; the numpy path stays as the fallback and as a second reference
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None


def _cis2pi(cyc):  # pragma: no cover - compiled by numba, inlined into the kernels
    """(cos 2 pi c, sin 2 pi c) for c in [-1/2, 1/2]: quarter-angle Taylor polynomials (errors < 1e-11)
    and two double-angle steps. No libm call, so the loops that inline it vectorise."""
    y = cyc * 1.5707963267948966  # (2 pi c) / 4, in [-pi/4, pi/4]
    y2 = y * y
    sn = y * (1.0 + y2 * (-1.6666666666666666e-01 + y2 * (8.3333333333333333e-03 + y2 * (
        -1.9841269841269841e-04 + y2 * (2.7557319223985891e-06 + y2 * -2.5052108385441720e-08)))))
    cs = 1.0 + y2 * (-0.5 + y2 * (4.1666666666666667e-02 + y2 * (-1.3888888888888889e-03 + y2 * (
        2.4801587301587302e-05 + y2 * (-2.7557319223985891e-07 + y2 * 2.0876756987868099e-09)))))
    s2 = 2.0 * sn * cs
    c2 = cs * cs - sn * sn
    return c2 * c2 - s2 * s2, 2.0 * s2 * c2


if _numba is not None:
    _cis2pi = _numba.njit(inline="always", fastmath=True, cache=True)(_cis2pi)


def _fused_gains(r, phi, inv_lam2, bx, bc, beam, w, norm, out):  # pragma: no cover - compiled by numba
    """min(|sum_n w_n e^{j 2 pi (d_n/lambda - d_hat_n/lambda)}|^2 / norm, 1) per point (r, phi), float64.

    (d/lambda)^2 = a + b x_n + c_n with a = r^2 / lambda^2 and b = -2 r cos(phi) (per point, in
    the loop: no temporaries); the phase is reduced to [-1/2, 1/2] cycles, the quarter angle y in
    [-pi/4, pi/4] gets Taylor polynomials (errors < 1e-11) and two double-angle steps give sin and
    cos of the full angle: no libm call in the element loop, so LLVM vectorises it.
    """
    n = bx.shape[0]
    for p in range(r.shape[0]):
        ap = r[p] * r[p] * inv_lam2
        bp = -2.0 * r[p] * math.cos(phi[p])
        sr = 0.0
        si = 0.0
        for i in range(n):
            cyc = np.sqrt(max(ap + bp * bx[i] + bc[i], 0.0)) - beam[i]  # rounding at an element: no NaN
            cyc -= np.floor(cyc + 0.5)
            re, im = _cis2pi(cyc)
            sr += w[i] * re
            si += w[i] * im
        g = (sr * sr + si * si) / norm
        out[p] = g if g < 1.0 else 1.0


def _fused_phasors(cycles, out):  # pragma: no cover - compiled by numba
    """out = exp(-2 pi j cycles) for float64 cycles (e.g. distance / lambda), same polynomials."""
    flat_c = cycles.ravel()
    flat_o = out.ravel()
    for i in range(flat_c.shape[0]):
        cyc = flat_c[i]
        cyc -= np.floor(cyc + 0.5)
        re, im = _cis2pi(cyc)
        flat_o[i] = complex(re, -im)


if _numba is not None:
    _fused_gains = _numba.njit(fastmath=True, cache=True, nogil=True)(_fused_gains)
    _fused_phasors = _numba.njit(fastmath=True, cache=True, nogil=True)(_fused_phasors)


def phasors(cycles) -> np.ndarray:
    """exp(-2 pi j cycles) as complex128, e.g. a focusing vector exp(-jk r) = phasors(r / lambda).

    The fused polynomial path (within ~1e-11 of numpy's exp, ~1 ns per value instead of ~35);
    numpy's complex exp where numba is missing.
    """
    cycles = np.ascontiguousarray(cycles, dtype=np.float64)
    if _numba is None:  # pragma: no cover
        return np.exp(-2j * np.pi * cycles)
    out = np.empty(cycles.shape, dtype=np.complex128)
    _fused_phasors(cycles, out)
    return out

BACKENDS = ("numba", "numpy") if _numba is not None else ("numpy",)

_BEAM_CONSTANTS: dict = {}


def _beam_cycles(r2, coef, x, xx, hh, lam, out):  # pragma: no cover - compiled by numba
    """out = sqrt(max(((r^2 - coef x) + x^2) + h^2, 0)) / lambda: the numpy expression of BeamGain, fused."""
    for n in range(x.shape[0]):
        v = ((r2 - coef * x[n]) + xx[n]) + hh[n]
        out[n] = math.sqrt(v if v > 0.0 else 0.0) / lam


if _numba is not None:
    # no fastmath, error_model="numpy" (lam > 0): IEEE operations as numpy's, and the loop vectorises
    _beam_cycles = _numba.njit(cache=True, nogil=True, error_model="numpy")(_beam_cycles)


def _beam_constants(dma: DMA) -> tuple:
    """The focus-independent arrays of :class:`BeamGain` for one array, built once (a plan per beam segment)."""
    c = _BEAM_CONSTANTS.get(dma)
    if c is None:
        x = np.repeat(dma.strip_offsets, dma.n_elements)
        h = np.tile(dma.element_heights, dma.n_microstrips)
        inv_lam2 = 1.0 / dma.wavelength**2
        # (d / lambda)^2 = [r^2, -2 r cos(phi), 1] . [1, x, x^2 + h^2] / lambda^2: one small matmul
        # per block builds the squared distances of many points at once (in cycles^2).
        basis = np.stack([np.full_like(x, inv_lam2), x * inv_lam2, (x * x + h * h) * inv_lam2])
        if dma.attenuation > 0:
            w, norm, w64 = dma.amplitude_taper.astype(np.float32), float(np.sum(dma.amplitude_taper)) ** 2, \
                dma.amplitude_taper
        else:
            w, norm, w64 = None, float(dma.n_total) ** 2, np.ones(dma.n_total)
        x.setflags(write=False)
        basis.setflags(write=False)
        c = (x, x * x, h * h, basis, w, norm, w64)
        if len(_BEAM_CONSTANTS) > 64:
            _BEAM_CONSTANTS.clear()
        _BEAM_CONSTANTS[dma] = c
    return c


class BeamGain:
    """Exact relative gain of the beam focused at (r_hat, phi_hat), evaluated at many positions.

    Parameters
    ----------
    dma : DMA
    r_hat, phi_hat : float
        The beam focus (polar, UE plane).
    block_elements : int
        Points x elements handled per block (default ~256 kB of float64 per temporary).

    Examples
    --------
    >>> beam = BeamGain(dma, 25.0, 1.2)
    >>> g = beam(r_track, phi_track)   # same as relative_gain(dma, r_track, phi_track, 25.0, 1.2)
    """

    def __init__(self, dma: DMA, r_hat: float, phi_hat: float, *, block_elements: int = 65536,
                 backend: str | None = None) -> None:
        check_dma(dma)
        backend = BACKENDS[0] if backend is None else backend
        if backend not in BACKENDS:
            raise NfsimValueError(f"'backend' must be one of {', '.join(BACKENDS)} (got {backend!r})")
        self.backend = backend
        r_hat = check_scalar("r_hat", r_hat, gt=0.0)
        phi_hat = check_scalar("phi_hat", phi_hat)
        self._setup(dma, r_hat, phi_hat)
        self._block = max(1, block_elements // dma.n_total)

    @classmethod
    def _trusted(cls, dma: DMA, r_hat: float, phi_hat: float) -> "BeamGain":
        """The default (numba) plan for a checked focus: the simulator's beam of each segment."""
        self = object.__new__(cls)
        self.backend = BACKENDS[0]
        self._setup(dma, float(r_hat), float(phi_hat))
        self._block = max(1, 65536 // dma.n_total)
        return self

    def _setup(self, dma: DMA, r_hat: float, phi_hat: float) -> None:
        self.dma = dma
        self.focus = (r_hat, phi_hat)
        x, xx, hh, self._basis, self._w, self._norm, self._w64 = _beam_constants(dma)
        # sqrt(max(r^2 - 2 r cos(phi) x + x^2 + h^2, 0)) / lambda, the terms added in this order
        d_hat = np.empty(x.size)
        coef = 2.0 * r_hat * np.cos(phi_hat)
        if _numba is None:  # pragma: no cover
            np.multiply(x, coef, out=d_hat)
            np.subtract(r_hat * r_hat, d_hat, out=d_hat)
            d_hat += xx
            d_hat += hh
            np.maximum(d_hat, 0.0, out=d_hat)
            np.sqrt(d_hat, out=d_hat)
            d_hat /= dma.wavelength
        else:
            _beam_cycles(r_hat * r_hat, float(coef), x, xx, hh, dma.wavelength, d_hat)
        self._beam_cycles = d_hat

    def _gains(self, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """:meth:`__call__` (numba back-end) for checked 1-D float64 arrays r > 0 and phi."""
        out = np.empty(r.size)
        _fused_gains(r, phi, self._basis[0, 0], self._basis[1], self._basis[2], self._beam_cycles, self._w64,
                     self._norm, out)
        return out

    def __call__(self, r, phi) -> np.ndarray:
        """Relative gains at the positions (r, phi) (broadcast together), in [0, 1]."""
        r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
        shape = r.shape
        r, phi = r.ravel(), phi.ravel()
        out = np.empty(r.size)
        if self.backend == "numba":
            _fused_gains(np.ascontiguousarray(r), np.ascontiguousarray(phi), self._basis[0, 0], self._basis[1],
                         self._basis[2], self._beam_cycles, self._w64, self._norm, out)
            return out.reshape(shape)
        n, blk = self.dma.n_total, self._block
        cyc = np.empty((blk, n))
        tmp = np.empty((blk, n))
        ang = np.empty((blk, n), dtype=np.float32)
        trig = np.empty((blk, n), dtype=np.float32)
        coef = np.empty((blk, 3))
        for start in range(0, r.size, blk):
            m = min(blk, r.size - start)
            rb, pb = r[start:start + m], phi[start:start + m]
            coef[:m, 0] = rb * rb
            coef[:m, 1] = -2.0 * rb * np.cos(pb)
            coef[:m, 2] = 1.0
            c, t, a, g = cyc[:m], tmp[:m], ang[:m], trig[:m]
            np.matmul(coef[:m], self._basis, out=c)
            np.maximum(c, 0.0, out=c)
            np.sqrt(c, out=c)
            c -= self._beam_cycles          # (d - d_hat) / lambda, float64
            np.rint(c, out=t)
            c -= t                          # reduced to [-1/2, 1/2] cycles before leaving float64
            np.multiply(c, _TWO_PI, out=a, casting="same_kind")
            # numpy's pairwise float32 sum along the contiguous axis errs by ~log2(N) eps32, unlike a
            # sequential (BLAS) float32 dot product, whose error grows with N.
            np.cos(a, out=g)
            if self._w is not None:
                g *= self._w
            re = g.sum(axis=1).astype(np.float64)
            np.sin(a, out=g)
            if self._w is not None:
                g *= self._w
            im = g.sum(axis=1).astype(np.float64)
            out[start:start + m] = (re * re + im * im) / self._norm
        return np.minimum(out, 1.0).reshape(shape)


# --------------------------------------------------------------------------------------------------
# The burst channel of one simulated slot (nfsim.sim): h_LoS + one scatterer, without validation
# --------------------------------------------------------------------------------------------------
_CHANNEL_CONSTANTS: dict = {}


def _channel_constants(dma: DMA) -> tuple[np.ndarray, np.ndarray]:
    """(x_i, h_n^2) of ``_squared_distances``, once per array."""
    c = _CHANNEL_CONSTANTS.get(dma)
    if c is None:
        c = (dma.strip_offsets, dma.element_heights**2)
        if len(_CHANNEL_CONSTANTS) > 64:
            _CHANNEL_CONSTANTS.clear()
        _CHANNEL_CONSTANTS[dma] = c
    return c


def _burst_into(r, phi, sr, sphi, d, w, los_amp, x, h2, lam, out):  # pragma: no cover - compiled by numba
    """out = los_amp h_LoS(r, phi) + g h_LoS(sr, sphi), g = e^{-jw} e^{-jk d} lambda / (4 pi d), in one pass.

    Per element and position: the exact distance (as ``nfsim.los_channel``), the phasor
    polynomial of :func:`phasors` and lambda / (4 pi d); d > 0 is the UE-scatterer distance.
    """
    k = 2.0 * np.pi / lam
    c4 = lam / (4 * np.pi)
    a = c4 / d
    g = complex(math.cos(w), -math.sin(w)) * complex(math.cos(k * d), -math.sin(k * d)) * a
    c, cs = math.cos(phi), math.cos(sphi)
    inv_lam = 1.0 / lam
    cu_amp = los_amp * c4
    ne = h2.shape[0]
    for i in range(x.shape[0]):
        xi = x[i]
        base = r * r - 2.0 * r * c * xi + xi * xi
        base_s = sr * sr - 2.0 * sr * cs * xi + xi * xi
        for n in range(ne):
            du = math.sqrt(base + h2[n])
            ds = math.sqrt(base_s + h2[n])
            cu = du * inv_lam
            cu -= np.floor(cu + 0.5)
            ru, iu = _cis2pi(cu)
            au = cu_amp / du
            cs_ = ds * inv_lam
            cs_ -= np.floor(cs_ + 0.5)
            rs, is_ = _cis2pi(cs_)
            as_ = c4 / ds
            # e^{-j 2 pi c} = re - j im; g (rs - j is) as_
            gr = as_ * (g.real * rs + g.imag * is_)
            gi = as_ * (g.imag * rs - g.real * is_)
            out[i * ne + n] = complex(au * ru + gr, -au * iu + gi)


if _numba is not None:
    _burst_into = _numba.njit(fastmath=True, cache=True, nogil=True, error_model="numpy")(_burst_into)


def _burst_channel(dma: DMA, r: float, phi: float, scatterer: tuple[float, float], rng: np.random.Generator,
                   los_amplitude: float | None = None) -> np.ndarray:
    """h = a h_LoS(r, phi) + h_NLoS(scatterer) for checked floats: the simulator's burst channel.

    The same as ``channel(dma, r, phi, [scatterer], rng=rng)`` (``los_amplitude`` None) or
    ``los_amplitude * los_channel(...) + scatterer_channel(...)``, one draw from ``rng``, without
    validating the inputs again, fused in one compiled pass (within ~1e-15 relative, tested).
    """
    if _numba is None:  # pragma: no cover
        from .channel import los_channel, scatterer_channel

        los = los_channel(dma, r, phi)
        scat = scatterer_channel(dma, r, phi, scatterer[0], scatterer[1], rng=rng)
        return (los if los_amplitude is None else los_amplitude * los) + scat
    r, phi, sr, sphi = float(r), float(phi), float(scatterer[0]), float(scatterer[1])
    d = math.hypot(r * math.cos(phi) - sr * math.cos(sphi), r * math.sin(phi) - sr * math.sin(sphi))
    if not d > 0:
        raise NfsimValueError("'scatterer_r' must place the scatterer away from the UE (got distance 0)")
    x, h2 = _channel_constants(dma)
    w = rng.uniform(-np.pi, np.pi)  # the draw of scatterer_channel
    out = np.empty(dma.n_total, dtype=np.complex128)
    _burst_into(r, phi, sr, sphi, d, w, 1.0 if los_amplitude is None else float(los_amplitude), x, h2,
                dma.wavelength, out)
    return out
