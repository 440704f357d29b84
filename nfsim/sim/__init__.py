"""Simulation layer: the only place with a clock (SimPy on an integer TTI time base).

``simulate(LinkConfig(...), seed=...)`` runs one TDD link with beam tracking and returns a
:class:`RunResult` (per-TTI and per-slot pandas tables and a summary).
"""

from .config import TRAJECTORIES, LinkConfig
from .engine import make_policy, make_trajectory, run_streams, simulate
from .mobility import (
    CircleTrajectory,
    PolylineTrajectory,
    Trajectory,
    bezier_control_box,
    bezier_trajectory,
    circle_trajectory,
    de_casteljau,
    sampled_trajectory,
    straight_trajectory,
)
from .results import SUMMARY_FIELDS, RunResult, fixed_parameters, summaries

__all__ = [
    "LinkConfig",
    "TRAJECTORIES",
    "simulate",
    "make_policy",
    "make_trajectory",
    "run_streams",
    "RunResult",
    "SUMMARY_FIELDS",
    "fixed_parameters",
    "summaries",
    "Trajectory",
    "PolylineTrajectory",
    "CircleTrajectory",
    "de_casteljau",
    "bezier_control_box",
    "bezier_trajectory",
    "straight_trajectory",
    "circle_trajectory",
    "sampled_trajectory",
]
