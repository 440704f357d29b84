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

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_int, check_real, check_rng
from ..physics import DMA, dbm_to_watt, element_distances
from ..physics.kernel import phasors
from .grid import PolarGrid

__all__ = ["analog_combiner", "digital_combiner", "SweepCodebook", "COMBINERS"]

COMBINERS = ("centred", "exact", "fresnel")


def _check_combiner(combiner: str) -> str:
    if combiner not in COMBINERS:
        raise NfsimValueError(f"'combiner' must be 'centred', 'exact' or 'fresnel' (got {combiner!r})")
    return combiner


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
    r = check_real("r", r, gt=0.0)
    _check_combiner(combiner)
    phi_c = _phi_centre(combiner, phi_centre)
    if phi_c is not None:
        r, phi_c = np.broadcast_arrays(r, phi_c)
    rho = np.arange(dma.n_elements) * dma.element_spacing
    taper = 0.5 * np.exp(-dma.attenuation * rho)
    # P_m q = e^{-(alpha + j beta) rho} (j + e^{-j(kF - beta rho)}) / 2
    #       = e^{-alpha rho} (j e^{-j beta rho} + e^{-jkF}) / 2: one phasor per entry, ~3e4 rad
    # phases reduced in cycles by the fast kernel.
    offset = taper * 1j * np.exp(-1j * dma.microstrip_wavenumber * rho)
    out = phasors(_analog_phase(dma, r, combiner, phi_c) / (2 * np.pi))
    out *= taper
    out += offset
    return out.reshape(out.shape[:-2] + (dma.n_total,))


def _strip_centre_distances(dma: DMA, r, phi) -> np.ndarray:
    """Exact distance from (r, phi) to the centre of every strip, [x_i, 0, z0 + (N_e - 1) d_e / 2], (..., N_m)."""
    r = np.asarray(r, dtype=float)[..., None]
    c = np.cos(np.asarray(phi, dtype=float))[..., None]
    x = dma.strip_offsets
    return np.sqrt(r * r - 2 * r * c * x + x * x + dma.centre_offset**2)


def digital_combiner(dma: DMA, r, phi, *, combiner: str = "centred", phi_centre=None) -> np.ndarray:
    """The digital combiner v_phi over the N_m RF chains, for the analog combiner focused on range r.

    "exact" and "fresnel": eq. (v_phi), [v_phi]_i = exp(jk(i_x d_m cos phi + i_x^2 d_m^2 cos^2(phi) / (2r))).
    "centred": [v_phi]_i = exp(jk(D_i(r, phi_centre) - D_i(r, phi))), D_i the exact distance to the
    centre of strip i: the analog part already focuses on (r, phi_centre), the digital part turns
    each strip's phase from phi_centre to phi. (r, phi[, phi_centre]) broadcast; shape (..., N_m).
    """
    _check_combiner(combiner)
    r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
    if combiner == "centred":
        phi_c = np.broadcast_to(_phi_centre(combiner, phi_centre), r.shape)
        delta_path = _strip_centre_distances(dma, r, phi_c) - _strip_centre_distances(dma, r, phi)
        return np.exp(1j * dma.wavenumber * delta_path)
    x = dma.strip_offsets
    c = np.cos(phi)[..., None]
    return np.exp(1j * dma.wavenumber * (x * c + x * x * c * c / (2 * r[..., None])))


