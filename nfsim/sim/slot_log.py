"""The estimation slots of one UE as they happen: flat typed buffers, a few hundred bytes a slot.

The BS's tracker appends one row per slot (the two exactly known initial positions included);
:mod:`nfsim.sim.results` turns the columns into the slot table. No Python object is kept per
slot (a log of dicts and dataclasses cost ~3 kB a slot, the rows ~170 B), so the memory a
run needs is bounded by its TTIs (:mod:`nfsim.sim.size`). A row is one ``extend`` of an
``array.array`` per type (a slot wrote ~20 numpy scalars one by one before: ~8 us).
"""

from __future__ import annotations

from array import array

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
_NAN = float("nan")
_NO_REPORT = (_NAN,) * len(REPORTED)
_NO_PLAN = (_NAN,) * 3


class SlotLog:
    """Rows of slots in flat typed buffers (``array.array``: one ``extend`` per slot, amortised O(1), 8 B a value)."""

    def __init__(self) -> None:
        self.n = 0
        self._f = array("d")  # _FLOATS, row after row
        self._i = array("q")  # _INTS
        self._codes = array("b")  # trigger, grid kind, LoS
        self._kinds = [""]  # grid kinds seen, code 0: no plan (an initial position)
        self._extra: dict[str, list] = {}

    def __len__(self) -> int:
        return self.n

    def append(self, *, tti: int, trigger: str, applied: int, due: int, los: bool, estimate: tuple,
               grid: tuple, report: dict | None, interval: int, plan) -> None:
        """One slot. ``estimate`` = (r_hat, phi_hat, radius, air_time, scatterer_r, scatterer_phi);
        ``grid`` = (S_r, points, pilots_used); ``plan``: the policy's SearchPlan or None."""
        j = self.n
        if report:
            get = report.get
            reported = (get("t_c_s", _NAN), get("u_measured_mps", _NAN), get("u_hat_mps", _NAN), get("c_kappa_m", _NAN))
            for name in report:
                if name not in REPORTED and name not in self._extra:
                    self._extra[name] = [_NAN] * j
            for name, values in self._extra.items():
                values.append(get(name, _NAN))
        else:
            reported = _NO_REPORT
            for values in self._extra.values():
                values.append(_NAN)
        if plan is None:
            self._f.extend(estimate + reported + _NO_PLAN)
            kind = 0
        else:
            self._f.extend(estimate + reported + (plan.r_hat, plan.phi_hat, plan.radius))
            kinds = self._kinds
            if plan.grid not in kinds:
                kinds.append(plan.grid)
            kind = kinds.index(plan.grid)
        self._i.extend((tti, applied, due) + grid + (interval,))
        self._codes.extend((_TRIGGER_CODE[trigger], kind, bool(los)))
        self.n = j + 1

    def columns(self) -> dict[str, np.ndarray]:
        """The logged columns, trimmed: numbers as float64 / int64, ``trigger`` and ``grid_kind`` as str objects."""
        n = self.n
        f = np.array(self._f, dtype=np.float64).reshape(n, len(_FLOATS))
        i = np.array(self._i, dtype=np.int64).reshape(n, len(_INTS))
        codes = np.array(self._codes, dtype=np.int8).reshape(n, 3)
        out = {c: f[:, k].copy() for k, c in enumerate(_FLOATS)}
        out.update({c: i[:, k].copy() for k, c in enumerate(_INTS)})
        out["trigger"] = np.array(TRIGGER_NAMES, dtype=object)[codes[:, 0]]
        out["grid_kind"] = np.array(self._kinds, dtype=object)[codes[:, 1]]
        out["los"] = codes[:, 2].astype(bool)
        out["slot"] = np.arange(n, dtype=np.int64)
        extra = {name: np.asarray(values, dtype=float) for name, values in self._extra.items()}
        return out, extra
