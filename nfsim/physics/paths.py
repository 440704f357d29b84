"""Multipath channels from traced propagation paths: the exact per-element response of each path.

A ray tracer (:mod:`nfsim.scenes`) finds the paths between one reference point of the array and a UE:
the line of sight and specular reflections off planar faces. It traces with one antenna per end,
because a per-element trace of the chapter's 2000-element DMA does not fit in memory; this module
gives each element its own response, exactly, from the traced geometry:

* a specular path with reflections off planes P_1, ..., P_m (in order from the BS) has, from element
  e, the length |e - S| with S the UE mirrored in P_m, then in P_(m-1), ..., then in P_1 (the image
  source: unfolding the path makes it straight), so its response is the chapter's spherical wave
  g lambda / (4 pi |e - S|) e^{-jk |e - S|} from S, eq. (LoS_TX_to_UE_channel) with the element
  distances measured from the image;
* ``g`` is the path's coefficient relative to free space over its length (the product of its
  reflection coefficients and of the antennas' polarisation projections, as traced); the line of
  sight has g = 1 in free space, and then the path channel is :func:`~nfsim.physics.channel.los_channel`
  itself, bit for bit.

Coordinates are the base station's frame (:mod:`nfsim.physics.dma`): x along the array, y its
boresight, z up, the origin at the centre of the strips in the UE plane; element (i, n) sits at
(x_i, 0, h_n) (``DMA.element_positions``). Every function is pure and vectorised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, as_float_array, check_real
from .channel import los_channel
from .dma import DMA, check_dma
from .fmath import cos as _cos, sin as _sin
from .phasor import cis2pi, reduce_cycles

__all__ = ["PathSet", "mirror", "image_sources", "reflection_planes", "path_channel", "image_waves_into",
           "weighted_correlations", "LOS_FREE_SPACE"]


def mirror(points, normal, offset) -> np.ndarray:
    """Points mirrored in the plane {p : n . p = c}: p - 2 (n . p - c) n, for a unit normal n.

    ``points`` (..., 3), ``normal`` (..., 3) and ``offset`` (...) broadcast against each other.
    """
    p = np.asarray(points, dtype=float)
    n = np.asarray(normal, dtype=float)
    c = np.asarray(offset, dtype=float)
    # the dot product written out: IEEE products and sums in one order on every machine
    s = (p[..., 0] * n[..., 0] + p[..., 1] * n[..., 1] + p[..., 2] * n[..., 2]) - c
    return p - 2.0 * s[..., None] * n


def image_sources(ue, normals, offsets, depth) -> np.ndarray:
    """The image of a UE for each path: the UE mirrored in the path's planes from the last to the first.

    Parameters
    ----------
    ue : array_like, shape (..., 3)
        The UE's position in the BS frame [m] (or several: one image set each).
    normals : array_like, shape (P, D, 3)
        Unit normals of each path's reflecting planes, in order from the BS (unused rows past ``depth``).
    offsets : array_like, shape (P, D)
        The planes' offsets c of n . p = c [m].
    depth : array_like of int, shape (P,)
        Each path's number of reflections (0: the line of sight, whose image is the UE).

    Returns
    -------
    ndarray, shape (..., P, 3)
        The image sources S: the length of path p from a point e is |e - S_p| (module docstring).
    """
    normals = np.asarray(normals, dtype=float)
    offsets = np.asarray(offsets, dtype=float)
    depth = np.asarray(depth, dtype=np.int64)
    ue = np.asarray(ue, dtype=float)
    img = np.broadcast_to(ue[..., None, :], ue.shape[:-1] + (depth.size, 3)).copy()
    for level in range(normals.shape[1] - 1, -1, -1):
        on = depth > level
        if on.any():
            img[..., on, :] = mirror(img[..., on, :], normals[on, level], offsets[on, level])
    return img


def reflection_planes(start, vertices, end) -> tuple[np.ndarray, np.ndarray]:
    """The planes of a specular path from its traced vertices: at each vertex v, the normal bisects the
    directions to the previous and the next point (the law of reflection), and the plane holds v.

    Parameters
    ----------
    start, end : array_like, shape (3,)
        The path's ends (the BS's reference point, the UE).
    vertices : array_like, shape (m, 3)
        Its reflection points, in order from ``start``.

    Returns
    -------
    (ndarray (m, 3), ndarray (m,))
        Unit normals (pointing to the side the path lies on) and offsets n . v.
    """
    pts = np.vstack([np.asarray(start, dtype=float)[None], np.asarray(vertices, dtype=float).reshape(-1, 3),
                     np.asarray(end, dtype=float)[None]])
    v = pts[1:-1]
    to_prev = pts[:-2] - v
    to_next = pts[2:] - v
    n = to_prev / _norms(to_prev) + to_next / _norms(to_next)
    norm = _norms(n)
    if np.any(norm <= 1e-9):
        raise NfsimValueError("'vertices' must be specular reflection points (got a vertex on the straight "
                              "line between its neighbours: not a reflection)")
    n = n / norm
    return n, np.sum(n * v, axis=-1)


def _norms(v: np.ndarray) -> np.ndarray:
    """|v| along the last axis (of 3), written out: one order of IEEE operations on every machine."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])[..., None]


