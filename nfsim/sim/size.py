"""How big a run is before it starts, and the limits it must stay within (resource-exhausting input is refused).

A run's cost grows with its TTIs (the per-TTI gains and tables), its elements N = N_m N_e (every
TTI costs ~N operations) and its users; its memory with the TTIs and the estimation slots (each
keeps its grid points). :func:`check_run_size` refuses, in one line naming the fields and the
estimate, a run beyond these documented limits or beyond the machine's free memory:

- at most :data:`MAX_RUN_TTIS` TTIs per run (10^7: 5000 s of simulated time at the chapter's 0.5 ms);
- at most :data:`MAX_ELEMENTS` elements (10^6; the chapter's array has 2000);
- at most :data:`MAX_USERS` users in a cell;
- an estimated peak memory of at most :data:`MEMORY_FRACTION` of the memory available now.

The memory estimate is an upper bound: every TTI's table rows and gain cache
(:data:`BYTES_PER_TTI`) plus, for a scheme that estimates, one estimation slot per TTI, as
``every_tti`` does (its row of the slot log, :data:`BYTES_PER_SLOT`, and, when the run keeps its
grids, 16 bytes per point of the first slot's grid), plus :data:`WORKING_BYTES` of working memory
(the exact reference's blocks of the genie's gains). Measured with tracemalloc
(tests/test_size.py): ~200 B per TTI, ~200 B per slot and 16 B per kept grid point; 125 MB peak
for a genie run. An Algorithm 2 run at 25 m estimates about every hundredth TTI, so the bound is
then ~2x its need without grids. Studies check every point of their sweep with the same function
before any work (:mod:`nfsim.study.scenario`; their runs keep no grids unless recorded), and
``nfsim run`` checks the local workers together; their tasks then do not check again against
the memory free at that moment.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import psutil

from .._validate import NfsimValueError

__all__ = ["RunSize", "run_size", "check_run_size", "track_duration_bound", "MAX_RUN_TTIS", "MAX_ELEMENTS",
           "MAX_USERS", "BYTES_PER_TTI", "BYTES_PER_SLOT", "WORKING_BYTES", "MEMORY_FRACTION"]

MAX_RUN_TTIS = 10**7
MAX_ELEMENTS = 10**6
MAX_USERS = 1024
BYTES_PER_TTI = 300  # per-TTI columns, gain cache, segment index (measured ~200)
BYTES_PER_SLOT = 400  # the slot log's columns (~170 B a row) with their doubling slack
WORKING_BYTES = 160e6  # relative_gain's blocks (~125 MB peak for the genie), whatever the run's length
MEMORY_FRACTION = 0.8


@dataclass(frozen=True)
class RunSize:
    """The estimated size of one run: TTIs, elements, users, slots (upper bound), grid points per slot, bytes."""

    n_tti: float
    n_elements: int
    n_users: int
    max_slots: float
    grid_points: int
    bytes: float


def track_duration_bound(config) -> float:
    """An upper bound on the track's duration [s]: a Bezier curve is no longer than its control polygon."""
    if config.trajectory == "bezier":
        # n_control - 1 legs across the box, each at most its diagonal 2 sqrt(2) spread
        return (config.n_control - 1) * 2 * math.sqrt(2) * config.spread / config.speed
    return config.track_duration


def _first_grid_points(config) -> int:
    """Points of Algorithm 1's grid on the first slot's circle c_kappa (1 + e_c) at the scenario point (typical)."""
    return _grid_points(config.dma, config.r0, config.phi0, config.kappa, config.delta, config.angular,
                        config.grid_rule, config.radius_margin, config.max_radius_fraction)


