"""Handover's 3GPP building blocks, pure and on an integer clock: layer-3 filtering, event A3 with its
time to trigger, radio link failure by T310 / N310 / N311, ping-pong counting, and the genie's best site.

Time is in integer ticks (the simulator's TTIs); durations given in milliseconds, as TS 38.331 names
them, become ticks of ``tti`` seconds, rounded up (a condition must hold at least as long as asked).

- **Layer-3 filtering** (TS 38.331 Sec. 5.5.3.2): F_n = (1 - a) F_{n-1} + a M_n with a = 1 / 2^(k/4)
  for ``filterCoefficient`` fc``k``, F_0 = M_0, in the measurement's unit (dB), one step per sample.
  k assumes one sample per L1 measurement period (TS 38.133); the caller feeds samples at that
  rate (the UE adapts the filter to other input rates so that its time constant is kept).
- **Event A3** (TS 38.331 Sec. 5.5.4.4, "neighbour becomes offset better than SpCell"): the entering
  condition Mn - Hys > Mp + Off for neighbour n (Mn, Mp the filtered RSRPs of the neighbour and of
  the serving cell in dB; the cell-specific offsets are 0), which must hold at every evaluation for
  ``timeToTrigger`` before the measurement report is sent (a neighbour's timer restarts when it
  fails once); the report names the best of the neighbours whose timer ran out.
- **Radio link failure** (TS 38.331 Sec. 5.3.10; TS 38.133 for the indications): ``N310``
  consecutive out-of-sync indications start T310; ``N311`` consecutive in-sync indications while it
  runs stop it; T310 running out is the radio link failure.
- **Ping-pong** (3GPP TR 36.839): a handover back to the cell the UE came from less than
  the minimum time of stay (1 s) after it left it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_enumerated, check_int, check_real, check_scalar, short_repr
from ..physics.fmath import pow as _pow

__all__ = ["A3Params", "A3Trigger", "RLFParams", "RadioLinkMonitor", "l3_filter", "filter_weight", "adapted_weight",
           "ping_pongs",
           "genie_serving", "TIME_TO_TRIGGER_MS", "T310_MS", "N310_VALUES", "N311_VALUES", "FILTER_COEFFICIENTS",
           "ms_to_ticks"]

# TS 38.331: TimeToTrigger, RLF-TimersAndConstants (t310, n310, n311), FilterCoefficient
TIME_TO_TRIGGER_MS = (0, 40, 64, 80, 100, 128, 160, 256, 320, 480, 512, 640, 1024, 1280, 2560, 5120)
T310_MS = (0, 50, 100, 200, 500, 1000, 2000, 4000, 6000)
N310_VALUES = (1, 2, 3, 4, 6, 8, 10, 20)
N311_VALUES = (1, 2, 3, 4, 5, 6, 8, 10)
FILTER_COEFFICIENTS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13, 15, 17, 19)


def _half_db(name: str, value, lo: float, hi: float, field: str) -> float:
    """A TS 38.331 offset in 0.5 dB steps within [lo, hi] dB (e.g. Hysteresis INTEGER (0..30) x 0.5 dB)."""
    v = check_scalar(name, value)
    if not (lo <= v <= hi and 2.0 * v == math.floor(2.0 * v)):
        raise NfsimValueError(f"'{name}' must be a multiple of 0.5 dB in [{lo:g}, {hi:g}] (TS 38.331 {field}) "
                              f"(got {short_repr(value)})")
    return v


def ms_to_ticks(ms: float, tti: float) -> int:
    """Milliseconds as whole ticks of ``tti`` seconds, rounded up (0 ms is 0 ticks; a value within 1e-9
    of a whole number of ticks is that number, so 900 ms of 0.3 ms ticks is 3000, not 3001)."""
    ticks = check_scalar("ms", ms, ge=0.0) * 1e-3 / check_scalar("tti", tti, gt=0.0)
    near = round(ticks)
    return int(near) if abs(ticks - near) <= 1e-9 * max(1.0, ticks) else int(math.ceil(ticks))


def filter_weight(k: int) -> float:
    """a = 1 / 2^(k/4) of ``filterCoefficient`` fc``k`` (TS 38.331 Sec. 5.5.3.2); k = 0 is no filtering (a = 1)."""
    k = check_enumerated("filter_coefficient", k, FILTER_COEFFICIENTS, prefix="fc", field="FilterCoefficient",
                         default=4)
    return float(_pow(2.0, -k / 4.0))


def adapted_weight(k: int, sample_ms: float, period_ms: float) -> float:
    """The weight of fc``k`` for samples every ``sample_ms`` when k assumes one every ``period_ms`` (the L1
    measurement period, TS 38.133; 200 ms in FR1 without DRX): 1 - (1 - a)^(sample / period), so that the
    filter keeps its time constant (TS 38.331 Sec. 5.5.3.2: "the UE shall adapt the filter such that the
    time characteristics of the filter are preserved at different input rates")."""
    a = filter_weight(k)
    ratio = check_scalar("sample_ms", sample_ms, gt=0.0) / check_scalar("period_ms", period_ms, gt=0.0)
    return a if a == 1.0 else float(1.0 - _pow(1.0 - a, ratio))


def l3_filter(m_db, a: float) -> np.ndarray:
    """Layer-3 filtering along the last axis: F_0 = M_0, F_n = (1 - a) F_{n-1} + a M_n (TS 38.331 Sec. 5.5.3.2).

    Parameters
    ----------
    m_db : array_like
        Measurements [dB], samples along the last axis (any leading axes: cells).
    a : float
        The weight in (0, 1] (:func:`filter_weight`).

    Returns
    -------
    ndarray
        The filtered values, float64, the shape of ``m_db``.
    """
    m = check_real("m_db", m_db)
    if m.ndim == 0:
        raise NfsimValueError(f"'m_db' must hold samples along its last axis (got the scalar {float(m)!r})")
    a = check_scalar("a", a, gt=0.0, le=1.0)
    out = np.empty(m.shape)  # C order: its rows are views
    if m.shape[-1] == 0:
        return out
    b = 1.0 - a
    flat = out.reshape(-1, m.shape[-1])
    for row, samples in zip(flat, m.reshape(-1, m.shape[-1]).tolist()):
        # a recurrence: sample by sample, as a UE filters (Python floats round each product and sum as
        # numpy's element-wise ones do, at a fraction of the cost of a ufunc call per sample)
        f = samples[0]
        values = [f]
        for v in samples[1:]:
            f = b * f + a * v
            values.append(f)
        row[:] = values
    return out


@dataclass(frozen=True)
class A3Params:
    """Event A3 and its measurement filtering, named after their TS 38.331 fields.

    Parameters
    ----------
    a3_offset_db : float
        ``a3-Offset`` (MeasTriggerQuantityOffset, rsrp INTEGER (-30..30) x 0.5 dB): -15..15 dB in 0.5 dB
        steps; default 3 dB.
    hysteresis_db : float
        ``hysteresis`` (INTEGER (0..30) x 0.5 dB): 0..15 dB in 0.5 dB steps; default 1 dB.
    time_to_trigger_ms : int or str
        ``timeToTrigger``: one of ms0, ms40, ..., ms5120 (by name or number); default 160 ms.
    filter_coefficient : int or str
        ``filterCoefficient`` of RSRP: fc0..fc9, fc11, fc13, fc15, fc17, fc19; default fc4.
    """

    a3_offset_db: float = 3.0
    hysteresis_db: float = 1.0
    time_to_trigger_ms: int = 160
    filter_coefficient: int = 4

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "a3_offset_db", _half_db("a3_offset_db", self.a3_offset_db, -15.0, 15.0, "a3-Offset"))
        set_(self, "hysteresis_db", _half_db("hysteresis_db", self.hysteresis_db, 0.0, 15.0, "Hysteresis"))
        set_(self, "time_to_trigger_ms", check_enumerated("time_to_trigger_ms", self.time_to_trigger_ms,
                                                          TIME_TO_TRIGGER_MS, prefix="ms", field="TimeToTrigger",
                                                          default=160))
        set_(self, "filter_coefficient", check_enumerated("filter_coefficient", self.filter_coefficient,
                                                          FILTER_COEFFICIENTS, prefix="fc", field="FilterCoefficient",
                                                          default=4))


