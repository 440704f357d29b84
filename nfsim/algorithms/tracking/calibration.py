"""The calibration of the trajectory-aware tracker: process noise and measurement scale, from its own seed.

Disjoint from every evaluation: the calibration draws its tracks and sweeps from
``SeedSequence(CALIBRATION_SEED, spawn_key=(...))``; a study's runs draw from
``SeedSequence(study_seed, spawn_key=(point hash, trajectory))`` with the study seeds of
``scenarios/`` (2025x), and a run's seed from its own integer, so no calibration track is ever
evaluated. :func:`nfsim.study.calibration.calibrate` (``python tools/calibrate.py``) recomputes
the constants below from the seed (tests/test_predictive.py checks that they are reproduced);
it lives in the study layer because it simulates tracks and sweeps.

What is calibrated, and how:

- ``Q_LEVELS``: the white-acceleration PSDs [m^2/s^3] of the IMM's constant-velocity models. A
  Bezier track (:func:`nfsim.bezier_trajectory`) moves at constant velocity along each of its
  99 legs and turns at the vertices; its equivalent PSD per axis over a stretch of duration T is
  sum |dv|^2 / (2 T) over the velocity steps dv in it. Over the chapter's ranges (r0 = 5..45 m)
  and speeds (5, 10, 20 m/s) it spans four decades: it grows as speed^3 / box size (the box is 3x
  smaller at 5 m), and within a track it peaks where the curve turns hardest (its ends, near
  cusps). The ``LEVELS`` levels are spaced geometrically from the 5th percentile of the whole-track
  PSDs (the quietest tracks) to the 99.9th percentile of the local PSDs over ``WINDOW`` legs (the
  sharpest turns of the fastest tracks): one configuration for every range and speed, the IMM
  picking the level that fits.
- ``MEASUREMENT_SCALE``: the factor on the standard deviations of the decision-region covariance
  (:func:`nfsim.algorithms.tracking.predictive.measurement_covariance`) that makes the refined
  sweep's errors consistent: sweeps of UEs planted in the tracker's search circles at the
  chapter's link budget (one scatterer, receive noise), r0 = 5..45 m; scale^2 is the mean
  normalised squared error over 2 (its expectation for a 2-D Gaussian error).
- ``SWITCH_RATE``: how often the IMM expects the manoeuvre level to change [1/s]. It is not
  fitted by :func:`calibrate`: with the tracker's ``k_sigma`` it was chosen on tuning tracks that
  are disjoint from every evaluation too (``SeedSequence(4242, spawn_key=(r0, j))``, 40 Bezier
  tracks per r0, 10 and 20 m/s), from the grid switch_rate in {0.25, 0.5, 1, 2} x k_sigma in
  {2.5, 3, 3.25, 3.5} (docs/trajectory_aware.md has the table): the pair whose 5th-percentile
  gain stayed >= 0.9 at every range at 10 m/s with the fewest sweeps at 45 m. The rate sets how
  much probability a quiet mode leaks towards the agitated ones between sweeps, i.e. how fast the
  predicted uncertainty of a quiet UE grows; the sweeps' likelihoods move the probabilities much
  faster than the chain does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CALIBRATION_SEED", "Q_LEVELS", "MEASUREMENT_SCALE", "SWITCH_RATE", "local_psds", "rounded", "track_psd"]

CALIBRATION_SEED = 777_001
R0S = (5.0, 10.0, 15.0, 25.0, 35.0, 45.0)
SPEEDS = (5.0, 10.0, 20.0)
TRACKS = 60
SWEEPS = 80
LEVELS = 4
WINDOW = 5

# computed by nfsim.study.calibration.calibrate() (tools/calibrate.py); tests/test_predictive.py reproduces them
Q_LEVELS = (1.3, 19.0, 270.0, 4000.0)
MEASUREMENT_SCALE = 0.21
SWITCH_RATE = 0.5


def track_psd(times: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    """The equivalent white-acceleration PSD per axis [m^2/s^3] of a polyline track: sum |dv|^2 / (2 T)."""
    vx, vy = np.diff(x) / np.diff(times), np.diff(y) / np.diff(times)
    return float((np.sum(np.diff(vx) ** 2) + np.sum(np.diff(vy) ** 2)) / (2.0 * (times[-1] - times[0])))


def local_psds(times: np.ndarray, x: np.ndarray, y: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """The equivalent PSD [m^2/s^3] of every stretch of ``window`` consecutive velocity steps of a polyline
    sampled uniformly in time (:func:`track_psd` over each stretch, its duration ``window`` legs)."""
    dt = np.diff(times)
    vx, vy = np.diff(x) / dt, np.diff(y) / dt
    dv2 = np.diff(vx) ** 2 + np.diff(vy) ** 2
    if dv2.size < window:
        return np.array([track_psd(times, x, y)])
    return np.convolve(dv2, np.ones(window), "valid") / (2.0 * window * float(np.mean(dt)))


def rounded(v: float) -> float:
    """Two significant digits: the calibration fixes orders of magnitude, not decimals (the float of the
    decimal string, e.g. 0.21: no libm logarithm or power, so the same value on every machine)."""
    if v <= 0:
        return 0.0
    return float(f"{float(v):.2g}")
