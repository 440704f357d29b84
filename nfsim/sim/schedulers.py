"""Queue disciplines of the BS's front end: which waiting UE's burst goes next (a small registry, like the schemes').

A scheduler is ``pick(queue, now, last_ue) -> index`` over the waiting requests ``(tracker, since,
order, event)`` (``since``: the TTI the burst became due; ``order``: arrival order; ``tracker.ue.index``
the UE, ``tracker.deadline`` its coherence deadline, see :class:`~nfsim.sim.base_station.Burst`),
``last_ue`` the UE of the latest granted burst (-1 before the first). Only contention asks it: a
burst that finds the front end free takes it at once, so every scheduler runs a one-UE cell alike.

- ``fifo``: requests in the order they were placed: a scheduled burst's when the decision that
  scheduled it was made (the end of the UE's previous burst), an outage request's when it
  reached the BS (``tracker.placed``; ties in arrival order at the front end).
- ``round_robin``: the first waiting UE after the last one served, in cyclic UE order (no UE
  waits behind more than one burst of each other UE, whatever their rates).
- ``edf``: earliest coherence deadline first (ties: arrival order). A scheduled burst's deadline is
  the TTI its scheme's interval (T_c) expires, which is before it becomes due when the burst
  itself outlasts T_c (Algorithm 2 at short range); an outage request's is its arrival. Among
  waiting bursts, the one whose beam went stale first goes first: it minimises the largest
  lateness of the bursts waiting together (Jackson's rule).
"""

from __future__ import annotations

from typing import Callable

from .._validate import NfsimValueError, check_choice

__all__ = ["register_scheduler", "get_scheduler", "scheduler_names"]

_SCHEDULERS: dict[str, Callable] = {}


def register_scheduler(name: str, pick: Callable, *, replace: bool = False) -> None:
    """Register a queue discipline ``pick(queue, now, last_ue) -> index`` under ``name`` (module docstring)."""
    if name in _SCHEDULERS and not replace:
        raise NfsimValueError(f"'name' must be a scheduler name not yet registered (got {name!r})")
    _SCHEDULERS[name] = pick


def get_scheduler(name) -> Callable:
    """The registered scheduler ``name``; an unknown name is refused naming the registered ones."""
    return _SCHEDULERS[check_choice("scheduler", name, tuple(_SCHEDULERS))]


def scheduler_names() -> tuple[str, ...]:
    return tuple(_SCHEDULERS)


def _fifo(queue, now: int, last_ue: int) -> int:
    return min(range(len(queue)), key=lambda j: (getattr(queue[j][0], "placed", 0), queue[j][2]))


def _round_robin(queue, now: int, last_ue: int) -> int:
    # UEs after the last one served first (in index order), then from UE 0 on; a UE's own
    # requests in arrival order
    return min(range(len(queue)), key=lambda j: (queue[j][0].ue.index <= last_ue, queue[j][0].ue.index, queue[j][2]))


def _edf(queue, now: int, last_ue: int) -> int:
    return min(range(len(queue)), key=lambda j: (queue[j][0].deadline, queue[j][2]))


register_scheduler("fifo", _fifo)
register_scheduler("round_robin", _round_robin)
register_scheduler("edf", _edf)