@dataclass(frozen=True)
class PathSet:
    """The propagation paths of one UE position, in the BS frame.

    Parameters
    ----------
    gain : complex array, shape (P,)
        Each path's coefficient relative to free space over its length (module docstring).
    depth : int array, shape (P,)
        Its number of specular reflections; 0 is the line of sight.
    normals : array, shape (P, D, 3)
        Unit normals of its planes, in order from the BS; rows at and past ``depth`` are ignored.
    offsets : array, shape (P, D)
        The planes' offsets [m].
    """

    gain: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray

    def __post_init__(self) -> None:
        gain = np.asarray(self.gain)
        if gain.ndim != 1 or gain.dtype.kind not in "fc":
            raise NfsimTypeError(f"'gain' must be a 1-D complex array (got {gain.dtype} with shape {gain.shape})")
        gain = gain.astype(complex)
        if not np.isfinite(gain).all():
            raise NfsimValueError("'gain' must be finite (got a non-finite entry)")
        p = gain.size
        depth = np.asarray(self.depth)
        if depth.shape != (p,) or depth.dtype.kind not in "iu" or (depth < 0).any():
            raise NfsimValueError(f"'depth' must hold {p} non-negative integers (got {depth!r})")
        normals = as_float_array("normals", self.normals)
        offsets = as_float_array("offsets", self.offsets)
        levels = normals.shape[1] if normals.ndim == 3 else -1
        if normals.shape != (p, levels, 3) or offsets.shape != (p, levels) or (p and depth.max() > levels):
            raise NfsimValueError(f"'normals' and 'offsets' must have shapes ({p}, D, 3) and ({p}, D) with "
                                  f"D >= max depth (got {normals.shape} and {offsets.shape})")
        check_real("normals", normals)
        check_real("offsets", offsets)
        for name, value in (("gain", gain), ("depth", depth.astype(np.int64)), ("normals", normals),
                            ("offsets", offsets)):
            value = np.array(value)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n_paths(self) -> int:
        """The number of paths P."""
        return int(self.gain.size)

    @property
    def has_los(self) -> bool:
        """Whether the line of sight is among the paths (False: it is blocked)."""
        return bool(np.any(self.depth == 0))


# the line of sight alone, in free space
LOS_FREE_SPACE = PathSet(gain=np.ones(1, complex), depth=np.zeros(1, np.int64), normals=np.zeros((1, 0, 3)),
                         offsets=np.zeros((1, 0)))


