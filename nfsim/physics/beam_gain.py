"""Fast exact relative gain of a DL beam at many UE positions (the simulator's per-TTI path, Sec. 3.1).

The same quantity as :func:`nfsim.relative_gain`, |sum_n w_n e^{jk(r_n(p) - r_n(p_hat))}|^2 /
(sum w)^2 with the exact distances, organised for speed (docs/performance.md). Two plans, in the
style of scipy.signal's chirp-z plan (built once, applied many times):

- :class:`BeamGain`: one fixed focus p_hat. Its distances, the element constants and the weights
  are computed once; per position one fused float64 loop: squared distance as a*1 + b*x_n + c_n,
  sqrt, the phase reduced to [-1/2, 1/2] cycles, :func:`nfsim.physics.phasor.cis2pi` (no libm call,
  so LLVM vectorises the loop), weighted accumulation, normalisation and the clip to 1. Within
  ~1e-10 of the complex128 reference (tested). A ``"numpy"`` back-end (float64 phases, numpy's
  float32 sin/cos) is the second reference, within ~1e-6.
- :class:`MovingBeamGain`: a focus that moves with the position (one focus per TTI, e.g. a beam
  steered along a predicted track): the same loop with the focus distance computed per element
  and TTI as well (two square roots instead of one).

Positions passed to the ``gains`` methods are trusted: 1-D float64 arrays of equal length with
r > 0 (e.g. the samples of a validated track); ``__call__`` validates and broadcasts.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._validate import NfsimValueError, check_choice, check_real, check_scalar
from .dma import DMA, check_dma
from .phasor import cis2pi

__all__ = ["BeamGain", "MovingBeamGain", "BACKENDS"]

BACKENDS = ("numba", "numpy")
_TWO_PI = 2.0 * np.pi


@numba.njit(fastmath=True, cache=True, nogil=True)
def _fixed_gains(r, phi, inv_lam2, bx, bc, beam, w, norm, out):  # pragma: no cover - compiled by numba
    """min(|sum_n w_n e^{j 2 pi (d_n/lambda - d_hat_n/lambda)}|^2 / norm, 1) per point (r, phi), float64.

    (d/lambda)^2 = a + b x_n + c_n with a = r^2 / lambda^2 and b = -2 r cos(phi) (per point, in
    the loop: no temporaries); ``beam`` holds d_hat_n / lambda of the fixed focus.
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
            re, im = cis2pi(cyc)
            sr += w[i] * re
            si += w[i] * im
        g = (sr * sr + si * si) / norm
        out[p] = g if g < 1.0 else 1.0


@numba.njit(fastmath=True, cache=True, nogil=True)
def _moving_gains(r, phi, r_hat, phi_hat, inv_lam2, bx, bc, w, norm, out):  # pragma: no cover - compiled
    """:func:`_fixed_gains` with the focus (r_hat[p], phi_hat[p]) of each point.

    The focus distances d_hat_n / lambda are recomputed only when the focus changes from one
    point to the next: a beam refocused every few TTIs costs about a fixed beam's loop, one
    refocused every TTI about twice that.
    """
    n = bx.shape[0]
    beam = np.empty(n)
    prev_r, prev_phi = np.nan, np.nan
    for p in range(r.shape[0]):
        if r_hat[p] != prev_r or phi_hat[p] != prev_phi:
            prev_r, prev_phi = r_hat[p], phi_hat[p]
            ah = prev_r * prev_r * inv_lam2
            bh = -2.0 * prev_r * math.cos(prev_phi)
            for i in range(n):
                beam[i] = np.sqrt(max(ah + bh * bx[i] + bc[i], 0.0))
        ap = r[p] * r[p] * inv_lam2
        bp = -2.0 * r[p] * math.cos(phi[p])
        sr = 0.0
        si = 0.0
        for i in range(n):
            cyc = np.sqrt(max(ap + bp * bx[i] + bc[i], 0.0)) - beam[i]
            cyc -= np.floor(cyc + 0.5)
            re, im = cis2pi(cyc)
            sr += w[i] * re
            si += w[i] * im
        g = (sr * sr + si * si) / norm
        out[p] = g if g < 1.0 else 1.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _focus_cycles(r2, coef, x, xx, hh, lam, out):  # pragma: no cover - compiled by numba
    """out = sqrt(max(((r^2 - coef x) + x^2) + h^2, 0)) / lambda: the focus distances in cycles.

    No fastmath: IEEE operations in numpy's order, so the cycles are those of the numpy expression.
    """
    for n in range(x.shape[0]):
        v = ((r2 - coef * x[n]) + xx[n]) + hh[n]
        out[n] = math.sqrt(v if v > 0.0 else 0.0) / lam


