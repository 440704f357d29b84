"""Beam-tracking policies: the decision logic of Algorithm 2 and its benchmarks (chapter Sec. 4.3).

Pure logic, no clock: a policy takes what the BS knows (its last estimate, the TTI it was taken
in, the history of measured speeds) and returns a decision (where and how widely to search next,
and after how many TTIs). The simulator (``nfsim.sim``) owns time and calls these.

Algorithm 2, as implemented (NOTES.md errata applied)
------------------------------------------------------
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import NfsimValueError, check_fraction, check_int, check_real
from ..physics import angular_limits, angular_width, coherence_distance, depth_limits
from .grid import _constants, limits_closed_form

__all__ = [
    "velocity_weights",
    "predict_velocity",
    "measured_speed",
    "search_radius",
    "coherence_time",
    "interval_ttis",
    "TrackerState",
    "SearchPlan",
    "Decision",
    "AdaptivePolicy",
    "EveryTTIPolicy",
    "FixedPolicy",
    "GeniePolicy",
    "SCHEMES",
]

SCHEMES = ("adaptive", "fixed", "every_tti", "genie")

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
    rel = gamma ** (np.arange(n) - (n - 1.0))
    return (1.0 - 1.0 / gamma) * rel / -np.expm1(-n * np.log(gamma))


_POWERS: dict = {}


def _weights(n: int, gamma: float) -> np.ndarray:
    """:func:`velocity_weights` for checked n >= 1 and gamma > 1, from a cached table of gamma^-k.

    gamma ** (j - n + 1) takes the same integer-valued exponents for every n, so the table,
    reversed, gives the same values bit for bit; rebuilding them cost ~30 us a slot at n ~ 1000.
    """
    table = _POWERS.get(gamma)
    if table is None or table.size < n:
        size = max(n, 256, 0 if table is None else 2 * table.size)
        table = gamma ** -np.arange(size, dtype=float)
        if len(_POWERS) > 64:
            _POWERS.clear()
        _POWERS[gamma] = table
    return (1.0 - 1.0 / gamma) * table[n - 1::-1] / -np.expm1(-n * np.log(gamma))


def predict_velocity(speeds, gamma: float, u_th: float) -> float:
    """Eq. (predict_velocity): u_hat = max{sum_j w_j u_j, u_th} over the measured speeds u_0..u_t (oldest first)."""
    speeds = check_real("speeds", speeds, ge=0.0)
    u_th = float(check_real("speed_threshold", u_th, gt=0.0))
    if speeds.ndim != 1 or speeds.size == 0:
        raise NfsimValueError(f"'speeds' must be a non-empty 1-D sequence (got shape {speeds.shape})")
    w = velocity_weights(speeds.size, gamma)
    return max(float(np.dot(w, speeds)), u_th)


def measured_speed(r_prev: float, phi_prev: float, r_new: float, phi_new: float, elapsed: float) -> float:
    """Alg. 2 step 12: ||p_new - p_prev||_2 / elapsed, the distance in the UE plane between two polar points [m/s]."""
    elapsed = float(check_real("elapsed", elapsed, gt=0.0))
    dx = r_new * math.cos(phi_new) - r_prev * math.cos(phi_prev)
    dy = r_new * math.sin(phi_new) - r_prev * math.sin(phi_prev)
    return math.hypot(dx, dy) / elapsed


def search_radius(c_kappa: float, e_c: float) -> float:
    """Alg. 2 step 2: c_hat = c_kappa (1 + e_c) [m]."""
    return float(c_kappa) * (1.0 + float(e_c))


def coherence_time(c_kappa: float, u_hat: float, e_u: float) -> float:
    """Alg. 2 step 15: T_c = c_kappa / (u_hat (1 + e_u)) [s]."""
    return float(c_kappa) / (float(u_hat) * (1.0 + float(e_u)))


def interval_ttis(t_c: float, tti: float) -> int:
    """Fig. "UL_protocol": the next estimation falls max(1, floor(T_c / TTI)) TTIs after this one."""
    t_c = float(check_real("t_c", t_c, ge=0.0, finite=False))
    tti = float(check_real("tti", tti, gt=0.0))
    ratio = t_c / tti
    if not math.isfinite(ratio) or ratio > 2**62:
        return 2**62
    return max(1, int(math.floor(ratio + _FLOOR_SLACK)))


@dataclass(frozen=True)
class TrackerState:
    """What the BS knows after an estimation slot (the input of the next decision).

    r_hat, phi_hat : the last position estimate p_t [m, rad];
    tti : the TTI of that slot (the burst's first TTI);
    speeds : measured speeds u_0..u_t [m/s] (oldest first);
    u_pred : the prediction u_hat_{t+1} for the coming interval [m/s];
    c_kappa : the coherence distance at p_t [m]; t_c : T_c(t) [s];
    streak : consecutive outage-triggered slots up to and including this one.
    """

    r_hat: float
    phi_hat: float
    tti: int
    speeds: tuple[float, ...]
    u_pred: float
    c_kappa: float
    t_c: float
    streak: int = 0


@dataclass(frozen=True)
class SearchPlan:
    """Where the next slot searches: the circle C(p_hat, radius) and the grid that samples it.

    ``grid`` is ``"nonuniform"`` (Algorithm 1 at resolution ``delta``) or ``"uniform"`` (fixed steps
    2 ``dr`` in range and 2 ``dphi`` in azimuth, the benchmark).
    """

    r_hat: float
    phi_hat: float
    radius: float
    grid: str
    delta: float
    dr: float | None = None
    dphi: float | None = None


@dataclass(frozen=True)
class Decision:
    """The outcome of a slot: the new state and after how many TTIs the next scheduled slot falls."""

    state: TrackerState
    interval_ttis: int
    u_measured: float


@dataclass(frozen=True)
class _PolicyBase:
    """Shared parameters of the estimating policies (defaults: the chapter's, Sec. 5)."""

    dma: object
    kappa: float = 0.5
    delta: float = 0.99
    gamma: float = 2.0
    u_th: float = 2.5
    e_c: float = 1.5
    e_u: float = 0.5
    angular: str = "closed"
    outage_growth: float = 2.0
    max_radius_fraction: float = 0.5
    estimates: bool = field(default=True, init=False)

    def __post_init__(self) -> None:
        check_fraction("kappa", self.kappa)
        check_fraction("delta", self.delta)
        check_real("gamma", self.gamma, gt=1.0)
        check_real("speed_threshold", self.u_th, gt=0.0)
        check_real("radius_margin", self.e_c, ge=0.0)
        check_real("speed_margin", self.e_u, ge=0.0)
        check_real("outage_growth", self.outage_growth, ge=1.0)
        check_real("max_radius_fraction", self.max_radius_fraction, gt=0.0, lt=1.0)
        if self.angular not in ("closed", "exact"):
            raise NfsimValueError(f"'angular' must be 'closed' or 'exact' (got {self.angular!r})")

    # -- pieces of Alg. 2 ---------------------------------------------------------------------
    def coherence_distance(self, r: float, phi: float) -> float:
        """c_kappa at (r, phi), Alg. 2 step 14."""
        return float(coherence_distance(self.dma, r, phi, self.kappa, angular=self.angular))

    def _coherence(self, r: float, phi: float) -> float:
        """:meth:`coherence_distance` for a checked estimate (r > 0, phi in [0, pi]), without re-validation.

        min{Delta^-_kappa(r), |2 r sin(Delta_kappa(phi) / 2)|} with the operations of
        :func:`nfsim.coherence_distance` (numpy's sin and arccos, as there), on floats.
        """
        r_lim, step = _constants(self.dma, float(self.kappa), "kappa")
        minus = r * r / (r_lim + r)
        if self.angular == "closed":
            sn = float(np.sin(phi))
            width = math.inf if sn == 0 else abs(step / sn)
        else:
            width = float(np.minimum(*limits_closed_form(np.asarray(phi, dtype=float), step)))
        chord = 2 * r * float(np.sin(0.5 * min(width, np.pi)))
        return min(minus, abs(chord))

    def _speed_array(self, speeds: tuple, previous: tuple) -> np.ndarray:
        """``np.asarray(speeds)`` for speeds = previous + (u,), from the array of the last call when it is ``previous``.

        A memo, not state: the decision depends only on the arguments. Converting the whole
        history (~1000 speeds at r0 = 5 m) cost ~25 us a slot.
        """
        memo = self.__dict__.get("_speeds_memo")
        if memo is not None and memo[0] is previous and len(speeds) == len(previous) + 1:
            arr = np.empty(len(speeds))
            arr[:-1] = memo[1]
            arr[-1] = speeds[-1]
        else:
            arr = np.asarray(speeds, dtype=float)
        object.__setattr__(self, "_speeds_memo", (speeds, arr))
        return arr

    def resolution(self, r: float, phi: float) -> tuple[float, float, float]:
        """(Delta^-_delta(r), Delta^+_delta(r), Delta_delta(phi)): the decision region of a grid point at (r, phi)."""
        minus, plus = depth_limits(self.dma, r, self.delta)
        if self.angular == "closed":
            width = float(angular_width(self.dma, phi, self.delta))
        else:
            width = float(min(angular_limits(self.dma, phi, self.delta)))
        return float(minus), float(plus), width

    def _cap(self, radius: float, r_hat: float) -> float:
        return min(radius, self.max_radius_fraction * r_hat)

    def _grown(self, radius: float, state: TrackerState, outage: bool) -> float:
        streak = state.streak + 1 if outage else 0
        return self._cap(radius * self.outage_growth**streak, state.r_hat)

    def _after(self, state: TrackerState, r: float, phi: float, tti: int, tti_s: float, outage: bool):
        """Steps 12-15 shared by every estimating policy: (new state without interval, measured speed)."""
        if tti <= state.tti:
            raise NfsimValueError(f"'tti' must follow the previous slot's TTI {state.tti} (got {tti})")
        u = measured_speed(state.r_hat, state.phi_hat, r, phi, (tti - state.tti) * tti_s)
        speeds = state.speeds + (u,)
        # predict_velocity and coherence_distance without re-checking what was checked on entry
        arr = self._speed_array(speeds, state.speeds)
        u_pred = max(float(np.dot(_weights(arr.size, float(self.gamma)), arr)), float(self.u_th))
        c = self._coherence(r, phi)
        t_c = coherence_time(c, u_pred, self.e_u)
        new = TrackerState(r, phi, tti, speeds, u_pred, c, t_c, state.streak + 1 if outage else 0)
        return new, u

    def start(self, first: tuple[float, float, int], second: tuple[float, float, int], tti_s: float) -> Decision:
        """Seed the tracker with two exactly known positions (chapter Sec. 5; NOTES.md "Initial conditions").

        ``first`` and ``second`` are (r, phi, tti); u_0 is the speed between them.
        """
        r0, phi0, k0 = first
        seed = TrackerState(float(r0), float(phi0), int(k0), (), self.u_th, 0.0, 0.0, 0)
        new, u = self._after(seed, float(second[0]), float(second[1]), int(second[2]), tti_s, outage=False)
        return Decision(new, self.next_interval(new, tti_s), u)

    def update(self, state: TrackerState, r: float, phi: float, tti: int, tti_s: float, *,
               outage: bool = False) -> Decision:
        """Alg. 2 steps 12-15 after the estimate (r, phi) of the slot at ``tti``."""
        new, u = self._after(state, float(r), float(phi), int(tti), tti_s, outage)
        return Decision(new, self.next_interval(new, tti_s), u)

    def next_interval(self, state: TrackerState, tti_s: float) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def plan(self, state: TrackerState, *, outage: bool = False) -> SearchPlan:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class AdaptivePolicy(_PolicyBase):
    """``adaptive``: Algorithm 2 as published, on the Algorithm 1 grid (module docstring)."""

    name: str = field(default="adaptive", init=False)

    def plan(self, state: TrackerState, *, outage: bool = False) -> SearchPlan:
        """Alg. 2 steps 2-3: the circle C(p_hat, c_kappa (1 + e_c)), grown on outage requests, sampled by Alg. 1."""
        radius = self._grown(search_radius(state.c_kappa, self.e_c), state, outage)
        return SearchPlan(state.r_hat, state.phi_hat, radius, "nonuniform", self.delta)

    def next_interval(self, state: TrackerState, tti_s: float) -> int:
        return interval_ttis(state.t_c, tti_s)


@dataclass(frozen=True)
class EveryTTIPolicy(AdaptivePolicy):
    """``every_tti``: the conventional protocol of Fig. "UL_protocol" (a), an estimation in every TTI.

    The estimator is Algorithm 2's (same circle, same Algorithm 1 grid, same sweep); only the
    schedule differs, so the comparison isolates what the coherence-time schedule saves.
    """

    name: str = field(default="every_tti", init=False)

    def next_interval(self, state: TrackerState, tti_s: float) -> int:
        return 1


@dataclass(frozen=True)
class FixedPolicy(_PolicyBase):
    """``fixed``: the chapter's benchmark, a fixed interval T_fix and fixed resolutions Dr_fix, Dphi_fix.

    The grid is uniform: range step 2 Dr_fix and azimuth step 2 Dphi_fix (each point's decision
    region is +-Dr_fix, +-Dphi_fix). The search circle covers the displacement expected over
    T_fix with the same margins as Alg. 2 (Sec. 4.1: radius from the elapsed time and a coarse
    speed estimate): c_hat = (1 + e_c) (1 + e_u) u_hat T_fix, with u_hat predicted by eq.
    (predict_velocity) from this scheme's own estimates. For Alg. 2 the same expression gives
    c_kappa (1 + e_c) because c_kappa = u_hat (1 + e_u) T_c.
    """

    t_fix: float = 0.01
    dr_fix: float = 0.1
    dphi_fix: float = 0.01
    name: str = field(default="fixed", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_real("t_fix", self.t_fix, gt=0.0)
        check_real("dr_fix", self.dr_fix, gt=0.0)
        check_real("dphi_fix", self.dphi_fix, gt=0.0)

    def plan(self, state: TrackerState, *, outage: bool = False) -> SearchPlan:
        base = (1.0 + self.e_c) * (1.0 + self.e_u) * state.u_pred * self.t_fix
        radius = self._grown(base, state, outage)
        return SearchPlan(state.r_hat, state.phi_hat, radius, "uniform", self.delta, self.dr_fix, self.dphi_fix)

    def next_interval(self, state: TrackerState, tti_s: float) -> int:
        return interval_ttis(self.t_fix, tti_s)


@dataclass(frozen=True)
class GeniePolicy:
    """``genie``: the beam is focused on the true position in every TTI, no pilots (the upper bound)."""

    name: str = field(default="genie", init=False)
    estimates: bool = field(default=False, init=False)