@lru_cache(maxsize=1024)
def _grid_points(dma, r0, phi0, kappa, delta, angular, rule, radius_margin, max_radius_fraction) -> int:
    from ..algorithms import GridPlan
    from ..physics import coherence_distance

    r = float(dma.r_from_r0(r0))
    c = float(coherence_distance(dma, r, phi0, kappa, angular=angular))
    radius = min(c * (1.0 + radius_margin), max_radius_fraction * r)
    try:
        return GridPlan.dynamic(dma, delta, angular=angular, rule=rule)(r, phi0, radius).n_points
    except NfsimValueError:  # more than max_points: the run would refuse its first slot anyway
        return 10**6


_FREE: list = [0.0, -1.0]  # (bytes available, when read): /proc/meminfo once a second at most


def available_memory() -> float:
    """Bytes of memory available now (psutil), read at most once a second."""
    now = time.monotonic()
    if now - _FREE[1] > 1.0:
        _FREE[:] = [float(psutil.virtual_memory().available), now]
    return _FREE[0]


def _n_tti(config, n_tti) -> float:
    if n_tti is None:
        track = track_duration_bound(config)
        duration = track if config.duration is None else min(config.duration, track)
        n_tti = duration / config.tti + 1
    return float(n_tti)


def run_size(config, *, n_tti: float | None = None, n_users: int = 1, estimates: bool = True,
             keep_grids: bool = True) -> RunSize:
    """The size of a run of ``config`` (``n_tti`` if known, else the bound from the track and ``duration``)."""
    n_tti = _n_tti(config, n_tti)
    slots = n_tti if estimates else 0.0
    points = _first_grid_points(config) if estimates and keep_grids else 0
    per_user = n_tti * BYTES_PER_TTI + slots * (BYTES_PER_SLOT + 16 * points)
    return RunSize(n_tti, config.dma.n_total, int(n_users), slots, points, n_users * per_user + WORKING_BYTES)


def _gb(b: float) -> str:
    return f"{b / 1e9:.3g} GB"


def check_run_size(config, *, n_tti: float | None = None, n_users: int = 1, estimates: bool = True,
                   keep_grids: bool = True, parallel: int = 1, memory: bool = True) -> RunSize:
    """Refuse a run beyond the limits (module docstring) in one line; returns its :class:`RunSize`.

    ``estimates``: the scheme sweeps (slots are counted); ``keep_grids``: the run keeps every
    slot's grid points; ``parallel`` runs at once (a study's workers) share the free memory;
    ``memory=False`` checks the limits only.
    """
    n = _n_tti(config, n_tti)
    if not n <= MAX_RUN_TTIS:
        raise NfsimValueError(
            f"one run must span at most {MAX_RUN_TTIS:.0e} TTIs (got {n:.3g}: 'duration' "
            f"{'(the track)' if config.duration is None else f'{config.duration:g} s'} / 'tti' {config.tti:g} s): "
            "shorten 'duration' or 'track_duration', or raise 'speed' or 'tti'"
        )
    if config.dma.n_total > MAX_ELEMENTS:
        raise NfsimValueError(
            f"the DMA must have at most {MAX_ELEMENTS:.0e} elements N_m N_e (got "
            f"{config.dma.n_microstrips} x {config.dma.n_elements})"
        )
    if n_users > MAX_USERS:
        raise NfsimValueError(f"a cell must have at most {MAX_USERS} users (got {n_users})")
    size = run_size(config, n_tti=n, n_users=n_users, estimates=estimates, keep_grids=keep_grids)
    if memory:
        available = available_memory() * MEMORY_FRACTION
        if size.bytes * parallel > available:
            many = f" x {parallel} runs at once" if parallel > 1 else ""
            grids = (f" ({size.grid_points} grid points kept per slot: simulate(..., keep_grids=False) keeps none)"
                     if size.grid_points else "")
            raise NfsimValueError(
                f"one run of {size.n_tti:.3g} TTIs ('duration' / 'tti') and {size.n_users} user(s) needs up to "
                f"{_gb(size.bytes)}{many}{grids}, more than the {_gb(available)} of memory free now: shorten "
                "'duration' or raise 'tti'"
            )
    return size
