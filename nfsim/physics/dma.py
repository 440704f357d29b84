"""The dynamic metasurface antenna (DMA): a frozen, validated geometry (chapter Sec. 2).

Conventions (NOTES.md): the UE plane is z = 0; element (i, n), microstrip i = 0..Nm-1 and element
n = 0..Ne-1, sits at [i_x d_m, 0, n d_e + z0] with i_x = i - (Nm - 1)/2. Microstrips run along z,
are fed at n = 0, and the Nm strips stand side by side along x. The flat element index is
i * Ne + n (strip-major), as in the chapter's [.]_{i Ne + n}.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from .._validate import NfsimTypeError, check_int, check_keys, check_real, check_scalar
from .fmath import hypot as _hypot, pow as _pow, vexp, vhypot

__all__ = ["DMA", "check_dma"]


@dataclass(frozen=True)
class DMA:
    """A DMA-based base station array.

    Parameters
    ----------
    n_microstrips : int
        N_m, the number of single-RF-fed microstrips (default 10).
    n_elements : int
        N_e, metamaterial elements per microstrip (default 200).
    wavelength : float
        lambda in metres (default 0.01, i.e. 30 GHz).
    element_spacing, microstrip_spacing : float, optional
        d_e and d_m in metres; default lambda / 2.
    height : float
        z0 in metres: the height of element n = 0 above the UE plane (default 1 m; may be
        negative, e.g. ``-(Ne - 1) d_e / 2`` puts the array centre in the UE plane).
    attenuation : float
        alpha, microstrip attenuation in 1/m (default 0, lossless). Element n is tapered by
        exp(-alpha n d_e) (NOTES.md, "Microstrip losses").
    relative_permittivity : float
        epsilon_r of the microstrip substrate, sets beta = 2 pi sqrt(epsilon_r) / lambda
        (default 2.2, Duroid 5880). beta shifts phases only; it never changes a gain.
    """

    n_microstrips: int = 10
    n_elements: int = 200
    wavelength: float = 0.01
    element_spacing: float | None = None
    microstrip_spacing: float | None = None
    height: float = 1.0
    attenuation: float = 0.0
    relative_permittivity: float = 2.2

    def __post_init__(self) -> None:
        check_int("n_microstrips", self.n_microstrips, ge=1)
        check_int("n_elements", self.n_elements, ge=2)
        set_ = object.__setattr__
        set_(self, "n_microstrips", int(self.n_microstrips))
        set_(self, "n_elements", int(self.n_elements))
        lam = check_scalar("wavelength", self.wavelength, gt=0.0)
        set_(self, "wavelength", lam)
        for name in ("element_spacing", "microstrip_spacing"):
            value = getattr(self, name)
            set_(self, name, lam / 2 if value is None else check_scalar(name, value, gt=0.0))
        set_(self, "height", check_scalar("height", self.height))
        set_(self, "attenuation", check_scalar("attenuation", self.attenuation, ge=0.0))
        set_(self, "relative_permittivity", check_scalar("relative_permittivity", self.relative_permittivity, ge=1.0))

    # -- identity: the per-array caches of the fast paths look a DMA up once or more per slot ---
    def __eq__(self, other) -> bool:
        if self is other:
            return True
        if other.__class__ is not self.__class__:
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name) for f in fields(self))

    def __hash__(self) -> int:
        h = self.__dict__.get("_hash")
        if h is None:  # the fields are frozen: hash them once
            h = hash(tuple(getattr(self, f.name) for f in fields(self)))
            object.__setattr__(self, "_hash", h)
        return h

    # -- construction helpers -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, values: dict) -> "DMA":
        """Build from a mapping, refusing unknown keys by name (no silently ignored typos)."""
        if not isinstance(values, dict):
            raise NfsimTypeError(f"'dma' must be a mapping of DMA fields (got {type(values).__name__})")
        check_keys("DMA field", values, {f.name for f in fields(cls)})
        return cls(**values)

    def replace(self, **changes) -> "DMA":
        """A copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return DMA.from_dict(values)

    def centred(self) -> "DMA":
        """The same array with z0 = -(Ne - 1) d_e / 2: its centre in the UE plane (chapter Figs. 2-4)."""
        return self.replace(height=-0.5 * self.strip_length)

    # -- sizes ----------------------------------------------------------------------------------
    @property
    def n_total(self) -> int:
        """N = N_m N_e, the number of elements."""
        return self.n_microstrips * self.n_elements

    @property
    def strip_length(self) -> float:
        """(N_e - 1) d_e: the length of a microstrip between its first and last element [m]."""
        return (self.n_elements - 1) * self.element_spacing

    @property
    def width(self) -> float:
        """(N_m - 1) d_m: the distance between the outer microstrips [m]."""
        return (self.n_microstrips - 1) * self.microstrip_spacing

    @property
    def aperture(self) -> float:
        """D, the largest dimension of the aperture: its diagonal [m] (about 0.996 m by default)."""
        return float(_hypot(self.strip_length, self.width))

    @property
    def wavenumber(self) -> float:
        """k = 2 pi / lambda [rad/m]."""
        return 2 * np.pi / self.wavelength

    @property
    def microstrip_wavenumber(self) -> float:
        """beta = 2 pi sqrt(epsilon_r) / lambda, below eq. (P_matrix) [rad/m]."""
        return self.wavenumber * np.sqrt(self.relative_permittivity)

    @property
    def rayleigh_distance(self) -> float:
        """r_RD = 2 D^2 / lambda [m] (Sec. 2.2)."""
        return 2 * (self.aperture * self.aperture) / self.wavelength

    @property
    def fresnel_distance(self) -> float:
        """r_FD = 0.62 sqrt(D^3 / lambda) [m] (Sec. 2.2)."""
        d = self.aperture
        return 0.62 * float(np.sqrt(d * d * d / self.wavelength))

    @property
    def centre_offset(self) -> float:
        """z0 + (N_e - 1) d_e / 2: the height of the array centre above the UE plane [m]."""
        return self.height + 0.5 * self.strip_length

    @property
    def approx_range(self) -> float:
        """r_appr = (2 L_z0^4 / lambda)^(1/3), eq. (r_bound): Fresnel approximation holds for r >= r_appr."""
        top = self.strip_length + self.height
        l_z0_sq = top * top + 0.25 * (self.width * self.width)
        return float(_pow(2 * (l_z0_sq * l_z0_sq) / self.wavelength, 1.0 / 3.0))

    @property
    def approx_distance(self) -> float:
        """r_0,appr: r_appr converted to the distance from the array centre (NOTES.md erratum)."""
        return float(self.r0_from_r(self.approx_range))

    @property
    def focus_constant(self) -> float:
        """2 d_e^2 (N_e - 1)^2 / lambda, the constant of eq. (Dr) and of r_lim,kappa [m]."""
        return 2 * (self.strip_length * self.strip_length) / self.wavelength

    # -- coordinates ----------------------------------------------------------------------------
    def r0_from_r(self, r):
        """r0 = sqrt(r^2 + (z0 + (N_e - 1) d_e / 2)^2): polar range -> distance from the centre."""
        r = check_real("r", r, ge=0.0)
        return vhypot(r, self.centre_offset)

    def r_from_r0(self, r0):
        """Inverse of :meth:`r0_from_r`; r0 must exceed the centre's height |z0 + (N_e - 1) d_e / 2|."""
        r0 = check_real("r0", r0, gt=abs(self.centre_offset))
        return np.sqrt(r0 * r0 - self.centre_offset * self.centre_offset)

    @cached_property
    def strip_offsets(self) -> np.ndarray:
        """i_x d_m for i = 0..N_m - 1, shape (N_m,) [m]."""
        return (np.arange(self.n_microstrips) - 0.5 * (self.n_microstrips - 1)) * self.microstrip_spacing

    @cached_property
    def element_heights(self) -> np.ndarray:
        """h_n = n d_e + z0 for n = 0..N_e - 1, shape (N_e,) [m]."""
        return np.arange(self.n_elements) * self.element_spacing + self.height

    @cached_property
    def feed_distance(self) -> np.ndarray:
        """rho_{i,n} = n d_e, the distance of each element from its strip's feed, shape (N,) [m]."""
        return np.tile(np.arange(self.n_elements) * self.element_spacing, self.n_microstrips)

    @cached_property
    def element_positions(self) -> np.ndarray:
        """Element coordinates [x, y, z], shape (N, 3), flat index i N_e + n [m]."""
        x = np.repeat(self.strip_offsets, self.n_elements)
        z = np.tile(self.element_heights, self.n_microstrips)
        return np.stack([x, np.zeros_like(x), z], axis=1)

    @cached_property
    def amplitude_taper(self) -> np.ndarray:
        """exp(-alpha rho_{i,n}): the microstrip loss on each element's amplitude, shape (N,)."""
        return vexp(-self.attenuation * self.feed_distance)


def check_dma(dma, name: str = "dma") -> "DMA":
    """Refuse anything but a :class:`DMA` by name (a dict or None would fail later with an AttributeError)."""
    if not isinstance(dma, DMA):
        raise NfsimTypeError(f"'{name}' must be an nfsim.DMA (got {type(dma).__name__})")
    return dma
