"""The estimation slots of one UE as they happen: growing numpy columns, a few hundred bytes a slot.

The BS's tracker appends one row per slot (the two exactly known initial positions included);
:mod:`nfsim.sim.results` turns the columns into the slot table. No Python object is kept per
slot (a log of dicts and dataclasses cost ~3 kB a slot, the columns ~200 B), so the memory a
run needs is bounded by its TTIs (:mod:`nfsim.sim.size`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SlotLog", "TRIGGER_NAMES"]

TRIGGER_NAMES = ("initial", "scheduled", "outage")
_TRIGGER_CODE = {name: i for i, name in enumerate(TRIGGER_NAMES)}
# columns with their dtype; the order of the slot table is results.SLOT_COLUMNS
_FLOATS = ("r_hat_m", "phi_hat_rad", "radius_m", "air_time_s", "scatterer_r_m", "scatterer_phi_rad", "t_c_s",
           "u_measured_mps", "u_hat_mps", "c_kappa_m", "centre_r_m", "centre_phi_rad", "plan_radius_m")
_INTS = ("tti", "applied_tti", "due_tti", "S_r", "points", "pilots_used", "interval_ttis")
# the values a decision may report into the standard columns; others become further columns
REPORTED = ("t_c_s", "u_measured_mps", "u_hat_mps", "c_kappa_m")
BYTES_PER_ROW = 8 * (len(_FLOATS) + len(_INTS)) + 3


class SlotLog:
    """Rows of slots in growing columns (doubling, so appending is amortised O(1))."""

    def __init__(self, capacity: int = 16) -> None:
        self.n = 0
        self._f = {c: np.empty(capacity) for c in _FLOATS}
        self._i = {c: np.empty(capacity, dtype=np.int64) for c in _INTS}
        self._trigger = np.empty(capacity, dtype=np.int8)
        self._kind = np.empty(capacity, dtype=np.int8)
        self._los = np.empty(capacity, dtype=bool)
        self._kinds = [""]  # grid kinds seen, code 0: no plan (an initial position)
        self._extra: dict[str, list] = {}

    def __len__(self) -> int:
        return self.n

    def _grow(self) -> None:
        size = 2 * self._trigger.size
        for cols in (self._f, self._i):
            for c, a in cols.items():
                b = np.empty(size, dtype=a.dtype)
                b[:self.n] = a[:self.n]
                cols[c] = b
        for name in ("_trigger", "_kind", "_los"):
            a = getattr(self, name)
            b = np.empty(size, dtype=a.dtype)
            b[:self.n] = a[:self.n]
            setattr(self, name, b)

    def append(self, *, tti: int, trigger: str, applied: int, due: int, los: bool, estimate: tuple,
               grid: tuple, report: dict | None, interval: int, plan) -> None:
        """One slot. ``estimate`` = (r_hat, phi_hat, radius, air_time, scatterer_r, scatterer_phi);
        ``grid`` = (S_r, points, pilots_used); ``plan``: the policy's SearchPlan or None."""
        j = self.n
        if j == self._trigger.size:
            self._grow()
        f, i = self._f, self._i
        for name, v in zip(("r_hat_m", "phi_hat_rad", "radius_m", "air_time_s", "scatterer_r_m",
                            "scatterer_phi_rad"), estimate):
            f[name][j] = v
        i["tti"][j], i["applied_tti"][j], i["due_tti"][j] = tti, applied, due
        i["S_r"][j], i["points"][j], i["pilots_used"][j] = grid
        i["interval_ttis"][j] = interval
        report = report or {}
        for name in REPORTED:
            f[name][j] = report.get(name, np.nan)
        for name, v in report.items():
            if name not in REPORTED:
                self._extra.setdefault(name, [np.nan] * j)
        for name, values in self._extra.items():
            values.append(report.get(name, np.nan))
        if plan is None:
            f["centre_r_m"][j] = f["centre_phi_rad"][j] = f["plan_radius_m"][j] = np.nan
            self._kind[j] = 0
        else:
            f["centre_r_m"][j], f["centre_phi_rad"][j], f["plan_radius_m"][j] = plan.r_hat, plan.phi_hat, plan.radius
            if plan.grid not in self._kinds:
                self._kinds.append(plan.grid)
            self._kind[j] = self._kinds.index(plan.grid)
        self._trigger[j] = _TRIGGER_CODE[trigger]
        self._los[j] = los
        self.n = j + 1

    def columns(self) -> dict[str, np.ndarray]:
        """The logged columns, trimmed: numbers as float64 / int64, ``trigger`` and ``grid_kind`` as str objects."""
        n = self.n
        out = {c: a[:n].copy() for c, a in self._f.items()}
        out.update({c: a[:n].copy() for c, a in self._i.items()})
        out["trigger"] = np.array(TRIGGER_NAMES, dtype=object)[self._trigger[:n]]
        out["grid_kind"] = np.array(self._kinds, dtype=object)[self._kind[:n]]
        out["los"] = self._los[:n].copy()
        out["slot"] = np.arange(n, dtype=np.int64)
        extra = {name: np.asarray(values, dtype=float) for name, values in self._extra.items()}
        return out, extra
