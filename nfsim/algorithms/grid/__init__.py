"""The search grid of Algorithm 1 (Sec. 4.2): the grid object, its builders and their parts.

- :mod:`.polar_grid`: :class:`PolarGrid`, the frozen result (levels, azimuths, kept samples, coverage);
- :mod:`.levels`: radial levels, steps 9-13;
- :mod:`.azimuths`: the azimuth axis and its stepping, steps 1-8;
- :mod:`.selection`: the azimuths each level keeps, steps 14-15;
- :mod:`.builders`: :func:`polar_grid`, :func:`uniform_grid`, :func:`local_grid` and the
  :class:`GridPlan` fast path (checked once, one grid per call).
"""

from .builders import ANGULAR, RULES, GridPlan, local_grid, polar_grid, uniform_grid
from .polar_grid import PolarGrid

__all__ = ["PolarGrid", "GridPlan", "polar_grid", "uniform_grid", "local_grid", "RULES", "ANGULAR"]
