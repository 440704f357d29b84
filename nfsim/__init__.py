"""nfsim: event-driven near-field beam-tracking simulator for dynamic metasurface antennas.

The public surface is re-exported here; see README.md. Layers import one way only:
cli -> study -> sim -> algorithms -> physics.
"""

from . import _numba_env  # noqa: F401  (before numba is imported: its cache folder and vector width)
from ._validate import NfsimTypeError, NfsimValueError
from .algorithms import *  # noqa: F401,F403  (Alg. 1 grid, Alg. 2 hybrid sweep)
from .algorithms import __all__ as _algorithms_all
from .physics import *  # noqa: F401,F403  (geometry, channel, closed-form beam analysis)
from .physics import __all__ as _physics_all
from .algorithms.tracking import get_scheme, register_scheme, scheme_names, unregister_scheme  # noqa: F401
from .sim import (  # the event-driven TDD link simulator and its trajectories
    CellConfig,
    CellResult,
    LinkConfig,
    RunResult,
    bezier_trajectory,
    circle_trajectory,
    sampled_trajectory,
    simulate,
    straight_trajectory,
)

__version__ = "0.2.0"
__all__ = [
    "NfsimValueError",
    "NfsimTypeError",
    "__version__",
    *_physics_all,
    *_algorithms_all,
    "LinkConfig",
    "CellConfig",
    "CellResult",
    "RunResult",
    "simulate",
    "bezier_trajectory",
    "straight_trajectory",
    "circle_trajectory",
    "sampled_trajectory",
]
