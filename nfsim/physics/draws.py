"""Random draws that are the same bits on every machine: standard normals and exponentials from uniforms.

numpy's ``Generator.standard_normal`` and ``exponential`` are ziggurat samplers whose tails call
the C library's ``log1p``, and a libm's last bits depend on the CPU (glibc picks an FMA or an SSE2
build at load time). The uniforms a Generator draws are exact (53 bits of its bit stream,
``random()``), so nfsim draws its normals and exponentials from them with its own machine-independent
elementary functions (:mod:`nfsim.physics.fmath`):

- :func:`standard_normals`: the Box-Muller transform, a pair per two uniforms,
  sqrt(-2 ln(1 - u_1)) (cos 2 pi u_2, sin 2 pi u_2) (the angle by the kernels' phasor polynomial);
- :func:`exponentials`: inversion, -scale ln(1 - u).

Both are exact in distribution (up to float64 rounding of the transforms) and tested against the
normal and exponential laws (tests/test_draws.py).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._validate import check_rng, check_scalar
from .fmath import log, log1p
from .phasor import cis2pi, reduce_cycles

__all__ = ["standard_normals", "exponentials", "box_muller"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def box_muller(u, out):  # pragma: no cover - compiled by numba
    """out[2i], out[2i+1] = sqrt(-2 ln(1 - u[2i])) (cos, sin)(2 pi u[2i+1]): standard normals from uniforms in [0, 1).

    ``len(out) <= len(u)``, ``len(u)`` even; 1 - u is exact and in (0, 1], so the logarithm is finite.
    The radii first (a logarithm each), then the angles with the kernels' phasor polynomial
    (:func:`nfsim.physics.phasor.cis2pi`, error < 4e-12: the normals' law is unchanged to that
    order), a loop that vectorises.
    """
    pairs = out.shape[0] // 2 + out.shape[0] % 2
    rad = np.empty(pairs)
    for i in range(pairs):
        rad[i] = math.sqrt(-2.0 * log(1.0 - u[2 * i]))
    full = out.shape[0] // 2
    for i in range(full):
        c, s = cis2pi(reduce_cycles(u[2 * i + 1]))
        out[2 * i] = rad[i] * c
        out[2 * i + 1] = rad[i] * s
    if full < pairs:  # an odd count: the first member of the last pair
        c, s = cis2pi(reduce_cycles(u[2 * full + 1]))
        out[2 * full] = rad[full] * c


def standard_normals(rng: np.random.Generator, shape) -> np.ndarray:
    """prod(shape) standard normals (C order) from ``rng``'s uniforms by :func:`box_muller`.

    Consumes 2 ceil(n / 2) uniforms (an odd count leaves the second normal of its last pair unused).
    """
    check_rng("rng", rng)
    n = math.prod(shape) if isinstance(shape, tuple) else int(shape)
    out = np.empty(n)
    if n:
        box_muller(rng.random(n + n % 2), out)
    return out.reshape(shape)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inversion(u, scale, out):  # pragma: no cover - compiled by numba
    for i in range(u.shape[0]):
        out[i] = -scale * log1p(-u[i])


def exponentials(rng: np.random.Generator, scale: float = 1.0, size=None):
    """Exponential draws of mean ``scale`` (> 0) from ``rng``'s uniforms by inversion, -scale ln(1 - u).

    ``size=None`` returns a float (one uniform), else an array of that shape.
    """
    check_rng("rng", rng)
    scale = check_scalar("scale", scale, gt=0.0)
    u = np.atleast_1d(rng.random(size))
    out = np.empty(u.size)
    _inversion(np.ascontiguousarray(u.ravel()), scale, out)
    return float(out[0]) if size is None else out.reshape(u.shape if size is not None else ())