_CONSTANTS: dict = {}


_LAST: tuple = (None, None)  # (the array of the latest call, its constants), rebound as one object


def _constants(dma: DMA) -> tuple:
    """The focus-independent arrays of one array (x, x^2, h^2, the distance basis, weights, norm), built once."""
    global _LAST
    last = _LAST  # one read: another thread may rebind it meanwhile
    if last[0] is dma:  # the usual call (every beam of a run): no hash, and no field-by-field equality with
        return last[1]  # an equal array of an earlier run (a study builds one per task)
    c = _CONSTANTS.get(dma)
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
        if len(_CONSTANTS) > 64:
            _CONSTANTS.clear()
        _CONSTANTS[dma] = c
    _LAST = (dma, c)
    return c


def _positions(r, phi) -> tuple[np.ndarray, np.ndarray]:
    """The trusted fast path's only check: two 1-D float64 arrays of one length (contiguous for the kernel)."""
    if not (isinstance(r, np.ndarray) and isinstance(phi, np.ndarray) and r.dtype == np.float64
            and phi.dtype == np.float64 and r.ndim == 1 and r.shape == phi.shape):
        raise NfsimValueError("'r' and 'phi' must be 1-D float64 arrays of one length for gains() "
                              f"(got {type(r).__name__} and {type(phi).__name__}); __call__ takes any real input")
    return np.ascontiguousarray(r), np.ascontiguousarray(phi)


