"""The chapter's closed-form limits as compiled kernels: eq. (Dr), eq. (Dphi), the exact azimuth limits.

One formula, one place: the public functions (:func:`nfsim.depth_limits`,
:func:`nfsim.angular_width`, :func:`nfsim.angular_limits`, :func:`nfsim.coherence_distance`),
the grid of Algorithm 1 and the trackers all evaluate these, so a number is the same wherever
it is computed. The kernels take the per-array constants, not a DMA:

* ``r_lim`` = r_lim,kappa = 2 d_e^2 (N_e - 1)^2 / (lambda a_kappa^2), beyond which Delta^+ is
  infinite (:func:`nfsim.focus_limit_range`);
* ``step`` = zeta_kappa lambda / (pi N_m d_m), the change of cos(phi) at which the azimuth gain
  falls to kappa (:func:`nfsim.physics.angular.cos_step`).

Each scalar formula (``depth_pair``, ``width_pair``...) is a numba function inlined into the
array kernels here and into the grid's kernels, compiled without fastmath: IEEE float64
operations and the libm ``sin`` that numpy's float64 ``sin`` also calls (checked bit for bit on
5e6 arguments on this machine). The exact azimuth limits need ``arccos``, and numpy's float64
``arccos`` is not libm's here (the last ulp differs for ~9 % of arguments, measured): they stay
one numpy expression, :func:`exact_limits`, so the simulator's numbers do not move by an ulp.
Inputs are trusted (r > 0, phi in [0, pi], r_lim > 0, step >= 0): the public functions validate.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .fmath import sin as _sin, vacos, vcos

__all__ = ["depth_pair", "width_closed", "coherence_from", "depth_closed_form", "range_regions", "width_closed_form",
           "exact_limits", "coherence_closed", "coherence_closed_form"]

_inline = numba.njit(cache=True, nogil=True, error_model="numpy")  # small: LLVM inlines it
_kernel = numba.njit(cache=True, nogil=True, error_model="numpy")


@_inline
def depth_pair(r, r_lim):  # pragma: no cover - compiled
    """(Delta^-, Delta^+) of eq. (Dr) at range r: r^2 / (r_lim + r) and r^2 / (r_lim - r), inf from r_lim on."""
    return r * r / (r_lim + r), (r * r / (r_lim - r) if r < r_lim else math.inf)


@_inline
def width_closed(phi, step):  # pragma: no cover - compiled
    """Delta(phi) of eq. (Dphi): |step / sin(phi)|, inf where sin(phi) is 0 (the array's sides)."""
    sn = _sin(phi)
    return math.inf if sn == 0.0 else abs(step / sn)


@_kernel
def _depth_kernel(r, r_lim, minus, plus):  # pragma: no cover - compiled
    for j in range(r.shape[0]):
        minus[j], plus[j] = depth_pair(r[j], r_lim[j])


@_kernel
def regions_kernel(r, r_lim, out):  # pragma: no cover - compiled
    for j in range(r.shape[0]):
        m, p = depth_pair(r[j], r_lim)
        out[j, 0] = r[j] - m
        out[j, 1] = r[j] + p


@_kernel
def _width_kernel(phi, step, out):  # pragma: no cover - compiled
    for j in range(phi.shape[0]):
        out[j] = width_closed(phi[j], step[j])


@_inline
def coherence_from(r, minus, width):  # pragma: no cover - compiled
    """c_kappa = min{Delta^-, |2 r sin(min(Delta_phi, pi) / 2)|}: the depth limit or the chord of the beam width."""
    chord = 2.0 * r * _sin(0.5 * min(width, math.pi))
    return min(minus, abs(chord))


@_kernel
def coherence_closed(r, phi, r_lim, step):  # pragma: no cover - compiled
    """c_kappa with eq. (Dr) and eq. (Dphi), for floats (Alg. 2 step 14)."""
    return coherence_from(r, depth_pair(r, r_lim)[0], width_closed(phi, step))


@_kernel
def _coherence_kernel(r, phi, r_lim, step, out):  # pragma: no cover - compiled
    for j in range(r.shape[0]):
        out[j] = coherence_from(r[j], depth_pair(r[j], r_lim[j])[0], width_closed(phi[j], step[j]))


@_kernel
def _coherence_width_kernel(r, r_lim, width, out):  # pragma: no cover - compiled
    for j in range(r.shape[0]):
        out[j] = coherence_from(r[j], depth_pair(r[j], r_lim[j])[0], width[j])


def _flat(x) -> tuple[np.ndarray, tuple]:
    a = np.asarray(x, dtype=np.float64)
    return np.ascontiguousarray(a).reshape(-1), a.shape


def _pairs(a, b) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Two float64 arrays broadcast together and flattened (contiguous), with their common shape."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape, b.shape)
    return _owned(a, shape), _owned(b, shape), shape


def _owned(a: np.ndarray, shape: tuple) -> np.ndarray:
    """``a`` broadcast to ``shape``, flat, contiguous and writeable (numba warns on read-only views)."""
    if a.shape == shape:
        return np.ascontiguousarray(a).reshape(-1)
    return np.broadcast_to(a, shape).reshape(-1).copy()


def _shaped(a: np.ndarray, shape: tuple):
    """The result in the inputs' shape: a numpy scalar for scalar inputs (as numpy's own ufuncs give)."""
    return a.reshape(shape)[()] if shape == () else a.reshape(shape)


def depth_closed_form(r, r_lim) -> tuple[np.ndarray, np.ndarray]:
    """(Delta^-, Delta^+) of eq. (Dr) for float64 r > 0 and r_lim, broadcast (Delta^+ = inf for r >= r_lim)."""
    r, r_lim, shape = _pairs(r, r_lim)
    minus, plus = np.empty(r.size), np.empty(r.size)
    _depth_kernel(r, r_lim, minus, plus)
    return _shaped(minus, shape), _shaped(plus, shape)


def range_regions(ranges: np.ndarray, r_lim: float) -> np.ndarray:
    """[r - Delta^-, r + Delta^+] of eq. (Dr) for each range of a 1-D array, shape (S_r, 2) (Alg. 1 levels)."""
    flat, _ = _flat(ranges)
    out = np.empty((flat.size, 2))
    regions_kernel(flat, float(r_lim), out)
    return out


def width_closed_form(phi, step) -> np.ndarray:
    """Delta(phi) of eq. (Dphi) for float64 phi in [0, pi] and step, broadcast (inf at the sides)."""
    phi, step, shape = _pairs(phi, step)
    out = np.empty(phi.size)
    _width_kernel(phi, step, out)
    return _shaped(out, shape)


def exact_limits(phi, step) -> tuple[np.ndarray, np.ndarray]:
    """(Delta^-, Delta^+) from |cos(phi) - cos(phi -+ Delta)| = step, arccos in closed form (numpy: see module).

    Where no solution exists in a direction the limit is the distance to that side (phi, pi - phi).
    ``phi`` in [0, pi] and ``step`` broadcast.
    """
    phi, step = np.broadcast_arrays(np.asarray(phi, dtype=np.float64), np.asarray(step, dtype=np.float64))
    c = vcos(phi)
    plus = np.where(c - step >= -1.0, vacos(np.clip(c - step, -1.0, 1.0)) - phi, np.pi - phi)
    minus = np.where(c + step <= 1.0, phi - vacos(np.clip(c + step, -1.0, 1.0)), phi)
    return np.maximum(minus, 0.0), np.maximum(plus, 0.0)


def coherence_closed_form(r, phi, r_lim, step, angular: str = "closed") -> np.ndarray:
    """c_kappa ~ min{Delta^-_kappa(r), |2 r sin(Delta_kappa(phi) / 2)|}, broadcast (Sec. 3.3.1).

    ``angular="closed"``: eq. (Dphi); ``"exact"``: the smaller exact limit (:func:`exact_limits`,
    numpy), then the same compiled formula (:func:`coherence_from`).
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (r, phi, r_lim, step)))
    shape = arrays[0].shape
    r, phi, r_lim, step = (np.ascontiguousarray(a).reshape(-1) for a in arrays)
    out = np.empty(r.size)
    if angular == "closed":
        _coherence_kernel(r, phi, r_lim, step, out)
    else:
        width = np.ascontiguousarray(np.minimum(*exact_limits(phi, step)), dtype=np.float64)
        _coherence_width_kernel(r, r_lim, width, out)
    return _shaped(out, shape)
