"""Algorithm 2's building blocks (chapter Sec. 4.3, NOTES.md errata applied), shared by its schemes.

After the estimate p_t = (r_t, phi_t) of slot t, taken ``n`` TTIs after the previous one:

- step 12, measured speed: u_t = ||p_t - p_{t-1}||_2 / (n TTI), the Euclidean distance in the UE
  plane over the elapsed interval (NOTES.md: "the last interval"; for a scheduled slot this is
  floor(T_c(t-1)/TTI) TTIs, for an outage-triggered slot the shorter time actually elapsed);
- step 13, eq. (predict_velocity): u_hat_{t+1} = max{sum_j w_j u_j, u_th} over the speeds
  u_0..u_t measured so far, with the normalised geometric weights
  w_j = (gamma - 1) gamma^j / (gamma^(t+1) - 1) (NOTES.md erratum; equal to the printed
  gamma^j / (gamma^(t+1) - 1) at gamma = 2), so the newest speed weighs most;
- step 14: c_kappa = min{|2 r_t sin(Delta_kappa(phi_t)/2)|, Delta^-_kappa(r_t)}
  (:func:`nfsim.coherence_distance`);
- step 15: T_c(t) = c_kappa / (u_hat_{t+1} (1 + e_u));
- Fig. "UL_protocol": the next slot falls max(1, floor(T_c(t)/TTI)) TTIs later;
- step 2 of the next slot: the search circle has radius c_hat = c_kappa (1 + e_c) about p_t.

Outage requests (Fig. "UL_protocol" (b), the UE asks before T_c expires) reuse the same circle,
grown by ``outage_growth ** streak`` where ``streak`` counts the consecutive outage-triggered
slots (1 for the first): when the UE is not where the BS expects it, each further request
searches a wider circle, capped at ``max_radius_fraction * r_hat`` so the circle never reaches
the array. A scheduled slot resets the streak.

Parameter names are the user-facing ones everywhere (:class:`Alg2Params`): ``speed_threshold``
is the chapter's u_th, ``radius_margin`` e_c, ``speed_margin`` e_u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..._fastinit import fast_init
from ..._validate import check_choice, check_fraction, check_int, check_real, check_scalar
from ...physics import DMA, ANGULAR, CoherencePlan, check_dma
from ...physics.fmath import cos as _cos, expm1 as _expm1, hypot as _hypot, log as _log, pow as _pow, sin as _sin, vpow as _vpow
from .protocol import NEVER, Decision, Estimate, FixedFocus, Fix

__all__ = ["velocity_weights", "predict_velocity", "measured_speed", "search_radius", "coherence_time",
           "interval_ttis", "Alg2Params", "TrackerState", "Alg2Policy"]


# floor(T_c / TTI) of a T_c that is an exact multiple of the TTI must not lose one TTI to rounding.
_FLOOR_SLACK = 1e-9


def velocity_weights(n: int, gamma: float) -> np.ndarray:
    """Normalised geometric weights w_j = (gamma - 1) gamma^j / (gamma^n - 1), j = 0..n-1 (eq. predict_velocity).

    They sum to one for every gamma > 1 (NOTES.md erratum) and weigh the newest term (j = n - 1)
    most. Computed as gamma^(j - n + 1) ratios so large n cannot overflow.
    """
    n = check_int("n", n, ge=1)
    gamma = float(check_real("gamma", gamma, gt=1.0))
    # w_j = (gamma - 1) gamma^j / (gamma^n - 1) = (1 - 1/gamma) gamma^(j-n+1) / (1 - gamma^-n)
    rel = _vpow(gamma, np.arange(n) - (n - 1.0))
    return (1.0 - 1.0 / gamma) * rel / -_expm1(-n * _log(gamma))


def _velocity_sums(speeds, gamma: float, start: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """(A, D) with A / D = sum_j w_j u_j, by the recurrences A <- A / gamma + (1 - 1/gamma) u_j and
    D <- D / gamma + (1 - 1/gamma) over the speeds oldest first (from ``start``).

    D_t = 1 - gamma^-(t+1), so A_t / D_t is eq. (predict_velocity)'s weighted mean with the normalised
    weights (NOTES.md erratum): one update per slot instead of a sum over the whole history, and
    both recurrences contract their rounding errors.
    """
    inv = 1.0 / gamma
    c = 1.0 - inv
    a, d = start
    for u in speeds:
        a = a * inv + c * float(u)
        d = d * inv + c
    return a, d


def predict_velocity(speeds, gamma: float, u_th: float) -> float:
    """Eq. (predict_velocity): u_hat = max{sum_j w_j u_j, u_th} over the measured speeds u_0..u_t (oldest first).

    The weighted mean is computed by the recurrences of :func:`_velocity_sums` (what Algorithm 2's
    policy does slot by slot), equal to ``velocity_weights(n, gamma) @ speeds`` up to rounding.
    """
    speeds = check_real("speeds", speeds, ge=0.0)
    u_th = float(check_real("speed_threshold", u_th, gt=0.0))
    gamma = float(check_real("gamma", gamma, gt=1.0))
    if speeds.ndim != 1 or speeds.size == 0:
        from ..._validate import NfsimValueError

        raise NfsimValueError(f"'speeds' must be a non-empty 1-D sequence (got shape {speeds.shape})")
    a, d = _velocity_sums(speeds.tolist(), gamma)
    return max(a / d, u_th)


def measured_speed(r_prev: float, phi_prev: float, r_new: float, phi_new: float, elapsed: float) -> float:
    """Alg. 2 step 12: ||p_new - p_prev||_2 / elapsed, the distance in the UE plane between two polar points [m/s]."""
    elapsed = float(check_real("elapsed", elapsed, gt=0.0))
    return _speed(r_prev, phi_prev, r_new, phi_new, elapsed)


def _speed(r_prev: float, phi_prev: float, r_new: float, phi_new: float, elapsed: float) -> float:
    """:func:`measured_speed` for a checked elapsed > 0."""
    dx = r_new * _cos(phi_new) - r_prev * _cos(phi_prev)
    dy = r_new * _sin(phi_new) - r_prev * _sin(phi_prev)
    return _hypot(dx, dy) / elapsed


def search_radius(c_kappa: float, e_c: float) -> float:
    """Alg. 2 step 2: c_hat = c_kappa (1 + e_c) [m] (e_c: ``radius_margin``)."""
    return float(c_kappa) * (1.0 + float(e_c))


def coherence_time(c_kappa: float, u_hat: float, e_u: float) -> float:
    """Alg. 2 step 15: T_c = c_kappa / (u_hat (1 + e_u)) [s] (e_u: ``speed_margin``)."""
    return _coherence_time(float(c_kappa), float(u_hat), float(e_u))


def _coherence_time(c_kappa: float, u_hat: float, e_u: float) -> float:
    """:func:`coherence_time` of floats."""
    return c_kappa / (u_hat * (1.0 + e_u))


def interval_ttis(t_c: float, tti: float) -> int:
    """Fig. "UL_protocol": the next estimation falls max(1, floor(T_c / TTI)) TTIs after this one."""
    t_c = float(check_real("t_c", t_c, ge=0.0, finite=False))
    tti = float(check_real("tti", tti, gt=0.0))
    return _interval(t_c, tti)


def _interval(t_c: float, tti: float) -> int:
    """:func:`interval_ttis` for a checked t_c >= 0 (inf allowed) and tti > 0."""
    ratio = t_c / tti
    if not math.isfinite(ratio) or ratio > NEVER:
        return NEVER
    return max(1, int(math.floor(ratio + _FLOOR_SLACK)))


@dataclass(frozen=True)
class Alg2Params:
    """Algorithm 2's parameters (defaults: the chapter's, Sec. 5).

    gamma : float
        Weight base of eq. (predict_velocity), > 1 (2).
    speed_threshold : float
        u_th, the floor of the predicted speed [m/s] (2.5).
    radius_margin : float
        e_c >= 0: the search radius is c_kappa (1 + e_c) (1.5).
    speed_margin : float
        e_u >= 0: T_c = c_kappa / (u_hat (1 + e_u)) (0.5).
    outage_growth : float
        >= 1: the k-th consecutive outage-triggered slot searches outage_growth**k times wider (2).
    max_radius_fraction : float
        In (0, 1): the search radius is capped at this fraction of r_hat (0.5).
    """

    gamma: float = 2.0
    speed_threshold: float = 2.5
    radius_margin: float = 1.5
    speed_margin: float = 0.5
    outage_growth: float = 2.0
    max_radius_fraction: float = 0.5

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name, bounds in (("gamma", dict(gt=1.0)), ("speed_threshold", dict(gt=0.0)),
                             ("radius_margin", dict(ge=0.0)), ("speed_margin", dict(ge=0.0)),
                             ("outage_growth", dict(ge=1.0)), ("max_radius_fraction", dict(gt=0.0, lt=1.0))):
            set_(self, name, check_scalar(name, getattr(self, name), **bounds))


@fast_init
@dataclass(frozen=True)
class TrackerState:
    """What an Algorithm 2 tracker knows after an estimation slot (its policy's state).

    r_hat, phi_hat : the last position estimate p_t [m, rad];
    tti : the TTI of that slot (the burst's first TTI);
    speeds : measured speeds u_0..u_t [m/s] (oldest first);
    u_pred : the prediction u_hat_{t+1} for the coming interval [m/s];
    c_kappa : the coherence distance at p_t [m]; t_c : T_c(t) [s];
    streak : consecutive outage-triggered slots up to and including this one;
    velocity_sums : (A, D) of eq. (predict_velocity)'s recurrences over ``speeds`` (``predict_velocity``),
    None to compute them from ``speeds``.
    """

    r_hat: float
    phi_hat: float
    tti: int
    speeds: tuple[float, ...]
    u_pred: float
    c_kappa: float
    t_c: float
    streak: int = 0
    velocity_sums: tuple[float, float] | None = None


class Alg2Policy:
    """Steps 12-15 of Algorithm 2 and the outage growth of the search circle, for every scheme built on them.

    Parameters
    ----------
    dma : DMA
    kappa, delta : float
        QoS fraction (c_kappa, T_c) and grid resolution, in (0, 1).
    angular : {"closed", "exact"}
        Azimuth limit of c_kappa: eq. (Dphi) as published, or the exact one.
    tti : float
        The TTI length [s] (converts the integer TTI clock into seconds).
    params : Alg2Params
        The scheme's parameters.

    Subclasses give :meth:`plan` and :meth:`next_interval`.
    """

    estimates = True
    name = "alg2"

    def __init__(self, dma: DMA, *, kappa: float = 0.5, delta: float = 0.99, angular: str = "closed",
                 tti: float = 0.5e-3, params: Alg2Params | None = None) -> None:
        self.dma = check_dma(dma)
        self.kappa = check_scalar("kappa", check_fraction("kappa", kappa))
        self.delta = check_scalar("delta", check_fraction("delta", delta))
        self.angular = check_choice("angular", angular, ANGULAR)
        self.tti = check_scalar("tti", tti, gt=0.0)
        self.params = Alg2Params() if params is None else params
        self._coherence = CoherencePlan(dma, self.kappa, angular=self.angular)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(kappa={self.kappa:g}, delta={self.delta:g}, angular={self.angular!r}, {self.params})"

    # -- pieces of Alg. 2 ---------------------------------------------------------------------
    def coherence_distance(self, r: float, phi: float) -> float:
        """c_kappa at (r, phi), Alg. 2 step 14 (the same closed forms as :func:`nfsim.coherence_distance`)."""
        return self._coherence.distance(float(r), float(phi))

    def _ttis(self, t_c: float) -> int:
        """:func:`interval_ttis` of a T_c >= 0 this policy computed (no checks)."""
        return _interval(t_c, self.tti)

    def _cap(self, radius: float, r_hat: float) -> float:
        return min(radius, self.params.max_radius_fraction * r_hat)

    def _grown(self, radius: float, state: TrackerState, outage: bool) -> float:
        streak = state.streak + 1 if outage else 0
        return self._cap(radius * _pow(self.params.outage_growth, float(streak)), state.r_hat)

    def _after(self, state: TrackerState, r: float, phi: float, tti: int, outage: bool):
        """Steps 12-15 shared by every estimating policy: (new state, measured speed)."""
        if tti <= state.tti:
            from ..._validate import NfsimValueError

            raise NfsimValueError(f"'tti' must follow the previous slot's TTI {state.tti} (got {tti})")
        p = self.params
        u = _speed(state.r_hat, state.phi_hat, r, phi, (tti - state.tti) * self.tti)
        speeds = state.speeds + (u,)
        # predict_velocity, coherence_distance and coherence_time without re-checking what was checked on entry
        sums = state.velocity_sums
        if sums is None:
            sums = _velocity_sums(state.speeds, p.gamma)
        a, d = _velocity_sums((u,), p.gamma, sums)
        u_pred = max(a / d, p.speed_threshold)
        c = self._coherence.distance(r, phi)
        t_c = _coherence_time(c, u_pred, p.speed_margin)
        new = TrackerState(r, phi, tti, speeds, u_pred, c, t_c, state.streak + 1 if outage else 0, (a, d))
        return new, u

    def _decision(self, new: TrackerState, u: float) -> Decision:
        report = {"t_c_s": new.t_c, "u_measured_mps": u, "u_hat_mps": new.u_pred, "c_kappa_m": new.c_kappa}
        return Decision(new, self.next_interval(new), FixedFocus(new.r_hat, new.phi_hat), report)

    def start(self, first: Fix, second: Fix) -> Decision:
        """Seed the tracker with two exactly known positions (chapter Sec. 5; NOTES.md "Initial conditions").

        u_0 is the speed between them; the beam focuses on the second.
        """
        seed = TrackerState(float(first.r), float(first.phi), int(first.tti), (), self.params.speed_threshold,
                            0.0, 0.0, 0)
        new, u = self._after(seed, float(second.r), float(second.phi), int(second.tti), outage=False)
        return self._decision(new, u)

    def update(self, state: TrackerState, estimate: Estimate, now: int) -> Decision:
        """Alg. 2 steps 12-15 after the estimate of the slot at ``estimate.tti``; the beam focuses on it."""
        new, u = self._after(state, float(estimate.r), float(estimate.phi), int(estimate.tti),
                             estimate.trigger == "outage")
        return self._decision(new, u)

    def next_interval(self, state: TrackerState) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def plan(self, state: TrackerState, now: int, trigger: str):  # pragma: no cover - abstract
        raise NotImplementedError
