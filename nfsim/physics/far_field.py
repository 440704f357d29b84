"""Far-field (plane-wave) beams of the DMA, beside the chapter's focused ones (the 5G NR baseline).

The DMA is planar: its elements sit at [x_e, 0, z_e] (x along the strips' row, z up the strips,
:mod:`nfsim.physics.dma`), and the UE plane z = 0 lies below it. A plane wave leaving the array
centre c = [0, 0, z_c] (z_c = z0 + (N_e - 1) d_e / 2) towards the unit direction
u = [u_x, u_y, u_z] (u_y > 0) has, at element e, the phase of the far-field distance expansion
|p - e| ~ |p - c| - u . (e - c): the **far-field steering vector**

    [a_ff(u_x, u_z)]_e = exp(+j 2 pi (u_x x_e + u_z (z_e - z_c)) / lambda)

(referenced to the centre, so a_ff = lim_{R -> inf} a(c + R u) exp(+j 2 pi R / lambda)). A direction
is two direction cosines: u_x (the azimuth, u_x = cos(phi) cos(el)) and u_z = -sin(el) (the
elevation el below the horizon: every UE-plane point is seen at u_z < 0, u_z -> 0 as r -> inf).
The DMA realises a plane-wave beam with its Lorentzian-constrained weights exactly as the
chapter's focused ones (Sec. 3.1): theta = angle(a_ff) + beta rho, so the beam is
0.5 (a_ff + j e^{-j beta rho}) / sqrt(N) per element and its gain relative to G_opt at a UE is
|sum w a*(p) a_ff|^2 / (sum w)^2 (w the microstrip taper), the same form as
:func:`nfsim.physics.relative_gain` with a_ff in place of the focusing vector.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import NfsimValueError, check_real
from .beam_gain import (bank_kernel, bank_rsrp_kernel, best_plane_kernel, gain_arrays, gains_kernel, plane_beam,
                        watch_kernel)
from .channel import element_distances
from .dma import DMA, check_dma
from .fmath import acos as _acos, vacos, vcos

__all__ = ["array_centre_height", "direction_cosines", "plane_point", "plane_point_trusted", "aperture_mask", "far_field_vector",
           "far_field_gain", "plane_wave_vector", "plane_wave_weights", "FarFieldGain", "PlaneWaveBank"]


def array_centre_height(dma: DMA) -> float:
    """z_c = z0 + (N_e - 1) d_e / 2, the height of the array centre above the UE plane [m]."""
    check_dma(dma)
    return float(dma.height + 0.5 * (dma.n_elements - 1) * dma.element_spacing)


def direction_cosines(dma: DMA, r, phi) -> tuple[np.ndarray, np.ndarray]:
    """(u_x, u_z) of the direction from the array centre to the UE-plane point (r cos phi, r sin phi, 0).

    u_x = r cos(phi) / R, u_z = -z_c / R with R = sqrt(r^2 + z_c^2) (module docstring).
    """
    r = check_real("r", r, gt=0.0)
    phi = check_real("phi", phi)
    zc = array_centre_height(dma)
    big_r = np.sqrt(r * r + zc * zc)
    return r * vcos(phi) / big_r, -zc / big_r


def plane_point(dma: DMA, ux, uz) -> tuple[np.ndarray, np.ndarray]:
    """The UE-plane point (r, phi) that the direction (u_x, u_z) from the array centre meets (u_z < 0).

    The inverse of :func:`direction_cosines`: R = z_c / (-u_z), r = sqrt(R^2 - z_c^2),
    phi = arccos(u_x R / r). It names where a far-field beam "points" in the UE plane, so an NR
    beam report has a position (and a position error) like the chapter's estimates.
    """
    ux, uz = _check_direction(ux, uz)
    if np.any(uz >= 0.0):
        raise NfsimValueError("'u_z' must be < 0: only a direction below the horizon meets the UE plane")
    zc = array_centre_height(dma)
    big_r = zc / -uz
    r = np.sqrt(np.maximum(big_r * big_r - zc * zc, 0.0))
    phi = vacos(np.clip(ux * big_r / np.maximum(r, 1e-300), -1.0, 1.0))
    return r, phi


def plane_point_trusted(zc: float, ux: float, uz: float) -> tuple[float, float]:
    """:func:`plane_point` of one direction already checked (u_z < 0, u_x^2 + u_z^2 < 1: a codebook's), as floats.

    ``zc`` is :func:`array_centre_height`. The same operations in the same order, value by value,
    so the same bits (IEEE division and square root are correctly rounded, acos is nfsim's own)
    without the array checks (a near-field NR beam is placed this way every CSI-RS report).
    """
    big_r = zc / -uz
    r = math.sqrt(max(big_r * big_r - zc * zc, 0.0))
    return r, _acos(min(max(ux * big_r / max(r, 1e-300), -1.0), 1.0))


def aperture_mask(dma: DMA, active: tuple[int, int] | None) -> np.ndarray:
    """Per-element on/off mask of a centred sub-aperture: ``active = (strips, elements)``, the middle ones of each.

    A Lorentzian weight 0.5 (j + e^{j theta}) is zero at theta = -pi/2, so a DMA can switch
    elements off and form a wider beam from the middle ``elements`` of its middle ``strips``
    (the wide SSB beams of :mod:`nfsim.algorithms.tracking.nr`). ``None``: the full aperture.
    """
    check_dma(dma)
    if active is None:
        return np.ones(dma.n_total, dtype=bool)
    try:
        strips, elements = active
    except (TypeError, ValueError):
        raise NfsimValueError(f"'active' must be None or a pair (strips, elements) (got {active!r})") from None
    for name, value, top in (("strips", strips, dma.n_microstrips), ("elements", elements, dma.n_elements)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= top:
            raise NfsimValueError(f"'active' {name} must be an integer in [1, {top}] (got {value!r})")

    def middle(n, m):
        on = np.zeros(n, dtype=bool)
        on[(n - m) // 2:(n - m) // 2 + m] = True
        return on

    return np.outer(middle(dma.n_microstrips, int(strips)), middle(dma.n_elements, int(elements))).ravel()


def _check_direction(ux, uz):
    ux = check_real("u_x", ux)
    uz = check_real("u_z", uz)
    if np.any(ux * ux + uz * uz >= 1.0):
        raise NfsimValueError("'u_x' and 'u_z' must be direction cosines with u_x^2 + u_z^2 < 1 (the direction "
                              "points into y > 0)")
    return np.broadcast_arrays(ux, uz)


def far_field_vector(dma: DMA, ux, uz) -> np.ndarray:
    """The far-field steering vector a_ff(u_x, u_z) (module docstring), shape ``broadcast(ux, uz).shape + (N,)``."""
    check_dma(dma)
    ux, uz = _check_direction(ux, uz)
    pos = dma.element_positions
    zc = array_centre_height(dma)
    phase = (ux[..., None] * pos[:, 0] + uz[..., None] * (pos[:, 2] - zc)) / dma.wavelength
    return np.exp(2j * np.pi * phase)


def plane_wave_vector(dma: DMA, ux, uz, active: tuple[int, int] | None = None) -> np.ndarray:
    """The far-field steering vector on a sub-aperture: a_ff(u_x, u_z) on the ``active`` elements, 0 elsewhere.

    The vector b of the relative gain |sum_e w_e b_e^* h_e|^2 for a channel h; with h the LoS
    focusing vector a(p) it is :func:`far_field_gain`'s numerator.
    """
    return far_field_vector(dma, ux, uz) * aperture_mask(dma, active)


def plane_wave_weights(dma: DMA, ux, uz, active: tuple[int, int] | None = None) -> np.ndarray:
    """The Lorentzian analog weights of a plane-wave beam: 0.5 (j + e^{j(angle a_ff + beta rho)}) / sqrt(N_e).

    As :func:`nfsim.physics.analog_weights` with the far-field steering vector (Sec. 3.1). With
    ``active`` (:func:`aperture_mask`) the other elements get theta = -pi/2, a zero weight.
    """
    a = far_field_vector(dma, ux, uz)
    theta = np.angle(a) + dma.microstrip_wavenumber * dma.feed_distance
    theta = np.where(aperture_mask(dma, active), theta, -0.5 * np.pi)
    return 0.5 * (1j + np.exp(1j * theta)) / np.sqrt(dma.n_elements)


def far_field_gain(dma: DMA, r, phi, ux, uz, active: tuple[int, int] | None = None) -> np.ndarray:
    """Relative gain G / G_opt at the UE (r, phi) of the plane-wave beam towards (u_x, u_z), in [0, 1].

    |sum_e w_e a_e*(r, phi) a_ff,e(u_x, u_z)|^2 / (sum_e w_e)^2, element by element (the reference of
    :class:`FarFieldGain`); positions and directions broadcast. With ``active`` only a centred
    sub-aperture radiates (:func:`aperture_mask`), still relative to the full array's G_opt.
    """
    check_dma(dma)
    r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
    ux, uz = _check_direction(ux, uz)
    r, phi, ux, uz = np.broadcast_arrays(r, phi, ux, uz)
    d = element_distances(dma, r, phi)
    pos = dma.element_positions
    zc = array_centre_height(dma)
    # a* a_ff = exp(+j 2 pi (d + u . (e - c)) / lambda)
    phase = (d + ux[..., None] * pos[:, 0] + uz[..., None] * (pos[:, 2] - zc)) / dma.wavelength
    w = dma.amplitude_taper
    on = aperture_mask(dma, active)
    total = np.sum((w * on) * np.exp(2j * np.pi * (phase - np.floor(phase))), axis=-1)
    return np.minimum(np.abs(total) ** 2 / np.sum(w) ** 2, 1.0)


_PLANE_CONSTANTS: dict = {}


def _plane_constants(dma: DMA, active) -> tuple:
    """The direction-independent arrays of a plane-wave beam for an array and sub-aperture: the element
    coordinates in wavelengths (x_i / lambda, (z_i - z_c) / lambda), the weights (elements off weigh 0) and the
    full array's norm (sum w)^2.

    Computed once per (dma, active) and kept read-only: an NR run builds a plan for every beam it
    serves (two a slot).
    """
    key = (dma, active)
    c = _PLANE_CONSTANTS.get(key)
    if c is None:
        lam = dma.wavelength
        pos = dma.element_positions
        arrays = (np.ascontiguousarray(pos[:, 0] / lam),
                  np.ascontiguousarray((pos[:, 2] - array_centre_height(dma)) / lam),
                  np.ascontiguousarray(dma.amplitude_taper * aperture_mask(dma, active)))
        for arr in arrays:
            arr.setflags(write=False)
        total = float(np.sum(dma.amplitude_taper))
        c = (*arrays, total * total)
        if len(_PLANE_CONSTANTS) > 64:
            _PLANE_CONSTANTS.clear()
        _PLANE_CONSTANTS[key] = c
    return c


_NO_FOCUS = np.empty(0)  # a plane wave has no foci: watch_kernel's unused arguments


class FarFieldGain:
    """The relative gain of one plane-wave beam at many UE positions: a compiled plan (``far_field_gain``'s fast path).

    ``active``: a sub-aperture (:func:`aperture_mask`), the gain still relative to the full array's G_opt.
    Distances in wavelengths as :class:`nfsim.physics.BeamGain` computes them (d / lambda =
    sqrt(r^2 / lambda^2 - 2 r cos(phi) x / lambda^2 + (x^2 + h^2) / lambda^2)); tested against
    :func:`far_field_gain` in tests/test_far_field.py.
    """

    def __init__(self, dma: DMA, ux: float, uz: float, active: tuple[int, int] | None = None) -> None:
        check_dma(dma)
        ux, uz = (float(v) for v in _check_direction(ux, uz))
        aperture_mask(dma, active)  # refuses a bad sub-aperture by name
        self._setup(dma, ux, uz, None if active is None else (int(active[0]), int(active[1])))

    @classmethod
    def trusted(cls, dma: DMA, ux: float, uz: float, active: tuple[int, int] | None = None) -> "FarFieldGain":
        """The plan of a direction already checked (floats with u_x^2 + u_z^2 < 1: a
        :class:`~nfsim.algorithms.tracking.PlaneWave` beam's), without the checks; ``active`` is
        still checked against the array the first time it is seen."""
        self = object.__new__(cls)
        self._setup(dma, ux, uz, active)
        return self

    def _setup(self, dma: DMA, ux: float, uz: float, active) -> None:
        self.dma, self.ux, self.uz, self.active = dma, ux, uz, active
        self._arrays = gain_arrays(dma)
        self._xl, self._zl, self._w, self._norm = _plane_constants(dma, active)
        self._beam = np.empty(self._xl.size)  # -(u_x x_i + u_z z_i) / lambda: the phase the gain loop subtracts
        plane_beam(ux, uz, self._xl, self._zl, self._beam)

    def gains(self, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Relative gains at float64 arrays r > 0, phi of one shape (unchecked: the simulator's hot path)."""
        r = np.ascontiguousarray(r, dtype=np.float64).reshape(-1)
        phi = np.ascontiguousarray(phi, dtype=np.float64).reshape(-1)
        out = np.empty(r.size)
        self.gains_into(r, phi, out)
        return out

    def gains_into(self, r: np.ndarray, phi: np.ndarray, out: np.ndarray) -> None:
        """:meth:`gains` written into ``out``: trusted 1-D C-contiguous float64 arrays of one length
        (e.g. slices of a track and of the simulator's gain cache; no copies, no checks)."""
        a = self._arrays
        gains_kernel(r, phi, r, phi, self._beam, False, a.inv_lam2, a.xs, a.xx, a.hh, self._w, self._norm, out)

    def watch_into(self, r: np.ndarray, phi: np.ndarray, a: int, e: int, gain: np.ndarray, stamp: np.ndarray,
                   version: int, threshold: float) -> int:
        """:meth:`nfsim.physics.BeamGain.watch_into` of this plane-wave beam (:func:`watch_kernel`)."""
        c = self._arrays
        return watch_kernel(r, phi, a, e, _NO_FOCUS, _NO_FOCUS, self._beam, False, c.inv_lam2, c.xs, c.xx, c.hh, self._w,
                            self._norm, gain, stamp, version, threshold)

    def __call__(self, r, phi) -> np.ndarray:
        """Relative gains at (r, phi) (validated, broadcast together)."""
        r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
        return self.gains(r.ravel(), phi.ravel()).reshape(r.shape)


class PlaneWaveBank:
    """The relative gains of many plane-wave beams (one sub-aperture) at one UE position: an SSB or CSI-RS sweep.

    The fast path of :func:`far_field_gain` over a codebook (one compiled call per sweep, the UE's
    element distances computed once); tested against it in tests/test_nr.py.
    """

    def __init__(self, dma: DMA, active: tuple[int, int] | None = None) -> None:
        plan = FarFieldGain(dma, 0.0, -0.5, active)  # its per-element arrays (the direction is not used)
        self.dma, self.active, self._plan = dma, plan.active, plan
        self._active_index = None  # the elements with a weight (best_gains), on first use

    def _active_elements(self) -> np.ndarray:
        """The elements with a weight, ascending (the kernels skip the others)."""
        if self._active_index is None:
            self._active_index = np.flatnonzero(self._plan._w > 0).astype(np.int64)
        return self._active_index

    def best_gains(self, r, phi, ux: np.ndarray, uz: np.ndarray) -> np.ndarray:
        """The best beam's relative gain at each UE position (r[k], phi[k]): the maximum over the bank of
        :meth:`gains` to within rounding (the UE's phasor and the beam's multiplied, not the phasor of their
        sum), in one compiled call over the positions and the active elements only (float64, unchecked)."""
        p = self._plan
        self._active_elements()
        r = np.ascontiguousarray(r, dtype=np.float64).reshape(-1)
        phi = np.ascontiguousarray(phi, dtype=np.float64).reshape(-1)
        out = np.empty(r.size)
        a = p._arrays
        best_plane_kernel(r, phi, np.ascontiguousarray(ux, dtype=np.float64), np.ascontiguousarray(uz, dtype=np.float64),
                          a.inv_lam2, a.xs, a.xx, a.hh, p._xl, p._zl, p._w, self._active_index, p._norm, out)
        return out

    def rsrp(self, r: float, phi: float, ux: np.ndarray, uz: np.ndarray, snr: float, loss: float | None,
             normals: np.ndarray, scale: float) -> tuple[int, np.ndarray]:
        """A UE's measurement of the bank at (r, phi) in one compiled call: per beam the RSRP
        |sqrt(snr g_b) + n_0b|^2 + n_1b^2 with the beam's :meth:`gains` g_b (times ``loss`` unless None: a blocked
        LoS) and noise n = ``normals`` (2, B) * ``scale``; returns the first best beam and the RSRPs (unchecked)."""
        p = self._plan
        a = p._arrays
        ux = np.ascontiguousarray(ux, dtype=np.float64)
        uz = np.ascontiguousarray(uz, dtype=np.float64)
        rsrp = np.empty(ux.size)
        best = bank_rsrp_kernel(float(r), float(phi), ux, uz, a.inv_lam2, a.xs, a.xx, a.hh, p._xl, p._zl, p._w,
                                self._active_elements(), p._norm, float(snr), 1.0 if loss is None else float(loss),
                                loss is not None, normals, float(scale), np.empty(ux.size), rsrp)
        return int(best), rsrp

    def gains(self, r: float, phi: float, ux: np.ndarray, uz: np.ndarray) -> np.ndarray:
        """Relative gains at the UE (r, phi) of the beams towards (ux[b], uz[b]) (float64 arrays, unchecked)."""
        p = self._plan
        ux = np.ascontiguousarray(ux, dtype=np.float64)
        uz = np.ascontiguousarray(uz, dtype=np.float64)
        out = np.empty(ux.size)
        a = p._arrays
        bank_kernel(float(r), float(phi), ux, uz, a.inv_lam2, a.xs, a.xx, a.hh, p._xl, p._zl, p._w,
                    self._active_elements(), p._norm, out)
        return out
