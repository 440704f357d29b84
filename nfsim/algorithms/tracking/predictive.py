"""The scheme ``predictive``: trajectory-aware tracking with a motion model (the chapter's Sec. 6 direction).

It keeps the chapter's machinery (Algorithm 1's grid, the hybrid sweep, the coherence analysis)
and changes what happens between and around the sweeps:

1. **A motion model and a filter** (:mod:`.motion`): an IMM of constant-velocity models at four
   levels of white-acceleration power spectral density, 1.3 to 4000 m^2/s^3, switching between
   neighbouring levels (default; ``motion_model="cv"`` one CV model, ``"singer"`` a Singer model
   on [x, y, vx, vy, ax, ay]) on [x, y, vx, vy]. The levels come from a documented calibration on
   tracks disjoint from every evaluation seed (:mod:`.calibration`). The
   measurement is the sweep's estimate, refined off the grid; its covariance comes from the
   sweep itself: the decision region of the estimated grid point, its range and azimuth
   half-widths taken as uniform errors (variance h^2 / 3), rotated into x, y, scaled by the
   calibrated ``measurement_scale``.
2. **A beam that follows the prediction**: between sweeps the DL beam is steered along the
   filter's predicted track, refocused every ``refocus_every`` TTIs
   (:class:`~.protocol.LinearFocus`; each refocus is one analog reconfiguration, counted in the
   overhead).
3. **Sweeps scheduled by predicted uncertainty**: the next sweep is due at the first TTI where the
   predicted position covariance, whitened by the kappa-coherence region at the predicted
   position (radial semi-axis Delta^-_kappa(r), tangential 2 r sin(Delta_kappa(phi) / 2)), has a
   largest standard deviation of 1 / ``k_sigma``: its k-sigma ellipse reaches the region's edge.
   The search circle is centred on the predicted position, ``search_sigma`` times the predicted
   position's largest standard deviation wide plus one and a half decision regions. An estimate whose
   decision region reaches the circle's edge is a **miss**: the filter is not updated, the circle
   grows by ``outage_growth`` and the sweep is repeated at once (counted in the slot table's
   ``misses`` column).
4. **Off-grid refinement** of every estimate (``refine``; :func:`~nfsim.algorithms.codebook.refine_offgrid`).

Outage requests (a gain below ``outage_gain``, a blocked LoS) search the predicted position too,
grown like a miss. The parameters are one configuration for every range and speed: the IMM's
mode probabilities follow how hard the UE manoeuvres. docs/trajectory_aware.md has the design,
the calibration and tuning, the measured study and what limits it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..._fastinit import fast_init
from ..._validate import NfsimValueError, check_choice, check_int, check_scalar
from ...physics import CoherencePlan, check_dma, cos_step, focus_limit_range
from ...physics.closed_forms import coherence_closed, depth_closed_form, depth_pair, width_closed, width_closed_form
from ...physics.fmath import (atan2 as _atan2, cos as _cos, geomspace, hypot as _hypot, pow as _pow, sin as _sin, vatan2,
                              vcos, vhypot, vsin)
from . import calibration
from .motion import (MODE_CHAINS, MOTION_MODELS, FilterState, carried_into, carry, combine_modes, cv_predict, imm_update,
                     make_imm, spectral_of, transition_matrix)
from .protocol import NEVER, Decision, LinearFocus, SearchPlan, TrackFix
from .registry import register_scheme

__all__ = ["PredictiveParams", "PredictivePolicy", "PredictiveState", "measurement_covariance", "whitened_sigma"]


@dataclass(frozen=True)
class PredictiveParams:
    """The trajectory-aware tracker's parameters (module docstring); defaults: one configuration for every study.

    motion_model : {"imm", "cv", "singer"}
    q_levels : tuple of float
        White-acceleration PSDs [m^2/s^3] of the IMM's constant-velocity models (the first one for
        "cv"; for "singer" the first is its RMS acceleration [m/s^2]). Default: the calibration's.
    switch_rate : float
        Rate [1/s] at which the IMM leaves its current mode.
    mode_chain : {"adjacent", "uniform"}
        Which modes a switch reaches: the neighbouring levels (default) or any other
        (:func:`~.motion.mode_generator`).
    singer_tau : float
        The Singer model's manoeuvre time constant [s].
    measurement_scale : float
        The factor on the decision region's standard deviations (calibrated: the refined estimate
        errs much less than a uniform error over its grid cell).
    k_sigma : float
        > 0: a sweep is due when the k-sigma ellipse of the predicted position reaches the
        kappa-coherence region.
    search_sigma : float
        > 0: the search circle's radius in predicted standard deviations.
    refocus_every : int
        TTIs between two refocuses of the DL beam along the predicted track; 0 (default): as many as
        it takes the predicted track to move ``refocus_fraction`` of the kappa-coherence distance
        (at least 1): every TTI or two at 5 m, every few dozen at 45 m.
    refocus_fraction : float
        > 0: the drift between two refocuses, as a fraction of c_kappa (``refocus_every = 0``); a
        hold is centred on its middle TTI, so the beam errs by at most half of it.
    outage_growth, max_radius_fraction : float
        The search circle grows by ``outage_growth`` (>= 1) per consecutive miss or outage request,
        capped at ``max_radius_fraction`` (in (0, 1)) of its range; the link's values (LinkConfig).
    initial_velocity_std : float
        >= 0: the standard deviation [m/s] of the velocity from the two exactly known positions.
    max_interval : float
        > 0: the longest interval between sweeps [s] (a sweep is due at the latest then).
    refine_estimates : bool
        Refine every estimate off the grid (this scheme's plans ask for it whatever ``LinkConfig.refine``).
    """

    motion_model: str = "imm"
    q_levels: tuple = calibration.Q_LEVELS
    switch_rate: float = calibration.SWITCH_RATE
    mode_chain: str = "adjacent"
    initial_mode: str = "uniform"
    singer_tau: float = 1.0
    measurement_scale: float = calibration.MEASUREMENT_SCALE
    k_sigma: float = 3.0
    search_sigma: float = 3.0
    refocus_every: int = 0
    refocus_fraction: float = 0.1
    outage_growth: float = 2.0
    max_radius_fraction: float = 0.5
    initial_velocity_std: float = 2.0
    max_interval: float = 2.0
    refine_estimates: bool = True

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        check_choice("motion_model", self.motion_model, MOTION_MODELS)
        check_choice("mode_chain", self.mode_chain, MODE_CHAINS)
        check_choice("initial_mode", self.initial_mode, ("top", "uniform"))
        levels = self.q_levels if isinstance(self.q_levels, (tuple, list)) else (self.q_levels,)
        if not levels:
            raise NfsimValueError("'q_levels' must hold at least one level (got an empty list)")
        set_(self, "q_levels", tuple(check_scalar("q_levels", v, gt=0.0) for v in levels))
        for name, bounds in (("switch_rate", dict(ge=0.0)), ("singer_tau", dict(gt=0.0)),
                             ("measurement_scale", dict(gt=0.0)), ("k_sigma", dict(gt=0.0)),
                             ("search_sigma", dict(gt=0.0)), ("outage_growth", dict(ge=1.0)),
                             ("refocus_fraction", dict(gt=0.0)),
                             ("max_radius_fraction", dict(gt=0.0, lt=1.0)), ("initial_velocity_std", dict(ge=0.0)),
                             ("max_interval", dict(gt=0.0))):
            set_(self, name, check_scalar(name, getattr(self, name), **bounds))
        set_(self, "refocus_every", check_int("refocus_every", self.refocus_every, ge=0))
        if not isinstance(self.refine_estimates, (bool, np.bool_)):
            raise NfsimValueError(f"'refine_estimates' must be True or False (got {self.refine_estimates!r})")


@fast_init
@dataclass(frozen=True, eq=False)
class PredictiveState:
    """The tracker's state: the filter, the TTI of its last measurement, consecutive misses/outages, counts."""

    filter: FilterState
    streak: int = 0
    misses: int = 0
    sweeps: int = 0


@numba.njit(cache=True, nogil=True)
def _cell_index(range_regions, azimuth_regions, r, phi):  # pragma: no cover - compiled
    """(level, azimuth) of the decision region that holds (r, phi): the first whose upper edge reaches it."""
    s = np.searchsorted(range_regions[:, 1], r)
    j = np.searchsorted(azimuth_regions[:, 1], phi)
    return min(s, range_regions.shape[0] - 1), min(j, azimuth_regions.shape[0] - 1)


def _cell(grid, r: float, phi: float) -> tuple[float, float, float, float, int, int]:
    """The decision region [r_lo, r_hi] x [phi_lo, phi_hi] of the grid point whose region holds (r, phi), and its indices."""
    rr, ar = grid.range_regions, grid.azimuth_regions
    s, j = _cell_index(rr, ar, r, phi)
    return float(rr[s, 0]), float(rr[s, 1]), float(ar[j, 0]), float(ar[j, 1]), int(s), int(j)


def measurement_covariance(grid, r: float, phi: float, scale: float) -> np.ndarray:
    """The estimate's covariance in x, y from its decision region: uniform range and azimuth errors, rotated.

    Half-widths h_r, h_phi of the region (a region open towards infinity uses its lower half-width)
    give variances h_r^2 / 3 radially and (r h_phi)^2 / 3 tangentially, times ``scale``^2.
    """
    r_lo, r_hi, p_lo, p_hi, _, _ = _cell(grid, r, phi)
    h_r = 0.5 * (r_hi - r_lo) if math.isfinite(r_hi) else r - r_lo
    h_t = 0.5 * r * (p_hi - p_lo)
    var_r, var_t = scale * scale * h_r * h_r / 3.0, scale * scale * h_t * h_t / 3.0
    c, s = _cos(phi), _sin(phi)  # radial (c, s) and tangential (-s, c) unit vectors
    xy = (var_r - var_t) * c * s
    return np.array([[var_r * c * c + var_t * s * s, xy], [xy, var_r * s * s + var_t * c * c]])


def whitened_sigma(x, y, covs, r_lim: float, step: float) -> np.ndarray:
    """The largest standard deviation of the position covariances (n, 2, 2) at (x, y), whitened by the
    kappa-coherence region there: radial semi-axis Delta^-_kappa(r), tangential 2 r sin(Delta_kappa(phi) / 2)."""
    r = vhypot(x, y)
    phi = vatan2(y, x)
    a_r, _ = depth_closed_form(r, r_lim)
    a_t = 2.0 * r * vsin(0.5 * np.minimum(width_closed_form(np.clip(phi, 0.0, np.pi), step), np.pi))
    c, s = vcos(phi), vsin(phi)
    # components in the radial / tangential frame: P' = R^T P R
    pxx, pxy, pyy = covs[:, 0, 0], covs[:, 0, 1], covs[:, 1, 1]
    prr = c * c * pxx + 2 * c * s * pxy + s * s * pyy
    ptt = s * s * pxx - 2 * c * s * pxy + c * c * pyy
    prt = -c * s * pxx + (c * c - s * s) * pxy + c * s * pyy
    wrr, wtt, wrt = prr / (a_r * a_r), ptt / (a_t * a_t), prt / (a_r * a_t)
    half = 0.5 * (wrr + wtt)
    lam = half + np.sqrt(np.maximum(half * half - (wrr * wtt - wrt * wrt), 0.0))
    return np.sqrt(np.maximum(lam, 0.0))


@numba.njit(cache=True, nogil=True)
def _sigma_at(means, covs, spectral, q, tn, evals, evecs, r_lim, step, mu, w, pos):  # pragma: no cover - compiled
    """:func:`whitened_sigma` of an IMM of constant-velocity modes predicted tn seconds ahead, for
    ``spectral`` = V^T probs of its mode probabilities (``mu``, ``w``, ``pos``: scratch of k, k, (k, 2))."""
    k = means.shape[0]
    if k == 1:
        mu[0] = 1.0
    else:
        carried_into(evals, evecs, spectral, tn, w, mu)
    mx = my = 0.0
    for j in range(k):
        pos[j, 0] = means[j, 0] + tn * means[j, 2]
        pos[j, 1] = means[j, 1] + tn * means[j, 3]
        mx += mu[j] * pos[j, 0]
        my += mu[j] * pos[j, 1]
    pxx = pxy = pyy = 0.0
    t2, t3 = tn * tn, tn * tn * tn / 3.0
    for j in range(k):
        c = covs[j]
        cxx = c[0, 0] + tn * (c[0, 2] + c[2, 0]) + t2 * c[2, 2] + q[j] * t3
        cyy = c[1, 1] + tn * (c[1, 3] + c[3, 1]) + t2 * c[3, 3] + q[j] * t3
        cxy = c[0, 1] + tn * (c[0, 3] + c[2, 1]) + t2 * c[2, 3]
        dx, dy = pos[j, 0] - mx, pos[j, 1] - my
        pxx += mu[j] * (cxx + dx * dx)
        pyy += mu[j] * (cyy + dy * dy)
        pxy += mu[j] * (cxy + dx * dy)
    r = _hypot(mx, my)
    phi = _atan2(my, mx)
    phi = min(max(phi, 0.0), math.pi)
    a_r = depth_pair(r, r_lim)[0]
    a_t = 2.0 * r * _sin(0.5 * min(width_closed(phi, step), math.pi))
    cs, sn = _cos(phi), _sin(phi)
    prr = cs * cs * pxx + 2 * cs * sn * pxy + sn * sn * pyy
    ptt = sn * sn * pxx - 2 * cs * sn * pxy + cs * cs * pyy
    prt = -cs * sn * pxx + (cs * cs - sn * sn) * pxy + cs * sn * pyy
    wrr, wtt, wrt = prr / (a_r * a_r), ptt / (a_t * a_t), prt / (a_r * a_t)
    half = 0.5 * (wrr + wtt)
    lam = half + math.sqrt(max(half * half - (wrr * wtt - wrt * wrt), 0.0))
    return math.sqrt(max(lam, 0.0))


@numba.njit(cache=True, nogil=True)
def _first_due_cv(means, covs, probs, q, tti, evals, evecs, r_lim, step, k_sigma, ladder):  # pragma: no cover
    """The first n (TTIs) at which k_sigma times the whitened sigma reaches 1: on the ladder, then TTI by TTI
    between the two rungs that bracket it; the ladder's last rung if none. Returns n - 1 (the last TTI below).

    ~100 evaluations a decision at 25 m: the t-independent V^T probs and the scratch arrays are made once."""
    k = means.shape[0]
    spectral = spectral_of(evecs, probs)
    mu, w, pos = np.empty(k), np.empty(k), np.empty((k, 2))
    prev = 0
    for i in range(ladder.shape[0]):
        if k_sigma * _sigma_at(means, covs, spectral, q, ladder[i] * tti, evals, evecs, r_lim, step, mu, w, pos) >= 1.0:
            for n in range(prev + 1, ladder[i] + 1):
                if k_sigma * _sigma_at(means, covs, spectral, q, n * tti, evals, evecs, r_lim, step, mu, w, pos) >= 1.0:
                    return max(1, n - 1)
            return max(1, ladder[i] - 1)
        prev = ladder[i]
    return ladder[ladder.shape[0] - 1]


# Predicted positions closer than this to the array centre [m] are not searched: Algorithm 1's grid there
# would need ~1e5 radial levels (a depth of focus of microns). A UE is never that close (a Bezier box keeps
# min_range = 2 m from the array axis); only a prediction left without sweeps for long gets there.
_R_FLOOR = 1.0


@numba.njit(cache=True, nogil=True)
def _pymax(a, b):  # pragma: no cover - compiled
    """Python's ``max(a, b)`` of two floats: ``b`` only where ``b > a`` (a NaN ``a`` is kept)."""
    return b if b > a else a


@numba.njit(cache=True, nogil=True)
def _sigma_pair(cov):  # pragma: no cover - compiled
    """:meth:`PredictivePolicy._sigma_max` of the top-left 2x2 block of ``cov``, in its order of operations."""
    a, b, d = cov[0, 0], cov[0, 1], cov[1, 1]
    half = 0.5 * (a + d)
    return math.sqrt(_pymax(half + math.sqrt(_pymax(half * half - (a * d - b * b), 0.0)), 0.0))


@numba.njit(cache=True, nogil=True)
def _carried_cv(means, covs, probs, q, evals, evecs, dt):  # pragma: no cover - compiled
    """:meth:`IMM.predict` of constant-velocity modes dt > 0 seconds ahead: its compiled steps in its order
    (the chain's matrix exp(G dt) is the one :meth:`IMM.transition` caches)."""
    pm, pc = cv_predict(means, covs, q, dt)
    if probs.shape[0] == 1:
        pp = carry(np.ones((1, 1)), probs)
    else:
        pp = carry(transition_matrix(evals, evecs, dt), probs)
    return pm, pc, pp


@numba.njit(cache=True, nogil=True)
def _plan_cv(means, covs, probs, q, evals, evecs, dt, r_lim, step, search_sigma, growth, streak, max_fraction,
             r_floor):  # pragma: no cover - compiled
    """:meth:`PredictivePolicy.plan` of constant-velocity modes in one call (a plan made ~10 calls from Python):
    the state predicted dt > 0 seconds ahead, its combined mean and covariance, and the search circle's centre
    (r, phi) and radius, each value as the Python steps compute it. ``ok`` is False where the centre is not a
    valid (r, phi) (the Python path then refuses it by name)."""
    pm, pc, pp = _carried_cv(means, covs, probs, q, evals, evecs, dt)
    mean, cov = combine_modes(pm, pc, pp)
    x, y = mean[0], _pymax(mean[1], 1e-6)
    if _hypot(x, y) < r_floor:
        last, _ = combine_modes(means, covs, probs)
        x, y = last[0], _pymax(last[1], 1e-6)
    r, phi = _hypot(x, y), _atan2(y, x)
    ok = 0.0 < r < math.inf and 0.0 <= phi <= math.pi
    radius = math.nan
    if ok:
        cell = coherence_closed(r, phi, r_lim, step)
        radius = (search_sigma * _sigma_pair(cov) + 1.5 * cell) * _pow(growth, float(streak))
        limit = max_fraction * r
        if limit < radius:  # Python's min(radius, limit)
            radius = limit
    return pm, pc, pp, mean, cov, r, phi, radius, ok


@numba.njit(cache=True, nogil=True)
def _update_cv(means, covs, probs, q, pi1, evals, evecs, tti, r, phi, range_regions, azimuth_regions, sizes,
               azimuth_index, rc, pc, radius, scale, k_sigma, ladder, r_lim, step, n_beam, refocus_every,
               refocus_fraction, r_floor):  # pragma: no cover - compiled
    """:meth:`PredictivePolicy.update` of constant-velocity modes after a sweep with a grid, in one call (an
    update made ~20 calls from Python), each value as the Python steps compute it: the decision region's edge
    test (``edge``: a miss, nothing else computed), the measurement's covariance from its region, the IMM's
    update of the state predicted to the sweep (``means``, ``covs``, ``probs``), the due interval, the combined
    mean and covariance, and the beam: the track predicted ``n_beam`` TTIs on, its refocus interval. ``ok`` is
    False where the beam's centre or interval is not a valid value (the Python path then refuses it by name)."""
    k, d = means.shape
    edge = _edge_kernel(range_regions, azimuth_regions, sizes, azimuth_index, rc, pc, radius, r, phi)
    if edge:
        none = np.empty((0, d))
        return (True, none, np.empty((0, d, d)), np.empty(0), 0.0, 0, np.empty(0), np.empty((0, 0)), 0.0, 0.0,
                0.0, 0.0, 0, 0.0, 0.0, 0.0, True)
    # measurement_covariance
    s, j = _cell_index(range_regions, azimuth_regions, r, phi)
    r_lo, r_hi = range_regions[s, 0], range_regions[s, 1]
    p_lo, p_hi = azimuth_regions[j, 0], azimuth_regions[j, 1]
    h_r = 0.5 * (r_hi - r_lo) if math.isfinite(r_hi) else r - r_lo
    h_t = 0.5 * r * (p_hi - p_lo)
    var_r, var_t = scale * scale * h_r * h_r / 3.0, scale * scale * h_t * h_t / 3.0
    c, sn = _cos(phi), _sin(phi)
    xy = (var_r - var_t) * c * sn
    r_cov = np.empty((2, 2))
    r_cov[0, 0] = var_r * c * c + var_t * sn * sn
    r_cov[0, 1] = r_cov[1, 0] = xy
    r_cov[1, 1] = var_r * sn * sn + var_t * c * c
    z = np.empty(2)
    z[0], z[1] = r * _cos(phi), r * _sin(phi)
    m2, c2, p2, nis = imm_update(means, covs, probs, pi1, z, r_cov)
    n_due = _first_due_cv(m2, c2, p2, q, tti, evals, evecs, r_lim, step, k_sigma, ladder)
    mean, cov, x, y, vx, vy, every, sigma, mode, speed, ok = _decision_cv(
        m2, c2, p2, q, evals, evecs, tti, n_beam, r_lim, step, refocus_every, refocus_fraction, r_floor)
    return (False, m2, c2, p2, nis, n_due, mean, cov, x, y, vx, vy, every, sigma, mode, speed, ok)


@numba.njit(cache=True, nogil=True)
def _decision_cv(means, covs, probs, q, evals, evecs, tti, n_beam, r_lim, step, refocus_every, refocus_fraction,
                 r_floor):  # pragma: no cover - compiled
    """What :meth:`PredictivePolicy._decision` derives from a constant-velocity filter state, each value as the
    Python steps compute it: the combined mean and covariance, the beam (the track predicted ``n_beam`` TTIs on,
    its refocus interval), the position's largest standard deviation, the mean mode index and the speed.
    ``ok`` is False where the beam's centre or interval is not a valid value."""
    mean, cov = combine_modes(means, covs, probs)
    if n_beam > 0:  # PredictivePolicy._beam
        bm, bc, bp = _carried_cv(means, covs, probs, q, evals, evecs, n_beam * tti)
        ahead, _ = combine_modes(bm, bc, bp)
        x, y, vx, vy = ahead[0], ahead[1], ahead[2], ahead[3]
    else:
        x, y, vx, vy = mean[0], mean[1], mean[2], mean[3]
    y = _pymax(y, 1e-6)
    if _hypot(x, y) < r_floor:
        x, y = mean[0], mean[1]
        vx = vy = 0.0
    every = refocus_every
    ok = True
    if every == 0:
        drift = _hypot(vx, vy) * tti
        rb, pb = _hypot(x, y), _atan2(y, x)
        ok = 0.0 < rb < math.inf and 0.0 <= pb <= math.pi
        every = 1000000
        if ok and drift > 0:
            f = refocus_fraction * coherence_closed(rb, pb, r_lim, step) / drift
            if not f < math.inf:  # NaN or inf: Python's int() refuses it
                ok = False
            elif f < 1e6:  # max(1, min(int(f), 10**6))
                every = max(1, int(f))
    mode = 0.0
    for m in range(means.shape[0]):  # sum(p * j for j, p in enumerate(probs)), in mode order
        mode += probs[m] * m
    return mean, cov, x, y, vx, vy, every, _sigma_pair(cov), mode, _hypot(mean[2], mean[3]), ok


class PredictivePolicy:
    """``predictive``: the trajectory-aware tracker (module docstring)."""

    estimates = True
    name = "predictive"

    def __init__(self, dma, *, kappa: float = 0.5, delta: float = 0.99, angular: str = "closed",
                 tti: float = 0.5e-3, params: PredictiveParams | None = None) -> None:
        self.dma = check_dma(dma)
        self.kappa = check_scalar("kappa", kappa, gt=0.0, lt=1.0)
        self.delta = check_scalar("delta", delta, gt=0.0, lt=1.0)
        self.angular = angular
        self.tti = check_scalar("tti", tti, gt=0.0)
        self.params = PredictiveParams() if params is None else params
        p = self.params
        self.filter = make_imm(p.motion_model, p.q_levels, tti=self.tti, switch_rate=p.switch_rate, tau=p.singer_tau,
                               chain=p.mode_chain)
        self.r_lim = float(focus_limit_range(dma, self.kappa))
        self.step = float(cos_step(dma, self.kappa))
        self._delta_coherence = CoherencePlan(dma, self.delta)  # a decision region's scale, for the smallest circle
        self._kappa_coherence = CoherencePlan(dma, self.kappa)  # the refocus cadence
        self._max_n = max(1, int(p.max_interval / self.tti))
        # candidate intervals: every TTI up to 64, then geometric; the due TTI is refined by bisection
        ladder = np.unique(np.concatenate([np.arange(1, 65), geomspace(64, self._max_n, 48).astype(np.int64)]))
        self._ladder = ladder[ladder <= self._max_n]

    def __repr__(self) -> str:
        return f"PredictivePolicy(kappa={self.kappa:g}, delta={self.delta:g}, {self.params})"

    # -- the filter's view ----------------------------------------------------------------------
    def _position(self, fs: FilterState) -> tuple[float, float, np.ndarray]:
        m, c = fs.mean, fs.cov
        return float(m[0]), float(m[1]), c[:2, :2]

    @staticmethod
    def _sigma_max(cov) -> float:
        """The largest standard deviation of a 2x2 covariance (closed-form eigenvalue)."""
        a, b, d = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])
        half = 0.5 * (a + d)
        return math.sqrt(max(half + math.sqrt(max(half * half - (a * d - b * b), 0.0)), 0.0))

    def _beam(self, fs: FilterState, now: int) -> LinearFocus:
        p = self.params
        x, y, vx, vy = self.filter.predict(fs, now).mean[:4].tolist()  # Python floats, the same values
        y = max(y, 1e-6)
        if _hypot(x, y) < _R_FLOOR:  # a prediction into the array (a long-starved filter): hold the last fix
            x, y = (float(v) for v in fs.mean[:2])
            vx = vy = 0.0
        every = p.refocus_every
        if every == 0:
            drift = _hypot(vx, vy) * self.tti  # metres per TTI
            c = self._kappa_coherence.distance(_hypot(x, y), _atan2(y, x))
            every = max(1, min(int(p.refocus_fraction * c / drift) if drift > 0 else 10**6, 10**6))
        return LinearFocus(int(now), x, y, vx, vy, self.tti, every)

    def _due(self, fs: FilterState) -> int:
        """TTIs from the filter's TTI to the first at which k sigma of the predicted position reaches the region."""
        k = self.params.k_sigma
        ladder = self._ladder
        filt = self.filter
        if filt._cv:
            return int(_first_due_cv(fs.means, fs.covs, fs.probs, filt._q, self.tti, filt._evals, filt._evecs,
                                     self.r_lim, self.step, k, ladder))

        def sigma(ns):
            xs, ys, covs = filt.positions(fs, fs.tti + ns)
            return whitened_sigma(xs, ys, covs, self.r_lim, self.step)

        over = np.flatnonzero(k * sigma(ladder) >= 1.0)
        if over.size == 0:
            return self._max_n
        j = int(over[0])
        if j == 0:
            return 1
        # every TTI between the two rungs (the whitened sigma grows with time): the first that reaches 1 / k
        between = np.arange(int(ladder[j - 1]) + 1, int(ladder[j]) + 1)
        first = np.flatnonzero(k * sigma(between) >= 1.0)
        return max(1, int(between[first[0]]) - 1 if first.size else int(ladder[j]) - 1)

    def _decision(self, state: PredictiveState, now: int, report: dict, interval: int | None = None) -> Decision:
        fs = state.filter
        n = self._due(fs) if interval is None else interval
        pos_cov = fs.cov[:2, :2]
        mode = float(sum(p * j for j, p in enumerate(fs.probs.tolist())))  # the mean mode index, in mode order
        mvx, mvy = fs.mean[2:4].tolist()
        report = self._report(state, n, self._sigma_max(pos_cov), fs.mean, fs.cov, report, mode,
                              float(_hypot(mvx, mvy)))
        return Decision(state, min(int(n), NEVER), self._beam(fs, now), report)

    def _report(self, state: PredictiveState, n, sigma, mean, cov, extra, mode, speed) -> dict:
        """The slot's report: the filter's estimate at its TTI, mean and covariance of (x, y, vx, vy) (the
        recording draws the predicted track and the position's ellipse; a handover sends the whole track),
        the sweep's own values ``extra``, the mean mode index of an IMM of several modes."""
        mx, my, mvx, mvy = mean[:4].tolist()  # Python floats, the same values
        (cxx, cxy, cxu, cxv), (_, cyy, cyu, cyv), (_, _, cuu, cuv), (_, _, _, cvv) = cov[:4, :4].tolist()
        report = {"t_c_s": n * self.tti, "sigma_m": sigma, "misses": float(state.misses),
                  "filter_tti": float(state.filter.tti), "filter_x_m": mx, "filter_y_m": my,
                  "filter_vx_mps": mvx, "filter_vy_mps": mvy, "cov_xx_m2": cxx,
                  "cov_xy_m2": cxy, "cov_yy_m2": cyy, **extra}
        if len(state.filter.probs) > 1:
            report["mode"] = mode
        report["u_hat_mps"] = speed
        report.update(cov_xvx_m2ps=cxu, cov_xvy_m2ps=cxv, cov_yvx_m2ps=cyu, cov_yvy_m2ps=cyv, cov_vxvx_m2ps2=cuu,
                      cov_vxvy_m2ps2=cuv, cov_vyvy_m2ps2=cvv)
        return report

    # -- the protocol ---------------------------------------------------------------------------
    def start(self, first, second) -> Decision:
        """The filter from two exactly known positions, their velocity known to ``initial_velocity_std``; or,
        where the second is a :class:`~.protocol.TrackFix` (a handover), from the track it carries: its
        position, velocity and covariance."""
        dt = (second.tti - first.tti) * self.tti
        p0 = np.array([first.r * _cos(first.phi), first.r * _sin(first.phi)])
        p1 = np.array([second.r * _cos(second.phi), second.r * _sin(second.phi)])
        k = len(self.filter.models)
        probs = None
        if self.params.initial_mode == "top":
            probs = np.zeros(k)
            probs[-1] = 1.0
        if isinstance(second, TrackFix) and len(second.cov) == 16:
            fs = self.filter.start(second.tti, p1, np.array([second.vx, second.vy]), position_var=0.0,
                                   velocity_var=0.0, probs=probs, cov=second.cov)
        else:
            fs = self.filter.start(second.tti, p1, (p1 - p0) / dt, position_var=1e-8,
                                   velocity_var=self.params.initial_velocity_std * self.params.initial_velocity_std,
                                   probs=probs)
        state = PredictiveState(fs)
        return self._decision(state, second.tti, {"u_measured_mps": float(_hypot(*(p1 - p0)) / dt)})

    def plan(self, state: PredictiveState, now: int, trigger: str) -> SearchPlan:
        p = self.params
        filt, last = self.filter, state.filter
        streak = state.streak + 1 if trigger == "outage" else state.streak
        n = int(now) - last.tti
        if filt._cv and n > 0:  # one compiled call; the same values as the steps below
            delta = self._delta_coherence
            pm, pc, pp, mean, cov, r, phi, radius, ok = _plan_cv(
                last.means, last.covs, last.probs, filt._q, filt._evals, filt._evecs, n * self.tti, delta.r_lim,
                delta.step, p.search_sigma, p.outage_growth, streak, p.max_radius_fraction, _R_FLOOR)
            if ok:
                fs = FilterState(int(now), pm, pc, pp)
                object.__setattr__(fs, "_mix", (mean, cov))
                object.__setattr__(last, "_predicted", (filt, n, fs))  # IMM.predict's memo: the update's prediction
                return SearchPlan(r, phi, radius, "nonuniform", self.delta, refine=p.refine_estimates)
        return self._plan_steps(state, now, streak)

    def _plan_steps(self, state: PredictiveState, now: int, streak: int) -> SearchPlan:
        p = self.params
        fs = self.filter.predict(state.filter, now)
        x, y, cov = self._position(fs)
        y = max(y, 1e-6)
        if _hypot(x, y) < _R_FLOOR:
            # the prediction ran into the array (a filter starved of sweeps, e.g. in a saturated cell): search
            # around the last fix instead, as wide as the predicted uncertainty says
            x, y = (float(v) for v in state.filter.mean[:2])
            y = max(y, 1e-6)  # a starved filter's last mean may lie behind the array too: search in front of it
        r, phi = _hypot(x, y), _atan2(y, x)
        sigma = self._sigma_max(cov)
        # plus a decision region and a half (the delta-coherence distance is about a region's half-width): the
        # cell of an estimate near the predicted position then stays inside the circle (no spurious miss)
        cell = self._delta_coherence.distance(r, phi)
        radius = (p.search_sigma * sigma + 1.5 * cell) * _pow(p.outage_growth, float(streak))
        radius = min(radius, p.max_radius_fraction * r)
        return SearchPlan(r, phi, radius, "nonuniform", self.delta, refine=p.refine_estimates)

    def update(self, state: PredictiveState, estimate, now: int) -> Decision:
        p = self.params
        grid = estimate.grid
        r, phi = float(estimate.r), float(estimate.phi)
        outage = estimate.trigger == "outage"
        filt = self.filter
        if grid is not None and filt._cv:  # one compiled call; the same values as the steps below
            fs = filt.predict(state.filter, estimate.tti)  # the plan's prediction (IMM.predict's memo)
            rc, pc = grid.centre
            (edge, means, covs, probs, nis, n, mean, cov, x, y, vx, vy, every, sigma, mode, speed, ok) = _update_cv(
                fs.means, fs.covs, fs.probs, filt._q, filt.transition(1), filt._evals, filt._evecs, self.tti, r, phi,
                grid.range_regions, grid.azimuth_regions, grid.level_sizes, grid.azimuth_index, float(rc), float(pc),
                float(grid.radius), p.measurement_scale, p.k_sigma, self._ladder, self.r_lim, self.step,
                int(now) - fs.tti, p.refocus_every, p.refocus_fraction, _R_FLOOR)
            if edge:  # a miss (as in _update_steps): the prediction kept, the next sweep at once and wider
                last = state.filter
                state = PredictiveState(last, state.streak + 1, state.misses + 1, state.sweeps + 1)
                mean, cov, x, y, vx, vy, every, sigma, mode, speed, ok = _decision_cv(
                    last.means, last.covs, last.probs, filt._q, filt._evals, filt._evecs, self.tti, int(now) - last.tti,
                    self.r_lim, self.step, p.refocus_every, p.refocus_fraction, _R_FLOOR)
                if not ok:
                    return self._decision(state, now, {"miss": 1.0}, interval=1)
                report = self._report(state, 1, sigma, mean, cov, {"miss": 1.0}, mode, speed)
                return Decision(state, 1, LinearFocus(int(now), x, y, vx, vy, self.tti, every), report)
            if ok:
                fs = FilterState(fs.tti, means, covs, probs)
                object.__setattr__(fs, "_mix", (mean, cov))
                state = PredictiveState(fs, state.streak + 1 if outage else 0, state.misses, state.sweeps + 1)
                report = self._report(state, n, sigma, mean, cov, {"nis": nis, "miss": 0.0}, mode, speed)
                beam = LinearFocus(int(now), x, y, vx, vy, self.tti, every)
                return Decision(state, min(int(n), NEVER), beam, report)
        return self._update_steps(state, estimate, now)

    def _update_steps(self, state: PredictiveState, estimate, now: int) -> Decision:
        p = self.params
        grid = estimate.grid
        r, phi = float(estimate.r), float(estimate.phi)
        outage = estimate.trigger == "outage"
        if grid is not None and self._touches_edge(grid, r, phi):
            # a miss: the UE may be outside the circle; keep the prediction and search wider at once
            state = PredictiveState(state.filter, state.streak + 1, state.misses + 1, state.sweeps + 1)
            return self._decision(state, now, {"miss": 1.0}, interval=1)
        fs = self.filter.predict(state.filter, estimate.tti)
        z = np.array([r * _cos(phi), r * _sin(phi)])
        r_cov = measurement_covariance(grid, r, phi, p.measurement_scale) if grid is not None else np.eye(2) * 1e-4
        fs, nis = self.filter.update(fs, z, r_cov)
        state = PredictiveState(fs, state.streak + 1 if outage else 0, state.misses, state.sweeps + 1)
        return self._decision(state, now, {"nis": nis, "miss": 0.0})

    @staticmethod
    def _touches_edge(grid, r: float, phi: float) -> bool:
        """The estimate's decision region reaches beyond the searched circle (the UE may lie outside it)."""
        rc, pc = grid.centre
        return bool(_edge_kernel(grid.range_regions, grid.azimuth_regions, grid.level_sizes, grid.azimuth_index,
                                 float(rc), float(pc), float(grid.radius), float(r), float(phi)))


