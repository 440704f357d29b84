"""Simulation layer: the only place with a clock (SimPy on an integer TTI time base).

``simulate(LinkConfig(...), seed=...)`` runs one TDD link with beam tracking and returns a
:class:`RunResult` (per-TTI and per-slot pandas tables and a summary). The processes: a
:class:`~nfsim.sim.ue.UE` (track, LoS, blockages, watcher, requests) and a
:class:`~nfsim.sim.base_station.BaseStation` (its front end, one tracker per UE).
"""

from .base_station import BaseStation, FrontEnd
from .cell import CELL_FIELDS, UE_FIELDS, CellConfig, CellResult
from .config import TRAJECTORIES, LinkConfig
from .engine import check_track, make_policy, make_trajectory, min_run_duration, run_streams, simulate, simulate_cell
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
from .multi_bs import (HandoverParams, MultiBSConfig, MultiBSResult, handover_names, register_handover,
                       simulate_multi_bs, unregister_handover)
from .results import SUMMARY_FIELDS, RunResult, fixed_parameters, slot_sums, summaries
from .schedulers import get_scheduler, register_scheduler, scheduler_names
from .size import MAX_ELEMENTS, MAX_RUN_TTIS, RunSize, check_run_size, run_size
from .streams import ue_seed, ue_streams
from .ue import UE

__all__ = [
    "LinkConfig",
    "CellConfig",
    "CellResult",
    "simulate_cell",
    "CELL_FIELDS",
    "UE_FIELDS",
    "ue_seed",
    "TRAJECTORIES",
    "simulate",
    "make_policy",
    "make_trajectory",
    "check_track",
    "min_run_duration",
    "run_streams",
    "ue_streams",
    "RunResult",
    "SUMMARY_FIELDS",
    "fixed_parameters",
    "slot_sums",
    "summaries",
    "UE",
    "BaseStation",
    "FrontEnd",
    "register_scheduler",
    "get_scheduler",
    "scheduler_names",
    "RunSize",
    "run_size",
    "check_run_size",
    "MAX_RUN_TTIS",
    "MAX_ELEMENTS",
    "Trajectory",
    "PolylineTrajectory",
    "CircleTrajectory",
    "de_casteljau",
    "bezier_control_box",
    "bezier_trajectory",
    "straight_trajectory",
    "circle_trajectory",
    "sampled_trajectory",
    "MultiBSConfig",
    "MultiBSResult",
    "HandoverParams",
    "simulate_multi_bs",
    "register_handover",
    "unregister_handover",
    "handover_names",
]
