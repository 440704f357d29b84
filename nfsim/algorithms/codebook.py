"""Hybrid combiners of the beam sweep (Sec. 4.2.1, eqs. Q_r and v_phi) and a codebook for one grid.

The analog combiner focuses every microstrip on a range r; the digital combiner then scans the
azimuths of that range. Sign conventions (checked in tests/test_sweep.py): eq. (Q_r) gives the
Lorentzian weights q_{i,n} = (j + e^{-j(k F_{i,n}(r) - beta rho_{i,n})}) / 2 of Q_r; the combiner
the signal sees is Qbar_r = P_m Q_r with [P_m] = exp(-(alpha + j beta) rho) (eq. P_matrix,
NOTES.md), so the beta rho of q cancels the microstrip propagation and

    [Qbar_r^H h]_i = sum_n e^{-alpha rho} (e^{j k F_{i,n}(r)} - j e^{(j beta) rho}) h_{i,n} / 2.

For h = h_LoS at (r, phi), e^{j k F} removes the range-dependent part of the path and leaves
e^{-jk(r - i_x d_m cos phi - i_x^2 d_m^2 cos^2 phi / (2r))} per strip, which v_phi of eq. (v_phi)
phase-aligns: v_phi^H Qbar_r^H h is coherent (~ N / 2 times the LoS amplitude).

Three analog phase laws F_{i,n}(r) (``combiner``):

* ``"fresnel"`` (eq. Q_r as published, with eq. v_phi): (i_x^2 d_m^2 + n^2 d_e^2) / (2r) + z0 n d_e / r.
* ``"exact"`` (NOTES.md): i_x^2 d_m^2 / (2r) + sqrt(r^2 + h_n^2) - r, h_n = n d_e + z0: the exact
  vertical path in place of its Fresnel expansion (h_n^2 / (2r), up to a constant), with eq. v_phi.
* ``"centred"`` (default): the analog part focuses exactly on (r, phi_c), phi_c the azimuth of the
  grid's centre (k F = k r_{i,n}(r, phi_c)), and v_phi turns each strip from phi_c to phi with the
  exact distance to the strip's centre, [v_phi]_i = e^{jk(D_i(r, phi_c) - D_i(r, phi))}. Still
  hybrid: analog per radial level (phi_c is fixed for the whole sweep), digital per azimuth.

Why "centred" is the default (tests/test_sweep.py): every element sees the UE at its own
elevation, so the path's azimuth term is i_x d_m cos(phi) r / sqrt(r^2 + h_n^2), not
i_x d_m cos(phi): the strip-to-strip phase depends on the element height, which neither eq. (Q_r)
(an analog part without phi) nor eq. (v_phi) (a digital part without n) can follow. Off broadside
at short range this costs radians. Measured with the UE planted on every kept point of tracker
grids (r0 = 5 m, five azimuths, 291 points): the noiseless sweep misses 285 ("fresnel"), 137
("exact") and 0 ("centred"); at 10 m 446, 36 and 0 of 456; from 25 m on none misses. At
broadside the NOTES.md measurement holds: for a UE at r = 5 m the Fresnel sweep peaks at 5.235 m
(a beam there keeps 3 % of the gain), "exact" and "centred" at 5.000 m (gain 0.99995).

The Lorentzian offset: every weight is q = (j + e^{j theta}) / 2, so each RF chain also receives
-j/2 sum_n e^{(j beta - alpha) rho} h_{i,n}, the same for every analog configuration (about 1 % of
the coherent part with the defaults). It is part of the hardware model and kept.

Receive noise (NOTES.md): n_b ~ CN(0, sigma^2 I_N) at the elements. Qbar_r is block diagonal, so
Qbar_r^H n_b ~ CN(0, sigma^2 Qbar_r^H Qbar_r) with a diagonal Qbar_r^H Qbar_r, and the mean of M
receptions is CN(0, sigma^2 Qbar_r^H Qbar_r / M): drawn directly, exact in distribution.
"""

from __future__ import annotations

import math

import numpy as np

import numba

from .._validate import NfsimTypeError, NfsimValueError, check_choice, check_int, check_real, check_rng, check_scalar
from ..physics import DMA, check_dma, dbm_to_watt, element_distances, phasors
from ..physics.draws import standard_normals
from ..physics.fmath import acos as _acos, cos as _cos, fma, log as _log, vcos, vexp as _vexp, vsin
from ..physics.phasor import cis2pi, reduce_cycles
from .grid import PolarGrid

__all__ = ["analog_combiner", "digital_combiner", "SweepCodebook", "SweepPlan", "refine_offgrid", "COMBINERS"]

COMBINERS = ("centred", "exact", "fresnel")


def _check_combiner(combiner: str) -> str:
    return check_choice("combiner", combiner, COMBINERS)


def _analog_phase(dma: DMA, r: np.ndarray, combiner: str, phi_centre) -> np.ndarray:
    """k F_{i,n}(r), shape r.shape + (N_m, N_e)."""
    k = dma.wavenumber
    if combiner == "centred":
        dist = element_distances(dma, r, phi_centre)
        return k * dist.reshape(dist.shape[:-1] + (dma.n_microstrips, dma.n_elements))
    r = r[..., None, None]
    x2 = (dma.strip_offsets**2)[:, None]
    if combiner == "fresnel":
        n_de = (np.arange(dma.n_elements) * dma.element_spacing)[None, :]
        return k * ((x2 + n_de**2) / (2 * r) + dma.height * n_de / r)
    h2 = (dma.element_heights**2)[None, :]
    # sqrt(r^2 + h^2) - r = h^2 / (sqrt(r^2 + h^2) + r): no cancellation at large r
    return k * (x2 / (2 * r) + h2 / (np.sqrt(r * r + h2) + r))


