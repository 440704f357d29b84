"""Dynamic non-uniform polar search grid: Algorithm 1 of the chapter (Sec. 4.2).

Each sample (r_s, phi_j) owns a decision region [r_s - Delta^-_delta(r_s), r_s + Delta^+_delta(r_s)]
x [phi_j - Delta^-, phi_j + Delta^+] within which the gain stays above delta in range and in
azimuth. Algorithm 1 tiles the search circle C(p_hat, c_hat) with such regions: radial levels from
the depth of focus (eq. Dr, Statement 1), a full azimuth grid from the beam width (eq. Dphi or the
exact limits, Statement 2), and on each level only the azimuths that reach the circle (steps 14-15).

Why the levels are uniform in 1/r: with the closed forms, r + Delta^+(r) = r R / (R - r) and
r - Delta^-(r) = r R / (R + r) (R = r_lim,delta), i.e. 1/r moves by exactly 1/R at each half step
of steps 12-13. The published radial stepping therefore leaves no gap and is computed here in
closed form (a brute-force test replays the literal loop). Beyond r_lim, Delta^+ is infinite: the
last level covers everything above it and the loop stops.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_fraction, check_int, check_real
from ..physics import DMA, angular_limits, angular_width, depth_limits, focus_limit_range
from ..physics.angular import _cos_step

__all__ = ["PolarGrid", "polar_grid", "uniform_grid", "local_grid"]

_RULES = {
    "covering": {"extent": "circle", "spacing": "contiguous", "selection": "band"},
    "published": {"extent": "published", "spacing": "published", "selection": "arc"},
}
_COS_TOL = 1e-12  # cos(phi) this close to -+1 counts as the side (an error of ~1.4e-6 rad in phi)
_CHOICES = {
    "angular": ("closed", "exact"),
    "extent": ("circle", "published"),
    "spacing": ("contiguous", "published"),
    "selection": ("band", "arc"),
}


# --------------------------------------------------------------------------------------------------
# The grid object
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PolarGrid:
    """A search grid in the UE plane: radial levels, azimuths, and the samples kept on each level.

    Built by :func:`polar_grid` (Algorithm 1), :func:`uniform_grid` (the fixed-resolution benchmark)
    or :func:`local_grid` (the fine stage of the coarse-to-fine search). All arrays are read-only.

    Attributes
    ----------
    ranges : ndarray, shape (S_r,)
        Radial levels r_s [m], increasing.
    range_regions : ndarray, shape (S_r, 2)
        Decision region [r_s - Delta^-, r_s + Delta^+] of each level [m]; the upper end may be inf.
    azimuths : ndarray, shape (S_phi,)
        The full azimuth grid phi (steps 2-8) [rad], increasing, inside (0, pi).
    azimuth_regions : ndarray, shape (S_phi, 2)
        Decision region of each azimuth [rad], clipped to [0, pi].
    level_azimuth_index : tuple of S_r int arrays
        Indices into ``azimuths`` of the azimuths kept on each level (steps 14-15).
    level_azimuths : tuple of S_r arrays
        The azimuths kept on each level [rad].
    points : ndarray, shape (K, 2)
        Every kept sample (r, phi), level by level, azimuth increasing within a level.
    level_index : ndarray, shape (K,)
        The level of each kept point.
    azimuth_index : ndarray, shape (K,)
        The index into ``azimuths`` of each kept point.
    centre, radius, delta : the inputs (r_hat, phi_hat), c_hat and delta.
    options : dict
        How the grid was built (mode, angular, extent, spacing, selection, min_range, ...).
    """

    ranges: np.ndarray
    range_regions: np.ndarray
    azimuths: np.ndarray
    azimuth_regions: np.ndarray
    level_azimuth_index: tuple
    centre: tuple
    radius: float
    delta: float
    options: dict = field(default_factory=dict)
    level_azimuths: tuple = field(init=False)
    points: np.ndarray = field(init=False)
    level_index: np.ndarray = field(init=False)
    azimuth_index: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        idx = tuple(_frozen(np.asarray(i, dtype=np.intp)) for i in self.level_azimuth_index)
        set_(self, "level_azimuth_index", idx)
        for name in ("ranges", "range_regions", "azimuths", "azimuth_regions"):
            set_(self, name, _frozen(np.asarray(getattr(self, name), dtype=float)))
        set_(self, "level_azimuths", tuple(_frozen(self.azimuths[i]) for i in idx))
        sizes = np.array([i.size for i in idx], dtype=np.intp)
        level_index = np.repeat(np.arange(sizes.size), sizes)
        azimuth_index = np.concatenate(idx) if idx else np.zeros(0, dtype=np.intp)
        points = np.stack([self.ranges[level_index], self.azimuths[azimuth_index]], axis=1)
        set_(self, "_sizes", sizes)
        set_(self, "_first", np.array([i[0] if i.size else 0 for i in idx], dtype=np.intp))
        set_(self, "level_index", _frozen(level_index))
        set_(self, "azimuth_index", _frozen(azimuth_index.astype(np.intp)))
        set_(self, "points", _frozen(points))
        set_(self, "options", dict(self.options))
        for name, reg in (("range_regions", self.range_regions), ("azimuth_regions", self.azimuth_regions)):
            if reg.shape[0] > 1 and (np.any(np.diff(reg[:, 0]) < 0) or np.any(np.diff(reg[:, 1]) < 0)):
                raise NfsimValueError(f"'{name}' must have increasing lower and upper edges (got {reg.tolist()})")
        for i in idx:
            if i.size and np.any(np.diff(i) != 1):
                raise NfsimValueError(f"'level_azimuth_index' must hold contiguous index blocks (got {i.tolist()})")

    @classmethod
    def _trusted(cls, ranges, range_regions, azimuths, azimuth_regions, first, sizes, centre, radius, delta,
                 options) -> "PolarGrid":
        """A grid from the internal builders, whose arrays are fresh, float64 and valid by construction.

        Level s keeps the azimuths ``first[s] .. first[s] + sizes[s] - 1``. Skips the copies and the
        checks of ``__post_init__`` (a slot builds one grid: they were a fifth of its cost); the
        result is the same frozen object.
        """
        self = object.__new__(cls)
        set_ = object.__setattr__
        sizes = np.asarray(sizes, dtype=np.intp)
        first = np.asarray(first, dtype=np.intp)
        n = int(sizes.sum())
        level_index = np.empty(n, dtype=np.intp)
        azimuth_index = np.empty(n, dtype=np.intp)
        points = np.empty((n, 2))
        if _nb_points is not None:
            _nb_points(ranges, azimuths, first, sizes, level_index, azimuth_index, points)
        else:  # pragma: no cover - numba missing
            ends = np.cumsum(sizes)
            level_index[:] = np.repeat(np.arange(sizes.size, dtype=np.intp), sizes)
            azimuth_index[:] = np.arange(n, dtype=np.intp) + np.repeat(first - (ends - sizes), sizes)
            points[:, 0] = ranges[level_index]
            points[:, 1] = azimuths[azimuth_index]
        for a in (ranges, range_regions, azimuths, azimuth_regions, level_index, azimuth_index, points):
            a.setflags(write=False)
        for name, value in (("ranges", ranges), ("range_regions", range_regions), ("azimuths", azimuths),
                            ("azimuth_regions", azimuth_regions), ("centre", centre), ("radius", radius),
                            ("delta", delta), ("options", options), ("points", points),
                            ("level_index", level_index), ("azimuth_index", azimuth_index),
                            ("_sizes", sizes), ("_first", first)):
            set_(self, name, value)
        # level_azimuth_index and level_azimuths (S_r small arrays each) are built on first use by
        # __getattr__: a tracker slot never reads them
        return self

    def __getattr__(self, name: str):
        # only reached when normal lookup fails: the per-level tuples of a grid from _trusted
        d = self.__dict__
        if name in ("level_azimuth_index", "level_azimuths") and "_first" in d:
            first, sizes = d["_first"].tolist(), d["_sizes"].tolist()
            starts = np.cumsum([0] + sizes[:-1]).tolist()
            # slices of read-only arrays are read-only views: no copy per level
            object.__setattr__(self, "level_azimuth_index",
                               tuple(self.azimuth_index[a:a + k] for a, k in zip(starts, sizes)))
            object.__setattr__(self, "level_azimuths", tuple(self.azimuths[f:f + k] for f, k in zip(first, sizes)))
            return d[name]
        raise AttributeError(f"'PolarGrid' object has no attribute {name!r}")

    # -- counts ---------------------------------------------------------------------------------
    @property
    def S_r(self) -> int:
        """Number of radial levels (analog combiner configurations of Alg. 2)."""
        return int(self.ranges.size)

    @property
    def S_phi(self) -> int:
        """Number of azimuths in the full grid phi."""
        return int(self.azimuths.size)

    @property
    def n_product(self) -> int:
        """S_r * S_phi: the grid before steps 14-15 (the chapter's table column S_r S_phi)."""
        return self.S_r * self.S_phi

    @property
    def n_points(self) -> int:
        """K, the number of points kept after steps 14-15."""
        return int(self.level_index.size)

    @property
    def level_sizes(self) -> np.ndarray:
        """S_phi,s: the number of azimuths kept on each level, shape (S_r,)."""
        return self._sizes.copy()

    @property
    def point_regions(self) -> np.ndarray:
        """Decision region of every kept point, shape (K, 4): [r_lo, r_hi, phi_lo, phi_hi]."""
        return np.concatenate([self.range_regions[self.level_index], self.azimuth_regions[self.azimuth_index]], axis=1)

    # -- queries --------------------------------------------------------------------------------
    def covering(self, r, phi) -> np.ndarray:
        """Which kept points have (r, phi) inside their decision region: bool array (..., K)."""
        r = np.asarray(check_real("r", r), dtype=float)[..., None]
        phi = np.asarray(check_real("phi", phi), dtype=float)[..., None]
        reg = self.point_regions
        return (reg[:, 0] <= r) & (r <= reg[:, 1]) & (reg[:, 2] <= phi) & (phi <= reg[:, 3])

    def covers(self, r, phi) -> np.ndarray:
        """True where some kept point's decision region contains (r, phi) (the coverage of Sec. 4.2).

        Uses that range and azimuth regions are sorted (both edges increasing) and that each level
        keeps a contiguous block of azimuths: O(P log K) instead of the P x K of :meth:`covering`.
        """
        r, phi = np.broadcast_arrays(np.asarray(check_real("r", r), dtype=float),
                                     np.asarray(check_real("phi", phi), dtype=float))
        shape = r.shape
        r, phi = r.ravel(), phi.ravel()
        rr, ar = self.range_regions, self.azimuth_regions
        s_first = np.searchsorted(rr[:, 1], r, side="left")  # first level with upper edge >= r
        s_last = np.searchsorted(rr[:, 0], r, side="right") - 1  # last level with lower edge <= r
        j_first = np.searchsorted(ar[:, 1], phi, side="left")
        j_last = np.searchsorted(ar[:, 0], phi, side="right") - 1
        sizes = self.level_sizes
        first = np.array([i[0] if i.size else 0 for i in self.level_azimuth_index], dtype=np.intp)
        last = np.array([i[-1] if i.size else -1 for i in self.level_azimuth_index], dtype=np.intp)
        out = np.zeros(r.shape, dtype=bool)
        hit_phi = j_first <= j_last
        span = int(np.max(s_last - s_first, initial=-1))
        for off in range(span + 1):
            s = s_first + off
            ok = (s <= s_last) & (s < self.S_r)
            s = np.minimum(s, self.S_r - 1)
            ok &= sizes[s] > 0
            out |= ok & hit_phi & (j_first <= last[s]) & (j_last >= first[s])
        return out.reshape(shape)

    def __repr__(self) -> str:
        r_hat, phi_hat = self.centre
        return (
            f"PolarGrid(mode={self.options.get('mode')!r}, centre=({r_hat:.4g} m, {phi_hat:.4g} rad), "
            f"radius={self.radius:.4g} m, delta={self.delta if self.delta is None else format(self.delta, 'g')}, "
            f"S_r={self.S_r}, S_phi={self.S_phi}, "
            f"n_points={self.n_points})"
        )


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------------
def _scalar(name, value, **bounds) -> float:
    arr = check_real(name, value, **bounds)
    if arr.ndim != 0:
        raise NfsimTypeError(f"'{name}' must be a scalar (got array with shape {arr.shape})")
    return float(arr)


def _choice(name: str, value) -> str:
    if value not in _CHOICES[name]:
        allowed = " or ".join(repr(c) for c in _CHOICES[name])
        raise NfsimValueError(f"'{name}' must be {allowed} (got {value!r})")
    return value


def _rule_options(rule, extent, spacing, selection) -> dict:
    if rule not in _RULES:
        raise NfsimValueError(f"'rule' must be 'covering' or 'published' (got {rule!r})")
    opts = dict(_RULES[rule])
    for name, value in (("extent", extent), ("spacing", spacing), ("selection", selection)):
        if value is not None:
            opts[name] = _choice(name, value)
    return opts


def _centre(dma, r_hat, phi_hat, radius, min_range):
    if not isinstance(dma, DMA):
        raise NfsimTypeError(f"'dma' must be an nfsim.DMA (got {type(dma).__name__})")
    r_hat = _scalar("r_hat", r_hat, gt=0.0)
    phi_hat = _scalar("phi_hat", phi_hat, ge=0.0, le=np.pi)
    radius = _scalar("radius", radius, ge=0.0)
    floor = dma.aperture if min_range is None else _scalar("min_range", min_range, gt=0.0)
    return r_hat, phi_hat, radius, min(floor, r_hat)


# --------------------------------------------------------------------------------------------------
# Radial levels (steps 9-13)
# --------------------------------------------------------------------------------------------------
def _dynamic_levels(r_lim: float, r_start: float, r_stop: float, max_levels: int) -> np.ndarray:
    """Steps 9-13 in closed form: levels uniform in u = 1/r with step 2 / r_lim.

    Level s (1-based) adds level s + 1 while r_s + Delta^+(r_s) <= r_stop, i.e. while
    u_s - 1/R >= 1/r_stop with u_s = u_1 - 2 (s - 1) / R. If the published step would put the last
    level at or beyond infinity (r_temp >= r_lim, so Delta^+(r_temp) = inf), it is put at r_stop
    instead: its region [r_stop R / (R + r_stop), inf) still meets the previous level's.
    """
    u1, uf = 1.0 / r_start, 1.0 / r_stop
    more = math.floor(((u1 - uf) * r_lim + 1.0) / 2.0) if u1 - 1.0 / r_lim >= uf else 0
    more = max(more, 0)
    if more + 1 > max_levels:
        raise NfsimValueError(
            f"'radius' must give at most max_points = {max_levels} grid samples (got {more + 1} radial levels; "
            "raise max_points or min_range, or search a smaller circle)"
        )
    if _nb_dynamic_ranges is not None:
        out = np.empty(more + 1)
        _nb_dynamic_ranges(u1, uf, r_lim, out)
        return out
    u = u1 - 2.0 * np.arange(more + 1) / r_lim  # pragma: no cover - numba missing
    if u[-1] <= 0.0:
        u[-1] = uf
    return 1.0 / u


def _dynamic_range_regions(dma: DMA, ranges: np.ndarray, delta: float) -> np.ndarray:
    return _range_regions(ranges, _constants(dma, delta)[0])


def _range_regions(ranges: np.ndarray, r_lim: float) -> np.ndarray:
    """[r - Delta^-, r + Delta^+] of eq. (Dr) per level, shape (S_r, 2): :func:`depth_limits` unchecked."""
    out = np.empty((ranges.size, 2))
    if _nb_range_regions is not None:
        _nb_range_regions(ranges, r_lim, out)
        return out
    minus, plus = depth_closed_form(ranges, r_lim)  # pragma: no cover - numba missing
    np.subtract(ranges, minus, out=out[:, 0])
    np.add(ranges, plus, out=out[:, 1])
    return out


# --------------------------------------------------------------------------------------------------
# The closed forms of nfsim.physics without validation, for the per-slot paths (the grid and the
# tracker run them once per estimation slot with values already checked). The same float64
# operations as depth_limits / angular_width / angular_limits (tests/test_fast_paths.py).
# --------------------------------------------------------------------------------------------------
@lru_cache(maxsize=256)
def _constants(dma: DMA, kappa: float, name: str = "delta") -> tuple[float, float]:
    """(r_lim,kappa, s_kappa): the range beyond which Delta^+ is infinite and the cos(phi) step of eq. (Dphi).

    Once per (array, fraction); ``name`` is the field a refused fraction is reported as.
    """
    return float(focus_limit_range(dma, kappa, name=name)), float(_cos_step(dma, kappa, "dirichlet"))


def depth_closed_form(r, r_lim: float):
    """(Delta^-, Delta^+) of eq. (Dr) for r > 0 (float or float64 array): :func:`nfsim.depth_limits` unchecked."""
    minus = r * r / (r_lim + r)
    if np.ndim(r) == 0:
        return minus, (r * r / (r_lim - r) if r < r_lim else math.inf)
    inside = r < r_lim
    # the divisor is replaced by 1 where r >= r_lim before dividing: no division by zero
    return minus, np.where(inside, r * r / np.where(inside, r_lim - r, 1.0), np.inf)


def width_closed_form(phi: np.ndarray, step: float) -> np.ndarray:
    """Delta(phi) of eq. (Dphi) for a float64 array phi in [0, pi]: :func:`nfsim.angular_width` unchecked."""
    sn = np.sin(phi)
    if sn.all():
        return np.abs(step / sn)
    return np.where(sn == 0, np.inf, np.abs(step / np.where(sn == 0, 1.0, sn)))


def limits_closed_form(phi: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(Delta^-, Delta^+) for a float64 array phi in [0, pi]: :func:`nfsim.angular_limits` unchecked."""
    c = np.cos(phi)
    lo, hi = c - step, c + step
    plus = np.where(lo >= -1.0, np.arccos(np.clip(lo, -1.0, 1.0)) - phi, np.pi - phi)
    minus = np.where(hi <= 1.0, phi - np.arccos(np.clip(hi, -1.0, 1.0)), phi)
    return np.maximum(minus, 0.0), np.maximum(plus, 0.0)


def _uniform_levels(step: float, r_start: float, r_stop: float, max_levels: int) -> np.ndarray:
    """Steps 9-13 with a fixed half-width Delta r: levels 2 Delta r apart while r_s + Delta r <= r_stop."""
    more = math.floor((r_stop - r_start + step) / (2.0 * step)) if r_start + step <= r_stop else 0
    if more + 1 > max_levels:
        raise NfsimValueError(
            f"'range_resolution' must give at most max_points = {max_levels} grid samples "
            f"(got {more + 1} radial levels at range_resolution = {step!r})"
        )
    return r_start + 2.0 * step * np.arange(more + 1)


# --------------------------------------------------------------------------------------------------
# Azimuth axis (steps 1-8)
# --------------------------------------------------------------------------------------------------
class _AzimuthAxis:
    """Decision regions in azimuth and the stepping rules of steps 5-6.

    kind "closed": Delta(phi) = s / sin(phi), eq. (Dphi), symmetric.
    kind "exact":  |cos(phi) - cos(phi -+ Delta^-+)| = s, the chapter's remedy (regions uniform in cos).
    kind "uniform": a fixed half-width.
    s = zeta_delta lambda / (pi N_m d_m) is the change of cos(phi) at which the gain falls to delta.
    """

    def __init__(self, kind: str, step: float, dma: DMA | None = None, delta: float | None = None):
        self.kind, self.s, self.dma, self.delta = kind, float(step), dma, delta
        if kind == "uniform":
            half = min(self.s, np.pi / 2)
            self.lo_valid, self.hi_valid = half, np.pi - half
        elif kind == "exact":
            # the sample whose region's lower edge is phi = 0: cos(phi) + s = 1
            lo = math.acos(1.0 - self.s) if self.s < 1.0 else np.pi / 2
            self.lo_valid, self.hi_valid = lo, np.pi - lo
        else:
            # phi - s / sin(phi) = 0 has one root in (0, pi/2] iff s <= pi/2
            lo = np.pi / 2
            if self.s < np.pi / 2:
                lo = _solve_increasing(lambda p: p - self.s / math.sin(p), 0.0, 1e-300, np.pi / 2)
            self.lo_valid, self.hi_valid = lo, np.pi - lo

    # scalar edges (clipped to [0, pi]) used while stepping
    def lower(self, phi: float) -> float:
        if self.kind == "exact":
            c = math.cos(phi) + self.s
            return 0.0 if c >= 1.0 - _COS_TOL else math.acos(c)
        half = self.s if self.kind == "uniform" else self.s / max(math.sin(phi), 1e-300)
        return max(phi - half, 0.0)

    def upper(self, phi: float) -> float:
        if self.kind == "exact":
            c = math.cos(phi) - self.s
            return np.pi if c <= -1.0 + _COS_TOL else math.acos(c)
        half = self.s if self.kind == "uniform" else self.s / max(math.sin(phi), 1e-300)
        return min(phi + half, np.pi)

    def clip(self, phi: float) -> float:
        return min(max(phi, self.lo_valid), self.hi_valid)

    def next_published(self, phi: float) -> float:
        """Steps 5-6: phi_temp = phi + Delta(phi), phi' = phi_temp + Delta(phi_temp)."""
        if self.kind == "exact":
            temp = self.upper(phi)
            return self.clip(self.upper(temp)) if temp < np.pi else self.hi_valid
        if self.kind == "uniform":
            return self.clip(phi + 2 * self.s)
        temp = phi + self.s / math.sin(phi)
        if temp >= np.pi:
            return self.hi_valid
        return self.clip(temp + self.s / math.sin(temp))

    def next_contiguous(self, edge: float) -> float:
        """The sample whose region's lower edge meets ``edge`` (the previous region's upper edge)."""
        if self.kind == "exact":
            c = math.cos(edge) - self.s
            return self.hi_valid if c <= -1.0 + self.s else self.clip(math.acos(c))
        if self.kind == "uniform":
            return self.clip(edge + self.s)
        # phi - s / sin(phi) is increasing on [lo_valid, hi_valid] (derivative 1 - x / tan x > 0 at the ends)
        f = lambda p: p - self.s / math.sin(p)  # noqa: E731
        if edge >= f(self.hi_valid):
            return self.hi_valid
        if edge <= 0.0:
            return self.lo_valid
        return _solve_increasing(f, edge, self.lo_valid, self.hi_valid)

    def regions(self, phis: np.ndarray) -> np.ndarray:
        """Vectorised decision regions from the physics layer (the same edges as :meth:`lower`/:meth:`upper`)."""
        phis = np.asarray(phis, dtype=float)
        reg = np.empty((phis.size, 2))
        if self.kind == "closed" and _nb_closed_regions is not None:
            _nb_closed_regions(phis, _constants(self.dma, self.delta)[1], reg)
            return reg
        if self.kind == "closed":
            width = width_closed_form(phis, _constants(self.dma, self.delta)[1])
            np.subtract(phis, width, out=reg[:, 0])
            np.add(phis, width, out=reg[:, 1])
        elif self.kind == "exact":
            minus, plus = limits_closed_form(phis, _constants(self.dma, self.delta)[1])
            np.subtract(phis, minus, out=reg[:, 0])
            np.add(phis, plus, out=reg[:, 1])
            # arccos near -+1 turns an ulp of cos into ~1e-8 rad: decide "reaches the side" in cos
            c = np.cos(phis)
            reg[c + self.s >= 1.0 - _COS_TOL, 0] = 0.0
            reg[c - self.s <= -1.0 + _COS_TOL, 1] = np.pi
        else:
            np.subtract(phis, self.s, out=reg[:, 0])
            np.add(phis, self.s, out=reg[:, 1])
        # lo_valid / hi_valid are built to touch the sides; snap their last ulps onto 0 and pi
        reg[reg <= 1e-12] = 0.0
        reg[reg >= np.pi - 1e-12] = np.pi
        return reg


def _solve_increasing(f, target: float, lo: float, hi: float) -> float:
    """Root of f(x) = target for an increasing f on [lo, hi]: regula falsi alternating with bisection."""
    flo, fhi = f(lo) - target, f(hi) - target
    if flo >= 0.0:
        return lo
    if fhi <= 0.0:
        return hi
    for it in range(200):
        # a false-position step converges fast on these smooth edges; every other step bisects so the
        # bracket at least halves twice per three steps, whatever the curvature
        x = hi - fhi * (hi - lo) / (fhi - flo) if it % 2 == 0 else 0.5 * (lo + hi)
        if not lo < x < hi:
            x = 0.5 * (lo + hi)
        fx = f(x) - target
        if fx == 0.0:
            return x
        if fx < 0.0:
            lo, flo = x, fx
        else:
            hi, fhi = x, fx
        if hi - lo <= 4e-16 * max(1.0, abs(hi)):
            break
    return lo if -flo <= fhi else hi


def _azimuth_samples(axis: _AzimuthAxis, phi_lo: float, phi_hi: float, spacing: str, max_samples: int) -> np.ndarray:
    """Steps 2-8: azimuths from phi_lo while the last region's upper edge is <= phi_hi (and < pi).

    Runs the compiled copy of :func:`_azimuth_samples_python` (the same float64 operations and the
    same libm calls, so bit for bit the same azimuths, tested): the scalar root solves of the
    contiguous rule cost ~20 us each in Python, a few per grid.
    """
    if _step_azimuths is None:  # pragma: no cover - numba missing
        return _azimuth_samples_python(axis, phi_lo, phi_hi, spacing, max_samples)
    phis = _step_azimuths(_KINDS[axis.kind], axis.s, axis.lo_valid, axis.hi_valid, float(phi_lo), float(phi_hi),
                          spacing == "published", max_samples)
    if phis.size > max_samples:
        raise NfsimValueError(
            f"'delta' must give at most max_points = {max_samples} grid samples "
            f"(got more than {max_samples} azimuths)"
        )
    return phis


def _azimuth_samples_python(axis: _AzimuthAxis, phi_lo: float, phi_hi: float, spacing: str,
                            max_samples: int) -> np.ndarray:
    """The reference loop of steps 2-8 (what :func:`_step_azimuths` compiles)."""
    phis = [axis.clip(phi_lo)]
    while True:
        last = phis[-1]
        up = axis.upper(last)
        if up > phi_hi or up >= np.pi or last >= axis.hi_valid:
            break
        nxt = axis.next_published(last) if spacing == "published" else axis.next_contiguous(up)
        if not nxt > last:  # cannot happen with finite widths; guards an endless loop
            break
        phis.append(nxt)
        if len(phis) > max_samples:
            raise NfsimValueError(
                f"'delta' must give at most max_points = {max_samples} grid samples "
                f"(got more than {max_samples} azimuths)"
            )
    return np.asarray(phis)


# --------------------------------------------------------------------------------------------------
# Compiled azimuth stepping: _AzimuthAxis's scalar rules, transcribed operation for operation
# (no fastmath: IEEE arithmetic and the libm sin/cos/acos that Python's math module calls).
# --------------------------------------------------------------------------------------------------
_KINDS = {"closed": 0, "exact": 1, "uniform": 2}
_PI = math.pi


def _nb_f(p, s):  # the closed-form lower edge phi - s / sin(phi)
    return p - s / math.sin(p)


def _nb_solve(s, target, lo, hi):  # _solve_increasing with f = _nb_f
    flo, fhi = _nb_f(lo, s) - target, _nb_f(hi, s) - target
    if flo >= 0.0:
        return lo
    if fhi <= 0.0:
        return hi
    for it in range(200):
        x = hi - fhi * (hi - lo) / (fhi - flo) if it % 2 == 0 else 0.5 * (lo + hi)
        if not (lo < x and x < hi):
            x = 0.5 * (lo + hi)
        fx = _nb_f(x, s) - target
        if fx == 0.0:
            return x
        if fx < 0.0:
            lo, flo = x, fx
        else:
            hi, fhi = x, fx
        if hi - lo <= 4e-16 * max(1.0, abs(hi)):
            break
    return lo if -flo <= fhi else hi


def _nb_clip(phi, lo_valid, hi_valid):
    phi = phi if phi >= lo_valid else lo_valid
    return phi if phi <= hi_valid else hi_valid


def _nb_upper(kind, s, phi):
    if kind == 1:
        c = math.cos(phi) - s
        return _PI if c <= -1.0 + _COS_TOL else math.acos(c)
    if kind == 2:
        half = s
    else:
        sn = math.sin(phi)
        half = s / (sn if sn >= 1e-300 else 1e-300)
    up = phi + half
    return up if up <= _PI else _PI


def _nb_next(kind, s, lo_valid, hi_valid, last, up, published):
    if published:
        if kind == 1:
            return _nb_clip(_nb_upper(kind, s, up), lo_valid, hi_valid) if up < _PI else hi_valid
        if kind == 2:
            return _nb_clip(last + 2 * s, lo_valid, hi_valid)
        temp = last + s / math.sin(last)
        if temp >= _PI:
            return hi_valid
        return _nb_clip(temp + s / math.sin(temp), lo_valid, hi_valid)
    if kind == 1:
        c = math.cos(up) - s
        return hi_valid if c <= -1.0 + s else _nb_clip(math.acos(c), lo_valid, hi_valid)
    if kind == 2:
        return _nb_clip(up + s, lo_valid, hi_valid)
    if up >= _nb_f(hi_valid, s):
        return hi_valid
    if up <= 0.0:
        return lo_valid
    return _nb_solve(s, up, lo_valid, hi_valid)


def _nb_step_azimuths(kind, s, lo_valid, hi_valid, phi_lo, phi_hi, published, max_samples):
    """Steps 2-8; returns max_samples + 1 azimuths when there would be more (the caller refuses)."""
    out = np.empty(16)
    out[0] = _nb_clip(phi_lo, lo_valid, hi_valid)
    n = 1
    while True:
        last = out[n - 1]
        up = _nb_upper(kind, s, last)
        if up > phi_hi or up >= _PI or last >= hi_valid:
            break
        # next_published of the exact kind steps from upper(last), which is ``up``
        nxt = _nb_next(kind, s, lo_valid, hi_valid, last, up, published)
        if not nxt > last:
            break
        if n == out.size:
            grown = np.empty(2 * n)
            grown[:n] = out
            out = grown
        out[n] = nxt
        n += 1
        if n > max_samples:
            break
    return out[:n].copy()


def _nb_snap(v):  # the last ulps of an edge onto the sides 0 and pi, as _AzimuthAxis.regions
    if v <= 1e-12:
        return 0.0
    return _PI if v >= _PI - 1e-12 else v


def _nb_closed_regions(phis, step, out):
    """_AzimuthAxis.regions for the closed form: [phi -+ |s / sin phi|] (inf at the sides), snapped."""
    for j in range(phis.shape[0]):
        p = phis[j]
        sn = math.sin(p)
        w = math.inf if sn == 0.0 else abs(step / sn)
        out[j, 0] = _nb_snap(p - w)
        out[j, 1] = _nb_snap(p + w)


def _nb_range_regions(ranges, r_lim, out):
    """[r - Delta^-, r + Delta^+] of eq. (Dr) per level (Delta^+ = inf from r_lim on), as _range_regions."""
    for s in range(ranges.shape[0]):
        r = ranges[s]
        out[s, 0] = r - r * r / (r_lim + r)
        out[s, 1] = r + (r * r / (r_lim - r) if r < r_lim else math.inf)


def _nb_dynamic_ranges(u1, uf, r_lim, out):
    """1 / (u1 - 2 j / r_lim), j = 0..len(out)-1, the last at 1 / uf if its u is <= 0 (``_dynamic_levels``)."""
    n = out.shape[0]
    for j in range(n):
        u = u1 - 2.0 * float(j) / r_lim
        if j == n - 1 and u <= 0.0:
            u = uf
        out[j] = 1.0 / u


def _nb_sorted(reg):
    for j in range(1, reg.shape[0]):
        if reg[j, 0] < reg[j - 1, 0] or reg[j, 1] < reg[j - 1, 1]:
            return False
    return True


def _nb_band_select(ranges, range_regions, azimuth_regions, r_hat, phi_hat, radius, r_floor, first, sizes):
    """:func:`_level_extent` ("band") then :func:`_select`, per level, in one compiled loop.

    Returns 0, or 1 / 2 when the range / azimuth regions are not sorted (the caller refuses). The
    float64 operations of the numpy versions in their order; the kept block of each level by
    binary search over the region edges (numpy's searchsorted "left" / "right").
    """
    if not _nb_sorted(range_regions):
        return 1
    if not _nb_sorted(azimuth_regions):
        return 2
    floor = max(r_hat - radius, r_floor)
    top = r_hat + radius
    tangent = math.sqrt(max(r_hat * r_hat - radius * radius, 0.0))
    m = azimuth_regions.shape[0]
    for s in range(ranges.shape[0]):
        lo = max(range_regions[s, 0], floor)
        hi = min(range_regions[s, 1], top)
        hi = max(hi, lo)
        r_star = min(max(tangent, lo), hi)
        arg = (r_star * r_star + r_hat * r_hat - radius * radius) / (2 * r_star * r_hat)
        half = math.acos(min(max(arg, -1.0), 1.0))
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


def _nb_points(ranges, azimuths, first, sizes, level_index, azimuth_index, points):
    """PolarGrid's per-point arrays: level s keeps azimuths first[s] .. first[s] + sizes[s] - 1."""
    k = 0
    for s in range(sizes.shape[0]):
        for j in range(first[s], first[s] + sizes[s]):
            level_index[k] = s
            azimuth_index[k] = j
            points[k, 0] = ranges[s]
            points[k, 1] = azimuths[j]
            k += 1


try:
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None
    _step_azimuths = _nb_closed_regions = _nb_range_regions = _nb_points = _nb_band_select = None
    _nb_dynamic_ranges = None
else:
    _jit = _numba.njit(cache=True, nogil=True)
    _nb_f, _nb_solve, _nb_clip, _nb_upper, _nb_next, _nb_snap = (
        _jit(f) for f in (_nb_f, _nb_solve, _nb_clip, _nb_upper, _nb_next, _nb_snap))
    _step_azimuths = _jit(_nb_step_azimuths)
    _nb_closed_regions = _jit(_nb_closed_regions)
    _nb_points = _jit(_nb_points)
    _nb_sorted = _jit(_nb_sorted)
    _nb_band_select = _jit(_nb_band_select)
    # error_model="numpy": u > 0 where it divides (the last level is moved to uf > 0 otherwise)
    _nb_dynamic_ranges = _numba.njit(cache=True, nogil=True, error_model="numpy")(_nb_dynamic_ranges)
    # error_model="numpy": r_lim - r > 0 where it divides, no zero-divisor branch needed
    _nb_range_regions = _numba.njit(cache=True, nogil=True, error_model="numpy")(_nb_range_regions)


def _azimuth_extent(r_hat: float, phi_hat: float, radius: float, extent: str) -> tuple[float, float]:
    """Step 1 clipped to [0, pi]: the azimuths the circle can reach."""
    if radius >= r_hat:
        return 0.0, np.pi  # the circle contains the origin: every azimuth
    if extent == "circle":
        half = math.asin(radius / r_hat)  # tangent points
    else:
        half = math.acos(min(max(1.0 - radius * radius / (2 * r_hat * r_hat), -1.0), 1.0))
    return max(phi_hat - half, 0.0), min(phi_hat + half, np.pi)


def _arc_half_angle(r, r_hat: float, radius: float) -> np.ndarray:
    """D phi_max,s of step 14: half the angle of the circle's arc at range r (0 off the circle, pi inside it)."""
    r = np.asarray(r, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        arg = (r * r + r_hat * r_hat - radius * radius) / (2 * r * r_hat)
    return np.arccos(np.clip(np.where(r > 0, arg, -1.0), -1.0, 1.0))


def _level_extent(ranges, range_regions, r_hat, radius, r_floor, selection) -> np.ndarray:
    """Half-angle of the circle seen by each level: at r_s (``"arc"``) or over its whole band (``"band"``)."""
    if selection == "arc":
        return _arc_half_angle(ranges, r_hat, radius)
    lo = np.maximum(range_regions[:, 0], max(r_hat - radius, r_floor))
    hi = np.minimum(range_regions[:, 1], r_hat + radius)
    hi = np.maximum(hi, lo)
    # the arc is widest at r = sqrt(r_hat^2 - c^2) (tangent points), or at the smallest r if c >= r_hat
    r_star = np.minimum(np.maximum(math.sqrt(max(r_hat * r_hat - radius * radius, 0.0)), lo), hi)  # np.clip
    # r_star >= r_floor > 0: _arc_half_angle without its guard for r = 0
    arg = (r_star * r_star + r_hat * r_hat - radius * radius) / (2 * r_star * r_hat)
    return np.arccos(np.minimum(np.maximum(arg, -1.0), 1.0))


def _select(azimuth_regions, phi_hat, half_angles) -> tuple[np.ndarray, np.ndarray]:
    """Steps 14-15: keep azimuth i on level s iff its region meets [phi_hat - D, phi_hat + D].

    Both region edges increase with i, so the kept azimuths of a level are one block; returns
    its first index and its size per level (the same sets as testing every pair, S_r x S_phi).
    """
    first = np.searchsorted(azimuth_regions[:, 1], phi_hat - half_angles, side="left")  # upper edge >= lo
    stop = np.searchsorted(azimuth_regions[:, 0], phi_hat + half_angles, side="right")  # lower edge <= hi
    return first, np.maximum(stop - first, 0)


def _check_sorted(name: str, reg: np.ndarray) -> None:
    """The invariant ``covers`` and ``_select`` rely on: both edges of the regions increase."""
    if reg.shape[0] > 1 and not (reg[1:] >= reg[:-1]).all():
        raise NfsimValueError(f"'{name}' must have increasing lower and upper edges (got {reg.tolist()})")


# --------------------------------------------------------------------------------------------------
# Public constructors
# --------------------------------------------------------------------------------------------------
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
    if mode != "dynamic":
        raise NfsimValueError(f"'mode' must be 'dynamic' or 'uniform' (got {mode!r})")
    r_hat, phi_hat, radius, r_floor = _centre(dma, r_hat, phi_hat, radius, min_range)
    delta = _scalar("delta", check_fraction("delta", delta))
    angular = _choice("angular", angular)
    opts = _rule_options(rule, extent, spacing, selection)
    max_points = check_int("max_points", max_points, ge=1)

    return _dynamic(dma, r_hat, phi_hat, radius, delta, angular, opts, r_floor, max_points)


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
    r_hat, phi_hat, radius, r_floor = _centre(dma, r_hat, phi_hat, radius, min_range)
    dr = _scalar("range_resolution", range_resolution, gt=0.0)
    dphi = _scalar("azimuth_resolution", azimuth_resolution, gt=0.0)
    opts = _rule_options(rule, extent, spacing, selection)
    max_points = check_int("max_points", max_points, ge=1)
    delta = None if delta is None else _scalar("delta", check_fraction("delta", delta))
    return _uniform(r_hat, phi_hat, radius, dr, dphi, delta, opts, r_floor, max_points)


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
    if not isinstance(dma, DMA):
        raise NfsimTypeError(f"'dma' must be an nfsim.DMA (got {type(dma).__name__})")
    r_bar = _scalar("r_bar", r_bar, gt=0.0)
    phi_bar = _scalar("phi_bar", phi_bar, ge=0.0, le=np.pi)
    coarse_delta = _scalar("coarse_delta", check_fraction("coarse_delta", coarse_delta))
    delta = _scalar("delta", check_fraction("delta", delta))
    angular = _choice("angular", angular)
    spacing = _choice("spacing", spacing)
    max_points = check_int("max_points", max_points, ge=1)
    floor = dma.aperture if min_range is None else _scalar("min_range", min_range, gt=0.0)
    floor = min(floor, r_bar)
    minus, plus = (float(v) for v in depth_limits(dma, r_bar, coarse_delta, name="coarse_delta"))
    if not math.isfinite(plus):
        if max_range is None:
            raise NfsimValueError(
                f"'max_range' must be given when r_bar is beyond r_lim,coarse_delta (got None, r_bar = {r_bar!r})"
            )
        plus = _scalar("max_range", max_range, gt=r_bar) - r_bar
    r_start, r_stop = max(r_bar - minus, floor), r_bar + plus
    r_lim = float(focus_limit_range(dma, delta, name="delta"))
    ranges = _dynamic_levels(r_lim, r_start, r_stop, max_points)
    range_regions = _dynamic_range_regions(dma, ranges, delta)

    if angular == "closed":
        half = float(angular_width(dma, phi_bar, coarse_delta))
        lo, hi = phi_bar - half, phi_bar + half
    else:
        m, p = angular_limits(dma, phi_bar, coarse_delta)
        lo, hi = phi_bar - float(m), phi_bar + float(p)
    lo, hi = max(lo, 0.0), min(hi, np.pi)
    axis = _AzimuthAxis(angular, float(angular_width(dma, np.pi / 2, delta)), dma, delta)
    phis = _azimuth_samples(axis, lo, hi, spacing, max_points)
    if ranges.size * phis.size > max_points:
        raise NfsimValueError(
            f"'delta' must give at most max_points = {max_points} grid samples (got {ranges.size * phis.size})"
        )
    every = tuple(np.arange(phis.size) for _ in ranges)
    half_r = 0.5 * (r_stop - r_start)
    return PolarGrid(
        ranges, range_regions, phis, axis.regions(phis), every, (r_bar, phi_bar), half_r, delta,
        dict(mode="local", angular=angular, spacing=spacing, coarse_delta=coarse_delta, min_range=floor,
             r_lim=r_lim, range_interval=(r_start, r_stop), azimuth_interval=(lo, hi)),
    )


def _assemble(ranges, range_regions, axis, r_hat, phi_hat, radius, delta, r_floor, opts, max_points, meta):
    phi_lo, phi_hi = _azimuth_extent(r_hat, phi_hat, radius, opts["extent"])
    phis = _azimuth_samples(axis, phi_lo, phi_hi, opts["spacing"], max_points)
    if ranges.size * phis.size > max_points:
        raise NfsimValueError(
            f"'radius' must give at most max_points = {max_points} grid samples "
            f"(got S_r * S_phi = {ranges.size} * {phis.size} for radius = {radius!r})"
        )
    azimuth_regions = axis.regions(phis)
    if opts["selection"] == "band" and _nb_band_select is not None:
        first = np.empty(ranges.size, dtype=np.intp)
        sizes = np.empty(ranges.size, dtype=np.intp)
        bad = _nb_band_select(ranges, range_regions, azimuth_regions, r_hat, phi_hat, radius, r_floor, first, sizes)
        if bad:
            _check_sorted("range_regions", range_regions)  # raises, naming the array
            _check_sorted("azimuth_regions", azimuth_regions)
    else:
        _check_sorted("range_regions", range_regions)
        _check_sorted("azimuth_regions", azimuth_regions)
        half = _level_extent(ranges, range_regions, r_hat, radius, r_floor, opts["selection"])
        first, sizes = _select(azimuth_regions, phi_hat, half)
    return PolarGrid._trusted(
        ranges, range_regions, phis, azimuth_regions, first, sizes, (r_hat, phi_hat), radius, delta,
        {**meta, **opts, "azimuth_extent": (phi_lo, phi_hi)},
    )


@lru_cache(maxsize=256)
def _axis(dma: DMA, delta: float, angular: str) -> _AzimuthAxis:
    """The azimuth stepping rules at resolution delta (immutable once built; its lo_valid needs a root solve)."""
    return _AzimuthAxis(angular, float(angular_width(dma, np.pi / 2, delta)), dma, delta)


def _polar_grid(dma: DMA, r_hat: float, phi_hat: float, radius: float, delta: float, angular: str, rule: str,
                r_floor: float, max_points: int = 1_000_000) -> PolarGrid:
    """Algorithm 1 for checked inputs (:func:`polar_grid` after validation; the simulator's slots call it directly).

    ``r_floor`` is min(min_range, r_hat); ``rule`` a key of ``_RULES`` (no per-part overrides).
    """
    return _dynamic(dma, r_hat, phi_hat, radius, delta, angular, _RULES[rule], r_floor, max_points)


def _dynamic(dma, r_hat, phi_hat, radius, delta, angular, opts, r_floor, max_points) -> PolarGrid:
    r_stop = r_hat + radius
    r_start = max(r_hat - radius, r_floor)
    r_lim = _constants(dma, delta)[0]
    ranges = _dynamic_levels(r_lim, r_start, r_stop, max_points)
    return _assemble(
        ranges, _range_regions(ranges, r_lim), _axis(dma, delta, angular), r_hat, phi_hat, radius, delta, r_floor,
        opts, max_points, dict(mode="dynamic", angular=angular, min_range=r_floor, r_lim=r_lim),
    )


def _uniform_grid(r_hat: float, phi_hat: float, radius: float, dr: float, dphi: float, delta, rule: str,
                  r_floor: float, max_points: int = 1_000_000) -> PolarGrid:
    """The benchmark grid for checked inputs (:func:`uniform_grid` after validation; called by the simulator)."""
    return _uniform(r_hat, phi_hat, radius, dr, dphi, delta, _RULES[rule], r_floor, max_points)


def _uniform(r_hat, phi_hat, radius, dr, dphi, delta, opts, r_floor, max_points) -> PolarGrid:
    r_start = max(r_hat - radius, r_floor)
    ranges = _uniform_levels(dr, r_start, r_hat + radius, max_points)
    range_regions = np.empty((ranges.size, 2))
    np.subtract(ranges, dr, out=range_regions[:, 0])
    np.add(ranges, dr, out=range_regions[:, 1])
    return _assemble(
        ranges, range_regions, _AzimuthAxis("uniform", dphi), r_hat, phi_hat, radius, delta, r_floor, opts,
        max_points, dict(mode="uniform", angular="uniform", min_range=r_floor, range_resolution=dr,
                         azimuth_resolution=dphi),
    )
