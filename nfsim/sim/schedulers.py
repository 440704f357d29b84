"""Queue disciplines of the BS's front end: which waiting UE's burst goes next (a small registry, like the schemes').

A scheduler is ``pick(queue, now) -> index`` over the waiting requests ``(tracker, since, order,
event)`` (``since``: the TTI the burst became due; ``order``: arrival order). Only contention
asks it: a burst that finds the front end free takes it at once.

- ``fifo``: requests in arrival order.
"""

from __future__ import annotations

from typing import Callable

from .._validate import NfsimValueError, check_choice

__all__ = ["register_scheduler", "get_scheduler", "scheduler_names"]

_SCHEDULERS: dict[str, Callable] = {}


def register_scheduler(name: str, pick: Callable, *, replace: bool = False) -> None:
    """Register a queue discipline ``pick(queue, now) -> index`` under ``name``."""
    if name in _SCHEDULERS and not replace:
        raise NfsimValueError(f"'name' must be a scheduler name not yet registered (got {name!r})")
    _SCHEDULERS[name] = pick


def get_scheduler(name) -> Callable:
    """The registered scheduler ``name``; an unknown name is refused naming the registered ones."""
    return _SCHEDULERS[check_choice("scheduler", name, tuple(_SCHEDULERS))]


def scheduler_names() -> tuple[str, ...]:
    return tuple(_SCHEDULERS)


def _fifo(queue, now: int) -> int:
    return min(range(len(queue)), key=lambda j: queue[j][2])


register_scheduler("fifo", _fifo)