def _phi_centre(combiner: str, phi_centre):
    if combiner != "centred":
        return None
    if phi_centre is None:
        raise NfsimValueError("'phi_centre' must be given with combiner='centred' (got None)")
    return check_real("phi_centre", phi_centre, ge=0.0, le=np.pi)


def analog_combiner(dma: DMA, r, *, combiner: str = "centred", phi_centre=None) -> np.ndarray:
    """The analog combiner Qbar_r = P_m Q_r focused on range r, eq. (Q_r) with eq. (P_matrix).

    ``combiner`` picks the phase law k F_{i,n}(r) of q_{i,n} = (j + e^{-j(k F - beta rho)}) / 2
    (module docstring); "centred" focuses exactly on (r, phi_centre) and needs ``phi_centre``
    (broadcast against r). Returns the non-zero entries [Qbar_r]_{i N_e + n, i}, shape
    broadcast.shape + (N,) (flat element index i N_e + n; Qbar_r is block diagonal, strip i feeds
    RF chain i). No 1/sqrt(N_e) normalisation: the receiver needs none (footnote to eq. v_phi).
    """
    check_dma(dma)
    r = check_real("r", r, gt=0.0)
    _check_combiner(combiner)
    phi_c = _phi_centre(combiner, phi_centre)
    if phi_c is not None:
        r, phi_c = np.broadcast_arrays(r, phi_c)
    _, _, taper, off_re, off_im, _, _, _, _, _ = _constants(dma)
    # P_m q = e^{-(alpha + j beta) rho} (j + e^{-j(kF - beta rho)}) / 2
    #       = e^{-alpha rho} (j e^{-j beta rho} + e^{-jkF}) / 2: one phasor per entry, ~3e4 rad
    # phases reduced in cycles by the fast kernel; the real and imaginary parts combined one by one
    # (no complex products: numpy's may be compiled into fused multiply-adds on some platforms)
    ph = phasors(_analog_phase(dma, r, combiner, phi_c) / (2 * np.pi))
    out = np.empty(ph.shape, dtype=np.complex128)
    out.real = ph.real * taper + off_re
    out.imag = ph.imag * taper + off_im
    return out.reshape(out.shape[:-2] + (dma.n_total,))


def _strip_centre_distances(dma: DMA, r, phi) -> np.ndarray:
    """Exact distance from (r, phi) to the centre of every strip, [x_i, 0, z0 + (N_e - 1) d_e / 2], (..., N_m)."""
    r = np.asarray(r, dtype=float)[..., None]
    c = vcos(np.asarray(phi, dtype=float))[..., None]
    x = dma.strip_offsets
    return np.sqrt(r * r - 2 * r * c * x + x * x + dma.centre_offset * dma.centre_offset)


def digital_combiner(dma: DMA, r, phi, *, combiner: str = "centred", phi_centre=None) -> np.ndarray:
    """The digital combiner v_phi over the N_m RF chains, for the analog combiner focused on range r.

    "exact" and "fresnel": eq. (v_phi), [v_phi]_i = exp(jk(i_x d_m cos phi + i_x^2 d_m^2 cos^2(phi) / (2r))).
    "centred": [v_phi]_i = exp(jk(D_i(r, phi_centre) - D_i(r, phi))), D_i the exact distance to the
    centre of strip i: the analog part already focuses on (r, phi_centre), the digital part turns
    each strip's phase from phi_centre to phi. (r, phi[, phi_centre]) broadcast; shape (..., N_m).
    """
    check_dma(dma)
    _check_combiner(combiner)
    r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
    if combiner == "centred":
        phi_c = np.broadcast_to(_phi_centre(combiner, phi_centre), r.shape)
        delta_path = _strip_centre_distances(dma, r, phi_c) - _strip_centre_distances(dma, r, phi)
        # exp(jk delta) = exp(-2 pi j (-delta / lambda)): the phasor polynomial (~1e-11), as the fused scan
        return phasors(-delta_path / dma.wavelength)
    x = dma.strip_offsets
    c = vcos(phi)[..., None]
    phase = dma.wavenumber * (x * c + x * x * c * c / (2 * r[..., None]))
    out = np.empty(phase.shape, dtype=np.complex128)
    out.real, out.imag = vcos(phase), vsin(phase)
    return out


