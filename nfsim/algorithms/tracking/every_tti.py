"""The scheme ``every_tti``: the conventional protocol of Fig. "UL_protocol" (a), an estimation in every TTI."""

from __future__ import annotations

from .adaptive import AdaptivePolicy
from .alg2 import Alg2Params, TrackerState
from .registry import register_scheme

__all__ = ["EveryTTIPolicy"]


class EveryTTIPolicy(AdaptivePolicy):
    """``every_tti``: the conventional protocol of Fig. "UL_protocol" (a), an estimation in every TTI.

    The estimator is Algorithm 2's (same circle, same Algorithm 1 grid, same sweep); only the
    schedule differs.
    """

    name = "every_tti"

    def next_interval(self, state: TrackerState) -> int:
        return 1


def _every_tti(link, params: Alg2Params) -> EveryTTIPolicy:
    return EveryTTIPolicy(link.dma, kappa=link.kappa, delta=link.delta, angular=link.angular, tti=link.tti,
                          params=params)


register_scheme("every_tti", _every_tti, params=Alg2Params, style=("tab:green", "-."),
                description="the conventional protocol: Algorithm 2's estimator in every TTI")
