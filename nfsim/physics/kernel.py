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

import numpy as np

from .._validate import NfsimValueError, check_real
from .dma import DMA

__all__ = ["BeamGain", "BACKENDS", "phasors"]

_TWO_PI = 2.0 * np.pi


try:  # numba is a dependency; the numpy path stays as the fallback and as a second reference
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None


def _fused_gains(a, b, bx, bc, beam, w, out):  # pragma: no cover - compiled by numba
    """sum_n w_n e^{j 2 pi (d_n/lambda - d_hat_n/lambda)} per point, fused in one pass, float64.

    (d/lambda)^2 = a + b x_n + c_n; the phase is reduced to [-1/2, 1/2] cycles, the quarter
    angle y in [-pi/4, pi/4] gets Taylor polynomials (errors < 1e-11) and two double-angle
    steps give sin and cos of the full angle: no libm call, so LLVM vectorises the loop.
    """
    n = bx.shape[0]
    for p in range(a.shape[0]):
        ap, bp = a[p], b[p]
        sr = 0.0
        si = 0.0
        for i in range(n):
            cyc = np.sqrt(ap + bp * bx[i] + bc[i]) - beam[i]
            cyc -= np.floor(cyc + 0.5)
            y = cyc * 1.5707963267948966  # (2 pi cyc) / 4
            y2 = y * y
            sn = y * (1.0 + y2 * (-1.6666666666666666e-01 + y2 * (8.3333333333333333e-03 + y2 * (
                -1.9841269841269841e-04 + y2 * (2.7557319223985891e-06 + y2 * -2.5052108385441720e-08)))))
            cs = 1.0 + y2 * (-0.5 + y2 * (4.1666666666666667e-02 + y2 * (-1.3888888888888889e-03 + y2 * (
                2.4801587301587302e-05 + y2 * (-2.7557319223985891e-07 + y2 * 2.0876756987868099e-09)))))
            s2 = 2.0 * sn * cs
            c2 = cs * cs - sn * sn
            sr += w[i] * (c2 * c2 - s2 * s2)
            si += w[i] * (2.0 * s2 * c2)
        out[p] = sr * sr + si * si


def _fused_phasors(cycles, out):  # pragma: no cover - compiled by numba
    """out = exp(-2 pi j cycles) for float64 cycles (e.g. distance / lambda), same polynomials."""
    flat_c = cycles.ravel()
    flat_o = out.ravel()
    for i in range(flat_c.shape[0]):
        cyc = flat_c[i]
        cyc -= np.floor(cyc + 0.5)
        y = cyc * 1.5707963267948966
        y2 = y * y
        sn = y * (1.0 + y2 * (-1.6666666666666666e-01 + y2 * (8.3333333333333333e-03 + y2 * (
            -1.9841269841269841e-04 + y2 * (2.7557319223985891e-06 + y2 * -2.5052108385441720e-08)))))
        cs = 1.0 + y2 * (-0.5 + y2 * (4.1666666666666667e-02 + y2 * (-1.3888888888888889e-03 + y2 * (
            2.4801587301587302e-05 + y2 * (-2.7557319223985891e-07 + y2 * 2.0876756987868099e-09)))))
        s2 = 2.0 * sn * cs
        c2 = cs * cs - sn * sn
        flat_o[i] = complex(c2 * c2 - s2 * s2, -2.0 * s2 * c2)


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
        backend = BACKENDS[0] if backend is None else backend
        if backend not in BACKENDS:
            raise NfsimValueError(f"'backend' must be one of {', '.join(BACKENDS)} (got {backend!r})")
        self.backend = backend
        r_hat = float(check_real("r_hat", r_hat, gt=0.0))
        phi_hat = float(check_real("phi_hat", phi_hat))
        self.dma = dma
        self.focus = (r_hat, phi_hat)
        x = np.repeat(dma.strip_offsets, dma.n_elements)
        h = np.tile(dma.element_heights, dma.n_microstrips)
        inv_lam2 = 1.0 / dma.wavelength**2
        # (d / lambda)^2 = [r^2, -2 r cos(phi), 1] . [1, x, x^2 + h^2] / lambda^2: one small matmul
        # per block builds the squared distances of many points at once (in cycles^2).
        self._basis = np.stack([np.full_like(x, inv_lam2), x * inv_lam2, (x * x + h * h) * inv_lam2])
        d_hat = np.sqrt(r_hat * r_hat - 2.0 * r_hat * np.cos(phi_hat) * x + x * x + h * h)
        self._beam_cycles = d_hat / dma.wavelength
        if dma.attenuation > 0:
            self._w = dma.amplitude_taper.astype(np.float32)
            self._norm = float(np.sum(dma.amplitude_taper)) ** 2
        else:
            self._w = None
            self._norm = float(dma.n_total) ** 2
        self._block = max(1, block_elements // dma.n_total)
        self._w64 = dma.amplitude_taper if dma.attenuation > 0 else np.ones(dma.n_total)

    def __call__(self, r, phi) -> np.ndarray:
        """Relative gains at the positions (r, phi) (broadcast together), in [0, 1]."""
        r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
        shape = r.shape
        r, phi = r.ravel(), phi.ravel()
        out = np.empty(r.size)
        if self.backend == "numba":
            inv_lam2 = self._basis[0, 0]
            _fused_gains(r * r * inv_lam2, -2.0 * r * np.cos(phi), self._basis[1], self._basis[2], self._beam_cycles,
                         self._w64, out)
            return np.minimum(out / self._norm, 1.0).reshape(shape)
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