class SweepCodebook:
    """The combiners of one grid, precomputed once and applied to many pilot bursts (Alg. 2, steps 6-11).

    Parameters
    ----------
    dma : DMA
    grid : PolarGrid
        From :func:`nfsim.polar_grid` (or :func:`nfsim.uniform_grid`, :func:`nfsim.local_grid`).
    combiner : {"centred", "exact", "fresnel"}
        The analog phase law (module docstring); "centred" is the default by measurement.

    Notes
    -----
    Per level s it stores conj(Qbar_{r_s}) as (N_m, N_e), the noise scale diag(Qbar^H Qbar) (N_m,)
    and, per kept point, conj(v_phi) at (r_s, phi) (N_m,), built on first use. A burst then costs one
    N-element product per level and one N_m-element product per kept point. A single channel (N,)
    with the "centred" law is instead handled by fused kernels that compute the combiners on the
    fly (no S_r x N matrix is written; ~2 ns per element and level), the simulator's case of one
    burst per grid; they agree with the stored combiners to rounding (tests/test_fast_paths.py).
    """

    def __init__(self, dma: DMA, grid: PolarGrid, *, combiner: str = "centred"):
        check_dma(dma)
        if not isinstance(grid, PolarGrid):
            raise NfsimTypeError(f"'grid' must be an nfsim.PolarGrid (got {type(grid).__name__})")
        self.dma, self.grid, self.combiner = dma, grid, _check_combiner(combiner)
        # The stored combiners are built on first use (_combiners). A single channel with the
        # "centred" law skips them: the fused kernels below form Qbar^H h, diag(Qbar^H Qbar) and the
        # scan in one pass over the S_r x N entries, without writing the S_r x N matrix (a tracker
        # slot applies each codebook to one burst).
        self._qbar_conj = None
        self._noise_power = None
        self._v_conj = None
        self._fused = combiner == "centred"
        self._level_of_point = grid.level_index
        sizes = grid.level_sizes
        self._starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        self._sizes = sizes
        self._gather = None

    def _combiners(self) -> None:
        """conj(Qbar_r) (S_r, N_m, N_e), diag(Qbar_r^H Qbar_r) (S_r, N_m) and conj(v_phi) (K, N_m), once."""
        if self._qbar_conj is not None:
            return
        dma, grid, combiner = self.dma, self.grid, self.combiner
        phi_c = grid.centre[1]
        qbar = analog_combiner(dma, grid.ranges, combiner=combiner, phi_centre=phi_c)
        qbar = qbar.reshape(grid.S_r, dma.n_microstrips, dma.n_elements)
        # diag(Qbar_r^H Qbar_r): the combined noise power per RF chain (sigma^2 = 1)
        self._noise_power = np.sum(qbar.real * qbar.real + qbar.imag * qbar.imag, axis=-1)
        pts = grid.points
        v = digital_combiner(dma, pts[:, 0], pts[:, 1], combiner=combiner, phi_centre=phi_c)
        self._v_conj = np.conj(v)
        self._qbar_conj = np.conj(qbar)

    def _project(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Qbar_{r_s}^H h (..., S_r, N_m), diag(Qbar^H Qbar) (S_r, N_m)) for a checked channel (..., N)."""
        if self._fused and h.ndim == 1:
            return _fused_levels(self.dma, self.grid, h)
        self._combiners()
        nm, ne = self._qbar_conj.shape[1:]
        flat = np.ascontiguousarray(h.reshape((-1, nm, ne)), dtype=np.complex128)
        out = np.empty((flat.shape[0], self._qbar_conj.shape[0], nm), dtype=np.complex128)
        _nb_project(self._qbar_conj, flat, out)
        return out.reshape(h.shape[:-1] + out.shape[1:]), self._noise_power

    @property
    def S_r(self) -> int:
        return self.grid.S_r

    @property
    def noise_power(self) -> np.ndarray:
        """diag(Qbar_r^H Qbar_r) per level, shape (S_r, N_m): the noise covariance for sigma^2 = 1."""
        self._combiners()
        return self._noise_power.copy()

    def pilots_per_level(self, pilots) -> int:
        """M = floor(N_p / S_r) (Alg. 2, step 5); N_p must be at least S_r."""
        pilots = check_int("pilots", pilots, ge=1)
        if pilots < self.S_r:
            raise NfsimValueError(
                f"'pilots' must be >= the number of radial levels S_r = {self.S_r} (got {pilots})"
            )
        return pilots // self.S_r

    def noiseless(self, channel) -> np.ndarray:
        """Qbar_{r_s}^H h for every level: shape (..., S_r, N_m) for channel (..., N)."""
        return self._project(self._channel(channel))[0]

    def received(self, channel, *, pilots_per_level: int, tx_power_dbm: float = 5.0, noise_dbm: float = -94.0,
                 rng: np.random.Generator, noise: str = "direct") -> np.ndarray:
        """The averaged receptions ybar_{b,r_s} of Alg. 2 step 9, shape (..., S_r, N_m).

        y_{b,r}[m] = Qbar_r^H h x_u + Qbar_r^H n_b[m], x_u = sqrt(P_u) [W], averaged over M pilots.
        ``noise="direct"`` draws the averaged noise CN(0, sigma^2 diag(Qbar^H Qbar) / M) (exact);
        ``noise="elements"`` draws M element-noise vectors n_b ~ CN(0, sigma^2 I_N) per level and
        combines them explicitly (the reference the direct draw is tested against; M x N draws).
        """
        m = check_int("pilots_per_level", pilots_per_level, ge=1)
        rng = check_rng("rng", rng)
        x_u = np.sqrt(float(dbm_to_watt(check_scalar("tx_power_dbm", tx_power_dbm))))
        sigma2 = float(dbm_to_watt(check_scalar("noise_dbm", noise_dbm)))
        y, noise_power = self._project(self._channel(channel))
        y = y * x_u
        check_choice("noise", noise, ("direct", "elements"))
        if noise == "direct":
            return _add_noise(y, noise_power, sigma2, m, rng)
        if noise == "elements":
            self._combiners()
            nm, ne = self._qbar_conj.shape[1:]
            shape = y.shape[:-2] + (self.S_r, m, nm, ne, 2)
            w = _normals(rng, shape) * np.sqrt(sigma2 / 2.0)
            n_b = w[..., 0] + 1j * w[..., 1]
            combined = np.einsum("sin,...smin->...smi", self._qbar_conj, n_b)
            return y + combined.mean(axis=-2)

    def scan(self, ybar) -> np.ndarray:
        """|v_phi^H ybar_{b,r_s}|^2 for every kept point (Alg. 2 step 10), shape (..., K)."""
        ybar = np.asarray(ybar)
        if self._fused and ybar.shape == (self.S_r, self.dma.n_microstrips):  # one burst
            return _fused_scan(self.dma, self.grid, ybar)
        self._combiners()
        per_point = ybar[..., self._level_of_point, :]  # (..., K, N_m)
        flat = np.ascontiguousarray(per_point.reshape((-1,) + per_point.shape[-2:]), dtype=np.complex128)
        out = np.empty(flat.shape[:2])
        _nb_stored_scan(self._v_conj, flat, out)
        return out.reshape(per_point.shape[:-1])

    def best_per_level(self, scores) -> tuple[np.ndarray, np.ndarray]:
        """Per level the largest score and the index of its point (-1 for a level that keeps no azimuth)."""
        scores = np.asarray(scores)
        if self._gather is None:
            # (S_r, widest level) table of point indices, padded; built once per codebook
            width = max(1, int(np.max(self._sizes, initial=0)))
            cols = np.arange(width)
            self._pad = cols[None, :] >= np.asarray(self._sizes)[:, None]
            self._gather = np.where(self._pad, 0, np.asarray(self._starts)[:, None] + cols[None, :])
            self._empty = np.asarray(self._sizes) == 0
        block = scores[..., self._gather]  # (..., S_r, width)
        block = np.where(self._pad, -np.inf, block)
        j = np.argmax(block, axis=-1)
        gains = np.take_along_axis(block, j[..., None], axis=-1)[..., 0]
        index = np.take_along_axis(np.broadcast_to(self._gather, block.shape), j[..., None], axis=-1)[..., 0]
        gains = np.where(self._empty, 0.0, gains)
        index = np.where(self._empty, -1, index).astype(np.intp)
        return gains, index

    def _channel(self, channel) -> np.ndarray:
        try:
            h = np.asarray(channel)
        except (TypeError, ValueError):  # ragged nesting
            raise NfsimTypeError(f"'channel' must be a complex array (got {type(channel).__name__} of ragged shape)") from None
        if not np.issubdtype(h.dtype, np.number) or h.dtype == bool:
            raise NfsimTypeError(f"'channel' must be a complex array (got dtype {h.dtype})")
        if h.ndim < 1 or h.shape[-1] != self.dma.n_total:
            raise NfsimValueError(
                f"'channel' must have N = {self.dma.n_total} elements on its last axis (got shape {h.shape})"
            )
        if not np.all(np.isfinite(h)):
            raise NfsimValueError("'channel' must be finite (got NaN or inf entries)")
        return h.astype(complex, copy=False)


# --------------------------------------------------------------------------------------------------
# Fused kernels of the "centred" law for one channel (the simulator's slot: one burst per grid)
# --------------------------------------------------------------------------------------------------
def _normals(rng, shape) -> np.ndarray:
    """Standard normals of ``shape``: :func:`nfsim.physics.draws.standard_normals` of a Generator, or the next
    normals of the simulator's prefetched noise stream (the same Box-Muller transform)."""
    if isinstance(rng, np.random.Generator):
        return standard_normals(rng, shape)
    return rng.standard_normal(shape)


