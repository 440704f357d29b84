"""Fusing position estimates of one UE from several base stations (cooperative localisation, chapter Sec. 6:
"leveraging inter-BS information exchange to enhance UE localization accuracy").

Each estimate is a 2-D position with a covariance (in one common frame, the world's). Two rules:

- :func:`fuse_information`: the information filter's update for **independent** errors: the
  information matrices add, I = sum_i C_i^-1, and the fused mean is I^-1 sum_i C_i^-1 m_i. Optimal and
  consistent when the errors are independent, as the sweeps of one burst by several base stations are
  (each with its own receive noise and its own array);
- :func:`covariance_intersection`: for errors of **unknown correlation** (e.g. two trackers that shared
  earlier estimates): C^-1 = w C_1^-1 + (1 - w) C_2^-1, m = C (w C_1^-1 m_1 + (1 - w) C_2^-1 m_2), with
  w in [0, 1] minimising the trace of C (Julier and Uhlmann, 1997). Consistent whatever the correlation,
  never worse than the better input (w = 0 or 1 return an input).

Pure; the 2x2 inverses and products in closed form and the sums in order (no BLAS or LAPACK, whose
kernels follow the CPU: the same bits on every machine).
"""

from __future__ import annotations

import numpy as np

from .._validate import NfsimValueError, check_real, short_repr

__all__ = ["fuse_information", "covariance_intersection", "nees"]


def _inverse(c: np.ndarray) -> np.ndarray:
    """Inverses of (n, 2, 2) symmetric positive-definite matrices (closed form)."""
    a, b, d = c[..., 0, 0], c[..., 0, 1], c[..., 1, 1]
    det = a * d - b * b
    out = np.empty_like(c)
    out[..., 0, 0] = d / det
    out[..., 1, 1] = a / det
    out[..., 0, 1] = out[..., 1, 0] = -b / det
    return out


def _apply(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """a @ v for a 2x2 matrix and a 2-vector, in plain products and sums (no BLAS: the same bits everywhere)."""
    return np.array([a[0, 0] * v[0] + a[0, 1] * v[1], a[1, 0] * v[0] + a[1, 1] * v[1]])


def _symmetric(c: np.ndarray) -> np.ndarray:
    out = c.copy()
    out[0, 1] = out[1, 0] = 0.5 * (c[0, 1] + c[1, 0])
    return out


def _check(means, covs, name: str = "means") -> tuple[np.ndarray, np.ndarray]:
    m = check_real(name, means)
    c = check_real("covs", covs)
    if m.ndim != 2 or m.shape[1] != 2 or m.shape[0] < 1 or c.shape != (m.shape[0], 2, 2):
        raise NfsimValueError(f"'{name}' must be (n, 2) and 'covs' (n, 2, 2) with n >= 1 (got shapes {m.shape} and "
                              f"{c.shape})")
    a, b, d = c[:, 0, 0], c[:, 0, 1], c[:, 1, 1]
    if not (np.array_equal(c[:, 0, 1], c[:, 1, 0]) and np.all(a > 0) and np.all(a * d - b * b > 0)):
        raise NfsimValueError(f"'covs' must be symmetric positive definite (got {short_repr(c.tolist())})")
    return m, c


def fuse_information(means, covs) -> tuple[np.ndarray, np.ndarray]:
    """The information-filter fusion of independent estimates (module docstring).

    Parameters
    ----------
    means : array_like, shape (n, 2)
    covs : array_like, shape (n, 2, 2)
        Symmetric positive definite.

    Returns
    -------
    (mean, cov) : ndarray (2,), ndarray (2, 2)
    """
    m, c = _check(means, covs)
    if m.shape[0] == 1:  # nothing to fuse: the estimate itself
        return m[0].copy(), c[0].copy()
    info = _inverse(c)
    total = info[0].copy()
    for i in range(1, m.shape[0]):  # in order: no reassociating reduction
        total += info[i]
    cov = _inverse(total)
    weighted = _apply(info[0], m[0])
    for i in range(1, m.shape[0]):
        weighted += _apply(info[i], m[i])
    return _apply(cov, weighted), _symmetric(cov)


def covariance_intersection(means, covs, *, steps: int = 64) -> tuple[np.ndarray, np.ndarray, float]:
    """Covariance intersection of two estimates of unknown correlation (module docstring).

    ``w`` minimises the trace of the fused covariance: golden-section search on [0, 1] (``steps``
    iterations), then the better of it and the end points. Returns (mean, cov, w).
    """
    m, c = _check(means, covs)
    if m.shape[0] != 2:
        raise NfsimValueError(f"'means' must hold two estimates (got {m.shape[0]})")
    info = _inverse(c)

    def fused(w: float):
        total = w * info[0] + (1.0 - w) * info[1]
        cov = _inverse(total)
        return _apply(cov, w * _apply(info[0], m[0]) + (1.0 - w) * _apply(info[1], m[1])), cov

    def trace(w: float) -> float:
        cov = fused(w)[1]
        return float(cov[0, 0] + cov[1, 1])

    lo, hi = 0.0, 1.0
    g = 0.5 * (5 ** 0.5 - 1)
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = trace(x1), trace(x2)
    for _ in range(steps):
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = trace(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = trace(x2)
    w = min((0.0, 1.0, 0.5 * (lo + hi)), key=trace)
    mean, cov = fused(w)
    return mean, _symmetric(cov), float(w)


def nees(errors, covs) -> np.ndarray:
    """Normalised estimation error squared e^T C^-1 e of each (n, 2) error with its (n, 2, 2) covariance: mean 2
    (chi-square, 2 degrees of freedom) for a consistent Gaussian estimator."""
    e, c = _check(errors, covs, "errors")
    inv = _inverse(c)
    x, y = e[:, 0], e[:, 1]
    return x * x * inv[:, 0, 0] + 2.0 * x * y * inv[:, 0, 1] + y * y * inv[:, 1, 1]
