"""The scheme ``genie``: the beam is focused on the true position in every TTI, no pilots (the upper bound)."""

from __future__ import annotations

from .protocol import NEVER, Decision, FollowTruth
from .registry import register_scheme

__all__ = ["GeniePolicy"]


class GeniePolicy:
    """``genie``: never estimates; its one decision is a beam that follows the UE (:class:`FollowTruth`)."""

    name = "genie"
    estimates = False

    def start(self, first=None, second=None) -> Decision:
        return Decision(None, NEVER, FollowTruth())

    def plan(self, state, now, trigger):  # pragma: no cover - never asked: the genie does not estimate
        raise NotImplementedError("the genie does not estimate")

    def update(self, state, estimate, now):  # pragma: no cover - never asked
        raise NotImplementedError("the genie does not estimate")


register_scheme("genie", lambda link, params: GeniePolicy(), style=("tab:gray", ":"), estimates=False,
                description="upper bound: the beam on the true position in every TTI, no pilots")
