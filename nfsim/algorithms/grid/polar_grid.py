"""The search grid object: radial levels, azimuths, the samples kept on each level (Algorithm 1's output, Sec. 4.2).

Each sample (r_s, phi_j) owns a decision region [r_s - Delta^-_delta(r_s), r_s + Delta^+_delta(r_s)]
x [phi_j - Delta^-, phi_j + Delta^+]. The builders (:mod:`nfsim.algorithms.grid.builders`) make
grids; this module only holds them and answers coverage queries.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from ..._validate import NfsimValueError, check_real

__all__ = ["PolarGrid"]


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
    def from_blocks(cls, ranges, range_regions, azimuths, azimuth_regions, first, sizes, centre, radius, delta,
                    options, per_point=None) -> "PolarGrid":
        """The builders' constructor: arrays that are fresh, float64 and valid by construction (trusted).

        Level s keeps the azimuths ``first[s] .. first[s] + sizes[s] - 1``; ``per_point`` = (level_index,
        azimuth_index, points) when the caller computed them (:func:`points_kernel`). Skips the copies and the
        checks of ``__post_init__`` (a slot builds one grid: they were a fifth of its cost); the
        result is the same frozen object. The arrays are frozen in place (made read-only).
        """
        self = object.__new__(cls)
        sizes = np.asarray(sizes, dtype=np.intp)
        first = np.asarray(first, dtype=np.intp)
        if per_point is None:
            n = int(sizes.sum())
            level_index = np.empty(n, dtype=np.intp)
            azimuth_index = np.empty(n, dtype=np.intp)
            points = np.empty((n, 2))
            points_kernel(ranges, azimuths, first, sizes, level_index, azimuth_index, points)
        else:  # computed by the builder's compiled call (points_kernel's arrays)
            level_index, azimuth_index, points = per_point
        for a in (ranges, range_regions, azimuths, azimuth_regions, level_index, azimuth_index, points):
            a.setflags(write=False)
        # the frozen dataclass's fields, written once (object.__setattr__ per field cost ~3 us a slot)
        self.__dict__.update(ranges=ranges, range_regions=range_regions, azimuths=azimuths,
                             azimuth_regions=azimuth_regions, centre=centre, radius=radius, delta=delta,
                             options=options, points=points, level_index=level_index, azimuth_index=azimuth_index,
                             _sizes=sizes, _first=first)
        # level_azimuth_index and level_azimuths (S_r small arrays each) are built on first use by
        # __getattr__: a tracker slot never reads them
        return self

    def __getattr__(self, name: str):
        # only reached when normal lookup fails: the per-level tuples of a grid from from_blocks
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


@numba.njit(cache=True, nogil=True)
def points_kernel(ranges, azimuths, first, sizes, level_index, azimuth_index, points):  # pragma: no cover
    """PolarGrid's per-point arrays: level s keeps azimuths first[s] .. first[s] + sizes[s] - 1."""
    k = 0
    for s in range(sizes.shape[0]):
        for j in range(first[s], first[s] + sizes[s]):
            level_index[k] = s
            azimuth_index[k] = j
            points[k, 0] = ranges[s]
            points[k, 1] = azimuths[j]
            k += 1
