"""The estimation slots of one UE as they happen: flat typed buffers, a few hundred bytes a slot.

The BS's tracker appends one row per slot (the two exactly known initial positions included);
:mod:`nfsim.sim.results` turns the columns into the slot table. No Python object is kept per
slot (a log of dicts and dataclasses costs ~3 kB a slot, a row ~140 B and 8 B a reported value),
so the memory a run needs is bounded by its TTIs (:mod:`nfsim.sim.size`). A row is one
``extend`` of an ``array.array`` per type; a decision's report is stored as the code of its
key tuple and its values, and becomes columns when the table is built.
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
# the floats a row stores itself (the estimate, the plan); REPORTED come from the row's report
_LOGGED = tuple(c for c in _FLOATS if c not in REPORTED)
BYTES_PER_ROW = 8 * (len(_LOGGED) + len(_INTS) + 1) + 3  # and 8 B a reported value
_NAN = float("nan")
_NO_PLAN = (_NAN,) * 3


class SlotLog:
    """Rows of slots in flat typed buffers (``array.array``: one ``extend`` per slot, amortised O(1), 8 B a value)."""

    def __init__(self) -> None:
        self.n = 0
        self._f = array("d")  # _FLOATS, row after row
        self._i = array("q")  # _INTS
        self._codes = array("b")  # trigger, grid kind, LoS
        self._kinds = [""]  # grid kinds seen, code 0: no plan (an initial position)
        # a report is its key tuple's code (-1: none) and its values: a scheme reports the same keys slot
        # after slot, so a row costs one tuple, one dict lookup and one extend (per-name lists cost ~2 us)
        self._schemas: dict[tuple, int] = {}
        self._report_code = array("q")
        self._report_values = array("d")

    def __len__(self) -> int:
        return self.n

    def append(self, *, tti: int, trigger: str, applied: int, due: int, los: bool, estimate: tuple,
               grid: tuple, report: dict | None, interval: int, plan) -> None:
        """One slot. ``estimate`` = (r_hat, phi_hat, radius, air_time, scatterer_r, scatterer_phi);
        ``grid`` = (S_r, points, pilots_used); ``plan``: the policy's SearchPlan or None."""
        if report:
            keys = tuple(report)
            code = self._schemas.get(keys)
            if code is None:
                code = self._schemas[keys] = len(self._schemas)
            self._report_code.append(code)
            self._report_values.fromlist(list(report.values()))
        else:
            self._report_code.append(-1)
        if plan is None:
            self._f.extend(estimate + _NO_PLAN)
            kind = 0
        else:
            self._f.extend(estimate + (plan.r_hat, plan.phi_hat, plan.radius))
            kinds = self._kinds
            if plan.grid not in kinds:
                kinds.append(plan.grid)
            kind = kinds.index(plan.grid)
        self._i.extend((tti, applied, due) + grid + (interval,))
        self._codes.extend((_TRIGGER_CODE[trigger], kind, bool(los)))
        self.n += 1

    def columns(self) -> dict[str, np.ndarray]:
        """The logged columns, trimmed: numbers as float64 / int64, ``trigger`` and ``grid_kind`` as str objects."""
        n = self.n
        f = np.array(self._f, dtype=np.float64).reshape(n, len(_LOGGED))
        i = np.array(self._i, dtype=np.int64).reshape(n, len(_INTS))
        codes = np.array(self._codes, dtype=np.int8).reshape(n, 3)
        reported = self._reported(n)
        out = {}
        for c in _FLOATS:
            out[c] = f[:, _LOGGED.index(c)].copy() if c in _LOGGED else reported.pop(c, np.full(n, np.nan))
        out.update({c: i[:, k].copy() for k, c in enumerate(_INTS)})
        out["trigger"] = np.array(TRIGGER_NAMES, dtype=object)[codes[:, 0]]
        out["grid_kind"] = np.array(self._kinds, dtype=object)[codes[:, 1]]
        out["los"] = codes[:, 2].astype(bool)
        out["slot"] = np.arange(n, dtype=np.int64)
        return out, reported

    def _reported(self, n: int) -> dict[str, np.ndarray]:
        """Every reported name's column (NaN where a row did not report it), in the order names first appear."""
        codes = np.array(self._report_code, dtype=np.int64)
        values = np.array(self._report_values, dtype=np.float64)
        schemas = list(self._schemas)  # in code order: the order of first appearance
        lengths = np.array([0] + [len(keys) for keys in schemas], dtype=np.int64)[codes + 1]
        starts = np.cumsum(lengths) - lengths
        out: dict[str, np.ndarray] = {}
        for code, keys in enumerate(schemas):
            rows = np.flatnonzero(codes == code)
            for position, name in enumerate(keys):
                column = out.get(name)
                if column is None:
                    column = out[name] = np.full(n, np.nan)
                column[rows] = values[starts[rows] + position]
        return out
