"""Fast exact relative gain of one fixed beam at many UE positions (the simulator's per-TTI path).

The same quantity as :func:`nfsim.relative_gain`, |sum_n w_n e^{jk(r_n(p) - r_n(p_hat))}|^2 /
(sum w)^2 with the exact distances, organised for speed (see docs/performance.md):

- the beam's distances, the element constants x_i^2 + h_n^2 and the weights are computed once
  (a plan object, like scipy.signal's chirp-z "plan");
- distances and phase differences stay in float64 (they reach k r ~ 3e4 rad); the phase is
  reduced to [-pi, pi) in float64 and only then handed to float32 sin/cos, which numpy
  vectorises (~1 ns per element instead of ~17 ns for float64 here). The float32 rounding of a
  reduced phase is < 1.2e-7 rad and float32 sin/cos add < 7e-8, so each term is within ~2e-7
  and, with float64 accumulation, the gain within ~1e-6 of the complex128 reference (tested);
- points are processed in blocks that stay in the L2 cache, the element axis last.
"""

from __future__ import annotations

import numpy as np

from .._validate import check_real
from .dma import DMA

__all__ = ["BeamGain"]

_TWO_PI = 2.0 * np.pi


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

    def __init__(self, dma: DMA, r_hat: float, phi_hat: float, *, block_elements: int = 65536) -> None:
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

    def __call__(self, r, phi) -> np.ndarray:
        """Relative gains at the positions (r, phi) (broadcast together), in [0, 1]."""
        r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
        shape = r.shape
        r, phi = r.ravel(), phi.ravel()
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
