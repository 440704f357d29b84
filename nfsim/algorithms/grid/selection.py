"""Which azimuths each radial level keeps: Algorithm 1, steps 14-15 (Sec. 4.2).

``"arc"`` (published): keep the azimuths whose regions meet the circle's arc at r_s,
[phi_hat - D phi_max,s, phi_hat + D phi_max,s]. ``"band"`` (the covering rule): a level owns the
band [r_s - Delta^-, r_s + Delta^+], and the circle can be wider elsewhere in that band (and the
last level may lie beyond the circle), so keep the azimuths that reach the circle anywhere in
the band. Both region edges increase with the azimuth index, so the kept azimuths of a level are
one contiguous block: each selection returns its first index and size per level.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._validate import NfsimValueError
from ...physics.fmath import acos as _acos, vacos

__all__ = ["select_band", "select_arc", "arc_half_angle", "check_sorted"]


def check_sorted(name: str, reg: np.ndarray) -> None:
    """The invariant the selections and ``PolarGrid.covers`` rely on: both edges of the regions increase."""
    if reg.shape[0] > 1 and not (reg[1:] >= reg[:-1]).all():
        raise NfsimValueError(f"'{name}' must have increasing lower and upper edges (got {reg.tolist()})")


@numba.njit(cache=True, nogil=True)
def _sorted(reg):  # pragma: no cover - compiled
    for j in range(1, reg.shape[0]):
        if reg[j, 0] < reg[j - 1, 0] or reg[j, 1] < reg[j - 1, 1]:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def band_kernel(range_regions, azimuth_regions, r_hat, phi_hat, radius, r_floor, first, sizes):  # pragma: no cover
    """The band's half-angle per level, then the kept block by binary search (numpy's searchsorted left/right).

    Returns 0, or 1 / 2 when the range / azimuth regions are not sorted (the caller refuses).
    """
    if not _sorted(range_regions):
        return 1
    if not _sorted(azimuth_regions):
        return 2
    floor = max(r_hat - radius, r_floor)
    top = r_hat + radius
    tangent = math.sqrt(max(r_hat * r_hat - radius * radius, 0.0))
    m = azimuth_regions.shape[0]
    for s in range(range_regions.shape[0]):
        lo = max(range_regions[s, 0], floor)
        hi = min(range_regions[s, 1], top)
        hi = max(hi, lo)
        # the arc is widest at r = sqrt(r_hat^2 - c^2) (tangent points), or at the smallest r if c >= r_hat
        r_star = min(max(tangent, lo), hi)
        arg = (r_star * r_star + r_hat * r_hat - radius * radius) / (2 * r_star * r_hat)
        half = _acos(min(max(arg, -1.0), 1.0))
        a, b = 0, m  # first upper edge >= phi_hat - half
        x = phi_hat - half
        while a < b:
            c = (a + b) // 2
            if azimuth_regions[c, 1] < x:
                a = c + 1
            else:
                b = c
        f = a
        a, b = 0, m  # first lower edge > phi_hat + half
        x = phi_hat + half
        while a < b:
            c = (a + b) // 2
            if azimuth_regions[c, 0] <= x:
                a = c + 1
            else:
                b = c
        first[s] = f
        sizes[s] = a - f if a > f else 0
    return 0


def select_band(range_regions, azimuth_regions, r_hat, phi_hat, radius, r_floor) -> tuple[np.ndarray, np.ndarray]:
    """Steps 14-15 with the covering rule: (first kept azimuth, number kept) per level."""
    first = np.empty(range_regions.shape[0], dtype=np.intp)
    sizes = np.empty(range_regions.shape[0], dtype=np.intp)
    bad = band_kernel(range_regions, azimuth_regions, r_hat, phi_hat, radius, r_floor, first, sizes)
    if bad:
        check_sorted("range_regions", range_regions)  # raises, naming the array
        check_sorted("azimuth_regions", azimuth_regions)
    return first, sizes


def arc_half_angle(r, r_hat: float, radius: float) -> np.ndarray:
    """D phi_max,s of step 14: half the angle of the circle's arc at range r (0 off the circle, pi inside it)."""
    r = np.asarray(r, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        arg = (r * r + r_hat * r_hat - radius * radius) / (2 * r * r_hat)
    return vacos(np.clip(np.where(r > 0, arg, -1.0), -1.0, 1.0))


def select_arc(ranges, range_regions, azimuth_regions, r_hat, phi_hat, radius) -> tuple[np.ndarray, np.ndarray]:
    """Steps 14-15 as published: keep azimuth i on level s iff its region meets the arc at r_s."""
    check_sorted("range_regions", range_regions)
    check_sorted("azimuth_regions", azimuth_regions)
    half = arc_half_angle(ranges, r_hat, radius)
    first = np.searchsorted(azimuth_regions[:, 1], phi_hat - half, side="left")  # upper edge >= lo
    stop = np.searchsorted(azimuth_regions[:, 0], phi_hat + half, side="right")  # lower edge <= hi
    return first, np.maximum(stop - first, 0)