class A3Trigger:
    """Event A3 evaluated at each measurement of every cell (module docstring): one object per UE.

    Parameters
    ----------
    params : A3Params
    tti : float
        The tick [s]: ``timeToTrigger`` is counted in ticks (:func:`ms_to_ticks`).
    n_cells : int
        Cells measured (the serving one among them).
    """

    def __init__(self, params: A3Params, *, tti: float, n_cells: int) -> None:
        if not isinstance(params, A3Params):
            raise NfsimValueError(f"'params' must be an A3Params (got {short_repr(params)})")
        self.params = params
        self.ttt = ms_to_ticks(params.time_to_trigger_ms, tti)
        self.n_cells = check_int("n_cells", n_cells, ge=1)
        self._since = np.full(self.n_cells, -1, dtype=np.int64)  # tick since which the entering condition holds

    def reset(self) -> None:
        """Forget every running timer (after a handover: the new serving cell's measurements start afresh)."""
        self._since[:] = -1

    def step(self, tick: int, filtered_db, serving: int) -> int | None:
        """Evaluate A3 at ``tick`` on the filtered RSRPs [dB] of every cell; the target cell when a report is
        triggered (the best neighbour whose condition held for ``timeToTrigger``), else None. A triggered
        report resets the timers."""
        f = check_real("filtered_db", filtered_db, finite=False)
        if f.shape != (self.n_cells,) or np.isnan(f).any():
            raise NfsimValueError(f"'filtered_db' must be {self.n_cells} RSRPs [dB], one per cell, none NaN (got "
                                  f"{short_repr(filtered_db)})")
        serving = check_int("serving", serving, ge=0, le=self.n_cells - 1)
        p = self.params
        entering = f - p.hysteresis_db > f[serving] + p.a3_offset_db
        entering[serving] = False
        since = self._since
        since[~entering] = -1
        since[entering & (since < 0)] = int(tick)
        due = entering & (int(tick) - since >= self.ttt)
        if not due.any():
            return None
        target = int(np.flatnonzero(due)[np.argmax(f[due])])  # the best; ties to the lowest index
        self.reset()
        return target

    def first(self, ticks, filtered_db, serving: int) -> tuple[int, int] | None:
        """:meth:`step` at each of ``ticks`` in turn, on the columns of ``filtered_db`` (n_cells, len(ticks)),
        until a report is triggered: (its column, the target cell), or None (the timers then run on).

        The same decisions as calling :meth:`step` column by column, with the inputs checked once."""
        t = np.asarray(ticks)
        if t.ndim != 1 or not (t.size == 0 or np.issubdtype(t.dtype, np.integer)):
            raise NfsimValueError(f"'ticks' must be a 1-D array of integer ticks (got {short_repr(ticks)})")
        f = check_real("filtered_db", filtered_db, finite=False)
        if f.shape != (self.n_cells, t.size) or np.isnan(f).any():
            raise NfsimValueError(f"'filtered_db' must be {self.n_cells} x {t.size} RSRPs [dB], one row per cell, "
                                  f"none NaN (got {short_repr(filtered_db)})")
        serving = check_int("serving", serving, ge=0, le=self.n_cells - 1)
        p = self.params
        hysteresis, offset, ttt = p.hysteresis_db, p.a3_offset_db, self.ttt
        since = self._since.tolist()
        for j, (tick, column) in enumerate(zip(t.tolist(), f.T.tolist())):
            reference = column[serving] + offset
            best = -1
            for i, v in enumerate(column):
                if i != serving and v - hysteresis > reference:  # entering
                    if since[i] < 0:
                        since[i] = tick
                    if tick - since[i] >= ttt and (best < 0 or v > column[best]):  # due; ties to the lowest index
                        best = i
                else:
                    since[i] = -1
            if best >= 0:
                self.reset()
                return j, best
        self._since[:] = since
        return None