def _add_noise(y: np.ndarray, noise_power: np.ndarray, sigma2: float, m: int, rng: np.random.Generator) -> np.ndarray:
    """y + CN(0, sigma^2 diag(Qbar^H Qbar) / M), drawn as in :meth:`SweepCodebook.received` ("direct")."""
    scale = np.sqrt(sigma2 * noise_power / (2.0 * m))
    w = _normals(rng, y.shape + (2,))
    return y + scale * (w[..., 0] + 1j * w[..., 1])


_DMA_CONSTANTS: dict = {}


def _constants(dma: DMA) -> tuple:
    """Per-array constants of the fused kernels: x_i, h_n^2, the taper, the Lorentzian offset (real, imaginary),
    the offset's level-independent power terms u = 2 taper offset (real, imaginary) and
    c_p = sum_n taper^2 + |offset|^2, k, and the centre height^2."""
    c = _DMA_CONSTANTS.get(dma)
    if c is None:
        rho = np.arange(dma.n_elements) * dma.element_spacing
        taper = 0.5 * _vexp(-dma.attenuation * rho)
        # offset = taper j e^{-j beta rho} (as in analog_combiner): j (cos - j sin) = sin + j cos
        beta_rho = dma.microstrip_wavenumber * rho
        sn, cs = vsin(beta_rho), vcos(beta_rho)
        off_re, off_im = np.ascontiguousarray(taper * sn), np.ascontiguousarray(taper * cs)
        u_r, u_i = np.empty(dma.n_elements), np.empty(dma.n_elements)
        c_p = _offset_terms(taper, off_re, off_im, u_r, u_i)
        c = (dma.strip_offsets, dma.element_heights**2, taper, off_re, off_im, u_r, u_i, c_p, dma.wavenumber,
             dma.centre_offset * dma.centre_offset)
        if len(_DMA_CONSTANTS) > 64:
            _DMA_CONSTANTS.clear()
        _DMA_CONSTANTS[dma] = c
    return c


