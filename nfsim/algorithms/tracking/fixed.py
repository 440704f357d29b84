"""The scheme ``fixed``: the chapter's benchmark, a fixed interval T_fix and fixed resolutions Dr_fix, Dphi_fix.

The grid is uniform: range step 2 Dr_fix and azimuth step 2 Dphi_fix (each point's decision
region is +-Dr_fix, +-Dphi_fix). The search circle covers the displacement expected over T_fix
with the same margins as Alg. 2 (Sec. 4.1: radius from the elapsed time and a coarse speed
estimate): c_hat = (1 + e_c) (1 + e_u) u_hat T_fix, with u_hat predicted by eq. (predict_velocity)
from this scheme's own estimates. For Alg. 2 the same expression gives c_kappa (1 + e_c) because
c_kappa = u_hat (1 + e_u) T_c.

Its parameters are derived, when not given (NOTES.md "Benchmark"), from the estimation slots of
``adaptive`` runs: T_fix = E[T_c,kappa], Dr_fix = E[(Delta^-_delta(r_hat) + Delta^+_delta(r_hat)) / 2],
Dphi_fix = E[Delta_delta(phi_hat)] (:func:`benchmark_parameters`, the one place of that formula):
in one run (``nfsim.simulate`` runs the adaptive scheme on the same track first and records it),
at each study point or over a whole study (``[fixed] derive`` of a scenario file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._validate import NfsimValueError, check_scalar
from .alg2 import Alg2Params, Alg2Policy, TrackerState, interval_ttis
from .protocol import SearchPlan
from .registry import Derivation, register_scheme

__all__ = ["FixedParams", "FixedPolicy", "benchmark_parameters"]


@dataclass(frozen=True)
class FixedParams(Alg2Params):
    """The benchmark's parameters: Algorithm 2's (its speed prediction and margins) and its three constants.

    t_fix, dr_fix, dphi_fix : float or None
        T_fix [s] > 0, Dr_fix [m] > 0, Dphi_fix [rad] in (0, pi); None: derived (module docstring).
    """

    t_fix: float | None = None
    dr_fix: float | None = None
    dphi_fix: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, bounds in (("t_fix", dict(gt=0.0)), ("dr_fix", dict(gt=0.0)), ("dphi_fix", dict(gt=0.0, lt=np.pi))):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_scalar(name, value, **bounds))


def benchmark_parameters(sums: dict) -> dict:
    """T_fix, Dr_fix, Dphi_fix from the slot sums of adaptive runs (:func:`nfsim.sim.results.slot_sums`, added up).

    T_fix = sum T_c / n, Dr_fix = sum (Delta^- + Delta^+)/2 / n_finite (levels beyond r_lim have an
    infinite Delta^+ and are left out), Dphi_fix = sum Delta_phi / n, over the n estimation slots.
    """
    n, nd = sums["slots_n"], sums["slots_n_depth"]
    if n == 0 or nd == 0:
        raise NfsimValueError("'slots' must hold at least one estimation slot (got only initial ones)")
    return dict(t_fix=float(sums["slots_sum_t_c_s"] / n), dr_fix=float(sums["slots_sum_depth_m"] / nd),
                dphi_fix=float(sums["slots_sum_width_rad"] / n))


class FixedPolicy(Alg2Policy):
    """``fixed``: the chapter's benchmark (module docstring); ``params`` must hold T_fix, Dr_fix, Dphi_fix."""

    name = "fixed"

    def __init__(self, dma, *, params: FixedParams | None = None, **kwargs) -> None:
        params = FixedParams() if params is None else params
        if None in (params.t_fix, params.dr_fix, params.dphi_fix):
            raise NfsimValueError("'t_fix', 'dr_fix' and 'dphi_fix' must be set for the fixed policy (got None)")
        super().__init__(dma, params=params, **kwargs)
        self._interval = interval_ttis(params.t_fix, self.tti)  # the same every slot

    def plan(self, state: TrackerState, now: int, trigger: str) -> SearchPlan:
        p = self.params
        base = (1.0 + p.radius_margin) * (1.0 + p.speed_margin) * state.u_pred * p.t_fix
        radius = self._grown(base, state, trigger == "outage")
        return SearchPlan(state.r_hat, state.phi_hat, radius, "uniform", self.delta, p.dr_fix, p.dphi_fix)

    def next_interval(self, state: TrackerState) -> int:
        return self._interval


def _fixed(link, params: FixedParams) -> FixedPolicy:
    return FixedPolicy(link.dma, kappa=link.kappa, delta=link.delta, angular=link.angular, tti=link.tti,
                       params=params)


register_scheme("fixed", _fixed, params=FixedParams, style=("tab:blue", "--"),
                derivation=Derivation("adaptive", ("t_fix", "dr_fix", "dphi_fix"), benchmark_parameters),
                description="the chapter's benchmark: fixed interval T_fix and uniform grid (Dr_fix, Dphi_fix)")
