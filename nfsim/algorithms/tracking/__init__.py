"""Beam-tracking schemes (chapter Sec. 4.3): the policy protocol, the registry, Algorithm 2 and its benchmarks.

Pure logic, no clock: a policy takes what the BS knows and the current TTI and returns a decision
(where to search, when, and where the beam points until then); the simulator (``nfsim.sim``)
owns time and calls it (:mod:`.protocol`). Each scheme is registered once (:mod:`.registry`):
``adaptive`` (:mod:`.adaptive`), ``fixed`` (:mod:`.fixed`), ``every_tti`` (:mod:`.every_tti`),
``genie`` (:mod:`.genie`).
"""

# the chapter's four schemes, registered in this order (the order of CLI choices and messages)
from .adaptive import AdaptivePolicy
from .alg2 import (Alg2Params, Alg2Policy, TrackerState, coherence_time, interval_ttis, measured_speed,
                   predict_velocity, search_radius, velocity_weights)
from .fixed import FixedParams, FixedPolicy, benchmark_parameters
from .every_tti import EveryTTIPolicy
from .genie import GeniePolicy
from .predictive import PredictiveParams, PredictivePolicy
from .nr import NRParams, NRPolicy, ssb_codebook
from .protocol import (NEVER, SWEEP_KINDS, TRIGGERS, BeamFailureDetection, BeamSchedule, BeamSweep, Decision, Estimate,
                       Fix, FixedFocus, FollowTruth, LinearFocus, PlaneWave, Policy, SearchPlan, TrackFix)
from .registry import (Derivation, NoParams, SchemeSpec, get_scheme, register_scheme, scheme_names, schemes,
                       unregister_scheme)

__all__ = [
    "velocity_weights", "predict_velocity", "measured_speed", "search_radius", "coherence_time", "interval_ttis",
    "Alg2Params", "Alg2Policy", "TrackerState", "AdaptivePolicy", "EveryTTIPolicy", "FixedParams", "FixedPolicy",
    "benchmark_parameters", "GeniePolicy", "PredictiveParams", "PredictivePolicy", "Fix", "TrackFix", "Estimate", "SearchPlan",
    "Decision", "Policy", "BeamSchedule",
    "FixedFocus", "FollowTruth", "LinearFocus", "PlaneWave", "NEVER", "TRIGGERS", "BeamSweep", "BeamFailureDetection",
    "SWEEP_KINDS", "NRParams", "NRPolicy", "ssb_codebook", "SchemeSpec", "Derivation",
    "NoParams",
    "register_scheme", "unregister_scheme", "get_scheme", "scheme_names", "schemes",
]


def __getattr__(name: str):
    # ``SCHEMES`` was a tuple constant before the registry: the registered names, read now
    if name == "SCHEMES":
        return scheme_names()
    raise AttributeError(f"module 'nfsim.algorithms.tracking' has no attribute {name!r}")