class BeamGain:
    """Exact relative gain of the beam focused at (r_hat, phi_hat), evaluated at many positions.

    Parameters
    ----------
    dma : DMA
    r_hat, phi_hat : float
        The beam focus (polar, UE plane).
    block_elements : int
        Points x elements handled per block by the numpy back-end (~256 kB of float64 per temporary).
    backend : {"numba", "numpy"}
        The fused compiled loop (default) or the numpy reference.

    Examples
    --------
    >>> import numpy as np, nfsim
    >>> dma = nfsim.DMA()
    >>> beam = nfsim.BeamGain(dma, 25.0, 1.2)
    >>> r_track, phi_track = np.linspace(24.9, 25.1, 5), np.full(5, 1.2)
    >>> g = beam(r_track, phi_track)   # relative_gain(dma, r_track, phi_track, 25.0, 1.2), within 1e-10
    >>> bool(np.allclose(g, nfsim.relative_gain(dma, r_track, phi_track, 25.0, 1.2), atol=1e-10))
    True
    """

    def __init__(self, dma: DMA, r_hat: float, phi_hat: float, *, block_elements: int = 65536,
                 backend: str = "numba") -> None:
        check_dma(dma)
        backend = check_choice("backend", backend, BACKENDS)
        self._setup(dma, check_scalar("r_hat", r_hat, gt=0.0), check_scalar("phi_hat", phi_hat), backend,
                    block_elements)

    @classmethod
    def trusted(cls, dma: DMA, r_hat: float, phi_hat: float) -> "BeamGain":
        """The numba plan of a focus already checked (floats, r_hat > 0: a policy's beam), without the checks."""
        self = object.__new__(cls)
        self._setup(dma, r_hat, phi_hat, "numba", 65536)
        return self

    def _setup(self, dma: DMA, r_hat: float, phi_hat: float, backend: str, block_elements: int) -> None:
        self.backend, self.dma, self.focus = backend, dma, (r_hat, phi_hat)
        x, xx, hh, self._basis, self._w, self._norm, self._w64 = _constants(dma)
        # sqrt(max(r^2 - 2 r cos(phi) x + x^2 + h^2, 0)) / lambda, the terms added in this order
        self._beam_cycles = np.empty(x.size)
        _focus_cycles(r_hat * r_hat, float(2.0 * r_hat * np.cos(phi_hat)), x, xx, hh, dma.wavelength,
                      self._beam_cycles)
        self._block = max(1, block_elements // dma.n_total)

    def gains(self, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """The fast path (numba): relative gains at trusted positions, 1-D float64 arrays r > 0 and phi."""
        r, phi = _positions(r, phi)
        out = np.empty(r.size)
        _fixed_gains(r, phi, self._basis[0, 0], self._basis[1], self._basis[2], self._beam_cycles, self._w64,
                     self._norm, out)
        return out

    def gains_into(self, r: np.ndarray, phi: np.ndarray, out: np.ndarray) -> None:
        """:meth:`gains` written into ``out``: trusted 1-D C-contiguous float64 arrays of one length
        (e.g. slices of a track and of the simulator's gain cache; no copies, no checks)."""
        _fixed_gains(r, phi, self._basis[0, 0], self._basis[1], self._basis[2], self._beam_cycles, self._w64,
                     self._norm, out)

    def __call__(self, r, phi) -> np.ndarray:
        """Relative gains at the positions (r, phi) (validated, broadcast together), in [0, 1]."""
        r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
        shape = r.shape
        r, phi = np.ascontiguousarray(r.ravel()), np.ascontiguousarray(phi.ravel())
        if self.backend == "numba":
            return self.gains(r, phi).reshape(shape)
        return self._numpy(r, phi).reshape(shape)

    def _numpy(self, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """The numpy back-end: blocks of points in the L2 cache, float64 phases, float32 sin/cos."""
        out = np.empty(r.size)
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
        return np.minimum(out, 1.0)


class MovingBeamGain:
    """Exact relative gain of a beam whose focus moves: the focus (r_hat_k, phi_hat_k) serves position k.

    For a beam steered along a predicted track (refocused every TTI or every few): the same
    quantity as ``relative_gain(dma, r, phi, r_hat, phi_hat)`` element-wise, within ~1e-10
    (tests/test_kernel.py), at about twice the cost per element and TTI of a fixed-focus
    :class:`BeamGain` when the focus changes every TTI (a second square root per element;
    docs/performance.md), and close to its cost when it is held for a few TTIs at a time.

    Examples
    --------
    >>> import numpy as np, nfsim
    >>> dma = nfsim.DMA()
    >>> plan = nfsim.MovingBeamGain(dma)
    >>> r = np.linspace(10.0, 10.5, 4); phi = np.full(4, 1.0)
    >>> g = plan(r, phi, r + 0.01, phi)   # each position against its own focus, 1 cm behind
    >>> bool(np.allclose(g, nfsim.relative_gain(dma, r, phi, r + 0.01, phi), atol=1e-10))
    True
    """

    def __init__(self, dma: DMA) -> None:
        self.dma = check_dma(dma)
        _, _, _, self._basis, _, self._norm, self._w64 = _constants(dma)

    def gains(self, r: np.ndarray, phi: np.ndarray, r_hat: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        """The fast path: 1-D float64 arrays of one length, trusted positions (r > 0); the foci are checked.

        The foci come from a policy's beam schedule: a NaN or a focus at r_hat <= 0 is refused here
        (the kernel's clip to 1 would otherwise hide it as a perfect gain).
        """
        r, phi = _positions(r, phi)
        r_hat, phi_hat = _positions(r_hat, phi_hat)
        if r_hat.shape != r.shape:
            raise NfsimValueError(f"'r_hat' must have one focus per position (got {r_hat.size} for {r.size})")
        if not (np.all(r_hat > 0.0) and np.isfinite(r_hat).all() and np.isfinite(phi_hat).all()):
            bad = np.flatnonzero(~((r_hat > 0.0) & np.isfinite(r_hat) & np.isfinite(phi_hat)))[0]
            raise NfsimValueError(f"'r_hat' and 'phi_hat' must be finite with r_hat > 0 (got ({r_hat[bad]!r}, "
                                  f"{phi_hat[bad]!r}) at position {bad})")
        out = np.empty(r.size)
        _moving_gains(r, phi, r_hat, phi_hat, self._basis[0, 0], self._basis[1], self._basis[2], self._w64,
                      self._norm, out)
        return out

    def __call__(self, r, phi, r_hat, phi_hat) -> np.ndarray:
        """Relative gains of each position against its own focus (validated, broadcast together), in [0, 1]."""
        arrays = (check_real("r", r, gt=0.0), check_real("phi", phi), check_real("r_hat", r_hat, gt=0.0),
                  check_real("phi_hat", phi_hat))
        try:
            r, phi, r_hat, phi_hat = np.broadcast_arrays(*arrays)
        except ValueError:
            raise NfsimValueError("'r', 'phi', 'r_hat' and 'phi_hat' must broadcast together (got shapes "
                                  f"{', '.join(str(np.shape(a)) for a in arrays)})") from None
        shape = r.shape
        flat = [np.ascontiguousarray(a.ravel()) for a in (r, phi, r_hat, phi_hat)]
        return self.gains(*flat).reshape(shape)
