"""Beam width in azimuth: L(x), zeta and Delta_kappa(phi) (Statement 2, eq. Dphi) and the exact limits.

With the Fresnel approximation and r_hat = r, the correlation factorises and its azimuth part is
a Dirichlet kernel over the N_m strips: L(zeta) = |sin zeta| / |N_m sin(zeta / N_m)|, with
zeta(Delta phi) = N_m pi d_m / lambda (cos phi - cos(phi + Delta phi)).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .._validate import check_choice, check_fraction, check_int, check_real
from .closed_forms import exact_limits, width_closed_form
from .dma import DMA, check_dma
from .fmath import vcos, vsin
from .roots import brent

__all__ = [
    "array_factor",
    "azimuth_mismatch",
    "zeta_kappa",
    "cos_step",
    "angular_width",
    "angular_limits",
]

FORMS = ("dirichlet", "sinc")


def _check_phi(phi):
    return check_real("phi", phi, ge=0.0, le=np.pi)


def array_factor(x, n_microstrips: int, *, form: str = "dirichlet") -> np.ndarray:
    """L(x) of Statement 2: |sin x| / |N_m sin(x / N_m)| (``"dirichlet"``, exact) or |sin x| / |x| (``"sinc"``)."""
    x = np.abs(check_real("x", x))
    n_microstrips = check_int("n_microstrips", n_microstrips, ge=1)
    check_choice("form", form, FORMS)
    with np.errstate(invalid="ignore", divide="ignore"):
        if form == "dirichlet":
            val = np.abs(vsin(x)) / np.abs(n_microstrips * vsin(x / n_microstrips))
        else:
            val = np.abs(vsin(x)) / x
    return np.where(x == 0, 1.0, val)


def azimuth_mismatch(dma: DMA, phi, delta_phi) -> np.ndarray:
    """zeta(Delta phi) = N_m pi d_m / lambda (cos phi - cos(phi + Delta phi)), Statement 2."""
    check_dma(dma)
    phi = check_real("phi", phi)
    delta_phi = check_real("delta_phi", delta_phi)
    return dma.n_microstrips * np.pi * dma.microstrip_spacing / dma.wavelength * (vcos(phi) - vcos(phi + delta_phi))


@lru_cache(maxsize=4096)
def _zeta_kappa(n_microstrips: int, kappa: float, form: str) -> float:
    if form == "dirichlet" and n_microstrips == 1:
        return np.inf  # one strip: no azimuth resolution at all, L == 1

    def f(x):
        a = float(array_factor(x, n_microstrips, form=form))
        return a * a - kappa

    # L falls monotonically from 1 at 0 to its first zero at pi (both forms). In float64 L(pi) is
    # ~1e-16, not 0: a kappa below L(pi)^2 ~ 1e-32 has its root at pi to within rounding.
    if f(np.pi) >= 0.0:
        return float(np.pi)
    return brent(f, 0.0, np.pi, xtol=1e-15)


def zeta_kappa(dma: DMA, kappa, *, form: str = "dirichlet") -> np.ndarray:
    """zeta_kappa: the smallest positive root of L^2(zeta) = kappa (below Statement 2). +inf if N_m = 1."""
    check_dma(dma)
    kappa = check_fraction("kappa", kappa)
    check_choice("form", form, FORMS)
    vals = [_zeta_kappa(dma.n_microstrips, float(k), form) for k in kappa.ravel()]
    return np.asarray(vals).reshape(kappa.shape)


def cos_step(dma: DMA, kappa, form: str = "dirichlet") -> np.ndarray:
    """zeta_kappa lambda / (pi N_m d_m): the change of cos(phi) at which the gain falls to kappa (below eq. Dphi)."""
    return zeta_kappa(dma, kappa, form=form) * dma.wavelength / (np.pi * dma.n_microstrips * dma.microstrip_spacing)


def angular_width(dma: DMA, phi, kappa, *, form: str = "dirichlet") -> np.ndarray:
    """Delta_kappa(phi) = |zeta_kappa lambda / (pi N_m d_m sin phi)|, eq. (Dphi) [rad].

    The published closed form: tight near broadside, too wide towards the array's sides (it uses
    sin(phi) as the slope of cos), +inf at phi = 0 and pi (and within ~1e-300 rad of them, where the
    quotient overflows float64), +inf for N_m = 1. See :func:`angular_limits` for the exact solution.
    ``phi`` in [0, pi] and ``kappa`` in (0, 1) broadcast.
    """
    check_dma(dma)
    phi = _check_phi(phi)
    return width_closed_form(phi, cos_step(dma, kappa, form))


def angular_limits(dma: DMA, phi, kappa, *, form: str = "dirichlet") -> tuple[np.ndarray, np.ndarray]:
    """Exact azimuth limits (Delta^-, Delta^+) from |cos phi - cos(phi -+ Delta)| = zeta_kappa lambda / (pi N_m d_m).

    The chapter's remedy below eq. (Dphi), solved in closed form with arccos. Where no solution
    exists in a direction (the gain stays above kappa all the way to the array's side, phi = 0 or
    pi), the limit is the distance to that side: phi for Delta^-, pi - phi for Delta^+. Both are
    finite everywhere in [0, pi] and non-negative.
    """
    check_dma(dma)
    phi = _check_phi(phi)
    return exact_limits(phi, cos_step(dma, kappa, form))
