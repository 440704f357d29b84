"""A run's random streams, spawned from its seed with ``numpy.random.SeedSequence`` (never a global RNG).

Each UE has four independent streams: its trajectory, its scatterers (position and reflection
phase), the receive noise of its bursts and its blockages. UE 0 draws from the children 0-3 of
the run's seed (exactly the streams of a one-UE run); UE u >= 1 from the children 0-3 of the
seed's child (4, u). So a UE's streams depend only on (seed, u): adding users to a cell changes
no draw of the users already there, and switching the blockage on does not change the track.
"""

from __future__ import annotations

import numpy as np

from .._validate import check_int

__all__ = ["STREAMS", "run_streams", "ue_streams", "ue_seed"]

STREAMS = ("trajectory", "scatterer", "noise", "blockage")


def _root(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence(check_int("seed", seed, ge=0))


def _child(ss: np.random.SeedSequence, *key: int) -> np.random.SeedSequence:
    # the child SeedSequence.spawn would give, built without mutating ``ss``: the same seed object
    # passed twice gives the same streams
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + key, pool_size=ss.pool_size)


def ue_streams(seed, ue: int = 0) -> dict[str, np.random.Generator]:
    """The streams of UE ``ue`` of the run seeded by ``seed`` (an int >= 0 or a SeedSequence)."""
    ss = _root(seed)
    ue = check_int("ue", ue, ge=0)
    base = () if ue == 0 else (len(STREAMS), ue)
    return {name: np.random.default_rng(_child(ss, *base, i)) for i, name in enumerate(STREAMS)}


def run_streams(seed) -> dict[str, np.random.Generator]:
    """The streams of a one-UE run (UE 0): trajectory, scatterer, noise, blockage."""
    return ue_streams(seed, 0)


def ue_seed(seed, ue: int) -> np.random.SeedSequence:
    """The seed whose one-UE run draws exactly UE ``ue``'s streams of the cell seeded by ``seed``.

    ``run_streams(ue_seed(seed, u)) == ue_streams(seed, u)`` stream for stream: a UE of a cell can
    be re-run alone (e.g. to derive a benchmark's parameters, or to compare with the cell).
    """
    ss = _root(seed)
    ue = check_int("ue", ue, ge=0)
    return ss if ue == 0 else _child(ss, len(STREAMS), ue)