def path_channel(dma: DMA, r: float, phi: float, paths: PathSet) -> np.ndarray:
    """The multipath channel h = sum_p g_p lambda / (4 pi |e - S_p|) e^{-jk |e - S_p|} of a UE at (r, phi).

    The line of sight (depth 0) is g times :func:`~nfsim.physics.channel.los_channel`, eq.
    (LoS_TX_to_UE_channel); a reflected path is the same spherical wave from its image source
    (:func:`image_sources`), element by element. ``(r, phi)`` are the UE's polar coordinates in the
    BS frame (the UE plane, z = 0).

    Returns
    -------
    ndarray, shape (N,)
        The channel to every element (zeros without paths).
    """
    check_dma(dma)
    r = float(check_real("r", r, gt=0.0))
    phi = float(check_real("phi", phi))
    if not isinstance(paths, PathSet):
        raise NfsimTypeError(f"'paths' must be a PathSet (got {type(paths).__name__})")
    h = np.zeros(dma.n_total, complex)
    los = paths.depth == 0
    if los.any():
        h += np.sum(paths.gain[los]) * los_channel(dma, r, phi)
    refl = ~los
    if refl.any():
        ue = np.array([r * float(_cos(phi)), r * float(_sin(phi)), 0.0])
        img = image_sources(ue, paths.normals[refl], paths.offsets[refl], paths.depth[refl])
        image_waves_into(img[None], paths.gain[refl], dma.element_positions, dma.wavelength, h[None])
    return h


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _image_waves_kernel(img, g_re, g_im, pos, lam, out):  # pragma: no cover - compiled by numba
    """out[t, e] += sum_p g_p lambda / (4 pi d) e^{-j 2 pi d / lambda}, d = |pos_e - img[t, p]|. No fastmath: the
    same bits on every machine (plain IEEE products and sums, sqrt, the phasor polynomial)."""
    c4 = lam / (4 * math.pi)
    inv_lam = 1.0 / lam
    for t in range(img.shape[0]):
        for e in range(pos.shape[0]):
            acc_r = 0.0
            acc_i = 0.0
            for p in range(img.shape[1]):
                dx = pos[e, 0] - img[t, p, 0]
                dy = pos[e, 1] - img[t, p, 1]
                dz = pos[e, 2] - img[t, p, 2]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                cr, ci = cis2pi(reduce_cycles(d * inv_lam))  # e^{-j 2 pi c} = cr - j ci
                a = c4 / d
                acc_r += a * (g_re[p] * cr + g_im[p] * ci)
                acc_i += a * (g_im[p] * cr - g_re[p] * ci)
            out[t, e] += complex(acc_r, acc_i)


def image_waves_into(img: np.ndarray, gain: np.ndarray, positions: np.ndarray, wavelength: float,
                     out: np.ndarray) -> None:
    """Add the spherical waves of image sources to channels: ``out[t] += sum_p gain[p] lambda / (4 pi |e - img[t, p]|)
    e^{-jk |e - img[t, p]|}`` for every element position e (eq. (LoS_TX_to_UE_channel) from each image).

    ``img`` (T, P, 3), ``gain`` (P,) complex, ``positions`` (N, 3), ``out`` (T, N) complex128, C-contiguous.
    """
    gain = np.asarray(gain, dtype=complex)
    _image_waves_kernel(np.ascontiguousarray(img, dtype=float), np.ascontiguousarray(gain.real),
                        np.ascontiguousarray(gain.imag), np.ascontiguousarray(positions, dtype=float),
                        float(wavelength), out)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _correlations_kernel(h, b, w, out):  # pragma: no cover - compiled by numba
    """out[t, c] = |sum_e w_e conj(b[t, c, e]) h[t, e]|^2, summed in element order (no fastmath)."""
    for t in range(h.shape[0]):
        for c in range(b.shape[1]):
            acc_r = 0.0
            acc_i = 0.0
            for e in range(h.shape[1]):
                br, bi = b[t, c, e].real, b[t, c, e].imag
                hr, hi = h[t, e].real, h[t, e].imag
                acc_r += w[e] * (br * hr + bi * hi)
                acc_i += w[e] * (br * hi - bi * hr)
            out[t, c] = acc_r * acc_r + acc_i * acc_i


def weighted_correlations(h: np.ndarray, beams: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """|sum_e w_e b_e^* h_e|^2 of channels ``h`` (T, N) against beam vectors ``beams`` (T, C, N), or (C, N) shared
    by every channel: the focused correlation of Sec. 3.1's relative gain, one sequential sum per pair, so the
    same bits on every machine. Returns (T, C)."""
    h = np.ascontiguousarray(h, dtype=complex)
    beams = np.asarray(beams, dtype=complex)
    if beams.ndim == 2:
        beams = np.broadcast_to(beams, (h.shape[0],) + beams.shape)
    out = np.empty(beams.shape[:2])
    _correlations_kernel(h, np.ascontiguousarray(beams), np.ascontiguousarray(weights, dtype=float), out)
    return out
