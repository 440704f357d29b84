"""Algorithms layer: the search grid (Alg. 1), the hybrid beam sweep (Alg. 2 steps 4-11), tracking schemes.

Pure where they can be: functions of what they are given, no clock, no I/O; randomness only through
an explicit ``numpy.random.Generator``.
"""

from .beamformers import (AccessChoice, BeamformerSpec, DigitalDesign, DigitalOptions, FocusedOptions, SumRateOptions,
                          alone_on_its_strips, beamformer_names, choose_access, design_beamformer, fully_digital_bound, get_beamformer,
                          register_beamformer, unregister_beamformer)
from .codebook import COMBINERS, SweepCodebook, SweepPlan, analog_combiner, digital_combiner
from .grid import GridPlan, PolarGrid, local_grid, polar_grid, uniform_grid
from .sweep import SweepEstimate, refined_sweep, sweep
from .tracking import get_scheme, register_scheme, scheme_names, unregister_scheme

__all__ = [
    "PolarGrid",
    "GridPlan",
    "polar_grid",
    "uniform_grid",
    "local_grid",
    "SweepCodebook",
    "SweepPlan",
    "analog_combiner",
    "digital_combiner",
    "SweepEstimate",
    "sweep",
    "refined_sweep",
    "register_scheme",
    "unregister_scheme",
    "get_scheme",
    "scheme_names",
    "AccessChoice",
    "BeamformerSpec",
    "DigitalDesign",
    "DigitalOptions",
    "FocusedOptions",
    "SumRateOptions",
    "alone_on_its_strips",
    "beamformer_names",
    "choose_access",
    "design_beamformer",
    "fully_digital_bound",
    "get_beamformer",
    "register_beamformer",
    "unregister_beamformer",
]
