"""nfsim: event-driven near-field beam-tracking simulator for dynamic metasurface antennas.

The public surface is re-exported here; see README.md. Layers import one way only:
cli -> study -> sim -> algorithms -> physics.
"""

from ._validate import NfsimTypeError, NfsimValueError
from .physics import *  # noqa: F401,F403
from .physics import __all__ as _physics_all

__version__ = "0.1.0"
__all__ = ["NfsimValueError", "NfsimTypeError", "__version__", *_physics_all]