def _fused_levels(dma: DMA, grid: PolarGrid, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Qbar_{r_s}^H h, diag(Qbar_{r_s}^H Qbar_{r_s})), shapes (S_r, N_m), for the centred law and h (N,)."""
    x, h2, taper, off_re, off_im, u_r, u_i, c_p, k, _ = _constants(dma)
    nm, ne = dma.n_microstrips, dma.n_elements
    hh = h.reshape(nm, ne)
    proj = np.empty((grid.S_r, nm), dtype=complex)
    power = np.empty((grid.S_r, nm))
    _nb_levels(grid.ranges, _cos(grid.centre[1]), x, h2, k / (2 * np.pi), taper, off_re, off_im, u_r, u_i, c_p, hh,
               proj, power)
    return proj, power


def _fused_scan(dma: DMA, grid: PolarGrid, ybar: np.ndarray) -> np.ndarray:
    """|v_phi^H ybar_{r_s}|^2 for every kept point (centred law, one burst), shape (K,)."""
    x, co2 = _constants(dma)[0], _constants(dma)[-1]
    scores = np.empty(grid.n_points)
    pts = grid.points
    _nb_scan(grid.ranges, np.ascontiguousarray(pts[:, 1]), grid.level_index, grid.centre[1], x, co2, dma.wavelength,
             np.ascontiguousarray(ybar, dtype=complex), scores)
    return scores


def _offset_terms(taper, off_re, off_im, u_r, u_i):
    """u = 2 taper offset per element (real and imaginary parts) and c_p = sum_n taper_n^2 + |offset_n|^2 (in n order)."""
    c_p = 0.0
    for n in range(taper.shape[0]):
        u_r[n] = 2.0 * taper[n] * off_re[n]
        u_i[n] = 2.0 * taper[n] * off_im[n]
        c_p += fma(taper[n], taper[n], fma(off_re[n], off_re[n], off_im[n] * off_im[n]))
    return c_p


_WIDE = 60  # from this many levels on, the loop over the elements runs level by level (no pair tables)


def _nb_levels(ranges, cos_c, x, h2, cycles_per_m, taper, off_re, off_im, u_r, u_i, c_p, h, proj, power):
    """Per level s and strip i: sum_n conj(q) h and sum_n |q|^2 with q = taper e^{-jk d} + offset.

    d = |(r_s, phi_c) - e_{i,n}| exactly, d / lambda = sqrt((d^2 - h_n^2) / lambda^2 + h_n^2 / lambda^2);
    the phasor is :func:`nfsim.physics.phasor.cis2pi`. The level-independent parts are taken out of
    the element loop, once per burst: sum_n conj(q) h = sum_n e^{jk d} (taper h) + sum_n conj(offset) h
    and |q|^2 = taper^2 + |offset|^2 + 2 taper Re(e^{-jk d} conj(offset)), which leaves six fused
    multiply-adds per element and level. Every sum runs over n in order, for each (level, strip)
    pair on its own, so the loop vectorises across pairs without reassociating anything, at any
    vector width: below ``_WIDE`` levels over all S_r N_m pairs at once (the elements' values laid
    out per pair), from it over the levels of one strip at a time. The two give the same bits.
    """
    n_m, ne = h.shape
    n_s = ranges.shape[0]
    n_p = n_m * n_s
    c2 = cycles_per_m * cycles_per_m
    # per element, strip by strip (the strips side by side: the loop over i vectorises, each sum in n order)
    th_r = np.empty((ne, n_m))
    th_i = np.empty((ne, n_m))
    c_r = np.zeros(n_m)
    c_i = np.zeros(n_m)
    for n in range(ne):
        t_n, o_r, o_i = taper[n], off_re[n], off_im[n]
        for i in range(n_m):
            hr, hi = h[i, n].real, h[i, n].imag
            th_r[n, i] = t_n * hr
            th_i[n, i] = t_n * hi
            # conj(offset) h = (o_r hr + o_i hi) + j (o_r hi - o_i hr)
            c_r[i] = fma(o_i, hi, fma(o_r, hr, c_r[i]))
            c_i[i] = fma(-o_i, hr, fma(o_r, hi, c_i[i]))
    # pair p = i n_s + s: its squared distance without h_n^2, in cycles^2, and its three sums
    a = np.empty(n_p)
    for i in range(n_m):
        xi = x[i]
        for s in range(n_s):
            r = ranges[s]
            a[i * n_s + s] = fma(r, r, fma(-2.0 * r * cos_c, xi, xi * xi)) * c2
    acc_r = np.zeros(n_p)
    acc_i = np.zeros(n_p)
    acc_p = np.zeros(n_p)
    if n_s < _WIDE:
        tr = np.empty(n_p)
        ti = np.empty(n_p)
        for n in range(ne):
            h2n, ur, ui = h2[n] * c2, u_r[n], u_i[n]
            for i in range(n_m):
                vr, vi = th_r[n, i], th_i[n, i]
                for s in range(n_s):
                    tr[i * n_s + s] = vr
                    ti[i * n_s + s] = vi
            for p in range(n_p):
                re, im = cis2pi(reduce_cycles(math.sqrt(a[p] + h2n)))
                # e^{jk d} (taper h) with e^{-jk d} = re - j im; Re(e^{-jk d} conj(offset)) = re o_r - im o_i
                acc_r[p] = fma(-im, ti[p], fma(re, tr[p], acc_r[p]))
                acc_i[p] = fma(im, tr[p], fma(re, ti[p], acc_i[p]))
                acc_p[p] = fma(-im, ui, fma(re, ur, acc_p[p]))
    else:
        for i in range(n_m):
            lo = i * n_s
            ai, ar_, aim, apw = a[lo:lo + n_s], acc_r[lo:lo + n_s], acc_i[lo:lo + n_s], acc_p[lo:lo + n_s]
            for n in range(ne):
                h2n, ur, ui = h2[n] * c2, u_r[n], u_i[n]
                vr, vi = th_r[n, i], th_i[n, i]
                for s in range(n_s):
                    re, im = cis2pi(reduce_cycles(math.sqrt(ai[s] + h2n)))
                    ar_[s] = fma(-im, vi, fma(re, vr, ar_[s]))
                    aim[s] = fma(im, vr, fma(re, vi, aim[s]))
                    apw[s] = fma(-im, ui, fma(re, ur, apw[s]))
    for i in range(n_m):
        for s in range(n_s):
            p = i * n_s + s
            proj[s, i] = complex(acc_r[p] + c_r[i], acc_i[p] + c_i[i])
            power[s, i] = acc_p[p] + c_p


def _nb_scan(ranges, phis, level, phi_c, x, co2, lam, ybar, scores):
    """|sum_i conj(v_i) ybar_{s,i}|^2 per point, [v]_i = e^{jk(D_i(r_s, phi_c) - D_i(r_s, phi))}.

    The distances and the cycles -(D_c - D) / lambda are those of :func:`digital_combiner`'s
    arithmetic, the phasor is its polynomial. Strip by strip, one loop over all points (each
    with its own sums, in the order i = 0..N_m-1): no reduction crosses points, so it vectorises
    without reassociating anything.
    """
    n_m = x.shape[0]
    n_p = phis.shape[0]
    n_s = ranges.shape[0]
    c_c = _cos(phi_c)
    rr = np.empty(n_p)
    cos_p = np.empty(n_p)
    for p in range(n_p):
        rr[p] = ranges[level[p]]
        cos_p[p] = _cos(phis[p])
    dc_level = np.empty(n_s)
    dc = np.empty(n_p)
    yr = np.empty(n_p)
    yi = np.empty(n_p)
    acc_r = np.zeros(n_p)
    acc_i = np.zeros(n_p)
    for i in range(n_m):
        xi = x[i]
        for s in range(n_s):
            r = ranges[s]
            dc_level[s] = math.sqrt(r * r - 2 * r * c_c * xi + xi * xi + co2)  # D_i(r_s, phi_c)
        for p in range(n_p):
            s = level[p]
            dc[p] = dc_level[s]
            yr[p] = ybar[s, i].real
            yi[p] = ybar[s, i].imag
        for p in range(n_p):
            r = rr[p]
            cyc = -(dc[p] - math.sqrt(r * r - 2 * r * cos_p[p] * xi + xi * xi + co2)) / lam
            vr, im = cis2pi(reduce_cycles(cyc))
            vi = -im  # v = exp(-2 pi j cyc)
            # conj(v) y = (vr - j vi)(yr + j yi)
            acc_r[p] = fma(vi, yi[p], fma(vr, yr[p], acc_r[p]))
            acc_i[p] = fma(-vi, yr[p], fma(vr, yi[p], acc_i[p]))
    for p in range(n_p):
        scores[p] = fma(acc_r[p], acc_r[p], acc_i[p] * acc_i[p])


def _nb_project(qc, h, out):
    """out[b, s, i] = sum_n qc[s, i, n] h[b, i, n] (the stored combiners' projections), each sum in n order and
    each complex product as its four real products: (a + jb)(c + jd) = (ac - bd) + j(ad + bc)."""
    for b in range(h.shape[0]):
        for s in range(qc.shape[0]):
            for i in range(qc.shape[1]):
                acc_r = 0.0
                acc_i = 0.0
                for n in range(qc.shape[2]):
                    q, v = qc[s, i, n], h[b, i, n]
                    acc_r += q.real * v.real - q.imag * v.imag
                    acc_i += q.real * v.imag + q.imag * v.real
                out[b, s, i] = complex(acc_r, acc_i)


def _nb_stored_scan(vc, y, out):
    """out[b, k] = |sum_i vc[k, i] y[b, k, i]|^2 (the stored digital combiners' scan), each sum in i order."""
    for b in range(y.shape[0]):
        for k in range(vc.shape[0]):
            acc_r = 0.0
            acc_i = 0.0
            for i in range(vc.shape[1]):
                q, v = vc[k, i], y[b, k, i]
                acc_r += q.real * v.real - q.imag * v.imag
                acc_i += q.real * v.imag + q.imag * v.real
            out[b, k] = acc_r * acc_r + acc_i * acc_i


def _nb_received(proj, x_u, power, sigma2, m, w, out):
    """out = proj x_u + sqrt(sigma2 power / (2 m)) (w_0 + j w_1): :func:`_add_noise` for one burst.

    The float64 operations numpy does for ``y * x_u + scale * (w0 + 1j w1)`` (the zero imaginary
    parts it multiplies in change no value), in one pass, each product and sum rounded on its own.
    """
    for s in range(proj.shape[0]):
        for i in range(proj.shape[1]):
            scale = math.sqrt(sigma2 * power[s, i] / (2.0 * m))
            p = proj[s, i]
            out[s, i] = complex(p.real * x_u + scale * w[s, i, 0], p.imag * x_u + scale * w[s, i, 1])


def _nb_best(scores, starts, sizes):
    """:meth:`SweepCodebook.best_per_level` then Alg. 2 step 11 for one burst: the index of the estimate.

    The same ties as numpy's argmax: the first largest score of a level, then the first level
    with the largest gain (0 for a level without azimuths, whose point index is -1).
    """
    best_gain = -1.0
    best_point = -1
    for s in range(starts.shape[0]):
        if sizes[s] == 0:
            gain, point = 0.0, -1
        else:
            point = starts[s]
            gain = scores[point]
            for p in range(starts[s] + 1, starts[s] + sizes[s]):
                if scores[p] > gain:
                    gain, point = scores[p], p
        if gain > best_gain or s == 0:
            best_gain, best_point = gain, point
    return best_point


def _nb_locate_tail(proj, power, x_u, sigma2, m, w, ranges, phis, level, sizes, phi_c, x, co2, lam, scores):
    """The end of one slot's sweep in one call: noise (:func:`_nb_received`), scan into ``scores``, the estimate's index."""
    ybar = np.empty_like(proj)
    _nb_received(proj, x_u, power, sigma2, m, w, ybar)
    _nb_scan(ranges, phis, level, phi_c, x, co2, lam, ybar, scores)
    starts = np.empty_like(sizes)
    acc = 0
    for s in range(sizes.shape[0]):
        starts[s] = acc
        acc += sizes[s]
    return _nb_best(scores, starts, sizes)


def _nb_slot(ranges, cos_c, x, h2, cycles_per_m, taper, off_re, off_im, u_r, u_i, c_p, h, x_u, sigma2, m, w, phis,
             level, sizes, phi_c, co2, lam, scores):
    """One slot's sweep in one call: the level projections (:func:`_nb_levels`), then :func:`_nb_locate_tail`.

    ``w``: the noise draw (S_r x N_m x 2 standard normals), drawn by the caller before the call
    (the projections draw nothing, so the stream is the same). Returns the estimate's index.
    """
    n_m = h.shape[0]
    proj = np.empty((ranges.shape[0], n_m), dtype=np.complex128)
    power = np.empty((ranges.shape[0], n_m))
    _nb_levels(ranges, cos_c, x, h2, cycles_per_m, taper, off_re, off_im, u_r, u_i, c_p, h, proj, power)
    return _nb_locate_tail(proj, power, x_u, sigma2, m, w, ranges, phis, level, sizes, phi_c, x, co2, lam, scores)


_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_offset_terms = _jit(_offset_terms)
_nb_project = _jit(_nb_project)
_nb_stored_scan = _jit(_nb_stored_scan)
_nb_levels = _jit(_nb_levels)
_nb_scan = _jit(_nb_scan)
_nb_best = _jit(_nb_best)
_nb_received = _jit(_nb_received)
_nb_locate_tail = _jit(_nb_locate_tail)
_nb_slot = _jit(_nb_slot)


class SweepPlan:
    """The sweep of one burst, fast: Alg. 2 steps 4-11 with the "centred" combiner and the direct noise draw.

    The link budget and the pilots are checked once, when the plan is built; each call takes one
    grid and one channel (N,) and returns only the estimate: ``(r_hat, phi_hat, pilots_used)``,
    without a :class:`nfsim.SweepEstimate`. The same kernels, the same noise draw (S_r x N_m x 2
    standard normals) and the same ties as ``nfsim.sweep(dma, grid, channel, rng=rng)`` (tested).
    The simulator's slots call it.

    Parameters
    ----------
    dma : DMA
    pilots : int
        N_p; M = floor(N_p / S_r) per level (the grid must have S_r <= N_p).
    tx_power_dbm, noise_dbm : float
        P_u and sigma^2 (as :func:`nfsim.sweep`).
    """

    def __init__(self, dma: DMA, *, pilots: int = 200, tx_power_dbm: float = 5.0, noise_dbm: float = -94.0):
        self.dma = check_dma(dma)
        self.pilots = check_int("pilots", pilots, ge=1)
        # within LinkConfig's bounds: 10^(dBm/10) stays finite
        self.x_u = float(np.sqrt(float(dbm_to_watt(check_scalar("tx_power_dbm", tx_power_dbm, ge=-500.0, le=500.0)))))
        self.sigma2 = float(dbm_to_watt(check_scalar("noise_dbm", noise_dbm, ge=-500.0, le=500.0)))
        x, h2, taper, off_re, off_im, u_r, u_i, c_p, k, co2 = _constants(self.dma)
        # _fused_levels' arguments, once per plan (the same expressions)
        self._kernel_constants = (x, h2, k / (2 * np.pi), taper, off_re, off_im, u_r, u_i, c_p)
        self._tail_constants = (co2, self.dma.wavelength)
        self._strips = (self.dma.n_microstrips, self.dma.n_elements)

    def __call__(self, grid: PolarGrid, channel: np.ndarray, *, rng: np.random.Generator,
                 refine: bool = False) -> tuple[float, float, int]:
        """(r_hat, phi_hat, M S_r) of the sweep of ``grid`` with the complex128 channel (N,); draws from ``rng``.

        ``refine=True``: the estimate off the grid (:func:`refine_offgrid`).
        """
        dma = self.dma
        if not isinstance(grid, PolarGrid):
            raise NfsimTypeError(f"'grid' must be an nfsim.PolarGrid (got {type(grid).__name__})")
        if grid.n_points == 0:
            raise NfsimValueError("'grid' must keep at least one point (got an empty grid)")
        if grid.S_r > self.pilots:
            raise NfsimValueError(f"'pilots' must be >= the number of radial levels S_r = {grid.S_r} (got {self.pilots})")
        if not (isinstance(channel, np.ndarray) and channel.dtype == np.complex128 and channel.shape == (dma.n_total,)):
            raise NfsimValueError(f"'channel' must be a complex128 array of N = {dma.n_total} elements (got "
                                  f"{getattr(channel, 'dtype', type(channel).__name__)} with shape {np.shape(channel)})")
        if not np.isfinite(channel.view(np.float64)).all():
            raise NfsimValueError("'channel' must be finite (got NaN or inf entries)")
        check_rng("rng", rng)
        return self.trusted(grid, channel, rng, refine)

    def trusted(self, grid: PolarGrid, channel: np.ndarray, rng: np.random.Generator,
                refine: bool = False) -> tuple[float, float, int]:
        """:meth:`__call__` without its checks, for inputs valid by construction (the simulator's slot:
        a grid of a :class:`GridPlan` with 1 <= S_r <= N_p, a finite complex128 burst channel (N,))."""
        ranges, level, pts = grid.ranges, grid.level_index, grid.points
        if level.shape[0] == 0:  # the one check a builder's grid can still fail
            raise NfsimValueError("'grid' must keep at least one point (got an empty grid)")
        s_r = ranges.shape[0]
        m = self.pilots // s_r
        n_m, n_e = self._strips
        x, h2, cycles_per_m, taper, off_re, off_im, u_r, u_i, c_p = self._kernel_constants
        co2, lam = self._tail_constants
        # the draw of SweepCodebook.received (noise="direct"): S_r x N_m x 2 standard normals
        w = _normals(rng, (s_r, n_m, 2))
        scores = np.empty(level.shape[0])
        phi_c = grid.centre[1]
        best = _nb_slot(ranges, _cos(phi_c), x, h2, cycles_per_m, taper, off_re, off_im, u_r, u_i, c_p,
                        channel.reshape(n_m, n_e), self.x_u, self.sigma2, m, w, pts[:, 1], level, grid.level_sizes, phi_c,
                        co2, lam, scores)
        if refine:
            r_hat, phi_hat = refine_offgrid(grid, scores, best)
            return r_hat, phi_hat, m * s_r
        return float(pts[best, 0]), float(pts[best, 1]), m * s_r


@numba.njit(cache=True, nogil=True)
def _vertex(x0, x1, x2, y0, y1, y2):  # pragma: no cover - compiled
    """The abscissa of the parabola's vertex through three points (x increasing), NaN unless it is a maximum."""
    d01, d12 = (y1 - y0) / (x1 - x0), (y2 - y1) / (x2 - x1)
    curv = (d12 - d01) / (x2 - x0)
    if not curv < 0.0:
        return np.nan
    # y = y1 + b (x - x1) + curv (x - x1)^2 with the slope b at x1 of the interpolating parabola
    b = d01 + curv * (x1 - x0)
    return x1 - b / (2.0 * curv)


@numba.njit(cache=True, nogil=True)
def _refine(scores, best, level, azimuth_index, sizes, ranges, phis):  # pragma: no cover - compiled
    """:func:`refine_offgrid`'s arithmetic: (r, phi) of the log-parabola vertices in cos(phi) and 1/r."""
    r0, phi0 = ranges[level[best]], phis[best]
    if not scores[best] > 0.0:
        return r0, phi0
    n_s = sizes.shape[0]
    starts = np.empty(n_s, dtype=np.int64)
    acc = 0
    for t in range(n_s):
        starts[t] = acc
        acc += sizes[t]
    s = level[best]
    j = azimuth_index[best]
    phi = phi0
    if best - 1 >= starts[s] and best + 1 < starts[s] + sizes[s]:
        if scores[best - 1] > 0.0 and scores[best + 1] > 0.0:
            # cos falls with phi: abscissas cos(phi_{j+1}) < cos(phi_j) < cos(phi_{j-1})
            c0, c1, c2 = _cos(phis[best + 1]), _cos(phis[best]), _cos(phis[best - 1])
            u = _vertex(c0, c1, c2, _log(scores[best + 1]), _log(scores[best]), _log(scores[best - 1]))
            if u == u:
                lo, hi = 0.5 * (c0 + c1), 0.5 * (c1 + c2)
                phi = _acos(min(max(u, lo), hi, 1.0))
    r = r0
    if 0 < s < n_s - 1 and sizes[s + 1] > 0 and sizes[s - 1] > 0:
        k_up = starts[s + 1] + (j - azimuth_index[starts[s + 1]])  # larger level: larger range, smaller 1/r
        k_dn = starts[s - 1] + (j - azimuth_index[starts[s - 1]])
        if (starts[s + 1] <= k_up < starts[s + 1] + sizes[s + 1] and starts[s - 1] <= k_dn < starts[s - 1] + sizes[s - 1]
                and scores[k_up] > 0.0 and scores[k_dn] > 0.0):
            w0, w1, w2 = 1.0 / ranges[s + 1], 1.0 / ranges[s], 1.0 / ranges[s - 1]
            v = _vertex(w0, w1, w2, _log(scores[k_up]), _log(scores[best]), _log(scores[k_dn]))
            if v == v:
                lo, hi = 0.5 * (w0 + w1), 0.5 * (w1 + w2)
                r = 1.0 / min(max(v, lo), hi)
    return r, phi


def refine_offgrid(grid: PolarGrid, scores: np.ndarray, best: int) -> tuple[float, float]:
    """The sweep's estimate between the grid points: a quadratic fit of the matched filter around the best point.

    The log of the matched-filter output |v^H ybar|^2 is fitted by a parabola through the best point
    and its two neighbours in azimuth (the same level; abscissa cos(phi), in which the beam is
    symmetric) and, separately, through it and the points of the same azimuth on the two
    neighbouring levels (abscissa 1/r, in which Algorithm 1's levels are uniform). The vertex, kept
    within half a step of the best point on each side, is the refined estimate; a dimension
    without both neighbours, or without a maximum there, keeps the grid value. Noise shifts the
    vertex: the refinement helps when the SNR is high enough for the neighbours to be measured
    (tests/test_sweep.py: planted UEs between grid points).

    Returns (r_hat, phi_hat).
    """
    r, phi = _refine(np.ascontiguousarray(scores, dtype=np.float64), int(best), grid.level_index, grid.azimuth_index,
                     grid.level_sizes, grid.ranges, np.ascontiguousarray(grid.points[:, 1]))
    return float(r), float(phi)