@numba.njit(cache=True, nogil=True)
def _edge_kernel(range_regions, azimuth_regions, sizes, azimuth_index, rc, pc, radius, r, phi):  # pragma: no cover
    """:meth:`PredictivePolicy._touches_edge` in one compiled call (a slot made ~20 scalar calls for it):
    the farthest corner (or azimuth-of-the-estimate edge point) of the decision region holding (r, phi) lies
    beyond the circle, the grid has more than one point, and the region's point is on the grid's edge: the
    first or last level, or its level's first or last kept azimuth (interior points have neighbours on every
    side). A region open towards infinity is closed at 2 r - r_lo."""
    s, j = _cell_index(range_regions, azimuth_regions, r, phi)
    r_lo, r_hi = range_regions[s, 0], range_regions[s, 1]
    p_lo, p_hi = azimuth_regions[j, 0], azimuth_regions[j, 1]
    xc, yc = rc * _cos(pc), rc * _sin(pc)
    if not math.isfinite(r_hi):
        r_hi = 2 * r - r_lo
    far = 0.0
    for rr in (r_lo, r_hi):
        for pp in (p_lo, p_hi, phi):
            d = _hypot(rr * _cos(pp) - xc, rr * _sin(pp) - yc)
            if d > far:  # Python's max(far, d)
                far = d
    if not (far > radius and azimuth_index.shape[0] > 1):
        return False
    if s == 0 or s == sizes.shape[0] - 1 or sizes[s] == 0:
        return True
    start = 0
    for i in range(s):
        start += sizes[i]
    first = azimuth_index[start]
    return j <= first or j >= first + sizes[s] - 1


def _predictive(link, params: PredictiveParams) -> PredictivePolicy:
    return PredictivePolicy(link.dma, kappa=link.kappa, delta=link.delta, angular=link.angular, tti=link.tti,
                            params=params)


register_scheme("predictive", _predictive, params=PredictiveParams, style=("tab:red", "-"),
                description="trajectory-aware: IMM motion model, beam steered along the prediction, "
                            "sweeps when the predicted uncertainty reaches the coherence region")
