"""The hybrid beam sweep: one position estimate from one pilot burst (Alg. 2, steps 4-11; Sec. 4.2.1).

For each radial level r_s of the grid the analog combiner Qbar_{r_s} is set, M = floor(N_p / S_r)
pilot receptions are averaged, and the digital combiner scans that level's azimuths with the
matched filter |v_phi^H ybar_{b,r_s}|^2. The best azimuth of each level gives [g]_s and row s of K;
the estimate is the row of K with the largest g. See :mod:`nfsim.algorithms.codebook` for the
combiners, their sign conventions and the noise model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import check_int, check_real, check_scalar
from ..physics import DMA, dbm_to_watt
from .codebook import SweepCodebook, refine_offgrid
from .grid import PolarGrid, local_grid, polar_grid

__all__ = ["SweepEstimate", "sweep", "refined_sweep"]


@dataclass(frozen=True, eq=False)
class SweepEstimate:
    """The outcome of one beam sweep (Alg. 2, steps 4-11).

    For a single channel (N,) the fields are scalars / (S_r,) arrays; for a batch of channels
    (B, N) every field gains the leading batch axis.

    Attributes
    ----------
    r, phi : float or ndarray
        The estimate p_hat_t = [K]_{s_max,:} [m, rad].
    level_gains : ndarray, shape (..., S_r)
        g of Alg. 2: the best matched-filter output |v^H ybar|^2 of each level [W] (0 for a level
        that keeps no azimuth).
    level_best : ndarray, shape (..., S_r, 2)
        K of Alg. 2: the best (r_s, phi) of each level (phi NaN for a level without azimuths).
    point_index : int or ndarray
        Index of the estimate in ``grid.points``.
    level : int or ndarray
        s_max, the level of the estimate.
    scores : ndarray, shape (..., K)
        The matched-filter output of every kept point.
    pilots_per_level : int
        M = floor(N_p / S_r).
    pilots_used : int
        M * S_r (<= N_p).
    grid : PolarGrid
    coarse : SweepEstimate or None
        The first stage of :func:`refined_sweep`.
    """

    r: object
    phi: object
    level_gains: np.ndarray
    level_best: np.ndarray
    point_index: object
    level: object
    scores: np.ndarray
    pilots_per_level: int
    pilots_used: int
    grid: PolarGrid
    coarse: "SweepEstimate | None" = None

    @property
    def position(self) -> np.ndarray:
        """[r, phi] of the estimate, shape (..., 2)."""
        return np.stack([np.asarray(self.r), np.asarray(self.phi)], axis=-1)


def _estimate(codebook: SweepCodebook, ybar, m: int, coarse=None) -> SweepEstimate:
    grid = codebook.grid
    scores = codebook.scan(ybar)
    gains, index = codebook.best_per_level(scores)
    s_max = np.argmax(gains, axis=-1)
    point = np.take_along_axis(index, s_max[..., None], axis=-1)[..., 0]
    safe = np.where(index >= 0, index, 0)
    best = grid.points[safe]  # (..., S_r, 2)
    best = np.where((index >= 0)[..., None], best, np.stack([np.broadcast_to(grid.ranges, index.shape),
                                                            np.full(index.shape, np.nan)], axis=-1))
    r, phi = grid.points[point, 0], grid.points[point, 1]
    if np.ndim(point) == 0:
        r, phi, point, s_max = float(r), float(phi), int(point), int(s_max)
    return SweepEstimate(r, phi, gains, best, point, s_max, scores, m, m * grid.S_r, grid, coarse)


def sweep(
    dma: DMA,
    grid: PolarGrid | SweepCodebook,
    channel,
    *,
    pilots: int = 200,
    tx_power_dbm: float = 5.0,
    noise_dbm: float = -94.0,
    rng: np.random.Generator,
    combiner: str = "centred",
    noise: str = "direct",
    refine: bool = False,
) -> SweepEstimate:
    """Estimate the UE position by hybrid beam sweeping over a grid (Alg. 2, steps 4-11).

    Parameters
    ----------
    dma : DMA
    grid : PolarGrid or SweepCodebook
        The search grid (Alg. 1). A :class:`SweepCodebook` built once for the grid skips the
        combiner set-up (then ``combiner`` is the codebook's).
    channel : array_like, shape (N,) or (B, N)
        The uplink channel h (e.g. :func:`nfsim.channel`); a batch gives one estimate per row,
        each with its own noise.
    pilots : int
        N_p, the pilot symbols of the burst; M = floor(N_p / S_r) per level, N_p >= S_r.
    tx_power_dbm, noise_dbm : float
        P_u (x_u = sqrt(P_u) in watts) and sigma^2 of n_b ~ CN(0, sigma^2 I_N). ``noise_dbm=None``
        gives the noiseless sweep (no random draw).
    rng : numpy.random.Generator
        Draws the receive noise.
    combiner : {"centred", "exact", "fresnel"}
        Analog phase law (:mod:`nfsim.algorithms.codebook`): "centred" (default, by measurement:
        exact focusing on the grid centre's azimuth), "exact" (NOTES.md's exact vertical path) or
        the published Fresnel eq. (Q_r). Ignored when ``grid`` is a codebook.
    noise : {"direct", "elements"}
        Draw the averaged combined noise directly (exact in distribution, default) or from
        explicit element noise (reference; M x N draws per level).
    refine : bool
        Move the estimate off the grid by a quadratic fit of the matched-filter output around the
        best point (:func:`nfsim.algorithms.codebook.refine_offgrid`); one channel (N,) only.
        ``r``/``phi`` are then the refined values, ``point_index`` the grid point they refine.

    Returns
    -------
    SweepEstimate
    """
    codebook = grid if isinstance(grid, SweepCodebook) else SweepCodebook(dma, grid, combiner=combiner)
    m = codebook.pilots_per_level(pilots)
    if noise_dbm is None:
        x_u = np.sqrt(float(dbm_to_watt(check_scalar("tx_power_dbm", tx_power_dbm))))
        ybar = codebook.noiseless(channel) * x_u
    else:
        ybar = codebook.received(channel, pilots_per_level=m, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm,
                                 rng=rng, noise=noise)
    est = _estimate(codebook, ybar, m)
    if refine:
        if np.ndim(est.point_index) != 0:
            from .._validate import NfsimValueError

            raise NfsimValueError("'refine' must be False for a batch of channels (got True)")
        r, phi = refine_offgrid(est.grid, est.scores, est.point_index)
        est = SweepEstimate(r, phi, est.level_gains, est.level_best, est.point_index, est.level, est.scores,
                            est.pilots_per_level, est.pilots_used, est.grid, est.coarse)
    return est


def refined_sweep(
    dma: DMA,
    r_hat,
    phi_hat,
    radius,
    channel,
    *,
    coarse_delta: float,
    delta: float = 0.99,
    pilots: int = 200,
    coarse_pilots: int | None = None,
    tx_power_dbm: float = 5.0,
    noise_dbm: float = -94.0,
    rng: np.random.Generator,
    angular: str = "closed",
    combiner: str = "centred",
    rule: str = "covering",
) -> SweepEstimate:
    """Coarse-to-fine sweep of Sec. 4.2.1: Alg. 1 at a coarse resolution, then a fine local grid.

    Stage 1 runs :func:`polar_grid` on C([r_hat, phi_hat], c_hat) with ``coarse_delta`` (delta_bar)
    and sweeps it with ``coarse_pilots`` pilots (default: half of ``pilots``); stage 2 resamples the
    decision region of the coarse estimate [r_bar, phi_bar] with ``delta`` (delta') via
    :func:`local_grid` (steps 14-15 skipped) and sweeps it with the remaining pilots. Returns the
    fine estimate; the coarse one is in ``.coarse``; ``pilots_used`` counts both stages.
    """
    pilots = check_int("pilots", pilots, ge=2)
    coarse_delta = check_scalar("coarse_delta", coarse_delta, gt=0.0, lt=1.0)
    n1 = pilots // 2 if coarse_pilots is None else check_int("coarse_pilots", coarse_pilots, ge=1, le=pilots - 1)
    coarse_grid = polar_grid(dma, r_hat, phi_hat, radius, coarse_delta, angular=angular, rule=rule)
    first = sweep(dma, coarse_grid, channel, pilots=n1, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm, rng=rng,
                  combiner=combiner)
    if np.ndim(first.r) != 0:
        raise NotImplementedError("refined_sweep takes one channel (N,) at a time: each needs its own local grid")
    fine_grid = local_grid(dma, first.r, first.phi, coarse_delta, delta, angular=angular,
                           max_range=max(float(r_hat) + float(radius), first.r * (1 + 1e-9)),
                           min_range=coarse_grid.options["min_range"])
    second = sweep(dma, fine_grid, channel, pilots=pilots - n1, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm,
                   rng=rng, combiner=combiner)
    return SweepEstimate(second.r, second.phi, second.level_gains, second.level_best, second.point_index,
                         second.level, second.scores, second.pilots_per_level,
                         first.pilots_used + second.pilots_used, fine_grid, first)
