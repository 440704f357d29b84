"""Radial levels of the search grid: Algorithm 1, steps 9-13 (Sec. 4.2).

Why the dynamic levels are uniform in 1/r: with the closed forms of eq. (Dr),
r + Delta^+(r) = r R / (R - r) and r - Delta^-(r) = r R / (R + r) (R = r_lim,delta), i.e. 1/r
moves by exactly 1/R at each half step of steps 12-13. The published radial stepping therefore
leaves no gap and is computed here in closed form (tests/test_grid.py replays the literal loop).
Beyond r_lim, Delta^+ is infinite: the last level covers everything above it and the loop stops.
The fixed-resolution benchmark steps by 2 Delta r instead.
"""

from __future__ import annotations


import numba
import numpy as np

from ..._validate import NfsimValueError

__all__ = ["dynamic_levels", "uniform_levels"]


# error_model="numpy": u > 0 where it divides (the last level is moved to uf > 0 otherwise)
@numba.njit(cache=True, nogil=True, error_model="numpy")
def dynamic_ranges(u1, uf, r_lim, out):  # pragma: no cover - compiled
    """1 / (u1 - 2 j / r_lim), j = 0..len(out)-1, the last at 1 / uf if its u is <= 0."""
    n = out.shape[0]
    for j in range(n):
        u = u1 - 2.0 * float(j) / r_lim
        if j == n - 1 and u <= 0.0:
            u = uf
        out[j] = 1.0 / u


@numba.njit(cache=True, nogil=True)
def level_count(mode, step, r_start, r_stop):  # pragma: no cover - compiled
    """The number of levels after the first, as a float (np.floor: no integer overflow for a tiny step).

    ``mode`` 0: Algorithm 1's levels (``step`` = r_lim; :func:`dynamic_levels`), 1: a fixed half-width
    (``step`` = Dr; :func:`uniform_levels`). One formula for the step-by-step path and the grid's
    compiled call.
    """
    if mode == 0:
        u1, uf = 1.0 / r_start, 1.0 / r_stop
        more = np.floor(((u1 - uf) * step + 1.0) / 2.0) if u1 - 1.0 / step >= uf else 0.0
    else:
        more = np.floor((r_stop - r_start + step) / (2.0 * step)) if r_start + step <= r_stop else 0.0
    return max(more, 0.0)


def dynamic_levels(r_lim: float, r_start: float, r_stop: float, max_levels: int) -> np.ndarray:
    """Steps 9-13 in closed form: levels uniform in u = 1/r with step 2 / r_lim, from r_start.

    Level s (1-based) adds level s + 1 while r_s + Delta^+(r_s) <= r_stop, i.e. while
    u_s - 1/R >= 1/r_stop with u_s = u_1 - 2 (s - 1) / R. If the published step would put the last
    level at or beyond infinity (r_temp >= r_lim, so Delta^+(r_temp) = inf), it is put at r_stop
    instead: its region [r_stop R / (R + r_stop), inf) still meets the previous level's.
    Inputs are trusted (0 < r_start <= r_stop, r_lim > 0).
    """
    more = level_count(0, r_lim, r_start, r_stop)
    if more + 1.0 > max_levels:
        raise NfsimValueError(
            f"'radius' must give at most max_points = {max_levels} grid samples (got {more + 1:.0f} radial levels; "
            "raise max_points or min_range, or search a smaller circle)"
        )
    u1, uf = 1.0 / r_start, 1.0 / r_stop
    out = np.empty(int(more) + 1)
    dynamic_ranges(u1, uf, r_lim, out)
    return out


def uniform_levels(step: float, r_start: float, r_stop: float, max_levels: int) -> np.ndarray:
    """Steps 9-13 with a fixed half-width Delta r: levels 2 Delta r apart while r_s + Delta r <= r_stop."""
    more = level_count(1, step, r_start, r_stop)
    if more + 1.0 > max_levels:
        raise NfsimValueError(
            f"'range_resolution' must give at most max_points = {max_levels} grid samples "
            f"(got {more + 1:.0f} radial levels at range_resolution = {step!r})"
        )
    return r_start + 2.0 * step * np.arange(int(more) + 1)