@dataclass(frozen=True)
class RLFParams:
    """Radio link failure detection, named after TS 38.331's RLF-TimersAndConstants.

    Parameters
    ----------
    t310_ms : int or str
        ``t310``: ms0, ms50, ms100, ms200, ms500, ms1000, ms2000, ms4000, ms6000; default 1000 ms.
    n310 : int or str
        ``n310``: n1, n2, n3, n4, n6, n8, n10, n20 consecutive out-of-sync indications; default 1.
    n311 : int or str
        ``n311``: n1, n2, n3, n4, n5, n6, n8, n10 consecutive in-sync indications; default 1.
    """

    t310_ms: int = 1000
    n310: int = 1
    n311: int = 1

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "t310_ms", check_enumerated("t310_ms", self.t310_ms, T310_MS, prefix="ms", field="t310",
                                               default=1000))
        set_(self, "n310", check_enumerated("n310", self.n310, N310_VALUES, prefix="n", field="n310", default=1))
        set_(self, "n311", check_enumerated("n311", self.n311, N311_VALUES, prefix="n", field="n311", default=1))


class RadioLinkMonitor:
    """T310 / N310 / N311 over a UE's in-sync and out-of-sync indications (module docstring).

    Feed indications in time order with :meth:`indicate`; :meth:`expiry` is the tick at which T310 runs
    out if nothing stops it (None while it does not run), so a simulator can schedule it as an event.
    """

    def __init__(self, params: RLFParams, *, tti: float) -> None:
        if not isinstance(params, RLFParams):
            raise NfsimValueError(f"'params' must be an RLFParams (got {short_repr(params)})")
        self.params = params
        self.t310 = ms_to_ticks(params.t310_ms, tti)
        self.last: int | None = None  # the tick of the last indication
        self.out_of_sync = 0
        self.in_sync = 0
        self.started: int | None = None  # the tick T310 started

    def expiry(self) -> int | None:
        """The tick at which T310 expires (radio link failure), or None when it does not run."""
        return None if self.started is None else self.started + self.t310

    def indicate(self, tick: int, in_sync: bool) -> int | None:
        """One indication at ``tick``; returns the tick of the radio link failure if T310 has run out by then
        (at its expiry, which may precede ``tick``; an indication at the expiry tick comes too late), else
        None. After a failure the monitor starts afresh, and the indication that found T310 expired is not
        counted (the UE re-establishes its connection first)."""
        tick = check_int("tick", tick, ge=0 if self.last is None else self.last)
        if not isinstance(in_sync, (bool, np.bool_)):
            raise NfsimTypeError(f"'in_sync' must be a bool (got {short_repr(in_sync)})")
        self.last = tick
        expiry = self.expiry()
        if expiry is not None and tick >= expiry:
            self._clear()
            return expiry
        if in_sync:
            self.in_sync += 1
            self.out_of_sync = 0
            if self.started is not None and self.in_sync >= self.params.n311:
                self._clear()
            return None
        self.out_of_sync += 1
        self.in_sync = 0
        if self.started is None and self.out_of_sync >= self.params.n310:
            self.started = int(tick)
            if self.t310 == 0:  # T310 = 0: the failure at once
                self._clear()
                return int(tick)
        return None

    def _clear(self) -> None:
        self.out_of_sync = self.in_sync = 0
        self.started = None


