"""The scheme ``adaptive``: Algorithm 2 as published (chapter Sec. 4.3).

It searches the circle C(p_hat, c_kappa (1 + e_c)) with Algorithm 1's grid and the hybrid sweep,
focuses the DL beam on each estimate and schedules the next slot after T_c (:mod:`.alg2`).
"""

from __future__ import annotations

from .alg2 import Alg2Params, Alg2Policy, TrackerState, search_radius
from .protocol import SearchPlan
from .registry import register_scheme

__all__ = ["AdaptivePolicy"]


class AdaptivePolicy(Alg2Policy):
    """``adaptive``: Algorithm 2 as published, on the Algorithm 1 grid (:mod:`.alg2`)."""

    name = "adaptive"

    def plan(self, state: TrackerState, now: int, trigger: str) -> SearchPlan:
        """Alg. 2 steps 2-3: the circle C(p_hat, c_kappa (1 + e_c)), grown on outage requests, sampled by Alg. 1."""
        radius = self._grown(search_radius(state.c_kappa, self.params.radius_margin), state, trigger == "outage")
        return SearchPlan(state.r_hat, state.phi_hat, radius, "nonuniform", self.delta)

    def next_interval(self, state: TrackerState) -> int:
        """max(1, floor(T_c / TTI)) (Fig. "UL_protocol")."""
        return self._ttis(state.t_c)


def _adaptive(link, params: Alg2Params) -> AdaptivePolicy:
    return AdaptivePolicy(link.dma, kappa=link.kappa, delta=link.delta, angular=link.angular, tti=link.tti,
                          params=params)


register_scheme("adaptive", _adaptive, params=Alg2Params, style=("k", "-"),
                description="Algorithm 2: estimate after the effective beam coherence time T_c, Alg. 1 grid")