class SweepCodebook:
    """The combiners of one grid, precomputed once and applied to many pilot bursts (Alg. 2, steps 6-11).

    Parameters
    ----------
    dma : DMA
    grid : PolarGrid
        From :func:`nfsim.polar_grid` (or :func:`nfsim.uniform_grid`, :func:`nfsim.local_grid`).
    combiner : {"exact", "fresnel"}
        The analog phase law (module docstring); "exact" is the default by measurement.

    Notes
    -----
    Per level s it stores conj(Qbar_{r_s}) as (N_m, N_e), the noise scale diag(Qbar^H Qbar) (N_m,)
    and, per kept point, conj(v_phi) at (r_s, phi) (N_m,). A burst then costs one N-element product
    per level and one N_m-element product per kept point.
    """

    def __init__(self, dma: DMA, grid: PolarGrid, *, combiner: str = "centred"):
        if not isinstance(dma, DMA):
            raise NfsimTypeError(f"'dma' must be an nfsim.DMA (got {type(dma).__name__})")
        if not isinstance(grid, PolarGrid):
            raise NfsimTypeError(f"'grid' must be an nfsim.PolarGrid (got {type(grid).__name__})")
        self.dma, self.grid, self.combiner = dma, grid, _check_combiner(combiner)
        phi_c = grid.centre[1]
        qbar = analog_combiner(dma, grid.ranges, combiner=combiner, phi_centre=phi_c)
        qbar = qbar.reshape(grid.S_r, dma.n_microstrips, dma.n_elements)
        self._qbar_conj = np.conj(qbar)
        # diag(Qbar_r^H Qbar_r): the combined noise power per RF chain (sigma^2 = 1)
        self._noise_power = np.sum(np.abs(qbar) ** 2, axis=-1)
        pts = grid.points
        v = digital_combiner(dma, pts[:, 0], pts[:, 1], combiner=combiner, phi_centre=phi_c)
        self._v_conj = np.conj(v)
        self._level_of_point = grid.level_index
        sizes = grid.level_sizes
        self._starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        self._sizes = sizes
        self._gather = None

    @property
    def S_r(self) -> int:
        return self.grid.S_r

    @property
    def noise_power(self) -> np.ndarray:
        """diag(Qbar_r^H Qbar_r) per level, shape (S_r, N_m): the noise covariance for sigma^2 = 1."""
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
        h = self._channel(channel)
        return np.einsum("sin,...in->...si", self._qbar_conj, h.reshape(h.shape[:-1] + self._qbar_conj.shape[1:]))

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
        x_u = np.sqrt(float(dbm_to_watt(check_real("tx_power_dbm", tx_power_dbm))))
        sigma2 = float(dbm_to_watt(check_real("noise_dbm", noise_dbm)))
        y = self.noiseless(channel) * x_u
        if noise == "direct":
            scale = np.sqrt(sigma2 * self._noise_power / (2.0 * m))
            w = rng.standard_normal(y.shape + (2,))
            return y + scale * (w[..., 0] + 1j * w[..., 1])
        if noise == "elements":
            nm, ne = self._qbar_conj.shape[1:]
            shape = y.shape[:-2] + (self.S_r, m, nm, ne, 2)
            w = rng.standard_normal(shape) * np.sqrt(sigma2 / 2.0)
            n_b = w[..., 0] + 1j * w[..., 1]
            combined = np.einsum("sin,...smin->...smi", self._qbar_conj, n_b)
            return y + combined.mean(axis=-2)
        raise NfsimValueError(f"'noise' must be 'direct' or 'elements' (got {noise!r})")

    def scan(self, ybar) -> np.ndarray:
        """|v_phi^H ybar_{b,r_s}|^2 for every kept point (Alg. 2 step 10), shape (..., K)."""
        ybar = np.asarray(ybar)
        per_point = ybar[..., self._level_of_point, :]  # (..., K, N_m)
        return np.abs(np.sum(self._v_conj * per_point, axis=-1)) ** 2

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
        h = np.asarray(channel)
        if not np.issubdtype(h.dtype, np.number) or h.dtype == bool:
            raise NfsimTypeError(f"'channel' must be a complex array (got dtype {h.dtype})")
        if h.ndim < 1 or h.shape[-1] != self.dma.n_total:
            raise NfsimValueError(
                f"'channel' must have N = {self.dma.n_total} elements on its last axis (got shape {h.shape})"
            )
        if not np.all(np.isfinite(h)):
            raise NfsimValueError("'channel' must be finite (got NaN or inf entries)")
        return h.astype(complex, copy=False)