def ping_pongs(ticks, sources, targets, *, tti: float, min_stay_s: float = 1.0, arrivals=None) -> np.ndarray:
    """Which handovers are ping-pongs: back to the cell the previous handover left, less than ``min_stay_s``
    after it (3GPP TR 36.839's minimum time of stay, 1 s).

    Parameters
    ----------
    ticks, sources, targets : array_like of int
        Each handover's tick, source cell and target cell, in time order.
    tti : float
        The tick [s].
    min_stay_s : float
        The minimum time of stay [s].
    arrivals : array_like of int, optional
        Each handover's tick of arrival at its target (after an interruption); the stay in a cell runs from
        it to the next handover's tick. Default: ``ticks`` (no interruption).

    Returns
    -------
    ndarray of bool
        One per handover: True where it is a ping-pong (never the first).
    """
    t, s, g = (_ints(name, v) for name, v in (("ticks", ticks), ("sources", sources), ("targets", targets)))
    if not (t.ndim == s.ndim == g.ndim == 1 and t.shape == s.shape == g.shape):
        raise NfsimValueError(f"'ticks', 'sources' and 'targets' must be 1-D of one length (got shapes {t.shape}, "
                              f"{s.shape}, {g.shape})")
    if np.any(np.diff(t) < 0):
        raise NfsimValueError("'ticks' must be in time order (got a decrease)")
    stay = ms_to_ticks(1e3 * check_scalar("min_stay_s", min_stay_s, gt=0.0), tti)
    came = t if arrivals is None else _ints("arrivals", arrivals)
    if came.shape != t.shape or np.any(came < t):
        raise NfsimValueError(f"'arrivals' must be one tick per handover, none before its handover (got shape {came.shape})")
    out = np.zeros(t.shape, dtype=bool)
    out[1:] = (g[1:] == s[:-1]) & (s[1:] == g[:-1]) & ((t[1:] - came[:-1]) < stay)
    return out


def genie_serving(snr_db) -> np.ndarray:
    """The genie's serving cell per sample: the best SNR (cells along axis 0; ties to the lowest index)."""
    snr = check_real("snr_db", snr_db, finite=False)  # -inf: a cell that does not serve; NaN refused
    if snr.ndim < 1 or snr.shape[0] == 0:
        raise NfsimValueError(f"'snr_db' must hold one row per cell (got shape {snr.shape})")
    return np.argmax(snr, axis=0)


def _ints(name: str, value) -> np.ndarray:
    """A 1-D array of whole numbers as int64, refused in one line otherwise."""
    arr = check_real(name, value)
    if arr.ndim != 1 or not np.array_equal(arr, np.floor(arr)):
        raise NfsimValueError(f"'{name}' must be a 1-D sequence of whole numbers (got {short_repr(value)})")
    return arr.astype(np.int64)
