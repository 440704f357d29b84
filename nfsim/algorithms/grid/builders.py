"""Building search grids: Algorithm 1 of the chapter (Sec. 4.2), the benchmark's uniform grid and the local fine grid.

Algorithm 1 tiles the search circle C(p_hat, c_hat) with decision regions: radial levels from the
depth of focus (eq. Dr, Statement 1; :mod:`.levels`), a full azimuth grid from the beam width
(eq. Dphi or the exact limits, Statement 2; :mod:`.azimuths`), and on each level only the
azimuths that reach the circle (steps 14-15; :mod:`.selection`).

Where this module deviates from the published text (``rule="covering"``, the default), and why
(measured in tests/test_grid.py, numbers in the docstring of :func:`polar_grid`):

* step 1 (``extent``): the published D phi_max = arccos(1 - c^2 / (2 r^2)) is the half-angle of the
  circle at the centre's range; the circle reaches arcsin(c / r) at its tangent points.
* steps 5-6 (``spacing``): with the closed-form (symmetric, 1/sin phi) width, stepping by
  Delta(phi_j) + Delta(phi_temp) leaves gaps between consecutive regions on the side of phi < pi/2
  (the width shrinks towards broadside). The covering rule places each sample so that its lower
  edge meets the previous upper edge. With the exact limits both rules coincide: the limits are
  uniform in cos(phi) and steps 5-6 land exactly edge to edge.
* steps 14-15 (``selection``): the published rule keeps the azimuths that reach the circle's arc
  at r_s. A level owns the band [r_s - Delta^-, r_s + Delta^+]; the circle can be wider elsewhere
  in that band (and the last level may lie beyond the circle), so the covering rule keeps the
  azimuths that reach the circle anywhere in the band.

Clipping (never NaN): azimuths are kept in [0, pi] (the half plane in front of the array) and every
sample lies where its decision region stays inside [0, pi]; arccos arguments are clipped; a radius
c_hat >= r_hat means the circle contains the origin, so all azimuths are searched. Ranges below
``min_range`` (default: the aperture D, about 1 m, under the array, outside the radiative near field
the analysis assumes) are not searched; the first level sits at max(r_hat - c_hat, min(min_range, r_hat)).

:class:`GridPlan` is the fast path: the array's constants, the azimuth axis and the rule are
checked and computed once; each call builds one grid for one circle (the simulator's slot).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba
import numpy as np

from ..._validate import (NfsimValueError, check_choice, check_fraction, check_int, check_scalar)
from ...physics import DMA, angular_limits, angular_width, check_dma, cos_step, depth_limits, focus_limit_range
from ...physics.closed_forms import range_regions, regions_kernel
from .azimuths import (AzimuthAxis, azimuth_extent, azimuth_samples, closed_regions, extent_kernel, snap_edge,
                       step_azimuths)
from .levels import dynamic_levels, dynamic_ranges, level_count, uniform_levels
from .polar_grid import PolarGrid, points_kernel
from .selection import band_kernel, select_arc, select_band

__all__ = ["GridPlan", "polar_grid", "uniform_grid", "local_grid", "RULES", "ANGULAR"]

RULES = {
    "covering": {"extent": "circle", "spacing": "contiguous", "selection": "band"},
    "published": {"extent": "published", "spacing": "published", "selection": "arc"},
}
ANGULAR = ("closed", "exact")
_PARTS = {"extent": ("circle", "published"), "spacing": ("contiguous", "published"), "selection": ("band", "arc")}


def _rule_options(rule, extent=None, spacing=None, selection=None) -> dict:
    opts = dict(RULES[check_choice("rule", rule, tuple(RULES))])
    for name, value in (("extent", extent), ("spacing", spacing), ("selection", selection)):
        if value is not None:
            opts[name] = check_choice(name, value, _PARTS[name])
    return opts


class GridPlan:
    """A grid builder for one array and resolution: Algorithm 1 (:meth:`dynamic`) or the uniform benchmark grid.

    Everything that does not depend on the circle is checked and computed once (r_lim,delta, the
    azimuth axis, the rule); ``plan(r_hat, phi_hat, radius)`` then builds the grid of one circle,
    checking only those three numbers. ``polar_grid`` and ``uniform_grid`` are one-shot calls of a plan.

    Examples
    --------
    >>> import nfsim
    >>> plan = nfsim.GridPlan.dynamic(nfsim.DMA(), 0.99)
    >>> g = plan(20.0, 1.2, 0.5)
    >>> g.S_r, g.n_points == nfsim.polar_grid(nfsim.DMA(), 20.0, 1.2, 0.5, 0.99).n_points
    (4, True)
    """

    def __init__(self, *, mode: str, axis: AzimuthAxis, opts: dict, delta, min_range: float | None,
                 max_points: int, r_lim: float | None = None, range_resolution: float | None = None,
                 aperture: float, meta: dict) -> None:
        self.mode, self.axis, self.opts, self.delta = mode, axis, opts, delta
        self.min_range, self.max_points, self.r_lim, self.dr = min_range, max_points, r_lim, range_resolution
        self.aperture, self.meta = aperture, meta
        # the one-call path (trusted): the axes and the selection grid_kernel implements
        self._fused = axis.kind in ("closed", "uniform") and opts["selection"] == "band"
        self._mode_code = 0 if mode == "dynamic" else 1
        self._level_step = r_lim if mode == "dynamic" else range_resolution
        self._circle = opts["extent"] == "circle"
        self._published = opts["spacing"] == "published"
        # the options of every grid, in the order of _assemble's (min_range and the extent per grid)
        self._options = {"mode": mode, "angular": axis.kind, "min_range": None, **meta, **opts, "azimuth_extent": None}

    @classmethod
    def dynamic(cls, dma: DMA, delta, *, angular: str = "closed", rule: str = "covering", extent: str | None = None,
                spacing: str | None = None, selection: str | None = None, min_range: float | None = None,
                max_points: int = 1_000_000) -> "GridPlan":
        """Algorithm 1 at resolution ``delta`` (parameters as :func:`polar_grid`)."""
        check_dma(dma)
        delta = check_scalar("delta", check_fraction("delta", delta))
        angular = check_choice("angular", angular, ANGULAR)
        opts = _rule_options(rule, extent, spacing, selection)
        max_points = check_int("max_points", max_points, ge=1)
        floor = None if min_range is None else check_scalar("min_range", min_range, gt=0.0)
        return _dynamic_plan(dma, delta, angular, tuple(opts.items()), floor, max_points)

    @classmethod
    def uniform(cls, dma: DMA, range_resolution, azimuth_resolution, *, rule: str = "covering",
                extent: str | None = None, spacing: str | None = None, selection: str | None = None,
                min_range: float | None = None, max_points: int = 1_000_000, delta=None) -> "GridPlan":
        """The fixed-resolution grid (parameters as :func:`uniform_grid`)."""
        check_dma(dma)
        dr = check_scalar("range_resolution", range_resolution, gt=0.0)
        dphi = check_scalar("azimuth_resolution", azimuth_resolution, gt=0.0)
        opts = _rule_options(rule, extent, spacing, selection)
        max_points = check_int("max_points", max_points, ge=1)
        delta = None if delta is None else check_scalar("delta", check_fraction("delta", delta))
        floor = None if min_range is None else check_scalar("min_range", min_range, gt=0.0)
        return cls(mode="uniform", axis=AzimuthAxis("uniform", dphi), opts=opts, delta=delta, min_range=floor,
                   max_points=max_points, range_resolution=dr, aperture=dma.aperture,
                   meta=dict(range_resolution=dr, azimuth_resolution=dphi))

    def __call__(self, r_hat, phi_hat, radius) -> PolarGrid:
        """The grid on the circle C([r_hat, phi_hat], radius): r_hat > 0 [m], phi_hat in [0, pi], radius >= 0 [m]."""
        r_hat = check_scalar("r_hat", r_hat, gt=0.0)
        phi_hat = check_scalar("phi_hat", phi_hat, ge=0.0, le=np.pi)
        radius = check_scalar("radius", radius, ge=0.0)
        return self.trusted(r_hat, phi_hat, radius)

    def trusted(self, r_hat: float, phi_hat: float, radius: float) -> PolarGrid:
        """:meth:`__call__` for floats already within its bounds (the simulator's slot: a policy's circle).

        The closed-form and uniform azimuth axes with the covering rule's band selection (the
        defaults, and the benchmark's grid) are one compiled call (:func:`grid_kernel`); the exact
        limits (numpy's ``arccos``) and the published arc selection take the step-by-step path.
        A grid that breaks a size limit takes that path too, which raises the limit's message.
        """
        r_floor = min(self.aperture if self.min_range is None else self.min_range, r_hat)
        if self._fused:
            out = grid_kernel(self._mode_code, self._level_step, self.axis.code, self.axis.s, self.axis.lo_valid,
                              self.axis.hi_valid, self._circle, self._published, r_hat, phi_hat, radius, r_floor,
                              self.max_points)
            if out[0] == 0:
                _, ranges, regions, phis, az_regions, first, sizes, level_index, azimuth_index, points, lo, hi = out
                options = self._options.copy()
                options["min_range"] = r_floor
                options["azimuth_extent"] = (lo, hi)
                return PolarGrid.from_blocks(ranges, regions, phis, az_regions, first, sizes, (r_hat, phi_hat), radius,
                                             self.delta, options, per_point=(level_index, azimuth_index, points))
        return self._stepwise(r_hat, phi_hat, radius, r_floor)

    def _stepwise(self, r_hat, phi_hat, radius, r_floor) -> PolarGrid:
        r_start = max(r_hat - radius, r_floor)
        if self.mode == "dynamic":
            ranges = dynamic_levels(self.r_lim, r_start, r_hat + radius, self.max_points)
            regions = range_regions(ranges, self.r_lim)
        else:
            ranges = uniform_levels(self.dr, r_start, r_hat + radius, self.max_points)
            regions = np.empty((ranges.size, 2))
            np.subtract(ranges, self.dr, out=regions[:, 0])
            np.add(ranges, self.dr, out=regions[:, 1])
        return self._assemble(ranges, regions, r_hat, phi_hat, radius, r_floor)

    def _assemble(self, ranges, regions, r_hat, phi_hat, radius, r_floor) -> PolarGrid:
        opts = self.opts
        phi_lo, phi_hi = azimuth_extent(r_hat, phi_hat, radius, opts["extent"])
        phis = azimuth_samples(self.axis, phi_lo, phi_hi, opts["spacing"], self.max_points)
        if ranges.size * phis.size > self.max_points:
            raise NfsimValueError(
                f"'radius' must give at most max_points = {self.max_points} grid samples "
                f"(got S_r * S_phi = {ranges.size} * {phis.size} for radius = {radius!r})"
            )
        azimuth_regions = self.axis.regions(phis)
        if opts["selection"] == "band":
            first, sizes = select_band(regions, azimuth_regions, r_hat, phi_hat, radius, r_floor)
        else:
            first, sizes = select_arc(ranges, regions, azimuth_regions, r_hat, phi_hat, radius)
        meta = {"mode": self.mode, "angular": self.axis.kind, "min_range": r_floor, **self.meta}
        return PolarGrid.from_blocks(
            ranges, regions, phis, azimuth_regions, first, sizes, (r_hat, phi_hat), radius, self.delta,
            {**meta, **opts, "azimuth_extent": (phi_lo, phi_hi)},
        )


@numba.njit(cache=True, nogil=True)
def grid_kernel(mode, level_step, kind, s, lo_valid, hi_valid, circle, published, r_hat, phi_hat, radius, r_floor,
                max_points):  # pragma: no cover - compiled
    """:meth:`GridPlan.trusted` in one call for the closed-form and uniform axes and the band selection.

    The same IEEE float64 operations, in the same order, as the step-by-step path (levels,
    :func:`azimuth_extent` with libm's asin/acos as Python's ``math`` calls them, the azimuth
    stepping, the regions, steps 14-15, the per-point arrays), without fastmath: bit for bit
    (tests/test_fast_paths.py). ``mode`` 0: Algorithm 1's levels (``level_step`` = r_lim), 1: uniform
    (``level_step`` = Dr). Returns (status, ranges, range regions, azimuths, azimuth regions, first,
    sizes, level index, azimuth index, points, phi_lo, phi_hi); status 1 when a size limit is broken
    (the caller takes the step-by-step path, which raises its message).
    """
    empty = np.empty(0)
    empty2 = np.empty((0, 2))
    ints = np.empty(0, dtype=np.intp)
    r_start = max(r_hat - radius, r_floor)
    r_stop = r_hat + radius
    more = level_count(mode, level_step, r_start, r_stop)
    if more + 1.0 > max_points:
        return 1, empty, empty2, empty, empty2, ints, ints, ints, ints, empty2, 0.0, 0.0
    n_s = int(more) + 1
    ranges = np.empty(n_s)
    regions = np.empty((n_s, 2))
    if mode == 0:
        dynamic_ranges(1.0 / r_start, 1.0 / r_stop, level_step, ranges)
        regions_kernel(ranges, level_step, regions)
    else:
        step2 = 2.0 * level_step
        for j in range(n_s):
            ranges[j] = r_start + step2 * float(j)
            regions[j, 0] = ranges[j] - level_step
            regions[j, 1] = ranges[j] + level_step
    phi_lo, phi_hi = extent_kernel(r_hat, phi_hat, radius, circle)
    phis = step_azimuths(kind, s, lo_valid, hi_valid, phi_lo, phi_hi, published, max_points)
    m = phis.shape[0]
    if m > max_points or n_s * m > max_points:
        return 1, empty, empty2, empty, empty2, ints, ints, ints, ints, empty2, 0.0, 0.0
    az_regions = np.empty((m, 2))
    if kind == 0:
        closed_regions(phis, s, az_regions)
    else:  # uniform: phi -+ s, snapped onto the sides as AzimuthAxis.regions does
        for j in range(m):
            az_regions[j, 0] = snap_edge(phis[j] - s)
            az_regions[j, 1] = snap_edge(phis[j] + s)
    first = np.empty(n_s, dtype=np.intp)
    sizes = np.empty(n_s, dtype=np.intp)
    if band_kernel(regions, az_regions, r_hat, phi_hat, radius, r_floor, first, sizes) != 0:
        return 1, empty, empty2, empty, empty2, ints, ints, ints, ints, empty2, 0.0, 0.0
    k = 0
    for j in range(n_s):
        k += sizes[j]
    level_index = np.empty(k, dtype=np.intp)
    azimuth_index = np.empty(k, dtype=np.intp)
    points = np.empty((k, 2))
    points_kernel(ranges, phis, first, sizes, level_index, azimuth_index, points)
    return 0, ranges, regions, phis, az_regions, first, sizes, level_index, azimuth_index, points, phi_lo, phi_hi


@lru_cache(maxsize=256)
def _dynamic_plan(dma: DMA, delta: float, angular: str, opts: tuple, min_range, max_points: int) -> GridPlan:
    """The checked plan of :meth:`GridPlan.dynamic`, cached (its axis needs a root solve, r_lim a root of I^2)."""
    r_lim = float(focus_limit_range(dma, delta, name="delta"))
    axis = AzimuthAxis(angular, float(cos_step(dma, delta)))
    return GridPlan(mode="dynamic", axis=axis, opts=dict(opts), delta=delta, min_range=min_range,
                    max_points=max_points, r_lim=r_lim, aperture=dma.aperture, meta=dict(r_lim=r_lim))


def polar_grid(
    dma: DMA,
    r_hat,
    phi_hat,
    radius,
    delta,
    *,
    angular: str = "closed",
    mode: str = "dynamic",
    rule: str = "covering",
    extent: str | None = None,
    spacing: str | None = None,
    selection: str | None = None,
    min_range: float | None = None,
    max_points: int = 1_000_000,
    range_resolution: float | None = None,
    azimuth_resolution: float | None = None,
) -> PolarGrid:
    """Algorithm 1: the dynamic non-uniform coordinate grid on the circle C([r_hat, phi_hat], c_hat).

    Parameters
    ----------
    dma : DMA
    r_hat, phi_hat : float
        Centre of the search circle: the previous estimate p_hat_{t-1} (polar range [m], azimuth
        in [0, pi] [rad]).
    radius : float
        c_hat >= 0 [m], the radius of the area of interest.
    delta : float
        Localization resolution delta in (0, 1): every decision region keeps at least delta of
        G_opt in range and in azimuth (Sec. 4.2).
    angular : {"closed", "exact"}
        Azimuth regions from the closed form Delta_delta(phi) of eq. (Dphi) (the default, as
        published) or from the exact limits :func:`nfsim.angular_limits` (accurate towards the
        array's sides, asymmetric).
    mode : {"dynamic", "uniform"}
        "dynamic" is Algorithm 1; "uniform" is the fixed-resolution benchmark grid (see
        :func:`uniform_grid`; needs ``range_resolution`` and ``azimuth_resolution``).
    rule : {"covering", "published"}
        "covering" (default) fixes the three places where the published steps can leave part of
        the circle outside every decision region; "published" follows steps 1, 5-6 and 14-15
        literally (only clipped so that nothing is NaN). Measured over 10^4 random UE points per
        configuration in tests/test_grid.py (centres r0 = 5, 15, 45 m and 70 m, phi_hat near 0,
        pi/2 and pi, radii c_50 and 2.5 c_50, delta in {0.8, 0.99}, both ``angular``):
        "covering" leaves no point uncovered; "published" leaves up to 15 % of the circle
        outside every kept region (r0 = 45 m, broadside, c_50, delta = 0.8), mostly through
        steps 14-15; its closed-form steps 5-6 alone leave up to 3.6 % (phi_hat = 0.05); its
        step 1 alone none on those circles (the last azimuth's region overshoots), but 3.5 % when
        c_hat nears r_hat (r = 20 m, c = 18 m, delta = 0.99). The covering rule keeps 9-16 %
        more points (table script).
    extent, spacing, selection : str, optional
        Override one part of ``rule``: ``extent`` "circle" | "published" (step 1),
        ``spacing`` "contiguous" | "published" (steps 5-6), ``selection`` "band" | "arc" (steps 14-15).
    min_range : float, optional
        Smallest range searched [m] (default: the aperture D). The first level is at
        max(r_hat - c_hat, min(min_range, r_hat)).
    max_points : int
        Refuse (ValueError) grids with more radial levels or azimuths than this (a radius far
        beyond the beam coherence distance), instead of building millions of samples.

    Returns
    -------
    PolarGrid
        Frozen; ``ranges``, ``azimuths``, ``level_azimuths``, ``points``, ``range_regions``,
        ``azimuth_regions``, counts ``S_r``, ``S_phi``, ``n_product``, ``n_points``.

    Notes
    -----
    Radial levels start at r_hat - c_hat (step 9) and follow steps 12-13, which with the closed
    form of eq. (Dr) are uniform in 1/r with step 2 / r_lim,delta (so consecutive regions meet
    exactly). The azimuths start at the lower end of the circle's extent (step 2).
    """
    if mode == "uniform":
        if range_resolution is None or azimuth_resolution is None:
            raise NfsimValueError(
                "'range_resolution' and 'azimuth_resolution' must be given with mode='uniform' (got None)"
            )
        check_fraction("delta", delta)
        return uniform_grid(
            dma, r_hat, phi_hat, radius, range_resolution, azimuth_resolution, rule=rule, extent=extent,
            spacing=spacing, selection=selection, min_range=min_range, max_points=max_points, delta=delta,
        )
    check_choice("mode", mode, ("dynamic", "uniform"))
    check_dma(dma)
    r_hat = check_scalar("r_hat", r_hat, gt=0.0)
    phi_hat = check_scalar("phi_hat", phi_hat, ge=0.0, le=np.pi)
    radius = check_scalar("radius", radius, ge=0.0)
    plan = GridPlan.dynamic(dma, delta, angular=angular, rule=rule, extent=extent, spacing=spacing,
                            selection=selection, min_range=min_range, max_points=max_points)
    return plan(r_hat, phi_hat, radius)


def uniform_grid(
    dma: DMA,
    r_hat,
    phi_hat,
    radius,
    range_resolution,
    azimuth_resolution,
    *,
    rule: str = "covering",
    extent: str | None = None,
    spacing: str | None = None,
    selection: str | None = None,
    min_range: float | None = None,
    max_points: int = 1_000_000,
    delta=None,
) -> PolarGrid:
    """The fixed-resolution ("non-dynamic") grid of the benchmark (Sec. 5): Algorithm 1 with constant steps.

    Every sample's decision region is [r - Dr, r + Dr] x [phi - Dphi, phi + Dphi] with the fixed
    half-widths ``range_resolution`` Dr [m] and ``azimuth_resolution`` Dphi [rad] (the benchmark's
    Dr_fix = E[Delta^{+-}_99(r)], Dphi_fix = E[Delta_99(phi)], or, for the table's S^HR columns, the
    finest resolution the study needs). Levels are 2 Dr apart and azimuths 2 Dphi apart; the circle,
    clipping and steps 14-15 are as in :func:`polar_grid`. ``delta`` is only recorded.
    """
    check_dma(dma)
    r_hat = check_scalar("r_hat", r_hat, gt=0.0)
    phi_hat = check_scalar("phi_hat", phi_hat, ge=0.0, le=np.pi)
    radius = check_scalar("radius", radius, ge=0.0)
    plan = GridPlan.uniform(dma, range_resolution, azimuth_resolution, rule=rule, extent=extent, spacing=spacing,
                            selection=selection, min_range=min_range, max_points=max_points, delta=delta)
    return plan(r_hat, phi_hat, radius)


def local_grid(
    dma: DMA,
    r_bar,
    phi_bar,
    coarse_delta,
    delta,
    *,
    angular: str = "closed",
    spacing: str = "contiguous",
    max_range: float | None = None,
    min_range: float | None = None,
    max_points: int = 1_000_000,
) -> PolarGrid:
    """The fine stage of the coarse-to-fine search (Sec. 4.2.1): the coarse sample's decision region, resampled.

    The region r in [r_bar - Delta^-_dbar(r_bar), r_bar + Delta^+_dbar(r_bar)], phi in
    [phi_bar - Delta_dbar(phi_bar), phi_bar + Delta_dbar(phi_bar)] (exact -/+ limits with
    ``angular="exact"``) is sampled with Algorithm 1's steps at the fine resolution ``delta``,
    keeping every azimuth on every level (steps 14-15 skipped, as the chapter's footnote allows).
    If Delta^+_dbar(r_bar) is infinite (r_bar beyond r_lim), the range interval is closed at
    ``max_range`` (required then; :func:`nfsim.refined_sweep` passes r_hat + c_hat).
    """
    check_dma(dma)
    r_bar = check_scalar("r_bar", r_bar, gt=0.0)
    phi_bar = check_scalar("phi_bar", phi_bar, ge=0.0, le=np.pi)
    coarse_delta = check_scalar("coarse_delta", check_fraction("coarse_delta", coarse_delta))
    delta = check_scalar("delta", check_fraction("delta", delta))
    angular = check_choice("angular", angular, ANGULAR)
    spacing = check_choice("spacing", spacing, _PARTS["spacing"])
    max_points = check_int("max_points", max_points, ge=1)
    floor = dma.aperture if min_range is None else check_scalar("min_range", min_range, gt=0.0)
    floor = min(floor, r_bar)
    minus, plus = (float(v) for v in depth_limits(dma, r_bar, coarse_delta, name="coarse_delta"))
    if not math.isfinite(plus):
        if max_range is None:
            raise NfsimValueError(
                f"'max_range' must be given when r_bar is beyond r_lim,coarse_delta (got None, r_bar = {r_bar!r})"
            )
        plus = check_scalar("max_range", max_range, gt=r_bar) - r_bar
    r_start, r_stop = max(r_bar - minus, floor), r_bar + plus
    r_lim = float(focus_limit_range(dma, delta, name="delta"))
    ranges = dynamic_levels(r_lim, r_start, r_stop, max_points)
    regions = range_regions(ranges, r_lim)

    if angular == "closed":
        half = float(angular_width(dma, phi_bar, coarse_delta))
        lo, hi = phi_bar - half, phi_bar + half
    else:
        m, p = angular_limits(dma, phi_bar, coarse_delta)
        lo, hi = phi_bar - float(m), phi_bar + float(p)
    lo, hi = max(lo, 0.0), min(hi, np.pi)
    axis = AzimuthAxis(angular, float(cos_step(dma, delta)))
    phis = azimuth_samples(axis, lo, hi, spacing, max_points)
    if ranges.size * phis.size > max_points:
        raise NfsimValueError(
            f"'delta' must give at most max_points = {max_points} grid samples (got {ranges.size * phis.size})"
        )
    every = tuple(np.arange(phis.size) for _ in ranges)
    half_r = 0.5 * (r_stop - r_start)
    return PolarGrid(
        ranges, regions, phis, axis.regions(phis), every, (r_bar, phi_bar), half_r, delta,
        dict(mode="local", angular=angular, spacing=spacing, coarse_delta=coarse_delta, min_range=floor,
             r_lim=r_lim, range_interval=(r_start, r_stop), azimuth_interval=(lo, hi)),
    )
