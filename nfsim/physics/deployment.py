"""Several DMA base stations in one plane: their sites, frames and layouts (chapter Sec. 6, "multi-BS
coordination ... across overlapping near-field regions").

Every formula of the chapter holds in a base station's own frame (:mod:`nfsim.physics.dma`): origin at
the centre of its strips in the UE plane, x along the array (the strips side by side), y its boresight,
z up; a UE in front of it has y > 0, i.e. an azimuth phi in (0, pi). A :class:`Site` places that frame
in a world frame of the same plane: its origin at world (x, y) and its x axis turned by ``yaw``
(counter-clockwise, radians) from the world's x axis. The world's own frame is the site at the origin
with yaw 0, so a one-site deployment at the origin is today's single link: :meth:`Site.to_local` and
:meth:`Site.to_world` of it return the coordinates they are given, bit for bit (signed zeros and
infinities included).

The rotations use :mod:`nfsim.physics.fmath`'s cosine and sine of the yaw and plain IEEE products and
sums, so the coordinates are the same on every machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import (NfsimTypeError, NfsimValueError, as_float_array, check_int, check_keys, check_real, check_scalar,
                         short_repr)
from .channel import optimal_gain
from .dma import DMA, check_dma
from .fmath import cos as _cos, sin as _sin, vatan2, vcos, vhypot, vlog10, vsin
from .link import snr_db as _snr_db

__all__ = ["Deployment", "Site", "LAYOUTS"]

LAYOUTS = ("single", "corridor", "list")


@dataclass(frozen=True)
class Site:
    """One base station: its DMA and where its frame sits in the world.

    Parameters
    ----------
    x, y : float
        World coordinates [m] of the site's origin (the centre of its array in the UE plane).
    yaw : float
        Angle [rad] from the world's x axis to the site's x axis (the array's axis), counter-clockwise;
        the boresight points along (-sin yaw, cos yaw). Any finite value; kept as given.
    dma : DMA
        The site's array (default: the chapter's).
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    dma: DMA = field(default_factory=DMA)

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            object.__setattr__(self, name, check_scalar(name, getattr(self, name)))
        check_dma(self.dma)

    @property
    def _cs(self) -> tuple[float, float]:
        return float(_cos(self.yaw)), float(_sin(self.yaw))

    @property
    def _identity(self) -> bool:
        return self.x == 0.0 and self.y == 0.0 and self.yaw == 0.0

    def to_local(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates [m] to the site's frame: the rotation by -yaw of (x - x0, y - y0).

        Parameters
        ----------
        x, y : array_like
            World coordinates (broadcast together).

        Returns
        -------
        (ndarray, ndarray)
            The coordinates in the site's frame, float64, of the broadcast shape.
        """
        x, y = _pair(x, y)
        if self._identity:  # the world's own frame: the coordinates themselves (-0.0 stays -0.0)
            return x.copy(), y.copy()
        dx, dy = x - self.x, y - self.y
        if self.yaw == 0.0:
            return dx, dy
        c, s = self._cs
        return c * dx + s * dy, c * dy - s * dx

    def to_world(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """The site's coordinates [m] to the world's: the inverse of :meth:`to_local`."""
        x, y = _pair(x, y)
        if self._identity:
            return x.copy(), y.copy()
        if self.yaw == 0.0:
            return self.x + x, self.y + y
        c, s = self._cs
        return self.x + (c * x - s * y), self.y + (s * x + c * y)

    def turn_to_local(self, vx: float, vy: float) -> tuple[float, float]:
        """A vector (a velocity) from the world's axes to the site's: the rotation by -yaw, no shift."""
        if self.yaw == 0.0:
            return float(vx), float(vy)
        c, s = self._cs
        return c * vx + s * vy, c * vy - s * vx

    def turn_to_world(self, vx: float, vy: float) -> tuple[float, float]:
        """A vector from the site's axes to the world's: the inverse of :meth:`turn_to_local`."""
        if self.yaw == 0.0:
            return float(vx), float(vy)
        c, s = self._cs
        return c * vx - s * vy, s * vx + c * vy

    def polar(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates to the site's polar ones (r, phi) of the chapter: r = |p|, phi = atan2(y', x') in
        its frame (phi in (0, pi) in front of the array)."""
        lx, ly = self.to_local(x, y)
        return vhypot(lx, ly), vatan2(ly, lx)

    def from_polar(self, r, phi) -> tuple[np.ndarray, np.ndarray]:
        """The site's polar coordinates (r, phi) to world coordinates (:meth:`polar`'s inverse)."""
        r, phi = _pair(r, phi, ("r", "phi"))
        return self.to_world(r * vcos(phi), r * vsin(phi))


@dataclass(frozen=True)
class Deployment:
    """Base stations in one plane, each with its own DMA and frame (module docstring).

    Build one with :meth:`single`, :meth:`corridor` or :meth:`from_list` (or ``Deployment((Site(...), ...))``).
    Sites must stand at least the wider of two arrays' widths apart (two arrays cannot share a place).

    Parameters
    ----------
    sites : tuple of Site
        One or more sites.
    max_range : float
        The service range [m]: a site serves a point in front of its array (y > 0 in its frame) no farther
        than this (default 200 m, about the default DMA's Rayleigh distance).
    """

    sites: tuple[Site, ...]
    max_range: float = 200.0

    def __post_init__(self) -> None:
        sites = self.sites
        if isinstance(sites, Site) or not isinstance(sites, (tuple, list)):
            raise NfsimTypeError(f"'sites' must be a sequence of Site (got {short_repr(sites)})")
        sites = tuple(sites)
        if not sites:
            raise NfsimValueError("'sites' must hold at least one site (got none)")
        for i, s in enumerate(sites):
            if not isinstance(s, Site):
                raise NfsimTypeError(f"'sites[{i}]' must be a Site (got {short_repr(s)})")
        object.__setattr__(self, "sites", sites)
        object.__setattr__(self, "max_range", check_scalar("max_range", self.max_range, gt=0.0))
        for i in range(len(sites)):
            for j in range(i):
                a, b = sites[j], sites[i]
                gap = math.hypot(a.x - b.x, a.y - b.y)
                need = max(_width(a.dma), _width(b.dma))
                if not gap >= need:
                    raise NfsimValueError(f"'sites[{i}]' must stand at least {need:g} m (the wider array's width) "
                                          f"from 'sites[{j}]' (got {gap:g} m apart, at ({b.x:g}, {b.y:g}) and "
                                          f"({a.x:g}, {a.y:g}))")

    # -- layouts ------------------------------------------------------------------------------------
    @classmethod
    def single(cls, dma: DMA | None = None, **kwargs) -> "Deployment":
        """One site at the world's origin with yaw 0: the single link of the chapter."""
        return cls((Site(dma=DMA() if dma is None else dma),), **kwargs)

    @classmethod
    def corridor(cls, n: int, spacing: float, *, dma: DMA | None = None, x0: float = 0.0, y0: float = 0.0,
                 yaw: float = 0.0, **kwargs) -> "Deployment":
        """``n`` sites every ``spacing`` m along one side of a street, all facing it.

        Site k stands at (x0, y0) + k ``spacing`` (cos yaw, sin yaw), its array along the street, its boresight
        across it: with the defaults the street runs along the world's x axis and the sites face +y.
        """
        n = check_int("n", n, ge=1)
        dma = check_dma(DMA() if dma is None else dma)
        spacing = check_scalar("spacing", spacing, gt=0.0)
        if n > 1 and not spacing >= _width(dma):
            raise NfsimValueError(f"'spacing' must be at least the array's width {_width(dma):g} m (got {spacing!r})")
        site0 = Site(check_scalar("x0", x0), check_scalar("y0", y0), check_scalar("yaw", yaw), dma)
        xs, ys = site0.to_world(np.arange(n) * spacing, np.zeros(n))
        return cls(tuple(Site(float(x), float(y), site0.yaw, dma) for x, y in zip(xs.tolist(), ys.tolist())), **kwargs)

    @classmethod
    def from_list(cls, sites, *, dma: DMA | None = None, **kwargs) -> "Deployment":
        """Sites from a list of mappings with keys ``x``, ``y`` and optionally ``yaw`` (a scenario file's
        ``[[deployment.sites]]``); every site gets ``dma`` (default: the chapter's)."""
        if isinstance(sites, (str, bytes, dict)) or not hasattr(sites, "__iter__"):
            raise NfsimTypeError(f"'sites' must be a list of {{x, y, yaw}} tables (got {short_repr(sites)})")
        dma = DMA() if dma is None else dma
        out = []
        for i, s in enumerate(sites):
            if not isinstance(s, dict):
                raise NfsimTypeError(f"'sites[{i}]' must be a table with keys x, y and optionally yaw (got {short_repr(s)})")
            check_keys(f"key of sites[{i}]", s, ("x", "y", "yaw"))
            for key in ("x", "y"):
                if key not in s:
                    raise NfsimValueError(f"'sites[{i}].{key}' must be given (got {short_repr(s)})")
            out.append(Site(*(check_scalar(f"sites[{i}].{key}", s.get(key, 0.0)) for key in ("x", "y", "yaw")), dma))
        return cls(tuple(out), **kwargs)

    @classmethod
    def from_dict(cls, spec: dict, *, dma: DMA | None = None) -> "Deployment":
        """A deployment from a scenario file's ``[deployment]`` table: ``layout`` ("single", "corridor" with
        ``n``, ``spacing`` and optionally ``x0``, ``y0``, ``yaw``, or "list" with ``sites``) and optionally
        ``max_range``."""
        if not isinstance(spec, dict):
            raise NfsimTypeError(f"'deployment' must be a table (got {short_repr(spec)})")
        layout = spec.get("layout", "single")
        if layout not in LAYOUTS:
            raise NfsimValueError(f"'deployment.layout' must be one of {', '.join(LAYOUTS)} (got {short_repr(layout)})")
        keys = {"single": (), "corridor": ("n", "spacing", "x0", "y0", "yaw"), "list": ("sites",)}[layout]
        check_keys(f"key of a '{layout}' deployment", spec, ("layout", "max_range", *keys))
        extra = {"max_range": check_scalar("deployment.max_range", spec["max_range"], gt=0.0)} if "max_range" in spec else {}
        if layout == "single":
            return cls.single(dma, **extra)
        if layout == "corridor":
            for key in ("n", "spacing"):
                if key not in spec:
                    raise NfsimValueError(f"'deployment.{key}' must be given for layout 'corridor' (got none)")
            place = {k: check_scalar(f"deployment.{k}", spec[k]) for k in ("x0", "y0", "yaw") if k in spec}
            return cls.corridor(check_int("deployment.n", spec["n"], ge=1),
                                check_scalar("deployment.spacing", spec["spacing"], gt=0.0), dma=dma, **place, **extra)
        if "sites" not in spec:
            raise NfsimValueError("'deployment.sites' must be given for layout 'list' (got none)")
        return cls.from_list(spec["sites"], dma=dma, **extra)

    # -- geometry -----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.sites)

    def polar(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """World points in every site's polar coordinates: (r, phi), each of shape (n_sites, *broadcast shape)."""
        pairs = [s.polar(x, y) for s in self.sites]
        return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])

    def serves(self, x, y) -> np.ndarray:
        """Whether each site serves each world point (in front of its array, y > 0 in its frame, and at range
        at most ``max_range``): bool, shape (n_sites, *broadcast shape)."""
        out = []
        for s in self.sites:
            lx, ly = s.to_local(x, y)
            out.append((ly > 0.0) & (vhypot(lx, ly) <= self.max_range))
        return np.stack(out)

    def snr_db(self, x, y, *, tx_power_dbm: float = 5.0, noise_dbm: float = -94.0) -> np.ndarray:
        """Each site's DL SNR [dB] at each world point with its best (exactly focused) beam, -inf where it does
        not serve the point (:meth:`serves`): the single link's budget per site, snr_db(r0) + 10 log10 G_opt
        of its DMA (chapter Sec. 5; r0 the distance from the array's centre), bit for bit the single link's
        for the site at the origin.

        Returns
        -------
        ndarray
            Shape (n_sites, *broadcast shape of x and y).
        """
        return self.link_budget(x, y, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm)[3]

    def link_budget(self, x, y, *, tx_power_dbm: float = 5.0,
                    noise_dbm: float = -94.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(r, phi, served, snr_db): :meth:`polar`, :meth:`serves` and :meth:`snr_db` at once, bit for bit,
        each site's frame computed once (a run's track in every site's view).

        Returns
        -------
        tuple of ndarray
            Each of shape (n_sites, *broadcast shape of x and y).
        """
        x, y = _pair(check_real("x", x), check_real("y", y))
        shape = (len(self.sites), *x.shape)
        r, phi, snr = np.empty(shape), np.empty(shape), np.full(shape, -np.inf)
        served = np.empty(shape, dtype=bool)
        for i, site in enumerate(self.sites):
            lx, ly = site.to_local(x, y)
            r[i], phi[i] = vhypot(lx, ly), vatan2(ly, lx)
            served[i] = (ly > 0.0) & (r[i] <= self.max_range)
            dma = site.dma
            budget = (_snr_db(dma, dma.r0_from_r(r[i]), tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm)
                      + 10 * float(vlog10(optimal_gain(dma))))
            snr[i] = np.where(served[i], budget, -np.inf)
        return r, phi, served, snr

    def check_track(self, x, y, *, name: str = "track") -> None:
        """Refuse, in one line, a track with a point that no site serves (naming the first such point).

        Raises
        ------
        NfsimValueError
            ``'track' must stay within some site's service area ...`` with the index and the point.
        """
        x, y = _pair(check_real(f"{name}.x", x), check_real(f"{name}.y", y), (f"{name}.x", f"{name}.y"))
        bad = ~self.serves(x, y).any(axis=0)
        if bad.any():
            k = int(np.flatnonzero(bad.reshape(-1))[0])
            px, py = float(x.reshape(-1)[k]), float(y.reshape(-1)[k])
            raise NfsimValueError(f"'{name}' must stay within some site's service area (in front of its array, at most "
                                  f"{self.max_range:g} m away) (got point {k} at ({px:g}, {py:g}) m, served by none of "
                                  f"the {len(self.sites)} sites)")


def _width(dma: DMA) -> float:
    """The array's width along its axis [m] (:attr:`DMA.width`), at least one wavelength (a single strip)."""
    return max(dma.width, dma.wavelength)


def _pair(x, y, names=("x", "y")) -> tuple[np.ndarray, np.ndarray]:
    """Two coordinate arrays as float64, broadcast together; refused in one line when they do not."""
    a, b = as_float_array(names[0], x), as_float_array(names[1], y)
    try:
        return tuple(np.broadcast_arrays(a, b))
    except ValueError:
        raise NfsimValueError(f"'{names[0]}' and '{names[1]}' must broadcast together (got shapes {a.shape} and "
                              f"{b.shape})") from None
