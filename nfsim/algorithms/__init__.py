"""Algorithms layer: the search grid (Alg. 1), the hybrid beam sweep (Alg. 2 steps 4-11), tracking policies.

Pure where they can be: functions of what they are given, no clock, no I/O; randomness only through
an explicit ``numpy.random.Generator``.
"""

from .codebook import SweepCodebook, analog_combiner, digital_combiner
from .grid import PolarGrid, local_grid, polar_grid, uniform_grid
from .sweep import SweepEstimate, refined_sweep, sweep

__all__ = [
    "PolarGrid",
    "polar_grid",
    "uniform_grid",
    "local_grid",
    "SweepCodebook",
    "analog_combiner",
    "digital_combiner",
    "SweepEstimate",
    "sweep",
    "refined_sweep",
]
