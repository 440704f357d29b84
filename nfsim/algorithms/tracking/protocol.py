"""What a tracking policy sees and says: the protocol between the simulator's base station and a scheme.

A policy is pure logic (no clock of its own): the BS calls it with the current TTI and it returns
decisions. Time is the integer TTI index of the simulator (``now``); a policy built for a link
knows the TTI length in seconds (its ``tti``) to convert.

- ``start(first, second)``: seed the tracker with two exactly known positions (chapter Sec. 5;
  NOTES.md "Initial conditions"); returns the first :class:`Decision`.
- ``plan(state, now, trigger)``: where the burst that starts now searches (a :class:`SearchPlan`);
  ``trigger`` is ``"scheduled"`` (the policy's own schedule came due) or ``"outage"`` (a UE
  request cut the wait short).
- ``update(state, estimate, now)``: the sweep's :class:`Estimate` of that burst arrives at the TTI
  the burst ends (``now``); returns the next :class:`Decision`.

A :class:`Decision` carries the policy's new state (opaque to the simulator: only the policy reads
it), when the next burst is due, the per-slot values the scheme reports (columns of the slot
table) and a **beam schedule**: what the DL beam does from the TTI the decision is applied on
until the next decision. A schedule may hold one focus (:class:`FixedFocus`, the chapter's
trackers), follow the true position (:class:`FollowTruth`, the genie bound) or move between
estimations (:class:`LinearFocus`: a beam steered along a predicted straight track, refocused
every few TTIs). ``estimates = False`` marks a policy that never sweeps (the genie).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numba
import numpy as np

from ..._fastinit import fast_init
from ..._validate import NfsimTypeError, NfsimValueError, check_int, check_scalar, short_repr
from ...physics.fmath import atan2 as _atan2, hypot as _hypot

__all__ = ["Fix", "TrackFix", "Estimate", "SearchPlan", "BeamSweep", "BeamFailureDetection", "Decision", "Policy", "BeamSchedule",
           "FixedFocus", "FollowTruth", "PlaneWave", "LinearFocus", "TRIGGERS", "NEVER", "SWEEP_KINDS"]

TRIGGERS = ("scheduled", "outage")
SWEEP_KINDS = ("ssb", "csi_rs", "recovery")
NEVER = 2**62  # an interval that never comes due (e.g. T_c infinite)


@fast_init
@dataclass(frozen=True)
class Fix:
    """An exactly known position (r [m], phi [rad]) at TTI ``tti``."""

    r: float
    phi: float
    tti: int


@fast_init
@dataclass(frozen=True)
class TrackFix(Fix):
    """A fix that arrives with the track it ends (a handover from another BS): the sender's estimate of the
    position (r, phi) at TTI ``tti``, of the velocity (``vx``, ``vy``) [m/s] and the covariance ``cov`` of
    (x, y, vx, vy) [m, m/s] (16 floats, row by row), all in the receiver's frame. A policy that knows no
    track takes it as the :class:`Fix` it is."""

    vx: float = 0.0
    vy: float = 0.0
    cov: tuple = ()


@fast_init
@dataclass(frozen=True, eq=False)
class Estimate:
    """The outcome of one burst's sweep, as the policy sees it.

    r, phi : the estimate p_hat_t [m, rad]; tti : the burst's first TTI (the UE stands still during
    the burst); trigger : what started the burst; grid : the :class:`nfsim.PolarGrid` swept
    (its decision regions bound the estimate's error).
    """

    r: float
    phi: float
    tti: int
    trigger: str
    grid: object = None
    beam: int = -1
    rsrp: object = None


@fast_init
@dataclass(frozen=True)
class SearchPlan:
    """Where the next burst searches: the circle C(p_hat, radius) and the grid that samples it.

    ``grid`` is ``"nonuniform"`` (Algorithm 1 at resolution ``delta``) or ``"uniform"`` (fixed steps
    2 ``dr`` in range and 2 ``dphi`` in azimuth, the benchmark). (r_hat, phi_hat) is the centre.
    ``refine``: move the estimate off the grid (quadratic fit of the matched filter); None leaves
    it to the link (``LinkConfig.refine``).
    """

    r_hat: float
    phi_hat: float
    radius: float
    grid: str
    delta: float
    dr: float | None = None
    dphi: float | None = None
    refine: bool | None = None


@dataclass(frozen=True, eq=False)
class BeamSweep:
    """A DL beam sweep the UE measures and reports (5G NR's P-1 SSB and P-2 CSI-RS), instead of a UL search.

    The BS transmits beam b = 0..n-1 (one analog reconfiguration and ``beam_time`` seconds of air
    each); the UE measures each beam's RSRP, coherently averaged over ``resource_elements`` REs at
    the link's DL SNR, and the estimate is the best beam (``Estimate.beam``, ``Estimate.rsrp``;
    ``Estimate.r, phi``: the UE-plane point it points at). Beams are directions (u_x, u_z)
    (``ux``, ``uz``, arrays of one length): plane waves from the ``active`` middle elements of
    each strip (None: all), or, with ``focused``, beams focused on the UE-plane point of each
    direction (the near-field refinement of ``nr_near``). ``kind`` "recovery" measures nothing: a
    beam-failure recovery of ``extra_time`` seconds (contention-free RACH) onto beam 0 of the plan.
    """

    kind: str
    ux: np.ndarray
    uz: np.ndarray
    beam_time: float = 0.0
    resource_elements: int = 1
    active: tuple | None = None
    focused: bool = False
    extra_time: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SWEEP_KINDS:
            raise NfsimValueError(f"'kind' must be one of {', '.join(SWEEP_KINDS)} (got {short_repr(self.kind)})")
        ux = np.atleast_1d(np.asarray(self.ux, dtype=float))
        uz = np.atleast_1d(np.asarray(self.uz, dtype=float))
        if ux.ndim != 1 or ux.shape != uz.shape or ux.size == 0:
            raise NfsimValueError(f"'ux' and 'uz' must be 1-D arrays of one length >= 1 (got shapes {ux.shape}, {uz.shape})")
        if not (np.all(np.isfinite(ux)) and np.all(np.isfinite(uz)) and np.all(uz < 0) and np.all(ux * ux + uz * uz < 1)):
            raise NfsimValueError("'ux', 'uz' must be direction cosines below the horizon (u_z < 0, u_x^2 + u_z^2 < 1)")
        object.__setattr__(self, "ux", ux)
        object.__setattr__(self, "uz", uz)
        object.__setattr__(self, "beam_time", check_scalar("beam_time", self.beam_time, ge=0.0))
        object.__setattr__(self, "extra_time", check_scalar("extra_time", self.extra_time, ge=0.0))
        object.__setattr__(self, "resource_elements", check_int("resource_elements", self.resource_elements, ge=1))

    @property
    def n_beams(self) -> int:
        """Beams measured (none for a recovery)."""
        return 0 if self.kind == "recovery" else int(self.ux.size)

    # what the slot table shows of a plan (as for a SearchPlan): no circle, the sweep's kind as its grid
    @property
    def grid(self) -> str:
        return self.kind

    r_hat = phi_hat = radius = float("nan")


@dataclass(frozen=True)
class BeamFailureDetection:
    """The UE's beam-failure detection (TS 38.213 Sec. 6, TS 38.321 Sec. 5.17), for a policy that wants it.

    Every ``period_ttis`` TTIs (the Q_out,LR indication period) the UE compares its serving beam's
    DL SNR with ``q_out_snr_db``; below it is one beam-failure instance (BFI): BFI_COUNTER + 1 and
    the ``beamFailureDetectionTimer`` of ``timer_periods`` periods (re)starts. When the timer
    expires (no BFI for more than ``timer_periods`` periods) BFI_COUNTER returns to 0; when it
    reaches ``max_count`` (``beamFailureInstanceMaxCount``) the UE starts recovery: its request
    reaches the BS in the same TTI (trigger "outage"). A policy with this replaces the chapter's
    gain watcher (``outage_gain``): an NR UE knows its SNR, not its relative gain.
    """

    period_ttis: int
    q_out_snr_db: float
    max_count: int
    timer_periods: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "period_ttis", check_int("period_ttis", self.period_ttis, ge=1))
        object.__setattr__(self, "q_out_snr_db", check_scalar("q_out_snr_db", self.q_out_snr_db))
        object.__setattr__(self, "max_count", check_int("max_count", self.max_count, ge=1))
        object.__setattr__(self, "timer_periods", check_int("timer_periods", self.timer_periods, ge=1))


class BeamSchedule:
    """What the DL beam does over time, from the TTI a decision is applied on (module docstring).

    ``focus_at(ttis, r, phi)`` gives the focus (r_hat, phi_hat) at integer TTIs (the true positions
    r, phi of those TTIs are passed for schedules that follow them); ``refocus_ttis(a, b)`` the TTIs
    in [a, b) at which the beam is reconfigured (each one an analog reconfiguration).
    """

    def focus_at(self, ttis: np.ndarray, r: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError  # pragma: no cover - abstract

    def refocus_ttis(self, start: int, stop: int) -> np.ndarray:
        """TTIs in [start, stop) after the first at which the focus changes (none for a fixed focus)."""
        return np.zeros(0, dtype=np.int64)


@fast_init
@dataclass(frozen=True)
class FixedFocus(BeamSchedule):
    """One focus (r, phi) until the next decision: the beam of Algorithm 2 and its benchmarks."""

    r: float
    phi: float

    def __post_init__(self) -> None:
        r, phi = self.r, self.phi
        if type(r) is float and type(phi) is float and 0.0 < r < math.inf and -math.inf < phi < math.inf:
            return  # what check_scalar would return: the floats themselves
        object.__setattr__(self, "r", check_scalar("r", r, gt=0.0))
        object.__setattr__(self, "phi", check_scalar("phi", phi))

    def focus_at(self, ttis, r, phi):
        n = np.shape(ttis)[0]
        return np.full(n, self.r), np.full(n, self.phi)


@dataclass(frozen=True)
class FollowTruth(BeamSchedule):
    """The focus is the UE's true position in every TTI (the genie; no pilots)."""

    def focus_at(self, ttis, r, phi):
        return np.asarray(r, dtype=float).copy(), np.asarray(phi, dtype=float).copy()


@fast_init
@dataclass(frozen=True)
class PlaneWave(BeamSchedule):
    """A far-field (plane-wave) beam towards the direction cosines (u_x, u_z) until the next decision.

    The beams of 5G NR's SSB and CSI-RS codebooks (:mod:`nfsim.physics.far_field`): no focus point,
    so ``focus_at`` gives NaN (the tables and the recording show none); the UE's gain is the exact
    :func:`nfsim.physics.far_field_gain`. ``active`` = (strips, elements): a centred sub-aperture
    (:func:`nfsim.physics.aperture_mask`; the wide SSB beams), None the full array.
    """

    ux: float
    uz: float
    active: tuple | None = None

    def __post_init__(self) -> None:
        ux, uz, active = self.ux, self.uz, self.active
        # a policy's usual beam (floats, a codebook's direction, a pair of ints) passes this test, and the
        # checks below would return the same values (~3 us a serve less for NR's wide beams)
        if (type(ux) is float and type(uz) is float and ux * ux + uz * uz < 1.0
                and (active is None or (type(active) is tuple and len(active) == 2 and type(active[0]) is int
                                        and type(active[1]) is int and active[0] >= 1 and active[1] >= 1))):
            return
        if self.active is not None:
            object.__setattr__(self, "active", (check_int("active strips", self.active[0], ge=1),
                                                check_int("active elements", self.active[1], ge=1)))
        ux = check_scalar("u_x", self.ux)
        uz = check_scalar("u_z", self.uz)
        if not ux * ux + uz * uz < 1.0:
            raise NfsimValueError(f"'u_x' and 'u_z' must be direction cosines with u_x^2 + u_z^2 < 1 (got {ux!r}, {uz!r})")
        object.__setattr__(self, "ux", ux)
        object.__setattr__(self, "uz", uz)

    def focus_at(self, ttis, r, phi):
        n = np.shape(ttis)[0]
        return np.full(n, np.nan), np.full(n, np.nan)


@fast_init
@dataclass(frozen=True)
class LinearFocus(BeamSchedule):
    """A beam steered along a straight track in the UE plane, refocused every ``every`` TTIs.

    From TTI ``start`` the focus is the point (x0 + vx t, y0 + vy t) at t = (k - start) tti seconds,
    held for ``every`` TTIs at a time (refocused at k = start, start + every, ...) at the track's
    point in the middle of the hold (so a hold errs by at most half of it either way), e.g. a
    predicted constant-velocity track. Each refocus after the first is one analog reconfiguration.
    """

    start: int
    x0: float
    y0: float
    vx: float
    vy: float
    tti: float
    every: int = 1

    def __post_init__(self) -> None:
        # the usual schedule (a policy's Python ints and finite floats) passes this test; the full checks
        # below convert and name a bad field (they cost ~6 us, a slot builds one schedule)
        st, ev, tti = self.start, self.every, self.tti
        if (type(st) is int and -2**62 <= st < 2**62 and type(ev) is int and 1 <= ev < 2**63 and type(tti) is float
                and 0.0 < tti < math.inf and _finite_floats(self.x0, self.y0, self.vx, self.vy)):
            return
        set_ = object.__setattr__
        # start may precede the run's TTI 0: a prediction from a track handed over by another BS
        set_(self, "start", check_int("start", self.start, ge=-2**62, le=2**62))
        for name in ("x0", "y0", "vx", "vy"):
            set_(self, name, check_scalar(name, getattr(self, name)))
        set_(self, "tti", check_scalar("tti", self.tti, gt=0.0))
        set_(self, "every", check_int("every", self.every, ge=1))

    def focus_at(self, ttis, r=None, phi=None):
        k = np.asarray(ttis, dtype=np.int64)
        r_out = np.empty(k.shape)
        phi_out = np.empty(k.shape)
        _track_points(k.reshape(-1), self.start, self.every, 0.5 * (self.every - 1), self.tti, self.x0, self.y0,
                      self.vx, self.vy, r_out.reshape(-1), phi_out.reshape(-1))
        return r_out, phi_out

    def refocus_ttis(self, start: int, stop: int) -> np.ndarray:
        first = self.start + self.every * max(1, math.ceil((start - self.start) / self.every))
        return np.arange(first, stop, self.every, dtype=np.int64)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _track_points(k, start, every, half, tti, x0, y0, vx, vy, r, phi):  # pragma: no cover - compiled
    """:meth:`LinearFocus.focus_at`'s foci in polar form: ``held = start + ((k - start) // every) * every``,
    ``t = (held - start + half) * tti``, ``x = x0 + vx t``, ``y = max(y0 + vy t, 1e-9)`` (the focus stays in
    front of the array; NaN kept), then r = hypot(x, y), phi = atan2(y, x) (:mod:`nfsim.physics.fmath`)."""
    for n in range(k.shape[0]):
        held = start + ((k[n] - start) // every) * every
        t = (float(held - start) + half) * tti
        x = x0 + vx * t
        v = y0 + vy * t
        y = v if not v < 1e-9 else 1e-9
        r[n] = _hypot(x, y)
        phi[n] = _atan2(y, x)


def _finite_floats(*values) -> bool:
    for v in values:
        if type(v) is not float or not -math.inf < v < math.inf:  # NaN fails both comparisons
            return False
    return True


def _plain_report(report: dict) -> bool:
    for key, value in report.items():
        if type(key) is not str or type(value) is not float:
            return False
    return True


@fast_init
@dataclass(frozen=True)
class Decision:
    """What a policy decides after a slot (or at the start).

    state : the policy's own state (opaque to the simulator); interval_ttis : TTIs from the
    estimate's slot to the next scheduled slot (>= 1; :data:`NEVER` for none); beam : the DL beam's
    schedule from the TTI the decision is applied on; report : the per-slot values the scheme
    reports, by slot-table column (e.g. ``t_c_s``, ``u_hat_mps``; absent columns are NaN);
    delay_ttis : TTIs after the burst ends before the beam serves (an NR UE's report delay; 0 for
    the chapter's schemes, whose BS knows its estimate when the burst ends).
    """

    state: object
    interval_ttis: int
    beam: BeamSchedule
    report: dict = field(default_factory=dict)
    delay_ttis: int = 0

    def __post_init__(self) -> None:
        # a policy's decision is checked once here, so a bad one fails at its source, in one line;
        # the usual one (Python ints and floats) passes the first test (the full checks cost ~4 us a slot)
        i, d, report = self.interval_ttis, self.delay_ttis, self.report
        if (type(i) is int and 1 <= i <= NEVER and type(d) is int and 0 <= d <= NEVER and type(report) is dict
                and isinstance(self.beam, BeamSchedule) and _plain_report(report)):
            return
        object.__setattr__(self, "interval_ttis", check_int("interval_ttis", self.interval_ttis, ge=1, le=NEVER))
        object.__setattr__(self, "delay_ttis", check_int("delay_ttis", self.delay_ttis, ge=0, le=NEVER))
        if not isinstance(self.beam, BeamSchedule):
            raise NfsimTypeError(f"'beam' must be a BeamSchedule (got {short_repr(self.beam)})")
        if not isinstance(self.report, dict):
            raise NfsimTypeError(f"'report' must be a dict of slot-table values (got {short_repr(self.report)})")
        for key, value in self.report.items():
            if not isinstance(key, str) or not isinstance(value, numbers.Real) or isinstance(value, bool):
                raise NfsimTypeError(f"'report' must map column names to real numbers (got {key!r}: {short_repr(value)})")


@runtime_checkable
class Policy(Protocol):
    """The protocol every scheme's policy follows (module docstring)."""

    estimates: bool

    def start(self, first: Fix, second: Fix) -> Decision:  # pragma: no cover - protocol
        ...

    def plan(self, state, now: int, trigger: str) -> SearchPlan:  # pragma: no cover - protocol
        ...

    def update(self, state, estimate: Estimate, now: int) -> Decision:  # pragma: no cover - protocol
        ...
