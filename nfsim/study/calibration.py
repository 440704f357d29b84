"""The calibration of the trajectory-aware tracker, recomputed from its seed.

The constants and the rules are documented in :mod:`nfsim.algorithms.tracking.calibration`;
this is the study-layer half that simulates the calibration's own tracks and sweeps (disjoint
from every evaluation) to recompute them: ``python tools/calibrate.py``.
"""

from __future__ import annotations

import math

import numpy as np

from .. import physics as ph
from ..physics import fmath as fm
from ..physics.fmath import geomspace
from ..algorithms.codebook import SweepPlan
from ..algorithms.grid import GridPlan
from ..algorithms.tracking.calibration import (
    CALIBRATION_SEED,
    LEVELS,
    R0S,
    SPEEDS,
    SWEEPS,
    SWITCH_RATE,
    TRACKS,
    local_psds,
    rounded,
    track_psd,
)
from ..algorithms.tracking.predictive import measurement_covariance
from ..sim import LinkConfig
from ..sim.engine import make_trajectory

__all__ = ["calibrate"]


def calibrate(seed: int = CALIBRATION_SEED, *, tracks: int = TRACKS, sweeps: int = SWEEPS) -> dict:
    """Recompute the calibrated constants from ``seed`` (module docstring); returns them with their statistics."""

    psds, local = [], []
    for r0 in R0S:
        for speed in SPEEDS:
            for j in range(tracks):
                rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, int(r0), int(speed), j)))
                track = make_trajectory(LinkConfig(r0=r0, speed=speed), rng)
                psds.append(track_psd(track.times, track.x, track.y))
                local.append(local_psds(track.times, track.x, track.y))
    psds, local = np.asarray(psds), np.concatenate(local)
    low, high = float(np.percentile(psds, 5)), float(np.percentile(local, 99.9))
    levels = tuple(rounded(float(v)) for v in geomspace(low, high, LEVELS))

    dma = ph.DMA()
    plan = SweepPlan(dma)
    grids = GridPlan.dynamic(dma, 0.99)
    burst = ph.BurstChannel(dma)
    nees = []
    for r0 in R0S:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, int(r0))))
        r_c = float(dma.r_from_r0(r0))
        for _ in range(sweeps):
            phi_c = float(rng.uniform(0.6, np.pi - 0.6))
            c = 2.5 * float(ph.coherence_distance(dma, r_c, phi_c, 0.5))
            g = grids(r_c, phi_c, c)
            rho, ang = 0.5 * c * math.sqrt(rng.uniform()), rng.uniform(0.0, 2 * math.pi)
            x = r_c * fm.cos(phi_c) + rho * fm.cos(ang)
            y = r_c * fm.sin(phi_c) + rho * fm.sin(ang)
            ru, pu = fm.hypot(x, y), fm.atan2(y, x)
            rho_s, ang_s = c * math.sqrt(rng.uniform()), rng.uniform(0.0, 2 * math.pi)
            xs, ys = r_c * fm.cos(phi_c) + rho_s * fm.cos(ang_s), r_c * fm.sin(phi_c) + rho_s * fm.sin(ang_s)
            h = burst(ru, pu, (fm.hypot(xs, ys), fm.atan2(ys, xs)), rng=rng)
            rh, ph_, _ = plan(g, h, rng=rng, refine=True)
            err = np.array([rh * fm.cos(ph_) - x, rh * fm.sin(ph_) - y])
            cov = measurement_covariance(g, rh, ph_, 1.0)
            # e^T C^-1 e of the 2x2 covariance in closed form (LAPACK's solve differs from CPU to CPU)
            c00, c01, c10, c11 = (float(v) for v in np.asarray(cov).ravel())
            e0, e1 = float(err[0]), float(err[1])
            nees.append((c11 * e0 * e0 - (c01 + c10) * e0 * e1 + c00 * e1 * e1) / (c00 * c11 - c01 * c10))
    nees = np.asarray(nees)
    scale = rounded(math.sqrt(float(np.mean(nees)) / 2.0))
    return {"seed": seed, "q_levels": levels, "measurement_scale": scale, "switch_rate": SWITCH_RATE,
            "psd_percentiles": {q: float(np.percentile(psds, q)) for q in (5, 25, 50, 75, 95)},
            "local_psd_percentiles": {q: float(np.percentile(local, q)) for q in (5, 50, 95, 99, 99.9)},
            "nees_mean": float(np.mean(nees)), "nees_median": float(np.median(nees))}
