"""Studies: scenario files, Monte-Carlo sweeps (serial or Dask), result tables and figures."""

from .runner import run_study
from .scenario import Scenario, ScenarioError, load_scenario, scenario_from_dict
from .storage import StudyError

__all__ = ["Scenario", "ScenarioError", "StudyError", "load_scenario", "run_study", "scenario_from_dict"]
