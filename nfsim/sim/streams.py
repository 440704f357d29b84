"""A run's random streams, spawned from its seed with ``numpy.random.SeedSequence`` (never a global RNG).

Each UE has four independent streams: its trajectory, its scatterers (position and reflection
phase), the receive noise of its bursts and its blockages. UE 0 draws from the children 0-3 of
the run's seed (exactly the streams of a one-UE run); UE u >= 1 from the children 0-3 of the
seed's child (4, u). So a UE's streams depend only on (seed, u): adding users to a cell changes
no draw of the users already there, and switching the blockage on does not change the track.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import check_int
from ..physics.draws import standard_normals

__all__ = ["STREAMS", "run_streams", "ue_streams", "ue_seed", "Prefetched"]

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


class Prefetched:
    """One kind of draw from a Generator, served from blocks drawn ahead: the same numbers in the same order.

    A Generator's per-call overhead (~1.4 us for one ``uniform()``, ~7 us for a few hundred
    normals here) dwarfs the draws of an estimation slot. Drawing n values in one call gives the
    values n calls would, in order (``random`` keeps no state between calls but the bit
    generator's; the normals are :func:`nfsim.physics.draws.standard_normals`' Box-Muller pairs,
    drawn in whole pairs), so a block serves the calls that follow. Only one kind per stream: a
    uniform consumes one 64-bit word, a normal one per pair member, so mixing kinds on a prefetched
    stream would reorder them; the kind not prefetched is refused by name.
    The Generator ends the run further along its stream than the draws it served (nothing reads it then).

    Parameters
    ----------
    rng : numpy.random.Generator
        The stream, used by nothing else afterwards.
    kind : {"uniform", "normal"}
        What :meth:`uniform` (U[low, high): ``low + (high - low) u``, numpy's formula) or
        :meth:`standard_normal` serves.
    first, largest : int
        The first block's size and the cap of the doubling sizes (a short run draws little ahead).
    """

    def __init__(self, rng: np.random.Generator, kind: str, *, first: int = 256, largest: int = 16384) -> None:
        if kind not in ("uniform", "normal"):
            raise ValueError(f"'kind' must be 'uniform' or 'normal' (got {kind!r})")
        self.rng, self.kind = rng, kind
        self._next, self._largest = int(first), int(largest)
        self._block: list | np.ndarray = []
        self._at = 0

    def _refill(self, need: int) -> None:
        size = max(need, self._next)
        self._next = min(2 * self._next, self._largest)
        rest = self._block[self._at:]
        if self.kind == "uniform":
            self._block = list(rest) + self.rng.random(size).tolist()
        else:  # whole Box-Muller pairs: the stream's normals are the same whatever the requests' sizes
            self._block = np.concatenate([rest, standard_normals(self.rng, size + size % 2)])
        self._at = 0

    def uniform(self, low: float = 0.0, high: float = 1.0) -> float:
        """``rng.uniform(low, high)`` (a float): the next U[0, 1) draw u, as ``low + (high - low) * u``."""
        if self.kind != "uniform":
            raise TypeError("this Prefetched stream serves standard normals, not uniforms")
        if self._at >= len(self._block):
            self._refill(1)
        u = self._block[self._at]
        self._at += 1
        return low + (high - low) * u

    def standard_normal(self, shape) -> np.ndarray:
        """The next prod(shape) standard normals of the stream, in C order (a view of the
        block: writing to it changes only draws already served, and the kernels see the array type they always had)."""
        if self.kind != "normal":
            raise TypeError("this Prefetched stream serves uniforms, not standard normals")
        n = math.prod(shape) if isinstance(shape, tuple) else int(shape)
        if self._at + n > len(self._block):
            self._refill(n)
        out = self._block[self._at:self._at + n]
        self._at += n
        return out.reshape(shape)
